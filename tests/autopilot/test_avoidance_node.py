"""Obstacle avoidance through the autopilot node: radar scans built exactly as the shared
interface fixes OBSTACLE_DISTANCE, the fence's arming check and breach failsafe."""

from __future__ import annotations

import itertools
import math
import os

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink

from autopilot.avoidance.obstacle_map import ObstacleMap, Track
from autopilot.node.node import AutopilotNode
from autopilot.vehicle.mission_items import MAV_MISSION_TYPE_FENCE, MissionItem, MissionPlan
from autopilot.vehicle.modes import Mode
from gcs.mavlink_wire import as_received
from gcs.mission_file import read_mission_file
from plant.geodesy import ned_to_geodetic
from plant.hil import sensor_messages
from plant.scenario import load_scenario
from plant.sim import PlantSim

GCS = (255, 190)
SCENARIO = "missions/thesis_case1.toml"
RANGE_M = 50.0
#: The thesis' obstacle, on the second leg (scenario NED [m]).
OBSTACLE = (45.0, 25.0, 2.5)


def radar_message(
    time_usec: int, north: float, east: float, psi: float, circles
) -> mavlink.MAVLink_obstacle_distance_message:
    """OBSTACLE_DISTANCE as the plant sends it: 72 sectors of 5 deg clockwise from the bow,
    each the nearest return in [i*5 - 2.5, i*5 + 2.5) deg, cm, max_distance + 1 = nothing."""
    max_cm = round(RANGE_M * 100)
    distances = []
    for i in range(72):
        best = math.inf
        for a in np.radians(np.linspace(i * 5.0 - 2.5, i * 5.0 + 2.5, 51)[:-1]):
            u = np.array([math.cos(psi + a), math.sin(psi + a)])
            for n, e, r in circles:
                c = np.array([n - north, e - east])
                along = float(c @ u)
                d2 = r * r - (float(c @ c) - along * along)
                if d2 >= 0.0 and along - math.sqrt(d2) > 0.0:
                    best = min(best, along - math.sqrt(d2))
        distances.append(round(best * 100) if best < RANGE_M else max_cm + 1)
    return mavlink.MAVLink_obstacle_distance_message(
        time_usec,
        mavlink.MAV_DISTANCE_SENSOR_RADAR,
        distances,
        0,
        50,
        max_cm,
        5.0,
        0.0,
        mavlink.MAV_FRAME_BODY_FRD,
    )


def test_obstacle_map_finds_centre_and_radius_from_scans():
    circle = (30.0, 4.0, 2.5)
    m = ObstacleMap()
    for k in range(40):  # passing at 1 m/s, 5 Hz
        north, east, psi = 0.2 * k, 0.0, 0.05
        msg = radar_message(k * 200_000, north, east, psi, [circle])
        m.add_scan(
            k * 0.2, north, east, psi, np.array(msg.distances) * 0.01, math.radians(5.0), 0.0,
            msg.max_distance * 0.01, msg.min_distance * 0.01,
        )  # fmt: skip
    est = m.circles(8.0)
    assert est.shape == (1, 6)
    n, e, r, confidence, vn, ve = est[0]
    # seen from 22 m and more, a sector is 2 m wide there: the estimate errs to the safe
    # side, a circle that holds the obstacle and is not much larger
    assert math.dist((n, e), circle[:2]) + circle[2] <= r + 0.1
    assert r < circle[2] + 3.0
    assert confidence > 0.99 and vn == ve == 0.0  # a rock does not drift


def _scan(m: ObstacleMap, k: int, north: float, east: float, psi: float, circles) -> None:
    msg = radar_message(k * 200_000, north, east, psi, circles)
    m.add_scan(
        k * 0.2, north, east, psi, np.array(msg.distances) * 0.01, math.radians(5.0), 0.0,
        msg.max_distance * 0.01, msg.min_distance * 0.01,
    )  # fmt: skip


