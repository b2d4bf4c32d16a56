"""Obstacle avoidance in SITL over UDP, each controller: the thesis mission with obstacles
known only as fence exclusion circles (a QGroundControl .plan) or only by the radar, an
inclusion boundary, an obstacle moving across the path, and a way blocked entirely; judged
from the plant's true track."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil

from autopilot.avoidance.clearance import PackedObstacles, clearance_m
from autopilot.vehicle.mission_items import MAV_MISSION_TYPE_FENCE, MissionItem
from gcs.metrics import TRUTH_COLUMNS
from gcs.mission_file import MissionFile, read_mission_file, write_mission_file
from gcs.sitl import run_sitl, truth_rows
from plant.geodesy import ned_to_geodetic
from plant.obstacles import centres_at, load_obstacle_log
from plant.scenario import load_scenario

pytestmark = pytest.mark.slow

MISSION = Path("missions/thesis.waypoints")
SCENARIO = Path("missions/thesis_case1.toml")
#: Three obstacles on the thesis path (scenario NED [m]): legs 2, 3 and 5, the last the
#: thesis' own at (155, 10).
OBSTACLES = ((45.0, 25.0, 2.5), (90.0, 20.0, 2.0), (155.0, 10.0, 3.0))
_POLY_INCL, _POLY_EXCL, _CIRCLE_EXCL = 5001, 5002, 5004


def _lat_lon(north: float, east: float) -> tuple[float, float]:
    s = load_scenario(SCENARIO)
    lat, lon, _ = ned_to_geodetic(north, east, 0.0, s.origin_lat_rad, s.origin_lon_rad, 0.0)
    return math.degrees(float(lat)), math.degrees(float(lon))


def _circle(seq: int, north: float, east: float, radius: float) -> MissionItem:
    lat, lon = _lat_lon(north, east)
    return MissionItem.from_params(
        seq, 0, _CIRCLE_EXCL, (radius, 0, 0, 0, lat, lon, 0), mission_type=MAV_MISSION_TYPE_FENCE
    )


def _polygon(seq: int, command: int, vertices) -> list[MissionItem]:
    count = len(vertices)
    return [
        MissionItem.from_params(
            seq + k,
            0,
            command,
            (count, 0, 0, 0, *_lat_lon(n, e), 0),
            mission_type=MAV_MISSION_TYPE_FENCE,
        )
        for k, (n, e) in enumerate(vertices)
    ]


def _plan(path: Path, fence: list[MissionItem]) -> Path:
    mission = read_mission_file(MISSION).mission
    write_mission_file(path, MissionFile(mission=mission, fence=tuple(fence)))
    return path


def _track(out: Path) -> np.ndarray:
    rows = truth_rows(out / "truth.csv")
    return rows[:, [TRUTH_COLUMNS.index("x"), TRUTH_COLUMNS.index("y")]]


def _texts_and_modes(out: Path) -> tuple[list[str], list[int]]:
    log = mavutil.mavlink_connection(str(out / "run.tlog"))
    texts, modes = [], []
    while (msg := log.recv_match(type=["STATUSTEXT", "HEARTBEAT"])) is not None:
        if msg.get_type() == "STATUSTEXT":
            texts.append(msg.text)
        elif msg.get_srcComponent() == 1:
            modes.append(msg.custom_mode)
    return texts, modes


CONTROLLERS = ["pid", "pidsmc", "stc"]


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_thesis_mission_around_three_fence_circles(tmp_path: Path, controller: str) -> None:
    plan = _plan(tmp_path / "thesis.plan", [_circle(k, *o) for k, o in enumerate(OBSTACLES)])
    empty = _radar_scenario(tmp_path / "no_obstacles.toml", [])  # known only as fence circles
    s = run_sitl(plan, empty, controller, tmp_path / "run", quiet=True, plots=False)
    assert s["completed"], s["reason"]
    assert s["waypoints_reached"] == [1, 2, 3, 4, 5, 6]
    track = _track(tmp_path / "run")
    for n, e, r in OBSTACLES:
        clearance = np.hypot(track[:, 0] - n, track[:, 1] - e) - r
        assert clearance.min() > 0.0, f"collision with the obstacle at ({n}, {e})"
    texts, _ = _texts_and_modes(tmp_path / "run")
    assert sum(t.startswith("Replan ") for t in texts) >= 3


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_the_inclusion_boundary_is_never_crossed(tmp_path: Path, controller: str) -> None:
    # a corridor around the first legs, with an obstacle that leaves a detour only on its
    # west side; the mission ends at seq 3 (70, 20), inside the corridor
    corridor = [(-5.0, 23.0), (-5.0, 36.0), (40.0, 33.0), (75.0, 27.0), (75.0, 12.0),
                (40.0, 14.0), (18.0, 23.0)]  # fmt: skip
    fence = [*_polygon(0, _POLY_INCL, corridor), _circle(len(corridor), 45.0, 26.0, 2.5)]
    mission = read_mission_file(MISSION).mission[:4]
    write_mission_file(tmp_path / "c.plan", MissionFile(mission=mission, fence=tuple(fence)))
    s = run_sitl(
        tmp_path / "c.plan", SCENARIO, controller, tmp_path / "run", quiet=True, plots=False
    )
    assert s["completed"], s["reason"]
    track = _track(tmp_path / "run")
    inside = PackedObstacles.build((), (), (np.array(corridor),))
    margins = [clearance_m((n, e), inside) for n, e in track[::10]]
    assert min(margins) > 0.0
    assert np.hypot(track[:, 0] - 45.0, track[:, 1] - 26.0).min() > 2.5


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_a_way_blocked_entirely_ends_in_hold_with_the_reason(
    tmp_path: Path, controller: str
) -> None:
    # a wall across a corridor, between the second and the third waypoint
    corridor = [(-5.0, 15.0), (-5.0, 40.0), (80.0, 40.0), (80.0, 15.0)]
    wall = [(40.0, 10.0), (40.0, 45.0), (43.0, 45.0), (43.0, 10.0)]
    fence = [*_polygon(0, _POLY_INCL, corridor), *_polygon(4, _POLY_EXCL, wall)]
    mission = read_mission_file(MISSION).mission[:4]
    write_mission_file(tmp_path / "b.plan", MissionFile(mission=mission, fence=tuple(fence)))
    s = run_sitl(
        tmp_path / "b.plan", SCENARIO, controller, tmp_path / "run", quiet=True, plots=False,
        timeout_s=60.0,
    )  # fmt: skip
    assert not s["completed"]
    # the run ends when the vehicle says the mission will not go on, not at its timeout
    assert s["reason"] == "Mission stopped: No path: obstacles block the way, HOLD"
    assert s["duration_s"] < 50.0
    texts, _ = _texts_and_modes(tmp_path / "run")
    assert "No path: obstacles block the way, HOLD" in texts
    assert "Mode HOLD" in texts
    track = _track(tmp_path / "run")
    assert track[:, 0].max() < 40.0 - 0.54  # stopped before the wall


def _radar_scenario(path: Path, obstacles: list[dict[str, float]]) -> Path:
    """The thesis scenario with its [[obstacles]] replaced: they reach the autopilot only
    through the plant's radar (no fence)."""
    text = SCENARIO.read_text()
    head, rest = text.split("[[obstacles]]", 1)
    tail = rest[rest.index("\n[", 1) :]
    blocks = "".join(
        "[[obstacles]]\n" + "".join(f"{k} = {v!r}\n" for k, v in o.items()) + "\n"
        for o in obstacles
    )
    path.write_text(head + blocks + tail.lstrip("\n"))
    return path


