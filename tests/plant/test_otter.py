"""Otter 6-DOF model: Appendix A figures, the kernel against the listing, and manoeuvres."""

from __future__ import annotations

import math

import numpy as np
import pytest

from plant.integrator import rk4_step
from plant.otter import (
    OtterModel,
    OtterParameterError,
    OtterParameters,
    Rzyx,
    hoerner_cd2d,
    otter_derivative,
)
from plant.thrusters import ThrusterParameters

MODEL = OtterModel.from_parameters()
K = MODEL.kernel_constants()
THR = ThrusterParameters().kernel_constants()
N_MAX = ThrusterParameters().n_max


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("GM_T", 1.9967),
        ("GM_L", 4.7295),
        ("omega_heave", 8.28),
        ("omega_roll", 7.9241),
        ("omega_pitch", 8.2968),
        ("X_u", -77.5544),
        ("Z_w", -546.4805),
        ("K_p", -54.3823),
        ("M_q", -246.0496),
        ("N_r", -90.53),
    ],
)
def test_appendix_a_figures(name: str, expected: float) -> None:
    assert getattr(MODEL, name) == pytest.approx(expected, rel=5e-3)


def test_controller_design_numbers_match_thesis_section_4_5() -> None:
    # (4.8a) m_u = m + mp - X_udot = 60.5; (4.9) -N_r = 90.53; I_z ~ 45.126 (thesis init)
    assert MODEL.mass_kg - MODEL.X_udot == pytest.approx(60.5)
    assert MODEL.N_rdot == pytest.approx(-27.115)
    assert MODEL.Iz_kgm2 == pytest.approx(45.126, rel=5e-3)
    assert MODEL.Iz_kgm2 == MODEL.M[5, 5]
    assert MODEL.y_pont == 0.395
    assert MODEL.M.shape == (6, 6)
    np.testing.assert_allclose(MODEL.M @ MODEL.M_inv, np.eye(6), atol=1e-12)


def test_constant_matrices_are_read_only() -> None:
    with pytest.raises(ValueError, match="read-only"):
        MODEL.M[0, 0] = 1.0


def test_hoerner_interpolates_and_holds_end_values() -> None:
    # Table rows (0.8336, 0.8796) and (0.9880, 0.8284): midpoint ratio 0.9108
    T = 0.25 / (2 * 0.9108)
    assert hoerner_cd2d(0.25, T) == pytest.approx(0.5 * (0.8796 + 0.8284), rel=1e-4)
    assert hoerner_cd2d(1.0, 100.0) == pytest.approx(1.9661)  # ratio below the table
    assert hoerner_cd2d(100.0, 1.0) == pytest.approx(0.5593)  # ratio above the table
    # the Otter pontoon: B/(2T) = 0.932
    assert MODEL.Cd_2D == pytest.approx(0.847, abs=2e-3)
    assert len(MODEL.x_strips_m) == 11
    assert MODEL.x_strips_m[0] == -1.0
    assert MODEL.x_strips_m[-1] == pytest.approx(1.0)


# --- an independent matrix-form transcription of the listing, for the kernel -----------------


def _S(a: np.ndarray) -> np.ndarray:
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]], dtype=float)


def _H(r: np.ndarray) -> np.ndarray:
    H = np.eye(6)
    H[0:3, 3:6] = _S(r).T
    return H


