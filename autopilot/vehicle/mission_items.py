"""Mission items and plans: the vehicle's stored missions, fences and rally points.

The mission of the thesis (section 3.3, waypoint generation 5.4.3) is a list of waypoints
ending at the dock; here it is carried exactly as the MAVLink mission protocol carries it
(https://mavlink.io/en/services/mission.html): one ``MissionItem`` per MISSION_ITEM_INT,
three independent plan types (MAV_MISSION_TYPE_MISSION, _FENCE, _RALLY), and a validation
that names the MAV_MISSION_RESULT code the vehicle puts in its MISSION_ACK.

What is supported (anything else is refused with MAV_MISSION_UNSUPPORTED):

- MISSION: NAV_WAYPOINT (16), NAV_RETURN_TO_LAUNCH (20), NAV_LAND (21, the berth: position
  and heading param4 in degrees, NaN = no preference), DO_CHANGE_SPEED (178, param2 m/s).
- FENCE: NAV_FENCE_POLYGON_VERTEX_INCLUSION/EXCLUSION (5001/5002, param1 vertex count),
  NAV_FENCE_CIRCLE_INCLUSION/EXCLUSION (5003/5004, param1 radius [m]).
- RALLY: NAV_RALLY_POINT (5100).

Items are stored verbatim (frames included) so that a download returns exactly what was
uploaded; float parameters are held at float32 precision because that is what the wire
carries, so an item equals itself after any number of transfers.
"""

from __future__ import annotations

import dataclasses
import math
import operator
import os
import struct
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink

__all__ = [
    "GLOBAL_FRAMES",
    "LOCAL_FRAMES",
    "MAV_MISSION_TYPE_ALL",
    "MISSION_TYPES",
    "FenceCircle",
    "FencePolygon",
    "MissionItem",
    "MissionItemError",
    "MissionLimits",
    "MissionPlan",
    "MissionRejected",
    "mission_result_name",
    "mission_type_name",
    "position_scale",
    "resolve_set_current",
    "split_home",
    "validate_plan",
]

MAV_MISSION_TYPE_MISSION = mavlink.MAV_MISSION_TYPE_MISSION  # 0
MAV_MISSION_TYPE_FENCE = mavlink.MAV_MISSION_TYPE_FENCE  # 1
MAV_MISSION_TYPE_RALLY = mavlink.MAV_MISSION_TYPE_RALLY  # 2
MAV_MISSION_TYPE_ALL = mavlink.MAV_MISSION_TYPE_ALL  # 255
MISSION_TYPES: tuple[int, ...] = (
    MAV_MISSION_TYPE_MISSION,
    MAV_MISSION_TYPE_FENCE,
    MAV_MISSION_TYPE_RALLY,
)

_FRAME_NAMES = {code: entry.name for code, entry in mavlink.enums["MAV_FRAME"].items()}
#: Frames whose x/y are latitude/longitude; MISSION_ITEM_INT carries them as degE7
#: (ArduPilot, QGroundControl and MAVProxy also encode the non-_INT global frames that way).
GLOBAL_FRAMES: frozenset[int] = frozenset(
    code for code, name in _FRAME_NAMES.items() if name.startswith("MAV_FRAME_GLOBAL")
)
#: Frames whose x/y are metres; MISSION_ITEM_INT carries them as metres * 1e4 (spec).
LOCAL_FRAMES: frozenset[int] = frozenset(
    code
    for code, name in _FRAME_NAMES.items()
    if ("LOCAL" in name or "BODY" in name) and not name.endswith("ENUM_END")
)

_NAV_FRAMES = frozenset(
    {
        mavlink.MAV_FRAME_GLOBAL,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mavlink.MAV_FRAME_GLOBAL_INT,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    }
)
# DO items have no position; MAVSDK and QGC send them in MAV_FRAME_MISSION, but Mission
# Planner / MAVProxy files commonly carry them in frame 3, so the global frames are
# accepted too (their x/y/z are ignored for DO_CHANGE_SPEED).
_DO_FRAMES = _NAV_FRAMES | {mavlink.MAV_FRAME_MISSION}

