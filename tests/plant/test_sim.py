"""PlantSim: determinism by seed, integer time, sensor schedule, commands, truth rows."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from plant.otter import Rzyx
from plant.scenario import Scenario, load_scenario
from plant.sensors import GnssParameters, ImuParameters
from plant.sim import TRUTH_COLUMNS, PlantSim
from plant.thrusters import ThrusterParameters

MISSIONS = Path(__file__).resolve().parents[2] / "missions"


def _run(sim: PlantSim, steps: int) -> list[np.ndarray]:
    """Every reading and the state after every step, flattened."""
    rows = []
    for k in range(steps):
        out = sim.step(40.0 + 20.0 * math.sin(0.05 * k), 45.0)
        g = out.gnss
        gnss = [] if g is None else [g.lat_rad, g.lon_rad, g.alt_m, *g.vel_ned, g.heading_rad]
        rows.append(np.concatenate([out.imu.accel_b, out.imu.gyro_b, gnss, sim.truth_row()]))
    return rows


@pytest.fixture(scope="module")
def case1():
    return load_scenario(MISSIONS / "thesis_case1.toml")


def test_same_seed_same_sequence_different_seed_different(case1):
    a = _run(PlantSim(case1), 300)
    b = _run(PlantSim(case1), 300)
    c = _run(PlantSim(case1.with_overrides(seed=2)), 300)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))


def test_reset_restarts_the_same_run_and_takes_a_seed(case1):
    sim = PlantSim(case1)
    first = _run(sim, 120)
    out0 = sim.reset()
    assert out0.time_usec == 0 and sim.time_usec == 0
    again = _run(sim, 120)
    assert all(np.array_equal(x, y) for x, y in zip(first, again, strict=True))
    sim.reset(seed=99)
    assert sim.seed == 99
    other = _run(sim, 120)
    assert not np.array_equal(first[-1], other[-1])
    with pytest.raises(ValueError, match="seed"):
        sim.reset(seed=-1)


def test_time_is_integer_microseconds_without_drift():
    sim = PlantSim(Scenario())
    for _ in range(100_000 // 20):
        out = sim.step(0.0, 0.0)
    assert out.time_usec == 5000 * 20_000 == sim.time_usec
    assert isinstance(out.time_usec, int)
    assert sim.truth_row()[0] == 100.0


def test_sensor_schedule_imu_every_step_gnss_every_fifth():
    sim = PlantSim(Scenario())
    assert sim.initial_output.imu is not None and sim.initial_output.gnss is not None
    gnss_steps = []
    for k in range(1, 51):
        out = sim.step(10.0, 10.0)
        assert out.imu is not None and out.imu.time_usec == k * 20_000
        if out.gnss is not None:
            assert out.gnss.time_usec == out.time_usec
            gnss_steps.append(k)
    assert gnss_steps == list(range(5, 51, 5))


def test_slower_imu_samples_every_other_step_with_the_interval_difference():
    sc = Scenario(imu=ImuParameters(rate_hz=25.0, noise=False), gnss=GnssParameters(noise=False))
    sim = PlantSim(sc)
    states = [sim.state]
    outs = []
    for _ in range(6):
        outs.append(sim.step(80.0, 80.0))
        states.append(sim.state)
    assert [o.imu is not None for o in outs] == [False, True] * 3
    # nu_dot is the mean over the 0.04 s IMU interval
    f = outs[3].imu.accel_b
    s2, s4 = states[2], states[4]
    expected = (s4[0] - s2[0]) / 0.04 + s4[4] * s4[2] - s4[5] * s4[1] + 9.81 * math.sin(s4[10])
    assert f[0] == pytest.approx(expected)


def test_initial_state_comes_from_the_scenario(case1):
    sim = PlantSim(case1)
    s = sim.state
    assert (s[0], s[6], s[7], s[11]) == (1.0, 0.0, 30.0, 0.0)
    assert sim.V_c == pytest.approx(0.1) and sim.beta_c == pytest.approx(math.radians(60.0))
    assert sim.state is not sim.state  # a copy


def test_truth_row_layout(case1):
    sim = PlantSim(case1)
    sim.step(30.0, 30.0)
    row = sim.truth_row()
    assert len(TRUTH_COLUMNS) == 17 == row.shape[0]
    assert ",".join(TRUTH_COLUMNS) == "t,u,v,w,p,q,r,x,y,z,phi,theta,psi,n1,n2,V_c,beta_c"
    assert row[0] == 0.02
    np.testing.assert_array_equal(row[1:15], sim.state)
    assert (row[15], row[16]) == (sim.V_c, sim.beta_c)


def test_normalized_commands_map_to_shaft_limits():
    sim = PlantSim(Scenario())
    thr = ThrusterParameters()
    sim.step_commands(1.0, -1.0)
    s = sim.state
    assert s[12] == pytest.approx(thr.n_max) and s[13] == pytest.approx(thr.n_min)
    sim.step_commands(0.5, -0.5)
    assert sim.state[12] == pytest.approx(0.5 * thr.n_max)
    assert sim.state[13] == pytest.approx(0.5 * thr.n_min)
    sim.step_commands(3.0, 0.0)  # clamped
    assert sim.state[12] == pytest.approx(thr.n_max)


def test_nan_command_is_refused():
    sim = PlantSim(Scenario())
    with pytest.raises(ValueError, match="n_cmd"):
        sim.step(float("nan"), 0.0)
    with pytest.raises(ValueError, match="commands"):
        sim.step_commands(0.0, float("inf"))
    assert sim.time_usec == 0


def test_full_ahead_accelerates_and_the_imu_sees_it():
    sc = dataclasses.replace(
        Scenario(), imu=ImuParameters(noise=False), gnss=GnssParameters(noise=False)
    )
    sim = PlantSim(sc)
    ax = []
    for _ in range(1000):  # 20 s
        out = sim.step_commands(1.0, 1.0)
        ax.append(out.imu.accel_b[0])
    s = sim.state
    assert s[0] > 1.5  # the Otter's top speed is about 3 m/s
    assert abs(s[7]) < 1.0  # symmetric thrust: straight ahead
    assert np.mean(ax[:50]) > 0.3  # accelerating forward at first
    # steady speed: the accelerometer reads gravity only, -R^T g_n, in the trimmed attitude
    phi, theta = s[9], s[10]
    g_b = 9.81 * np.array(
        [-math.sin(theta), math.cos(theta) * math.sin(phi), math.cos(theta) * math.cos(phi)]
    )
    np.testing.assert_allclose(out.imu.accel_b, -g_b, atol=1e-3)
    v_ned = Rzyx(s[9], s[10], s[11]) @ s[0:3]
    assert out.gnss.sog_mps == pytest.approx(math.hypot(v_ned[0], v_ned[1]), abs=1e-12)


def test_current_carries_the_boat_and_decays_toward_the_shore():
    case2 = load_scenario(MISSIONS / "thesis_case2.toml")
    at_rest = dataclasses.replace(case2.initial, surge_mps=0.0)
    sim = PlantSim(case2.with_overrides(initial=at_rest))
    for _ in range(1500):  # 30 s, propellers stopped
        sim.step(0.0, 0.0)
    s = sim.state
    dn, de = s[6] - 0.0, s[7] - 30.0
    # drifts toward beta_c = 60 deg at a good part of V_c ~ 0.5 m/s
    assert math.degrees(math.atan2(de, dn)) == pytest.approx(60.0, abs=10.0)
    assert math.hypot(dn, de) > 0.5 * 0.5 * 30.0
    assert 0.4 < sim.V_c <= 0.5
    near = PlantSim(
        case2.with_overrides(initial=dataclasses.replace(at_rest, north_m=178.0, east_m=10.0))
    )
    for _ in range(500):
        near.step(0.0, 0.0)
    assert near.V_c < 0.5 * sim.V_c  # within the decay radius of the shore
