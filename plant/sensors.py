"""Simulated on-board sensors of the Otter: a MEMS IMU and the Ellipse-D RTK GNSS/INS.

Thesis Sec. 4.2 adds white Gaussian noise to the measured states with the accuracies of the
Ellipse RTK GNSS, Table 4.1 (heading 0.2 deg, roll/pitch 0.1 deg, velocity 0.03 m/s,
position 2 cm); here those figures are the 1-sigma of each component. The IMU, which the
thesis does not model, follows a typical MEMS part (TDK InvenSense ICM-42688-P, datasheet
DS-000347):

- gyro rate noise spectral density 0.0028 deg/s/sqrt(Hz), zero-rate offset +-0.5 deg/s
  (board level);
- accelerometer noise spectral density 70 ug/sqrt(Hz), zero-g offset +-20 mg (board level).

The white noise per sample at the output rate f is sigma = N * sqrt(f) (a band-limited white
noise of density N sampled at f, i.e. the mean over one sample period; the convention of
Kalibr and the PX4 Gazebo IMU plugin): at 50 Hz the gyro sigma is 3.46e-4 rad/s and the
accelerometer sigma 4.85e-3 m/s^2. The datasheet offsets are taken as 3-sigma bounds of a
constant turn-on bias drawn once per run: 2.91e-3 rad/s and 6.54e-2 m/s^2.

Specific force (what an accelerometer measures), body FRD frame:
    f_b = a_b - R_nb(Theta)^T g_n,   a_b = nu_dot_1 + omega x nu_1,   g_n = [0, 0, g]
(Fossen 2011, Sec. 14.4; nu_1 = [u, v, w], omega = [p, q, r]). nu_dot_1 is the finite
difference of the body velocity over the integration step just taken, (nu_1(t_k+1) -
nu_1(t_k)) / h: it is the mean acceleration over the step, which is what a real IMU reports
after its anti-alias/decimation filter, it is consistent with the integrated trajectory
(integrating the simulated accelerometer reproduces the plant's velocity change) and it does
not need a second evaluation of the physics. At rest and level f_b = [0, 0, -g].

Noise comes from one ``numpy.random.Generator`` per sensor, drawn in blocks of
``NOISE_BLOCK`` samples, so that results depend only on the seed.

Both sensors are allocation-free compiled kernels on packed constants (:func:`imu_kernel`,
:func:`gnss_kernel`, layouts ``IMU_*`` and ``GNSS_*``); :class:`Imu` and :class:`Gnss` wrap them
for Python, and :mod:`plant.sim` calls the same kernels inside its fused plant step. The GNSS
latitude/longitude use the flat-Earth map of :mod:`plant.geodesy` with the same operations, so
they equal ``ned_to_geodetic`` bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from plant.geodesy import ned_to_geodetic, radii_of_curvature, wrap_pi_kernel

GRAVITY_MPS2 = 9.81
"""Acceleration of gravity g [m/s^2], as in the thesis' Otter listing (Appendix C)."""

STANDARD_GRAVITY_MPS2 = 9.80665
"""Standard gravity [m/s^2], used only to convert datasheet 'g' units."""

NOISE_BLOCK = 1024
"""Samples of noise drawn at a time per sensor [-]."""

# Approximate geomagnetic field near Trondheim (WMM2020: total ~52 uT, inclination ~76 deg,
# declination ~+3 deg), NED [gauss]. Only for the HIL_SENSOR magnetometer fields.
_MAG_FIELD_TRONDHEIM_NED_G = (0.1256, 0.0066, 0.5045)


class SensorParameterError(ValueError):
    """A sensor parameter is out of range."""