_CMD_WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT  # 16
_CMD_RTL = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH  # 20
_CMD_LAND = mavlink.MAV_CMD_NAV_LAND  # 21
_CMD_CHANGE_SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED  # 178
_CMD_POLY_INCL = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION  # 5001
_CMD_POLY_EXCL = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION  # 5002
_CMD_CIRCLE_INCL = mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION  # 5003
_CMD_CIRCLE_EXCL = mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION  # 5004
_CMD_RALLY = mavlink.MAV_CMD_NAV_RALLY_POINT  # 5100

_SUPPORTED_COMMANDS: dict[int, frozenset[int]] = {
    MAV_MISSION_TYPE_MISSION: frozenset({_CMD_WAYPOINT, _CMD_RTL, _CMD_LAND, _CMD_CHANGE_SPEED}),
    MAV_MISSION_TYPE_FENCE: frozenset(
        {_CMD_POLY_INCL, _CMD_POLY_EXCL, _CMD_CIRCLE_INCL, _CMD_CIRCLE_EXCL}
    ),
    MAV_MISSION_TYPE_RALLY: frozenset({_CMD_RALLY}),
}

_LAT_LIMIT_E7 = 900_000_000  # 90 deg
_LON_LIMIT_E7 = 1_800_000_000  # 180 deg
_INT32 = (-(2**31), 2**31 - 1)


def mission_result_name(code: int) -> str:
    """Name of a MAV_MISSION_RESULT code, e.g. ``3 -> "MAV_MISSION_UNSUPPORTED"``.

    Parameters
    ----------
    code : int
        MAV_MISSION_RESULT value (0..15); an unknown value gives ``"MAV_MISSION_RESULT(<n>)"``.
    """
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(code)
    return entry.name if entry is not None else f"MAV_MISSION_RESULT({code})"


def mission_type_name(mission_type: int) -> str:
    """Name of a MAV_MISSION_TYPE value, e.g. ``1 -> "MAV_MISSION_TYPE_FENCE"``."""
    entry = mavlink.enums["MAV_MISSION_TYPE"].get(mission_type)
    return entry.name if entry is not None else f"MAV_MISSION_TYPE({mission_type})"


def position_scale(frame: int) -> float:
    """Factor from a float param5/param6 to MISSION_ITEM_INT's integer x/y for ``frame``.

    1e7 for global frames (degrees -> degE7), 1e4 for local frames (metres -> m * 1e4, as
    the spec prescribes), 1 otherwise (MAV_FRAME_MISSION: the values are sent as they are).
    """
    if frame in GLOBAL_FRAMES:
        return 1e7
    if frame in LOCAL_FRAMES:
        return 1e4
    return 1.0


class MissionItemError(ValueError):
    """A MissionItem field is outside what MISSION_ITEM_INT can carry."""


class MissionRejected(ValueError):  # noqa: N818 - the name the vehicle code uses
    """A plan the vehicle refuses; ``result_code`` is the MAV_MISSION_RESULT to ACK with.

    Parameters
    ----------
    result_code : int
        MAV_MISSION_RESULT value (not MAV_MISSION_ACCEPTED).
    message : str
        What is wrong, short enough for a STATUSTEXT (<= 50 characters where possible),
        e.g. ``"seq 3: command 183 is not supported"``.
    """

    def __init__(self, result_code: int, message: str) -> None:
        super().__init__(f"{mission_result_name(result_code)}: {message}")
        self.result_code = int(result_code)
        self.detail = message


def _int_field(name: str, value: object, low: int, high: int) -> int:
    try:
        number = operator.index(value)  # type: ignore[arg-type]
    except TypeError as exc:
        raise MissionItemError(
            f"MissionItem.{name} must be an integer, got {value!r} ({type(value).__name__})"
        ) from exc
    if not low <= number <= high:
        raise MissionItemError(f"MissionItem.{name} must be in [{low}, {high}], got {number}")
    return number


def _float32(name: str, value: object) -> float:
    try:
        return struct.unpack("<f", struct.pack("<f", float(value)))[0]  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise MissionItemError(f"MissionItem.{name} must be a number, got {value!r}") from exc
    except OverflowError as exc:
        raise MissionItemError(
            f"MissionItem.{name} must fit a float32 (|v| < 3.4e38), got {value!r}"
        ) from exc


def _float_key(value: float) -> object:
    # NaN is a legitimate "no preference" value (param4 yaw); two NaN items are the same item.
    return "nan" if math.isnan(value) else value


