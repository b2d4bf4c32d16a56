"""The results of a Monte-Carlo study in SQLite: one row per (mission, run, controller).

Thesis 5.3 tracked, per iteration, the median cross-track error, median course error, energy
and time; a row here holds those (``gcs.summary``) and everything needed to recompute the run:
the plant seed, the drawn current and obstacles, the status and, for an error, its traceback.

Nothing finished is lost: a row is inserted and committed as soon as its run returns (only the
main process writes), the database is in WAL mode with ``synchronous=FULL``, so Ctrl-C, a
killed worker or a killed study keeps every committed row, and ``--resume`` runs only the
(mission, run, controller) triples that have no row. The study that writes holds an exclusive
``flock`` on the file (``writer=True``): a second study started on the same database (a
``--resume`` in another terminal) is refused at once instead of flying the same runs and failing
on the first duplicate row. The kernel drops the lock when the writer dies, however it dies;
readers (report, export, a progress query) never wait for it.

Tables
------
``study(key TEXT PRIMARY KEY, value TEXT)``
    JSON values: ``definition`` (missions with their items and base scenario TOML, controllers,
    seed, timeout or the limit each mission used, distributions), ``code_version`` (list, one
    entry per start or resume), ``runs`` (runs requested, the largest so far).
``runs``
    :data:`RUN_COLUMNS`, primary key (mission_index, run_index, controller).
"""

from __future__ import annotations

import dataclasses
import json
import os
import sqlite3
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path

from autopilot.vehicle.mission_items import MissionItem
from gcs.montecarlo.study import MissionSpec, Study, StudyDistributions, StudyError

__all__ = [
    "METRIC_COLUMNS",
    "RUN_COLUMNS",
    "STATUSES",
    "DatabaseBusyError",
    "ResultsDatabase",
    "StudyMismatchError",
    "study_definition",
    "study_from_definition",
]

#: Row status: the mission completed / did not complete (timeout, stuck) / the run raised.
STATUSES = ("completed", "failed", "error")

#: (column, SQL type, meaning) of the runs table, in order.
RUN_COLUMN_DOCS: tuple[tuple[str, str, str], ...] = (
    ("mission_index", "INTEGER NOT NULL", "index of the mission in the study"),
    ("mission", "TEXT NOT NULL", "mission name"),
    ("run_index", "INTEGER NOT NULL", "run number i (the same scenario for every controller)"),
    ("controller", "TEXT NOT NULL", "course controller: pid, pidsmc, stc"),
    ("seed", "INTEGER NOT NULL", "plant seed of the run"),
    ("status", "TEXT NOT NULL", "completed | failed | error"),
    ("error", "TEXT", "traceback of an error, NULL otherwise"),
    ("V_c0_mps", "REAL", "initial current speed [m/s]"),
    ("beta_c0_deg", "REAL", "initial direction the current flows toward [deg], NED"),
    ("n_obstacles", "INTEGER", "obstacles drawn"),
    ("obstacles", "TEXT", "JSON [[north_m, east_m, R_o_m], ...]"),
    ("completed", "INTEGER", "1 if the vehicle reported the mission complete"),
    ("reason", "TEXT", "why the run ended"),
    ("duration_s", "REAL", "time from arming to completion (or the end) [s]"),
    ("cross_track_median_m", "REAL", "median |e| of the path following (until docking) [m]"),
    ("cross_track_max_m", "REAL", "max |e| of the path following (until docking) [m]"),
    ("course_error_median_deg", "REAL", "median |chi - chi_d| until docking [deg] (thesis' chi~)"),
    ("energy", "REAL", "energy (4.7) int tau_1^2 + tau_6^2 dt [-]"),
    ("path_length_m", "REAL", "distance travelled [m]"),
    ("final_distance_m", "REAL", "distance of the end to the last waypoint [m]"),
    ("legs_completed", "INTEGER", "legs whose end was reached"),
    ("legs_total", "INTEGER", "legs of the mission"),
    ("waypoints_reached", "TEXT", "JSON list of MISSION_ITEM_REACHED seq"),
    ("docked", "INTEGER", "1 if the vehicle reported Docked, NULL without a berth (NAV_LAND)"),
    ("dock_position_error_m", "REAL", "|p - p_berth| of CO when docked [m]"),
    ("dock_heading_error_deg", "REAL", "|psi - psi_berth| when docked [deg]"),
    ("dock_pose_error", "REAL", "VRX pose error E = d + 0.75^d h (d [m], h [rad]) when docked"),
    ("impact_speed_mps", "REAL", "largest speed into the quay at a contact [m/s]"),
    ("dock_time_s", "REAL", "time from entering DOCK_RADIUS to docked [s]"),
    ("dock_attempts", "INTEGER", "docking attempts begun"),
    ("wall_s", "REAL", "wall time of the run [s] (machine dependent)"),
    ("real_time_factor", "REAL", "simulated / wall time (machine dependent)"),
    # added later: a database made before them gets them on opening (ALTER TABLE)
    ("los_course_error_median_deg", "REAL", "median |chi - chi_LOS| until docking [deg]"),
    (
        "min_clearance_m",
        "REAL",
        "min over time and obstacles of |p - c_k(t)| - R_o [m], < 0 inside; NULL without",
    ),
    ("collisions", "INTEGER", "entries into any obstacle's R_o circle; NULL without obstacles"),
    ("extra_length_m", "REAL", "path_length_m minus the mission path's length [m]"),
    ("replans", "INTEGER", "replans of the avoidance (NAMED_VALUE_INT REPLANS; 0 if none)"),
    ("replan_ms_max", "REAL", "longest replan [ms wall] (NAMED_VALUE_FLOAT RPLN_MS; machine)"),
    (
        "route_cross_track_median_m",
        "REAL",
        "median |e| against the route flown (replanned, as the thesis' listing) [m]",
    ),
)
RUN_COLUMNS: tuple[str, ...] = tuple(c for c, _, _ in RUN_COLUMN_DOCS)

