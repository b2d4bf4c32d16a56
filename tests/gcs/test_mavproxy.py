"""MAVProxy, the field's command-line ground station, against a real ``otter-autopilot``.

MAVProxy (``pip install mavproxy``, in the ``test`` extra) runs headless: its console reads
commands from a pipe on stdin and prints to stdout, so the test types what a user would
(``wp load``, ``wp list``, ``wp save``, ``param set``) and waits for MAVProxy's own replies,
each with a deadline. What MAVProxy did is then checked from the other side with otter-gcs
over a second GCS link of the autopilot (shared/reference/mavlink_interop.md lists what
MAVProxy needs: requests addressed to it, no final download ACK, the full parameter list
before ``param set``, MAVFTP answered with NAK).
"""

from __future__ import annotations

import importlib.util
import queue
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from autopilot.vehicle.configuration import VesselModel, default_parameter_table
from gcs.cli import download_items
from gcs.connection import VehicleConnection
from gcs.mission_file import read_mission_file

REPO = Path(__file__).resolve().parents[2]
MAVPROXY = Path(sys.executable).parent / "mavproxy.py"
START_TIMEOUT_S = 20.0

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        importlib.util.find_spec("MAVProxy") is None or not MAVPROXY.exists(),
        reason=f"MAVProxy not installed (no MAVProxy package or no {MAVPROXY}); "
        "pip install -e '.[test]'",
    ),
]


import sitl_support as _sitl  # noqa: E402 - tests/support is on sys.path (pyproject.toml)


class MavproxyConsole:
    """MAVProxy with its console on pipes; every wait has a deadline."""

    def __init__(self, master_url: str, workdir: Path) -> None:
        self.proc = subprocess.Popen(
            [
                sys.executable,
                str(MAVPROXY),
                "--master",
                master_url,
                "--source-system",
                "255",
                "--state-basedir",
                str(workdir),
            ],
            cwd=workdir,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
        )
        self.lines: list[str] = []
        self._queue: queue.Queue[str | None] = queue.Queue()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self._queue.put(line.rstrip("\n"))
        self._queue.put(None)

    def send(self, command: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def expect(self, pattern: str, timeout_s: float) -> re.Match:
        """The first new output line matching ``pattern``."""
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            try:
                line = self._queue.get(timeout=left)
            except queue.Empty:
                break
            if line is None:
                break
            self.lines.append(line)
            match = re.search(pattern, line)
            if match:
                return match
        tail = "\n".join(self.lines[-15:])
        raise AssertionError(f"MAVProxy printed no {pattern!r} within {timeout_s} s:\n{tail}")

    def stop(self) -> None:
        if self.proc.poll() is None:
            try:
                self.send("exit")
                self.proc.wait(10)
            except (BrokenPipeError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait(10)
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        self._reader.join(10)
        if self.proc.stdout is not None:
            self.proc.stdout.close()


def _same_items(got, expected, tol_deg: float) -> None:
    assert len(got) == len(expected)
    for a, b in zip(got, expected, strict=True):
        assert (a.seq, a.frame, a.command, a.current, a.autocontinue) == (
            b.seq,
            b.frame,
            b.command,
            b.current,
            b.autocontinue,
        )
        assert (a.param1, a.param2, a.param3, a.param4, a.z) == (
            b.param1,
            b.param2,
            b.param3,
            b.param4,
            b.z,
        )
        assert abs(a.x - b.x) * 1e-7 <= tol_deg and abs(a.y - b.y) * 1e-7 <= tol_deg


@pytest.mark.parametrize("plant_speed", [None, 1.0], ids=["no-plant", "real-time-plant"])
def test_mavproxy_loads_lists_back_and_sets_a_parameter(
    start_autopilot, start_plant, tmp_path, plant_speed
):
    # Without a plant, and with one on the wall clock (otter-plant --speed 1), which does not
    # wait for the autopilot: the protocols must run while its time runs on.
    mavproxy_gcs, mavproxy_url = _sitl.gcs_link()  # autopilot sends to MAVProxy's udpin
    our_gcs, our_url = _sitl.gcs_listen_link()
    plant_url = None
    if plant_speed is not None:
        plant = start_plant(
            REPO / "missions" / "thesis_case1.toml",
            tmp_path / "truth.csv",
            extra_args=["--speed", f"{plant_speed:g}"],
        )
        plant_url = plant.autopilot_url
    autopilot = start_autopilot(
        state_dir=tmp_path / "state", gcs_urls=[mavproxy_gcs, our_gcs], plant_url=plant_url
    )
    with VehicleConnection(our_url) as link:
        link.wait_heartbeat(START_TIMEOUT_S)
    source = REPO / "missions" / "thesis.waypoints"
    (tmp_path / "thesis.waypoints").write_text(source.read_text())
    expected = read_mission_file(source).mission
    n_params = len(default_parameter_table(VesselModel.otter()))

    console = MavproxyConsole(mavproxy_url, tmp_path)
    try:
        console.expect(r"Detected vehicle 1:1", 20.0)
        console.expect(rf"Received {n_params} parameters", 20.0)
        console.send("wp load thesis.waypoints")
        console.expect(rf"Loaded {len(expected)} waypoints from thesis.waypoints", 10.0)
        console.expect(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 10.0)
        console.send("wp list")
        listed = console.expect(r"Saved (\d+) waypoints to", 10.0)
        assert int(listed.group(1)) == len(expected)
        console.send("wp save listed.waypoints")
        console.expect(rf"Saved {len(expected)} waypoints to listed.waypoints", 10.0)
        console.send("param set WP_SPEED 1.5")
        console.expect(r"WP_SPEED set to 1.5", 10.0)  # the autopilot's STATUSTEXT
    finally:
        console.stop()
        assert autopilot.running, autopilot.log_text()

    # MAVProxy's listing, as it saved it (6 decimals of a degree)
    _same_items(read_mission_file(tmp_path / "listed.waypoints").mission, expected, 1.0e-6)
    # what the vehicle holds (MAVProxy truncates to 1e-7 deg when it uploads)
    with VehicleConnection(our_url) as link:
        link.wait_heartbeat(5.0)
        _same_items(download_items(link, 0), expected, 1.0e-7)
    done = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "--connect", our_url, "param", "get", "WP_SPEED"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert (done.returncode, done.stdout.strip()) == (0, "WP_SPEED = 1.5"), done.stderr
