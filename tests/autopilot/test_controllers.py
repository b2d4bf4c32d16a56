"""Surge and course controllers (thesis 3.6-3.9), their tuning (4.8)-(4.11), Tables 4.2-4.4."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.angles import ssa
from autopilot.control.course_controller import (
    COURSE_CONTROLLERS,
    UnknownControllerError,
    make_course_controller,
)
from autopilot.control.design import (
    ActuatorAuthority,
    ControllerInputError,
    DesignError,
    HullModel,
    LinearDesignModel,
    PropellerModel,
    pole_placement,
)
from autopilot.control.pi_surge import PiSurgeController, SurgeGains
from autopilot.control.pid_course import PidCourseController, PidCourseGains
from autopilot.control.pid_smc import PidSmcController, PidSmcGains
from autopilot.control.super_twisting import StcGains, SuperTwistingController
from autopilot.guidance.reference_model import ReferenceModelParameters, ThirdOrderReferenceModel
from plant.otter import OtterModel, OtterParameters
from plant.thrusters import ThrusterParameters

H = 0.02  # control period [s], 50 Hz as the thesis


@pytest.fixture(scope="module")
def model():
    return HullModel()


@pytest.fixture(scope="module")
def thrusters():
    return PropellerModel()


def test_the_design_model_defaults_are_the_simulated_otter_bit_for_bit():
    hull, plant_hull = HullModel(), OtterModel.from_parameters(OtterParameters())
    for name in ("mass_kg", "X_u", "X_udot", "N_r", "N_rdot", "Iz_kgm2", "y_pont"):
        assert getattr(hull, name) == getattr(plant_hull, name), name
    propellers, plant_propellers = PropellerModel(), ThrusterParameters()
    for name in ("k_pos", "k_neg", "n_max", "n_min"):
        assert getattr(propellers, name) == getattr(plant_propellers, name), name


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"X_u": 77.5}, r"HullModel.X_u \(negated\) must be finite and > 0"),
        ({"mass_kg": math.nan}, r"HullModel.mass_kg must be finite and > 0 \[kg\], got nan"),
    ],
)
def test_a_design_model_with_a_wrong_sign_or_nan_is_refused(change, match):
    with pytest.raises(DesignError, match=match):
        HullModel(**change)


# --------------------------------------------------------------------------------------------
# angle wrapping
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("angle", "wrapped"),
    [
        (0.0, 0.0),
        (math.pi, math.pi),
        (-math.pi, math.pi),  # half-open interval (-pi, pi]
        (3.0 * math.pi, math.pi),
        (-3.0 * math.pi, math.pi),
        (math.radians(350.0), math.radians(-10.0)),
        (math.radians(-190.0), math.radians(170.0)),
        (100.0, 100.0 - 32.0 * math.pi),
    ],
)
def test_ssa_wraps_to_half_open_interval(angle, wrapped):
    assert ssa(angle) == pytest.approx(wrapped, abs=1e-12)
    assert -math.pi < ssa(angle) <= math.pi


def test_ssa_seeded_round_trip():
    rng = np.random.default_rng(3)
    for a in rng.uniform(-50.0, 50.0, 500):
        w = ssa(float(a))
        assert -math.pi < w <= math.pi
        assert math.cos(w) == pytest.approx(math.cos(a), abs=1e-12)
        assert math.sin(w) == pytest.approx(math.sin(a), abs=1e-12)
    assert math.isnan(ssa(math.nan))


# --------------------------------------------------------------------------------------------
# design: Table 4.2 / 4.3 from the model constants
# --------------------------------------------------------------------------------------------


def test_design_model_matches_4_8_and_4_9(model):
    d = LinearDesignModel.from_model(model)
    assert d.m_u == pytest.approx(60.5, rel=1e-3)
    assert d.d_u == pytest.approx(77.55, rel=1e-3)
    assert d.m_chi == pytest.approx(72.24, rel=0.01)
    assert d.d_chi == pytest.approx(90.53, rel=1e-3)
    assert d.omega_b_u == pytest.approx(1.28, rel=0.01)
    assert d.omega_b_chi == pytest.approx(1.25, rel=0.01)


def test_table_4_2_gains_within_1_percent(model, thrusters):
    surge = SurgeGains.from_model(model, thrusters)
    course = PidCourseGains.from_model(model, thrusters)
    assert surge.K_p == pytest.approx(239.30, rel=0.01)
    assert surge.K_i == pytest.approx(47.59, rel=0.01)
    assert course.K_p == pytest.approx(272.5, rel=0.01)
    assert course.K_i == pytest.approx(52.93, rel=0.01)
    assert course.K_d == pytest.approx(190.08, rel=0.01)


def test_pole_placement_reproduces_table_4_2_with_the_rounded_bandwidths():
    g = pole_placement(72.24, 90.53, 1.25)
    assert g.K_p == pytest.approx(272.5044, rel=1e-4)  # the listing's Kp_chi
    assert g.K_d == pytest.approx(190.0829, rel=1e-4)
    assert g.K_i == pytest.approx(52.9263, rel=1e-4)
    assert pole_placement(60.5, 77.55, 1.28).K_p == pytest.approx(239.30, rel=1e-4)


def test_table_4_3_pid_smc_derived(model, thrusters):
    g = PidSmcGains.from_model(model, thrusters)
    assert g.lambda_ == pytest.approx(1.25, rel=0.01)
    assert g.K_d == pytest.approx(72.0, rel=0.01)
    assert (g.eps, g.r_1, g.r_2) == (0.1, 1.1, 1.1)


def test_payload_retunes_the_gains(thrusters):
    light = SurgeGains.from_model(HullModel(), thrusters)
    heavy = SurgeGains.from_model(HullModel(mass_kg=80.0), thrusters)
    assert heavy.m_u == pytest.approx(light.m_u + 25.0)
    assert heavy.K_p != pytest.approx(light.K_p, rel=0.01)


def test_authority_from_thrusters(model, thrusters):
    a = ActuatorAuthority.from_model(model, thrusters)
    assert a.thrust_max_N == pytest.approx(0.5 * 24.4 * 9.81, rel=1e-6)  # (3.30a)
    assert a.thrust_min_N == pytest.approx(-0.5 * 13.6 * 9.81, rel=1e-6)  # (3.30b)
    assert a.tau_6_max == pytest.approx(0.395 * 0.5 * 38.0 * 9.81, rel=1e-6)


def test_invalid_gains_raise():
    with pytest.raises(DesignError, match=r"SurgeGains.K_p must be finite and > 0"):
        SurgeGains(K_p=0.0)
    with pytest.raises(DesignError, match=r"SurgeGains.tau_1_min must be < 0 \[N\], got 5.0"):
        SurgeGains(tau_1_min=5.0)
    with pytest.raises(DesignError, match=r"PidSmcGains.r_1 must be >= 1"):
        PidSmcGains(r_1=0.9)
    with pytest.raises(DesignError, match=r"boundary_layer must be one of"):
        PidSmcGains(boundary_layer="tanh")
    with pytest.raises(DesignError, match=r"StcGains.alpha_0 must be in \[0, alpha_max"):
        StcGains(alpha_0=500.0)
    with pytest.raises(DesignError, match=r"pole_placement.zeta"):
        pole_placement(1.0, 1.0, 1.0, zeta=-1.0)


# --------------------------------------------------------------------------------------------
# course controllers on the linear course model (3.58): T r_dot + r = K (tau_6 + d)
# --------------------------------------------------------------------------------------------


def _simulate_course(controller, design, *, step_deg, t_end, disturbance_Nm=0.0, t_dist=30.0):
    """Nomoto model (3.58) with the thesis' T, K, integrated at 1 ms, controlled at 50 Hz."""
    ref = ThirdOrderReferenceModel(ReferenceModelParameters.course(), wrap=True)
    T, K = design.T_chi, design.K_chi
    chi = r = 0.0
    log = []
    sub = 20
    for i in range(round(t_end / H)):
        t = i * H
        chi_d, chi_d_dot, chi_d_ddot = ref.step(math.radians(step_deg), H)
        tau = controller.step(chi, r, chi_d, chi_d_dot, chi_d_ddot, H)
        d = disturbance_Nm if t >= t_dist else 0.0
        for _ in range(sub):
            r_dot = (K * (tau + d) - r) / T  # (3.58b)
            chi += H / sub * r  # (3.58a)
            r += H / sub * r_dot
        log.append((t, ssa(chi - chi_d), tau, getattr(controller, "s", None)))
    return log


