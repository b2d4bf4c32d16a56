"""MAVSDK, the drone SDK of the Dronecode stack, against real ``otter-autopilot``/``otter-plant``.

Issue 4 asks that the autopilot work with QGroundControl, MAVProxy and MAVSDK. MAVSDK-Python's
classic API (``System().connect()``) is the ``mavsdk-grpc`` package (in the ``test`` extra): a
gRPC client of the ``mavsdk_server`` binary bundled in its wheel. The test starts that server
itself (so its log is a file the assertion messages quote, and teardown stops it) listening on
``udpin://127.0.0.1:P``, where the autopilot sends with ``--gcs udpout:127.0.0.1:P``.

What MAVSDK needs from the vehicle is listed in docs/mavlink_interop.md: a
heartbeat of component 1 with MAV_AUTOPILOT_ARDUPILOTMEGA (so it reads custom_mode with
ArduPilot Rover's numbers: HOLD 4, AUTO 10 shown as MISSION), MISSION_REQUEST_INT in order,
MAVSDK's first item kept as a waypoint (it sends no home item), items downloaded in the frame
they were sent in (6, GLOBAL_RELATIVE_ALT_INT), PARAM_SET echoed with the exact value,
MISSION_CURRENT for progress, MISSION_ITEM_REACHED for "finished", and GLOBAL_POSITION_INT
for the position.
"""

from __future__ import annotations

import asyncio
import gc
import importlib.util
import math
import socket
import subprocess
import time
import traceback
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import TypeVar

import pytest

from autopilot.vehicle.configuration import VesselModel, default_parameter_table
from gcs.mission_file import read_mission_file

REPO = Path(__file__).resolve().parents[2]
SCENARIO = REPO / "missions" / "thesis_case1.toml"
WAYPOINTS = REPO / "missions" / "thesis.waypoints"
#: Wall-clock limit of one whole MAVSDK session [s] (the plant runs far faster than real time).
SESSION_TIMEOUT_S = 60.0
#: Autopilot start (imports, numba cache) until MAVSDK has discovered it [s].
CONNECT_TIMEOUT_S = 20.0
#: One telemetry value or one request/answer [s].
STEP_TIMEOUT_S = 5.0
#: The thesis path (3 x 20-50 m legs at ~1 m/s) in simulated time is well under this [s wall].
MISSION_TIMEOUT_S = 30.0
#: Mean Earth radius for the small distances compared here [m].
EARTH_RADIUS_M = 6_371_000.0
#: A degE7 field carries lat/lon to 1e-7 deg.
DEG_E7 = 1.0e-7

_SPEC = importlib.util.find_spec("mavsdk_grpc")
MAVSDK_SERVER = (
    Path(next(iter(_SPEC.submodule_search_locations))) / "bin" / "mavsdk_server"
    if _SPEC is not None and _SPEC.submodule_search_locations
    else None
)

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        MAVSDK_SERVER is None or not MAVSDK_SERVER.is_file(),
        reason=f"MAVSDK-Python not installed (no mavsdk_grpc package or no bundled "
        f"mavsdk_server at {MAVSDK_SERVER}); pip install -e '.[test]'",
    ),
]


import sitl_support as _sitl  # noqa: E402 - tests/support is on sys.path (pyproject.toml)

T = TypeVar("T")


