"""One-step integration of the Otter plant: hull (12 states) + two propeller shafts (thesis 4.4).

Combined state s = [u v w p q r x y z phi theta psi n1 n2] (14,), inputs held over the step
(zero-order hold, as the lockstep HIL link delivers them): commanded shaft speeds n_cmd (2,)
[rad/s], current speed V_c [m/s] and direction beta_c [rad].

Why RK4 and not the thesis' forward Euler (4.6): the Otter's heave, roll and pitch modes are
lightly damped oscillators (omega = 8.3 / 7.9 / 8.3 rad/s, relative damping 0.3 / 0.2 / 0.4).
Forward Euler's amplification |1 + h lambda| on them is 0.981 per step in roll at h = 0.02 s
against the exact exp(-zeta omega h) = 0.969: it removes about 40 % of the roll damping, and it
is only first order everywhere else. Measured on a 20 s differential-thrust turn from rest
with a 0.3 m/s current (tests/plant/test_integrator.py; reference: scipy DOP853 at rtol 1e-10,
the boat turns 8 rad), errors after 20 s at h = 0.02 s:

    position   Euler 4.5e-2 m       RK4 1.9e-7 m
    heading    Euler 1.4e-3 rad     RK4 4.7e-8 rad
    surge      Euler 1.1e-3 m/s     RK4 5e-9 m/s

RK4 is five orders of magnitude more accurate (about third order here, because the cross-flow
drag |v|v is only once differentiable). It costs four derivative evaluations instead of one,
which numba's call overhead mostly hides when stepping from Python
(``benchmarks/bench_dynamics.py`` measures both schemes).
:func:`rk4_step_into` is the same scheme without allocations (scratch passed in), for the fused
one-call plant step of :mod:`plant.sim`.

Shaft dynamics: with T_n = 0 (the thesis) the shaft speed is the saturated command and s[12:14]
is simply set to it; with T_n > 0 the lag n_dot = (sat(n_cmd) - n) / T_n is integrated with the
same scheme. The thrust always comes from the saturated applied shaft speed (3.24)-(3.30).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from plant.otter import otter_derivative_into
from plant.thrusters import (
    THR_K_NEG,
    THR_K_POS,
    THR_N_MAX,
    THR_N_MIN,
    THR_T_N,
    saturate_shaft_speed,
    thrust_N,
)

__all__ = [
    "N_STATE",
    "RK4_WORK",
    "euler_step",
    "plant_derivative_into",
    "rk4_step",
    "rk4_step_into",
]

N_STATE = 14  # 12 hull states + 2 shaft speeds
RK4_WORK = 5 * N_STATE  # scratch of rk4_step_into: k1..k4 and the stage state


@njit(cache=True)
def plant_derivative_into(
    s: np.ndarray,
    n1_cmd: float,
    n2_cmd: float,
    V_c: float,
    beta_c: float,
    K: np.ndarray,
    thr: np.ndarray,
    out: np.ndarray,
) -> None:
    """Derivative of the combined 14-state plant into ``out`` (allocation-free).

    Parameters
    ----------
    s : (14,) float64 array
        Combined state; s[12:14] shaft speeds [rad/s].
    n1_cmd, n2_cmd : float
        Saturated commanded shaft speeds, left/right [rad/s].
    V_c, beta_c : float
        Current speed [m/s] and NED direction it flows toward [rad].
    K, thr : float64 arrays
        ``OtterModel.kernel_constants()`` and ``ThrusterParameters.kernel_constants()``.
    out : (14,) float64 array
        Receives ds/dt. out[12:14] = 0 for an instantaneous shaft (T_n = 0).
    """
    n_min = thr[THR_N_MIN]
    n_max = thr[THR_N_MAX]
    T_n = thr[THR_T_N]
    if T_n > 0.0:
        n1 = saturate_shaft_speed(s[12], n_min, n_max)
        n2 = saturate_shaft_speed(s[13], n_min, n_max)
        out[12] = (n1_cmd - s[12]) / T_n
        out[13] = (n2_cmd - s[13]) / T_n
    else:
        n1 = n1_cmd
        n2 = n2_cmd
        out[12] = 0.0
        out[13] = 0.0
    T1 = thrust_N(n1, thr[THR_K_POS], thr[THR_K_NEG])
    T2 = thrust_N(n2, thr[THR_K_POS], thr[THR_K_NEG])
    otter_derivative_into(s, T1, T2, V_c, beta_c, K, out)


@njit(cache=True)
def rk4_step(
    s: np.ndarray,
    n_cmd: np.ndarray,
    V_c: float,
    beta_c: float,
    h: float,
    K: np.ndarray,
    thr: np.ndarray,
    out=None,
) -> np.ndarray:
    """Advance the plant state by h with the classical 4th-order Runge-Kutta scheme.

    Parameters
    ----------
    s : (14,) float64 array
        [u v w p q r] body FRD [m/s, rad/s], [x y z] NED [m], [phi theta psi] [rad],
        [n1 n2] shaft speeds [rad/s]. Not modified (unless it is also ``out``).
    n_cmd : (2,) float64 array
        Commanded shaft speeds [left, right] [rad/s]; saturated to [n_min, n_max] here.
    V_c : float
        Current speed [m/s], held over the step.
    beta_c : float
        Direction the current flows toward, NED [rad], held over the step.
    h : float
        Step [s], > 0.
    K : float64 array
        ``OtterModel.kernel_constants()``.
    thr : float64 array
        ``ThrusterParameters.kernel_constants()``.
    out : (14,) float64 array, optional
        Where to write the result (may be ``s`` itself); a new array if omitted.

    Returns
    -------
    (14,) float64 array
        s(t + h); psi is not wrapped (wrap at the sensor edge).
    """
    res = np.empty(N_STATE) if out is None else out
    rk4_step_into(s, n_cmd[0], n_cmd[1], V_c, beta_c, h, K, thr, np.empty(RK4_WORK), res)
    return res


@njit(cache=True)
def rk4_step_into(
    s: np.ndarray,
    n1_cmd: float,
    n2_cmd: float,
    V_c: float,
    beta_c: float,
    h: float,
    K: np.ndarray,
    thr: np.ndarray,
    work: np.ndarray,
    out: np.ndarray,
) -> None:
    """:func:`rk4_step` without allocations, for the fused plant kernel of :mod:`plant.sim`.

    Parameters
    ----------
    s, V_c, beta_c, h, K, thr :
        As in :func:`rk4_step`.
    n1_cmd, n2_cmd : float
        Commanded shaft speeds, left/right [rad/s]; saturated to [n_min, n_max] here.
    work : (RK4_WORK,) float64 array
        Scratch space, overwritten.
    out : (14,) float64 array
        Receives s(t + h); may be ``s`` itself (each s[i] is read before out[i] is written).
    """
    n_min = thr[THR_N_MIN]
    n_max = thr[THR_N_MAX]
    n1c = saturate_shaft_speed(n1_cmd, n_min, n_max)
    n2c = saturate_shaft_speed(n2_cmd, n_min, n_max)
    k1 = work[0:N_STATE]
    k2 = work[N_STATE : 2 * N_STATE]
    k3 = work[2 * N_STATE : 3 * N_STATE]
    k4 = work[3 * N_STATE : 4 * N_STATE]
    tmp = work[4 * N_STATE : 5 * N_STATE]

    plant_derivative_into(s, n1c, n2c, V_c, beta_c, K, thr, k1)
    for i in range(N_STATE):
        tmp[i] = s[i] + 0.5 * h * k1[i]
    plant_derivative_into(tmp, n1c, n2c, V_c, beta_c, K, thr, k2)
    for i in range(N_STATE):
        tmp[i] = s[i] + 0.5 * h * k2[i]
    plant_derivative_into(tmp, n1c, n2c, V_c, beta_c, K, thr, k3)
    for i in range(N_STATE):
        tmp[i] = s[i] + h * k3[i]
    plant_derivative_into(tmp, n1c, n2c, V_c, beta_c, K, thr, k4)

    for i in range(N_STATE):
        out[i] = s[i] + (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    if thr[THR_T_N] <= 0.0:
        out[12] = n1c
        out[13] = n2c


@njit(cache=True)
def euler_step(
    s: np.ndarray,
    n_cmd: np.ndarray,
    V_c: float,
    beta_c: float,
    h: float,
    K: np.ndarray,
    thr: np.ndarray,
    out=None,
) -> np.ndarray:
    """Forward Euler step s + h f(s) (4.6), the thesis' scheme, kept for comparison.

    Same arguments and return as :func:`rk4_step`.
    """
    n_min = thr[THR_N_MIN]
    n_max = thr[THR_N_MAX]
    n1c = saturate_shaft_speed(n_cmd[0], n_min, n_max)
    n2c = saturate_shaft_speed(n_cmd[1], n_min, n_max)
    k1 = np.empty(N_STATE)
    plant_derivative_into(s, n1c, n2c, V_c, beta_c, K, thr, k1)
    res = np.empty(N_STATE) if out is None else out
    for i in range(N_STATE):
        res[i] = s[i] + h * k1[i]
    if thr[THR_T_N] <= 0.0:
        res[12] = n1c
        res[13] = n2c
    return res
