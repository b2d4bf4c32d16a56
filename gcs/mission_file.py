"""Mission files: QGC WPL 110 (``.waypoints``) and QGroundControl ``.plan`` (JSON).

Formats as documented by MAVLink (https://mavlink.io/en/file_formats/) and QGroundControl
(dev guide, "Plan File Format"):

- ``.waypoints``: first line ``QGC WPL 110``, then one item per line, tab (or blank)
  separated: seq, current, frame, command, param1..param4, lat/param5, lon/param6,
  alt/param7, autocontinue. Mission items only (no fence, no rally).
- ``.plan``: ``{"fileType": "Plan", "version": 1, "groundStation": ...,
  "mission": {"version": 2, "items": [SimpleItem...], "plannedHomePosition": [lat, lon,
  alt], ...}, "geoFence": {"version": 2, "circles": [...], "polygons": [...]},
  "rallyPoints": {"version": 2, "points": [[lat, lon, alt], ...]}}``. As QGroundControl
  does for ArduPilot, plannedHomePosition becomes the seq-0 home item (NAV_WAYPOINT,
  frame 0, absolute altitude); fence items are sent in frame 0 (polygons first, then
  circles), rally points in frame 3 (altitude above home).

Both give a :class:`MissionFile`: mission, fence and rally items as MissionItem tuples,
each numbered from seq 0. Reading what was written gives the same items (``.waypoints``
exactly; ``.plan`` up to what the format cannot hold: fence/rally frames and altitudes,
fence order polygons-before-circles, ``current`` flags other than seq 0).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink

from autopilot.vehicle.mission_items import (
    GLOBAL_FRAMES,
    MAV_MISSION_TYPE_FENCE,
    MAV_MISSION_TYPE_MISSION,
    MAV_MISSION_TYPE_RALLY,
    MissionItem,
    MissionItemError,
    split_home,
)

__all__ = [
    "MissionFile",
    "MissionFileError",
    "format_plan",
    "format_waypoints",
    "parse_plan",
    "parse_waypoints",
    "read_mission_file",
    "write_mission_file",
]

WPL_HEADER = "QGC WPL 110"
_WPL_COLUMNS = (
    "seq",
    "current",
    "frame",
    "command",
    "param1",
    "param2",
    "param3",
    "param4",
    "lat/param5",
    "lon/param6",
    "alt/param7",
    "autocontinue",
)
_PLAN_FILE_VERSION = 1
_PLAN_MISSION_VERSION = 2
_PLAN_GEOFENCE_VERSION = 2
_PLAN_RALLY_VERSION = 2

_POLY_INCL = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
_POLY_EXCL = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
_CIRCLE_INCL = mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
_CIRCLE_EXCL = mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
_RALLY = mavlink.MAV_CMD_NAV_RALLY_POINT


class MissionFileError(ValueError):
    """A mission file that cannot be read or written; names the file and where."""


@dataclass(frozen=True)
class MissionFile:
    """The contents of a mission file.

    Parameters
    ----------
    mission, fence, rally : tuple of MissionItem
        Items of MAV_MISSION_TYPE_MISSION / _FENCE / _RALLY, each numbered seq 0..n-1.
    """

    mission: tuple[MissionItem, ...] = ()
    fence: tuple[MissionItem, ...] = ()
    rally: tuple[MissionItem, ...] = ()

    def __post_init__(self) -> None:
        for name, mission_type in (
            ("mission", MAV_MISSION_TYPE_MISSION),
            ("fence", MAV_MISSION_TYPE_FENCE),
            ("rally", MAV_MISSION_TYPE_RALLY),
        ):
            items = tuple(getattr(self, name))
            object.__setattr__(self, name, items)
            for index, item in enumerate(items):
                if item.seq != index or item.mission_type != mission_type:
                    raise ValueError(
                        f"MissionFile.{name}[{index}] must have seq {index} and mission_type "
                        f"{mission_type}, got seq {item.seq}, mission_type {item.mission_type}"
                    )


# ------------------------------------------------------------------------ dispatch
def read_mission_file(path: str | Path) -> MissionFile:
    """Read a ``.waypoints`` (or ``.txt``) or ``.plan`` file, chosen by suffix.

    Raises
    ------
    MissionFileError
        Unknown suffix, unreadable file, or bad content (message names file and place).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionFileError(f"{path}: cannot read: {exc}") from exc
    suffix = path.suffix.lower()
    if suffix in (".waypoints", ".txt"):
        return parse_waypoints(text, source=str(path))
    if suffix == ".plan":
        return parse_plan(text, source=str(path))
    raise MissionFileError(f"{path}: unknown mission file type {suffix!r} (.waypoints or .plan)")


