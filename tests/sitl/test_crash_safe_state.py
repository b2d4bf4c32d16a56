"""Crash-safe state: ``kill -9`` of a real ``otter-autopilot`` at random moments of a series of
uploads, restart, download: the plan is the old one or the new one, never a mix; the boat
comes back disarmed in HOLD; a damaged state file is reported, moved aside, defaults used.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import pytest
import sitl_support as _sitl

from autopilot.vehicle.modes import Mode
from gcs.cli import download_items, upload_items
from gcs.connection import VehicleConnection
from gcs.mission_client import MissionClient
from gcs.mission_file import read_mission_file

REPO = Path(__file__).resolve().parents[2]
UPLOADS = 50
KILLS = 10
START_TIMEOUT_S = 30.0
SEED = 2026

pytestmark = pytest.mark.slow


def _plan(k: int) -> tuple:
    """Upload k's plan: 3 to 9 items, every item tagged with k (a mix shows)."""
    base = tuple(read_mission_file(REPO / "missions" / "thesis.waypoints").mission)
    n = 3 + k % 7
    items = [dataclasses.replace(base[i % len(base)], seq=i) for i in range(n)]
    return tuple(dataclasses.replace(i, x=i.x + 10 * k, y=i.y - 10 * k) for i in items)


def _key(items) -> list[tuple]:
    return [(i.seq, i.command, i.x, i.y) for i in items]


def test_kill_9_during_uploads_leaves_the_old_or_the_new_plan(start_autopilot, tmp_path):
    rng = np.random.default_rng(SEED)
    state = tmp_path / "state"
    gcs_url, client_url = _sitl.gcs_listen_link()
    kill_at = set(rng.choice(np.arange(1, UPLOADS), size=KILLS, replace=False).tolist())
    print(f"seed {SEED}: kill -9 during uploads {sorted(kill_at)}")
    accepted: tuple = ()
    outcomes = {"old": 0, "new": 0}
    autopilot = start_autopilot(state_dir=state, gcs_urls=[gcs_url])
    link = VehicleConnection(client_url)
    link.wait_heartbeat(START_TIMEOUT_S)
    try:
        for k in range(UPLOADS):
            plan = _plan(k)
            if k not in kill_at:
                assert upload_items(link, plan, 0) == len(plan)
                accepted = plan
                continue
            # kill -9 mid-upload: after a random number of the vehicle's item requests have
            # been answered (all of them: the kill races the vehicle's save of the plan)
            answer = int(rng.integers(0, len(plan) + 1))
            client = MissionClient(link.system_id, link.component_id, *link.target)
            link.send_all(o.message for o in client.start_upload(plan, 0, time.monotonic()))
            deadline = time.monotonic() + 5.0
            while answer > 0 and not client.finished and time.monotonic() < deadline:
                msg = link.recv(0.1)
                if msg is None:
                    continue
                if msg.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                    answer -= 1
                link.send_all(o.message for o in client.handle(msg, time.monotonic()))
            autopilot.proc.kill()
            autopilot.proc.wait(10)
            link.close()
            autopilot = start_autopilot(state_dir=state, gcs_urls=[gcs_url])
            link = VehicleConnection(client_url)
            heartbeat = link.wait_heartbeat(START_TIMEOUT_S)
            assert not heartbeat.base_mode & 128, "armed after a restart"
            assert heartbeat.custom_mode == int(Mode.HOLD)
            got = _key(download_items(link, 0))
            assert got in (_key(accepted), _key(plan)), f"upload {k}: a mix after kill -9"
            if got == _key(plan):
                outcomes["new"] += 1
                accepted = plan
            else:
                outcomes["old"] += 1
        assert _key(download_items(link, 0)) == _key(accepted)
    finally:
        link.close()
    print(f"{UPLOADS} uploads, {KILLS} kill -9: {outcomes['old']} old, {outcomes['new']} new")
    assert "corrupt" not in " ".join(p.name for p in state.iterdir())


def test_a_damaged_state_file_is_reported_moved_aside_and_defaults_used(start_autopilot, tmp_path):
    state = tmp_path / "state"
    state.mkdir()
    (state / "mission.json").write_text('{"format": "otter-sitl/plan", "version": 2, "ite')
    (state / "parameters.json").write_text("\x00\x01garbage")
    gcs_url, client_url = _sitl.gcs_listen_link()
    autopilot = start_autopilot(state_dir=state, gcs_urls=[gcs_url])
    texts: list[str] = []
    with VehicleConnection(client_url) as link:
        # our HEARTBEAT makes the autopilot announce what it could not load
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline and sum("not loaded" in t for t in texts) < 2:
            msg = link.recv(0.5)
            if msg is not None and msg.get_type() == "STATUSTEXT" and msg.chunk_seq == 0:
                texts.append(msg.text)
        assert download_items(link, 0) == ()
    log = autopilot.log_text()
    assert "Plan type 0 not loaded" in log and "mission.json.corrupt-1" in log
    assert "Parameters not loaded" in log and "parameters.json.corrupt-1" in log
    assert (state / "mission.json.corrupt-1").exists()
    assert (state / "parameters.json.corrupt-1").exists()
    assert any("Plan type 0 not loaded" in t for t in texts), texts
    assert any("Parameters not loaded" in t for t in texts), texts