@dataclass(frozen=True, eq=False)
class MissionItem:
    """One mission/fence/rally item, field for field a MISSION_ITEM_INT.

    Parameters
    ----------
    seq : int
        Sequence number within its plan, 0..65535.
    frame : int
        MAV_FRAME of x/y/z (0 GLOBAL, 2 MISSION, 3 GLOBAL_RELATIVE_ALT, 5, 6 the _INT forms).
    command : int
        MAV_CMD, e.g. 16 NAV_WAYPOINT, 21 NAV_LAND.
    current : int
        1 if the sender marks this item current (kept as sent, not interpreted here).
    autocontinue : int
        1 to continue to the next item when this one completes.
    param1, param2, param3, param4 : float
        Command parameters (units per MAV_CMD, e.g. param4 yaw [deg]); float32 precision,
        NaN allowed where the command allows it.
    x, y : int
        Global frames: latitude / longitude [degE7]; local frames: metres * 1e4;
        MAV_FRAME_MISSION: param5 / param6 as sent. int32.
    z : float
        Altitude [m] (relative or absolute, per frame) or param7; float32.
    mission_type : int
        MAV_MISSION_TYPE: 0 mission, 1 fence, 2 rally.
    """

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = MAV_MISSION_TYPE_MISSION

    def __post_init__(self) -> None:
        ints = {
            "seq": (0, 65535),
            "frame": (0, 255),
            "command": (0, 65535),
            "current": (0, 255),
            "autocontinue": (0, 255),
            "x": _INT32,
            "y": _INT32,
            "mission_type": (0, 255),
        }
        for name, (low, high) in ints.items():
            object.__setattr__(self, name, _int_field(name, getattr(self, name), low, high))
        for name in ("param1", "param2", "param3", "param4", "z"):
            object.__setattr__(self, name, _float32(name, getattr(self, name)))

    def _key(self) -> tuple[object, ...]:
        return tuple(_float_key(v) if isinstance(v, float) else v for v in self.as_tuple())

    def as_tuple(self) -> tuple[int | float, ...]:
        """The fields in MISSION_ITEM_INT order (seq, frame, command, current, ...)."""
        return dataclasses.astuple(self)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MissionItem):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    # ----------------------------------------------------------------- conversions
    @classmethod
    def from_message(cls, msg: mavlink.MAVLink_message) -> MissionItem:
        """Build from a received MISSION_ITEM_INT, or a legacy MISSION_ITEM (float x/y).

        A legacy item's float x/y (degrees or metres) is scaled to the integer encoding
        with :func:`position_scale`.

        Raises
        ------
        MissionRejected
            A legacy item whose position does not fit int32 after scaling
            (INVALID_PARAM5_X / INVALID_PARAM6_Y).
        TypeError
            ``msg`` is neither MISSION_ITEM_INT nor MISSION_ITEM.
        """
        kind = msg.get_type()
        if kind == "MISSION_ITEM_INT":
            x, y = int(msg.x), int(msg.y)
        elif kind == "MISSION_ITEM":
            scale = position_scale(msg.frame)
            x = _scaled_position(msg.x, scale, mavlink.MAV_MISSION_INVALID_PARAM5_X, msg.seq)
            y = _scaled_position(msg.y, scale, mavlink.MAV_MISSION_INVALID_PARAM6_Y, msg.seq)
        else:
            raise TypeError(f"expected MISSION_ITEM_INT or MISSION_ITEM, got {kind}")
        return cls(
            seq=msg.seq,
            frame=msg.frame,
            command=msg.command,
            current=msg.current,
            autocontinue=msg.autocontinue,
            param1=msg.param1,
            param2=msg.param2,
            param3=msg.param3,
            param4=msg.param4,
            x=x,
            y=y,
            z=msg.z,
            mission_type=getattr(msg, "mission_type", MAV_MISSION_TYPE_MISSION),
        )

    def to_message(
        self, target_system: int, target_component: int
    ) -> mavlink.MAVLink_mission_item_int_message:
        """This item as a MISSION_ITEM_INT addressed to (target_system, target_component)."""
        return mavlink.MAVLink_mission_item_int_message(
            target_system,
            target_component,
            self.seq,
            self.frame,
            self.command,
            self.current,
            self.autocontinue,
            self.param1,
            self.param2,
            self.param3,
            self.param4,
            self.x,
            self.y,
            self.z,
            self.mission_type,
        )

    @classmethod
    def from_params(
        cls,
        seq: int,
        frame: int,
        command: int,
        params: Sequence[float],
        *,
        current: int = 0,
        autocontinue: int = 1,
        mission_type: int = MAV_MISSION_TYPE_MISSION,
    ) -> MissionItem:
        """Build from the seven float parameters a file holds (param5/6 in degrees or m).

        Parameters
        ----------
        params : sequence of 7 floats
            param1..param4, param5 (latitude [deg] in global frames), param6 (longitude
            [deg]), param7 (altitude [m]). param5/6 are scaled by :func:`position_scale`.

        Raises
        ------
        MissionItemError
            Wrong parameter count, or a position that does not fit int32 once scaled.
        """
        if len(params) != 7:
            raise MissionItemError(f"params must hold 7 values, got {len(params)}")
        scale = position_scale(frame)
        xy = []
        for name, value in (("param5", params[4]), ("param6", params[5])):
            if not math.isfinite(value):
                raise MissionItemError(f"{name} must be finite, got {value}")
            scaled = round(value * scale)
            if not _INT32[0] <= scaled <= _INT32[1]:
                raise MissionItemError(f"{name} {value} does not fit int32 once scaled")
            xy.append(scaled)
        return cls(
            seq=seq,
            frame=frame,
            command=command,
            current=current,
            autocontinue=autocontinue,
            param1=params[0],
            param2=params[1],
            param3=params[2],
            param4=params[3],
            x=xy[0],
            y=xy[1],
            z=params[6],
            mission_type=mission_type,
        )

    def params(self) -> tuple[float, float, float, float, float, float, float]:
        """param1..param7 as floats, param5/6 unscaled (degrees in global frames)."""
        scale = position_scale(self.frame)
        return (
            self.param1,
            self.param2,
            self.param3,
            self.param4,
            self.x / scale,
            self.y / scale,
            self.z,
        )

    def with_seq(self, seq: int) -> MissionItem:
        """A copy with another sequence number."""
        return dataclasses.replace(self, seq=seq)

    @property
    def latitude_deg(self) -> float:
        """Latitude [deg] (global frames only; x / 1e7)."""
        self._require_global("latitude_deg")
        return self.x / 1e7

    @property
    def longitude_deg(self) -> float:
        """Longitude [deg] (global frames only; y / 1e7)."""
        self._require_global("longitude_deg")
        return self.y / 1e7

    def _require_global(self, what: str) -> None:
        if self.frame not in GLOBAL_FRAMES:
            raise MissionItemError(
                f"{what} needs a global frame, item seq {self.seq} has frame {self.frame}"
            )


