"""Cost of the navigation estimator: filterpy's KalmanFilter vs the numba kernels.

Prints microseconds per predict, per update and per estimator step (an IMU predict every
step, a GNSS update and an INS attitude sample every fifth: 50 Hz / 10 Hz) for both, and the
cost of reading the estimate. Run:

    /work/main/.venv/bin/python benchmarks/bench_estimator.py
"""

from __future__ import annotations

import math
import time

import numpy as np
from filterpy.kalman import KalmanFilter

from autopilot.navigation import kalman as kf
from autopilot.navigation.estimator import NavigationFilter
from autopilot.navigation.measurements import AttitudeSample, GnssSample, ImuSample

N = 20000
DT = 0.02


def _us(fn, n: int = N) -> float:
    fn()  # warm (numba compile / cache load)
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def _samples(n: int, rng: np.random.Generator):
    imu, gnss, att = [], [], []
    for k in range(n):
        t = round((k + 1) * DT, 6)
        f = np.array([0.1, 0.0, -9.81]) + 0.01 * rng.standard_normal(3)
        w = np.array([0.0, 0.0, 0.05]) + 0.001 * rng.standard_normal(3)
        imu.append(ImuSample(t, f, w))
        if k % 5 == 4:
            psi = 0.05 * t
            v = np.array([math.cos(psi), math.sin(psi), 0.0])
            gnss.append(GnssSample(t, t * v[0], t * v[1], 0.0, v, psi))
            att.append(AttitudeSample(t, 0.0, 0.0))
        else:
            gnss.append(None)
            att.append(None)
    return imu, gnss, att


def main() -> None:
    rng = np.random.default_rng(0)
    model = kf.build_process_model(
        DT,
        accel_noise_mps2=0.05,
        accel_bias_rw_mps2_sqrts=0.002,
        gyro_noise_radps=0.003,
        gyro_bias_rw_radps_sqrts=1e-4,
        attitude_gyro_noise_radps=3.5e-4,
        attitude_gyro_bias_rw_radps_sqrts=3e-6,
    )
    H5, R5, _, _ = kf.build_measurement_models(0.02, 0.03, math.radians(0.2))
    F, Q, B = model[0], model[1], model[2][:, :3]

    ref = KalmanFilter(dim_x=8, dim_z=5, dim_u=3)
    ref.F, ref.Q, ref.B, ref.H, ref.R = F, Q, B, H5, R5
    ref.P = np.eye(8) * 1e-3
    u = np.array([[0.1], [0.0], [0.05]])
    z = np.array([[0.0], [0.0], [1.0], [0.0], [0.0]])

    def fp_predict():
        ref.predict(u=u)

    def fp_update():
        ref.predict(u=u)  # keep P from collapsing; subtracted below
        ref.update(z)

    fp_pred = _us(fp_predict)
    fp_upd = _us(fp_update, N // 4) - fp_pred

    buf, work = kf.new_state_buffer(), np.zeros(kf.NW)
    _x, P, _att, _d = kf.state_views(buf)
    P[:] = np.eye(8) * 1e-3
    f = np.array([0.1, 0.0, -9.81])
    w = np.array([0.0, 0.0, 0.05])

    def k_predict():
        kf.imu_predict(buf, work, model, f, w, DT, kf.ATT_PROPAGATE, 0.2)

    def k_update():
        kf.gnss_update(buf, work, H5, R5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.2)

    k_pred = _us(k_predict)
    k_upd = _us(k_update)

    imu, gnss, atts = _samples(N + 10, rng)
    nav = NavigationFilter()
    nav.handle_gnss(GnssSample(0.0, 0.0, 0.0, 0.0, np.array([1.0, 0.0, 0.0]), 0.0))
    for i in range(10):  # warm
        nav.handle_imu(imu[i])
    t0 = time.perf_counter()
    for i in range(10, N + 10):
        if atts[i] is not None:
            nav.handle_attitude(atts[i])
        nav.handle_imu(imu[i])
        if gnss[i] is not None:
            nav.handle_gnss(gnss[i])
    step = (time.perf_counter() - t0) / N * 1e6

    est_build = _us(lambda: (setattr(nav, "_estimate", None), nav.estimate()))
    est_cached = _us(nav.estimate)

    def props():
        return nav.north_m, nav.east_m, nav.chi_rad, nav.psi_rad, nav.r_radps, nav.u_mps

    def props_fresh():
        nav._d_list = None
        return props()

    prop6 = _us(props_fresh)

    print("navigation estimator, 8 states, us per call (mean of", N, "calls)")
    print(f"  filterpy KalmanFilter.predict          {fp_pred:8.2f}")
    print(f"  filterpy KalmanFilter.update           {fp_upd:8.2f}")
    print(f"  filterpy step (predict + update/5)     {fp_pred + fp_upd / 5:8.2f}")
    print(f"  kernel imu_predict (from Python)       {k_pred:8.2f}")
    print(f"  kernel gnss_update (from Python)       {k_upd:8.2f}")
    print(f"  kernel step (predict + update/5)       {k_pred + k_upd / 5:8.2f}")
    print(f"  NavigationFilter step (IMU 50 Hz, GNSS+INS 10 Hz, amortized) {step:8.2f}")
    print(f"  NavigationFilter.estimate() new object {est_build:8.2f}")
    print(f"  NavigationFilter.estimate() cached     {est_cached:8.2f}")
    print(f"  six properties after a new sample      {prop6:8.2f}")


if __name__ == "__main__":
    main()
