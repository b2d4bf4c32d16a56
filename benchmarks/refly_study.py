"""Fly again, on today's code, the runs of a stored study that were hard for the avoidance or the
docking, and compare them with what the study recorded.

A change to the avoidance or the docking is judged first on the runs that needed it, before a
full study confirms it. Each run is the same draw (``gcs.montecarlo.runner.run_one`` of the
stored study definition) flown in-process through the real autopilot. The sets:

- avoidance: the run indices with a run (of any controller) that collided, stopped with
  "No path", or came closer than ``--clearance`` to an obstacle; every controller of those
  indices is flown, since a change to the flight changes the runs of every controller;
- docking: the runs that took ``--docking-attempts`` or more attempts, or did not dock;
- ordinary (``--ordinary N --from K``): every controller of N run indices from K on, a sample
  of easy draws, since a change that helps the hard runs must not cost the easy ones.

For each set it prints, stored beside flown: completed runs, collisions (and which runs), the
minimum clearance (min / p1 / median), replans, runs docked, docking attempts, mean mission
time, the docking position error (median / 95th percentile / max), the runs that failed and
why, and the docking aborts of the flown runs.

Run: .venv/bin/python benchmarks/refly_study.py results.sqlite [--sets avoidance,docking]
     [--clearance 0.5] [--docking-attempts 2] [--ordinary 60 --from 3000]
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


def _name(row: dict) -> str:
    return f"{row['controller']}:{row['run_index']}"


def _figures(rows: list[dict]) -> list[str]:
    """Two lines of figures of ``rows`` (stored or flown)."""
    clearance = [r["min_clearance_m"] for r in rows if r["min_clearance_m"] is not None]
    c_min, c_p1, c_p50 = np.percentile(clearance, [0, 1, 50]) if clearance else (np.nan,) * 3
    collided = [_name(r) for r in rows if r["collisions"]]
    completed = sum(r["status"] == "completed" for r in rows)
    replans = sum(int(r["replans"] or 0) for r in rows)
    errors = [r["dock_position_error_m"] for r in rows if r["dock_position_error_m"] is not None]
    e50, e95, e_max = np.percentile(errors, [50, 95, 100]) if errors else (np.nan,) * 3
    docked = sum(int(r["docked"] or 0) for r in rows)
    attempts = sum(int(r["dock_attempts"] or 0) for r in rows)
    duration = statistics.mean(float(r["duration_s"]) for r in rows)
    return [
        f"completed {completed}/{len(rows)}, collided {len(collided)}"
        + (f" ({', '.join(collided)})" if collided else "")
        + ", "
        f"clearance {c_min:.2f} / {c_p1:.2f} / {c_p50:.2f} m, replans {replans}",
        f"docked {docked}/{len(rows)}, attempts {attempts}, mean time {duration:.1f} s, "
        f"position error {e50:.4f} / {e95:.4f} / {e_max:.4f} m",
    ]


def _fly(study, stored: list[dict]) -> tuple[list[dict], collections.Counter]:
    """The stored rows' runs flown again; the docking aborts said (numbers left out)."""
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
    stored = sorted(stored, key=lambda r: (r["run_index"], r["controller"]))
    t0 = time.perf_counter()
    flown, aborts = _fly(study, stored)
    print(f"{label}: {len(stored)} runs ({time.perf_counter() - t0:.0f} s)")
    for who, rows in (("stored", stored), ("flown ", flown)):
        first, second = _figures(rows)
        print(f"  {who}: {first}\n          {second}")
        failed = [f"{_name(r)} ({r['reason']})" for r in rows if r["status"] != "completed"]
        print(f"          failed: {'; '.join(failed) or 'none'}")
    print(f"  flown, docking aborts: {dict(aborts.most_common()) or 'none'}")


def _hard_for_avoidance(row: dict, clearance_m: float) -> bool:
    return bool(
        row["collisions"]
        or "No path" in str(row["reason"] or "")
        or (row["min_clearance_m"] is not None and row["min_clearance_m"] < clearance_m)
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("db", help="a study's results database")
    parser.add_argument(
        "--sets", default="avoidance,docking", help="hard sets to fly: avoidance, docking"
    )
    parser.add_argument(
        "--clearance", type=float, default=0.5, help="avoidance: closer than this [m]"
    )
    parser.add_argument(
        "--docking-attempts", type=int, default=2, help="docking: this many attempts or more"
    )
    parser.add_argument("--ordinary", type=int, default=0, help="ordinary run indices to fly")
    parser.add_argument("--from", dest="first", type=int, default=0, help="first of them")
    args = parser.parse_args()
    sets = {name.strip() for name in args.sets.split(",") if name.strip()}
    if not sets <= {"avoidance", "docking"}:
        parser.error(f"--sets: expected avoidance and/or docking, got {args.sets!r}")
    with ResultsDatabase(args.db, create=False) as db:
        study = db.study()
        rows = db.rows()
    if "avoidance" in sets:
        indices = {r["run_index"] for r in rows if _hard_for_avoidance(r, args.clearance)}
        hard = [r for r in rows if r["run_index"] in indices]
        label = f"avoidance (collided, no path, or clearance < {args.clearance:g} m)"
        _compare(f"{label}, every controller of {len(indices)} run indices", study, hard)
    if "docking" in sets:
        hard = [
            r
            for r in rows
            if r["docked"] is not None
            and (not r["docked"] or int(r["dock_attempts"] or 0) >= args.docking_attempts)
        ]
        _compare(f"docking (>= {args.docking_attempts} attempts or not docked)", study, hard)
    if args.ordinary:
        wanted = range(args.first, args.first + args.ordinary)
        ordinary = [r for r in rows if r["run_index"] in wanted]
        if not ordinary:
            parser.error(f"--from {args.first}: the database holds none of those runs")
        _compare(f"ordinary (runs {args.first}-{wanted[-1]})", study, ordinary)


if __name__ == "__main__":
    main()
