"""Tests of the vehicle's mission-protocol state machine, driven by a scripted GCS.

Every message goes through ``as_received`` (packed and parsed by pymavlink), so the
vehicle sees real headers and wire precision.
"""

import math
import os

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink

from autopilot.vehicle.mission_items import MissionItem, MissionPlan
from autopilot.vehicle.mission_transfer import (
    Idle,
    MissionTransfer,
    Receiving,
    Sending,
    TransferTiming,
)
from gcs.mavlink_wire import as_received

GCS = (255, 230)  # MAVProxy's identity
OTHER = (254, 190)
VEHICLE = (1, 1)
MISSION, FENCE, RALLY = 0, 1, 2
LAT0, LON0 = 634_300_000, 103_900_000


def wp(seq, frame=6, mission_type=MISSION, **kw):
    kw.setdefault("x", LAT0 + 1000 * seq)
    kw.setdefault("y", LON0)
    return MissionItem(seq, frame, 16, mission_type=mission_type, **kw)


def plan_items(n, first_frame=6):
    return [wp(0, frame=first_frame)] + [wp(i, param2=2.0, param4=math.nan) for i in range(1, n)]


class Gcs:
    """A scripted ground station: builds messages as received from its identity."""

    def __init__(self, vehicle, ident=GCS):
        self.vehicle = vehicle
        self.ident = ident
        self.now = 0.0

    def send(self, msg, dt=0.01):
        self.now += dt
        out = self.vehicle.handle(as_received(msg, *self.ident), self.now)
        return [as_received(o.message, *VEHICLE) for o in out], [o.target for o in out]

    def count(self, n, mission_type=MISSION):
        return self.send(mavlink.MAVLink_mission_count_message(1, 1, n, mission_type))[0]

    def item(self, item):
        return self.send(item.to_message(1, 1))[0]

    def request_list(self, mission_type=MISSION):
        return self.send(mavlink.MAVLink_mission_request_list_message(1, 1, mission_type))[0]

    def request(self, seq, mission_type=MISSION, legacy=False):
        if legacy:
            msg = mavlink.MAVLink_mission_request_message(1, 1, seq, mission_type)
        else:
            msg = mavlink.MAVLink_mission_request_int_message(1, 1, seq, mission_type)
        return self.send(msg)[0]

    def upload(self, items, mission_type=MISSION):
        replies = self.count(len(items), mission_type)
        for _ in items:
            assert replies[-1].get_type() == "MISSION_REQUEST_INT", replies
            replies = self.item(items[replies[-1].seq])
        return replies


def only(replies, kind):
    assert [r.get_type() for r in replies] == [kind], [r.get_type() for r in replies]
    return replies[0]


@pytest.fixture
def accepted():
    return []


@pytest.fixture
def vehicle(accepted):
    return MissionTransfer(*VEHICLE, on_plan_changed=accepted.append)


def test_upload_requests_each_item_addressed_to_the_sender_and_acks(vehicle, accepted):
    gcs = Gcs(vehicle)
    replies, targets = gcs.send(mavlink.MAVLink_mission_count_message(1, 1, 3, MISSION))
    request = only(replies, "MISSION_REQUEST_INT")
    assert targets == [GCS]
    assert (request.target_system, request.target_component, request.seq) == (255, 230, 0)
    assert request.get_srcSystem() == 1 and request.mission_type == MISSION
    items = plan_items(3)
    reply = only(gcs.item(items[0]), "MISSION_REQUEST_INT")
    assert reply.seq == 1
    gcs.item(items[1])
    ack = only(gcs.item(items[2]), "MISSION_ACK")
    assert (ack.type, ack.mission_type, ack.target_system) == (mavlink.MAV_MISSION_ACCEPTED, 0, 255)
    assert vehicle.plan(MISSION).items == tuple(items)
    assert accepted == [MissionPlan(MISSION, items)]
    assert isinstance(vehicle.state, Idle)


@pytest.mark.parametrize("mission_type", [FENCE, RALLY])
def test_fence_and_rally_uploads_echo_their_mission_type(vehicle, mission_type):
    command = 5004 if mission_type == FENCE else 5100
    items = [
        MissionItem(i, 0, command, param1=30.0, x=LAT0, y=LON0 + i, mission_type=mission_type)
        for i in range(2)
    ]
    ack = only(Gcs(vehicle).upload(items, mission_type), "MISSION_ACK")
    assert (ack.type, ack.mission_type) == (0, mission_type)
    assert vehicle.plan(mission_type).items == tuple(items)
    assert vehicle.plan(MISSION).count == 0


