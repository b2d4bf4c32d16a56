"""Adaptive-gain super-twisting course controller (STC), thesis section 3.9.1, (3.71)-(3.74).

    s         = r_tilde + lambda_1 chi_tilde                                   (3.71)
    tau_6     = -alpha |s|^(1/2) sig(s) + v_stc                                (3.72a)
    v_stc_dot = -beta sig(s)                                                   (3.72b)
    alpha_dot = omega sqrt(gamma / 2) if |s| > alpha_m else 0                  (3.74a)
    beta      = 2 eps alpha + lambda_2 + 4 eps^2                               (3.74b)

chi_tilde = ssa(chi - chi_d), r_tilde = r - chi_d_dot (the listing's yaw rate for chi_dot).
sig(s) = s / (|s| + eps_sat) is the sigmoid (3.55) replacing sign(s), as in section 4.5.3.

Text versus listing: the listing computes beta = 2 eps alpha + lambda_2 + 2 eps^2; the text's
(3.73b) and (3.74b) both give 4 eps^2, which is what Shtessel et al.'s adaptive STC uses, so the
text is followed (the difference is 0.013 N m/s at eps = 0.08).

Additions for a long-running autopilot (not in the thesis):
- alpha is bounded by ``alpha_max``: measurement noise keeps |s| above alpha_m, and (3.74a) then
  grows alpha without bound (omega sqrt(gamma/2) = 12 per second with Table 4.4: 7 200 after
  10 minutes). The default bound lets the proportional term alone command the full yaw authority
  at |s| = ``s_ref`` = 0.1 rad/s.
- v_stc is clamped to the yaw-moment authority +-tau_6_max (anti-windup of the integral part) and
  frozen while the output is saturated in the direction it would grow.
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
    PropellerModel,
    kernel_buffer,
    require_positive,
)

# Layout of the controller's float64 buffer: gains and limits, then the state (alpha, v_stc)
# and the last sliding variable s.
(
    ST_ALPHA_DOT,
    ST_ALPHA_M,
    ST_ALPHA_MAX,
    ST_EPS,
    ST_EPS2,
    ST_LAM1,
    ST_LAM2,
    ST_EPS_SAT,
    ST_TAU_MAX,
    ST_DT_MAX,
    ST_ALPHA_0,
    ST_ALPHA,
    ST_V,
    ST_S,
) = range(14)
#: Length of the STC's buffer.
ST_SIZE = 14

#: |s| [rad/s] at which the bounded proportional STC term reaches the yaw authority (alpha_max).
S_REF_ALPHA_MAX = 0.1


@dataclass(frozen=True)
class StcGains:
    """Gains of the adaptive-gain STC (Table 4.4).

    Parameters
    ----------
    omega : float
        Adaptation rate factor [-], > 0 (17).
    gamma : float
        Adaptation rate factor [-], > 0 (1); alpha_dot = omega sqrt(gamma / 2) [N m/(rad/s)^0.5/s].
    eps : float
        beta coupling (3.74b) [-], > 0 (0.08).
    alpha_m : float
        Boundary layer of the adaptation [rad/s], > 0 (0.005): alpha is held while |s| <= alpha_m.
    lambda_1 : float
        Surface slope [rad/s per rad], > 0 (1.6, tuned near omega_b,chi by trial, section 4.5.3).
    lambda_2 : float
        Constant part of beta [N m/s], > 0 (8).
    eps_sat : float
        Sigmoid width (3.55) [rad/s], > 0 (0.005).
    alpha_0 : float
        alpha after reset() [N m/(rad/s)^0.5], >= 0 (the listing starts at 0).
    alpha_max : float
        Upper bound of alpha [N m/(rad/s)^0.5], > alpha_0 (not in the thesis, see module doc).
    tau_6_max : float
        Output range and v_stc bound +-tau_6_max [N m], > 0.
    dt_max : float
        Step clamp [s], > 0.
    """

    omega: float = 17.0
    gamma: float = 1.0
    eps: float = 0.08
    alpha_m: float = 0.005
    lambda_1: float = 1.6
    lambda_2: float = 8.0
    eps_sat: float = 0.005
    alpha_0: float = 0.0
    alpha_max: float = 232.8
    tau_6_max: float = 73.62
    dt_max: float = 0.1

    def __post_init__(self) -> None:
        for name in (
            "omega",
            "gamma",
            "eps",
            "alpha_m",
            "lambda_1",
            "lambda_2",
            "eps_sat",
            "alpha_max",
            "tau_6_max",
            "dt_max",
        ):
            require_positive("StcGains", name, getattr(self, name), "")
        if not 0.0 <= self.alpha_0 < self.alpha_max:
            raise DesignError(
                f"StcGains.alpha_0 must be in [0, alpha_max={self.alpha_max!r}), "
                f"got {self.alpha_0!r}"
            )

    @classmethod
    def from_model(
        cls, model: HullModel, thrusters: PropellerModel, *, dt_max: float = 0.1
    ) -> StcGains:
        """Table 4.4 gains with the authority-derived bounds tau_6_max and alpha_max.

        The Table 4.4 gains were tuned by trial (section 4.5.3) and are not functions of the
        model; the yaw authority sets tau_6_max and alpha_max = tau_6_max / sqrt(S_REF_ALPHA_MAX).
        """
        tau_6_max = ActuatorAuthority.from_model(model, thrusters).tau_6_max
        return cls(
            tau_6_max=tau_6_max,
            alpha_max=tau_6_max / math.sqrt(S_REF_ALPHA_MAX),
            dt_max=dt_max,
        )


@njit(cache=True)
def stc_step(
    b: np.ndarray,
    chi: float,
    r: float,
    chi_d: float,
    chi_d_dot: float,
    chi_d_ddot: float,
    dt: float,
) -> float:
    """(3.71)-(3.74) on buffer ``b`` (layout ``ST_*``); dt >= 0 is clamped to dt_max here.

    chi_d_ddot is not used (no feed-forward in the thesis' STC); it is taken for the common
    course-controller signature. Returns NaN, with the state untouched, if an input is not
    finite.
    """
    if dt > b[ST_DT_MAX]:
        dt = b[ST_DT_MAX]
    s = r - chi_d_dot + b[ST_LAM1] * ssa_jit(chi - chi_d)  # (3.71)
    abs_s = abs(s)
    sig = s / (abs_s + b[ST_EPS_SAT])  # (3.55)
    alpha = b[ST_ALPHA]
    v_old = b[ST_V]
    tau = -alpha * math.sqrt(abs_s) * sig + v_old  # (3.72a)
    if tau - tau != 0.0:
        return math.nan
    b[ST_S] = s
    tau_max = b[ST_TAU_MAX]
    beta = 2.0 * b[ST_EPS] * alpha + b[ST_LAM2] + b[ST_EPS2]  # (3.74b)
    v_stc = v_old - dt * beta * sig  # (3.72b)
    if tau > tau_max:
        tau = tau_max
        if v_stc > v_old:  # saturated high: do not let the integral part grow further
            v_stc = v_old
    elif tau < -tau_max:
        tau = -tau_max
        if v_stc < v_old:
            v_stc = v_old
    b[ST_V] = tau_max if v_stc > tau_max else (-tau_max if v_stc < -tau_max else v_stc)
    if abs_s > b[ST_ALPHA_M]:  # (3.74a) boundary layer of the adaptation
        alpha += dt * b[ST_ALPHA_DOT]
        a_max = b[ST_ALPHA_MAX]
        b[ST_ALPHA] = a_max if alpha > a_max else alpha
    return tau


class SuperTwistingController(CompiledCourseController):
    """Adaptive-gain super-twisting course controller (3.71)-(3.74).

    Parameters
    ----------
    gains : StcGains
        ``StcGains.from_model(model, thrusters)`` gives Table 4.4 with derived bounds.
    buffer : ndarray, optional
        Float64 view of length ``ST_SIZE`` for gains and state (the control chain's shared
        buffer); a new array by default.

    Notes
    -----
    Output range: tau_6 in [-tau_6_max, tau_6_max] [N m], positive = turn to starboard.
    alpha and v_stc advance by forward Euler after the output is formed (thesis (4.6)).
    """

    __slots__ = ()
    _kernel = staticmethod(stc_step)

    def __init__(self, gains: StcGains, buffer: np.ndarray | None = None) -> None:
        self.gains = gains
        b = self._b = kernel_buffer("SuperTwistingController", ST_SIZE, buffer)
        b[ST_ALPHA_DOT] = gains.omega * math.sqrt(0.5 * gains.gamma)  # (3.74a)
        b[ST_ALPHA_M] = gains.alpha_m
        b[ST_ALPHA_MAX] = gains.alpha_max
        b[ST_EPS] = gains.eps
        b[ST_EPS2] = 4.0 * gains.eps * gains.eps  # (3.74b): text 4 eps^2, listing 2 eps^2
        b[ST_LAM1] = gains.lambda_1
        b[ST_LAM2] = gains.lambda_2
        b[ST_EPS_SAT] = gains.eps_sat
        b[ST_TAU_MAX] = gains.tau_6_max
        b[ST_DT_MAX] = gains.dt_max
        b[ST_ALPHA_0] = gains.alpha_0
        self.reset()

    @property
    def alpha(self) -> float:
        """Adaptive gain alpha [N m/(rad/s)^0.5]."""
        return float(self._b[ST_ALPHA])

    @property
    def v_stc(self) -> float:
        """Integral part of (3.72) [N m]."""
        return float(self._b[ST_V])

    @property
    def s(self) -> float:
        """The last sliding variable (3.71) [rad/s]."""
        return float(self._b[ST_S])

    def reset(self) -> None:
        """Return alpha to alpha_0 and clear v_stc and s."""
        b = self._b
        b[ST_ALPHA] = b[ST_ALPHA_0]
        b[ST_V] = 0.0
        b[ST_S] = 0.0
