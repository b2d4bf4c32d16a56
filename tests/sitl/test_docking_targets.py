"""Docking targets in the thesis' weak current (Case 1), each controller, over UDP.

The strong current (Case 2) is flown over UDP by ``test_sitl_runs`` (one SITL run per
controller, the same assertions).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.sitl import run_sitl

MISSION = Path("missions/thesis.waypoints")
SCENARIO = Path("missions/thesis_case1.toml")

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("controller", ["pid", "pidsmc", "stc"])
def test_weak_current_docking_meets_the_targets(tmp_path: Path, controller: str) -> None:
    s = run_sitl(MISSION, SCENARIO, controller, tmp_path / "run", quiet=True, plots=False)
    assert s["reason"] == "docked", s["reason"]
    assert s["docked"] and s["dock_attempts"] == 1
    assert s["waypoints_reached"] == [1, 2, 3, 4, 5, 6]
    assert s["dock_position_error_m"] <= 0.2
    assert s["dock_heading_error_deg"] <= 5.0
    assert 0.0 < s["impact_speed_mps"] <= 0.2
    assert s["dock_pose_error"] == pytest.approx(
        s["dock_position_error_m"]
        + 0.75 ** s["dock_position_error_m"] * s["dock_heading_error_deg"] * 3.141592653589793 / 180
    )
