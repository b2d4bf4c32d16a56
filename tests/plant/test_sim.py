"""PlantSim: determinism by seed, integer time, sensor schedule, commands, truth rows."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from plant.environment import GaussMarkovCurrent
from plant.otter import Rzyx
from plant.scenario import Scenario, load_scenario
from plant.sensors import Gnss, GnssParameters, Imu, ImuParameters
from plant.sim import BLOCK_STEPS, PlantSim
from plant.thrusters import ThrusterParameters
from plant.truth_log import TRUTH_COLUMNS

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


def test_kept_readings_are_never_overwritten_and_own_their_memory(case1):
    # Readings are rows of output blocks of BLOCK_STEPS steps: run past several blocks and a
    # reset, keeping every reading, and check that none changed afterwards.
    sim = PlantSim(case1)
    kept, copies = [], []
    for k in range(3 * BLOCK_STEPS + 7):
        # a reset in the middle of a block
        out = sim.reset(seed=5) if k == 2 * BLOCK_STEPS + 3 else sim.step(60.0, 20.0)
        kept.append(out)
        imu, g = out.imu, out.gnss
        copies.append([a.copy() for a in imu[1:]] + ([] if g is None else [g.vel_ned.copy()]))
    for out, saved in zip(kept, copies, strict=True):
        arrays = list(out.imu[1:]) + ([] if out.gnss is None else [out.gnss.vel_ned])
        for a, b in zip(arrays, saved, strict=True):
            np.testing.assert_array_equal(a, b)
            assert a.shape == (3,) and a.dtype == np.float64 and a.flags.writeable
    a, b = kept[10].imu, kept[11].imu
    assert not np.shares_memory(a.accel_b, a.gyro_b)
    assert not np.shares_memory(a.accel_b, b.accel_b)
    a.accel_b[:] = 99.0  # a caller writing into its reading changes no other reading
    assert not np.any(b.accel_b == 99.0) and not np.any(a.gyro_b == 99.0)


def test_fused_step_matches_the_standalone_current_and_sensor_models(case1):
    # The one-call kernel must give exactly what the Python-level models give for the same
    # Generators: GaussMarkovCurrent.step (with the shore distance), Imu.sample, Gnss.sample.
    # 6500 steps use up a current noise block (64 draws x 100 steps), 6 IMU and 1 GNSS block.
    # The boat starts 10 m short of the dock and drives through it: without the quay (the
    # dock's solid block stops it and moves it back, which the standalone models do not do),
    # the shore point kept where the dock was.
    sc = case1.with_overrides(
        initial=dataclasses.replace(case1.initial, north_m=170.0),
        dock=None,
        shore=case1.shore_point,
    )
    sim = PlantSim(sc)
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(sc.seed).spawn(3)]
    current = GaussMarkovCurrent(sc.current, rngs[0])
    imu = Imu(sc.imu, rngs[1])
    gnss = Gnss(sc.gnss, sc.origin, rngs[2])
    shore = sc.shore_point
    s_prev = sim.state
    assert_readings_equal(sim.initial_output.imu, imu.sample(0, s_prev, s_prev, 0.02))
    assert_readings_equal(sim.initial_output.gnss, gnss.sample(0, s_prev))
    decayed = False
    for k in range(1, 6501):
        out = sim.step(30.0 + 10.0 * math.sin(0.01 * k), 35.0)
        s = sim.state
        d = math.hypot(s[6] - shore.north_m, s[7] - shore.east_m)
        decayed |= d < sc.current.decay_radius_m
        # approx: numba's hypot and Python's math.hypot may differ in the last bit
        assert (sim.V_c, sim.beta_c) == pytest.approx(current.step(0.02, d), rel=1e-12)
        assert_readings_equal(out.imu, imu.sample(out.time_usec, s_prev, s, 0.02))
        if k % 5 == 0:
            assert_readings_equal(out.gnss, gnss.sample(out.time_usec, s))
        else:
            assert out.gnss is None
        s_prev = s
    assert decayed  # the shore decay was exercised


def assert_readings_equal(a, b) -> None:
    assert type(a) is type(b)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


def test_step_commands_nan_changes_nothing_and_bad_types_raise():
    sim = PlantSim(Scenario())
    sim.step_commands(0.5, 0.5)
    before = sim.truth_row()
    with pytest.raises(ValueError, match=r"commands: expected finite values, got nan, 0\.5"):
        sim.step_commands(float("nan"), 0.5)
    with pytest.raises(ValueError, match=r"n_cmd: expected finite shaft speeds \[rad/s\]"):
        sim.step(10.0, -float("inf"))
    with pytest.raises(TypeError):
        sim.step("fast", 10.0)  # type: ignore[arg-type]
    np.testing.assert_array_equal(sim.truth_row(), before)
    assert sim.step_count == 1
    # integer commands are accepted as numbers
    assert sim.step(50, 50).time_usec == 40_000
