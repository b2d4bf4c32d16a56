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

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from autopilot.angles import ssa_jit
from autopilot.control.design import (
    ActuatorAuthority,
    CompiledCourseController,
    HullModel,
    LinearDesignModel,
    PropellerModel,
    kernel_buffer,
    pole_placement,
    require_positive,
    saturate_and_integrate,
)

# Layout of the controller's float64 buffer (gains, limits, then the integral z).
PC_M, PC_D, PC_KP, PC_KI, PC_KD, PC_TAU_MAX, PC_Z_MAX, PC_DT_MAX, PC_Z = range(9)
#: Length of the PID course controller's buffer.
PC_SIZE = 9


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


@njit(cache=True)
def pid_course_step(
    b: np.ndarray,
    chi: float,
    r: float,
    chi_d: float,
    chi_d_dot: float,
    chi_d_ddot: float,
    dt: float,
) -> float:
    """(3.44b) on buffer ``b`` (layout ``PC_*``); dt >= 0 is clamped to dt_max here.

    Returns NaN, with the state untouched, if an input is not finite.
    """
    if dt > b[PC_DT_MAX]:
        dt = b[PC_DT_MAX]
    chi_tilde = ssa_jit(chi - chi_d)
    r_tilde = r - chi_d_dot  # listing: r stands for chi_dot
    z = b[PC_Z]
    tau = (
        b[PC_M] * chi_d_ddot
        + b[PC_D] * chi_d_dot
        - b[PC_KP] * chi_tilde
        - b[PC_KD] * r_tilde
        - b[PC_KI] * z
    )  # (3.44b)
    if tau - tau != 0.0:
        return math.nan
    tau_max = b[PC_TAU_MAX]
    tau, b[PC_Z] = saturate_and_integrate(tau, -tau_max, tau_max, z, chi_tilde, dt, b[PC_Z_MAX])
    return tau


class PidCourseController(CompiledCourseController):
    """PID course controller (3.44b).

    Parameters
    ----------
    gains : PidCourseGains
        ``PidCourseGains.from_model(model, thrusters)`` derives the thesis' tuning.
    buffer : ndarray, optional
        Float64 view of length ``PC_SIZE`` for gains and state (the control chain's shared
        buffer); a new array by default.

    Notes
    -----
    Output range: tau_6 in [-tau_6_max, tau_6_max] [N m], positive = turn to starboard (NED yaw).
    """

    __slots__ = ()
    _kernel = staticmethod(pid_course_step)

    def __init__(self, gains: PidCourseGains, buffer: np.ndarray | None = None) -> None:
        self.gains = gains
        b = self._b = kernel_buffer("PidCourseController", PC_SIZE, buffer)
        b[PC_M] = gains.m_chi
        b[PC_D] = gains.d_chi
        b[PC_KP] = gains.K_p
        b[PC_KI] = gains.K_i
        b[PC_KD] = gains.K_d
        b[PC_TAU_MAX] = gains.tau_6_max
        b[PC_Z_MAX] = gains.integral_limit_Nm / gains.K_i
        b[PC_DT_MAX] = gains.dt_max
        b[PC_Z] = 0.0

    @property
    def integral(self) -> float:
        """int chi_tilde dt [rad s]."""
        return float(self._b[PC_Z])

    def reset(self) -> None:
        """Clear the integral."""
        self._b[PC_Z] = 0.0
