"""Gauss-Markov ocean current (thesis 4.3) and the wind placeholder."""

from __future__ import annotations

import math

import numpy as np
import pytest

from plant.environment import (
    CC_A_LP,
    CC_FIXED,
    CC_H,
    CC_N,
    CUR_BETA_C,
    CUR_N,
    CUR_V_C,
    CURRENT_NOISE_ROWS,
    CurrentParameters,
    EnvironmentParameterError,
    GaussMarkovCurrent,
    WindParameters,
    shore_decay_factor,
)

H = 0.02


def _run(params: CurrentParameters, seed: int, seconds: float, distance=None) -> np.ndarray:
    cur = GaussMarkovCurrent(params, np.random.default_rng(seed))
    return np.array([cur.step(H, distance) for _ in range(round(seconds / H))])


def test_long_run_stays_within_bounds() -> None:
    # strong noise so that the bounds are actually hit
    p = CurrentParameters(V_c0=0.25, beta_c0=3.0, sigma_V=0.05, sigma_beta=0.5)
    out = _run(p, seed=1, seconds=2000.0)
    V, beta = out[:, 0], out[:, 1]
    assert V.min() >= 0.0 and V.max() <= 0.5
    assert V.min() < 0.01 and V.max() > 0.49  # saturation (4.5) was exercised
    assert np.all((beta > -math.pi) & (beta <= math.pi))
    assert np.any(np.abs(np.diff(beta)) > math.pi)  # the direction crossed the +-pi wrap


def test_same_seed_same_current_other_seed_differs() -> None:
    p = CurrentParameters()
    a, b, c = _run(p, 42, 100.0), _run(p, 42, 100.0), _run(p, 43, 100.0)
    np.testing.assert_array_equal(a, b)
    assert np.max(np.abs(a - c)) > 1e-3


def test_defaults_vary_slowly_like_thesis_fig_4_5() -> None:
    # over 250 s: V_c wanders a few cm/s, beta_c a few degrees (derived in the module docstring)
    dV, dbeta = [], []
    for seed in range(20):
        out = _run(CurrentParameters(V_c0=0.25, beta_c0=0.5), seed, 250.0)
        dV.append(out[-1, 0] - 0.25)
        dbeta.append(out[-1, 1] - 0.5)
        assert np.max(np.abs(np.diff(out[:, 0]))) < 1e-3  # no jumps step to step
    assert 0.015 < np.std(dV) < 0.06
    assert 0.06 < np.std(dbeta) < 0.25


def test_fixed_current_stays_fixed() -> None:
    out = _run(CurrentParameters(V_c0=0.3, beta_c0=-2.0, fixed=True), 5, 100.0)
    np.testing.assert_array_equal(out[:, 0], 0.3)
    np.testing.assert_array_equal(out[:, 1], -2.0)


def test_shore_decay_reduces_the_speed_smoothly() -> None:
    p = CurrentParameters(V_c0=0.4, fixed=True)
    at_shore = _run(p, 0, 20.0, distance=0.0)
    halfway = _run(p, 0, 20.0, distance=12.5)
    far = _run(p, 0, 20.0, distance=100.0)
    assert at_shore[-1, 0] == pytest.approx(0.2 * 0.4, rel=1e-6)  # floor fraction 0.2
    assert halfway[-1, 0] == pytest.approx(0.6 * 0.4, rel=1e-6)  # linear in distance
    assert far[-1, 0] == pytest.approx(0.4)
    # low-pass (4.1) with T = 1 s: 63 % of the drop after 1 s
    drop_1s = (0.4 - at_shore[49, 0]) / (0.4 - 0.08)
    assert drop_1s == pytest.approx(1 - math.exp(-1), rel=1e-6)
    assert shore_decay_factor(None, p) == 1.0
    with pytest.raises(EnvironmentParameterError, match="distance_to_shore_m must be"):
        shore_decay_factor(-1.0, p)


def test_zero_noise_no_reversion_keeps_initial_values_and_wraps_direction() -> None:
    p = CurrentParameters(V_c0=0.1, beta_c0=4.0, sigma_V=0.0, sigma_beta=0.0, mu_beta=0.0)
    cur = GaussMarkovCurrent(p, np.random.default_rng(0))
    speed, beta = cur.step(H)
    assert speed == pytest.approx(0.1)
    assert beta == pytest.approx(4.0 - 2 * math.pi)
    assert cur.beta_c == beta and cur.V_c == speed


