"""The docking section of the Monte-Carlo report and the docking figures of a run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.docking_metrics import DOCK_KEYS, dock_metrics
from gcs.montecarlo.docking_report import distribution, docking_counts, docking_lines


def _row(controller: str, docked, d=None, h=None, impact=0.1, attempts=1) -> dict:
    return {
        "mission": "m", "controller": controller, "docked": docked,
        "dock_position_error_m": d, "dock_heading_error_deg": h,
        "dock_pose_error": None if d is None else d + 0.75**d * math.radians(h),
        "impact_speed_mps": impact, "dock_time_s": None if d is None else 60.0,
        "dock_attempts": attempts,
    }  # fmt: skip


def test_rate_and_distributions_per_controller():
    rows = [_row("pid", 1, 0.05, 1.0), _row("pid", 1, 0.15, 2.0), _row("pid", 0, attempts=3)]
    rows += [_row("stc", None, impact=None, attempts=None)]  # a mission without a berth
    assert docking_counts(rows[:3]) == (2, 3)
    assert docking_counts(rows[3:]) == (0, 0)
    assert distribution([0.05, None, 0.15]) == pytest.approx((0.1, 0.145, 0.15))
    lines = docking_lines(rows, "m", ["pid", "stc"], {"pid": "PID"})
    (pid,) = [line for line in lines if line.startswith("| PID |")]
    assert pid.startswith("| PID | 66.67 % (2/3) | 1.67 | 0.100 / 0.145 / 0.150 m | ")
    (stc,) = [line for line in lines if line.startswith("| stc |")]
    assert stc.startswith("| stc | n/a | n/a | n/a |")


def test_dock_metrics_at_the_docked_time():
    t = np.arange(0.0, 10.0, 0.5)
    rows = np.zeros((t.size, 17))
    rows[:, 0] = t
    rows[:, 7] = np.linspace(150.0, 180.1, t.size)  # north: into the radius, then the berth
    rows[:, 8] = 10.0
    rows[:, 12] = math.radians(2.0)
    impacts = np.zeros(t.size)
    impacts[-3] = 0.12
    figures = dock_metrics(
        truth_rows=rows, impacts_mps=impacts, berth=(180.0, 10.0, 0.0), docked=True,
        t_docked_s=t[-1], attempts=2,
    )  # fmt: skip
    assert set(figures) == set(DOCK_KEYS)
    assert figures["dock_position_error_m"] == pytest.approx(0.1)
    assert figures["dock_heading_error_deg"] == pytest.approx(2.0)
    assert figures["dock_pose_error"] == pytest.approx(0.1 + 0.75**0.1 * math.radians(2.0))
    assert figures["impact_speed_mps"] == 0.12 and figures["dock_attempts"] == 2
    first_inside = t[np.argmax(np.abs(rows[:, 7] - 180.0) <= 25.0)]
    assert figures["dock_time_s"] == pytest.approx(t[-1] - first_inside)
    no_berth = dock_metrics(
        truth_rows=rows, impacts_mps=None, berth=None, docked=False, t_docked_s=None, attempts=0
    )
    assert all(v is None for v in no_berth.values())