def _scaled_position(value: float, scale: float, code: int, seq: int) -> int:
    if not math.isfinite(value):
        raise MissionRejected(code, f"seq {seq}: position {value} is not finite")
    scaled = round(value * scale)
    if not _INT32[0] <= scaled <= _INT32[1]:
        raise MissionRejected(code, f"seq {seq}: position {value} out of range")
    return scaled


@dataclass(frozen=True)
class MissionLimits:
    """Limits applied by :func:`validate_plan`.

    Parameters
    ----------
    max_items : int
        Most items stored per mission type (MAV_MISSION_NO_SPACE beyond), >= 1. Default 500.
    max_speed_mps : float
        Largest DO_CHANGE_SPEED param2 accepted [m/s], > 0. Default 10 (well above the
        Otter's ~3 m/s top speed; the controller saturates anyway).
    max_fence_radius_m : float
        Largest fence circle radius [m], > 0. Default 100 km.
    """

    max_items: int = 500
    max_speed_mps: float = 10.0
    max_fence_radius_m: float = 100_000.0

    def __post_init__(self) -> None:
        if not (isinstance(self.max_items, int) and 1 <= self.max_items <= 65535):
            raise ValueError(f"max_items must be an int in [1, 65535], got {self.max_items!r}")
        if not (math.isfinite(self.max_speed_mps) and self.max_speed_mps > 0):
            raise ValueError(f"max_speed_mps must be finite and > 0, got {self.max_speed_mps}")
        if not (math.isfinite(self.max_fence_radius_m) and self.max_fence_radius_m > 0):
            raise ValueError(
                f"max_fence_radius_m must be finite and > 0, got {self.max_fence_radius_m}"
            )


_DEFAULT_LIMITS = MissionLimits()


