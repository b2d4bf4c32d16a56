"""Persistence of the vehicle's parameters and plans in the ``--state-dir`` directory.

What a real autopilot keeps in flash across reboots: the parameter values, the three plans
(mission, fence, rally) and a home set by command. Each lives in its own JSON file with a
format name, a version and a SHA-256 checksum of its contents, written atomically
(temporary file in the same directory, fsync, ``os.replace``, fsync of the directory), so a
crash at any moment (``kill -9`` mid-write included) leaves the previous file or the new
one, whole.

Reading never guesses: a corrupt, truncated (checksum or JSON wrong) or foreign file raises
:class:`StateStoreError` naming the file; :func:`load_state` then moves it aside
(:meth:`StateStore.quarantine`, ``NAME.corrupt-N``), says so and starts with the defaults.

The node core never touches the directory: the shell loads the state before the node starts
(:func:`load_state`) and carries out what the node asks to keep (:class:`SaveParameters`,
:class:`SavePlan`, :class:`SaveHome`, with :meth:`StateStore.carry_out`). Parameter
names a newer build no longer declares are returned as stored, for
:meth:`autopilot.vehicle.parameters.ParameterTable.restore` to report.

JSON notes: plan items may hold NaN (MAVSDK sends param4 = NaN for "no yaw"); they are
written with Python's ``NaN`` / ``Infinity`` tokens, which :mod:`json` reads back exactly.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from autopilot.vehicle.mission_items import MissionItem, MissionPlan
from autopilot.vehicle.parameters import ParameterTable

__all__ = [
    "FORMAT_VERSION",
    "PLAN_NAMES",
    "Persist",
    "SaveHome",
    "SaveParameters",
    "SavePlan",
    "StateStore",
    "StateStoreError",
    "StoredState",
    "load_state",
]

FORMAT_VERSION = 2
"""Version 2 adds the checksum; version 1 files (no checksum) are still read."""
_READABLE_VERSIONS = (1, 2)

PLAN_NAMES: Mapping[int, str] = {0: "mission", 1: "fence", 2: "rally"}
"""MAV_MISSION_TYPE value -> file stem (MISSION 0, FENCE 1, RALLY 2)."""

_PARAMETERS_FORMAT = "otter-sitl/parameters"
_PLAN_FORMAT = "otter-sitl/plan"
_HOME_FORMAT = "otter-sitl/home"


class StateStoreError(ValueError):
    """A state file is unreadable, corrupt, of another format or version, or a value to be
    saved cannot be stored; the message names the file."""


@dataclass(frozen=True)
class SaveParameters:
    """Keep these parameter values (name -> value), all of them."""

    values: Mapping[str, float | int]


@dataclass(frozen=True)
class SavePlan:
    """Keep this plan: ``mission_type`` (0 mission, 1 fence, 2 rally) and its items as
    MissionItem fields."""

    mission_type: int
    items: tuple[Mapping[str, Any], ...]

    @classmethod
    def of(cls, plan: MissionPlan) -> SavePlan:
        """The event that keeps ``plan``."""
        fields = MissionItem.__dataclass_fields__
        return cls(plan.mission_type, tuple({f: getattr(i, f) for f in fields} for i in plan))


@dataclass(frozen=True)
class SaveHome:
    """Keep this home set by command: (latitude [deg], longitude [deg], altitude [m, AMSL])."""

    home: tuple[float, float, float]


#: What the node asks its shell to keep.
Persist = SaveParameters | SavePlan | SaveHome


class StateStore:
    """The state directory.

    Parameters
    ----------
    path : str or os.PathLike
        Directory for the state files; created (with parents) if missing.

    Raises
    ------
    StateStoreError
        ``path`` exists and is not a directory.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self._path = Path(path)
        if self._path.exists() and not self._path.is_dir():
            raise StateStoreError(f"state directory {self._path}: expected a directory, got a file")
        self._path.mkdir(parents=True, exist_ok=True)

    @property
    def path(self) -> Path:
        """The state directory."""
        return self._path

    @property
    def parameters_path(self) -> Path:
        """The parameter file, ``<dir>/parameters.json``."""
        return self._path / "parameters.json"

    @property
    def home_path(self) -> Path:
        """The home file, ``<dir>/home.json``."""
        return self._path / "home.json"

    def quarantine(self, path: Path) -> Path:
        """Move an unusable state file aside (``NAME.corrupt-N``, the first N free) so that
        the next save does not overwrite the evidence; returns the new path."""
        n = 1
        while (aside := path.with_name(f"{path.name}.corrupt-{n}")).exists():
            n += 1
        os.replace(path, aside)
        return aside

    def carry_out(self, event: Persist) -> None:
        """Write what the node asked to keep (atomically, as each ``save_*``)."""
        if isinstance(event, SaveParameters):
            self.save_parameters(event.values)
        elif isinstance(event, SavePlan):
            self.save_plan(event.mission_type, list(event.items))
        else:
            self.save_home(event.home)

    # -- home ------------------------------------------------------------------------------

    def save_home(self, home: tuple[float, float, float]) -> None:
        """Write the home position atomically: (latitude [deg], longitude [deg], altitude
        [m, AMSL]).

        Raises
        ------
        StateStoreError
            A value that is not finite, or a latitude/longitude out of range.
        """
        _check_home(self.home_path, home)
        document = {"format": _HOME_FORMAT, "version": FORMAT_VERSION, "home": list(home)}
        _write_atomically(self.home_path, _dumps(document, allow_nan=False))

    def load_home(self) -> tuple[float, float, float] | None:
        """The stored home (lat deg, lon deg, alt m), None if none was ever set by command.

        Raises
        ------
        StateStoreError
            The file is corrupt, truncated, of another format, or out of range.
        """
        document = _read_document(self.home_path, _HOME_FORMAT)
        if document is None:
            return None
        home = document.get("home")
        if not isinstance(home, list) or len(home) != 3:
            raise StateStoreError(f"{self.home_path}: expected 'home' as [lat, lon, alt]")
        _check_home(self.home_path, home)
        return (float(home[0]), float(home[1]), float(home[2]))

    def plan_path(self, mission_type: int) -> Path:
        """The plan file of ``mission_type`` (0 mission, 1 fence, 2 rally)."""
        return self._path / f"{PLAN_NAMES[_check_mission_type(mission_type)]}.json"

    # -- parameters ------------------------------------------------------------------------

    def save_parameters(self, values: Mapping[str, float | int]) -> None:
        """Write every parameter value atomically.

        Parameters
        ----------
        values : Mapping[str, float | int]
            Name -> value as stored by the table (finite numbers).

        Raises
        ------
        StateStoreError
            A name that is not a string or a value that is not a finite number; nothing is
            written then.
        """
        target = self.parameters_path
        checked: dict[str, float | int] = {}
        for name, value in values.items():
            if not isinstance(name, str) or not name:
                raise StateStoreError(f"{target}: expected parameter names as text, got {name!r}")
            if not _is_finite_number(value):
                raise StateStoreError(
                    f"{target}: parameter {name}: expected a finite number, got {value!r}"
                )
            checked[name] = value
        document = {
            "format": _PARAMETERS_FORMAT,
            "version": FORMAT_VERSION,
            "parameters": dict(sorted(checked.items())),
        }
        _write_atomically(target, _dumps(document, allow_nan=False))

    def load_parameters(self) -> dict[str, float | int]:
        """The stored parameter values; an empty dict if none were ever saved.

        Names are returned as stored, including names this build does not declare (pass
        the result to ``ParameterTable.restore`` to apply it and report those).

        Raises
        ------
        StateStoreError
            The file is corrupt, partial, of another format or version, or holds a value
            that is not a finite number.
        """
        target = self.parameters_path
        document = _read_document(target, _PARAMETERS_FORMAT)
        if document is None:
            return {}
        parameters = document.get("parameters")
        if not isinstance(parameters, dict):
            raise StateStoreError(
                f"{target}: expected a 'parameters' object, got {type(parameters).__name__}"
            )
        for name, value in parameters.items():
            if not _is_finite_number(value):
                raise StateStoreError(
                    f"{target}: parameter {name}: expected a finite number, got {value!r}"
                )
        return dict(parameters)

    # -- plans -----------------------------------------------------------------------------

    def save_plan(self, mission_type: int, items: Sequence[Mapping[str, Any]]) -> None:
        """Write one plan (its items as dicts, in sequence order) atomically.

        Parameters
        ----------
        mission_type : int
            MAV_MISSION_TYPE: 0 mission, 1 fence, 2 rally.
        items : sequence of Mapping[str, Any]
            JSON-serialisable item dicts (numbers, text, NaN allowed); an empty
            sequence stores an empty (cleared) plan.

        Raises
        ------
        StateStoreError
            Unknown mission type, an item that is not a mapping with text keys, or a value
            JSON cannot hold; nothing is written then.
        """
        target = self.plan_path(mission_type)
        plain_items: list[dict[str, Any]] = []
        for seq, item in enumerate(items):
            if not isinstance(item, Mapping) or not all(isinstance(k, str) for k in item):
                raise StateStoreError(
                    f"{target}: item {seq}: expected a mapping with text keys, got {item!r}"
                )
            plain_items.append(dict(item))
        document = {
            "format": _PLAN_FORMAT,
            "version": FORMAT_VERSION,
            "mission_type": mission_type,
            "items": plain_items,
        }
        try:
            text = _dumps(document, allow_nan=True)
        except (TypeError, ValueError) as error:
            raise StateStoreError(f"{target}: cannot store the plan as JSON: {error}") from None
        _write_atomically(target, text)

    def load_plan(self, mission_type: int) -> list[dict[str, Any]]:
        """The stored items of one plan; an empty list if it was never saved.

        Raises
        ------
        StateStoreError
            The file is corrupt, partial, of another format, version or mission type.
        """
        target = self.plan_path(mission_type)
        document = _read_document(target, _PLAN_FORMAT)
        if document is None:
            return []
        if document.get("mission_type") != mission_type:
            raise StateStoreError(
                f"{target}: expected mission_type {mission_type},"
                f" got {document.get('mission_type')!r}"
            )
        items = document.get("items")
        if not isinstance(items, list) or not all(isinstance(item, dict) for item in items):
            raise StateStoreError(f"{target}: expected 'items' as a list of objects")
        return items


