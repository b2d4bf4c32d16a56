"""``otter-sitl run`` over a poor radio and with MAVLink 2 signing, as a user types it: the
thesis mission still completes on its berth with every frame of the ground-station link
signed, a lossy plant link is carried through by the lockstep's resends, and a fault on a
link the run does not have is refused."""

from __future__ import annotations

import json
import secrets
import subprocess
import sys
from pathlib import Path

from gcs.tlog import iter_tlog

MISSION = "missions/thesis.waypoints"
SCENARIO = "missions/thesis_case1.toml"
POOR_RADIO = "gcs:loss=0.2,dup=0.1,reorder=0.1,corrupt=0.02,seed=3"


def _otter_sitl(out: Path, *args: str, timeout: float = 180.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [
            sys.executable, "-m", "gcs.sitl", "run", MISSION, "--scenario", SCENARIO,
            "--no-plots", "--out", str(out), *args,
        ],
        capture_output=True,
        text=True,
        timeout=timeout,
    )  # fmt: skip


def _frames(tlog: Path) -> list[bytes]:
    return [bytes(msg.get_msgbuf()) for _, msg in iter_tlog(tlog)]


def test_a_signed_mission_over_a_poor_radio_completes_on_its_berth(tmp_path: Path) -> None:
    key = tmp_path / "key"
    key.write_text(secrets.token_hex(32))
    key.chmod(0o600)
    done = _otter_sitl(
        tmp_path / "out", "--plant", "internal", "--link-faults", POOR_RADIO,
        "--signing-key", str(key),
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    # MISSION_CURRENT, streamed, says the mission is complete; where the boat ended is the
    # plant's truth. (The one-shot MISSION_ITEM_REACHED and STATUSTEXT "Docked" may be lost.)
    assert summary["completed"]
    assert summary["final_distance_m"] < 0.2  # m from the berth
    frames = _frames(tmp_path / "out" / "run.tlog")
    assert len(frames) > 1000
    # MAVLink 2 with the signature flag (incompat_flags bit 0), both directions
    assert all(f[0] == 0xFD and f[2] & 0x01 for f in frames)


def test_the_lockstep_carries_a_lossy_plant_link_through(tmp_path: Path) -> None:
    done = _otter_sitl(
        tmp_path / "out", "--plant", "udp", "--link-faults", "plant:loss=0.1,seed=4",
        "--timeout", "20",
    )  # fmt: skip
    assert done.returncode == 1, done.stderr[-3000:]  # 20 s is too short to complete
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert "timeout" in summary["reason"] and summary["waypoints_reached"] == [1, 2]
    plant_log = (tmp_path / "out" / "plant.log").read_text()
    resends = int(plant_log.split("resends=")[1].split()[0])
    assert resends > 100  # about one step in five lost a datagram one way or the other


def test_a_plant_link_fault_without_a_plant_link_is_refused(tmp_path: Path) -> None:
    done = _otter_sitl(tmp_path / "out", "--plant", "internal", "--link-faults", "plant:loss=0.1")
    assert done.returncode == 2
    assert "--plant internal has no plant link" in done.stderr
