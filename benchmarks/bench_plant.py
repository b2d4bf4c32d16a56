"""Plant core speed: microseconds per PlantSim.step from Python, sensors included.

Run: .venv/bin/python benchmarks/bench_plant.py [--steps N]
Prints us/step for noise on and off, with a fixed current (in open water: the current is not
stepped) and with the Gauss-Markov current of thesis Case 1, and the cost of the parts.
"""

from __future__ import annotations

import argparse
import dataclasses
import timeit
from pathlib import Path

import numpy as np

from plant.integrator import rk4_step
from plant.scenario import load_scenario
from plant.sim import PlantSim

MISSIONS = Path(__file__).resolve().parents[1] / "missions"


def _per_step_us(sim: PlantSim, steps: int) -> float:
    sim.reset()
    for _ in range(200):  # warm up (JIT, caches)
        sim.step(50.0, 40.0)
    best = min(timeit.repeat(lambda: sim.step(50.0, 40.0), number=steps, repeat=5))
    return best / steps * 1e6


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
    s, s2, n = sim.state, np.zeros(14), np.array([50.0, 40.0])
    K, thr = sim._K, sim._thr
    current = sim._current
    gnss = sim._gnss
    parts = {
        "rk4_step alone": lambda: rk4_step(s, n, 0.1, 0.2, 0.02, K, thr, s2),
        "GaussMarkovCurrent.step": lambda: current.step(0.02, 50.0),
        "Gnss.sample (every 5th step)": lambda: gnss.sample(0, s),
    }
    print("parts:")
    for label, fn in parts.items():
        best = min(timeit.repeat(fn, number=args.steps, repeat=5)) / args.steps * 1e6
        print(f"  {label:50s} {best:6.2f} us/call")


if __name__ == "__main__":
    main()
