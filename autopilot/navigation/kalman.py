"""Linear Kalman filter for GNSS/IMU navigation: model matrices and numba kernels.

Thesis section 4.2 assumes that the Table 4.1 measurement noise (Ellipse RTK GNSS: position
2 cm, velocity 0.03 m/s, heading < 0.2 deg, roll/pitch 0.1 deg) "will be filtered on the real
process using a Kalman or low-pass filter"; this module is that Kalman filter. The autopilot's
:class:`autopilot.navigation.estimator.NavigationFilter` owns one and feeds it.

Model
-----
State (8), NED position and velocity over ground, everything in SI units:

    x = [N, E, v_N, v_E, b_x, b_y, psi, b_g]

* ``b_x, b_y`` [m/s^2] is the horizontal specific-force error in the *level heading frame* (x
  along the heading, y to starboard, both horizontal), a random walk. It absorbs the
  accelerometer's turn-on bias and the INS roll/pitch misalignment (g times the tilt error),
  both of which are fixed to the hull. It is kept in the heading frame, not in NED, because a
  hull-fixed error *rotates* in NED when the boat turns (0.05 m/s^2 turned by 90 deg is a 0.07
  m/s^2 NED error, 3.5 m after 10 s of dead reckoning), so an NED bias needs a large random walk
  to follow turns and then loses its estimate in a GNSS gap exactly when it is needed. In the
  heading frame the bias is constant and its random walk can be small.
* ``psi`` [rad] heading, ``b_g`` [rad/s] the gyro error on the heading rate psi_dot (the
  z-gyro bias for a near-level boat).

Prediction at the IMU rate, with the IMU as the control input u = [a_N, a_E, psi_dot_m]:

    a_NE      = first two rows of R(phi, theta, psi_m) f_b        (+ g_n has no N/E part)
    psi_dot_m = (sin(phi) q + cos(phi) r) / cos(theta)            (Euler-rate transform)
    x+ = F x + B u,  P+ = F P F^T + Q

with R the zyx rotation body -> NED and T_Theta the Euler-rate transform (Fossen, Handbook of
Marine Craft Hydrodynamics and Motion Control, 2011, Sec. 2.2.1; thesis reference [26]),
psi_m the heading at mid-step, phi/theta the INS roll/pitch propagated with the gyro between
ATTITUDE messages. The plant's INS falls silent with the GNSS, and holding roll/pitch
through a 10 s outage of a rolling boat (1 deg) costs g x 1 deg x t^2 / 2 = 8 m, while
integrating a MEMS gyro with its turn-on bias (0.003 rad/s) costs g b t^3 / 6 = 5 m; so two
2-state side filters [angle, Euler-rate bias] (roll, pitch) estimate the roll/pitch gyro
biases from the 10 Hz INS samples (bias known to ~1e-4 rad/s after 10 s) and smooth the
0.1 deg INS noise. They are decoupled from the main filter (no tilt-to-velocity Jacobian, so
the main filter stays linear); while the INS is silent the growth of their angle variance,
times g^2, is added to the process noise of the bias (pitch -> b_x, roll -> b_y), so that the
position uncertainty of a dead-reckoning stretch includes the attitude drift.
The side filters have their own process noise, the sensor's (the white noise of the MEMS gyro
of ``plant.sensors``, a nearly constant bias): the tilt left after t seconds of an outage is
dominated by the error of the Euler-rate bias, and g times it integrated twice, g db t^3 / 6,
is the largest dead-reckoning error (a roll-rate bias known only to 2e-4 rad/s costs 10 m
after 30 s). The heading chain's noise is larger: it also covers the error of holding a
sample's rate over the step while the yaw rate changes in a turn (r_dot dt / 2, 1e-3 rad/s at
0.1 rad/s^2), where roll and pitch of the boat change slowly.

Per axis the chain is p' = v, v' = a - b, b' = w_b; heading psi' = psi_dot_m - b_g, b_g' = w_g.
For the bias expressed in NED F, B and Q are constant for a fixed dt;
they are built once per dt with the discrete white-noise model for the accelerometer and gyro
white noise held over a sample, and the discretized continuous white-noise model for the bias
random walks integrated into velocity/position and heading (Bar-Shalom et al. 2001, 6.2-6.3;
:func:`q_discrete_white_noise`, :func:`q_continuous_white_noise`, filterpy's
``Q_discrete_white_noise`` / ``Q_continuous_white_noise`` term for term). The heading-frame
bias is the NED bias seen through T = blockdiag(I4, R2(psi_m), I2), so each step uses F_k =
T^-1 F T and Q_k = T^-1 Q T^-T (a rotation of the two bias columns/rows; B is unchanged). The
filter stays a linear (time-varying) Kalman filter: the rotation uses the filter's own heading
like the input does, no Jacobian of the heading is taken (the heading error's effect on a_NE,
0.2 deg x 0.3 m/s^2 in a turn ~ 1e-3 m/s^2, is covered by the accelerometer white noise).

Update with GNSS position, velocity and (when present) dual-antenna heading: z = H x + v,
H selects [N, E, v_N, v_E(, psi)]. The heading innovation is wrapped to (-pi, pi] by passing
z_psi = x_psi + wrap(z_psi - x_psi), and the state heading is wrapped after the update.
Covariance update in Joseph form P = (I-KH) P (I-KH)^T + K R K^T, as filterpy's
``KalmanFilter.update`` does.

Why numba kernels next to filterpy
----------------------------------
filterpy is the project's estimator library and the oracle: ``tests/autopilot/test_kalman.py``
runs a seeded sequence of predicts and updates through ``filterpy.kalman.KalmanFilter`` and
through these kernels and requires x and P to agree to 1e-10. filterpy's general matrix code
alone would take more than the whole 50 Hz autopilot step may; ``benchmarks/bench_estimator.py``
measures both.

The kernels are written as plain loops on preallocated buffers (no numpy temporaries, the
zeros of the sparse F and of the selection matrix H skipped); they compute the same
equations as filterpy's predict/update, in place. x, P, the attitude side filters and the
derived outputs live in one state buffer (layout ``B_*``) so that a call unboxes few arrays.
The model matrices F, Q, B are built once per dt. The running autopilot does not import
filterpy (its package imports scipy.stats, which no start-up should pay); the tests hold the
kernels and the Q builders to filterpy's.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from autopilot.angles import ssa_jit

NX = 8
"""Number of states."""
IX_N, IX_E, IX_VN, IX_VE, IX_BX, IX_BY, IX_PSI, IX_BG = range(NX)
"""State indices: position N/E [m], velocity N/E [m/s], heading-frame accelerometer bias
x/y [m/s^2], heading [rad], heading-rate (gyro) bias [rad/s]."""
NU = 3
"""Number of control inputs: a_N, a_E [m/s^2] and the measured heading rate [rad/s]."""

# Layout of the derived-output vector written by `derive`.
D_N, D_E, D_VN, D_VE, D_SOG, D_CHI, D_PSI, D_R, D_U, D_V = range(10)
D_POS_SIGMA, D_VEL_SIGMA, D_CHI_SIGMA, D_PSI_SIGMA = range(10, 14)
ND = 14
"""Length of the derived-output vector."""

ATT_FROM_GRAVITY = 0
"""Attitude mode: roll/pitch from the accelerometer's gravity direction (no INS sample yet)."""
ATT_PROPAGATE = 1
"""Attitude mode: roll/pitch advanced with the bias-corrected gyro, corrected by INS samples."""
ATT_PROPAGATE_STALE = 2
"""Attitude mode: as ATT_PROPAGATE while the INS is silent: the growth of the roll/pitch
variance is added to the process noise of the heading-frame accelerometer bias (g^2 dP)."""
GRAVITY_MPS2 = 9.81
"""Gravity g [m/s^2], for the tilt error -> specific-force error g * d_angle."""

