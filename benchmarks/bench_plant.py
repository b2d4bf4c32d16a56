"""Plant core speed: microseconds per PlantSim.step from Python, sensors included.

Run: .venv/bin/python benchmarks/bench_plant.py [--steps N]
Prints us/step for noise on and off, with a fixed current in open water (default.toml) and with
the Gauss-Markov current and shore decay of thesis Case 1, then where the time of one step goes:
the fused kernel alone in a numba loop (pure compute, no dispatch), the same kernel called from
Python, the bulk creation of the readings of an output block, and the yardsticks of this
machine (a Python call, a numba call, a numpy view).
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import time
import timeit
from pathlib import Path

import numpy as np
from numba import njit

from plant.scenario import load_scenario
from plant.sim import BLOCK_STEPS, PlantSim, _plant_step, _plant_step_native

MISSIONS = Path(__file__).resolve().parents[1] / "missions"


def _per_step_us(sim: PlantSim, steps: int) -> float:
    sim.reset()
    for _ in range(200):  # warm up (JIT, caches)
        sim.step(50.0, 40.0)
    best = min(timeit.repeat(lambda: sim.step(50.0, 40.0), number=steps, repeat=5))
    return best / steps * 1e6


@njit(cache=True)
def _kernel_loop(work, consts, noise, block, k0, n_steps):
    """The same steps as PlantSim.step, written as a numba loop (readings left in the block)."""
    code = 0
    for k in range(k0, k0 + n_steps):
        code |= _plant_step(work, consts, noise, block, k, k % block.shape[0], 50.0, 40.0, False)
    return code


def _parts(sim: PlantSim, steps: int) -> dict[str, float]:
    """us per step of the pieces of PlantSim.step (on copies of its arrays)."""
    work, noise, block = sim._work.copy(), sim._noise.copy(), sim._block.copy()
    consts = sim._consts
    _kernel_loop(work, consts, noise, block, 1, 10)
    loop_s = min(
        timeit.repeat(
            lambda: _kernel_loop(work, consts, noise, block, 1, steps), number=1, repeat=5
        )
    )
    counter = iter(range(1, 10**9))

    def call_native() -> int:
        k = next(counter)
        return _plant_step_native(work, consts, noise, block, k, k % BLOCK_STEPS, 50.0, 40.0, False)

    def call_dispatcher() -> int:
        k = next(counter)
        return _plant_step(work, consts, noise, block, k, k % BLOCK_STEPS, 50.0, 40.0, False)

    def per_call(fn) -> float:
        return min(timeit.repeat(fn, number=steps, repeat=5)) / steps * 1e6

    # readings of one block: creation, then freeing (gc off so that only these are timed)
    n_blocks = max(steps // BLOCK_STEPS, 20)
    kept = []
    gc.disable()
    t0 = time.perf_counter()
    for _ in range(n_blocks):
        sim._new_block(0)
        kept.append((sim._imu_pool, sim._gnss_floats, sim._gnss_vel))
    t1 = time.perf_counter()
    kept.clear()
    t2 = time.perf_counter()
    gc.enable()
    sim.reset()
    per_block_step = 1e6 / (n_blocks * BLOCK_STEPS)
    a = np.zeros(9)

    def noop() -> None:
        return None

    return {
        "fused kernel in a numba loop (pure compute)": loop_s / steps * 1e6,
        "fused kernel from Python, native entry (as used)": per_call(call_native),
        "fused kernel from Python, through the dispatcher": per_call(call_dispatcher),
        "readings of a block, created (per step)": (t1 - t0) * per_block_step,
        "readings of a block, freed (per step)": (t2 - t1) * per_block_step,
        "yardstick: empty Python function call": per_call(noop),
        "yardstick: numpy view a[0:3]": per_call(lambda: a[0:3]),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000)
    args = parser.parse_args()
    scenarios = {
        "calm water (default.toml)": load_scenario(MISSIONS / "default.toml"),
        "Gauss-Markov current + shore (thesis_case1.toml)": load_scenario(
            MISSIONS / "thesis_case1.toml"
        ),
    }
    print(f"PlantSim.step, best of 5 x {args.steps} steps, h = 0.02 s, IMU 50 Hz, GNSS 10 Hz")
    for label, sc in scenarios.items():
        for noise in (True, False):
            sc_n = dataclasses.replace(
                sc,
                imu=dataclasses.replace(sc.imu, noise=noise),
                gnss=dataclasses.replace(sc.gnss, noise=noise),
            )
            us = _per_step_us(PlantSim(sc_n), args.steps)
            print(f"  {label:50s} noise {'on ' if noise else 'off'}: {us:6.2f} us/step")

    sim = PlantSim(scenarios["Gauss-Markov current + shore (thesis_case1.toml)"])
    print("where the time goes (thesis_case1, noise on):")
    for label, us in _parts(sim, args.steps).items():
        print(f"  {label:50s} {us:6.2f} us/step")


if __name__ == "__main__":
    main()
