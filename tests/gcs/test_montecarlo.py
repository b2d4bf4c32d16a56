"""Monte-Carlo study: draws, database, executors, resume, errors, report (thesis 5.3)."""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import itertools
import json
import math
import os
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from gcs.montecarlo.cli import DEFAULT_SCENARIO, build_study, export_csv
from gcs.montecarlo.database import METRIC_COLUMNS, ResultsDatabase, StudyMismatchError
from gcs.montecarlo.progress import ProgressBar
from gcs.montecarlo.report import table_b1, write_report
from gcs.montecarlo.runner import run_one, run_study
from gcs.montecarlo.scenarios import (
    draw_scenario,
    path_points_ne,
    scenario_to_toml,
)
from gcs.montecarlo.study import StudyDistributions, StudyError
from plant.scenario import ScenarioError, load_scenario

ORIGIN_LAT, ORIGIN_LON = 63.4389, 10.3985
M_PER_DEG_LAT = 111_200.0

# A short mission (about 55 m, 60 s simulated) so that a run costs a fraction of a second.
SHORT_NE = [(0.0, 0.0), (30.0, 0.0), (45.0, 12.0)]
CONTROLLERS = ("pid", "stc")
RUNS = 3
SEED = 3


def _write_short_mission(path: Path) -> Path:
    lines = ["QGC WPL 110"]
    points = [SHORT_NE[0], *SHORT_NE]  # home, then the waypoints; the last is the berth (21)
    for seq, (n, e) in enumerate(points):
        lat = ORIGIN_LAT + n / M_PER_DEG_LAT
        lon = ORIGIN_LON + e / (M_PER_DEG_LAT * math.cos(math.radians(ORIGIN_LAT)))
        command = 21 if seq == len(points) - 1 else 16
        frame = 0 if seq == 0 else 3
        # the berth without a heading (param4 NaN): docked along the last leg, which the
        # path metrics then measure the docking against
        yaw = "nan" if command == 21 else "0"
        lines.append(
            f"{seq}\t{int(seq == 0)}\t{frame}\t{command}\t0\t0\t0\t{yaw}\t{lat:.8f}\t{lon:.8f}"
            "\t0\t1"
        )
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def mission_path(tmp_path_factory) -> Path:
    return _write_short_mission(tmp_path_factory.mktemp("mission") / "short.waypoints")


def _study(mission_path: Path, **changes):
    kwargs = dict(
        controllers=CONTROLLERS,
        seed=SEED,
        runs=RUNS,
        distributions=StudyDistributions(),
        timeout_s=600.0,  # room for docking retries on the short mission
    )
    kwargs.update(changes)
    return build_study([mission_path], [DEFAULT_SCENARIO], **kwargs)


def _metric_rows(db_path: Path) -> list[tuple]:
    with ResultsDatabase(db_path) as db:
        return [tuple(r[c] for c in METRIC_COLUMNS) for r in db.rows()]


@pytest.fixture(scope="module")
def reference_db(mission_path, tmp_path_factory) -> Path:
    """The study flown uninterrupted by one worker."""
    db = tmp_path_factory.mktemp("ref") / "ref.sqlite"
    outcome = run_study(_study(mission_path), db, workers=1)
    assert outcome.recorded == RUNS * len(CONTROLLERS)
    return db


@pytest.mark.slow
def test_a_berth_without_a_heading_is_docked_along_its_leg_after_an_avoidance_replan(
    mission_path,
):
    # run 0 replans around an obstacle on the berth leg at 1.5 m/s; the berth (param4 NaN)
    # keeps the heading of the mission's leg into it (38.7 deg), not the bearing from where
    # the boat was at the replan, so the boat docks square to the quay on its first attempt
    row = run_one(_study(mission_path, parameters={"WP_SPEED": 1.5}), 0, 0, "stc")
    assert row["replans"] >= 1 and row["n_obstacles"] >= 1
    assert row["status"] == "completed" and row["docked"] == 1, row["reason"]
    # square to the leg's line, so at most one retry (the radar's estimates decide the detour)
    assert row["dock_attempts"] <= 2
    assert row["dock_heading_error_deg"] <= 5.0
    assert row["dock_position_error_m"] <= 0.2


