"""PID course controller with reference feed-forward, thesis 3.6, (3.44b), gains (4.9), (4.10).

    tau_6 = m_chi chi_d_ddot + d_chi chi_d_dot - K_p chi_tilde - K_d r_tilde - K_i int chi_tilde dt

chi_tilde = ssa(chi - chi_d) in (-pi, pi]; the listing (Appendix C) uses the yaw rate r for the
course-error rate, r_tilde = r - chi_d_dot (chi_dot = r under a constant crab angle, (3.43)), and so
does this controller. d_chi = -N_r > 0 (the text's "+N_r chi_dot" has N_r < 0; the listing uses
the positive damping 1/K).

Integral: the text integrates chi_tilde (used here). The listing integrates psi - chi_d (heading,
not course) and saturates the integral at 0.01 rad s, which caps the integral moment at
K_i * 0.01 = 0.5 N m and so practically removes the integral action; here the integral moment
|K_i z| is clamped to ``integral_limit_Nm`` (default: the yaw authority tau_6_max) and frozen
while the output is saturated and the error drives it further in (conditional integration).
"""

from __future__ import annotations

from dataclasses import dataclass

from autopilot.angles import ssa
from autopilot.control.design import (
    ActuatorAuthority,
    ControllerInputError,
    HullModel,
    LinearDesignModel,
    PropellerModel,
    pole_placement,
    require_positive,
    saturate_and_integrate,
)


@dataclass(frozen=True)
class PidCourseGains:
    """Gains and limits of the PID course controller (3.44b).

    Parameters
    ----------
    m_chi : float
        Feed-forward inertia I_z - N_rdot [kg m^2], > 0 (4.9a).
    d_chi : float
        Feed-forward damping -N_r [N m s/rad], > 0 (4.9b).
    K_p : float
        Proportional gain [N m/rad], > 0 (Table 4.2: 272.5).
    K_i : float
        Integral gain [N m/(rad s)], > 0 (Table 4.2: 52.93).
    K_d : float
        Derivative gain [N m s/rad], > 0 (Table 4.2: 190.08).
    tau_6_max : float
        Output range +-tau_6_max [N m], > 0 (the propellers' yaw authority).
    integral_limit_Nm : float
        Bound of the integral moment |K_i int chi_tilde| [N m], > 0.
    dt_max : float
        Step clamp [s], > 0.
    """

    m_chi: float = 72.24
    d_chi: float = 90.53
    K_p: float = 272.5
    K_i: float = 52.93
    K_d: float = 190.08
    tau_6_max: float = 73.62
    integral_limit_Nm: float = 73.62
    dt_max: float = 0.1

    def __post_init__(self) -> None:
        for name in ("m_chi", "d_chi", "K_p", "K_i", "K_d", "tau_6_max", "integral_limit_Nm"):
            require_positive("PidCourseGains", name, getattr(self, name), "")
        require_positive("PidCourseGains", "dt_max", self.dt_max, "[s]")

    @classmethod
    def from_model(
        cls, model: HullModel, thrusters: PropellerModel, *, zeta: float = 1.0, dt_max: float = 0.1
    ) -> PidCourseGains:
        """Derive the gains by pole placement (4.10) on the course model (4.9).

        The integral limit defaults to the full yaw authority: with conditional integration the
        integral may hold any moment the propellers can give, e.g. against a steady current yaw
        moment, but never more.
        """
        design = LinearDesignModel.from_model(model)
        pid = pole_placement(design.m_chi, design.d_chi, design.omega_b_chi, zeta)
        authority = ActuatorAuthority.from_model(model, thrusters)
        return cls(
            m_chi=design.m_chi,
            d_chi=design.d_chi,
            K_p=pid.K_p,
            K_i=pid.K_i,
            K_d=pid.K_d,
            tau_6_max=authority.tau_6_max,
            integral_limit_Nm=authority.tau_6_max,
            dt_max=dt_max,
        )


class PidCourseController:
    """PID course controller (3.44b).

    Parameters
    ----------
    gains : PidCourseGains
        ``PidCourseGains.from_model(model, thrusters)`` derives the thesis' tuning.

    Notes
    -----
    Output range: tau_6 in [-tau_6_max, tau_6_max] [N m], positive = turn to starboard (NED yaw).
    """

    __slots__ = (
        "_K_d",
        "_K_i",
        "_K_p",
        "_d",
        "_dt_max",
        "_m",
        "_tau_max",
        "_z",
        "_z_max",
        "gains",
    )

    def __init__(self, gains: PidCourseGains) -> None:
        self.gains = gains
        self._m = gains.m_chi
        self._d = gains.d_chi
        self._K_p = gains.K_p
        self._K_i = gains.K_i
        self._K_d = gains.K_d
        self._tau_max = gains.tau_6_max
        self._z_max = gains.integral_limit_Nm / gains.K_i
        self._dt_max = gains.dt_max
        self._z = 0.0

    @property
    def integral(self) -> float:
        """int chi_tilde dt [rad s]."""
        return self._z

    def reset(self) -> None:
        """Clear the integral."""
        self._z = 0.0

    def step(
        self, chi: float, r: float, chi_d: float, chi_d_dot: float, chi_d_ddot: float, dt: float
    ) -> float:
        """One control step; see ``autopilot.control.course_controller.CourseController``."""
        if not dt >= 0.0:
            raise ControllerInputError(f"PidCourseController.step: dt must be >= 0 [s], got {dt!r}")
        if dt > self._dt_max:
            dt = self._dt_max
        chi_tilde = ssa(chi - chi_d)
        r_tilde = r - chi_d_dot  # listing: r stands for chi_dot
        tau = (
            self._m * chi_d_ddot
            + self._d * chi_d_dot
            - self._K_p * chi_tilde
            - self._K_d * r_tilde
            - self._K_i * self._z
        )  # (3.44b)
        if tau - tau != 0.0:
            raise ControllerInputError(
                f"PidCourseController.step: non-finite input chi={chi!r}, r={r!r}, "
                f"chi_d={chi_d!r}, chi_d_dot={chi_d_dot!r}, chi_d_ddot={chi_d_ddot!r}"
            )
        tau, self._z = saturate_and_integrate(
            tau, -self._tau_max, self._tau_max, self._z, chi_tilde, dt, self._z_max
        )
        return tau
