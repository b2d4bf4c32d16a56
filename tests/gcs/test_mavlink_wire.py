"""Tests of the in-memory MAVLink wire round trip."""

from __future__ import annotations

import os

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink

from gcs.mavlink_wire import as_received


def test_header_and_float32_fields_as_received():
    msg = mavlink.MAVLink_param_value_message(b"WP_SPEED", 0.1, 9, 53, 40)
    got = as_received(msg, 1, 1)
    assert got is not msg
    assert (got.get_srcSystem(), got.get_srcComponent()) == (1, 1)
    assert got.param_id == "WP_SPEED"
    assert got.param_value == 0.10000000149011612  # float32 of 0.1, as over UDP
    assert (got.param_count, got.param_index) == (53, 40)


def test_sixteen_character_param_id_survives():
    msg = mavlink.MAVLink_param_set_message(1, 1, b"ABCDEFGHIJKLMNOP", 1.0, 9)
    assert as_received(msg, 255, 190).param_id == "ABCDEFGHIJKLMNOP"


@pytest.mark.parametrize(("system", "component"), [(256, 1), (1, -1), (True, 1)])
def test_bad_ids_refused(system, component):
    msg = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
    with pytest.raises(ValueError, match=r"expected an integer 0\.\.255"):
        as_received(msg, system, component)
