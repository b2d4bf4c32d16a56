"""A* replanning and route pruning (thesis 3.5, 5.4.3): few waypoints, far enough apart that
the boat cannot cut corners, every segment clear of the inflated obstacles."""

import itertools
import math

import numpy as np
import pytest

from autopilot.avoidance.clearance import PackedObstacles, segment_clear
from autopilot.avoidance.replanner import (
    NoPath,
    Replan,
    ReplanParameters,
    predicted_circles,
    replan,
)
from autopilot.avoidance.route_pruning import (
    PruningError,
    deflection_rad,
    max_turn_rad,
    prune_route,
)

ACCEPTANCE_RADIUS_M = 4.0
PARAMS = ReplanParameters(spacing_m=1.5 * ACCEPTANCE_RADIUS_M)
ROUTE = np.array([[0.0, 0.0], [120.0, 0.0], [120.0, 60.0]])


def _distance_to_segment(c, a, b) -> float:
    d = b - a
    t = np.clip(np.dot(c - a, d) / np.dot(d, d), 0.0, 1.0)
    return float(np.hypot(*(a + t * d - c)))


@pytest.mark.parametrize("seed", range(12))
def test_pruned_route_is_spaced_and_clear(seed):
    rng = np.random.default_rng(seed)
    k = int(rng.integers(1, 4))
    circles = np.zeros((k, 5))
    circles[:, 0] = rng.uniform(30.0, 100.0, k)
    circles[:, 1] = rng.uniform(-3.0, 3.0, k)
    circles[:, 2] = rng.uniform(2.0, 3.0, k)
    boat = (circles[:, 0].min() - 12.0, 0.5)
    result = replan(boat, ROUTE, speed_mps=1.0, circles=circles, params=PARAMS, horizon_m=200.0)
    assert isinstance(result, Replan), result
    w = result.points_ne
    assert tuple(w[0]) == boat
    gaps = np.hypot(*np.diff(w[1:], axis=0).T)
    assert np.all(gaps >= ACCEPTANCE_RADIUS_M)  # no two waypoints inside one acceptance circle
    assert np.all(gaps >= PARAMS.spacing_m - 1e-9)
    for a, b in itertools.pairwise(w):
        for n, e, r, _, _ in circles:
            assert _distance_to_segment(np.array([n, e]), a, b) > r + PARAMS.check_margin_m
    # the rejoin point is on the route beyond the obstacles it went around
    assert abs(w[-1][1]) < 1e-9 or w[-1][0] == pytest.approx(120.0)
    assert len(w) <= 8


def test_clear_route_needs_no_replan():
    circles = np.array([[60.0, 20.0, 2.5, 0.0, 0.0]])
    assert (
        replan((10.0, 0.0), ROUTE, speed_mps=1.0, circles=circles, params=PARAMS, horizon_m=200.0)
        is None
    )


def test_obstacle_on_a_later_leg_waits_for_that_leg():
    circles = np.array([[120.0, 30.0, 2.5, 0.0, 0.0]])
    assert (
        replan((10.0, 0.0), ROUTE, speed_mps=1.0, circles=circles, params=PARAMS, horizon_m=400.0)
        is None
    )


def test_a_wall_across_the_way_inside_the_boundary_is_no_path():
    boundary = np.array([[-20.0, -20.0], [-20.0, 20.0], [150.0, 20.0], [150.0, -20.0]])
    wall = np.array([[60.0, -30.0], [60.0, 30.0], [64.0, 30.0], [64.0, -30.0]])
    result = replan(
        (20.0, 0.0),
        ROUTE[:2],
        speed_mps=1.0,
        circles=np.zeros((0, 5)),
        exclusion_polygons=(wall,),
        inclusion_polygons=(boundary,),
        params=PARAMS,
        horizon_m=200.0,
    )
    assert isinstance(result, NoPath)
    assert result.reason == "No path: obstacles block the way"


def test_the_route_stays_inside_the_inclusion_boundary():
    boundary = np.array([[-20.0, -8.0], [-20.0, 8.0], [150.0, 8.0], [150.0, -8.0]])
    circles = np.array([[60.0, 1.0, 3.0, 0.0, 0.0]])
    result = replan(
        (40.0, 0.0),
        ROUTE[:2],
        speed_mps=1.0,
        circles=circles,
        inclusion_polygons=(boundary,),
        params=PARAMS,
        horizon_m=200.0,
    )
    assert isinstance(result, Replan)
    packed = PackedObstacles.build((), (), (boundary,))
    for a, b in zip(result.points_ne[:-1], result.points_ne[1:], strict=True):
        assert segment_clear(tuple(a), tuple(b), packed, PARAMS.check_margin_m)
    assert np.all(result.points_ne[:, 1] < 0.0 + 1e-9) or np.all(result.points_ne[:, 1] > -1e-9)


