"""``otter-autopilot --sim``: the plant core inside the autopilot process (real subprocess,
real UDP to the ground station); the whole-mission comparison with the UDP plant is in
``test_sitl_runs.py``."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gcs.connection import VehicleConnection
from gcs.sitl import free_udp_port, truth_rows

SCENARIO = Path("missions/thesis_case1.toml")


def _autopilot(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "autopilot.node.process", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--sim", str(SCENARIO), "--plant", "udpout:127.0.0.1:4560"], "exclude each other"),
        (["--seed", "3"], "--seed needs --sim"),
        (["--speed", "2"], "--speed needs --sim"),
        (["--sim", str(SCENARIO), "--speed", "-1"], "real-time factor > 0"),
        (["--sim", str(SCENARIO), "--seed", "-4"], "integer >= 0"),
        (["--sim", str(SCENARIO), "--link-faults", "plant:loss=0.1"], "--sim has no plant link"),
    ],
)
def test_bad_options_exit_2_with_the_reason(args: list[str], message: str) -> None:
    done = _autopilot(*args)
    assert done.returncode == 2
    assert message in done.stderr


def test_bad_scenario_exits_2_naming_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[current]\nV_c_max = -1\n")
    done = _autopilot("--sim", str(bad), "--gcs", f"udpout:127.0.0.1:{free_udp_port()}")
    assert done.returncode == 2
    assert "bad.toml" in done.stderr


def test_real_time_mode_steps_on_the_wall_clock_and_answers_a_ground_station(
    tmp_path: Path,
) -> None:
    # 20x real time for 2 s of wall time: about 40 s simulated. The plant does not wait, so the
    # node answers every step; disarmed, with zero thrust: the boat stays where it started.
    port = free_udp_port()
    truth = tmp_path / "truth.csv"
    process = subprocess.Popen(
        [
            sys.executable, "-m", "autopilot.node.process", "--sim", str(SCENARIO),
            "--speed", "20", "--duration", "2", "--truth-log", str(truth),
            "--gcs", f"udpout:127.0.0.1:{port}",
        ],
        stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    try:
        with VehicleConnection(f"udpin:127.0.0.1:{port}") as link:
            heartbeat = link.wait_heartbeat(timeout_s=10.0)
            assert heartbeat is not None
        _, stderr = process.communicate(timeout=30)
    finally:
        process.kill()
    assert process.returncode == 0, stderr
    rows = truth_rows(truth)
    t = rows[:, 0]
    np.testing.assert_allclose(np.diff(t), 0.02, atol=1e-9)
    assert 15.0 < t[-1] < 42.0  # at most 20x, and not far below it on a busy machine
    north, east = rows[:, 7], rows[:, 8]
    assert np.hypot(north - north[0], east - east[0]).max() < 5.0  # current drift only
