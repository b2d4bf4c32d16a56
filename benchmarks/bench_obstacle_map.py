"""The autopilot's radar side: microseconds per scan into the obstacle map.

Run: .venv/bin/python benchmarks/bench_obstacle_map.py [--repeat 5]

A boat passes at 1 m/s, 1.9 m off the obstacles' edges, scanning at 5 Hz with the plant's
radar (``plant.radar.Radar``, its default 0.1 m range noise, seed 0) from 15 m before the
first obstacle to 15 m past the last. Each pass is scanned once beforehand; the timed loop
is ``ObstacleMap.add_scan`` on a fresh map, the whole pass, as the node calls it. Prints
the mean and the worst scan per geometry:

- open water (the scan that sees nothing);
- one obstacle, and two with a gap between them (every run of returns fits one circle);
- two touching obstacles side by side and three in a row (the wide runs that one circle
  does not fit, where the detection tries the cuts into two circles: their cost is what
  they take beyond the two apart);

and the cost per 50 Hz step (a scan every 10th step).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from autopilot.avoidance.obstacle_map import ObstacleMap
from plant.radar import Radar, RadarParameters

GEOMETRIES = {
    "open water": [],
    "one obstacle": [(30.0, 4.5, 2.5)],
    "two apart, side by side": [(20.0, 4.5, 2.6), (32.0, 4.5, 2.55)],
    "two touching, side by side": [(20.0, 4.5, 2.6), (25.2, 4.5, 2.55)],
    "three in a row": [(22.4, 4.5, 2.56), (28.2, 4.5, 2.05), (34.5, 4.5, 2.65)],
}
SCAN_PERIOD_S = 0.2
SPEED_MPS = 1.0
STEPS_PER_SCAN = 10


def _pass(circles: list[tuple[float, float, float]]) -> list[tuple[float, float, np.ndarray]]:
    """(t_s, north_m, distances_m) of every scan of the pass, heading north along east 0."""
    params = RadarParameters()
    radar = Radar(params, np.random.default_rng(0))
    centres = np.array([c[:2] for c in circles], dtype=np.float64).reshape(-1, 2)
    radii = np.array([c[2] for c in circles], dtype=np.float64)
    first = min((c[0] for c in circles), default=30.0)
    last = max((c[0] for c in circles), default=30.0)
    scans = []
    north, t = first - 15.0, 0.0
    while north <= last + 15.0:
        scan = radar.scan(round(t * 1e6), north, 0.0, 0.0, centres, radii)
        scans.append((t, north, np.array(scan.distances_cm, dtype=np.float64) * 0.01))
        north += SPEED_MPS * SCAN_PERIOD_S
        t += SCAN_PERIOD_S
    return scans


def _timed(scans, max_m: float, min_m: float) -> tuple[float, float]:
    """(mean, worst) wall time of ``add_scan`` over the pass on a fresh map [us]."""
    m = ObstacleMap()
    increment = math.radians(5.0)
    times = []
    clock = time.perf_counter
    for t, north, distances in scans:
        t0 = clock()
        m.add_scan(t, north, 0.0, 0.0, distances, increment, 0.0, max_m, min_m)
        times.append(clock() - t0)
    return float(np.mean(times)) * 1e6, float(np.max(times)) * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="passes per geometry (best kept)")
    args = parser.parse_args()
    params = RadarParameters()
    max_m, min_m = params.max_distance_cm * 0.01, params.min_distance_cm * 0.01
    _timed(_pass(GEOMETRIES["three in a row"]), max_m, min_m)  # load the kernels
    print(f"{'geometry':28s} {'scans':>5s} {'mean':>9s} {'worst':>9s} {'per step':>9s}")
    for name, circles in GEOMETRIES.items():
        scans = _pass(circles)
        runs = [_timed(scans, max_m, min_m) for _ in range(args.repeat)]
        mean = min(r[0] for r in runs)
        worst = min(r[1] for r in runs)
        print(
            f"{name:28s} {len(scans):5d} {mean:7.1f} us {worst:7.1f} us "
            f"{mean / STEPS_PER_SCAN:6.2f} us"
        )


if __name__ == "__main__":
    main()
