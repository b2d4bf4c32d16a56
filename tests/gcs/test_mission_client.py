"""The GCS mission client against the real vehicle state machine, over an in-memory link.

The link packs every message with the sender's identity and parses it back (real pymavlink
framing), and can drop, duplicate and delay (so reorder) messages from a seeded generator.
"""

import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"
from lossy_radio import LOSSY_RADIO, LossyRadio
from pymavlink.dialects.v20 import common as mavlink

from autopilot.vehicle.mission_items import MissionItem
from autopilot.vehicle.mission_transfer import MissionTransfer
from gcs.mavlink_wire import as_received
from gcs.mission_client import (
    GROUND_STATION_TIMING,
    ClearDone,
    DownloadDone,
    MissionClient,
    MissionTransferError,
    UploadDone,
    describe_mission_result,
)
from gcs.mission_file import read_mission_file

REPO = Path(__file__).resolve().parents[2]
VEHICLE = (1, 1)
GCS = (255, 190)
MISSION, FENCE, RALLY = 0, 1, 2
LAT0, LON0 = 634_300_000, 103_900_000


@dataclass
class Link:
    """In-memory lossy link on a virtual clock; a message goes to its Outgoing target."""

    rng: np.random.Generator
    loss: float = 0.0
    duplicate: float = 0.0
    delay_s: tuple[float, float] = (0.002, 0.002)
    queue: list = field(default_factory=list)
    sent: int = 0

    def send(self, outgoing, source, now_s):
        for out in outgoing:
            self.sent += 1
            copies = 2 if self.rng.random() < self.duplicate else 1
            for _ in range(copies):
                if self.rng.random() < self.loss:
                    continue
                when = now_s + self.rng.uniform(*self.delay_s)
                wire = as_received(out.message, *source)
                self.queue.append((when, self.sent, out.target, wire))

    def due(self, now_s):
        ready = sorted((e for e in self.queue if e[0] <= now_s), key=lambda e: e[:2])
        self.queue = [e for e in self.queue if e[0] > now_s]
        return [(target, msg) for _, _, target, msg in ready]


class Bench:
    """A vehicle core and any number of clients wired through one Link."""

    def __init__(self, seed=0, **link):
        self.link = Link(np.random.default_rng(seed), **link)
        self.vehicle = MissionTransfer(*VEHICLE)
        self.clients = {}
        self.now = 0.0

    def client(self, ident=GCS):
        self.clients[ident] = MissionClient(*ident, *VEHICLE)
        return self.clients[ident]

    def start(self, client, outgoing):
        self.link.send(outgoing, (client.system_id, client.component_id), self.now)

    def run(self, until, duration_s=120.0, dt=0.005):
        end = self.now + duration_s
        while not until() and self.now < end:
            self.now += dt
            for target, msg in self.link.due(self.now):
                if target == VEHICLE:
                    self.link.send(self.vehicle.handle(msg, self.now), VEHICLE, self.now)
                elif target in self.clients:
                    client = self.clients[target]
                    self.link.send(client.handle(msg, self.now), target, self.now)
            self.link.send(self.vehicle.tick(self.now), VEHICLE, self.now)
            for ident, client in self.clients.items():
                self.link.send(client.tick(self.now), ident, self.now)

    def operate(self, client, start_fn, duration_s=120.0):
        self.start(client, start_fn())
        self.run(lambda: client.finished, duration_s)
        return client.result()


def mavproxy_mission():
    home = MissionItem(0, 0, 16, current=1, x=LAT0, y=LON0, z=12.0)
    items = [home] + [
        MissionItem(i, 3, 16, x=LAT0 + 2000 * i, y=LON0 + 1500 * i, z=0.0) for i in range(1, 12)
    ]
    items.append(MissionItem(12, 2, 178, param1=1, param2=1.2))
    items.append(MissionItem(13, 3, 21, param4=185.5, x=LAT0 + 30_000, y=LON0 + 100, z=0.0))
    return items


