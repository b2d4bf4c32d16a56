"""Set-based switching between path following and obstacle avoidance, thesis section 3.4.1
(Moe and Pettersen, the thesis' [17]), (3.37)-(3.40).

For an obstacle of safe radius R_o centred at p_o with velocity v_o, and the boat at p with
velocity v (north, east) [m, m/s]:

    sigma     = |p - p_o|                                                        (3.37)
    sigma_dot = (p - p_o) . (v - v_o) / sigma                                    (3.38)
    D         = [min(R_m, max(sigma, R_o)), inf)                                 (3.40)

The boat keeps following its path while sigma_dot lies in the tangent cone T_D(sigma) (3.39):
anything in the interior of D, [0, inf) on its lower edge. With sigma_min = min(R_m,
max(sigma, R_o)) that means: outside the mode-change radius (sigma > R_m) always; inside it
(R_o <= sigma <= R_m, where sigma sits on the edge sigma_min) only while sigma_dot >= 0; never
inside R_o (sigma is then outside D). Otherwise it must avoid.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from autopilot.kernel_math import hypot_jit, py_max, py_min


@njit(cache=True)
def _sigma_and_rate(
    dx: float, dy: float, v_north_mps: float, v_east_mps: float
) -> tuple[float, float]:
    """(3.37)-(3.38) of the boat's offset (dx, dy) [m] from the obstacle's centre and their
    relative velocity [m/s]."""
    sigma = hypot_jit(dx, dy)  # (3.37)
    if sigma == 0.0:
        return 0.0, 0.0
    return sigma, (dx * v_north_mps + dy * v_east_mps) / sigma  # (3.38)


@njit(cache=True)
def _in_cone(sigma: float, sigma_dot: float, r_o: float, r_m: float) -> bool:
    """(3.39)-(3.40) for valid arguments (see :func:`in_tangent_cone`)."""
    sigma_min = py_min(r_m, py_max(sigma, r_o))  # (3.40)
    if sigma < sigma_min:
        return False  # inside R_o: outside D
    if sigma > sigma_min:
        return True  # interior of D: T_D = R
    return sigma_dot >= 0.0  # on the lower edge: T_D = [0, inf) (3.39)


@njit(cache=True)
def mode_change_radius(r_o: float, rm_factor: float, margin_m: float, lookahead_m: float) -> float:
    """R_m [m] = max(rm_factor R_o, R_o + margin_m + lookahead_m) for an obstacle of radius
    R_o [m]: the thesis' 4 R_o, never so small that the boat is in the zone inflated by the
    margin [m] when it switches, a LOS lookahead [m] before it
    (``AvoidanceParameters.mode_change_radius_m``)."""
    return py_max(rm_factor * r_o, r_o + margin_m + lookahead_m)


@njit(cache=True)
def first_conflict(
    circles: np.ndarray,
    north_m: float,
    east_m: float,
    v_north_mps: float,
    v_east_mps: float,
    rm_factor: float,
    margin_m: float,
    lookahead_m: float,
) -> int:
    """The first obstacle whose relative motion leaves the tangent cone of its mode-change
    radius (:func:`mode_change_radius` of ``rm_factor``, ``margin_m``, ``lookahead_m``).

    Returns its row in ``circles`` (k, >= 6: north_m, east_m, radius_m, confidence,
    v_north_mps, v_east_mps, local NED) for the boat at (north_m, east_m) [m] moving at
    (v_north_mps, v_east_mps) [m/s]; -1 while following is safe; -2 - row for a row whose
    radii or sigma are not valid (see :func:`in_tangent_cone`).
    """
    for k in range(circles.shape[0]):
        r_o = circles[k, 2]
        sigma, rate = _sigma_and_rate(
            north_m - circles[k, 0],
            east_m - circles[k, 1],
            v_north_mps - circles[k, 4],
            v_east_mps - circles[k, 5],
        )
        r_m = mode_change_radius(r_o, rm_factor, margin_m, lookahead_m)
        if not (0.0 < r_o < r_m) or math.isnan(sigma) or math.isnan(rate):
            return -2 - k
        if not _in_cone(sigma, rate, r_o, r_m):
            return k
    return -1


def sigma_and_rate(
    boat_ne: tuple[float, float],
    velocity_ne: tuple[float, float],
    obstacle_ne: tuple[float, float],
    obstacle_velocity_ne: tuple[float, float] = (0.0, 0.0),
) -> tuple[float, float]:
    """(sigma [m], sigma_dot [m/s]) of (3.37)-(3.38) for the boat at ``boat_ne`` [m] moving
    at ``velocity_ne`` [m/s] and an obstacle centred at ``obstacle_ne`` [m] moving at
    ``obstacle_velocity_ne`` [m/s] (relative velocity), all (north, east) in local NED;
    sigma_dot = 0 on the centre itself."""
    sigma, rate = _sigma_and_rate(
        float(boat_ne[0] - obstacle_ne[0]),
        float(boat_ne[1] - obstacle_ne[1]),
        float(velocity_ne[0] - obstacle_velocity_ne[0]),
        float(velocity_ne[1] - obstacle_velocity_ne[1]),
    )
    return sigma, rate


def in_tangent_cone(sigma: float, sigma_dot: float, r_o: float, r_m: float) -> bool:
    """True when (sigma, sigma_dot) stays in the tangent cone of D (3.39)-(3.40): path
    following may continue. sigma, R_o, R_m [m] (R_m > R_o > 0), sigma_dot [m/s].

    Raises
    ------
    ValueError
        If not 0 < R_o < R_m or an argument is NaN.
    """
    if not (0.0 < r_o < r_m) or math.isnan(sigma) or math.isnan(sigma_dot):
        raise ValueError(
            f"expected 0 < R_o < R_m and finite sigma, sigma_dot; got R_o={r_o!r}, "
            f"R_m={r_m!r}, sigma={sigma!r}, sigma_dot={sigma_dot!r}"
        )
    return bool(_in_cone(float(sigma), float(sigma_dot), float(r_o), float(r_m)))
