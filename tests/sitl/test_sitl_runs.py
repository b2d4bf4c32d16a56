"""Whole missions in SITL: otter-plant and otter-autopilot as real processes over real UDP.

The thesis mission (Torvund 2020, ch. 5) with each course controller must complete with
every waypoint reached in order, the thesis' requirements (1.7) met and the boat docked on the
berth (position within 0.2 m, heading within 5 deg, impact at most 0.2 m/s), judged from the
plant's true state; the same seed must give the same summary and the same logs twice (however
late the ground station disarms after the completion), and the in-process
Monte-Carlo path and the plant inside the autopilot (``--plant internal``) must give the same
summary as the UDP path.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from autopilot.vehicle.parameters import COURSE_CONTROLLER_VALUES
from gcs.inprocess import run_in_process
from gcs.metrics import load_truth
from gcs.mission_file import read_mission_file
from gcs.run_sequence import MISSION_STATE_COMPLETE, RunPlan, RunSequence
from gcs.sitl import run_sitl, truth_rows
from gcs.summary import comparable, summarize
from plant.scenario import load_scenario

MISSION = Path("missions/thesis.waypoints")
SCENARIO = Path("missions/thesis_case2.toml")  # strong current: the harder case

# One worker flies the module's six missions (the fixture) for all of its tests.
pytestmark = [pytest.mark.slow, pytest.mark.longest, pytest.mark.xdist_group("sitl_runs")]


@pytest.fixture(scope="module")
def sitl_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict]:
    out = tmp_path_factory.mktemp("sitl")
    runs = {}
    for name in ("pid", "pidsmc", "stc"):
        runs[name] = run_sitl(MISSION, SCENARIO, name, out / name, quiet=True)
    runs["stc_again"] = run_sitl(MISSION, SCENARIO, "stc", out / "stc_again", quiet=True)
    runs["stc_internal"] = run_sitl(
        MISSION, SCENARIO, "stc", out / "stc_internal", quiet=True, plant="internal"
    )
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(RunSequence, "handle", _slow_at_completion(RunSequence.handle))
        runs["stc_slow_gcs"] = run_sitl(
            MISSION, SCENARIO, "stc", out / "stc_slow_gcs", quiet=True, plant="internal"
        )
    runs["_dir"] = out
    return runs


def _slow_at_completion(handle):
    """RunSequence.handle of a ground station that loses the CPU for half a second when it
    reads the mission's completion: the lockstep runs on meanwhile, before it disarms."""

    def slow(sequence: RunSequence, msg, now_s: float):
        if msg.get_type() == "MISSION_CURRENT" and msg.mission_state == MISSION_STATE_COMPLETE:
            time.sleep(0.5)
        return handle(sequence, msg, now_s)

    return slow


@pytest.mark.parametrize("controller", ["pid", "pidsmc", "stc"])
def test_thesis_mission_completes_and_meets_the_requirements(
    sitl_runs: dict, controller: str
) -> None:
    s = sitl_runs[controller]
    assert s["completed"], s["reason"]
    assert s["waypoints_reached"] == [1, 2, 3, 4, 5, 6]  # in order, home (seq 0) not driven
    assert s["legs_completed"] == s["legs_total"] == 5
    assert s["cross_track_median_m"] < 0.5  # requirement (1.7)
    assert s["course_error_median_deg"] < 6.2  # requirement (1.7)
    assert 100.0 < s["duration_s"] < 250.0
    # the run ends docked on the berth (targets of the docking issue, strong current)
    assert s["reason"] == "docked" and s["docked"] and s["dock_attempts"] == 1
    assert s["dock_position_error_m"] <= 0.2
    assert s["dock_heading_error_deg"] <= 5.0
    assert 0.0 < s["impact_speed_mps"] <= 0.2
    files = {p.name for p in (sitl_runs["_dir"] / controller).iterdir()}
    assert {"run.tlog", "truth.csv", "summary.json", "track.png", "cross_track.png"} <= files
    on_disk = json.loads((sitl_runs["_dir"] / controller / "summary.json").read_text())
    assert on_disk["controller"] == controller and on_disk["seed"] == s["seed"]


def test_same_seed_gives_identical_summaries(sitl_runs: dict) -> None:
    assert comparable(sitl_runs["stc"]) == comparable(sitl_runs["stc_again"])


