"""Geodesy, IMU and GNSS/INS models: round trips, specific force, noise statistics, outages."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from plant.geodesy import geodetic_to_ned, ned_to_geodetic, radii_of_curvature
from plant.otter import Rzyx
from plant.scenario import Scenario
from plant.sensors import (
    GRAVITY_MPS2,
    NOISE_BLOCK,
    Gnss,
    GnssParameters,
    Imu,
    ImuParameters,
    NoiseStream,
    SensorParameterError,
)
from plant.sim import PlantSim

LAT0 = math.radians(63.4389)
LON0 = math.radians(10.3985)
ORIGIN = (LAT0, LON0, 0.0)


def _state(**kw: float) -> np.ndarray:
    names = ["u", "v", "w", "p", "q", "r", "x", "y", "z", "phi", "theta", "psi", "n1", "n2"]
    s = np.zeros(14)
    for k, v in kw.items():
        s[names.index(k)] = v
    return s


# -- geodesy ----------------------------------------------------------------------------------


def test_round_trip_within_5_km_is_below_1_mm():
    rng = np.random.default_rng(7)
    n = rng.uniform(-5000.0, 5000.0, 2000)
    e = rng.uniform(-5000.0, 5000.0, 2000)
    d = rng.uniform(-10.0, 10.0, 2000)
    lat, lon, h = ned_to_geodetic(n, e, d, LAT0, LON0, 12.0)
    n2, e2, d2 = geodetic_to_ned(lat, lon, h, LAT0, LON0, 12.0)
    err = np.sqrt((n2 - n) ** 2 + (e2 - e) ** 2 + (d2 - d) ** 2)
    assert err.max() < 1e-3
    assert np.allclose(h, 12.0 - d)


def test_degree_lengths_at_60_deg_match_the_wgs84_tables():
    # 1 deg of latitude at 60 deg N is 111 412 m, 1 deg of longitude 55 800 m (WGS-84).
    lat0 = math.radians(60.0)
    lat, lon, _ = ned_to_geodetic(111412.0, 55800.0, 0.0, lat0, 0.0, 0.0)
    assert math.degrees(lat - lat0) == pytest.approx(1.0, abs=2e-5)
    assert math.degrees(lon) == pytest.approx(1.0, abs=2e-4)
    prime_vertical_m, meridian_m = radii_of_curvature(0.0)
    assert prime_vertical_m == pytest.approx(6378137.0)
    assert meridian_m == pytest.approx(6335439.3, abs=1.0)


def test_scalar_in_scalar_out_and_origin_maps_to_origin():
    lat, lon, h = ned_to_geodetic(0.0, 0.0, 0.0, *ORIGIN)
    assert (lat, lon, h) == (LAT0, LON0, 0.0)
    assert isinstance(lat, float)


def test_longitude_wraps_across_the_antimeridian():
    lon0 = math.radians(179.999)
    lat, lon, _ = ned_to_geodetic(0.0, 1000.0, 0.0, 0.1, lon0, 0.0)
    assert -math.pi < lon < 0.0
    _, e, _ = geodetic_to_ned(lat, lon, 0.0, 0.1, lon0, 0.0)
    assert e == pytest.approx(1000.0, abs=1e-6)


def test_origin_near_the_pole_is_refused():
    with pytest.raises(ValueError, match="lat0_rad"):
        ned_to_geodetic(0.0, 0.0, 0.0, math.radians(89.5), 0.0, 0.0)


# -- IMU --------------------------------------------------------------------------------------


def _imu_truth() -> Imu:
    return Imu(ImuParameters(noise=False), None)


def test_specific_force_at_rest_level_is_minus_g_down():
    s = _state()
    r = _imu_truth().sample(0, s, s, 0.02)
    assert r.accel_b.tolist() == [0.0, 0.0, -GRAVITY_MPS2]
    assert r.gyro_b.tolist() == [0.0, 0.0, 0.0]


def test_specific_force_rolled_90_deg_reads_gravity_on_minus_y():
    s = _state(phi=math.pi / 2)
    f = _imu_truth().sample(0, s, s, 0.02).accel_b
    np.testing.assert_allclose(f, [0.0, -GRAVITY_MPS2, 0.0], atol=1e-12)


def test_specific_force_pitched_nose_up_reads_gravity_on_plus_x():
    s = _state(theta=math.radians(10.0))
    f = _imu_truth().sample(0, s, s, 0.02).accel_b
    assert f[0] == pytest.approx(GRAVITY_MPS2 * math.sin(math.radians(10.0)))


def test_specific_force_in_a_steady_turn_has_the_centripetal_term():
    # u = 2 m/s, r = 0.25 rad/s: a_y = r u = 0.5 m/s^2 toward the turn (starboard).
    s = _state(u=2.0, r=0.25, psi=1.0)
    f = _imu_truth().sample(0, s, s, 0.02).accel_b
    np.testing.assert_allclose(f, [0.0, 0.5, -GRAVITY_MPS2], atol=1e-12)
    assert _imu_truth().sample(0, s, s, 0.02).gyro_b[2] == 0.25


def test_specific_force_uses_the_velocity_change_over_the_step():
    s0, s1 = _state(u=1.0), _state(u=1.1)
    f = _imu_truth().sample(0, s0, s1, 0.02).accel_b
    assert f[0] == pytest.approx(5.0)


def test_magnetometer_rotates_the_earth_field_into_the_body():
    p = ImuParameters(noise=False)
    level = _imu_truth().sample(0, _state(), _state(), 0.02).mag_b
    np.testing.assert_allclose(level, p.mag_field_ned_G)
    east = _imu_truth().sample(0, _state(psi=math.pi / 2), _state(psi=math.pi / 2), 0.02).mag_b
    bn, be, bd = p.mag_field_ned_G
    np.testing.assert_allclose(east, [be, -bn, bd], atol=1e-12)


def test_imu_white_noise_sigma_within_10_percent():
    p = ImuParameters()
    imu = Imu(p, np.random.default_rng(3))
    s = _state()
    n = 3 * NOISE_BLOCK + 100
    acc = np.empty((n, 3))
    gyr = np.empty((n, 3))
    for i in range(n):
        r = imu.sample(i, s, s, 0.02)
        acc[i] = r.accel_b
        gyr[i] = r.gyro_b
    assert p.gyro_sigma_radps == pytest.approx(math.radians(0.0028) * math.sqrt(50.0))
    assert p.accel_sigma_mps2 == pytest.approx(70e-6 * 9.80665 * math.sqrt(50.0))
    np.testing.assert_allclose(gyr.std(axis=0), p.gyro_sigma_radps, rtol=0.1)
    np.testing.assert_allclose(acc.std(axis=0), p.accel_sigma_mps2, rtol=0.1)
    # the constant turn-on bias is the mean
    np.testing.assert_allclose(gyr.mean(axis=0), imu.bias[3:], atol=4 * p.gyro_sigma_radps / 50)
    np.testing.assert_allclose(
        acc.mean(axis=0) - [0, 0, -GRAVITY_MPS2], imu.bias[:3], atol=4 * p.accel_sigma_mps2 / 50
    )
    # blocks are not repeated
    assert not np.array_equal(acc[:NOISE_BLOCK], acc[NOISE_BLOCK : 2 * NOISE_BLOCK])


def test_turn_on_bias_sigma_over_runs_within_10_percent():
    p = ImuParameters()
    biases = np.array([Imu(p, np.random.default_rng(seed)).bias for seed in range(1500)])
    np.testing.assert_allclose(biases[:, :3].std(), p.accel_bias_sigma_mps2, rtol=0.1)
    np.testing.assert_allclose(biases[:, 3:].std(), p.gyro_bias_sigma_radps, rtol=0.1)


def test_imu_noise_on_needs_a_generator():
    with pytest.raises(SensorParameterError, match="rng"):
        Imu(ImuParameters(), None)


@pytest.mark.parametrize(
    ("field", "value"),
    [("rate_hz", -50.0), ("rate_hz", 0.0), ("gyro_bias_sigma_radps", -1.0), ("noise", 1)],
)
def test_imu_parameter_errors_name_the_field(field, value):
    with pytest.raises(SensorParameterError, match=field):
        ImuParameters(**{field: value})


# -- GNSS -------------------------------------------------------------------------------------


def test_gnss_noise_sigma_within_10_percent():
    p = GnssParameters()
    gnss = Gnss(p, ORIGIN, np.random.default_rng(11))
    s = _state(u=1.5, x=40.0, y=-20.0, psi=3.0)  # heading near +pi: exercises the wrap
    n = 4000
    rows = []
    for i in range(n):
        g = gnss.sample(i, s)
        north, east, down = geodetic_to_ned(g.lat_rad, g.lon_rad, g.alt_m, *ORIGIN)
        rows.append([north, east, down, *g.vel_ned, g.heading_rad, g.roll_rad, g.pitch_rad])
        assert -math.pi < g.heading_rad <= math.pi
        assert -math.pi < g.cog_rad <= math.pi
    a = np.array(rows)
    v_true = [1.5 * math.cos(3.0), 1.5 * math.sin(3.0), 0.0]
    heading_err = np.angle(np.exp(1j * (a[:, 6] - 3.0)))
    # the wire format rounds lat/lon to 1e-7 deg; compare the noise only, before the wire
    np.testing.assert_allclose(a[:, 0].std(), 0.02, rtol=0.1)
    np.testing.assert_allclose(a[:, 1].std(), 0.02, rtol=0.1)
    np.testing.assert_allclose(a[:, 2].std(), 0.04, rtol=0.1)
    np.testing.assert_allclose(a[:, 3:6].std(axis=0), 0.03, rtol=0.1)
    np.testing.assert_allclose(heading_err.std(), math.radians(0.2), rtol=0.1)
    np.testing.assert_allclose(a[:, 7:9].std(axis=0), math.radians(0.1), rtol=0.1)
    np.testing.assert_allclose(a[:, 0].mean(), 40.0, atol=0.003)
    np.testing.assert_allclose(a[:, 3:6].mean(axis=0), v_true, atol=0.004)


def test_gnss_without_noise_is_the_exact_truth():
    gnss = Gnss(GnssParameters(noise=False), ORIGIN, None)
    s = _state(u=1.0, v=0.2, x=120.0, y=35.0, z=0.01, phi=0.02, theta=-0.01, psi=-2.0)
    g = gnss.sample(5, s)
    north, east, down = geodetic_to_ned(g.lat_rad, g.lon_rad, g.alt_m, *ORIGIN)
    assert (north, east, down) == pytest.approx((120.0, 35.0, 0.01), abs=1e-9)
    assert (g.heading_rad, g.roll_rad, g.pitch_rad) == (-2.0, 0.02, -0.01)
    np.testing.assert_allclose(g.vel_ned, Rzyx(0.02, -0.01, -2.0) @ [1.0, 0.2, 0.0], atol=1e-14)
    assert g.sog_mps == pytest.approx(math.hypot(g.vel_ned[0], g.vel_ned[1]))
    assert g.cog_rad == pytest.approx(math.atan2(g.vel_ned[1], g.vel_ned[0]))


def test_gnss_outage_windows_produce_no_readings():
    sc = Scenario(gnss=GnssParameters(outages_s=((1.0, 2.0), (3.0, 3.1))))
    sim = PlantSim(sc)
    times = [0] if sim.initial_output.gnss is not None else []
    for _ in range(250):
        out = sim.step(0.0, 0.0)
        if out.gnss is not None:
            times.append(out.time_usec)
    t = np.array(times) / 1e6
    assert not np.any((t >= 1.0) & (t < 2.0))
    assert not np.any((t >= 3.0) & (t < 3.1))
    assert 0.9 in np.round(t, 6) and 2.0 in np.round(t, 6) and 3.1 in np.round(t, 6)
    assert len(t) == 51 - 10 - 1


def test_gnss_outage_window_must_be_ordered():
    with pytest.raises(SensorParameterError, match=r"outages_s\[0\]"):
        GnssParameters(outages_s=((2.0, 1.0),))


def test_noise_off_plant_sensors_equal_truth():
    sc = Scenario()
    sc = dataclasses.replace(sc, imu=ImuParameters(noise=False), gnss=GnssParameters(noise=False))
    sim = PlantSim(sc)
    for _ in range(20):
        prev = sim.state
        out = sim.step(60.0, 30.0)
    s = sim.state
    np.testing.assert_array_equal(out.imu.gyro_b, s[3:6])
    assert out.imu.accel_b[0] == pytest.approx(
        (s[0] - prev[0]) / 0.02 + s[4] * s[2] - s[5] * s[1] + GRAVITY_MPS2 * math.sin(s[10])
    )
    g = out.gnss
    assert g.heading_rad == pytest.approx(math.remainder(s[11], 2 * math.pi), abs=1e-15)
    north, east, _ = geodetic_to_ned(g.lat_rad, g.lon_rad, g.alt_m, *sc.origin)
    assert (north, east) == pytest.approx((s[6], s[7]), abs=1e-9)


def test_gnss_position_is_the_geodesy_map_bit_for_bit():
    gnss = Gnss(GnssParameters(noise=False), (LAT0, LON0, 25.0), None)
    for x, y, z in [(0.0, 0.0, 0.0), (1234.5, -987.25, 0.3), (-4000.0, 4000.0, -1.5)]:
        g = gnss.sample(0, _state(x=x, y=y, z=z))
        assert (g.lat_rad, g.lon_rad, g.alt_m) == ned_to_geodetic(x, y, z, LAT0, LON0, 25.0)
    assert all(isinstance(v, float) for v in g[1:4] + g[5:])


def test_noise_stream_draws_lazily_and_fills_in_order():
    rng_a, rng_b = np.random.default_rng(4), np.random.default_rng(4)
    stream = NoiseStream(rng_a, 3)
    assert rng_a.bit_generator.state == rng_b.bit_generator.state  # nothing drawn yet
    block, row = stream.next_row()
    assert row == 0 and block.shape == (NOISE_BLOCK, 3)
    np.testing.assert_array_equal(block, rng_b.standard_normal((NOISE_BLOCK, 3)))
    out = np.empty((5, 3))
    stream.fill(out)  # the next samples of the same Generator
    np.testing.assert_array_equal(out, rng_b.standard_normal((5, 3)))
    silent = NoiseStream(None, 2)
    ones = np.ones((5, 2))
    silent.fill(ones)  # noise off: zeros, no Generator
    assert not ones.any()
    assert silent.next_row()[0].tolist() == [[0.0, 0.0]] and silent.next_row()[1] == 0
