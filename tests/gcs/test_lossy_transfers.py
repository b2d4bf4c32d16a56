"""Mission transfers over a poor radio: 30 % loss each way, duplicates, reordering, corrupt
bytes (``otter-autopilot --link-faults gcs:...``), with otter-gcs and with MAVProxy.

Each round uploads one of two plans and downloads it again; the download must be the plan
just uploaded, item for item (20 rounds with otter-gcs, 10 with MAVProxy). Real processes,
real UDP on 127.0.0.1. The same radio in memory, where hundreds of rounds take seconds,
tests the clients' retries statistically (tests/gcs/test_mission_client.py and
test_parameter_client.py).
"""

from __future__ import annotations

import dataclasses
import re
import time
from pathlib import Path

import pytest
import sitl_support as _sitl
from mavproxy_console import MAVPROXY, MavproxyConsole, same_items

from gcs.cli import clear_items, download_items, set_parameter, upload_items
from gcs.connection import VehicleConnection
from gcs.mission_file import MissionFile, read_mission_file, write_mission_file

REPO = Path(__file__).resolve().parents[2]
ROUNDS = 20
#: A MAVProxy round takes about 20 s, paced by its own 2 s re-requests of a lost item: ten
#: rounds keep this test under the suite's other work on two cores.
MAVPROXY_ROUNDS = 10
#: ``wp load`` typed at most this often a round: a try gets through with a probability of
#: about 0.4 (count, last item or list lost), so 10 tries lose a round 0.6 % of the time.
MAVPROXY_TRIES = 20
#: Wall time for MAVProxy's "Requesting N waypoints" after ``wp list`` [s]: it sends
#: MISSION_REQUEST_LIST once, so without it the request or the vehicle's MISSION_COUNT was
#: lost and the command is typed again.
LIST_START_S = 1.5
#: Wall time for the items once MAVProxy has the count [s]: it re-requests missing items
#: itself, every 2 s; typing ``wp list`` again would throw away the items it has.
LIST_ITEMS_S = 20.0
FAULTS = "gcs:loss=0.3,dup=0.1,reorder=0.1,delay_ms=10,corrupt=0.02,seed={seed}"
START_TIMEOUT_S = 30.0
#: The autopilots run without a state directory: the protocols over a poor link are what is
#: tested (crash-safe storage has its own tests), and a disk busy with other tests' output can
#: hold a synced write, and with it the vehicle's answer, for seconds.
#: The autopilot's own wall-clock limit [s]: longer than the slowest round trips on a loaded
#: machine, so that the test, not the limit, decides.
AUTOPILOT_LIFETIME_S = 900.0

pytestmark = [pytest.mark.slow, pytest.mark.longest]


def _plans() -> tuple[tuple, tuple]:
    """Two different five-item plans (the thesis mission's first items, and shifted)."""
    items = tuple(read_mission_file(REPO / "missions" / "thesis.waypoints").mission)[:5]
    shifted = tuple(dataclasses.replace(i, x=i.x + 1000, y=i.y - 700) for i in items)
    return items, shifted


def _key(items) -> list[tuple]:
    return [(i.seq, i.command, i.x, i.y, i.param1, i.param2) for i in items]


def test_otter_gcs_uploads_and_downloads_20_of_20_at_30_percent_loss(start_autopilot):
    gcs_url, client_url = _sitl.gcs_listen_link()
    autopilot = start_autopilot(
        gcs_urls=[gcs_url],
        duration_s=AUTOPILOT_LIFETIME_S,
        extra_args=[f"--link-faults={FAULTS.format(seed=1)}"],
    )
    plans = _plans()
    succeeded = 0
    wall0 = time.monotonic()
    with VehicleConnection(client_url) as link:
        link.wait_heartbeat(START_TIMEOUT_S)
        for k in range(ROUNDS):
            plan = plans[k % 2]
            assert upload_items(link, plan, 0) == len(plan)
            succeeded += _key(download_items(link, 0)) == _key(plan)
        # parameter sets over the same link
        for value in (1.1, 1.2, 1.3, 1.4, 1.5):
            assert set_parameter(link, "WP_SPEED", value).value == pytest.approx(value)
    print(f"otter-gcs: {succeeded}/{ROUNDS} round trips in {time.monotonic() - wall0:.1f} s")
    assert succeeded == ROUNDS
    assert autopilot.running, autopilot.log_text()