def _check_positive(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
        raise SensorParameterError(f"{name}: expected a finite number > 0, got {value!r}")


def _check_non_negative(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0.0):
        raise SensorParameterError(f"{name}: expected a finite number >= 0, got {value!r}")


@dataclass(frozen=True)
class ImuParameters:
    """IMU rate and noise (defaults: TDK ICM-42688-P, see the module docstring).

    Attributes
    ----------
    rate_hz : float
        Output rate [Hz], > 0; its period must be a whole number of plant steps.
    gyro_noise_density_radps_rthz : float
        Gyro rate noise spectral density [rad/s/sqrt(Hz)], >= 0 (0.0028 deg/s/sqrt(Hz)).
    gyro_bias_sigma_radps : float
        1-sigma of the constant turn-on gyro bias, per axis [rad/s], >= 0 (0.5/3 deg/s).
    accel_noise_density_mps2_rthz : float
        Accelerometer noise spectral density [m/s^2/sqrt(Hz)], >= 0 (70 ug/sqrt(Hz)).
    accel_bias_sigma_mps2 : float
        1-sigma of the constant turn-on accelerometer bias, per axis [m/s^2], >= 0 (20/3 mg).
    mag_field_ned_G : tuple of 3 float
        Constant Earth magnetic field in NED [gauss] (approx. Trondheim); rotated into the
        body frame for the HIL_SENSOR magnetometer, noise free.
    noise : bool
        False: readings are the exact truth (no bias, no noise, no random draws).
    """

    rate_hz: float = 50.0
    gyro_noise_density_radps_rthz: float = math.radians(0.0028)
    gyro_bias_sigma_radps: float = math.radians(0.5) / 3.0
    accel_noise_density_mps2_rthz: float = 70e-6 * STANDARD_GRAVITY_MPS2
    accel_bias_sigma_mps2: float = 20e-3 * STANDARD_GRAVITY_MPS2 / 3.0
    mag_field_ned_G: tuple[float, float, float] = _MAG_FIELD_TRONDHEIM_NED_G
    noise: bool = True

    def __post_init__(self) -> None:
        _check_positive("rate_hz", self.rate_hz)
        _check_non_negative("gyro_noise_density_radps_rthz", self.gyro_noise_density_radps_rthz)
        _check_non_negative("gyro_bias_sigma_radps", self.gyro_bias_sigma_radps)
        _check_non_negative("accel_noise_density_mps2_rthz", self.accel_noise_density_mps2_rthz)
        _check_non_negative("accel_bias_sigma_mps2", self.accel_bias_sigma_mps2)
        field = tuple(self.mag_field_ned_G)
        if len(field) != 3 or not all(
            isinstance(b, int | float) and math.isfinite(b) for b in field
        ):
            raise SensorParameterError(
                f"mag_field_ned_G: expected 3 finite numbers [gauss], got {self.mag_field_ned_G!r}"
            )
        object.__setattr__(self, "mag_field_ned_G", tuple(float(b) for b in field))
        if not isinstance(self.noise, bool):
            raise SensorParameterError(f"noise: expected a bool, got {self.noise!r}")

    @property
    def gyro_sigma_radps(self) -> float:
        """Gyro white noise per sample [rad/s]: density * sqrt(rate)."""
        return self.gyro_noise_density_radps_rthz * math.sqrt(self.rate_hz)

    @property
    def accel_sigma_mps2(self) -> float:
        """Accelerometer white noise per sample [m/s^2]: density * sqrt(rate)."""
        return self.accel_noise_density_mps2_rthz * math.sqrt(self.rate_hz)


@dataclass(frozen=True)
class GnssParameters:
    """Dual-antenna RTK GNSS/INS (SBG Ellipse-D) rate, noise and outages, thesis Table 4.1.

    Attributes
    ----------
    rate_hz : float
        Output rate [Hz], > 0; its period must be a whole number of plant steps.
    position_sigma_m : float
        1-sigma of the north and of the east position error [m], >= 0 (2 cm).
    altitude_sigma_m : float
        1-sigma of the altitude error [m], >= 0.
    velocity_sigma_mps : float
        1-sigma of each NED velocity component [m/s], >= 0 (0.03 m/s).
    heading_sigma_rad : float
        1-sigma of the dual-antenna heading [rad], >= 0 (0.2 deg).
    roll_pitch_sigma_rad : float
        1-sigma of the INS roll and pitch [rad], >= 0 (0.1 deg).
    outages_s : tuple of (start_s, end_s)
        Simulated-time windows [s], start < end, during which no reading is produced
        (start inclusive, end exclusive).
    noise : bool
        False: readings are the exact truth.
    """

    rate_hz: float = 10.0
    position_sigma_m: float = 0.02
    altitude_sigma_m: float = 0.04
    velocity_sigma_mps: float = 0.03
    heading_sigma_rad: float = math.radians(0.2)
    roll_pitch_sigma_rad: float = math.radians(0.1)
    outages_s: tuple[tuple[float, float], ...] = ()
    noise: bool = True

    def __post_init__(self) -> None:
        _check_positive("rate_hz", self.rate_hz)
        for name in (
            "position_sigma_m",
            "altitude_sigma_m",
            "velocity_sigma_mps",
            "heading_sigma_rad",
            "roll_pitch_sigma_rad",
        ):
            _check_non_negative(name, getattr(self, name))
        windows = []
        for i, window in enumerate(self.outages_s):
            if len(window) != 2:
                raise SensorParameterError(
                    f"outages_s[{i}]: expected (start_s, end_s), got {window!r}"
                )
            start, end = window
            _check_non_negative(f"outages_s[{i}] start", start)
            _check_non_negative(f"outages_s[{i}] end", end)
            if not start < end:
                raise SensorParameterError(
                    f"outages_s[{i}]: expected start < end, got start {start!r}, end {end!r}"
                )
            windows.append((float(start), float(end)))
        object.__setattr__(self, "outages_s", tuple(windows))
        if not isinstance(self.noise, bool):
            raise SensorParameterError(f"noise: expected a bool, got {self.noise!r}")


class ImuReading(NamedTuple):
    """One IMU sample.

    Attributes
    ----------
    time_usec : int
        Simulated time of the sample [us].
    accel_b : ndarray, shape (3,)
        Specific force f_b [m/s^2], body FRD, including gravity: (0, 0, -g) at rest, level.
    gyro_b : ndarray, shape (3,)
        Angular rate [p, q, r] [rad/s], body FRD.
    mag_b : ndarray, shape (3,)
        Earth magnetic field in the body frame [gauss], FRD (noise free).
    """

    time_usec: int
    accel_b: np.ndarray
    gyro_b: np.ndarray
    mag_b: np.ndarray


class GnssReading(NamedTuple):
    """One GNSS/INS sample (SBG Ellipse-D style: RTK position, velocity, attitude).

    Attributes
    ----------
    time_usec : int
        Simulated time of the sample [us].
    lat_rad, lon_rad : float
        WGS-84 latitude and longitude [rad] (flat Earth about the scenario origin).
    alt_m : float
        Altitude [m], positive up.
    vel_ned : ndarray, shape (3,)
        Velocity over ground [m/s], NED.
    sog_mps : float
        Speed over ground [m/s], >= 0, norm of the horizontal velocity.
    cog_rad : float
        Course over ground [rad], (-pi, pi], atan2(v_e, v_n).
    heading_rad : float
        Dual-antenna heading psi [rad], (-pi, pi], clockwise from north.
    roll_rad, pitch_rad : float
        INS roll phi and pitch theta [rad], (-pi, pi].
    """

    time_usec: int
    lat_rad: float
    lon_rad: float
    alt_m: float
    vel_ned: np.ndarray
    sog_mps: float
    cog_rad: float
    heading_rad: float
    roll_rad: float
    pitch_rad: float


# Layout of Imu.constants, the packed float64 input of imu_kernel.
IMU_G = 0  # gravity [m/s^2]
IMU_MAG_N = 1  # (3) Earth field NED [gauss]
IMU_BIAS = 4  # (6) turn-on bias [accel x y z, gyro x y z]
IMU_SIGMA = 10  # (6) white noise per sample, same order
IMU_N_CONSTANTS = 16


@njit(cache=True)
def imu_kernel(s_prev, s_next, h_s, c, noise, row, out):
    """Specific force, angular rate and body magnetic field at ``s_next``, with noise.

    Parameters
    ----------
    s_prev, s_next : (14,) float64 arrays
        Plant states at the start and end of the sample interval.
    h_s : float
        Length of the interval [s], > 0 (nu_dot is the finite difference over it).
    c : (16,) float64 array
        ``Imu.constants`` (layout IMU_*).
    noise : (rows, 6) float64 array, row : int
        Standard normal samples; row ``row`` is used.
    out : (9,) float64 array
        Receives [f_b (3) m/s^2, omega_b (3) rad/s, mag_b (3) gauss], body FRD.
    """
    u, v, w = s_next[0], s_next[1], s_next[2]
    p, q, r = s_next[3], s_next[4], s_next[5]
    cphi, sphi = math.cos(s_next[9]), math.sin(s_next[9])
    cth, sth = math.cos(s_next[10]), math.sin(s_next[10])
    cpsi, spsi = math.cos(s_next[11]), math.sin(s_next[11])
    g = c[IMU_G]
    inv_h = 1.0 / h_s
    # a_b = nu_dot_1 + omega x nu_1; f_b = a_b - R^T g_n, R^T [0,0,g] = g [-sth, cth sphi, cth cphi]
    out[0] = (u - s_prev[0]) * inv_h + (q * w - r * v) + g * sth
    out[1] = (v - s_prev[1]) * inv_h + (r * u - p * w) - g * cth * sphi
    out[2] = (w - s_prev[2]) * inv_h + (p * v - q * u) - g * cth * cphi
    out[3] = p
    out[4] = q
    out[5] = r
    for i in range(6):
        out[i] += c[IMU_BIAS + i] + c[IMU_SIGMA + i] * noise[row, i]
    # mag_b = R_nb^T mag_n, R_nb = Rz(psi) Ry(theta) Rx(phi) (Fossen 2011, (2.18))
    R00 = cpsi * cth
    R01 = -spsi * cphi + cpsi * sth * sphi
    R02 = spsi * sphi + cpsi * cphi * sth
    R10 = spsi * cth
    R11 = cpsi * cphi + sphi * sth * spsi
    R12 = -cpsi * sphi + sth * spsi * cphi
    R20 = -sth
    R21 = cth * sphi
    R22 = cth * cphi
    m0, m1, m2 = c[IMU_MAG_N], c[IMU_MAG_N + 1], c[IMU_MAG_N + 2]
    out[6] = R00 * m0 + R10 * m1 + R20 * m2
    out[7] = R01 * m0 + R11 * m1 + R21 * m2
    out[8] = R02 * m0 + R12 * m1 + R22 * m2


# Layout of Gnss.constants, the packed float64 input of gnss_kernel.
GNSS_SIGMA = 0  # (9) white noise [x_n, y_e, z_d m, v_n, v_e, v_d m/s, psi, phi, theta rad]
GNSS_LAT0 = 9  # origin latitude [rad], longitude [rad], height [m]
GNSS_LON0 = 10
GNSS_H0 = 11
GNSS_M_PER_RAD_LAT = 12  # flat-Earth scales at the origin [m/rad] (plant.geodesy)
GNSS_M_PER_RAD_LON = 13
GNSS_N_CONSTANTS = 14

# Layout of the output of gnss_kernel: the GnssReading floats in field order, then vel_ned.
GNSS_OUT_LAT = 0  # [lat, lon rad, alt m, sog m/s, cog, heading, roll, pitch rad]
GNSS_OUT_VEL = 8  # (3) v_n, v_e, v_d [m/s]
GNSS_N_OUT = 11


@njit(cache=True)
def gnss_kernel(s, c, noise, row, out):
    """Noisy GNSS/INS reading at plant state ``s`` (allocation-free kernel).

    Parameters
    ----------
    s : (14,) float64 array
        Plant state [u v w p q r x y z phi theta psi n1 n2].
    c : (GNSS_N_CONSTANTS,) float64 array
        ``Gnss.constants`` (layout GNSS_*).
    noise : (rows, 9) float64 array, row : int
        Standard normal samples; row ``row`` is used.
    out : (GNSS_N_OUT,) float64 array
        Receives [lat, lon rad, alt m, sog m/s, cog, heading, roll, pitch rad, v_n, v_e, v_d
        m/s] (layout GNSS_OUT_*); angles in (-pi, pi].
    """
    u, v, w = s[0], s[1], s[2]
    cphi, sphi = math.cos(s[9]), math.sin(s[9])
    cth, sth = math.cos(s[10]), math.sin(s[10])
    cpsi, spsi = math.cos(s[11]), math.sin(s[11])
    sig = c[GNSS_SIGMA : GNSS_SIGMA + 9]
    x_n = s[6] + sig[0] * noise[row, 0]
    y_e = s[7] + sig[1] * noise[row, 1]
    z_d = s[8] + sig[2] * noise[row, 2]
    # p_dot = R_nb nu_1 (Fossen 2011, (2.40))
    v_n = cpsi * cth * u + (-spsi * cphi + cpsi * sth * sphi) * v
    v_n += (spsi * sphi + cpsi * cphi * sth) * w
    v_e = spsi * cth * u + (cpsi * cphi + sphi * sth * spsi) * v
    v_e += (-cpsi * sphi + sth * spsi * cphi) * w
    v_d = -sth * u + cth * sphi * v + cth * cphi * w
    v_n += sig[3] * noise[row, 3]
    v_e += sig[4] * noise[row, 4]
    v_d += sig[5] * noise[row, 5]
    # flat Earth about the origin: the map of plant.geodesy.ned_to_geodetic, same operations
    out[GNSS_OUT_LAT] = c[GNSS_LAT0] + x_n / c[GNSS_M_PER_RAD_LAT]
    out[GNSS_OUT_LAT + 1] = wrap_pi_kernel(c[GNSS_LON0] + y_e / c[GNSS_M_PER_RAD_LON])
    out[GNSS_OUT_LAT + 2] = c[GNSS_H0] - z_d
    out[GNSS_OUT_LAT + 3] = math.hypot(v_n, v_e)
    out[GNSS_OUT_LAT + 4] = math.atan2(v_e, v_n)
    out[GNSS_OUT_LAT + 5] = wrap_pi_kernel(s[11] + sig[6] * noise[row, 6])
    out[GNSS_OUT_LAT + 6] = wrap_pi_kernel(s[9] + sig[7] * noise[row, 7])
    out[GNSS_OUT_LAT + 7] = wrap_pi_kernel(s[10] + sig[8] * noise[row, 8])
    out[GNSS_OUT_VEL] = v_n
    out[GNSS_OUT_VEL + 1] = v_e
    out[GNSS_OUT_VEL + 2] = v_d


class NoiseStream:
    """Standard normal samples from one Generator, drawn NOISE_BLOCK rows at a time.

    Parameters
    ----------
    rng : numpy.random.Generator or None
        The source; None gives zeros (noise off) and never draws.
    channels : int
        Samples per row (one per noisy output channel), >= 1.

    Notes
    -----
    The first block is drawn on the first :meth:`next_row`, so a stream that is never read
    (the sensor used through the fused kernel of :mod:`plant.sim`, which draws into its own
    buffer with :meth:`fill`) takes nothing from the Generator.
    """

    __slots__ = ("_block", "_channels", "_rng", "row")

    def __init__(self, rng: np.random.Generator | None, channels: int) -> None:
        self._rng = rng
        self._channels = channels
        self._block = np.zeros((1 if rng is None else NOISE_BLOCK, channels))
        self.row = -1 if rng is None else NOISE_BLOCK - 1  # the first next_row() draws

    def fill(self, out: np.ndarray) -> None:
        """Fill ``out`` (rows, channels), C-contiguous float64, with the next samples.

        Zeros when the stream has no Generator (noise off).
        """
        if self._rng is None:
            out[...] = 0.0
        else:
            self._rng.standard_normal(out=out)

    def next_row(self) -> tuple[np.ndarray, int]:
        """The block and the index of the next unused row in it."""
        if self._rng is None:
            return self._block, 0
        self.row += 1
        if self.row == NOISE_BLOCK:
            self.fill(self._block)
            self.row = 0
        return self._block, self.row


class Imu:
    """Strapdown IMU model: specific force and angular rate with bias and white noise.

    Parameters
    ----------
    params : ImuParameters
        Rate and noise.
    rng : numpy.random.Generator or None
        The IMU's own Generator; required when ``params.noise`` is True, ignored otherwise.
        The turn-on biases (accel x, y, z, gyro x, y, z) are its first six draws.
    g_mps2 : float
        Gravity [m/s^2], > 0.
    """

    def __init__(
        self,
        params: ImuParameters,
        rng: np.random.Generator | None,
        *,
        g_mps2: float = GRAVITY_MPS2,
    ) -> None:
        _check_positive("g_mps2", g_mps2)
        if params.noise and rng is None:
            raise SensorParameterError("rng: expected a numpy Generator when noise is on, got None")
        self.params = params
        c = np.zeros(IMU_N_CONSTANTS)
        c[IMU_G] = g_mps2
        c[IMU_MAG_N : IMU_MAG_N + 3] = params.mag_field_ned_G
        if params.noise:
            sig_a, sig_g = params.accel_sigma_mps2, params.gyro_sigma_radps
            c[IMU_SIGMA : IMU_SIGMA + 6] = [sig_a, sig_a, sig_a, sig_g, sig_g, sig_g]
            b_a, b_g = params.accel_bias_sigma_mps2, params.gyro_bias_sigma_radps
            bias_sigma = np.array([b_a, b_a, b_a, b_g, b_g, b_g])
            c[IMU_BIAS : IMU_BIAS + 6] = bias_sigma * rng.standard_normal(6)
            self.noise = NoiseStream(rng, 6)
        else:
            self.noise = NoiseStream(None, 6)
        self.constants = c
        """Packed float64 constants for :func:`imu_kernel` (layout IMU_*)."""

    @property
    def bias(self) -> np.ndarray:
        """Turn-on bias of this run [accel x, y, z m/s^2, gyro x, y, z rad/s] (6,)."""
        return self.constants[IMU_BIAS : IMU_BIAS + 6].copy()

    def sample(
        self, time_usec: int, s_prev: np.ndarray, s_next: np.ndarray, h_s: float
    ) -> ImuReading:
        """The IMU reading at the end of a step from ``s_prev`` to ``s_next``.

        Parameters
        ----------
        time_usec : int
            Time of ``s_next`` [us].
        s_prev, s_next : ndarray, shape (14,)
            Plant state [u v w p q r x y z phi theta psi n1 n2] before and after the step
            (the same array for a sample without a step: nu_dot is then taken as zero).
        h_s : float
            Step length [s], > 0.
        """
        block, row = self.noise.next_row()
        out = np.empty(9)
        imu_kernel(s_prev, s_next, h_s, self.constants, block, row, out)
        return ImuReading(time_usec, out[0:3], out[3:6], out[6:9])


class Gnss:
    """RTK GNSS/INS model: position (as lat/lon), velocity, heading, roll and pitch.

    Parameters
    ----------
    params : GnssParameters
        Rate, noise and outages.
    origin : tuple (lat0_rad, lon0_rad, h0_m)
        Scenario origin of the NED frame [rad, rad, m].
    rng : numpy.random.Generator or None
        The GNSS's own Generator; required when ``params.noise`` is True.
    """

    def __init__(
        self,
        params: GnssParameters,
        origin: tuple[float, float, float],
        rng: np.random.Generator | None,
    ) -> None:
        if params.noise and rng is None:
            raise SensorParameterError("rng: expected a numpy Generator when noise is on, got None")
        self.params = params
        self._origin = tuple(float(o) for o in origin)
        ned_to_geodetic(0.0, 0.0, 0.0, *self._origin)  # validates the origin once
        self._outages_usec = tuple((round(a * 1e6), round(b * 1e6)) for a, b in params.outages_s)
        p = params
        c = np.zeros(GNSS_N_CONSTANTS)
        if p.noise:
            c[GNSS_SIGMA : GNSS_SIGMA + 9] = [
                p.position_sigma_m,
                p.position_sigma_m,
                p.altitude_sigma_m,
                p.velocity_sigma_mps,
                p.velocity_sigma_mps,
                p.velocity_sigma_mps,
                p.heading_sigma_rad,
                p.roll_pitch_sigma_rad,
                p.roll_pitch_sigma_rad,
            ]
        lat0, lon0, h0 = self._origin
        R_N, R_M = radii_of_curvature(lat0)
        c[GNSS_LAT0], c[GNSS_LON0], c[GNSS_H0] = lat0, lon0, h0
        # the scales of plant.geodesy.ned_to_geodetic (metres per radian at height h0)
        c[GNSS_M_PER_RAD_LAT] = R_M + h0
        c[GNSS_M_PER_RAD_LON] = (R_N + h0) * math.cos(lat0)
        self.constants = c
        """Packed float64 constants for :func:`gnss_kernel` (layout GNSS_*)."""
        self.noise = NoiseStream(rng if p.noise else None, 9)

    def in_outage(self, time_usec: int) -> bool:
        """True inside an outage window (start inclusive, end exclusive)."""
        if not self._outages_usec:
            return False
        return any(a <= time_usec < b for a, b in self._outages_usec)

    def sample(self, time_usec: int, s: np.ndarray) -> GnssReading:
        """The GNSS/INS reading for plant state ``s`` (14,) at ``time_usec`` [us]."""
        block, row = self.noise.next_row()
        out = np.empty(GNSS_N_OUT)
        gnss_kernel(s, self.constants, block, row, out)
        lat, lon, alt, sog, cog, psi, phi, theta = out[:GNSS_OUT_VEL].tolist()
        # tuple.__new__: skips the NamedTuple's Python-level __new__ on this hot path
        return tuple.__new__(
            GnssReading, (time_usec, lat, lon, alt, out[GNSS_OUT_VEL:], sog, cog, psi, phi, theta)
        )