def test_a_circle_passed_up_close_keeps_its_size():
    # the boat passes 1.5 m from the edge: the circle then fills up to 30 sectors, and the
    # estimates must not shrink into the room the boat believes it has
    circle = (20.0, 4.0, 2.5)
    m = ObstacleMap()
    for k in range(150):  # 1 m/s north at 5 Hz, from 15 m before to 15 m past
        north = 5.0 + 0.2 * k
        _scan(m, k, north, 0.0, 0.0, [circle])
        est = m.circles(k * 0.2)
        if abs(north - circle[0]) < 4.0:  # alongside
            gap = math.dist((north, 0.0), circle[:2]) - circle[2]
            gaps = [math.dist((north, 0.0), row[:2]) - row[2] for row in est]
            assert min(gaps) <= gap + 0.1
            n, e, r = max(est, key=lambda row: row[2])[:3]
            assert math.dist((n, e), circle[:2]) < 1.0
            assert circle[2] <= r < circle[2] + 2.0


def test_a_buoy_up_close_is_estimated_at_its_size():
    # each sector reports the nearest surface within it, which lies on the sector's edge
    # toward the buoy's centre: placed at the sector's centre, the returns spread wider than
    # the buoy, and a 2.5 m buoy fitted as one of 4-5 m closed a 16 m fence corridor
    buoy = (40.0, 1.5, 2.5)
    m = ObstacleMap()
    tracks = []
    for k in range(175):  # 1 m/s north at 5 Hz, to 1.5 m before it
        north = 0.2 * k
        _scan(m, k, north, 0.0, 0.0, [buoy])
        est = m.circles(k * 0.2)
        tracks.append(len(est))
        if buoy[0] - north < 14.0:
            n, e, r = est[0][:3]
            assert math.dist((n, e), buoy[:2]) < 0.2
            assert buoy[2] <= r <= buoy[2] + 0.5
    # the sector that grazes its edge, further than its neighbours by more than the gap, is
    # the same buoy, not a second object beside it
    assert set(tracks) == {0, 1} or set(tracks) == {1}


def test_an_obstacle_half_hidden_behind_another_is_one_circle():
    near, far = (30.0, 0.0, 2.5), (40.0, 0.0, 4.5)  # far peeks out on both sides of near
    m = ObstacleMap()
    for k in range(50):  # 1 m/s north at 5 Hz, from 20 m before near
        north = 0.2 * k
        _scan(m, k, north, 0.0, 0.0, [near, far])
    est = m.circles(10.0)
    assert len(est) == 2
    behind = max(est, key=lambda row: row[0])
    n, e, r = behind[:3]
    # one circle across the sectors either side (not two small ones with a gap between,
    # through which a plan would go), holding the far object's side toward the boat
    assert abs(e) < 0.5 and abs(n - far[0]) < 3.0
    assert r >= far[2]
    assert n - r <= far[0] - far[2] + 0.1


def _passing(circles, north_range_m: tuple[float, float], steps: int):
    """A map fed scans of a boat going north at 1 m/s along east 0 at 5 Hz; yields (north
    [m], the estimates) while north is in ``north_range_m``."""
    m = ObstacleMap()
    for k in range(steps):
        north = 0.2 * k
        _scan(m, k, north, 0.0, 0.0, circles)
        if north_range_m[0] <= north <= north_range_m[1]:
            yield north, m.circles(k * 0.2)


def test_two_obstacles_side_by_side_are_two_circles_not_one_round_both():
    # touching, passed 1.9 m off: from the side their returns make one wide run with no step,
    # whose single circle grows as the boat nears it until it closes the way to the berth
    pair = [(20.0, 4.5, 2.6), (25.2, 4.5, 2.55)]
    for north, est in _passing(pair, (17.0, 28.0), 150):
        assert len(est) >= 2, north
        assert max(est[:, 2]) < 4.5, (north, est)
        for centre in pair:
            assert min(math.dist(centre[:2], row[:2]) for row in est) < 1.5, (north, est)


def test_three_obstacles_in_a_row_seen_from_the_side_stay_three():
    # the outer two either side of the nearer middle one are not one circle hidden behind it:
    # that circle would have to lie in front of the middle one, which hides nothing then
    row = [(22.4, 4.5, 2.56), (28.2, 4.5, 2.05), (34.5, 4.5, 2.65)]
    for north, est in _passing(row, (5.0, 38.0), 200):
        assert max(est[:, 2]) < 6.0, (north, est)


