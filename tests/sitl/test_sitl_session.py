"""gcs.sitl_session: the waits pass and time out as documented, commands and parameters go
through the real protocols, faults act on the real autopilot, and the same seed flies the
same run bit for bit (internal plant; one UDP run with the three programs at the end)."""

from __future__ import annotations

import os
import tempfile

import numpy as np
import pytest

from autopilot.vehicle.mission_items import MissionItem
from gcs.lockstep_cpu import claim_lockstep_cpu
from gcs.sitl_session import CommandFailed, Sitl, SitlError, WaitTimeout
from plant.geodesy import ned_to_geodetic

CASE1 = "missions/thesis_case1.toml"
MISSION = "missions/thesis.waypoints"


def _started(boat) -> None:
    boat.upload(MISSION)
    boat.arm()
    boat.set_mode("AUTO")


def test_waits_pass_on_the_step_their_condition_came_true(tmp_path) -> None:
    with Sitl(CASE1, out_dir=tmp_path / "run", plots=False) as boat:
        _started(boat)
        t_reached = boat.wait_reached(2, within_s=30)
        assert boat.sim_time_s == t_reached  # stopped on the step MISSION_ITEM_REACHED came
        assert [seq for seq, _ in boat.reached] == [1, 2]
        assert 10.0 < t_reached < 20.0  # 20 m at 1 m/s, minus the 4 m acceptance radius
        t = boat.wait_until(lambda b: b.truth.position_ne[0] > 40.0, within_s=60, what="north")
        assert boat.truth.x[-1] > 40.0 >= boat.truth.x[-2]  # the first step past 40 m
        assert t == boat.sim_time_s
        before = boat.sim_time_s
        boat.step(2.5)
        assert boat.sim_time_s == pytest.approx(before + 2.5, abs=1e-9)
        assert boat.wait_mode("AUTO", within_s=0) == boat.sim_time_s  # already true: no step
        # a 10 m inclusion circle about the start, the boat 40 m north of it: ~30 m outside
        lat, lon, _ = ned_to_geodetic(0.0, 30.0, 0.0, *boat.scenario.origin)
        circle = MissionItem(
            seq=0, frame=0, command=5003, param1=10.0, x=round(np.degrees(lat) * 1e7),
            y=round(np.degrees(lon) * 1e7), mission_type=1,
        )  # fmt: skip
        breach = boat.truth.fence_breach_m([circle])
        farthest = np.hypot(boat.truth.x - 0.0, boat.truth.y - 30.0).max()
        assert breach == pytest.approx(farthest - 10.0, abs=0.02)  # degE7 rounding of the centre
        assert breach > 29.0
    assert not (tmp_path / "run").exists()  # passed: nothing kept


def test_a_wait_that_times_out_names_what_mode_waypoint_and_where_the_logs_are(
    tmp_path,
) -> None:
    out = tmp_path / "run"
    with Sitl(CASE1, out_dir=out, plots=False) as boat:
        _started(boat)
        with pytest.raises(
            WaitTimeout,
            match=r"wait_reached\(5\) not seen within 20 s of simulated time \(t=0\.00 -> "
            r"20\.00 s\); last mode AUTO, armed, waypoint 3, reached \[1, 2\].*"
            rf"tlog, truth kept in {out}",
        ):
            boat.wait_reached(5, within_s=20)
        assert boat.sim_time_s == pytest.approx(20.0)
        with pytest.raises(WaitTimeout, match=r"wait_mode\('RTL'\) not seen within 1 s"):
            boat.wait_mode("RTL", within_s=1)
        with pytest.raises(WaitTimeout, match=r"wait_until\(far_north\) not seen within 3 s"):

            def far_north(b) -> bool:
                return b.truth.position_ne[0] > 500.0

            boat.wait_until(far_north, within_s=3)
    assert (out / "run.tlog").stat().st_size > 10_000
    assert (out / "truth.csv").read_text().startswith("t,u,v,w")


def test_wait_docked_times_out_naming_the_berth_and_needs_one(tmp_path) -> None:
    with Sitl(CASE1, out_dir=tmp_path / "run", plots=False) as boat:
        with pytest.raises(SitlError, match="no NAV_LAND item"):
            boat.wait_docked(within_s=10)
        _started(boat)
        # The berth leg is still being flown 200 s in: the wait names where it stands.
        with pytest.raises(
            WaitTimeout,
            match=r"wait_docked\(\) at item 6 not seen within 200 s.*last mode AUTO.*"
            r"waypoint 6, reached \[1, 2, 3, 4, 5\]",
        ):
            boat.wait_docked(within_s=200)
        boat.wait_docked(within_s=200)
        assert boat.truth.distance_to(180.0, 10.0)[-1] < 0.3  # the thesis' berth (180, 10) m


