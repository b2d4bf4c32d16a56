"""The thesis mission in its strong current (Case 2) without GNSS for a while.

Through 30 s without GNSS (60..90 s, over the turn at the second waypoint) navigation
dead-reckons on the IMU and stays trusted: its 1-sigma reaches about 3.3 m, below
NAV_POS_SIGMAX (4 m), the true error stays below that too, and the mission goes on to its berth.
A longer outage (60..180 s) loses trust about 33 s in; the boat heads into the current it
estimated at low thrust until GNSS is back, then FS_CLEAR_ACTION chooses: resume the mission,
or loiter where it is, in which case the ground station's run ends at once with the reason.
"""

import numpy as np
import pytest

from autopilot.node.node import AutopilotNode
from gcs.inprocess import run_in_process
from gcs.mission_file import read_mission_file
from gcs.run_sequence import Phase, RunPlan, quiet_streams
from gcs.sitl_session import scenario_for_test
from plant.geodesy import geodetic_to_ned

CASE2 = "missions/thesis_case2.toml"
MISSION = "missions/thesis.waypoints"
OUTAGE_30_S = [(60.0, 90.0)]
OUTAGE_120_S = [(60.0, 180.0)]
NAV_POS_SIGMAX_M = 4.0  # the default: the bound a 30 s outage at 1 m/s stays within


def _run(outages, clear_action: int, monkeypatch=None):
    """Fly the mission in process; with ``monkeypatch``, also record the navigation
    estimate after every plant step: rows (t, north, east, 1-sigma, trusted), local NED."""
    estimates = []
    if monkeypatch is not None:
        handle = AutopilotNode.handle_plant_step  # the in-process plant's way in

        def recording(node, records):
            answer = handle(node, records)
            nav = node.vehicle.nav
            if nav.initialized:
                estimates.append(
                    (nav.t_s, nav.north_m, nav.east_m, nav.pos_sigma_m, nav.trustworthy)
                )
            return answer

        monkeypatch.setattr(AutopilotNode, "handle_plant_step", recording)
    scenario = scenario_for_test(CASE2, gnss_outages=outages)
    plan = RunPlan(
        tuple(read_mission_file(MISSION).mission),
        parameters={"FS_CLEAR_ACTION": clear_action},
        streams=quiet_streams(),
        timeout_s=600.0,
    )
    return scenario, run_in_process(scenario, plan), np.array(estimates)


def test_a_30_s_outage_keeps_trust_within_the_bound_and_the_mission_completes(
    monkeypatch,
) -> None:
    scenario, run, est = _run(OUTAGE_30_S, 1, monkeypatch)
    result = run.sequence.result
    assert run.sequence.phase is Phase.DONE
    assert result.completed and result.docked
    assert not [t for t in result.statustexts if t.startswith("EKF failsafe")]
    # the estimate in the scenario's NED frame: the vehicle's origin is its first fix
    o = run.node.vehicle.origin
    offset = geodetic_to_ned(o.lat_rad, o.lon_rad, o.alt_m, *scenario.origin)
    truth = run.truth
    north = np.interp(est[:, 0], truth[:, 0], truth[:, 7])
    east = np.interp(est[:, 0], truth[:, 0], truth[:, 8])
    error = np.hypot(est[:, 1] + offset[0] - north, est[:, 2] + offset[1] - east)
    ((start, end),) = OUTAGE_30_S
    during = (est[:, 0] >= start) & (est[:, 0] < end)
    assert est[during, 4].all()  # trusted all through
    sigma = est[during, 3]
    assert 2.0 < sigma.max() < NAV_POS_SIGMAX_M  # m: it grows honestly, within the bound
    assert error[during].max() < NAV_POS_SIGMAX_M  # m: and so does the true error
    assert error[est[:, 0] < start].max() < 0.1  # m: with GNSS it is a few centimetres


@pytest.mark.slow
def test_a_long_outage_trips_the_failsafe_and_with_resume_the_mission_completes() -> None:
    _scenario, run, _est = _run(OUTAGE_120_S, 1)
    result = run.sequence.result
    assert run.sequence.phase is Phase.DONE
    assert result.completed and result.docked
    texts = result.statustexts
    assert "EKF failsafe: position not trustworthy, HOLD" in texts
    resumed = [t for t in texts if t.startswith("EKF failsafe cleared")]
    assert resumed == ["EKF failsafe cleared: position trusted, resuming AUTO at item 4"]


@pytest.mark.slow
def test_with_stay_chosen_the_run_ends_at_the_failsafe_with_its_reason() -> None:
    _scenario, run, _est = _run(OUTAGE_120_S, 0)
    result = run.sequence.result
    assert run.sequence.phase is Phase.FAILED and not result.completed
    assert result.reason == (
        "Mission stopped: EKF failsafe, HOLD; FS_CLEAR_ACTION is LOITER, the mission will"
        " not resume"
    )
    # ended when navigation lost trust (about 33 s into the outage), not at the 600 s timeout
    assert 90.0 < run.truth[-1, 0] < 100.0
    assert not run.node.vehicle.armed


def test_with_stay_chosen_the_boat_loiters_where_navigation_is_trusted_again(sitl) -> None:
    with sitl(CASE2, gnss_outages=OUTAGE_120_S, params={"FS_CLEAR_ACTION": 0}, plots=False) as boat:
        boat.upload(MISSION)
        boat.arm()
        boat.set_mode("AUTO")
        t_fs = boat.wait_until(
            lambda b: any(text.startswith("EKF failsafe:") for _, text in b.statustexts),
            within_s=120,
        )
        fs_ne = boat.truth.position_ne
        t_loiter = boat.wait_mode("LOITER", within_s=120)
        loiter_ne = boat.truth.position_ne
        boat.step(90.0)

        truth = boat.truth
        assert 90.0 < t_fs < 100.0 and 180.0 <= t_loiter < 182.0  # s: trust lost, GNSS back
        assert boat.mode == "LOITER"
        # untrusted for 87 s, it headed into the current it had estimated, at its speed
        # through the water: it stayed near where it lost trust, where the propellers off
        # would have drifted 0.46 m/s x 87 s = 40 m
        assert np.hypot(loiter_ne[0] - fs_ne[0], loiter_ne[1] - fs_ne[1]) < 8.0  # m
        # then it loiters around the point where navigation was trusted again
        after = truth.t >= t_loiter
        assert np.max(truth.distance_to(*loiter_ne)[after]) < 4.0  # m
        assert any(
            text == "EKF failsafe cleared: position trusted, LOITER" for _, text in boat.statustexts
        )
