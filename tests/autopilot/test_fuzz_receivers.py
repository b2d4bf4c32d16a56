"""Hostile input: property-based fuzzing (hypothesis) of the autopilot node's and the plant's
MAVLink receivers with well-formed messages of hostile values (NaN, Inf, huge, negative,
out-of-range ids and counts, non-ASCII names) and with malformed datagrams (bytes flipped,
cut short, garbage appended, random bytes).

Properties: nothing raises; the node answers a heartbeat request after every batch; what it
stores stays valid (every parameter finite and in its range, the plans valid, the state
files on disk equal to memory) and damaged datagrams change nothing at all. The plant steps
on whatever valid command arrives and stays finite. The run prints its seed and message
count.
"""

from __future__ import annotations

import math
import os
import socket
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, seed, settings
from hypothesis import strategies as st

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from autopilot.node.node import AutopilotNode
from autopilot.vehicle.mission_items import MissionItem
from autopilot.vehicle.state_store import StateStore
from plant.hil_wire import HilDecoder, encode
from plant.process import PlantLink, TruthLog, _StopRequested
from plant.scenario import load_scenario
from plant.sim import PlantSim

SEED = 20261217
BATCHES = int(os.environ.get("OTTER_FUZZ_BATCHES", "2100"))
BATCH = 50  # datagrams per batch: BATCHES * BATCH > 100,000 (each to the node and the plant)
COUNTS = {"node": 0, "plant": 0}

pytestmark = pytest.mark.slow

# The message types the receivers act on, and a few they must ignore.
_TYPES = [
    mavlink.MAVLink_command_long_message,
    mavlink.MAVLink_command_int_message,
    mavlink.MAVLink_mission_count_message,
    mavlink.MAVLink_mission_item_int_message,
    mavlink.MAVLink_mission_item_message,
    mavlink.MAVLink_mission_request_list_message,
    mavlink.MAVLink_mission_request_int_message,
    mavlink.MAVLink_mission_request_message,
    mavlink.MAVLink_mission_ack_message,
    mavlink.MAVLink_mission_clear_all_message,
    mavlink.MAVLink_mission_set_current_message,
    mavlink.MAVLink_param_set_message,
    mavlink.MAVLink_param_request_read_message,
    mavlink.MAVLink_param_request_list_message,
    mavlink.MAVLink_manual_control_message,
    mavlink.MAVLink_set_position_target_global_int_message,
    mavlink.MAVLink_heartbeat_message,
    mavlink.MAVLink_file_transfer_protocol_message,
    mavlink.MAVLink_hil_sensor_message,
    mavlink.MAVLink_hil_gps_message,
    mavlink.MAVLink_attitude_message,
    mavlink.MAVLink_hil_actuator_controls_message,
    mavlink.MAVLink_statustext_message,
]
_COMMANDS = [400, 176, 300, 224, 178, 20, 179, 192, 512, 511, 510, 520, 519, 410, 245, 0, 65535]
_INT_RANGES = {
    "uint8_t": (0, 255),
    "int8_t": (-128, 127),
    "uint16_t": (0, 65535),
    "int16_t": (-32768, 32767),
    "uint32_t": (0, 2**32 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
}
_HOSTILE_FLOATS = st.sampled_from(
    [math.nan, math.inf, -math.inf, -1.0, 0.0, 1.0, 3.4e38, -3.4e38, 1e-45, 65535.0, 21196.0]
)


def _field(name: str, wire_type: str, length: int):
    if wire_type == "char":
        text = st.binary(max_size=length)  # raw bytes, non-ASCII included
        if name == "param_id":
            text = st.one_of(
                text, st.sampled_from([b"WP_SPEED", b"SYSID_THISMAV", b"CRS_CTRL", b"WP_RADIUS"])
            )
        return text
    if wire_type == "float" or wire_type == "double":
        value = st.one_of(_HOSTILE_FLOATS, st.floats(width=32, allow_nan=True, allow_infinity=True))
    else:
        low, high = _INT_RANGES[wire_type]
        edges = st.sampled_from(sorted({low, high, 0, 1, min(high, 65535)}))
        value = st.one_of(edges, st.integers(low, high))
        if name == "command":
            value = st.one_of(st.sampled_from(_COMMANDS), value)
        elif name in ("target_system", "target"):
            value = st.one_of(st.sampled_from([0, 1, 1, 1]), value)
        elif name == "target_component":
            value = st.one_of(st.sampled_from([0, 1, 1]), value)
        elif name in ("mission_type", "type") and wire_type == "uint8_t":
            value = st.one_of(st.sampled_from([0, 1, 2, 255]), value)
    return st.lists(value, min_size=length, max_size=length) if length else value


@st.composite
def messages(draw):
    cls = draw(st.sampled_from(_TYPES))
    types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    values = [draw(_field(n, types[n], lengths.get(n, 0))) for n in cls.fieldnames]
    return cls(*values)


@st.composite
def datagrams(draw):
    """(bytes, intact): packed messages, or the same damaged, or random bytes."""
    kind = draw(st.sampled_from(["intact", "intact", "intact", "flip", "cut", "junk", "random"]))
    if kind == "random":
        return draw(st.binary(min_size=1, max_size=300)), False
    msg = draw(messages())
    src = draw(st.sampled_from([(255, 190), (254, 1), (1, 200), (0, 0)]))
    data = encode(msg, seq=draw(st.integers(0, 255)), system_id=src[0], component_id=src[1])
    if kind == "flip":
        i = draw(st.integers(0, len(data) - 1))
        data = data[:i] + bytes([data[i] ^ draw(st.integers(1, 255))]) + data[i + 1 :]
    elif kind == "cut":
        data = data[: draw(st.integers(1, len(data) - 1))]
    elif kind == "junk":
        data += draw(st.binary(min_size=1, max_size=40))
    return data, kind == "intact"


def _stored(node: AutopilotNode) -> tuple:
    return (
        tuple(node.params.table.to_dict().items()),
        tuple(tuple(node.missions.plan(t)) for t in (0, 1, 2)),
    )


def _check_valid(node: AutopilotNode, store: StateStore) -> None:
    table = node.params.table
    for name, value in table.to_dict().items():
        assert math.isfinite(value), name
        spec = table.spec(name)
        assert spec.minimum <= value <= spec.maximum, (name, value)
    saved = store.load_parameters()
    assert not saved or saved == table.to_dict()
    for t in (0, 1, 2):
        stored = [MissionItem(**d) for d in store.load_plan(t)]
        assert repr(stored) == repr(list(node.missions.plan(t))), t  # NaN fields allowed
    heartbeat_request = mavlink.MAVLink_command_long_message(
        1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 0, 0, 0, 0, 0, 0, 0
    )
    replies = node.handle_gcs(_received(heartbeat_request), 1e6)
    assert "HEARTBEAT" in [o.message.get_type() for o in replies]
    for out in (*replies, *node.tick(1e6)):
        encode(out.message, seq=0, system_id=1, component_id=1)  # everything still encodes


def _received(msg):
    decoder = HilDecoder()
    (parsed,) = decoder.decode(encode(msg, seq=0, system_id=255, component_id=190))
    return parsed


@pytest.fixture(scope="module")
def node_and_store(tmp_path_factory):
    store = StateStore(tmp_path_factory.mktemp("fuzz") / "state")
    return AutopilotNode(store=store), store


@pytest.fixture(scope="module")
def plant_link():
    """A real otter-plant shell on a loopback udpin socket, and a socket that writes to it."""
    scenario = load_scenario("missions/default.toml")
    sim = PlantSim(scenario)
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sender.bind(("127.0.0.1", 0))
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    conn = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{port}", source_system=1, source_component=200, dialect="common"
    )
    link = PlantLink(conn, sim, TruthLog(None), autopilot_sysid=1, stop=_StopRequested())
    yield link, sender, port
    conn.close()
    sender.close()


