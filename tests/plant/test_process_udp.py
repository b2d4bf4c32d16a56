"""otter-plant as a real process over real UDP sockets, driven by a pymavlink 'autopilot'."""

from __future__ import annotations

import csv
import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

from plant.hil import actuator_controls_message

REPO = Path(__file__).resolve().parents[2]
H_USEC = 20_000
START_TIMEOUT_S = 30.0  # the plant's first start may compile numba kernels


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start_plant(port: int, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "plant.process", "--listen", f"udpin:127.0.0.1:{port}", *args],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


class Autopilot:
    """Test driver: a udpout pymavlink link that records every datagram's raw bytes."""

    def __init__(self, port: int, sysid: int = 1) -> None:
        self.conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=1, dialect="common"
        )
        self.sock: socket.socket = self.conn.port
        self.datagrams: list[bytes] = []  # each distinct datagram once, in arrival order
        self._seen: set[bytes] = set()

    def send(self, msg) -> None:
        self.conn.mav.send(msg)

    def heartbeat(self) -> None:
        self.conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_SURFACE_BOAT, 0, 0, 0, 0)

    def recv(self, timeout_s: float):
        """(raw datagram, [messages]) or None on timeout."""
        self.sock.settimeout(timeout_s)
        try:
            data, _ = self.sock.recvfrom(65535)
        except TimeoutError:
            return None
        finally:
            self.sock.setblocking(False)
        msgs = self.conn.mav.parse_buffer(data) or []
        return data, msgs

    def run_lockstep(self, steps: int, *, answer=lambda k: (0.5, 0.3)) -> dict:
        """Answer ``steps`` distinct HIL_SENSOR messages; returns what was received."""
        sensors: list[int] = []
        gps: list[int] = []
        attitude: list[int] = []
        deadline = time.monotonic() + START_TIMEOUT_S
        self.heartbeat()
        while len(sensors) < steps:
            if time.monotonic() > deadline:
                raise AssertionError(f"plant stalled after {len(sensors)} steps")
            got = self.recv(0.2)
            if got is None:
                if not sensors:
                    self.heartbeat()  # keep knocking until the plant is up
                continue
            data, msgs = got
            duplicate = data in self._seen
            if not duplicate:
                self._seen.add(data)
                self.datagrams.append(data)
            for m in msgs:
                t = m.get_type()
                if t == "HIL_SENSOR":
                    if not duplicate:
                        sensors.append(m.time_usec)
                    c_left, c_right = answer(len(sensors) - 1)
                    # duplicates are answered again, idempotently
                    self.send(actuator_controls_message(m.time_usec, c_left, c_right))
                elif t == "HIL_GPS" and not duplicate:
                    gps.append(m.time_usec)
                elif t == "ATTITUDE" and not duplicate:
                    attitude.append(m.time_boot_ms)
            deadline = time.monotonic() + 5.0
        return {"sensors": sensors, "gps": gps, "attitude": attitude}

    def close(self) -> None:
        self.conn.close()


def _stop(proc: subprocess.Popen) -> tuple[int, str]:
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=10)
    return proc.returncode, err


def _lockstep_run(seed: int, steps: int = 200) -> tuple[list[bytes], dict, str]:
    port = _free_udp_port()
    proc = _start_plant(port, "--seed", str(seed))
    ap = Autopilot(port)
    try:
        got = ap.run_lockstep(steps)
    finally:
        ap.close()
        code, err = _stop(proc)
    assert code == 0, err
    return ap.datagrams, got, err


@pytest.fixture(scope="module")
def run_seed_7():
    return _lockstep_run(7)