# --------------------------------------------------------------------------- draws
def test_draws_within_the_distributions_and_on_the_path(mission_path):
    study = _study(mission_path, runs=1)
    points = path_points_ne(study, 0)
    counts = set()
    for i in range(200):
        d = draw_scenario(study, 0, i)
        assert 0.0 <= d.V_c0_mps <= 0.5
        assert -math.pi <= d.beta_c0_rad <= math.pi
        assert d.scenario.current.V_c0 == d.V_c0_mps and not d.scenario.current.fixed
        assert 1 <= len(d.obstacles) <= 3
        counts.add(len(d.obstacles))
        for o in d.obstacles:
            assert 2.0 <= o.radius_m <= 3.0
            # on the polyline: distance to the nearest leg is zero (to rounding)
            centre = (o.north_m, o.east_m)
            dist = min(_distance_to_segment(centre, a, b) for a, b in itertools.pairwise(points))
            assert dist < 1e-9
            # at least obstacle_end_clearance_m (10 m) of path from either end
            assert math.dist((o.north_m, o.east_m), points[0]) >= 10.0 - 1e-9
        # the boat starts on the first waypoint heading for the second; shore at the last
        assert (d.scenario.initial.north_m, d.scenario.initial.east_m) == tuple(points[0])
        assert d.scenario.initial.heading_rad == pytest.approx(0.0, abs=1e-6)
        assert (d.scenario.shore.north_m, d.scenario.shore.east_m) == tuple(points[-1])
    assert counts == {1, 2, 3}


def _distance_to_segment(p, a, b) -> float:
    p, a, b = (np.asarray(v, dtype=float) for v in (p, a, b))
    t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * (b - a))))


def test_run_draw_depends_only_on_seed_and_run_index(mission_path):
    small, large = _study(mission_path, runs=2), _study(mission_path, runs=500)
    assert draw_scenario(small, 0, 7) == draw_scenario(large, 0, 7)
    assert draw_scenario(small, 0, 7) != draw_scenario(small, 0, 8)
    other_seed = _study(mission_path, seed=SEED + 1)
    assert draw_scenario(other_seed, 0, 7).V_c0_mps != draw_scenario(small, 0, 7).V_c0_mps


def test_scenario_toml_round_trip_is_bit_exact(mission_path, tmp_path):
    from plant.scenario import Obstacle

    study = _study(mission_path)
    fence = _study(mission_path, obstacles_as="fence")  # [radar] enabled = false
    for i in range(20):
        scenario = draw_scenario(fence if i % 2 else study, 0, i).scenario
        if i == 3:  # a moving obstacle
            scenario = dataclasses.replace(
                scenario, obstacles=(Obstacle(30.0, 1.0, 2.0, north_mps=-0.3, east_mps=0.1),)
            )
        path = tmp_path / f"s{i}.toml"
        path.write_text(scenario_to_toml(scenario))
        assert load_scenario(path) == dataclasses.replace(scenario, source=str(path))


def test_invalid_distributions_name_the_field():
    with pytest.raises(StudyError, match=r"V_c0_max_mps: expected 0 <= V_c0_min_mps"):
        StudyDistributions(V_c0_min_mps=0.4, V_c0_max_mps=0.1)
    with pytest.raises(StudyError, match=r"R_o_max_m: expected 0 < R_o_min_m"):
        StudyDistributions(R_o_min_m=0.0)
    with pytest.raises(StudyError, match=r"obstacles_max: expected >= obstacles_min = 3, got 1"):
        StudyDistributions(obstacles_min=3, obstacles_max=1)


# --------------------------------------------------------------------------- execution
@pytest.mark.slow
def test_one_two_workers_and_dask_give_identical_rows(mission_path, reference_db, tmp_path):
    from distributed import LocalCluster

    reference = _metric_rows(reference_db)
    assert len(reference) == RUNS * len(CONTROLLERS)
    with ResultsDatabase(reference_db) as db:
        statuses = {r["status"] for r in db.rows()}
    assert statuses == {"completed"}

    two = tmp_path / "two.sqlite"
    run_study(_study(mission_path), two, workers=2)
    assert _metric_rows(two) == reference

    # The command line: a process without other threads, whose pool forks its workers.
    cli_db = tmp_path / "cli.sqlite"
    subprocess.run(
        [
            sys.executable, "-m", "gcs.montecarlo",
            "--missions", str(mission_path),
            "--runs", str(RUNS), "--controllers", ",".join(CONTROLLERS), "--seed", str(SEED),
            "--workers", "2", "--db", str(cli_db),
        ],
        check=True,
        capture_output=True,
        timeout=300,
    )  # fmt: skip
    assert _metric_rows(cli_db) == reference

    dask_db = tmp_path / "dask.sqlite"
    with LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None
    ) as cluster:
        run_study(_study(mission_path), dask_db, scheduler=cluster.scheduler_address)
    assert _metric_rows(dask_db) == reference


def _study_command(mission_path: Path, db: Path, workers: int) -> list[str]:
    """The CLI of the reference study."""
    return [
        sys.executable, "-m", "gcs.montecarlo", "montecarlo",
        "--missions", str(mission_path),
        "--runs", str(RUNS), "--controllers", ",".join(CONTROLLERS), "--seed", str(SEED),
        "--workers", str(workers), "--db", str(db), "--timeout", "600",
    ]  # fmt: skip


