"""``otter-gcs`` as a subprocess against real ``otter-autopilot``/``otter-plant`` over UDP.

The error messages a user reads (unreachable vehicle, rejected upload with the MAV_MISSION
code in words, bad file with its line), the arm/mode/disarm round trip as the vehicle's
HEARTBEAT shows it, ``watch`` lines, and a ``log`` tlog that pymavlink's mavlogdump.py reads.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from autopilot.vehicle.modes import Mode
from gcs.connection import VehicleConnection
from gcs.tlog import iter_tlog

REPO = Path(__file__).resolve().parents[2]
SCENARIO = REPO / "missions" / "thesis_case1.toml"
START_TIMEOUT_S = 20.0
MAVLOGDUMP = Path(sys.executable).parent / "mavlogdump.py"


import sitl_support as _sitl  # noqa: E402 - tests/support is on sys.path (pyproject.toml)


def _gcs(url: str, *args: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "gcs.cli", "--connect", url, *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )


@pytest.fixture(scope="module")
def vehicle(module_sitl_processes, tmp_path_factory):
    """Plant + autopilot; the autopilot listens for ground stations (udpin), so the test's
    own link (sysid 254) and each otter-gcs call can talk to it at once."""
    base = tmp_path_factory.mktemp("cli")
    plant = module_sitl_processes.start_plant(SCENARIO, base / "truth.csv", duration_s=600)
    gcs_url, client_url = _sitl.gcs_listen_link()
    autopilot = module_sitl_processes.start_autopilot(
        state_dir=base / "state", gcs_urls=[gcs_url], plant_url=plant.autopilot_url
    )
    with VehicleConnection(client_url, system_id=254) as link:
        link.wait_heartbeat(START_TIMEOUT_S)
    return autopilot


@pytest.fixture
def watcher(vehicle):
    with VehicleConnection(vehicle.client_urls[0], system_id=254) as link:
        link.wait_heartbeat(5.0)
        yield link


def _heartbeat_where(link: VehicleConnection, condition, timeout_s: float = 5.0):
    deadline = time.monotonic() + timeout_s
    last = None
    while (left := deadline - time.monotonic()) > 0:
        msg = link.recv(left)
        if msg is not None and msg.get_type() == "HEARTBEAT" and link.is_from_vehicle(msg):
            last = msg
            if condition(msg):
                return msg
    raise AssertionError(f"no matching HEARTBEAT within {timeout_s} s; last: {last}")


def _armed(msg) -> bool:
    return bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


def test_unreachable_vehicle_is_a_one_line_error_within_the_timeout():
    url = f"udpin:127.0.0.1:{_sitl.free_udp_port()}"
    start = time.monotonic()
    done = _gcs(url, "--connect-timeout", "0.5", "arm")
    assert time.monotonic() - start < 5.0
    assert done.returncode == 1
    assert done.stderr.strip() == (
        f"otter-gcs: no HEARTBEAT from system 1 on {url} within 0.5 s: "
        "is otter-autopilot running and sending there?"
    )
    assert "Traceback" not in done.stderr


def test_bad_file_names_the_file_and_line(tmp_path):
    path = tmp_path / "bad.waypoints"
    path.write_text(
        "QGC WPL 110\n"
        "0\t1\t0\t16\t0\t0\t0\t0\t63.4389\t10.3985\t0\t1\n"
        "1\t0\t3\t16\t0\t0\t0\t0\t100.0\t10.3985\t0\t1\n"
    )
    # a bad file is reported before any vehicle is needed
    done = _gcs(f"udpin:127.0.0.1:{_sitl.free_udp_port()}", "upload", str(path))
    assert done.returncode == 1
    assert done.stderr.startswith(f"otter-gcs: {path}, line 3:")
    assert "latitude" in done.stderr.lower()
    assert "Traceback" not in done.stderr


def test_rejected_upload_names_the_mission_result_in_words(vehicle, tmp_path):
    path = tmp_path / "loiter.waypoints"
    path.write_text(
        "QGC WPL 110\n"
        "0\t1\t0\t16\t0\t0\t0\t0\t63.4389\t10.3985\t0\t1\n"
        "1\t0\t3\t183\t0\t0\t0\t0\t63.4390\t10.3985\t0\t1\n"
    )
    done = _gcs(vehicle.client_urls[0], "upload", str(path))
    assert done.returncode == 1
    assert "vehicle rejected the mission: MAV_MISSION_UNSUPPORTED (Command is not supported.)" in (
        done.stderr
    )
    assert "Traceback" not in done.stderr


@pytest.mark.slow
def test_mode_arm_disarm_round_trip_shows_in_heartbeat(vehicle, watcher):
    url = vehicle.client_urls[0]
    done = _gcs(url, "mode", "MANUAL")
    assert (done.returncode, done.stdout.strip()) == (0, "mode MANUAL"), done.stderr
    _heartbeat_where(watcher, lambda m: m.custom_mode == Mode.MANUAL)
    # navigation needs the plant's first fixes; arming is retried until it is ready
    deadline = time.monotonic() + 10.0
    while (done := _gcs(url, "arm")).returncode != 0 and time.monotonic() < deadline:
        assert "TEMPORARILY_REJECTED" in done.stderr
        time.sleep(0.2)
    assert (done.returncode, done.stdout.strip()) == (0, "armed"), done.stderr
    beat = _heartbeat_where(watcher, _armed)
    assert beat.custom_mode == Mode.MANUAL
    assert beat.system_status == mavlink.MAV_STATE_ACTIVE
    # armed, the simulation runs: watch shows speed, cross-track error and time
    done = _gcs(url, "watch", "--duration", "1.5")
    assert done.returncode == 0, done.stderr
    last = done.stdout.strip().splitlines()[-1]
    fields = re.match(r"^MANUAL armed wp (\S+) sog (\S+) m/s xte (\S+) m t (\S+) s$", last)
    assert fields is not None, last
    assert float(fields.group(2)) < 0.5  # MANUAL without input: the boat drifts at most
    assert float(fields.group(4)) > 1.0
    done = _gcs(url, "mode", "LOITER")
    assert (done.returncode, done.stdout.strip()) == (0, "mode LOITER"), done.stderr
    beat = _heartbeat_where(watcher, lambda m: m.custom_mode == Mode.LOITER and _armed(m))
    assert mavutil.mode_string_v10(beat) == "LOITER"  # pymavlink names Rover's mode 5
    done = _gcs(url, "mode", "HOLD")
    assert done.returncode == 0, done.stderr
    _heartbeat_where(watcher, lambda m: m.custom_mode == Mode.HOLD and _armed(m))
    done = _gcs(url, "disarm")
    assert (done.returncode, done.stdout.strip()) == (0, "disarmed"), done.stderr
    beat = _heartbeat_where(watcher, lambda m: not _armed(m))
    assert beat.custom_mode == Mode.HOLD
    done = _gcs(url, "mode", "ACRO")
    assert done.returncode == 1
    assert "unknown mode 'ACRO'" in done.stderr


def test_watch_prints_status_lines_when_not_a_terminal(vehicle):
    done = _gcs(vehicle.client_urls[0], "watch", "--duration", "2.5")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    assert 1 <= len(lines) <= 3  # at most one line a second on a pipe
    # disarmed, the lockstep simulation stands still: only the wall-clock HEARTBEAT flows
    pattern = r"^(HOLD|MANUAL) disarmed wp \S+ sog \S+ m/s xte \S+ m t \S+ s$"
    assert all(re.match(pattern, line) for line in lines), lines
    assert "\r" not in done.stdout


def test_log_writes_a_tlog_that_mavlogdump_reads(vehicle, tmp_path):
    path = tmp_path / "out.tlog"
    before_us = time.time_ns() // 1000
    done = _gcs(vehicle.client_urls[0], "log", str(path), "--duration", "2")
    after_us = time.time_ns() // 1000
    assert done.returncode == 0, done.stderr
    logged = int(re.match(r"logged (\d+) messages", done.stdout).group(1))
    records = list(iter_tlog(path))
    from_vehicle = [m for _, m in records if m.get_srcSystem() == 1]
    assert len(from_vehicle) == logged
    assert all(before_us <= t <= after_us for t, _ in records)
    assert sum(m.get_type() == "HEARTBEAT" for m in from_vehicle) >= 2
    dump = subprocess.run(
        [sys.executable, str(MAVLOGDUMP), "--types", "HEARTBEAT", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert dump.returncode == 0, dump.stderr
    beats = [line for line in dump.stdout.splitlines() if "HEARTBEAT" in line]
    assert len(beats) == sum(m.get_type() == "HEARTBEAT" for _, m in records)
    assert any("type : 11" in line and "autopilot : 3" in line for line in beats)


def test_run_ends_with_link_lost_when_the_autopilot_dies(module_sitl_processes):
    from gcs.mission_file import read_mission_file
    from gcs.run_mission import run_mission_udp
    from gcs.run_sequence import RunPlan

    gcs_url, client_url = _sitl.gcs_link()
    # no plant: arming stays TEMPORARILY_REJECTED; the process exits by itself after 4 s
    module_sitl_processes.start_autopilot(gcs_urls=[gcs_url], duration_s=4.0)
    mission = read_mission_file(REPO / "missions" / "thesis.waypoints").mission
    phases: list[str] = []
    start = time.monotonic()
    result = run_mission_udp(
        client_url,
        RunPlan(mission),
        status=phases.append,
        connect_timeout_s=START_TIMEOUT_S,
        link_timeout_s=2.5,
    )
    assert time.monotonic() - start < START_TIMEOUT_S
    assert not result.completed
    assert re.match(r"link lost: nothing from system 1 for 2\.\d s in phase arm", result.reason)
    assert phases == ["phase upload", "phase start", "phase arm"]  # no parameters to set