def test_a_wait_on_a_disarmed_boat_says_time_stands_still(tmp_path) -> None:
    with Sitl(CASE1, out_dir=tmp_path / "run", plots=False) as boat:
        boat.upload(MISSION)
        with pytest.raises(WaitTimeout, match=r"step\(5\): simulated time stands still .*armed"):
            boat.step(5)
        boat.arm()
        boat.step(1)
        boat.disarm()
        with pytest.raises(WaitTimeout, match="stands still"):
            boat.wait_mode("AUTO", within_s=10)


def test_parameters_and_commands_use_the_protocols_and_refusals_are_named(tmp_path) -> None:
    with Sitl(CASE1, controller="pid", out_dir=tmp_path / "run", plots=False) as boat:
        assert boat.param_get("CRS_CTRL") == 0.0  # "pid", set by the session
        assert boat.param_set("WP_SPEED", 1.5) == 1.5
        assert boat.param_get("WP_SPEED") == 1.5
        with pytest.raises(CommandFailed, match=r"param set WP_SPEED = 9.0: REFUSED.*keeps 1.5"):
            boat.param_set("WP_SPEED", 9.0)
        with pytest.raises(CommandFailed, match="param get NO_SUCH"):
            boat.param_get("NO_SUCH")
        with pytest.raises(CommandFailed, match="AUTO: no mission loaded"):
            boat.set_mode("AUTO")
        with pytest.raises(CommandFailed, match="unknown mode 'SAIL'"):
            boat.set_mode("SAIL")
        assert boat.command(31000) == 3  # an unknown MAV_CMD: MAV_RESULT_UNSUPPORTED
        plan = boat.upload("missions/thesis_fence.plan")
        stored = boat.download(tmp_path / "back.plan")
        assert stored.mission == plan.mission and stored.fence == plan.fence
        boat.clear("fence")
        assert boat.download().fence == ()


def test_scenario_changes_from_python_reach_the_plant(tmp_path) -> None:
    with Sitl(
        CASE1,
        current={"V_c0": 0.4, "beta_c0_deg": 90.0, "fixed": True},
        gnss_outages=[(30.0, 40.0)],
        obstacles=[(50.0, 25.0, 2.0)],
        seed=7,
        out_dir=tmp_path / "run",
        plots=False,
    ) as boat:
        assert boat.scenario.seed == 7
        assert boat.scenario.gnss.outages_s == ((30.0, 40.0),)
        _started(boat)
        boat.step(1.0)
        assert boat.truth.V_c[-1] == pytest.approx(0.4)
        assert boat.truth.beta_c[-1] == pytest.approx(np.pi / 2)
    with pytest.raises(SitlError, match="current: unknown key 'speed'"):
        Sitl(CASE1, current={"speed": 1.0})
    with pytest.raises(SitlError, match="start < end"):
        Sitl(CASE1, gnss_outages=[(40.0, 30.0)])
    with pytest.raises(SitlError, match="controller 'lqr'"):
        Sitl(CASE1, controller="lqr")


def test_ground_station_silence_trips_the_gcs_failsafe(tmp_path) -> None:
    params = {"FS_GCS_ENABLE": 1, "FS_GCS_TIMEOUT": 3.0, "FS_ACTION": 1}
    with Sitl(CASE1, params=params, out_dir=tmp_path / "run", plots=False) as boat:
        _started(boat)
        boat.step(5.0)
        assert boat.mode == "AUTO"
        t0 = boat.sim_time_s
        boat.gcs_silence(10.0)
        t = boat.wait_mode("RTL", within_s=8)
        # FS_GCS_TIMEOUT after our last heartbeat, which went out at most 1 s before the silence
        assert 2.0 < t - t0 < 5.0
        assert any("GCS failsafe" in text for _, text in boat.statustexts)
        # the heartbeat is back after 10 s: FS_CLEAR_ACTION 0 (default) stays, loitering
        t = boat.wait_mode("LOITER", within_s=10)
        assert 9.0 < t - t0 < 12.0
        assert "GCS link regained, LOITER" in [text for _, text in boat.statustexts]