#: Columns that do not depend on the machine or the executor: bit-equal in every execution.
METRIC_COLUMNS: tuple[str, ...] = tuple(
    c for c in RUN_COLUMNS if c not in ("wall_s", "real_time_factor", "replan_ms_max", "error")
)

_KEY = ("mission_index", "run_index", "controller")


class StudyMismatchError(StudyError):
    """The database holds another study (or was written by other code)."""


class DatabaseBusyError(StudyError):
    """Another process is writing a study to the database."""


def _lock_for_writing(path: Path) -> int | None:
    """An exclusive flock on ``path`` (created empty if missing: SQLite takes an empty file as a
    new database); the descriptor that holds it, None where flock does not exist.

    Taken before SQLite opens the file and released after it closes it: closing any other
    descriptor of a file drops the process's POSIX (fcntl) locks on it, SQLite's included, so
    this descriptor must stay open for as long as the connection is.
    """
    try:
        import fcntl
    except ImportError:  # not POSIX: no protection against a second writer
        return None
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise DatabaseBusyError(
            f"{path}: another study is writing to this database (otter-gcs montecarlo still "
            f"running?); wait for it to finish or stop it, then --resume"
        ) from None
    return fd


# ------------------------------------------------------------------------------ definition
def _items(items: tuple[MissionItem, ...]) -> list[dict]:
    return [dataclasses.asdict(item) for item in items]


def same_values(a: object, b: object) -> bool:
    """Two parts of study definitions (JSON values) are equal, NaN equal to NaN (a berth
    without a heading, NAV_LAND param4 = NaN, is the same berth in both)."""
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def study_definition(study: Study) -> dict:
    """The identity of a study as JSON-ready data (everything but ``runs``).

    Missions carry their items and base scenario (as the scenario file text), so the
    database alone is enough to recompute or replay any run. ``parameters`` is present only
    when the study changes some, ``obstacles_as`` only in fence mode (a database written
    before studies had them stays resumable).
    """
    # Imported here, as in study_from_definition: the scenario modules load numba, which
    # the ground station's other commands do without.
    from gcs.montecarlo.scenarios import scenario_to_toml

    definition = {
        "seed": study.seed,
        "controllers": list(study.controllers),
        "timeout_s": study.timeout_s,
        "distributions": study.distributions.as_dict(),
        "missions": [
            {
                "name": m.name,
                "mission": _items(m.mission),
                "fence": _items(m.fence),
                "rally": _items(m.rally),
                "scenario_toml": scenario_to_toml(m.scenario),
            }
            for m in study.missions
        ],
    }
    if study.parameters:
        definition["parameters"] = dict(study.parameters)
    if study.obstacles_as != "radar":
        definition["obstacles_as"] = study.obstacles_as
    if study.timeout_s is None:
        # the limits each mission's path gave (a study with one --timeout has none: its
        # definition stays what it was before studies had per-mission limits)
        definition["mission_timeouts_s"] = list(study.mission_timeouts_s)
    return definition


