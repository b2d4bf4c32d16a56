"""MAVProxy, the field's command-line ground station, against a real ``otter-autopilot``.

MAVProxy (``pip install mavproxy``, in the ``test`` extra) runs headless: its console reads
commands from a pipe on stdin and prints to stdout, so the test types what a user would
(``wp load``, ``wp list``, ``wp save``, ``param set``) and waits for MAVProxy's own replies,
each with a deadline. What MAVProxy did is then checked from the other side with otter-gcs
over a second GCS link of the autopilot (docs/mavlink_interop.md lists what
MAVProxy needs: requests addressed to it, no final download ACK, the full parameter list
before ``param set``, MAVFTP answered with NAK).
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest
import sitl_support as _sitl  # tests/support is on sys.path (pyproject.toml)
from mavproxy_console import MAVPROXY, MavproxyConsole, same_items

from autopilot.vehicle.configuration import VesselModel, default_parameter_table
from gcs.cli import download_items
from gcs.connection import VehicleConnection
from gcs.mission_file import read_mission_file

REPO = Path(__file__).resolve().parents[2]
START_TIMEOUT_S = 20.0

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        importlib.util.find_spec("MAVProxy") is None or not MAVPROXY.exists(),
        reason=f"MAVProxy not installed (no MAVProxy package or no {MAVPROXY}); "
        "pip install -e '.[test]'",
    ),
]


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
    same_items(read_mission_file(tmp_path / "listed.waypoints").mission, expected, 1.0e-6)
    # what the vehicle holds (MAVProxy truncates to 1e-7 deg when it uploads)
    with VehicleConnection(our_url) as link:
        link.wait_heartbeat(5.0)
        same_items(download_items(link, 0), expected, 1.0e-7)
    done = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "--connect", our_url, "param", "get", "WP_SPEED"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert (done.returncode, done.stdout.strip()) == (0, "WP_SPEED = 1.5"), done.stderr