def write_mission_file(
    path: str | Path,
    contents: MissionFile,
    *,
    planned_home: tuple[float, float, float] | None = None,
) -> None:
    """Write ``contents`` as ``.waypoints`` or ``.plan``, chosen by the suffix of ``path``.

    Parameters
    ----------
    planned_home : (lat [deg], lon [deg], alt AMSL [m]), optional
        For ``.plan`` only, when the mission has no home item (see :func:`format_plan`).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".waypoints", ".txt"):
        if contents.fence or contents.rally:
            raise MissionFileError(
                f"{path}: a .waypoints file holds mission items only; "
                f"{len(contents.fence)} fence and {len(contents.rally)} rally items need .plan"
            )
        text = format_waypoints(contents.mission)
    elif suffix == ".plan":
        text = format_plan(contents, planned_home=planned_home, source=str(path))
    else:
        raise MissionFileError(f"{path}: unknown mission file type {suffix!r}")
    path.write_text(text, encoding="utf-8")


# ------------------------------------------------------------------------ .waypoints
def _check_position(frame: int, lat: float, lon: float, where: str) -> None:
    if frame in GLOBAL_FRAMES:
        if not (math.isfinite(lat) and abs(lat) <= 90.0):
            raise MissionFileError(f"{where}: latitude {lat} out of range [-90, 90] deg")
        if not (math.isfinite(lon) and abs(lon) <= 180.0):
            raise MissionFileError(f"{where}: longitude {lon} out of range [-180, 180] deg")


def parse_waypoints(text: str, *, source: str = "<string>") -> MissionFile:
    """Parse QGC WPL 110 text.

    Parameters
    ----------
    text : str
        File contents.
    source : str
        File name used in error messages.

    Raises
    ------
    MissionFileError
        ``"<source>, line <n>: <what>"``: bad header, wrong column count, non-numeric
        field, seq out of order, latitude/longitude out of range.
    """
    lines = text.splitlines()
    if not lines or lines[0].strip() != WPL_HEADER:
        first = lines[0].strip() if lines else ""
        raise MissionFileError(f"{source}, line 1: header must be {WPL_HEADER!r}, got {first!r}")
    items: list[MissionItem] = []
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        where = f"{source}, line {number}"
        fields = line.split()
        if len(fields) != len(_WPL_COLUMNS):
            raise MissionFileError(
                f"{where}: expected {len(_WPL_COLUMNS)} columns, got {len(fields)}"
            )
        values: list[float] = []
        for column, field in zip(_WPL_COLUMNS, fields, strict=True):
            try:
                values.append(float(field))
            except ValueError:
                raise MissionFileError(
                    f"{where}: column {column!r} is not a number: {field!r}"
                ) from None
        ints = {}
        for index in (0, 1, 2, 3, 11):
            value = values[index]
            if not value.is_integer():
                raise MissionFileError(
                    f"{where}: column {_WPL_COLUMNS[index]!r} must be an integer, got {value}"
                )
            ints[index] = int(value)
        if ints[0] != len(items):
            raise MissionFileError(f"{where}: seq {ints[0]}, expected {len(items)}")
        _check_position(ints[2], values[8], values[9], where)
        try:
            item = MissionItem.from_params(
                ints[0],
                ints[2],
                ints[3],
                values[4:11],
                current=ints[1],
                autocontinue=ints[11],
                mission_type=MAV_MISSION_TYPE_MISSION,
            )
        except MissionItemError as exc:
            raise MissionFileError(f"{where}: {exc}") from None
        items.append(item)
    return MissionFile(mission=tuple(items))


def _number(value: float) -> str:
    # repr gives the shortest text that reads back to the same float (so to the same item)
    if math.isnan(value):
        return "nan"
    if value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    return repr(value)


def format_waypoints(items: Sequence[MissionItem]) -> str:
    """QGC WPL 110 text for mission items (tab separated, one line per item).

    Raises
    ------
    MissionFileError
        An item is not a MISSION-type item.
    """
    lines = [WPL_HEADER]
    for item in items:
        if item.mission_type != MAV_MISSION_TYPE_MISSION:
            raise MissionFileError(
                f"seq {item.seq}: a .waypoints file holds mission items only, "
                f"got mission_type {item.mission_type}"
            )
        p = item.params()
        fields = [str(item.seq), str(item.current), str(item.frame), str(item.command)]
        fields += [_number(v) for v in p]
        fields.append(str(item.autocontinue))
        lines.append("\t".join(fields))
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------ .plan
class _Json:
    """A JSON value with its path, for error messages like ``$.mission.items[3].params``."""

    def __init__(self, value: object, path: str, source: str) -> None:
        self.value = value
        self.path = path
        self.source = source

    def error(self, what: str) -> MissionFileError:
        return MissionFileError(f"{self.source}: {self.path}: {what}")

    def key(self, name: str, *, optional: bool = False) -> _Json | None:
        if not isinstance(self.value, dict):
            raise self.error(f"expected an object, got {type(self.value).__name__}")
        if name not in self.value:
            if optional:
                return None
            raise MissionFileError(f"{self.source}: {self.path}: missing key {name!r}")
        return _Json(self.value[name], f"{self.path}.{name}", self.source)

    def elements(self) -> list[_Json]:
        if not isinstance(self.value, list):
            raise self.error(f"expected a list, got {type(self.value).__name__}")
        return [_Json(v, f"{self.path}[{i}]", self.source) for i, v in enumerate(self.value)]

    def number(self, *, null_is_nan: bool = False) -> float:
        if self.value is None and null_is_nan:
            return math.nan
        if isinstance(self.value, bool) or not isinstance(self.value, int | float):
            raise self.error(f"expected a number, got {self.value!r}")
        return float(self.value)

    def integer(self) -> int:
        number = self.number()
        if not number.is_integer():
            raise self.error(f"expected an integer, got {self.value!r}")
        return int(number)

    def boolean(self) -> bool:
        if not isinstance(self.value, bool):
            raise self.error(f"expected true or false, got {self.value!r}")
        return self.value

    def string(self) -> str:
        if not isinstance(self.value, str):
            raise self.error(f"expected a string, got {self.value!r}")
        return self.value

    def numbers(self, count: int, *, null_is_nan: bool = False) -> list[float]:
        elements = self.elements()
        if len(elements) != count:
            raise self.error(f"expected {count} numbers, got {len(elements)}")
        return [e.number(null_is_nan=null_is_nan) for e in elements]

    def lat_lon(self) -> tuple[float, float]:
        lat, lon = self.numbers(2)
        self.check_lat_lon(lat, lon)
        return lat, lon

    def check_lat_lon(self, lat: float, lon: float) -> None:
        if not abs(lat) <= 90.0:
            raise self.error(f"latitude {lat} out of range [-90, 90] deg")
        if not abs(lon) <= 180.0:
            raise self.error(f"longitude {lon} out of range [-180, 180] deg")

    def version(self, expected: int) -> None:
        node = self.key("version")
        assert node is not None
        if node.integer() != expected:
            raise node.error(f"version {node.value!r} not supported, expected {expected}")


def _item_or_error(node: _Json, **kwargs: object) -> MissionItem:
    try:
        return MissionItem.from_params(**kwargs)  # type: ignore[arg-type]
    except MissionItemError as exc:
        raise node.error(str(exc)) from None


def parse_plan(text: str, *, source: str = "<string>") -> MissionFile:
    """Parse a QGroundControl ``.plan`` (JSON) text.

    Parameters
    ----------
    text : str
        File contents.
    source : str
        File name used in error messages.

    Raises
    ------
    MissionFileError
        ``"<source>: <JSON path>: <what>"``, e.g. ``"a.plan: $.mission.items[2]: complex
        item type 'survey' is not supported"``; invalid JSON names line and column.
    """
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFileError(
            f"{source}, line {exc.lineno} column {exc.colno}: invalid JSON: {exc.msg}"
        ) from None
    root = _Json(data, "$", source)
    file_type = root.key("fileType")
    assert file_type is not None
    if file_type.string() != "Plan":
        raise file_type.error(f"fileType must be 'Plan', got {file_type.value!r}")
    root.version(_PLAN_FILE_VERSION)
    return MissionFile(
        mission=_plan_mission(root), fence=_plan_fence(root), rally=_plan_rally(root)
    )


def _plan_mission(root: _Json) -> tuple[MissionItem, ...]:
    """The ``mission`` of a .plan: the planned home as item 0, then its SimpleItems."""
    mission_node = root.key("mission")
    assert mission_node is not None
    mission_node.version(_PLAN_MISSION_VERSION)
    mission: list[MissionItem] = []
    home_node = mission_node.key("plannedHomePosition", optional=True)
    if home_node is not None:
        lat, lon, alt = home_node.numbers(3)
        home_node.check_lat_lon(lat, lon)
        mission.append(
            _item_or_error(
                home_node,
                seq=0,
                frame=mavlink.MAV_FRAME_GLOBAL,
                command=mavlink.MAV_CMD_NAV_WAYPOINT,
                params=(0.0, 0.0, 0.0, 0.0, lat, lon, alt),
                current=0,
                autocontinue=1,
            )
        )
    items_node = mission_node.key("items")
    assert items_node is not None
    for node in items_node.elements():
        kind_node = node.key("type")
        assert kind_node is not None
        kind = kind_node.string()
        if kind == "ComplexItem":
            complex_node = node.key("complexItemType", optional=True)
            name = complex_node.value if complex_node is not None else None
            raise node.error(f"complex item type {name!r} is not supported (SimpleItem only)")
        if kind != "SimpleItem":
            raise kind_node.error(f"unknown item type {kind!r}")
        frame_node, command_node, params_node, auto_node = (
            node.key(k) for k in ("frame", "command", "params", "autoContinue")
        )
        assert frame_node and command_node and params_node and auto_node
        frame = frame_node.integer()
        params = params_node.numbers(7, null_is_nan=True)
        if frame in GLOBAL_FRAMES:
            params_node.check_lat_lon(params[4], params[5])
        mission.append(
            _item_or_error(
                node,
                seq=len(mission),
                frame=frame,
                command=command_node.integer(),
                params=params,
                current=0,
                autocontinue=int(auto_node.boolean()),
            )
        )
    if mission:
        # QGroundControl marks the first item (home for ArduPilot) current when it uploads.
        mission[0] = dataclasses.replace(mission[0], current=1)
    return tuple(mission)


def _plan_fence(root: _Json) -> tuple[MissionItem, ...]:
    """The ``geoFence`` of a .plan: its polygons' vertices, then its circles."""
    fence: list[MissionItem] = []
    fence_node = root.key("geoFence", optional=True)
    if fence_node is not None:
        fence_node.version(_PLAN_GEOFENCE_VERSION)
        polygons = fence_node.key("polygons", optional=True)
        for polygon_node in polygons.elements() if polygons is not None else []:
            inclusion_node, vertices_node = (polygon_node.key(k) for k in ("inclusion", "polygon"))
            assert inclusion_node and vertices_node
            command = _POLY_INCL if inclusion_node.boolean() else _POLY_EXCL
            vertices = vertices_node.elements()
            if len(vertices) < 3:
                raise vertices_node.error(f"a polygon needs >= 3 vertices, got {len(vertices)}")
            for vertex in vertices:
                lat, lon = vertex.lat_lon()
                fence.append(
                    _item_or_error(
                        vertex,
                        seq=len(fence),
                        frame=mavlink.MAV_FRAME_GLOBAL,
                        command=command,
                        params=(float(len(vertices)), 0.0, 0.0, 0.0, lat, lon, 0.0),
                        mission_type=MAV_MISSION_TYPE_FENCE,
                    )
                )
        circles = fence_node.key("circles", optional=True)
        for circle_node in circles.elements() if circles is not None else []:
            inclusion_node, shape = (circle_node.key(k) for k in ("inclusion", "circle"))
            assert inclusion_node and shape
            center_node, radius_node = (shape.key(k) for k in ("center", "radius"))
            assert center_node and radius_node
            lat, lon = center_node.lat_lon()
            radius = radius_node.number()
            if not (math.isfinite(radius) and radius > 0):
                raise radius_node.error(f"radius must be > 0 m, got {radius}")
            fence.append(
                _item_or_error(
                    circle_node,
                    seq=len(fence),
                    frame=mavlink.MAV_FRAME_GLOBAL,
                    command=_CIRCLE_INCL if inclusion_node.boolean() else _CIRCLE_EXCL,
                    params=(radius, 0.0, 0.0, 0.0, lat, lon, 0.0),
                    mission_type=MAV_MISSION_TYPE_FENCE,
                )
            )
    return tuple(fence)


