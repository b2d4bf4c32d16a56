"""Run metrics from synthetic truth logs with known answers (thesis 3.31, 4.7)."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest

from gcs.metrics import (
    K_NEG,
    K_POS,
    MIN_COURSE_SPEED_MPS,
    SUMMARY_FIELD_DOCS,
    MetricsInputError,
    TruthLog,
    TruthLogError,
    compute_metrics,
    load_truth,
    propeller_thrust,
    wrap_pi,
)
from plant.truth_log import TRUTH_COLUMNS

H = 0.02  # plant step [s]


def make_truth(x, y, psi, u, *, v=None, n1=None, n2=None, t=None) -> TruthLog:
    x = np.asarray(x, dtype=float)
    n = x.size
    zeros = np.zeros(n)
    cols = {name: zeros for name in TRUTH_COLUMNS}
    cols.update(
        t=np.arange(n) * H if t is None else np.asarray(t, dtype=float),
        x=x,
        y=np.asarray(y, dtype=float),
        psi=np.broadcast_to(np.asarray(psi, dtype=float), (n,)).copy(),
        u=np.broadcast_to(np.asarray(u, dtype=float), (n,)).copy(),
    )
    if v is not None:
        cols["v"] = np.broadcast_to(np.asarray(v, dtype=float), (n,)).copy()
    if n1 is not None:
        cols["n1"] = np.broadcast_to(np.asarray(n1, dtype=float), (n,)).copy()
    if n2 is not None:
        cols["n2"] = np.broadcast_to(np.asarray(n2, dtype=float), (n,)).copy()
    return TruthLog(**cols)


def write_truth_csv(path, truth: TruthLog, header=None) -> None:
    header = header or ",".join(TRUTH_COLUMNS)
    data = np.column_stack([getattr(truth, c) for c in TRUTH_COLUMNS])
    np.savetxt(path, data, delimiter=",", header=header, comments="", fmt="%.9g")


def test_constant_starboard_offset_gives_that_median_cross_track():
    # Path due east (alpha = +90 deg); boat 1.5 m south of it = starboard side heading east.
    s = np.arange(0.0, 100.0, 0.02)
    truth = make_truth(x=np.full_like(s, -1.5), y=s, psi=math.pi / 2, u=1.0)
    m = compute_metrics(truth, [(0.0, 0.0), (0.0, 200.0)])
    assert m.cross_track_median_m == pytest.approx(1.5, abs=1e-12)
    assert m.cross_track_max_m == pytest.approx(1.5, abs=1e-12)
    assert np.all(m.series.e == pytest.approx(1.5))  # e > 0 to starboard (3.31c)
    # LOS asks to turn back to port: chi_LOS = 90 deg - atan(1.5 / 4); boat sails 90 deg.
    expected_deg = math.degrees(math.atan(1.5 / 4.0))
    assert m.los_course_error_median_deg == pytest.approx(expected_deg, abs=1e-9)
    assert m.legs_completed == 0
    assert m.legs_total == 1
    assert m.final_distance_m == pytest.approx(math.hypot(1.5, 200.0 - s[-1]))
    assert m.path_length_m == pytest.approx(s[-1], rel=1e-9)


def test_port_offset_is_negative():
    s = np.linspace(0.0, 50.0, 500)
    truth = make_truth(x=s, y=np.full_like(s, -2.0), psi=0.0, u=1.0)  # path north, boat west
    m = compute_metrics(truth, [(0.0, 0.0), (100.0, 0.0)])
    assert np.all(m.series.e == pytest.approx(-2.0))
    assert m.cross_track_median_m == pytest.approx(2.0)


def test_straight_line_with_known_course_error():
    # On the path (e = 0) but heading 10 deg off: chi_LOS = alpha = 0, chi_err = +10 deg.
    s = np.linspace(0.0, 30.0, 1500)
    truth = make_truth(x=s, y=np.zeros_like(s), psi=math.radians(10.0), u=1.2)
    m = compute_metrics(truth, [(0.0, 0.0), (100.0, 0.0)])
    assert m.los_course_error_median_deg == pytest.approx(10.0, abs=1e-9)
    assert np.nanmax(m.series.chi_err) == pytest.approx(math.radians(10.0))
    assert m.course_samples == s.size


def test_sway_enters_the_course_over_ground():
    # Heading north, surge 1, sway 1 (crabbing): course over ground is 45 deg, not 0.
    s = np.linspace(0.0, 10.0, 100)
    truth = make_truth(x=s, y=np.zeros_like(s), psi=0.0, u=1.0, v=1.0)
    m = compute_metrics(truth, [(0.0, 0.0), (100.0, 0.0)])
    assert m.los_course_error_median_deg == pytest.approx(45.0)


def test_course_error_wraps_at_pi():
    # Path along -x (alpha = pi); boat course 179 deg vs LOS +-180 deg: 1 deg, not 359.
    s = np.linspace(0.0, -20.0, 200)
    truth = make_truth(x=s, y=np.zeros_like(s), psi=math.radians(179.0), u=1.0)
    m = compute_metrics(truth, [(0.0, 0.0), (-100.0, 0.0)])
    assert m.los_course_error_median_deg == pytest.approx(1.0, abs=1e-6)
    assert np.all(np.abs(m.series.chi_los) == pytest.approx(math.pi))


def test_leg_switch_inside_acceptance_radius():
    # Legs north 0->20 then east; the boat follows the path exactly, 1 m offset to starboard
    # on each leg. Leg 2 must become active 4 m before the corner.
    north = np.linspace(0.0, 20.0, 201)
    east = np.linspace(0.0, 20.0, 201)[1:]
    x = np.concatenate([north, np.full_like(east, 21.0)])  # 1 m north of leg 2 = port
    y = np.concatenate([np.full_like(north, 1.0), east])  # 1 m east of leg 1 = starboard
    truth = make_truth(x=x, y=y, psi=0.0, u=1.0)
    wp = [(0.0, 0.0), (20.0, 0.0), (20.0, 20.0)]
    m = compute_metrics(truth, wp, acceptance_radius_m=4.0)
    first_leg2 = int(np.flatnonzero(m.series.leg == 1)[0])
    # First sample within 4 m of (20, 0) from (x, 1): x >= 20 - sqrt(15).
    assert x[first_leg2] == pytest.approx(20.0 - math.sqrt(15.0), abs=0.1)
    assert np.all(m.series.leg[first_leg2:] == 1)
    assert m.series.e[0] == pytest.approx(1.0)  # leg 1: starboard of a northbound path
    assert m.series.e[-1] == pytest.approx(-1.0)  # leg 2: north of an eastbound path = port
    assert m.legs_completed == 2  # the last sample is inside 4 m of the last waypoint
    assert m.cross_track_median_m == pytest.approx(1.0, abs=1e-9)


def test_leg_switch_when_passing_the_leg_end_outside_the_radius():
    # 6 m off to starboard, outside the 4 m circle, the boat passes the end along-track.
    x = np.linspace(0.0, 40.0, 401)
    truth = make_truth(x=x, y=np.full_like(x, 6.0), psi=0.0, u=1.0)
    m = compute_metrics(truth, [(0.0, 0.0), (20.0, 0.0), (20.0, 50.0)])
    first_leg2 = int(np.flatnonzero(m.series.leg == 1)[0])
    assert x[first_leg2] == pytest.approx(20.0, abs=0.1)
    assert m.legs_completed == 1
    assert m.legs_total == 2


def test_stopped_samples_are_excluded_from_course_error():
    n = 200
    u = np.where(np.arange(n) < 100, 0.0, 1.0)  # first half at rest, pointing 90 deg off
    psi = np.where(np.arange(n) < 100, math.pi / 2, math.radians(5.0))
    x = np.linspace(0.0, 2.0, n)
    truth = make_truth(x=x, y=np.zeros(n), psi=psi, u=u)
    m = compute_metrics(truth, [(0.0, 0.0), (50.0, 0.0)])
    assert m.course_samples == 100
    assert m.los_course_error_median_deg == pytest.approx(5.0)
    assert np.all(np.isnan(m.series.chi_err[:100]))


def test_course_error_is_none_when_the_boat_never_moves():
    n = 50
    truth = make_truth(x=np.zeros(n), y=np.zeros(n), psi=0.0, u=0.5 * MIN_COURSE_SPEED_MPS)
    m = compute_metrics(truth, [(0.0, 0.0), (10.0, 0.0)])
    assert m.los_course_error_median_deg is None
    assert m.course_samples == 0
    json.dumps(m.summary())  # null in JSON, not NaN


def test_energy_from_true_shaft_speeds():
    # n1 = 50, n2 = -30 rad/s held 10 s: T1 = k_pos 2500, T2 = -k_neg 900.
    n = 501
    truth = make_truth(x=np.zeros(n), y=np.zeros(n), psi=0.0, u=0.0, n1=50.0, n2=-30.0)
    m = compute_metrics(truth, [(0.0, 0.0), (10.0, 0.0)])
    T1, T2 = K_POS * 2500.0, -K_NEG * 900.0
    tau_1, tau_6 = T1 + T2, 0.395 * T1 - 0.395 * T2
    assert m.energy_tau1_sq == pytest.approx(tau_1**2 * 10.0, rel=1e-12)
    assert m.energy_tau6_sq == pytest.approx(tau_6**2 * 10.0, rel=1e-12)
    assert m.energy_tau2 == pytest.approx((tau_1**2 + tau_6**2) * 10.0, rel=1e-12)
    assert m.energy_tau2 == pytest.approx(6546.9, abs=0.1)


def test_equal_forward_thrust_has_no_yaw_moment():
    assert propeller_thrust([0.0, 10.0, -10.0]) == pytest.approx([0.0, 100 * K_POS, -100 * K_NEG])
    n = 101
    truth = make_truth(x=np.zeros(n), y=np.zeros(n), psi=0.0, u=0.0, n1=40.0, n2=40.0)
    m = compute_metrics(truth, [(0.0, 0.0), (10.0, 0.0)])
    assert m.energy_tau6_sq == pytest.approx(0.0, abs=1e-12)


def test_t_end_limits_the_samples():
    s = np.linspace(0.0, 99.0, 100)
    x_off = np.where(s < 50.0, 1.0, 3.0)
    truth = make_truth(x=s, y=x_off, psi=0.0, u=1.0, t=s)
    m = compute_metrics(truth, [(0.0, 0.0), (200.0, 0.0)], t_end_s=49.0)
    assert m.duration_s == pytest.approx(49.0)
    assert m.cross_track_max_m == pytest.approx(1.0)
    assert m.series.t.size == 50


def test_summary_fields_are_documented_and_json_ready():
    s = np.linspace(0.0, 10.0, 100)
    truth = make_truth(x=s, y=np.zeros_like(s), psi=0.0, u=1.0)
    summary = compute_metrics(truth, [(0.0, 0.0), (10.0, 0.0)]).summary()
    assert set(summary) == set(SUMMARY_FIELD_DOCS)
    assert json.loads(json.dumps(summary))["legs_completed"] == 1


def test_wrap_pi_range():
    assert wrap_pi(math.pi) == pytest.approx(math.pi)
    assert wrap_pi(-math.pi) == pytest.approx(math.pi)
    assert wrap_pi(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_pi(0.0) == 0.0


def test_load_truth_round_trip(tmp_path):
    s = np.linspace(0.0, 10.0, 11)
    truth = make_truth(x=s, y=s * 0.5, psi=0.3, u=1.1, n1=20.0, n2=-5.0)
    path = tmp_path / "truth.csv"
    write_truth_csv(path, truth)
    back = load_truth(path)
    assert len(back) == 11
    for name in TRUTH_COLUMNS:
        np.testing.assert_allclose(getattr(back, name), getattr(truth, name), rtol=1e-8)


def test_load_truth_names_file_and_missing_column(tmp_path):
    s = np.linspace(0.0, 1.0, 5)
    truth = make_truth(x=s, y=s, psi=0.0, u=1.0)
    path = tmp_path / "bad.csv"
    header = ",".join(c if c != "psi" else "yaw" for c in TRUTH_COLUMNS)
    write_truth_csv(path, truth, header=header)
    with pytest.raises(TruthLogError, match=r"bad\.csv.*missing column 'psi'"):
        load_truth(path)


def test_load_truth_rejects_duplicate_column_and_bad_rows(tmp_path):
    path = tmp_path / "dup.csv"
    path.write_text(",".join([*TRUTH_COLUMNS, "x"]) + "\n")
    with pytest.raises(TruthLogError, match="column 'x' twice"):
        load_truth(path)
    path = tmp_path / "rows.csv"
    path.write_text(",".join(TRUTH_COLUMNS) + "\n" + ",".join(["0"] * 16) + "\n")
    with pytest.raises(TruthLogError, match="expected 17 fields per row"):
        load_truth(path)
    with pytest.raises(FileNotFoundError, match=r"nowhere\.csv"):
        load_truth(tmp_path / "nowhere.csv")


def test_truth_log_validation():
    with pytest.raises(TruthLogError, match="strictly increasing"):
        make_truth(x=[0.0, 1.0, 2.0], y=[0.0] * 3, psi=0.0, u=1.0, t=[0.0, 0.02, 0.02])
    with pytest.raises(TruthLogError, match="column x: expected finite"):
        make_truth(x=[0.0, np.nan], y=[0.0, 0.0], psi=0.0, u=1.0)
    with pytest.raises(TruthLogError, match="at least 2 rows"):
        make_truth(x=[0.0], y=[0.0], psi=0.0, u=1.0)


def test_bad_inputs_to_compute_metrics():
    s = np.linspace(0.0, 1.0, 5)
    truth = make_truth(x=s, y=s, psi=0.0, u=1.0)
    with pytest.raises(MetricsInputError, match="at least 2 waypoints"):
        compute_metrics(truth, [(0.0, 0.0)])
    with pytest.raises(MetricsInputError, match=r"shape \(K, 2\)"):
        compute_metrics(truth, [0.0, 1.0, 2.0])
    with pytest.raises(MetricsInputError, match="waypoint 1 equal to waypoint 2"):
        compute_metrics(truth, [(0.0, 0.0), (5.0, 0.0), (5.0, 0.0)])
    with pytest.raises(MetricsInputError, match=r"acceptance_radius_m.*got 0\.0"):
        compute_metrics(truth, [(0.0, 0.0), (5.0, 0.0)], acceptance_radius_m=0.0)
    with pytest.raises(MetricsInputError, match=r"lookahead_m.*got -1"):
        compute_metrics(truth, [(0.0, 0.0), (5.0, 0.0)], lookahead_m=-1.0)
    with pytest.raises(MetricsInputError, match="t_end_s"):
        compute_metrics(truth, [(0.0, 0.0), (5.0, 0.0)], t_end_s=-1.0)


# ---------------------------------------------------------------- obstacles, chi_d, summary
def test_clearance_is_signed_and_each_entry_into_a_circle_counts_once():
    from gcs.metrics import obstacle_figures

    # north along x = 0..40 m at 1 m/s, east = 0; obstacle of R = 2 m centred 1 m off the track
    x = np.arange(0.0, 40.0, 0.02)
    truth = make_truth(x=x, y=np.zeros_like(x), psi=0.0, u=1.0)
    clearance, entries = obstacle_figures(truth, [[0.0, 0, 20.0, 1.0, 2.0]])
    assert clearance == pytest.approx(-1.0, abs=1e-9) and entries == 1
    clearance, entries = obstacle_figures(truth, [[0.0, 0, 20.0, 3.5, 2.0]])
    assert clearance == pytest.approx(1.5, abs=1e-9) and entries == 0
    # two obstacles on the track: two entries; none: no clearance
    rows = [[0.0, 0, 10.0, 0.0, 1.0], [0.0, 1, 30.0, 0.0, 1.0]]
    assert obstacle_figures(truth, rows) == (pytest.approx(-1.0, abs=0.02), 2)
    assert obstacle_figures(truth, np.zeros((0, 5))) == (None, 0)
    # in, out, in again of one circle: the boat zigzags east across its edge
    zig = make_truth(x=np.zeros(5), y=[0.0, 1.5, 0.5, 1.5, 3.0], psi=0.0, u=0.0)
    assert obstacle_figures(zig, [[0.0, 0, 0.0, 3.0, 2.0]])[1] == 2


def test_a_moving_obstacle_is_measured_where_it_was_at_each_time():
    from gcs.metrics import obstacle_figures

    # boat still at the origin; a circle of R = 1 m passes 2 m east of it, moving north
    t = np.arange(0.0, 20.0, 0.02)
    truth = make_truth(x=np.zeros_like(t), y=np.zeros_like(t), psi=0.0, u=0.0, t=t)
    rows = [[tk, 0, -10.0 + tk, 2.0, 1.0] for tk in t]
    clearance, entries = obstacle_figures(truth, rows)
    assert clearance == pytest.approx(1.0, abs=1e-9) and entries == 0
    static_where_it_started = [[0.0, 0, -10.0, 2.0, 1.0]]
    assert obstacle_figures(truth, static_where_it_started)[0] > 9.0


def test_the_thesis_course_error_is_measured_against_the_reference_model_output():
    from gcs.metrics import reference_course_error

    # true course north (0 rad); chi_d samples 5 Hz: 2 deg then -4 deg -> median |.| 3 deg
    x = np.arange(0.0, 20.0, 0.02)
    truth = make_truth(x=x, y=np.zeros_like(x), psi=0.0, u=1.0)
    chi_d = [(k * 0.2, math.radians(2.0 if k % 2 else -4.0)) for k in range(1, 51)]
    median, samples = reference_course_error(truth, chi_d)
    assert samples == 50 and median == pytest.approx(3.0)
    # what a paused lockstep run repeats of its first instant, as often as the pause lasts,
    # is not judged: the figure is the machine's no more than the flight's
    paused = [(0.0, math.radians(90.0))] * 7
    assert reference_course_error(truth, paused + chi_d) == (median, 50)
    late = [(t + 1000.0, c) for t, c in chi_d]  # outside the truth's span: nothing to judge
    assert reference_course_error(truth, late) == (None, 0)
    still = make_truth(x=np.zeros(100), y=np.zeros(100), psi=0.0, u=0.0)
    assert reference_course_error(still, chi_d[:5]) == (None, 0)


def test_summary_gives_path_length_extra_length_and_the_avoidance_figures():
    from autopilot.vehicle.mission_items import MissionItem
    from gcs.run_sequence import RunResult
    from gcs.summary import WALL_TIME_KEYS, comparable, summarize
    from plant.geodesy import ned_to_geodetic
    from plant.scenario import Obstacle, Scenario

    scenario = Scenario(obstacles=(Obstacle(20.0, 5.0, 2.0),))
    # a 40 m leg north sailed with a 3 m dogleg east: 2 x hypot(20, 3) = 40.45 m
    s = np.arange(0.0, 40.0 + 1e-9, 0.02)
    y = np.where(s <= 20.0, s * 3.0 / 20.0, (40.0 - s) * 3.0 / 20.0)
    truth = make_truth(x=s, y=y, psi=0.0, u=1.0)
    rows = np.column_stack([getattr(truth, c) for c in TRUTH_COLUMNS])
    lat, lon, _ = ned_to_geodetic(
        40.0, 0.0, 0.0, scenario.origin_lat_rad, scenario.origin_lon_rad, 0.0
    )
    item = MissionItem.from_params(
        0, 3, 16, (0, 4.0, 0, 0, math.degrees(lat), math.degrees(lon), 0)
    )
    result = RunResult(completed=True, t_start_s=0.0, t_complete_s=float(truth.t[-1]))
    result.replans, result.replan_ms_max = 2, 7.5
    summary = summarize(
        mission_name="m", mission_items=[item], scenario=scenario, controller="stc", seed=0,
        result=result, truth_rows=rows, wall_s=1.0,
    )  # fmt: skip
    assert summary["path_length_m"] == pytest.approx(2 * math.hypot(20.0, 3.0), abs=1e-6)
    assert summary["extra_length_m"] == pytest.approx(2 * math.hypot(20.0, 3.0) - 40.0, abs=0.01)
    assert summary["min_clearance_m"] == pytest.approx(2.0 - 2.0, abs=1e-6)  # 3 m off, R 2
    assert (summary["collisions"], summary["replans"]) == (0, 2)
    assert summary["course_error_median_deg"] is None  # no chi_d telemetry
    assert "replan_ms_max" in WALL_TIME_KEYS and "replan_ms_max" not in comparable(summary)


def test_the_cross_track_error_against_the_route_flown_follows_each_replan_from_its_time():
    """A mission due north; at t = 20 s a replan sends the boat round an obstacle, 5 m east,
    rejoining at 50 m north; the boat flies exactly that route, switching at each waypoint
    (an acceptance radius of 1 cm). Against the route flown e is 0; against the uploaded path
    it is the detour's offset."""
    from gcs.metrics import active_route_cross_track

    route = np.array([[20.0, 0.0], [30.0, 5.0], [40.0, 5.0], [50.0, 0.0]])
    legs = [np.column_stack((np.linspace(0.0, 20.0, 1001)[:-1], np.zeros(1000)))]
    for a, b in itertools.pairwise(route):
        legs.append(np.linspace(a, b, 501)[:-1])
    legs.append(np.column_stack((np.linspace(50.0, 100.0, 2501), np.zeros(2501))))
    track = np.vstack(legs)
    truth = make_truth(x=track[:, 0], y=track[:, 1], psi=0.0, u=1.0)
    t_replan = float(truth.t[1000])
    mission = [(0.0, 0.0), (100.0, 0.0)]
    e = active_route_cross_track(truth, mission, [(t_replan, route)], acceptance_radius_m=0.01)
    assert len(e) == len(truth) and np.max(np.abs(e)) < 1e-9
    uploaded = compute_metrics(truth, mission)
    assert uploaded.cross_track_max_m == pytest.approx(5.0)
    # before its time the replan is not the route: the boat 5 m off the mission path then
    late = float(truth.t[2000])
    early = active_route_cross_track(truth, mission, [(late, route)], acceptance_radius_m=0.01)
    assert np.max(np.abs(early)) == pytest.approx(5.0)
