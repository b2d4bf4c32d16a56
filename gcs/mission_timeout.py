"""The default time limit of a mission, from the mission itself.

One fixed limit fits no mission: too short for a long one in a current against the boat, too
long to notice that a short one went wrong. The limit here is the calm-water time of the
mission's path at the autopilot's speeds, doubled, plus a start allowance::

    T = 2 (L_cruise / WP_SPEED + T_dock) + 60 s
    T_dock = (d_1 / DOCK_SPEED) + (DOCK_RADIUS / WP_SPEED) ln(DOCK_RADIUS / d_1),
    d_1 = DOCK_RADIUS DOCK_SPEED / WP_SPEED

- L: the path from the boat's start (the scenario's initial position; for ``otter-gcs run``,
  the first waypoint) through every target of the mission (``gcs.summary.mission_targets_ne``);
  L_cruise its part before the docking phase;
- T_dock: the last DOCK_RADIUS metres to a berth (NAV_LAND) at the surge ramp of
  ``autopilot.guidance.speed_profile`` (linear in distance from WP_SPEED down to DOCK_SPEED,
  reached at d_1, then DOCK_SPEED); a mission without a berth cruises to its end;
- the factor 2: a current against the boat at half its cruise speed all the way (ground speed
  halved; the thesis' currents reach 0.5 m/s at 1 m/s cruise);
- 60 s: arming to moving, and the turns.

WP_SPEED, DOCK_SPEED and DOCK_RADIUS are the autopilot's parameter defaults unless the run sets
them. The thesis mission (183 m, a berth): T = 2 (158 + 65) + 60 = 508 s.
"""

from __future__ import annotations

import itertools
import math
import types
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

from pymavlink.dialects.v20.common import MAV_CMD_NAV_LAND

from autopilot.vehicle.mission_items import MissionItem, split_home

if TYPE_CHECKING:  # the plant's scenario (and its compiled kernels) only where one is given
    from plant.scenario import Scenario

#: Calm-water time is multiplied by this: a current against the boat at half its speed.
CURRENT_MARGIN = 2.0
#: Added to every limit [s]: arming to moving, and the turns.
START_ALLOWANCE_S = 60.0
#: What ``--help`` says of the default.
TIMEOUT_HELP = (
    "default from the mission: 2 x (path length / WP_SPEED + the last DOCK_RADIUS to a berth "
    "at the speed ramp down to DOCK_SPEED) + 60 s, as if a current of half the cruise speed "
    "were against the boat all the way"
)
_SPEED_PARAMETERS = ("WP_SPEED", "DOCK_SPEED", "DOCK_RADIUS")


def calm_water_time_s(
    path_m: float, *, berth: bool, cruise_mps: float, dock_mps: float, dock_radius_m: float
) -> float:
    """Time to sail ``path_m`` [m] in calm water [s]: at cruise speed, and, toward a berth,
    the docking ramp over its last ``dock_radius_m`` (see the module docstring).

    Raises
    ------
    ValueError
        A speed or radius that is not > 0, a dock speed above the cruise speed, a negative path.
    """
    for name, value in (("cruise_mps", cruise_mps), ("dock_mps", dock_mps),
                        ("dock_radius_m", dock_radius_m)):  # fmt: skip
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"calm_water_time_s: {name} must be > 0, got {value!r}")
    if not (math.isfinite(path_m) and path_m >= 0.0):
        raise ValueError(f"calm_water_time_s: path_m must be >= 0 m, got {path_m!r}")
    if not berth:
        return path_m / cruise_mps
    if dock_mps > cruise_mps:
        raise ValueError(
            f"calm_water_time_s: dock_mps must be <= cruise_mps={cruise_mps!r}, got {dock_mps!r}"
        )
    d_1 = dock_radius_m * dock_mps / cruise_mps  # where the ramp reaches the docking speed
    t = min(path_m, d_1) / dock_mps
    if path_m > d_1:
        t += dock_radius_m / cruise_mps * math.log(min(path_m, dock_radius_m) / d_1)
    if path_m > dock_radius_m:
        t += (path_m - dock_radius_m) / cruise_mps
    return t


def mission_timeout_s(
    items: Sequence[MissionItem],
    parameters: Mapping[str, float] | None = None,
    *,
    scenario: Scenario | None = None,
) -> float:
    """The default mission time limit [s of simulated time from arming], whole seconds.

    Parameters
    ----------
    items : sequence of MissionItem
        The mission (a home item at seq 0 is not sailed to).
    parameters : mapping, optional
        Parameters the run sets (WP_SPEED, DOCK_SPEED, DOCK_RADIUS are used; the others are
        ignored); the rest at the autopilot's defaults.
    scenario : Scenario, optional
        The world: the path starts at its initial position. Without one it starts at the
        mission's first target.

    Raises
    ------
    ValueError
        A mission without a target to sail to.
    """
    from gcs.summary import mission_targets_ne

    speeds = _speeds(parameters or {})
    home, nav = split_home(items)
    if not nav:
        raise ValueError("mission_timeout_s: the mission has no item to sail to")
    if scenario is None:
        first = home or nav[0]
        origin = types.SimpleNamespace(  # mission_targets_ne reads only the origin
            origin_lat_rad=math.radians(first.latitude_deg),
            origin_lon_rad=math.radians(first.longitude_deg),
            origin_alt_m=0.0,
        )
        targets = mission_targets_ne(items, origin, (0.0, 0.0))
        path = targets
    else:
        start = (scenario.initial.north_m, scenario.initial.east_m)
        targets = mission_targets_ne(items, scenario, start)
        path = [start, *targets]
    if not targets:
        raise ValueError("mission_timeout_s: the mission has no waypoint, berth or return")
    length = sum(math.dist(a, b) for a, b in itertools.pairwise(path))
    berth = any(i.command == MAV_CMD_NAV_LAND for i in items)
    calm = calm_water_time_s(
        length,
        berth=berth,
        cruise_mps=speeds["WP_SPEED"],
        dock_mps=speeds["DOCK_SPEED"],
        dock_radius_m=speeds["DOCK_RADIUS"],
    )
    return float(math.ceil(CURRENT_MARGIN * calm + START_ALLOWANCE_S))


def _speeds(parameters: Mapping[str, float]) -> dict[str, float]:
    # The declared defaults, without the vessel model (which loads the compiled kernels):
    # WP_SPEED, DOCK_SPEED and DOCK_RADIUS are not among its model-derived gains.
    from autopilot.vehicle.parameters import ParameterTable, default_parameter_specs

    table = ParameterTable(default_parameter_specs({}))
    given = {k.upper(): v for k, v in parameters.items() if k.upper() in _SPEED_PARAMETERS}
    return {name: float(given.get(name, table.get(name))) for name in _SPEED_PARAMETERS}
