"""Closed loop, in process: plant core + the autopilot's Vehicle core on the thesis path.

Thesis chapter 5, Cases 1 (weak current) and 2 (strong current), requirements of section 1.7:
median cross-track error < 0.5 m and median course error < 6.2 deg, judged from the TRUE state
(``gcs.metrics``), for each of PID, PID-SMC and STC. The boat starts on the first waypoint at
1 m/s and has 250 s; the window is start -> mission complete, as the thesis' loop, which stops
when the goal is reached.
"""

from __future__ import annotations

import itertools
from functools import cache

import numpy as np
import pytest
from closed_loop import (
    CASES,
    CONTROLLERS,
    THESIS_WAYPOINT_SEQS,
    THESIS_WAYPOINTS_NE,
    ClosedLoopRun,
    reach_distances_m,
    run_closed_loop,
)

from gcs.metrics import RunMetrics, compute_metrics

pytestmark = pytest.mark.slow

T_MAX_S = 400.0  # the thesis' 250 s plus the docking on the berth that follows its path
#: Requirements of thesis section 1.7.
E_MEDIAN_MAX_M = 0.5
CHI_ERR_MEDIAN_MAX_DEG = 6.2
#: WP_RADIUS default [m] plus what the filter's position error may add at the switch.
ACCEPTANCE_M = 4.0
ESTIMATE_SLACK_M = 0.05


@cache
def _run(controller: str, case: int) -> ClosedLoopRun:
    return run_closed_loop(controller, case, t_max_s=T_MAX_S)


@cache
def _metrics(controller: str, case: int) -> RunMetrics:
    run = _run(controller, case)
    assert run.completed, f"{controller} case {case}: mission not complete after {T_MAX_S} s"
    return compute_metrics(
        run.truth(run.t_complete_s),
        THESIS_WAYPOINTS_NE,
        acceptance_radius_m=ACCEPTANCE_M + ESTIMATE_SLACK_M,
    )


GRID = [(c, k) for c in CONTROLLERS for k in CASES]


@pytest.mark.parametrize(("controller", "case"), GRID)
def test_thesis_requirements_from_true_state(controller: str, case: int) -> None:
    m = _metrics(controller, case)
    assert m.cross_track_median_m < E_MEDIAN_MAX_M
    assert m.los_course_error_median_deg is not None
    assert m.los_course_error_median_deg < CHI_ERR_MEDIAN_MAX_DEG
    # The whole mission sailed: about 180 m of path, none of it circling (a circled waypoint
    # adds ~2 pi R = 25 m).
    assert 175.0 < m.path_length_m < 190.0
    assert m.cross_track_max_m < 2.5  # the corner cut of a 4 m lookahead, not a loop


@pytest.mark.parametrize(("controller", "case"), GRID)
def test_cruise_at_one_metre_per_second(controller: str, case: int) -> None:
    m = _metrics(controller, case)
    truth = _run(controller, case).truth(_run(controller, case).t_complete_s)
    # Legs 1-3 (after the first turn settles, before the 25 m docking slow-down): WP_SPEED.
    cruise = (m.series.leg >= 1) & (m.series.leg <= 3)
    assert np.median(truth.u[cruise]) == pytest.approx(1.0, abs=0.03)
    # The docking ends at rest on the berth (it used to end at DOCK_SPEED, 4 m short of it).
    assert np.mean(np.abs(truth.u[truth.t > truth.t[-1] - 2.0])) < 0.05


@pytest.mark.parametrize(("controller", "case"), GRID)
def test_every_waypoint_reached_in_order_and_mission_completes(controller: str, case: int) -> None:
    run = _run(controller, case)
    assert run.completed
    assert run.t_complete_s is not None and run.t_complete_s < T_MAX_S
    assert tuple(seq for seq, _ in run.reached) == THESIS_WAYPOINT_SEQS
    times = [t for _, t in run.reached]
    assert times[0] == run.t_start_s  # started on the first waypoint
    assert all(b > a for a, b in itertools.pairwise(times))
    assert times[-1] == run.t_complete_s
    # Reached for real: the TRUE boat is inside the acceptance circle when the item switches.
    for d in reach_distances_m(run):
        assert d <= ACCEPTANCE_M + ESTIMATE_SLACK_M
    # And the true track passes the legs in order (metrics' own switching on the truth).
    m = _metrics(controller, case)
    assert m.legs_completed == m.legs_total == 5
    assert m.final_distance_m <= ACCEPTANCE_M + ESTIMATE_SLACK_M


@pytest.mark.parametrize("case", CASES)
def test_sliding_mode_controllers_beat_pid_on_course(case: int) -> None:
    # The ordering of thesis Tables 5.1/5.2 that holds here by a wide margin (PID about 2x and
    # 4x the median course error of the sliding-mode controllers in cases 1 and 2).
    pid = _metrics("pid", case).los_course_error_median_deg
    for controller in ("pidsmc", "stc"):
        assert _metrics(controller, case).los_course_error_median_deg < 0.75 * pid


def test_same_seed_gives_bit_identical_truth() -> None:
    a = run_closed_loop("stc", 2, seed=7)
    b = run_closed_loop("stc", 2, seed=7)
    assert a.completed and b.completed
    assert a.truth_rows.shape == b.truth_rows.shape
    assert a.truth_rows.tobytes() == b.truth_rows.tobytes()
    assert a.reached == b.reached
    assert a.energy_complete == b.energy_complete


def test_other_seed_gives_other_truth() -> None:
    a = run_closed_loop("stc", 2, seed=7, t_max_s=20.0)
    b = run_closed_loop("stc", 2, seed=8, t_max_s=20.0)
    assert a.truth_rows.shape == b.truth_rows.shape
    assert not np.array_equal(a.truth_rows, b.truth_rows)


def test_after_completion_the_docked_boat_holds_its_berth_to_the_time_limit() -> None:
    # Docked, the boat keeps holding the berth with its propellers (it used to go HOLD with
    # the propellers stopped 4 m short of it).
    run = run_closed_loop("pidsmc", 1, hold_after_complete=True, t_max_s=T_MAX_S)
    assert run.completed and run.t_complete_s is not None
    assert run.truth_rows[-1, 0] == pytest.approx(T_MAX_S)
    after = run.truth_rows[run.truth_rows[:, 0] > run.t_complete_s + 0.1]
    assert np.max(np.hypot(after[:, 7] - 180.0, after[:, 8] - 10.0)) < 0.3
    assert np.any(after[:, 13:15] != 0.0)  # n1, n2: holding against the current
    assert run.energy_end.E_tau > run.energy_complete.E_tau


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ValueError, match="case: expected one of"):
        run_closed_loop("stc", 3)
    with pytest.raises(ValueError, match="controller: expected one of"):
        run_closed_loop("lqr", 1)
    with pytest.raises(ValueError, match="t_max_s: expected a finite time > 0 s"):
        run_closed_loop("stc", 1, t_max_s=0.0)