def test_noisy_returns_of_one_obstacle_are_not_cut_into_two():
    circle = (30.0, 4.0, 2.5)
    rng = np.random.default_rng(7)
    m = ObstacleMap()
    for k in range(175):
        north = 0.2 * k
        msg = radar_message(k * 200_000, north, 0.0, 0.0, [circle])
        d = np.array(msg.distances) * 0.01
        far = msg.max_distance * 0.01
        d = np.where(d < far, d + rng.normal(0.0, 0.1, d.size), d)  # the radar's default noise
        m.add_scan(k * 0.2, north, 0.0, 0.0, d, math.radians(5.0), 0.0, far, 0.5)
        est = m.circles(k * 0.2)
        if 18.0 <= north <= 34.0:  # within 12 m and alongside: the runs are wide
            assert len(est) == 1, (north, est)
            assert math.dist(est[0][:2], circle[:2]) < 1.0


def test_an_obstacle_crossing_slowly_is_tracked_with_its_velocity():
    # a boat at 0.3 m/s across the path, seen from 45 m in: the replans must know where it
    # will be, so its velocity must come out of the centres' jumps between sectors
    m = ObstacleMap()
    v_east = []
    for k in range(200):  # 1 m/s north at 5 Hz
        t = 0.2 * k
        crossing = (95.0, 50.0 - 0.3 * t, 2.5)
        _scan(m, k, 40.0 + t, 20.0, 0.0, [crossing])
        est = m.circles(t)
        if t >= 25.0:
            assert len(est) == 1
            v_east.append(est[0][5])
    assert abs(float(np.median(v_east)) + 0.3) < 0.05


def test_a_rock_joined_by_a_piece_of_itself_stays_still():
    # a rock seen for 10 s, then a larger circle round a piece of it that appeared 3 s ago
    # 3 m to the side (one scan): merged, the rock must not inherit the piece's one centre
    # as a start of its track, which drifts it 0.2 m/s sideways into the route round it
    rock = (30.0, 6.0, 2.5)
    m = ObstacleMap()
    for k in range(50):
        _scan(m, k, 0.2 * k, 0.0, 0.0, [rock])
    piece = Track(30.5, 9.0, 4.0, 7.0, hits=1, mean_radius_m=4.0)
    piece.history.append((7.0, 30.5, 9.0))
    m.tracks.append(piece)
    speeds = []
    for k in range(50, 110):
        _scan(m, k, 0.2 * k, 0.0, 0.0, [rock])
        est = m.circles(0.2 * k)
        assert len(est) == 1, (k, est)
        speeds.append(math.hypot(est[0][4], est[0][5]))
    assert max(speeds) == 0.0


@pytest.mark.parametrize("seed", [2, 3, 4, 5])
def test_two_overlapping_rocks_whose_estimate_jumps_between_them_stay_still(seed: int):
    # study run 841's pair, 1.7 m apart, approached head on: its circle's centre jumps
    # between the pair and its western rock as the run of returns is cut in two and joined
    # again; a slope through those jumps drifted the rocks 0.2 m/s west, and the replan swept
    # them across the detour, to the other side of them
    pair = [(26.06, -1.21, 2.96), (24.36, -0.87, 2.11)]
    rng = np.random.default_rng(seed)
    m = ObstacleMap()
    for k in range(90):
        north = 0.2 * k
        msg = radar_message(k * 200_000, north, 0.0, 0.0, pair)
        d = np.array(msg.distances) * 0.01
        far = msg.max_distance * 0.01
        d = np.where(d < far, d + rng.normal(0.0, 0.1, d.size), d)  # the radar's default noise
        m.add_scan(k * 0.2, north, 0.0, 0.0, d, math.radians(5.0), 0.0, far, 0.5)
        est = m.circles(k * 0.2)
        assert not np.any(est[:, 4:6]), (north, est)