def validate_plan(
    items: Sequence[MissionItem], mission_type: int, limits: MissionLimits = _DEFAULT_LIMITS
) -> None:
    """Check a whole plan as the vehicle must before it replaces the stored one.

    Parameters
    ----------
    items : sequence of MissionItem
        The plan, in sequence order (seq must be 0..n-1).
    mission_type : int
        MAV_MISSION_TYPE the plan is for (0 mission, 1 fence, 2 rally).
    limits : MissionLimits
        Item count, speed and radius limits.

    Raises
    ------
    MissionRejected
        With the MAV_MISSION_RESULT to send: NO_SPACE (too many items), INVALID_SEQUENCE
        (seq gap), INVALID (wrong mission_type, NaN where not allowed), UNSUPPORTED
        (command), UNSUPPORTED_FRAME, INVALID_PARAM1/2/4 (hold time, radius, speed, yaw,
        vertex count), INVALID_PARAM5_X / INVALID_PARAM6_Y (latitude beyond +-90 deg,
        longitude beyond +-180 deg).
    """
    if mission_type not in MISSION_TYPES:
        raise MissionRejected(
            mavlink.MAV_MISSION_UNSUPPORTED, f"mission type {mission_type} is not supported"
        )
    if len(items) > limits.max_items:
        raise MissionRejected(
            mavlink.MAV_MISSION_NO_SPACE, f"{len(items)} items, at most {limits.max_items}"
        )
    for index, item in enumerate(items):
        if item.seq != index:
            raise MissionRejected(
                mavlink.MAV_MISSION_INVALID_SEQUENCE, f"item {index} has seq {item.seq}"
            )
        if item.mission_type != mission_type:
            raise MissionRejected(
                mavlink.MAV_MISSION_INVALID,
                f"seq {index}: mission_type {item.mission_type}, expected {mission_type}",
            )
        if item.command not in _SUPPORTED_COMMANDS[mission_type]:
            raise MissionRejected(
                mavlink.MAV_MISSION_UNSUPPORTED,
                f"seq {index}: command {item.command} is not supported",
            )
        _validate_item(item, limits)
    if mission_type == MAV_MISSION_TYPE_FENCE:
        _validate_polygons(items)


def _require_finite(item: MissionItem, names: Sequence[str]) -> None:
    for name in names:
        if not math.isfinite(getattr(item, name)):
            raise MissionRejected(
                mavlink.MAV_MISSION_INVALID,
                f"seq {item.seq}: {name} {getattr(item, name)} not allowed",
            )


def _validate_position(item: MissionItem) -> None:
    if item.frame not in _NAV_FRAMES:
        raise MissionRejected(
            mavlink.MAV_MISSION_UNSUPPORTED_FRAME,
            f"seq {item.seq}: frame {item.frame} not supported",
        )
    if abs(item.x) > _LAT_LIMIT_E7:
        raise MissionRejected(
            mavlink.MAV_MISSION_INVALID_PARAM5_X,
            f"seq {item.seq}: latitude {item.x * 1e-7:.7f} deg",
        )
    if abs(item.y) > _LON_LIMIT_E7:
        raise MissionRejected(
            mavlink.MAV_MISSION_INVALID_PARAM6_Y,
            f"seq {item.seq}: longitude {item.y * 1e-7:.7f} deg",
        )
    _require_finite(item, ("z",))


def _validate_yaw(item: MissionItem) -> None:
    yaw_deg = item.param4
    if not math.isnan(yaw_deg) and not (math.isfinite(yaw_deg) and abs(yaw_deg) <= 360.0):
        raise MissionRejected(
            mavlink.MAV_MISSION_INVALID_PARAM4, f"seq {item.seq}: yaw {yaw_deg} deg"
        )


