"""Shares of a study's runs in the report: one run in ten thousand must show."""

from __future__ import annotations

import pytest

from gcs.montecarlo.report import _rates_lines, table_b1
from gcs.montecarlo.share_cell import share_cell


def test_a_share_shows_a_hundredth_of_a_per_cent_and_its_count():
    assert share_cell(9998, 10000) == "99.98 % (9998/10000)"
    assert share_cell(1, 10000) == "0.01 % (1/10000)"
    assert share_cell(0, 4289) == "0.00 % (0/4289)"
    assert share_cell(0, 0) == share_cell(None, None) == "n/a"


@pytest.mark.parametrize(("count", "total"), [(-1, 10), (11, 10)])
def test_a_count_outside_the_runs_is_refused(count: int, total: int):
    with pytest.raises(ValueError, match="share_cell: count must be in"):
        share_cell(count, total)


def _row(collisions: int, docked: int, status: str = "completed") -> dict:
    return {
        "mission": "thesis", "controller": "pid", "status": status,
        "collisions": collisions, "min_clearance_m": 1.0 if collisions == 0 else -0.2,
        "docked": docked, "replans": 2, "cross_track_median_m": 0.1,
        "course_error_median_deg": 1.0, "los_course_error_median_deg": 1.0, "energy": 1.0,
        "duration_s": 200.0, "extra_length_m": 3.0, "route_cross_track_median_m": 0.1,
    }  # fmt: skip


def test_the_rates_table_shows_one_collision_and_one_undocked_run_in_4289():
    rows = [_row(0, 1) for _ in range(4287)]
    rows += [_row(1, 0, "failed"), _row(0, 0, "failed")]
    table = table_b1(rows)
    (line,) = [x for x in _rates_lines(rows, "thesis", table) if x.startswith("| PID |")]
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[1:6] == [
        "99.95 % (4287/4289)", "2", "0", "0.02 % (1/4289)", "99.95 % (4287/4289)",
    ]  # fmt: skip