def test_lockstep_sensor_stream_timing(run_seed_7):
    _, got, err = run_seed_7
    assert got["sensors"] == [k * H_USEC for k in range(200)]
    assert got["gps"] == [k * H_USEC for k in range(0, 200, 5)]
    assert got["attitude"] == [k * H_USEC // 1000 for k in range(0, 200, 5)]
    assert "steps=" in err


def test_same_seed_same_bytes_different_seed_different(run_seed_7):
    first, _, _ = run_seed_7
    again, _, _ = _lockstep_run(7)
    other, _, _ = _lockstep_run(8)
    n = min(len(first), len(again))
    assert n >= 200  # one datagram a step: a GNSS step's three messages travel together
    mav = mavutil.mavlink.MAVLink(None)
    # 200 HIL_SENSOR, 40 HIL_GPS + ATTITUDE (10 Hz), 20 OBSTACLE_DISTANCE (the 5 Hz radar)
    assert sum(len(mav.parse_buffer(d) or []) for d in first[:200]) == 200 + 2 * 40 + 20
    assert first[:n] == again[:n]
    assert first[:n] != other[:n]


def test_messages_come_from_the_plant_identity_with_sane_fields(run_seed_7):
    datagrams, _, _ = run_seed_7
    mav = mavutil.mavlink.MAVLink(None)
    msgs = [m for d in datagrams[:20] for m in mav.parse_buffer(d) or []]
    assert {(m.get_srcSystem(), m.get_srcComponent()) for m in msgs} == {(1, 200)}
    assert "HEARTBEAT" not in {m.get_type() for m in msgs}
    sensor = next(m for m in msgs if m.get_type() == "HIL_SENSOR")
    assert sensor.zacc == pytest.approx(-9.81, abs=0.5)
    assert sensor.fields_updated == 0x1FFF
    gps = next(m for m in msgs if m.get_type() == "HIL_GPS")
    assert gps.lat == pytest.approx(634389000, abs=20)
    assert gps.lon == pytest.approx(103985000, abs=20)
    assert gps.fix_type == 6 and 1 <= gps.yaw <= 36000


def test_malformed_and_foreign_input_is_counted_not_fatal():
    port = _free_udp_port()
    proc = _start_plant(port)
    ap = Autopilot(port)
    foreign = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{port}", source_system=42, source_component=1, dialect="common"
    )
    try:
        ap.run_lockstep(10)
        ap.sock.sendto(b"\xfd\x09\x00\x00garbage-not-mavlink\x00\xff", ("127.0.0.1", port))
        ap.sock.sendto(b"hello", ("127.0.0.1", port))
        foreign.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_SURFACE_BOAT, 0, 0, 0, 0)
        nan = actuator_controls_message(0, 0.0, 0.0)
        nan.controls[0] = math.nan
        ap.send(nan)
        got = ap.run_lockstep(10)
        assert len(got["sensors"]) == 10
        assert got["sensors"] == [k * H_USEC for k in range(10, 20)]  # still stepping
    finally:
        foreign.close()
        ap.close()
        code, err = _stop(proc)
    assert code == 0, err
    counts = dict(re.findall(r"(\w+)=(\d+)", err))
    # the garbage frame may also decode as an unknown message from some other system
    assert int(counts["malformed"]) >= 1
    assert int(counts["foreign_system"]) >= 1
    assert int(counts["invalid_controls"]) == 1
    # 19 answered steps, or 20 when the plant steps on the last answer before the SIGTERM
    # the test sends right after it lands.
    assert int(counts["steps"]) in (19, 20)


def test_sigterm_flushes_the_truth_log_and_unanswered_steps_are_resent(tmp_path):
    log = tmp_path / "truth.csv"
    port = _free_udp_port()
    proc = _start_plant(port, "--truth-log", str(log), "--scenario", "missions/thesis_case1.toml")
    ap = Autopilot(port)
    resent = 0
    try:
        ap.run_lockstep(50)  # states 0..49 answered -> the plant is at state 50
        deadline = time.monotonic() + 0.5
        while time.monotonic() < deadline:
            got = ap.recv(0.1)
            if got is not None and got[0] in ap._seen:
                resent += 1
            elif got is not None:
                ap._seen.add(got[0])
    finally:
        ap.close()
        code, err = _stop(proc)
    assert code == 0, err
    assert resent >= 2  # 100 ms resend period, 0.5 s of silence
    with log.open() as fh:
        rows = list(csv.reader(fh))
    # a scenario with a dock logs the quay impacts after the state
    assert ",".join(rows[0]) == "t,u,v,w,p,q,r,x,y,z,phi,theta,psi,n1,n2,V_c,beta_c,impact_mps"
    assert len(rows) == 1 + 51
    assert [float(r[0]) for r in rows[1:]] == pytest.approx([0.02 * k for k in range(51)])
    assert (float(rows[1][1]), float(rows[1][8])) == (1.0, 30.0)  # u, y of the mission start
    assert float(rows[1][15]) == pytest.approx(0.1)  # V_c


