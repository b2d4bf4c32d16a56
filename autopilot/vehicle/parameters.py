"""The autopilot's parameter table: every tunable declared once, validated, immutable.

A parameter is what a ground station can read and write with the MAVLink parameter
protocol (https://mavlink.io/en/services/parameter.html): a name of at most 16 characters
(ArduPilot style, upper case with underscores), a MAV_PARAM_TYPE and a value carried in a
float32 field. The declared set is fixed when the table is built, because QGroundControl,
MAVProxy and MAVSDK cache the list (count and indices) after the first download; only values
change afterwards, and every new value is checked against the declaration first.

Controller gains default to the thesis' tuning (Tables 4.2-4.5, section 4.5-4.6) unless the
control code passes model-derived defaults (pole placement (4.10) from the vessel model) to
:func:`default_parameter_specs`. All units are SI with angles in radians (rad, rad/s,
rad/s^2); unlike ArduPilot, no parameter here is in degrees or centi-units.

Run ``python -m autopilot.vehicle.parameters --markdown`` to print the documentation table
(saved as ``docs/parameters.md``; a test keeps the two equal).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import re
import sys
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from enum import IntEnum
from types import MappingProxyType

import numpy as np

__all__ = [
    "COURSE_CONTROLLER_VALUES",
    "MODEL_DERIVED_NAMES",
    "MavParamType",
    "ParameterError",
    "ParameterSpec",
    "ParameterTable",
    "RestoredParameters",
    "default_parameter_specs",
    "main",
    "render_markdown",
]

NAME_MAX_LEN = 16  # MAVLink param_id is char[16], not NUL-terminated at 16 characters
_NAME_PATTERN = re.compile(r"^[A-Z][A-Z0-9_]*$")

# Integers travel C-cast in the float32 field (ArduPilot encoding), so INT32 values are
# exact only up to 2**24; larger magnitudes are refused at declaration.
_FLOAT32_EXACT_INT = 2**24


class MavParamType(IntEnum):
    """The MAV_PARAM_TYPE values this table uses (values as in MAVLink common.xml)."""

    UINT8 = 1
    INT8 = 2
    INT32 = 6
    REAL32 = 9


_INT_LIMITS: dict[MavParamType, tuple[int, int]] = {
    MavParamType.UINT8: (0, 255),
    MavParamType.INT8: (-128, 127),
    MavParamType.INT32: (-_FLOAT32_EXACT_INT, _FLOAT32_EXACT_INT),
}


class ParameterError(ValueError):
    """A parameter declaration or value is invalid; the message names the parameter,
    the expected and the actual value."""


def as_float32(value: float) -> float:
    """Round ``value`` to the nearest float32 and return it as a Python float.

    REAL32 values are stored this way so that the PARAM_VALUE echo of a PARAM_SET is
    bit-equal to what the ground station sent.
    """
    return float(np.float32(value))


def _format_number(value: float | int) -> str:
    if isinstance(value, int):
        return str(value)
    return f"{value:.7g}"


@dataclass(frozen=True)
class ParameterSpec:
    """The declaration of one parameter.

    Parameters
    ----------
    name : str
        1..16 characters, ``[A-Z][A-Z0-9_]*`` (the MAVLink param_id).
    mav_type : MavParamType
        Wire type; integer types are C-cast into the float32 field.
    default, minimum, maximum : float
        Default and inclusive range, in ``unit``. Integral for integer types; REAL32 values
        are rounded to float32 on construction.
    unit : str
        SI unit ("m", "m/s", "rad/s", ...), "" for dimensionless values and enums.
    description : str
        What the parameter does, where in the thesis it comes from, what 0 means.
    values : Mapping[int, str] or None
        For enumerations: every allowed value and its meaning; the range is then
        ``min(values)..max(values)`` and only listed values are accepted.
    reboot_required : bool
        The value is read at start-up only (for example the system id).
    config : str or None
        Where the value goes in ``autopilot.vehicle.configuration.AutopilotConfiguration``:
        ``"block.field"`` (``"stc.alpha_max"``), a field of a nested block
        (``"avoidance.replan.cell_m"``) or a top-level ``"field"``; the same path gives the
        model-derived default back. None: read by name where it is used (the system id).
    to_config : callable or None
        Stored value -> configuration value where it is not the number itself (an enumeration
        to its name, a flag to bool, a limit floored above 0).
    equation : str or None
        The thesis equation(s) the parameter appears in, as the controllers' comments cite
        them: ``"(3.74a)"``.
    """

    name: str
    mav_type: MavParamType
    default: float
    minimum: float
    maximum: float
    unit: str
    description: str
    values: Mapping[int, str] | None = None
    reboot_required: bool = False
    config: str | None = None
    to_config: Callable[[float | int], object] | None = field(
        default=None, repr=False, compare=False
    )
    equation: str | None = None
    _allowed: frozenset[int] | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not 1 <= len(self.name) <= NAME_MAX_LEN:
            raise ParameterError(
                f"parameter name: expected 1..{NAME_MAX_LEN} characters, got {self.name!r}"
                f" ({len(self.name) if isinstance(self.name, str) else type(self.name).__name__})"
            )
        if not _NAME_PATTERN.match(self.name):
            raise ParameterError(
                f"parameter name: expected upper case letters, digits and '_' starting with a"
                f" letter, got {self.name!r}"
            )
        try:
            mav_type = MavParamType(self.mav_type)
        except ValueError:
            raise ParameterError(
                f"parameter {self.name} mav_type: expected one of"
                f" {[t.name for t in MavParamType]}, got {self.mav_type!r}"
            ) from None
        object.__setattr__(self, "mav_type", mav_type)
        if not self.description.strip():
            raise ParameterError(
                f"parameter {self.name} description: expected text, got {self.description!r}"
            )
        if self.values is not None:
            self._declare_enumeration()
        for field_name in ("default", "minimum", "maximum"):
            object.__setattr__(
                self, field_name, self._declared_number(field_name, getattr(self, field_name))
            )
        if not self.minimum <= self.maximum:
            raise ParameterError(
                f"parameter {self.name} range: expected minimum <= maximum,"
                f" got [{self.minimum}, {self.maximum}]"
            )
        if not self.minimum <= self.default <= self.maximum:
            raise ParameterError(
                f"parameter {self.name} default: expected a value in"
                f" [{_format_number(self.minimum)}, {_format_number(self.maximum)}],"
                f" got {_format_number(self.default)}"
            )
        if self._allowed is not None and self.default not in self._allowed:
            raise ParameterError(
                f"parameter {self.name} default: expected one of {sorted(self._allowed)},"
                f" got {self.default}"
            )

    def _declare_enumeration(self) -> None:
        if self.mav_type is MavParamType.REAL32:
            raise ParameterError(
                f"parameter {self.name} values: expected an integer mav_type for an"
                f" enumeration, got REAL32"
            )
        if not self.values:
            raise ParameterError(f"parameter {self.name} values: expected at least one entry")
        for key, label in self.values.items():
            if not isinstance(key, int) or isinstance(key, bool) or not str(label).strip():
                raise ParameterError(
                    f"parameter {self.name} values: expected int -> non-empty label,"
                    f" got {key!r} -> {label!r}"
                )
        frozen = MappingProxyType(dict(sorted(self.values.items())))
        object.__setattr__(self, "values", frozen)
        object.__setattr__(self, "_allowed", frozenset(frozen))
        if self.minimum != min(frozen) or self.maximum != max(frozen):
            raise ParameterError(
                f"parameter {self.name} range: expected [{min(frozen)}, {max(frozen)}] to match"
                f" the enumeration, got [{self.minimum}, {self.maximum}]"
            )

    def _declared_number(self, field_name: str, value: object) -> float | int:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ParameterError(
                f"parameter {self.name} {field_name}: expected a number,"
                f" got {type(value).__name__} {value!r}"
            )
        if not math.isfinite(value):
            raise ParameterError(
                f"parameter {self.name} {field_name}: expected a finite number, got {value}"
            )
        if self.mav_type is MavParamType.REAL32:
            return as_float32(value)
        if value != int(value):
            raise ParameterError(
                f"parameter {self.name} {field_name}: expected an integer for"
                f" {self.mav_type.name}, got {value}"
            )
        low, high = _INT_LIMITS[self.mav_type]
        if not low <= value <= high:
            raise ParameterError(
                f"parameter {self.name} {field_name}: expected {low}..{high} for"
                f" {self.mav_type.name}, got {int(value)}"
            )
        return int(value)

    @property
    def is_integer(self) -> bool:
        """True for UINT8, INT8 and INT32 parameters."""
        return self.mav_type is not MavParamType.REAL32

    def coerce(self, value: object) -> float | int:
        """Check ``value`` against this declaration and return it as stored.

        Parameters
        ----------
        value : float or int
            Requested value in ``unit`` (for example the float32 field of a PARAM_SET).

        Returns
        -------
        int or float
            An ``int`` for integer types, the float32-rounded value for REAL32.

        Raises
        ------
        ParameterError
            Not a number, NaN or infinite, not integral for an integer type, outside
            ``[minimum, maximum]`` or not one of ``values``.
        """
        if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
            raise ParameterError(
                f"parameter {self.name}: expected a number, got {type(value).__name__} {value!r}"
            )
        number = float(value)
        if not math.isfinite(number):
            raise ParameterError(f"parameter {self.name}: expected a finite number, got {number}")
        if self.is_integer:
            if number != math.floor(number):
                raise ParameterError(
                    f"parameter {self.name}: expected an integer ({self.mav_type.name}),"
                    f" got {number:g}"
                )
            stored: float | int = int(number)
        else:
            stored = as_float32(number)
        if not self.minimum <= stored <= self.maximum:
            raise ParameterError(
                f"parameter {self.name}: expected a value in [{_format_number(self.minimum)},"
                f" {_format_number(self.maximum)}] {self.unit}".rstrip()
                + f", got {_format_number(stored)}"
            )
        if self._allowed is not None and stored not in self._allowed:
            allowed = ", ".join(f"{k} {v}" for k, v in self.values.items())  # type: ignore[union-attr]
            raise ParameterError(f"parameter {self.name}: expected one of {allowed}, got {stored}")
        return stored


@dataclass(frozen=True)
class RestoredParameters:
    """What :meth:`ParameterTable.restore` made of a stored parameter file.

    Attributes
    ----------
    table : ParameterTable
        Declared defaults overlaid with every stored value that is still valid.
    unknown : tuple[str, ...]
        Stored names this version does not declare (renamed or removed), sorted.
    rejected : Mapping[str, str]
        Declared names whose stored value is invalid now (range changed), with the reason;
        these keep their default.
    """

    table: ParameterTable
    unknown: tuple[str, ...]
    rejected: Mapping[str, str]


class ParameterTable:
    """An immutable set of declared parameters and their current values.

    Index order is alphabetical by name (as ArduPilot sends its list), stable for a given
    set of specs. :meth:`set` and :meth:`update` return a new table and leave this one
    unchanged, so a refused value can never leave a half-changed table behind.

    Parameters
    ----------
    specs : iterable of ParameterSpec
        The declared set; at least one, names unique.
    values : Mapping[str, float] or None
        Initial values overriding the defaults; every name must be declared.

    Raises
    ------
    ParameterError
        Empty or duplicate declarations, an unknown name or an invalid value.
    """

    __slots__ = ("_index", "_specs", "_values")

    def __init__(
        self, specs: Iterable[ParameterSpec], values: Mapping[str, float] | None = None
    ) -> None:
        ordered = tuple(sorted(specs, key=lambda s: s.name))
        if not ordered:
            raise ParameterError("parameter table: expected at least one spec, got none")
        seen: set[str] = set()
        for spec in ordered:
            if not isinstance(spec, ParameterSpec):
                raise ParameterError(
                    f"parameter table: expected ParameterSpec items, got {type(spec).__name__}"
                )
            if spec.name in seen:
                raise ParameterError(
                    f"parameter table: expected unique names, got {spec.name} twice"
                )
            seen.add(spec.name)
        self._specs: tuple[ParameterSpec, ...] = ordered
        self._index: Mapping[str, int] = MappingProxyType(
            {spec.name: i for i, spec in enumerate(ordered)}
        )
        defaults = {spec.name: spec.default for spec in ordered}
        self._values: Mapping[str, float | int] = MappingProxyType(defaults)
        if values:
            self._values = self._validated_overlay(values)

    @classmethod
    def _from_parts(
        cls,
        specs: tuple[ParameterSpec, ...],
        index: Mapping[str, int],
        values: Mapping[str, float | int],
    ) -> ParameterTable:
        table = cls.__new__(cls)
        table._specs = specs
        table._index = index
        table._values = values
        return table

    def _validated_overlay(self, changes: Mapping[str, object]) -> Mapping[str, float | int]:
        unknown = sorted(name for name in changes if name not in self._index)
        if unknown:
            raise ParameterError(
                f"unknown parameter(s) {', '.join(map(str, unknown))}: expected names declared"
                f" in the table ({len(self._specs)} parameters)"
            )
        merged = dict(self._values)
        for name, value in changes.items():
            merged[name] = self._specs[self._index[name]].coerce(value)
        return MappingProxyType(merged)

    # -- the declared set ----------------------------------------------------------------

    @property
    def specs(self) -> tuple[ParameterSpec, ...]:
        """The declarations in index order."""
        return self._specs

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names in index order (0..N-1)."""
        return tuple(spec.name for spec in self._specs)

    def __len__(self) -> int:
        return len(self._specs)

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def __iter__(self) -> Iterator[str]:
        return iter(self.names)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ParameterTable):
            return NotImplemented
        return self._specs == other._specs and dict(self._values) == dict(other._values)

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"ParameterTable({len(self._specs)} parameters)"

    def spec(self, name: str) -> ParameterSpec:
        """The declaration of ``name``; raises ParameterError if it is not declared."""
        return self._specs[self.index_of(name)]

    def index_of(self, name: str) -> int:
        """The param_index of ``name`` (0..N-1); raises ParameterError if undeclared."""
        try:
            return self._index[name]
        except KeyError:
            raise ParameterError(
                f"unknown parameter {name!r}: expected a name declared in the table"
                f" ({len(self._specs)} parameters)"
            ) from None

    def name_at(self, index: int) -> str:
        """The name at param_index ``index``; raises ParameterError outside 0..N-1."""
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(self):
            raise ParameterError(f"parameter index: expected 0..{len(self) - 1}, got {index!r}")
        return self._specs[index].name

    # -- values --------------------------------------------------------------------------

    def get(self, name: str) -> float | int:
        """The current value of ``name`` (int for integer types, float32-exact float)."""
        return self._values[self.spec(name).name]

    def set(self, name: str, value: float) -> ParameterTable:
        """A new table with ``name`` set to ``value``; this table is unchanged.

        Raises
        ------
        ParameterError
            Unknown name, NaN/inf, non-integer for an integer type, out of range.
        """
        spec = self.spec(name)
        stored = spec.coerce(value)
        values = dict(self._values)
        values[name] = stored
        return self._from_parts(self._specs, self._index, MappingProxyType(values))

    def update(self, changes: Mapping[str, float]) -> ParameterTable:
        """A new table with every value in ``changes`` set, all or nothing."""
        return self._from_parts(self._specs, self._index, self._validated_overlay(changes))

    def defaults(self) -> ParameterTable:
        """A table with the same declarations and every value at its default."""
        values = {spec.name: spec.default for spec in self._specs}
        return self._from_parts(self._specs, self._index, MappingProxyType(values))

    def to_dict(self) -> dict[str, float | int]:
        """Name -> value for persistence, in index order."""
        return {spec.name: self._values[spec.name] for spec in self._specs}

    @classmethod
    def from_dict(
        cls, specs: Iterable[ParameterSpec], values: Mapping[str, float]
    ) -> ParameterTable:
        """A table from ``specs`` with ``values`` applied strictly (unknown names raise)."""
        return cls(specs, values)

    def restore(self, stored: Mapping[str, object]) -> RestoredParameters:
        """Overlay values read back from storage, reporting what could not be applied.

        Unlike :meth:`update` this does not refuse the whole file for one stale entry: a file
        written by an older version may name a parameter that no longer exists or hold a
        value outside a narrowed range. Those are returned in ``unknown`` / ``rejected`` so
        the caller can say so; they are never silently dropped.
        """
        unknown = tuple(sorted(str(name) for name in stored if name not in self._index))
        rejected: dict[str, str] = {}
        accepted: dict[str, float | int] = {}
        for name, value in stored.items():
            if name not in self._index:
                continue
            try:
                accepted[name] = self.spec(name).coerce(value)
            except ParameterError as error:
                rejected[name] = str(error)
        values = dict(self._values)
        values.update(accepted)
        table = self._from_parts(self._specs, self._index, MappingProxyType(values))
        return RestoredParameters(table, unknown, MappingProxyType(rejected))


