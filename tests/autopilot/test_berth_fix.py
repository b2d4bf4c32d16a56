"""The dock camera's berth fix: the boat's position from the berth seen in the body frame,
its gate against the estimate, and its effect on the navigation filter."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.navigation.berth_fix import GATE_SIGMAS, berth_fix, is_consistent
from autopilot.navigation.estimator import NavigationFilter
from autopilot.navigation.kalman import GRAVITY_MPS2
from autopilot.navigation.measurements import GnssSample, ImuSample


def _seen_from(boat_ne, psi, berth_ne):
    """The berth in the boat's level body frame (x forward, y starboard) [m]."""
    dn, de = berth_ne[0] - boat_ne[0], berth_ne[1] - boat_ne[1]
    c, s = math.cos(psi), math.sin(psi)
    return c * dn + s * de, -s * dn + c * de


def test_the_fix_puts_the_boat_where_it_sees_the_berth_from():
    boat, psi, berth = (10.0, 5.0), math.radians(30.0), (20.0, 12.0)
    x, y = _seen_from(boat, psi, berth)
    fix = berth_fix(berth, psi, math.radians(1.0), x, y, sigma0_m=0.05, sigma_per_m=0.01)
    assert (fix.north_m, fix.east_m) == pytest.approx(boat, abs=1e-12)
    d = math.hypot(x, y)  # camera noise grows with distance, and the heading's lever with it
    assert fix.sigma_m == pytest.approx(math.hypot(0.05 + 0.01 * d, d * math.radians(1.0)))


def test_a_fix_far_from_the_estimate_is_not_trusted():
    fix = berth_fix((20.0, 0.0), 0.0, 0.0, 10.0, 0.0, sigma0_m=0.1, sigma_per_m=0.0)
    assert fix[:2] == (10.0, 0.0)
    gate = GATE_SIGMAS * math.hypot(0.1, 0.5)
    assert is_consistent(fix, 10.0 + 0.9 * gate, 0.0, 0.5)
    assert not is_consistent(fix, 10.0 + 1.1 * gate, 0.0, 0.5)  # markers not where charted


def test_fixes_pull_the_filter_to_the_camera_position_and_tighten_it():
    nav = NavigationFilter()
    level = np.array([0.0, 0.0, -GRAVITY_MPS2])
    nav.handle_imu(ImuSample(1.0, level, np.zeros(3)))
    nav.handle_gnss(GnssSample(1.0, 3.0, 4.0, 0.0, np.zeros(3), 0.0))
    t = 1.0
    for _ in range(50):  # 1 s at 50 Hz
        t += 0.02
        nav.handle_imu(ImuSample(t, level, np.zeros(3)))
    sigma_gnss = nav.pos_sigma_m
    truth = (3.5, 4.0)  # the camera sees the boat 0.5 m north of the GNSS estimate
    for _ in range(30):  # 3 s of fixes at 10 Hz
        for _ in range(5):
            t += 0.02
            nav.handle_imu(ImuSample(t, level, np.zeros(3)))
        x, y = _seen_from(truth, 0.0, (13.5, 4.0))
        fix = berth_fix((13.5, 4.0), 0.0, 0.0, x, y, sigma0_m=0.05, sigma_per_m=0.0)
        nav.handle_position_fix(t, fix.north_m, fix.east_m, fix.sigma_m)
    est = nav.estimate()
    assert math.dist((est.north_m, est.east_m), truth) < 0.1
    assert nav.pos_sigma_m < 0.5 * sigma_gnss
