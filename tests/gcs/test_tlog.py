"""The tlog writer against pymavlink's own reader and mavlogdump.py."""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from gcs.tlog import TIMESTAMP_US_MAX, TlogError, TlogWriter, iter_tlog

T0_US = 1_700_000_000_123_456  # 2023-11-14 22:13:20.123456 UTC
MAVLOGDUMP = Path(sys.executable).with_name("mavlogdump.py")


def autopilot() -> mavlink2.MAVLink:
    return mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)


def sample_messages() -> list:
    mav = autopilot()
    msgs = [
        mav.heartbeat_encode(
            mavlink2.MAV_TYPE_SURFACE_BOAT, mavlink2.MAV_AUTOPILOT_GENERIC, 0, 0, 0
        ),
        mav.global_position_int_encode(1500, 634_400_000, 104_000_000, 0, 0, 120, -30, 0, 9000),
        mav.named_value_float_encode(1520, b"u_d", 1.25),
        mav.statustext_encode(mavlink2.MAV_SEVERITY_INFO, b"Reached waypoint #1"),
        mav.nav_controller_output_encode(0.0, 0.0, 91, 90, 12, 0.0, 0.0, -0.75),
    ]
    for m in msgs:
        m.pack(mav)
    return msgs


def write_sample(path: Path) -> tuple[list, list[int]]:
    msgs = sample_messages()
    stamps = [T0_US + k * 100_001 for k in range(len(msgs))]
    with TlogWriter(path) as log:
        for m, ts in zip(msgs, stamps, strict=True):
            log.write(m, ts)
        assert log.records_written == len(msgs)
    return msgs, stamps


def test_mavutil_reads_back_the_same_messages_and_timestamps(tmp_path):
    path = tmp_path / "run.tlog"
    msgs, stamps = write_sample(path)
    conn = mavutil.mavlink_connection(str(path), dialect="common")
    back = []
    while (m := conn.recv_match(blocking=False)) is not None:
        back.append(m)
    conn.close()
    assert [m.get_type() for m in back] == [m.get_type() for m in msgs]
    for sent, got, ts in zip(msgs, back, stamps, strict=True):
        assert got.to_dict() == sent.to_dict()
        assert bytes(got.get_msgbuf()) == bytes(sent.get_msgbuf())
        assert (got.get_srcSystem(), got.get_srcComponent()) == (1, 1)
        assert got._timestamp == pytest.approx(ts * 1e-6, abs=1e-6)
    assert path.stat().st_size == sum(8 + len(m.get_msgbuf()) for m in msgs)


def test_iter_tlog_returns_exact_integer_timestamps(tmp_path):
    path = tmp_path / "run.tlog"
    _, stamps = write_sample(path)
    records = list(iter_tlog(path))
    assert [ts for ts, _ in records] == stamps
    assert records[2][1].name == "u_d"
    assert records[2][1].value == pytest.approx(1.25)
    assert records[1][1].lat == 634_400_000


def test_mavlogdump_lists_the_messages(tmp_path):
    path = tmp_path / "run.tlog"
    write_sample(path)
    assert MAVLOGDUMP.is_file(), f"{MAVLOGDUMP} missing from the venv"
    env = {**os.environ, "TZ": "UTC", "MAVLINK20": "1"}
    out = subprocess.run(
        [sys.executable, str(MAVLOGDUMP), "--dialect", "common", str(path)],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
        check=True,
    ).stdout
    lines = [line for line in out.splitlines() if line.startswith("2023-")]
    assert [line.split(": ", 1)[1].split(" ", 1)[0] for line in lines] == [
        "HEARTBEAT",
        "GLOBAL_POSITION_INT",
        "NAMED_VALUE_FLOAT",
        "STATUSTEXT",
        "NAV_CONTROLLER_OUTPUT",
    ]
    assert lines[0].startswith("2023-11-14 22:13:20.12")
    assert "u_d" in lines[2] and "Reached waypoint #1" in lines[3]
    assert "xtrack_error : -0.75" in lines[4]


def test_a_received_message_is_logged_byte_for_byte(tmp_path):
    sent = sample_messages()[1]
    receiver = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    (received,) = receiver.parse_buffer(bytes(sent.get_msgbuf()))
    path = tmp_path / "rx.tlog"
    with TlogWriter(path) as log:
        log.write(received, T0_US)
    assert path.read_bytes() == T0_US.to_bytes(8, "big") + bytes(sent.get_msgbuf())


def test_flush_makes_records_visible_before_close(tmp_path):
    path = tmp_path / "live.tlog"
    msg = sample_messages()[0]
    log = TlogWriter(path)
    log.write(msg, T0_US)
    log.flush()
    assert path.stat().st_size == 8 + len(msg.get_msgbuf())
    log.close()
    log.close()  # idempotent
    assert log.closed


def test_exception_inside_the_block_still_closes_the_file(tmp_path):
    path = tmp_path / "crash.tlog"
    msg = sample_messages()[0]
    with pytest.raises(RuntimeError, match="boom"), TlogWriter(path) as log:
        log.write(msg, T0_US)
        raise RuntimeError("boom")
    assert log.closed
    assert len(list(iter_tlog(path))) == 1


def test_unpacked_message_is_rejected(tmp_path):
    msg = mavlink2.MAVLink_heartbeat_message(11, 0, 0, 0, 0, 3)  # never packed
    with TlogWriter(tmp_path / "x.tlog") as log, pytest.raises(TlogError, match="pack it"):
        log.write(msg, T0_US)


@pytest.mark.parametrize("bad", [-1, TIMESTAMP_US_MAX + 1, 1.7e15, True])
def test_bad_timestamps_are_rejected(tmp_path, bad):
    msg = sample_messages()[0]
    with TlogWriter(tmp_path / "x.tlog") as log, pytest.raises(TlogError, match="timestamp_us"):
        log.write(msg, bad)
    assert (tmp_path / "x.tlog").stat().st_size == 0  # nothing half-written


def test_timestamp_range_edges_are_accepted(tmp_path):
    msg = sample_messages()[0]
    path = tmp_path / "edges.tlog"
    with TlogWriter(path) as log:
        log.write(msg, 0)
        log.write(msg, TIMESTAMP_US_MAX)
    data = path.read_bytes()
    n = 8 + len(msg.get_msgbuf())
    assert data[:8] == bytes(8)
    assert data[n : n + 8] == b"\xff" * 8


def test_write_after_close_and_non_mavlink_packet(tmp_path):
    log = TlogWriter(tmp_path / "x.tlog")
    with pytest.raises(TlogError, match="0xFD or 0xFE, got 0x55"):
        log.write_packet(b"\x55\x01\x02", T0_US)
    log.close()
    with pytest.raises(TlogError, match="write after close"):
        log.write(sample_messages()[0], T0_US)


def test_iter_tlog_fails_loudly_on_a_corrupt_record(tmp_path):
    path = tmp_path / "corrupt.tlog"
    good = bytes(sample_messages()[0].get_msgbuf())
    bad = bytearray(good)
    bad[-1] ^= 0xFF  # break the CRC
    with TlogWriter(path) as log:
        log.write_packet(good, T0_US)
        log.write_packet(bytes(bad), T0_US + 1)
    with pytest.raises(TlogError, match="record 1 does not decode"):
        list(iter_tlog(path))
    with pytest.raises(FileNotFoundError, match="nowhere"):
        list(iter_tlog(tmp_path / "nowhere.tlog"))
