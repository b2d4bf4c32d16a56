"""Flight modes of the boat and their MAVLink numbering.

The heartbeat declares ``MAV_AUTOPILOT_ARDUPILOTMEGA`` with ``MAV_TYPE_SURFACE_BOAT`` and the
custom mode numbers of ArduPilot Rover. That is the only combination in which pymavlink,
MAVProxy, MAVSDK and QGroundControl agree on the mode names (see
``docs/mavlink_interop.md``): pymavlink and MAVProxy name any non-PX4 boat's modes
from Rover's table, MAVSDK decodes Rover numbers only for the ArduPilot autopilot field (its
``start_mission`` then sends ``DO_SET_MODE(129, 10)`` = AUTO) and QGroundControl loads its
ArduPilot plugin. Consequence: QGroundControl shows ArduPilot Rover's mode list (only the modes
below are accepted; the others are refused with ``MAV_RESULT_UNSUPPORTED``) and expects
ArduPilot-style parameter names, which the parameter table follows.
"""

from __future__ import annotations

from enum import IntEnum


class Mode(IntEnum):
    """Custom mode numbers (ArduPilot Rover's ``mode_mapping_rover``)."""

    MANUAL = 0
    HOLD = 4
    LOITER = 5
    DOCK = 8
    AUTO = 10
    RTL = 11
    GUIDED = 15


#: Start of the STATUSTEXT with which the boat says a failsafe has ended its mission short of
#: its goal (FS_CLEAR_ACTION = LOITER: it will not resume); ground stations end a run on it.
MISSION_STOPPED = "Mission stopped:"


class UnknownModeError(ValueError):
    """A mode name or number that the boat does not have."""


def mode_from_name(name: str) -> Mode:
    """Mode for a case-insensitive name such as ``"auto"``.

    Raises
    ------
    UnknownModeError
        If the name is not one of MANUAL, HOLD, LOITER, DOCK, AUTO, RTL, GUIDED.
    """
    try:
        return Mode[name.strip().upper()]
    except KeyError:
        known = ", ".join(m.name for m in Mode)
        raise UnknownModeError(f"unknown mode {name!r}; expected one of {known}") from None


def mode_from_number(number: int) -> Mode:
    """Mode for an ArduPilot Rover custom mode number.

    Raises
    ------
    UnknownModeError
        If the number is not a mode of this boat.
    """
    try:
        return Mode(int(number))
    except ValueError:
        known = ", ".join(f"{m.name}={m.value}" for m in Mode)
        raise UnknownModeError(f"unknown custom mode {number}; expected one of {known}") from None