class Bench:
    """Plant core + node stepped like the SITL, with a synthetic radar at 5 Hz."""

    def __init__(self, circles=()) -> None:
        self.plant = PlantSim(load_scenario(SCENARIO))
        self.node = AutopilotNode()
        self.out = self.plant.initial_output
        self.circles = circles
        self.telemetry: list = []
        self.track: list[tuple[float, float]] = []
        self.steps = 0

    def feed(self):
        messages = list(sensor_messages(self.out.imu, self.out.gnss))
        if self.circles and self.steps % 10 == 0:
            x = self.plant.state
            messages.append(
                radar_message(round(self.plant.time_s * 1e6), x[6], x[7], x[11], self.circles)
            )
        answer = self.node.handle_plant_messages(messages)
        self.telemetry += [o.message for o in self.node.drain()]
        return answer

    def run_until_paused(self) -> None:
        for _ in range(500):
            answer = self.feed()
            if answer is None:
                return
            self.out = self.plant.step_commands(answer.controls[0], answer.controls[1])
        raise AssertionError("the node never paused")

    def fly(self, seconds: float) -> None:
        end = self.plant.time_s + seconds
        while self.plant.time_s < end:
            answer = self.feed() or self.node.release_actuator()
            self.out = self.plant.step_commands(answer.controls[0], answer.controls[1])
            self.steps += 1
            self.track.append((self.plant.state[6], self.plant.state[7]))

    def ack(self, command: int, *params: float) -> int:
        p = [*params, *[0.0] * (7 - len(params))]
        msg = as_received(mavlink.MAVLink_command_long_message(1, 1, command, 0, *p), *GCS)
        out = [o.message for o in self.node.handle_gcs(msg, 0.0)]
        self.telemetry += out
        return next(m.result for m in out if m.get_type() == "COMMAND_ACK")

    def texts(self) -> list[str]:
        return [m.text for m in self.telemetry if m.get_type() == "STATUSTEXT"]

    def set_fence(self, items: list[MissionItem]) -> None:
        plan = MissionPlan(MAV_MISSION_TYPE_FENCE, tuple(items))
        self.node.missions._plans[MAV_MISSION_TYPE_FENCE] = plan  # as an accepted upload
        self.node._on_plan_changed(plan)


def _fence_circle(seq: int, command: int, north: float, east: float, radius: float) -> MissionItem:
    s = load_scenario(SCENARIO)
    lat, lon, _ = ned_to_geodetic(north, east, 0.0, s.origin_lat_rad, s.origin_lon_rad, 0.0)
    return MissionItem.from_params(
        seq, 0, command, (radius, 0, 0, 0, math.degrees(float(lat)), math.degrees(float(lon)), 0),
        mission_type=MAV_MISSION_TYPE_FENCE,
    )  # fmt: skip


def _named(bench: Bench, kind: str, name: str) -> list:
    return [m for m in bench.telemetry if m.get_type() == kind and m.name == name]


