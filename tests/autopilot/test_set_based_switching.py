"""The switching law (3.37)-(3.40): avoidance exactly when (sigma, sigma_dot) leaves T_D."""

import math

import numpy as np
import pytest

from autopilot.avoidance.set_based_switching import in_tangent_cone, sigma_and_rate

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
