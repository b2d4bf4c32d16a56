"""LOS / ILOS path following (thesis 3.3, (3.31)) and the docking speed profile."""

from __future__ import annotations

import math

import pytest

from autopilot.guidance.los import LosGuidance, LosParameters, PathError
from autopilot.guidance.speed_profile import SpeedProfile, SpeedProfileError


def _fly(guidance, x, y, *, speed=1.0, dt=0.1, t_end=100.0, crab=0.0):
    """Kinematic boat: course over ground = commanded chi_r + crab angle (no dynamics)."""
    log = []
    for _ in range(round(t_end / dt)):
        out = guidance.update(x, y, dt)
        log.append((x, y, out))
        chi = out.chi_r + crab
        x += speed * dt * math.cos(chi)
        y += speed * dt * math.sin(chi)
    return log


def test_cross_track_sign_boat_right_of_north_path_turns_left():
    los = LosGuidance([(0.0, 0.0), (100.0, 0.0)])
    out = los.update(10.0, 5.0, 0.02)  # 5 m east = starboard of a north-going leg
    assert out.e == pytest.approx(5.0)
    assert out.chi_r == pytest.approx(-math.atan(5.0 / 4.0))  # (3.31a) turns left
    assert out.along_track_m == pytest.approx(10.0)
    assert out.distance_to_waypoint_m == pytest.approx(math.hypot(90.0, 5.0))
    left = los.update(10.0, -5.0, 0.02)
    assert left.e == pytest.approx(-5.0)
    assert left.chi_r == pytest.approx(math.atan(5.0 / 4.0))


def test_on_path_course_is_the_leg_direction():
    los = LosGuidance([(0.0, 0.0), (0.0, 50.0)])  # due east
    out = los.update(0.0, 20.0, 0.02)
    assert out.e == pytest.approx(0.0)
    assert out.chi_r == pytest.approx(math.pi / 2)


def test_chi_r_wraps_near_180_deg():
    los = LosGuidance([(0.0, 0.0), (-100.0, 0.0)])  # due south, alpha = pi
    out = los.update(-10.0, 3.0, 0.02)  # east of a south-going leg = port side: e < 0
    assert out.e == pytest.approx(-3.0)
    expected = -math.pi + math.atan(3.0 / 4.0)  # pi + 36.9 deg wrapped
    assert out.chi_r == pytest.approx(expected)
    assert -math.pi < out.chi_r <= math.pi


def test_waypoint_switching_follows_an_l_shaped_path_and_reports_each_waypoint_once():
    wps = [(0.0, 0.0), (20.0, 0.0), (20.0, 20.0)]
    los = LosGuidance(wps)
    log = _fly(los, 0.0, 0.0, t_end=60.0)
    events = [(i, o.reached) for i, (_, _, o) in enumerate(log) if o.reached]
    assert [ev for _, ev in events] == [(1,), (2,)]
    i_switch = events[0][0]
    x, y, _ = log[i_switch]
    assert math.hypot(x - 20.0, y) <= 4.0 + 1e-9  # switched inside the acceptance radius
    assert log[i_switch][2].leg_index == 1
    assert log[-1][2].final_reached
    # the boat kept the last leg's course (east) after the final waypoint
    assert log[-1][2].chi_r == pytest.approx(math.pi / 2)
    assert log[-1][1] > 20.0
    # it never deviated much from the path on the way
    assert max(abs(o.e) for _, _, o in log[:i_switch]) < 0.1


def test_missed_waypoint_is_passed_not_circled():
    # a boat that passes 6 m abeam (outside R = 4 m) of waypoint 1 on a straight line
    los = LosGuidance([(0.0, 0.0), (50.0, 0.0), (100.0, 30.0)])
    leg_at = {}
    for i in range(0, 601):
        x = 0.1 * i
        out = los.update(x, 6.0, 0.1)
        leg_at[round(x, 1)] = out.leg_index
        if out.reached:
            assert out.reached == (1,)
            switch_x = x
    assert leg_at[49.9] == 0
    assert switch_x == pytest.approx(50.0, abs=0.11)  # crossing the normal plane at p_1
    assert leg_at[60.0] == 1