def mavsdk_mission():
    return [
        MissionItem(i, 6, 16, current=int(i == 0), param1=0.5, param2=2.0, param4=math.nan,
                    x=LAT0 + 3000 * i, y=LON0 - 700 * i, z=1.0)
        for i in range(6)
    ]  # fmt: skip


def fence():
    items = [
        MissionItem(i, 0, 5001, param1=4, x=LAT0 + d[0], y=LON0 + d[1], mission_type=FENCE)
        for i, d in enumerate([(-9000, -9000), (-9000, 40000), (40000, 40000), (40000, -9000)])
    ]
    items.append(MissionItem(4, 0, 5004, param1=15.0, x=LAT0 + 10_000, y=LON0, mission_type=FENCE))
    return items


def rally():
    return [
        MissionItem(i, 3, 5100, x=LAT0 - 100 * i, y=LON0, z=0.0, mission_type=RALLY)
        for i in range(3)
    ]


CASES = [
    ("mavproxy", MISSION, mavproxy_mission),
    ("mavsdk", MISSION, mavsdk_mission),
    ("fence", FENCE, fence),
    ("rally", RALLY, rally),
]


def upload_then_download(bench, mission_type, items):
    client = bench.client()
    done = bench.operate(client, lambda: client.start_upload(items, mission_type, bench.now))
    assert done == UploadDone(mission_type, len(items))
    client = bench.client()
    got = bench.operate(client, lambda: client.start_download(mission_type, bench.now))
    assert isinstance(got, DownloadDone) and got.mission_type == mission_type
    return got.items


@pytest.mark.parametrize(("name", "mission_type", "make"), CASES, ids=[c[0] for c in CASES])
def test_upload_then_download_returns_the_same_items(name, mission_type, make):
    bench = Bench()
    items = make()
    assert upload_then_download(bench, mission_type, items) == tuple(items)
    assert bench.vehicle.plan(mission_type).items == tuple(items)
    # the other types are untouched
    assert sum(bench.vehicle.plan(t).count for t in (0, 1, 2)) == len(items)


def test_home_rule_on_the_stored_plans():
    bench = Bench()
    upload_then_download(bench, MISSION, mavproxy_mission())
    assert bench.vehicle.plan(MISSION).home_item == mavproxy_mission()[0]
    upload_then_download(bench, MISSION, mavsdk_mission())
    assert bench.vehicle.plan(MISSION).home_item is None
    assert len(bench.vehicle.plan(MISSION).nav_items) == 6


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize(("name", "mission_type", "make"), CASES, ids=[c[0] for c in CASES])
def test_30_percent_loss_with_duplicates_and_reordering_still_transfers(
    seed, name, mission_type, make
):
    bench = Bench(seed, loss=0.3, duplicate=0.1, delay_s=(0.001, 0.08))
    items = make()
    assert upload_then_download(bench, mission_type, items) == tuple(items)
    assert bench.link.sent > 2 * 2 * len(items)  # retries did happen


def test_rejected_upload_names_the_code_and_the_vehicle_detail_and_keeps_the_old_plan():
    bench = Bench()
    upload_then_download(bench, MISSION, mavsdk_mission())
    old = bench.vehicle.plan(MISSION)
    bad = mavproxy_mission()
    bad[3] = MissionItem(3, 2, 183)  # DO_SET_SERVO: not a boat mission command here
    client = bench.client()
    with pytest.raises(MissionTransferError) as info:
        bench.operate(client, lambda: client.start_upload(bad, MISSION, bench.now))
    message = str(info.value)
    assert (
        "vehicle rejected the mission: MAV_MISSION_UNSUPPORTED (Command is not supported.)"
        in message
    )
    assert "seq 3: command 183 is not supported" in message
    assert info.value.result_code == mavlink.MAV_MISSION_UNSUPPORTED
    assert bench.vehicle.plan(MISSION) == old
    client = bench.client()  # the next download still gives the old plan
    got = bench.operate(client, lambda: client.start_download(MISSION, bench.now))
    assert got.items == tuple(mavsdk_mission())


