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
    v_north_mps, v_east_mps = velocity_ne
    obstacle_v_north_mps, obstacle_v_east_mps = obstacle_velocity_ne
    dx = boat_ne[0] - obstacle_ne[0]
    dy = boat_ne[1] - obstacle_ne[1]
    sigma = math.hypot(dx, dy)  # (3.37)
    if sigma == 0.0:
        return 0.0, 0.0
    rate = (
        dx * (v_north_mps - obstacle_v_north_mps) + dy * (v_east_mps - obstacle_v_east_mps)
    ) / sigma
    return sigma, rate  # (3.38)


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
    sigma_min = min(r_m, max(sigma, r_o))  # (3.40)
    if sigma < sigma_min:
        return False  # inside R_o: outside D
    if sigma > sigma_min:
        return True  # interior of D: T_D = R
    return sigma_dot >= 0.0  # on the lower edge: T_D = [0, inf) (3.39)
