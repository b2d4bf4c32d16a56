"""The dock camera's LANDING_TARGET for known geometry, and the solid quay."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from plant.dock_camera import DockCamera, DockCameraParameters
from plant.hil import landing_target_from_camera, sensor_messages
from plant.scenario import DockPose, InitialPose, load_scenario
from plant.sim import PlantSim

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
DOCK = DockPose(180.0, 10.0, 0.0)  # thesis case 1: berth heading north, quay face at 181 m
EXACT = DockCameraParameters(noise=False)


def test_berth_straight_ahead_gives_the_positional_landing_target():
    camera = DockCamera(EXACT, DOCK, None)
    reading = camera.observe(5_000_000, 170.0, 10.0, 0.0, 0.0)
    assert (reading.x_m, reading.y_m, reading.z_m) == (10.0, 0.0, -0.0)
    assert reading.distance_m == 10.0 and reading.yaw_rad == 0.0
    msg = landing_target_from_camera(reading)
    assert msg.frame == mavlink2.MAV_FRAME_BODY_FRD
    assert msg.type == mavlink2.LANDING_TARGET_TYPE_VISION_FIDUCIAL
    assert msg.position_valid == 1 and msg.time_usec == 5_000_000
    assert (msg.x, msg.y, msg.distance) == (10.0, 0.0, 10.0)
    assert list(msg.q) == [1.0, 0.0, 0.0, 0.0]


def test_berth_to_starboard_of_a_boat_heading_north_west():
    # boat 6 m south and 3 m west of the berth heading -15 deg: the berth is ahead and to
    # starboard, and the berth heading is 15 deg to starboard of the boat's
    camera = DockCamera(EXACT, DOCK, None)
    psi = math.radians(-15.0)
    r = camera.observe(0, 174.0, 7.0, 0.0, psi)
    c, s = math.cos(psi), math.sin(psi)
    assert r.x_m == pytest.approx(c * 6.0 + s * 3.0)
    assert r.y_m == pytest.approx(-s * 6.0 + c * 3.0)
    assert r.y_m > 0.0
    assert r.yaw_rad == pytest.approx(math.radians(15.0))
    msg = landing_target_from_camera(r)
    assert 2.0 * math.atan2(msg.q[3], msg.q[0]) == pytest.approx(math.radians(15.0), abs=1e-6)
    # the same place heading -30 deg: the board is 53 deg to starboard, out of view
    assert camera.observe(0, 174.0, 7.0, 0.0, math.radians(-30.0)) is None


@pytest.mark.parametrize(
    ("north", "east", "heading_deg", "why"),
    [
        (150.0, 10.0, 0.0, "31 m from the board: beyond the 25 m range"),
        (170.0, 10.0, 90.0, "board 90 deg to port: outside +-45 deg"),
        (170.0, 10.0, 180.0, "heading away from the dock"),
        (181.5, 10.0, 0.0, "behind the quay face"),
    ],
)
def test_no_frame_out_of_range_or_view(north, east, heading_deg, why):
    camera = DockCamera(EXACT, DOCK, None)
    assert camera.observe(0, north, east, 0.0, math.radians(heading_deg)) is None, why


def test_outage_window_and_noise_growing_with_distance():
    params = DockCameraParameters(outages_s=((1.0, 2.0),))
    camera = DockCamera(params, DOCK, np.random.default_rng(3))
    assert camera.observe(1_500_000, 170.0, 10.0, 0.0, 0.0) is None
    near = [camera.observe(3_000_000, 178.0, 10.0, 0.0, 0.0).x_m - 2.0 for _ in range(400)]
    far = [camera.observe(3_000_000, 158.0, 10.0, 0.0, 0.0).x_m - 22.0 for _ in range(400)]
    sd = lambda v: math.sqrt(sum(x * x for x in v) / len(v))  # noqa: E731
    assert sd(near) == pytest.approx(0.01 + 0.004 * 3.0, rel=0.2)
    assert sd(far) == pytest.approx(0.01 + 0.004 * 23.0, rel=0.2)


def test_the_plant_sends_landing_target_at_10_hz_near_the_dock_only():
    scenario = load_scenario(MISSIONS / "thesis_case1.toml")
    near = dataclasses.replace(scenario, initial=InitialPose(165.0, 10.0, 0.0, 0.0))
    sim = PlantSim(near)
    frames = [out.camera for out in (sim.step_commands(0.0, 0.0) for _ in range(100))]
    seen = [f for f in frames if f is not None]
    assert [f.time_usec for f in seen] == list(range(100_000, 2_000_001, 100_000))  # 10 Hz
    assert all(abs(f.x_m - 15.0) < 0.3 for f in seen)
    kinds = [m.get_type() for m in sensor_messages(None, None, camera=seen[0])]
    assert kinds == ["LANDING_TARGET"]
    far = PlantSim(scenario)  # the thesis start, 150 m away
    assert all(far.step_commands(0.0, 0.0).camera is None for _ in range(100))


def test_the_camera_leaves_the_other_sensor_streams_unchanged():
    scenario = load_scenario(MISSIONS / "thesis_case1.toml")
    no_dock = dataclasses.replace(scenario, dock=None, shore=scenario.shore_point)
    a, b = PlantSim(scenario), PlantSim(no_dock)
    for _ in range(300):
        oa, ob = a.step_commands(0.3, 0.2), b.step_commands(0.3, 0.2)
        assert (oa.gnss is None) == (ob.gnss is None)
    assert a.truth_row().tobytes() == b.truth_row().tobytes()


def test_driving_into_the_quay_at_speed_is_an_impact_not_a_pass():
    scenario = load_scenario(MISSIONS / "thesis_case1.toml")
    run_in = dataclasses.replace(scenario, initial=InitialPose(172.0, 10.0, 0.0, 1.0))
    sim = PlantSim(run_in)
    impacts, bow = [], []
    for _ in range(1000):
        sim.step_commands(0.6, 0.6)
        x, psi = sim.state[6], sim.state[11]
        bow.append(x + math.cos(psi) * 1.0 + abs(math.sin(psi)) * 0.54)  # foremost corner
        if sim.impact_mps > 0.0:
            impacts.append(sim.impact_mps)
    assert len(impacts) == 1 and impacts[0] > 0.8  # it hit at about its cruise speed
    assert max(bow) <= 181.0 + 1e-9  # never through the face
    assert sim.state[6] < 180.01 and abs(sim.state[0]) < 0.05  # stopped at the quay


def test_scenario_dock_camera_and_quay_keys(tmp_path):
    from plant.scenario import ScenarioError

    path = tmp_path / "s.toml"
    path.write_text(
        "[dock]\nnorth_m = 50.0\neast_m = 0.0\nheading_deg = 90.0\nquay_offset_m = 1.2\n"
        "[dock_camera]\nrange_m = 15.0\nfov_half_deg = 30.0\nrate_hz = 5.0\n"
        "outages_s = [[1.0, 2.5]]\ndropout_probability = 0.1\n"
    )
    s = load_scenario(path)
    assert s.dock.quay_offset_m == 1.2 and s.dock.heading_rad == pytest.approx(math.pi / 2)
    assert s.dock_camera.fov_half_rad == pytest.approx(math.radians(30.0))
    assert s.dock_camera.outages_s == ((1.0, 2.5),) and s.dock_camera_period_steps == 10
    path.write_text("[dock]\nnorth_m = 1.0\neast_m = 0.0\n[dock_camera]\nrange_m = -3.0\n")
    with pytest.raises(ScenarioError, match=r"dock_camera\.range_m.*> 0"):
        load_scenario(path)
    path.write_text("[dock]\nnorth_m = 1.0\neast_m = 0.0\nquay_offset_m = 0.0\n")
    with pytest.raises(ScenarioError, match=r"dock: .*quay_offset_m: expected > 0"):
        load_scenario(path)


def test_frames_lost_at_random_at_the_dropout_rate_the_same_for_a_seed():
    params = DockCameraParameters(dropout_probability=0.3)

    def lost(seed: int) -> list[bool]:
        camera = DockCamera(params, DOCK, np.random.default_rng(seed))
        return [camera.observe(3_000_000, 170.0, 10.0, 0.0, 0.0) is None for _ in range(2000)]

    assert sum(lost(5)) / 2000 == pytest.approx(0.3, abs=0.03)
    assert lost(5) == lost(5) and lost(5) != lost(6)