@pytest.mark.parametrize(
    ("change", "code_name"),
    [
        (lambda p: p.__setitem__(2, MissionItem(2, 3, 16, x=1_000_000_000, y=LON0)),
         "MAV_MISSION_INVALID_PARAM5_X"),
        (lambda p: p.__setitem__(2, MissionItem(2, 3, 16, x=LAT0, y=LON0, param4=999.0)),
         "MAV_MISSION_INVALID_PARAM4"),
    ],
)  # fmt: skip
def test_other_refusals_are_reported_in_words(change, code_name):
    bench = Bench()
    items = mavproxy_mission()
    change(items)
    client = bench.client()
    with pytest.raises(MissionTransferError, match=code_name):
        bench.operate(client, lambda: client.start_upload(items, MISSION, bench.now))
    assert bench.vehicle.plan(MISSION).count == 0


def test_a_second_client_uploading_meanwhile_is_denied_and_the_first_completes():
    bench = Bench()
    first, second = bench.client(GCS), bench.client((254, 191))
    bench.start(first, first.start_upload(mavproxy_mission(), MISSION, bench.now))
    bench.run(lambda: bench.vehicle.state.__class__.__name__ == "Receiving")
    bench.start(second, second.start_upload(mavsdk_mission(), MISSION, bench.now))
    bench.run(lambda: first.finished and second.finished, duration_s=30)
    with pytest.raises(MissionTransferError, match=r"MAV_MISSION_DENIED \(Not accepting any"):
        second.result()
    assert first.result() == UploadDone(MISSION, 14)
    assert bench.vehicle.plan(MISSION).items == tuple(mavproxy_mission())


def test_clear_one_type_and_all_types():
    bench = Bench()
    upload_then_download(bench, FENCE, fence())
    upload_then_download(bench, RALLY, rally())
    client = bench.client()
    assert bench.operate(client, lambda: client.start_clear(FENCE, bench.now)) == ClearDone(FENCE)
    assert bench.vehicle.plan(FENCE).count == 0 and bench.vehicle.plan(RALLY).count == 3
    client = bench.client()
    assert bench.operate(client, lambda: client.start_clear(255, bench.now)) == ClearDone(255)
    assert bench.vehicle.plan(RALLY).count == 0
    client = bench.client()
    assert bench.operate(client, lambda: client.start_download(RALLY, bench.now)) == DownloadDone(
        RALLY, ()
    )


def test_no_vehicle_means_a_timeout_after_20_retries_of_1_5_s():
    client = MissionClient(*GCS, *VEHICLE)
    sent = client.start_upload(mavsdk_mission(), MISSION, 0.0)
    t = 0.0
    while not client.finished:
        t += 0.001
        sent += client.tick(t)
    assert [o.message.get_type() for o in sent] == ["MISSION_COUNT"] * 21
    assert t == pytest.approx(21 * 1.5, abs=0.01)
    with pytest.raises(MissionTransferError, match="no answer from vehicle 1/1 after 20 retries"):
        client.result()


def vehicle_says(msg):
    return as_received(msg, *VEHICLE)


def request(seq, mission_type=MISSION):
    return vehicle_says(mavlink.MAVLink_mission_request_int_message(*GCS, seq, mission_type))