def _plan_rally(root: _Json) -> tuple[MissionItem, ...]:
    """The ``rallyPoints`` of a .plan."""
    rally: list[MissionItem] = []
    rally_node = root.key("rallyPoints", optional=True)
    if rally_node is not None:
        rally_node.version(_PLAN_RALLY_VERSION)
        points = rally_node.key("points")
        assert points is not None
        for point in points.elements():
            lat, lon, alt = point.numbers(3)
            point.check_lat_lon(lat, lon)
            rally.append(
                _item_or_error(
                    point,
                    seq=len(rally),
                    frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                    command=_RALLY,
                    params=(0.0, 0.0, 0.0, 0.0, lat, lon, alt),
                    mission_type=MAV_MISSION_TYPE_RALLY,
                )
            )
    return tuple(rally)


def _json_number(value: float) -> float | int | None:
    if math.isnan(value):
        return None  # QGroundControl writes NaN parameters as null
    return int(value) if value.is_integer() and abs(value) < 1e15 else value


def format_plan(
    contents: MissionFile,
    *,
    planned_home: tuple[float, float, float] | None = None,
    cruise_speed_mps: float = 2.0,
    source: str = "<plan>",
) -> str:
    """QGroundControl ``.plan`` JSON text for ``contents``.

    Parameters
    ----------
    contents : MissionFile
        A home item at mission seq 0 (see ``split_home``) becomes plannedHomePosition.
    planned_home : (lat [deg], lon [deg], alt AMSL [m]), optional
        Needed when the mission has no home item (e.g. a MAVSDK-style mission): a .plan
        always has a home, and reading the file back then gives a home item first.
    cruise_speed_mps : float
        Written as cruiseSpeed and hoverSpeed (QGroundControl display only) [m/s].
    source : str
        Name used in error messages.

    Raises
    ------
    MissionFileError
        No home position, or fence/rally items that the format cannot represent
        (an unsupported fence command, a polygon cut short).
    """
    home, nav_items = split_home(contents.mission)
    if home is not None:
        home_position = [home.latitude_deg, home.longitude_deg, _json_number(home.z)]
    elif planned_home is not None:
        home_position = list(planned_home)
    elif not contents.mission:
        home_position = [0, 0, 0]
    else:
        raise MissionFileError(
            f"{source}: the mission has no home item at seq 0 and no planned_home was given; "
            "a .plan needs a planned home position"
        )
    items_json = []
    for jump_id, item in enumerate(nav_items, start=1):
        items_json.append(
            {
                "autoContinue": bool(item.autocontinue),
                "command": item.command,
                "doJumpId": jump_id,
                "frame": item.frame,
                "params": [_json_number(v) for v in item.params()],
                "type": "SimpleItem",
            }
        )
    polygons_json, circles_json = _fence_json(contents.fence, source)
    plan = {
        "fileType": "Plan",
        "geoFence": {"circles": circles_json, "polygons": polygons_json, "version": 2},
        "groundStation": "otter-sitl",
        "mission": {
            "cruiseSpeed": cruise_speed_mps,
            "firmwareType": mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": cruise_speed_mps,
            "items": items_json,
            "plannedHomePosition": home_position,
            "vehicleType": mavlink.MAV_TYPE_SURFACE_BOAT,
            "version": _PLAN_MISSION_VERSION,
        },
        "rallyPoints": {
            "points": [
                [item.latitude_deg, item.longitude_deg, _json_number(item.z)]
                for item in contents.rally
            ],
            "version": _PLAN_RALLY_VERSION,
        },
        "version": _PLAN_FILE_VERSION,
    }
    return json.dumps(plan, indent=4, allow_nan=False) + "\n"