def _true_clearance(out: Path) -> np.ndarray:
    """Per obstacle, the least distance [m] of the true track from its edge where it really
    was (truth.csv and obstacles.csv)."""
    rows = truth_rows(out / "truth.csv")
    x, y = rows[:, TRUTH_COLUMNS.index("x")], rows[:, TRUTH_COLUMNS.index("y")]
    north, east, radius = centres_at(load_obstacle_log(out / "obstacles.csv"), rows[:, 0])
    return (np.hypot(x[:, None] - north, y[:, None] - east) - radius).min(axis=0)


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_thesis_mission_around_three_radar_obstacles(tmp_path: Path, controller: str) -> None:
    scenario = _radar_scenario(
        tmp_path / "radar.toml",
        [{"north_m": n, "east_m": e, "radius_m": r} for n, e, r in OBSTACLES],
    )
    s = run_sitl(MISSION, scenario, controller, tmp_path / "run", quiet=True, plots=False)
    assert s["completed"], s["reason"]
    assert s["waypoints_reached"] == [1, 2, 3, 4, 5, 6]
    assert s["collisions"] == 0 and s["min_clearance_m"] > 0.0
    clearance = _true_clearance(tmp_path / "run")
    assert len(clearance) == 3 and clearance.min() > 0.0
    assert s["replans"] >= 3


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_an_obstacle_moving_across_the_path_is_avoided(tmp_path: Path, controller: str) -> None:
    # on the third leg (70, 20) -> (110, 20): from the east at 0.3 m/s, on the path at about
    # the time the boat comes by
    crossing = {"north_m": 95.0, "east_m": 50.0, "radius_m": 2.5, "east_mps": -0.3}
    scenario = _radar_scenario(tmp_path / "moving.toml", [crossing])
    mission = read_mission_file(MISSION).mission[:5]
    write_mission_file(tmp_path / "m.plan", MissionFile(mission=mission))
    s = run_sitl(
        tmp_path / "m.plan", scenario, controller, tmp_path / "run", quiet=True, plots=False
    )
    assert s["completed"], s["reason"]
    assert s["collisions"] == 0 and s["min_clearance_m"] > 0.0
    assert _true_clearance(tmp_path / "run").min() > 0.0
    # it did come in the way: avoided by a replan, not missed by luck
    assert s["replans"] >= 1
    obs = load_obstacle_log(tmp_path / "run" / "obstacles.csv")
    assert obs[:, 3].min() < 20.0 - 2.5  # it crossed the leg's line


def test_the_thesis_fence_corridor_is_flown_round_case_2s_buoy_to_the_berth(
    tmp_path: Path,
) -> None:
    # the 16 m corridor of the thesis fence, the strong current of case 2 and its 2.5 m buoy
    # on the last leg, seen by the radar: the detour must fit between the buoy and the fence
    s = run_sitl(
        "missions/thesis_fence.plan",
        "missions/thesis_case2.toml",
        "stc",
        tmp_path / "run",
        quiet=True,
        plots=False,
    )
    assert s["completed"] and s["docked"], s["reason"]
    assert s["replans"] >= 1
    assert s["collisions"] == 0 and _true_clearance(tmp_path / "run").min() > 0.0