def test_requests_are_answered_in_any_order_and_a_stale_ack_is_ignored():
    client = MissionClient(*GCS, *VEHICLE)
    items = mavsdk_mission()
    client.start_upload(items, MISSION, 0.0)
    ack = vehicle_says(mavlink.MAVLink_mission_ack_message(*GCS, 0, MISSION))
    assert client.handle(ack, 0.1) == [] and client.busy  # nothing sent yet: not ours
    for seq in (0, 1, 0, 2, 1, 3):
        (out,) = client.handle(request(seq), 0.2)
        assert out.message.get_type() == "MISSION_ITEM_INT" and out.message.seq == seq
        assert MissionItem.from_message(vehicle_says(out.message)) == items[seq]
    assert client.handle(ack, 0.3) == [] and client.busy  # 4 and 5 not asked for yet
    # a reply of another mission type or from another system is ignored
    assert client.handle(request(4, FENCE), 0.4) == []
    other = as_received(mavlink.MAVLink_mission_request_int_message(*GCS, 4, 0), 7, 1)
    assert client.handle(other, 0.4) == []
    for seq in (4, 5):
        client.handle(request(seq), 0.35)
    assert client.handle(ack, 0.4) == [] and client.result() == UploadDone(MISSION, 6)


def test_a_request_further_ahead_than_the_next_item_is_a_late_copy_and_not_answered():
    """The vehicle never got this upload's MISSION_COUNT, and a late request for the last item
    of the upload before arrives: answering it would take the client past its COUNT, and the
    vehicle, holding the earlier plan, would ACK each item again until the client gave up."""
    client = MissionClient(*GCS, *VEHICLE)
    client.start_upload(mavsdk_mission(), MISSION, 0.0)
    assert client.handle(request(5), 0.1) == []
    accepted = vehicle_says(mavlink.MAVLink_mission_ack_message(*GCS, 0, MISSION))
    assert client.handle(accepted, 0.1) == [] and client.busy  # the earlier upload's ACK
    assert [o.message.get_type() for o in client.tick(1.5)] == ["MISSION_COUNT"]
    (out,) = client.handle(request(0), 1.6)
    assert out.message.seq == 0
    assert client.handle(request(2), 1.7) == []  # item 1 not asked for yet
    (out,) = client.handle(request(1), 1.7)
    assert out.message.seq == 1


def test_a_late_request_for_an_earlier_item_is_answered_but_the_furthest_is_resent():
    """Requests for 4 and a late copy of the one for 3 arrive; the vehicle stores the plan and
    its ACK is lost: the re-send on the timeout is item 4, which the vehicle ACKs again."""
    client = MissionClient(*GCS, *VEHICLE)
    items = mavsdk_mission()[:5]
    client.start_upload(items, MISSION, 0.0)
    for seq in range(5):
        client.handle(request(seq), 0.1 * (seq + 1))
    (out,) = client.handle(request(3), 0.55)
    assert out.message.seq == 3
    (resent,) = client.tick(0.55 + GROUND_STATION_TIMING.item_timeout_s)
    assert resent.message.get_type() == "MISSION_ITEM_INT" and resent.message.seq == 4


@pytest.mark.parametrize("seed", range(3))
def test_the_lossy_radio_of_the_udp_test_loses_no_round_trip_in_200(seed):
    """Twenty seeds of ten upload-download rounds of two alternating five-item plans, one
    after another as the ground-station script sends them; every upload is accepted and
    every download is the plan just uploaded."""
    first = tuple(read_mission_file(REPO / "missions" / "thesis.waypoints").mission)[:5]
    plans = (first, tuple(replace(i, x=i.x + 1000, y=i.y - 700) for i in first))
    failed = []
    for sub in range(seed * 20, seed * 20 + 20):
        radio = LossyRadio(LOSSY_RADIO.format(seed=sub), MissionTransfer(*VEHICLE))
        for k in range(10):
            plan = plans[k % 2]
            up = over_the_radio(radio, lambda c, t, plan=plan: c.start_upload(plan, MISSION, t))
            down = over_the_radio(radio, lambda c, now: c.start_download(MISSION, now))
            if up != UploadDone(MISSION, 5) or getattr(down, "items", None) != plan:
                failed.append((sub, k, up, down))
    assert failed == []