@pytest.mark.parametrize("name", COURSE_CONTROLLERS)
def test_course_step_without_steady_error(name, model, thrusters):
    c = make_course_controller(name, model, thrusters)
    design = LinearDesignModel.from_model(model)
    log = _simulate_course(c, design, step_deg=90.0, t_end=40.0)
    tail = [abs(e) for t, e, _, _ in log if t >= 30.0]
    assert max(tail) < math.radians(0.01)
    assert (
        max(abs(tau) for _, _, tau, _ in log)
        <= ActuatorAuthority.from_model(model, thrusters).tau_6_max + 1e-9
    )


def test_pid_and_pidsmc_track_the_reference_closely(model, thrusters):
    design = LinearDesignModel.from_model(model)
    for name in ("pid", "pidsmc"):
        c = make_course_controller(name, model, thrusters)
        log = _simulate_course(c, design, step_deg=90.0, t_end=20.0)
        # the feed-forward keeps the 90 deg turn within a degree of the reference
        assert max(abs(e) for _, e, _, _ in log) < math.radians(1.0), name


@pytest.mark.parametrize("name", COURSE_CONTROLLERS)
def test_course_rejects_a_constant_disturbance_moment(name, model, thrusters):
    c = make_course_controller(name, model, thrusters)
    design = LinearDesignModel.from_model(model)
    log = _simulate_course(c, design, step_deg=30.0, t_end=90.0, disturbance_Nm=20.0)
    after_hit = [abs(e) for t, e, _, _ in log if 30.0 <= t < 35.0]
    tail = [abs(e) for t, e, _, _ in log if t >= 80.0]
    assert max(after_hit) > math.radians(0.05)  # the disturbance did push the boat
    assert max(tail) < math.radians(0.01)  # and the controller removed the error
    # the steady moment balances the disturbance
    assert log[-1][2] == pytest.approx(-20.0, abs=0.05)
    s_end = log[-1][3]
    if name == "pidsmc":
        # the integral in s absorbs the disturbance with s inside the boundary layer eps
        assert abs(s_end) <= c.gains.eps
    if name == "stc":
        assert abs(s_end) <= c.gains.alpha_m


