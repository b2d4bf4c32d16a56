"""The thesis mission in its strong current (Case 2) with 30 s without GNSS (60..90 s).

Navigation loses trust about 15 s into the outage (NAV_POS_SIGMAX); the boat keeps its heading
at zero speed over ground until GNSS is back, then FS_CLEAR_ACTION chooses: resume the mission,
or loiter where it is, in which case the ground station's run ends at once with the reason.
"""

import numpy as np
import pytest

from gcs.inprocess import run_in_process
from gcs.mission_file import read_mission_file
from gcs.run_sequence import Phase, RunPlan, quiet_streams
from gcs.sitl_session import scenario_for_test

CASE2 = "missions/thesis_case2.toml"
MISSION = "missions/thesis.waypoints"
OUTAGE = [(60.0, 90.0)]


def _run(clear_action: int):
    scenario = scenario_for_test(CASE2, gnss_outages=OUTAGE)
    plan = RunPlan(
        tuple(read_mission_file(MISSION).mission),
        parameters={"FS_CLEAR_ACTION": clear_action},
        streams=quiet_streams(),
        timeout_s=600.0,
    )
    return run_in_process(scenario, plan)


@pytest.mark.slow
def test_with_resume_chosen_the_mission_completes_on_its_berth() -> None:
    run = _run(1)
    result = run.sequence.result
    assert run.sequence.phase is Phase.DONE
    assert result.completed and result.docked
    texts = result.statustexts
    assert "EKF failsafe: position not trustworthy, HOLD" in texts
    resumed = [t for t in texts if t.startswith("EKF failsafe cleared")]
    assert resumed == ["EKF failsafe cleared: position trusted, resuming AUTO at item 4"]
    assert result.t_complete_s < 300.0  # s: the mission did not wait for anything


@pytest.mark.slow
def test_with_stay_chosen_the_run_ends_at_the_failsafe_with_its_reason() -> None:
    run = _run(0)
    result = run.sequence.result
    assert run.sequence.phase is Phase.FAILED and not result.completed
    assert result.reason == (
        "Mission stopped: EKF failsafe, HOLD; FS_CLEAR_ACTION is LOITER, the mission will"
        " not resume"
    )
    # ended when navigation lost trust (about 15 s into the outage), not at the 600 s timeout
    assert 70.0 < run.truth[-1, 0] < 80.0
    assert not run.node.vehicle.armed


def test_with_stay_chosen_the_boat_loiters_where_navigation_is_trusted_again(sitl) -> None:
    with sitl(CASE2, gnss_outages=OUTAGE, params={"FS_CLEAR_ACTION": 0}, plots=False) as boat:
        boat.upload(MISSION)
        boat.arm()
        boat.set_mode("AUTO")
        t_fs = boat.wait_until(
            lambda b: any(text.startswith("EKF failsafe:") for _, text in b.statustexts),
            within_s=90,
        )
        fs_ne = boat.truth.position_ne
        t_loiter = boat.wait_mode("LOITER", within_s=30)
        loiter_ne = boat.truth.position_ne
        boat.step(90.0)

        truth = boat.truth
        assert 70.0 < t_fs < 80.0 and 90.0 <= t_loiter < 92.0  # s: trust lost, GNSS back
        assert boat.mode == "LOITER"
        # untrusted, it stopped from 1 m/s and held its heading at zero surge speed over
        # ground: the current's cross-heading push (0.4 m/s) moves it for those 15 s
        assert np.hypot(loiter_ne[0] - fs_ne[0], loiter_ne[1] - fs_ne[1]) < 9.0  # m
        # then it loiters around the point where navigation was trusted again, where HOLD
        # with the propellers off drifted 0.46 m/s x 90 s = 41 m
        after = truth.t >= t_loiter
        assert np.max(truth.distance_to(*loiter_ne)[after]) < 4.0  # m
        assert any(
            text == "EKF failsafe cleared: position trusted, LOITER" for _, text in boat.statustexts
        )