def test_uploads_back_to_back_over_a_worse_radio_store_each_plan_whole():
    """Four plan types in turn (14-item MAVProxy mission, fence, rally, 6-item MAVSDK
    mission), uploaded one straight after another through 30 % duplicates and reordering
    with up to 50 ms of delay: after every upload the vehicle holds exactly that plan, never
    a late item of the one before."""
    cases = [(MISSION, mavproxy_mission()), (FENCE, fence()), (RALLY, rally())]
    cases.append((MISSION, mavsdk_mission()))
    spec = "loss=0.3,dup=0.3,reorder=0.3,delay_ms=50,corrupt=0.05,seed={seed}"
    wrong = []
    for seed in range(10):
        radio = LossyRadio(spec.format(seed=seed), MissionTransfer(*VEHICLE))
        for k in range(8):
            mission_type, items = cases[k % 4]
            up = over_the_radio(
                radio, lambda c, t, i=items, m=mission_type: c.start_upload(i, m, t)
            )
            stored = radio.vehicle.plan(mission_type).items
            if up != UploadDone(mission_type, len(items)) or stored != tuple(items):
                wrong.append((seed, k, up))
    assert wrong == []


def over_the_radio(radio, start):
    """One operation of a new client over ``radio``: its result, or its MissionTransferError."""
    client = MissionClient(*GCS, *VEHICLE)

    def step(msg, now_s):
        out = client.tick(now_s) if msg is None else client.handle(msg, now_s)
        return [o.message for o in out]

    radio.operate([o.message for o in start(client, radio.now_s)], step, lambda: client.finished)
    try:
        return client.result()
    except MissionTransferError as error:
        return error


def test_download_rerequests_missing_items_and_sends_the_final_ack():
    client = MissionClient(*GCS, *VEHICLE)
    (out,) = client.start_download(MISSION, 0.0)
    assert out.message.get_type() == "MISSION_REQUEST_LIST" and out.target == VEHICLE
    (req,) = client.handle(vehicle_says(mavlink.MAVLink_mission_count_message(*GCS, 2, 0)), 0.1)
    assert (req.message.get_type(), req.message.seq) == ("MISSION_REQUEST_INT", 0)
    items = mavsdk_mission()[:2]
    (req,) = client.handle(vehicle_says(items[1].to_message(*GCS)), 0.2)  # early: ask for 0
    assert req.message.seq == 0
    (req,) = client.tick(0.2 + 0.26)
    assert req.message.seq == 0
    client.handle(vehicle_says(items[0].to_message(*GCS)), 0.5)
    (ack,) = client.handle(vehicle_says(items[1].to_message(*GCS)), 0.6)
    assert (ack.message.get_type(), ack.message.type) == ("MISSION_ACK", 0)
    assert client.result() == DownloadDone(MISSION, tuple(items))


def test_misuse_is_refused():
    client = MissionClient(*GCS, *VEHICLE)
    with pytest.raises(RuntimeError, match="no mission operation has finished yet"):
        client.result()
    with pytest.raises(ValueError, match=r"items\[1\] has seq 2, expected 1"):
        client.start_upload([mavsdk_mission()[0], mavsdk_mission()[2]], MISSION, 0.0)
    with pytest.raises(ValueError, match="items\\[0\\] has mission_type 0, expected 1"):
        client.start_upload(mavsdk_mission(), FENCE, 0.0)
    with pytest.raises(ValueError, match="mission_type must be one of"):
        client.start_download(9, 0.0)
    client.start_download(MISSION, 0.0)
    with pytest.raises(RuntimeError, match="a mission operation is running: download"):
        client.start_clear(MISSION, 0.0)


def test_describe_mission_result():
    assert describe_mission_result(13) == (
        "MAV_MISSION_INVALID_SEQUENCE (Mission item received out of sequence)"
    )
    assert describe_mission_result(77) == "MAV_MISSION_RESULT 77 (unknown code)"
