"""The node core when its plant falls silent, comes back, or restarts (time goes back)."""

from __future__ import annotations

from autopilot.node.node import AutopilotNode
from autopilot.node.process import TICK_S
from autopilot.vehicle.modes import Mode
from plant.hil import sensor_messages
from plant.scenario import load_scenario
from plant.sim import PlantSim

SCENARIO = "missions/thesis_case1.toml"


def _texts(node: AutopilotNode, outgoing: list | None = None) -> list[str]:
    """STATUSTEXTs among ``outgoing`` (what tick returned) and what the node holds; a long
    text's chunks joined."""
    texts: list[str] = []
    for o in [*(outgoing or []), *node.drain()]:
        if o.message.get_type() == "STATUSTEXT":
            if o.message.chunk_seq > 0:
                texts[-1] += o.message.text
            else:
                texts.append(o.message.text)
    return texts


def _ticks(node: AutopilotNode, start_s: float, end_s: float) -> list[tuple[float, str]]:
    """(link time, text) of the STATUSTEXTs of the node's timer, called every TICK_S (as
    otter-autopilot calls it) from ``start_s`` to ``end_s`` [s of link clock] with nothing
    from the plant."""
    out: list[tuple[float, str]] = []
    k = 0
    while (t := start_s + k * TICK_S) <= end_s + 1e-9:
        out += [(t, text) for text in _texts(node, node.tick(t))]
        k += 1
    return out


def _armed_node_and_plant(steps: int = 100) -> tuple[AutopilotNode, PlantSim, object, list[str]]:
    """A node armed in HOLD after ``steps`` lockstep steps, ticked every step on a link
    clock equal to simulated time; the plant's next output."""
    node = AutopilotNode()
    plant = PlantSim(load_scenario(SCENARIO))
    out = plant.initial_output
    texts: list[str] = []
    for _ in range(steps):
        answer = node.handle_plant_messages(sensor_messages(out.imu, out.gnss))
        if answer is None:  # the lockstep pause once navigation is ready: arm
            assert node.vehicle.arm().result == 0  # MAV_RESULT_ACCEPTED
            answer = node.release_actuator()
        texts += _texts(node, node.tick(plant.time_s))
        out = plant.step_commands(answer.controls[0], answer.controls[1])
    assert node.vehicle.armed
    return node, plant, out, texts


def test_a_silent_plant_is_reported_lost_after_fs_plant_timeout_and_regained():
    node, plant, out, texts = _armed_node_and_plant()
    now = plant.time_s
    assert not any("Plant" in text for text in texts)
    assert _ticks(node, now, now + 0.45) == [] and not node.vehicle.in_failsafe
    # FS_PLANT_TIMEOUT 0.5 s of link clock without a sensor step (the last tick that heard
    # one at now - 0.02), within one tick of the timer
    assert _ticks(node, now + 0.5, now + 0.55) == [
        (now + 0.5, "Plant link lost: no sensor data for 0.5 s")
    ]
    assert node.plant_link_lost and node.vehicle.in_failsafe
    assert node.heartbeat().system_status == 5  # MAV_STATE_CRITICAL
    assert _ticks(node, now + 0.6, now + 5.0) == []  # said once
    # the same plant goes on (its time continues): regained, the mode stays as it was
    answer = node.handle_plant_messages(sensor_messages(out.imu, out.gnss))
    assert answer is not None and answer.time_usec == plant.time_usec
    assert "Plant link regained" in _texts(node)
    assert not node.plant_link_lost and not node.vehicle.in_failsafe
    assert node.vehicle.mode is Mode.HOLD


def test_a_stall_of_the_autopilot_itself_does_not_make_a_late_plant_lost():
    # A loaded machine (or a paused VM) holds up the autopilot and the plant alike: the next
    # check of the timer comes 2 s after the last, before the plant's step that was due
    node, plant, out, _ = _armed_node_and_plant()
    now = plant.time_s
    assert _ticks(node, now + 2.0, now + 2.2) == []
    assert not node.plant_link_lost
    # the plant's step comes in then: answered, nothing reported
    assert node.handle_plant_messages(sensor_messages(out.imu, out.gnss)) is not None
    assert _ticks(node, now + 2.25, now + 2.6) == [] and not node.plant_link_lost
    # a plant that stays silent while the autopilot runs is lost FS_PLANT_TIMEOUT later
    # (0.5 s), however long the stall before: within 1 s
    node, plant, out, _ = _armed_node_and_plant()
    now = plant.time_s
    lost = _ticks(node, now + 2.0, now + 3.0)
    assert [text for _, text in lost] == ["Plant link lost: no sensor data for 2.4 s"]
    assert 2.3 < lost[0][0] - now < 2.5


