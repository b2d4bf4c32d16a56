"""The report of a Monte-Carlo study: Table B.1, rates, Figs. 5.12-5.14 (thesis 5.3, App. B).

Aggregation. Per run the thesis' ``RunSimulations`` listing (Appendix C) computes
``median_e(i) = median(|e|)`` and ``median_chi_e(i) = median(|chi_e|)`` of the run, and the
energy ``tau_1_int(end) + tau_6_int(end)`` (4.7); its returned "totals" (``cross_track``,
``course_error``, ``mean_energy``) are *means* over runs of per-run *means*. Table B.1 however
is headed "Total median e", "Total median chi~" and "Median energy consumption", and 5.4.1
explains that medians were chosen over means. This report therefore uses, per controller,
the **median over runs of the per-run medians** (and the median over runs of the energy),
over the runs that completed (a run that timed out has no comparable figures; their count is
given beside). The per-run figures come from :mod:`gcs.summary` (true state; chi~ against the
autopilot's course reference chi_d as the thesis defines it, and beside it against the LOS
course from the true position; see ``gcs.metrics``).

Path following and docking are measured apart: the per-run errors end where the docking
manoeuvre takes the boat over (:mod:`gcs.summary`), the docking has its own section
(:mod:`gcs.montecarlo.docking_report`).

Rates: success = completed runs / runs; collision = runs whose TRUE track entered an
obstacle's safe circle R_o (where it really was) / runs with obstacles; docking = runs that
docked / runs of a mission with a berth. Obstacles: collisions summed, the smallest
clearance, the median extra length sailed beyond the mission path, the most replans in a run.

Outputs in ``out_dir``: ``report.md``, ``table_b1.csv``, ``fig_5_12_iterations.png``,
``fig_5_13_histograms.png``, ``fig_5_14_boxplots.png``.
"""

from __future__ import annotations

import csv
import statistics
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from gcs.montecarlo.database import ResultsDatabase
from gcs.montecarlo.docking_report import docking_counts, docking_lines
from gcs.montecarlo.obstacle_report import obstacle_lines
from gcs.montecarlo.share_cell import share_cell
from gcs.montecarlo.study import Study, describe_timeouts

__all__ = [
    "LABELS",
    "THESIS_TABLE_B1",
    "TableB1Row",
    "controller_key",
    "format_energy",
    "format_value",
    "table_b1",
    "write_report",
    "write_study_report",
]

#: Thesis Table B.1: controller -> (total median e [m], total median chi~ [deg], median energy).
THESIS_TABLE_B1: dict[str, tuple[float, float, float]] = {
    "pid": (0.111, 1.36, 1_270_548.0),
    "pidsmc": (0.044, 0.46, 1_260_208.0),
    "stc": (0.027, 0.21, 1_256_567.0),
}
#: Controller names as the thesis prints them.
LABELS = {"pid": "PID", "pidsmc": "PID-SMC", "stc": "STC"}
_ORDER = ("pid", "pidsmc", "stc")


