"""The plant's radar (OBSTACLE_DISTANCE) and its moving obstacles."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from plant.hil import sensor_messages
from plant.hil_wire import HilDecoder, encode
from plant.obstacles import ObstacleWorld, centres_at, load_obstacle_log, open_obstacle_log
from plant.radar import Radar, RadarParameters, sector_ranges_m
from plant.scenario import Obstacle, Scenario, ScenarioError, load_scenario
from plant.sim import PlantSim
from plant.truth_log import TruthLogWriter

EXACT = RadarParameters(range_sigma_m=0.0)
NOTHING = 5001  # max_distance + 1 [cm] at the default 50 m


def _scan(obstacles, *, psi_deg=0.0, params=EXACT, north=0.0, east=0.0):
    world = ObstacleWorld(tuple(obstacles))
    radar = Radar(params, np.random.default_rng(1))
    return radar.scan(0, north, east, math.radians(psi_deg), world.centres(0.0), world.radii)


def _ray(d: float, R: float, delta_deg: float) -> float:
    s = math.radians(delta_deg)
    return d * math.cos(s) - math.sqrt(R * R - (d * math.sin(s)) ** 2)


def test_a_circle_ahead_covers_the_sectors_of_its_angular_extent_at_its_nearest_surface():
    # centre 20 m ahead, R = 2 m: asin(0.1) = 5.74 deg, so sectors 71, 0, 1 ([-7.5, 7.5) deg)
    d = _scan([Obstacle(20.0, 0.0, 2.0)]).distances_cm
    assert d[0] == 1800
    assert d[1] == d[71] == round(100 * _ray(20.0, 2.0, 2.5))  # nearest ray: the sector edge
    assert d[1] < NOTHING
    assert [i for i, v in enumerate(d) if v != NOTHING] == [0, 1, 71]


def test_bearings_are_clockwise_from_the_bow_in_the_body_frame():
    # heading east: an obstacle to the east is dead ahead, one to the north on the port beam
    ahead = _scan([Obstacle(0.0, 20.0, 1.0)], psi_deg=90.0).distances_cm
    port = _scan([Obstacle(20.0, 0.0, 1.0)], psi_deg=90.0).distances_cm
    starboard_quarter = _scan([Obstacle(-20.0, -20.0, 1.0)], psi_deg=90.0).distances_cm
    assert ahead[0] == 1900 and port[54] == 1900  # 270 deg = 54 x 5
    # from the bow (east) clockwise to south-west: 90 + 45 = 135 deg, sector 27
    assert starboard_quarter[27] == round(100 * (math.hypot(20, 20) - 1.0))


def test_a_nearer_obstacle_hides_what_is_behind_it_in_its_sectors():
    near, far = Obstacle(20.0, 0.0, 2.0), Obstacle(40.0, 0.0, 8.0)  # far spans +-11.5 deg
    d = _scan([far, near]).distances_cm
    assert d[0] == 1800 and d[1] == round(100 * _ray(20.0, 2.0, 2.5))  # the near one
    assert d[2] == d[70] == round(100 * _ray(40.0, 8.0, 7.5))  # only the far one there
    assert _scan([far]).distances_cm[0] == 3200


def test_nothing_seen_is_max_distance_plus_one_and_the_range_limit_holds():
    empty = _scan([])
    assert empty.distances_cm == (NOTHING,) * 72
    assert (empty.min_distance_cm, empty.max_distance_cm) == (50, 5000)
    assert _scan([Obstacle(60.0, 0.0, 2.0)]).distances_cm == (NOTHING,) * 72  # 58 m > 50 m
    assert _scan([Obstacle(51.0, 0.0, 2.0)]).distances_cm[0] == 4900
    inside = _scan([Obstacle(1.0, 0.0, 3.0)]).distances_cm
    assert inside == (50,) * 72  # range 0, clamped to min_distance


def test_range_noise_is_seeded_and_has_the_stated_spread():
    params = RadarParameters(range_sigma_m=0.5)
    world = ObstacleWorld((Obstacle(20.0, 0.0, 2.0),))

    def ranges(seed):
        radar = Radar(params, np.random.default_rng(seed))
        return [
            radar.scan(0, 0.0, 0.0, 0.0, world.centres(0.0), world.radii).distances_cm[0]
            for _ in range(400)
        ]

    first = ranges(3)
    assert first == ranges(3) and first != ranges(4)
    assert np.mean(first) == pytest.approx(1800, abs=10)
    assert np.std(first) == pytest.approx(50, rel=0.15)


def test_a_sector_touched_by_the_tangent_ray_sees_the_tangent_distance():
    # extent exactly +-7.5 deg: it reaches sector 2's first ray ([7.5, 12.5) holds 7.5) but
    # not sector 70 ([-12.5, -7.5) does not hold -7.5: that ray is sector 71's)
    d, R = 20.0, 20.0 * math.sin(math.radians(7.5))
    r = sector_ranges_m(0.0, 0.0, 0.0, np.array([[d, 0.0]]), np.array([R]), 50.0)
    assert r[1] == pytest.approx(_ray(d, R, 2.5))
    assert r[2] == pytest.approx(d * math.cos(math.radians(7.5)))
    assert r[71] == pytest.approx(_ray(d, R, 2.5))
    assert math.isinf(r[3]) and math.isinf(r[70])


def test_the_plant_sends_obstacle_distance_at_the_radar_rate_with_the_common_fields():
    scenario = Scenario(obstacles=(Obstacle(20.0, 0.0, 2.0),), radar=EXACT)
    sim = PlantSim(scenario)
    outs = [sim.initial_output] + [sim.step_commands(0.0, 0.0) for _ in range(30)]
    scans = [o for o in outs if o.radar is not None]
    assert [o.time_usec for o in scans] == [0, 200_000, 400_000, 600_000]  # 5 Hz
    msgs = sensor_messages(scans[1].imu, scans[1].gnss, radar=scans[1].radar)
    assert [m.get_type() for m in msgs][-1] == "OBSTACLE_DISTANCE"
    wire = encode(msgs[-1], seq=0, system_id=1, component_id=200)
    (msg,) = HilDecoder().decode(wire)
    assert msg.time_usec == 200_000
    assert msg.sensor_type == mavlink2.MAV_DISTANCE_SENSOR_RADAR
    assert msg.frame == mavlink2.MAV_FRAME_BODY_FRD
    assert (msg.increment, msg.increment_f, msg.angle_offset) == (0, 5.0, 0.0)
    assert (msg.min_distance, msg.max_distance) == (50, 5000)
    assert len(msg.distances) == 72 and msg.distances[0] == pytest.approx(1800, abs=5)
    off = PlantSim(Scenario(radar=RadarParameters(enabled=False)))
    assert all(off.step_commands(0.0, 0.0).radar is None for _ in range(20))


def test_the_radar_leaves_the_other_sensor_streams_as_they_were():
    # the radar's Generator is stream 3: IMU, GNSS and current draw what they drew before
    quiet = PlantSim(Scenario(radar=RadarParameters(enabled=False)))
    busy = PlantSim(Scenario(obstacles=(Obstacle(10.0, 0.0, 2.0),)))
    for _ in range(60):
        a, b = quiet.step_commands(0.3, 0.3), busy.step_commands(0.3, 0.3)
        assert np.array_equal(quiet.truth_row(), busy.truth_row())
        if a.imu is not None:
            assert np.array_equal(a.imu.accel_b, b.imu.accel_b)


def test_moving_obstacles_move_at_their_velocity_and_are_logged(tmp_path: Path):
    moving = Obstacle(30.0, 0.0, 2.0, north_mps=-1.0, east_mps=0.5)
    scenario = Scenario(obstacles=(Obstacle(0.0, 50.0, 3.0), moving), radar=EXACT)
    sim = PlantSim(scenario)
    path = tmp_path / "obstacles.csv"
    log = TruthLogWriter(None, obstacle_log=open_obstacle_log(path, sim.world))
    log.write(sim)
    out = None
    for _ in range(250):  # 5 s
        out = sim.step_commands(0.0, 0.0)
        log.write(sim)
    log.close()
    assert out.radar is not None and sim.time_s == pytest.approx(5.0)
    np.testing.assert_allclose(sim.obstacle_centres()[1], [25.0, 2.5])
    rows = load_obstacle_log(path)
    assert rows.shape == (2 + 250, 5)  # both at t = 0, then the moving one every step
    assert rows[0].tolist() == [0.0, 0.0, 0.0, 50.0, 3.0]
    north, east, radius = centres_at(rows, [0.0, 2.5, 5.0])
    np.testing.assert_allclose(north[:, 1], [30.0, 27.5, 25.0])
    np.testing.assert_allclose(east[:, 1], [0.0, 1.25, 2.5])
    assert north[:, 0].tolist() == [0.0] * 3 and radius.tolist() == [3.0, 2.0]
    # the in-process run computes the same rows from the truth times (k h_usec 1e-6)
    track = sim.world.track(np.arange(251) * 20_000 * 1e-6)
    np.testing.assert_array_equal(track[:, 2:], rows[:, 2:])
    # the radar sees the moving obstacle where it is now (boat drifted ~0 m)
    boat = sim.state[6:8]
    seen = np.hypot(*(np.array([25.0, 2.5]) - boat)) - 2.0
    bearing = math.degrees(math.atan2(2.5 - boat[1], 25.0 - boat[0]) - sim.state[11]) % 360
    assert out.radar.distances_cm[round(bearing / 5) % 72] == pytest.approx(seen * 100, abs=2)


def test_scenario_files_take_obstacle_velocities_and_a_radar_section(tmp_path: Path):
    path = tmp_path / "s.toml"
    path.write_text(
        "[[obstacles]]\nnorth_m = 5.0\neast_m = 1.0\nradius_m = 2.0\nnorth_mps = 0.5\n"
        "[radar]\nrate_hz = 10.0\nrange_m = 30.0\nenabled = true\n"
    )
    sc = load_scenario(path)
    assert sc.obstacles[0].north_mps == 0.5 and sc.obstacles[0].east_mps == 0.0
    assert (sc.radar.rate_hz, sc.radar.range_m, sc.radar_period_steps) == (10.0, 30.0, 5)
    path.write_text("[radar]\nrange_m = 700.0\n")
    with pytest.raises(ScenarioError, match=r"radar\.range_m: .*655\.33"):
        load_scenario(path)
    path.write_text("[radar]\nrate_hz = 7.0\n")
    with pytest.raises(ScenarioError, match=r"radar\.rate_hz: expected a period"):
        load_scenario(path)
    path.write_text("[radar]\nbeam = 3\n")
    with pytest.raises(ScenarioError, match=r"radar\.beam: unknown key"):
        load_scenario(path)


def test_sector_ranges_match_a_brute_force_over_the_rays_of_each_sector():
    rng = np.random.default_rng(12)
    for _ in range(20):
        k = int(rng.integers(1, 5))
        centres = rng.uniform(-40.0, 40.0, (k, 2))
        radii = rng.uniform(1.0, 6.0, k)
        keep = np.hypot(centres[:, 0], centres[:, 1]) > radii + 0.5  # radar outside them
        centres, radii = centres[keep], radii[keep]
        psi = float(rng.uniform(-math.pi, math.pi))
        got = sector_ranges_m(0.0, 0.0, psi, centres, radii, 50.0)
        for i in range(72):
            # rays over [i*5 - 2.5, i*5 + 2.5) deg from the bow, nearest hit of any circle
            phi = psi + np.radians(i * 5.0 + np.linspace(-2.5, 2.5 - 1e-9, 801))
            u = np.stack([np.cos(phi), np.sin(phi)], axis=1)  # (rays, 2) north, east
            b = u @ centres.T  # (rays, K)
            disc = b**2 - (np.sum(centres**2, axis=1) - radii**2)
            hit = np.where((disc >= 0) & (b > 0), b - np.sqrt(np.maximum(disc, 0)), np.inf)
            brute = float(np.min(hit))
            brute = brute if brute <= 50.0 else math.inf
            assert got[i] == pytest.approx(brute, abs=2e-3)


def test_an_autopilot_that_does_not_use_the_radar_flies_as_without_it():
    from autopilot.node.node import AutopilotNode

    scenario = Scenario(obstacles=(Obstacle(15.0, 0.0, 2.0),))
    answers = {}
    for with_radar in (True, False):
        sim = PlantSim(scenario)
        node = AutopilotNode(pause_when_disarmed=False)
        out, got = sim.initial_output, []
        for _ in range(60):
            msgs = sensor_messages(out.imu, out.gnss, radar=out.radar if with_radar else None)
            answer = node.handle_plant_messages(msgs)
            got.append(tuple(answer.controls[:2]))
            out = sim.step_commands(*answer.controls[:2])
        answers[with_radar] = got
    assert answers[True] == answers[False]