# Layout of the attitude vector `att` (roll/pitch side filter and the measured heading rate).
A_PHI, A_THETA, A_PSI_DOT, A_B_PHI, A_B_THETA = range(5)
A_P_PHI = 5  # (3) roll covariance [P_phi_phi, P_phi_b, P_b_b]
A_P_THETA = 8  # (3) pitch covariance, same order
NA = 11
"""Length of the attitude vector."""

# One state buffer holds x, P, att and d, so that a kernel call unboxes one array instead of
# four (numba's call overhead grows with every array argument); `state_views` gives the views.
B_X = 0
B_P = B_X + NX
B_ATT = B_P + NX * NX
B_D = B_ATT + NA
NB = B_D + ND
"""Length of the state buffer: x (8), P (8x8, row-major), att (NA), d (ND)."""
NW = 512
"""Length of the scratch buffer of :func:`imu_predict` / :func:`gnss_update`."""

STATUS_OK = 0
STATUS_ACCEL_NOT_FINITE = 1
STATUS_GYRO_NOT_FINITE = 2
STATUS_VEL_NOT_FINITE = 3


def q_discrete_white_noise(dim: int, dt: float, var: float) -> NDArray[np.float64]:
    """Q of the discrete constant white-noise model: a noise held constant over each step.

    Bar-Shalom et al. (2001), 6.3.3; the same expressions, in the same order, as filterpy's
    ``Q_discrete_white_noise(dim, dt, var)``, so the result is bit for bit filterpy's.

    Parameters
    ----------
    dim : int
        2 ([position, velocity], noise on the acceleration) or 3 (with acceleration).
    dt : float
        Step [s], > 0.
    var : float
        Variance of the noise per step [(unit/s^2)^2 for dim 2].

    Returns
    -------
    ndarray, shape (dim, dim)
    """
    if dim == 2:
        Q = [[0.25 * dt**4, 0.5 * dt**3], [0.5 * dt**3, dt**2]]
    elif dim == 3:
        Q = [
            [0.25 * dt**4, 0.5 * dt**3, 0.5 * dt**2],
            [0.5 * dt**3, dt**2, dt],
            [0.5 * dt**2, dt, 1],
        ]
    else:
        raise ValueError(f"q_discrete_white_noise: expected dim 2 or 3, got {dim!r}")
    return np.array(Q, dtype=float) * var


