"""When path following hands the berth leg to the docking manoeuvre.

The manoeuvre's APPROACH steers straight from where the boat is to the approach line's entry A
(``autopilot.docking.maneuver``), ``line_m`` before the berth B or closer where an obstacle
crosses the line (:func:`autopilot.docking.maneuver.clear_line_m`). Path following keeps the
berth leg until the boat is inside the docking radius and that straight way is clear, with the
clearance the avoidance's pruned segments keep.

Not until an avoidance detour is over, though: its rejoin point lies one waypoint spacing past
the obstacle, which on the berth leg of an obstacle 15-20 m before the berth is a metre or two
before B, past A. A boat that finished the detour there would begin docking inside the final
distance, metres beside the line, and abort. So the straight way to A is checked during a
detour too, as the replanner sees the obstacles (a moving one swept along its track for as long
as the boat needs to get past it, the fence's polygons), and the docking takes over as soon as
it is clear: ArduPilot Rover's DOCK mode likewise flies to its approach line from wherever the
boat is once the target is in sight, rather than through a point before the berth.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from autopilot.avoidance.clearance import PackedObstacles, segment_clear
from autopilot.avoidance.replanner import predicted_circles
from autopilot.docking.maneuver import Berth, clear_line_m


def line_entry(
    berth: Berth, line_m: float, circles: Sequence[Sequence[float]], margin_m: float
) -> tuple[float, float]:
    """The approach line's entry A (north, east) [m], local NED: ``line_m`` [m] before the
    berth, or closer where a circle (north_m, east_m, radius_m) [m] inflated by ``margin_m``
    [m] crosses the line."""
    clear_m, _ = clear_line_m(berth, line_m, circles, margin_m)
    return (
        berth.north_m - clear_m * math.cos(berth.heading_rad),
        berth.east_m - clear_m * math.sin(berth.heading_rad),
    )


def approach_clear(
    boat_ne: tuple[float, float],
    berth: Berth,
    line_m: float,
    obstacles: np.ndarray,
    speed_mps: float,
    plan_margin_m: float,
    check_margin_m: float,
    exclusion_polygons: Sequence[np.ndarray] = (),
    inclusion_polygons: Sequence[np.ndarray] = (),
) -> bool:
    """The straight way from the boat to the approach line's entry is clear.

    Parameters
    ----------
    boat_ne : (float, float)
        Boat position (north, east) [m], local NED.
    berth : Berth
        The berth.
    line_m : float
        DOCK_LINE_LEN [m]: the line's length before the berth where nothing crosses it.
    obstacles : ndarray, shape (k, 5)
        Known obstacles (north_m, east_m, radius_m, v_north_mps, v_east_mps) [m, m/s].
    speed_mps : float
        Cruise speed [m/s]: how long a moving obstacle's track is swept.
    plan_margin_m : float
        Clearance the approach line keeps from obstacle edges [m] (the replanner's plan
        margin: half width + safety).
    check_margin_m : float
        Clearance the straight way to the entry keeps from obstacle edges [m] (the
        replanner's check margin, that of its pruned segments).
    exclusion_polygons, inclusion_polygons : sequence of ndarray (m, 2)
        Fence polygons [m], local NED.
    """
    obstacles = np.asarray(obstacles, dtype=np.float64).reshape(-1, 5)
    entry = line_entry(berth, line_m, obstacles[:, :3], plan_margin_m)
    discs = predicted_circles(
        obstacles, boat_ne, speed_mps, plan_margin_m, (berth.north_m, berth.east_m)
    )
    packed = PackedObstacles.build(discs, exclusion_polygons, inclusion_polygons)
    here = (float(boat_ne[0]), float(boat_ne[1]))
    return bool(segment_clear(here, entry, packed, check_margin_m))