def test_stc_adaptation_stops_inside_the_boundary_layer(model, thrusters):
    c = make_course_controller("stc", model, thrusters)
    assert isinstance(c, SuperTwistingController)
    design = LinearDesignModel.from_model(model)
    ref = ThirdOrderReferenceModel(ReferenceModelParameters.course(), wrap=True)
    T, K = design.T_chi, design.K_chi
    chi = r = 0.0
    alphas, surfaces = [], []
    for _ in range(int(40.0 / H)):
        chi_d, chi_d_dot, chi_d_ddot = ref.step(math.radians(45.0), H)
        tau = c.step(chi, r, chi_d, chi_d_dot, chi_d_ddot, H)
        alphas.append(c.alpha)
        surfaces.append(c.s)
        for _ in range(20):
            chi, r = chi + H / 20 * r, r + H / 20 * (K * tau - r) / T
    assert alphas[0] == 0.0
    assert max(alphas) > 10.0  # it adapted while |s| > alpha_m
    inside = [i for i, s in enumerate(surfaces) if abs(s) <= c.gains.alpha_m]
    i0 = next(i for i in inside if all(abs(s) <= c.gains.alpha_m for s in surfaces[i:]))
    assert i0 * H < 30.0
    assert len(set(alphas[i0 + 1 :])) == 1  # alpha constant once |s| <= alpha_m


def test_stc_alpha_is_bounded_under_noise(model, thrusters):
    c = SuperTwistingController(StcGains.from_model(model, thrusters))
    rng = np.random.default_rng(7)
    for r_noise in rng.normal(0.0, 0.02, int(60.0 / H)):
        c.step(0.0, float(r_noise), 0.0, 0.0, 0.0, H)
    # 12 per second for 60 s would be 721 without the bound
    assert c.alpha == pytest.approx(c.gains.alpha_max)
    assert abs(c.v_stc) <= c.gains.tau_6_max
    c.reset()
    assert (c.alpha, c.v_stc, c.s) == (0.0, 0.0, 0.0)