@seed(SEED)
@settings(
    max_examples=BATCHES,
    deadline=None,
    # no shrinking: a failure is reported as found (the seed reproduces it)
    phases=[Phase.explicit, Phase.generate],
    database=None,
    suppress_health_check=[
        HealthCheck.too_slow,
        HealthCheck.data_too_large,
        HealthCheck.large_base_example,
    ],
)
@given(batch=st.lists(datagrams(), min_size=BATCH, max_size=BATCH))
def test_fuzzed_datagrams_never_break_the_node_or_the_plant(node_and_store, plant_link, batch):
    node, store = node_and_store
    link, sender, port = plant_link
    decoder = HilDecoder()
    t = 0.0
    for data, intact in batch:
        before = None if intact else _stored(node)
        t += 0.01
        for msg in decoder.decode(data):
            if msg.get_type() == "BAD_DATA":
                continue
            node.handle_gcs(msg, t)
            node.handle_plant(msg)
        node.tick(t)
        node.drain()
        COUNTS["node"] += 1
        if before is not None:
            assert _stored(node) == before, "a damaged datagram changed the stored state"
        sender.sendto(data, ("127.0.0.1", port))
        COUNTS["plant"] += 1
    # the plant drains its socket through its real receive path and steps on valid commands
    deadline = time.monotonic() + 0.2
    while (msg := link.receive(deadline)) is not None:
        cmd = link._decode(msg)
        if cmd is not None:
            out = link.sim.step_commands(cmd.c_left, cmd.c_right)
            assert np.isfinite(link.sim.truth_row()).all() and out.time_usec >= 0
    _check_valid(node, store)


def test_zz_the_fuzz_run_reports_its_seed_and_count():
    """Runs after the property (file order): prints the figures the issue asks for."""
    print(
        f"fuzz seed {SEED}: {COUNTS['node']} datagrams to the autopilot node, "
        f"{COUNTS['plant']} to the plant"
    )
    assert COUNTS["node"] >= 100_000 and COUNTS["plant"] >= 100_000
