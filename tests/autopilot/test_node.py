"""The autopilot's MAVLink node core, driven with real pymavlink messages and the plant core."""

from __future__ import annotations

import math
import os

import pytest

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from autopilot.node.node import AutopilotNode
from autopilot.node.telemetry_messages import CAPABILITIES
from autopilot.vehicle.configuration import VesselModel, default_parameter_table
from autopilot.vehicle.mission_items import MissionItem, MissionPlan
from autopilot.vehicle.modes import Mode
from autopilot.vehicle.state_store import StateStore, load_state
from gcs.mavlink_wire import as_received
from gcs.mission_file import read_mission_file
from plant.hil import sensor_messages
from plant.scenario import load_scenario
from plant.sim import PlantSim

GCS = (255, 190)


def _cmd(command: int, *params: float) -> mavlink.MAVLink_message:
    p = [*params, *[0.0] * (7 - len(params))]
    return as_received(mavlink.MAVLink_command_long_message(1, 1, command, 0, *p), *GCS)


class Bench:
    """Plant core + node, stepped like the SITL."""

    def __init__(self, scenario: str = "missions/thesis_case1.toml") -> None:
        self.plant = PlantSim(load_scenario(scenario))
        self.node = AutopilotNode()
        self.out = self.plant.initial_output
        self.telemetry: list[mavlink.MAVLink_message] = []

    def feed(self) -> mavlink.MAVLink_message | None:
        answer = None
        for msg in sensor_messages(self.out.imu, self.out.gnss):
            reply = self.node.handle_plant(msg)
            if reply is not None:
                answer = reply
        self.telemetry += [o.message for o in self.node.drain()]
        return answer

    def step(self, answer: mavlink.MAVLink_message) -> None:
        self.out = self.plant.step_commands(answer.controls[0], answer.controls[1])

    def command(self, command: int, *params: float) -> list[mavlink.MAVLink_message]:
        return [o.message for o in self.node.handle_gcs(_cmd(command, *params), 0.0)]

    def ack(self, command: int, *params: float) -> int:
        acks = [m for m in self.command(command, *params) if m.get_type() == "COMMAND_ACK"]
        assert len(acks) == 1 and acks[0].command == command
        return acks[0].result

    def run_until_paused(self, max_steps: int = 500) -> None:
        for _ in range(max_steps):
            answer = self.feed()
            if answer is None:
                return
            self.step(answer)
        raise AssertionError("the node never paused")

    def fly(self, seconds: float) -> None:
        end = self.plant.time_s + seconds
        while self.plant.time_s < end:
            answer = self.feed()
            if answer is None:
                answer = self.node.release_actuator()
                assert answer is not None, "paused while it should fly"
            self.step(answer)

    def load_plan(self, items: list[MissionItem]) -> None:
        plan = MissionPlan(0, tuple(items))
        self.node.missions._plans[0] = plan  # as an accepted upload would
        self.node.vehicle.set_plan(plan)


def test_heartbeat_identifies_an_ardupilot_boat_in_hold() -> None:
    hb = AutopilotNode().heartbeat()
    assert hb.type == mavlink.MAV_TYPE_SURFACE_BOAT
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == Mode.HOLD


