"""The docking figures of a Monte-Carlo study per (mission, controller): the docking rate and
the distributions (median, 95th percentile, worst) of the position, heading and pose errors,
the impact speed and the docking time (columns of ``gcs.docking_metrics``)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from gcs.montecarlo.percentiles import percentile_cell, percentiles
from gcs.montecarlo.share_cell import share_cell

#: The percentiles of a docking figure in the report: median, 95th, worst.
_DISTRIBUTION = (50.0, 95.0, 100.0)
#: (column, heading, unit, format) of the distributions in the report.
DOCK_COLUMNS = (
    ("dock_position_error_m", "position error", " m", ".3f"),
    ("dock_heading_error_deg", "heading error", "°", ".2f"),
    ("dock_pose_error", "pose error E", "", ".3f"),
    ("impact_speed_mps", "impact speed", " m/s", ".3f"),
    ("dock_time_s", "docking time", " s", ".1f"),
)


def docking_counts(rows: Sequence[Mapping[str, object]]) -> tuple[int, int]:
    """(runs that docked, runs with a berth) of the rows."""
    with_berth = [r for r in rows if r["docked"] is not None]
    return sum(int(r["docked"]) for r in with_berth), len(with_berth)


def distribution(values: Sequence[object]) -> tuple[float, float, float] | None:
    """(median, 95th percentile, max) of the values that are not None; None if none are."""
    found = percentiles(values, _DISTRIBUTION)
    return None if found is None else (found[0], found[1], found[2])


def docking_lines(
    rows: Sequence[Mapping[str, object]], mission: str, controllers: Sequence[str], labels
) -> list[str]:
    """The report's docking section for one mission (Markdown lines)."""
    lines = [
        "### Docking",
        "",
        "Errors of the docked runs, from the true pose when the vehicle reported Docked (E = d"
        " + 0.75^d h, d in m, h in rad, the VRX scoring); impact: the largest speed into the"
        " quay at a contact. Each cell: median / 95th percentile / worst.",
        "",
        "| Controller | docked | attempts (mean) | "
        + " | ".join(heading for _, heading, _, _ in DOCK_COLUMNS)
        + " |",
        "|---|---|---|" + "---|" * len(DOCK_COLUMNS),
    ]
    for controller in controllers:
        group = [r for r in rows if r["mission"] == mission and r["controller"] == controller]
        docked = [r for r in group if r["docked"]]
        attempts = [int(r["dock_attempts"]) for r in group if r["dock_attempts"] is not None]
        cells = []
        for column, _, unit, spec in DOCK_COLUMNS:
            source = group if column == "impact_speed_mps" else docked
            cells.append(percentile_cell([r[column] for r in source], _DISTRIBUTION, spec, unit))
        mean_attempts = f"{np.mean(attempts):.2f}" if attempts else "n/a"
        name = labels.get(controller, controller)
        lines.append(
            f"| {name} | {share_cell(*docking_counts(group))} | {mean_attempts} | "
            + " | ".join(cells)
            + " |"
        )
    return [*lines, ""]