def study_from_definition(definition: Mapping, runs: int) -> Study:
    """The :class:`Study` of a stored definition (inverse of :func:`study_definition`)."""
    from plant.scenario import load_scenario

    missions = []
    with tempfile.TemporaryDirectory() as tmp:
        for m in definition["missions"]:
            path = Path(tmp) / f"{m['name']}.toml"
            path.write_text(m["scenario_toml"], encoding="utf-8")
            scenario = dataclasses.replace(load_scenario(path), source=f"study:{m['name']}")
            missions.append(
                MissionSpec(
                    m["name"],
                    tuple(MissionItem(**d) for d in m["mission"]),
                    scenario,
                    fence=tuple(MissionItem(**d) for d in m["fence"]),
                    rally=tuple(MissionItem(**d) for d in m["rally"]),
                )
            )
    return Study(
        tuple(missions),
        controllers=tuple(definition["controllers"]),
        seed=definition["seed"],
        runs=runs,
        distributions=StudyDistributions(**definition["distributions"]),
        timeout_s=definition["timeout_s"],
        parameters=tuple(definition.get("parameters", {}).items()),
        obstacles_as=definition.get("obstacles_as", "radar"),
        mission_timeouts_s=tuple(definition.get("mission_timeouts_s", ())),
    )


def _canonical(value: object) -> str:
    return json.dumps(value, sort_keys=True, allow_nan=True)


