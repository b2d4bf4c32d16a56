"""Flat-Earth conversion between local NED and WGS-84 geodetic coordinates.

The plant reports GNSS positions as latitude/longitude, the autopilot and the ground station
turn them back into the local NED frame of the scenario origin; all three import these two
functions so that the round trip is exact.

Method: Fossen (2011), *Handbook of Marine Craft Hydrodynamics and Motion Control*,
Sec. 2.1.2 "flat Earth navigation" (MSS ``flat2llh``/``llh2flat``): the Earth is replaced by
its tangent plane at the origin, scaled with the WGS-84 radii of curvature at the origin
latitude, the prime vertical radius R_N and the meridian radius R_M. Unlike the MSS listing,
the origin height h0 is added to both radii (the scale of a parallel/meridian at height h0);
the difference is h0 / R ~ 1e-7 relative. The map is linear, so the round trip is exact to
rounding; against the true ellipsoid it errs by about d^2 tan(mu0) / R (a few metres at 5 km
north-east of an origin at 63 deg N), which does not matter as long as every program uses the
same map. Not for use near the poles.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit

WGS84_A_M = 6378137.0
"""WGS-84 semi-major axis a [m]."""
WGS84_F = 1.0 / 298.257223563
"""WGS-84 flattening f [-]."""
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
"""WGS-84 first eccentricity squared e^2 = f (2 - f) [-]."""

_TWO_PI = 2.0 * math.pi
_MAX_LAT_RAD = math.radians(89.0)


def radii_of_curvature(lat_rad: float) -> tuple[float, float]:
    """WGS-84 radii of curvature at a latitude.

    Parameters
    ----------
    lat_rad : float
        Geodetic latitude [rad], in [-pi/2, pi/2].

    Returns
    -------
    R_N : float
        Prime vertical radius of curvature [m], a / sqrt(1 - e^2 sin^2 mu).
    R_M : float
        Meridian radius of curvature [m], R_N (1 - e^2) / (1 - e^2 sin^2 mu).
    """
    s2 = math.sin(lat_rad) ** 2
    R_N = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * s2)
    R_M = R_N * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * s2)
    return R_N, R_M


def _check_origin(lat0_rad: float, lon0_rad: float, h0_m: float) -> None:
    if not (math.isfinite(lat0_rad) and abs(lat0_rad) <= _MAX_LAT_RAD):
        raise ValueError(
            f"lat0_rad: expected a finite latitude within +-89 deg (flat Earth is invalid near "
            f"the poles), got {lat0_rad!r}"
        )
    if not math.isfinite(lon0_rad):
        raise ValueError(f"lon0_rad: expected a finite longitude, got {lon0_rad!r}")
    if not math.isfinite(h0_m):
        raise ValueError(f"h0_m: expected a finite height, got {h0_m!r}")


@functools.lru_cache(maxsize=16)
def _scales(lat0_rad: float, lon0_rad: float, h0_m: float) -> tuple[float, float]:
    """Metres per radian of latitude and of longitude at the origin (checked once per origin)."""
    _check_origin(lat0_rad, lon0_rad, h0_m)
    R_N, R_M = radii_of_curvature(lat0_rad)
    return R_M + h0_m, (R_N + h0_m) * math.cos(lat0_rad)


def metres_per_radian(lat0_rad: float, lon0_rad: float, h0_m: float) -> tuple[float, float]:
    """Metres per radian of latitude and of longitude [m/rad] at the origin (latitude,
    longitude [rad], height [m]): the scales :func:`geodetic_to_ned` multiplies by."""
    return _scales(lat0_rad, lon0_rad, h0_m)


def _wrap_pi_scalar(angle: float) -> float:
    if -math.pi < angle <= math.pi:
        return angle
    return math.pi - (math.pi - angle) % _TWO_PI


#: :func:`wrap_pi` compiled, for the plant's numba kernels (the same source, the same floats).
wrap_pi_kernel = njit(cache=True)(_wrap_pi_scalar)


def wrap_pi(angle: float | np.ndarray) -> float | np.ndarray:
    """The plant's angle wrap: to (-pi, pi] [rad]; angles already inside are returned bit for bit.

    Parameters
    ----------
    angle : float or ndarray
        Any finite angle(s) [rad].

    Returns
    -------
    float or ndarray
        The same angle(s) in (-pi, pi] (-pi becomes +pi), a float for a float.
    """
    if isinstance(angle, float):
        return _wrap_pi_scalar(angle)
    angle = np.asarray(angle, dtype=np.float64)
    inside = (angle > -math.pi) & (angle <= math.pi)
    return np.where(inside, angle, math.pi - (math.pi - angle) % _TWO_PI)


def ned_to_geodetic(
    x_n: float | np.ndarray,
    y_e: float | np.ndarray,
    z_d: float | np.ndarray,
    lat0_rad: float,
    lon0_rad: float,
    h0_m: float,
):
    """Local NED position to WGS-84 latitude, longitude and height (flat Earth).

    Parameters
    ----------
    x_n, y_e, z_d : float or ndarray
        Position north, east and down of the origin [m], NED frame.
    lat0_rad, lon0_rad : float
        Geodetic latitude and longitude of the origin [rad]; latitude within +-89 deg.
    h0_m : float
        Height of the origin above the ellipsoid/MSL datum [m], positive up.

    Returns
    -------
    lat_rad : float or ndarray
        Latitude [rad].
    lon_rad : float or ndarray
        Longitude [rad], wrapped to (-pi, pi].
    h_m : float or ndarray
        Height [m], positive up (h0 - z_d).
    """
    m_per_rad_lat, m_per_rad_lon = _scales(lat0_rad, lon0_rad, h0_m)
    lat = lat0_rad + x_n / m_per_rad_lat
    lon = wrap_pi(lon0_rad + y_e / m_per_rad_lon)
    return lat, lon, h0_m - z_d


def geodetic_to_ned(
    lat_rad: float | np.ndarray,
    lon_rad: float | np.ndarray,
    h_m: float | np.ndarray,
    lat0_rad: float,
    lon0_rad: float,
    h0_m: float,
):
    """WGS-84 latitude, longitude and height to local NED position (flat Earth).

    The exact inverse of :func:`ned_to_geodetic`.

    Parameters
    ----------
    lat_rad, lon_rad : float or ndarray
        Geodetic latitude and longitude [rad]; the longitude difference to the origin is
        wrapped, so positions across the antimeridian work.
    h_m : float or ndarray
        Height [m], positive up.
    lat0_rad, lon0_rad, h0_m : float
        Origin latitude, longitude [rad] and height [m].

    Returns
    -------
    x_n, y_e, z_d : float or ndarray
        Position north, east, down of the origin [m], NED frame.
    """
    m_per_rad_lat, m_per_rad_lon = _scales(lat0_rad, lon0_rad, h0_m)
    x_n = (lat_rad - lat0_rad) * m_per_rad_lat
    y_e = wrap_pi(lon_rad - lon0_rad) * m_per_rad_lon
    return x_n, y_e, h0_m - h_m