def _flying_the_thesis_mission() -> tuple[Bench, MissionPlan]:
    """A bench with the thesis mission uploaded, started and armed, OBSTACLE on its path."""
    bench = Bench(circles=[OBSTACLE])
    mission = read_mission_file("missions/thesis.waypoints").mission
    plan = MissionPlan(0, tuple(mission))
    bench.node.missions._plans[0] = plan
    bench.node.vehicle.set_plan(plan)
    bench.run_until_paused()
    assert bench.ack(mavlink.MAV_CMD_MISSION_START) == mavlink.MAV_RESULT_ACCEPTED
    assert bench.ack(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == mavlink.MAV_RESULT_ACCEPTED
    return bench, plan


def test_radar_obstacle_on_the_path_is_avoided_through_the_node():
    bench, plan = _flying_the_thesis_mission()
    bench.fly(75.0)
    track = np.array(bench.track)
    clearance = np.hypot(track[:, 0] - OBSTACLE[0], track[:, 1] - OBSTACLE[1]) - OBSTACLE[2]
    assert clearance.min() > 0.5
    v = bench.node.vehicle
    assert v.mode is Mode.AUTO and v.avoidance.replans >= 1
    assert v.mission_seq >= 3  # past the obstacle, on toward the uploaded items
    # the uploaded mission is untouched; MISSION_CURRENT names uploaded items, in order
    assert bench.node.missions.plan(0) == plan and v.plan == plan
    current = [m.seq for m in bench.telemetry if m.get_type() == "MISSION_CURRENT"]
    assert current == sorted(current) and set(current) <= {1, 2, 3, 4}
    texts = bench.texts()
    assert any(t.startswith("Avoid: obstacle at") for t in texts)
    assert "Avoid: clear, following the path" in texts
    routes = [
        m for m in bench.telemetry if m.get_type() == "DEBUG_FLOAT_ARRAY" and m.name == "ROUTE"
    ]
    assert routes and routes[0].array_id == 1
    avoid = [
        m.value for m in bench.telemetry if m.get_type() == "NAMED_VALUE_INT" and m.name == "AVOID"
    ]
    assert 1 in avoid and avoid[-1] == 0
    obst = [m for m in bench.telemetry if m.get_type() == "DEBUG_FLOAT_ARRAY" and m.name == "OBST"]
    # the estimate, in the autopilot's NED (origin at the first fix, (0, 30) m of the scenario)
    last = [m for m in obst if m.time_usec == obst[-1].time_usec]
    assert len(last) == 1  # one obstacle, one estimate
    n, e, r = obst[-1].data[:3]
    assert math.dist((n, e + 30.0), OBSTACLE[:2]) < 1.0 and abs(r - OBSTACLE[2]) < 1.0


def test_arming_inside_an_exclusion_zone_is_refused_with_the_reason():
    bench = Bench()
    bench.set_fence([_fence_circle(0, mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, 0.0, 31.0, 5.0)])
    bench.run_until_paused()
    assert bench.ack(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == mavlink.MAV_RESULT_DENIED
    assert "PreArm: inside a fence exclusion zone" in bench.texts()
    assert not bench.node.vehicle.armed


def test_leaving_the_inclusion_boundary_holds_with_a_statustext():
    bench = Bench()
    bench.set_fence([_fence_circle(0, mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 0.0, 30.0, 8.0)])
    bench.run_until_paused()
    assert bench.ack(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == mavlink.MAV_RESULT_ACCEPTED
    bench.ack(mavlink.MAV_CMD_DO_SET_MODE, 1.0, float(Mode.MANUAL))
    for _ in range(30):
        manual = mavlink.MAVLink_manual_control_message(1, 800, 0, 0, 0, 0)
        bench.node.handle_gcs(as_received(manual, *GCS), 0.0)
        bench.fly(1.0)
        if bench.node.vehicle.mode is Mode.HOLD:
            break
    assert bench.node.vehicle.mode is Mode.HOLD
    assert "Fence breach: outside the fence boundary, HOLD" in bench.texts()
    x = bench.plant.state
    assert math.dist((x[6], x[7]), (0.0, 30.0)) < 12.0


def test_an_obstacle_that_appears_on_the_detour_is_planned_round_too():
    # A second obstacle (a boat that stopped, say) appears on the detour's way after the first
    # replan, off the mission's route: the detour is replanned round it, then the boat goes on.
    bench, _ = _flying_the_thesis_mission()
    v = bench.node.vehicle
    while v.avoidance.replans == 0:
        bench.fly(0.2)
        assert bench.plant.time_s < 60.0, "no replan round the first obstacle"
    # on the detour's way at least 12 m ahead of the boat and clear of the first obstacle,
    # in the plant's frame ((0, 30) m east of the autopilot's)
    los = v._los
    way = np.array([v.position_ne(), *los.waypoints[los.active_index : v._route_offset]])
    second = None
    for a, b in itertools.pairwise(way):
        for f in np.linspace(0.0, 1.0, 50):
            n, e = a + f * (b - a)
            candidate = (float(n), float(e) + 30.0, 2.0)
            ahead = math.dist(way[0], (n, e))
            apart = math.dist(candidate[:2], OBSTACLE[:2]) - OBSTACLE[2] - candidate[2]
            if second is None and ahead >= 12.0 and apart > 2.0:
                second = candidate
    assert second is not None, way
    bench.circles = [OBSTACLE, second]
    start = len(bench.track)
    bench.fly(70.0)
    track = np.array(bench.track[start:])
    for n, e, r in (OBSTACLE, second):
        assert (np.hypot(track[:, 0] - n, track[:, 1] - e) - r).min() > 0.5
    assert v.avoidance.replans >= 2
    assert v.mode is Mode.AUTO and v.mission_seq >= 3
