"""Wall time of one A* replan over a 200 m x 100 m area at 0.5 m cells (400 x 200 cells).

Each case is what a replan does on that area (``autopilot.avoidance.replanner.route_in_area``):
the occupancy grid from the inflated obstacles, weighted A* (w = OA_ASTAR_W, default 2) from
one short side of the area to the other, and the pruning into waypoints. The obstacles are
drawn from a seeded generator: 3 to 12 circles of radius 2 to 3 m (the thesis' Table 4.6
range) along and around the straight line between start and goal, and in a third of the cases
an exclusion polygon across it; the area itself is the fence's inclusion boundary. Cases with
no path are timed too (A* then searches the whole reachable area). Figures are wall time of
the calls after one warm-up; the issue's target is p99 <= 20 ms.

Run: .venv/bin/python benchmarks/bench_replan.py [--cases 500] [--weight 2] [--seed 1]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from autopilot.avoidance.clearance import PackedObstacles
from autopilot.avoidance.obstacle_avoidance import warm_up
from autopilot.avoidance.replanner import NoPath, ReplanParameters, route_in_area

LENGTH_M, WIDTH_M = 200.0, 100.0
TARGET_P99_MS = 20.0


def _case(rng: np.random.Generator) -> tuple[PackedObstacles, tuple, tuple]:
    k = int(rng.integers(3, 13))
    circles = np.column_stack(
        (
            rng.uniform(20.0, LENGTH_M - 20.0, k),
            WIDTH_M / 2 + rng.normal(0.0, 6.0, k),
            rng.uniform(2.0, 3.0, k),
        )
    )
    exclusion = []
    if rng.random() < 1.0 / 3.0:
        n = rng.uniform(60.0, 140.0)
        half = rng.uniform(5.0, 30.0)
        e = WIDTH_M / 2 + rng.uniform(-10.0, 10.0)
        exclusion.append(
            np.array([[n, e - half], [n, e + half], [n + 4.0, e + half], [n + 4.0, e - half]])
        )
    boundary = np.array([[0.0, 0.0], [0.0, WIDTH_M], [LENGTH_M, WIDTH_M], [LENGTH_M, 0.0]])
    packed = PackedObstacles.build(circles, exclusion, (boundary,))
    return packed, (5.0, WIDTH_M / 2), (LENGTH_M - 5.0, WIDTH_M / 2)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=500)
    parser.add_argument("--weight", type=float, default=2.0)
    parser.add_argument("--cell", type=float, default=0.5)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    warm_up()
    params = ReplanParameters(weight=args.weight, cell_m=args.cell)
    rng = np.random.default_rng(args.seed)
    lo, hi = np.array([0.0, 0.0]), np.array([LENGTH_M, WIDTH_M])
    times, waypoints, no_path = [], [], 0
    for _ in range(args.cases):
        packed, start, goal = _case(rng)
        t0 = time.perf_counter()
        route = route_in_area(
            packed, lo, hi, boat_ne=start, goal_ne=goal, params=params, floor_m=params.spacing_m
        )
        times.append(1e3 * (time.perf_counter() - t0))
        if isinstance(route, NoPath):
            no_path += 1
        else:
            waypoints.append(len(route) - 1)
    t = np.array(times)
    rows, cols = round(LENGTH_M / args.cell), round(WIDTH_M / args.cell)
    print(
        f"replan over {LENGTH_M:g} m x {WIDTH_M:g} m at {args.cell:g} m ({rows} x {cols} cells),"
        f" weight {args.weight:g}, {args.cases} cases ({no_path} without a path)"
    )
    print(
        f"  median {np.median(t):.2f} ms   p99 {np.percentile(t, 99):.2f} ms   max {t.max():.2f} ms"
        f"   (target p99 <= {TARGET_P99_MS:g} ms)"
    )
    if waypoints:
        print(f"  waypoints per route: median {np.median(waypoints):.0f}, max {max(waypoints)}")


if __name__ == "__main__":
    main()
