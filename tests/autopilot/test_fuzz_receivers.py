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
from autopilot.vehicle.configuration import VesselModel, default_parameter_table
from autopilot.vehicle.mission_items import MissionItem
from autopilot.vehicle.state_store import StateStore, load_state
from plant.hil_wire import HilDecoder, encode
from plant.process import PlantLink, _StopRequested
from plant.scenario import load_scenario
from plant.sim import PlantSim
from plant.truth_log import TruthLogWriter

SEED = 20261217
BATCHES = int(os.environ.get("OTTER_FUZZ_BATCHES", "500"))
BATCH = 200  # seeded datagrams per batch, and up to STRUCTURED drawn by hypothesis
STRUCTURED = 8  # BATCHES * BATCH > 100,000 datagrams, each to the node and to the plant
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


def _damage(data: bytes, kind: str, rng: np.random.Generator) -> bytes:
    if kind == "flip":
        i = int(rng.integers(len(data)))
        return data[:i] + bytes([data[i] ^ int(rng.integers(1, 256))]) + data[i + 1 :]
    if kind == "cut":
        return data[: int(rng.integers(1, len(data)))]
    return data + rng.bytes(int(rng.integers(1, 41)))  # junk appended


_HOSTILE = (math.nan, math.inf, -math.inf, -1.0, 0.0, 1.0, 3.4e38, -3.4e38, 1e-45, 65535.0)
_SPECIAL_INTS = {
    "command": _COMMANDS,
    "target_system": [0, 1],
    "target": [0, 1],
    "target_component": [0, 1],
    "mission_type": [0, 1, 2, 255],
    "count": [0, 1, 5, 65535],
    "seq": [0, 1, 2, 65535],
}
_NAMES = [b"WP_SPEED", b"SYSID_THISMAV", b"CRS_CTRL", b"WP_RADIUS", b"\xff\xfe\xc3\xa9"]


def _random_value(name: str, wire_type: str, rng: np.random.Generator):
    if wire_type in ("float", "double"):
        if rng.random() < 0.3:
            return _HOSTILE[int(rng.integers(len(_HOSTILE)))]
        return float(np.float32(rng.standard_normal() * 10.0 ** int(rng.integers(-3, 9))))
    low, high = _INT_RANGES[wire_type]
    special = _SPECIAL_INTS.get(name)
    if special is not None and rng.random() < 0.5:
        return min(max(special[int(rng.integers(len(special)))], low), high)
    if rng.random() < 0.3:
        return (low, high, 0, 1)[int(rng.integers(4))]
    return int(rng.integers(low, high, endpoint=True, dtype=np.uint64 if low == 0 else np.int64))


def random_message(rng: np.random.Generator):
    """One message of a type the receivers meet, every field hostile or random (the bulk
    of the fuzzing: the same distributions as :func:`messages`, drawn fast)."""
    cls = _TYPES[int(rng.integers(len(_TYPES)))]
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    values = []
    for name, wire_type in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        length = lengths.get(name, 0)
        if wire_type == "char":
            if name == "param_id" and rng.random() < 0.5:
                values.append(_NAMES[int(rng.integers(len(_NAMES)))])
            else:
                values.append(rng.bytes(int(rng.integers(0, length + 1))))
        elif length:
            values.append([_random_value(name, wire_type, rng) for _ in range(length)])
        else:
            values.append(_random_value(name, wire_type, rng))
    return cls(*values)


def random_datagrams(seed_value: int, n: int, structured: list) -> list[tuple[bytes, bool]]:
    """``n`` datagrams from a seeded generator plus the hypothesis-drawn ``structured``
    messages, each intact, damaged (flipped, cut, junk appended) or replaced by random
    bytes; (bytes, intact)."""
    rng = np.random.default_rng(seed_value)
    out = []
    for k in range(n + len(structured)):
        kind = ("intact", "intact", "intact", "flip", "cut", "junk", "random")[int(rng.integers(7))]
        if kind == "random":
            out.append((rng.bytes(int(rng.integers(1, 301))), False))
            continue
        msg = structured[k - n] if k >= n else random_message(rng)
        src = ((255, 190), (254, 1), (1, 200), (0, 0))[int(rng.integers(4))]
        data = encode(msg, seq=int(rng.integers(256)), system_id=src[0], component_id=src[1])
        # junk after a whole frame leaves that frame valid: it may act
        out.append((_damage(data, kind, rng), kind == "junk") if kind != "intact" else (data, True))
    return out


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
    table = default_parameter_table(VesselModel.otter())
    return AutopilotNode(stored=load_state(store, table)), store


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
    link = PlantLink(conn, sim, TruthLogWriter(None), autopilot_sysid=1, stop=_StopRequested())
    yield link, sender, port
    conn.close()
    sender.close()


