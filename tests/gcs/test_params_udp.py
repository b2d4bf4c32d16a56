"""Parameter protocol over real UDP against real ``otter-autopilot`` processes.

A set survives a restart with the same ``--state-dir``; an unknown name and an out-of-range
value are refused while PARAM_VALUE keeps answering with the old value; PARAM_REQUEST_LIST
streams every index with the right count.
"""

from __future__ import annotations

import os
import socket
import struct
import time
from pathlib import Path

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink
from sitl_support import free_udp_port

from autopilot.node.process import MAX_DATAGRAM_BYTES
from autopilot.vehicle.configuration import VesselModel, default_parameter_table
from gcs.cli import GcsError, list_parameters, set_parameter
from gcs.connection import VehicleConnection
from gcs.parameter_client import ParameterClient

REPO = Path(__file__).resolve().parents[2]
START_TIMEOUT_S = 20.0


def _float32(value: float) -> float:
    return struct.unpack("<f", struct.pack("<f", value))[0]


def _is_param_value(link: VehicleConnection, msg, name: str) -> bool:
    return (
        msg is not None
        and msg.get_type() == "PARAM_VALUE"
        and link.is_from_vehicle(msg)
        and msg.param_id == name
    )


def _param_values(link: VehicleConnection, name: str, timeout_s: float) -> list:
    """Every PARAM_VALUE for ``name`` from the vehicle within ``timeout_s``."""
    found = []
    deadline = time.monotonic() + timeout_s
    while (left := deadline - time.monotonic()) > 0:
        msg = link.recv(left)
        if _is_param_value(link, msg, name):
            found.append(msg)
    return found


def _read(link: VehicleConnection, name: str) -> mavlink.MAVLink_param_value_message:
    link.send(mavlink.MAVLink_param_request_read_message(*link.target, name.encode(), -1))
    deadline = time.monotonic() + 1.0
    while (left := deadline - time.monotonic()) > 0:
        msg = link.recv(left)
        if _is_param_value(link, msg, name):
            return msg
    raise AssertionError(f"no PARAM_VALUE for {name} within 1 s of PARAM_REQUEST_READ")


@pytest.fixture(scope="module")
def autopilot(module_sitl_processes, tmp_path_factory):
    """One autopilot for the tests that change nothing (refusals, the list)."""
    return module_sitl_processes.start_autopilot(state_dir=tmp_path_factory.mktemp("state"))


@pytest.fixture
def link(autopilot):
    with VehicleConnection(autopilot.client_urls[0]) as connection:
        connection.wait_heartbeat(START_TIMEOUT_S)
        yield connection


@pytest.mark.slow
def test_a_parameter_set_survives_an_autopilot_restart(start_autopilot, tmp_path):
    state = tmp_path / "state"
    first = start_autopilot(state_dir=state)
    with VehicleConnection(first.client_urls[0]) as link:
        link.wait_heartbeat(START_TIMEOUT_S)
        assert _read(link, "WP_SPEED").param_value == pytest.approx(1.0)
        echo = set_parameter(link, "WP_SPEED", 1.5)
        assert echo.value == _float32(1.5)
        assert set_parameter(link, "CRS_CTRL", 0).value == 0
    assert first.stop() == 0
    second = start_autopilot(state_dir=state)
    with VehicleConnection(second.client_urls[0]) as link:
        link.wait_heartbeat(START_TIMEOUT_S)
        speed = _read(link, "WP_SPEED")
        assert speed.param_value == _float32(1.5)
        assert speed.param_type == mavlink.MAV_PARAM_TYPE_REAL32
        controller = _read(link, "CRS_CTRL")
        assert controller.param_value == 0.0
        assert controller.param_type == mavlink.MAV_PARAM_TYPE_INT8


