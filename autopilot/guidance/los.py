"""Lookahead and integral line-of-sight (LOS / ILOS) path following, thesis section 3.3, (3.31).

The path is straight legs between local NED waypoints p_k = (x_k, y_k) (north, east) [m]. On the
leg from p_k to p_k+1:

    alpha_k = atan2(y_k+1 - y_k, x_k+1 - x_k)                                   (3.31b)
    e       = -(x - x_k) sin(alpha_k) + (y - y_k) cos(alpha_k)                  (3.31c)
    s       =  (x - x_k) cos(alpha_k) + (y - y_k) sin(alpha_k)   (along-track distance)
    chi_r   = alpha_k + atan(-e / Delta)                                        (3.31a)

e > 0 when the boat is to the right (starboard side) of the path, and chi_r then turns left.

Integral LOS (Børhaug, Pettersen and Fossen 2008; Fossen, Handbook of Marine Craft Hydrodynamics
and Motion Control, 2nd ed., (12.108)) removes the steady cross-track error of a crab angle
(current, drift):

    chi_r     = alpha_k + atan(-(e + sigma e_int) / Delta)
    e_int_dot = Delta e / (Delta^2 + (e + sigma e_int)^2)

whose denominator slows the integration when the correction is large (anti-windup by that form).
The integral is reset on every leg change and on set_path (its value belongs to one line).
Linearised about e = 0 at speed U the cross-track loop is s^2 + (U/Delta) s + U sigma/Delta^2,
critically damped for sigma = U/4; the default sigma = 0.25 is that value at the cruise speed
of 1 m/s (an 8 s double time constant with Delta = 4 m).

Waypoint switching: the listing switches when the boat is inside the acceptance radius R of
p_k+1 only, so a boat that misses the circle turns back and circles the waypoint. Here the leg
also ends when the boat crosses the normal plane through p_k+1 (s >= leg length). After the last
waypoint is reached or passed the follower reports it once and keeps the last leg's course
alpha_N-1 as chi_r (no cross-track correction beyond the end of the path).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from autopilot.angles import ssa_jit

_new_tuple = tuple.__new__  # builds a NamedTuple without its slower Python-level __new__

# Layout of the follower's float64 buffer: tuning, then the state (active leg k, final reached,
# ILOS integral). The legs are a separate (n_legs, 8) array of
# (x_k, y_k, x_k+1, y_k+1, cos alpha_k, sin alpha_k, alpha_k, length).
LOS_DELTA, LOS_R2, LOS_INTEGRAL, LOS_SIGMA, LOS_DT_MAX, LOS_K, LOS_FINAL, LOS_E_INT = range(8)
#: Length of the follower's buffer.
LOS_SIZE = 8

#: Legs shorter than this are rejected as degenerate [m].
MIN_LEG_LENGTH_M = 1e-3


class PathError(ValueError):
    """A path (waypoint list) or an LOS parameter is invalid."""


@dataclass(frozen=True)
class LosParameters:
    """Tuning of the LOS guidance.

    Parameters
    ----------
    lookahead_m : float
        Lookahead distance Delta [m], > 0 (thesis: 4 m, twice the boat length).
    acceptance_radius_m : float
        Waypoint acceptance radius R [m], > 0 (thesis: 4 m).
    integral : bool
        False: lookahead LOS (3.31); True: integral LOS (ILOS).
    sigma : float
        ILOS integral gain [-], > 0 (used only when ``integral``).
    dt_max : float
        Largest step the ILOS integral takes in one call [s], > 0.
    """

    lookahead_m: float = 4.0
    acceptance_radius_m: float = 4.0
    integral: bool = False
    sigma: float = 0.25
    dt_max: float = 0.1

    def __post_init__(self) -> None:
        for name, unit in (
            ("lookahead_m", "[m]"),
            ("acceptance_radius_m", "[m]"),
            ("sigma", "[-]"),
            ("dt_max", "[s]"),
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise PathError(
                    f"LosParameters.{name} must be finite and > 0 {unit}, got {value!r}"
                )


class LosOutput(NamedTuple):
    """One LOS update.

    Attributes
    ----------
    chi_r : float
        Course reference [rad], NED, in (-pi, pi].
    e : float
        Cross-track error [m], positive to starboard of the active leg.
    along_track_m : float
        Along-track distance from the leg's start waypoint [m] (negative before it).
    distance_to_waypoint_m : float
        Distance to the active (target) waypoint [m].
    distance_to_final_m : float
        Distance to the final waypoint [m] (for the docking speed profile).
    leg_index : int
        k of the active leg p_k -> p_k+1 (0-based, in [0, len(waypoints) - 2]).
    reached : tuple of int
        Indices of the waypoints reached or passed during this update (usually empty).
    final_reached : bool
        True from the update in which the final waypoint was reached on.
    """

    chi_r: float
    e: float
    along_track_m: float
    distance_to_waypoint_m: float
    distance_to_final_m: float
    leg_index: int
    reached: tuple[int, ...]
    final_reached: bool


_NO_EVENTS: tuple[int, ...] = ()


@njit(cache=True)
def los_step(
    b: np.ndarray, legs: np.ndarray, north_m: float, east_m: float, dt: float
) -> tuple[float, float, float, float, float, int, bool]:
    """Advance the follower (buffer ``b``, layout ``LOS_*``) with a finite position [m] and
    dt >= 0 [s]; (chi_r, e, along, distance to waypoint, distance to final, k, final_reached).

    The waypoints reached in this call are those from the old k + 1 to the new k, plus the
    final one if final_reached became true (LosGuidance.update lists them).
    """
    last = legs.shape[0] - 1
    k = int(b[LOS_K])
    final = b[LOS_FINAL] != 0.0
    R2 = b[LOS_R2]
    while True:
        x0 = legs[k, 0]
        y0 = legs[k, 1]
        c = legs[k, 4]
        s_ = legs[k, 5]
        alpha = legs[k, 6]
        dx = north_m - x0
        dy = east_m - y0
        along = dx * c + dy * s_
        e = -dx * s_ + dy * c  # (3.31c)
        wx = north_m - legs[k, 2]
        wy = east_m - legs[k, 3]
        d2 = wx * wx + wy * wy
        if final or not (d2 <= R2 or along >= legs[k, 7]):
            break
        # waypoint k+1 reached (inside R) or passed (across its normal plane)
        if k == last:
            final = True
            break
        k += 1
        b[LOS_E_INT] = 0.0  # the integral belongs to one line
    b[LOS_K] = k
    b[LOS_FINAL] = 1.0 if final else 0.0
    delta = b[LOS_DELTA]
    if final:
        chi_r = alpha
    elif b[LOS_INTEGRAL] != 0.0:
        e_int = b[LOS_E_INT]
        e_eff = e + b[LOS_SIGMA] * e_int
        chi_r = ssa_jit(alpha + math.atan(-e_eff / delta))
        if dt > b[LOS_DT_MAX]:
            dt = b[LOS_DT_MAX]
        b[LOS_E_INT] = e_int + dt * delta * e / (delta * delta + e_eff * e_eff)
    else:
        chi_r = ssa_jit(alpha + math.atan(-e / delta))  # (3.31a)
    d_final = math.hypot(north_m - legs[last, 2], east_m - legs[last, 3])
    return chi_r, e, along, math.sqrt(d2), d_final, k, final


class LosGuidance:
    """Path follower over local NED waypoints with LOS or ILOS steering.

    Parameters
    ----------
    waypoints : sequence of (north_m, east_m)
        At least two finite points [m], local NED; consecutive points at least
        MIN_LEG_LENGTH_M apart.
    params : LosParameters, optional
        Tuning; defaults to the thesis' values (Delta = R = 4 m, plain LOS).
    active_index : int, keyword-only, default 1
        Index of the waypoint steered to first (the active leg is active_index - 1 -> active_index).

    Raises
    ------
    PathError
        On fewer than two waypoints, a non-finite coordinate, a degenerate (zero-length) leg or
        an active_index outside [1, len(waypoints) - 1].
    """

    __slots__ = ("_b", "_final_reached", "_k", "_legs", "_waypoints", "params")

    def __init__(
        self,
        waypoints: Sequence[Sequence[float]],
        params: LosParameters | None = None,
        *,
        active_index: int = 1,
    ) -> None:
        self.params = p = params if params is not None else LosParameters()
        b = self._b = np.zeros(LOS_SIZE)
        b[LOS_DELTA] = p.lookahead_m
        b[LOS_R2] = p.acceptance_radius_m**2
        b[LOS_INTEGRAL] = 1.0 if p.integral else 0.0
        b[LOS_SIGMA] = p.sigma
        b[LOS_DT_MAX] = p.dt_max
        self._waypoints: tuple[tuple[float, float], ...] = ()
        self._legs = np.zeros((0, 8))
        # Python-side copies of the buffer's k and final flag, to list reached waypoints
        self._k = 0
        self._final_reached = False
        self.set_path(waypoints, active_index)

    @property
    def e_int(self) -> float:
        """ILOS integral state e_int [m]; 0 for plain LOS, reset on every leg change."""
        return float(self._b[LOS_E_INT])

    @property
    def waypoints(self) -> tuple[tuple[float, float], ...]:
        """The current path, ((north_m, east_m), ...)."""
        return self._waypoints

    @property
    def kernel_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(buffer, legs): the arrays :func:`los_step` advances, for a caller that compiles
        guidance into a larger step (``autopilot.vehicle.path_following``); after such a step
        :meth:`output` turns its result into a LosOutput."""
        return self._b, self._legs

    @property
    def active_index(self) -> int:
        """Index of the waypoint currently steered to."""
        return self._k + 1

    @property
    def final_reached(self) -> bool:
        """True once the final waypoint has been reached or passed."""
        return self._final_reached

    def set_path(self, waypoints: Sequence[Sequence[float]], active_index: int = 1) -> None:
        """Replace the path (new mission, or a replanned one with inserted waypoints).

        The new path is validated completely before anything changes; on error the old path stays.
        The ILOS integral and the final-reached flag are reset.

        Parameters
        ----------
        waypoints : sequence of (north_m, east_m)
            See the class docstring.
        active_index : int, default 1
            Waypoint to steer to, in [1, len(waypoints) - 1].

        Raises
        ------
        PathError
            See the class docstring.
        """
        points = []
        for i, p in enumerate(waypoints):
            if len(p) != 2:
                raise PathError(f"waypoint {i} must be (north_m, east_m), got {p!r}")
            x, y = float(p[0]), float(p[1])
            if not (math.isfinite(x) and math.isfinite(y)):
                raise PathError(f"waypoint {i} must be finite, got ({x!r}, {y!r})")
            points.append((x, y))
        if len(points) < 2:
            raise PathError(f"a path needs at least 2 waypoints, got {len(points)}")
        if isinstance(active_index, bool) or not isinstance(active_index, int):
            raise PathError(f"active_index must be an int, got {active_index!r}")
        if not 1 <= active_index <= len(points) - 1:
            raise PathError(f"active_index must be in [1, {len(points) - 1}], got {active_index}")
        legs = []
        for k in range(len(points) - 1):
            (x0, y0), (x1, y1) = points[k], points[k + 1]
            length = math.hypot(x1 - x0, y1 - y0)
            if length < MIN_LEG_LENGTH_M:
                raise PathError(
                    f"leg {k} (waypoints {k} -> {k + 1}) has length {length!r} m, expected "
                    f">= {MIN_LEG_LENGTH_M} m (repeated waypoint)"
                )
            alpha = math.atan2(y1 - y0, x1 - x0)  # (3.31b)
            legs.append((x0, y0, x1, y1, math.cos(alpha), math.sin(alpha), alpha, length))
        self._waypoints = tuple(points)
        self._legs = np.array(legs, dtype=np.float64)
        self._k = active_index - 1
        self._final_reached = False
        b = self._b
        b[LOS_K] = self._k
        b[LOS_FINAL] = 0.0
        b[LOS_E_INT] = 0.0

    def update(self, north_m: float, east_m: float, dt: float) -> LosOutput:
        """Advance the follower with a new position and return the course reference.

        Parameters
        ----------
        north_m, east_m : float
            Boat position [m], local NED (same origin as the waypoints).
        dt : float
            Time since the last update [s], >= 0, clamped to dt_max (used by ILOS only).

        Returns
        -------
        LosOutput

        Raises
        ------
        PathError
            If the position is not finite or dt is negative or NaN.
        """
        if north_m - north_m != 0.0 or east_m - east_m != 0.0:
            raise PathError(
                f"LosGuidance.update: position must be finite, got ({north_m!r}, {east_m!r})"
            )
        if not dt >= 0.0:
            raise PathError(f"LosGuidance.update: dt must be >= 0 [s], got {dt!r}")
        return self.output(los_step(self._b, self._legs, float(north_m), float(east_m), float(dt)))

    def output(self, raw: tuple[float, float, float, float, float, int, bool]) -> LosOutput:
        """The LosOutput of a :func:`los_step` result on this follower's arrays, listing the
        waypoints reached since the previous output."""
        k = raw[5]
        final = raw[6]
        reached = _NO_EVENTS
        if k != self._k or final != self._final_reached:
            reached = tuple(range(self._k + 1, k + 1))
            if final and not self._final_reached:
                reached = (*reached, k + 1)
            self._k = k
            self._final_reached = final
        return _new_tuple(LosOutput, (*raw[:6], reached, final))
