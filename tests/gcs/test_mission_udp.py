"""Mission protocol over real UDP against a real ``otter-autopilot`` process.

Round trips of the mission files (mission, fence circles and polygons, rally), refusals with
the right MISSION_ACK code while the stored plan stays, and a second ground station told
DENIED during an upload. One autopilot (no plant: the mission protocol does not need
navigation) serves the whole module on a ``udpin`` GCS link, so several clients can talk to it.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink

from autopilot.vehicle.mission_items import MissionItem
from gcs.cli import download_items, upload_items
from gcs.connection import VehicleConnection
from gcs.mission_client import MissionClient, MissionTransferError
from gcs.mission_file import read_mission_file

REPO = Path(__file__).resolve().parents[2]
MISSIONS = REPO / "missions"
MISSION, FENCE, RALLY = 0, 1, 2
START_TIMEOUT_S = 20.0


import sitl_support as _sitl  # noqa: E402 - tests/support is on sys.path (pyproject.toml)


@pytest.fixture(scope="module")
def autopilot(module_sitl_processes):
    """One autopilot for the module, listening for ground stations on a udpin link."""
    gcs_url, client_url = _sitl.gcs_listen_link()
    process = module_sitl_processes.start_autopilot(gcs_urls=[gcs_url])
    with VehicleConnection(client_url) as link:
        link.wait_heartbeat(START_TIMEOUT_S)
    return process


@pytest.fixture
def link(autopilot):
    with VehicleConnection(autopilot.client_urls[0]) as connection:
        connection.wait_heartbeat(5.0)
        yield connection


def _waypoint(seq: int, lat_deg: float, lon_deg: float, *, command: int = 16) -> MissionItem:
    return MissionItem.from_params(seq, 3, command, (0, 0, 0, 0, lat_deg, lon_deg, 0))


def _home(lat_deg: float = 63.4389, lon_deg: float = 10.3985) -> MissionItem:
    return MissionItem.from_params(0, 0, 16, (0, 0, 0, 0, lat_deg, lon_deg, 0), current=1)


SMALL = (_home(), _waypoint(1, 63.4390, 10.3990), _waypoint(2, 63.4395, 10.3995))


@pytest.mark.parametrize("name", ["thesis.waypoints", "harbour.waypoints"])
def test_waypoints_round_trip_returns_the_same_items(link, name):
    mission = read_mission_file(MISSIONS / name).mission
    assert upload_items(link, mission, MISSION) == len(mission)
    assert download_items(link, MISSION) == mission


def test_plan_round_trip_returns_mission_fence_circles_polygons_and_rally(link):
    contents = read_mission_file(MISSIONS / "thesis.plan")
    commands = {item.command for item in contents.fence}
    assert mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION in commands
    assert mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION in commands
    assert len(contents.rally) == 1
    for mission_type, items in ((MISSION, contents.mission), (FENCE, contents.fence)):
        assert upload_items(link, items, mission_type) == len(items)
    assert upload_items(link, contents.rally, RALLY) == 1
    assert download_items(link, MISSION) == contents.mission
    assert download_items(link, FENCE) == contents.fence
    assert download_items(link, RALLY) == contents.rally


def _gcs(autopilot, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "gcs.cli", "--connect", autopilot.client_urls[0], *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )


@pytest.mark.slow
def test_cli_upload_then_download_of_a_plan_gives_the_same_file_contents(autopilot, tmp_path):
    up = _gcs(autopilot, "upload", str(MISSIONS / "thesis.plan"))
    assert up.returncode == 0, up.stderr
    assert "7 mission, 5 fence, 1 rally" in up.stdout
    out = tmp_path / "back.plan"
    down = _gcs(autopilot, "download", str(out))
    assert down.returncode == 0, down.stderr
    assert read_mission_file(out) == read_mission_file(MISSIONS / "thesis.plan")
    out_wp = tmp_path / "back.waypoints"
    down = _gcs(autopilot, "download", str(out_wp))
    assert down.returncode == 0, down.stderr
    assert read_mission_file(out_wp).mission == read_mission_file(MISSIONS / "thesis.plan").mission


@pytest.mark.parametrize(
    ("bad_item", "code"),
    [
        (_waypoint(2, 63.4395, 10.3995, command=183), mavlink.MAV_MISSION_UNSUPPORTED),
        (_waypoint(2, 100.0, 10.3995), mavlink.MAV_MISSION_INVALID_PARAM5_X),
    ],
    ids=["command-183", "latitude-100deg"],
)
def test_invalid_mission_is_refused_with_its_code_and_the_old_mission_stays(link, bad_item, code):
    assert upload_items(link, SMALL, MISSION) == 3
    bad = (*SMALL[:2], bad_item)
    with pytest.raises(MissionTransferError, match=mavlink.enums["MAV_MISSION_RESULT"][code].name):
        upload_items(link, bad, MISSION)
    try:
        upload_items(link, bad, MISSION)
    except MissionTransferError as err:
        assert err.result_code == code
    assert download_items(link, MISSION) == SMALL


def _expect(link: VehicleConnection, kind: str, timeout_s: float = 2.0):
    deadline = time.monotonic() + timeout_s
    while (left := deadline - time.monotonic()) > 0:
        msg = link.recv(left)
        if msg is not None and msg.get_type() == kind and link.is_from_vehicle(msg):
            return msg
    raise AssertionError(f"no {kind} from the vehicle within {timeout_s} s")


def _send_item(link: VehicleConnection, item: MissionItem) -> None:
    link.send(item.to_message(*link.target))


def test_sequence_gap_is_re_requested_then_refused_invalid_sequence(link):
    assert upload_items(link, SMALL, MISSION) == 3
    items = [_home(), _waypoint(1, 63.4391, 10.3991), _waypoint(2, 63.4392, 10.3992)]
    link.send(mavlink.MAVLink_mission_count_message(*link.target, 3, MISSION))
    assert _expect(link, "MISSION_REQUEST_INT").seq == 0
    _send_item(link, items[0])
    assert _expect(link, "MISSION_REQUEST_INT").seq == 1
    # a gap inside the plan: item 2 instead of 1 is dropped and 1 asked for again (spec)
    _send_item(link, items[2])
    request = _expect(link, "MISSION_REQUEST_INT")
    assert (request.seq, request.mission_type) == (1, MISSION)
    _send_item(link, items[1])
    assert _expect(link, "MISSION_REQUEST_INT").seq == 2
    # a gap past the end: seq 3 of a 3-item plan
    _send_item(link, dataclasses.replace(items[2], seq=3))
    ack = _expect(link, "MISSION_ACK")
    assert (ack.type, ack.mission_type) == (mavlink.MAV_MISSION_INVALID_SEQUENCE, MISSION)
    assert (ack.target_system, ack.target_component) == (link.system_id, link.component_id)
    assert download_items(link, MISSION) == SMALL


def test_second_client_uploading_during_an_upload_gets_denied(autopilot, link):
    assert upload_items(link, SMALL, MISSION) == 3
    new = (_home(), _waypoint(1, 63.4401, 10.4001))
    first = MissionClient(link.system_id, link.component_id, *link.target)
    link.send_all(o.message for o in first.start_upload(new, MISSION, time.monotonic()))
    request = _expect(link, "MISSION_REQUEST_INT")
    assert request.target_system == link.system_id
    # the first upload is now in progress (item 0 not yet sent); a second GCS tries
    with VehicleConnection(autopilot.client_urls[0], system_id=254) as other:
        other.wait_heartbeat(5.0)
        intruder = MissionClient(254, other.component_id, *other.target)
        with pytest.raises(MissionTransferError, match="MAV_MISSION_DENIED") as denied:
            other.run_mission_operation(
                intruder, intruder.start_upload(SMALL[:2], MISSION, time.monotonic())
            )
        assert denied.value.result_code == mavlink.MAV_MISSION_DENIED
    # the first upload goes on and wins
    link.send_all(o.message for o in first.handle(request, time.monotonic()))
    link.drive(
        lambda msg, now: [
            o.message for o in (first.tick(now) if msg is None else first.handle(msg, now))
        ],
        lambda: first.finished,
        30.0,
    )
    assert first.result().count == 2
    assert download_items(link, MISSION) == new