def _free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (for mavsdk_server's gRPC)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


class MavsdkServer:
    """``mavsdk_server`` on a free gRPC port, its output in ``log_path``; stop() ends it."""

    def __init__(self, connection_url: str, log_path: Path) -> None:
        self.grpc_port = _free_tcp_port()
        self.log_path = log_path
        self._log = log_path.open("w", encoding="utf-8")
        self.proc = subprocess.Popen(
            [str(MAVSDK_SERVER), "-p", str(self.grpc_port), connection_url],
            stdout=self._log,
            stderr=subprocess.STDOUT,
        )

    def log_tail(self, lines: int = 25) -> str:
        """The last lines the server printed."""
        text = self.log_path.read_text(encoding="utf-8", errors="replace")
        return "\n".join(text.splitlines()[-lines:])

    def stop(self) -> None:
        """Terminate (then kill) the server; idempotent."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5.0)
        self._log.close()


async def _first_where(
    stream: Callable[[], AsyncIterator[T]],
    condition: Callable[[T], bool],
    timeout_s: float,
    what: str,
) -> T:
    """The first value of a MAVSDK stream that meets ``condition``; AssertionError naming
    ``what`` and the last value seen after ``timeout_s``."""
    seen: list[T] = []

    async def scan() -> T:
        async for value in stream():
            seen.append(value)
            if condition(value):
                return value
        raise AssertionError(f"{what}: the MAVSDK stream ended")

    try:
        return await asyncio.wait_for(scan(), timeout_s)
    except TimeoutError:
        last = seen[-1] if seen else "nothing"
        raise AssertionError(f"{what}: not within {timeout_s:g} s; last value: {last}") from None


def _distance_m(lat1_deg: float, lon1_deg: float, lat2_deg: float, lon2_deg: float) -> float:
    """Flat-Earth distance between two nearby points [m]."""
    d_north = math.radians(lat2_deg - lat1_deg) * EARTH_RADIUS_M
    d_east = math.radians(lon2_deg - lon1_deg) * EARTH_RADIUS_M * math.cos(math.radians(lat1_deg))
    return math.hypot(d_north, d_east)


def _waypoint(lat_deg: float, lon_deg: float):
    """A MAVSDK MissionItem to sail to (lat, lon) [deg], everything else MAVSDK's default."""
    from mavsdk_grpc.mission import MissionItem

    nan = float("nan")
    return MissionItem(
        latitude_deg=lat_deg,
        longitude_deg=lon_deg,
        relative_altitude_m=0.0,
        speed_m_s=nan,
        is_fly_through=True,
        gimbal_pitch_deg=nan,
        gimbal_yaw_deg=nan,
        camera_action=MissionItem.CameraAction.NONE,
        loiter_time_s=nan,
        camera_photo_interval_s=nan,
        acceptance_radius_m=nan,
        yaw_deg=nan,
        camera_photo_distance_m=nan,
        vehicle_action=MissionItem.VehicleAction.NONE,
    )


def _calm_scenario(path: Path) -> Path:
    """The thesis world without current and with the boat at rest: on the wall clock the boat
    then stays where it starts until armed, as in lockstep."""
    text = SCENARIO.read_text(encoding="utf-8")
    for old, new in (("V_c0 = 0.1", "V_c0 = 0.0"), ("fixed = false", "fixed = true"),
                     ("surge_mps = 1.0", "surge_mps = 0.0")):  # fmt: skip
        assert old in text, old
        text = text.replace(old, new)
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture(params=[None, 5.0], ids=["lockstep", "real-time-x5"])
def vehicle(request, start_autopilot, start_plant, tmp_path):
    """Plant + autopilot sending to a MAVSDK ``udpin`` port; yields (server, autopilot).

    Once in lockstep, once with the plant on the wall clock (five times real time) in a calm
    world."""
    speed = request.param
    if speed is None:
        plant = start_plant(SCENARIO, tmp_path / "truth.csv", duration_s=600)
    else:
        plant = start_plant(
            _calm_scenario(tmp_path / "calm.toml"),
            tmp_path / "truth.csv",
            duration_s=600,
            extra_args=["--speed", f"{speed:g}"],
        )
    port = _sitl.free_udp_port()
    autopilot = start_autopilot(
        state_dir=tmp_path / "state",
        gcs_urls=[f"udpout:127.0.0.1:{port}"],
        plant_url=plant.autopilot_url,
    )
    server = MavsdkServer(f"udpin://127.0.0.1:{port}", tmp_path / "mavsdk_server.log")
    try:
        yield server, autopilot
    finally:
        server.stop()


async def _connect(server: MavsdkServer):
    from mavsdk_grpc import System

    drone = System(mavsdk_server_address="127.0.0.1", port=server.grpc_port)
    # connect() returns once mavsdk_server has discovered component 1 and opened its gRPC port.
    await asyncio.wait_for(drone.connect(), CONNECT_TIMEOUT_S)
    await _first_where(
        drone.core.connection_state, lambda s: s.is_connected, STEP_TIMEOUT_S, "is_connected"
    )
    return drone


def _run(session, server: MavsdkServer, autopilot) -> None:
    """Run one asyncio MAVSDK session; a failure quotes where it failed and both sides' logs.

    The failure is raised only after the session's frames are gone and collected: they hold
    the ``System``, whose ``__del__`` cannot run once the interpreter shuts down.
    """
    failure = None
    try:
        asyncio.run(asyncio.wait_for(session(), SESSION_TIMEOUT_S))
    except (AssertionError, TimeoutError):
        failure = (
            f"{traceback.format_exc(limit=-4)}\n--- mavsdk_server:\n{server.log_tail()}\n"
            f"--- otter-autopilot:\n{autopilot.log_text()[-2000:]}"
        )
    gc.collect()
    if failure is not None:
        raise AssertionError(failure)


def test_mavsdk_uploads_flies_and_finishes_a_mission(vehicle):
    from mavsdk_grpc.param import ParamError

    server, autopilot = vehicle
    plan = read_mission_file(WAYPOINTS).mission
    start = plan[1]  # the boat starts on the path's first waypoint (the scenario's initial)
    legs = plan[2:5]  # three waypoints north of it
    targets = [(item.x * DEG_E7, item.y * DEG_E7) for item in legs]
    wp_speed_default = default_parameter_table(VesselModel.otter()).get("WP_SPEED")

    async def session() -> None:
        from mavsdk_grpc.mission import MissionPlan

        drone = await _connect(server)

        # parameters: PARAM_REQUEST_READ by name, PARAM_SET echoed with the same value
        assert await drone.param.get_param_float("WP_SPEED") == pytest.approx(wp_speed_default)
        await drone.param.set_param_float("WP_SPEED", 1.5)
        assert await drone.param.get_param_float("WP_SPEED") == 1.5
        with pytest.raises(ParamError, match="NO_SUCH_PARAM"):
            await drone.param.get_param_float("NO_SUCH_PARAM")

        # state at start: HOLD (custom_mode 4 read with Rover numbers), disarmed
        mode = await _first_where(
            drone.telemetry.flight_mode, lambda m: True, STEP_TIMEOUT_S, "flight mode"
        )
        assert mode.name == "HOLD"
        armed = await _first_where(drone.telemetry.armed, lambda a: True, STEP_TIMEOUT_S, "armed")
        assert armed is False

        # mission round trip: 3 items, no home item, frame 6; back as MAVSDK sent them
        await drone.mission.upload_mission(MissionPlan([_waypoint(*t) for t in targets]))
        downloaded = (await drone.mission.download_mission()).mission_items
        assert len(downloaded) == 3
        for got, (lat_deg, lon_deg) in zip(downloaded, targets, strict=True):
            assert got.latitude_deg == pytest.approx(lat_deg, abs=DEG_E7)
            assert got.longitude_deg == pytest.approx(lon_deg, abs=DEG_E7)
            assert got.relative_altitude_m == 0.0

        # arm, then start_mission (DO_SET_MODE(129, 10) = AUTO for an ArduPilot boat)
        await drone.action.arm()
        await _first_where(drone.telemetry.armed, bool, STEP_TIMEOUT_S, "armed after arm()")
        position = await _first_where(
            drone.telemetry.position, lambda p: True, STEP_TIMEOUT_S, "position"
        )
        start_lat, start_lon = start.x * DEG_E7, start.y * DEG_E7
        assert _distance_m(position.latitude_deg, position.longitude_deg, start_lat, start_lon) < (
            3.0
        )
        await drone.mission.start_mission()
        await _first_where(
            drone.telemetry.flight_mode,
            lambda m: m.name == "MISSION",
            STEP_TIMEOUT_S,
            "flight mode MISSION after start_mission()",
        )

        # progress from MISSION_CURRENT: 0, 1, 2 then 3 of 3 (finished)
        progress: list[int] = []

        def record(p) -> bool:
            assert p.total == 3, p
            progress.append(p.current)
            return p.current == p.total

        await _first_where(
            drone.mission.mission_progress, record, MISSION_TIMEOUT_S, "mission progress 3/3"
        )
        assert progress == sorted(progress), progress
        assert set(progress) >= {1, 2, 3}, progress
        assert await drone.mission.is_mission_finished() is True
        end = await _first_where(
            drone.telemetry.position, lambda p: True, STEP_TIMEOUT_S, "position at the end"
        )
        # the last waypoint reached: within its acceptance radius plus the stopping run-out
        assert _distance_m(end.latitude_deg, end.longitude_deg, *targets[-1]) < 10.0
        await _first_where(
            drone.telemetry.flight_mode,
            lambda m: m.name == "HOLD",
            STEP_TIMEOUT_S,
            "flight mode HOLD after the mission",
        )

        await drone.action.disarm()
        await _first_where(
            drone.telemetry.armed, lambda a: not a, STEP_TIMEOUT_S, "disarmed after disarm()"
        )

    began = time.monotonic()
    _run(session, server, autopilot)
    assert time.monotonic() - began < SESSION_TIMEOUT_S
    assert autopilot.running, autopilot.log_text()


async def _distance_from_start_m(drone, what: str) -> float:
    """How far MAVSDK's first position lies from the mission's start [m]."""
    start = read_mission_file(WAYPOINTS).mission[1]
    position = await _first_where(drone.telemetry.position, lambda p: True, STEP_TIMEOUT_S, what)
    return _distance_m(
        position.latitude_deg, position.longitude_deg, start.x * DEG_E7, start.y * DEG_E7
    )


def test_mavsdk_sees_the_position_while_disarmed(vehicle):
    server, autopilot = vehicle

    async def session() -> None:
        drone = await _connect(server)
        assert await _distance_from_start_m(drone, "position while disarmed") < 3.0

    _run(session, server, autopilot)


def test_mavsdk_reads_a_signed_boat_but_its_unsigned_arm_is_refused(
    start_autopilot, start_plant, tmp_path
):
    # MAVSDK has no MAVLink 2 signing (mavlink/MAVSDK#1060): it reads what a boat with a key
    # sends (its MAVLink library ignores signatures it has no key for), and the boat refuses
    # every command it sends.
    from mavsdk_grpc.action import ActionError

    key = tmp_path / "signing.key"
    key.write_text("5a" * 32)
    key.chmod(0o600)
    plant = start_plant(SCENARIO, tmp_path / "truth.csv", duration_s=600)
    port = _sitl.free_udp_port()
    autopilot = start_autopilot(
        state_dir=tmp_path / "state",
        gcs_urls=[f"udpout:127.0.0.1:{port}"],
        plant_url=plant.autopilot_url,
        extra_args=["--signing-key", str(key)],
    )
    server = MavsdkServer(f"udpin://127.0.0.1:{port}", tmp_path / "mavsdk_server.log")

    async def session() -> None:
        drone = await _connect(server)
        assert await _distance_from_start_m(drone, "position of a signed boat") < 3.0
        with pytest.raises(ActionError):
            await drone.action.arm()
        armed = await _first_where(drone.telemetry.armed, lambda a: True, STEP_TIMEOUT_S, "armed")
        assert armed is False

    try:
        _run(session, server, autopilot)
    finally:
        server.stop()