@contextlib.contextmanager
def _running_study(mission_path: Path, db: Path, workers: int) -> Iterator[subprocess.Popen]:
    """The reference study's CLI in its own process group (so that a test can signal the
    study and its workers as a terminal would), stderr captured; killed with its workers on
    leaving if it is still running."""
    proc = subprocess.Popen(
        _study_command(mission_path, db, workers),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        yield proc
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        proc.stderr.close()


def _wait_for_rows(db: Path, rows: int, proc: subprocess.Popen, timeout_s: float = 60.0) -> int:
    """Poll the study's database until it holds ``rows`` rows; the count."""
    deadline = time.monotonic() + timeout_s
    count = 0
    while time.monotonic() < deadline and count < rows and proc.poll() is None:
        time.sleep(0.01)
        if db.exists():
            try:
                with sqlite3.connect(db) as conn:
                    count = conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
            except sqlite3.OperationalError:  # the table is not created yet
                count = 0
    return count


def _wait_until_group_gone(pgid: int, timeout_s: float = 30.0) -> None:
    """Wait until no live process of group ``pgid`` is left (a killed one may take a moment
    to exit; a zombie has closed its files, so it counts as gone)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        alive = []
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                fields = stat.read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue  # exited while we looked
            if int(fields[2]) == pgid and fields[0] != "Z":
                alive.append(stat.parent.name)
        if not alive:
            return
        time.sleep(0.05)
    raise AssertionError(f"processes {alive} of group {pgid} still alive after {timeout_s:g} s")


@pytest.mark.slow
def test_killed_study_resumes_to_the_uninterrupted_table(mission_path, reference_db, tmp_path):
    db = tmp_path / "killed.sqlite"
    with _running_study(mission_path, db, workers=1) as proc:
        assert _wait_for_rows(db, 2, proc) >= 2, "the study recorded no rows within 60 s"
        os.killpg(proc.pid, signal.SIGKILL)  # the study, its forkserver and its workers
        proc.wait(timeout=10)
        _wait_until_group_gone(proc.pid)  # a worker still exiting holds the database's lock
    with ResultsDatabase(db) as d:
        before = len(d.done())
    assert 2 <= before < RUNS * len(CONTROLLERS)

    with pytest.raises(StudyMismatchError, match="pass --resume"):
        run_study(_study(mission_path), db, workers=1)
    outcome = run_study(_study(mission_path), db, workers=2, resume=True)
    assert outcome.skipped == before
    assert outcome.recorded == RUNS * len(CONTROLLERS) - before
    assert _metric_rows(db) == _metric_rows(reference_db)


@pytest.mark.slow
def test_ctrl_c_records_the_runs_in_flight_and_resume_completes(
    mission_path, reference_db, tmp_path
):
    # Ctrl-C in a terminal signals the whole foreground process group: the study and its
    # workers. The workers ignore it and finish their runs; the study records them, stops
    # submitting and exits 130.
    db = tmp_path / "ctrl_c.sqlite"
    with _running_study(mission_path, db, workers=1) as proc:
        assert _wait_for_rows(db, 1, proc) >= 1
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err[-2000:]
    assert "recorded rows are kept, --resume continues" in err
    with ResultsDatabase(db) as d:
        rows = d.rows()
    assert 1 <= len(rows) < RUNS * len(CONTROLLERS)
    assert {r["status"] for r in rows} == {"completed"}  # drained, not cut off
    run_study(_study(mission_path), db, workers=2, resume=True)
    assert _metric_rows(db) == _metric_rows(reference_db)


def _workers_of(pid: int) -> set[int]:
    """Pool workers of process ``pid``: children running its command line (forked), not the
    helpers multiprocessing starts with a command of their own (resource tracker)."""
    cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
    found = set()
    for task in Path(f"/proc/{pid}/task").iterdir():
        for child in (task / "children").read_text().split():
            try:
                if Path(f"/proc/{child}/cmdline").read_bytes() == cmdline:
                    found.add(int(child))
            except FileNotFoundError:
                pass
    return found


@pytest.mark.slow
def test_a_killed_worker_loses_no_run(mission_path, reference_db, tmp_path):
    # A worker killed mid-study (the OOM killer, a node going away) breaks the pool: its runs
    # are flown again on a fresh pool, and the table is the uninterrupted one.
    db = tmp_path / "worker.sqlite"
    with _running_study(mission_path, db, workers=2) as proc:
        assert _wait_for_rows(db, 1, proc) >= 1
        workers = _workers_of(proc.pid)
        assert workers, "no pool worker found"
        os.kill(min(workers), signal.SIGKILL)
        _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err[-2000:]
    with ResultsDatabase(db) as d:
        assert {r["status"] for r in d.rows()} == {"completed"}
    assert _metric_rows(db) == _metric_rows(reference_db)


def test_resume_refuses_another_study(mission_path, tmp_path):
    db = tmp_path / "a.sqlite"
    with ResultsDatabase(db) as d:
        d.record_study(_study(mission_path), "code-1", resume=False)
    other = _study(mission_path, seed=SEED + 1)
    with ResultsDatabase(db) as d:
        with pytest.raises(StudyMismatchError, match=r"another study \(differs in: seed\)"):
            d.record_study(other, "code-1", resume=True)
        with pytest.raises(StudyMismatchError, match="would mix results of two code versions"):
            d.record_study(_study(mission_path), "code-2", resume=True)
        # more runs of the same study is a resume, not another study
        d.record_study(_study(mission_path, runs=RUNS + 5), "code-1", resume=True)
        assert d.study().runs == RUNS + 5


@pytest.mark.slow
def test_a_run_that_raises_is_recorded_and_the_rest_complete(mission_path, tmp_path):
    # V_c(0) drawn up to 0.8 m/s while the scenario saturates at V_max = 0.5 m/s (4.5): the
    # runs drawing more are invalid and raise inside the run function.
    study = _study(
        mission_path,
        controllers=("stc",),
        runs=4,
        seed=11,
        distributions=StudyDistributions(V_c0_max_mps=0.8),
    )
    bad = {i for i in range(4) if draw_scenario_raises(study, i)}
    assert bad and len(bad) < 4, "seed 11 should draw both valid and invalid runs"
    db = tmp_path / "err.sqlite"
    outcome = run_study(study, db, workers=2)
    assert outcome.recorded == 4
    with ResultsDatabase(db) as d:
        rows = {r["run_index"]: r for r in d.rows()}
    for i, row in rows.items():
        if i in bad:
            assert row["status"] == "error"
            assert "ScenarioError" in row["error"] and "V_c0 must be in [V_min, V_max]" in row[
                "error"]  # fmt: skip
            assert row["cross_track_median_m"] is None
            assert row["seed"] == draw_scenario_seed(study, 0, i)
        else:
            assert row["status"] == "completed" and row["error"] is None
            # the short mission's path following (the docking starts 25 m before its berth)
            # is mostly detour around its obstacles: their circles (R_o 2-3 m, larger as the
            # radar estimates them, plus the plan margin) are passed metres off the path
            assert 0.0 < row["cross_track_median_m"] < 8.0


def draw_scenario_raises(study, run_index: int) -> bool:
    try:
        draw_scenario(study, 0, run_index)
    except ScenarioError:
        return True
    return False


def draw_scenario_seed(study, mission_index: int, run_index: int) -> int:
    from gcs.montecarlo.scenarios import plant_seed

    return plant_seed(study.seed, mission_index, run_index)


# --------------------------------------------------------------------------- outputs
@pytest.mark.slow
def test_report_tables_match_the_rows(reference_db, tmp_path):
    report = write_report(reference_db, tmp_path / "report")
    with ResultsDatabase(reference_db) as db:
        rows = db.rows()
    with open(tmp_path / "report" / "table_b1.csv") as fh:
        table = {r["controller"]: r for r in csv.DictReader(fh)}
    assert set(table) == set(CONTROLLERS)
    text = report.read_text()
    for c in CONTROLLERS:
        mine = [r for r in rows if r["controller"] == c and r["status"] == "completed"]
        assert len(mine) == RUNS
        e = float(np.median([r["cross_track_median_m"] for r in mine]))
        chi = float(np.median([r["course_error_median_deg"] for r in mine]))
        energy = float(np.median([r["energy"] for r in mine]))
        assert float(table[c]["median_cross_track_m"]) == e
        assert float(table[c]["median_course_error_deg"]) == chi
        assert float(table[c]["median_energy"]) == energy
        assert float(table[c]["success_rate"]) == 1.0
        collided = [r["collisions"] > 0 for r in mine]
        assert float(table[c]["collision_rate"]) == sum(collided) / len(collided)
        los = float(np.median([r["los_course_error_median_deg"] for r in mine]))
        assert f"{e:.4f} m" in text and f"{chi:.3f}°" in text and f"{los:.3f}°" in text
    assert "| 0.111 m |" in text and "| 1 256 567 |" in text  # the thesis' numbers beside
    for name in ("fig_5_12_iterations", "fig_5_13_histograms", "fig_5_14_boxplots"):
        png = tmp_path / "report" / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
        assert f"({name}.png)" in text
    assert [t.controller for t in table_b1(rows)] == list(CONTROLLERS)


@pytest.mark.slow
def test_export_writes_every_row_bit_for_bit(reference_db, tmp_path):
    out = tmp_path / "rows.csv"
    assert export_csv(reference_db, out) == RUNS * len(CONTROLLERS)
    with ResultsDatabase(reference_db) as db:
        rows = db.rows()
    with open(out) as fh:
        exported = list(csv.DictReader(fh))
    for row, line in zip(rows, exported, strict=True):
        assert float(line["cross_track_median_m"]) == row["cross_track_median_m"]
        assert float(line["energy"]) == row["energy"]
        assert int(line["seed"]) == row["seed"]
        assert json.loads(line["obstacles"]) == json.loads(row["obstacles"])


# --------------------------------------------------------------------------- one thing changed
@pytest.fixture(scope="module")
def fast_db(mission_path, tmp_path_factory) -> Path:
    """The reference study with one parameter changed: cruise at 1.5 m/s instead of 1."""
    db = tmp_path_factory.mktemp("fast") / "fast.sqlite"
    outcome = run_study(_study(mission_path, parameters={"WP_SPEED": 1.5}), db, workers=2)
    assert outcome.recorded == RUNS * len(CONTROLLERS)
    return db


def test_a_study_parameter_reaches_every_run_and_is_recorded(mission_path, reference_db, fast_db):
    with ResultsDatabase(reference_db) as d:
        base = {(r["run_index"], r["controller"]): r for r in d.rows()}
    with ResultsDatabase(fast_db) as d:
        assert d.study().parameters == (("WP_SPEED", 1.5),)
        rows = d.rows()
        # the same study with another value, or without it, is another study
        for other in ({"WP_SPEED": 1.2}, {}):
            differs = r"differs in: (mission_timeouts_s, )?parameters"  # WP_SPEED: both
            with pytest.raises(StudyMismatchError, match=differs):
                d.record_study(_study(mission_path, parameters=other), "x", resume=True)
    assert len(rows) == len(base)
    for row in rows:
        ref = base[(row["run_index"], row["controller"])]
        assert row["status"] == ref["status"] == "completed"
        assert row["seed"] == ref["seed"]  # the same scenario ...
        # ... flown half as fast again to the docking radius (the docking itself, at
        # DOCK_SPEED, takes as long at either cruise speed); 0.67 of the time at most but for
        # the turns, the speed ramps and a detour that differs at the other speed (run 1 of
        # PID replans once more at 1.5 m/s: 0.80), and 1.0 if WP_SPEED had not reached the run
        cruise_s = row["duration_s"] - row["dock_time_s"]
        assert cruise_s < 0.85 * (ref["duration_s"] - ref["dock_time_s"])


def test_a_parameter_the_autopilot_would_refuse_stops_the_study_before_any_run(
    mission_path, tmp_path
):
    def study(*param: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [
                sys.executable, "-m", "gcs.montecarlo", "montecarlo",
                "--missions", str(mission_path), "--runs", "1", "--workers", "1",
                "--db", str(tmp_path / "refused.sqlite"), *param,
            ],
            capture_output=True,
            text=True,
            timeout=60,
        )  # fmt: skip

    for param, reason in (
        ("STC_LAMBDA1=-1", "parameter STC_LAMBDA1: expected a value in [0.01, 10]"),
        ("STC_LAMDA1=2", "'STC_LAMDA1' is not an autopilot parameter (did you mean STC_LAMBDA1"),
        ("CRS_CTRL=2", "CRS_CTRL is set by the study's controllers"),
        ("SYSID_THISMAV=3", "SYSID_THISMAV is read at start-up only"),
        ("CRS_PID_KP=0", "K_p must be finite and > 0"),
    ):
        result = study("--param", param)
        assert result.returncode == 2, result.stderr
        assert reason in result.stderr
    assert not (tmp_path / "refused.sqlite").exists()


def test_comparison_pairs_the_runs_of_a_changed_study(
    mission_path, reference_db, fast_db, tmp_path
):
    from gcs.montecarlo.comparison import write_comparison

    reseeded = tmp_path / "reseeded.sqlite"
    run_study(_study(mission_path, seed=SEED + 1, runs=1, controllers=("stc",)), reseeded)
    out = tmp_path / "compare"
    text = write_comparison([reference_db, fast_db, reseeded], out).read_text()
    assert "parameter WP_SPEED: 1 (default) -> 1.5" in text
    assert "`fast` (fast.sqlite, 6 rows; runs paired" in text
    assert "`reseeded` (reseeded.sqlite, 1 row; runs NOT paired" in text
    assert "seed: 3 -> 4" in text
    assert "### `fast` run by run against `ref`" in text
    assert "`reseeded` run by run" not in text  # different scenarios cannot be paired
    for label in ("ref", "fast", "reseeded"):
        assert (out / label / "report.md").is_file()

    with ResultsDatabase(reference_db) as d:
        base = {(r["run_index"], r["controller"]): r for r in d.rows()}
    with ResultsDatabase(fast_db) as d:
        fast = {(r["run_index"], r["controller"]): r for r in d.rows()}
    with open(out / "compare.csv") as fh:
        lines = list(csv.DictReader(fh))
    assert {(r["controller"], r["column"]) for r in lines} == {
        (c, f)
        for c in CONTROLLERS
        for f in ("cross_track_median_m", "course_error_median_deg", "energy")
    }
    for line in lines:
        keys = [(i, line["controller"]) for i in range(RUNS)]
        d = [fast[k][line["column"]] - base[k][line["column"]] for k in keys]
        assert int(line["pairs"]) == RUNS
        assert float(line["median_difference"]) == float(np.median(d))
        assert float(line["lower_share"]) == sum(x < 0 for x in d) / RUNS
        assert 0.0 < float(line["p_value"]) <= 1.0


def test_report_of_a_missing_database_says_so_and_creates_nothing(tmp_path):
    missing = tmp_path / "typo.sqlite"
    for cmd in (["report", str(missing), "--out", str(tmp_path / "r")],
                ["report", str(missing), str(missing), "--out", str(tmp_path / "r")],
                ["montecarlo", "export", str(missing), str(tmp_path / "x.csv")]):  # fmt: skip
        result = subprocess.run(
            [sys.executable, "-m", "gcs.montecarlo", *cmd],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert result.returncode == 2
        assert "typo.sqlite: no such results database" in result.stderr
    assert not missing.exists()


@pytest.mark.slow
def test_replay_flies_the_recorded_run_again_over_udp(fast_db, tmp_path):
    # The replay is a full SITL (three programs over UDP) of the run's world, with the study's
    # parameters; it must give the figures the in-process run recorded.
    out = tmp_path / "replay"
    result = subprocess.run(
        [sys.executable, "-m", "gcs.montecarlo", "montecarlo", "replay", str(fast_db),
         "--run", "1", "--controller", "stc", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=180,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    with ResultsDatabase(fast_db) as d:
        row = next(r for r in d.rows() if r["run_index"] == 1 and r["controller"] == "stc")
    summary = json.loads((out / "summary.json").read_text())
    for key in ("duration_s", "cross_track_median_m", "course_error_median_deg", "energy"):
        assert summary[key] == row[key], key
    assert summary["seed"] == row["seed"]
    assert {"run.tlog", "truth.csv", "scenario.toml", "short.waypoints"} <= {
        p.name for p in out.iterdir()
    }


@pytest.mark.slow
def test_a_second_study_on_a_database_in_use_is_refused(mission_path, reference_db, tmp_path):
    # A --resume typed in a second terminal while the study runs must not fly the same runs
    # twice (and crash on the first duplicate row): it is refused, the first study goes on.
    # The first study is paused (SIGSTOP) meanwhile, so that it cannot finish first on a
    # loaded machine; it holds its lock all the same.
    db = tmp_path / "busy.sqlite"
    with _running_study(mission_path, db, workers=1) as proc:
        assert _wait_for_rows(db, 1, proc) >= 1
        os.killpg(proc.pid, signal.SIGSTOP)
        second = subprocess.run(
            [*_study_command(mission_path, db, workers=1), "--resume"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert second.returncode == 2
        assert "another study is writing to this database" in second.stderr
        with ResultsDatabase(db) as d:  # readers do not wait for the writer
            assert d.study().runs == RUNS
        os.killpg(proc.pid, signal.SIGCONT)
        _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err[-2000:]
    assert _metric_rows(db) == _metric_rows(reference_db)
    # once the writer is gone the database is free again
    assert run_study(_study(mission_path), db, workers=1, resume=True).submitted == 0


def test_definition_changes_name_what_a_rerun_changed(mission_path):
    from gcs.montecarlo.comparison import definition_changes
    from gcs.montecarlo.database import study_definition

    base = study_definition(_study(mission_path, timeout_s=300.0))
    assert definition_changes(base, base) == []
    other = study_definition(
        build_study(
            [mission_path],
            [Path("missions/thesis_case2.toml")],
            controllers=("stc",),
            seed=SEED,
            runs=RUNS,
            distributions=StudyDistributions(V_c0_max_mps=0.3, obstacles_max=2),
            timeout_s=200.0,
            parameters={"LOS_LOOKAHEAD": 4.0},
        )
    )
    assert definition_changes(base, other) == [
        "controllers: ['pid', 'stc'] -> ['stc']",
        "timeout_s: 300.0 -> 200.0",
        "distributions.V_c0_max_mps: 0.5 -> 0.3",
        "distributions.obstacles_max: 3 -> 2",
        f"parameter LOS_LOOKAHEAD: {_default('LOS_LOOKAHEAD'):g} (default) -> 4",
        "mission short: the base scenario differs",
    ]


def _default(name: str) -> float:
    from autopilot.vehicle.configuration import VesselModel, default_parameter_table

    return default_parameter_table(VesselModel.otter()).get(name)


# --------------------------------------------------------------------------- progress
def _feed(bar, statuses) -> None:
    for status in statuses:
        bar({"status": status})


def test_progress_line_gives_the_rate_eta_and_counts_of_this_session():
    bar = ProgressBar(40, already=5, stream=io.StringIO())
    _feed(bar, ["completed"] * 8 + ["failed", "error"])
    # 15 of 40 done, 10 of them in 4 s of this session: 2.5 runs/s, 25 left -> 10 s
    assert bar.line(4.0) == (
        "[###########...................]     15/40  37.5%  2.50 runs/s  ETA 10s"
        "  ok 8 failed 1 error 1"
    )


def test_progress_into_a_log_is_whole_lines_at_the_log_interval():
    log = io.StringIO()
    bar = ProgressBar(500, stream=log, log_interval_s=3600.0)
    _feed(bar, ["completed"] * 500)
    bar.close()
    lines = log.getvalue().split("\n")
    assert "\r" not in log.getvalue()
    # the first row, then nothing for an hour, then the last
    assert [line.split("]")[1].split()[0] for line in lines[:-1]] == ["1/500", "500/500"]
    assert lines[-1] == ""


def test_progress_on_a_terminal_redraws_one_line():
    master, slave = os.openpty()
    with open(slave, "w") as terminal:
        bar = ProgressBar(3, stream=terminal, min_interval_s=0.0)
        _feed(bar, ["completed"] * 3)
        bar.close()
    drawn = _read_all(master).decode()
    os.close(master)
    assert drawn.count("\r[") == 3 and drawn.rstrip().endswith("ok 3 failed 0 error 0")


def _read_all(master: int) -> bytes:
    """Everything the closed terminal side wrote: one read may return only part of it."""
    chunks = []
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:  # EIO: the other side is closed and all of it has been read
            break
        if not chunk:
            break
        chunks.append(chunk)
    return b"".join(chunks)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.mark.slow
def test_a_cluster_worker_with_other_code_stops_the_study(mission_path, tmp_path):
    # A Dask worker on another otter-sitl (here: a copy of the sources with one line added,
    # first on its PYTHONPATH) must not add its rows to the study.
    from distributed import Client

    from gcs.montecarlo.runner import WorkerCodeError

    root = Path(__file__).resolve().parents[2]
    other = tmp_path / "other"
    for package in ("plant", "autopilot", "gcs"):
        shutil.copytree(
            root / package, other / package, ignore=shutil.ignore_patterns("__pycache__")
        )
    summary = other / "gcs" / "summary.py"
    summary.write_text(summary.read_text() + "\n# another version\n")
    dask = str(Path(sys.executable).parent / "dask")
    address = f"tcp://127.0.0.1:{_free_port()}"
    port = address.rsplit(":", 1)[1]
    programs = [
        subprocess.Popen(
            [dask, "scheduler", "--host", "127.0.0.1", "--port", port, "--no-dashboard"],
            cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        ),
        subprocess.Popen(
            [dask, "worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard"],
            cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(other)},
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        ),
    ]  # fmt: skip
    try:
        deadline = time.monotonic() + 60.0
        while True:  # the scheduler takes a moment to listen
            try:
                with Client(address, timeout=5) as client:
                    client.wait_for_workers(1, timeout=60)
                break
            except OSError:
                assert time.monotonic() < deadline, "no Dask scheduler within 60 s"
                time.sleep(0.5)
        db = tmp_path / "mixed.sqlite"
        with pytest.raises(WorkerCodeError, match=r"a worker runs 'otter-sitl .* src:[0-9a-f]+', "
                           r"the study 'otter-sitl .* src:[0-9a-f]+'"):  # fmt: skip
            run_study(_study(mission_path, runs=1, controllers=("stc",)), db, scheduler=address)
        with ResultsDatabase(db) as d:
            assert d.rows() == []
    finally:
        for program in reversed(programs):
            program.terminate()
        for program in programs:
            try:
                program.wait(timeout=20)
            except subprocess.TimeoutExpired:
                program.kill()


def test_retry_errors_flies_the_error_rows_again_and_keeps_the_rest(
    mission_path, reference_db, tmp_path
):
    # The state a flaky cluster node leaves: run 1 of stc recorded as an error (the row the
    # runner writes when a run's worker died twice), everything else completed.
    from gcs.montecarlo.runner import error_row

    study = _study(mission_path)
    db = tmp_path / "retry.sqlite"
    with ResultsDatabase(reference_db) as ref, ResultsDatabase(db) as d:
        d.record_study(study, ref.code_versions()[-1], resume=False)
        for row in ref.rows():
            if (row["run_index"], row["controller"]) == (1, "stc"):
                row = error_row(study, 0, 1, "stc", "worker process died during the run")
            d.insert(row)
    assert run_study(study, db, workers=1, resume=True).submitted == 0  # errors stay by default
    outcome = run_study(study, db, workers=1, resume=True, retry_errors=True)
    assert outcome.submitted == 1 and outcome.statuses == {"completed": 1}
    assert _metric_rows(db) == _metric_rows(reference_db)


# --------------------------------------------------------------------------- obstacles
def test_fence_mode_uploads_the_obstacles_as_exclusion_circles_and_is_recorded(
    mission_path, tmp_path
):
    from gcs.inprocess import run_in_process
    from gcs.montecarlo.runner import _plan
    from gcs.summary import summarize
    from plant.geodesy import geodetic_to_ned

    study = _study(mission_path, obstacles_as="fence", runs=1, controllers=("stc",))
    drawn = draw_scenario(study, 0, 0)
    radar_drawn = draw_scenario(_study(mission_path), 0, 0)
    assert drawn.obstacles == radar_drawn.obstacles  # the same draw either way
    assert radar_drawn.scenario.radar.enabled and not drawn.scenario.radar.enabled
    run = run_in_process(drawn.scenario, _plan(study, 0, "stc", drawn))
    assert run.sequence.result.completed, run.sequence.result.reason
    circles = run.node.missions.plan(1).fence_circles()  # received with the fence protocol
    assert len(circles) == len(drawn.obstacles) >= 1
    sc = drawn.scenario
    for circle, o in zip(circles, drawn.obstacles, strict=True):
        assert not circle.inclusion and circle.radius_m == pytest.approx(o.radius_m, rel=1e-6)
        n, e, _ = geodetic_to_ned(
            math.radians(circle.latitude_deg), math.radians(circle.longitude_deg), 0.0,
            sc.origin_lat_rad, sc.origin_lon_rad, 0.0,
        )  # fmt: skip
        assert math.hypot(n - o.north_m, e - o.east_m) < 0.02  # degE7 resolution
    summary = summarize(
        mission_name="short", mission_items=study.missions[0].mission, scenario=sc,
        controller="stc", seed=drawn.seed, result=run.sequence.result, truth_rows=run.truth,
        wall_s=run.wall_s, obstacle_rows=run.obstacles,
    )  # fmt: skip
    assert summary["min_clearance_m"] is not None
    assert (summary["collisions"] > 0) == (summary["min_clearance_m"] < 0.0)
    assert summary["course_error_median_deg"] is not None  # chi_d reached the ground station
    db = tmp_path / "fence.sqlite"
    with ResultsDatabase(db) as d:
        d.record_study(study, "code-1", resume=False)
    from gcs.montecarlo.comparison import definition_changes
    from gcs.montecarlo.database import study_definition

    radar_definition = study_definition(dataclasses.replace(study, obstacles_as="radar"))
    assert "obstacles_as" not in radar_definition  # as a database before the fence mode
    assert definition_changes(radar_definition, study_definition(study)) == [
        "obstacles_as: radar -> fence"
    ]
    with ResultsDatabase(db) as d:
        assert d.study().obstacles_as == "fence"
        with pytest.raises(StudyMismatchError, match=r"differs in: obstacles_as"):
            d.record_study(dataclasses.replace(study, obstacles_as="radar"), "code-1", resume=True)


def test_a_database_of_the_previous_version_gets_the_new_columns_and_keeps_its_rows(tmp_path):
    from gcs.montecarlo.database import RUN_COLUMN_DOCS

    added = ("los_course_error_median_deg", "min_clearance_m", "collisions", "extra_length_m")
    added += ("replans", "replan_ms_max")
    old = [(c, t) for c, t, _ in RUN_COLUMN_DOCS if c not in added]
    old += [("obstacle_clearance_m", "REAL"), ("collided", "INTEGER")]
    db = tmp_path / "old.sqlite"
    con = sqlite3.connect(db)
    con.execute(f"CREATE TABLE runs ({', '.join(f'{c} {t}' for c, t in old)})")
    values = {"mission": "m", "seed": 1, "status": "completed", "controller": "stc"}
    values |= {"mission_index": 0, "run_index": 0, "obstacle_clearance_m": -1.25, "collided": 1}
    values["course_error_median_deg"] = 0.5  # against chi_LOS, as that version measured it
    con.execute(
        f"INSERT INTO runs ({', '.join(values)}) VALUES ({', '.join('?' for _ in values)})",
        list(values.values()),
    )
    con.commit()
    con.close()
    with ResultsDatabase(db) as d:
        columns = {r[1] for r in d._conn.execute("PRAGMA table_info(runs)")}
        assert {"min_clearance_m", "collisions", "replans", "replan_ms_max"} <= columns
        (row,) = d.rows()
    assert (row["min_clearance_m"], row["collisions"], row["replans"]) == (-1.25, 1, None)
    assert (row["los_course_error_median_deg"], row["course_error_median_deg"]) == (0.5, None)
    assert "replan_ms_max" not in METRIC_COLUMNS  # wall time: not compared bit for bit
