"""Tests of the vehicle side of the MAVLink parameter protocol, with real pymavlink messages."""

from __future__ import annotations

import os
import struct

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink

from autopilot.vehicle.parameter_protocol import (
    ParameterChanged,
    ParameterProtocol,
    ParameterRefused,
    ParameterUnknown,
    decode_param_id,
)
from autopilot.vehicle.parameters import (
    MavParamType,
    ParameterSpec,
    ParameterTable,
    default_parameter_specs,
)
from gcs.mavlink_wire import as_received

GCS = (255, 190)


def from_gcs(msg):
    return as_received(msg, *GCS)


def request_list(target_system=1, target_component=1):
    return from_gcs(mavlink.MAVLink_param_request_list_message(target_system, target_component))


def request_read(name=b"", index=-1, target_system=1, target_component=1):
    return from_gcs(
        mavlink.MAVLink_param_request_read_message(target_system, target_component, name, index)
    )


def param_set(name, value, mav_type=mavlink.MAV_PARAM_TYPE_REAL32, target_system=1):
    return from_gcs(mavlink.MAVLink_param_set_message(target_system, 1, name, value, mav_type))


def on_the_wire(outgoing):
    """What the GCS receives for each Outgoing (packed by the vehicle, parsed back)."""
    return [as_received(out.message, 1, 1) for out in outgoing]


@pytest.fixture
def events():
    return []


@pytest.fixture
def vehicle(events):
    table = ParameterTable(default_parameter_specs({}))
    return ParameterProtocol(table, system_id=1, on_event=events.append)


def test_list_returns_every_index_with_count(vehicle):
    out = vehicle.handle(request_list(), 0.0)
    received = on_the_wire(out)
    count = len(vehicle.table)
    assert count == 79
    assert [m.param_index for m in received] == list(range(count))
    assert {m.param_count for m in received} == {count}
    assert [m.param_id for m in received] == list(vehicle.table.names)
    assert all(o.target == GCS for o in out)


def test_list_to_component_zero_is_answered_other_system_ignored(vehicle):
    assert len(vehicle.handle(request_list(target_component=0), 0.0)) == 79
    assert vehicle.handle(request_list(target_system=2), 0.0) == []
    assert vehicle.handle(request_list(target_component=2), 0.0) == []


def test_integer_parameter_is_c_cast(vehicle):
    (msg,) = on_the_wire(vehicle.handle(request_read(b"CRS_CTRL"), 0.0))
    assert msg.param_type == mavlink.MAV_PARAM_TYPE_INT8
    assert msg.param_value == 2.0  # C-cast, not the bit pattern of the integer 2
    (msg,) = on_the_wire(vehicle.handle(request_read(b"SYSID_MYGCS"), 0.0))
    assert (msg.param_type, msg.param_value) == (mavlink.MAV_PARAM_TYPE_UINT8, 255.0)


def test_read_by_name_and_by_index(vehicle):
    index = vehicle.table.index_of("WP_SPEED")
    (by_name,) = on_the_wire(vehicle.handle(request_read(b"WP_SPEED"), 0.0))
    (by_index,) = on_the_wire(vehicle.handle(request_read(b"IGNORED", index), 0.0))
    for msg in (by_name, by_index):
        assert (msg.param_id, msg.param_index, msg.param_count) == ("WP_SPEED", index, 79)
        assert msg.param_value == pytest.approx(1.0)
        assert msg.param_type == mavlink.MAV_PARAM_TYPE_REAL32


def test_unknown_read_gets_no_reply_but_an_event(vehicle, events):
    assert vehicle.handle(request_read(b"NO_SUCH"), 0.0) == []
    assert vehicle.handle(request_read(b"", 79), 0.0) == []
    assert vehicle.handle(request_read(b"WP_SPEED", -2), 0.0) == []
    assert [type(e) for e in events] == [ParameterUnknown] * 3
    assert events[0].name == "NO_SUCH" and events[0].requester == GCS
    assert "expected param_index 0..78 or -1, got 79" in events[1].reason
    assert "expected param_index >= -1, got -2" in events[2].reason