def q_continuous_white_noise(dim: int, dt: float, spectral_density: float) -> NDArray[np.float64]:
    """Q of the discretized continuous white-noise model: white noise on the last derivative.

    Bar-Shalom et al. (2001), 6.2.2; the same expressions, in the same order, as filterpy's
    ``Q_continuous_white_noise(dim, dt, spectral_density)``, so the result is bit for bit
    filterpy's.

    Parameters
    ----------
    dim : int
        2 or 3 states in the chain (e.g. [heading, bias] or [position, velocity, bias]).
    dt : float
        Step [s], > 0.
    spectral_density : float
        Power spectral density of the noise (the square of a random walk [unit/sqrt(s)]).

    Returns
    -------
    ndarray, shape (dim, dim)
    """
    if dim == 2:
        Q = [[(dt**3) / 3.0, (dt**2) / 2.0], [(dt**2) / 2.0, dt]]
    elif dim == 3:
        Q = [
            [(dt**5) / 20.0, (dt**4) / 8.0, (dt**3) / 6.0],
            [(dt**4) / 8.0, (dt**3) / 3.0, (dt**2) / 2.0],
            [(dt**3) / 6.0, (dt**2) / 2.0, dt],
        ]
    else:
        raise ValueError(f"q_continuous_white_noise: expected dim 2 or 3, got {dim!r}")
    return np.array(Q, dtype=float) * spectral_density


def build_process_model(
    dt_s: float,
    *,
    accel_noise_mps2: float,
    accel_bias_rw_mps2_sqrts: float,
    gyro_noise_radps: float,
    gyro_bias_rw_radps_sqrts: float,
    attitude_gyro_noise_radps: float,
    attitude_gyro_bias_rw_radps_sqrts: float,
) -> NDArray[np.float64]:
    """F, Q and B of one prediction step (bias in NED), and Q of the roll/pitch side filters.

    Parameters
    ----------
    dt_s : float
        Step length [s], > 0.
    accel_noise_mps2 : float
        1-sigma white horizontal acceleration error per IMU sample [m/s^2] (held over dt).
    accel_bias_rw_mps2_sqrts : float
        Accelerometer-bias random walk [m/s^2/sqrt(s)] (spectral density sqrt).
    gyro_noise_radps : float
        1-sigma white heading-rate error per IMU sample [rad/s] (held over dt).
    gyro_bias_rw_radps_sqrts : float
        Gyro-bias random walk [rad/s/sqrt(s)].
    attitude_gyro_noise_radps, attitude_gyro_bias_rw_radps_sqrts : float
        The same two for the roll and pitch side filters [angle, Euler-rate bias].

    Returns
    -------
    ndarray, shape (4, 8, 8)
        ``[F, Q, B_padded, Q_att_padded]``: transition F, process noise Q, the control matrix
        B in the first 3 columns of the third slice, and the 2x2 process noise of each
        [angle, bias] side filter in the top-left of the fourth (the rest zero).
    """
    dt = float(dt_s)
    F = np.eye(NX)
    Q = np.zeros((NX, NX))
    B = np.zeros((NX, NX))
    # Signs of the bias in the chain: v' = a - b, psi' = psi_dot_m - b_g.
    s3 = np.diag([1.0, 1.0, -1.0])
    s2 = np.diag([1.0, -1.0])
    q_accel = np.zeros((3, 3))
    q_accel[:2, :2] = q_discrete_white_noise(2, dt, accel_noise_mps2**2)
    q_axis = q_accel + s3 @ q_continuous_white_noise(3, dt, accel_bias_rw_mps2_sqrts**2) @ s3
    for axis in range(2):
        ip, iv, ib = IX_N + axis, IX_VN + axis, IX_BX + axis
        idx = (ip, iv, ib)
        F[ip, iv] = dt
        F[ip, ib] = -0.5 * dt * dt
        F[iv, ib] = -dt
        for r in range(3):
            for c in range(3):
                Q[idx[r], idx[c]] = q_axis[r, c]
        B[ip, axis] = 0.5 * dt * dt
        B[iv, axis] = dt
    F[IX_PSI, IX_BG] = -dt
    B[IX_PSI, 2] = dt
    q_head = s2 @ q_continuous_white_noise(2, dt, gyro_bias_rw_radps_sqrts**2) @ s2
    q_head[0, 0] += (dt * gyro_noise_radps) ** 2
    hidx = (IX_PSI, IX_BG)
    for r in range(2):
        for c in range(2):
            Q[hidx[r], hidx[c]] = q_head[r, c]
    # angle' = rate - b, b' = w: the chain of [psi, b_g] with the attitude's own noise
    Q_att = np.zeros((NX, NX))
    Q_att[:2, :2] = s2 @ q_continuous_white_noise(2, dt, attitude_gyro_bias_rw_radps_sqrts**2) @ s2
    Q_att[0, 0] += (dt * attitude_gyro_noise_radps) ** 2
    return np.stack([F, Q, B, Q_att])