@dataclass(frozen=True)
class StoredState:
    """What a state directory held when the autopilot started (:func:`load_state`).

    Attributes
    ----------
    table : ParameterTable
        The defaults with the stored values restored.
    parameters : dict of str to float or int
        The stored parameter values as read (what PREFLIGHT_STORAGE reads back).
    plans : dict of int to MissionPlan
        The plans that loaded, by mission type.
    home : tuple of 3 float or None
        A home set by command (lat [deg], lon [deg], alt [m]), None if none.
    notices : tuple of str
        What the user should hear: values ignored, files not loaded and moved aside.
    """

    table: ParameterTable
    parameters: Mapping[str, float | int]
    plans: Mapping[int, MissionPlan]
    home: tuple[float, float, float] | None
    notices: tuple[str, ...]


def load_state(store: StateStore, table: ParameterTable) -> StoredState:
    """Read the state directory over the defaults ``table``; an unusable file is moved aside
    (:meth:`StateStore.quarantine`) and announced in ``notices``, its defaults used."""
    notices: list[str] = []

    def quarantine(path: Path, text: str) -> None:
        try:
            aside = store.quarantine(path)
            text += f"; moved to {aside.name}"
        except OSError as err:
            text += f"; could not move it aside: {err.strerror}"
        notices.append(text)

    parameters: dict[str, float | int] = {}
    try:
        parameters = store.load_parameters()
        restored = table.restore(parameters)
        table = restored.table
        for name in restored.unknown:
            notices.append(f"Stored parameter {name} is unknown, ignored")
        for name in restored.rejected:
            notices.append(f"Stored parameter {name} out of range, default kept")
    except StateStoreError as err:
        quarantine(store.parameters_path, f"Parameters not loaded: {err}")
        parameters = {}
    plans: dict[int, MissionPlan] = {}
    for mission_type in (0, 1, 2):
        try:
            items = [MissionItem(**d) for d in store.load_plan(mission_type)]
            plans[mission_type] = MissionPlan(mission_type, tuple(items))
        except (StateStoreError, ValueError, TypeError) as err:
            text = f"Plan type {mission_type} not loaded: {err}"
            quarantine(store.plan_path(mission_type), text)
    home = None
    try:
        home = store.load_home()
    except StateStoreError as err:
        quarantine(store.home_path, f"Home not loaded: {err}")
    return StoredState(table, parameters, plans, home, tuple(notices))