# -- the declared table ------------------------------------------------------------------

_R = MavParamType.REAL32
_I8 = MavParamType.INT8
_U8 = MavParamType.UINT8

_DISABLED_ENABLED = {0: "disabled", 1: "enabled"}

#: The CRS_CTRL parameter's value of each course controller, by the controller's name.
COURSE_CONTROLLER_VALUES: Mapping[str, int] = MappingProxyType({"pid": 0, "pidsmc": 1, "stc": 2})
_COURSE_CONTROLLER_NAMES = {value: name for name, value in COURSE_CONTROLLER_VALUES.items()}
#: SMC_BLAYER's values, named as ``PidSmcGains.boundary_layer`` names them.
_SMC_BOUNDARY_LAYERS = {0: "sigmoid", 1: "saturation"}


def _positive_limit(value: float) -> float:
    # 0 would divide by zero in the anti-windup bound: the smallest limit is 1e-6.
    return max(value, 1e-6)


def _system_specs() -> list[ParameterSpec]:
    return [
        ParameterSpec(
            "SYSID_THISMAV", _U8, 1, 1, 255, "",
            "MAVLink system id of this vehicle, used in every message it sends.",
            reboot_required=True,
        ),
        ParameterSpec(
            "SYSID_MYGCS", _U8, 255, 1, 255, "",
            "System id of the ground station whose HEARTBEAT keeps the GCS failsafe from"
            " triggering (as ArduPilot's SYSID_MYGCS); heartbeats of other systems do not.",
            config="failsafe.gcs_system_id",
        ),
        ParameterSpec(
            "ARMING_CHECK", _I8, 1, 0, 1, "",
            "Pre-arm checks (navigation filter trusted, valid mission) before arming;"
            " 0 skips them (bench tests only).",
            values=_DISABLED_ENABLED,
            config="failsafe.arming_check", to_config=bool,
        ),
    ]  # fmt: skip


