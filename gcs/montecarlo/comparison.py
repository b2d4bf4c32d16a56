"""Two or more Monte-Carlo studies side by side: what changed between them and what it did.

The use is "rerun the study with one thing changed" (a gain with ``--param``, a distribution,
a scenario) and ask whether it helped. The first database is the baseline; every other is
compared with it:

- **what differs** in the recorded definitions (seed, controllers, timeout, distributions,
  autopilot parameters with their defaults, missions and base scenarios);
- **Table B.1 of each**, with the change of every figure from the baseline in per cent;
- **paired runs**, when the two studies draw the same scenario for run i (same seed,
  distributions, missions and base scenarios: :func:`gcs.montecarlo.scenarios.draw_scenario`
  depends on nothing else). Run i then differs only by what was changed, so per controller
  and figure the report gives the median of the per-run differences (study - baseline), the
  share of runs in which the study's figure is lower, and the two-sided p-value of the
  Wilcoxon signed-rank test on the differences (:func:`scipy.stats.wilcoxon`): a paired test
  needs far fewer runs than comparing two medians to see a small effect. Only runs that
  completed in both studies are paired.

Outputs in ``out_dir``: ``compare.md``, ``compare.csv`` (the paired figures, one line per
study, mission, controller and figure) and each study's own report in ``out_dir/LABEL/``
(:func:`gcs.montecarlo.report.write_study_report`), LABEL being the database's file stem.
"""

from __future__ import annotations

import csv
import statistics
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from gcs.montecarlo.database import ResultsDatabase, same_values, study_definition
from gcs.montecarlo.report import (
    LABELS,
    TableB1Row,
    controller_key,
    format_energy,
    format_value,
    table_b1,
    write_study_report,
)
from gcs.montecarlo.share_cell import share_cell
from gcs.montecarlo.study import Study

__all__ = [
    "FIGURES",
    "PairedFigure",
    "StudyResults",
    "definition_changes",
    "paired_figures",
    "write_comparison",
]


def _metres(value: float | None) -> str:
    return format_value(value, ".4f", " m")


def _degrees(value: float | None) -> str:
    return format_value(value, ".3f", " deg")


#: The figures compared run by run: database column -> (name, formatter).
FIGURES: dict[str, tuple[str, Callable[[float | None], str]]] = {
    "cross_track_median_m": ("median e", _metres),
    "course_error_median_deg": ("median chi~", _degrees),
    "energy": ("energy (4.7)", format_energy),
}
# Table B.1's figures: TableB1Row attribute, formatter.
_TABLE_B1_CELLS = (
    ("median_cross_track_m", _metres),
    ("median_course_error_deg", _degrees),
    ("median_energy", format_energy),
)
# What makes run i draw the same scenario in two studies.
_SCENARIO_KEYS = ("seed", "distributions", "missions")


@dataclass(frozen=True)
class StudyResults:
    """One database, read whole.

    Attributes
    ----------
    label : str
        Name in the report: the file stem, made unique with a suffix.
    path : Path
        The database.
    study : Study
        The recorded study.
    versions : list of str
        Code versions that wrote its rows.
    definition : dict
        The recorded study definition (:func:`gcs.montecarlo.database.study_definition`).
    rows : list of dict
        Every row, ordered by mission, run and controller.
    """

    label: str
    path: Path
    study: Study
    versions: list[str]
    definition: dict
    rows: list[dict]


@dataclass(frozen=True)
class PairedFigure:
    """One figure of one controller, run by run against the baseline.

    Attributes
    ----------
    mission, controller, column : str
        The mission, controller and database column (a key of :data:`FIGURES`).
    pairs : int
        Runs completed in both studies.
    median_difference : float or None
        Median over the pairs of (study - baseline), in the column's unit.
    lower_share : float or None
        Share of the pairs in which the study's figure is lower, in [0, 1].
    p_value : float or None
        Two-sided Wilcoxon signed-rank p-value of the differences; 1.0 if they are all zero,
        None for fewer than 2 pairs.
    """

    mission: str
    controller: str
    column: str
    pairs: int
    median_difference: float | None
    lower_share: float | None
    p_value: float | None


def _load(paths: Sequence[str | Path]) -> list[StudyResults]:
    results, labels = [], set()
    for path in paths:
        path = Path(path)
        with ResultsDatabase(path, create=False) as db:
            study = db.study()
            versions = db.code_versions()
            rows = db.rows()
        label, k = path.stem, 2
        while label in labels:
            label, k = f"{path.stem}-{k}", k + 1
        labels.add(label)
        results.append(StudyResults(label, path, study, versions, study_definition(study), rows))
    return results


def _default_parameters(names: set[str]) -> dict[str, float]:
    from autopilot.vehicle.configuration import VesselModel, default_parameter_table

    table = default_parameter_table(VesselModel.otter())
    return {name: table.get(name) for name in names if name in table}


