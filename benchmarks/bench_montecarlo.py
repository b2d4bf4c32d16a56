"""Monte-Carlo throughput on the thesis mission (thesis 5.3): runs/s, real-time factor per
core, speed-up of 2 workers over 1, and memory of a worker over many runs.

    .venv/bin/python benchmarks/bench_montecarlo.py [--runs 4] [--memory-runs 30]

Each pool measurement flies ``--runs`` runs x 3 controllers of missions/thesis.waypoints in
the thesis world (missions/thesis_case1.toml, random current and obstacles per run) through
``gcs.montecarlo.runner.run_study`` into a fresh database, pool start-up included. The target
is >= 1000x real time per core (3 x 10,000 runs of 250 s in 1 h on 2 cores) and a
2-worker speed-up >= 1.9.

The memory measurement calls ``run_one`` (what a worker executes per task) ``--memory-runs``
times in this process and prints the resident set size after each tenth run: a flat RSS means
a worker can fly any number of runs.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from gcs.montecarlo.cli import DEFAULT_SCENARIO, build_study
from gcs.montecarlo.database import ResultsDatabase
from gcs.montecarlo.runner import run_one, run_study
from gcs.montecarlo.study import StudyDistributions

ROOT = Path(__file__).resolve().parents[1]
THESIS_MISSION = ROOT / "missions" / "thesis.waypoints"


def _rss_mib() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError("VmRSS not found in /proc/self/status")


def _study(runs: int, seed: int):
    return build_study(
        [THESIS_MISSION],
        [DEFAULT_SCENARIO],
        controllers=("pid", "pidsmc", "stc"),
        seed=seed,
        runs=runs,
        distributions=StudyDistributions(),
        timeout_s=300.0,
    )


def bench_pool(runs: int, workers: int, seed: int) -> dict[str, float]:
    """Fly the study on ``workers`` local workers; runs/s and real-time factors."""
    study = _study(runs, seed)
    with tempfile.TemporaryDirectory() as tmp:
        db = Path(tmp) / "bench.sqlite"
        t0 = time.perf_counter()
        run_study(study, db, workers=workers)
        wall = time.perf_counter() - t0
        with ResultsDatabase(db) as d:
            rows = d.rows()
    simulated = sum(r["duration_s"] or 0.0 for r in rows)
    run_wall = sum(r["wall_s"] or 0.0 for r in rows)
    return {
        "runs": len(rows),
        "wall_s": wall,
        "runs_per_s": len(rows) / wall,
        "simulated_s": simulated,
        "rtf_per_core": simulated / wall / workers,
        "rtf_per_run": simulated / run_wall,
    }


def bench_memory(runs: int, seed: int) -> list[tuple[int, float]]:
    """RSS [MiB] of this process after run k of ``runs`` calls of run_one."""
    study = _study(runs, seed)
    samples = []
    for k in range(runs):
        run_one(study, 0, k, study.controllers[k % len(study.controllers)])
        if k == 0 or (k + 1) % 10 == 0 or k == runs - 1:
            samples.append((k + 1, _rss_mib()))
    return samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=4, help="runs per controller [4]")
    parser.add_argument("--memory-runs", type=int, default=30, help="runs for the RSS [30]")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()

    results = {}
    for workers in (1, 2):
        r = bench_pool(args.runs, workers, args.seed)
        results[workers] = r
        print(
            f"{workers} worker(s): {r['runs']} runs in {r['wall_s']:.1f} s = "
            f"{r['runs_per_s']:.2f} runs/s; {r['simulated_s']:.0f} s simulated; real-time "
            f"factor {r['rtf_per_core']:.0f} per core (wall incl. pool start), "
            f"{r['rtf_per_run']:.0f} within a run"
        )
    speedup = results[1]["wall_s"] / results[2]["wall_s"]
    print(f"speed-up 2 workers / 1 worker: {speedup:.2f} (target >= 1.9)")
    full = 3 * 10_000 * 250.0 / (results[2]["rtf_per_core"] * 2) / 3600.0
    print(
        f"thesis study (3 x 10,000 runs x 250 s) at this rate on 2 cores: {full:.1f} h "
        f"(target <= 1 h, i.e. >= 1000x real time per core)"
    )
    samples = bench_memory(args.memory_runs, args.seed)
    print("worker RSS over runs: " + ", ".join(f"{k}: {m:.1f} MiB" for k, m in samples))
    (k0, m0), (k1, m1) = samples[1] if len(samples) > 1 else samples[0], samples[-1]
    if k1 > k0:
        print(f"RSS growth after run {k0}: {(m1 - m0) / (k1 - k0) * 1024:.0f} KiB/run")


if __name__ == "__main__":
    main()