def _guidance_specs() -> list[ParameterSpec]:
    return [
        ParameterSpec(
            "LOS_MODE", _I8, 0, 0, 1, "",
            "Path-following law: lookahead LOS (thesis 3.3, (3.31)) or integral LOS, which"
            " removes the steady cross-track offset caused by a current.",
            values={0: "LOS", 1: "ILOS"},
            config="los.integral", to_config=bool, equation="(3.31)",
        ),
        ParameterSpec(
            "LOS_LOOKAHEAD", _R, 4.0, 0.5, 50.0, "m",
            "Lookahead distance Delta of the LOS law (3.31a); the thesis uses 4 m, about two"
            " boat lengths.",
            config="los.lookahead_m", equation="(3.31a)",
        ),
        ParameterSpec(
            "LOS_ILOS_SIGMA", _R, 0.2, 0.0, 2.0, "",
            "ILOS integral gain (dimensionless) on the cross-track error; 0 makes ILOS"
            " equal to LOS. Used only when LOS_MODE = 1.",
            config="los.sigma",
        ),
        ParameterSpec(
            "WP_RADIUS", _R, 4.0, 0.5, 100.0, "m",
            "Waypoint acceptance radius R: the next leg starts once the boat is within R of"
            " the waypoint (thesis: 4 m).",
            config="los.acceptance_radius_m",
        ),
        ParameterSpec(
            "WP_SPEED", _R, 1.0, 0.2, 3.0, "m/s",
            "Cruise surge speed along the mission legs (thesis: 1 m/s).",
            config="cruise_speed_mps",
        ),
    ]  # fmt: skip


