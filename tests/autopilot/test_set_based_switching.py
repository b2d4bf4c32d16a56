"""The switching law (3.37)-(3.40): avoidance exactly when (sigma, sigma_dot) leaves T_D."""

import math

import numpy as np
import pytest

from autopilot.avoidance.set_based_switching import (
    first_conflict,
    in_tangent_cone,
    mode_change_radius,
    sigma_and_rate,
)

R_O, R_M = 2.5, 10.0


def test_sigma_and_its_rate_for_a_boat_heading_at_the_obstacle():
    sigma, rate = sigma_and_rate((0.0, 0.0), (1.0, 0.0), (20.0, 0.0))
    assert sigma == 20.0 and rate == -1.0
    # a moving obstacle: the relative velocity counts (3.38)
    sigma, rate = sigma_and_rate((0.0, 0.0), (1.0, 0.0), (20.0, 0.0), (-0.5, 0.0))
    assert rate == -1.5
    assert sigma_and_rate((3.0, 4.0), (1.0, 1.0), (3.0, 4.0)) == (0.0, 0.0)


@pytest.mark.parametrize("seed", range(5))
def test_avoid_exactly_when_inside_r_m_and_closing(seed):
    rng = np.random.default_rng(seed)
    for _ in range(2000):
        sigma = rng.uniform(0.0, 20.0)
        rate = rng.uniform(-2.0, 2.0)
        follow = in_tangent_cone(sigma, rate, R_O, R_M)
        expected = sigma > R_M or (sigma >= R_O and rate >= 0.0)
        assert follow == expected, (sigma, rate)


def test_edges_of_d():
    assert in_tangent_cone(R_M, 0.0, R_O, R_M)  # on the edge, keeping the distance
    assert not in_tangent_cone(R_M, -1e-9, R_O, R_M)  # on the edge, closing
    assert in_tangent_cone(R_M + 1e-9, -5.0, R_O, R_M)  # outside R_m anything goes
    assert in_tangent_cone(5.0, 0.0, R_O, R_M)  # sigma_dot >= 0 inside R_m: keep following
    assert not in_tangent_cone(R_O * 0.99, 1.0, R_O, R_M)  # inside R_o: outside D


def test_bad_radii_are_refused():
    with pytest.raises(ValueError, match="expected 0 < R_o < R_m"):
        in_tangent_cone(5.0, 0.0, 3.0, 3.0)
    with pytest.raises(ValueError, match="sigma="):
        in_tangent_cone(math.nan, 0.0, R_O, R_M)


@pytest.mark.parametrize("seed", range(3))
def test_the_compiled_check_picks_the_first_obstacle_the_law_says_to_avoid(seed):
    # first_conflict is what the autopilot runs at every check: for random boats and moving
    # obstacles it names the first row for which in_tangent_cone says leave path following
    rng = np.random.default_rng(seed)
    rm_factor, margin, lookahead = 4.0, 1.29, 2.5
    for _ in range(500):
        k = int(rng.integers(1, 5))
        circles = np.zeros((k, 6))
        circles[:, 0:2] = rng.uniform(-25.0, 25.0, (k, 2))
        circles[:, 2] = rng.uniform(1.0, 4.0, k)
        circles[:, 3] = 1.0
        circles[:, 4:6] = rng.uniform(-0.5, 0.5, (k, 2))
        boat, velocity = rng.uniform(-5.0, 5.0, 2), rng.uniform(-1.5, 1.5, 2)
        expected = -1
        for row, (n, e, r, _, vn, ve) in enumerate(circles):
            sigma, rate = sigma_and_rate(tuple(boat), tuple(velocity), (n, e), (vn, ve))
            r_m = mode_change_radius(r, rm_factor, margin, lookahead)
            if not in_tangent_cone(sigma, rate, r, r_m):
                expected = row
                break
        got = first_conflict(circles, *boat, *velocity, rm_factor, margin, lookahead)
        assert got == expected
    bad = np.array([[10.0, 0.0, 0.0, 1.0, 0.0, 0.0]])  # R_o = 0
    assert first_conflict(bad, 0.0, 0.0, 1.0, 0.0, rm_factor, margin, lookahead) == -2