@pytest.mark.longest
def test_fuzzed_datagrams_never_break_the_node_or_the_plant(node_and_store, plant_link):
    """The property over BATCHES batches, then the figures the issue asks for."""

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
    @given(
        batch_seed=st.integers(0, 2**32 - 1),
        structured=st.lists(messages(), max_size=STRUCTURED),
    )
    def batch_property(batch_seed, structured):
        node, store = node_and_store
        batch = random_datagrams(batch_seed, BATCH, structured)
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
            for event in node.drain_saves():  # what the shell does with them
                store.carry_out(event)
            COUNTS["node"] += 1
            if before is not None:
                assert _stored(node) == before, "a damaged datagram changed the stored state"
            sender.sendto(data, ("127.0.0.1", port))
            COUNTS["plant"] += 1
        # the plant drains its socket through its real receive path and steps on valid commands
        # loopback datagrams are in the socket once sendto returns: read until it is empty
        while (msg := link.receive(time.monotonic())) is not None:
            cmd = link._decode(msg)
            if cmd is not None:
                out = link.sim.step_commands(cmd.c_left, cmd.c_right)
                assert np.isfinite(link.sim.truth_row()).all() and out.time_usec >= 0
        _check_valid(node, store)

    batch_property()
    print(
        f"fuzz seed {SEED}: {COUNTS['node']} datagrams to the autopilot node, "
        f"{COUNTS['plant']} to the plant"
    )
    assert COUNTS["node"] >= 100_000 and COUNTS["plant"] >= 100_000


def _gcs(node: AutopilotNode, msg) -> list:
    return [o.message for o in node.handle_gcs(_received(msg), 1.0)]


def test_the_named_hostile_inputs_are_refused_with_the_right_answer():
    node = AutopilotNode()
    wp = mavlink.MAVLink_mission_item_int_message
    # 65,535 mission items: no space
    (ack,) = [m for m in _gcs(node, mavlink.MAVLink_mission_count_message(1, 1, 65535, 0))
              if m.get_type() == "MISSION_ACK"]  # fmt: skip
    assert ack.type == mavlink.MAV_MISSION_NO_SPACE
    # a NaN latitude (MISSION_ITEM, float) and an acceptance radius of -1: refused, plan kept
    for item in (
        mavlink.MAVLink_mission_item_message(1, 1, 0, 3, 16, 0, 1, 0, 2, 0, 0, math.nan, 10, 0),
        wp(1, 1, 0, 3, 16, 0, 1, 0, -1.0, 0, 0, 634000000, 104000000, 0),
    ):
        _gcs(node, mavlink.MAVLink_mission_count_message(1, 1, 1, 0))
        replies = _gcs(node, item)
        ack = next(m for m in replies if m.get_type() == "MISSION_ACK")
        assert ack.type != mavlink.MAV_MISSION_ACCEPTED
        assert node.missions.plan(0).count == 0
    # a parameter name of non-ASCII bytes: unknown, nothing changed
    table = node.params.table.to_dict()
    _gcs(node, mavlink.MAVLink_param_set_message(1, 1, b"\xff\xfe\xc3\xa9", 1.0, 9))
    assert node.params.table.to_dict() == table

    # a HIL_GPS from the far side of the Earth, after a fix at the origin: refused
    def gps(lat_e7: int, lon_e7: int, t_usec: int):
        return mavlink.MAVLink_hil_gps_message(
            t_usec, 3, lat_e7, lon_e7, 0, 100, 100, 0, 0, 0, 0, 0, 12, 0, 0
        )

    node.handle_plant(_received(gps(634000000, 104000000, 1_000_000)))
    fixes = node.counters.gnss_fixes
    node.handle_plant(_received(gps(-634000000, -1696000000, 1_200_000)))
    assert node.counters.gnss_fixes == fixes and node.counters.bad_sensor == 1

    # a HIL_SENSOR whose time jumps back: counted as stale, not a control step
    def sensor(t_usec: int):
        return mavlink.MAVLink_hil_sensor_message(
            t_usec, 0, 0, -9.81, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0
        )

    node.handle_plant(_received(sensor(2_000_000)))
    assert node.handle_plant(_received(sensor(1_000_000))) is None
    assert node.counters.stale_sensor == 1 and node.time_usec == 2_000_000