def _validate_item(item: MissionItem, limits: MissionLimits) -> None:
    command = item.command
    if command == _CMD_WAYPOINT:
        _validate_position(item)
        _require_finite(item, ("param1", "param2", "param3"))
        if item.param1 < 0:
            raise MissionRejected(
                mavlink.MAV_MISSION_INVALID_PARAM1, f"seq {item.seq}: hold {item.param1} s < 0"
            )
        if item.param2 < 0:
            raise MissionRejected(
                mavlink.MAV_MISSION_INVALID_PARAM2,
                f"seq {item.seq}: accept radius {item.param2} m < 0",
            )
        _validate_yaw(item)
    elif command == _CMD_LAND:
        _validate_position(item)
        if item.x == 0 and item.y == 0:
            # ArduPilot reads 0/0 as "land here"; the berth needs a position.
            raise MissionRejected(
                mavlink.MAV_MISSION_INVALID_PARAM5_X, f"seq {item.seq}: berth has no position"
            )
        _validate_yaw(item)
    elif command == _CMD_RTL:
        if item.frame not in _DO_FRAMES:
            raise MissionRejected(
                mavlink.MAV_MISSION_UNSUPPORTED_FRAME,
                f"seq {item.seq}: frame {item.frame} not supported",
            )
    elif command == _CMD_CHANGE_SPEED:
        if item.frame not in _DO_FRAMES:
            raise MissionRejected(
                mavlink.MAV_MISSION_UNSUPPORTED_FRAME,
                f"seq {item.seq}: frame {item.frame} not supported",
            )
        speed = item.param2
        # -1 = no change, -2 = back to the default speed (MAV_CMD_DO_CHANGE_SPEED spec)
        if speed not in (-1.0, -2.0) and not (
            math.isfinite(speed) and 0.0 < speed <= limits.max_speed_mps
        ):
            raise MissionRejected(
                mavlink.MAV_MISSION_INVALID_PARAM2, f"seq {item.seq}: speed {speed} m/s"
            )
    elif command in (_CMD_CIRCLE_INCL, _CMD_CIRCLE_EXCL):
        _validate_position(item)
        radius = item.param1
        if not (math.isfinite(radius) and 0.0 < radius <= limits.max_fence_radius_m):
            raise MissionRejected(
                mavlink.MAV_MISSION_INVALID_PARAM1, f"seq {item.seq}: radius {radius} m"
            )
    elif command in (_CMD_POLY_INCL, _CMD_POLY_EXCL, _CMD_RALLY):
        _validate_position(item)
    else:  # pragma: no cover - _SUPPORTED_COMMANDS and this dispatch list the same commands
        raise MissionRejected(mavlink.MAV_MISSION_UNSUPPORTED, f"command {command}")


def _validate_polygons(items: Sequence[MissionItem]) -> None:
    index = 0
    while index < len(items):
        first = items[index]
        if first.command not in (_CMD_POLY_INCL, _CMD_POLY_EXCL):
            index += 1
            continue
        declared = first.param1
        if not (math.isfinite(declared) and declared == int(declared) and declared >= 3):
            raise MissionRejected(
                mavlink.MAV_MISSION_INVALID_PARAM1,
                f"seq {first.seq}: polygon vertex count {declared}",
            )
        count = int(declared)
        vertices = items[index : index + count]
        for vertex in vertices:
            if vertex.command != first.command or vertex.param1 != declared:
                raise MissionRejected(
                    mavlink.MAV_MISSION_INVALID_PARAM1,
                    f"seq {vertex.seq}: polygon from seq {first.seq} needs {count} vertices",
                )
        if len(vertices) < count:
            raise MissionRejected(
                mavlink.MAV_MISSION_INVALID_PARAM1,
                f"seq {first.seq}: polygon has {len(vertices)} of {count} vertices",
            )
        index += count


@dataclass(frozen=True)
class FencePolygon:
    """A fence polygon: vertices (lat [deg], lon [deg]) in upload order."""

    inclusion: bool
    vertices_deg: tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class FenceCircle:
    """A fence circle: centre latitude/longitude [deg] and radius [m]."""

    inclusion: bool
    latitude_deg: float
    longitude_deg: float
    radius_m: float


