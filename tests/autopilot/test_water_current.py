"""The current estimate from velocity over ground and the surge speed through the water."""

import math

import pytest

from autopilot.navigation.water_current import CurrentEstimator, CurrentEstimatorParameters

V_C, BETA_C = 0.5, math.radians(60.0)  # thesis Case 2: 0.5 m/s toward 60 deg


def _over_ground(psi: float, u_water: float) -> tuple[float, float]:
    """(4.2): velocity over ground of a boat at surge u_water through the water, no sway."""
    return (
        u_water * math.cos(psi) + V_C * math.cos(BETA_C),
        u_water * math.sin(psi) + V_C * math.sin(BETA_C),
    )


def test_a_straight_leg_gives_the_current_and_a_turn_is_not_sampled() -> None:
    current = CurrentEstimator()
    psi = math.radians(20.0)
    for k in range(30):  # 30 s of 1 Hz samples on a straight leg at 1 m/s through the water
        current.update(float(k), *_over_ground(psi, 1.0), psi, 0.0, 1.0)
    assert current.valid
    assert current.speed_mps == pytest.approx(V_C, abs=1e-9)
    assert current.direction_rad == pytest.approx(BETA_C, abs=1e-9)
    # in a turn the sway through the water is not small: a wrong sample is not taken
    current.update(30.0, 0.0, 0.0, psi, 0.3, 1.0)
    assert current.speed_mps == pytest.approx(V_C, abs=1e-9)


def test_a_sample_moves_the_estimate_by_dt_over_t_plus_dt() -> None:
    current = CurrentEstimator(CurrentEstimatorParameters(time_constant_s=9.0))
    current.update(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    current.update(1.0, 1.0, 0.0, 0.0, 0.0, 0.0)  # the first sample sets it
    current.update(2.0, 2.0, 0.0, 0.0, 0.0, 0.0)
    assert current.velocity_ne == pytest.approx((1.0 + 0.1 * (2.0 - 1.0), 0.0))


def test_not_valid_before_enough_samples_and_forgets_on_reset() -> None:
    current = CurrentEstimator()
    for k in range(5):
        current.update(float(k), 0.3, 0.0, 0.0, 0.0, 0.0)
    assert not current.valid  # 4 s of samples, 10 needed
    current.reset()
    assert current.velocity_ne == (0.0, 0.0) and not current.valid


def test_invalid_parameters_are_refused() -> None:
    with pytest.raises(ValueError, match="time_constant_s"):
        CurrentEstimatorParameters(time_constant_s=0.0)