def test_stc_beta_uses_the_text_4_eps_squared(model, thrusters):
    g = StcGains.from_model(model, thrusters)
    c = SuperTwistingController(g)
    c.step(0.0, 1.0, 0.0, 0.0, 0.0, H)  # s = 1 rad/s, alpha = 0
    beta = g.lambda_2 + 4.0 * g.eps**2  # (3.74b) with alpha = 0
    assert c.v_stc == pytest.approx(-H * beta * 1.0 / (1.0 + g.eps_sat), rel=1e-12)


def test_course_error_wraps_across_180_deg(model, thrusters):
    # boat at +179.4 deg, desired -179.4 deg: the error is -1.2 deg, not +358.8 deg
    chi, chi_d = math.radians(179.4), math.radians(-179.4)
    pid = PidCourseController(PidCourseGains.from_model(model, thrusters))
    tau = pid.step(chi, 0.0, chi_d, 0.0, 0.0, H)
    assert tau == pytest.approx(pid.gains.K_p * math.radians(1.2), rel=1e-9)
    smc = PidSmcController(PidSmcGains.from_model(model, thrusters))
    smc.step(chi, 0.0, chi_d, 0.0, 0.0, H)
    assert smc.s == pytest.approx(2.0 * smc.gains.lambda_ * math.radians(-1.2), rel=1e-9)
    stc = SuperTwistingController(StcGains.from_model(model, thrusters))
    stc.step(chi, 0.0, chi_d, 0.0, 0.0, H)
    assert stc.s == pytest.approx(1.6 * math.radians(-1.2), rel=1e-9)


@pytest.mark.parametrize("name", COURSE_CONTROLLERS)
def test_course_output_saturates_and_integral_does_not_wind_up(name, model, thrusters):
    c = make_course_controller(name, model, thrusters)
    tau_max = ActuatorAuthority.from_model(model, thrusters).tau_6_max
    for _ in range(int(20.0 / H)):  # 90 deg error held for 20 s (boat stuck)
        tau = c.step(math.radians(90.0), 0.0, 0.0, 0.0, 0.0, H)
        assert -tau_max <= tau <= tau_max
    assert tau == pytest.approx(-tau_max)
    if name in ("pid", "pidsmc"):
        assert c.integral == 0.0  # conditional integration: frozen while saturated
    else:
        assert abs(c.v_stc) <= tau_max


@pytest.mark.parametrize("name", COURSE_CONTROLLERS)
def test_course_invalid_input_raises_and_leaves_state(name, model, thrusters):
    c = make_course_controller(name, model, thrusters)
    c.step(0.1, 0.0, 0.0, 0.0, 0.0, H)
    state = (getattr(c, "integral", None), getattr(c, "alpha", None), getattr(c, "v_stc", None))
    with pytest.raises(ControllerInputError, match="dt must be >= 0"):
        c.step(0.1, 0.0, 0.0, 0.0, 0.0, -H)
    with pytest.raises(ControllerInputError, match="dt must be >= 0"):
        c.step(0.1, 0.0, 0.0, 0.0, 0.0, math.nan)
    with pytest.raises(ControllerInputError, match="non-finite input"):
        c.step(math.nan, 0.0, 0.0, 0.0, 0.0, H)
    with pytest.raises(ControllerInputError, match="non-finite input"):
        c.step(0.1, math.inf, 0.0, 0.0, 0.0, H)
    after = (getattr(c, "integral", None), getattr(c, "alpha", None), getattr(c, "v_stc", None))
    assert after == state


def test_dt_is_clamped_and_reset_clears(model, thrusters):
    pid = PidCourseController(PidCourseGains.from_model(model, thrusters))
    pid.step(0.01, 0.0, 0.0, 0.0, 0.0, 5.0)  # a 5 s gap integrates at most dt_max = 0.1 s
    assert pid.integral == pytest.approx(0.1 * 0.01)
    pid.step(0.01, 0.0, 0.0, 0.0, 0.0, 0.0)  # dt = 0 integrates nothing
    assert pid.integral == pytest.approx(0.1 * 0.01)
    pid.reset()
    assert pid.integral == 0.0


def test_unknown_controller_name(model, thrusters):
    with pytest.raises(
        UnknownControllerError, match=r"one of \('pid', 'pidsmc', 'stc'\), got 'smc'"
    ):
        make_course_controller("smc", model, thrusters)


