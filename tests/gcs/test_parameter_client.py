"""Tests of the GCS parameter client, alone and wired to the vehicle protocol in memory."""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"
from lossy_radio import LOSSY_RADIO, LossyRadio
from pymavlink.dialects.v20 import common as mavlink

from autopilot.vehicle.parameter_protocol import ParameterProtocol
from autopilot.vehicle.parameters import ParameterTable, default_parameter_specs
from gcs.mavlink_wire import as_received
from gcs.parameter_client import (
    Operation,
    Outcome,
    ParameterClient,
    ParameterClientError,
)

GCS = (255, 190)
VEHICLE = (1, 1)
DT_S = 0.05


@dataclass
class Link:
    """Client and vehicle joined by a lossy in-memory link (loss applied per message)."""

    loss: float
    seed: int
    vehicle: ParameterProtocol = field(
        default_factory=lambda: ParameterProtocol(
            ParameterTable(default_parameter_specs({})), system_id=1
        )
    )
    client: ParameterClient = field(default_factory=ParameterClient)
    now_s: float = 0.0
    sent_to_vehicle: int = 0

    def __post_init__(self):
        self.rng = np.random.default_rng(self.seed)

    def _lost(self) -> bool:
        return bool(self.rng.random() < self.loss)

    def run(self, step, timeout_s=60.0):
        """Deliver ``step`` and everything it causes until the operation finishes."""
        pending = list(step.send)
        while step.finished is None:
            replies = []
            for msg in pending:
                self.sent_to_vehicle += 1
                if self._lost():
                    continue
                for out in self.vehicle.handle(as_received(msg, *GCS), self.now_s):
                    replies.append(out.message)
            pending = []
            for msg in replies:
                if self._lost():
                    continue
                step = self.client.handle(as_received(msg, *VEHICLE), self.now_s)
                pending.extend(step.send)
                if step.finished is not None:
                    return step.finished
            self.now_s += DT_S
            assert self.now_s < timeout_s, "operation did not finish"
            step = self.client.tick(self.now_s)
            pending.extend(step.send)
        return step.finished


def vehicle_reply(vehicle, msg, now_s=0.0):
    return [as_received(o.message, *VEHICLE) for o in vehicle.handle(as_received(msg, *GCS), now_s)]


# -- without loss ------------------------------------------------------------------------


def test_list_get_set_without_loss():
    link = Link(loss=0.0, seed=0)
    result = link.run(link.client.start_list(0.0))
    assert (result.operation, result.outcome) == (Operation.LIST, Outcome.DONE)
    assert list(result.values) == list(link.vehicle.table.names)
    assert result.values["CRS_CTRL"].value == 2 and type(result.values["CRS_CTRL"].value) is int
    assert link.sent_to_vehicle == 1  # one PARAM_REQUEST_LIST, nothing re-requested

    got = link.run(link.client.start_get("WP_RADIUS", link.now_s))
    assert (got.outcome, got.value.value) == (Outcome.DONE, 4.0)

    done = link.run(link.client.start_set("WP_SPEED", 1.7, link.now_s))
    assert done.outcome is Outcome.DONE
    assert (
        done.value.value == pytest.approx(1.7)
        and link.vehicle.table.get("WP_SPEED") == done.value.value
    )


def test_set_refused_reports_current_value():
    link = Link(loss=0.0, seed=0)
    link.run(link.client.start_list(0.0))
    result = link.run(link.client.start_set("WP_SPEED", 9.0, link.now_s))
    assert result.outcome is Outcome.REFUSED
    assert result.value.value == pytest.approx(1.0)
    assert "vehicle refused WP_SPEED = 9; its value is 1" in result.reason


def test_a_late_echo_of_the_previous_set_is_not_taken_for_a_refusal():
    """A PARAM_SET duplicated on the way makes the vehicle echo it twice; the second echo
    arrives after the next set went out and carries the old value."""
    link = Link(loss=0.0, seed=0)
    link.run(link.client.start_list(0.0))
    first = link.client.start_set("WP_SPEED", 1.4, link.now_s)
    echoes = vehicle_reply(link.vehicle, first.send[0]) + vehicle_reply(link.vehicle, first.send[0])
    assert link.client.handle(echoes[0], link.now_s).finished.outcome is Outcome.DONE
    second = link.client.start_set("WP_SPEED", 1.5, link.now_s)
    stale = link.client.handle(echoes[1], link.now_s)
    assert stale.finished is None
    assert [m.get_type() for m in stale.send] == ["PARAM_SET"]  # asked again at once
    (echo,) = vehicle_reply(link.vehicle, second.send[0])
    done = link.client.handle(echo, link.now_s).finished
    assert (done.outcome, done.value.value) == (Outcome.DONE, pytest.approx(1.5))


