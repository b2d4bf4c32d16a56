"""The numba Kalman kernels against filterpy's KalmanFilter (the oracle) and first principles."""

from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter
from scipy.spatial.transform import Rotation

from autopilot.angles import ssa
from autopilot.navigation import kalman as kf

SIGMAS = dict(
    accel_noise_mps2=0.05,
    accel_bias_rw_mps2_sqrts=0.002,
    gyro_noise_radps=0.003,
    gyro_bias_rw_radps_sqrts=1e-4,
    attitude_gyro_noise_radps=3.5e-4,
    attitude_gyro_bias_rw_radps_sqrts=3e-6,
)


def _T(psi: float) -> np.ndarray:
    """NED bias = T x_heading-frame bias: blockdiag(I4, R2(psi), I2)."""
    T = np.eye(kf.NX)
    c, s = math.cos(psi), math.sin(psi)
    T[4:6, 4:6] = [[c, -s], [s, c]]
    return T


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("dt", [0.02, 0.1, 1.0])
def test_q_builders_are_filterpys_bit_for_bit(dim: int, dt: float):
    from filterpy.common import Q_continuous_white_noise, Q_discrete_white_noise

    np.testing.assert_array_equal(
        kf.q_discrete_white_noise(dim, dt, 0.05**2), Q_discrete_white_noise(dim, dt, 0.05**2)
    )
    np.testing.assert_array_equal(
        kf.q_continuous_white_noise(dim, dt, 0.002**2),
        Q_continuous_white_noise(dim, dt, 0.002**2),
    )
    with pytest.raises(ValueError, match="expected dim 2 or 3, got 4"):
        kf.q_continuous_white_noise(4, dt, 1.0)


def test_the_running_autopilot_does_not_import_filterpy():
    # filterpy's package imports scipy.stats, which every program's start would pay.
    import subprocess
    import sys

    code = "import sys, autopilot.node.process; print('filterpy' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.stdout.strip() == "False", done.stderr


def test_process_model_blocks():
    dt = 0.02
    F, Q, B, Q_att = kf.build_process_model(dt, **SIGMAS)
    qa, qb = SIGMAS["accel_noise_mps2"] ** 2, SIGMAS["accel_bias_rw_mps2_sqrts"] ** 2
    qg, qbg = SIGMAS["gyro_noise_radps"] ** 2, SIGMAS["gyro_bias_rw_radps_sqrts"] ** 2
    # per axis chain p' = v, v' = a - b (piecewise-constant white accel, continuous bias walk)
    assert F[kf.IX_N, kf.IX_VN] == dt and F[kf.IX_E, kf.IX_VE] == dt
    assert F[kf.IX_N, kf.IX_BX] == -(dt**2) / 2 and F[kf.IX_VE, kf.IX_BY] == -dt
    assert F[kf.IX_PSI, kf.IX_BG] == -dt
    assert Q[kf.IX_N, kf.IX_N] == pytest.approx(dt**4 / 4 * qa + dt**5 / 20 * qb, rel=1e-12)
    assert Q[kf.IX_VN, kf.IX_VN] == pytest.approx(dt**2 * qa + dt**3 / 3 * qb, rel=1e-12)
    assert Q[kf.IX_N, kf.IX_BX] == pytest.approx(-(dt**3) / 6 * qb, rel=1e-12)
    assert Q[kf.IX_VE, kf.IX_BY] == pytest.approx(-(dt**2) / 2 * qb, rel=1e-12)
    assert Q[kf.IX_N, kf.IX_E] == 0.0  # axes independent
    assert Q[kf.IX_PSI, kf.IX_PSI] == pytest.approx(dt**2 * qg + dt**3 / 3 * qbg, rel=1e-12)
    assert Q[kf.IX_PSI, kf.IX_BG] == pytest.approx(-(dt**2) / 2 * qbg, rel=1e-12)
    # the roll/pitch side filters' [angle, bias] chain, with the attitude's own noise
    qa_g = SIGMAS["attitude_gyro_noise_radps"] ** 2
    qa_b = SIGMAS["attitude_gyro_bias_rw_radps_sqrts"] ** 2
    assert Q_att[0, 0] == pytest.approx(dt**2 * qa_g + dt**3 / 3 * qa_b, rel=1e-12)
    assert Q_att[0, 1] == Q_att[1, 0] == pytest.approx(-(dt**2) / 2 * qa_b, rel=1e-12)
    assert Q_att[1, 1] == pytest.approx(dt * qa_b, rel=1e-12)
    assert not Q_att[2:].any() and not Q_att[:, 2:].any()
    np.testing.assert_array_equal(Q, Q.T)
    assert np.linalg.eigvalsh(Q).min() > -1e-20
    # exact for a constant acceleration: p = p0 + v0 dt + a dt^2 / 2
    x = np.array([1.0, 2.0, 0.5, -0.3, 0.0, 0.0, 0.1, 0.0])
    u = np.array([0.2, -0.1, 0.05])
    x1 = F @ x + B[:, :3] @ u
    assert x1[kf.IX_N] == pytest.approx(1.0 + 0.5 * dt + 0.2 * dt**2 / 2)
    assert x1[kf.IX_VE] == pytest.approx(-0.3 - 0.1 * dt)
    assert x1[kf.IX_PSI] == pytest.approx(0.1 + 0.05 * dt)


