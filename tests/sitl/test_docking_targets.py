"""Docking targets in the thesis' weak current (Case 1), each controller, in process.

The strong current (Case 2) is flown over UDP by ``test_sitl_runs`` (one SITL run per
controller, the same assertions); the weak one runs in process (the same cores, wired in
memory, as the Monte-Carlo) to keep the suite's runtime down.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from autopilot.control.course_controller import COURSE_CONTROLLER_VALUES
from gcs.inprocess import run_in_process
from gcs.mission_file import read_mission_file
from gcs.run_sequence import RunPlan, quiet_streams
from gcs.summary import summarize
from plant.scenario import load_scenario

MISSION = Path("missions/thesis.waypoints")
SCENARIO = Path("missions/thesis_case1.toml")

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("controller", ["pid", "pidsmc", "stc"])
def test_weak_current_docking_meets_the_targets(controller: str) -> None:
    scenario = load_scenario(SCENARIO)
    mission = read_mission_file(MISSION)
    plan = RunPlan(
        tuple(mission.mission),
        parameters={"CRS_CTRL": float(COURSE_CONTROLLER_VALUES[controller])},
        streams=quiet_streams(),
        timeout_s=600.0,
    )
    run = run_in_process(scenario, plan)
    s = summarize(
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
    assert s["reason"] == "docked", run.sequence.result.statustexts
    assert s["docked"] and s["dock_attempts"] == 1
    assert s["waypoints_reached"] == [1, 2, 3, 4, 5, 6]
    assert s["dock_position_error_m"] <= 0.2
    assert s["dock_heading_error_deg"] <= 5.0
    assert 0.0 < s["impact_speed_mps"] <= 0.2
    assert s["dock_pose_error"] == pytest.approx(
        s["dock_position_error_m"]
        + 0.75 ** s["dock_position_error_m"] * s["dock_heading_error_deg"] * 3.141592653589793 / 180
    )