def test_with_resume_chosen_the_mission_goes_on_when_the_ground_station_returns(
    tmp_path,
) -> None:
    params = {"FS_GCS_ENABLE": 1, "FS_GCS_TIMEOUT": 3.0, "FS_ACTION": 0, "FS_CLEAR_ACTION": 1}
    with Sitl(CASE1, params=params, out_dir=tmp_path / "run", plots=False) as boat:
        _started(boat)
        boat.step(5.0)
        boat.gcs_silence(6.0)
        boat.wait_mode("HOLD", within_s=8)
        seq = boat.mission_seq
        boat.wait_mode("AUTO", within_s=8)
        texts = [text for _, text in boat.statustexts]
        assert f"GCS link regained, resuming AUTO at item {seq}" in texts
        assert not any(text.startswith("Mission stopped:") for text in texts)
        boat.wait_reached(seq, within_s=60)  # on from the item it was flying to


def test_same_seed_same_run_bit_for_bit(tmp_path) -> None:
    def fly(n: int) -> tuple[np.ndarray, list]:
        with Sitl(
            "missions/thesis_case2.toml", seed=5, out_dir=tmp_path / str(n), plots=False
        ) as boat:
            _started(boat)
            boat.wait_reached(3, within_s=90)
            boat.gnss_outage(5.0)
            boat.set_mode("RTL")
            boat.wait_until(lambda b: b.sim_time_s > 100.0, within_s=60)
            return boat.truth.rows.copy(), list(boat.reached)

    rows_a, reached_a = fly(1)
    rows_b, reached_b = fly(2)
    assert rows_a.tobytes() == rows_b.tobytes()
    assert reached_a == reached_b


def _scripted_in_simulated_time(boat) -> None:
    """A test timed by simulated time only: every command lands at a defined step."""
    boat.upload(MISSION)
    boat.set_mode("AUTO")
    boat.arm()
    boat.step(12.0)
    assert boat.gnss_outage(4.0) == (12.0, 16.0)
    boat.step(8.0)
    boat.set_mode("RTL")
    boat.step(6.0)


