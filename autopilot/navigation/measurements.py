"""Sensor measurements as the navigation filter receives them (thesis section 4.2).

The autopilot's MAVLink node turns the plant's HIL_SENSOR (IMU, 50 Hz), HIL_GPS (GNSS with
dual-antenna heading, 1-10 Hz) and ATTITUDE (INS roll/pitch, 10 Hz) messages into these value
objects: SI units, radians, local NED metres about the scenario origin (the node does the
lat/lon -> NED conversion with ``plant.geodesy``), body frame FRD. Their noise is the one of
Table 4.1 (Ellipse RTK GNSS: position 2 cm, velocity 0.03 m/s, heading < 0.2 deg, roll/pitch
0.1 deg) plus a MEMS IMU.

The value objects check shape and finiteness on construction so that a bad MAVLink field is
reported where it enters; the IMU arrays are checked for finiteness inside the predict kernel
(where it costs nothing) to keep the 50 Hz path cheap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


class MeasurementError(ValueError):
    """A measurement field has the wrong shape or a non-finite value."""


def _check_finite(name: str, value: float) -> None:
    if not math.isfinite(value):
        raise MeasurementError(f"{name} must be finite, got {value!r}")


_FLOAT64 = np.dtype(np.float64)


def _as_vector3(owner: object, name: str, value: object) -> None:
    # Fast path (50 Hz): a float64 ndarray of shape (3,) is kept as given. numpy's builtin
    # dtypes are singletons, so ``is`` is exact here; any other value takes the slow path.
    if type(value) is np.ndarray and value.dtype is _FLOAT64 and value.shape == (3,):
        return
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (3,):
        raise MeasurementError(f"{name} must have shape (3,), got shape {arr.shape}")
    object.__setattr__(owner, name, arr)


@dataclass(frozen=True, slots=True)
class ImuSample:
    """One IMU reading (HIL_SENSOR).

    Parameters
    ----------
    t_s : float
        Sample time [s], simulated time of the plant (``time_usec`` / 1e6).
    accel_b : ndarray, shape (3,)
        Specific force [m/s^2] in body FRD, gravity included: (0, 0, -g) at rest and level.
        Converted to a float64 array if given as a sequence.
    gyro_b : ndarray, shape (3,)
        Angular rate (p, q, r) [rad/s] in body FRD, positive by the right-hand rule.
    """

    t_s: float
    accel_b: NDArray[np.float64]
    gyro_b: NDArray[np.float64]

    def __post_init__(self) -> None:
        _check_finite("t_s", self.t_s)
        _as_vector3(self, "accel_b", self.accel_b)
        _as_vector3(self, "gyro_b", self.gyro_b)


@dataclass(frozen=True, slots=True)
class GnssSample:
    """One GNSS fix (HIL_GPS) in local NED metres.

    Parameters
    ----------
    t_s : float
        Fix time [s], simulated time of the plant.
    north_m, east_m, down_m : float
        Antenna position [m] in local NED about the scenario origin.
    vel_ned : ndarray, shape (3,)
        Velocity over ground [m/s] in NED.
    heading_rad : float or None
        Dual-antenna heading [rad], NED (0 north, positive clockwise seen from above), any
        value (wrapped by the filter); None when the receiver has no heading solution.
    """

    t_s: float
    north_m: float
    east_m: float
    down_m: float
    vel_ned: NDArray[np.float64]
    heading_rad: float | None = None

    def __post_init__(self) -> None:
        _check_finite("t_s", self.t_s)
        _check_finite("north_m", self.north_m)
        _check_finite("east_m", self.east_m)
        _check_finite("down_m", self.down_m)
        _as_vector3(self, "vel_ned", self.vel_ned)
        v_n, v_e, v_d = self.vel_ned.tolist()  # math on Python floats: 10x cheaper than numpy's
        if not (math.isfinite(v_n) and math.isfinite(v_e) and math.isfinite(v_d)):
            raise MeasurementError(f"vel_ned must be finite, got {self.vel_ned!r}")
        if self.heading_rad is not None:
            _check_finite("heading_rad", self.heading_rad)


@dataclass(frozen=True, slots=True)
class AttitudeSample:
    """Roll and pitch from the INS (ATTITUDE message).

    Parameters
    ----------
    t_s : float
        Sample time [s], simulated time of the plant.
    roll_rad : float
        Roll angle phi [rad], positive starboard down, in (-pi/2, pi/2) for a boat.
    pitch_rad : float
        Pitch angle theta [rad], positive bow up, in (-pi/2, pi/2).
    """

    t_s: float
    roll_rad: float
    pitch_rad: float

    def __post_init__(self) -> None:
        _check_finite("t_s", self.t_s)
        _check_finite("roll_rad", self.roll_rad)
        _check_finite("pitch_rad", self.pitch_rad)
        if abs(self.pitch_rad) >= 0.5 * math.pi:
            raise MeasurementError(
                f"pitch_rad must lie in (-pi/2, pi/2) (Euler singularity), got {self.pitch_rad!r}"
            )