def test_rotate_bias_block_is_the_similarity_transform():
    rng = np.random.default_rng(1)
    M = rng.standard_normal((8, 8))
    psi = 2.3
    out = M.copy()
    kf.rotate_bias_block(out, math.cos(psi), math.sin(psi))
    T = _T(psi)
    np.testing.assert_allclose(out, np.linalg.inv(T) @ M @ T, atol=1e-14)


def test_imu_input_matches_scipy_rotation():
    rng = np.random.default_rng(2)
    u = np.zeros(3)
    for _ in range(50):
        x = rng.standard_normal(8)
        f, w = rng.standard_normal(3) * [1, 1, 10], rng.standard_normal(3) * 0.3
        phi, th, dt = rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), 0.02
        psi_m = kf.imu_input(x, f, w, phi, th, dt, u)
        psi_dot = (math.sin(phi) * w[1] + math.cos(phi) * w[2]) / math.cos(th)
        assert psi_m == pytest.approx(x[6] + 0.5 * dt * (psi_dot - x[7]), abs=1e-14)
        R = Rotation.from_euler("ZYX", [psi_m, th, phi]).as_matrix()
        np.testing.assert_allclose(u, [*(R @ f)[:2], psi_dot], atol=1e-12)


def test_derive_sigmas_and_course():
    rng = np.random.default_rng(3)
    A = rng.standard_normal((8, 8))
    P = A @ A.T * 1e-3
    x = np.array([1.0, 2.0, -1.0, 1.0, 0.0, 0.0, 3.0, 0.01])
    d = np.zeros(kf.ND)
    kf.derive(x, P, 0.2, 0.3, d)
    assert d[kf.D_POS_SIGMA] == pytest.approx(math.sqrt(np.linalg.eigvalsh(P[:2, :2]).max()))
    assert d[kf.D_VEL_SIGMA] == pytest.approx(math.sqrt(np.linalg.eigvalsh(P[2:4, 2:4]).max()))
    assert d[kf.D_CHI] == pytest.approx(math.atan2(1.0, -1.0))
    g = np.array([-1.0, -1.0]) / 2.0  # (-v_E, v_N) / V^2
    assert d[kf.D_CHI_SIGMA] == pytest.approx(math.sqrt(g @ P[2:4, 2:4] @ g))
    assert d[kf.D_R] == pytest.approx(0.19)
    assert d[kf.D_U] == pytest.approx(-math.cos(3.0) + math.sin(3.0))
    kf.derive(x, P, 0.2, 2.0, d)  # slower than the course threshold: course = heading
    assert d[kf.D_CHI] == d[kf.D_PSI] == 3.0
    assert d[kf.D_CHI_SIGMA] == math.sqrt(P[6, 6])