def _docking_specs() -> list[ParameterSpec]:
    return [
        ParameterSpec(
            "DOCK_RADIUS", _R, 25.0, 1.0, 200.0, "m",
            "Distance to the final waypoint / berth inside which the boat slows from"
            " WP_SPEED to DOCK_SPEED (docking phase).",
            config="docking.radius_m",
        ),
        ParameterSpec(
            "DOCK_SPEED", _R, 0.2, 0.05, 1.0, "m/s",
            "Surge speed of the final approach to the berth (thesis: 0.2 m/s).",
            config="docking.speed_mps",
        ),
        ParameterSpec(
            "DOCK_RETRIES", _I8, 2, 0, 5, "",
            "New docking attempts after an abort (back off along the approach line and try"
            " again); when they are used up the boat reports 'Dock failed' and goes HOLD.",
            config="docking.retries", to_config=int,
        ),
        ParameterSpec(
            "DOCK_LINE_LEN", _R, 10.0, 3.0, 50.0, "m",
            "Length of the approach line before the berth, along the berth heading"
            " (NAV_LAND param4); the boat lines up on it before the final approach.",
            config="docking.line_m",
        ),
        ParameterSpec(
            "DOCK_FINAL_DIST", _R, 4.0, 1.0, 20.0, "m",
            "Distance to the berth at which the final approach starts; inside it the boat"
            " aborts when off the approach line (DOCK_XTE_MAX, DOCK_HDG_MAX) or when the"
            " markers are lost for DOCK_LOST_S. Less than DOCK_LINE_LEN.",
            config="docking.final_m",
        ),
        ParameterSpec(
            "DOCK_XTE_MAX", _R, 0.75, 0.1, 5.0, "m",
            "Largest cross-track error from the approach line tolerated in the final approach.",
            config="docking.xte_max_m",
        ),
        ParameterSpec(
            "DOCK_HDG_MAX", _R, 1.047198, 0.05, 1.5, "rad",
            "Largest heading error from the berth heading tolerated in the final approach"
            " (the crab angle into a cross current counts).",
            config="docking.heading_max_rad",
        ),
        ParameterSpec(
            "DOCK_LOST_S", _R, 3.0, 0.5, 30.0, "s",
            "Longest dock camera marker loss tolerated in the final approach and on the berth"
            " once the markers were seen, counted while they should be in view (DOCK_CAM_FOV);"
            " a boat that never sees them docks on GNSS.",
            config="docking.lost_s",
        ),
    ]  # fmt: skip


def _berth_specs() -> list[ParameterSpec]:
    return [
        ParameterSpec(
            "DOCK_POS_TOL", _R, 0.15, 0.02, 1.0, "m",
            "Estimated distance from the berth point within which the boat counts as docked.",
            config="docking.pos_tol_m",
        ),
        ParameterSpec(
            "DOCK_HDG_TOL", _R, 0.05235988, 0.005, 0.5, "rad",
            "Heading error from the berth heading within which the boat counts as docked.",
            config="docking.heading_tol_rad",
        ),
        ParameterSpec(
            "DOCK_SETTLE_S", _R, 2.0, 0.0, 30.0, "s",
            "Time on the berth within DOCK_POS_TOL and DOCK_HDG_TOL, at rest, before"
            " 'Docked'.",
            config="docking.settle_s",
        ),
        ParameterSpec(
            "DOCK_HOLD_TIME", _R, 30.0, 5.0, 600.0, "s",
            "Longest time on the berth without settling before an abort (a boat at rest"
            " beside the berth, beyond DOCK_POS_TOL, aborts after 5 s). More than"
            " DOCK_SETTLE_S.",
            config="docking.hold_timeout_s",
        ),
        ParameterSpec(
            "DOCK_CAM_NSE", _R, 0.02, 0.001, 1.0, "m",
            "Dock camera position noise (1-sigma per axis) at zero distance, for the fusion"
            " of its berth fix with the navigation filter.",
            config="dock_camera_sigma_m",
        ),
        ParameterSpec(
            "DOCK_CAM_NSE_PM", _R, 0.005, 0.0, 0.1, "m/m",
            "Growth of the dock camera position noise per metre of distance to the markers.",
            config="dock_camera_sigma_per_m",
        ),
        ParameterSpec(
            "DOCK_CAM_FOV", _R, 0.7853982, 0.1, 1.570796, "rad",
            "Half the dock camera's horizontal field of view. Markers out of it are not"
            " missed: the boat docks on the navigation filter there and only a loss inside"
            " it counts toward DOCK_LOST_S.",
            config="docking.camera_fov_rad",
        ),
    ]  # fmt: skip