def test_a_moving_obstacle_is_passed_where_it_will_be():
    # crossing from the west at 0.5 m/s, 25 m ahead on the route; at 1 m/s the boat meets it
    moving = np.array([[45.0, -12.0, 2.0, 0.0, 0.5]])
    result = replan(
        (20.0, 0.0), ROUTE[:2], speed_mps=1.0, circles=moving, params=PARAMS, horizon_m=100.0
    )
    assert isinstance(result, Replan)
    w = result.points_ne
    # fly the route at 1 m/s and keep clear of the obstacle's true position at every moment
    s = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(w, axis=0).T))))
    for t in np.arange(0.0, s[-1], 0.1):
        k = min(int(np.searchsorted(s, t, side="right")) - 1, len(w) - 2)
        p = w[k] + (w[k + 1] - w[k]) * (t - s[k]) / (s[k + 1] - s[k])
        centre = moving[0, :2] + moving[0, 3:5] * t
        assert math.dist(p, centre) > 2.0 + PARAMS.half_width_m


def test_turns_are_limited_to_what_the_boat_flies():
    limit = max_turn_rad(1.0, 0.3, ACCEPTANCE_RADIUS_M)
    params = ReplanParameters(spacing_m=6.0, max_turn_rad=limit)
    circles = np.array([[50.0, 0.0, 3.0, 0.0, 0.0]])
    result = replan(
        (30.0, 0.0), ROUTE[:2], speed_mps=1.0, circles=circles, params=params, horizon_m=200.0
    )
    w = result.points_ne
    for a, b, c in zip(w[:-2], w[1:-1], w[2:], strict=True):
        assert deflection_rad(a, b, c) <= limit + 1e-9


def test_the_grid_blocks_exactly_the_cells_whose_centre_is_not_clear():
    from autopilot.avoidance.clearance import rasterize

    rng = np.random.default_rng(3)
    circles = np.column_stack((rng.uniform(0, 40, 5), rng.uniform(0, 30, 5), rng.uniform(1, 3, 5)))
    wall = np.array([[10.0, 5.0], [12.0, 25.0], [15.0, 24.0], [13.0, 4.0]])
    boundary = np.array([[-2.0, -2.0], [-2.0, 32.0], [20.0, 40.0], [42.0, 32.0], [42.0, -2.0]])
    packed = PackedObstacles.build(circles, (wall,), (boundary,))
    grid = rasterize((-5.0, -5.0), 0.5, (100, 90), packed, 1.3)
    for i in range(0, 100, 3):
        for j in range(0, 90, 3):
            x, y = -5.0 + (i + 0.5) * 0.5, -5.0 + (j + 0.5) * 0.5
            assert grid[i, j] == (not segment_clear((x, y), (x, y), packed, 1.3)), (i, j)


def test_two_overlapping_obstacles_at_a_waypoint_are_passed_from_any_approach():
    # the thesis path's second leg with two obstacles in front of its waypoint (70, -10)
    route = np.array([[20.0, 0.0], [70.0, -10.0], [110.0, -10.0], [130.0, -20.0]])
    circles = np.array([[62.6, -8.5, 2.0, 0, 0], [55.3, -7.1, 2.8, 0, 0]])
    for north in np.arange(38.0, 48.0, 0.5):
        boat = (float(north), -4.0 - 0.2 * (north - 20.0))
        result = replan(boat, route, speed_mps=1.0, circles=circles, params=PARAMS, horizon_m=60.0)
        assert isinstance(result, Replan), (north, result)
        gaps = np.hypot(*np.diff(result.points_ne[1:], axis=0).T)
        assert np.all(gaps >= PARAMS.spacing_m - 1e-9)


def test_a_last_pair_that_cannot_be_spaced_out_is_kept_when_farther_apart_than_the_floor():
    """The rejoin point 5 m from the turning point before it: the boat cannot see the rejoin
    point from home (the circle), and sliding the turning point back loses sight of it too.
    5 m is closer than the wished 6 m but more than the 4 m acceptance radius: fly it."""
    packed = PackedObstacles.build([[5.3, 3.9, 0.7]])
    cells = np.array([[0.0, 0.0], [10.0, 0.0], [7.47, 4.31]])
    args = {"margin_m": 1.29, "spacing_m": 6.0, "max_turn": math.radians(150.0)}
    with pytest.raises(PruningError, match=r"the last waypoints are 5\.00 m apart"):
        prune_route(cells, packed, floor_m=6.0, **args)
    w = prune_route(cells, packed, floor_m=ACCEPTANCE_RADIUS_M, **args)
    assert w.tolist() == cells.tolist()
    with pytest.raises(PruningError, match=r"expected >= 5\.50 m"):
        prune_route(cells, packed, floor_m=5.5, **args)


