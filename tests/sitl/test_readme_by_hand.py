"""README.md's "Running the programs by hand", run as written: real processes, real UDP.

The commands are read from the README's section at test time (a changed README changes the
test): the first block with the plant on the wall clock at ``--speed 1`` and at ``--speed 10``,
and the same block with its first two programs replaced by the ``--sim`` line of the second
block. bash runs the lines themselves (``. .venv/bin/activate`` included) in a scratch folder
that links the repository's ``missions`` and ``.venv``; the only thing added is a wait for the
autopilot's "ready" line before the first ground-station command, as a person would wait.

The README uses the fixed ports 4560 and 14550. Each run gets a private network namespace
(``unshare -rn``, loopback only) where nobody else can hold or hear them, so parallel workers
and other programs never meet; where namespaces are not allowed, runs take turns under an
exclusive lock on a file in the temporary folder and the ports must be free.
"""

from __future__ import annotations

import fcntl
import functools
import itertools
import math
import os
import re
import shlex
import shutil
import signal
import socket
import subprocess
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from gcs.mission_file import read_mission_file
from gcs.sitl import truth_rows
from gcs.tlog import iter_tlog
from plant.geodesy import geodetic_to_ned
from plant.scenario import load_scenario

REPO = Path(__file__).resolve().parents[2]
SECTION = "## Running the programs by hand"
LOCK_PATH = Path(tempfile.gettempdir()) / "otter-sitl-readme-ports.lock"
README_PORTS = (4560, 14550)
SCENARIO = "missions/thesis_case1.toml"
#: Wall-clock limit of one whole block [s].
BLOCK_TIMEOUT_S = 150.0

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("readme-ports")]


def readme_blocks() -> list[list[str]]:
    """The ``sh`` blocks of the README's by-hand section, as lists of non-empty lines."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    start = text.index(SECTION)
    end = min(i for i in (text.find("\n## ", start + 1), text.find("\n### ", start + 1)) if i > 0)
    blocks = re.findall(r"```sh\n(.*?)```", text[start:end], re.S)
    return [[line for line in block.splitlines() if line.strip()] for block in blocks]


def by_hand_lines(variant: str) -> list[str]:
    """The README's commands for ``variant``: "speed1", "speed10" or "sim"."""
    first, sim = readme_blocks()[:2]
    assert first[0] == ". .venv/bin/activate", first
    plant, autopilot = first[1], first[2]
    assert plant.startswith("otter-plant ") and "--speed 1 " in plant, plant
    assert autopilot.startswith("otter-autopilot ") and autopilot.endswith("&"), autopilot
    if variant == "speed10":
        return [first[0], plant.replace("--speed 1 ", "--speed 10 "), *first[2:]]
    if variant == "sim":
        (line,) = [line for line in sim if line.startswith("otter-autopilot --sim ")]
        return [first[0], line, *first[3:]]
    return first


@functools.cache
def private_network() -> bool:
    """True if ``unshare -rn`` gives this user a network namespace with a loopback."""
    if not (shutil.which("unshare") and shutil.which("ip")):
        return False
    probe = subprocess.run(
        ["unshare", "-rn", "ip", "link", "set", "lo", "up"], capture_output=True, timeout=30
    )
    return probe.returncode == 0


