"""Linear design models and pole placement for the surge and course controllers.

Thesis section 4.5.1, equations (4.8)-(4.10), and section 3.6 (3.42)-(3.43): surge and course are
treated as decoupled first-order (surge speed) and mass-damper (course) systems,

    m_u u_dot + d_u u = tau_1,            m_u   = m + m_p - X_udot,  d_u   = -X_u     (4.8)
    m_chi chi_ddot + d_chi chi_dot = tau_6, m_chi = I_z - N_rdot,     d_chi = -N_r     (4.9)

with the bandwidth omega_b = 1 / T = d / m. The damping is written positive (d = -X_u > 0,
d = -N_r > 0): the text's (3.42) and (3.44) write "+X_u u" and "+N_r chi_dot" with X_u, N_r < 0,
which would be negative damping; the Matlab listing (Appendix C) uses the positive values in its
feed-forward, which is the physically right sign, so d > 0 is used throughout.

The gains are derived here from the autopilot's design model (:class:`HullModel`,
:class:`PropellerModel`) at run time, so that a change of payload retunes them; nothing below
copies a number from Table 4.2.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit


class DesignError(ValueError):
    """A design-model, gain or actuator quantity is out of its valid range."""


class ControllerInputError(ValueError):
    """A controller step got a non-finite input or a negative time step."""


@dataclass(frozen=True)
class HullModel:
    """The autopilot's own design model of the hull: what the controller design reads.

    Defaults are the thesis' Otter without payload (Appendix A, and for the derived entries the
    ``otter.m`` listing's values that Appendix A rounds), so the controllers are designed for the
    boat the simulator flies; change a field to study a model mismatch without touching the
    simulator.

    Parameters
    ----------
    mass_kg : float
        m + m_p [kg], > 0 (Appendix A: 55 kg and no payload).
    X_u : float
        Linear surge damping [N s/m], < 0: -24.4 g / U_max (Appendix A: -77.5544).
    X_udot : float
        Surge added mass [kg], < 0: -0.1 m (3.10a).
    N_r : float
        Linear yaw damping [N m s/rad], < 0 (Appendix A: -90.53).
    N_rdot : float
        Yaw added inertia [kg m^2], < 0: -1.7 I_g,zz (3.10f, the listing's inertia).
    Iz_kgm2 : float
        Yaw inertia used by the design (4.9a) [kg m^2], > 0: the model's M[5, 5], close to
        the thesis' I_z = 45.126 (see :meth:`LinearDesignModel.from_model`).
    y_pont : float
        Lateral distance of each propeller from the centre line [m], > 0 (Appendix A: 0.395).
    beam_m : float
        Overall beam B [m], > 0 (Appendix A: 1.08); obstacle avoidance keeps half of it clear.
    """

    mass_kg: float = 55.0
    X_u: float = -77.55443234836703
    X_udot: float = -5.5
    N_r: float = -90.53
    N_rdot: float = -27.115
    Iz_kgm2: float = 45.265
    y_pont: float = 0.395
    beam_m: float = 1.08

    def __post_init__(self) -> None:
        require_positive("HullModel", "mass_kg", self.mass_kg, "[kg]")
        require_positive("HullModel", "X_u (negated)", -self.X_u, "[N s/m]")
        require_positive("HullModel", "X_udot (negated)", -self.X_udot, "[kg]")
        require_positive("HullModel", "N_r (negated)", -self.N_r, "[N m s/rad]")
        require_positive("HullModel", "N_rdot (negated)", -self.N_rdot, "[kg m^2]")
        require_positive("HullModel", "Iz_kgm2", self.Iz_kgm2, "[kg m^2]")
        require_positive("HullModel", "y_pont", self.y_pont, "[m]")
        require_positive("HullModel", "beam_m", self.beam_m, "[m]")


@dataclass(frozen=True)
class PropellerModel:
    """The autopilot's own design model of the two propellers (thesis 3.2.5).

    Parameters
    ----------
    k_pos : float
        Thrust coefficient for n > 0 [N s^2/rad^2], > 0: 0.02216 / 2 (Appendix A: 0.0111).
    k_neg : float
        Thrust coefficient for n < 0 [N s^2/rad^2], > 0: 0.01289 / 2 (Appendix A: 0.0064).
    n_max : float
        Largest shaft speed [rad/s], > 0: sqrt(0.5 * 24.4 kgf * g / k_pos) (3.30a).
    n_min : float
        Most negative shaft speed [rad/s], < 0: -sqrt(0.5 * 13.6 kgf * g / k_neg) (3.30b).
    """

    k_pos: float = 0.01108
    k_neg: float = 0.006445
    n_max: float = 103.93086427398005
    n_min: float = -101.73666550381692

    def __post_init__(self) -> None:
        require_positive("PropellerModel", "k_pos", self.k_pos, "[N s^2/rad^2]")
        require_positive("PropellerModel", "k_neg", self.k_neg, "[N s^2/rad^2]")
        require_positive("PropellerModel", "n_max", self.n_max, "[rad/s]")
        require_positive("PropellerModel", "n_min (negated)", -self.n_min, "[rad/s]")


@njit(cache=True)
def saturate_and_integrate(
    tau: float, lo: float, hi: float, z: float, error: float, dt: float, z_max: float
) -> tuple[float, float]:
    """Clamp a controller output and advance its integral with conditional integration.

    The output tau is clipped to [lo, hi]; the integral z of ``error`` is advanced by
    ``dt * error`` (clamped to +-z_max) unless the output is saturated and the error would
    drive it further in (anti-windup, STYLE rule 5). The controllers use ``- K_i z``, so a
    positive error lowers tau: at the upper limit only a positive error integrates. Compiled:
    the controllers' kernels call it.

    Returns
    -------
    (tau, z) : (float, float)
        The clipped output and the new integral.
    """
    integrate = True
    if tau > hi:
        tau = hi
        integrate = error > 0.0
    elif tau < lo:
        tau = lo
        integrate = error < 0.0
    if integrate:
        z = z + dt * error
        z = z_max if z > z_max else (-z_max if z < -z_max else z)
    return tau, z


def kernel_buffer(owner: str, size: int, buffer: np.ndarray | None) -> np.ndarray:
    """The float64 array of ``size`` a controller keeps its gains and state in.

    The control chain (``autopilot.control.control_loop``) gives each of its parts a view into
    one shared buffer, so that one compiled call steps them all; a part built on its own gets
    a new zeroed array (``buffer=None``).

    Raises
    ------
    DesignError
        If ``buffer`` is not a writable C-contiguous float64 array of shape (size,).
    """
    if buffer is None:
        return np.zeros(size)
    if (
        not isinstance(buffer, np.ndarray)
        or buffer.dtype != np.float64
        or buffer.shape != (size,)
        or not buffer.flags.c_contiguous
        or not buffer.flags.writeable
    ):
        raise DesignError(
            f"{owner}: buffer must be a writable contiguous float64 array of shape ({size},), "
            f"got {getattr(buffer, 'dtype', type(buffer).__name__)} "
            f"{getattr(buffer, 'shape', '')}"
        )
    return buffer


class CompiledCourseController:
    """The Python face of a course controller whose step is a numba function.

    Subclasses set ``_kernel`` (``step(b, chi, r, chi_d, chi_d_dot, chi_d_ddot, dt) -> tau_6``,
    NaN on a non-finite input, state untouched) and keep their gains and state in ``_b``.
    """

    __slots__ = ("_b", "gains")
    _kernel: Callable[..., float]

    def step(
        self, chi: float, r: float, chi_d: float, chi_d_dot: float, chi_d_ddot: float, dt: float
    ) -> float:
        """One control step; see ``autopilot.control.course_controller.CourseController``."""
        name = type(self).__name__
        if not dt >= 0.0:
            raise ControllerInputError(f"{name}.step: dt must be >= 0 [s], got {dt!r}")
        tau = self._kernel(
            self._b,
            float(chi),
            float(r),
            float(chi_d),
            float(chi_d_dot),
            float(chi_d_ddot),
            float(dt),
        )
        if tau - tau != 0.0:
            raise ControllerInputError(
                f"{name}.step: non-finite input chi={chi!r}, r={r!r}, chi_d={chi_d!r}, "
                f"chi_d_dot={chi_d_dot!r}, chi_d_ddot={chi_d_ddot!r}"
            )
        return tau


def require_positive(owner: str, name: str, value: float, unit: str) -> float:
    """Return ``float(value)`` if finite and > 0, else raise DesignError naming the field."""
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise DesignError(f"{owner}.{name} must be finite and > 0 {unit}, got {value!r}")
    return value


@dataclass(frozen=True)
class LinearDesignModel:
    """Decoupled linear surge and course models (4.8), (4.9).

    Parameters
    ----------
    m_u : float
        Surge mass including added mass, m + m_p - X_udot [kg], > 0.
    d_u : float
        Linear surge damping, -X_u [N s/m], > 0.
    m_chi : float
        Yaw inertia including added inertia, I_z - N_rdot [kg m^2], > 0.
    d_chi : float
        Linear yaw damping, -N_r [N m s/rad], > 0.
    """

    m_u: float = 60.5
    d_u: float = 77.55
    m_chi: float = 72.24
    d_chi: float = 90.53

    def __post_init__(self) -> None:
        require_positive("LinearDesignModel", "m_u", self.m_u, "[kg]")
        require_positive("LinearDesignModel", "d_u", self.d_u, "[N s/m]")
        require_positive("LinearDesignModel", "m_chi", self.m_chi, "[kg m^2]")
        require_positive("LinearDesignModel", "d_chi", self.d_chi, "[N m s/rad]")

    @classmethod
    def from_model(cls, model: HullModel) -> LinearDesignModel:
        """Build (4.8) and (4.9) from the design model of the hull.

        Parameters
        ----------
        model : HullModel
            The autopilot's design model (default: the thesis' Otter).

        Notes
        -----
        m_chi = I_z - N_rdot with I_z = ``model.Iz_kgm2`` (= M[5, 5], about 45.27 kg m^2). The
        thesis hard-codes I_z = 45.126 kg m^2 in its init, which already contains the added
        inertia, so I_z - N_rdot counts the added inertia twice; it is kept on purpose because it
        reproduces m_chi = 72.24 and the gains of Table 4.2 (within 0.4 %).
        """
        return cls(
            m_u=model.mass_kg - model.X_udot,  # (4.8a)
            d_u=-model.X_u,  # (4.8b), positive damping
            m_chi=model.Iz_kgm2 - model.N_rdot,  # (4.9a), see Notes
            d_chi=-model.N_r,  # (4.9b)
        )

    @property
    def omega_b_u(self) -> float:
        """Surge control bandwidth 1 / T_u = d_u / m_u (4.8c) [rad/s]."""
        return self.d_u / self.m_u

    @property
    def omega_b_chi(self) -> float:
        """Course control bandwidth 1 / T_chi = d_chi / m_chi (4.9c) [rad/s]."""
        return self.d_chi / self.m_chi

    @property
    def T_chi(self) -> float:
        """Nomoto time constant T = m_chi / d_chi of (3.58)-(3.59) [s]."""
        return self.m_chi / self.d_chi

    @property
    def K_chi(self) -> float:
        """Nomoto gain K = 1 / d_chi of (3.58)-(3.59) [rad / (N m s)]."""
        return 1.0 / self.d_chi


@dataclass(frozen=True)
class PidGains:
    """Gains from pole placement (4.10).

    Attributes
    ----------
    K_p, K_i, K_d : float
        Proportional [unit/err], integral [unit/(err s)] and derivative [unit s/err] gains.
    omega_n : float
        Closed-loop natural frequency (4.10a) [rad/s].
    """

    K_p: float
    K_i: float
    K_d: float
    omega_n: float


def pole_placement(m: float, d: float, omega_b: float, zeta: float = 1.0) -> PidGains:
    """PID gains by pole placement, Fossen (2021) p. 374, thesis (4.10).

    Parameters
    ----------
    m : float
        Mass or inertia of the design model [kg] or [kg m^2], > 0.
    d : float
        Linear damping of the design model [N s/m] or [N m s/rad], > 0.
    omega_b : float
        Desired control bandwidth [rad/s], > 0.
    zeta : float, default 1.0
        Relative damping ratio, > 0 (1 = critical damping, as the thesis).

    Returns
    -------
    PidGains
        ``K_p = m omega_n^2`` (4.10b), ``K_d = 2 zeta omega_n m - d`` (4.10c),
        ``K_i = omega_n / 10 K_p`` (4.10d), with ``omega_n`` from (4.10a). A PI controller uses
        K_p and K_i only.
    """
    require_positive("pole_placement", "m", m, "")
    require_positive("pole_placement", "d", d, "")
    require_positive("pole_placement", "omega_b", omega_b, "[rad/s]")
    require_positive("pole_placement", "zeta", zeta, "[-]")
    z2 = zeta * zeta
    omega_n = omega_b / math.sqrt(1.0 - 2.0 * z2 + math.sqrt(4.0 * z2 * z2 - 4.0 * z2 + 2.0))
    K_p = m * omega_n**2  # (4.10b)
    K_d = 2.0 * zeta * omega_n * m - d  # (4.10c)
    K_i = omega_n / 10.0 * K_p  # (4.10d)
    return PidGains(K_p=K_p, K_i=K_i, K_d=K_d, omega_n=omega_n)


@dataclass(frozen=True)
class ActuatorAuthority:
    """What the two fixed propellers can deliver, for controller output limits and anti-windup.

    Parameters
    ----------
    thrust_max_N : float
        Largest thrust of one propeller, k_pos n_max^2 [N], > 0 ((3.30a): 0.5 * 24.4 g).
    thrust_min_N : float
        Most negative thrust of one propeller, -k_neg n_min^2 [N], < 0 ((3.30b): 0.5 * 13.6 g).
    y_pont_m : float
        Lever arm of each propeller [m], > 0.

    Notes
    -----
    tau_1 lies in [2 thrust_min_N, 2 thrust_max_N]; the largest yaw moment (at the common-mode
    thrust thrust_max_N + thrust_min_N) is ``tau_6_max = y_pont (thrust_max_N - thrust_min_N)``
    [N m], about 73.6 N m for the Otter.
    """

    thrust_max_N: float = 119.682
    thrust_min_N: float = -66.708
    y_pont_m: float = 0.395

    def __post_init__(self) -> None:
        require_positive("ActuatorAuthority", "thrust_max_N", self.thrust_max_N, "[N]")
        require_positive("ActuatorAuthority", "thrust_min_N (negated)", -self.thrust_min_N, "[N]")
        require_positive("ActuatorAuthority", "y_pont_m", self.y_pont_m, "[m]")

    @classmethod
    def from_model(cls, model: HullModel, thrusters: PropellerModel) -> ActuatorAuthority:
        """Authority from the hull (lever arm) and thruster parameters ((3.30) limits)."""
        return cls(
            thrust_max_N=thrusters.k_pos * thrusters.n_max**2,
            thrust_min_N=-thrusters.k_neg * thrusters.n_min**2,
            y_pont_m=model.y_pont,
        )

    @property
    def tau_1_max(self) -> float:
        """Largest surge force [N] (both propellers at n_max)."""
        return 2.0 * self.thrust_max_N

    @property
    def tau_1_min(self) -> float:
        """Most negative surge force [N] (both propellers at n_min)."""
        return 2.0 * self.thrust_min_N

    @property
    def tau_6_max(self) -> float:
        """Largest yaw moment magnitude [N m] (one propeller at n_max, the other at n_min)."""
        return self.y_pont_m * (self.thrust_max_N - self.thrust_min_N)