def test_duration_stops_the_plant_by_itself(tmp_path):
    log = tmp_path / "truth.csv"
    port = _free_udp_port()
    proc = _start_plant(port, "--duration", "0.5", "--truth-log", str(log))
    ap = Autopilot(port)
    try:
        ap.run_lockstep(25)
        _, err = proc.communicate(timeout=10)
    finally:
        ap.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert len(log.read_text().splitlines()) == 1 + 26


def test_bad_scenario_exits_with_a_clear_message(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[gnss]\nrate_hz = -1.0\n")
    proc = subprocess.run(
        [sys.executable, "-m", "plant.process", "--scenario", str(bad), "--listen",
         f"udpin:127.0.0.1:{_free_udp_port()}"],
        cwd=REPO, capture_output=True, text=True, timeout=30,
    )  # fmt: skip
    assert proc.returncode == 2
    assert "gnss.rate_hz" in proc.stderr and str(bad) in proc.stderr


# -- the pure HIL conversions used by the process ------------------------------------------------


def _gnss_reading(heading_rad: float, cog_rad: float):
    import numpy as np

    from plant.sensors import GnssReading

    return GnssReading(
        1_000_000, math.radians(63.4389), math.radians(10.3985), 1.5,
        np.array([0.3, -0.2, 0.01]), 0.36, cog_rad, heading_rad, 0.01, -0.02,
    )  # fmt: skip


def test_hil_gps_units_and_the_north_yaw_convention():
    from plant.hil import gnss_from_hil_gps, hil_gps_from_gnss

    north = hil_gps_from_gnss(_gnss_reading(0.0, -1e-9))
    assert north.yaw == 36000  # 0 would mean "not available"
    assert north.cog == 0
    west = hil_gps_from_gnss(_gnss_reading(-math.pi / 2, math.pi))
    assert (west.yaw, west.cog) == (27000, 18000)
    assert (west.lat, west.lon, west.alt) == (634389000, 103985000, 1500)
    assert (west.vn, west.ve, west.vd, west.vel) == (30, -20, 1, 36)
    from plant.hil import attitude_from_ins

    att = attitude_from_ins(_gnss_reading(-math.pi / 2, math.pi), [0.1, 0.2, 0.3])
    assert att.time_boot_ms == 1000
    back = gnss_from_hil_gps(west, att)
    assert back.heading_rad == pytest.approx(-math.pi / 2)
    assert back.lat_rad == pytest.approx(math.radians(63.4389), abs=1e-9)
    assert back.roll_rad == pytest.approx(0.01) and back.pitch_rad == pytest.approx(-0.02)


def test_hil_sensor_round_trip_and_actuator_decoding():
    import numpy as np

    from plant.hil import (
        ActuatorControlsError,
        decode_actuator_controls,
        hil_sensor_from_imu,
        imu_from_hil_sensor,
    )
    from plant.sensors import ImuReading

    reading = ImuReading(
        40_000, np.array([0.1, -0.2, -9.81]), np.array([0.01, 0.02, -0.3]), np.array([0.1, 0, 0.5])
    )
    msg = hil_sensor_from_imu(reading)
    mav = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=200)
    decoded = mav.parse_buffer(msg.pack(mav))[0]
    back = imu_from_hil_sensor(decoded)
    assert back.time_usec == 40_000
    np.testing.assert_allclose(back.accel_b, reading.accel_b, rtol=1e-6)
    np.testing.assert_allclose(back.gyro_b, reading.gyro_b, rtol=1e-6)
    assert decoded.abs_pressure == pytest.approx(1013.25)

    cmd = decode_actuator_controls(actuator_controls_message(40_000, 1.0, -1.0))
    assert (cmd.time_usec, cmd.c_left, cmd.c_right, cmd.lockstep) == (40_000, 1.0, -1.0, True)
    bad = actuator_controls_message(40_000, 0.0, 0.0)
    bad.controls[1] = 1.5
    with pytest.raises(ActuatorControlsError, match=r"controls\[1\]"):
        decode_actuator_controls(bad)
    bad.controls[1] = math.nan
    with pytest.raises(ActuatorControlsError, match="right"):
        decode_actuator_controls(bad)
    with pytest.raises(ActuatorControlsError, match="HIL_ACTUATOR_CONTROLS"):
        decode_actuator_controls(msg)