# ------------------------------------------------------------------------------ database
class ResultsDatabase:
    """A study's SQLite file. Use as a context manager; only one process writes.

    Parameters
    ----------
    path : str or Path
        The ``.sqlite`` file; created if missing and ``create``.
    create : bool
        False for readers (report, export, replay): a missing file is an error instead of a
        new empty database left behind by a typo.
    writer : bool
        True for the study that runs: hold the database's writer lock until :meth:`close`.

    Raises
    ------
    FileNotFoundError
        ``path`` does not exist and ``create`` is False.
    DatabaseBusyError
        ``writer`` and another process holds the writer lock.
    """

    def __init__(self, path: str | Path, *, create: bool = True, writer: bool = False) -> None:
        self.path = Path(path)
        if not create and not self.path.is_file():
            raise FileNotFoundError(f"{self.path}: no such results database")
        self._lock_fd = _lock_for_writing(self.path) if writer else None
        self._conn = sqlite3.connect(str(self.path), timeout=30.0)
        self._conn.execute("PRAGMA journal_mode=WAL")
        self._conn.execute("PRAGMA synchronous=FULL")
        columns = ",\n  ".join(f"{c} {t}" for c, t, _ in RUN_COLUMN_DOCS)
        statuses = ", ".join(f"'{s}'" for s in STATUSES)
        with self._conn:
            self._conn.execute(
                "CREATE TABLE IF NOT EXISTS study (key TEXT PRIMARY KEY, value TEXT)"
            )
            self._conn.execute(
                f"CREATE TABLE IF NOT EXISTS runs (\n  {columns},\n"
                f"  CHECK (status IN ({statuses})),\n"
                f"  PRIMARY KEY ({', '.join(_KEY)}))"
            )
            self._upgrade()

    def _upgrade(self) -> None:
        """Give a database of an older version the columns added since (its rows get NULL).

        Its figures keep their meaning under the new names: its course_error_median_deg was
        the error against the LOS course, so it moves to los_course_error_median_deg (its
        course_error_median_deg, now chi - chi_d, becomes NULL: those runs did not record
        chi_d); its obstacle_clearance_m / collided (static obstacles, so the same figures)
        are copied into min_clearance_m / collisions (a 0/1 flag: one entry at least)."""
        have = {r[1] for r in self._conn.execute("PRAGMA table_info(runs)")}
        added = [c for c, _, _ in RUN_COLUMN_DOCS if c not in have]
        for column, sql_type, _ in RUN_COLUMN_DOCS:
            if column in added:
                self._conn.execute(f"ALTER TABLE runs ADD COLUMN {column} {sql_type}")
        if "los_course_error_median_deg" in added and "course_error_median_deg" in have:
            self._conn.execute(
                "UPDATE runs SET los_course_error_median_deg = course_error_median_deg, "
                "course_error_median_deg = NULL"
            )
        if "min_clearance_m" in added and "obstacle_clearance_m" in have:
            self._conn.execute(
                "UPDATE runs SET min_clearance_m = obstacle_clearance_m, collisions = collided"
            )

    def __enter__(self) -> ResultsDatabase:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the connection (every row is already committed) and drop the writer lock."""
        self._conn.close()
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None

    # -- study
    def _get(self, key: str) -> object | None:
        row = self._conn.execute("SELECT value FROM study WHERE key = ?", (key,)).fetchone()
        return None if row is None else json.loads(row[0])

    def _put(self, key: str, value: object) -> None:
        self._conn.execute(
            "INSERT OR REPLACE INTO study (key, value) VALUES (?, ?)", (key, _canonical(value))
        )

    def has_study(self) -> bool:
        """True if a study was recorded."""
        return self._get("definition") is not None

    def record_study(
        self, study: Study, code: str, *, resume: bool, allow_code_change: bool = False
    ) -> None:
        """Record ``study`` (new database) or check it against the stored one (resume).

        Parameters
        ----------
        study : Study
            The study about to run.
        code : str
            :func:`gcs.montecarlo.study.code_version` of this process.
        resume : bool
            True: the database may hold this study already; False: it must hold none.
        allow_code_change : bool
            Resume even though the code version differs from the one recorded.

        Raises
        ------
        StudyMismatchError
            A study exists and ``resume`` is False; the stored definition differs; the code
            changed and ``allow_code_change`` is False.
        """
        definition = json.loads(_canonical(study_definition(study)))
        stored = self._get("definition")
        with self._conn:
            if stored is None:
                self._put("definition", definition)
                self._put("code_version", [code])
                self._put("runs", study.runs)
                return
            if not resume:
                raise StudyMismatchError(
                    f"{self.path}: holds a study already; pass --resume to continue it or "
                    f"choose another --db"
                )
            if not same_values(stored, definition):
                keys = definition.keys() | stored.keys()
                differing = sorted(
                    k for k in keys if not same_values(definition.get(k), stored.get(k))
                )
                raise StudyMismatchError(
                    f"{self.path}: holds another study (differs in: {', '.join(differing)}); "
                    f"expected the same missions, scenarios, controllers, seed, timeout, "
                    f"distributions and parameters to resume"
                )
            versions = list(self._get("code_version") or [])
            if versions and versions[-1] != code and not allow_code_change:
                raise StudyMismatchError(
                    f"{self.path}: written by {versions[-1]!r}, this is {code!r}; resuming "
                    f"would mix results of two code versions (pass --allow-code-change to "
                    f"do it anyway)"
                )
            if not versions or versions[-1] != code:
                versions.append(code)
            self._put("code_version", versions)
            self._put("runs", max(int(self._get("runs") or 0), study.runs))

    def study(self) -> Study:
        """The recorded study, with the number of runs requested so far."""
        definition = self._get("definition")
        if definition is None:
            raise StudyMismatchError(f"{self.path}: holds no study")
        return study_from_definition(definition, int(self._get("runs")))

    def code_versions(self) -> list[str]:
        """Code versions that wrote rows, oldest first."""
        return list(self._get("code_version") or [])

    # -- rows
    def done(self, status: str | None = None) -> set[tuple[int, int, str]]:
        """(mission_index, run_index, controller) of every stored row, or of those with
        ``status`` ("error" for ``--retry-errors``)."""
        query = f"SELECT {', '.join(_KEY)} FROM runs"
        if status is None:
            return {tuple(r) for r in self._conn.execute(query)}
        return {tuple(r) for r in self._conn.execute(f"{query} WHERE status = ?", (status,))}

    def insert(self, row: Mapping[str, object], *, replace_error: bool = False) -> None:
        """Insert one run's row and commit it.

        Parameters
        ----------
        row : mapping
            Values of :data:`RUN_COLUMNS`.
        replace_error : bool
            The run was flown again after an error (``--retry-errors``): its "error" row, if
            any, is replaced in the same transaction (so an interrupted retry keeps it).

        Raises
        ------
        KeyError
            ``row`` lacks a column of :data:`RUN_COLUMNS`.
        sqlite3.IntegrityError
            The (mission, run, controller) has a row already (one that is not an error, with
            ``replace_error``), or the status is not one of :data:`STATUSES`.
        """
        values = [row[c] for c in RUN_COLUMNS]
        placeholders = ", ".join("?" for _ in RUN_COLUMNS)
        with self._conn:
            if replace_error:
                self._conn.execute(
                    f"DELETE FROM runs WHERE {' AND '.join(f'{k} = ?' for k in _KEY)}"
                    " AND status = 'error'",
                    [row[k] for k in _KEY],
                )
            self._conn.execute(
                f"INSERT INTO runs ({', '.join(RUN_COLUMNS)}) VALUES ({placeholders})", values
            )

    def rows(self) -> list[dict[str, object]]:
        """Every row, ordered by mission, run and controller."""
        return list(self.iter_rows())

    def iter_rows(self) -> Iterator[dict[str, object]]:
        """The rows one at a time, ordered by mission, run and controller."""
        cursor = self._conn.execute(
            f"SELECT {', '.join(RUN_COLUMNS)} FROM runs ORDER BY {', '.join(_KEY)}"
        )
        for values in cursor:
            yield dict(zip(RUN_COLUMNS, values, strict=True))