def test_set_of_an_unlisted_parameter_reads_its_type_first():
    link = Link(loss=0.0, seed=0)
    result = link.run(link.client.start_set("CRS_CTRL", 0, 0.0))
    assert result.outcome is Outcome.DONE and link.vehicle.table.get("CRS_CTRL") == 0
    assert link.sent_to_vehicle == 2  # PARAM_REQUEST_READ, then PARAM_SET


def test_non_integer_for_an_integer_parameter_refused_locally():
    link = Link(loss=0.0, seed=0)
    link.run(link.client.start_get("CRS_CTRL", 0.0))
    with pytest.raises(
        ParameterClientError, match=r"expected an integer \(MAV_PARAM_TYPE 2\), got 1.5"
    ):
        link.client.start_set("CRS_CTRL", 1.5, link.now_s)
    assert not link.client.busy


def test_unknown_name_times_out_after_retries():
    link = Link(loss=0.0, seed=0)
    result = link.run(link.client.start_get("NO_SUCH", 0.0))
    assert result.outcome is Outcome.TIMEOUT
    assert result.reason == "no PARAM_VALUE for NO_SUCH after 13 PARAM_REQUEST_READ"
    assert link.sent_to_vehicle == 13
    assert 13.0 <= link.now_s < 13.3  # 1 s retry interval, 12 retries


def test_retry_schedule_of_a_get_is_one_second():
    client = ParameterClient()
    sends = [(0.0, len(client.start_get("WP_SPEED", 0.0).send))]
    t = 0.0
    finished = None
    while finished is None:
        t = round(t + 0.1, 10)
        step = client.tick(t)
        if step.send:
            sends.append((t, len(step.send)))
        finished = step.finished
    assert [s[0] for s in sends] == [float(k) for k in range(13)]
    assert finished.outcome is Outcome.TIMEOUT and t == 13.0


def test_busy_and_invalid_starts_refused():
    client = ParameterClient()
    client.start_list(0.0)
    with pytest.raises(ParameterClientError, match="expected idle, busy with list"):
        client.start_get("WP_SPEED", 0.0)
    other = ParameterClient()
    with pytest.raises(ParameterClientError, match=r"expected 1\.\.16 characters"):
        other.start_get("ABCDEFGHIJKLMNOPQ", 0.0)
    with pytest.raises(ParameterClientError, match="expected a finite value, got nan"):
        other.start_set("WP_SPEED", float("nan"), 0.0)
    with pytest.raises(ParameterClientError, match="retry_interval_s: expected a finite value > 0"):
        ParameterClient(retry_interval_s=0.0)


def test_values_from_another_system_ignored():
    client = ParameterClient()
    step = client.start_get("WP_SPEED", 0.0)
    value = mavlink.MAVLink_param_value_message(b"WP_SPEED", 2.0, 9, 53, 52)
    assert client.handle(as_received(value, 2, 1), 0.1).finished is None
    assert client.handle(as_received(value, 1, 1), 0.1).finished.value.value == 2.0
    assert step.send[0].param_index == -1


def test_count_change_during_list_fails_loudly():
    client = ParameterClient()
    client.start_list(0.0)
    first = mavlink.MAVLink_param_value_message(b"A", 1.0, 9, 3, 0)
    second = mavlink.MAVLink_param_value_message(b"B", 1.0, 9, 4, 1)
    client.handle(as_received(first, *VEHICLE), 0.0)
    result = client.handle(as_received(second, *VEHICLE), 0.0).finished
    assert result.outcome is Outcome.FAILED
    assert "param_count changed during the list: expected 3, got 4" in result.reason


def test_missing_indices_re_requested_by_index():
    vehicle = Link(loss=0.0, seed=0).vehicle
    client = ParameterClient()
    request = client.start_list(0.0).send[0]
    values = vehicle_reply(vehicle, request)
    for msg in values:
        if msg.param_index not in (5, 17):
            assert client.handle(msg, 0.1).finished is None
    step = client.tick(1.2)
    assert sorted(m.param_index for m in step.send) == [5, 17]
    assert all(m.get_type() == "PARAM_REQUEST_READ" for m in step.send)
    for msg in step.send:
        (reply,) = vehicle_reply(vehicle, msg)
        step = client.handle(reply, 1.3)
    assert step.finished.outcome is Outcome.DONE and len(step.finished.values) == 79


