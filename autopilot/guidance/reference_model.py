"""Third-order reference models with rate and acceleration limits, thesis 3.10, (3.75)-(3.78).

A first-order low-pass filter in cascade with a mass-damper-spring (3.75),

    x_d / x_r (s) = omega_n^3 / ((s + omega_n)(s^2 + 2 zeta omega_n s + omega_n^2)),

in the state-space form of (3.76)/(3.77) with state (x_d, r_d, a_d):

    x_d_dot = r_d,   r_d_dot = a_d,
    a_d_dot = -(2 zeta + 1) omega_n a_d - (2 zeta + 1) omega_n^2 r_d
              + omega_n^3 (x_r - x_d)                                                 (3.77c)

and |r_d| <= r_max, |a_d| <= a_max (3.78).

Differences from the listing (Appendix C, ``referencemodel``), each for a reason:
- The limits are applied to the states, not only to the outputs. The listing integrates r_d and
  a_d unbounded and saturates what it passes on, so the hidden states wind up: with omega_n =
  1.94 and the listing's limits a 0 -> 90 deg step overshoots by 90 rad. While r_d sits on its
  limit and a_d pushes further, a_d is set to 0, so x_d_ddot is the true derivative of x_d_dot
  (the controllers use it as feed-forward).
- For course (``wrap=True``) the input error chi_r - chi_d is wrapped with ssa and chi_d is kept
  in (-pi, pi]; the listing does neither and turns the long way round near +-180 deg.

Discretisation: forward Euler at the control period, as the thesis (4.6). Exact (zero-order-hold)
discretisation does not apply to the saturated, nonlinear model and RK4 costs four evaluations;
at 50 Hz omega_n h <= 0.036, and the 98 % time of the course step below differs from a 1 ms
Euler reference by 0.8 % (5.14 s against 5.18 s).

Default tuning and what it gives (h = 0.02 s; "takes" = the time until x_d first reaches 98 % of
the step, overshoot < 0.02 %):
- course: omega_n = 1.3 rad/s, zeta = 0.9, r_max = 1 rad/s, a_max = 0.5 rad/s^2 (the listing's
  values). 0 -> 90 deg takes 5.14 s (95 % at 4.44 s), peak rate 0.58 rad/s, which reproduces
  the text's "5 seconds from 0 to 90 deg" (section 4.6). Table 4.5's values (omega_n 1.94,
  1 deg/s, 0.9 deg/s^2) take 89 s with the degree units and 3.6 s read as radians, so neither
  reproduces the statement.
- surge: omega_n = 1.8 rad/s, zeta = 1, r_max = 1 m/s^2, a_max = 0.5 m/s^3 (Table 4.5 and the
  listing; the table's "m/s" for r_max is the unit of the speed, the rate is in m/s^2).
  1 -> 2 m/s takes 4.30 s (99 % at 4.80 s), matching "5 seconds" of Fig. 4.6.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from autopilot.angles import ssa, ssa_jit
from autopilot.control.design import kernel_buffer

_PI = math.pi
_new_tuple = tuple.__new__  # builds a NamedTuple without its slower Python-level __new__

# Layout of a model's float64 buffer: gains and limits, then the state (x_d, x_d_dot, x_d_ddot).
# The control chain (autopilot.control.control_loop) keeps every block of one step in one
# buffer and steps them in one compiled call; a model on its own gets a buffer of its own.
RM_K1, RM_K2, RM_A3, RM_R_MAX, RM_A_MAX, RM_DT_MAX, RM_WRAP, RM_X, RM_R, RM_A = range(10)
#: Length of a reference model's buffer.
RM_SIZE = 10


class ReferenceModelError(ValueError):
    """Invalid reference-model parameter or input."""


@dataclass(frozen=True)
class ReferenceModelParameters:
    """Tuning of one third-order reference model (3.75)-(3.78).

    Parameters
    ----------
    omega_n : float
        Natural frequency [rad/s], > 0.
    zeta : float
        Relative damping ratio [-], > 0.
    rate_max : float
        Limit of x_d_dot [unit/s], > 0 (course: rad/s, surge: m/s^2).
    accel_max : float
        Limit of x_d_ddot [unit/s^2], > 0 (course: rad/s^2, surge: m/s^3).
    dt_max : float
        Largest step integrated in one call [s], > 0; longer steps are clamped.
    """

    omega_n: float = 1.3
    zeta: float = 0.9
    rate_max: float = 1.0
    accel_max: float = 0.5
    dt_max: float = 0.1

    def __post_init__(self) -> None:
        for name in ("omega_n", "zeta", "rate_max", "accel_max", "dt_max"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise ReferenceModelError(
                    f"ReferenceModelParameters.{name} must be finite and > 0, got {value!r}"
                )

    @classmethod
    def course(cls) -> ReferenceModelParameters:
        """Course defaults: omega_n 1.3 rad/s, zeta 0.9, 1 rad/s, 0.5 rad/s^2 (see module doc)."""
        return cls(omega_n=1.3, zeta=0.9, rate_max=1.0, accel_max=0.5)

    @classmethod
    def surge(cls) -> ReferenceModelParameters:
        """Surge defaults: omega_n 1.8 rad/s, zeta 1, 1 m/s^2, 0.5 m/s^3 (Table 4.5)."""
        return cls(omega_n=1.8, zeta=1.0, rate_max=1.0, accel_max=0.5)


class ReferenceOutput(NamedTuple):
    """Desired value and its first two derivatives.

    Attributes
    ----------
    x_d : float
        Desired value [unit] (course: rad in (-pi, pi]; surge: m/s).
    x_d_dot : float
        Its rate [unit/s], |x_d_dot| <= rate_max.
    x_d_ddot : float
        Its acceleration [unit/s^2], |x_d_ddot| <= accel_max.
    """

    x_d: float
    x_d_dot: float
    x_d_ddot: float


@njit(cache=True)
def reference_step(b: np.ndarray, x_r: float, dt: float) -> tuple[float, float, float]:
    """Return the desired state, then advance buffer ``b`` (layout ``RM_*``) by dt towards x_r.

    Inputs are checked by the caller (x_r finite, dt >= 0); dt is clamped to dt_max here.
    """
    if dt > b[RM_DT_MAX]:
        dt = b[RM_DT_MAX]
    x = b[RM_X]
    r = b[RM_R]
    a = b[RM_A]
    out = (x, r, a)
    e = x_r - x
    wrap = b[RM_WRAP] != 0.0
    if wrap and (e > _PI or e <= -_PI):
        e = ssa_jit(e)
    a_dot = -b[RM_K1] * a - b[RM_K2] * r + b[RM_A3] * e  # (3.77c)
    x += dt * r  # (3.77a), forward Euler (4.6)
    r += dt * a  # (3.77b)
    a += dt * a_dot
    r_max = b[RM_R_MAX]
    a_max = b[RM_A_MAX]
    a = a_max if a > a_max else (-a_max if a < -a_max else a)  # (3.78) on the state
    if r >= r_max:
        r = r_max
        if a > 0.0:
            a = 0.0  # the rate is pinned: x_d_ddot must be its true derivative
    elif r <= -r_max:
        r = -r_max
        if a < 0.0:
            a = 0.0
    b[RM_X] = ssa_jit(x) if wrap and (x > _PI or x <= -_PI) else x
    b[RM_R] = r
    b[RM_A] = a
    return out


class ThirdOrderReferenceModel:
    """Rate- and acceleration-limited third-order reference model (3.76)/(3.77).

    Parameters
    ----------
    params : ReferenceModelParameters
        ``ReferenceModelParameters.course()`` or ``.surge()`` for the thesis' tuning.
    wrap : bool, keyword-only, default False
        True for angles (course): the error x_r - x_d is wrapped and x_d kept in (-pi, pi].
    x0 : float, keyword-only, default 0.0
        Initial desired value [unit].
    buffer : ndarray, keyword-only, optional
        A float64 view of length ``RM_SIZE`` to keep gains and state in (the control chain's
        shared buffer); a new array by default.
    """

    __slots__ = ("_b", "params", "wrap")

    def __init__(
        self,
        params: ReferenceModelParameters,
        *,
        wrap: bool = False,
        x0: float = 0.0,
        buffer: np.ndarray | None = None,
    ) -> None:
        self.params = params
        self.wrap = wrap
        b = kernel_buffer("ThirdOrderReferenceModel", RM_SIZE, buffer)
        b[RM_K1] = (2.0 * params.zeta + 1.0) * params.omega_n
        b[RM_K2] = (2.0 * params.zeta + 1.0) * params.omega_n**2
        b[RM_A3] = params.omega_n**3
        b[RM_R_MAX] = params.rate_max
        b[RM_A_MAX] = params.accel_max
        b[RM_DT_MAX] = params.dt_max
        b[RM_WRAP] = 1.0 if wrap else 0.0
        self._b = b
        self.reset(x0)

    def reset(self, x_d: float, x_d_dot: float = 0.0, x_d_ddot: float = 0.0) -> None:
        """Restart from a given state (e.g. the measured course and yaw rate on mode change).

        Parameters
        ----------
        x_d : float
            Desired value [unit]; wrapped for angle models.
        x_d_dot, x_d_ddot : float
            Rate and acceleration [unit/s, unit/s^2]; clipped to the limits.

        Raises
        ------
        ReferenceModelError
            If any value is not finite.
        """
        if not (math.isfinite(x_d) and math.isfinite(x_d_dot) and math.isfinite(x_d_ddot)):
            raise ReferenceModelError(
                f"ThirdOrderReferenceModel.reset: state must be finite, got "
                f"x_d={x_d!r}, x_d_dot={x_d_dot!r}, x_d_ddot={x_d_ddot!r}"
            )
        p = self.params
        b = self._b
        b[RM_X] = ssa(x_d) if self.wrap else float(x_d)
        b[RM_R] = max(-p.rate_max, min(p.rate_max, float(x_d_dot)))
        b[RM_A] = max(-p.accel_max, min(p.accel_max, float(x_d_ddot)))

    @property
    def state(self) -> ReferenceOutput:
        """Current (x_d, x_d_dot, x_d_ddot) without stepping."""
        b = self._b
        return ReferenceOutput(float(b[RM_X]), float(b[RM_R]), float(b[RM_A]))

    def step(self, x_r: float, dt: float) -> ReferenceOutput:
        """Return the current desired state, then advance it by dt towards x_r.

        Parameters
        ----------
        x_r : float
            Reference from guidance [unit] (course chi_r [rad], any value if wrapping; surge
            u_r [m/s]).
        dt : float
            Step [s], >= 0, clamped to dt_max.

        Returns
        -------
        ReferenceOutput
            (x_d, x_d_dot, x_d_ddot) at the start of the step, the values the controller uses
            this period (the listing's order: outputs first, Euler update at the end of the loop).

        Raises
        ------
        ReferenceModelError
            If x_r is not finite or dt is negative or NaN (the state is left unchanged).
        """
        if not dt >= 0.0:
            raise ReferenceModelError(
                f"ThirdOrderReferenceModel.step: dt must be >= 0 [s], got {dt!r}"
            )
        if x_r - x_r != 0.0:
            raise ReferenceModelError(
                f"ThirdOrderReferenceModel.step: x_r must be finite, got {x_r!r}"
            )
        return _new_tuple(ReferenceOutput, reference_step(self._b, float(x_r), float(dt)))
