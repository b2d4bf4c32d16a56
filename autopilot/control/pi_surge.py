"""PI surge controller with reference feed-forward, thesis 3.6, (3.44a), gains (4.8), (4.10).

    tau_1 = m_u u_d_dot + d_u u_d - K_p,u u_tilde - K_i,u int_0^t u_tilde dt,   u_tilde = u - u_d

d_u = -X_u > 0: the text writes "+X_u u_d" with X_u < 0; the listing (Appendix C) uses the
positive damping in the feed-forward, which is the physically right sign (see design.py).

Anti-windup, two layers: (1) conditional integration, the integral is frozen while the output is
clipped to the propellers' surge authority and the error would drive it further into the limit;
(2) clamping, |K_i,u z| <= the larger magnitude of the surge authority, so the integral alone can
never ask for more than the propellers give. The listing integrates u_tilde without a limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from autopilot.control.design import (
    ActuatorAuthority,
    ControllerInputError,
    DesignError,
    HullModel,
    LinearDesignModel,
    PropellerModel,
    kernel_buffer,
    pole_placement,
    require_positive,
    saturate_and_integrate,
)

# Layout of the controller's float64 buffer (gains, limits, then the integral z).
SU_M, SU_D, SU_KP, SU_KI, SU_LO, SU_HI, SU_DT_MAX, SU_Z_MAX, SU_Z = range(9)
#: Length of the PI surge controller's buffer.
SU_SIZE = 9


@dataclass(frozen=True)
class SurgeGains:
    """Gains and limits of the PI surge controller (3.44a).

    Parameters
    ----------
    m_u : float
        Feed-forward mass m + m_p - X_udot [kg], > 0 (4.8a).
    d_u : float
        Feed-forward damping -X_u [N s/m], > 0 (4.8b).
    K_p : float
        Proportional gain [N / (m/s)], > 0 (Table 4.2: 239.30).
    K_i : float
        Integral gain [N / m], > 0 (Table 4.2: 47.59).
    tau_1_min, tau_1_max : float
        Output range [N], tau_1_min < 0 < tau_1_max (both propellers at n_min / n_max).
    integral_limit_N : float or None
        Bound of the integral force |K_i int u_tilde| [N], > 0 (parameter SPD_IMAX); None =
        the surge authority max(tau_1_max, -tau_1_min).
    dt_max : float
        Largest time step integrated in one call [s], > 0; longer steps are clamped.
    """

    m_u: float = 60.5
    d_u: float = 77.55
    K_p: float = 239.30
    K_i: float = 47.59
    tau_1_min: float = -133.416
    tau_1_max: float = 239.364
    dt_max: float = 0.1
    integral_limit_N: float | None = None

    def __post_init__(self) -> None:
        for name, unit in (("m_u", "[kg]"), ("d_u", "[N s/m]"), ("K_p", "[N s/m]")):
            require_positive("SurgeGains", name, getattr(self, name), unit)
        require_positive("SurgeGains", "K_i", self.K_i, "[N/m]")
        require_positive("SurgeGains", "tau_1_max", self.tau_1_max, "[N]")
        require_positive("SurgeGains", "dt_max", self.dt_max, "[s]")
        if not self.tau_1_min < 0.0:
            raise DesignError(f"SurgeGains.tau_1_min must be < 0 [N], got {self.tau_1_min!r}")
        if self.integral_limit_N is not None:
            require_positive("SurgeGains", "integral_limit_N", self.integral_limit_N, "[N]")

    @classmethod
    def from_model(
        cls, model: HullModel, thrusters: PropellerModel, *, zeta: float = 1.0, dt_max: float = 0.1
    ) -> SurgeGains:
        """Derive the gains by pole placement (4.10) on the surge model (4.8).

        Parameters
        ----------
        model : HullModel
            The autopilot's design model of the hull.
        thrusters : PropellerModel
            The design model of the propellers, for the output range.
        zeta : float, default 1.0
            Relative damping of the closed loop (thesis: critical damping).
        dt_max : float, default 0.1
            Step clamp [s].
        """
        design = LinearDesignModel.from_model(model)
        pid = pole_placement(design.m_u, design.d_u, design.omega_b_u, zeta)
        authority = ActuatorAuthority.from_model(model, thrusters)
        return cls(
            m_u=design.m_u,
            d_u=design.d_u,
            K_p=pid.K_p,
            K_i=pid.K_i,
            tau_1_min=authority.tau_1_min,
            tau_1_max=authority.tau_1_max,
            dt_max=dt_max,
            integral_limit_N=max(authority.tau_1_max, -authority.tau_1_min),
        )


@njit(cache=True)
def pi_surge_step(b: np.ndarray, u: float, u_d: float, u_d_dot: float, dt: float) -> float:
    """(3.44a) on buffer ``b`` (layout ``SU_*``); dt >= 0 is clamped to dt_max here.

    Returns NaN, with the state untouched, if an input is not finite.
    """
    if dt > b[SU_DT_MAX]:
        dt = b[SU_DT_MAX]
    u_tilde = u - u_d
    z = b[SU_Z]
    tau = b[SU_M] * u_d_dot + b[SU_D] * u_d - b[SU_KP] * u_tilde - b[SU_KI] * z  # (3.44a)
    if tau - tau != 0.0:  # NaN or inf somewhere in the inputs
        return math.nan
    tau, b[SU_Z] = saturate_and_integrate(tau, b[SU_LO], b[SU_HI], z, u_tilde, dt, b[SU_Z_MAX])
    return tau


class PiSurgeController:
    """PI surge controller with reference feed-forward (3.44a).

    Parameters
    ----------
    gains : SurgeGains
        Gains and limits; ``SurgeGains.from_model(model, thrusters)`` derives the thesis' tuning.
    buffer : ndarray, optional
        Float64 view of length ``SU_SIZE`` for gains and state (the control chain's shared
        buffer); a new array by default.

    Notes
    -----
    Output range: tau_1 in [gains.tau_1_min, gains.tau_1_max] [N], positive forward (body x).
    The integral is advanced by forward Euler after the output is formed (thesis (4.6): the
    listing integrates at the end of its loop).
    """

    __slots__ = ("_b", "gains")

    def __init__(self, gains: SurgeGains, buffer: np.ndarray | None = None) -> None:
        self.gains = gains
        b = self._b = kernel_buffer("PiSurgeController", SU_SIZE, buffer)
        b[SU_M] = gains.m_u
        b[SU_D] = gains.d_u
        b[SU_KP] = gains.K_p
        b[SU_KI] = gains.K_i
        b[SU_LO] = gains.tau_1_min
        b[SU_HI] = gains.tau_1_max
        b[SU_DT_MAX] = gains.dt_max
        # clamping anti-windup: the integral term alone never exceeds the surge authority
        limit = gains.integral_limit_N
        if limit is None:
            limit = max(gains.tau_1_max, -gains.tau_1_min)
        b[SU_Z_MAX] = limit / gains.K_i
        b[SU_Z] = 0.0

    @property
    def integral(self) -> float:
        """int u_tilde dt [m], clamped to +-(surge authority)/K_i."""
        return float(self._b[SU_Z])

    def reset(self) -> None:
        """Clear the integral (call on every mode change or when the controller was inactive)."""
        self._b[SU_Z] = 0.0

    def step(self, u: float, u_d: float, u_d_dot: float, dt: float) -> float:
        """One control step.

        Parameters
        ----------
        u : float
            Measured surge speed [m/s], body x (relative to water, or over ground as measured).
        u_d : float
            Desired surge speed from the reference model [m/s].
        u_d_dot : float
            Desired surge acceleration [m/s^2].
        dt : float
            Control period [s], >= 0; clamped to gains.dt_max; 0 leaves the integral unchanged.

        Returns
        -------
        float
            tau_1 [N] in [tau_1_min, tau_1_max].

        Raises
        ------
        ControllerInputError
            If dt is negative or NaN, or any input is not finite (the state is left unchanged).
        """
        if not dt >= 0.0:
            raise ControllerInputError(f"PiSurgeController.step: dt must be >= 0 [s], got {dt!r}")
        tau = pi_surge_step(self._b, float(u), float(u_d), float(u_d_dot), float(dt))
        if tau - tau != 0.0:
            raise ControllerInputError(
                f"PiSurgeController.step: non-finite input u={u!r}, u_d={u_d!r}, "
                f"u_d_dot={u_d_dot!r}"
            )
        return tau