def test_same_seed_gives_identical_logs_however_late_the_ground_station_disarms(
    sitl_runs: dict,
) -> None:
    # The logs end at the mission's completion, not where the disarm caught the lockstep up:
    # byte for byte the same over UDP twice, with the plant inside, and with a slow station.
    folder = sitl_runs["_dir"]
    for name in ("truth.csv", "obstacles.csv"):
        first = (folder / "stc" / name).read_bytes()
        for run in ("stc_again", "stc_internal", "stc_slow_gcs"):
            assert (folder / run / name).read_bytes() == first, (run, name)
    t_end = truth_rows(folder / "stc" / "truth.csv")[-1, 0]
    s = sitl_runs["stc"]
    assert t_end == pytest.approx(s["duration_s"] + 0.02)  # armed at the second step
    assert comparable(sitl_runs["stc_slow_gcs"]) == comparable(s)


@pytest.mark.parametrize("controller", ["pid", "pidsmc", "stc"])
def test_in_process_run_gives_the_udp_flight(sitl_runs: dict, controller: str) -> None:
    # in process, the steps without an event run in one compiled loop
    # (autopilot.node.quiet_steps); over UDP every step is the node's handlers: the same
    # flight, obstacle, replans and docking included, bit for bit
    scenario = load_scenario(SCENARIO)
    mission = read_mission_file(MISSION)
    plan = RunPlan(
        tuple(mission.mission),
        parameters={"CRS_CTRL": float(COURSE_CONTROLLER_VALUES[controller])},
        timeout_s=600.0,
    )
    run = run_in_process(scenario, plan)
    summary = summarize(
        mission_name=MISSION.name,
        mission_items=mission.mission,
        scenario=scenario,
        controller=controller,
        seed=scenario.seed,
        result=run.sequence.result,
        truth_rows=run.truth,
        wall_s=run.wall_s,
        impacts_mps=run.impacts,
    )
    udp = sitl_runs[controller]
    assert udp["replans"] > 0 and udp["docked"]
    assert comparable(summary) == comparable(udp)
    rows_udp = truth_rows(sitl_runs["_dir"] / controller / "truth.csv")
    np.testing.assert_array_equal(run.truth[: len(rows_udp)], rows_udp)


def test_plant_inside_the_autopilot_flies_the_udp_flight(sitl_runs: dict) -> None:
    # Same summary, and the same true states bit for bit.
    internal, udp = sitl_runs["stc_internal"], sitl_runs["stc"]
    assert internal["completed"], internal["reason"]
    assert comparable(internal) == comparable(udp)
    folder = sitl_runs["_dir"] / "stc_internal"
    rows_internal = truth_rows(folder / "truth.csv")
    rows_udp = truth_rows(sitl_runs["_dir"] / "stc" / "truth.csv")
    assert rows_udp[-1, 0] > udp["duration_s"]  # the whole flight is compared
    np.testing.assert_array_equal(rows_internal, rows_udp)
    files = {p.name for p in folder.iterdir()}
    assert {"run.tlog", "truth.csv", "summary.json", "track.png", "autopilot.log"} <= files
    assert "plant.log" not in files
    assert "internal plant: t=" in (folder / "autopilot.log").read_text()