def test_out_of_range_value_is_refused_and_param_value_answers_with_the_old_one(link):
    link.send(
        mavlink.MAVLink_param_set_message(
            *link.target, b"WP_SPEED", 9.0, mavlink.MAV_PARAM_TYPE_REAL32
        )
    )
    echoes = _param_values(link, "WP_SPEED", 0.5)
    assert echoes, "PARAM_SET refused without a PARAM_VALUE"
    assert {e.param_value for e in echoes} == {1.0}
    assert _read(link, "WP_SPEED").param_value == 1.0
    with pytest.raises(GcsError, match=r"WP_SPEED: vehicle refused 9\.0, value stays 1\.0"):
        set_parameter(link, "WP_SPEED", 9.0)


def test_unknown_parameter_is_refused_and_the_others_still_answer(link):
    link.last_statustext = None
    link.send(
        mavlink.MAVLink_param_set_message(
            *link.target, b"NO_SUCH_PARAM", 1.0, mavlink.MAV_PARAM_TYPE_REAL32
        )
    )
    assert _param_values(link, "NO_SUCH_PARAM", 0.5) == []
    assert link.last_statustext is not None
    assert link.last_statustext.startswith("NO_SUCH_PARAM: PARAM_SET: unknown parameter")
    link.send(mavlink.MAVLink_param_request_read_message(*link.target, b"NO_SUCH_PARAM", -1))
    assert _param_values(link, "NO_SUCH_PARAM", 0.5) == []
    assert _read(link, "WP_SPEED").param_value == 1.0
    with pytest.raises(GcsError, match="NO_SUCH_PARAM: no such parameter on the vehicle"):
        set_parameter(link, "NO_SUCH_PARAM", 1.0)


def test_param_request_list_returns_every_index_with_the_right_count(link):
    table = default_parameter_table(VesselModel.otter())
    link.send(mavlink.MAVLink_param_request_list_message(*link.target))
    seen: dict[int, mavlink.MAVLink_param_value_message] = {}
    deadline = time.monotonic() + 5.0
    while len(seen) < len(table) and (left := deadline - time.monotonic()) > 0:
        msg = link.recv(left)
        if msg is not None and msg.get_type() == "PARAM_VALUE" and link.is_from_vehicle(msg):
            seen[msg.param_index] = msg
    assert sorted(seen) == list(range(len(table)))
    assert {m.param_count for m in seen.values()} == {len(table)}
    assert [seen[i].param_id for i in range(len(table))] == list(table.names)
    assert all(len(name) <= 16 for name in table.names)
    # the client core agrees (and by name)
    values = list_parameters(link, ParameterClient())
    assert list(values) == list(table.names)
    assert values["WP_SPEED"].value == pytest.approx(1.0)


def test_the_list_arrives_in_few_datagrams_that_fit_an_mtu(start_autopilot):
    """The autopilot batches consecutive messages for one ground station into one datagram
    (under MAX_DATAGRAM_BYTES); a raw socket sees every PARAM_VALUE, parsed by pymavlink."""
    port = free_udp_port()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.settimeout(START_TIMEOUT_S)
    start_autopilot(gcs_urls=[f"udpout:127.0.0.1:{port}"])
    try:
        _, vehicle = sock.recvfrom(65535)  # its first datagram: it is up
        packer = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        sock.sendto(mavlink.MAVLink_param_request_list_message(1, 1).pack(packer), vehicle)
        parser = mavlink.MAVLink(None)
        table = default_parameter_table(VesselModel.otter())
        seen: set[int] = set()
        sizes: list[int] = []
        per_datagram: list[int] = []
        sock.settimeout(5.0)
        while len(seen) < len(table):
            data, _ = sock.recvfrom(65535)
            msgs = parser.parse_buffer(data) or []
            values = [m for m in msgs if m.get_type() == "PARAM_VALUE"]
            if values:
                sizes.append(len(data))
                per_datagram.append(len(values))
            seen.update(m.param_index for m in values)
    finally:
        sock.close()
    assert seen == set(range(len(table)))
    assert max(sizes) <= MAX_DATAGRAM_BYTES
    assert max(per_datagram) > 1
    assert len(sizes) < len(table) / 10