# -- with 30 % loss each way -------------------------------------------------------------


def test_list_get_set_with_30_percent_loss():
    link = Link(loss=0.3, seed=2024)
    listed = link.run(link.client.start_list(0.0))
    assert listed.outcome is Outcome.DONE
    assert {name: v.value for name, v in listed.values.items()} == link.vehicle.table.to_dict()
    assert link.sent_to_vehicle > 1  # missing values were re-requested

    targets = {"WP_SPEED": 2.25, "CRS_CTRL": 0, "STC_OMEGA": 12.5, "LOS_LOOKAHEAD": 6.0}
    for name, value in targets.items():
        old = link.vehicle.table.get(name)
        # as a user would: repeat a command that timed out (at most three times)
        for _ in range(3):
            result = link.run(link.client.start_set(name, value, link.now_s))
            if result.outcome is not Outcome.TIMEOUT:
                break
            # echo lost four times: the vehicle holds either value, never a third one
            assert link.vehicle.table.get(name) in (old, pytest.approx(value))
        assert result.outcome is Outcome.DONE, result.reason
        assert link.vehicle.table.get(name) == result.value.value == pytest.approx(value)
        for _ in range(3):
            got = link.run(link.client.start_get(name, link.now_s))
            if got.outcome is not Outcome.TIMEOUT:
                break
        assert got.outcome is Outcome.DONE and got.value.value == link.vehicle.table.get(name)
    refused = link.run(link.client.start_set("WP_SPEED", 0.1, link.now_s))
    assert refused.outcome in (Outcome.REFUSED, Outcome.TIMEOUT)
    assert link.vehicle.table.get("WP_SPEED") == pytest.approx(2.25)


def test_loss_statistics_over_seeds():
    """Lists always complete; with 12 retries a get fails only when 13 round trips are lost
    (0.51**13 = 2e-4); a set never leaves the vehicle with a value the client did not
    see."""
    lists_done = gets_done = sets_done = 0
    runs = 40
    for seed in range(runs):
        link = Link(loss=0.3, seed=seed)
        lists_done += link.run(link.client.start_list(0.0)).outcome is Outcome.DONE
        gets_done += (
            link.run(link.client.start_get("DOCK_SPEED", link.now_s)).outcome is Outcome.DONE
        )
        result = link.run(link.client.start_set("DOCK_SPEED", 0.3, link.now_s))
        if result.outcome is Outcome.DONE:
            sets_done += 1
            assert link.vehicle.table.get("DOCK_SPEED") == result.value.value
        else:
            assert result.outcome is Outcome.TIMEOUT
    assert lists_done == runs
    assert gets_done >= runs - 1
    assert sets_done >= runs - 1


def test_the_lossy_radio_of_the_udp_test_loses_no_list_and_no_set_in_200():
    """The lossy UDP test's script in memory: twenty seeds of ten rounds, each a full list
    and a set, as ``otter-gcs param set`` does them. Among these seeds is a list whose last
    missing value 11 tries lose."""
    failed = []
    for seed in range(40, 60):
        vehicle = ParameterProtocol(ParameterTable(default_parameter_specs({})), system_id=1)
        radio = LossyRadio(LOSSY_RADIO.format(seed=seed), vehicle)
        for k in range(10):
            client = ParameterClient()
            listed = over_the_radio(radio, client, client.start_list(radio.now_s))
            value = 1.0 + 0.1 * k
            done = over_the_radio(radio, client, client.start_set("WP_SPEED", value, radio.now_s))
            if listed.outcome is not Outcome.DONE or done.outcome is not Outcome.DONE:
                failed.append((seed, k, listed.reason, done.reason))
            elif vehicle.table.get("WP_SPEED") != pytest.approx(value):
                failed.append((seed, k, "vehicle holds", vehicle.table.get("WP_SPEED")))
    assert failed == []


def over_the_radio(radio, client, start):
    """Run the client's operation begun by ``start`` over ``radio`` to its result."""
    result = []

    def step(msg, now_s):
        taken = client.tick(now_s) if msg is None else client.handle(msg, now_s)
        if taken.finished is not None:
            result.append(taken.finished)
        return taken.send

    radio.operate(start.send, step, lambda: bool(result) or not client.busy)
    return result[0]