def test_legacy_mission_item_is_accepted(vehicle):
    gcs = Gcs(vehicle)
    gcs.count(1)
    legacy = mavlink.MAVLink_mission_item_message(
        1, 1, 0, 3, 16, 1, 1, 0, 0, 0, 0, 63.43, 10.39, 0.0, 0
    )
    ack = only(gcs.send(legacy)[0], "MISSION_ACK")
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED
    assert abs(vehicle.plan(MISSION)[0].x - 634_300_000) < 50


def upload_expecting_error(vehicle, items, count=None):
    gcs = Gcs(vehicle)
    replies = gcs.count(len(items) if count is None else count)
    for item in items:
        replies = gcs.item(item)
    return replies


@pytest.mark.parametrize(
    ("bad_item", "code", "text"),
    [
        (MissionItem(3, 2, 183), mavlink.MAV_MISSION_UNSUPPORTED, "seq 3: command 183"),
        (wp(3, x=1_000_000_000), mavlink.MAV_MISSION_INVALID_PARAM5_X, "latitude 100.0000000"),
        (wp(3, frame=1), mavlink.MAV_MISSION_UNSUPPORTED_FRAME, "frame 1"),
    ],
)
def test_a_refused_upload_acks_the_code_and_keeps_the_old_plan(
    vehicle, accepted, bad_item, code, text
):
    Gcs(vehicle).upload(plan_items(2))
    old = vehicle.plan(MISSION)
    accepted.clear()
    replies = upload_expecting_error(vehicle, [*plan_items(3), bad_item])
    assert [r.get_type() for r in replies] == ["STATUSTEXT", "MISSION_ACK"]
    assert text in replies[0].text
    assert replies[1].type == code
    assert vehicle.plan(MISSION) == old and accepted == []


def test_an_item_beyond_the_count_is_invalid_sequence(vehicle):
    Gcs(vehicle).upload(plan_items(2))
    old = vehicle.plan(MISSION)
    gcs = Gcs(vehicle)
    gcs.count(4)
    gcs.item(wp(0))
    ack = only(gcs.item(wp(5))[-1:], "MISSION_ACK")
    assert ack.type == mavlink.MAV_MISSION_INVALID_SEQUENCE
    assert vehicle.plan(MISSION) == old


def test_out_of_order_and_duplicate_items_are_dropped_and_rerequested(vehicle):
    gcs = Gcs(vehicle)
    gcs.count(3)
    gcs.item(wp(0))
    assert only(gcs.item(wp(2)), "MISSION_REQUEST_INT").seq == 1  # early: dropped
    assert only(gcs.item(wp(0)), "MISSION_REQUEST_INT").seq == 1  # duplicate: dropped
    assert vehicle.state.items == (wp(0),)
    gcs.item(wp(1))
    assert only(gcs.item(wp(2)), "MISSION_ACK").type == 0
    assert vehicle.plan(MISSION).items == (wp(0), wp(1), wp(2))


def test_a_second_sender_is_denied_and_the_first_upload_continues(vehicle):
    first, second = Gcs(vehicle), Gcs(vehicle, OTHER)
    first.count(2)
    first.item(wp(0))
    for msg in (
        mavlink.MAVLink_mission_count_message(1, 1, 5, MISSION),
        mavlink.MAVLink_mission_clear_all_message(1, 1, FENCE),
        wp(1).to_message(1, 1),
    ):
        replies, targets = second.send(msg)
        ack = only(replies, "MISSION_ACK")
        assert ack.type == mavlink.MAV_MISSION_DENIED and targets == [OTHER]
        assert ack.target_system == 254
    # the second station may still read the stored plan while the first one uploads
    assert vehicle.plan(MISSION).count == 0
    ack = only(first.item(wp(1)), "MISSION_ACK")
    assert ack.type == 0 and vehicle.plan(MISSION).count == 2
    assert vehicle.plan(FENCE).count == 0


def test_repeated_count_from_the_partner_restarts_the_upload(vehicle):
    gcs = Gcs(vehicle)
    gcs.count(3)
    gcs.item(wp(0))
    request = only(gcs.count(2), "MISSION_REQUEST_INT")
    assert request.seq == 0 and vehicle.state.count == 2
    gcs.item(wp(0))
    assert only(gcs.item(wp(1)), "MISSION_ACK").type == 0
    assert vehicle.plan(MISSION).count == 2


def test_count_zero_clears_and_too_many_is_no_space(vehicle, accepted):
    gcs = Gcs(vehicle)
    gcs.upload(plan_items(3))
    ack = only(gcs.count(0), "MISSION_ACK")
    assert ack.type == 0 and vehicle.plan(MISSION).count == 0
    assert accepted[-1] == MissionPlan(MISSION)
    Gcs(vehicle).upload(plan_items(2))
    replies = gcs.count(501)
    assert replies[-1].type == mavlink.MAV_MISSION_NO_SPACE
    assert "501 items, at most 500" in replies[0].text
    assert vehicle.plan(MISSION).count == 2