def definition_changes(base: Mapping, other: Mapping) -> list[str]:
    """What ``other`` changes from ``base`` (two study definitions), one line each, in words;
    [] if they define the same study."""
    changes = []
    for key in ("seed", "controllers", "timeout_s", "mission_timeouts_s"):
        if base.get(key) != other.get(key):
            changes.append(f"{key}: {base.get(key)} -> {other.get(key)}")
    # a definition without the key is a radar study (written before the fence mode existed)
    b_mode, o_mode = base.get("obstacles_as", "radar"), other.get("obstacles_as", "radar")
    if b_mode != o_mode:
        changes.append(f"obstacles_as: {b_mode} -> {o_mode}")
    bd, od = base.get("distributions", {}), other.get("distributions", {})
    for name in sorted(bd.keys() | od.keys()):
        if bd.get(name) != od.get(name):
            changes.append(f"distributions.{name}: {bd.get(name)} -> {od.get(name)}")
    bp, op = base.get("parameters", {}), other.get("parameters", {})
    defaults = _default_parameters(bp.keys() | op.keys())

    def value(given: Mapping[str, float], name: str) -> str:
        if name in given:
            return f"{given[name]:g}"
        # a name this code's table no longer declares (a study of older code) has no default
        return f"{defaults[name]:g} (default)" if name in defaults else "its default"

    for name in sorted(bp.keys() | op.keys()):
        if bp.get(name) != op.get(name):
            changes.append(f"parameter {name}: {value(bp, name)} -> {value(op, name)}")
    bm = {m["name"]: m for m in base.get("missions", [])}
    om = {m["name"]: m for m in other.get("missions", [])}
    for name in sorted(bm.keys() | om.keys()):
        if name not in om:
            changes.append(f"mission {name}: not in this study")
        elif name not in bm:
            changes.append(f"mission {name}: not in the baseline")
        else:
            for part, words in (
                ("mission", "the mission items differ"),
                ("fence", "the fence differs"),
                ("rally", "the rally points differ"),
                ("scenario_toml", "the base scenario differs"),
            ):
                if not same_values(bm[name][part], om[name][part]):
                    changes.append(f"mission {name}: {words}")
    return changes


def _same_scenarios(base: Mapping, other: Mapping) -> bool:
    return all(same_values(base.get(k), other.get(k)) for k in _SCENARIO_KEYS)


def _wilcoxon_p(differences: list[float]) -> float | None:
    if len(differences) < 2:
        return None
    if not any(differences):
        return 1.0  # identical runs: nothing to test (scipy refuses all-zero differences)
    from scipy.stats import wilcoxon

    return float(wilcoxon(differences).pvalue)


def paired_figures(
    base_rows: Sequence[Mapping[str, object]], rows: Sequence[Mapping[str, object]]
) -> list[PairedFigure]:
    """Run-by-run differences (rows - base_rows) per mission, controller and figure, over
    the runs completed in both; in mission, controller (thesis order) and figure order."""

    def completed(source: Sequence[Mapping[str, object]]) -> dict[tuple, Mapping]:
        return {
            (r["mission"], r["controller"], r["run_index"]): r
            for r in source
            if r["status"] == "completed"
        }

    base, mine = completed(base_rows), completed(rows)
    common = sorted(base.keys() & mine.keys())
    groups = sorted({(m, c) for m, c, _ in common}, key=lambda g: (g[0], controller_key(g[1])))
    figures = []
    for mission, controller in groups:
        keys = [k for k in common if k[0] == mission and k[1] == controller]
        for column in FIGURES:
            d = [
                float(mine[k][column]) - float(base[k][column])
                for k in keys
                if mine[k][column] is not None and base[k][column] is not None
            ]
            figures.append(
                PairedFigure(
                    mission,
                    controller,
                    column,
                    len(d),
                    statistics.median(d) if d else None,
                    sum(x < 0.0 for x in d) / len(d) if d else None,
                    _wilcoxon_p(d),
                )
            )
    return figures


def _rows(rows: Sequence[object]) -> str:
    return f"{len(rows)} row{'' if len(rows) == 1 else 's'}"


def _row(table: Sequence[TableB1Row], mission: str, controller: str) -> TableB1Row | None:
    return next((t for t in table if t.mission == mission and t.controller == controller), None)


def _percent(value: float | None, base: float | None) -> str:
    if value is None or base is None or base == 0.0:
        return ""
    return f"{100.0 * (value - base) / abs(base):+.1f} %"


def _p(value: float | None) -> str:
    if value is None:
        return "n/a"
    return f"{value:.2g}" if value >= 1e-4 else "< 1e-4"


