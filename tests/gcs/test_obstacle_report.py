"""The obstacle section of the Monte-Carlo report: collisions and the distributions a study
of obstacle avoidance is judged by."""

from __future__ import annotations

import pytest

from gcs.montecarlo.obstacle_report import obstacle_lines
from gcs.montecarlo.percentiles import percentiles


def _row(controller, clearance, extra, replans, replan_ms, collisions=0, status="completed"):
    return {
        "mission": "m", "controller": controller, "status": status,
        "collisions": collisions, "min_clearance_m": clearance, "extra_length_m": extra,
        "replans": replans, "replan_ms_max": replan_ms,
    }  # fmt: skip


def test_percentiles_skip_runs_without_the_figure():
    assert percentiles([3.0, None, 1.0, 2.0], (0, 50, 100)) == pytest.approx((1.0, 2.0, 3.0))
    assert percentiles([None, None], (50,)) is None


def test_each_controller_shows_collisions_and_the_spread_of_its_runs():
    rows = [_row("pid", 1.0 + 0.1 * k, 2.0 + k, k % 3, 0.5 + k) for k in range(11)]
    rows.append(_row("pid", -0.4, None, 5, 30.0, collisions=1, status="failed"))
    rows.append(_row("stc", None, None, None, None, collisions=None))  # a world without any
    lines = obstacle_lines(rows, "m", ["pid", "stc"], {"pid": "PID"})
    assert lines[0] == "### Obstacles"
    (pid,) = [line for line in lines if line.startswith("| PID |")]
    cells = [c.strip() for c in pid.strip("|").split("|")]
    assert cells[1] == "1"  # the failed run's collision counts
    assert cells[2] == "-0.40 / -0.25 / 1.45 m"  # min / p1 / median over all 12 with obstacles
    assert cells[3] == "7.0 / 11.5 / 12.0 m"  # extra length of the 11 completed runs only
    assert cells[4] == "1 / 5"
    assert cells[5] == "6.0 / 27.9 / 30.0 ms"
    (stc,) = [line for line in lines if line.startswith("| stc |")]
    assert stc == "| stc | n/a | n/a | n/a | n/a | n/a |"