def test_set_echo_is_bit_equal_float32(vehicle, events):
    sent = 1.2345678  # not representable: the echo must equal its float32 exactly
    out = vehicle.handle(param_set(b"WP_SPEED", sent), 0.0)
    (echo,) = on_the_wire(out)
    assert out[0].target is None  # broadcast
    assert struct.pack("<f", echo.param_value) == struct.pack("<f", sent)
    assert (echo.param_id, echo.param_type) == ("WP_SPEED", mavlink.MAV_PARAM_TYPE_REAL32)
    assert echo.param_index == vehicle.table.index_of("WP_SPEED")
    assert vehicle.table.get("WP_SPEED") == echo.param_value
    (changed,) = events
    assert isinstance(changed, ParameterChanged)
    assert changed.name == "WP_SPEED" and changed.new_value == echo.param_value
    assert changed.old_value == pytest.approx(1.0) and changed.table is vehicle.table


def test_set_integer_by_c_cast_value(vehicle, events):
    (echo,) = on_the_wire(
        vehicle.handle(param_set(b"CRS_CTRL", 0.0, mavlink.MAV_PARAM_TYPE_INT8), 0.0)
    )
    assert (echo.param_value, echo.param_type) == (0.0, mavlink.MAV_PARAM_TYPE_INT8)
    assert vehicle.table.get("CRS_CTRL") == 0
    assert events[0].old_value == 2 and events[0].new_value == 0


@pytest.mark.parametrize(
    ("name", "value", "reason"),
    [
        (b"WP_SPEED", 9.0, r"expected a value in [0.2, 3] m/s, got 9"),
        (b"WP_SPEED", float("nan"), "expected a finite number, got nan"),
        (b"CRS_CTRL", 1.5, "expected an integer (INT8), got 1.5"),
        (b"CRS_CTRL", 5.0, "expected a value in [0, 2], got 5"),
    ],
)
def test_refused_set_still_answers_with_the_unchanged_value(vehicle, events, name, value, reason):
    before = vehicle.table
    old = before.get(name.decode())
    (echo,) = on_the_wire(vehicle.handle(param_set(name, value), 0.0))
    assert echo.param_id == name.decode()
    assert echo.param_value == float(old)
    assert vehicle.table is before
    (refused,) = events
    assert isinstance(refused, ParameterRefused)
    assert reason in refused.reason and refused.current_value == old


def test_bytewise_encoded_integer_is_refused_not_misread(vehicle, events):
    # a PX4-style client would put the bit pattern of int 1 in the float field
    bitwise_one = struct.unpack("<f", struct.pack("<i", 1))[0]
    (echo,) = on_the_wire(
        vehicle.handle(param_set(b"CRS_CTRL", bitwise_one, mavlink.MAV_PARAM_TYPE_INT8), 0.0)
    )
    assert echo.param_value == 2.0
    assert isinstance(events[0], ParameterRefused)


def test_unknown_set_gets_no_reply_and_a_refusal_event(vehicle, events):
    assert vehicle.handle(param_set(b"NO_SUCH", 1.0), 0.0) == []
    assert events[0].current_value is None and "unknown parameter 'NO_SUCH'" in events[0].reason


def test_set_for_another_system_ignored(vehicle, events):
    assert vehicle.handle(param_set(b"WP_SPEED", 2.0, target_system=7), 0.0) == []
    assert events == [] and vehicle.table.get("WP_SPEED") == pytest.approx(1.0)


def test_same_value_set_is_echoed_without_change_event(vehicle, events):
    (echo,) = on_the_wire(vehicle.handle(param_set(b"WP_SPEED", 1.0), 0.0))
    assert echo.param_value == 1.0 and events == []


def test_sixteen_character_name_without_terminator():
    name = "ABCDEFGHIJKLMNOP"
    spec = ParameterSpec(name, MavParamType.REAL32, 1.0, 0.0, 2.0, "", "sixteen characters")
    vehicle = ParameterProtocol(ParameterTable([spec]), system_id=1)
    (echo,) = on_the_wire(vehicle.handle(param_set(name.encode(), 1.5), 0.0))
    assert (echo.param_id, echo.param_value) == (name, 1.5)
    (read,) = on_the_wire(vehicle.handle(request_read(name.encode()), 0.0))
    assert read.param_id == name


def test_other_messages_ignored(vehicle):
    heartbeat = from_gcs(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    assert vehicle.handle(heartbeat, 0.0) == []


def test_decode_param_id_handles_bytes_and_padding():
    assert decode_param_id(b"WP_SPEED\x00\x00\x00") == "WP_SPEED"
    assert decode_param_id("ABCDEFGHIJKLMNOP") == "ABCDEFGHIJKLMNOP"


def test_constructor_validates_ids():
    table = ParameterTable(default_parameter_specs({}))
    with pytest.raises(ValueError, match=r"system_id: expected 1\.\.255, got 0"):
        ParameterProtocol(table, system_id=0)