def test_unknown_mission_type_is_unsupported(vehicle):
    ack = only(Gcs(vehicle).count(3, mission_type=7), "MISSION_ACK")
    assert (ack.type, ack.mission_type) == (mavlink.MAV_MISSION_UNSUPPORTED, 7)


def test_item_timeouts_rerequest_then_cancel_and_keep_the_old_plan(vehicle):
    Gcs(vehicle).upload(plan_items(2))
    old = vehicle.plan(MISSION)
    gcs = Gcs(vehicle)
    gcs.now = 100.0
    gcs.count(3)  # at t = 100.01
    # first item: a mission item, re-requested every 250 ms (spec), 20 times (5 s)
    resent = []
    t = 100.0
    while isinstance(vehicle.state, Receiving) and vehicle.state.next_seq == 0 and t < 120:
        t += 0.001
        resent += [(t, o.message) for o in vehicle.tick(t)]
    times = [when for when, _ in resent]
    assert [m.get_type() for _, m in resent] == ["MISSION_REQUEST_INT"] * 20 + ["MISSION_ACK"]
    assert times[0] == pytest.approx(100.01 + 0.25, abs=0.003)
    assert times[-1] - times[0] == pytest.approx(20 * 0.25, abs=0.03)
    assert resent[-1][1].type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert vehicle.plan(MISSION) == old and isinstance(vehicle.state, Idle)


def test_once_items_flow_the_retry_budget_is_20_at_250_ms(vehicle):
    gcs = Gcs(vehicle)
    gcs.count(3)
    gcs.item(wp(0))
    start = gcs.now
    out = []
    t = start
    while not out or out[-1].message.get_type() != "MISSION_ACK":
        t += 0.001
        out += vehicle.tick(t)
    requests = [o for o in out if o.message.get_type() == "MISSION_REQUEST_INT"]
    assert len(requests) == 20 and {r.message.seq for r in requests} == {1}
    assert t - start == pytest.approx(21 * 0.25, abs=0.03)  # 5.25 s of silence


def test_lost_final_ack_is_repeated_when_the_last_item_comes_again(vehicle):
    gcs = Gcs(vehicle)
    items = plan_items(2)
    gcs.upload(items)
    again = only(gcs.item(items[-1]), "MISSION_ACK")
    assert again.type == mavlink.MAV_MISSION_ACCEPTED
    assert Gcs(vehicle, OTHER).item(items[-1]) == []  # not its upload: nothing to repeat


def test_partner_ack_cancels_its_upload(vehicle):
    gcs = Gcs(vehicle)
    gcs.count(3)
    gcs.send(mavlink.MAVLink_mission_ack_message(1, 1, 15, MISSION))
    assert isinstance(vehicle.state, Idle)
    assert vehicle.tick(50.0) == []


def test_a_late_accepted_ack_of_a_download_does_not_cancel_the_upload(vehicle, accepted):
    gcs = Gcs(vehicle)
    items = plan_items(3)
    replies = gcs.count(3)
    replies = gcs.item(items[0])
    # the ACK that ended an earlier download, delivered late (or twice) by a poor link
    assert gcs.send(mavlink.MAVLink_mission_ack_message(1, 1, 0, MISSION))[0] == []
    assert only(replies, "MISSION_REQUEST_INT").seq == 1
    gcs.item(items[1])
    assert only(gcs.item(items[2]), "MISSION_ACK").type == mavlink.MAV_MISSION_ACCEPTED
    assert vehicle.plan(MISSION).count == 3


def test_download_answers_requests_with_items_verbatim_and_does_not_wait_for_ack(vehicle):
    mavproxy_style = [wp(0, frame=0, z=12.0, current=1), *plan_items(3)[1:]]
    mavproxy_style[1] = wp(1, frame=3)
    Gcs(vehicle).upload(mavproxy_style)
    gcs = Gcs(vehicle, OTHER)
    count = only(gcs.request_list(), "MISSION_COUNT")
    assert (count.count, count.target_system, count.mission_type) == (3, 254, 0)
    assert isinstance(vehicle.state, Sending)
    got = [MissionItem.from_message(only(gcs.request(0), "MISSION_ITEM_INT"))]
    got.append(MissionItem.from_message(only(gcs.request(1, legacy=True), "MISSION_ITEM_INT")))
    got.append(MissionItem.from_message(only(gcs.request(2), "MISSION_ITEM_INT")))
    assert got == mavproxy_style
    assert [i.frame for i in got] == [0, 3, 6]
    assert isinstance(vehicle.state, Idle)  # MAVProxy sends no final ACK
    late = only(gcs.request(1), "MISSION_ITEM_INT")  # a late re-request is still answered
    assert late.seq == 1
    assert only(gcs.request(3), "MISSION_ACK").type == mavlink.MAV_MISSION_INVALID_SEQUENCE