def test_kernels_agree_with_filterpy_to_1e_10():
    """Seeded predicts and updates (with and without heading) through both implementations."""
    rng = np.random.default_rng(4)
    dt = 0.02
    model = kf.build_process_model(dt, **SIGMAS)
    H5, R5, H4, R4 = kf.build_measurement_models(0.02, 0.03, math.radians(0.2))
    P0 = np.diag([4e-4, 4e-4, 9e-4, 9e-4, 0.04, 0.04, 1e-3, 4e-4])
    x0 = np.array([10.0, -5.0, 1.0, 0.5, 0.0, 0.0, math.radians(178.0), 0.0])

    ref = KalmanFilter(dim_x=8, dim_z=5, dim_u=3)
    ref.x = x0.reshape(8, 1).copy()
    ref.P = P0.copy()
    buf, work = kf.new_state_buffer(), np.zeros(kf.NW)
    x, P, att, d = kf.state_views(buf)
    x[:], P[:] = x0, P0
    att[kf.A_PHI], att[kf.A_THETA] = 0.02, -0.01
    n_upd = 0
    for k in range(400):
        f = np.array([0.3, -0.2, -9.81]) + 0.05 * rng.standard_normal(3)
        w = np.array([0.0, 0.0, 0.1]) + 0.01 * rng.standard_normal(3)
        # reference: roll/pitch propagated by the Euler-angle kinematics, then u, F_k, Q_k
        phi, th = att[kf.A_PHI], att[kf.A_THETA]
        phi1 = phi + dt * (
            w[0] + math.sin(phi) * math.tan(th) * w[1] + math.cos(phi) * math.tan(th) * w[2]
        )
        th1 = th + dt * (math.cos(phi) * w[1] - math.sin(phi) * w[2])
        psi_dot = (math.sin(phi1) * w[1] + math.cos(phi1) * w[2]) / math.cos(th1)
        psi_m = ref.x[6, 0] + 0.5 * dt * (psi_dot - ref.x[7, 0])
        R = Rotation.from_euler("ZYX", [psi_m, th1, phi1]).as_matrix()
        u = np.array([*(R @ f)[:2], psi_dot]).reshape(3, 1)
        T = _T(psi_m)
        Ti = np.linalg.inv(T)
        ref.predict(u=u, B=model[2][:, :3], F=Ti @ model[0] @ T, Q=Ti @ model[1] @ Ti.T)
        ref.x[6, 0] = ssa(ref.x[6, 0])

        status = kf.imu_predict(buf, work, model, f, w, dt, kf.ATT_PROPAGATE, 0.2)
        assert status == kf.STATUS_OK
        if k % 5 == 4:
            n_upd += 1
            with_heading = k % 15 != 4
            truth = x + 0.01 * rng.standard_normal(8)
            z = np.array([truth[0], truth[1], truth[2], truth[3], ssa(truth[6] + 0.003)])
            H, Rm = (H5, R5) if with_heading else (H4, R4)
            z = z if with_heading else z[:4]
            zr = z.copy()
            if with_heading:
                zr[4] = ref.x[6, 0] + ssa(z[4] - ref.x[6, 0])
            ref.update(zr.reshape(-1, 1), R=Rm, H=H)
            ref.x[6, 0] = ssa(ref.x[6, 0])
            kf.gnss_update(buf, work, H, Rm, *z[:4], z[4] if with_heading else 0.0, 0.2)
        np.testing.assert_allclose(x, ref.x[:, 0], rtol=0, atol=1e-10)
        np.testing.assert_allclose(P, ref.P, rtol=0, atol=1e-10)
    assert n_upd == 80
    # the run did cross +-pi (heading 178 deg turning at ~0.1 rad/s) and P stayed symmetric
    assert x[6] < 0.0
    np.testing.assert_allclose(P, P.T, atol=1e-15)
    np.testing.assert_allclose(d[kf.D_PSI_SIGMA], math.sqrt(P[6, 6]))


def test_gnss_heading_innovation_is_wrapped():
    H5, R5, _, _ = kf.build_measurement_models(0.02, 0.03, math.radians(0.2))
    buf = kf.new_state_buffer()
    x, P, _att, _d = kf.state_views(buf)
    x[6] = math.radians(179.0)
    P[:] = np.diag([4e-4, 4e-4, 9e-4, 9e-4, 0.04, 0.04, R5[4, 4], 4e-4])
    kf.gnss_update(buf, np.zeros(kf.NW), H5, R5, 0.0, 0.0, 0.0, 0.0, math.radians(-179.0), 0.2)
    # equal variances: the estimate moves halfway, +1 deg to 180 deg, not -179 deg the long way
    assert abs(ssa(x[6] - math.pi)) < 1e-9
    assert -math.pi < x[6] <= math.pi
    assert P[6, 6] == pytest.approx(R5[4, 4] / 2)