def _mission_end_specs() -> list[ParameterSpec]:
    return [
        ParameterSpec(
            "MIS_DONE_BEHAVE", _I8, 0, 0, 2, "",
            "What the boat does when the mission is complete (ArduPilot Rover's values):"
            " HOLD (propellers stopped, armed), LOITER at the last waypoint (LOIT_RADIUS),"
            " or HOLD and disarm. A mission ending on a berth ends docked whatever this says.",
            values={0: "HOLD", 1: "LOITER", 2: "HOLD and disarm"},
            config="failsafe.mission_done", to_config=int,
        ),
        ParameterSpec(
            "LOIT_RADIUS", _R, 2.0, 0.5, 100.0, "m",
            "LOITER (and RTL/GUIDED at their destination): inside this distance of the"
            " loiter point the boat holds its heading and zero speed over ground; outside it"
            " drives back (ArduPilot Rover's LOIT_RADIUS).",
            config="loiter_radius_m",
        ),
        ParameterSpec(
            "LOIT_SPEED_GAIN", _R, 0.5, 0.0, 10.0, "1/s",
            "LOITER: speed back towards the loiter point per metre outside LOIT_RADIUS,"
            " at most the cruise speed (ArduPilot Rover's LOIT_SPEED_GAIN); 0 only drifts.",
            config="loiter_speed_gain",
        ),
    ]  # fmt: skip


def _surge_specs() -> list[ParameterSpec]:
    return [
        ParameterSpec(
            "SPD_KP", _R, 239.3, 0.0, 5000.0, "N/(m/s)",
            "Surge PI proportional gain K_p,u (4.10b, Table 4.2).",
            config="surge.K_p", equation="(4.10b)",
        ),
        ParameterSpec(
            "SPD_KI", _R, 47.59, 0.0, 2000.0, "N/m",
            "Surge PI integral gain K_i,u (4.10d, Table 4.2); 0 disables the integrator.",
            config="surge.K_i", equation="(4.10d)",
        ),
        ParameterSpec(
            "SPD_IMAX", _R, 239.364, 0.0, 500.0, "N",
            "Anti-windup limit of the surge integral force |K_i int u_tilde|; the model-derived"
            " default is the surge authority (both propellers at n_max).",
            config="surge.integral_limit_N", to_config=_positive_limit, equation="(3.44a)",
        ),
    ]  # fmt: skip


def _course_specs() -> list[ParameterSpec]:
    return [
        ParameterSpec(
            "CRS_CTRL", _I8, 2, 0, 2, "",
            "Course controller: PID (3.44b), PID-SMC (3.64) or adaptive-gain STC (3.72a)."
            " Its integrators are reset when it changes.",
            values={0: "PID", 1: "PID-SMC", 2: "STC"},
            config="course_controller", to_config=_COURSE_CONTROLLER_NAMES.__getitem__,
            equation="(3.44b), (3.64), (3.72a)",
        ),
        ParameterSpec(
            "CRS_PID_KP", _R, 272.5, 0.0, 5000.0, "N.m/rad",
            "Course PID proportional gain K_p,chi (4.10b, Table 4.2).",
            config="pid.K_p", equation="(4.10b)",
        ),
        ParameterSpec(
            "CRS_PID_KI", _R, 52.93, 0.0, 2000.0, "N.m/(rad.s)",
            "Course PID integral gain K_i,chi (4.10d, Table 4.2); 0 disables the integrator.",
            config="pid.K_i", equation="(4.10d)",
        ),
        ParameterSpec(
            "CRS_PID_KD", _R, 190.08, 0.0, 5000.0, "N.m.s/rad",
            "Course PID derivative gain K_d,chi (4.10c, Table 4.2).",
            config="pid.K_d", equation="(4.10c)",
        ),
        ParameterSpec(
            "CRS_PID_IMAX", _R, 50.0, 0.0, 300.0, "N.m",
            "Anti-windup limit of the course integral term; the two propellers give at most"
            " about 2 * 120 N * 0.395 m = 95 N.m of yaw moment.",
            config="pid.integral_limit_Nm", to_config=_positive_limit, equation="(3.44b)",
        ),
    ]  # fmt: skip


def _pid_smc_specs() -> list[ParameterSpec]:
    return [
        ParameterSpec(
            "SMC_LAMBDA", _R, 1.25, 0.01, 10.0, "1/s",
            "PID-SMC sliding-surface weight lambda (3.57), near the course bandwidth"
            " (Table 4.3).",
            config="pidsmc.lambda_", equation="(3.57)",
        ),
        ParameterSpec(
            "SMC_KD", _R, 72.0, 0.0, 1000.0, "N.m.s/rad",
            "PID-SMC gain K_d on the sliding variable s (3.64); K_d / (I_z - N_rdot) near 1"
            " (4.11, Table 4.3).",
            config="pidsmc.K_d", equation="(3.64)",
        ),
        ParameterSpec(
            "SMC_EPS", _R, 0.1, 0.0001, 10.0, "rad/s",
            "PID-SMC boundary-layer thickness epsilon of the smoothed sign(s) (3.55)/(3.56),"
            " Table 4.3.",
            config="pidsmc.eps", equation="(3.55), (3.56)",
        ),
        ParameterSpec(
            "SMC_R1", _R, 1.1, 1.0, 3.0, "",
            "PID-SMC uncertainty factor r_1 on T/K in the switching gain bound (3.65);"
            " 1.1 = 10 % model uncertainty.",
            config="pidsmc.r_1", equation="(3.65)",
        ),
        ParameterSpec(
            "SMC_R2", _R, 1.1, 1.0, 3.0, "",
            "PID-SMC uncertainty factor r_2 on 1/K in the switching gain bound (3.65).",
            config="pidsmc.r_2", equation="(3.65)",
        ),
        ParameterSpec(
            "SMC_BLAYER", _I8, 0, 0, 1, "",
            "PID-SMC replacement of sign(s): sigmoid s/(|s|+eps) (3.55) or saturation"
            " sat(s/eps) (3.56).",
            values=_SMC_BOUNDARY_LAYERS,
            config="pidsmc.boundary_layer", to_config=_SMC_BOUNDARY_LAYERS.__getitem__,
            equation="(3.55), (3.56)",
        ),
    ]  # fmt: skip


