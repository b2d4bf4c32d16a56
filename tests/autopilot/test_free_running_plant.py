"""The node core with a plant that does not wait for its answers (a plant on the wall clock)."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from autopilot.node.node import AutopilotNode
from plant.hil import sensor_messages
from plant.scenario import load_scenario
from plant.sim import PlantSim


def _feed(node: AutopilotNode, out) -> tuple[object, list]:
    answer = node.handle_plant_messages(sensor_messages(out.imu, out.gnss))
    return answer, [o.message for o in node.drain()]


def test_a_plant_that_steps_on_unanswered_ends_the_lockstep_pause():
    plant = PlantSim(load_scenario("missions/thesis_case1.toml"))
    node = AutopilotNode()
    out = plant.initial_output
    for _ in range(500):  # lockstep until the node pauses (disarmed, navigation ready)
        answer, _ = _feed(node, out)
        if answer is None:
            break
        out = plant.step_commands(answer.controls[0], answer.controls[1])
    assert answer is None and node.plant_waits
    paused_at = node.time_usec
    # a lockstep plant repeats the step it waits on: still paused
    assert _feed(node, out)[0] is None and node.plant_waits
    # a plant on the wall clock steps on without the answer: every step is answered from now
    heard = []
    for _ in range(60):
        out = plant.step_commands(0.0, 0.0)
        answer, messages = _feed(node, out)
        assert answer is not None and answer.time_usec == node.time_usec
        assert answer.controls[:2] == [0.0, 0.0]  # disarmed: no thrust
        heard += messages
    assert not node.plant_waits and node.counters.free_running_usec == paused_at
    texts = [m.text for m in heard if m.get_type() == "STATUSTEXT"]
    assert "Plant runs on its own clock: lockstep pause off" in texts
    kinds = {m.get_type() for m in heard}
    assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "MISSION_CURRENT"} <= kinds
    assert any(m.get_type() == "HEARTBEAT" and m.system_status == mavlink.MAV_STATE_STANDBY
               for m in heard)  # fmt: skip