def _fence_json(fence: Sequence[MissionItem], source: str) -> tuple[list, list]:
    polygons: list[dict] = []
    circles: list[dict] = []
    index = 0
    while index < len(fence):
        item = fence[index]
        if item.command in (_POLY_INCL, _POLY_EXCL):
            count = int(item.param1)
            vertices = fence[index : index + count]
            if (
                count < 3
                or len(vertices) < count
                or any(v.command != item.command for v in vertices)
            ):
                raise MissionFileError(
                    f"{source}: fence seq {item.seq}: polygon of {count} vertices is incomplete"
                )
            polygons.append(
                {
                    "inclusion": item.command == _POLY_INCL,
                    "polygon": [[v.latitude_deg, v.longitude_deg] for v in vertices],
                    "version": 1,
                }
            )
            index += count
        elif item.command in (_CIRCLE_INCL, _CIRCLE_EXCL):
            circles.append(
                {
                    "circle": {
                        "center": [item.latitude_deg, item.longitude_deg],
                        "radius": _json_number(item.param1),
                    },
                    "inclusion": item.command == _CIRCLE_INCL,
                    "version": 1,
                }
            )
            index += 1
        else:
            raise MissionFileError(
                f"{source}: fence seq {item.seq}: command {item.command} has no .plan form"
            )
    return polygons, circles