def _super_twisting_specs() -> list[ParameterSpec]:
    return [
        ParameterSpec(
            "STC_OMEGA", _R, 17.0, 0.01, 200.0, "",
            "STC adaptation rate omega of the gain alpha (3.74a), Table 4.4.",
            config="stc.omega", equation="(3.74a)",
        ),
        ParameterSpec(
            "STC_GAMMA", _R, 1.0, 0.01, 100.0, "",
            "STC adaptation constant gamma (3.74a), Table 4.4.",
            config="stc.gamma", equation="(3.74a)",
        ),
        ParameterSpec(
            "STC_EPS", _R, 0.08, 0.0, 10.0, "",
            "STC constant epsilon in beta = 2 eps alpha + lambda_2 + 4 eps^2 (3.74b),"
            " Table 4.4.",
            config="stc.eps", equation="(3.74b)",
        ),
        ParameterSpec(
            "STC_ALPHA_M", _R, 0.005, 0.0, 1.0, "rad/s",
            "STC boundary layer alpha_m: alpha stops growing while |s| <= alpha_m (3.74a),"
            " Table 4.4.",
            config="stc.alpha_m", equation="(3.74a)",
        ),
        ParameterSpec(
            "STC_ALPHA_MAX", _R, 232.8, 1.0, 5000.0, "N.m/(rad/s)^0.5",
            "Upper limit of the adaptive STC gain alpha (anti-windup of (3.74a); not in the"
            " thesis, which lets alpha grow without bound); the model-derived default lets"
            " the proportional term alone command the yaw authority at |s| = 0.1 rad/s.",
            config="stc.alpha_max", equation="(3.74a)",
        ),
        ParameterSpec(
            "STC_LAMBDA1", _R, 1.6, 0.01, 10.0, "1/s",
            "STC sliding-surface weight lambda_1 in s = r~ + lambda_1 chi~ (3.71), Table 4.4.",
            config="stc.lambda_1", equation="(3.71)",
        ),
        ParameterSpec(
            "STC_LAMBDA2", _R, 8.0, 0.0, 1000.0, "N.m/s",
            "STC constant lambda_2 in beta (3.74b), Table 4.4.",
            config="stc.lambda_2", equation="(3.74b)",
        ),
        ParameterSpec(
            "STC_EPS_SAT", _R, 0.005, 0.00001, 1.0, "rad/s",
            "STC sigmoid constant replacing sign(s) by s/(|s|+eps_sat) (3.55), Table 4.4.",
            config="stc.eps_sat", equation="(3.55)",
        ),
    ]  # fmt: skip


def _reference_model_specs() -> list[ParameterSpec]:
    return [
        ParameterSpec(
            "CRS_REF_WN", _R, 1.3, 0.05, 10.0, "rad/s",
            "Course reference model natural frequency omega_n (3.77); the listing's 1.3, not"
            " Table 4.5's 1.94: it reproduces the text's 0-to-90 deg in about 5 s.",
            config="course_reference.omega_n", equation="(3.77)",
        ),
        ParameterSpec(
            "CRS_REF_ZETA", _R, 0.9, 0.1, 2.0, "",
            "Course reference model relative damping zeta (3.77), Table 4.5 and listing.",
            config="course_reference.zeta", equation="(3.77)",
        ),
        ParameterSpec(
            "CRS_REF_RMAX", _R, 1.0, 0.01, 3.0, "rad/s",
            "Course reference model rate limit r_d,max. Table 4.5 prints deg/s, but its"
            " 0-to-90 deg turn in 5 s needs rad/s.",
            config="course_reference.rate_max", equation="(3.77a)",
        ),
        ParameterSpec(
            "CRS_REF_AMAX", _R, 0.5, 0.01, 10.0, "rad/s^2",
            "Course reference model acceleration limit a_d,max (the listing's 0.5 rad/s^2).",
            config="course_reference.accel_max", equation="(3.77b)",
        ),
        ParameterSpec(
            "SPD_REF_WN", _R, 1.8, 0.05, 10.0, "rad/s",
            "Surge reference model natural frequency omega_n (3.76), Table 4.5.",
            config="surge_reference.omega_n", equation="(3.76)",
        ),
        ParameterSpec(
            "SPD_REF_ZETA", _R, 1.0, 0.1, 2.0, "",
            "Surge reference model relative damping zeta (3.76), Table 4.5.",
            config="surge_reference.zeta", equation="(3.76)",
        ),
        ParameterSpec(
            "SPD_REF_RMAX", _R, 1.0, 0.01, 5.0, "m/s^2",
            "Surge reference model limit on the desired acceleration du_d/dt (Table 4.5's"
            " r_d,max).",
            config="surge_reference.rate_max", equation="(3.76)",
        ),
        ParameterSpec(
            "SPD_REF_AMAX", _R, 0.5, 0.01, 10.0, "m/s^3",
            "Surge reference model limit on the desired jerk (Table 4.5's a_d,max).",
            config="surge_reference.accel_max", equation="(3.76)",
        ),
    ]  # fmt: skip


def _inertial_specs() -> list[ParameterSpec]:
    # The filter's own defaults (one source), imported here: the estimator's imports are slow,
    # and a ground station reading the enumerations above does not need them.
    from autopilot.navigation.estimator import NavigationParameters

    _NAV = NavigationParameters()
    return [
        ParameterSpec(
            "NAV_ACC_NSE", _R, _NAV.accel_noise_mps2, 0.0001, 5.0, "m/s^2",
            "Navigation filter: accelerometer white-noise standard deviation (process noise).",
            config="navigation.accel_noise_mps2",
        ),
        ParameterSpec(
            "NAV_ACCB_NSE", _R, _NAV.accel_bias_rw_mps2_sqrts, 0.0, 1.0, "m/s^3",
            "Navigation filter: accelerometer bias random-walk rate; 0 freezes the bias.",
            config="navigation.accel_bias_rw_mps2_sqrts",
        ),
        ParameterSpec(
            "NAV_GYR_NSE", _R, _NAV.gyro_noise_radps, 0.00001, 1.0, "rad/s",
            "Navigation filter: gyro white-noise standard deviation (process noise).",
            config="navigation.gyro_noise_radps",
        ),
        ParameterSpec(
            "NAV_GYRB_NSE", _R, _NAV.gyro_bias_rw_radps_sqrts, 0.0, 0.1, "rad/s^2",
            "Navigation filter: gyro bias random-walk rate; 0 freezes the bias.",
            config="navigation.gyro_bias_rw_radps_sqrts",
        ),
        ParameterSpec(
            "NAV_AGYR_NSE", _R, _NAV.attitude_gyro_noise_radps, 0.00001, 1.0, "rad/s",
            "Navigation filter: gyro white-noise standard deviation of the roll/pitch"
            " estimate (process noise; the MEMS gyro at 50 Hz).",
            config="navigation.attitude_gyro_noise_radps",
        ),
        ParameterSpec(
            "NAV_AGYRB_NSE", _R, _NAV.attitude_gyro_bias_rw_radps_sqrts, 0.0, 0.1, "rad/s^2",
            "Navigation filter: roll/pitch gyro bias random-walk rate; the smaller, the"
            " longer a GNSS/INS outage stays trusted; 0 freezes the bias.",
            config="navigation.attitude_gyro_bias_rw_radps_sqrts",
        ),
    ]  # fmt: skip


