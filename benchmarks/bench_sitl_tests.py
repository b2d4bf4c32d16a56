"""Wall time of a user's SITL test (gcs.sitl_session / the pytest plugin's ``sitl`` fixture).

The test is the one of the issue and of ``gcs.sitl_session``'s docstring: the thesis mission
in Case 2 (strong current) with the STC, seed 3, waiting for item 3 and for the mission to
complete (docked on the berth).
Prints:

1. the test in a warm process (imports done, numba cache loaded), internal and UDP plant;
2. the first test of a process (what a one-test pytest run pays: imports, first run);
3. 20 such tests (seeds 0..19) under ``pytest -n 2``, whole command, per plant
   (``--sitl-plant``; over UDP the two workers' SITLs run at once, each pair on its own CPU:
   :mod:`gcs.lockstep_cpu`);
4. whether three runs of one seed give the same truth, bit for bit (both plants: over UDP
   the plant holds between the test's calls, so every command lands at a defined step).

Targets (issue): 1.5 s internal and 4 s UDP whole-test, 20 tests under ``pytest -n 2`` in 30 s.

    .venv/bin/python benchmarks/bench_sitl_tests.py [--skip-udp] [--skip-pytest]
"""

from __future__ import annotations

import argparse
import hashlib
import resource
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCENARIO = str(REPO / "missions" / "thesis_case2.toml")
MISSION = str(REPO / "missions" / "thesis.waypoints")

USER_TEST = textwrap.dedent(
    f"""
    import pytest

    @pytest.mark.parametrize("seed", range(20))
    def test_thesis_mission(sitl, seed):
        with sitl({SCENARIO!r}, controller="stc", seed=seed) as boat:
            boat.upload({MISSION!r})
            boat.arm(); boat.set_mode("AUTO")
            boat.wait_reached(3, within_s=90)
            assert boat.truth.max_cross_track(legs=[1, 2]) < 2.0
            boat.wait_mission_complete(within_s=400)
    """
)


def _cpu_s() -> float:
    """CPU time of this process and its ended children (the UDP programs) [s]."""
    me, children = (
        resource.getrusage(resource.RUSAGE_SELF),
        resource.getrusage(resource.RUSAGE_CHILDREN),
    )
    return me.ru_utime + me.ru_stime + children.ru_utime + children.ru_stime


def example_test(plant: str, seed: int = 3) -> tuple[float, str, float, float]:
    """One run of the example; (wall [s], truth digest, max cross-track of legs 1-2 [m],
    CPU [s]: on a loaded machine the wall time is inflated, the CPU time much less)."""
    from gcs.sitl_session import Sitl

    c0 = _cpu_s()
    t0 = time.perf_counter()
    with Sitl(SCENARIO, controller="stc", plant=plant, seed=seed, plots=False) as boat:
        boat.upload(MISSION)
        boat.arm()
        boat.set_mode("AUTO")
        boat.wait_reached(3, within_s=90)
        e_max = boat.truth.max_cross_track(legs=[1, 2])
        boat.wait_mission_complete(within_s=400)
        digest = hashlib.sha256(boat.truth.rows.tobytes()).hexdigest()[:16]
    return time.perf_counter() - t0, digest, e_max, _cpu_s() - c0


def first_test_in_a_process(plant: str) -> float:
    """Wall time of a fresh interpreter that imports the session and runs the test [s]."""
    code = (
        "import sys; sys.path.insert(0, 'benchmarks'); import bench_sitl_tests as b; "
        f"b.example_test({plant!r})"
    )
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True)
    return time.perf_counter() - t0


def twenty_under_xdist(plant: str) -> tuple[float, str]:
    """Wall time of ``pytest -n 2 --sitl-plant PLANT`` on 20 copies of the test [s], and
    pytest's last line."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "test_twenty.py"
        path.write_text(USER_TEST)
        t0 = time.perf_counter()
        done = subprocess.run(
            [
                *(sys.executable, "-m", "pytest", "-q", "-n", "2", "-p", "no:cacheprovider"),
                *("--sitl-plant", plant, str(path)),
            ],
            cwd=tmp,
            capture_output=True,
            text=True,
        )
        wall = time.perf_counter() - t0
    return wall, done.stdout.strip().splitlines()[-1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skip-udp", action="store_true")
    parser.add_argument("--skip-pytest", action="store_true")
    args = parser.parse_args()
    t0 = time.perf_counter()
    import gcs.sitl_session  # noqa: F401

    print(f"import gcs.sitl_session: {time.perf_counter() - t0:.2f} s")
    example_test("internal")  # warm: numba cache, first-use costs
    plants = ["internal"] + ([] if args.skip_udp else ["udp"])
    for plant in plants:
        runs = [example_test(plant) for _ in range(3)]
        walls = sorted(r[0] for r in runs)
        digests = {r[1] for r in runs}
        cpu = sorted(r[3] for r in runs)[1]
        print(
            f"example test, {plant:8s} plant, warm process: median {walls[1]:.2f} s "
            f"(min {walls[0]:.2f}, max {walls[2]:.2f}), CPU {cpu:.2f} s; max |e| legs 1-2 "
            f"{runs[0][2]:.3f} m; same truth in all 3 runs: {len(digests) == 1}"
        )
    for plant in plants:
        wall = first_test_in_a_process(plant)
        print(f"example test, {plant:8s} plant, fresh process: {wall:.2f} s")
    if not args.skip_pytest:
        for plant in plants:
            wall, last = twenty_under_xdist(plant)
            print(f"20 example tests under pytest -n 2, {plant:8s} plant: {wall:.1f} s ({last})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