def build_measurement_models(
    pos_sigma_m: float, vel_sigma_mps: float, heading_sigma_rad: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """H and R of the two GNSS update variants, built once.

    Parameters
    ----------
    pos_sigma_m, vel_sigma_mps, heading_sigma_rad : float
        1-sigma GNSS horizontal position [m] (per axis), velocity [m/s] (per axis) and
        dual-antenna heading [rad] noise, Table 4.1.

    Returns
    -------
    H_full, R_full : ndarray, shapes (5, 8), (5, 5)
        z = [N, E, v_N, v_E, psi].
    H_pv, R_pv : ndarray, shapes (4, 8), (4, 4)
        z = [N, E, v_N, v_E] (no heading solution).
    """
    rows = (IX_N, IX_E, IX_VN, IX_VE, IX_PSI)
    var = (pos_sigma_m**2, pos_sigma_m**2, vel_sigma_mps**2, vel_sigma_mps**2, heading_sigma_rad**2)
    H_full = np.zeros((5, NX))
    for i, j in enumerate(rows):
        H_full[i, j] = 1.0
    R_full = np.diag(var)
    return H_full, R_full, H_full[:4].copy(), R_full[:4, :4].copy()


@njit(cache=True)
def kf_predict(
    x: NDArray[np.float64],
    P: NDArray[np.float64],
    F: NDArray[np.float64],
    B: NDArray[np.float64],
    u: NDArray[np.float64],
    Q: NDArray[np.float64],
    work: NDArray[np.float64],
) -> None:
    """Kalman predict in place: x = F x + B u, P = F P F^T + Q (filterpy ``predict``).

    ``x`` (n,), ``P`` (n, n), ``F`` (n, n), ``B`` (n, >= m) of which the first m = len(u)
    columns are used, ``u`` (m,), ``Q`` (n, n), ``work`` (n, n + 1) scratch.
    """
    n = x.shape[0]
    m = u.shape[0]
    for i in range(n):
        s = 0.0
        for k in range(n):
            s += F[i, k] * x[k]
        for k in range(m):
            s += B[i, k] * u[k]
        work[i, n] = s
    for i in range(n):
        x[i] = work[i, n]
    # work = F P; F is sparse (at most 4 entries a row), so skip its zeros in the outer loop
    for i in range(n):
        for j in range(n):
            work[i, j] = 0.0
        for k in range(n):
            f = F[i, k]
            if f != 0.0:
                for j in range(n):
                    work[i, j] += f * P[k, j]
    # P = work F^T + Q
    for i in range(n):
        for j in range(n):
            P[i, j] = Q[i, j]
    for j in range(n):
        for k in range(n):
            f = F[j, k]
            if f != 0.0:
                for i in range(n):
                    P[i, j] += work[i, k] * f


@njit(cache=True)
def kf_update(
    x: NDArray[np.float64],
    P: NDArray[np.float64],
    z: NDArray[np.float64],
    H: NDArray[np.float64],
    R: NDArray[np.float64],
    work: NDArray[np.float64],
) -> None:
    """Kalman update in place, Joseph form, the equations of filterpy ``update``.

    y = z - H x, S = H P H^T + R, K = P H^T S^-1, x = x + K y,
    P = (I - K H) P (I - K H)^T + K R K^T.
    ``x`` (n,), ``P`` (n, n), ``z`` (m,), ``H`` (m, n), ``R`` (m, m) symmetric positive
    definite, ``work`` 1-D scratch of at least n^2 + 5 n m + 2 m^2 + m elements.

    Written out in loops without allocation (numpy-style code allocates a dozen temporaries,
    which cost more than the arithmetic at this size). The Joseph product is evaluated as
    M = (I - K H) P = P - K (H P), then M (I - K H)^T + K R K^T = M + (K R - M H^T) K^T, and
    the zeros of H (a selection matrix here) are skipped; algebraically the same as filterpy.
    """
    n = x.shape[0]
    m = z.shape[0]
    o = 0
    y = work[o : o + m]
    o += m
    HP = work[o : o + m * n].reshape((m, n))
    o += m * n
    PHT = work[o : o + n * m].reshape((n, m))
    o += n * m
    S = work[o : o + m * m].reshape((m, m))
    o += m * m
    Si = work[o : o + m * m].reshape((m, m))
    o += m * m
    K = work[o : o + n * m].reshape((n, m))
    o += n * m
    G = work[o : o + n * m].reshape((n, m))
    o += n * m
    MHT = work[o : o + n * m].reshape((n, m))
    o += n * m
    M = work[o : o + n * n].reshape((n, n))
    _innovation(y, z, H, x)
    _hp_and_pht(HP, PHT, H, P)
    _innovation_covariance(S, H, PHT, R)
    _spd_inverse(S, Si)
    _gain_and_state(K, x, PHT, Si, y)
    _joseph_covariance(P, M, MHT, G, K, H, HP, R)


@njit(cache=True)
def _innovation(y: NDArray[np.float64], z, H, x) -> None:
    """y = z - H x (:func:`kf_update`)."""
    m = z.shape[0]
    n = x.shape[0]
    for i in range(m):
        s = z[i]
        for k in range(n):
            s -= H[i, k] * x[k]
        y[i] = s


@njit(cache=True)
def _hp_and_pht(HP: NDArray[np.float64], PHT: NDArray[np.float64], H, P) -> None:
    """H P and P H^T, the zeros of H skipped (:func:`kf_update`)."""
    m, n = H.shape
    for i in range(m):
        for j in range(n):
            HP[i, j] = 0.0
            PHT[j, i] = 0.0
        for k in range(n):
            h = H[i, k]
            if h != 0.0:
                for j in range(n):
                    HP[i, j] += h * P[k, j]
                    PHT[j, i] += P[j, k] * h


@njit(cache=True)
def _innovation_covariance(S: NDArray[np.float64], H, PHT, R) -> None:
    """S = H P H^T + R from P H^T (:func:`kf_update`)."""
    m, n = H.shape
    for i in range(m):
        for j in range(m):
            S[i, j] = R[i, j]
        for k in range(n):
            h = H[i, k]
            if h != 0.0:
                for j in range(m):
                    S[i, j] += h * PHT[k, j]


@njit(cache=True)
def _spd_inverse(S: NDArray[np.float64], Si: NDArray[np.float64]) -> None:
    """Si = S^-1 by Gauss-Jordan elimination, S overwritten (S is symmetric positive
    definite: no pivoting needed)."""
    m = S.shape[0]
    for i in range(m):
        for j in range(m):
            Si[i, j] = 1.0 if i == j else 0.0
    for c in range(m):
        piv = 1.0 / S[c, c]
        for j in range(m):
            S[c, j] *= piv
            Si[c, j] *= piv
        for r in range(m):
            if r != c:
                f = S[r, c]
                if f != 0.0:
                    for j in range(m):
                        S[r, j] -= f * S[c, j]
                        Si[r, j] -= f * Si[c, j]


@njit(cache=True)
def _gain_and_state(K: NDArray[np.float64], x: NDArray[np.float64], PHT, Si, y) -> None:
    """K = P H^T S^-1, x = x + K y (:func:`kf_update`)."""
    n, m = K.shape
    for i in range(n):
        s = 0.0
        for j in range(m):
            kij = 0.0
            for k in range(m):
                kij += PHT[i, k] * Si[k, j]
            K[i, j] = kij
            s += kij * y[j]
        x[i] += s


@njit(cache=True)
def _joseph_covariance(
    P: NDArray[np.float64],
    M: NDArray[np.float64],
    MHT: NDArray[np.float64],
    G: NDArray[np.float64],
    K,
    H,
    HP,
    R,
) -> None:
    """P = (I - K H) P (I - K H)^T + K R K^T as M = P - K (H P), G = K R - M H^T,
    P = M + G K^T (:func:`kf_update`); M, MHT, G scratch."""
    n, m = K.shape
    # M = P - K (H P)
    for i in range(n):
        for j in range(n):
            s = P[i, j]
            for k in range(m):
                s -= K[i, k] * HP[k, j]
            M[i, j] = s
    # G = K R - M H^T
    for i in range(n):
        for j in range(m):
            MHT[i, j] = 0.0
    for j in range(m):
        for k in range(n):
            h = H[j, k]
            if h != 0.0:
                for i in range(n):
                    MHT[i, j] += M[i, k] * h
    for i in range(n):
        for j in range(m):
            s = -MHT[i, j]
            for k in range(m):
                s += K[i, k] * R[k, j]
            G[i, j] = s
    # P = M + G K^T
    for i in range(n):
        for j in range(n):
            s = M[i, j]
            for k in range(m):
                s += G[i, k] * K[j, k]
            P[i, j] = s


@njit(cache=True)
def rotate_bias_block(M: NDArray[np.float64], c: float, s: float) -> None:
    """M <- T^-1 M T^-T style change of the bias coordinates, in place.

    Right-multiplies the bias columns by R2 = [[c, -s], [s, c]] and left-multiplies the bias
    rows by R2^T. For F this is T^-1 F T and for Q it is T^-1 Q T^-T with
    T = blockdiag(I4, R2, I2) (R2 orthonormal, so T^-T = T).
    """
    n = M.shape[0]
    for i in range(n):
        m0 = M[i, IX_BX]
        m1 = M[i, IX_BY]
        M[i, IX_BX] = m0 * c + m1 * s
        M[i, IX_BY] = -m0 * s + m1 * c
    for j in range(n):
        m0 = M[IX_BX, j]
        m1 = M[IX_BY, j]
        M[IX_BX, j] = c * m0 + s * m1
        M[IX_BY, j] = -s * m0 + c * m1


@njit(cache=True)
def imu_input(
    x: NDArray[np.float64],
    accel_b: NDArray[np.float64],
    gyro_b: NDArray[np.float64],
    roll: float,
    pitch: float,
    dt: float,
    u: NDArray[np.float64],
) -> float:
    """Control input u = [a_N, a_E, psi_dot_m] from one IMU sample; returns psi_m [rad].

    ``accel_b`` specific force [m/s^2] body FRD, ``gyro_b`` (p, q, r) [rad/s], ``roll``,
    ``pitch`` [rad], ``dt`` [s] the step the input is held over.
    """
    sphi = math.sin(roll)
    cphi = math.cos(roll)
    sth = math.sin(pitch)
    cth = math.cos(pitch)
    # Euler-rate transform T_Theta, row of psi_dot (Fossen 2011, Sec. 2.2.1)
    psi_dot = (sphi * gyro_b[1] + cphi * gyro_b[2]) / cth
    psi_m = x[IX_PSI] + 0.5 * dt * (psi_dot - x[IX_BG])
    spsi = math.sin(psi_m)
    cpsi = math.cos(psi_m)
    f0 = accel_b[0]
    f1 = accel_b[1]
    f2 = accel_b[2]
    # First two rows of R_zyx(phi, theta, psi) (Fossen 2011, Sec. 2.2.1); g_n is vertical.
    u[0] = (
        cpsi * cth * f0
        + (-spsi * cphi + cpsi * sth * sphi) * f1
        + (spsi * sphi + cpsi * cphi * sth) * f2
    )
    u[1] = (
        spsi * cth * f0
        + (cpsi * cphi + sphi * sth * spsi) * f1
        + (-cpsi * sphi + sth * spsi * cphi) * f2
    )
    u[2] = psi_dot
    return psi_m


@njit(cache=True)
def imu_transition(
    model: NDArray[np.float64], psi_m: float, Fk: NDArray[np.float64], Qk: NDArray[np.float64]
) -> None:
    """F_k = T^-1 F T and Q_k = T^-1 Q T^-T for the heading-frame bias at heading psi_m."""
    c = math.cos(psi_m)
    s = math.sin(psi_m)
    Fk[:, :] = model[0]
    Qk[:, :] = model[1]
    rotate_bias_block(Fk, c, s)
    rotate_bias_block(Qk, c, s)


@njit(cache=True)
def derive(
    x: NDArray[np.float64],
    P: NDArray[np.float64],
    psi_dot_m: float,
    min_speed_for_course_mps: float,
    d: NDArray[np.float64],
) -> None:
    """Fill the derived-output vector ``d`` (layout ``D_*``) from x and P.

    Speed over ground, course chi = atan2(v_E, v_N) (the heading below
    ``min_speed_for_course_mps``), yaw rate psi_dot_m - b_g, surge/sway over ground in the
    level heading frame, and 1-sigma values: position and velocity as the square root of the
    largest eigenvalue of their 2x2 blocks (semi-major axis of the 1-sigma ellipse), course
    linearized from the velocity covariance, heading from P.
    """
    vn = x[IX_VN]
    ve = x[IX_VE]
    psi = ssa_jit(x[IX_PSI])
    d[D_N] = x[IX_N]
    d[D_E] = x[IX_E]
    d[D_VN] = vn
    d[D_VE] = ve
    sog = math.hypot(vn, ve)
    d[D_SOG] = sog
    d[D_PSI] = psi
    d[D_R] = psi_dot_m - x[IX_BG]
    c = math.cos(psi)
    s = math.sin(psi)
    d[D_U] = c * vn + s * ve
    d[D_V] = -s * vn + c * ve
    a = P[IX_N, IX_N]
    b = P[IX_N, IX_E]
    e = P[IX_E, IX_E]
    d[D_POS_SIGMA] = math.sqrt(0.5 * (a + e) + math.sqrt(0.25 * (a - e) ** 2 + b * b))
    a = P[IX_VN, IX_VN]
    b = P[IX_VN, IX_VE]
    e = P[IX_VE, IX_VE]
    d[D_VEL_SIGMA] = math.sqrt(0.5 * (a + e) + math.sqrt(0.25 * (a - e) ** 2 + b * b))
    psi_sigma = math.sqrt(P[IX_PSI, IX_PSI])
    d[D_PSI_SIGMA] = psi_sigma
    if sog >= min_speed_for_course_mps and sog > 0.0:
        d[D_CHI] = ssa_jit(math.atan2(ve, vn))
        # d chi / d(v_N, v_E) = (-v_E, v_N) / V^2
        gn = -ve / (sog * sog)
        ge = vn / (sog * sog)
        var = gn * gn * a + 2.0 * gn * ge * b + ge * ge * e
        d[D_CHI_SIGMA] = math.sqrt(max(var, 0.0))
    else:
        d[D_CHI] = psi
        d[D_CHI_SIGMA] = psi_sigma


def new_state_buffer() -> NDArray[np.float64]:
    """A zeroed state buffer (layout ``B_*``) for :func:`imu_predict` / :func:`gnss_update`."""
    return np.zeros(NB)


def state_views(
    buf: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Views (x (8,), P (8, 8), att (NA,), d (ND,)) into a state buffer; writes go through."""
    return (
        buf[B_X : B_X + NX],
        buf[B_P : B_P + NX * NX].reshape(NX, NX),
        buf[B_ATT : B_ATT + NA],
        buf[B_D : B_D + ND],
    )


@njit(cache=True)
def position_trusted(d: NDArray[np.float64], pos_sigma_max_m: float) -> bool:
    """True when the derived values ``d`` (ND,) give a 1-sigma position uncertainty within
    ``pos_sigma_max_m`` [m]: the filter's trust in its position (FS_EKF_ACTION)."""
    return d[D_POS_SIGMA] <= pos_sigma_max_m


@njit(cache=True)
def _propagate_attitude(
    att: NDArray[np.float64],
    model: NDArray[np.float64],
    gyro_b: NDArray[np.float64],
    dt: float,
    stale: bool,
) -> tuple[float, float]:
    """Roll and pitch advanced over ``dt`` [s] with the bias-corrected gyro, with their
    side-filter covariance (:func:`imu_predict`, ``ATT_PROPAGATE``); the growth of the two
    angle variances [rad^2] when ``stale`` (``ATT_PROPAGATE_STALE``), else (0, 0)."""
    growth_phi = 0.0
    growth_theta = 0.0
    phi = att[A_PHI]
    th = att[A_THETA]
    sphi = math.sin(phi)
    cphi = math.cos(phi)
    tth = math.tan(th)
    # Euler-angle kinematics T_Theta, roll and pitch rows (Fossen 2011, Sec. 2.2.1)
    phi_dot = gyro_b[0] + sphi * tth * gyro_b[1] + cphi * tth * gyro_b[2] - att[A_B_PHI]
    th_dot = cphi * gyro_b[1] - sphi * gyro_b[2] - att[A_B_THETA]
    att[A_PHI] = phi + dt * phi_dot
    att[A_THETA] = th + dt * th_dot
    # angle' = rate - b, b' = w: the chain of [psi, b_g], its Q in the model's 4th slice
    q00 = model[3, 0, 0]
    q01 = model[3, 0, 1]
    q11 = model[3, 1, 1]
    p_phi_before = att[A_P_PHI]
    p_theta_before = att[A_P_THETA]
    for i in (A_P_PHI, A_P_THETA):
        p00 = att[i]
        p01 = att[i + 1]
        p11 = att[i + 2]
        att[i] = p00 - 2.0 * dt * p01 + dt * dt * p11 + q00
        att[i + 1] = p01 - dt * p11 + q01
        att[i + 2] = p11 + q11
    if stale:
        growth_phi = max(att[A_P_PHI] - p_phi_before, 0.0)
        growth_theta = max(att[A_P_THETA] - p_theta_before, 0.0)
    return growth_phi, growth_theta


@njit(cache=True)
def _attitude_from_gravity(att: NDArray[np.float64], accel_b: NDArray[np.float64]) -> None:
    """Roll and pitch from the accelerometer's gravity direction (``ATT_FROM_GRAVITY``)."""
    # At rest f_b = -R^T g_n = g (sin(theta), -sin(phi) cos(theta), -cos(phi) cos(theta)).
    f0 = accel_b[0]
    f1 = accel_b[1]
    f2 = accel_b[2]
    att[A_PHI] = math.atan2(-f1, -f2)
    att[A_THETA] = math.atan2(f0, math.sqrt(f1 * f1 + f2 * f2))


@njit(cache=True)
def imu_predict(
    buf: NDArray[np.float64],
    work: NDArray[np.float64],
    model: NDArray[np.float64],
    accel_b: NDArray[np.float64],
    gyro_b: NDArray[np.float64],
    dt: float,
    attitude_mode: int,
    min_speed_for_course_mps: float,
) -> int:
    """One IMU prediction step over ``dt`` [s], in place; returns a ``STATUS_*`` code.

    ``buf`` is the state buffer (x, P, att, d; see :func:`state_views`), ``work`` (NW,)
    scratch, ``model`` :func:`build_process_model` for this dt, ``accel_b`` the specific force
    [m/s^2] and ``gyro_b`` the rate [rad/s], body FRD. Roll and pitch (att) are first advanced
    over dt with the bias-corrected gyro (Euler-angle kinematics, with their side-filter
    covariance) in ``ATT_PROPAGATE`` mode (and in ``ATT_PROPAGATE_STALE`` mode, which also
    adds g^2 times the growth of the angle variances to the bias process noise), or replaced
    by the accelerometer's gravity direction in ``ATT_FROM_GRAVITY`` mode; att[A_PSI_DOT]
    receives the measured heading rate [rad/s]. d receives the derived outputs. Nothing is
    changed when an input is not finite.
    """
    for i in range(3):
        if not math.isfinite(accel_b[i]):
            return STATUS_ACCEL_NOT_FINITE
        if not math.isfinite(gyro_b[i]):
            return STATUS_GYRO_NOT_FINITE
    x = buf[B_X : B_X + NX]
    P = buf[B_P : B_P + NX * NX].reshape((NX, NX))
    att = buf[B_ATT : B_ATT + NA]
    d = buf[B_D : B_D + ND]
    growth_phi = 0.0
    growth_theta = 0.0
    if attitude_mode != ATT_FROM_GRAVITY:
        growth_phi, growth_theta = _propagate_attitude(
            att, model, gyro_b, dt, attitude_mode == ATT_PROPAGATE_STALE
        )
    else:
        _attitude_from_gravity(att, accel_b)
    Fk = work[0 : NX * NX].reshape((NX, NX))
    Qk = work[NX * NX : 2 * NX * NX].reshape((NX, NX))
    u = work[2 * NX * NX : 2 * NX * NX + NU]
    tmp = work[2 * NX * NX + NU : 2 * NX * NX + NU + NX * (NX + 1)].reshape((NX, NX + 1))
    psi_m = imu_input(x, accel_b, gyro_b, att[A_PHI], att[A_THETA], dt, u)
    att[A_PSI_DOT] = u[2]
    imu_transition(model, psi_m, Fk, Qk)
    # tilt error -> specific-force error g * d_angle: pitch on x (forward), roll on y
    Qk[IX_BX, IX_BX] += GRAVITY_MPS2 * GRAVITY_MPS2 * growth_theta
    Qk[IX_BY, IX_BY] += GRAVITY_MPS2 * GRAVITY_MPS2 * growth_phi
    kf_predict(x, P, Fk, model[2], u, Qk, tmp)
    x[IX_PSI] = ssa_jit(x[IX_PSI])
    derive(x, P, u[2], min_speed_for_course_mps, d)
    return STATUS_OK


@njit(cache=True)
def gnss_update(
    buf: NDArray[np.float64],
    work: NDArray[np.float64],
    H: NDArray[np.float64],
    R: NDArray[np.float64],
    north_m: float,
    east_m: float,
    vel_n_mps: float,
    vel_e_mps: float,
    heading_rad: float,
    min_speed_for_course_mps: float,
) -> None:
    """GNSS update in place with z = [N, E, v_N, v_E(, psi)] and the matching H, R.

    ``buf`` state buffer, ``work`` (NW,) scratch; H (4 or 5, 8), R. With 5 rows the heading
    [rad] is used and replaced by x_psi + wrap(z_psi - x_psi), so that the innovation lies in
    (-pi, pi]; the state heading is wrapped afterwards. d receives the derived outputs.
    """
    x = buf[B_X : B_X + NX]
    P = buf[B_P : B_P + NX * NX].reshape((NX, NX))
    att = buf[B_ATT : B_ATT + NA]
    d = buf[B_D : B_D + ND]
    m = H.shape[0]
    z = work[0:m]
    z[0] = north_m
    z[1] = east_m
    z[2] = vel_n_mps
    z[3] = vel_e_mps
    if m > 4:
        z[4] = x[IX_PSI] + ssa_jit(heading_rad - x[IX_PSI])
    kf_update(x, P, z, H, R, work[m:])
    x[IX_PSI] = ssa_jit(x[IX_PSI])
    derive(x, P, att[A_PSI_DOT], min_speed_for_course_mps, d)


@njit(cache=True)
def attitude_update(
    att: NDArray[np.float64], roll_rad: float, pitch_rad: float, var_rad2: float
) -> None:
    """Correct the roll/pitch side filters with one INS sample, in place.

    Scalar Kalman update of [angle, Euler-rate bias] per axis with H = [1, 0] and
    R = ``var_rad2`` [rad^2] (Table 4.1: (0.1 deg)^2).
    """
    for ia, ib, ip, z in (
        (A_PHI, A_B_PHI, A_P_PHI, roll_rad),
        (A_THETA, A_B_THETA, A_P_THETA, pitch_rad),
    ):
        p00 = att[ip]
        p01 = att[ip + 1]
        p11 = att[ip + 2]
        s = p00 + var_rad2
        k0 = p00 / s
        k1 = p01 / s
        y = z - att[ia]
        att[ia] += k0 * y
        att[ib] += k1 * y
        att[ip] = (1.0 - k0) * p00
        att[ip + 1] = (1.0 - k0) * p01
        att[ip + 2] = p11 - k1 * p01