def _aiding_specs() -> list[ParameterSpec]:
    from autopilot.navigation.estimator import NavigationParameters

    _NAV = NavigationParameters()
    return [
        ParameterSpec(
            "NAV_GPS_P_NSE", _R, 0.02, 0.001, 50.0, "m",
            "Navigation filter: GNSS horizontal position noise standard deviation"
            " (thesis Table 4.1: 2 cm).",
            config="navigation.gnss_pos_sigma_m",
        ),
        ParameterSpec(
            "NAV_GPS_V_NSE", _R, 0.03, 0.001, 10.0, "m/s",
            "Navigation filter: GNSS velocity noise standard deviation (Table 4.1: 0.03 m/s).",
            config="navigation.gnss_vel_sigma_mps",
        ),
        ParameterSpec(
            "NAV_HDG_NSE", _R, math.radians(0.2), 0.00001, 1.0, "rad",
            "Navigation filter: dual-antenna heading noise standard deviation"
            " (Table 4.1: 0.2 deg = 0.00349 rad).",
            config="navigation.gnss_heading_sigma_rad",
        ),
        ParameterSpec(
            "NAV_POS_SIGMAX", _R, _NAV.pos_sigma_max_m, 0.1, 100.0, "m",
            "Navigation filter: the position is no longer trusted once its 1-sigma"
            " horizontal uncertainty exceeds this (for example in a long GNSS gap). The"
            " default keeps a 30 s GNSS outage at 1 m/s trusted (1-sigma 3.3 m, true error"
            " at most 3.9 m measured in the thesis mission) and stops trusting about 33 s"
            " into an outage.",
            config="navigation.pos_sigma_max_m",
        ),
    ]  # fmt: skip


def _failsafe_specs() -> list[ParameterSpec]:
    return [
        ParameterSpec(
            "FS_GCS_ENABLE", _I8, 0, 0, 1, "",
            "GCS failsafe: act (FS_ACTION) when no HEARTBEAT from SYSID_MYGCS arrived for"
            " FS_GCS_TIMEOUT while armed (default off, as in ArduPilot Rover).",
            values=_DISABLED_ENABLED,
            config="failsafe.gcs_enabled", to_config=bool,
        ),
        ParameterSpec(
            "FS_GCS_TIMEOUT", _R, 5.0, 1.0, 120.0, "s",
            "GCS failsafe timeout: time without a HEARTBEAT from SYSID_MYGCS.",
            config="failsafe.gcs_timeout_s",
        ),
        ParameterSpec(
            "FS_ACTION", _I8, 0, 0, 1, "",
            "Action of the GCS failsafe: hold position or return to launch.",
            values={0: "HOLD", 1: "RTL"},
            config="failsafe.gcs_action_rtl", to_config=bool,
        ),
        ParameterSpec(
            "FS_EKF_ACTION", _I8, 1, 0, 1, "",
            "Action when the navigation filter is no longer trusted (NAV_POS_SIGMAX):"
            " report only, or switch to HOLD, in which the boat heads into the current"
            " estimated while navigation was trusted at low thrust (its speed through the"
            " water, at most 0.5 m/s) instead of stopping its propellers, until navigation is"
            " trusted again (then FS_CLEAR_ACTION).",
            values={0: "none (report only)", 1: "HOLD"},
            config="failsafe.ekf_action_hold", to_config=bool,
        ),
        ParameterSpec(
            "FS_CLEAR_ACTION", _I8, 0, 0, 1, "",
            "What follows when a failsafe clears (GCS heartbeat back, navigation trusted"
            " again): stay, loitering where the boat is (LOITER), or resume the mission"
            " (AUTO) at the item it was flying to, if it was flying one.",
            values={0: "LOITER (stay)", 1: "resume AUTO"},
            config="failsafe.clear_resume", to_config=bool,
        ),
        ParameterSpec(
            "FS_PLANT_TIMEOUT", _R, 0.5, 0.1, 10.0, "s",
            "Plant link failsafe: no sensor step from the plant for this long (link clock,"
            " counted on the autopilot's own running time: a check adds at most a quarter of"
            " it), while it is not waiting for our answer, is reported as a lost plant link. A"
            " plant whose time then goes back has restarted: navigation is reset and the boat"
            " holds until navigation is ready again (then FS_CLEAR_ACTION).",
            config="failsafe.plant_timeout_s",
        ),
    ]  # fmt: skip


