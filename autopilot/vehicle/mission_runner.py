"""Executing a stored MISSION plan: which point to steer to, at what speed, what was reached.

A plan is a list of MAVLink items (``autopilot.vehicle.mission_items``); guidance needs a
polyline of local NED points. The runner turns the items from the current one on into
*targets* (NAV_WAYPOINT, NAV_LAND = the berth, NAV_RETURN_TO_LAUNCH = home), applies the DO
items that stand between them (DO_CHANGE_SPEED) when the following target becomes active, and
maps guidance's "waypoint i reached" back to mission sequence numbers for MISSION_CURRENT and
MISSION_ITEM_REACHED. As in ArduPilot, the first leg starts where the boat is when the mission
starts; a first target already within the acceptance radius counts as reached at once (the
thesis starts the boat on its first waypoint).

The mission ends at the last target, at a NAV_LAND or after a NAV_RETURN_TO_LAUNCH, whichever
comes first. A NAV_LAND is a berth: when its leg becomes active the vehicle hands the boat to
the docking manoeuvre (``autopilot.docking.maneuver``), which slows it from cruise to docking
speed inside the docking radius (thesis ch. 5: 1 m/s -> 0.2 m/s within 25 m of the dock),
lines it up and stops it on the berth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.vehicle.mission_items import MissionItem, MissionPlan, split_home
from plant.geodesy import geodetic_to_ned

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_LAND = 21
MAV_CMD_DO_CHANGE_SPEED = 178


class MissionRunError(ValueError):
    """A mission that cannot be started (empty, no target, bad sequence)."""


@dataclass(frozen=True)
class Origin:
    """The local NED origin: WGS-84 latitude/longitude [rad] and height [m]."""

    lat_rad: float
    lon_rad: float
    alt_m: float

    def to_ned(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """Local (north, east) [m] of a latitude/longitude in degrees."""
        n, e, _ = geodetic_to_ned(
            math.radians(lat_deg),
            math.radians(lon_deg),
            self.alt_m,
            self.lat_rad,
            self.lon_rad,
            self.alt_m,
        )
        return float(n), float(e)


@dataclass(frozen=True)
class Target:
    """One point of the route.

    Attributes
    ----------
    seq : int
        Mission sequence number of the item.
    north_m, east_m : float
        Local NED position [m].
    speed_mps : float | None
        Cruise speed set by the DO_CHANGE_SPEED items before it (None = unchanged).
    berth : bool
        A NAV_LAND: slow down to docking speed on approach.
    heading_rad : float | None
        Berth heading (NAV_LAND param4) [rad], None if not given.
    """

    seq: int
    north_m: float
    east_m: float
    speed_mps: float | None = None
    berth: bool = False
    heading_rad: float | None = None


def route_from(
    plan: MissionPlan, first_seq: int, origin: Origin, home_ne: tuple[float, float]
) -> tuple[Target, ...]:
    """The targets of ``plan`` from ``first_seq`` to the end of the mission.

    Parameters
    ----------
    plan : MissionPlan
        The stored MISSION plan.
    first_seq : int
        Sequence number to start from (the mission's current item).
    origin : Origin
        Local NED origin for the conversion of latitude/longitude.
    home_ne : (float, float)
        Home (north, east) [m], the target of a NAV_RETURN_TO_LAUNCH.

    Raises
    ------
    MissionRunError
        If no target remains from ``first_seq`` on.
    """
    _, items = split_home(plan)
    targets: list[Target] = []
    speed: float | None = None
    for item in items:
        if item.seq < first_seq:
            continue
        if item.command == MAV_CMD_DO_CHANGE_SPEED:
            if item.param2 > 0.0:
                speed = float(item.param2)
            continue
        if item.command == MAV_CMD_NAV_RETURN_TO_LAUNCH:
            targets.append(Target(item.seq, home_ne[0], home_ne[1], speed))
            break
        north, east = origin.to_ned(item.latitude_deg, item.longitude_deg)
        if item.command == MAV_CMD_NAV_LAND:
            heading = None if math.isnan(item.param4) else math.radians(item.param4)
            targets.append(Target(item.seq, north, east, speed, berth=True, heading_rad=heading))
            break
        targets.append(Target(item.seq, north, east, speed))
        speed = None
    if not targets:
        raise MissionRunError(f"no waypoint in the mission from seq {first_seq} on")
    return tuple(targets)


def first_nav_seq(plan: MissionPlan) -> int | None:
    """Sequence number of the first item to execute (after a home item), None if empty."""
    _, items = split_home(plan)
    return items[0].seq if items else None


def item_count(plan: MissionPlan) -> int:
    """MISSION_CURRENT.total: the number of items (home included, as uploaded)."""
    return plan.count


def is_supported_target(item: MissionItem) -> bool:
    """True for the navigation commands the runner steers to."""
    return item.command in (MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LAND, MAV_CMD_NAV_RETURN_TO_LAUNCH)