@dataclass(frozen=True)
class TableB1Row:
    """One controller's line of Table B.1 and its rates, for one mission.

    Attributes
    ----------
    mission, controller : str
        Names.
    runs, completed, failed, errors : int
        Rows by status.
    median_cross_track_m : float or None
        Median over completed runs of the per-run median |e| [m], e against the uploaded
        mission path.
    median_route_cross_track_m : float or None
        The same with e against the route flown (the replanned waypoints, then the mission's
        from the rejoin point on), as the thesis' listing measures it [m].
    median_course_error_deg : float or None
        Median over completed runs of the per-run median |chi~| [deg], chi~ = chi - chi_d
        against the autopilot's course reference model (the thesis' definition).
    median_los_course_error_deg : float or None
        The same against the LOS course chi_LOS from the true position [deg].
    median_energy : float or None
        Median over completed runs of the energy (4.7) [-].
    median_duration_s : float or None
        Median over completed runs of the mission time [s].
    success_rate : float
        completed / runs, in [0, 1].
    collision_rate : float or None
        Runs with a collision / runs with obstacles (flown, not error), None if none.
    collisions : int
        Entries into obstacles' R_o circles, summed over the runs.
    min_clearance_m : float or None
        Smallest clearance of any flown run [m] (< 0: inside an obstacle), None without.
    median_extra_length_m : float or None
        Median over completed runs of the length sailed beyond the mission path [m].
    replans_max : int
        Most replans in one run.
    collided_runs, obstacle_runs : int
        Runs with a collision, and runs with obstacles (flown, not error).
    """

    mission: str
    controller: str
    runs: int
    completed: int
    failed: int
    errors: int
    median_cross_track_m: float | None
    median_course_error_deg: float | None
    median_energy: float | None
    median_duration_s: float | None
    success_rate: float
    collision_rate: float | None
    median_los_course_error_deg: float | None = None
    collisions: int = 0
    min_clearance_m: float | None = None
    median_extra_length_m: float | None = None
    replans_max: int = 0
    median_route_cross_track_m: float | None = None
    collided_runs: int = 0
    obstacle_runs: int = 0


def _median(values: Sequence[object]) -> float | None:
    kept = [float(v) for v in values if v is not None]
    return statistics.median(kept) if kept else None


def controller_key(controller: str) -> tuple[int, str]:
    """Sort key: the thesis' order (PID, PID-SMC, STC), other names after it."""
    return (_ORDER.index(controller) if controller in _ORDER else len(_ORDER), controller)


def table_b1(rows: Sequence[Mapping[str, object]]) -> list[TableB1Row]:
    """Table B.1 and the rates per (mission, controller), from database rows."""
    groups: dict[tuple[str, str], list[Mapping[str, object]]] = {}
    for row in rows:
        groups.setdefault((str(row["mission"]), str(row["controller"])), []).append(row)
    table = []
    for (mission, controller), group in sorted(
        groups.items(), key=lambda kv: (kv[0][0], controller_key(kv[0][1]))
    ):
        ok = [r for r in group if r["status"] == "completed"]
        with_obstacles = [r for r in group if r["collisions"] is not None]
        clearances = [r["min_clearance_m"] for r in with_obstacles]
        collided = sum(int(r["collisions"]) > 0 for r in with_obstacles)
        table.append(
            TableB1Row(
                mission=mission,
                controller=controller,
                runs=len(group),
                completed=len(ok),
                failed=sum(r["status"] == "failed" for r in group),
                errors=sum(r["status"] == "error" for r in group),
                median_cross_track_m=_median([r["cross_track_median_m"] for r in ok]),
                median_course_error_deg=_median([r["course_error_median_deg"] for r in ok]),
                median_energy=_median([r["energy"] for r in ok]),
                median_duration_s=_median([r["duration_s"] for r in ok]),
                success_rate=len(ok) / len(group),
                collision_rate=collided / len(with_obstacles) if with_obstacles else None,
                median_los_course_error_deg=_median([r["los_course_error_median_deg"] for r in ok]),
                collisions=sum(int(r["collisions"]) for r in with_obstacles),
                min_clearance_m=min((c for c in clearances if c is not None), default=None),
                median_extra_length_m=_median([r["extra_length_m"] for r in ok]),
                replans_max=max((int(r["replans"] or 0) for r in group), default=0),
                median_route_cross_track_m=_median(
                    [r.get("route_cross_track_median_m") for r in ok]
                ),
                collided_runs=collided,
                obstacle_runs=len(with_obstacles),
            )
        )
    return table


def format_value(value: float | None, spec: str, suffix: str = "") -> str:
    """``value`` formatted with ``spec`` and ``suffix`` (e.g. " m"), "n/a" for None."""
    return "n/a" if value is None else f"{format(value, spec)}{suffix}"