def test_mean_reversion_follows_exact_solution() -> None:
    p = CurrentParameters(V_c0=0.4, sigma_V=0.0, mu_V=0.1, T_lp_s=0.0)
    out = _run(p, 0, 10.0)
    assert out[-1, 0] == pytest.approx(0.4 * math.exp(-1.0), rel=1e-12)


def test_step_rejects_bad_step_and_rng() -> None:
    cur = GaussMarkovCurrent(CurrentParameters(), np.random.default_rng(0))
    with pytest.raises(EnvironmentParameterError, match="h_s must be a finite number > 0 s"):
        cur.step(0.0)
    with pytest.raises(EnvironmentParameterError, match=r"rng must be a numpy\.random\.Generator"):
        GaussMarkovCurrent(CurrentParameters(), 42)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("field", "value", "pattern"),
    [
        ("V_c0", 0.7, r"CurrentParameters\.V_c0 must be in \[V_min, V_max\]"),
        ("V_max", -0.1, r"CurrentParameters\.V_max must be >= V_min"),
        ("sigma_V", -1.0, r"CurrentParameters\.sigma_V must be >= 0, got -1\.0"),
        ("hold_s", 0.0, r"CurrentParameters\.hold_s must be > 0, got 0\.0"),
        ("floor_fraction", 1.5, r"CurrentParameters\.floor_fraction must be in \[0, 1\]"),
        ("beta_c0", math.nan, r"CurrentParameters\.beta_c0 must be a finite number"),
        ("fixed", 1, r"CurrentParameters\.fixed must be a bool"),
    ],
)
def test_invalid_current_parameters_name_the_field(field, value, pattern) -> None:
    with pytest.raises(EnvironmentParameterError, match=pattern):
        CurrentParameters(**{field: value})


def test_wind_must_stay_off() -> None:
    assert WindParameters().enabled is False
    with pytest.raises(EnvironmentParameterError, match=r"WindParameters\.enabled must be False"):
        WindParameters(enabled=True, speed_mps=5.0)
    with pytest.raises(EnvironmentParameterError, match=r"WindParameters\.speed_mps must be >= 0"):
        WindParameters(speed_mps=-1.0)


def test_block_drawn_noise_equals_scalar_draws_of_the_listing_order() -> None:
    # The held noise comes from blocks of CURRENT_NOISE_ROWS (w_V, w_beta) draws; it must be
    # the same Gauss-Markov path as drawing w_V then w_beta from the Generator every hold_s.
    p = CurrentParameters(V_c0=0.25, sigma_V=0.01, sigma_beta=0.05, T_lp_s=0.0)
    steps = round(2.0 * (CURRENT_NOISE_ROWS + 3) / H)  # past the first refill
    out = _run(p, 8, steps * H)
    rng = np.random.default_rng(8)
    V, beta, w_V, w_beta = p.V_c0, p.beta_c0, 0.0, 0.0
    e_V, e_b = math.exp(-p.mu_V * H), math.exp(-p.mu_beta * H)
    for k in range(steps):
        if k % 100 == 0:  # hold_s = 2 s = 100 steps
            w_V, w_beta = p.sigma_V * rng.standard_normal(), p.sigma_beta * rng.standard_normal()
        V = min(max(e_V * V - math.expm1(-p.mu_V * H) / p.mu_V * w_V, p.V_min), p.V_max)
        beta = e_b * beta - math.expm1(-p.mu_beta * H) / p.mu_beta * w_beta
        assert out[k, 0] == pytest.approx(V, abs=1e-12)
        assert out[k, 1] == pytest.approx(math.remainder(beta, 2 * math.pi), abs=1e-12)


def test_kernel_state_and_constants() -> None:
    p = CurrentParameters(V_c0=0.3, beta_c0=-4.0, fixed=True)
    cur = GaussMarkovCurrent(p, np.random.default_rng(0))
    x = cur.kernel_state()
    assert x.shape == (CUR_N,) and x[CUR_V_C] == 0.3
    assert x[CUR_BETA_C] == pytest.approx(-4.0 + 2 * math.pi)
    c = cur.kernel_constants(0.02)
    assert c.shape == (CC_N,) and c[CC_FIXED] == 1.0 and c[CC_H] == 0.02
    assert c[CC_A_LP] == pytest.approx(1 - math.exp(-0.02))  # (4.1) with T = 1 s
    with pytest.raises(EnvironmentParameterError, match=r"h_s must be a finite number > 0 s"):
        cur.kernel_constants(math.nan)