def test_a_plant_waiting_for_our_answer_is_not_lost():
    node = AutopilotNode()
    plant = PlantSim(load_scenario(SCENARIO))
    out = plant.initial_output
    while (answer := node.handle_plant_messages(sensor_messages(out.imu, out.gnss))) is not None:
        node.tick(plant.time_s)
        out = plant.step_commands(answer.controls[0], answer.controls[1])
    # disarmed and ready: the node withholds its answer, the plant waits for it (in memory it
    # sends nothing meanwhile)
    texts = _texts(node, node.tick(plant.time_s)) + _texts(node, node.tick(plant.time_s + 30))
    assert not node.plant_link_lost
    assert not any(text.startswith("Plant link lost") for text in texts)


def test_one_old_sensor_step_is_ignored_while_the_plant_is_heard():
    node, _, _, _ = _armed_node_and_plant()
    old = PlantSim(load_scenario(SCENARIO)).initial_output  # t = 0, far in the past
    stale = node.counters.stale_sensor
    assert node.handle_plant_messages(sensor_messages(old.imu, old.gnss)) is None
    assert node.counters.stale_sensor == stale + 1
    assert _texts(node) == []


def test_a_restarted_plant_resets_navigation_holds_then_loiters_once_ready():
    node, plant, _, _ = _armed_node_and_plant()
    node.vehicle.set_mode(Mode.AUTO)  # no mission: refused, the boat stays in HOLD
    last_s = plant.time_s
    assert _ticks(node, last_s, last_s + 0.6)[-1][1].startswith("Plant link lost")
    # a new plant process: the same world from t = 0
    plant = PlantSim(load_scenario(SCENARIO))
    out = plant.initial_output
    answer = node.handle_plant_messages(sensor_messages(out.imu, out.gnss))
    assert answer is not None and answer.time_usec == 0  # its steps are answered again
    assert answer.controls[:2] == [0.0, 0.0]  # nothing flown on the old estimate
    texts = _texts(node)
    assert (
        f"Plant restarted: time went back from {last_s - 0.02:.2f} s to 0.00 s; navigation "
        "reset, HOLD" in texts
    )
    assert node.time_usec == 0 and not node.plant_link_lost
    assert node.vehicle.mode is Mode.HOLD and node.vehicle.in_failsafe
    for _ in range(50):
        out = plant.step_commands(answer.controls[0], answer.controls[1])
        answer = node.handle_plant_messages(sensor_messages(out.imu, out.gnss))
        texts += _texts(node)
        if node.vehicle.mode is Mode.LOITER:
            break
    # FS_CLEAR_ACTION 0: loiter where the boat is, once navigation is ready on the new data
    assert "Plant restart failsafe cleared: navigation ready, LOITER" in texts
    assert node.vehicle.mode is Mode.LOITER and not node.vehicle.in_failsafe
    assert node.vehicle.nav_ready


def test_a_sensor_clock_that_jumps_an_hour_ahead_restarts_navigation_holds_then_loiters():
    node, plant, out, _ = _armed_node_and_plant()
    hour_us = 3_600_000_000

    def later(out):
        gnss = (
            None if out.gnss is None else out.gnss._replace(time_usec=out.gnss.time_usec + hour_us)
        )
        return sensor_messages(out.imu._replace(time_usec=out.imu.time_usec + hour_us), gnss)

    last_s = plant.time_s - 0.02
    answer = node.handle_plant_messages(later(out))
    texts = _texts(node)
    assert (
        f"Navigation restarted: sensor time jumped from {last_s:.2f} s to "
        f"{last_s + 3600.02:.2f} s, HOLD" in texts
    )
    assert node.vehicle.mode is Mode.HOLD and node.vehicle.in_failsafe
    assert answer is not None and answer.controls[:2] == [0.0, 0.0]
    for _ in range(50):
        out = plant.step_commands(answer.controls[0], answer.controls[1])
        answer = node.handle_plant_messages(later(out))
        texts += _texts(node)
        if node.vehicle.mode is Mode.LOITER:
            break
    assert "Navigation restart failsafe cleared: navigation ready, LOITER" in texts
    assert not node.vehicle.in_failsafe and node.vehicle.nav_ready