@pytest.mark.slow
def test_udp_plant_flies_the_internal_flight_bit_for_bit_with_a_gnss_outage(tmp_path) -> None:
    out = tmp_path / "udp"
    with Sitl(CASE1, plant="udp", out_dir=out, plots=False, keep=True) as boat:
        _scripted_in_simulated_time(boat)
        assert boat.sim_time_s == 26.0  # step() over UDP stops on the very step, as in memory
        udp_rows = boat.truth.rows.copy()
        udp_texts = [text for _, text in boat.statustexts]
        assert boat.mode == "RTL" and boat.gnss_outages == [(12.0, 16.0)]
    with Sitl(CASE1, out_dir=tmp_path / "internal", plots=False) as boat:
        _scripted_in_simulated_time(boat)
        internal_rows = boat.truth.rows.copy()
    assert udp_rows.shape == internal_rows.shape == (1301, 17)
    assert udp_rows.tobytes() == internal_rows.tobytes()
    assert "Mode RTL" in udp_texts
    # the plant's log names the first step without GNSS and the first with it again
    plant_log = (out / "plant.log").read_text()
    assert "otter-plant: t=12.020 s SIM_GPS_DISABLE 1" in plant_log
    assert "otter-plant: t=16.000 s SIM_GPS_DISABLE 0" in plant_log
    assert {p.name for p in out.iterdir()} >= {"run.tlog", "truth.csv", "plant.log"}


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="one CPU: nothing to claim")
def test_two_udp_sitls_at_once_run_their_lockstep_pairs_on_a_cpu_each(tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # the claims of this test only
    cpus = sorted(os.sched_getaffinity(0))
    first = Sitl(CASE1, plant="udp", out_dir=tmp_path / "a", plots=False)
    second = Sitl(CASE1, plant="udp", out_dir=tmp_path / "b", plots=False)
    boats = [first.__enter__()]
    try:
        boats.append(second.__enter__())
        pairs = [[os.sched_getaffinity(p.pid) for p in boat._link.processes] for boat in boats]
        assert pairs == [[{cpus[0]}, {cpus[0]}], [{cpus[1]}, {cpus[1]}]]
        for boat in boats:
            _started(boat)
            boat.step(2.0)
            assert boat.mode == "AUTO" and boat.sim_time_s == 2.0
        first.__exit__(None, None, None)
        # Free again while the second runs: its programs, forked while the first held the
        # claim, hold nothing of it.
        with claim_lockstep_cpu() as claim:
            assert claim.cpu == cpus[0]
    finally:
        first.__exit__(None, None, None)
        if len(boats) == 2:
            second.__exit__(None, None, None)


@pytest.mark.slow
def test_a_restarted_udp_plant_is_reported_and_the_boat_does_not_fly_on(tmp_path) -> None:
    out = tmp_path / "udp"
    with Sitl(CASE1, plant="udp", out_dir=out, plots=False, keep=True) as boat:
        _started(boat)
        boat.step(15.0)
        assert boat.mode == "AUTO" and boat.mission_seq == 2
        boat.restart_plant()
        texts = [text for _, text in boat.statustexts]
        # reported after FS_PLANT_TIMEOUT (0.5 s) of the autopilot's wall clock, give or
        # take its 50 ms timer and the machine's load
        assert any(text.startswith("Plant link lost: no sensor data for") for text in texts)
        assert (
            "Plant restarted: time went back from 15.00 s to 0.00 s; navigation reset, HOLD"
            in texts
        )
        assert boat.mode == "HOLD" and boat.sim_time_s == 0.0
        autopilot, new_plant = boat._link.processes
        # the new plant shares the autopilot's CPU as the first did
        assert os.sched_getaffinity(new_plant.pid) == os.sched_getaffinity(autopilot.pid)
        # FS_CLEAR_ACTION 0 (default): once navigation is ready on the new plant, LOITER
        boat.wait_mode("LOITER", within_s=5)
        assert "Plant restart failsafe cleared: navigation ready, LOITER" in [
            text for _, text in boat.statustexts
        ]
        assert any(text.startswith("Mission stopped: Plant restart failsafe") for text in texts)
        boat.step(20.0)
        assert boat.mode == "LOITER" and boat.mission_seq == 2
        rows = boat.truth.rows
        start = rows[0, 7:9]
        # it stays near where the new plant put it instead of flying on to item 2 (20 m on)
        assert np.hypot(*(rows[:, 7:9] - start).T).max() < 4.0
    before = np.loadtxt(out / "truth-before-restart-1.csv", delimiter=",", skiprows=1)
    # the first plant's truth, kept up to the state after the step it held at when killed
    assert before[-1, 0] == 15.02
    assert (out / "plant-2.log").exists()


def test_restart_plant_needs_the_udp_plant(tmp_path) -> None:
    with (
        Sitl(CASE1, out_dir=tmp_path / "run", plots=False) as boat,
        pytest.raises(SitlError, match="restart_plant needs plant='udp'"),
    ):
        boat.restart_plant()


def test_the_internal_plant_gives_the_radar_and_the_camera_to_the_autopilot(tmp_path) -> None:
    # thesis_case1's obstacle on the last leg is seen, avoided and the berth's markers guide
    # the docking, as over UDP
    with Sitl(CASE1, out_dir=tmp_path, plots=False) as boat:
        _started(boat)
        boat.wait_docked(within_s=300)
        texts = [text for _, text in boat.statustexts]
    assert any(text.startswith("Avoid: obstacle at 15") for text in texts), texts
    assert any(text.startswith("Replan 1:") for text in texts)
    assert not any("markers lost" in text for text in texts)


@pytest.mark.slow
def test_a_plant_restarted_during_a_gnss_outage_leaves_no_failsafe_behind(tmp_path) -> None:
    # the EKF failsafe holds the boat through a long outage; the plant then crashes and a new
    # one (with its GNSS) starts: navigation restarts on the new plant's fixes, and both the
    # restart and the EKF failsafe clear, so FS_CLEAR_ACTION acts as after either alone
    with Sitl(CASE1, plant="udp", out_dir=tmp_path / "udp", plots=False) as boat:
        _started(boat)
        boat.step(10.0)
        assert boat.gnss_outage(120.0) == (10.0, 130.0)
        boat.wait_until(
            lambda b: any(text.startswith("EKF failsafe:") for _, text in b.statustexts),
            within_s=60,
        )
        assert boat.mode == "HOLD"
        boat.restart_plant()
        assert boat.mode == "HOLD" and boat.sim_time_s == 0.0
        boat.wait_mode("LOITER", within_s=5)
        texts = [text for _, text in boat.statustexts]
        restart = texts.index(
            next(t for t in texts if t.startswith("Plant restarted: time went back"))
        )
        # the restart failsafe clears first; the EKF one, last, lets FS_CLEAR_ACTION act
        assert texts[restart + 1 :] == [
            "Plant restart failsafe cleared: navigation ready",
            "EKF failsafe cleared: position trusted, LOITER",
        ]
        boat.step(20.0)
        assert boat.mode == "LOITER"
        # the new plant's GNSS is on: the boat is navigated and stays where it was put
        assert boat.gnss_outages == [(10.0, 130.0)]
        rows = boat.truth.rows
        assert np.hypot(*(rows[:, 7:9] - rows[0, 7:9]).T).max() < 4.0
