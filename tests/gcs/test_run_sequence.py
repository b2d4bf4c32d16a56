"""The ground station's mission sequence against the real autopilot node, in process."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from autopilot.vehicle.modes import Mode
from gcs.inprocess import run_in_process
from gcs.mission_file import read_mission_file
from gcs.run_sequence import Phase, RunPlan, RunSequence, quiet_streams
from plant.link_faults import LinkFaults
from plant.scenario import load_scenario

SCENARIO = "missions/thesis_case1.toml"


def _mission():
    return tuple(read_mission_file("missions/thesis.waypoints").mission)


def test_a_rejected_upload_ends_the_run_with_the_result_code_in_words() -> None:
    items = list(_mission())
    items[3] = dataclasses.replace(items[3], command=183)  # DO_SET_SERVO: not supported
    run = run_in_process(load_scenario(SCENARIO), RunPlan(tuple(items), streams=quiet_streams()))
    assert run.sequence.phase is Phase.FAILED
    assert "MAV_MISSION_UNSUPPORTED" in run.sequence.result.reason
    assert not run.sequence.result.completed
    assert not run.node.vehicle.armed
    assert run.node.missions.plan(0).count == 0  # the old (empty) plan stays


def test_a_mission_timeout_disarms_and_says_so() -> None:
    plan = RunPlan(_mission(), streams=quiet_streams(), timeout_s=20.0)
    run = run_in_process(load_scenario(SCENARIO), plan)
    result = run.sequence.result
    assert run.sequence.phase is Phase.FAILED
    assert result.reason == "timeout after 20 s"
    assert not run.node.vehicle.armed
    assert result.t_start_s is not None and 20.0 < run.truth[-1, 0] - result.t_start_s < 21.0


@pytest.mark.parametrize("bad", [{"WP_SPEED": 9.0}, {"NO_SUCH_PARAM": 1.0}])
def test_a_refused_parameter_stops_before_the_upload(bad: dict) -> None:
    run = run_in_process(load_scenario(SCENARIO), RunPlan(_mission(), parameters=bad))
    assert run.sequence.phase is Phase.FAILED
    assert "parameter" in run.sequence.result.reason
    assert run.node.missions.plan(0).count == 0
    assert run.node.vehicle.mode is Mode.HOLD


def test_the_result_records_chi_d_and_the_avoidance_figures_as_sent_or_parsed() -> None:
    from pymavlink.dialects.v20 import common as mavlink

    from gcs.mavlink_wire import as_received

    sequence = RunSequence(RunPlan(_mission()))
    messages = [
        mavlink.MAVLink_named_value_float_message(200, b"chi_d", 0.1),  # as the node builds it
        mavlink.MAVLink_named_value_float_message(400, b"RPLN_MS", 7.25),
        mavlink.MAVLink_named_value_float_message(600, b"RPLN_MS", 3.0),
        mavlink.MAVLink_named_value_int_message(600, b"REPLANS", 2),
        mavlink.MAVLink_named_value_float_message(800, b"u", 1.5),
    ]
    for msg in messages:
        sequence.handle(as_received(msg, 1, 1), 0.0)  # packed and parsed: str names
    sequence.handle(as_received(messages[0], 1, 1), 0.0)
    result = sequence.result
    chi_d_f32 = float(np.float32(0.1))
    assert result.chi_d == [(0.2, chi_d_f32), (0.2, chi_d_f32)]
    assert (result.replans, result.replan_ms_max) == (2, 7.25)
    bare = mavlink.MAVLink_named_value_float_message(1000, b"chi_d", 0.1)  # in memory
    bare._header = mavlink.MAVLink_header(bare.get_msgId(), 0, 0, 0, 0, 1, 1)
    sequence.handle(bare, 0.0)
    assert result.chi_d[-1] == (1.0, chi_d_f32)  # float32 as on the wire


@pytest.mark.slow
def test_over_a_faulty_in_process_link_the_plan_arrives_whole_and_the_boat_starts() -> None:
    faults = LinkFaults(loss=0.3, dup=0.1, reorder=0.1, delay_ms=20, corrupt=0.05, seed=11)
    plan = RunPlan(_mission(), streams=quiet_streams(), timeout_s=20.0)
    run = run_in_process(load_scenario(SCENARIO), plan, link_faults=faults)
    result = run.sequence.result
    assert result.reason == "timeout after 20 s"  # it flew: upload, parameters, arm, start
    stored = run.node.missions.plan(0)
    assert [i.seq for i in stored] == list(range(len(_mission())))
    assert [(i.x, i.y) for i in stored] == [(i.x, i.y) for i in _mission()]


def test_a_running_sequence_waiting_for_the_vehicle_sends_nothing_on_its_timers(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # the in-process run steps without exchanges while the sequence waits: its timers must
    # then have nothing to send
    ticks: list[tuple[bool, int]] = []
    tick = RunSequence.tick

    def recorded(self: RunSequence, now_s: float) -> list:
        waiting = self.waiting
        out = tick(self, now_s)
        ticks.append((waiting, len(out)))
        return out

    monkeypatch.setattr(RunSequence, "tick", recorded)
    plan = RunPlan(_mission(), streams=quiet_streams(), timeout_s=5.0)
    run = run_in_process(load_scenario(SCENARIO), plan)
    assert run.sequence.result.reason == "timeout after 5 s"
    assert any(waiting for waiting, _ in ticks)
    assert all(sent == 0 for waiting, sent in ticks if waiting)
