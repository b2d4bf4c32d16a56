"""Propeller thrust, limits, shaft dynamics and the HIL command mapping (thesis 3.2.5)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.vehicle.path_following import shaft_speed_to_command
from plant.thrusters import (
    THR_K_NEG,
    THR_K_POS,
    THR_N_MAX,
    THR_N_MIN,
    THR_T_N,
    ThrusterParameterError,
    ThrusterParameters,
    command_to_shaft_speed,
    saturate_shaft_speed,
    shaft_speed_derivative,
    thrust_N,
)

P = ThrusterParameters()


def test_appendix_a_coefficients_and_limits() -> None:
    assert P.k_pos == pytest.approx(0.0111, abs=5e-5)
    assert P.k_neg == pytest.approx(0.0064, abs=5e-5)
    assert P.n_max == pytest.approx(103.93, rel=5e-3)
    assert P.n_min == pytest.approx(-101.74, rel=5e-3)


def test_thrust_at_limits_is_half_the_bollard_pull() -> None:
    assert thrust_N(P.n_max, P.k_pos, P.k_neg) == pytest.approx(0.5 * 24.4 * 9.81)
    assert thrust_N(P.n_min, P.k_pos, P.k_neg) == pytest.approx(-0.5 * 13.6 * 9.81)
    assert thrust_N(0.0, P.k_pos, P.k_neg) == 0.0
    # asymmetric: the same speed astern gives less thrust
    assert abs(thrust_N(-50.0, P.k_pos, P.k_neg)) < thrust_N(50.0, P.k_pos, P.k_neg)
    assert thrust_N(-50.0, P.k_pos, P.k_neg) == pytest.approx(-P.k_neg * 2500.0)


def test_saturation() -> None:
    assert saturate_shaft_speed(500.0, P.n_min, P.n_max) == P.n_max
    assert saturate_shaft_speed(-500.0, P.n_min, P.n_max) == P.n_min
    assert saturate_shaft_speed(12.5, P.n_min, P.n_max) == 12.5


def test_shaft_speed_derivative_and_zero_time_constant() -> None:
    assert shaft_speed_derivative(10.0, 30.0, 0.1) == pytest.approx(200.0)
    with pytest.raises(ValueError, match="T_n > 0"):
        shaft_speed_derivative(10.0, 30.0, 0.0)


def test_kernel_constants_layout() -> None:
    k = ThrusterParameters(T_n_s=0.1).kernel_constants()
    assert k.dtype == np.float64
    assert (k[THR_K_POS], k[THR_K_NEG], k[THR_T_N]) == (P.k_pos, P.k_neg, 0.1)
    assert (k[THR_N_MIN], k[THR_N_MAX]) == (P.n_min, P.n_max)


def test_command_mapping_ends_zero_and_asymmetry() -> None:
    assert P.command_to_shaft_speed(1.0) == pytest.approx(P.n_max)
    assert P.command_to_shaft_speed(-1.0) == pytest.approx(P.n_min)
    assert P.command_to_shaft_speed(0.0) == 0.0
    assert P.command_to_shaft_speed(-0.5) == pytest.approx(0.5 * P.n_min)
    # clamped outside [-1, 1]
    assert P.command_to_shaft_speed(3.0) == pytest.approx(P.n_max)
    assert P.command_to_shaft_speed(-3.0) == pytest.approx(P.n_min)


def test_the_autopilot_inverts_the_command_map_on_seeded_input() -> None:
    c = np.random.default_rng(3).uniform(-1, 1, size=200)
    n = P.command_to_shaft_speed(c)
    assert n.shape == (200,)
    assert np.all((n >= P.n_min) & (n <= P.n_max))
    back = [shaft_speed_to_command(x, 1.0 / P.n_max, -1.0 / P.n_min) for x in n]
    np.testing.assert_allclose(back, c, atol=1e-15)
    assert shaft_speed_to_command(1e4, 1.0 / P.n_max, -1.0 / P.n_min) == 1.0
    assert shaft_speed_to_command(-1e4, 1.0 / P.n_max, -1.0 / P.n_min) == -1.0


def test_the_object_and_the_kernel_give_the_same_shaft_speed() -> None:
    c = np.random.default_rng(4).uniform(-1.5, 1.5, size=50)
    expected = [command_to_shaft_speed(x, P.n_min, P.n_max) for x in c]
    assert P.command_to_shaft_speed(c).tolist() == expected
    assert P.command_to_shaft_speed(float(c[0])) == expected[0]


def test_command_mapping_rejects_nan() -> None:
    with pytest.raises(ThrusterParameterError, match="command must not be NaN"):
        P.command_to_shaft_speed(math.nan)


@pytest.mark.parametrize(
    ("field", "value", "pattern"),
    [
        ("T_n_s", -0.1, r"ThrusterParameters\.T_n_s must be a finite number >= 0 s, got -0\.1"),
        ("T_n_s", math.inf, r"ThrusterParameters\.T_n_s must be a finite number"),
        ("k_pos", 0.0, r"ThrusterParameters\.k_pos must be a finite number > 0, got 0\.0"),
        ("k_neg", -1.0, r"ThrusterParameters\.k_neg must be"),
        ("g", math.nan, r"ThrusterParameters\.g must be"),
    ],
)
def test_invalid_parameters_name_the_field(field: str, value: float, pattern: str) -> None:
    with pytest.raises(ThrusterParameterError, match=pattern):
        ThrusterParameters(**{field: value})