def format_energy(value: float | None) -> str:
    """An energy (4.7) as the thesis prints it, whole with spaced thousands: 1 270 548."""
    return "n/a" if value is None else f"{value:,.0f}".replace(",", " ")


def _series(rows: Sequence[Mapping[str, object]], mission: str, controller: str, column: str):
    """(run_index, value) of completed runs, sorted by run."""
    pairs = sorted(
        (int(r["run_index"]), float(r[column]))
        for r in rows
        if r["mission"] == mission
        and r["controller"] == controller
        and r["status"] == "completed"
        and r[column] is not None
    )
    if not pairs:
        return np.empty(0), np.empty(0)
    runs, values = zip(*pairs, strict=True)
    return np.asarray(runs), np.asarray(values)


_PANELS = (
    ("cross_track_median_m", "Median cross-track error [m]"),
    ("course_error_median_deg", "Median course error [deg]"),
    ("energy", "Energy consumption (4.7) [-]"),
    ("duration_s", "Time used [s]"),
)


def _parameters_line(parameters: Sequence[tuple[str, float]]) -> str:
    if not parameters:
        return "Autopilot parameters: all at their defaults (docs/parameters.md)."
    changed = ", ".join(f"`{name}={value:g}`" for name, value in parameters)
    return f"Autopilot parameters set before every run (the rest at their defaults): {changed}."