def test_a_last_pair_closer_than_the_floor_slides_back_to_the_floor_rather_than_fail():
    """The seed-2020 study's PID-SMC run 5: the rejoin point is the route's end, 0.2 m beyond
    an obstacle estimated at r 7.66 m; A*'s last turning point lies 2.14 m before it, the end
    is hidden from the point before, and no point of the leg 6 m from the end sees it. The
    turning point slides back along its leg until it is one floor (the acceptance radius)
    from the end: a route the boat flies, not a mission stopped."""
    circles = [[132.99, -19.71, 3.58], [170.08, -20.12, 7.66], [124.81, -17.13, 2.78]]
    packed = PackedObstacles.build(circles)
    cells = np.array(
        [[129.06, -23.7], [134.62, -25.64], [174.12, -29.64], [180.12, -22.14], [179.99, -20.01]]
    )
    margin = PARAMS.check_margin_m
    w = prune_route(
        cells, packed, margin_m=margin, spacing_m=6.0, floor_m=ACCEPTANCE_RADIUS_M,
        max_turn=PARAMS.max_turn_rad,
    )  # fmt: skip
    assert w[0].tolist() == cells[0].tolist() and w[-1].tolist() == cells[-1].tolist()
    gaps = np.hypot(*np.diff(w[1:], axis=0).T)
    assert np.all(gaps >= ACCEPTANCE_RADIUS_M - 1e-9), gaps

    for a, b in itertools.pairwise(w):
        assert segment_clear(tuple(a), tuple(b), packed, margin)


def test_a_moving_obstacle_whose_sweep_covers_the_route_end_is_planned_where_it_is_now():
    """The seed-2020 study's STC run 44: the obstacle 13 m before the berth, static, estimated
    as moving 0.62 m/s toward the berth. Swept along that velocity it covers the berth, and
    the mission stopped ('No path: the mission ends inside an obstacle'); where it is now, the
    route to the berth is clear."""
    boat = (153.58, -18.33)
    route = np.array([[175.5, -15.95], [180.0, -19.98]])
    moving = np.array([[168.25, -20.03, 4.22, 0.62, -0.02]])
    result = replan(
        boat, route, speed_mps=1.0, circles=moving, params=ReplanParameters(), horizon_m=73.8
    )
    assert not isinstance(result, NoPath), result.reason
    # the same obstacle sitting on the route's end is no path, moving or not
    for velocity in ((0.0, 0.0), (0.62, -0.02)):
        on_end = np.array([[178.0, -20.0, 4.22, *velocity]])
        result = replan(
            boat, route, speed_mps=1.0, circles=on_end, params=ReplanParameters(), horizon_m=73.8
        )
        assert isinstance(result, NoPath) and result.reason.endswith("ends inside an obstacle")


def test_a_moving_obstacle_crossing_the_route_before_its_end_is_still_passed_where_it_will_be():
    # the sweep of an obstacle crossing 25 m ahead does not reach the end 100 m on: the
    # replan goes round where it will be, as far as the boat needs to get past it
    moving = np.array([[45.0, -12.0, 2.0, 0.0, 0.5]])
    discs = predicted_circles(moving, (20.0, 0.0), 1.0, PARAMS.plan_margin_m, end_ne=(120.0, 0.0))
    assert len(discs) > 1 and discs[-1, 1] > 0.0


def test_a_replan_keeps_to_the_side_the_boat_is_already_turning_to():
    # A 2.5 m obstacle a little west of the route north, the boat 6 m short of it and already
    # veering west (its detour round the west side). From a standing start the east side is
    # the shorter way; the boat at 1.3 m/s would have to turn across the obstacle's front to
    # take it, so the replan keeps to the west.
    route = np.array([[0.0, 0.0], [60.0, 0.0]])
    circles = np.array([[15.0, -1.0, 2.5, 0.0, 0.0]])
    boat = (9.0, -2.0)

    def side(velocity_ne):
        plan = replan(
            boat, route, speed_mps=1.5, circles=circles, params=ReplanParameters(),
            horizon_m=40.0, velocity_ne=velocity_ne,
        )  # fmt: skip
        assert isinstance(plan, Replan)
        assert tuple(plan.points_ne[0]) == boat  # the route starts where the boat is
        return "west" if plan.points_ne[:, 1].min() < circles[0, 1] - circles[0, 2] else "east"

    assert side((0.0, 0.0)) == "east"
    assert side((1.2, -0.6)) == "west"