def _avoidance_specs() -> list[ParameterSpec]:
    return [
        ParameterSpec(
            "OA_ENABLE", _I8, 1, 0, 1, "",
            "Obstacle avoidance in AUTO (thesis 3.4, 3.5): set-based switching and A*"
            " replanning around radar obstacles and fence exclusion zones. Fence breaches and"
            " the arming check act either way.",
            values=_DISABLED_ENABLED,
            config="avoidance.enabled", to_config=bool,
        ),
        ParameterSpec(
            "OA_RM_FACTOR", _R, 4.0, 1.1, 20.0, "",
            "Mode-change radius R_m as a multiple of the obstacle's safe radius R_o (3.40;"
            " thesis 4.7.1: 4); R_m is never less than R_o + OA_SAFETY_M + half beam +"
            " LOS_LOOKAHEAD.",
            config="avoidance.rm_factor",
        ),
        ParameterSpec(
            "OA_SAFETY_M", _R, 1.5, 0.1, 20.0, "m",
            "Safety margin around every obstacle beyond the boat's half beam (0.54 m): A*"
            " keeps all of it, the pruned route segments at least half of it.",
            config="avoidance.replan.safety_m",
        ),
        ParameterSpec(
            "OA_ASTAR_W", _R, 2.0, 1.0, 10.0, "",
            "A* heuristic weight (4.12): 1 gives the shortest path, w a path at most w times"
            " longer found with fewer cells expanded (thesis: 2).",
            config="avoidance.replan.weight",
        ),
        ParameterSpec(
            "OA_CELL_M", _R, 0.5, 0.1, 5.0, "m",
            "Cell side of the A* grid.",
            config="avoidance.replan.cell_m",
        ),
        ParameterSpec(
            "OA_HORIZON_M", _R, 40.0, 5.0, 500.0, "m",
            "How far along the route ahead fence polygons and the fence boundary are looked"
            " for, and a blocked stretch is searched when replanning.",
            config="avoidance.horizon_m",
        ),
        ParameterSpec(
            "FENCE_ACTION", _I8, 1, 0, 1, "",
            "Action on a fence breach (inside an exclusion zone or outside the inclusion"
            " boundary): report only, or switch to HOLD. Arming inside a zone is refused.",
            values={0: "report only", 1: "HOLD"},
            config="avoidance.fence_hold", to_config=bool,
        ),
    ]  # fmt: skip


# The gains the control code may derive from the vessel model (pole placement (4.10) etc.)
# and pass to default_parameter_specs; their declared ranges stay as written above.
MODEL_DERIVED_NAMES: frozenset[str] = frozenset(
    spec.name
    for group in (
        _surge_specs,
        _course_specs,
        _pid_smc_specs,
        _super_twisting_specs,
        _reference_model_specs,
    )
    for spec in group()
    if spec.mav_type is MavParamType.REAL32
)


def default_parameter_specs(model_defaults: Mapping[str, float]) -> tuple[ParameterSpec, ...]:
    """Declare the whole parameter table.

    Parameters
    ----------
    model_defaults : Mapping[str, float]
        Defaults derived from the vessel model by the control code, by parameter name, in
        the parameter's unit. Keys must be in :data:`MODEL_DERIVED_NAMES` (the REAL32
        surge, course and reference-model parameters); a gain not given keeps the thesis'
        value (Tables 4.2-4.5), which is the documented default.

    Returns
    -------
    tuple of ParameterSpec
        Sorted by name (index order).

    Raises
    ------
    ParameterError
        A key that is not a model-derived gain, or a value outside the declared range.
    """
    unexpected = sorted(set(model_defaults) - MODEL_DERIVED_NAMES)
    if unexpected:
        raise ParameterError(
            f"model_defaults: expected names among {sorted(MODEL_DERIVED_NAMES)}, got {unexpected}"
        )
    specs: list[ParameterSpec] = []
    for group in (
        _system_specs,
        _guidance_specs,
        _docking_specs,
        _berth_specs,
        _mission_end_specs,
        _surge_specs,
        _course_specs,
        _pid_smc_specs,
        _super_twisting_specs,
        _reference_model_specs,
        _inertial_specs,
        _aiding_specs,
        _failsafe_specs,
        _avoidance_specs,
    ):
        for spec in group():
            if spec.name in model_defaults:
                spec = dataclasses.replace(spec, default=model_defaults[spec.name])
            specs.append(spec)
    return tuple(sorted(specs, key=lambda s: s.name))


# -- documentation -----------------------------------------------------------------------


def _markdown_cell(text: str) -> str:
    return text.replace("|", "\\|")


def render_markdown(specs: Sequence[ParameterSpec]) -> str:
    """The documentation table of ``specs`` as Markdown (the content of docs/parameters.md).

    Parameters
    ----------
    specs : sequence of ParameterSpec
        Rendered in index (alphabetical) order.
    """
    lines = [
        "# Autopilot parameters",
        "",
        "Generated by `python -m autopilot.vehicle.parameters --markdown`; do not edit by hand.",
        "",
        "Units are SI with angles in radians (no degrees, unlike many ArduPilot parameters)."
        " Integer parameters travel C-cast in the float field of PARAM_VALUE / PARAM_SET"
        " (ArduPilot encoding); REAL32 values are stored rounded to float32. Controller gains"
        " show the defaults the autopilot derives from its design model of the thesis' Otter"
        " (pole placement (4.10), actuator authority). Index order (param_index) is the"
        " alphabetical order below. Equation numbers are the thesis'; Sets is the field of"
        " the autopilot's configuration (`autopilot/vehicle/configuration.py`) the value"
        " goes to.",
        "",
        "| Index | Name | Type | Default | Range | Unit | Equation | Sets | Description |",
        "|---:|---|---|---:|---|---|---|---|---|",
    ]
    for index, spec in enumerate(sorted(specs, key=lambda s: s.name)):
        description = spec.description
        if spec.values is not None:
            listed = ", ".join(f"{key} = {label}" for key, label in spec.values.items())
            description = f"{description} Values: {listed}."
        if spec.reboot_required:
            description = f"{description} Takes effect after a restart."
        cells = [
            str(index),
            f"`{spec.name}`",
            spec.mav_type.name,
            _format_number(spec.default),
            f"{_format_number(spec.minimum)} .. {_format_number(spec.maximum)}",
            spec.unit or "-",
            spec.equation or "-",
            f"`{spec.config}`" if spec.config else "-",
            description,
        ]
        lines.append("| " + " | ".join(_markdown_cell(cell) for cell in cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``--markdown`` writes the documentation table to stdout."""
    parser = argparse.ArgumentParser(
        prog="python -m autopilot.vehicle.parameters",
        description="Print the autopilot parameter table.",
    )
    parser.add_argument(
        "--markdown", action="store_true", help="write the Markdown table to stdout"
    )
    args = parser.parse_args(argv)
    if not args.markdown:
        parser.error("nothing to do: pass --markdown")
    # The defaults the autopilot really starts with: gains derived from the Otter model.
    from autopilot.vehicle.configuration import VesselModel, model_derived_defaults

    specs = default_parameter_specs(model_derived_defaults(VesselModel.otter()))
    sys.stdout.write(render_markdown(specs))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
