"""Tests of the navigation estimator (thesis Table 4.1 noise).

First on a seeded synthetic kinematic boat run (its own truth generator), then on the real
plant core (plant.sim.PlantSim) driven open loop: straight, a turn with differential thrust
through 180 deg, a 10 s and a 30 s GNSS/INS outage; the plant's readings are converted to the
estimator's measurement types as the autopilot's MAVLink node does (lat/lon -> NED with
plant.geodesy) and compared with the plant's true state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from scipy.stats import chi2

from autopilot.angles import ssa
from autopilot.navigation.estimator import (
    NavigationEstimate,
    NavigationFilter,
    NavigationParameterError,
    NavigationParameters,
    NotInitializedError,
)
from autopilot.navigation.measurements import (
    AttitudeSample,
    GnssSample,
    ImuSample,
    MeasurementError,
)
from plant.environment import CurrentParameters
from plant.geodesy import geodetic_to_ned
from plant.scenario import InitialPose, Scenario
from plant.sensors import GnssParameters
from plant.sim import PlantSim

G_MPS2 = 9.81
IMU_HZ = 50
GNSS_EVERY = 5  # 10 Hz
POS_SIGMA = 0.02
VEL_SIGMA = 0.03
HEAD_SIGMA = math.radians(0.2)
ATT_SIGMA = math.radians(0.1)


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.mod(np.asarray(a) + math.pi, 2.0 * math.pi) - math.pi


@dataclass
class Run:
    """Sensor samples (in handling order) and the truth at every IMU time."""

    events: list
    t: np.ndarray
    pos: np.ndarray  # (n, 2) N, E [m]
    vel: np.ndarray  # (n, 2) [m/s]
    psi: np.ndarray  # (n,) [rad]
    gnss_pos: np.ndarray  # (n, 2) raw GNSS at IMU steps that have one, else nan
    gnss_vel: np.ndarray


def simulate_run(
    seed: int,
    duration_s: float = 60.0,
    *,
    psi0: float = 0.3,
    turns: tuple[tuple[float, float, float], ...] = ((10.0, 15.0, 0.25), (30.0, 10.0, -0.3)),
    gap: tuple[float, float] | None = None,
    heading_in_gnss: bool = True,
) -> Run:
    """Kinematic boat: surge with a slow speed change, smooth turns, a current, rolling.

    ``turns``: (start [s], length [s], peak yaw rate [rad/s]) with a sin^2 rate profile.
    ``gap``: (start, end) [s] without GNSS. IMU: MEMS noise plus constant turn-on biases.
    """
    rng = np.random.default_rng(seed)
    h = 0.001
    n_f = round(duration_s / h) + 1
    tf = np.arange(n_f) * h
    U = 1.2 + 0.3 * np.sin(2 * np.pi * tf / 40.0)
    U_dot = 0.3 * 2 * np.pi / 40.0 * np.cos(2 * np.pi * tf / 40.0)
    r = np.zeros(n_f)
    for t0, length, r_peak in turns:
        inside = (tf >= t0) & (tf <= t0 + length)
        r[inside] += r_peak * np.sin(np.pi * (tf[inside] - t0) / length) ** 2
    psi = psi0 + np.concatenate([[0.0], np.cumsum(0.5 * (r[1:] + r[:-1]) * h)])
    current = np.array([0.10, -0.05])
    vel = np.stack([U * np.cos(psi), U * np.sin(psi)], axis=1) + current
    pos = np.concatenate(
        [np.zeros((1, 2)), np.cumsum(0.5 * (vel[1:] + vel[:-1]) * h, axis=0)]
    ) + np.array([20.0, -5.0])
    acc = np.stack(
        [U_dot * np.cos(psi) - U * r * np.sin(psi), U_dot * np.sin(psi) + U * r * np.cos(psi)],
        axis=1,
    )
    w_r, w_p = 2 * np.pi / 4.0, 2 * np.pi / 3.0
    phi = math.radians(1.0) * np.sin(w_r * tf) - 0.05 * r
    phi_dot = math.radians(1.0) * w_r * np.cos(w_r * tf) - 0.05 * np.gradient(r, h)
    th = math.radians(0.5) * np.sin(w_p * tf)
    th_dot = math.radians(0.5) * w_p * np.cos(w_p * tf)

    step = round(1.0 / (IMU_HZ * h))
    idx = np.arange(0, n_f, step)
    bias_a = np.array([0.05, -0.04, 0.03])
    bias_g = np.array([0.002, -0.003, 0.004])
    events: list = []
    n = len(idx)
    gnss_pos = np.full((n, 2), np.nan)
    gnss_vel = np.full((n, 2), np.nan)
    for k, i in enumerate(idx):
        t = round(tf[i], 6)
        ph, tht, ps = phi[i], th[i], psi[i]
        cf, sf, ct, st, cp, sp = (
            math.cos(ph),
            math.sin(ph),
            math.cos(tht),
            math.sin(tht),
            math.cos(ps),
            math.sin(ps),
        )
        Rm = np.array(
            [
                [cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st],
                [sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf],
                [-st, ct * sf, ct * cf],
            ]
        )
        a_n = np.array([acc[i, 0], acc[i, 1], 0.0])
        f_b = Rm.T @ (a_n - np.array([0.0, 0.0, G_MPS2]))
        w_b = np.array(
            [
                phi_dot[i] - st * r[i],
                cf * th_dot[i] + sf * ct * r[i],
                -sf * th_dot[i] + cf * ct * r[i],
            ]
        )
        in_gap = gap is not None and gap[0] <= t < gap[1]
        if k % GNSS_EVERY == 0 and not in_gap:  # the INS falls silent with the GNSS
            events.append(
                AttitudeSample(
                    t,
                    ph + ATT_SIGMA * rng.standard_normal(),
                    tht + ATT_SIGMA * rng.standard_normal(),
                )
            )
        events.append(
            ImuSample(
                t,
                f_b + bias_a + 0.01 * rng.standard_normal(3),
                w_b + bias_g + 0.002 * rng.standard_normal(3),
            )
        )
        if k % GNSS_EVERY == 0 and not in_gap:
            p_m = pos[i] + POS_SIGMA * rng.standard_normal(2)
            v_m = vel[i] + VEL_SIGMA * rng.standard_normal(2)
            gnss_pos[k], gnss_vel[k] = p_m, v_m
            heading = ssa(ps + HEAD_SIGMA * rng.standard_normal()) if heading_in_gnss else None
            events.append(
                GnssSample(
                    t, p_m[0], p_m[1], 0.1 * rng.standard_normal(), [v_m[0], v_m[1], 0.0], heading
                )
            )
    return Run(events, tf[idx], pos[idx], vel[idx], _wrap(psi[idx]), gnss_pos, gnss_vel)


def run_filter(run: Run, nav: NavigationFilter | None = None):
    """Feed the run; record x, P and the estimate after every IMU sample."""
    nav = NavigationFilter() if nav is None else nav
    xs, Ps, ests = [], [], []
    for ev in run.events:
        if isinstance(ev, ImuSample):
            nav.handle_imu(ev)
        elif isinstance(ev, GnssSample):
            nav.handle_gnss(ev)
            # record after the GNSS of this step (it follows the IMU of the same time)
            xs[-1], Ps[-1], ests[-1] = nav.x, nav.P, nav.estimate()
            continue
        else:
            nav.handle_attitude(ev)
            continue
        if nav.initialized:
            xs.append(nav.x)
            Ps.append(nav.P)
            ests.append(nav.estimate())
        else:
            xs.append(np.full(8, np.nan))
            Ps.append(np.full((8, 8), np.nan))
            ests.append(None)
    return nav, np.array(xs), np.array(Ps), ests


@pytest.fixture(scope="module")
def nominal():
    run = simulate_run(seed=1)
    return run, *run_filter(run)


def test_filter_beats_raw_gnss_position_and_course(nominal):
    run, _nav, xs, _Ps, ests = nominal
    sel = (run.t > 5.0) & ~np.isnan(run.gnss_pos[:, 0])
    raw_pos = np.linalg.norm(run.gnss_pos[sel] - run.pos[sel], axis=1)
    est_pos = np.linalg.norm(xs[sel, 0:2] - run.pos[sel], axis=1)
    chi_true = np.arctan2(run.vel[sel, 1], run.vel[sel, 0])
    raw_chi = _wrap(np.arctan2(run.gnss_vel[sel, 1], run.gnss_vel[sel, 0]) - chi_true)
    est_chi = _wrap(np.array([ests[i].chi_rad for i in np.flatnonzero(sel)]) - chi_true)
    rms = lambda a: float(np.sqrt(np.mean(np.square(a))))  # noqa: E731
    assert rms(est_pos) < 0.7 * rms(raw_pos), (rms(est_pos), rms(raw_pos))
    assert rms(est_chi) < 0.5 * rms(raw_chi), (rms(est_chi), rms(raw_chi))
    assert rms(est_pos) < 0.02
    assert math.degrees(rms(est_chi)) < 0.5
    psi_err = _wrap(xs[run.t > 5.0, 6] - run.psi[run.t > 5.0])
    assert math.degrees(rms(psi_err)) < 0.2


def test_nees_within_chi2_bounds(nominal):
    run, _nav, xs, Ps, _ests = nominal
    sel = np.flatnonzero(run.t > 5.0)
    err = np.concatenate(
        [
            xs[sel, 0:4] - np.concatenate([run.pos[sel], run.vel[sel]], axis=1),
            _wrap(xs[sel, 6] - run.psi[sel])[:, None],
        ],
        axis=1,
    )
    idx = [0, 1, 2, 3, 6]
    P5 = Ps[sel][:, idx][:, :, idx]
    nees = np.einsum("ki,kij,kj->k", err, np.linalg.inv(P5), err)
    lo, hi = chi2.ppf(0.025, 5), chi2.ppf(0.975, 5)
    inside = np.mean((nees >= lo) & (nees <= hi))
    assert inside >= 0.9, (inside, np.mean(nees))
    assert 3.0 < np.mean(nees) < 7.5  # mean NEES ~ dof = 5 for a consistent filter


def test_estimate_fields_are_consistent(nominal):
    run, nav, xs, _Ps, ests = nominal
    est = nav.estimate()
    assert isinstance(est, NavigationEstimate)
    assert est is nav.estimate()  # cached until the next sample
    assert est.t_s == pytest.approx(run.t[-1])
    assert est.north_m == nav.north_m == xs[-1, 0]
    assert est.sog_mps == pytest.approx(math.hypot(est.vel_n, est.vel_e))
    assert est.u_mps == pytest.approx(
        est.vel_n * math.cos(est.psi_rad) + est.vel_e * math.sin(est.psi_rad)
    )
    assert math.hypot(est.u_mps, est.v_mps) == pytest.approx(est.sog_mps)
    assert est.trustworthy and nav.trustworthy
    assert est.pos_sigma_m < 0.02
    assert est.time_since_gnss_s == pytest.approx(0.0)
    # yaw rate: true psi_dot in the second turn vs estimate
    k = int(np.argmin(np.abs(run.t - 35.0)))
    r_true = (run.psi[k + 1] - run.psi[k - 1]) / (run.t[k + 1] - run.t[k - 1])
    assert ests[k].r_radps == pytest.approx(r_true, abs=0.01)
    roll_true = math.radians(1.0) * math.sin(2 * math.pi * run.t[-1] / 4.0)
    assert est.roll_rad == pytest.approx(roll_true, abs=math.radians(0.5))


def test_gnss_gap_10s_dead_reckoning_keeps_error_under_2m():
    # the gap covers most of a turn: heading changes by ~1.9 rad without GNSS
    run = simulate_run(seed=2, duration_s=40.0, gap=(12.0, 22.0))
    _nav, xs, _Ps, ests = run_filter(run)
    in_gap = (run.t >= 12.0) & (run.t < 22.0)
    err = np.linalg.norm(xs[:, 0:2] - run.pos, axis=1)
    assert err[in_gap].max() < 2.0
    assert err[in_gap].max() < 1.0  # in practice far better than the requirement
    sig = np.array([e.pos_sigma_m for e in ests])
    tsg = np.array([e.time_since_gnss_s for e in ests])
    assert tsg[in_gap].max() == pytest.approx(10.08, abs=1e-6)  # last fix 11.9 s, next 22.0 s
    assert sig[in_gap].max() > 5 * sig[run.t < 12.0][-1]  # uncertainty grows honestly
    assert all(e.trustworthy for e in ests[1:])  # 10 s stays within the trust threshold
    assert err[in_gap].max() < 3.0 * sig[in_gap][np.argmax(err[in_gap])]
    after = run.t > 24.0
    assert err[after].max() < 0.05  # GNSS back: converged again


def test_long_gap_loses_and_regains_trust():
    params = NavigationParameters(pos_sigma_max_m=0.5)
    run = simulate_run(seed=3, duration_s=50.0, gap=(10.0, 35.0))
    _nav, _xs, _Ps, ests = run_filter(run, NavigationFilter(params))
    trust = np.array([e.trustworthy for e in ests[1:]])
    t = run.t[1:]
    assert trust[t < 10.0].all()
    lost = t[~trust]
    assert lost.size > 0
    assert 10.0 < lost.min() < 35.0
    assert lost.max() < 35.0  # trustworthy again at the first fix after the gap
    assert trust[t >= 35.0].all()


def test_a_sensor_clock_that_jumps_a_year_ahead_restarts_the_filter_at_once():
    # dead-reckoning a year in 0.1 s sub-steps would hold the autopilot for hours; the
    # filter starts again and waits for the next fix
    nav = NavigationFilter()
    level = np.array([0.0, 0.0, -G_MPS2])
    nav.handle_imu(ImuSample(1.0, level, np.zeros(3)))
    nav.handle_gnss(GnssSample(1.0, 3.0, 4.0, 0.0, np.zeros(3), 0.0))
    nav.handle_imu(ImuSample(1.02, level, np.zeros(3)))
    assert nav.initialized and nav.trustworthy
    year_s = 365.0 * 86400.0
    nav.handle_imu(ImuSample(year_s, level, np.zeros(3)))
    assert not nav.initialized and not nav.trustworthy and nav.t_s == year_s
    assert nav.imu_gap_count == 1 and nav.ignored_imu_count == 0  # counters kept
    nav.handle_gnss(GnssSample(year_s + 0.02, 5.0, 6.0, 0.0, np.zeros(3), 0.0))
    assert nav.initialized and (nav.estimate().north_m, nav.estimate().east_m) == (5.0, 6.0)


def test_heading_wraps_crossing_south():
    # start at 170 deg, turn to starboard through 180 deg (psi goes +pi -> -pi)
    run = simulate_run(seed=4, duration_s=30.0, psi0=math.radians(170.0), turns=((5.0, 10.0, 0.1),))
    assert (np.diff(run.psi) < -6.0).any()  # the truth does cross +-pi
    _nav, _xs, _Ps, ests = run_filter(run)
    psi_est = np.array([e.psi_rad for e in ests[1:]])
    chi_est = np.array([e.chi_rad for e in ests[1:]])
    assert ((psi_est > -math.pi) & (psi_est <= math.pi)).all()
    assert ((chi_est > -math.pi) & (chi_est <= math.pi)).all()
    psi_err = _wrap(psi_est - run.psi[1:])
    assert np.abs(psi_err).max() < math.radians(1.0)
    chi_true = np.arctan2(run.vel[1:, 1], run.vel[1:, 0])
    assert np.abs(_wrap(chi_est - chi_true)).max() < math.radians(3.0)
    # the estimate crosses too, with a jump of 2 pi and nothing in between
    jumps = np.abs(np.diff(psi_est))
    assert jumps.max() > 6.0
    assert np.sort(jumps)[-2] < 0.01


def test_gnss_without_heading_dead_reckons_heading_on_gyro():
    run = simulate_run(seed=5, duration_s=20.0, heading_in_gnss=False, psi0=1.0)
    _nav, xs, _Ps, ests = run_filter(run)
    # the first fix's course (moving at 1.2 m/s with a current) starts the heading, psi
    # uncertainty stays large (no heading observation in a linear filter)
    assert ests[-1].psi_sigma_rad > math.radians(5.0)
    err = np.linalg.norm(xs[-1, 0:2] - run.pos[-1])
    assert err < 0.1


def test_samples_before_fix_duplicates_and_out_of_order():
    nav = NavigationFilter()
    assert not nav.initialized
    with pytest.raises(NotInitializedError, match="no GNSS fix"):
        nav.estimate()
    with pytest.raises(NotInitializedError, match="no GNSS fix"):
        _ = nav.psi_rad
    assert not nav.trustworthy
    level = np.array([0.0, 0.0, -G_MPS2])
    nav.handle_imu(ImuSample(1.0, level, np.zeros(3)))
    assert not nav.initialized and nav.t_s == 1.0
    nav.handle_imu(ImuSample(1.0, level, np.zeros(3)))
    assert nav.ignored_imu_count == 1
    nav.handle_gnss(GnssSample(1.0, 3.0, 4.0, 0.0, np.zeros(3), math.radians(-90.0)))
    assert nav.initialized
    est = nav.estimate()
    assert (est.north_m, est.east_m) == (3.0, 4.0)
    assert est.psi_rad == pytest.approx(-math.pi / 2)
    assert est.chi_rad == est.psi_rad  # at rest the course is the heading
    assert est.chi_sigma_rad == est.psi_sigma_rad
    assert est.roll_rad == 0.0 and est.pitch_rad == 0.0  # from gravity, level
    nav.handle_gnss(GnssSample(1.0, 3.0, 4.0, 0.0, np.zeros(3), 0.0))  # duplicate
    nav.handle_gnss(GnssSample(0.5, 3.0, 4.0, 0.0, np.zeros(3), 0.0))  # out of order
    assert nav.ignored_gnss_count == 2
    for k in range(1, 51):  # 1 s at rest
        nav.handle_imu(ImuSample(1.0 + 0.02 * k, level, np.zeros(3)))
    nav.handle_gnss(GnssSample(1.85, 3.0, 4.0, 0.0, np.zeros(3), None))  # > latency: stale
    assert nav.ignored_gnss_count == 3
    est = nav.estimate()
    assert est.t_s == pytest.approx(2.0)
    assert est.time_since_gnss_s == pytest.approx(1.0)
    assert (est.north_m, est.east_m) == pytest.approx((3.0, 4.0), abs=1e-9)
    assert est.psi_rad == pytest.approx(-math.pi / 2)
    nav.handle_attitude(AttitudeSample(2.0, 0.1, -0.05))
    nav.handle_attitude(AttitudeSample(2.0, 0.2, -0.05))
    assert nav.ignored_attitude_count == 1
    assert nav.estimate().roll_rad == 0.1
    nav.reset()
    assert not nav.initialized and nav.ignored_gnss_count == 0


def test_gnss_ahead_of_imu_propagates_then_updates():
    nav = NavigationFilter()
    level = np.array([0.0, 0.0, -G_MPS2])
    nav.handle_gnss(GnssSample(0.0, 0.0, 0.0, 0.0, np.array([1.0, 0.0, 0.0]), 0.0))
    nav.handle_imu(ImuSample(0.02, level, np.zeros(3)))
    nav.handle_gnss(GnssSample(0.1, 0.1, 0.0, 0.0, np.array([1.0, 0.0, 0.0]), 0.0))
    assert nav.t_s == pytest.approx(0.1)
    assert nav.north_m == pytest.approx(0.1, abs=1e-3)
    nav.handle_imu(ImuSample(0.1, level, np.zeros(3)))  # its GNSS twin came first
    assert nav.ignored_imu_count == 0 and nav.t_s == pytest.approx(0.1)


def test_imu_gap_is_propagated_in_substeps():
    nav = NavigationFilter()
    level = np.array([0.0, 0.0, -G_MPS2])
    nav.handle_gnss(GnssSample(0.0, 0.0, 0.0, 0.0, np.array([1.0, 0.0, 0.0]), 0.0))
    nav.handle_imu(ImuSample(1.0, level, np.zeros(3)))
    assert nav.imu_gap_count == 1
    assert nav.north_m == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("accel_noise_mps2", 0.0),
        ("gnss_pos_sigma_m", -0.02),
        ("gnss_heading_sigma_rad", math.nan),
        ("pos_sigma_max_m", 0.0),
        ("min_speed_for_course_mps", -1.0),
        ("imu_dt_max_s", math.inf),
        ("gnss_max_latency_s", -0.1),
    ],
)
def test_invalid_parameters_name_the_field(field, value):
    with pytest.raises(NavigationParameterError, match=f"{field} must be .* got {value}"):
        NavigationParameters(**{field: value})
    assert issubclass(NavigationParameterError, ValueError)


def test_invalid_measurements_name_the_field():
    with pytest.raises(MeasurementError, match=r"accel_b must have shape \(3,\), got shape \(2,\)"):
        ImuSample(0.0, [0.0, 0.0], [0.0, 0.0, 0.0])
    with pytest.raises(MeasurementError, match="t_s must be finite"):
        ImuSample(math.nan, np.zeros(3), np.zeros(3))
    with pytest.raises(MeasurementError, match="heading_rad must be finite"):
        GnssSample(0.0, 0.0, 0.0, 0.0, np.zeros(3), math.inf)
    with pytest.raises(MeasurementError, match="vel_ned must be finite"):
        GnssSample(0.0, 0.0, 0.0, 0.0, np.array([0.0, math.nan, 0.0]))
    with pytest.raises(MeasurementError, match="pitch_rad must lie in"):
        AttitudeSample(0.0, 0.0, math.pi / 2)
    nav = NavigationFilter()
    nav.handle_gnss(GnssSample(0.0, 0.0, 0.0, 0.0, np.zeros(3), 0.0))
    with pytest.raises(MeasurementError, match=r"ImuSample\.gyro_b must be finite"):
        nav.handle_imu(ImuSample(0.02, np.array([0.0, 0.0, -G_MPS2]), np.array([0, math.nan, 0])))


# --- the real plant core -------------------------------------------------------------------

PLANT_OUTAGE = (45.0, 55.0)
PLANT_DURATION_S = 70.0


def _ned_velocity(s: np.ndarray) -> tuple[float, float]:
    """Horizontal velocity over ground R(Theta) nu_1 from the plant state (14,)."""
    u, v, w = s[0], s[1], s[2]
    cf, sf = math.cos(s[9]), math.sin(s[9])
    ct, st = math.cos(s[10]), math.sin(s[10])
    cp, sp = math.cos(s[11]), math.sin(s[11])
    vn = cp * ct * u + (-sp * cf + cp * st * sf) * v + (sp * sf + cp * cf * st) * w
    ve = sp * ct * u + (cp * cf + sf * st * sp) * v + (-cp * sf + st * sp * cf) * w
    return vn, ve


def _plant_run(outage_s: tuple[float, float], duration_s: float) -> np.ndarray:
    """The plant driven open loop at about 1 m/s with a starboard turn (15..35 s) and one
    GNSS/INS outage; a row per estimate: truth, estimate, 1-sigma, trust, raw GNSS."""
    scenario = Scenario(
        seed=7,
        initial=InitialPose(
            north_m=5.0, east_m=-3.0, heading_rad=math.radians(150.0), surge_mps=1.0
        ),
        current=CurrentParameters(V_c0=0.15, beta_c0=math.radians(60.0), fixed=True),
        gnss=GnssParameters(outages_s=(outage_s,)),
    )
    sim = PlantSim(scenario)
    origin = scenario.origin
    n_max = sim.thrusters.n_max
    nav = NavigationFilter()
    rec = []

    def feed(out):
        if out.imu is not None:
            t = out.imu.time_usec * 1e-6
            nav.handle_imu(ImuSample(t, out.imu.accel_b, out.imu.gyro_b))
        if out.gnss is not None:
            g = out.gnss
            t = g.time_usec * 1e-6
            n, e, d = geodetic_to_ned(g.lat_rad, g.lon_rad, g.alt_m, *origin)
            nav.handle_gnss(GnssSample(t, n, e, d, g.vel_ned, g.heading_rad))
            nav.handle_attitude(AttitudeSample(t, g.roll_rad, g.pitch_rad))
        if nav.initialized:
            s = sim.state
            est = nav.estimate()
            rec.append(
                (
                    est.t_s, s[6], s[7], *_ned_velocity(s), s[11], s[9], s[10],
                    est.north_m, est.east_m, est.vel_n, est.vel_e, est.psi_rad, est.chi_rad,
                    est.roll_rad, est.pitch_rad, est.pos_sigma_m, float(est.trustworthy),
                    np.nan if out.gnss is None else n, np.nan if out.gnss is None else e,
                    np.nan if out.gnss is None else g.cog_rad,
                )
            )  # fmt: skip

    feed(sim.reset())
    for k in range(round(duration_s / sim.h_s)):
        t = k * sim.h_s
        if 15.0 <= t < 35.0:  # left harder than right: turn to starboard (through 180 deg)
            n_l, n_r = 0.8 * n_max, 0.45 * n_max
        else:
            n_l = n_r = 0.6 * n_max
        feed(sim.step(n_l, n_r))
    return np.array(rec)


@pytest.fixture(scope="module")
def plant_run():
    return _plant_run(PLANT_OUTAGE, PLANT_DURATION_S)


def test_plant_run_filter_beats_raw_gnss(plant_run):
    r = plant_run
    t = r[:, 0]
    sel = (t > 5.0) & ~np.isnan(r[:, 18])
    raw = np.hypot(r[sel, 18] - r[sel, 1], r[sel, 19] - r[sel, 2])
    est = np.hypot(r[sel, 8] - r[sel, 1], r[sel, 9] - r[sel, 2])
    chi_true = np.arctan2(r[sel, 4], r[sel, 3])
    raw_chi = _wrap(r[sel, 20] - chi_true)
    est_chi = _wrap(r[sel, 13] - chi_true)
    rms = lambda a: float(np.sqrt(np.mean(np.square(a))))  # noqa: E731
    assert rms(est) < 0.7 * rms(raw), (rms(est), rms(raw))
    assert rms(est_chi) < 0.6 * rms(raw_chi), (rms(est_chi), rms(raw_chi))
    psi_err = _wrap(r[t > 5.0, 12] - r[t > 5.0, 5])
    assert math.degrees(np.abs(psi_err).max()) < 0.5
    assert math.degrees(np.abs(r[t > 5.0, 14] - r[t > 5.0, 6]).max()) < 0.3  # roll
    assert math.degrees(np.abs(r[t > 5.0, 15] - r[t > 5.0, 7]).max()) < 0.3  # pitch


def test_plant_run_crosses_south_without_a_jump(plant_run):
    r = plant_run
    psi_true = _wrap(r[:, 5])
    assert (np.abs(np.diff(psi_true)) > 6.0).any()  # the boat does turn through +-180 deg
    psi_est = r[:, 12]
    assert ((psi_est > -math.pi) & (psi_est <= math.pi)).all()
    assert np.abs(_wrap(psi_est - psi_true)).max() < math.radians(0.5)


def test_plant_run_outage_dead_reckoning(plant_run):
    r = plant_run
    t = r[:, 0]
    err = np.hypot(r[:, 8] - r[:, 1], r[:, 9] - r[:, 2])
    gap = (t >= PLANT_OUTAGE[0]) & (t < PLANT_OUTAGE[1])
    assert err[gap].max() < 2.0
    sigma = r[:, 16]
    assert sigma[gap].max() > 10 * sigma[(t > 5.0) & (t < PLANT_OUTAGE[0])].max()
    assert (err[gap] < 3.0 * sigma[gap] + 0.05).all()
    sigma_max = NavigationParameters().pos_sigma_max_m
    assert (r[:, 17] == (sigma <= sigma_max)).all()  # trustworthy follows the threshold
    assert err[t > PLANT_OUTAGE[1] + 3.0].max() < 0.05  # GNSS back: converged again


def test_plant_run_30_s_outage_at_1_mps_stays_trusted_within_the_bound():
    """The estimator docstring's bound: 30 s without GNSS/INS on a straight run at 1 m/s
    (after the turn; a turning boat averages its hull-fixed errors out) stays trusted, its
    1-sigma below NAV_POS_SIGMAX's 4 m, and the true error below that too."""
    outage = (36.0, 66.0)
    r = _plant_run(outage, 68.0)
    t = r[:, 0]
    gap = (t >= outage[0]) & (t < outage[1])
    assert np.hypot(r[gap, 3], r[gap, 4]).mean() == pytest.approx(1.0, abs=0.1)  # m/s
    err = np.hypot(r[:, 8] - r[:, 1], r[:, 9] - r[:, 2])
    sigma_max = NavigationParameters().pos_sigma_max_m
    assert r[gap, 17].all()
    assert 1.0 < r[gap, 16].max() < sigma_max  # m: grows honestly, stays trusted
    assert err[gap].max() < sigma_max  # m
