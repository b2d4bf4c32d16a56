"""PID sliding-mode course controller (PID-SMC), thesis section 3.8, (3.57)-(3.66), Table 4.3.

    s     = r_tilde + 2 lambda chi_tilde + lambda^2 z,          z = int chi_tilde dt     (3.57)
    v     = r_d - 2 lambda chi_tilde - lambda^2 z                                      (3.60a)
    v_dot = r_d_dot - 2 lambda r_tilde - lambda^2 chi_tilde                            (3.60b)
    tau_6 = (T/K) v_dot + (1/K) v - K_d s - eta sgn_eps(s)                              (3.64)
    eta   = r_1 (T/K) |v_dot| + r_2 (1/K) |v|                                          (3.65)

with the Nomoto model (3.58) T r_dot + r = K tau_6, so T/K = m_chi and 1/K = d_chi > 0 (positive
damping, see design.py), r_d = chi_d_dot, r_d_dot = chi_d_ddot, chi_tilde = ssa(chi - chi_d),
r_tilde = r - chi_d_dot (the listing's yaw rate for chi_dot). sgn_eps is the boundary-layer
replacement of sign(s): the sigmoid (3.55) s / (|s| + eps), as the listing, or the saturation
(3.56) sat(s / eps); selectable.

Tuning (4.11), Table 4.3: lambda = omega_b,chi (1.25), K_d = m_chi (K_d / m_chi = 1, 72), eps 0.1,
r_1 = r_2 = 1.1 (10 % uncertainty); lambda and K_d are derived from the model here.

With a constant disturbance moment the surface settles at s* != 0 (inside the boundary layer) and
z absorbs it, so chi_tilde -> 0: the integral term gives zero steady course error. Anti-windup: z
is frozen while the output is saturated and chi_tilde drives it further in, and clamped to
|lambda^2 z| (d_chi + K_d) <= tau_6_max, the largest moment the integral can balance.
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
    DesignError,
    HullModel,
    LinearDesignModel,
    PropellerModel,
    kernel_buffer,
    require_positive,
    saturate_and_integrate,
)

# Layout of the controller's float64 buffer: gains and limits, then the integral z and the
# last sliding variable s.
(
    PS_M,
    PS_D,
    PS_LAM,
    PS_LAM2,
    PS_KD,
    PS_R1,
    PS_R2,
    PS_EPS,
    PS_SAT,
    PS_TAU_MAX,
    PS_Z_MAX,
    PS_DT_MAX,
    PS_Z,
    PS_S,
) = range(14)
#: Length of the PID-SMC's buffer.
PS_SIZE = 14

BOUNDARY_LAYERS = ("sigmoid", "saturation")


@dataclass(frozen=True)
class PidSmcGains:
    """Gains of the PID-SMC (Table 4.3).

    Parameters
    ----------
    m_chi : float
        T/K = I_z - N_rdot [kg m^2], > 0.
    d_chi : float
        1/K = -N_r [N m s/rad], > 0.
    lambda_ : float
        Surface bandwidth lambda [rad/s], > 0 (Table 4.3: 1.25 = omega_b,chi).
    K_d : float
        Surface gain [N m s/rad], > 0 (Table 4.3: 72 = m_chi by (4.11)).
    r_1, r_2 : float
        Uncertainty factors of (3.65) [-], >= 1 (1.1 = 10 % uncertainty).
    eps : float
        Boundary-layer width [rad/s], > 0 (Table 4.3: 0.1).
    boundary_layer : str
        "sigmoid" (3.55) s/(|s|+eps), as the listing, or "saturation" (3.56) sat(s/eps).
    tau_6_max : float
        Output range +-tau_6_max [N m], > 0.
    dt_max : float
        Step clamp [s], > 0.
    """

    m_chi: float = 72.24
    d_chi: float = 90.53
    lambda_: float = 1.25
    K_d: float = 72.24
    r_1: float = 1.1
    r_2: float = 1.1
    eps: float = 0.1
    boundary_layer: str = "sigmoid"
    tau_6_max: float = 73.62
    dt_max: float = 0.1

    def __post_init__(self) -> None:
        for name in ("m_chi", "d_chi", "lambda_", "K_d", "eps", "tau_6_max", "dt_max"):
            require_positive("PidSmcGains", name, getattr(self, name), "")
        for name in ("r_1", "r_2"):
            value = getattr(self, name)
            if not value >= 1.0:
                raise DesignError(f"PidSmcGains.{name} must be >= 1 [-], got {value!r}")
        if self.boundary_layer not in BOUNDARY_LAYERS:
            raise DesignError(
                f"PidSmcGains.boundary_layer must be one of {BOUNDARY_LAYERS}, "
                f"got {self.boundary_layer!r}"
            )

    @classmethod
    def from_model(
        cls,
        model: HullModel,
        thrusters: PropellerModel,
        *,
        eps: float = 0.1,
        r_1: float = 1.1,
        r_2: float = 1.1,
        boundary_layer: str = "sigmoid",
        dt_max: float = 0.1,
    ) -> PidSmcGains:
        """Table 4.3 tuning: lambda = omega_b,chi (4.9c), K_d = m_chi (4.11)."""
        design = LinearDesignModel.from_model(model)
        return cls(
            m_chi=design.m_chi,
            d_chi=design.d_chi,
            lambda_=design.omega_b_chi,
            K_d=design.m_chi,  # (4.11): K_d / (I_z - N_rdot) = 1
            r_1=r_1,
            r_2=r_2,
            eps=eps,
            boundary_layer=boundary_layer,
            tau_6_max=ActuatorAuthority.from_model(model, thrusters).tau_6_max,
            dt_max=dt_max,
        )


@njit(cache=True)
def pid_smc_step(
    b: np.ndarray,
    chi: float,
    r: float,
    chi_d: float,
    chi_d_dot: float,
    chi_d_ddot: float,
    dt: float,
) -> float:
    """(3.57)-(3.66) on buffer ``b`` (layout ``PS_*``); dt >= 0 is clamped to dt_max here.

    Returns NaN, with the state untouched, if an input is not finite.
    """
    if dt > b[PS_DT_MAX]:
        dt = b[PS_DT_MAX]
    lam = b[PS_LAM]
    lam2 = b[PS_LAM2]
    chi_tilde = ssa_jit(chi - chi_d)
    r_tilde = r - chi_d_dot
    z = b[PS_Z]
    iz = lam2 * z
    s = r_tilde + 2.0 * lam * chi_tilde + iz  # (3.57)
    v = chi_d_dot - 2.0 * lam * chi_tilde - iz  # (3.60a)
    v_dot = chi_d_ddot - 2.0 * lam * r_tilde - lam2 * chi_tilde  # (3.60b)
    m_v_dot = b[PS_M] * v_dot
    d_v = b[PS_D] * v
    eta = b[PS_R1] * abs(m_v_dot) + b[PS_R2] * abs(d_v)  # (3.65)
    eps = b[PS_EPS]
    if b[PS_SAT] != 0.0:
        x = s / eps  # (3.56)
        sgn = 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x)
    else:
        sgn = s / (abs(s) + eps)  # (3.55)
    tau = m_v_dot + d_v - b[PS_KD] * s - eta * sgn  # (3.64)
    if tau - tau != 0.0:
        return math.nan
    b[PS_S] = s
    tau_max = b[PS_TAU_MAX]
    tau, b[PS_Z] = saturate_and_integrate(tau, -tau_max, tau_max, z, chi_tilde, dt, b[PS_Z_MAX])
    return tau


class PidSmcController(CompiledCourseController):
    """PID sliding-mode course controller (3.57)-(3.66).

    Parameters
    ----------
    gains : PidSmcGains
        ``PidSmcGains.from_model(model, thrusters)`` derives Table 4.3.
    buffer : ndarray, optional
        Float64 view of length ``PS_SIZE`` for gains and state (the control chain's shared
        buffer); a new array by default.

    Notes
    -----
    Output range: tau_6 in [-tau_6_max, tau_6_max] [N m], positive = turn to starboard.
    """

    __slots__ = ()
    _kernel = staticmethod(pid_smc_step)

    def __init__(self, gains: PidSmcGains, buffer: np.ndarray | None = None) -> None:
        self.gains = gains
        b = self._b = kernel_buffer("PidSmcController", PS_SIZE, buffer)
        lam2 = gains.lambda_**2
        b[PS_M] = gains.m_chi
        b[PS_D] = gains.d_chi
        b[PS_LAM] = gains.lambda_
        b[PS_LAM2] = lam2
        b[PS_KD] = gains.K_d
        b[PS_R1] = gains.r_1
        b[PS_R2] = gains.r_2
        b[PS_EPS] = gains.eps
        b[PS_SAT] = 1.0 if gains.boundary_layer == "saturation" else 0.0
        b[PS_TAU_MAX] = gains.tau_6_max
        b[PS_Z_MAX] = gains.tau_6_max / ((gains.d_chi + gains.K_d) * lam2)
        b[PS_DT_MAX] = gains.dt_max
        self.reset()

    @property
    def integral(self) -> float:
        """z = int chi_tilde dt [rad s]."""
        return float(self._b[PS_Z])

    @property
    def s(self) -> float:
        """The last sliding variable (3.57) [rad/s], for telemetry and tests."""
        return float(self._b[PS_S])

    def reset(self) -> None:
        """Clear the integral and the stored surface."""
        self._b[PS_Z] = 0.0
        self._b[PS_S] = 0.0
