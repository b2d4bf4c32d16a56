"""The avoidance state machine's schedule and fence checks (autopilot.avoidance)."""

import numpy as np
import pytest

from autopilot.avoidance.obstacle_avoidance import (
    MAX_QUIET_S,
    AvoidanceParameters,
    ObstacleAvoidance,
)

PARAMS = AvoidanceParameters()


def _with_circle(north: float, radius: float = 2.5) -> ObstacleAvoidance:
    a = ObstacleAvoidance(PARAMS)
    a.set_fence(np.array([[north, 0.0, radius]]), (), ())
    return a


def test_checks_wait_while_the_obstacle_cannot_be_reached():
    r_m = PARAMS.mode_change_radius_m(2.5)
    assert r_m == pytest.approx(10.0)  # 4 R_o (thesis 4.7.1)
    # 15 m away at 1 m/s (+1 m/s margin): 5 m to R_m take at least 2.5 s
    assert _with_circle(15.0).quiet_s(0.0, (0.0, 0.0), 1.0) == pytest.approx(2.5)
    assert _with_circle(500.0).quiet_s(0.0, (0.0, 0.0), 1.0) == MAX_QUIET_S
    assert _with_circle(10.1).quiet_s(0.0, (0.0, 0.0), 1.0) == PARAMS.check_period_s
    avoiding = _with_circle(500.0)
    avoiding.avoiding = True
    assert avoiding.quiet_s(0.0, (0.0, 0.0), 1.0) == PARAMS.check_period_s


def test_a_breach_is_said_once_until_the_boat_is_out_again():
    a = _with_circle(0.0, 5.0)
    first = a.check_fence(1.0, 0.0)
    assert first.hold and first.texts == ((2, "Fence breach: inside a fence exclusion zone, HOLD"),)
    assert a.check_fence(1.5, 0.0).texts == ()
    assert a.check_fence(9.0, 0.0).texts == ()
    assert a.check_fence(1.0, 0.0).hold  # a second breach is a new one


def test_boundary_breach_report_only_when_fence_action_says_so():
    boundary = np.array([[-10.0, -10.0], [-10.0, 10.0], [10.0, 10.0], [10.0, -10.0]])
    a = ObstacleAvoidance(AvoidanceParameters(fence_hold=False))
    a.set_fence(np.zeros((0, 3)), (), (boundary,))
    assert a.fence_violation(0.0, 0.0) == ""
    step = a.check_fence(12.0, 0.0)
    assert not step.hold and step.texts == ((2, "Fence breach: outside the fence boundary"),)


def test_a_fence_zone_on_a_later_leg_is_not_avoided_before_that_leg():
    # the zone lies on the leg after the active one, within the horizon: the replanner plans
    # round it once that leg is flown, and until then the boat follows its path, without the
    # "Avoid: fence ahead" / "Avoid: clear" pair it said at every check
    zone = np.array([[26.0, 20.0], [26.0, 30.0], [34.0, 30.0], [34.0, 20.0]])
    a = ObstacleAvoidance(PARAMS)
    a.set_fence(np.zeros((0, 3)), (zone,), ())
    route = np.array([[0.0, 0.0], [30.0, 0.0], [30.0, 60.0]])
    texts = []
    for k in range(30):
        boat = (10.0 + 0.2 * k, 0.0)
        step = a.check(
            0.2 * k,
            boat_ne=boat,
            velocity_ne=(1.0, 0.0),
            speed_mps=1.0,
            route_ne=route,
            on_replanned_points=False,
        )
        texts += step.texts
        assert step.route is None and not step.hold and not a.avoiding
    assert texts == []


def test_an_obstacle_of_no_size_is_refused_naming_it():
    a = ObstacleAvoidance(PARAMS)
    route = np.array([[0.0, 0.0], [60.0, 0.0]])
    circles = np.array([[20.0, 0.0, 0.0, 1.0, 0.0, 0.0]])  # R_o = 0
    with pytest.raises(ValueError, match=r"expected 0 < R_o < R_m .* obstacle at 20\.0, 0\.0"):
        a.check(
            0.0,
            boat_ne=(0.0, 0.0),
            velocity_ne=(1.0, 0.0),
            speed_mps=1.0,
            route_ne=route,
            on_replanned_points=False,
            circles=circles,
        )
