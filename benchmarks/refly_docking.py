"""Fly again, on today's code, the runs of a stored study that docked with difficulty, and
compare their docking with what the study recorded.

A change to the docking manoeuvre (or to the avoidance before the berth) is judged first on the
runs that needed it: those of an earlier study that took more than one attempt or did not dock.
Each is the same draw (``gcs.montecarlo.runner.run_one`` of the stored study definition) flown
in-process through the real autopilot; the script prints, stored beside flown: runs docked,
attempts, mean mission time, the docking position error (median / 95th percentile / max), and
the abort reasons of the flown runs. Add ``--ordinary N`` to fly as well the stored runs of the
N run indices from ``--from`` on (every controller), a sample of ordinary draws, since a change
that helps the hard runs must not cost the easy ones their accuracy.

Run: .venv/bin/python benchmarks/refly_docking.py results.sqlite [--min-attempts 2]
     [--ordinary 60 --from 3000]
"""

from __future__ import annotations

import argparse
import collections
import re
import statistics
import time

import numpy as np

from autopilot.vehicle.vehicle import Vehicle
from gcs.montecarlo.database import ResultsDatabase
from gcs.montecarlo.runner import run_one


def _figures(rows: list[dict]) -> str:
    errors = [r["dock_position_error_m"] for r in rows if r["dock_position_error_m"] is not None]
    p50, p95, worst = np.percentile(errors, [50, 95, 100]) if errors else (np.nan,) * 3
    docked = sum(int(r["docked"] or 0) for r in rows)
    attempts = sum(int(r["dock_attempts"] or 0) for r in rows)
    duration = statistics.mean(float(r["duration_s"]) for r in rows)
    return (
        f"docked {docked}/{len(rows)}, attempts {attempts}, mean time {duration:.1f} s, "
        f"position error {p50:.4f} / {p95:.4f} / {worst:.4f} m"
    )


def _fly(study, stored: list[dict]) -> tuple[list[dict], collections.Counter]:
    """The stored rows' runs flown again; the abort reasons said (numbers left out)."""
    aborts: collections.Counter = collections.Counter()
    said = Vehicle._say

    def count_aborts(vehicle, text, *args, **kwargs):
        if text.startswith("Dock abort: "):
            reason = text[len("Dock abort: ") :].split(" (")[0]
            aborts[re.sub(r"\s*[0-9.]+\s*(m|s|deg)\b", "", reason).strip()] += 1
        return said(vehicle, text, *args, **kwargs)

    Vehicle._say = count_aborts
    try:
        flown = [
            run_one(study, int(r["mission_index"]), int(r["run_index"]), str(r["controller"]))
            for r in stored
        ]
    finally:
        Vehicle._say = said
    return flown, aborts


def _compare(label: str, study, stored: list[dict]) -> None:
    if not stored:
        print(f"{label}: no runs")
        return
    t0 = time.perf_counter()
    flown, aborts = _fly(study, stored)
    failed = [f"{r['controller']}:{r['run_index']}" for r in flown if not r["docked"]]
    collided = [f"{r['controller']}:{r['run_index']}" for r in flown if r["collisions"]]
    print(f"{label}: {len(stored)} runs ({time.perf_counter() - t0:.0f} s)")
    print(f"  stored: {_figures(stored)}")
    print(f"  flown:  {_figures(flown)}")
    print(f"  flown, not docked: {failed or 'none'}; collided: {collided or 'none'}")
    print(f"  flown, aborts: {dict(aborts.most_common()) or 'none'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("db", help="a study's results database")
    parser.add_argument("--min-attempts", type=int, default=2, help="hard: this many or more")
    parser.add_argument("--ordinary", type=int, default=0, help="ordinary run indices to fly")
    parser.add_argument("--from", dest="first", type=int, default=0, help="first of them")
    args = parser.parse_args()
    with ResultsDatabase(args.db, create=False) as db:
        study = db.study()
        rows = db.rows()
    hard = [
        r
        for r in rows
        if r["docked"] is not None
        and (not r["docked"] or int(r["dock_attempts"] or 0) >= args.min_attempts)
    ]
    hard.sort(key=lambda r: (r["run_index"], r["controller"]))
    _compare(f"hard (>= {args.min_attempts} attempts or not docked)", study, hard)
    if args.ordinary:
        wanted = range(args.first, args.first + args.ordinary)
        ordinary = [r for r in rows if r["run_index"] in wanted and r["docked"] is not None]
        if not ordinary:
            parser.error(f"--from {args.first}: the database holds none of those runs")
        ordinary.sort(key=lambda r: (r["run_index"], r["controller"]))
        _compare(f"ordinary (runs {args.first}-{wanted[-1]})", study, ordinary)


if __name__ == "__main__":
    main()
