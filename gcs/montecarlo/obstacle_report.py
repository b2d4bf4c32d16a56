"""The obstacle figures of a Monte-Carlo study per (mission, controller): collisions and the
distributions of the minimum clearance, the extra path length, the replans and the longest
replan of each run (columns of ``gcs.metrics``), as issue 12's report asks for them."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from gcs.montecarlo.percentiles import percentile_cell


def obstacle_lines(
    rows: Sequence[Mapping[str, object]], mission: str, controllers: Sequence[str], labels
) -> list[str]:
    """The report's obstacle section for one mission (Markdown lines).

    Clearance [m]: from the true track to the nearest true obstacle edge, per run with
    obstacles (negative inside). Extra length [m]: the completed runs' path beyond the
    mission's own. Replan time [ms]: each run's longest replan, wall clock of the machine
    the study ran on.
    """
    lines = [
        "### Obstacles",
        "",
        "| Controller | collisions | min clearance: min / p1 / median | "
        "extra length: median / p95 / max | replans: median / max | "
        "longest replan of a run: median / p99 / max |",
        "|---|---|---|---|---|---|",
    ]
    for controller in controllers:
        group = [r for r in rows if r["mission"] == mission and r["controller"] == controller]
        seen = [r for r in group if r["collisions"] is not None]
        completed = [r for r in group if r["status"] == "completed"]
        collisions = sum(int(r["collisions"]) for r in seen)
        cells = (
            percentile_cell([r["min_clearance_m"] for r in seen], (0, 1, 50), ".2f", " m"),
            percentile_cell([r["extra_length_m"] for r in completed], (50, 95, 100), ".1f", " m"),
            percentile_cell([r["replans"] for r in group], (50, 100), ".0f", ""),
            percentile_cell([r["replan_ms_max"] for r in group], (50, 99, 100), ".1f", " ms"),
        )
        lines.append(
            f"| {labels.get(controller, controller)} | {collisions if seen else 'n/a'} | "
            + " | ".join(cells)
            + " |"
        )
    lines.append("")
    return lines