def test_otter_sitl_command_exit_status(tmp_path: Path) -> None:
    # A mission that cannot complete in the time given exits 1; a bad controller exits 2.
    bad = subprocess.run(
        [sys.executable, "-m", "gcs.sitl", "run", str(MISSION), "--controller", "lqr"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert bad.returncode == 2
    short = subprocess.run(
        [
            sys.executable, "-m", "gcs.sitl", "run", str(MISSION),
            "--scenario", str(SCENARIO), "--timeout", "20", "--out", str(tmp_path / "short"),
            "--no-plots",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )  # fmt: skip
    assert short.returncode == 1, short.stderr[-2000:]
    summary = json.loads((tmp_path / "short" / "summary.json").read_text())
    assert not summary["completed"] and "timeout" in summary["reason"]
    assert (tmp_path / "short" / "run.tlog").is_file()
    assert not list((tmp_path / "short").glob("*.png"))  # --no-plots


def test_otter_sitl_param_is_set_on_the_vehicle_or_refused_by_it(tmp_path: Path) -> None:
    # --param goes to the vehicle with PARAM_SET before the start: a value in range changes
    # the flight (cruise at 2 m/s instead of 1), one out of range is refused by the vehicle
    # and the run stops there, naming it.
    def sitl(out: str, *param: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [
                sys.executable, "-m", "gcs.sitl", "run", str(MISSION),
                "--scenario", "missions/thesis_case1.toml", "--timeout", "20",
                "--out", str(tmp_path / out), "--no-plots", "--plant", "internal", *param,
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )  # fmt: skip

    fast = sitl("fast", "--param", "wp_speed=2")
    assert fast.returncode == 1, fast.stderr[-2000:]  # 20 s is too short to complete
    assert "timeout" in json.loads((tmp_path / "fast" / "summary.json").read_text())["reason"]
    truth = load_truth(tmp_path / "fast" / "truth.csv")
    assert 1.8 < float(np.max(truth.u)) < 2.3

    refused = sitl("refused", "--param", "WP_SPEED=9")
    assert refused.returncode == 1
    summary = json.loads((tmp_path / "refused" / "summary.json").read_text())
    assert summary["reason"].startswith("parameter WP_SPEED: REFUSED")
    assert summary["duration_s"] == 0.0

    malformed = sitl("malformed", "--param", "WP_SPEED")
    assert malformed.returncode == 2 and "expected NAME=VALUE" in malformed.stderr


def _alive(pid: int) -> bool:
    try:  # a zombie (state Z) has exited; whoever adopted it may not have reaped it yet
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, ProcessLookupError):
        return False


def _children(pid: int) -> set[int]:
    found = set()
    for task in Path(f"/proc/{pid}/task").iterdir():
        found |= {int(c) for c in (task / "children").read_text().split()}
    return found


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
@pytest.mark.parametrize("plant", ["udp", "internal"])
def test_a_killed_otter_sitl_takes_its_programs_with_it(tmp_path: Path, plant: str) -> None:
    # SIGKILL gives otter-sitl no chance to stop them: without the parent-death signal the
    # autopilot flew on in lockstep and the truth log grew by 1.4 MB/s.
    parent = subprocess.Popen(
        [
            sys.executable, "-m", "gcs.sitl", "run", "missions/harbour.waypoints",
            "--scenario", "missions/default.toml", "--out", str(tmp_path / "out"),
            "--plant", plant,
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        truth = tmp_path / "out" / "truth.csv"
        deadline = time.monotonic() + 60.0
        while not (truth.exists() and truth.stat().st_size > 100_000):
            assert time.monotonic() < deadline, "the mission never got going"
            assert parent.poll() is None
            time.sleep(0.1)
        children = _children(parent.pid)
        assert len(children) == (2 if plant == "udp" else 1)
    finally:
        parent.kill()
        parent.wait()
    deadline = time.monotonic() + 15.0
    while any(_alive(pid) for pid in children):
        assert time.monotonic() < deadline, "the programs outlived otter-sitl"
        time.sleep(0.1)
    size = truth.stat().st_size
    time.sleep(0.5)
    assert truth.stat().st_size == size


def test_the_ekf_failsafe_trips_in_process_at_the_step_it_trips_over_udp(tmp_path: Path) -> None:
    # 120 s without GNSS: the filter's position loses its trust in the middle of the steps
    # that run in one compiled loop in process; the failsafe must trip at the same step as
    # over UDP, where the node's handlers make every step: the same flight, HOLD included.
    # (The run ends when the ground station has read the stop, a few steps later over UDP.)
    text = SCENARIO.read_text()
    assert "outages_s = []" in text
    scenario_path = tmp_path / "outage.toml"
    scenario_path.write_text(text.replace("outages_s = []", "outages_s = [[60.0, 180.0]]"))
    udp = run_sitl(MISSION, scenario_path, "pid", tmp_path / "udp", quiet=True, plots=False)
    assert "EKF failsafe" in udp["reason"]
    plan = RunPlan(
        tuple(read_mission_file(MISSION).mission),
        parameters={"CRS_CTRL": float(COURSE_CONTROLLER_VALUES["pid"])},
        timeout_s=600.0,
    )
    run = run_in_process(load_scenario(scenario_path), plan)
    texts = run.sequence.result.statustexts
    assert "EKF failsafe: position not trustworthy, HOLD" in texts
    assert run.sequence.result.reason == udp["reason"]
    rows_udp = truth_rows(tmp_path / "udp" / "truth.csv")
    assert 90.0 < run.truth[-1, 0] <= rows_udp[-1, 0]  # past the trip, 33 s into the outage
    np.testing.assert_array_equal(run.truth, rows_udp[: len(run.truth)])