def _check_mission_type(mission_type: int) -> int:
    if isinstance(mission_type, bool) or mission_type not in PLAN_NAMES:
        raise StateStoreError(
            f"mission_type: expected one of {dict(PLAN_NAMES)}, got {mission_type!r}"
        )
    return int(mission_type)


def _check_home(target: Path, home: Sequence[object]) -> None:
    if not all(_is_finite_number(x) for x in home):
        raise StateStoreError(f"{target}: expected a finite home [lat, lon, alt], got {home!r}")
    if not (-90.0 <= home[0] <= 90.0 and -180.0 <= home[1] <= 180.0):
        raise StateStoreError(f"{target}: home latitude/longitude out of range: {home!r}")


def _checksum(document: Mapping[str, Any]) -> str:
    """SHA-256 of the document without its checksum, in a canonical JSON form."""
    body = {k: v for k, v in document.items() if k != "sha256"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, allow_nan=True).encode()).hexdigest()


def _dumps(document: dict[str, Any], *, allow_nan: bool) -> str:
    """The file's text: the document and its checksum."""
    document = {**document, "sha256": _checksum(document)}
    return json.dumps(document, indent=2, allow_nan=allow_nan) + "\n"


def _is_finite_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _read_document(target: Path, expected_format: str) -> dict[str, Any] | None:
    """The parsed file, None if it does not exist; raises StateStoreError if unusable."""
    try:
        text = target.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError) as error:
        raise StateStoreError(f"{target}: cannot read: {error}") from None
    try:
        document = json.loads(text)
    except json.JSONDecodeError as error:
        raise StateStoreError(
            f"{target}: corrupt or partial JSON ({error.msg} at line {error.lineno},"
            f" column {error.colno})"
        ) from None
    if not isinstance(document, dict):
        raise StateStoreError(f"{target}: expected a JSON object, got {type(document).__name__}")
    if document.get("format") != expected_format:
        raise StateStoreError(
            f"{target}: expected format {expected_format!r}, got {document.get('format')!r}"
        )
    version = document.get("version")
    if version not in _READABLE_VERSIONS:
        raise StateStoreError(
            f"{target}: expected format version {FORMAT_VERSION}, got {version!r}"
        )
    if version >= 2 and document.get("sha256") != _checksum(document):
        raise StateStoreError(f"{target}: checksum mismatch (the file was changed or damaged)")
    return document


def _write_atomically(target: Path, text: str) -> None:
    """Replace ``target`` by ``text`` so that readers see the old or the new file, whole."""
    descriptor, temporary = tempfile.mkstemp(
        dir=target.parent, prefix=f".{target.name}.", suffix=".tmp"
    )
    try:
        with os.fdopen(descriptor, "w", encoding="utf-8") as stream:
            stream.write(text)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(temporary)
        raise
    # the rename itself is durable only once the directory entry is on disk
    directory = os.open(target.parent, os.O_RDONLY)
    try:
        os.fsync(directory)
    finally:
        os.close(directory)