def write_comparison(db_paths: Sequence[str | Path], out_dir: str | Path) -> Path:
    """Compare the studies in ``db_paths`` (the first is the baseline) into ``out_dir``; the
    path of compare.md.

    Raises
    ------
    ValueError
        Fewer than two databases, or one without rows.
    FileNotFoundError
        A database does not exist.
    gcs.montecarlo.database.StudyMismatchError
        A database holds no study.
    """
    if len(db_paths) < 2:
        raise ValueError(f"compare: expected at least two databases, got {len(db_paths)}")
    studies = _load(db_paths)
    for s in studies:
        if not s.rows:
            raise ValueError(f"{s.path}: the study has no rows yet; nothing to compare")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for s in studies:
        write_study_report(s.study, s.versions, s.rows, s.path.name, out / s.label)
    base = studies[0]
    tables = {s.label: table_b1(s.rows) for s in studies}
    # run by run against the baseline, for the studies that draw the baseline's scenarios
    paired = {
        s.label: paired_figures(base.rows, s.rows)
        for s in studies[1:]
        if _same_scenarios(base.definition, s.definition)
    }

    lines = [
        "# Monte-Carlo studies compared",
        "",
        f"Baseline: `{base.label}` ({base.path.name}, {_rows(base.rows)}). Each study's "
        "own report (Table B.1 beside the thesis', rates, Figs. 5.12-5.14) is in its folder.",
        "",
        "## What differs from the baseline",
        "",
    ]
    for s in studies[1:]:
        changes = definition_changes(base.definition, s.definition)
        pairing = (
            "runs paired with the baseline's: run i has the same scenario in both"
            if s.label in paired
            else "runs NOT paired: the scenarios differ, so only the medians compare"
        )
        lines.append(f"- `{s.label}` ({s.path.name}, {_rows(s.rows)}; {pairing}):")
        lines += [f"  - {c}" for c in changes] or ["  - nothing: the same study"]
    lines.append("")

    paired_lines: list[dict[str, object]] = []
    missions = sorted({t.mission for rows in tables.values() for t in rows})
    for mission in missions:
        lines += [
            f"## Mission `{mission}`",
            "",
            "### Table B.1 of each study (change from the baseline)",
            "",
            "| Controller | Study | runs (completed) | Total median e | change | "
            "Total median chi~ | change | Median energy | change | success |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        base_rows = {t.controller: t for t in tables[base.label] if t.mission == mission}
        controllers = sorted(
            {t.controller for rows in tables.values() for t in rows if t.mission == mission},
            key=controller_key,
        )
        for c in controllers:
            b = base_rows.get(c)
            for study in studies:
                t = _row(tables[study.label], mission, c)
                if t is None:
                    continue
                cells = []
                for attribute, formatted in _TABLE_B1_CELLS:
                    value = getattr(t, attribute)
                    change = (
                        "" if study is base or b is None else _percent(value, getattr(b, attribute))
                    )
                    cells += [formatted(value), change]
                lines.append(
                    f"| {LABELS.get(c, c)} | `{study.label}` | {t.runs} ({t.completed}) | "
                    f"{' | '.join(cells)} | {share_cell(t.completed, t.runs)} |"
                )
        lines.append("")
        for s in studies[1:]:
            if s.label not in paired:
                continue
            figures = [f for f in paired[s.label] if f.mission == mission]
            lines += [
                f"### `{s.label}` run by run against `{base.label}`",
                "",
                "Median of (study - baseline) over the runs completed in both, the share of runs "
                "in which the study's figure is lower, and the Wilcoxon signed-rank p-value.",
                "",
                "| Controller | Figure | pairs | median difference | lower in | p |",
                "|---|---|---|---|---|---|",
            ]
            for f in figures:
                name, formatted = FIGURES[f.column]
                sign = "+" if f.median_difference is not None and f.median_difference > 0 else ""
                lines.append(
                    f"| {LABELS.get(f.controller, f.controller)} | {name} | {f.pairs} | "
                    f"{sign}{formatted(f.median_difference)} | "
                    f"{'n/a' if f.lower_share is None else f'{100 * f.lower_share:.0f} %'} | "
                    f"{_p(f.p_value)} |"
                )
                paired_lines.append({"study": s.label, "baseline": base.label, **f.__dict__})
            lines.append("")
    with open(out / "compare.csv", "w", newline="", encoding="utf-8") as fh:
        fields = ["study", "baseline", *PairedFigure.__dataclass_fields__]
        writer = csv.DictWriter(fh, fieldnames=fields)
        writer.writeheader()
        for line in paired_lines:
            writer.writerow(
                {k: "" if v is None else repr(v) if isinstance(v, float) else v
                 for k, v in line.items()}
            )  # fmt: skip
    report = out / "compare.md"
    report.write_text("\n".join(lines), encoding="utf-8")
    return report
