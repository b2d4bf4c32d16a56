"""The LOITER law (autopilot.vehicle.loiter, after ArduPilot Rover's mode_loiter.cpp)."""

import math

import pytest

from autopilot.vehicle.loiter import LoiterPoint, loiter_reference

POINT = LoiterPoint(10.0, 20.0, 0.3)
LIMITS = {"radius_m": 2.0, "gain_per_s": 0.5, "speed_max_mps": 1.0}


def test_inside_the_radius_it_holds_its_heading_at_zero_speed() -> None:
    assert loiter_reference(POINT, 10.0, 20.0, -2.0, **LIMITS) == (0.3, 0.0)
    assert loiter_reference(POINT, 12.0, 20.0, 1.0, **LIMITS) == (0.3, 0.0)  # on the radius


def test_outside_it_drives_back_at_the_gain_times_the_distance_beyond_the_radius() -> None:
    # 3 m south of the point, heading north (no heading error): 0.5 x (3 - 2) = 0.5 m/s
    assert loiter_reference(POINT, 7.0, 20.0, 0.0, **LIMITS) == pytest.approx((0.0, 0.5))
    # far away: at most the cruise speed
    assert loiter_reference(POINT, -90.0, 20.0, 0.0, **LIMITS) == pytest.approx((0.0, 1.0))
    # east of the point: the bearing back is west
    psi_r, _ = loiter_reference(POINT, 10.0, 30.0, 0.0, **LIMITS)
    assert psi_r == pytest.approx(-math.pi / 2)


@pytest.mark.parametrize(
    ("psi", "fraction"),
    [(math.pi / 4, 0.75), (-math.pi / 2, 0.5), (math.pi, 0.5), (-math.pi + 1e-9, 0.5)],
)
def test_a_heading_error_slows_it_as_ardupilot_does(psi: float, fraction: float) -> None:
    # 4 m south of the point: 0.5 x (4 - 2) = 1 m/s before the heading-error scaling
    _, u_r = loiter_reference(POINT, 6.0, 20.0, psi, **LIMITS)
    assert u_r == pytest.approx(fraction)


def test_a_zero_gain_only_drifts() -> None:
    assert loiter_reference(POINT, 0.0, 0.0, 0.0, radius_m=2.0, gain_per_s=0.0,
                            speed_max_mps=1.0)[1] == 0.0  # fmt: skip