@pytest.mark.skipif(not MAVPROXY.exists(), reason="MAVProxy not installed")
def test_mavproxy_uploads_and_lists_every_round_at_30_percent_loss(start_autopilot, tmp_path):
    """MAVProxy sends MISSION_COUNT and MISSION_REQUEST_LIST once, and ignores re-requests of
    the last item once it has sent it: when one of those is lost the vehicle gives the upload
    up (its old plan stays) and MAVProxy's console says nothing more. The test then types
    the command again, as a user would; every round must end with MAVProxy listing back the
    plan it loaded, and the tries are counted."""
    mavproxy_gcs, mavproxy_url = _sitl.gcs_link()
    autopilot = start_autopilot(
        gcs_urls=[mavproxy_gcs],
        duration_s=AUTOPILOT_LIFETIME_S,
        extra_args=[f"--link-faults={FAULTS.format(seed=2)}"],
    )
    plans = _plans()
    names = ("a.waypoints", "b.waypoints")
    for name, plan in zip(names, plans, strict=True):
        write_mission_file(tmp_path / name, MissionFile(mission=plan))
    console = MavproxyConsole(mavproxy_url, tmp_path)
    succeeded = loads = 0
    try:
        console.expect(r"Detected vehicle 1:1", START_TIMEOUT_S)
        for k in range(MAVPROXY_ROUNDS):
            plan = plans[k % 2]
            for _attempt in range(MAVPROXY_TRIES):
                loads += 1
                console.send(f"wp load {names[k % 2]}")
                if not _quietly(console, r"Sent all \d+ waypoints|ACCEPTED", 4.0):
                    continue
                listed = _listed(console, tmp_path / f"listed{k}.waypoints")
                if listed is not None and _close(listed, plan):
                    succeeded += 1
                    break
    finally:
        console.stop()
    print(f"MAVProxy: {succeeded}/{MAVPROXY_ROUNDS} rounds, {loads} 'wp load' typed")
    assert succeeded == MAVPROXY_ROUNDS
    assert autopilot.running, autopilot.log_text()


def _quietly(console: MavproxyConsole, pattern: str, timeout_s: float):
    """The match, or None if MAVProxy printed none within ``timeout_s``."""
    try:
        return console.expect(pattern, timeout_s)
    except AssertionError:
        return None


def _close(got, expected) -> bool:
    """The same plan, positions within MAVProxy's 1e-6 deg of its saved files."""
    try:
        same_items(got, expected, 1.0e-6)
    except AssertionError:
        return False
    return True


def _listed(console: MavproxyConsole, path: Path) -> list | None:
    """``wp list`` (typed again while MAVProxy gets no MISSION_COUNT): the plan as MAVProxy
    got it and saved it (``way.txt`` in its directory, copied to ``path``), None if it got
    none."""
    for _attempt in range(10):
        console.send("wp list")
        started = _quietly(console, r"Requesting (\d+) ", LIST_START_S)
        if started is None:
            continue
        if started.group(1) == "0":
            return []
        saved = _quietly(console, r"Saved \d+ waypoints to (\S+)", LIST_ITEMS_S)
        if saved is None:
            continue
        path.write_bytes(Path(saved.group(1)).read_bytes())
        return list(read_mission_file(path).mission)
    return None


def test_a_repeated_clear_all_does_not_clear_the_plan_uploaded_after_it(start_autopilot):
    """A radio that delivers every datagram twice, the copy up to 50 ms late: the copy of a
    MISSION_CLEAR_ALL lands in or after the upload that follows it. The vehicle drops a
    frame it has just heard (same sender, sequence number and checksum), so every round ends
    with the uploaded plan stored, and the autopilot counts the repeats it dropped."""
    gcs_url, client_url = _sitl.gcs_listen_link()
    autopilot = start_autopilot(
        gcs_urls=[gcs_url],
        duration_s=AUTOPILOT_LIFETIME_S,
        extra_args=["--link-faults=gcs:dup=1.0,delay_ms=50,seed=5"],
    )
    plans = _plans()
    with VehicleConnection(client_url) as link:
        link.wait_heartbeat(START_TIMEOUT_S)
        for k in range(6):
            clear_items(link, 0)
            plan = plans[k % 2]
            assert upload_items(link, plan, 0) == len(plan)
            time.sleep(0.1)  # every late copy is in
            assert _key(download_items(link, 0)) == _key(plan), k
    autopilot.stop()
    assert re.search(r"[1-9]\d* repeated ground-station frames", autopilot.log_text())
