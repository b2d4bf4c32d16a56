"""The simulated world of one run, read from a TOML file in ``missions/``.

A scenario says where the boat starts (thesis ch. 5: on the first waypoint of the path, at the
desired surge speed), the ocean current statistics (thesis 4.3), the sensors' rates and noise
(thesis 4.2, Table 4.1), GNSS outages, obstacles, the dock and the shore point the current
decays toward, and the random seed. Degrees appear only in the file; a :class:`Scenario` holds
radians. Every key is checked: an unknown key, a wrong type or an out-of-range value raises
:class:`ScenarioError` naming the file, the dotted key (``gnss.rate_hz``) and what was expected.

File layout (every section and key optional; defaults in brackets)::

    name = "thesis_case1"          # ["default"]
    seed = 1                       # [0], integer >= 0
    h_s = 0.02                     # plant step [s] [0.02], a whole number of microseconds
    description = "..."            # free text, ignored

    [origin]    lat_deg, lon_deg, alt_m        [63.4389, 10.3985, 0.0]
    [initial]   north_m, east_m, heading_deg, surge_mps     [0, 0, 0, 0]
    [current]   CurrentParameters fields; beta_c0_deg and sigma_beta_degps in degrees
                [no section: no current]
    [thrusters] T_n_s                           [0.0]
    [imu]       ImuParameters fields; *_degps_rthz / *_degps in degrees
    [gnss]      GnssParameters fields; heading_sigma_deg, roll_pitch_sigma_deg in degrees,
                outages_s = [[start_s, end_s], ...]
    [[obstacles]] north_m, east_m, radius_m     (any number of circles; centre at t = 0)
                north_mps, east_mps             [0, 0] constant velocity of the centre, NED
    [radar]     RadarParameters fields: enabled, rate_hz, range_m, min_range_m, range_sigma_m
                [true, 5 Hz, 50 m, 0.5 m, 0.1 m]
    [dock]      north_m, east_m, heading_deg, quay_offset_m, quay_length_m    [no dock]
    [dock_camera] DockCameraParameters fields; *_rad fields in degrees (fov_half_deg, ...),
                outages_s = [[start_s, end_s], ...]
    [shore]     north_m, east_m                 [the dock position; none without a dock]

Sensor periods (1 / rate_hz) must be whole multiples of h_s (the radar's only when enabled).
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from plant.dock_camera import DockCameraParameters
from plant.environment import CurrentParameters
from plant.geodesy import wrap_pi
from plant.radar import RadarParameters
from plant.sensors import GnssParameters, ImuParameters

__all__ = [
    "DockPose",
    "InitialPose",
    "Obstacle",
    "Scenario",
    "ScenarioError",
    "ShorePoint",
    "load_scenario",
]


class ScenarioError(ValueError):
    """A scenario file or value is invalid; the message names the file and the key."""


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _finite(source: str, key: str, value: object) -> float:
    if not (_is_number(value) and math.isfinite(value)):
        raise ScenarioError(f"{source}: {key}: expected a finite number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class InitialPose:
    """Initial pose and speed of the boat.

    Attributes
    ----------
    north_m, east_m : float
        Position in the scenario's NED frame [m].
    heading_rad : float
        Heading psi [rad], NED, wrapped to (-pi, pi].
    surge_mps : float
        Initial surge speed u [m/s], finite (sway, heave and rates start at zero).
    """

    north_m: float = 0.0
    east_m: float = 0.0
    heading_rad: float = 0.0
    surge_mps: float = 0.0

    def __post_init__(self) -> None:
        for name in ("north_m", "east_m", "heading_rad", "surge_mps"):
            _finite("InitialPose", name, getattr(self, name))
        psi = float(self.heading_rad)
        if not -math.pi < psi <= math.pi:
            object.__setattr__(self, "heading_rad", wrap_pi(psi))


@dataclass(frozen=True)
class Obstacle:
    """A circular obstacle: centre north/east [m] in NED at t = 0, radius_m [m] > 0, and the
    constant velocity of its centre north_mps/east_mps [m/s] in NED (0: static)."""

    north_m: float
    east_m: float
    radius_m: float
    north_mps: float = 0.0
    east_mps: float = 0.0

    def __post_init__(self) -> None:
        for name in ("north_m", "east_m", "north_mps", "east_mps"):
            _finite("Obstacle", name, getattr(self, name))
        if _finite("Obstacle", "radius_m", self.radius_m) <= 0.0:
            raise ScenarioError(f"Obstacle: radius_m: expected > 0, got {self.radius_m!r}")


@dataclass(frozen=True)
class DockPose:
    """The berth and its quay.

    Attributes
    ----------
    north_m, east_m : float
        The berth point [m], NED: where the boat's origin CO is when docked.
    heading_rad : float
        Heading of a docked boat [rad], NED: the boat docks bow first, along this heading.
    quay_offset_m : float
        Distance from the berth point to the quay face along the heading [m], > 0 (default
        1.0: the Otter's bow, L/2 ahead of CO, touches the face on the berth). The marker board
        hangs on the face, on the approach line.
    quay_length_m : float
        Length of the quay face across the approach line [m], > 0, centred on it; the quay is a
        solid block QUAY_DEPTH_M deep behind the face.
    """

    north_m: float
    east_m: float
    heading_rad: float = 0.0
    quay_offset_m: float = 1.0
    quay_length_m: float = 10.0

    def __post_init__(self) -> None:
        for name in ("north_m", "east_m", "heading_rad", "quay_offset_m", "quay_length_m"):
            _finite("DockPose", name, getattr(self, name))
        for name in ("quay_offset_m", "quay_length_m"):
            if getattr(self, name) <= 0.0:
                raise ScenarioError(
                    f"DockPose: {name}: expected > 0 m, got {getattr(self, name)!r}"
                )


@dataclass(frozen=True)
class ShorePoint:
    """The shore point the current decays toward: north/east [m] in NED."""

    north_m: float
    east_m: float

    def __post_init__(self) -> None:
        _finite("ShorePoint", "north_m", self.north_m)
        _finite("ShorePoint", "east_m", self.east_m)


def _period_steps(source: str, key: str, rate_hz: float, h_s: float) -> int:
    steps = 1.0 / (rate_hz * h_s)
    n = round(steps)
    if n < 1 or abs(steps - n) > 1e-9 * max(1.0, steps):
        raise ScenarioError(
            f"{source}: {key}: expected a period 1/rate_hz that is a whole multiple of "
            f"h_s = {h_s!r} s, got rate_hz = {rate_hz!r} (period = {steps:.6g} steps)"
        )
    return n


@dataclass(frozen=True)
class Scenario:
    """One simulated world (see the module docstring for the file format).

    Attributes
    ----------
    name : str
        Scenario name.
    seed : int
        Random seed, >= 0; every Generator of the run is spawned from it.
    h_s : float
        Plant integration step [s], in (0, 1], a whole number of microseconds.
    origin_lat_rad, origin_lon_rad : float
        WGS-84 latitude/longitude of the NED origin [rad].
    origin_alt_m : float
        Altitude of the origin [m], positive up.
    initial : InitialPose
        Initial pose and surge speed.
    current : CurrentParameters
        Ocean current statistics (V_c0 [m/s], beta_c0 [rad], ...).
    thruster_T_n_s : float
        Propeller shaft time constant [s], >= 0 (0 = instantaneous, as in the thesis).
    imu : ImuParameters
        IMU rate and noise.
    gnss : GnssParameters
        GNSS/INS rate, noise and outage windows.
    obstacles : tuple of Obstacle
        Circular obstacles, static or moving (:mod:`plant.obstacles`).
    radar : RadarParameters
        The radar that sees them (:mod:`plant.radar`).
    dock : DockPose or None
        The berth, if any.
    shore : ShorePoint or None
        The shore point for the current decay; None = the dock position (no shore without a
        dock). See :attr:`shore_point`.
    source : str
        Where the scenario came from (the file path), used in error messages.
    dock_camera : DockCameraParameters
        The dock camera (used only with a dock): rate, range, field of view, noise, dropouts.

    Use :func:`dataclasses.replace` or :meth:`with_overrides` for variations; both validate.
    """

    name: str = "default"
    seed: int = 0
    h_s: float = 0.02
    origin_lat_rad: float = math.radians(63.4389)
    origin_lon_rad: float = math.radians(10.3985)
    origin_alt_m: float = 0.0
    initial: InitialPose = field(default_factory=InitialPose)
    current: CurrentParameters = field(
        default_factory=lambda: CurrentParameters(V_c0=0.0, fixed=True)
    )
    thruster_T_n_s: float = 0.0
    imu: ImuParameters = field(default_factory=ImuParameters)
    gnss: GnssParameters = field(default_factory=GnssParameters)
    obstacles: tuple[Obstacle, ...] = ()
    radar: RadarParameters = field(default_factory=RadarParameters)
    dock: DockPose | None = None
    shore: ShorePoint | None = None
    source: str = "<scenario>"
    dock_camera: DockCameraParameters = field(default_factory=DockCameraParameters)

    def __post_init__(self) -> None:
        src = self.source
        if not isinstance(self.name, str):
            raise ScenarioError(f"{src}: name: expected a string, got {self.name!r}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ScenarioError(f"{src}: seed: expected an integer >= 0, got {self.seed!r}")
        h = _finite(src, "h_s", self.h_s)
        if not 0.0 < h <= 1.0:
            raise ScenarioError(f"{src}: h_s: expected a step in (0, 1] s, got {self.h_s!r}")
        if abs(h * 1e6 - round(h * 1e6)) > 1e-6:
            raise ScenarioError(
                f"{src}: h_s: expected a whole number of microseconds, got {self.h_s!r}"
            )
        lat = _finite(src, "origin.lat_deg", self.origin_lat_rad)
        if abs(lat) > math.radians(89.0):
            raise ScenarioError(
                f"{src}: origin.lat_deg: expected a latitude within +-89 deg, "
                f"got {math.degrees(lat)!r}"
            )
        _finite(src, "origin.lon_deg", self.origin_lon_rad)
        _finite(src, "origin.alt_m", self.origin_alt_m)
        t_n = _finite(src, "thrusters.T_n_s", self.thruster_T_n_s)
        if t_n < 0.0:
            raise ScenarioError(
                f"{src}: thrusters.T_n_s: expected a time constant >= 0 s, got {t_n!r}"
            )
        for key, value, cls in (
            ("initial", self.initial, InitialPose),
            ("current", self.current, CurrentParameters),
            ("imu", self.imu, ImuParameters),
            ("gnss", self.gnss, GnssParameters),
            ("radar", self.radar, RadarParameters),
        ):
            if not isinstance(value, cls):
                raise ScenarioError(
                    f"{src}: {key}: expected a {cls.__name__}, got {type(value).__name__}"
                )
        if not all(isinstance(o, Obstacle) for o in self.obstacles):
            raise ScenarioError(f"{src}: obstacles: expected Obstacle objects")
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        if self.dock is not None and not isinstance(self.dock, DockPose):
            raise ScenarioError(f"{src}: dock: expected a DockPose, got {self.dock!r}")
        if self.shore is not None and not isinstance(self.shore, ShorePoint):
            raise ScenarioError(f"{src}: shore: expected a ShorePoint, got {self.shore!r}")
        _period_steps(src, "imu.rate_hz", self.imu.rate_hz, h)
        _period_steps(src, "gnss.rate_hz", self.gnss.rate_hz, h)
        if self.radar.enabled:
            _period_steps(src, "radar.rate_hz", self.radar.rate_hz, h)
        if not isinstance(self.dock_camera, DockCameraParameters):
            raise ScenarioError(f"{src}: dock_camera: expected a DockCameraParameters")
        _period_steps(src, "dock_camera.rate_hz", self.dock_camera.rate_hz, h)

    @property
    def h_usec(self) -> int:
        """Plant step [us]."""
        return round(self.h_s * 1e6)

    @property
    def imu_period_steps(self) -> int:
        """IMU period in plant steps, >= 1."""
        return _period_steps(self.source, "imu.rate_hz", self.imu.rate_hz, self.h_s)

    @property
    def gnss_period_steps(self) -> int:
        """GNSS period in plant steps, >= 1."""
        return _period_steps(self.source, "gnss.rate_hz", self.gnss.rate_hz, self.h_s)

    @property
    def radar_period_steps(self) -> int:
        """Radar period in plant steps, >= 1; 0 when the radar is off."""
        if not self.radar.enabled:
            return 0
        return _period_steps(self.source, "radar.rate_hz", self.radar.rate_hz, self.h_s)

    @property
    def dock_camera_period_steps(self) -> int:
        """Dock camera period in plant steps, >= 1."""
        return _period_steps(self.source, "dock_camera.rate_hz", self.dock_camera.rate_hz, self.h_s)

    @property
    def origin(self) -> tuple[float, float, float]:
        """(lat0_rad, lon0_rad, h0_m) of the NED origin."""
        return (self.origin_lat_rad, self.origin_lon_rad, self.origin_alt_m)

    @property
    def shore_point(self) -> ShorePoint | None:
        """The shore point in use: ``shore``, else the dock position, else None (open water)."""
        if self.shore is not None:
            return self.shore
        if self.dock is not None:
            return ShorePoint(self.dock.north_m, self.dock.east_m)
        return None

    def with_overrides(
        self,
        *,
        seed: int | None = None,
        V_c0: float | None = None,
        beta_c0: float | None = None,
        **scenario_fields: Any,
    ) -> Scenario:
        """A copy with a new seed and/or initial current, e.g. for a Monte-Carlo run.

        Parameters
        ----------
        seed : int, optional
            New random seed, >= 0.
        V_c0 : float, optional
            Initial current speed [m/s], within the scenario's [V_min, V_max].
        beta_c0 : float, optional
            Initial direction the current flows toward [rad].
        **scenario_fields
            Any other :class:`Scenario` field, passed to :func:`dataclasses.replace`.
        """
        changes = dict(scenario_fields)
        if seed is not None:
            changes["seed"] = seed
        current_changes = {}
        if V_c0 is not None:
            current_changes["V_c0"] = V_c0
        if beta_c0 is not None:
            current_changes["beta_c0"] = beta_c0
        if current_changes:
            try:
                changes["current"] = dataclasses.replace(
                    changes.get("current", self.current), **current_changes
                )
            except ValueError as exc:
                raise ScenarioError(f"{self.source}: current: {exc}") from exc
        return dataclasses.replace(self, **changes)


# ---------------------------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------------------------

_DEG_TO_RAD = math.pi / 180.0

# file key -> (dataclass field, factor); keys not listed are the field names, factor 1.
_CURRENT_KEYS = {
    "beta_c0_deg": ("beta_c0", _DEG_TO_RAD),
    "sigma_beta_degps": ("sigma_beta", _DEG_TO_RAD),
}


def _degree_keys(cls: type) -> dict[str, tuple[str, float]]:
    """File keys of a dataclass: fields with a ``_rad`` unit take degrees (``_deg``) in files."""
    keys: dict[str, tuple[str, float]] = {}
    for f in dataclasses.fields(cls):
        file_key, n = re.subn(r"_rad(?=ps|_|$)", "_deg", f.name, count=1)
        keys[file_key] = (f.name, _DEG_TO_RAD if n else 1.0)
    return keys


def _file_keys(cls: type) -> dict[str, tuple[str, float]]:
    if cls is CurrentParameters:
        keys = {f.name: (f.name, 1.0) for f in dataclasses.fields(cls)}
        for file_key, (name, factor) in _CURRENT_KEYS.items():
            del keys[name]
            keys[file_key] = (name, factor)
        return keys
    return _degree_keys(cls)


def _type_name(value: object) -> str:
    return {
        bool: "bool",
        int: "integer",
        float: "float",
        str: "string",
        list: "array",
        dict: "table",
    }.get(type(value), type(value).__name__)


def _convert(src: str, key: str, value: object, default: object, factor: float) -> object:
    """Check ``value`` against the type of the field's default and scale it."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ScenarioError(f"{src}: {key}: expected a bool, got {_type_name(value)} {value!r}")
        return value
    if isinstance(default, int | float):
        if not _is_number(value):
            raise ScenarioError(
                f"{src}: {key}: expected a number, got {_type_name(value)} {value!r}"
            )
        if not math.isfinite(value):
            raise ScenarioError(f"{src}: {key}: expected a finite number, got {value!r}")
        return float(value) * factor
    if isinstance(default, tuple):
        if not isinstance(value, list):
            raise ScenarioError(
                f"{src}: {key}: expected an array, got {_type_name(value)} {value!r}"
            )
        return value
    raise ScenarioError(f"{src}: {key}: unsupported field type {type(default).__name__}")


def _check_table(src: str, key: str, value: object) -> dict:
    if not isinstance(value, dict):
        raise ScenarioError(f"{src}: {key}: expected a table, got {_type_name(value)} {value!r}")
    return value


def _check_keys(src: str, section: str, table: dict, allowed: set[str]) -> None:
    for k in table:
        if k not in allowed:
            raise ScenarioError(
                f"{src}: {section}.{k}: unknown key; expected one of {', '.join(sorted(allowed))}"
            )


def _rewrap(src: str, section: str, exc: ValueError, names: dict[str, str]) -> ScenarioError:
    """Name the file key of a dataclass validation error (field name -> file key)."""
    message = str(exc)
    found = []
    for name in names:
        m = re.search(rf"\b{re.escape(name)}\b", message)
        if m is not None:
            found.append((m.start(), -len(name), name))
    if found:
        name = min(found)[2]  # the field the message is about comes first
        return ScenarioError(f"{src}: {section}.{names[name]}: {message}")
    return ScenarioError(f"{src}: {section}: {message}")


def _parameters(src: str, section: str, table: object, cls: type, **base: Any) -> Any:
    """Build a parameter dataclass from its TOML table, checking every key."""
    table = _check_table(src, section, table)
    keys = _file_keys(cls)
    _check_keys(src, section, table, set(keys))
    defaults = {**{f.name: f.default for f in dataclasses.fields(cls)}, **base}
    kwargs: dict[str, Any] = dict(base)
    for file_key, value in table.items():
        name, factor = keys[file_key]
        dotted = f"{section}.{file_key}"
        converted = _convert(src, dotted, value, defaults[name], factor)
        if name == "outages_s":
            converted = _outages(src, dotted, converted)
        elif name == "mag_field_ned_G":
            converted = tuple(_finite(src, f"{dotted}[{i}]", b) for i, b in enumerate(converted))
        kwargs[name] = converted
    try:
        return cls(**kwargs)
    except ValueError as exc:
        raise _rewrap(src, section, exc, {n: k for k, (n, _) in keys.items()}) from exc


def _outages(src: str, key: str, value: list) -> tuple[tuple[float, float], ...]:
    windows = []
    for i, window in enumerate(value):
        if not (isinstance(window, list) and len(window) == 2):
            raise ScenarioError(
                f"{src}: {key}[{i}]: expected [start_s, end_s], got {_type_name(window)} {window!r}"
            )
        start = _finite(src, f"{key}[{i}][0]", window[0])
        end = _finite(src, f"{key}[{i}][1]", window[1])
        if not 0.0 <= start < end:
            raise ScenarioError(
                f"{src}: {key}[{i}]: expected 0 <= start_s < end_s, got [{start!r}, {end!r}]"
            )
        windows.append((start, end))
    return tuple(windows)


def _record(src: str, key: str, table: object, spec: dict[str, float]) -> dict[str, float]:
    """A small record (pose, obstacle, ...) from a table: spec maps file key -> factor."""
    table = _check_table(src, key, table)
    _check_keys(src, key, table, set(spec))
    values = {}
    for k, factor in spec.items():
        if k in table:
            values[k] = _finite(src, f"{key}.{k}", table[k]) * factor
    return values


def _pose_fields(values: dict) -> dict:
    return {k.replace("_deg", "_rad"): v for k, v in values.items()}


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file.

    Parameters
    ----------
    path : str or Path
        The ``.toml`` file.

    Returns
    -------
    Scenario
        SI units and radians.

    Raises
    ------
    ScenarioError
        Unreadable or malformed TOML, an unknown key, a wrong type or an out-of-range value;
        the message names the file and the dotted key.
    """
    src = str(path)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except OSError as exc:
        raise ScenarioError(f"{src}: cannot read the scenario file: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{src}: not valid TOML: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{src}: not UTF-8 text at byte {exc.start}") from exc

    top = {
        "name",
        "seed",
        "h_s",
        "description",
        "origin",
        "initial",
        "current",
        "thrusters",
        "imu",
        "gnss",
        "obstacles",
        "radar",
        "dock",
        "dock_camera",
        "shore",
    }
    _check_keys_top(src, data, top)
    kwargs: dict[str, Any] = {"source": src}

    if "name" in data:
        if not isinstance(data["name"], str):
            raise ScenarioError(f"{src}: name: expected a string, got {data['name']!r}")
        kwargs["name"] = data["name"]
    else:
        kwargs["name"] = Path(src).stem
    if "description" in data and not isinstance(data["description"], str):
        raise ScenarioError(f"{src}: description: expected a string, got {data['description']!r}")
    if "seed" in data:
        seed = data["seed"]
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise ScenarioError(
                f"{src}: seed: expected an integer >= 0, got {_type_name(seed)} {seed!r}"
            )
        kwargs["seed"] = seed
    if "h_s" in data:
        kwargs["h_s"] = _finite(src, "h_s", data["h_s"])
        if kwargs["h_s"] <= 0.0:
            raise ScenarioError(f"{src}: h_s: expected a step > 0 s, got {data['h_s']!r}")

    if "origin" in data:
        o = _record(src, "origin", data["origin"], {"lat_deg": 1.0, "lon_deg": 1.0, "alt_m": 1.0})
        if "lat_deg" in o:
            if abs(o["lat_deg"]) > 89.0:
                raise ScenarioError(
                    f"{src}: origin.lat_deg: expected a latitude within +-89 deg, got "
                    f"{o['lat_deg']!r}"
                )
            kwargs["origin_lat_rad"] = math.radians(o["lat_deg"])
        if "lon_deg" in o:
            if not -180.0 <= o["lon_deg"] <= 180.0:
                raise ScenarioError(
                    f"{src}: origin.lon_deg: expected a longitude in [-180, 180] deg, got "
                    f"{o['lon_deg']!r}"
                )
            kwargs["origin_lon_rad"] = math.radians(o["lon_deg"])
        if "alt_m" in o:
            kwargs["origin_alt_m"] = o["alt_m"]

    if "initial" in data:
        v = _record(
            src,
            "initial",
            data["initial"],
            {"north_m": 1.0, "east_m": 1.0, "heading_deg": _DEG_TO_RAD, "surge_mps": 1.0},
        )
        kwargs["initial"] = InitialPose(**_pose_fields(v))

    if "current" in data:
        # An absent section means no current; a present one starts from the model defaults.
        kwargs["current"] = _parameters(src, "current", data["current"], CurrentParameters)

    if "thrusters" in data:
        t = _check_table(src, "thrusters", data["thrusters"])
        _check_keys(src, "thrusters", t, {"T_n_s"})
        if "T_n_s" in t:
            T_n = _finite(src, "thrusters.T_n_s", t["T_n_s"])
            if T_n < 0.0:
                raise ScenarioError(
                    f"{src}: thrusters.T_n_s: expected a time constant >= 0 s, got {T_n!r}"
                )
            kwargs["thruster_T_n_s"] = T_n

    if "imu" in data:
        kwargs["imu"] = _parameters(src, "imu", data["imu"], ImuParameters)
    if "gnss" in data:
        kwargs["gnss"] = _parameters(src, "gnss", data["gnss"], GnssParameters)

    if "obstacles" in data:
        obstacles = data["obstacles"]
        if not isinstance(obstacles, list):
            raise ScenarioError(
                f"{src}: obstacles: expected an array of tables ([[obstacles]]), got "
                f"{_type_name(obstacles)}"
            )
        built = []
        for i, item in enumerate(obstacles):
            key = f"obstacles[{i}]"
            spec = {
                "north_m": 1.0,
                "east_m": 1.0,
                "radius_m": 1.0,
                "north_mps": 1.0,
                "east_mps": 1.0,
            }
            v = _record(src, key, item, spec)
            for k in ("north_m", "east_m", "radius_m"):
                if k not in v:
                    raise ScenarioError(f"{src}: {key}.{k}: missing; expected a number")
            if v["radius_m"] <= 0.0:
                raise ScenarioError(
                    f"{src}: {key}.radius_m: expected a radius > 0 m, got {v['radius_m']!r}"
                )
            built.append(Obstacle(**v))
        kwargs["obstacles"] = tuple(built)
    if "radar" in data:
        kwargs["radar"] = _parameters(src, "radar", data["radar"], RadarParameters)

    if "dock" in data:
        spec = {
            "north_m": 1.0,
            "east_m": 1.0,
            "heading_deg": _DEG_TO_RAD,
            "quay_offset_m": 1.0,
            "quay_length_m": 1.0,
        }
        v = _record(src, "dock", data["dock"], spec)
        for k in ("north_m", "east_m"):
            if k not in v:
                raise ScenarioError(f"{src}: dock.{k}: missing; expected a number")
        try:
            kwargs["dock"] = DockPose(**_pose_fields(v))
        except ScenarioError as exc:
            raise ScenarioError(f"{src}: dock: {exc}") from exc
    if "dock_camera" in data:
        kwargs["dock_camera"] = _parameters(
            src, "dock_camera", data["dock_camera"], DockCameraParameters
        )
    if "shore" in data:
        v = _record(src, "shore", data["shore"], {"north_m": 1.0, "east_m": 1.0})
        for k in ("north_m", "east_m"):
            if k not in v:
                raise ScenarioError(f"{src}: shore.{k}: missing; expected a number")
        kwargs["shore"] = ShorePoint(**v)

    return Scenario(**kwargs)


def _check_keys_top(src: str, data: dict, allowed: set[str]) -> None:
    for k in data:
        if k not in allowed:
            raise ScenarioError(
                f"{src}: {k}: unknown key; expected one of {', '.join(sorted(allowed))}"
            )
