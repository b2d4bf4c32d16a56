"""Navigation estimator: GNSS/IMU Kalman filter with dead reckoning and a trust flag.

Fuses the IMU (50 Hz), the GNSS fix with dual-antenna heading (1-10 Hz, Table 4.1 noise of
thesis section 4.2: position 2 cm, velocity 0.03 m/s, heading 0.2 deg) and the INS roll/pitch
(0.1 deg) into position, velocity over ground, course, heading and yaw rate for guidance and
control. The thesis filtered its noisy measurements with a first-order low-pass filter (4.1)
"as it's assumed that it will be filtered on the real process using a Kalman or low-pass
filter"; here it is that Kalman filter (model and kernels in
:mod:`autopilot.navigation.kalman`).

Timing: the filter time is the latest handled sample time. An IMU sample at t propagates the
state from the filter time to t with that sample's input (the input held backwards over the
interval). A GNSS fix later than the filter time first propagates to the fix time with the
last IMU input held, then updates; an IMU sample at exactly the filter time (its GNSS twin
arrived first) is stored and not propagated again. A fix up to ``gnss_max_latency_s`` older
than the filter time is applied at the filter time (the motion in between, < 0.1 s x 2 m/s,
is covered by the 2 cm noise only roughly; lockstep SITL sends both at the same time); older,
duplicate or out-of-order samples are ignored and counted.

Through GNSS gaps the filter dead-reckons (predict only). ``trustworthy`` is False when the
1-sigma position uncertainty (semi-major axis of the position ellipse) exceeds
``pos_sigma_max_m``.

Bound of a GNSS outage (the INS silent too) at 1 m/s, measured in the thesis mission, cases 1
and 2, seeds 1-3, outages starting at 30 s (a straight leg), 60 s and 100 s (both over a
turn), with the plant's sensor models: after 30 s the 1-sigma is 3.1-3.3 m and the true
position error at most 3.9 m (median 1.5 m; mean NEES 1.1 for 2 degrees of freedom, i.e.
consistent); after 60 s the 1-sigma is 16 m. The uncertainty grows as about t^2.3, driven by
the tilt drift of the roll/pitch gyro bias (:mod:`autopilot.navigation.kalman`). The default
``pos_sigma_max_m`` of 4 m keeps a 30 s outage trusted and stops trusting about 33 s in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.angles import ssa
from autopilot.navigation import kalman as kf
from autopilot.navigation.measurements import (
    AttitudeSample,
    GnssSample,
    ImuSample,
    MeasurementError,
)

# Module-level names for the 50 Hz path (saves the attribute lookups on `kf`).
_imu_predict = kf.imu_predict
_gnss_update = kf.gnss_update
_ATT_FROM_GRAVITY = kf.ATT_FROM_GRAVITY
_ATT_PROPAGATE = kf.ATT_PROPAGATE
_ATT_PROPAGATE_STALE = kf.ATT_PROPAGATE_STALE
_STATUS_OK = kf.STATUS_OK
#: Longest IMU gap [s] the filter dead-reckons across; a longer one restarts it (uninitialized
#: until the next GNSS fix). Far beyond the ~33 s in which an outage loses NAV_POS_SIGMAX's
#: trust, and short enough that a clock jump cannot hold the autopilot in sub-steps.
MAX_DEAD_RECKONING_S = 120.0


class NavigationParameterError(ValueError):
    """A :class:`NavigationParameters` field is out of range."""


class NotInitializedError(RuntimeError):
    """The filter has no GNSS fix yet, so it has no estimate."""


def _check_positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise NavigationParameterError(f"{name} must be finite and > 0, got {value!r}")


def _check_nonnegative(name: str, value: float) -> None:
    if not (math.isfinite(value) and value >= 0.0):
        raise NavigationParameterError(f"{name} must be finite and >= 0, got {value!r}")


@dataclass(frozen=True, slots=True)
class NavigationParameters:
    """Tuning of the navigation filter. All fields SI, 1-sigma values.

    Attributes
    ----------
    accel_noise_mps2 : float
        White horizontal acceleration error per IMU sample [m/s^2], > 0. Covers the MEMS
        accelerometer noise and, dominant, the INS roll/pitch noise projected on the
        horizontal (g x 0.1 deg = 0.017 m/s^2 held over a 10 Hz attitude sample). Default 0.05.
    accel_bias_rw_mps2_sqrts : float
        Random walk of the heading-frame accelerometer bias [m/s^2/sqrt(s)], > 0. Default 0.002.
    gyro_noise_radps : float
        White heading-rate error per IMU sample [rad/s], > 0. Default 0.003: the MEMS gyro
        noise (3.46e-4 rad/s at 50 Hz) and the error of holding a sample's rate over the step
        in a turn (r_dot dt / 2).
    gyro_bias_rw_radps_sqrts : float
        Random walk of the heading-rate bias [rad/s/sqrt(s)], > 0. Default 1e-4.
    attitude_gyro_noise_radps : float
        White roll/pitch-rate error per IMU sample [rad/s] of the roll/pitch side filters,
        > 0. Default 3.5e-4: the MEMS gyro of ``plant.sensors`` (ICM-42688-P,
        0.0028 deg/s/sqrt(Hz)) at 50 Hz, 0.0028 deg/s x sqrt(50) = 3.46e-4 rad/s.
    attitude_gyro_bias_rw_radps_sqrts : float
        Random walk of the roll/pitch Euler-rate biases [rad/s/sqrt(s)], > 0. Default 3e-6:
        the turn-on bias (+-0.5 deg/s) is constant over a run, and the walk lets it drift by
        1e-4 rad/s (1 % of that offset) in 20 min. The roll bias known to ~1e-5 rad/s is what
        keeps a 30 s outage within ``pos_sigma_max_m`` (module docstring).
    gnss_pos_sigma_m : float
        GNSS horizontal position noise per axis [m], > 0. Default 0.02 (Table 4.1).
    gnss_vel_sigma_mps : float
        GNSS velocity noise per axis [m/s], > 0. Default 0.03 (Table 4.1).
    gnss_heading_sigma_rad : float
        Dual-antenna heading noise [rad], > 0. Default 0.2 deg (Table 4.1).
    accel_bias_sigma0_mps2 : float
        Initial uncertainty of the accelerometer bias [m/s^2], > 0. Default 0.2.
    gyro_bias_sigma0_radps : float
        Initial uncertainty of the heading-rate bias [rad/s], > 0. Default 0.02.
    heading_sigma0_rad : float
        Initial heading uncertainty [rad] when the first fix has no heading, > 0; the heading
        then starts from the course over ground (if faster than ``min_speed_for_course_mps``)
        or 0. Default pi.
    pos_sigma_max_m : float
        Trust threshold on the 1-sigma position uncertainty [m], > 0. Default 4.0: a 30 s
        GNSS outage at 1 m/s reaches 3.3 m (true error at most 3.9 m, module docstring) and
        stays trusted; trust is lost about 33 s into an outage.
    min_speed_for_course_mps : float
        Below this speed over ground [m/s] the course is taken as the heading, >= 0.
        Default 0.2.
    imu_dt_max_s : float
        Longest IMU interval [s] propagated in one step, > 0; a longer gap is propagated in
        equal sub-steps no longer than this and counted in ``imu_gap_count``. Default 0.1.
    gnss_max_latency_s : float
        A fix up to this much older than the filter time [s] is still used, >= 0.
        Default 0.1.
    ins_roll_pitch_sigma_rad : float
        INS roll/pitch noise [rad], > 0. Default 0.1 deg (Table 4.1).
    ins_stale_s : float
        After this long without an INS attitude sample [s], > 0, the growing roll/pitch
        uncertainty is fed into the accelerometer-bias process noise (dead reckoning through
        INS outages). Default 0.15 (one missed 10 Hz sample).
    """

    accel_noise_mps2: float = 0.05
    accel_bias_rw_mps2_sqrts: float = 0.002
    gyro_noise_radps: float = 0.003
    gyro_bias_rw_radps_sqrts: float = 1e-4
    attitude_gyro_noise_radps: float = 3.5e-4
    attitude_gyro_bias_rw_radps_sqrts: float = 3e-6
    gnss_pos_sigma_m: float = 0.02
    gnss_vel_sigma_mps: float = 0.03
    gnss_heading_sigma_rad: float = math.radians(0.2)
    accel_bias_sigma0_mps2: float = 0.2
    gyro_bias_sigma0_radps: float = 0.02
    heading_sigma0_rad: float = math.pi
    pos_sigma_max_m: float = 4.0
    min_speed_for_course_mps: float = 0.2
    imu_dt_max_s: float = 0.1
    gnss_max_latency_s: float = 0.1
    ins_roll_pitch_sigma_rad: float = math.radians(0.1)
    ins_stale_s: float = 0.15

    def __post_init__(self) -> None:
        for name in (
            "accel_noise_mps2",
            "accel_bias_rw_mps2_sqrts",
            "gyro_noise_radps",
            "gyro_bias_rw_radps_sqrts",
            "attitude_gyro_noise_radps",
            "attitude_gyro_bias_rw_radps_sqrts",
            "gnss_pos_sigma_m",
            "gnss_vel_sigma_mps",
            "gnss_heading_sigma_rad",
            "accel_bias_sigma0_mps2",
            "gyro_bias_sigma0_radps",
            "heading_sigma0_rad",
            "pos_sigma_max_m",
            "imu_dt_max_s",
            "ins_roll_pitch_sigma_rad",
            "ins_stale_s",
        ):
            _check_positive(name, getattr(self, name))
        _check_nonnegative("min_speed_for_course_mps", self.min_speed_for_course_mps)
        _check_nonnegative("gnss_max_latency_s", self.gnss_max_latency_s)


@dataclass(frozen=True, slots=True)
class NavigationEstimate:
    """The filter's estimate at one time. NED frame, SI units, angles in (-pi, pi].

    Attributes
    ----------
    t_s : float
        Filter time [s] (latest handled sample).
    north_m, east_m : float
        Position [m] in local NED.
    vel_n, vel_e : float
        Velocity over ground [m/s], NED.
    sog_mps : float
        Speed over ground [m/s], >= 0.
    chi_rad : float
        Course over ground atan2(v_E, v_N) [rad]; the heading below
        ``min_speed_for_course_mps``.
    psi_rad : float
        Heading [rad].
    r_radps : float
        Yaw (heading) rate psi_dot [rad/s]: the Euler-rate corrected gyro minus the estimated
        bias, positive turning to starboard.
    u_mps, v_mps : float
        Surge and sway velocity over ground [m/s] in the level heading frame (forward,
        starboard).
    roll_rad, pitch_rad : float
        Roll and pitch [rad]: INS samples smoothed and propagated with the bias-corrected gyro
        (from the accelerometer's gravity direction before the first INS sample).
    pos_sigma_m, vel_sigma_mps : float
        1-sigma position [m] and velocity [m/s] uncertainty: square root of the largest
        eigenvalue of the 2x2 covariance block (semi-major axis of the 1-sigma ellipse).
    chi_sigma_rad, psi_sigma_rad : float
        1-sigma course (linearized from the velocity covariance; the heading's below the
        minimum speed) and heading uncertainty [rad].
    trustworthy : bool
        Initialized and ``pos_sigma_m <= pos_sigma_max_m``.
    time_since_gnss_s : float
        Filter time minus the time of the last used GNSS fix [s], >= 0.
    """

    t_s: float
    north_m: float
    east_m: float
    vel_n: float
    vel_e: float
    sog_mps: float
    chi_rad: float
    psi_rad: float
    r_radps: float
    u_mps: float
    v_mps: float
    roll_rad: float
    pitch_rad: float
    pos_sigma_m: float
    vel_sigma_mps: float
    chi_sigma_rad: float
    psi_sigma_rad: float
    trustworthy: bool
    time_since_gnss_s: float


def _derived_property(index: int, doc: str) -> property:
    def getter(self: NavigationFilter) -> float:
        d = self._d_list
        if d is None:
            if not self._initialized:
                raise NotInitializedError("no GNSS fix yet: the filter has no estimate")
            d = self._d_list = self._d.tolist()
        return d[index]

    return property(getter, doc=doc)


class NavigationFilter:
    """GNSS/IMU navigation filter for the autopilot (see module docstring).

    Parameters
    ----------
    params : NavigationParameters
        Tuning; defaults follow Table 4.1.

    Notes
    -----
    ``estimate()`` builds a :class:`NavigationEstimate` (a 19-field frozen dataclass, cached
    until the next sample); the read-only properties (``north_m``, ``psi_rad``, ``chi_rad``,
    ``r_radps``, ...) read the same values without building an object, the cheap path for the
    50 Hz loop. Both raise
    :class:`NotInitializedError` before the first GNSS fix.
    """

    def __init__(self, params: NavigationParameters | None = None) -> None:
        self.params = NavigationParameters() if params is None else params
        p = self.params
        self._H_full, self._R_full, self._H_pv, self._R_pv = kf.build_measurement_models(
            p.gnss_pos_sigma_m, p.gnss_vel_sigma_mps, p.gnss_heading_sigma_rad
        )
        self._H_pos = self._H_full[:2].copy()  # z = [N, E] of a position fix
        self._models: dict[int, np.ndarray] = {}
        self._min_speed = p.min_speed_for_course_mps
        self._ins_stale_s = p.ins_stale_s
        self._imu_dt_max_s = p.imu_dt_max_s
        self._buf = kf.new_state_buffer()
        # views into the buffer: x, P, roll/pitch side filters + measured heading rate, outputs
        self._x, self._P, self._att, self._d = kf.state_views(self._buf)
        self._work = np.zeros(kf.NW)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget everything: uninitialized, no samples, counters zero."""
        self._forget_state()
        self.ignored_imu_count = 0
        """IMU samples ignored as duplicate or out of order."""
        self.ignored_gnss_count = 0
        """GNSS fixes ignored as duplicate, out of order or older than the latency bound."""
        self.ignored_attitude_count = 0
        """Attitude samples ignored as duplicate or out of order."""
        self.ignored_position_fix_count = 0
        """Position fixes (dock camera) ignored as early, late or not finite."""
        self.imu_gap_count = 0
        """IMU intervals longer than ``imu_dt_max_s`` (propagated in sub-steps, or longer
        than ``MAX_DEAD_RECKONING_S``: the filter started again)."""

    def _forget_state(self) -> None:
        """Uninitialized, no samples; the counters stay."""
        self._initialized = False
        self._have_attitude = False
        self._t = -math.inf
        self._t_imu = -math.inf
        self._t_gnss = -math.inf
        self._t_att = -math.inf
        self._last_imu: ImuSample | None = None
        self._buf[:] = 0.0
        self._d_list: list[float] | None = None
        self._estimate: NavigationEstimate | None = None

    @property
    def initialized(self) -> bool:
        """True once the first GNSS fix has initialized the state."""
        return self._initialized

    @property
    def t_s(self) -> float:
        """Filter time [s] (latest handled sample), -inf before any."""
        return self._t

    @property
    def x(self) -> np.ndarray:
        """Copy of the state vector (layout ``kalman.IX_*``)."""
        return self._x.copy()

    @property
    def P(self) -> np.ndarray:
        """Copy of the state covariance."""
        return self._P.copy()

    # --------------------------------------------------------------- samples
    def handle_imu(self, sample: ImuSample) -> None:
        """Predict to the sample time with the IMU as input.

        Before the first GNSS fix only the sample is stored. Duplicate or out-of-order
        samples are ignored and counted in ``ignored_imu_count``.

        Raises
        ------
        MeasurementError
            A non-finite accelerometer or gyro value.
        """
        t = sample.t_s
        if t <= self._t_imu:
            self.ignored_imu_count += 1
            return
        self._t_imu = t
        if not self._initialized:
            self._last_imu = sample
            self._t = max(self._t, t)
            return
        dt = t - self._t
        if dt > MAX_DEAD_RECKONING_S:
            # a sensor clock that jumped (or a plant silent for minutes) is not integrated
            # across in imu_dt_max_s sub-steps: the position would have lost its trust long
            # before. The filter starts again from the next GNSS fix.
            self.imu_gap_count += 1
            self._forget_state()
            self._t_imu = t
            self._last_imu = sample
            self._t = t
            return
        self._last_imu = sample
        if dt > 0.0:
            self._propagate(sample, dt)
            self._t = t
        self._estimate = None

    def handle_gnss(self, sample: GnssSample) -> None:
        """Initialize from the first fix, update with the later ones.

        A fix at or before the previous fix time, or more than ``gnss_max_latency_s`` older
        than the filter time, is ignored and counted in ``ignored_gnss_count``.
        """
        t = sample.t_s
        if t <= self._t_gnss or t < self._t - self.params.gnss_max_latency_s:
            self.ignored_gnss_count += 1
            return
        self._t_gnss = t
        if not self._initialized:
            self._initialize(sample)
            return
        dt = t - self._t
        if dt > 0.0:
            if self._last_imu is not None:
                self._propagate(self._last_imu, dt)
            self._t = t
        v = sample.vel_ned
        heading = sample.heading_rad
        if heading is None:
            H, R, heading = self._H_pv, self._R_pv, 0.0
        else:
            H, R = self._H_full, self._R_full
        _gnss_update(
            self._buf,
            self._work,
            H,
            R,
            sample.north_m,
            sample.east_m,
            v[0],
            v[1],
            heading,
            self._min_speed,
        )
        self._d_list = None
        self._estimate = None

    def handle_position_fix(
        self, t_s: float, north_m: float, east_m: float, sigma_m: float
    ) -> None:
        """A position measurement of another sensor (the dock camera's berth fix,
        ``autopilot.navigation.berth_fix``): update N, E with 1-sigma ``sigma_m`` [m] per axis.

        Ignored before the first GNSS fix, when older than ``gnss_max_latency_s`` behind the
        filter time, or when not finite (counted in ``ignored_position_fix_count``).
        """
        if (
            not self._initialized
            or t_s < self._t - self.params.gnss_max_latency_s
            or not (math.isfinite(north_m) and math.isfinite(east_m))
            or not (math.isfinite(sigma_m) and sigma_m > 0.0)
        ):
            self.ignored_position_fix_count += 1
            return
        dt = t_s - self._t
        if dt > 0.0 and self._last_imu is not None:
            self._propagate(self._last_imu, dt)
            self._t = t_s
        z = np.array((north_m, east_m))
        R = np.diag((sigma_m * sigma_m, sigma_m * sigma_m))
        kf.kf_update(self._x, self._P, z, self._H_pos, R, self._work)
        kf.derive(self._x, self._P, self._att[kf.A_PSI_DOT], self._min_speed, self._d)
        self._d_list = None
        self._estimate = None

    def handle_attitude(self, sample: AttitudeSample) -> None:
        """Correct roll and pitch with the INS (gyro-propagated between samples).

        The first sample sets them; later ones update the roll/pitch side filters, which
        also estimate the roll/pitch gyro biases so that the attitude survives INS outages.
        Duplicate or out-of-order samples are ignored and counted.
        """
        if sample.t_s <= self._t_att:
            self.ignored_attitude_count += 1
            return
        self._t_att = sample.t_s
        att = self._att
        var = self.params.ins_roll_pitch_sigma_rad**2
        if not self._have_attitude:
            att[kf.A_PHI] = sample.roll_rad
            att[kf.A_THETA] = sample.pitch_rad
            att[kf.A_B_PHI] = att[kf.A_B_THETA] = 0.0
            bias_var = self.params.gyro_bias_sigma0_radps**2
            for i in (kf.A_P_PHI, kf.A_P_THETA):
                att[i : i + 3] = (var, 0.0, bias_var)
            self._have_attitude = True
        else:
            kf.attitude_update(att, sample.roll_rad, sample.pitch_rad, var)
        self._estimate = None

    # -------------------------------------------------------------- internals
    def _build_model(self, dt: float, key: int) -> np.ndarray:
        """The process model for an interval of ``dt`` [s], cached under ``key``."""
        p = self.params
        model = kf.build_process_model(
            dt,
            accel_noise_mps2=p.accel_noise_mps2,
            accel_bias_rw_mps2_sqrts=p.accel_bias_rw_mps2_sqrts,
            gyro_noise_radps=p.gyro_noise_radps,
            gyro_bias_rw_radps_sqrts=p.gyro_bias_rw_radps_sqrts,
            attitude_gyro_noise_radps=p.attitude_gyro_noise_radps,
            attitude_gyro_bias_rw_radps_sqrts=p.attitude_gyro_bias_rw_radps_sqrts,
        )
        if len(self._models) < 64:  # jittery clocks must not grow the cache forever
            self._models[key] = model
        return model

    def _propagate(self, sample: ImuSample, dt: float) -> None:
        steps = 1
        if dt > self._imu_dt_max_s:
            self.imu_gap_count += 1
            steps = math.ceil(dt / self._imu_dt_max_s)
            dt = dt / steps
        # Sample times come from MAVLink time_usec: whole microseconds. The float interval
        # between two of them jitters in its last bits (15 values for 0.02 s over 200 s), so
        # the models are keyed on the interval in microseconds.
        key = round(dt * 1e6)
        model = self._models.get(key)
        if model is None:
            model = self._build_model(dt, key)
        if not self._have_attitude:
            mode = _ATT_FROM_GRAVITY
        elif self._t - self._t_att > self._ins_stale_s:
            mode = _ATT_PROPAGATE_STALE
        else:
            mode = _ATT_PROPAGATE
        for _ in range(steps):
            status = _imu_predict(
                self._buf,
                self._work,
                model,
                sample.accel_b,
                sample.gyro_b,
                dt,
                mode,
                self._min_speed,
            )
            if status != _STATUS_OK:
                name = "accel_b" if status == kf.STATUS_ACCEL_NOT_FINITE else "gyro_b"
                raise MeasurementError(
                    f"ImuSample.{name} must be finite, got {getattr(sample, name)!r}"
                )
        self._d_list = None

    def _initialize(self, sample: GnssSample) -> None:
        p = self.params
        v = sample.vel_ned
        sog = math.hypot(v[0], v[1])
        if sample.heading_rad is not None:
            psi0 = sample.heading_rad
            psi_var = p.gnss_heading_sigma_rad**2
        else:
            psi0 = math.atan2(v[1], v[0]) if sog >= p.min_speed_for_course_mps else 0.0
            psi_var = p.heading_sigma0_rad**2
        self._x[:] = 0.0
        self._x[kf.IX_N] = sample.north_m
        self._x[kf.IX_E] = sample.east_m
        self._x[kf.IX_VN] = v[0]
        self._x[kf.IX_VE] = v[1]
        self._x[kf.IX_PSI] = ssa(psi0)
        self._P[:] = np.diag(
            [
                p.gnss_pos_sigma_m**2,
                p.gnss_pos_sigma_m**2,
                p.gnss_vel_sigma_mps**2,
                p.gnss_vel_sigma_mps**2,
                p.accel_bias_sigma0_mps2**2,
                p.accel_bias_sigma0_mps2**2,
                psi_var,
                p.gyro_bias_sigma0_radps**2,
            ]
        )
        att = self._att
        if self._last_imu is not None:
            g = self._last_imu.gyro_b
            if not self._have_attitude:
                f = self._last_imu.accel_b
                att[kf.A_PHI] = math.atan2(-f[1], -f[2])
                att[kf.A_THETA] = math.atan2(f[0], math.hypot(f[1], f[2]))
            phi, theta = att[kf.A_PHI], att[kf.A_THETA]
            att[kf.A_PSI_DOT] = (math.sin(phi) * g[1] + math.cos(phi) * g[2]) / math.cos(theta)
        kf.derive(self._x, self._P, att[kf.A_PSI_DOT], p.min_speed_for_course_mps, self._d)
        self._t = max(self._t, sample.t_s)
        self._initialized = True
        self._d_list = None
        self._estimate = None

    # --------------------------------------------------------------- outputs
    def estimate(self) -> NavigationEstimate:
        """The current estimate (cached until the next sample is handled).

        Raises
        ------
        NotInitializedError
            Before the first GNSS fix.
        """
        est = self._estimate
        if est is not None:
            return est
        if not self._initialized:
            raise NotInitializedError("no GNSS fix yet: the filter has no estimate")
        d = self._d.tolist()
        self._d_list = d
        est = self._estimate = NavigationEstimate(
            self._t,
            d[kf.D_N],
            d[kf.D_E],
            d[kf.D_VN],
            d[kf.D_VE],
            d[kf.D_SOG],
            d[kf.D_CHI],
            d[kf.D_PSI],
            d[kf.D_R],
            d[kf.D_U],
            d[kf.D_V],
            float(self._att[kf.A_PHI]),
            float(self._att[kf.A_THETA]),
            d[kf.D_POS_SIGMA],
            d[kf.D_VEL_SIGMA],
            d[kf.D_CHI_SIGMA],
            d[kf.D_PSI_SIGMA],
            d[kf.D_POS_SIGMA] <= self.params.pos_sigma_max_m,
            self._t - self._t_gnss,
        )
        return est

    north_m = _derived_property(kf.D_N, "North position [m], local NED.")
    east_m = _derived_property(kf.D_E, "East position [m], local NED.")
    vel_n = _derived_property(kf.D_VN, "North velocity over ground [m/s].")
    vel_e = _derived_property(kf.D_VE, "East velocity over ground [m/s].")
    sog_mps = _derived_property(kf.D_SOG, "Speed over ground [m/s], >= 0.")
    chi_rad = _derived_property(kf.D_CHI, "Course over ground [rad] in (-pi, pi].")
    psi_rad = _derived_property(kf.D_PSI, "Heading [rad] in (-pi, pi].")
    r_radps = _derived_property(kf.D_R, "Heading rate [rad/s], positive to starboard.")
    u_mps = _derived_property(kf.D_U, "Surge velocity over ground [m/s], heading frame.")
    v_mps = _derived_property(kf.D_V, "Sway velocity over ground [m/s], heading frame.")
    pos_sigma_m = _derived_property(kf.D_POS_SIGMA, "1-sigma position uncertainty [m].")
    chi_sigma_rad = _derived_property(kf.D_CHI_SIGMA, "1-sigma course uncertainty [rad].")
    psi_sigma_rad = _derived_property(kf.D_PSI_SIGMA, "1-sigma heading uncertainty [rad].")

    @property
    def trustworthy(self) -> bool:
        """Initialized and the 1-sigma position uncertainty within ``pos_sigma_max_m``."""
        return self._initialized and kf.position_trusted(self._d, self.params.pos_sigma_max_m)

    @property
    def time_since_gnss_s(self) -> float:
        """Filter time minus the last used GNSS fix time [s]; inf before any fix."""
        return self._t - self._t_gnss