def test_download_of_an_empty_plan_and_a_stalled_download_times_out(vehicle):
    gcs = Gcs(vehicle)
    assert only(gcs.request_list(FENCE), "MISSION_COUNT").count == 0
    assert isinstance(vehicle.state, Idle)
    gcs.upload(plan_items(2))
    gcs.request_list()
    gcs.request(0)
    assert isinstance(vehicle.state, Sending)
    vehicle.tick(gcs.now + 8.9)
    assert isinstance(vehicle.state, Sending)
    vehicle.tick(gcs.now + 9.1)  # 6 x 1.5 s without a request
    assert isinstance(vehicle.state, Idle)


def test_a_download_does_not_block_a_new_upload(vehicle):
    Gcs(vehicle).upload(plan_items(2))
    Gcs(vehicle, OTHER).request_list()
    request = only(Gcs(vehicle).count(1), "MISSION_REQUEST_INT")
    assert request.seq == 0 and isinstance(vehicle.state, Receiving)


def test_clear_all_by_type_and_all_types(vehicle, accepted):
    gcs = Gcs(vehicle)
    gcs.upload(plan_items(2))
    fence = [MissionItem(0, 0, 5004, param1=10.0, x=LAT0, y=LON0, mission_type=FENCE)]
    gcs.upload(fence, FENCE)
    ack = only(gcs.send(mavlink.MAVLink_mission_clear_all_message(1, 1, FENCE))[0], "MISSION_ACK")
    assert (ack.type, ack.mission_type) == (0, FENCE)
    assert vehicle.plan(FENCE).count == 0 and vehicle.plan(MISSION).count == 2
    ack = only(gcs.send(mavlink.MAVLink_mission_clear_all_message(1, 1, 255))[0], "MISSION_ACK")
    assert (ack.type, ack.mission_type) == (0, 255)
    assert [vehicle.plan(t).count for t in (0, 1, 2)] == [0, 0, 0]
    assert [p.mission_type for p in accepted[-3:]] == [0, 1, 2]


def test_messages_for_another_system_or_component_are_ignored(vehicle):
    gcs = Gcs(vehicle)
    assert gcs.send(mavlink.MAVLink_mission_count_message(2, 1, 3, 0))[0] == []
    assert gcs.send(mavlink.MAVLink_mission_count_message(1, 5, 3, 0))[0] == []
    assert only(
        gcs.send(mavlink.MAVLink_mission_count_message(1, 0, 1, 0))[0], "MISSION_REQUEST_INT"
    )
    assert gcs.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))[0] == []


def test_a_failing_plan_callback_leaves_the_stored_plan_alone():
    def refuse(plan):
        raise OSError("disk full")

    vehicle = MissionTransfer(*VEHICLE, on_plan_changed=refuse)
    gcs = Gcs(vehicle)
    gcs.count(1)
    with pytest.raises(OSError, match="disk full"):
        gcs.item(wp(0))
    assert vehicle.plan(MISSION).count == 0


def test_initial_plans_and_bad_configuration():
    stored = MissionPlan(RALLY, [MissionItem(0, 3, 5100, x=LAT0, y=LON0, mission_type=RALLY)])
    vehicle = MissionTransfer(*VEHICLE, plans={RALLY: stored})
    assert vehicle.plan(RALLY) == stored
    with pytest.raises(ValueError, match=r"plans\[1\] has mission_type 2"):
        MissionTransfer(*VEHICLE, plans={FENCE: stored})
    with pytest.raises(ValueError, match="item_timeout_s must be finite and > 0, got 0"):
        TransferTiming(item_timeout_s=0)
    with pytest.raises(ValueError, match="max_retries must be an int >= 0, got -1"):
        TransferTiming(max_retries=-1)


def test_as_received_gives_a_real_header_and_leaves_the_original_alone():
    msg = mavlink.MAVLink_mission_count_message(1, 1, 4, 2)
    received = as_received(msg, 42, 7)
    assert (received.get_srcSystem(), received.get_srcComponent()) == (42, 7)
    assert (received.count, received.mission_type) == (4, 2)
    assert received is not msg and msg.get_srcSystem() != 42
