"""A plant step handed to the node as message fields (the in-process runs) or as message
objects (UDP): the same values, the same handlers, the same answers and counters."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.node.node import AutopilotNode
from autopilot.vehicle.mission_items import MissionPlan
from gcs.mavlink_wire import as_received
from gcs.mission_file import read_mission_file
from plant.dock_camera import DockCamera, DockCameraParameters
from plant.hil import (
    landing_target_fields,
    sensor_messages,
    sensor_records,
)
from plant.scenario import load_scenario
from plant.sensors import ImuReading
from plant.sim import PlantSim

SCENARIO = "missions/thesis_case1.toml"
PLANT_ID = (1, 200)


def _fields(msg: mavlink2.MAVLink_message) -> list:
    return [getattr(msg, name) for name in msg.get_fieldnames()]


def test_the_fields_of_a_plant_step_are_what_the_wire_delivers():
    plant = PlantSim(load_scenario(SCENARIO))
    out = plant.initial_output
    seen = set()
    for _ in range(30):
        records = sensor_records(out.imu, out.gnss, pressure_alt_m=12.5, radar=out.radar)
        messages = sensor_messages(out.imu, out.gnss, pressure_alt_m=12.5, radar=out.radar)
        assert [r.get_type() for r in records] == [m.get_type() for m in messages]
        for record, msg in zip(records, messages, strict=True):
            # packed and parsed as the UDP autopilot gets it: float32 and integers alike
            received = as_received(msg, *PLANT_ID)
            if isinstance(record, tuple):
                assert list(record) == _fields(received) == _fields(msg)
            seen.add(record.get_type())
        out = plant.step_commands(0.3, 0.3)
    assert {"HIL_SENSOR", "HIL_GPS", "ATTITUDE"} <= seen


def test_a_landing_target_s_fields_are_what_the_wire_delivers():
    dock = load_scenario("missions/thesis_case1.toml").dock
    assert dock is not None
    camera = DockCamera(DockCameraParameters(noise=False), dock, None)
    reading = camera.observe(7_000_000, dock.north_m - 6.0, dock.east_m - 1.0, 0.0, 0.1)
    assert reading is not None
    record = landing_target_fields(reading)
    received = as_received(record.message(), *PLANT_ID)
    assert list(record) == _fields(received)


class _Twins:
    """Two nodes on one plant: one fed the fields of each step, one its messages."""

    def __init__(self) -> None:
        self.plant = PlantSim(load_scenario(SCENARIO))
        self.fast = AutopilotNode()
        self.wire = AutopilotNode()
        mission = read_mission_file("missions/thesis.waypoints").mission
        for node in (self.fast, self.wire):
            node.vehicle.set_plan(MissionPlan(0, tuple(mission)))
        self.out = self.plant.initial_output
        self.answers: list[tuple[float, float] | None] = []

    def deliver(self, imu: ImuReading | None = None) -> tuple[tuple | None, object]:
        out = self.out
        imu = out.imu if imu is None else imu
        commands = self.fast.handle_plant_step(sensor_records(imu, out.gnss, radar=out.radar))
        answer = self.wire.handle_plant_messages(
            as_received(m, *PLANT_ID) for m in sensor_messages(imu, out.gnss, radar=out.radar)
        )
        return commands, answer

    def release(self) -> tuple[tuple | None, object]:
        return self.fast.release_commands(), self.wire.release_actuator()

    def agree(self, commands: tuple | None, answer: object) -> tuple[float, float] | None:
        if commands is None:
            assert answer is None
            return None
        assert answer is not None
        assert (answer.controls[0], answer.controls[1]) == commands
        assert answer.time_usec == self.fast.time_usec == self.wire.time_usec
        return commands

    def arm_when_paused(self, commands: tuple | None, answer: object) -> tuple[float, float]:
        if commands is None and answer is None:
            for node in (self.fast, self.wire):
                assert node.vehicle.mission_start().result == mavlink2.MAV_RESULT_ACCEPTED
                assert node.vehicle.arm().result == mavlink2.MAV_RESULT_ACCEPTED
            commands, answer = self.release()
        released = self.agree(commands, answer)
        assert released is not None
        return released

    def step(self, commands: tuple[float, float]) -> None:
        self.out = self.plant.step_commands(*commands)


def _telemetry(node: AutopilotNode) -> list[tuple]:
    return [
        (o.message.get_type(), *_fields(o.message))
        for o in node.drain()
        if o.message.get_type() != "NAMED_VALUE_FLOAT" or o.message.name != b"RPLN_MS"
    ]


def test_a_flight_fed_fields_answers_as_the_flight_fed_messages():
    twins = _Twins()
    for _ in range(1500):  # 30 s: the lockstep pause, the start, the first legs
        commands = twins.arm_when_paused(*twins.deliver())
        assert _telemetry(twins.fast) == _telemetry(twins.wire)
        twins.step(commands)
    assert twins.fast.vehicle.armed and twins.fast.vehicle.mission_state.name == "ACTIVE"
    assert commands != (0.0, 0.0)
    assert twins.fast.counters == twins.wire.counters
    assert twins.fast.counters.gnss_fixes > 0


def test_a_nan_imu_sample_is_a_bad_sensor_on_both_paths_and_a_repeat_is_answered_once():
    twins = _Twins()
    for _ in range(20):
        twins.step(twins.arm_when_paused(*twins.deliver()))
    out = twins.out
    broken = out.imu._replace(accel_b=np.array([math.nan, 0.0, -9.81]))
    assert twins.deliver(broken) == (None, None)
    assert twins.fast.counters.bad_sensor == twins.wire.counters.bad_sensor == 1
    # the good sample of the same step is answered, and a repeat of it gets the same answer
    # without a second control step
    first = twins.agree(*twins.deliver())
    control_t = twins.fast.vehicle._last_control_t
    again_fast, again_wire = twins.deliver()
    assert again_fast == first and twins.agree(again_fast, again_wire) == first
    assert twins.fast.vehicle._last_control_t == control_t
    assert twins.release() == (None, None)  # answered already
    assert twins.fast.counters == twins.wire.counters


def test_a_step_from_the_past_is_stale_on_both_paths():
    twins = _Twins()
    for _ in range(20):
        twins.step(twins.arm_when_paused(*twins.deliver()))
    old = twins.out.imu._replace(time_usec=twins.out.imu.time_usec - 40_000)
    twins.deliver()
    assert twins.deliver(old) == (None, None)
    assert twins.fast.counters.stale_sensor == twins.wire.counters.stale_sensor == 1


@pytest.mark.parametrize("kind", ["HIL_SENSOR", "HIL_GPS", "ATTITUDE", "LANDING_TARGET"])
def test_a_record_s_field_names_are_the_dialect_s_in_its_order(kind: str):
    # the message is built from the record by position: a field out of place would put a
    # value under another name on the wire
    plant = PlantSim(load_scenario(SCENARIO))
    out = plant.initial_output
    while out.gnss is None:
        out = plant.step_commands(0.0, 0.0)
    dock = load_scenario(SCENARIO).dock
    camera = DockCamera(DockCameraParameters(noise=False), dock, None)
    reading = camera.observe(out.time_usec, dock.north_m - 6.0, dock.east_m - 1.0, 0.0, 0.1)
    records = [*sensor_records(out.imu, out.gnss), landing_target_fields(reading)]
    (record,) = [r for r in records if r.get_type() == kind]
    by_name = type(record.message())(**record._asdict())
    assert record.message().pack(mavlink2.MAVLink(None)) == by_name.pack(mavlink2.MAVLink(None))
    assert list(record._fields) == record.message().get_fieldnames()


def test_the_udp_plant_sends_a_record_as_the_bytes_of_its_message():
    from plant.hil_wire import encode

    plant = PlantSim(load_scenario(SCENARIO))
    out = plant.initial_output
    while out.gnss is None or out.radar is None:
        out = plant.step_commands(0.2, 0.2)
    dock = load_scenario(SCENARIO).dock
    camera = DockCamera(DockCameraParameters(noise=False), dock, None)
    reading = camera.observe(out.time_usec, dock.north_m - 6.0, dock.east_m - 1.0, 0.0, 0.1)
    records = sensor_records(out.imu, out.gnss, radar=out.radar, camera=reading)
    assert len(records) == 5
    messages = sensor_messages(out.imu, out.gnss, radar=out.radar, camera=reading)
    for seq, (record, msg) in enumerate(zip(records, messages, strict=True)):
        sent = encode(record, seq=seq, system_id=1, component_id=200)
        assert sent == encode(msg, seq=seq, system_id=1, component_id=200)
        sender = mavlink2.MAVLink(None, srcSystem=1, srcComponent=200)
        sender.seq = seq
        assert sent == msg.pack(sender)


def test_a_repeated_step_s_fix_attitude_and_radar_scan_are_handled_once_on_both_paths():
    # the plant resends a whole step when it misses the answer: the copies of its HIL_GPS,
    # ATTITUDE and OBSTACLE_DISTANCE must not reach the filter and the obstacle map again
    twins = _Twins()
    while True:
        twins.step(twins.arm_when_paused(*twins.deliver()))
        if twins.out.gnss is not None and twins.out.radar is not None:
            break
    first = twins.agree(*twins.deliver())
    fixes = twins.fast.counters.gnss_fixes
    scans = twins.fast.vehicle.avoidance.map.scans
    assert twins.agree(*twins.deliver()) == first
    for node in (twins.fast, twins.wire):
        assert node.counters.gnss_fixes == fixes
        assert node.vehicle.avoidance.map.scans == scans
        assert node.vehicle.nav.ignored_gnss_count == 0
        assert node.counters.repeated_sensor == 3  # HIL_GPS, ATTITUDE, OBSTACLE_DISTANCE
    assert twins.fast.counters == twins.wire.counters
