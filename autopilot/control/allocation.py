"""Control allocation for the Otter's two fixed aft propellers, thesis section 3.2.5, (3.23)-(3.30).

Forward model (3.26), with l_1 = -y_pont (left / port propeller) and l_2 = +y_pont (right):

    tau_1 = T_1 + T_2,     tau_6 = -l_1 T_1 - l_2 T_2 = y_pont (T_1 - T_2),
    T_i   = k_i n_i |n_i|, k_i = k_pos if n_i > 0 else k_neg                        (3.27b)

so forward thrust on the left propeller yaws the boat to starboard (positive NED yaw), the sign
the plant uses. Solving (3.28)-(3.29), as the listing's calc_thrust:

    T_2 = (tau_6 + l_1 tau_1) / (l_1 - l_2),  T_1 = tau_1 - T_2,  n_i = sign(T_i) sqrt(|T_i| / k_i)

Saturation (3.30): n_min <= n_i <= n_max, i.e. T_lo = -k_neg n_min^2 <= T_i <= T_hi = k_pos n_max^2.
The listing clips each n_i on its own, which can cancel or reverse the yaw moment when the
surge demand is large (a turn at full speed). Here yaw authority comes first:
  1. the differential thrust D = T_1 - T_2 = tau_6 / y_pont is clipped to +-(T_hi - T_lo)
     (the most either propeller pair can give, about +-73.6 N m of yaw moment);
  2. the common-mode thrust C = tau_1 = T_1 + T_2 is then clipped to [2 T_lo + |D|, 2 T_hi - |D|],
     the range in which both propellers stay inside their limits with D met exactly.
So the requested tau_6 is delivered whenever |tau_6| <= y_pont (T_hi - T_lo), at the cost of
tau_1 (which may also rise: a strong turn needs positive common-mode thrust because reverse
thrust is weaker); otherwise the yaw moment keeps its sign at the largest magnitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from autopilot.control.design import (
    DesignError,
    HullModel,
    PropellerModel,
    kernel_buffer,
    require_positive,
)

_new_tuple = tuple.__new__  # builds a NamedTuple without its slower Python-level __new__

# Layout of the allocation's float64 buffer (parameters only: the allocation has no state).
AL_K_POS, AL_K_NEG, AL_N_MAX, AL_N_MIN, AL_Y, AL_T_HI, AL_T_LO, AL_D_MAX = range(8)
#: Length of the allocation's buffer.
AL_SIZE = 8


class AllocationInputError(ValueError):
    """A force, moment or shaft speed given to the allocation is not finite."""


@dataclass(frozen=True)
class AllocationParameters:
    """Propeller coefficients, limits and geometry.

    Parameters
    ----------
    k_pos : float
        Thrust coefficient for n > 0 [N s^2/rad^2], > 0 (0.02216 / 2).
    k_neg : float
        Thrust coefficient for n < 0 [N s^2/rad^2], > 0 (0.01289 / 2).
    n_max : float
        Largest shaft speed [rad/s], > 0 ((3.30a): sqrt(0.5 * 24.4 g / k_pos) = 103.9).
    n_min : float
        Most negative shaft speed [rad/s], < 0 ((3.30b): -sqrt(0.5 * 13.6 g / k_neg) = -101.7).
    y_pont_m : float
        Lateral offset of each propeller from the centre line [m], > 0 (0.395).
    """

    k_pos: float = 0.02216 / 2.0
    k_neg: float = 0.01289 / 2.0
    n_max: float = 103.9295
    n_min: float = -101.7427
    y_pont_m: float = 0.395

    def __post_init__(self) -> None:
        require_positive("AllocationParameters", "k_pos", self.k_pos, "[N s^2/rad^2]")
        require_positive("AllocationParameters", "k_neg", self.k_neg, "[N s^2/rad^2]")
        require_positive("AllocationParameters", "n_max", self.n_max, "[rad/s]")
        require_positive("AllocationParameters", "y_pont_m", self.y_pont_m, "[m]")
        if not (math.isfinite(self.n_min) and self.n_min < 0.0):
            raise DesignError(
                f"AllocationParameters.n_min must be finite and < 0 [rad/s], got {self.n_min!r}"
            )

    @classmethod
    def from_model(cls, model: HullModel, thrusters: PropellerModel) -> AllocationParameters:
        """From the design models of the hull (y_pont) and of the propellers."""
        return cls(
            k_pos=thrusters.k_pos,
            k_neg=thrusters.k_neg,
            n_max=thrusters.n_max,
            n_min=thrusters.n_min,
            y_pont_m=model.y_pont,
        )


class ShaftSpeeds(NamedTuple):
    """Allocation result.

    Attributes
    ----------
    n1 : float
        Left (port) propeller shaft speed [rad/s] in [n_min, n_max], positive = forward thrust.
    n2 : float
        Right (starboard) propeller shaft speed [rad/s] in [n_min, n_max].
    saturated : bool
        True if the request was outside the propellers' limits and was reduced.
    """

    n1: float
    n2: float
    saturated: bool


@njit(cache=True)
def allocate_yaw_first(b: np.ndarray, tau_1: float, tau_6: float) -> tuple[float, float, bool]:
    """(n1, n2, saturated) [rad/s] for a finite (tau_1 [N], tau_6 [N m]), yaw first (module
    doc), with the parameters in buffer ``b`` (layout ``AL_*``)."""
    diff = tau_6 / b[AL_Y]  # D = T_1 - T_2, from (3.26)
    common = tau_1  # C = T_1 + T_2
    saturated = False
    diff_max = b[AL_D_MAX]
    if diff > diff_max:
        diff = diff_max
        saturated = True
    elif diff < -diff_max:
        diff = -diff_max
        saturated = True
    abs_diff = diff if diff >= 0.0 else -diff
    common_lo = 2.0 * b[AL_T_LO] + abs_diff
    common_hi = 2.0 * b[AL_T_HI] - abs_diff
    if common > common_hi:
        common = common_hi
        saturated = True
    elif common < common_lo:
        common = common_lo
        saturated = True
    T_1 = 0.5 * (common + diff)  # (3.29): T_1 = tau_1 - T_2
    T_2 = 0.5 * (common - diff)  # (3.29): T_2 = (tau_6 + l_1 tau_1) / (l_1 - l_2)
    n_max = b[AL_N_MAX]
    n_min = b[AL_N_MIN]
    if T_1 > 0.0:
        n1 = math.sqrt(T_1 / b[AL_K_POS])
        n1 = n_max if n1 > n_max else n1  # rounding guard only
    else:
        n1 = -math.sqrt(-T_1 / b[AL_K_NEG])
        n1 = n_min if n1 < n_min else n1
    if T_2 > 0.0:
        n2 = math.sqrt(T_2 / b[AL_K_POS])
        n2 = n_max if n2 > n_max else n2
    else:
        n2 = -math.sqrt(-T_2 / b[AL_K_NEG])
        n2 = n_min if n2 < n_min else n2
    return n1, n2, saturated


class ControlAllocation:
    """tau = (tau_1, tau_6) -> propeller shaft speeds (n1, n2), and back (3.26)-(3.30).

    Parameters
    ----------
    params : AllocationParameters
        ``AllocationParameters.from_model(model, thrusters)``.
    buffer : ndarray, optional
        Float64 view of length ``AL_SIZE`` for the parameters (the control chain's shared
        buffer); a new array by default.
    """

    __slots__ = ("_b", "params")

    def __init__(self, params: AllocationParameters, buffer: np.ndarray | None = None) -> None:
        self.params = params
        b = self._b = kernel_buffer("ControlAllocation", AL_SIZE, buffer)
        b[AL_K_POS] = params.k_pos
        b[AL_K_NEG] = params.k_neg
        b[AL_N_MAX] = params.n_max
        b[AL_N_MIN] = params.n_min
        b[AL_Y] = params.y_pont_m
        b[AL_T_HI] = params.k_pos * params.n_max**2  # (3.30a)
        b[AL_T_LO] = -params.k_neg * params.n_min**2  # (3.30b)
        b[AL_D_MAX] = b[AL_T_HI] - b[AL_T_LO]

    @property
    def tau_6_max(self) -> float:
        """Largest deliverable yaw moment magnitude [N m]."""
        return float(self._b[AL_Y] * self._b[AL_D_MAX])

    def allocate(self, tau_1: float, tau_6: float) -> ShaftSpeeds:
        """Shaft speeds for a surge force and yaw moment, yaw first under saturation.

        Parameters
        ----------
        tau_1 : float
            Surge force [N], body x, positive forward.
        tau_6 : float
            Yaw moment [N m], body z (down), positive = yaw to starboard.

        Returns
        -------
        ShaftSpeeds
            (n1, n2, saturated), n in [n_min, n_max] [rad/s].

        Raises
        ------
        AllocationInputError
            If tau_1 or tau_6 is NaN or infinite.
        """
        if tau_1 - tau_1 != 0.0 or tau_6 - tau_6 != 0.0:
            raise AllocationInputError(
                f"ControlAllocation.allocate: tau_1 and tau_6 must be finite, "
                f"got tau_1={tau_1!r}, tau_6={tau_6!r}"
            )
        return _new_tuple(ShaftSpeeds, allocate_yaw_first(self._b, float(tau_1), float(tau_6)))

    def thrust(self, n: float) -> float:
        """Thrust T = k n |n| (3.24), (3.27b) [N] of one propeller at shaft speed n [rad/s]."""
        p = self.params
        if n > 0.0:
            return p.k_pos * n * n
        return -p.k_neg * n * n

    def forces(self, n1: float, n2: float) -> tuple[float, float]:
        """(tau_1 [N], tau_6 [N m]) produced by shaft speeds n1 (left), n2 (right) [rad/s] (3.26).

        Raises
        ------
        AllocationInputError
            If n1 or n2 is not finite.
        """
        if n1 - n1 != 0.0 or n2 - n2 != 0.0:
            raise AllocationInputError(
                f"ControlAllocation.forces: n1 and n2 must be finite, got n1={n1!r}, n2={n2!r}"
            )
        T_1 = self.thrust(n1)
        T_2 = self.thrust(n2)
        return T_1 + T_2, self.params.y_pont_m * (T_1 - T_2)