def test_lockstep_pause_holds_time_until_armed_and_repeats_answers() -> None:
    bench = Bench()
    bench.run_until_paused()
    paused_at = bench.node.time_usec
    assert paused_at <= 100_000, "navigation must be ready (paused) within 0.1 s"
    # The plant repeats the step while paused: still no answer, time does not move.
    assert bench.feed() is None
    assert bench.node.time_usec == paused_at
    assert bench.ack(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == mavlink.MAV_RESULT_ACCEPTED
    answer = bench.node.release_actuator()
    assert answer is not None and answer.time_usec == paused_at
    assert answer.flags & mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
    # A duplicate of the same step gets the same answer, not a second control step.
    again = bench.feed()
    assert again is answer


def test_arming_before_a_fix_is_temporarily_rejected() -> None:
    node = AutopilotNode()
    acks = [o.message for o in node.handle_gcs(_cmd(400, 1.0), 0.0)]
    assert acks[0].result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    texts = [m.text for m in acks if m.get_type() == "STATUSTEXT"]
    assert any("PreArm" in t for t in texts)


def test_unknown_command_is_unsupported_and_bad_mission_seq_denied() -> None:
    bench = Bench()
    assert bench.ack(mavlink.MAV_CMD_NAV_TAKEOFF) == mavlink.MAV_RESULT_UNSUPPORTED
    assert bench.ack(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 3.0) == mavlink.MAV_RESULT_DENIED
    assert bench.ack(mavlink.MAV_CMD_MISSION_START) == mavlink.MAV_RESULT_DENIED  # no mission


def test_request_message_answers_ack_then_the_message() -> None:
    bench = Bench()
    out = bench.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert [m.get_type() for m in out][:2] == ["COMMAND_ACK", "AUTOPILOT_VERSION"]
    caps = out[1].capabilities
    for bit in (
        mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT,
        mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
        mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
        mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE,
        mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY,
        mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST,
    ):
        assert caps & bit
    assert not CAPABILITIES & mavlink.MAV_PROTOCOL_CAPABILITY_FTP
    out = bench.command(mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION)
    assert out[0].result == mavlink.MAV_RESULT_ACCEPTED and out[1].get_type() == "PROTOCOL_VERSION"
    assert out[1].version == 200


def test_set_message_interval_changes_the_stream_rate_in_sim_time() -> None:
    bench = Bench()
    assert (
        bench.ack(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, 500_000)
        == mavlink.MAV_RESULT_ACCEPTED
    )
    assert bench.ack(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 99999, 1000) == mavlink.MAV_RESULT_DENIED
    bench.run_until_paused()
    bench.ack(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    bench.telemetry.clear()
    bench.fly(10.0)
    attitudes = [m for m in bench.telemetry if m.get_type() == "ATTITUDE"]
    assert 19 <= len(attitudes) <= 21  # 2 Hz for 10 s of simulated time


def test_px4_style_set_mode_is_unsupported_rover_style_accepted() -> None:
    bench = Bench()
    # PX4's (base 129 with custom main mode 4 = AUTO in PX4 terms) reads as Rover HOLD: fine;
    # a base mode without the custom flag is refused.
    assert bench.ack(mavlink.MAV_CMD_DO_SET_MODE, 0.0, 10.0) == mavlink.MAV_RESULT_UNSUPPORTED
    assert bench.ack(mavlink.MAV_CMD_DO_SET_MODE, 1.0, 3.0) == mavlink.MAV_RESULT_UNSUPPORTED
    assert bench.ack(mavlink.MAV_CMD_DO_SET_MODE, 129.0, float(Mode.MANUAL)) == 0
    assert bench.node.heartbeat().custom_mode == Mode.MANUAL
    # AUTO without a mission fails, the mode stays.
    result = bench.ack(mavlink.MAV_CMD_DO_SET_MODE, 1.0, float(Mode.AUTO))
    assert result == mavlink.MAV_RESULT_FAILED
    assert bench.node.heartbeat().custom_mode == Mode.MANUAL


def _items(path: str) -> list[MissionItem]:
    return list(read_mission_file(path).mission)


def test_mavproxy_home_line_is_not_driven_to() -> None:
    items = _items("missions/harbour.waypoints")  # seq 0 = home line in frame 0
    bench = Bench("missions/default.toml")
    bench.load_plan(items)
    bench.run_until_paused()
    assert bench.ack(mavlink.MAV_CMD_MISSION_START) == mavlink.MAV_RESULT_ACCEPTED
    assert bench.ack(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == mavlink.MAV_RESULT_ACCEPTED
    bench.fly(2.0)
    current = [m for m in bench.telemetry if m.get_type() == "MISSION_CURRENT"]
    assert current[-1].seq >= 1, "seq 0 (home) must not be the target"
    assert current[-1].total == len(items)


def test_mavsdk_style_mission_flies_its_first_waypoint() -> None:
    # MAVSDK: no home item, frame 6, NaN yaw, current = 1 on the first.
    _home_line, *rest = _items("missions/thesis.waypoints")
    mavsdk = [
        MissionItem(
            seq=i,
            frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            command=it.command,
            current=1 if i == 0 else 0,
            param1=0.5,
            param4=math.nan,
            x=it.x,
            y=it.y,
        )
        for i, it in enumerate(rest[1:3])
    ]
    bench = Bench()
    bench.load_plan(mavsdk)
    bench.run_until_paused()
    bench.ack(mavlink.MAV_CMD_MISSION_START)
    bench.ack(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    bench.fly(40.0)
    reached = [m.seq for m in bench.telemetry if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached[:1] == [0], "MAVSDK's seq 0 is a waypoint and must be reached first"


def test_rtl_drives_home_and_loiters_there() -> None:
    bench = Bench("missions/default.toml")
    bench.run_until_paused()
    start = bench.plant.state[6:8].copy()
    bench.ack(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    bench.ack(mavlink.MAV_CMD_DO_SET_MODE, 1.0, float(Mode.MANUAL))
    for _ in range(10):
        manual = mavlink.MAVLink_manual_control_message(1, 600, 0, 0, 150, 0)
        bench.node.handle_gcs(as_received(manual, *GCS), 0.0)
        bench.fly(1.0)
    assert math.dist(bench.plant.state[6:8], start) > 5.0  # MANUAL_CONTROL drove it away
    assert bench.ack(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH) == mavlink.MAV_RESULT_ACCEPTED
    bench.fly(60.0)
    texts = [m.text for m in bench.telemetry if m.get_type() == "STATUSTEXT"]
    assert "Reached home" in texts
    # As ArduPilot Rover boats do, RTL loiters at home (LOIT_RADIUS 2 m) in its mode.
    assert bench.node.vehicle.mode is Mode.RTL
    for _ in range(30):
        bench.fly(2.0)
        assert math.dist(bench.plant.state[6:8], start) < 4.0


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_nonfinite_sensor_is_counted_and_ignored(bad: float) -> None:
    node = AutopilotNode()
    msg = mavlink.MAVLink_hil_sensor_message(
        20000, bad, 0.0, -9.81, 0.0, 0.0, 0.0, 0.2, 0.0, 0.4, 1013.0, 0.0, 0.0, 15.0, 0x1FFF, 0
    )
    assert node.handle_plant(msg) is None
    assert node.counters.bad_sensor == 1


def _persistent_node(store: StateStore) -> AutopilotNode:
    """A node started on ``store``'s state, as otter-autopilot --state-dir starts it."""
    return AutopilotNode(stored=load_state(store, default_parameter_table(VesselModel.otter())))


def _keep(node: AutopilotNode, store: StateStore) -> None:
    """What the shell does with the node's saves."""
    for event in node.drain_saves():
        store.carry_out(event)


def test_change_speed_home_and_storage_commands(tmp_path) -> None:
    store = StateStore(tmp_path / "state")
    node = _persistent_node(store)

    def ack(command: int, *params: float) -> tuple[int, list]:
        out = [o.message for o in node.handle_gcs(_cmd(command, *params), 0.0)]
        _keep(node, store)
        return out[0].result, out[1:]

    assert ack(mavlink.MAV_CMD_DO_CHANGE_SPEED, 1.0, 1.5)[0] == mavlink.MAV_RESULT_ACCEPTED
    assert node.vehicle.cruise_speed_mps == 1.5
    assert ack(mavlink.MAV_CMD_DO_CHANGE_SPEED, 1.0, 9.0)[0] == mavlink.MAV_RESULT_DENIED
    assert node.vehicle.cruise_speed_mps == 1.5
    # DO_SET_HOME at a given position, then GET_HOME_POSITION answers with it.
    result, _ = ack(mavlink.MAV_CMD_DO_SET_HOME, 0.0, 0, 0, 0, 63.44, 10.40, 0.0)
    assert result == mavlink.MAV_RESULT_ACCEPTED
    assert ack(mavlink.MAV_CMD_DO_SET_HOME, 0.0, 0, 0, 0, 95.0, 10.40, 0.0)[0] == 2  # DENIED
    # PREFLIGHT_STORAGE: write, change a value, read back from storage.
    assert ack(mavlink.MAV_CMD_PREFLIGHT_STORAGE, 1.0)[0] == mavlink.MAV_RESULT_ACCEPTED
    node.replace_parameters(node.params.table.set("WP_SPEED", 2.0))
    assert ack(mavlink.MAV_CMD_PREFLIGHT_STORAGE, 0.0)[0] == mavlink.MAV_RESULT_ACCEPTED
    assert node.params.table.get("WP_SPEED") == 1.0
    assert ack(mavlink.MAV_CMD_PREFLIGHT_STORAGE, 2.0)[0] == mavlink.MAV_RESULT_ACCEPTED
    assert store.load_home()[:2] == pytest.approx((63.44, 10.40), abs=1e-5)  # float32 params
    assert store.load_parameters() == node.params.table.to_dict()


def test_without_a_state_directory_nothing_is_kept_and_storage_commands_fail() -> None:
    node = AutopilotNode()
    out = [o.message for o in node.handle_gcs(_cmd(mavlink.MAV_CMD_PREFLIGHT_STORAGE, 1.0), 0.0)]
    assert out[0].result == mavlink.MAV_RESULT_FAILED
    node.handle_gcs(_cmd(mavlink.MAV_CMD_DO_SET_HOME, 0.0, 0, 0, 0, 63.44, 10.40, 0.0), 0.0)
    assert node.drain_saves() == []


def test_home_position_after_the_first_fix_and_guided_goto() -> None:
    bench = Bench("missions/default.toml")
    bench.run_until_paused()
    out = bench.command(mavlink.MAV_CMD_GET_HOME_POSITION)
    assert out[0].result == mavlink.MAV_RESULT_ACCEPTED and out[1].get_type() == "HOME_POSITION"
    start = bench.plant.state[6:8].copy()
    bench.ack(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    # GUIDED to a point 30 m north of home with SET_POSITION_TARGET_GLOBAL_INT.
    lat, lon = out[1].latitude, out[1].longitude
    target = mavlink.MAVLink_set_position_target_global_int_message(
        0, 1, 1, mavlink.MAV_FRAME_GLOBAL_INT, 0b110111111000, lat + 2700, lon, 0.0,
        0, 0, 0, 0, 0, 0, 0, 0,
    )  # fmt: skip
    bench.node.handle_gcs(as_received(target, *GCS), 0.0)
    assert bench.node.vehicle.mode is Mode.GUIDED
    bench.fly(60.0)
    moved = bench.plant.state[6:8] - start
    assert 26.0 < moved[0] < 32.0 and abs(moved[1]) < 3.0
    texts = [m.text for m in bench.telemetry if m.get_type() == "STATUSTEXT"]
    assert "Guided: reached target" in texts
    # GUIDED then loiters at its target (30 m north of home) instead of letting go.
    for _ in range(20):
        bench.fly(3.0)
        moved = bench.plant.state[6:8] - start
        assert math.dist(moved, (30.0, 0.0)) < 4.0
    assert bench.node.vehicle.mode is Mode.GUIDED


def test_plans_and_parameters_survive_a_restart(tmp_path) -> None:
    items = _items("missions/thesis.waypoints")
    store = StateStore(tmp_path)
    node = _persistent_node(store)
    node._on_plan_changed(MissionPlan(0, tuple(items)))  # what an accepted upload calls
    node._on_param(None)  # unknown events are ignored
    _keep(node, store)
    again = _persistent_node(StateStore(tmp_path))
    assert list(again.missions.plan(0).items) == items
    assert again.vehicle.plan.count == len(items)


def test_loiter_is_custom_mode_5_by_command_and_by_set_mode() -> None:
    node = AutopilotNode()
    out = [o.message for o in node.handle_gcs(_cmd(mavlink.MAV_CMD_DO_SET_MODE, 1.0, 5.0), 0.0)]
    [ack] = [m for m in out if m.get_type() == "COMMAND_ACK"]
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED and node.vehicle.mode is Mode.LOITER
    hb = node.heartbeat()
    assert hb.custom_mode == 5 and mavutil.mode_string_v10(hb) == "LOITER"
    node.vehicle.set_mode(Mode.HOLD)
    # the deprecated SET_MODE message, acknowledged with its message id as ArduPilot does
    msg = mavlink.MAVLink_set_mode_message(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 5)
    acks = [o.message for o in node.handle_gcs(as_received(msg, *GCS), 0.0)]
    acks = [m for m in acks if m.get_type() == "COMMAND_ACK"]
    assert [(m.command, m.result) for m in acks] == [(11, mavlink.MAV_RESULT_ACCEPTED)]
    assert node.vehicle.mode is Mode.LOITER
    msg = mavlink.MAVLink_set_mode_message(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 1)
    acks = [o.message for o in node.handle_gcs(as_received(msg, *GCS), 0.0)]
    acks = [m for m in acks if m.get_type() == "COMMAND_ACK"]
    assert [(m.command, m.result) for m in acks] == [(11, mavlink.MAV_RESULT_UNSUPPORTED)]
    assert node.vehicle.mode is Mode.LOITER
    other = mavlink.MAVLink_set_mode_message(7, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)
    node.handle_gcs(as_received(other, *GCS), 0.0)
    assert node.vehicle.mode is Mode.LOITER  # addressed to another system


def test_the_first_system_time_after_arming_is_its_step_even_while_the_plant_is_late() -> None:
    # A ground station times arming (and the mission's completion) by the first SYSTEM_TIME
    # after it: the step at which the event takes effect, the same in every run of a seed.
    # Arming between two steps (a node that answers while disarmed, or a lockstep plant's
    # first steps) waits for the next one; a plant slow to send it leaves simulated time
    # standing, and the link-clock telemetry of a standing time must not send an earlier
    # SYSTEM_TIME first.
    bench = Bench()
    bench.node = AutopilotNode(pause_when_disarmed=False)
    answer = bench.feed()
    while not bench.node.vehicle.nav_ready:
        bench.step(answer)
        answer = bench.feed()
    bench.step(answer)  # the plant has the next step, not sent yet
    assert bench.ack(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == mavlink.MAV_RESULT_ACCEPTED
    out: list[mavlink.MAVLink_message] = []
    for link_time_s in (10.0, 10.1, 11.2, 12.3):  # the node's link timers while it waits
        out += [o.message for o in bench.node.tick(link_time_s)]
    bench.telemetry.clear()
    assert bench.feed() is not None
    out += bench.telemetry
    times_ms = [m.time_boot_ms for m in out if m.get_type() == "SYSTEM_TIME"]
    assert times_ms and times_ms[0] == bench.plant.time_usec // 1000