def _figures(
    rows: Sequence[Mapping[str, object]],
    mission: str,
    controllers: list[str],
    out: Path,
    suffix: str,
) -> dict[str, Path]:
    paths = {}
    # Fig. 5.12: the per-iteration figures.
    fig = Figure(figsize=(10, 8), layout="constrained")
    axes = fig.subplots(4, 1, sharex=True)
    for ax, (column, title) in zip(axes, _PANELS, strict=True):
        for c in controllers:
            x, y = _series(rows, mission, c, column)
            ax.plot(x, y, lw=0.6, label=LABELS.get(c, c))
        ax.set_ylabel(title, fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("Iteration (run index)")
    fig.suptitle(f"Monte-Carlo results at given iterations ({mission}), cf. thesis Fig. 5.12")
    paths["fig_5_12"] = out / f"fig_5_12_iterations{suffix}.png"
    fig.savefig(paths["fig_5_12"], dpi=110)

    # Fig. 5.13: bar-chart (histogram) representation.
    fig = Figure(figsize=(10, 7), layout="constrained")
    axes = fig.subplots(2, 2).ravel()
    for ax, (column, title) in zip(axes, _PANELS, strict=True):
        data = [_series(rows, mission, c, column)[1] for c in controllers]
        finite = np.concatenate([d for d in data if d.size] or [np.zeros(1)])
        bins = np.histogram_bin_edges(finite, bins=40)
        for c, d in zip(controllers, data, strict=True):
            ax.hist(d, bins=bins, alpha=0.5, label=LABELS.get(c, c))
        ax.set_xlabel(title, fontsize=8)
        ax.set_ylabel("Runs", fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Monte-Carlo results as histograms ({mission}), cf. thesis Fig. 5.13")
    paths["fig_5_13"] = out / f"fig_5_13_histograms{suffix}.png"
    fig.savefig(paths["fig_5_13"], dpi=110)

    # Fig. 5.14: box plots of the per-run median errors.
    fig = Figure(figsize=(10, 4.5), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, (column, title) in zip(axes, _PANELS[:2], strict=True):
        data = [_series(rows, mission, c, column)[1] for c in controllers]
        ax.boxplot(data, tick_labels=[LABELS.get(c, c) for c in controllers])
        ax.set_ylabel(title, fontsize=8)
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"Box plots of the per-run median errors ({mission}), cf. thesis Fig. 5.14")
    paths["fig_5_14"] = out / f"fig_5_14_boxplots{suffix}.png"
    fig.savefig(paths["fig_5_14"], dpi=110)
    return paths


def write_report(db_path: str | Path, out_dir: str | Path) -> Path:
    """Write the report of the study in ``db_path`` to ``out_dir``; the path of report.md.

    Raises
    ------
    FileNotFoundError
        A database does not exist.
    gcs.montecarlo.database.StudyMismatchError
        The database holds no study.
    ValueError
        The database holds no rows.
    """
    with ResultsDatabase(db_path, create=False) as db:
        study = db.study()
        versions = db.code_versions()
        rows = db.rows()
    if not rows:
        raise ValueError(f"{db_path}: the study has no rows yet; nothing to report")
    return write_study_report(study, versions, rows, Path(db_path).name, out_dir)


def write_study_report(
    study: Study,
    versions: Sequence[str],
    rows: Sequence[Mapping[str, object]],
    db_name: str,
    out_dir: str | Path,
) -> Path:
    """The report of a study already read from its database (``db_name`` names it in the
    text) to ``out_dir``; the path of report.md. ``rows`` must not be empty."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    table = table_b1(rows)
    _write_table_csv(out / "table_b1.csv", table)
    lines = _intro_lines(study, versions, rows, db_name)
    missions = sorted({t.mission for t in table})
    for mission in missions:
        mrows = [t for t in table if t.mission == mission]
        lines += _table_b1_lines(mission, mrows)
        lines += _rates_lines(rows, mission, mrows)
        controllers = sorted({t.controller for t in mrows}, key=controller_key)
        lines += obstacle_lines(rows, mission, controllers, LABELS)
        lines += _error_note_lines()
        lines += docking_lines(rows, mission, controllers, LABELS)
        suffix = "" if len(missions) == 1 else f"_{mission}"
        lines += _figure_lines(_figures(rows, mission, controllers, out, suffix))
    report = out / "report.md"
    report.write_text("\n".join(lines), encoding="utf-8")
    return report


def _write_table_csv(path: Path, table: Sequence[TableB1Row]) -> None:
    """Table B.1 as CSV, floats as repr (every digit), None as an empty cell."""
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        fields = list(TableB1Row.__dataclass_fields__)
        writer.writerow(fields)
        for t in table:
            writer.writerow(
                ["" if getattr(t, f) is None else repr(getattr(t, f)) if isinstance(
                    getattr(t, f), float) else getattr(t, f) for f in fields]
            )  # fmt: skip


def _intro_lines(
    study: Study, versions: Sequence[str], rows: Sequence[Mapping[str, object]], db_name: str
) -> list[str]:
    """The report's head: the database, the code, the scenario draws and the aggregation."""
    d = study.distributions
    return [
        "# Monte-Carlo study report",
        "",
        f"Database `{db_name}`: {len(rows)} rows; study seed {study.seed}, "
        f"{study.runs} runs requested per mission and controller, mission timeout "
        f"{describe_timeouts(study)}. Code: {', '.join(f'`{v}`' for v in versions)}.",
        "",
        "Scenario per run (thesis 4.3, 4.7.2, 5): initial current "
        f"V_c ~ U[{d.V_c0_min_mps:g}, {d.V_c0_max_mps:g}] m/s, "
        f"beta_c ~ U[{np.degrees(d.beta_c0_min_rad):g}, {np.degrees(d.beta_c0_max_rad):g}] deg, "
        f"{'Gauss-Markov evolution (4.4)' if d.gauss_markov else 'constant current'}; "
        f"{d.obstacles_min}..{d.obstacles_max} obstacles on the path with "
        f"R_o ~ U[{d.R_o_min_m:g}, {d.R_o_max_m:g}] m, known to the autopilot only "
        + (
            "as fence exclusion circles (radar off)."
            if study.obstacles_as == "fence"
            else "through the plant's radar."
        )
        + " The same scenario for every controller.",
        "",
        _parameters_line(study.parameters),
        "",
        "Aggregation: median over completed runs of the per-run median |e| and |course error|, "
        "and of the energy (4.7) (see `gcs/montecarlo/report.py` for why the median of medians "
        "and how the thesis' listing differs). The errors measure path following, as the "
        "thesis' Table B.1 does: each run's medians end where the docking manoeuvre takes the "
        "boat over ('Dock: approaching'); the docking is measured by its own figures below. "
        "Energy and time cover the whole run.",
        "",
    ]


def _table_b1_lines(mission: str, mrows: Sequence[TableB1Row]) -> list[str]:
    """A mission's heading and its Table B.1 beside the thesis'."""
    lines = [
        f"## Mission `{mission}`",
        "",
        "### Table B.1 (ours beside the thesis')",
        "",
        "| Controller | runs (completed) | Total median e | thesis | e to the uploaded path | "
        "Total median chi~ | thesis | chi - chi_LOS | Median energy | thesis |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for t in mrows:
        th = THESIS_TABLE_B1.get(t.controller)
        lines.append(
            f"| {LABELS.get(t.controller, t.controller)} | {t.runs} ({t.completed}) | "
            f"{format_value(t.median_route_cross_track_m, '.4f', ' m')} | "
            f"{'' if th is None else f'{th[0]:.3f} m'} | "
            f"{format_value(t.median_cross_track_m, '.4f', ' m')} | "
            f"{format_value(t.median_course_error_deg, '.3f', '°')} | "
            f"{'' if th is None else f'{th[1]:.2f}°'} | "
            f"{format_value(t.median_los_course_error_deg, '.3f', '°')} | "
            f"{format_energy(t.median_energy)} | "
            f"{'' if th is None else format_energy(th[2])} |"
        )
    return lines


def _rates_lines(
    rows: Sequence[Mapping[str, object]], mission: str, mrows: Sequence[TableB1Row]
) -> list[str]:
    """A mission's success, failure, error, collision and docking rates per controller."""
    lines = [
        "",
        "### Rates",
        "",
        "| Controller | success | failed | errors | collision | docking | median time |",
        "|---|---|---|---|---|---|---|",
    ]
    for t in mrows:
        group = [r for r in rows if (r["mission"], r["controller"]) == (mission, t.controller)]
        lines.append(
            f"| {LABELS.get(t.controller, t.controller)} | {share_cell(t.completed, t.runs)} | "
            f"{t.failed} | {t.errors} | {share_cell(t.collided_runs, t.obstacle_runs)} | "
            f"{share_cell(*docking_counts(group))} | "
            f"{format_value(t.median_duration_s, '.1f', ' s')} |"
        )
    lines += [
        "",
        "Collision: the TRUE track entered an obstacle's safe circle R_o (where the "
        "obstacle really was). Docking: the runs of a mission with a berth (NAV_LAND) "
        "that docked.",
        "",
    ]
    return lines


def _error_note_lines() -> list[str]:
    """What Table B.1's errors measure."""
    return [
        "e: the cross-track error against the route flown, the replanned waypoints while "
        "they are flown and the mission's from the rejoin point on (the thesis' listing "
        "measures it against its active waypoints); 'e to the uploaded path' against the "
        "mission's own legs throughout. "
        "chi~ = chi - chi_d, chi_d the output of the autopilot's course reference model "
        "(the thesis' definition, Table B.1 and its listing); chi - chi_LOS is against the "
        "LOS course from the true position instead.",
        "",
    ]


def _figure_lines(paths: Mapping[str, Path]) -> list[str]:
    """Links to a mission's Figs. 5.12-5.14."""
    return [
        "### Figures",
        "",
        f"![Fig. 5.12]({paths['fig_5_12'].name})",
        "",
        f"![Fig. 5.13]({paths['fig_5_13'].name})",
        "",
        f"![Fig. 5.14]({paths['fig_5_14'].name})",
        "",
    ]