def test_pid_smc_boundary_layers_follow_3_55_and_3_56(model, thrusters):
    g_sig = PidSmcGains.from_model(model, thrusters)
    g_sat = PidSmcGains.from_model(model, thrusters, boundary_layer="saturation")
    lam, m, d = g_sig.lambda_, g_sig.m_chi, g_sig.d_chi
    for chi_tilde in (0.001, 0.2):
        s = 2.0 * lam * chi_tilde  # (3.57) with r_tilde = 0 and no integral yet
        v = -2.0 * lam * chi_tilde  # (3.60a)
        v_dot = -(lam**2) * chi_tilde  # (3.60b)
        eta = 1.1 * m * abs(v_dot) + 1.1 * d * abs(v)  # (3.65)
        base = m * v_dot + d * v - g_sig.K_d * s
        expected_sig = base - eta * s / (abs(s) + 0.1)  # (3.55)
        expected_sat = base - eta * max(-1.0, min(1.0, s / 0.1))  # (3.56)
        tau_max = g_sig.tau_6_max
        got_sig = PidSmcController(g_sig).step(chi_tilde, 0.0, 0.0, 0.0, 0.0, H)
        got_sat = PidSmcController(g_sat).step(chi_tilde, 0.0, 0.0, 0.0, 0.0, H)
        assert got_sig == pytest.approx(max(-tau_max, expected_sig), rel=1e-12)
        assert got_sat == pytest.approx(max(-tau_max, expected_sat), rel=1e-12)
        assert got_sig != pytest.approx(got_sat) or got_sig == -tau_max


# --------------------------------------------------------------------------------------------
# PI surge on the linear surge model (3.42a): m_u u_dot + d_u u = tau_1 + d
# --------------------------------------------------------------------------------------------


def _simulate_surge(ctrl, design, *, u_r, t_end, disturbance_N=0.0, t_dist=20.0, u0=1.0):
    ref = ThirdOrderReferenceModel(ReferenceModelParameters.surge(), x0=u0)
    u = u0
    log = []
    for i in range(round(t_end / H)):
        t = i * H
        u_d, u_d_dot, _ = ref.step(u_r, H)
        tau = ctrl.step(u, u_d, u_d_dot, H)
        d = disturbance_N if t >= t_dist else 0.0
        for _ in range(10):
            u += H / 10 * (tau + d - design.d_u * u) / design.m_u
        log.append((t, u - u_d, tau))
    return log


def test_pi_surge_tracks_a_speed_step_and_rejects_a_force(model, thrusters):
    ctrl = PiSurgeController(SurgeGains.from_model(model, thrusters))
    design = LinearDesignModel.from_model(model)
    log = _simulate_surge(ctrl, design, u_r=2.0, t_end=90.0, disturbance_N=-30.0)
    assert max(abs(e) for t, e, _ in log if t < 20.0) < 0.01  # feed-forward: tight tracking
    assert max(abs(e) for t, e, _ in log if 20.0 <= t < 22.0) > 0.02  # the force hit
    assert max(abs(e) for t, e, _ in log if t > 80.0) < 1e-4  # and was removed
    assert log[-1][2] == pytest.approx(design.d_u * 2.0 + 30.0, rel=1e-3)


def test_pi_surge_anti_windup(model, thrusters):
    gains = SurgeGains.from_model(model, thrusters)
    ctrl = PiSurgeController(gains)
    for _ in range(int(30.0 / H)):  # boat held at zero speed, 3 m/s asked: saturated high
        tau = ctrl.step(0.0, 3.0, 0.0, H)
    assert tau == gains.tau_1_max
    assert ctrl.integral == 0.0
    ctrl.reset()
    for _ in range(int(600.0 / H)):  # persistent error, output unsaturated: integral clamped
        tau = ctrl.step(3.1, 3.0, 0.0, H)
    assert gains.tau_1_min < tau < gains.tau_1_max
    assert ctrl.integral == pytest.approx(max(gains.tau_1_max, -gains.tau_1_min) / gains.K_i)
    with pytest.raises(ControllerInputError, match="non-finite input"):
        ctrl.step(math.nan, 1.0, 0.0, H)
    with pytest.raises(ControllerInputError, match="dt must be >= 0"):
        ctrl.step(1.0, 1.0, 0.0, -1.0)
