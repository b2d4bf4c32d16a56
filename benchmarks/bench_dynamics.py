"""Cost of the Otter dynamics kernels called from Python (prints microseconds per call).

Run: .venv/bin/python benchmarks/bench_dynamics.py

For scale: Fossen's Python Vehicle Simulator (``vehicles/otter.py``, plain numpy) needs about
60 us per Otter dynamics call; the plant's whole step (physics + sensors) has a 5 us budget.
A numpy yardstick (np.add on two 14-element arrays) is printed so that figures from machines of
different speed can be compared.
"""

from __future__ import annotations

import timeit

import numpy as np
from numba import njit

from plant.integrator import euler_step, rk4_step
from plant.otter import OtterModel, otter_derivative, otter_derivative_into
from plant.thrusters import ThrusterParameters


@njit(cache=True)
def _rk4_loop(s, n_cmd, K, thr, n_steps):
    out = s.copy()
    for _ in range(n_steps):
        rk4_step(out, n_cmd, 0.3, 1.0, 0.02, K, thr, out)
    return out


def _per_call_us(stmt, number: int, repeat: int = 5) -> float:
    return min(timeit.repeat(stmt, number=number, repeat=repeat)) / number * 1e6


def main() -> None:
    K = OtterModel.from_parameters().kernel_constants()
    thr = ThrusterParameters().kernel_constants()
    thr_lag = ThrusterParameters(T_n_s=0.1).kernel_constants()
    s = np.zeros(14)
    s[0:6] = (1.5, 0.1, 0.0, 0.01, 0.02, 0.1)
    n_cmd = np.array([80.0, 60.0])
    thrust = np.array([70.0, 40.0])
    xdot = np.empty(12)
    out = np.empty(14)
    # compile / load from cache before timing
    rk4_step(s, n_cmd, 0.3, 1.0, 0.02, K, thr)
    rk4_step(s, n_cmd, 0.3, 1.0, 0.02, K, thr, out)
    rk4_step(s, n_cmd, 0.3, 1.0, 0.02, K, thr_lag)
    euler_step(s, n_cmd, 0.3, 1.0, 0.02, K, thr)
    otter_derivative(s, thrust, 0.3, 1.0, K)
    otter_derivative_into(s, 70.0, 40.0, 0.3, 1.0, K, xdot)
    _rk4_loop(s, n_cmd, K, thr, 10)

    n = 100_000
    rows = [
        ("rk4_step (new array)", lambda: rk4_step(s, n_cmd, 0.3, 1.0, 0.02, K, thr)),
        ("rk4_step (out=)", lambda: rk4_step(s, n_cmd, 0.3, 1.0, 0.02, K, thr, out)),
        ("rk4_step T_n = 0.1 s", lambda: rk4_step(s, n_cmd, 0.3, 1.0, 0.02, K, thr_lag)),
        ("euler_step (new array)", lambda: euler_step(s, n_cmd, 0.3, 1.0, 0.02, K, thr)),
        ("otter_derivative (new array)", lambda: otter_derivative(s, thrust, 0.3, 1.0, K)),
        (
            "otter_derivative_into",
            lambda: otter_derivative_into(s, 70.0, 40.0, 0.3, 1.0, K, xdot),
        ),
    ]
    print(f"{'call from Python':32s} {'us/call':>8s}")
    for name, fn in rows:
        print(f"{name:32s} {_per_call_us(fn, n):8.2f}")
    loop_us = _per_call_us(lambda: _rk4_loop(s, n_cmd, K, thr, 10_000), 1) / 10_000
    print(f"{'rk4_step inside a numba loop':32s} {loop_us:8.2f}  (no dispatch: pure compute)")
    a = np.zeros(14)
    print(f"{'yardstick: np.add(14, 14)':32s} {_per_call_us(lambda: np.add(a, a), n):8.2f}")
    print("For scale: Fossen's Python Vehicle Simulator needs ~60 us per Otter dynamics call.")


if __name__ == "__main__":
    main()
