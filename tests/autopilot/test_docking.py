"""Docking through the real autopilot, plant and ground station sequence, in process.

Short runs near the thesis dock (berth (180, 10) m, heading north, quay face at 181 m): a
marker dropout on the approach, a start badly off the approach line close in (abort, back off,
retry), a berth charted inside the quay (it cannot be reached: 'Dock failed', HOLD), and the
docking phases' unit behaviour.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from autopilot.docking.handover import approach_clear, line_entry
from autopilot.docking.maneuver import (
    BESIDE_S,
    XTE_LEAD_S,
    Berth,
    DockingError,
    DockingManeuver,
    DockingParameters,
    DockPhase,
    clear_line_m,
)
from autopilot.vehicle.mission_items import MissionItem
from autopilot.vehicle.modes import Mode
from gcs.docking_metrics import dock_metrics, mission_berth
from gcs.inprocess import run_in_process
from gcs.metrics import TruthLog, compute_metrics, obstacle_figures
from gcs.montecarlo.cli import DEFAULT_SCENARIO, build_study
from gcs.montecarlo.runner import run_one
from gcs.montecarlo.study import StudyDistributions
from gcs.run_sequence import RunPlan, quiet_streams
from gcs.summary import mission_targets_ne, summarize, truth_between
from plant.dock_camera import DockCameraParameters
from plant.geodesy import ned_to_geodetic
from plant.obstacles import Obstacle
from plant.scenario import InitialPose, load_scenario

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
CASE1 = load_scenario(MISSIONS / "thesis_case1.toml")
BERTH_NE = (180.0, 10.0)


def _item(seq: int, command: int, north: float, east: float, param4: float = 0.0) -> MissionItem:
    lat, lon, _ = ned_to_geodetic(north, east, 0.0, *CASE1.origin)
    return MissionItem(
        seq, 3, command, param4=param4,
        x=round(math.degrees(float(lat)) * 1e7), y=round(math.degrees(float(lon)) * 1e7),
    )  # fmt: skip


def _mission(start_ne, berth_ne=BERTH_NE) -> list[MissionItem]:
    home = _item(0, 16, *start_ne)
    return [home, _item(1, 16, *start_ne), _item(2, 21, *berth_ne, param4=0.0)]


def _fly(scenario, mission, timeout_s=300.0, **parameters):
    plan = RunPlan(mission, parameters=parameters, streams=quiet_streams(), timeout_s=timeout_s)
    run = run_in_process(scenario, plan)
    figures = dock_metrics(
        truth_rows=run.truth,
        impacts_mps=run.impacts,
        berth=mission_berth(mission, scenario),
        docked=run.sequence.result.docked,
        t_docked_s=run.sequence.result.t_complete_s,
        attempts=run.sequence.result.dock_attempts,
    )
    return run, figures


def _near(north, east, heading_deg=0.0, surge=0.5, **changes):
    return dataclasses.replace(
        CASE1, initial=InitialPose(north, east, math.radians(heading_deg), surge), **changes
    )


@pytest.mark.slow
def test_a_marker_dropout_on_the_approach_is_survived():
    # the markers hidden for 2.5 s (DOCK_LOST_S is 3 s) in the final approach, 2.5..2 m out
    camera = DockCameraParameters(outages_s=((56.0, 58.5),))
    run, figures = _fly(_near(160.0, 10.0, dock_camera=camera), _mission((160.0, 10.0)))
    texts = run.sequence.result.statustexts
    assert figures["docked"], texts
    assert not any(t.startswith("Dock abort") for t in texts), texts
    assert figures["dock_position_error_m"] <= 0.2
    assert figures["dock_heading_error_deg"] <= 5.0
    assert figures["impact_speed_mps"] <= 0.2


@pytest.mark.slow
def test_markers_lost_too_long_abort_and_the_retry_docks():
    # hidden from 2.5 m out for 15 s: the boat backs off and tries again once they are back
    camera = DockCameraParameters(outages_s=((56.0, 71.0),))
    run, figures = _fly(_near(160.0, 10.0, dock_camera=camera), _mission((160.0, 10.0)))
    texts = run.sequence.result.statustexts
    assert any(t.startswith("Dock abort: markers lost") for t in texts), texts
    assert figures["docked"] and figures["dock_attempts"] == 2, texts


@pytest.mark.slow
def test_a_badly_misaligned_start_aborts_backs_off_and_retries():
    # 3 m west of the approach line, 3 m short of the berth: too far off the line so close in
    run, figures = _fly(_near(177.0, 7.0, surge=0.2), _mission((177.0, 7.0)))
    texts = run.sequence.result.statustexts
    aborts = [t for t in texts if t.startswith("Dock abort")]
    assert aborts and "off the approach line" in aborts[0], texts
    assert "Dock: attempt 2" in texts
    assert figures["docked"] and figures["dock_attempts"] >= 2, texts
    assert figures["dock_position_error_m"] <= 0.2


@pytest.mark.slow
@pytest.mark.parametrize("beta_c0_deg", [90.0, -90.0])
def test_in_a_cross_current_the_back_off_holds_the_approach_line(beta_c0_deg):
    # the misaligned start in 0.5 m/s across the line (the shore's decay leaves about half of
    # it by the berth): backing off with the bow on the berth's heading the boat was carried
    # 6-10 m across the line over its 7 m
    current = dataclasses.replace(
        CASE1.current, V_c0=0.5, beta_c0=math.radians(beta_c0_deg), fixed=True
    )
    run, figures = _fly(_near(177.0, 7.0, surge=0.2, current=current), _mission((177.0, 7.0)))
    assert figures["docked"] and figures["dock_attempts"] == 2, run.sequence.result.statustexts
    truth = TruthLog.from_rows(run.truth)
    astern = np.flatnonzero(truth.u < -0.1)  # the back-off: the only time the boat goes astern
    assert len(astern) and truth.x[astern[-1]] < 171.0  # backed off to about 10 m out
    e = truth.y[astern] - BERTH_NE[1]
    assert abs(e[-1]) <= 0.75  # DOCK_XTE_MAX: the retry starts on the line
    assert np.max(np.abs(e)) <= abs(e[0]) + 0.5


@pytest.mark.slow
def test_a_berth_inside_the_quay_ends_in_hold_with_the_reason():
    # the berth charted 2 m behind the quay face: the bow stops at the face, 3 m short
    mission = _mission((165.0, 10.0), berth_ne=(184.0, 10.0))
    run, figures = _fly(_near(165.0, 10.0), mission, timeout_s=600.0, DOCK_RETRIES=1)
    result = run.sequence.result
    assert result.reason.startswith("Dock failed: stopped"), result.statustexts
    assert "Mode HOLD" in result.statustexts
    assert not result.completed and figures["docked"] is False
    assert figures["dock_attempts"] == 2
    assert run.node.vehicle.mode is Mode.HOLD


def _study_run(run: int, controller: str, V_c0_mps: float, beta_c0_deg: float) -> dict:
    """Row of run ``run`` of the seed-2020 thesis study, checked to have drawn that current."""
    study = build_study(
        [MISSIONS / "thesis.waypoints"],
        [DEFAULT_SCENARIO],
        controllers=(controller,),
        seed=2020,
        runs=run + 1,
        distributions=StudyDistributions(),
        timeout_s=600.0,
    )
    row = run_one(study, 0, run, controller)
    assert row["V_c0_mps"] == pytest.approx(V_c0_mps, abs=1e-3)
    assert row["beta_c0_deg"] == pytest.approx(beta_c0_deg, abs=0.1)
    return row


def _docked_at_the_first_attempt(row: dict, position_m: float) -> None:
    assert row["docked"] == 1 and row["dock_attempts"] == 1, row["reason"]
    assert row["dock_position_error_m"] <= position_m
    assert row["dock_heading_error_deg"] <= 5.0
    assert row["impact_speed_mps"] <= 0.2


@pytest.mark.slow
def test_a_study_run_in_a_strong_following_current_docks_on_the_berth_at_the_first_attempt():
    # run 20: 0.31 m/s from astern, more than DOCK_SPEED, so the boat goes astern through the
    # water. The crab angle is learnt from the course of the velocity: the filter's course,
    # which turns into the heading at walking speed, hid it, and the boat reached the quay
    # 0.17 m beside the berth, three times
    _docked_at_the_first_attempt(_study_run(20, "stc", 0.307, 0.3), 0.1)


@pytest.mark.slow
def test_a_crab_angle_that_turns_the_markers_out_of_view_docks_on_the_filter():
    # run 27: 0.48 m/s across the line and from astern. The crab angle the current needs at
    # DOCK_SPEED turns the bow 45-50 deg off the line, out of the camera's +-45 deg: the boat
    # went on without the markers but took that for a loss and aborted each attempt ('markers
    # lost for 13.8 s', then HOLD)
    _docked_at_the_first_attempt(_study_run(27, "pidsmc", 0.482, -46.2), 0.15)


@pytest.mark.slow
def test_a_study_run_in_a_strong_head_current_reaches_the_quay_on_the_line():
    # run 57: 0.46 m/s from ahead and across. The crab angle grows in the final approach (the
    # boat slows, the current weakens toward the quay); learnt as slowly as on the approach
    # line it lagged, and the boat met the quay 0.16-0.21 m beside the berth on every attempt
    # ('not settled on the berth in 30 s', HOLD)
    _docked_at_the_first_attempt(_study_run(57, "pidsmc", 0.461, 163.4), 0.12)


def test_markers_out_of_view_are_not_lost_markers_in_view_are():
    m = _maneuver()
    params = m.params
    m.phase = DockPhase.FINAL
    m.camera_fix(0.0)
    # 3 m to go on the line, the bow 50 deg off the berth heading (a crab angle): the board
    # is out of view, so 5 s without a fix are foreseen
    t = 0.0
    while t < 5.0:
        t += 0.02
        m.step(t, 177.0, 10.0, math.radians(50.0), 0.0, 0.2, 0.2, 1.0, 0.2)
    assert m.phase is DockPhase.FINAL and not m.drain_events()
    # the bow back on the line: the board is in view and its loss counts from here
    while t < 5.0 + params.lost_s + 0.1:
        t += 0.02
        m.step(t, 177.0, 10.0, 0.0, 0.0, 0.2, 0.2, 1.0, 0.2)
    assert m.phase is DockPhase.BACK_OFF
    (abort,) = m.drain_events()
    assert abort.text == f"Dock abort: markers lost for {params.lost_s + 0.02:.1f} s"


def _maneuver(**changes) -> DockingManeuver:
    params = dataclasses.replace(DockingParameters(), **changes)
    return DockingManeuver(Berth(2, 180.0, 10.0, 0.0), params, (150.0, 10.0), 0.0)


def test_line_coordinates_and_the_approach_references():
    m = _maneuver()
    assert m.line_coordinates(170.0, 11.0) == (-10.0, 1.0)  # 10 m to go, 1 m to starboard
    cmd = m.step(0.0, 150.0, 10.0, 0.0, 0.0, 1.0, 1.0, 1.0)
    assert m.phase is DockPhase.APPROACH and not cmd.heading
    assert cmd.u_r == 1.0  # 30 m out: cruise (the ramp starts inside DOCK_RADIUS = 25 m)
    cmd = m.step(1.0, 165.0, 10.0, 0.0, 0.0, 0.6, 0.6, 1.0)
    assert m.phase is DockPhase.APPROACH and cmd.u_r == pytest.approx(1.0 * 15.0 / 25.0)


def test_the_phases_to_docked_and_the_hold_astern_past_the_berth():
    m = _maneuver(settle_s=1.0)
    m.step(0.0, 171.0, 10.0, 0.0, 0.0, 0.2, 0.2, 1.0)
    assert m.phase is DockPhase.ALIGN
    m.step(1.0, 177.0, 10.0, 0.0, 0.0, 0.2, 0.2, 1.0)
    assert m.phase is DockPhase.FINAL
    cmd = m.step(2.0, 179.9, 10.0, 0.0, 0.0, 0.05, 0.05, 1.0)
    assert m.phase is DockPhase.HOLD_ON_BERTH and cmd.heading
    cmd = m.step(3.0, 180.3, 10.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    assert cmd.u_r < 0.0  # 0.3 m past the berth: astern
    m.step(4.0, 180.0, 10.02, 0.01, 0.01, 0.0, 0.0, 1.0)
    m.step(5.5, 180.0, 10.02, 0.01, 0.01, 0.0, 0.0, 1.0)
    assert m.phase is DockPhase.DOCKED
    assert [e.kind for e in m.drain_events()] == ["docked"]


def _on_the_quay_beside_the_berth() -> DockingManeuver:
    """A manoeuvre whose boat has reached the quay 0.25 m to starboard of the berth."""
    m = _maneuver()
    m.phase = DockPhase.FINAL
    m.step(0.0, 179.9, 10.25, 0.0, 0.0, 0.05, 0.05, 1.0)
    assert m.phase is DockPhase.HOLD_ON_BERTH
    return m


def _stay(m: DockingManeuver, t: float, until_s: float, chi: float, sog: float) -> float:
    """Steps at 50 Hz at the quay beside the berth, heading psi_b, until ``until_s``."""
    while t < until_s:
        t += 0.02
        m.step(t, 180.0, 10.25, 0.0, chi, 0.0, sog, 1.0)
    return t


def test_at_rest_beside_the_berth_aborts_at_once_not_after_the_hold_time():
    # square to the quay and stopped: the hold cannot move the boat sideways, so the abort
    # comes after BESIDE_S, not DOCK_HOLD_TIME (30 s)
    m = _on_the_quay_beside_the_berth()
    t = _stay(m, 0.0, BESIDE_S - 0.1, 0.0, 0.0)
    assert m.phase is DockPhase.HOLD_ON_BERTH
    _stay(m, t, BESIDE_S + 0.1, 0.0, 0.0)
    assert m.phase is DockPhase.BACK_OFF
    assert [e.text for e in m.drain_events()] == ["Dock abort: at rest 0.25 m beside the berth"]


def test_beside_the_berth_but_still_moving_waits_for_the_hold_time():
    # still creeping along the quay face (0.1 m/s, above the settle speed): not at rest
    m = _on_the_quay_beside_the_berth()
    _stay(m, 0.0, 2.0 * BESIDE_S, math.pi / 2, 0.1)
    assert m.phase is DockPhase.HOLD_ON_BERTH and not m.drain_events()


def test_a_drift_off_the_line_turns_the_heading_reference_before_the_error_grows():
    # on the line in ALIGN (e = 0), the track 0.1 rad to starboard of it: the lead term
    # XTE_LEAD_S e_dot turns the reference to port at once
    steady, drifting = _maneuver(), _maneuver()
    on_line = steady.step(0.0, 172.0, 10.0, 0.0, 0.0, 0.2, 0.2, 1.0, 0.2)
    drift = drifting.step(0.0, 172.0, 10.0, 0.0, 0.1, 0.2, 0.2, 1.0, 0.2)
    assert steady.phase is drifting.phase is DockPhase.ALIGN
    e_dot = 0.2 * math.sin(0.1)
    rho = 0.2 / (0.2 * math.cos(0.1))  # gain_ratio: through the water over along the line
    lead = math.atan(-XTE_LEAD_S * e_dot / (steady.params.lookahead_m * rho))
    assert drift.chi_r - on_line.chi_r == pytest.approx(lead, abs=1e-9)
    assert drift.chi_r < on_line.chi_r < 1e-12


def test_the_back_off_turns_the_bow_toward_the_line_and_meets_the_current_astern():
    m = _maneuver()
    # on the line in ALIGN, crabbing 0.2 rad to starboard of the track: the crab angle is learnt
    t = 0.0
    while t < 30.0:
        t += 0.02
        m.step(t, 171.0, 10.0, 0.2, 0.0, 0.2, 0.2, 1.0, 0.2)
    assert m.phase is DockPhase.ALIGN and m.crab_rad == pytest.approx(0.2, abs=1e-3)
    m.step(t, 177.0, 12.0, 0.2, 0.0, 0.2, 0.2, 1.0, 0.2)  # 2 m off the line, 3 m out: abort
    assert m.phase is DockPhase.BACK_OFF
    # 2 m to starboard: the bow turns to starboard, so that going astern the stern comes back
    # to port; the current that set the boat to port ahead sets it to port astern too, and is
    # met with the bow turned the other way, by -beta
    cmd = m.step(t, 176.0, 12.0, 0.0, 0.0, -0.2, 0.2, 1.0, -0.2)
    assert cmd.heading and cmd.u_r < 0.0
    assert cmd.chi_r == pytest.approx(math.atan(2.0 / 2.0) - 0.2, abs=1e-3)
    # astern on the line, its track straight back (chi = psi_b + pi) with the bow 0.3 rad to
    # starboard: that offset is learnt and held
    while t < 90.0:
        t += 0.02
        cmd = m.step(t, 175.0, 10.0, 0.3, math.pi, -0.2, 0.2, 1.0, -0.2)
    assert m.phase is DockPhase.BACK_OFF
    assert cmd.chi_r == pytest.approx(0.3, abs=1e-3)


def test_retries_used_up_fail_with_the_reason():
    m = _maneuver(retries=0)
    m.step(0.0, 177.0, 12.0, 0.0, 0.0, 0.2, 0.2, 1.0)  # 2 m off the line, 3 m out
    assert m.phase is DockPhase.BACK_OFF
    cmd = m.step(1.0, 175.0, 12.0, 0.0, 0.0, -0.2, 0.2, 1.0)
    assert cmd.heading and cmd.u_r < 0.0  # astern along the line
    m.step(30.0, 169.9, 12.0, 0.0, 0.0, -0.2, 0.2, 1.0)
    assert m.phase is DockPhase.FAILED
    events = m.drain_events()
    assert events[-1].text == "Dock failed: 2.00 m off the approach line"


def test_the_approach_line_ends_short_of_an_obstacle_across_it():
    berth = Berth(2, 180.0, 10.0, 0.0)  # heading north: the line runs south of (180, 10)
    # study run 44's obstacle, 13 m before the berth on the line, kept 2 m clear of its edge
    line_m, blocker = clear_line_m(berth, 10.0, [(167.0, 10.0, 2.6)], 2.0)
    assert line_m == pytest.approx(13.0 - 4.6) and blocker == (167.0, 10.0, 2.6)
    # 3 m beside the line with 4 m of reach: crosses it over +-sqrt(7) m about 12 m out
    line_m, _ = clear_line_m(berth, 10.0, [(168.0, 13.0, 2.0)], 2.0)
    assert line_m == pytest.approx(12.0 - math.sqrt(7.0))
    # beside the line beyond the reach, beyond the berth, farther out than the line: clear
    far = [(172.0, 16.0, 2.0), (190.0, 10.0, 3.0), (160.0, 10.0, 2.0)]
    assert clear_line_m(berth, 10.0, far, 2.0) == (10.0, None)
    # over the berth itself: nothing of the line is clear
    assert clear_line_m(berth, 10.0, [(181.0, 10.0, 1.0)], 2.0)[0] == 0.0


def test_a_blocked_line_fails_with_the_obstacle_and_a_back_off_stops_short_of_it():
    m = _maneuver()
    m.see_obstacles([(176.0, 10.0, 1.0)], 2.0)  # crosses the line 1 m before the berth
    m.step(0.0, 160.0, 10.0, 0.0, 0.0, 1.0, 1.0, 1.0)
    assert m.phase is DockPhase.FAILED
    assert m.drain_events()[-1].text == (
        "Dock failed: approach line blocked by an obstacle at 176,10 m r 1.0 m, 1.0 m before "
        "the berth"
    )
    # an obstacle 13 m out shortens the line to 8.4 m: the back-off ends there, not at 10 m
    m = _maneuver()
    m.see_obstacles([(167.0, 10.0, 2.6)], 2.0)
    assert m.line_m == pytest.approx(8.4)
    m.step(0.0, 177.0, 12.0, 0.0, 0.0, 0.2, 0.2, 1.0)  # 2 m off the line, 3 m out: abort
    assert m.phase is DockPhase.BACK_OFF
    m.step(20.0, 171.7, 12.0, 0.0, 0.0, -0.2, 0.2, 1.0)
    assert m.phase is DockPhase.BACK_OFF
    m.step(21.0, 171.5, 12.0, 0.0, 0.0, -0.2, 0.2, 1.0)
    assert m.phase is DockPhase.APPROACH and m.attempts == 2
    # off the line, the back-off also stops where the boat comes within the margin of an edge
    m = _maneuver()
    m.see_obstacles([(172.0, 13.5, 1.0)], 2.0)
    m.step(0.0, 177.0, 12.0, 0.0, 0.0, 0.2, 0.2, 1.0)
    m.step(10.0, 175.0, 12.0, 0.0, 0.0, -0.2, 0.2, 1.0)  # 2.4 m from its edge
    assert m.phase is DockPhase.BACK_OFF
    m.step(15.0, 174.4, 12.0, 0.0, 0.0, -0.2, 0.2, 1.0)  # 1.8 m from its edge
    assert m.phase is DockPhase.APPROACH


#: Plan and check margins of the avoidance's defaults [m]: half width 0.54 + safety 1.5, and
#: half width + half the safety.
PLAN_MARGIN_M, CHECK_MARGIN_M = 2.04, 1.29


def _way_clear(boat_ne, obstacles, **polygons) -> bool:
    berth = Berth(2, 180.0, 10.0, 0.0)
    rows = np.array(obstacles, dtype=float).reshape(-1, 5)
    return approach_clear(
        boat_ne, berth, 10.0, rows, 1.0, PLAN_MARGIN_M, CHECK_MARGIN_M, **polygons
    )


def test_a_detour_beside_the_line_hands_over_once_the_way_to_the_entry_is_clear():
    # study run 35's obstacle, 19 m before the berth on the line; the detour passes it 6 m to
    # port and rejoined the line 2 m before the berth, past the entry at 10 m
    obstacle = (161.2, 10.0, 2.65, 0.0, 0.0)
    assert line_entry(Berth(2, 180.0, 10.0, 0.0), 10.0, [obstacle[:3]], PLAN_MARGIN_M) == (
        170.0,
        10.0,
    )
    # beside it, short of its centre: the straight way to the entry passes 0.6 m from its
    # edge, inside the check margin
    assert not _way_clear((155.0, 16.0), [obstacle])
    # a metre past its centre, 6.5 m beside the line: 2.9 m from its edge, the docking takes
    # over, 8 m short of the entry
    assert _way_clear((162.0, 16.5), [obstacle])


def test_the_hand_over_waits_for_a_moving_obstacle_and_the_fence_across_the_way():
    here = (162.0, 16.5)
    # 10 m to port of the way, still: clear; the same crossing it at 0.5 m/s: not yet
    assert _way_clear(here, [(166.0, 2.0, 1.0, 0.0, 0.0)])
    assert not _way_clear(here, [(166.0, 2.0, 1.0, 0.0, 0.5)])
    # a fence exclusion zone on the way
    zone = np.array([(165.0, 12.0), (165.0, 14.5), (167.0, 14.5), (167.0, 12.0)])
    assert _way_clear(here, [])
    assert not _way_clear(here, [], exclusion_polygons=[zone])


@pytest.mark.slow
@pytest.mark.parametrize(
    ("run", "controller", "V_c0_mps", "beta_c0_deg"),
    [(35, "pid", 0.124, 18.8), (45, "stc", 0.152, 133.0)],
)
def test_study_runs_whose_detour_rejoins_past_the_line_entry_dock_at_the_first_attempt(
    run, controller, V_c0_mps, beta_c0_deg
):
    # an obstacle 16-19 m before the berth: the detour's last point came 1.9-2.1 m before the
    # berth, 7 m beside the line after its turning point; docking began there, 2 m off the
    # line inside the final distance, aborted and docked at the second attempt
    row = _study_run(run, controller, V_c0_mps, beta_c0_deg)
    assert row["collisions"] == 0 and row["min_clearance_m"] > 1.0
    _docked_at_the_first_attempt(row, 0.1)


@pytest.mark.slow
def test_an_obstacle_across_the_approach_line_ends_in_hold_with_the_reason_untouched():
    # 1.5 m radius, 2.5 m beside the line 3.5 m before the berth: the line is clear for
    # about a metre only, less than DOCK_FINAL_DIST
    scenario = _near(160.0, 10.0, surge=0.5, obstacles=(Obstacle(176.5, 12.5, 1.5),))
    run, figures = _fly(scenario, _mission((160.0, 10.0)))
    result = run.sequence.result
    assert result.reason.startswith("Dock failed: approach line blocked by an obstacle at ")
    assert "Mode HOLD" in result.statustexts and run.node.vehicle.mode is Mode.HOLD
    assert not figures["docked"]
    clearance, collisions = obstacle_figures(TruthLog.from_rows(run.truth), run.obstacles)
    assert collisions == 0 and clearance > 5.0


@pytest.mark.slow
def test_study_run_44_docks_without_backing_into_the_obstacle_before_the_berth():
    # the seed-2020 study's run 44 (0.40 m/s current; an obstacle of 2.62 m radius on the
    # approach line 13 m before the berth): PID-SMC aborted on lost markers and backed off
    # along the line 0.78 m into the obstacle; the line now ends short of it
    row = _study_run(44, "pidsmc", 0.402, -53.3)
    assert json.loads(row["obstacles"])[0][:2] == pytest.approx([167.0, 10.0], abs=0.01)
    assert row["collisions"] == 0 and row["min_clearance_m"] > 1.0
    # (docked at the first attempt: the markers its crab angle turns out of view are foreseen)
    assert row["docked"] == 1 and row["dock_attempts"] == 1, row["reason"]


@pytest.mark.slow
def test_study_run_44_with_stc_docks_past_an_obstacle_whose_estimate_drifts_toward_the_berth():
    # the same run with STC: from 26 m off, the obstacle's estimated centre drifts 0.62 m/s
    # toward the berth; swept along that velocity it covered the berth and the mission
    # stopped ('No path: the mission ends inside an obstacle')
    row = _study_run(44, "stc", 0.402, -53.3)
    assert row["collisions"] == 0 and row["min_clearance_m"] > 1.0
    assert row["docked"] == 1, row["reason"]


@pytest.mark.slow
def test_study_run_5_replans_past_an_obstacle_seen_too_large_before_the_berth_and_docks():
    # the seed-2020 study's run 5 (PID-SMC): the obstacle 15 m before the berth, estimated at
    # r 7.7 m from 40 m off, reaches to 0.2 m short of the berth; the replan's last turning
    # point came 2.14 m before the berth and the mission stopped ('No path: the last
    # waypoints are 2.14 m apart')
    row = _study_run(5, "pidsmc", 0.150, -96.9)
    assert row["collisions"] == 0 and row["min_clearance_m"] > 0.5
    assert row["docked"] == 1, row["reason"]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("run", "controller", "V_c0_mps", "beta_c0_deg"),
    [
        # two touching obstacles 14-19 m before the berth, seen from the side as one circle
        # growing to r 19.7 m: 'Dock failed: approach line blocked', HOLD
        (618, "pidsmc", 0.161, -160.6),
        # three in a row beside the path joined into one circle of r 43 m behind the middle
        # one: 'No path: the boat is enclosed by obstacles', HOLD
        (643, "stc", 0.434, -69.1),
        # an obstacle 16-17 m before the berth, 0.44-0.49 m/s from ahead: each retry began
        # going astern, learnt the reversal as a crab angle of 20-35 deg and aborted
        (335, "pidsmc", 0.489, 147.9),
        (590, "stc", 0.436, -156.1),
        # two obstacles 10-13 m before the berth: the way in, found blocked, went back to
        # path following, which reached the berth at the acceptance radius and ended the
        # mission 4 m short of it, undocked
        (284, "pidsmc", 0.242, -117.6),
    ],
)
def test_study_runs_with_obstacles_near_the_berth_dock_without_touching_them(
    run, controller, V_c0_mps, beta_c0_deg
):
    row = _study_run(run, controller, V_c0_mps, beta_c0_deg)
    assert row["collisions"] == 0 and row["min_clearance_m"] > 1.0
    assert row["docked"] == 1, row["reason"]
    assert row["dock_position_error_m"] <= 0.2 and row["dock_heading_error_deg"] <= 5.0


@pytest.mark.slow
def test_the_path_following_errors_end_where_the_docking_begins():
    # Table B.1 measures path following: two flights that differ only in their docking
    # (DOCK_SPEED) give the same errors; the docking's slow crabbing approach is left out
    scenario = _near(130.0, 10.0, surge=1.0, obstacles=())
    mission = _mission((130.0, 10.0))
    summaries = []
    for speed in (0.2, 0.3):
        run, _ = _fly(scenario, mission, DOCK_SPEED=speed)
        result = run.sequence.result
        assert result.docked and result.t_dock_start_s is not None
        summary = summarize(
            mission_name="berth", mission_items=mission, scenario=scenario, controller="stc",
            seed=scenario.seed, result=result, truth_rows=run.truth, wall_s=1.0,
            obstacle_rows=run.obstacles, impacts_mps=run.impacts,
        )  # fmt: skip
        summaries.append(summary)
        truth = truth_between(run.truth, result.t_start_s, result.t_complete_s, "berth")
        path = mission_targets_ne(mission, scenario, (130.0, 10.0))[-2:]  # to 1e-7 deg
        following = compute_metrics(truth, path, t_end_s=result.t_dock_start_s)
        whole = compute_metrics(truth, path)
        assert summary["cross_track_median_m"] == following.cross_track_median_m
        assert summary["cross_track_median_m"] != whole.cross_track_median_m
        assert result.t_dock_start_s == pytest.approx(
            truth.t[np.argmax(np.hypot(truth.x - 180.0, truth.y - 10.0) <= 25.0)], abs=0.25
        )
    slow, fast = summaries
    assert slow["duration_s"] > fast["duration_s"] + 10.0
    for key in ("cross_track_median_m", "course_error_median_deg", "los_course_error_median_deg"):
        assert slow[key] == fast[key], key


def test_parameters_are_checked():
    with pytest.raises(DockingError, match="stop_m < final_m < line_m"):
        DockingParameters(final_m=12.0)
    with pytest.raises(DockingError, match="speed_mps must be > 0"):
        DockingParameters(speed_mps=0.0)


def test_dock_is_rover_mode_8_named_by_pymavlink_and_refused_without_a_berth():
    from pymavlink import mavutil

    from autopilot.node.node import AutopilotNode
    from autopilot.vehicle.vehicle import MAV_RESULT_FAILED

    node = AutopilotNode()
    node.vehicle.mode = Mode.DOCK
    heartbeat = node.heartbeat()
    assert heartbeat.custom_mode == 8
    assert mavutil.mode_string_v10(heartbeat) == "DOCK"  # what MAVProxy shows
    node.vehicle.mode = Mode.HOLD
    result = node.vehicle.set_mode(Mode.DOCK)  # no mission, no position
    assert result.result == MAV_RESULT_FAILED and result.text.startswith("DOCK: no berth")
    assert node.vehicle.mode is Mode.HOLD


@pytest.mark.slow
def test_a_ground_station_commands_dock_mode_and_the_boat_docks():
    # DO_SET_MODE(custom, 8) from a ground station, the boat 15 m south of the berth in HOLD
    from pymavlink.dialects.v20 import common as mavlink

    from autopilot.node.node import AutopilotNode
    from autopilot.vehicle.mission_items import MissionPlan
    from gcs.mavlink_wire import as_received
    from plant.hil import sensor_messages
    from plant.sim import PlantSim

    plant = PlantSim(_near(165.0, 10.0, surge=0.0))
    node = AutopilotNode()
    out = plant.initial_output
    sent: list = []

    def command(cmd: int, *params: float) -> int:
        p = [*params, *[0.0] * (7 - len(params))]
        msg = as_received(mavlink.MAVLink_command_long_message(1, 1, cmd, 0, *p), 255, 190)
        replies = [o.message for o in node.handle_gcs(msg, 0.0)]
        sent.extend(replies)
        return next(m.result for m in replies if m.get_type() == "COMMAND_ACK")

    for _ in range(200):  # navigation converges (lockstep pauses once it is ready)
        answer = node.handle_plant_messages(sensor_messages(out.imu, out.gnss))
        if answer is None:
            break
        out = plant.step_commands(answer.controls[0], answer.controls[1])
    node.vehicle.set_plan(MissionPlan(0, tuple(_mission((160.0, 10.0)))))
    assert command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == mavlink.MAV_RESULT_ACCEPTED
    assert command(mavlink.MAV_CMD_DO_SET_MODE, 1.0, 8.0) == mavlink.MAV_RESULT_ACCEPTED
    for _ in range(round(150.0 / plant.h_s)):
        answer = node.handle_plant_messages(sensor_messages(out.imu, out.gnss, camera=out.camera))
        sent += [o.message for o in node.drain()]
        if node.vehicle.mission_state == 5:  # MISSION_STATE_COMPLETE
            break
        out = plant.step_commands(answer.controls[0], answer.controls[1])
    texts = [m.text for m in sent if m.get_type() == "STATUSTEXT"]
    assert "Mode DOCK" in texts and any(t.startswith("Docked:") for t in texts), texts
    assert [m.seq for m in sent if m.get_type() == "MISSION_ITEM_REACHED"] == [2]
    assert node.vehicle.mode is Mode.DOCK  # it keeps holding the berth
    state = plant.state
    assert math.hypot(state[6] - 180.0, state[7] - 10.0) <= 0.2