@dataclass(frozen=True)
class MissionPlan:
    """A validated, immutable plan of one mission type, as stored by the vehicle.

    Parameters
    ----------
    mission_type : int
        MAV_MISSION_TYPE: 0 mission, 1 fence, 2 rally.
    items : tuple of MissionItem
        Items with seq 0..n-1; may be empty (no plan).
    limits : MissionLimits
        Limits the plan was validated against.

    Raises
    ------
    MissionRejected
        ``items`` fail :func:`validate_plan`.
    """

    mission_type: int
    items: tuple[MissionItem, ...] = ()
    limits: MissionLimits = dataclasses.field(default=_DEFAULT_LIMITS, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "items", tuple(self.items))
        validate_plan(self.items, self.mission_type, self.limits)

    def __len__(self) -> int:
        return len(self.items)

    def __iter__(self) -> Iterator[MissionItem]:
        return iter(self.items)

    def __getitem__(self, seq: int) -> MissionItem:
        return self.items[seq]

    @property
    def count(self) -> int:
        """Number of items (what MISSION_COUNT and MISSION_CURRENT.total report)."""
        return len(self.items)

    @property
    def home_item(self) -> MissionItem | None:
        """The home item at seq 0 (see :func:`split_home`), or None."""
        return split_home(self)[0]

    @property
    def nav_items(self) -> tuple[MissionItem, ...]:
        """The items to execute, without the home item (see :func:`split_home`)."""
        return split_home(self)[1]

    def fence_polygons(self) -> tuple[FencePolygon, ...]:
        """The fence's polygons (a FENCE plan; empty for other types)."""
        polygons = []
        index = 0
        while index < len(self.items):
            item = self.items[index]
            if item.command in (_CMD_POLY_INCL, _CMD_POLY_EXCL):
                count = int(item.param1)
                vertices = tuple(
                    (v.latitude_deg, v.longitude_deg) for v in self.items[index : index + count]
                )
                polygons.append(FencePolygon(item.command == _CMD_POLY_INCL, vertices))
                index += count
            else:
                index += 1
        return tuple(polygons)

    def fence_circles(self) -> tuple[FenceCircle, ...]:
        """The fence's circles (a FENCE plan; empty for other types)."""
        return tuple(
            FenceCircle(
                item.command == _CMD_CIRCLE_INCL,
                item.latitude_deg,
                item.longitude_deg,
                item.param1,
            )
            for item in self.items
            if item.command in (_CMD_CIRCLE_INCL, _CMD_CIRCLE_EXCL)
        )

    def rally_points(self) -> tuple[MissionItem, ...]:
        """The rally points (a RALLY plan; empty for other types)."""
        return tuple(item for item in self.items if item.command == _CMD_RALLY)


def split_home(plan: MissionPlan | Sequence[MissionItem]) -> tuple[MissionItem | None, tuple]:
    """Separate the home item that ArduPilot-style clients put at seq 0.

    Rule: seq 0 is home iff it is a NAV_WAYPOINT in MAV_FRAME_GLOBAL (0) and the plan has
    more than one item. Why: MAVProxy and QGroundControl (ArduPilot flavour) always upload
    home first as a frame-0 waypoint with absolute altitude, while MAVSDK uploads no home
    and sends its waypoints in frame 6 (GLOBAL_RELATIVE_ALT_INT), so treating every seq 0 as
    home would drop MAVSDK's first waypoint. No client sends a mission waypoint in frame 0,
    and a single-item plan is a destination, not a home plus nothing.

    Parameters
    ----------
    plan : MissionPlan or sequence of MissionItem
        A MISSION-type plan (fence and rally plans have no home: returns (None, all items)).

    Returns
    -------
    (home, nav_items) : (MissionItem or None, tuple of MissionItem)
        The items keep their seq numbers (seq 1.. when home was split off).
    """
    items = tuple(plan.items if isinstance(plan, MissionPlan) else plan)
    if (
        len(items) > 1
        and items[0].mission_type == MAV_MISSION_TYPE_MISSION
        and items[0].command == _CMD_WAYPOINT
        and items[0].frame == mavlink.MAV_FRAME_GLOBAL
    ):
        return items[0], items[1:]
    return None, items


def resolve_set_current(plan: MissionPlan, seq: int) -> int:
    """Check a MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT request and give the item to run.

    Parameters
    ----------
    plan : MissionPlan
        The stored MISSION plan.
    seq : int
        Requested sequence number.

    Returns
    -------
    int
        ``seq``, except 0 on a plan with a home item gives 1: home is never driven to
        (ArduPilot does the same).

    Raises
    ------
    MissionRejected
        INVALID_SEQUENCE if the plan is empty or ``seq`` is outside 0..count-1; the vehicle
        answers DO_SET_MISSION_CURRENT with MAV_RESULT_DENIED and a STATUSTEXT.
    """
    if plan.count == 0:
        raise MissionRejected(mavlink.MAV_MISSION_INVALID_SEQUENCE, "no mission stored")
    if not 0 <= seq < plan.count:
        raise MissionRejected(
            mavlink.MAV_MISSION_INVALID_SEQUENCE, f"seq {seq} not in 0..{plan.count - 1}"
        )
    if seq == 0 and plan.home_item is not None:
        return 1
    return seq