def _listing_xdot(x: np.ndarray, thrust: np.ndarray, V_c: float, beta_c: float) -> np.ndarray:
    m = MODEL
    nu, eta = x[0:6], x[6:12]
    u_c = V_c * math.cos(beta_c - eta[5])
    v_c = V_c * math.sin(beta_c - eta[5])
    Ig = m.Ig
    CRB_CG = np.zeros((6, 6))
    CRB_CG[0:3, 0:3] = m.mass_kg * _S(nu[3:6])
    CRB_CG[3:6, 3:6] = -_S(Ig @ nu[3:6])
    H = _H(m.rg_m)
    CRB = H.T @ CRB_CG @ H
    MA = m.MA
    d1, d2 = MA[0:3, 0:3] @ nu[0:3], MA[3:6, 3:6] @ nu[3:6]
    CA = np.zeros((6, 6))
    CA[0:3, 3:6] = -_S(d1)
    CA[3:6, 0:3] = -_S(d1)
    CA[3:6, 3:6] = -_S(d2)
    C = CRB + CA
    tau = np.array([thrust[0] + thrust[1], 0, 0, 0, 0, -m.l1 * thrust[0] - m.l2 * thrust[1]])
    Xh = m.X_u * (nu[0] - u_c)
    Yh = m.Y_v * (nu[1] - v_c)
    Nh = m.N_r * nu[5]
    p = m.params
    for xL in np.linspace(-p.L / 2, p.L / 2, 11):
        v_r = nu[1] - v_c
        Ucf = abs(v_r + xL * nu[5]) * (v_r + xL * nu[5])
        Yh -= 0.5 * p.rho * m.T_m * m.Cd_2D * Ucf * m.dx_m
        Nh -= 0.5 * p.rho * m.T_m * m.Cd_2D * xL * Ucf * m.dx_m
    damp = np.array([Xh, Yh, m.Z_w * nu[2], m.K_p * nu[3], m.M_q * nu[4], Nh])
    nu_r = nu - np.array([u_c, v_c, 0, 0, 0, 0])
    g_0 = np.array([0, 0, 0, 0, 320.0, 0])
    nu_dot = np.linalg.solve(m.M, tau + damp - C @ nu_r - m.G @ eta - g_0)
    phi, theta, psi = eta[3:6]
    cphi, sphi, cth, sth = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    T = np.array(
        [[1, sphi * sth / cth, cphi * sth / cth], [0, cphi, -sphi], [0, sphi / cth, cphi / cth]]
    )
    return np.concatenate([nu_dot, Rzyx(phi, theta, psi) @ nu[0:3], T @ nu[3:6]])


def test_kernel_matches_matrix_form_of_listing_on_random_states() -> None:
    rng = np.random.default_rng(7)
    for _ in range(50):
        x = rng.normal(size=12) * np.array([2, 0.5, 0.3, 0.3, 0.3, 0.5, 50, 50, 0.2, 0.3, 0.3, 3])
        thrust = rng.uniform(-60, 120, size=2)
        V_c, beta_c = rng.uniform(0, 0.5), rng.uniform(-math.pi, math.pi)
        expected = _listing_xdot(x, thrust, V_c, beta_c)
        np.testing.assert_allclose(
            MODEL.derivative(x, thrust, V_c, beta_c), expected, rtol=1e-10, atol=1e-10
        )


def test_rotation_is_orthonormal_and_yaw_points_east_at_90_deg() -> None:
    R = Rzyx(0.1, -0.2, 2.0)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(Rzyx(0.0, 0.0, math.pi / 2) @ [1.0, 0, 0], [0, 1, 0], atol=1e-15)


def test_at_rest_with_no_thrust_only_the_ballast_trim_acts() -> None:
    xdot = otter_derivative(np.zeros(12), np.zeros(2), 0.0, 0.0, K)
    # g_0 = 320 N m pitch moment: pitch accelerates bow-up (negative q_dot), nothing in yaw/sway
    assert xdot[4] < -5.0
    assert xdot[1] == 0.0
    assert xdot[5] == 0.0
    np.testing.assert_array_equal(xdot[6:12], 0.0)


def test_derivative_rejects_wrong_shapes() -> None:
    with pytest.raises(ValueError, match=r"x must have shape \(12,\)"):
        MODEL.derivative(np.zeros(11), np.zeros(2))


# --- manoeuvres with the integrator -------------------------------------------------------------


def _simulate(n_cmd, seconds: float, V_c: float = 0.0, beta_c: float = 0.0, psi0: float = 0.0):
    s = np.zeros(14)
    s[11] = psi0
    n_cmd = np.asarray(n_cmd, dtype=float)
    out = [s]
    for _ in range(round(seconds / 0.02)):
        s = rk4_step(s, n_cmd, V_c, beta_c, 0.02, K, THR)
        out.append(s)
    return np.array(out)


