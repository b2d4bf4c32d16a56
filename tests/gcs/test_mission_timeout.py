"""The default mission time limit from the mission's path, and where it is used and recorded."""

from __future__ import annotations

import json
import math
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.mission_file import read_mission_file
from gcs.mission_timeout import calm_water_time_s, mission_timeout_s
from gcs.montecarlo.cli import DEFAULT_SCENARIO, build_study
from gcs.montecarlo.database import ResultsDatabase, study_definition
from gcs.montecarlo.study import StudyDistributions
from plant.scenario import load_scenario

REPO = Path(__file__).resolve().parents[2]
THESIS = read_mission_file(REPO / "missions" / "thesis.waypoints").mission


def test_calm_water_time_is_the_path_at_cruise_and_the_docking_ramp():
    # no berth: the path at cruise speed
    assert calm_water_time_s(100.0, berth=False, cruise_mps=1.0, dock_mps=0.2,
                             dock_radius_m=25.0) == 100.0  # fmt: skip
    # a berth: 75 m at 1 m/s, the ramp 25 m -> 5 m at u = d/25 (25 ln 5 s), 5 m at 0.2 m/s
    t = calm_water_time_s(100.0, berth=True, cruise_mps=1.0, dock_mps=0.2, dock_radius_m=25.0)
    assert t == pytest.approx(75.0 + 25.0 * math.log(5.0) + 25.0, rel=1e-12)
    # a path that starts inside the ramp, and one inside the docking-speed part
    t = calm_water_time_s(10.0, berth=True, cruise_mps=1.0, dock_mps=0.2, dock_radius_m=25.0)
    assert t == pytest.approx(25.0 * math.log(2.0) + 25.0, rel=1e-12)
    assert calm_water_time_s(2.0, berth=True, cruise_mps=1.0, dock_mps=0.2,
                             dock_radius_m=25.0) == pytest.approx(10.0)  # fmt: skip
    with pytest.raises(ValueError, match="dock_mps must be <= cruise_mps"):
        calm_water_time_s(10.0, berth=True, cruise_mps=1.0, dock_mps=2.0, dock_radius_m=25.0)
    with pytest.raises(ValueError, match=r"cruise_mps must be > 0, got 0\.0"):
        calm_water_time_s(10.0, berth=False, cruise_mps=0.0, dock_mps=0.2, dock_radius_m=25.0)


def test_the_thesis_mission_gets_twice_its_calm_water_time_plus_a_minute():
    # 183.4 m: 158.4 m at 1 m/s, the 25 m docking ramp (40.2 s) and 5 m at 0.2 m/s (25 s)
    scenario = load_scenario(REPO / "missions" / "thesis_case1.toml")
    assert mission_timeout_s(THESIS, scenario=scenario) == 508.0
    assert mission_timeout_s(THESIS) == 508.0  # the boat starts on the first waypoint
    # a faster cruise shortens the cruise part; other parameters do not matter
    assert mission_timeout_s(THESIS, {"WP_SPEED": 2.0, "CRS_CTRL": 0}) == 301.0
    # a longer mission gets a longer limit
    harbour = read_mission_file(REPO / "missions" / "harbour.waypoints").mission
    assert mission_timeout_s(harbour, scenario=load_scenario(REPO / "missions" /
                                                            "default.toml")) > 1000.0  # fmt: skip


def test_the_speeds_are_the_vehicles_defaults():
    from autopilot.vehicle.configuration import VesselModel, default_parameter_table
    from gcs.mission_timeout import _speeds

    table = default_parameter_table(VesselModel.otter())
    assert _speeds({}) == {n: table.get(n) for n in ("WP_SPEED", "DOCK_SPEED", "DOCK_RADIUS")}
    assert _speeds({"dock_speed": 0.3})["DOCK_SPEED"] == 0.3


def test_help_states_the_formula():
    for cmd in (["gcs.sitl", "run"], ["gcs.cli", "run"], ["gcs.cli", "montecarlo"]):
        done = subprocess.run(
            [sys.executable, "-m", *cmd, "--help"], capture_output=True, text=True, timeout=60
        )
        text = " ".join(done.stdout.split())
        assert "2 x (path length / WP_SPEED" in text, (cmd, done.stdout)


def _study(tmp_path: Path, **kwargs):
    mission = tmp_path / "thesis.waypoints"
    mission.write_text((REPO / "missions" / "thesis.waypoints").read_text())
    return build_study(
        [mission], [DEFAULT_SCENARIO], controllers=("stc",), seed=1, runs=1,
        distributions=StudyDistributions(), **kwargs,
    )  # fmt: skip


def test_a_study_records_the_limit_each_mission_used(tmp_path: Path):
    study = _study(tmp_path, timeout_s=None)
    assert study.mission_timeouts_s == (508.0,)
    definition = study_definition(study)
    assert definition["timeout_s"] is None and definition["mission_timeouts_s"] == [508.0]
    # with --timeout: one limit, and the definition of a study from before per-mission limits
    fixed = study_definition(_study(tmp_path, timeout_s=300.0))
    assert fixed["timeout_s"] == 300.0 and "mission_timeouts_s" not in fixed


def test_a_study_of_the_old_fixed_default_resumes_with_it(tmp_path: Path):
    # A database written with the former default (--timeout 300) resumes without --timeout:
    # the resume keeps 300 s instead of refusing a "different" study.
    db = tmp_path / "old.sqlite"
    study = _study(tmp_path, timeout_s=300.0)
    with ResultsDatabase(db, writer=True) as results:
        results.record_study(study, "otter-sitl 0.1.0 src:before", resume=False)
    done = subprocess.run(
        [
            sys.executable, "-m", "gcs.montecarlo", "montecarlo",
            "--missions", str(tmp_path / "thesis.waypoints"), "--controllers", "stc",
            "--seed", "1", "--runs", "1", "--workers", "1", "--db", str(db), "--resume",
            "--allow-code-change",
        ],
        capture_output=True, text=True, timeout=300, cwd=REPO,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "mission timeout 300 s" in done.stderr
    with sqlite3.connect(db) as conn:
        (value,) = conn.execute("SELECT value FROM study WHERE key='definition'").fetchone()
    assert json.loads(value)["timeout_s"] == 300.0