def test_several_waypoints_passed_in_one_update():
    los = LosGuidance([(0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (50.0, 0.0)])
    out = los.update(2.5, 0.0, 0.02)
    assert out.reached == (1, 2)
    assert out.leg_index == 2


def test_final_waypoint_reported_once_and_course_held():
    los = LosGuidance([(0.0, 0.0), (10.0, 10.0)])
    first = los.update(9.0, 9.0, 0.02)
    assert first.reached == (1,)
    assert first.final_reached
    later = los.update(30.0, 5.0, 0.02)  # far off the line beyond the end
    assert later.reached == ()
    assert later.final_reached
    assert later.chi_r == pytest.approx(math.pi / 4)  # last leg's course, no correction
    assert later.distance_to_final_m == pytest.approx(math.hypot(20.0, -5.0))


def test_ilos_removes_the_steady_cross_track_error_of_a_crab_angle():
    crab = math.radians(10.0)
    wps = [(0.0, 0.0), (2000.0, 0.0)]
    plain = _fly(LosGuidance(wps), 0.0, 0.0, t_end=200.0, crab=crab)
    ilos = _fly(LosGuidance(wps, LosParameters(integral=True)), 0.0, 0.0, t_end=200.0, crab=crab)
    e_plain = plain[-1][2].e
    e_ilos = ilos[-1][2].e
    # plain LOS settles where atan(-e / Delta) = -crab: e = Delta tan(10 deg) = 0.705 m
    assert e_plain == pytest.approx(4.0 * math.tan(crab), abs=0.005)
    assert abs(e_ilos) < 0.01
    assert max(abs(o.e) for _, _, o in ilos[-200:]) < 0.01


def test_ilos_integral_resets_on_leg_change_and_set_path():
    los = LosGuidance([(0.0, 0.0), (20.0, 0.0), (20.0, 40.0)], LosParameters(integral=True))
    for _ in range(50):
        los.update(5.0, 2.0, 0.1)
    assert los.e_int > 0.5
    out = los.update(19.0, 0.5, 0.1)  # inside R of waypoint 1
    assert out.reached == (1,)
    # reset on the switch, then one Euler step on the new leg (e = 1 m to its starboard side)
    assert los.e_int == pytest.approx(0.1 * 4.0 * 1.0 / (16.0 + 1.0))
    for _ in range(20):
        los.update(25.0, 10.0, 0.1)
    assert los.e_int != 0.0
    los.set_path([(20.0, 0.0), (22.0, 5.0), (20.0, 40.0)], active_index=1)
    assert los.e_int == 0.0
    assert los.active_index == 1
    assert not los.final_reached


def test_set_path_inserts_waypoints_mid_mission():
    los = LosGuidance([(0.0, 0.0), (100.0, 0.0)])
    los.update(30.0, 0.0, 0.1)
    # a replanner inserts a detour after the boat's position
    los.set_path([(0.0, 0.0), (40.0, 10.0), (60.0, 10.0), (100.0, 0.0)], active_index=1)
    out = los.update(30.0, 0.0, 0.1)
    assert out.leg_index == 0
    alpha = math.atan2(10.0, 40.0)
    e = -30.0 * math.sin(alpha)  # (3.31c): the boat is now left of the new first leg
    assert out.e == pytest.approx(e)
    assert out.chi_r == pytest.approx(alpha + math.atan(-e / 4.0))


@pytest.mark.parametrize(
    ("waypoints", "message"),
    [
        ([(0.0, 0.0)], "at least 2 waypoints"),
        ([(0.0, 0.0), (0.0, 0.0)], r"leg 0 \(waypoints 0 -> 1\) has length 0.0 m"),
        ([(0.0, 0.0), (5.0, 5.0), (5.0, 5.0)], "leg 1"),
        ([(0.0, 0.0), (math.nan, 1.0)], "waypoint 1 must be finite"),
        ([(0.0, 0.0), (1.0, 2.0, 3.0)], r"waypoint 1 must be \(north_m, east_m\)"),
    ],
)
def test_invalid_paths_raise(waypoints, message):
    with pytest.raises(PathError, match=message):
        LosGuidance(waypoints)


def test_failed_set_path_keeps_the_old_path():
    wps = [(0.0, 0.0), (10.0, 0.0), (20.0, 0.0)]
    los = LosGuidance(wps, active_index=2)
    with pytest.raises(PathError, match=r"active_index must be in \[1, 1\], got 2"):
        los.set_path([(0.0, 0.0), (5.0, 0.0)], active_index=2)
    with pytest.raises(PathError, match="leg 0"):
        los.set_path([(1.0, 1.0), (1.0, 1.0)])
    assert los.waypoints == wps_tuple(wps)
    assert los.active_index == 2


def wps_tuple(wps):
    return tuple((float(x), float(y)) for x, y in wps)


def test_invalid_inputs_raise():
    los = LosGuidance([(0.0, 0.0), (10.0, 0.0)])
    with pytest.raises(PathError, match="position must be finite"):
        los.update(math.nan, 0.0, 0.1)
    with pytest.raises(PathError, match="position must be finite"):
        los.update(0.0, math.inf, 0.1)
    with pytest.raises(PathError, match="dt must be >= 0"):
        los.update(0.0, 0.0, -0.1)
    with pytest.raises(PathError, match=r"LosParameters.lookahead_m must be finite and > 0"):
        LosParameters(lookahead_m=0.0)
    with pytest.raises(PathError, match="acceptance_radius_m"):
        LosParameters(acceptance_radius_m=-1.0)


def test_speed_profile_ramps_from_cruise_to_docking_speed():
    prof = SpeedProfile()  # 1 m/s -> 0.2 m/s inside 25 m
    assert prof.surge_reference(100.0) == 1.0
    assert prof.surge_reference(25.0) == pytest.approx(1.0)
    assert prof.surge_reference(12.5) == pytest.approx(0.5)
    assert prof.surge_reference(5.0) == pytest.approx(0.2)
    assert prof.surge_reference(1.0) == 0.2
    assert prof.surge_reference(0.0) == 0.2
    with pytest.raises(SpeedProfileError, match="distance must be finite and >= 0"):
        prof.surge_reference(-1.0)
    with pytest.raises(SpeedProfileError, match="distance must be finite and >= 0"):
        prof.surge_reference(math.nan)
    with pytest.raises(SpeedProfileError, match="u_dock_mps must be <= u_cruise_mps"):
        SpeedProfile(u_cruise_mps=0.5, u_dock_mps=0.8)
    with pytest.raises(SpeedProfileError, match="approach_radius_m must be finite and > 0"):
        SpeedProfile(approach_radius_m=0.0)