@contextmanager
def readme_ports():
    """The README's ports to ourselves: a namespace, or the file lock and free ports."""
    if private_network():
        yield ["unshare", "-rn"], "ip link set lo up"
        return
    with open(LOCK_PATH, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        for port in README_PORTS:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
                try:
                    sock.bind(("127.0.0.1", port))
                except OSError as err:
                    pytest.fail(f"UDP port {port} of the README is held by another program: {err}")
        yield [], ""


def run_block(lines: list[str], workdir: Path) -> tuple[int, str, str]:
    """Run the README lines with bash in ``workdir``; (exit status, stdout, stderr)."""
    (workdir / "missions").symlink_to(REPO / "missions")
    (workdir / ".venv").symlink_to(REPO / ".venv")
    out_path, err_path = workdir / "stdout.txt", workdir / "stderr.txt"
    first_gcs = next(i for i, line in enumerate(lines) if line.startswith("otter-gcs "))
    wait_ready = (
        f'timeout 60 sh -c \'until grep -q "otter-autopilot: ready" {shlex.quote(str(err_path))}'
        f"; do sleep 0.1; done'"
    )
    with readme_ports() as (prefix, setup):
        script = [
            "set -e",
            setup,
            "trap 'kill $(jobs -p) 2>/dev/null; wait' EXIT",
            *lines[:first_gcs],
            wait_ready,
            *lines[first_gcs:],
        ]
        (workdir / "block.sh").write_text("\n".join(script) + "\n")
        with open(out_path, "w") as out, open(err_path, "w") as err:
            proc = subprocess.Popen(
                [*prefix, "bash", "block.sh"],
                cwd=workdir,
                stdout=out,
                stderr=err,
                env={k: v for k, v in os.environ.items() if k != "VIRTUAL_ENV"},
                start_new_session=True,
            )
            try:
                status = proc.wait(BLOCK_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                status = -1
            finally:
                if proc.poll() is None:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait()
    return status, out_path.read_text(), err_path.read_text()


def watch_lines(stdout: str) -> list[dict[str, object]]:
    """The ``watch`` lines: mode, armed, waypoint, speed over ground [m/s], sim time [s]."""
    pattern = re.compile(
        r"^(\w+) (armed|disarmed) wp (\d+)/(\d+) sog ([\d.]+) m/s xte ([+-][\d.]+) m t ([\d.]+) s$"
    )
    lines = []
    for line in stdout.splitlines():
        m = pattern.match(line)
        if m:
            lines.append(
                {"mode": m[1], "armed": m[2] == "armed", "wp": int(m[3]), "sog": float(m[5]),
                 "xte": float(m[6]), "t": float(m[7])}
            )  # fmt: skip
    return lines


def mission_path_ne(scenario_path: Path) -> np.ndarray:
    """The mission's waypoints (north, east) [m] about the scenario origin."""
    scenario = load_scenario(scenario_path)
    items = read_mission_file(REPO / "missions" / "thesis.waypoints").mission[1:]
    return np.array(
        [
            geodetic_to_ned(
                math.radians(i.latitude_deg), math.radians(i.longitude_deg), 0.0,
                scenario.origin_lat_rad, scenario.origin_lon_rad, 0.0,
            )[:2]
            for i in items
        ]
    )  # fmt: skip


def along_path_m(point: np.ndarray, path: np.ndarray) -> tuple[float, float]:
    """(distance to the polyline ``path``, arc length of the nearest point on it) [m] of one
    (north, east) point."""
    best, along, start = math.inf, 0.0, 0.0
    for a, b in itertools.pairwise(path):
        ab = b - a
        length = float(np.linalg.norm(ab))
        s = float(np.clip((point - a) @ ab / length**2, 0.0, 1.0))
        distance = float(np.linalg.norm(point - (a + s * ab)))
        if distance < best:
            best, along = distance, start + s * length
        start += length
    return best, along


@pytest.mark.parametrize("variant", ["speed1", "speed10", "sim"])
def test_the_readme_by_hand_block_flies_the_mission(tmp_path: Path, variant: str) -> None:
    lines = by_hand_lines(variant)
    speed = 10.0 if variant == "speed10" else 1.0
    status, stdout, stderr = run_block(lines, tmp_path)
    assert status == 0, f"{stdout[-3000:]}\n--- stderr:\n{stderr[-3000:]}"
    assert "uploaded missions/thesis.waypoints: 7 mission items" in stdout
    assert "mission started" in stdout and "\narmed\n" in f"\n{stdout}"

    # watch: AUTO, armed, the waypoint advancing, moving at about the cruise speed of 1 m/s
    watched = watch_lines(stdout)
    assert len(watched) >= 5, stdout
    last = watched[-1]
    assert (last["mode"], last["armed"]) == ("AUTO", True), last
    assert 0.5 < last["sog"] < 1.5 or last["wp"] == 7, last
    assert last["wp"] >= 2 and abs(last["xte"]) < 2.0, last
    # simulated time runs at the plant's speed (within what a loaded machine allows)
    span_t = watched[-1]["t"] - watched[0]["t"]
    assert 0.3 * speed * (len(watched) - 1) < span_t < 1.5 * speed * (len(watched) + 1)

    # the log: the ground station saw the boat, its position and the mission's progress
    messages = list(iter_tlog(tmp_path / "run.tlog"))
    kinds = {m.get_type() for _, m in messages}
    assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "MISSION_CURRENT"} <= kinds, kinds
    seqs = [m.seq for _, m in messages if m.get_type() == "MISSION_CURRENT"]
    assert min(seqs) >= 2 and seqs == sorted(seqs)

    # the true track: the boat ends on the mission's path, as far along it as the plant's
    # speed took it in the time the commands took
    rows = truth_rows(tmp_path / "truth.csv")
    off_path, along = along_path_m(rows[-1, 7:9], mission_path_ne(REPO / SCENARIO))
    # At ten times real time a step leaves the autopilot 2 ms of wall time: on a machine busy
    # with other work it answers some steps late, and the plant flies those on stale commands.
    assert off_path < (2.0 if speed == 1 else 5.0), (off_path, along)
    assert along > (50.0 if speed > 1 else 8.0), (off_path, along)
    # the autopilot saw that the plant does not wait for it
    assert re.search(r"plant on its own clock from \d+ us", stderr), stderr[-3000:]