def test_full_thrust_settles_at_u_max_straight() -> None:
    traj = _simulate([N_MAX, N_MAX], 60.0)
    end = traj[-1]
    assert end[0] == pytest.approx(3.0864, rel=5e-3)  # surge = U_max (6 knots)
    assert abs(end[1]) < 1e-9  # no sway
    assert abs(end[5]) < 1e-9  # no yaw rate
    assert np.ptp(traj[:, 11]) < 1e-9  # heading constant
    assert end[7] == 0.0 and end[6] > 150.0  # straight north
    # the listing's trim: bow-up pitch at speed, small and steady
    assert -0.25 < end[10] < -0.1
    assert abs(traj[-1, 10] - traj[-50, 10]) < 1e-6


def test_more_thrust_on_left_propeller_turns_to_starboard() -> None:
    traj = _simulate([80.0, 40.0], 20.0)
    assert traj[-1, 5] > 0.05  # r > 0
    assert traj[-1, 11] > 1.0  # psi increasing: clockwise seen from above in NED
    assert traj[-1, 7] > 0.0  # heading north then east
    mirror = _simulate([40.0, 80.0], 20.0)
    assert mirror[-1, 5] == pytest.approx(-traj[-1, 5], rel=1e-9)
    assert mirror[-1, 11] == pytest.approx(-traj[-1, 11], rel=1e-9)


def test_symmetric_thrust_goes_straight_at_any_heading() -> None:
    traj = _simulate([60.0, 60.0], 20.0, psi0=2.5)
    assert np.ptp(traj[:, 11]) < 1e-12
    course = math.atan2(traj[-1, 7] - traj[0, 7], traj[-1, 6] - traj[0, 6])
    assert course == pytest.approx(2.5, abs=1e-9)


def test_boat_without_thrust_drifts_with_the_current() -> None:
    V_c, beta_c = 0.4, 1.0
    end = _simulate([0.0, 0.0], 120.0, V_c=V_c, beta_c=beta_c)[-1]
    v_ground = Rzyx(end[9], end[10], end[11]) @ end[0:3]
    v_current = V_c * np.array([math.cos(beta_c), math.sin(beta_c)])
    assert np.linalg.norm(v_ground[0:2] - v_current) < 0.04 * V_c
    # along the current: the linear surge damping has long converged
    assert abs(v_ground[2]) < 1e-3


@pytest.mark.parametrize(
    ("field", "value", "pattern"),
    [
        ("m", 0.0, r"OtterParameters\.m must be > 0 kg, got 0\.0"),
        ("mp", -1.0, r"OtterParameters\.mp must be >= 0 kg, got -1\.0"),
        ("L", float("nan"), r"OtterParameters\.L must be a finite number"),
        ("T_yaw", -0.5, r"OtterParameters\.T_yaw must be > 0 s"),
        ("Cb_pont", 1.5, r"OtterParameters\.Cb_pont must be in \(0, 1\], got 1\.5"),
        ("y_pont", 0.6, r"OtterParameters\.y_pont must be < B/2"),
        ("rg", (0.2, 0.0), r"OtterParameters\.rg must be 3 finite numbers"),
        ("g_0", (0.0,) * 5, r"OtterParameters\.g_0 must be 6 finite numbers"),
        ("R66", 0.0, r"OtterParameters\.R66 must be > 0 m"),
    ],
)
def test_invalid_parameters_name_the_field(field: str, value: object, pattern: str) -> None:
    with pytest.raises(OtterParameterError, match=pattern):
        OtterParameters(**{field: value})


def test_payload_changes_mass_draft_and_cg() -> None:
    loaded = OtterModel.from_parameters(OtterParameters(mp=25.0))
    assert loaded.mass_kg == 80.0
    assert loaded.T_m == pytest.approx(MODEL.T_m * 80.0 / 55.0)
    # rg = (m rg + mp rp)/(m + mp)
    np.testing.assert_allclose(
        loaded.rg_m, (55 * np.array([0.2, 0, -0.2]) + 25 * np.array([0, 0, -0.35])) / 80
    )
    assert math.isclose(OtterParameters().R44, 0.432)
