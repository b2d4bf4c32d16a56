"""Radar cost: microseconds per scan and what the radar adds to a plant step.

Run: .venv/bin/python benchmarks/bench_radar.py [--steps N]
Prints the cost of one scan (geometry, noise, the 72 distances) with 0, 1, 3 and 10 obstacles
in range, of building its OBSTACLE_DISTANCE message, and the plant's us/step (HIL messages
included, as otter-plant and the Monte-Carlo produce them) with the radar off, on in open
water, and on among three obstacles in range (5 Hz: one scan every 10 steps).
"""

from __future__ import annotations

import argparse
import dataclasses
import timeit

import numpy as np

from plant.hil import sensor_messages
from plant.obstacles import ObstacleWorld
from plant.radar import Radar, RadarParameters, obstacle_distance_message
from plant.scenario import Obstacle, Scenario
from plant.sim import PlantSim

NEAR = tuple(Obstacle(10.0 + 8.0 * k, (-1.0) ** k * 4.0, 2.5) for k in range(10))


def _best_us(fn, number: int) -> float:
    return min(timeit.repeat(fn, number=number, repeat=5)) / number * 1e6


def _step_us(scenario: Scenario, steps: int) -> float:
    sim = PlantSim(scenario)

    def step() -> None:
        out = sim.step_commands(0.3, 0.3)
        sensor_messages(out.imu, out.gnss, radar=out.radar)

    for _ in range(200):
        step()
    return _best_us(step, steps)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000)
    args = parser.parse_args()
    radar = Radar(RadarParameters(), np.random.default_rng(0))
    for n in (0, 1, 3, 10):
        world = ObstacleWorld(NEAR[:n])
        c, r = world.centres(0.0), world.radii
        us = _best_us(lambda c=c, r=r: radar.scan(0, 0.0, 0.0, 0.1, c, r), 2000)
        print(f"scan, {n:2d} obstacles in range: {us:7.1f} us")
    world = ObstacleWorld(NEAR[:3])
    scan = radar.scan(0, 0.0, 0.0, 0.1, world.centres(0.0), world.radii)
    us = _best_us(lambda: obstacle_distance_message(scan), 2000)
    print(f"OBSTACLE_DISTANCE message:      {us:7.1f} us")
    base = Scenario()
    for label, scenario in (
        ("radar off", dataclasses.replace(base, radar=RadarParameters(enabled=False))),
        ("radar on, open water", base),
        ("radar on, 3 obstacles in range", dataclasses.replace(base, obstacles=NEAR[:3])),
    ):
        print(f"plant step + HIL messages, {label:31s} {_step_us(scenario, args.steps):6.2f} us")


if __name__ == "__main__":
    main()
