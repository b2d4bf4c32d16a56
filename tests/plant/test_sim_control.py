"""plant.sim_control: the plant's control link over a real UDP socket (parameters, hold)."""

from __future__ import annotations

import socket

import pytest
from pymavlink.dialects.v20 import common as mavlink

from plant.sim_control import SIM_CMD_RUN_UNTIL, ControlUrlError, SimControl, parse_control_url


@pytest.fixture
def link():
    """(SimControl on a free port, a ground-station socket talking to it, a parser, log)."""
    log: list[str] = []
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    control = SimControl(f"udpin:127.0.0.1:{port}", system_id=1, component_id=200, log=log.append)
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(2.0)
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    yield control, gcs, mav, log, port
    gcs.close()
    control.close()


def _send(gcs, mav, port, msg) -> None:
    gcs.sendto(msg.pack(mav), ("127.0.0.1", port))


def _replies(gcs, mav, n: int) -> list:
    out = []
    while len(out) < n:
        out += mav.parse_buffer(gcs.recv(65535)) or []
    return out


def test_sim_gps_disable_is_set_echoed_logged_and_a_bad_value_keeps_the_old(link) -> None:
    control, gcs, mav, log, port = link
    assert not control.gps_disabled
    _send(gcs, mav, port, mavlink.MAVLink_param_set_message(1, 0, b"SIM_GPS_DISABLE", 1.0, 9))
    control.poll(12_020_000)  # the next step the plant sends is at 12.02 s
    (echo,) = _replies(gcs, mav, 1)
    assert (echo.param_id, echo.param_value, echo.get_srcComponent()) == (
        "SIM_GPS_DISABLE",
        1.0,
        200,
    )
    assert control.gps_disabled
    assert log == ["otter-plant: t=12.020 s SIM_GPS_DISABLE 1"]
    _send(gcs, mav, port, mavlink.MAVLink_param_set_message(1, 0, b"SIM_GPS_DISABLE", 7.0, 9))
    control.poll(12_040_000)
    (echo,) = _replies(gcs, mav, 1)
    assert echo.param_value == 1.0 and control.gps_disabled  # refused: the value in force
    assert len(log) == 1
    _send(gcs, mav, port, mavlink.MAVLink_param_request_list_message(1, 0))
    control.poll(12_060_000)
    (listed,) = _replies(gcs, mav, 1)
    assert (listed.param_count, listed.param_index) == (1, 0)


def test_run_until_holds_at_the_first_step_at_or_past_its_time(link) -> None:
    control, gcs, mav, _, port = link
    # 3.5 s as (whole seconds, microseconds): exact in the command's float32 params
    _send(
        gcs, mav, port,
        mavlink.MAVLink_command_long_message(1, 0, SIM_CMD_RUN_UNTIL, 0, 3, 500_000, 0, 0, 0, 0, 0),
    )  # fmt: skip
    control.poll(3_000_000)
    (ack,) = _replies(gcs, mav, 1)
    assert (ack.command, ack.result) == (SIM_CMD_RUN_UNTIL, mavlink.MAV_RESULT_IN_PROGRESS)
    assert not control.holds(3_480_000) and control.holds(3_500_000) and control.holds(3_520_000)
    control.stalled(3_480_000)  # the autopilot withholds its answer to the step at 3.48 s
    time_msg, progress = _replies(gcs, mav, 2)
    assert (
        time_msg.time_unix_usec == 3_480_000 and progress.result == mavlink.MAV_RESULT_IN_PROGRESS
    )
    control.held_at(3_500_000)
    time_msg, done = _replies(gcs, mav, 2)
    assert time_msg.get_type() == "SYSTEM_TIME" and time_msg.time_unix_usec == 3_500_000
    assert (done.command, done.result) == (SIM_CMD_RUN_UNTIL, mavlink.MAV_RESULT_ACCEPTED)
    # -1: run freely again
    _send(
        gcs, mav, port,
        mavlink.MAVLink_command_long_message(1, 0, SIM_CMD_RUN_UNTIL, 0, -1, 0, 0, 0, 0, 0, 0),
    )  # fmt: skip
    control.poll(3_520_000)
    assert _replies(gcs, mav, 1)[0].result == mavlink.MAV_RESULT_ACCEPTED
    assert not control.holds(10**12)


def test_a_bad_time_is_denied_and_another_command_unsupported(link) -> None:
    control, gcs, mav, _, port = link
    for params in ((1.5, 0), (2, 1e6), (float("nan"), 0)):
        command = (SIM_CMD_RUN_UNTIL, 0, *params, 0, 0, 0, 0, 0)
        _send(gcs, mav, port, mavlink.MAVLink_command_long_message(1, 0, *command))
        control.poll(0)
        assert _replies(gcs, mav, 1)[0].result == mavlink.MAV_RESULT_DENIED
    assert control.limit_usec is None
    _send(gcs, mav, port, mavlink.MAVLink_command_long_message(1, 0, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    control.poll(0)
    assert _replies(gcs, mav, 1)[0].result == mavlink.MAV_RESULT_UNSUPPORTED


def test_control_urls() -> None:
    assert parse_control_url("udpin:127.0.0.1:14600") == ("127.0.0.1", 14600)
    for bad in ("udpout:127.0.0.1:1", "udpin:127.0.0.1", "udpin::5", "tcp:x:1", "udpin:h:0"):
        with pytest.raises(ControlUrlError, match="expected udpin:HOST:PORT"):
            parse_control_url(bad)