def test_imu_predict_flags_non_finite_input():
    model = kf.build_process_model(0.02, **SIGMAS)
    buf, work = kf.new_state_buffer(), np.zeros(kf.NW)
    bad = np.array([0.0, math.nan, 0.0])
    ok = np.array([0.0, 0.0, -9.81])
    assert kf.imu_predict(buf, work, model, bad, ok, 0.02, kf.ATT_PROPAGATE, 0.2) == (
        kf.STATUS_ACCEL_NOT_FINITE
    )
    assert kf.imu_predict(buf, work, model, ok, bad, 0.02, kf.ATT_PROPAGATE, 0.2) == (
        kf.STATUS_GYRO_NOT_FINITE
    )
    assert not buf.any()  # nothing changed


def test_attitude_side_filter_agrees_with_filterpy_and_learns_the_gyro_bias():
    """[roll, roll-rate bias] and [pitch, pitch-rate bias] through filterpy and the kernels."""
    rng = np.random.default_rng(5)
    dt = 0.02
    model = kf.build_process_model(dt, **SIGMAS)
    Q2 = model[3][:2, :2]
    var = math.radians(0.1) ** 2
    buf, work = kf.new_state_buffer(), np.zeros(kf.NW)
    _x, P, att, _d = kf.state_views(buf)
    P[:] = np.eye(8) * 1e-3
    att[kf.A_P_PHI : kf.A_P_PHI + 3] = (var, 0.0, 0.02**2)
    att[kf.A_P_THETA : kf.A_P_THETA + 3] = (var, 0.0, 0.02**2)
    refs = []
    for _ in range(2):
        r = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
        r.x = np.zeros((2, 1))
        r.P = np.diag([var, 0.02**2])
        r.F = np.array([[1.0, -dt], [0.0, 1.0]])
        r.B = np.array([[dt], [0.0]])
        r.Q = Q2
        r.H = np.array([[1.0, 0.0]])
        r.R = np.array([[var]])
        refs.append(r)
    bias = np.array([0.003, -0.002, 0.0])  # roll/pitch gyro bias, the boat stays level
    for k in range(1000):  # 20 s
        w = bias + 3e-4 * rng.standard_normal(3)
        f = np.array([0.0, 0.0, -9.81])
        phi, th = att[kf.A_PHI], att[kf.A_THETA]
        rates = (
            w[0] + math.sin(phi) * math.tan(th) * w[1] + math.cos(phi) * math.tan(th) * w[2],
            math.cos(phi) * w[1] - math.sin(phi) * w[2],
        )
        for r, rate in zip(refs, rates, strict=True):
            r.predict(u=np.array([[rate]]))
        kf.imu_predict(buf, work, model, f, w, dt, kf.ATT_PROPAGATE, 0.2)
        if k % 5 == 4:
            z = math.radians(0.1) * rng.standard_normal(2)
            for r, zi in zip(refs, z, strict=True):
                r.update(np.array([[zi]]))
            kf.attitude_update(att, z[0], z[1], var)
        for r, ia, ib, ip in (
            (refs[0], kf.A_PHI, kf.A_B_PHI, kf.A_P_PHI),
            (refs[1], kf.A_THETA, kf.A_B_THETA, kf.A_P_THETA),
        ):
            np.testing.assert_allclose([att[ia], att[ib]], r.x[:, 0], rtol=0, atol=1e-10)
            np.testing.assert_allclose(
                att[ip : ip + 3], [r.P[0, 0], r.P[0, 1], r.P[1, 1]], rtol=0, atol=1e-12
            )
    assert att[kf.A_B_PHI] == pytest.approx(0.003, abs=3e-4)
    assert att[kf.A_B_THETA] == pytest.approx(-0.002, abs=3e-4)
    assert abs(att[kf.A_PHI]) < math.radians(0.1)
