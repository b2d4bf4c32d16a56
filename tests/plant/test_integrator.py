"""Plant integrator: RK4 against forward Euler (4.6) and a tight reference; shaft dynamics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from plant.integrator import (
    RK4_WORK,
    euler_step,
    plant_derivative_into,
    rk4_step,
    rk4_step_into,
)
from plant.otter import OtterModel, otter_derivative
from plant.thrusters import ThrusterParameters, thrust_N

K = OtterModel.from_parameters().kernel_constants()
TP = ThrusterParameters()
THR = TP.kernel_constants()
N_CMD = np.array([90.0, 30.0])  # differential thrust: a starboard turn
V_C, BETA_C = 0.3, -1.0
H = 0.02


def _integrate(step, h: float, seconds: float = 20.0) -> np.ndarray:
    s = np.zeros(14)
    for _ in range(round(seconds / h)):
        s = step(s, N_CMD, V_C, BETA_C, h, K, THR)
    return s


@pytest.fixture(scope="module")
def reference() -> np.ndarray:
    thrust = np.array([thrust_N(n, TP.k_pos, TP.k_neg) for n in N_CMD])
    sol = solve_ivp(
        lambda _t, x: otter_derivative(x, thrust, V_C, BETA_C, K),
        (0.0, 20.0),
        np.zeros(12),
        method="DOP853",
        rtol=1e-10,
        atol=1e-10,
    )
    assert sol.success
    return sol.y[:, -1]


def _errors(s: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    return float(np.hypot(*(s[6:8] - ref[6:8]))), abs(s[11] - ref[11])


def test_rk4_is_far_more_accurate_than_euler_at_h_002(reference: np.ndarray) -> None:
    assert reference[11] > 2.0  # the manoeuvre really turns (> 115 deg in 20 s)
    pos_rk4, psi_rk4 = _errors(_integrate(rk4_step, H), reference)
    pos_eul, psi_eul = _errors(_integrate(euler_step, H), reference)
    # figures quoted in plant/integrator.py's docstring
    assert pos_rk4 < 1e-5 and psi_rk4 < 1e-6
    assert pos_eul > 0.02 and psi_eul > 5e-4
    assert pos_eul > 1e3 * pos_rk4
    assert psi_eul > 1e3 * psi_rk4


def test_rk4_error_shrinks_at_high_order(reference: np.ndarray) -> None:
    # The cross-flow drag |v_r + x r|(v_r + x r) is only once differentiable where a strip's
    # velocity changes sign (it does, in a turn), so RK4 shows about 3rd order here (2^3 = 8).
    e1 = _errors(_integrate(rk4_step, 0.04), reference)[0]
    e2 = _errors(_integrate(rk4_step, 0.02), reference)[0]
    assert 6.0 < e1 / e2 < 25.0


def test_instantaneous_shaft_equals_saturated_command() -> None:
    s = rk4_step(np.zeros(14), np.array([500.0, -500.0]), 0.0, 0.0, H, K, THR)
    assert (s[12], s[13]) == (TP.n_max, TP.n_min)
    s = euler_step(np.zeros(14), np.array([20.0, -30.0]), 0.0, 0.0, H, K, THR)
    assert (s[12], s[13]) == (20.0, -30.0)


def test_shaft_lag_reaches_63_percent_at_the_time_constant() -> None:
    thr = ThrusterParameters(T_n_s=0.1).kernel_constants()
    s = np.zeros(14)
    cmd = np.array([100.0, -80.0])
    for _ in range(5):  # 5 * 0.02 s = T_n
        s = rk4_step(s, cmd, 0.0, 0.0, H, K, thr)
    assert s[12] / 100.0 == pytest.approx(1 - math.exp(-1), rel=1e-3)
    assert s[13] / -80.0 == pytest.approx(1 - math.exp(-1), rel=1e-3)
    # the command beyond the limit is saturated before the lag
    s = np.zeros(14)
    for _ in range(100):
        s = rk4_step(s, np.array([1e3, 0.0]), 0.0, 0.0, H, K, thr)
    assert s[12] == pytest.approx(TP.n_max, rel=1e-6)
    assert s[12] <= TP.n_max


def test_lagged_shaft_gives_less_early_speed_than_instantaneous() -> None:
    thr_lag = ThrusterParameters(T_n_s=0.5).kernel_constants()
    cmd = np.array([TP.n_max, TP.n_max])
    s_fast, s_lag = np.zeros(14), np.zeros(14)
    for _ in range(25):
        s_fast = rk4_step(s_fast, cmd, 0.0, 0.0, H, K, THR)
        s_lag = rk4_step(s_lag, cmd, 0.0, 0.0, H, K, thr_lag)
    assert s_lag[0] < 0.8 * s_fast[0]


def test_out_argument_and_input_not_modified() -> None:
    s = np.zeros(14)
    s[0] = 1.0
    s_copy = s.copy()
    out = np.empty(14)
    res = rk4_step(s, N_CMD, V_C, BETA_C, H, K, THR, out)
    assert res is out
    np.testing.assert_array_equal(s, s_copy)
    np.testing.assert_array_equal(out, rk4_step(s, N_CMD, V_C, BETA_C, H, K, THR))
    # in place
    rk4_step(s, N_CMD, V_C, BETA_C, H, K, THR, s)
    np.testing.assert_array_equal(s, out)


def test_plant_derivative_uses_thrust_of_the_state_shaft_speed_when_lagged() -> None:
    thr = ThrusterParameters(T_n_s=0.2).kernel_constants()
    s = np.zeros(14)
    s[12:14] = (50.0, 50.0)
    d, d_stopped = np.empty(14), np.empty(14)
    plant_derivative_into(s, 0.0, 0.0, 0.0, 0.0, K, thr, d)
    plant_derivative_into(np.zeros(14), 0.0, 0.0, 0.0, 0.0, K, thr, d_stopped)
    # thrust from n = 50 rad/s (2 x 27.7 N), not from the zero command
    thrust = 2 * thrust_N(50.0, TP.k_pos, TP.k_neg)
    m_inv = OtterModel.from_parameters().M_inv
    assert d[0] - d_stopped[0] == pytest.approx(m_inv[0, 0] * thrust, rel=1e-12)
    assert d[12] == pytest.approx(-250.0)


def test_allocation_free_step_equals_rk4_step_also_in_place() -> None:
    for thr in (THR, ThrusterParameters(T_n_s=0.1).kernel_constants()):
        s = np.array([1.2, 0.1, 0.01, 0.02, -0.01, 0.15, 5.0, -3.0, 0.05, 0.03, -0.02, 2.0, 40, 30])
        expected = rk4_step(s, np.array([150.0, -20.0]), V_C, BETA_C, H, K, thr)
        work, out = np.full(RK4_WORK, np.nan), np.empty(14)
        rk4_step_into(s, 150.0, -20.0, V_C, BETA_C, H, K, thr, work, out)
        np.testing.assert_array_equal(out, expected)
        rk4_step_into(s, 150.0, -20.0, V_C, BETA_C, H, K, thr, work, s)  # s is also out
        np.testing.assert_array_equal(s, expected)
    assert expected[12] == pytest.approx(40.0 + (TP.n_max - 40.0) * (1 - math.exp(-0.2)), rel=0.01)
