"""A plant on the wall clock (``otter-plant --speed 1``, ``otter-sitl run --speed 20``) and the
autopilot's default options.

The plant does not wait for the autopilot's answers, so the lockstep pause must not hold them
back: ground stations get the boat's HEARTBEAT and telemetry at once, on a ``udpout`` link
(the QGroundControl default) and on a ``udpin`` link a client connects to. Times are measured
from the autopilot's "ready" line (its sockets bound); how long its imports take is the
start-up benchmark's business (``benchmarks/bench_startup.py``).
"""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink
from sitl_support import free_udp_port, wait_until

SCENARIO = Path(__file__).resolve().parents[2] / "missions" / "thesis_case1.toml"

pytestmark = pytest.mark.slow


def _receive(sock: socket.socket, parser: mavlink.MAVLink, timeout_s: float) -> list:
    """Messages from the boat's autopilot (system 1, component 1) within ``timeout_s``."""
    sock.settimeout(timeout_s)
    try:
        data = sock.recv(65535)
    except TimeoutError:
        return []
    messages = parser.parse_buffer(data) or []
    return [m for m in messages if (m.get_srcSystem(), m.get_srcComponent()) == (1, 1)]


def _drain(sock: socket.socket) -> None:
    """Drop what waits in the socket's buffer."""
    sock.setblocking(False)
    try:
        while True:
            sock.recv(65535)
    except BlockingIOError:
        pass


def _first(sock: socket.socket, kind: str, timeout_s: float) -> tuple[float, object]:
    """(monotonic time of arrival, message) of the first ``kind`` within ``timeout_s``."""
    parser = mavlink.MAVLink(None)
    deadline = time.monotonic() + timeout_s
    while (left := deadline - time.monotonic()) > 0:
        for msg in _receive(sock, parser, left):
            if msg.get_type() == kind:
                return time.monotonic(), msg
    raise AssertionError(f"no {kind} within {timeout_s:g} s")


def test_ground_stations_get_heartbeats_from_an_autopilot_with_a_real_time_plant(
    start_plant, start_autopilot, tmp_path: Path
) -> None:
    plant = start_plant(SCENARIO, tmp_path / "truth.csv", extra_args=["--speed", "1"])
    with (
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as listener,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as client,
    ):
        listener.bind(("127.0.0.1", 0))
        in_port = free_udp_port()
        autopilot = start_autopilot(
            gcs_urls=[
                f"udpout:127.0.0.1:{listener.getsockname()[1]}",
                f"udpin:127.0.0.1:{in_port}",
            ],
            plant_url=plant.autopilot_url,
        )
        wait_until(lambda: "otter-autopilot: ready" in autopilot.log_text(), 60.0, "ready")
        ready = time.monotonic()
        arrived, _ = _first(listener, "HEARTBEAT", 10.0)
        assert arrived - ready < 2.0

        # a client that connects to the udpin link: its HEARTBEAT, ours back within 2 s (the
        # first radar scan may be loading the avoidance's compiled functions at that moment)
        gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        hello = mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3
        ).pack(gcs)
        sent = time.monotonic()
        client.sendto(hello, ("127.0.0.1", in_port))
        arrived, _ = _first(client, "HEARTBEAT", 10.0)
        assert arrived - sent < 2.0

        # and the telemetry runs on the plant's clock: positions a second apart a second apart
        # (fresh ones: what queued up while the test waited would be older than it looks)
        _drain(listener)
        t0, first = _first(listener, "GLOBAL_POSITION_INT", 5.0)
        time.sleep(2.0)
        _drain(listener)
        t1, later = _first(listener, "GLOBAL_POSITION_INT", 5.0)
        simulated_s = (later.time_boot_ms - first.time_boot_ms) * 1e-3
        assert 0.5 * (t1 - t0) < simulated_s < 1.5 * (t1 - t0) + 0.5
    assert autopilot.running and plant.running
    autopilot.stop()
    assert "plant on its own clock from" in autopilot.log_text()


def test_otter_sitl_flies_the_thesis_mission_with_the_plant_on_the_wall_clock(
    tmp_path: Path,
) -> None:
    # --speed 20: the plant steps on the wall clock and never waits; the ground station's
    # whole sequence (parameters, upload, start, arm) runs while its time runs on.
    out = tmp_path / "out"
    done = subprocess.run(
        [
            sys.executable, "-m", "gcs.sitl", "run", "missions/thesis.waypoints",
            "--scenario", str(SCENARIO), "--plant", "internal", "--speed", "20",
            "--no-plots", "--out", str(out),
        ],
        capture_output=True, text=True, timeout=300, cwd=SCENARIO.parents[1],
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] and summary["waypoints_reached"] == [1, 2, 3, 4, 5, 6]
    assert summary["cross_track_median_m"] < 0.5 and summary["course_error_median_deg"] < 6.2
    assert 8.0 < summary["real_time_factor"] < 22.0
    # the line a person reads: rounded figures (summary.json keeps them all)
    line = re.search(r"median cross-track (\S+) m, median course error (\S+) deg, "
                     r"real-time factor (\d+)x", done.stderr)  # fmt: skip
    assert line is not None, done.stderr[-1000:]
    assert len(line[1].replace("0.", "").lstrip("0")) <= 2
    assert abs(float(line[1]) - summary["cross_track_median_m"]) < 0.006
