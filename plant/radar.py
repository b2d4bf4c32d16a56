"""The boat's radar: ranges to the world's obstacle circles per 5-degree sector.

The thesis (3.4, 4.7) gives the autopilot circular obstacles it must detect while it sails;
the plant measures them as a scanning radar would and reports each scan as MAVLink
OBSTACLE_DISTANCE (common.xml id 330) on the HIL link:

- 72 sectors in MAV_FRAME_BODY_FRD, ``increment = 0``, ``increment_f = 5`` deg,
  ``angle_offset = 0``: sector i is centred on bearing i * 5 deg clockwise from the bow and
  covers relative bearings [i*5 - 2.5, i*5 + 2.5) deg;
- ``distances[i]``: the nearest obstacle surface in the sector [cm], clamped to
  [min_distance, max_distance]; ``max_distance + 1`` where nothing is seen within range;
- ``sensor_type = MAV_DISTANCE_SENSOR_RADAR``, ``time_usec`` = plant time.

Geometry (exact for circles in the horizontal plane; the boat at p with heading psi, a circle
of centre c and radius R at distance d = |c - p| > R): the circle spans the relative bearings
beta +- alpha with beta = atan2(c_e - p_e, c_n - p_n) - psi and alpha = asin(R / d). It covers
every sector whose interval meets that span; in a covered sector the nearest surface lies on
the ray of the sector closest to beta, at offset delta from beta:

    r(delta) = d cos(delta) - sqrt(R^2 - d^2 sin^2(delta))       (ray-circle intersection)

so r = d - R when beta falls in the sector, and d cos(alpha) (the tangent point) at its edge.
Occlusion: a sector reports its nearest return, so a nearer obstacle hides what is behind it.
A boat inside a circle sees it at range 0 (min_distance) in every sector. Range noise: a
normal error of ``range_sigma_m`` on each return, from the radar's own Generator (one block
of 72 standard normals per scan, drawn whether or not anything is seen, so the stream does
not depend on the geometry), added before the clamping and the rounding to centimetres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from pymavlink.dialects.v20 import common as mavlink2

__all__ = [
    "SECTORS",
    "SECTOR_WIDTH_RAD",
    "Radar",
    "RadarParameterError",
    "RadarParameters",
    "RadarScan",
    "obstacle_distance_message",
    "sector_ranges_m",
]

SECTORS = 72
"""Sectors of a scan (OBSTACLE_DISTANCE.distances)."""
SECTOR_WIDTH_RAD = 2.0 * math.pi / SECTORS
"""Angular width of a sector: 5 deg [rad]."""
_SECTOR_WIDTH_DEG = 360.0 / SECTORS
_TWO_PI = 2.0 * math.pi
_CENTRES = np.arange(SECTORS) * SECTOR_WIDTH_RAD  # sector centres, relative bearing [rad]
_UINT16_MAX = 65535


class RadarParameterError(ValueError):
    """A radar parameter is out of range; the message names it."""


@dataclass(frozen=True)
class RadarParameters:
    """The radar of a scenario's ``[radar]`` section.

    Attributes
    ----------
    enabled : bool
        False: the plant sends no OBSTACLE_DISTANCE.
    rate_hz : float
        Scans per second [Hz], > 0; its period must be a whole number of plant steps (5 Hz).
    range_m : float
        Largest range reported, max_distance [m], in (min_range_m, 655.34] (50 m).
    min_range_m : float
        Smallest range reported, min_distance [m], >= 0 (0.5 m).
    range_sigma_m : float
        1-sigma of the range error of each return [m], >= 0 (0.1 m).
    """

    enabled: bool = True
    rate_hz: float = 5.0
    range_m: float = 50.0
    min_range_m: float = 0.5
    range_sigma_m: float = 0.1

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise RadarParameterError(f"enabled: expected a bool, got {self.enabled!r}")
        for name in ("rate_hz", "range_m", "min_range_m", "range_sigma_m"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise RadarParameterError(f"{name}: expected a finite number, got {value!r}")
        if self.rate_hz <= 0.0:
            raise RadarParameterError(f"rate_hz: expected > 0 Hz, got {self.rate_hz!r}")
        if self.min_range_m < 0.0:
            raise RadarParameterError(f"min_range_m: expected >= 0 m, got {self.min_range_m!r}")
        if not self.min_range_m < self.range_m <= (_UINT16_MAX - 1) / 100.0 - 0.01:
            raise RadarParameterError(
                f"range_m: expected min_range_m = {self.min_range_m!r} < range_m <= 655.33 m "
                f"(uint16 cm, max_distance + 1 meaning nothing seen), got {self.range_m!r}"
            )
        if self.range_sigma_m < 0.0:
            raise RadarParameterError(f"range_sigma_m: expected >= 0 m, got {self.range_sigma_m!r}")

    @property
    def min_distance_cm(self) -> int:
        """OBSTACLE_DISTANCE.min_distance [cm]."""
        return round(self.min_range_m * 100.0)

    @property
    def max_distance_cm(self) -> int:
        """OBSTACLE_DISTANCE.max_distance [cm]."""
        return round(self.range_m * 100.0)


class RadarScan(NamedTuple):
    """One scan.

    Attributes
    ----------
    time_usec : int
        Plant time of the scan [us].
    distances_cm : tuple of int
        72 ranges [cm]: sector i at relative bearing i * 5 deg clockwise from the bow;
        max_distance_cm + 1 where nothing is seen.
    min_distance_cm, max_distance_cm : int
        The radar's limits [cm].
    """

    time_usec: int
    distances_cm: tuple[int, ...]
    min_distance_cm: int
    max_distance_cm: int


def sector_ranges_m(
    north_m: float,
    east_m: float,
    psi_rad: float,
    centres_ne: NDArray[np.float64],
    radii_m: NDArray[np.float64],
    range_m: float,
) -> NDArray[np.float64]:
    """Nearest obstacle surface per sector [m], inf where none within ``range_m``.

    Parameters
    ----------
    north_m, east_m : float
        Radar (boat) position [m], NED.
    psi_rad : float
        Heading [rad], NED, any value.
    centres_ne : ndarray, shape (K, 2)
        Obstacle centres (north, east) [m].
    radii_m : ndarray, shape (K,)
        Obstacle radii [m], > 0.
    range_m : float
        Radar range [m], > 0: returns beyond it are not seen.

    Returns
    -------
    ndarray, shape (72,)
        Range of sector i (relative bearing i * 5 deg clockwise from the bow) [m]; 0 in
        every sector when the radar is inside a circle.
    """
    out = np.full(SECTORS, np.inf)
    if len(radii_m) == 0:
        return out
    dn = centres_ne[:, 0] - north_m
    de = centres_ne[:, 1] - east_m
    d = np.hypot(dn, de)
    near = d - radii_m <= range_m
    if not np.any(near):
        return out
    if np.any(d[near] <= radii_m[near]):
        return np.zeros(SECTORS)
    d, R = d[near], radii_m[near]
    beta = np.arctan2(de[near], dn[near]) - psi_rad  # bearing of the centre from the bow
    alpha = np.arcsin(R / d)  # half the angular extent
    # offset of each sector's centre from beta, wrapped to [-pi, pi): (K, 72)
    offset = np.mod(_CENTRES[None, :] - beta[:, None] + math.pi, _TWO_PI) - math.pi
    # the sector's ray nearest beta: beta itself when it lies in [centre - w/2, centre + w/2)
    half = 0.5 * SECTOR_WIDTH_RAD
    inside = (offset > -half) & (offset <= half)
    delta = np.where(inside, 0.0, np.abs(offset) - half)
    covered = delta <= alpha[:, None]
    s = np.sin(delta)
    root = np.sqrt(np.maximum(R[:, None] ** 2 - (d[:, None] * s) ** 2, 0.0))
    r = np.where(covered, d[:, None] * np.cos(delta) - root, np.inf)
    r = np.min(r, axis=0)  # occlusion: the nearest return of each sector
    out[r <= range_m] = r[r <= range_m]
    return out


class Radar:
    """The radar of one run: scans the obstacle circles and adds its range noise.

    Parameters
    ----------
    params : RadarParameters
        Range, limits and noise.
    rng : numpy.random.Generator or None
        Source of the range noise; None (or range_sigma_m = 0): exact ranges.
    """

    def __init__(self, params: RadarParameters, rng: np.random.Generator | None) -> None:
        self.params = params
        self._rng = rng if params.range_sigma_m > 0.0 else None
        self._min_cm = params.min_distance_cm
        self._max_cm = params.max_distance_cm
        self._nothing = (self._max_cm + 1,) * SECTORS

    def scan(
        self,
        time_usec: int,
        north_m: float,
        east_m: float,
        psi_rad: float,
        centres_ne: NDArray[np.float64],
        radii_m: NDArray[np.float64],
    ) -> RadarScan:
        """One scan from the boat's true pose among the circles (see the module docstring).

        Parameters
        ----------
        time_usec : int
            Plant time [us].
        north_m, east_m, psi_rad : float
            True position [m] (NED) and heading [rad].
        centres_ne, radii_m : ndarray
            Obstacle centres (K, 2) [m] at this time and radii (K,) [m].
        """
        p = self.params
        noise = None if self._rng is None else self._rng.standard_normal(SECTORS)
        r = sector_ranges_m(north_m, east_m, psi_rad, centres_ne, radii_m, p.range_m)
        seen = np.isfinite(r)
        if not seen.any():
            distances = self._nothing
        else:
            if noise is not None:
                r = r + p.range_sigma_m * noise
            cm = np.clip(np.round(np.where(seen, r, 0.0) * 100.0), self._min_cm, self._max_cm)
            distances = tuple(np.where(seen, cm, self._max_cm + 1).astype(int).tolist())
        return RadarScan(int(time_usec), distances, self._min_cm, self._max_cm)


def obstacle_distance_message(scan: RadarScan) -> mavlink2.MAVLink_obstacle_distance_message:
    """OBSTACLE_DISTANCE of one scan: radar, MAV_FRAME_BODY_FRD, 72 sectors of 5 deg from the
    bow (increment 0, increment_f 5.0, angle_offset 0.0), distances in cm."""
    # time_usec, sensor_type, distances, increment, min_distance, max_distance, increment_f,
    # angle_offset, frame (dialect order)
    return mavlink2.MAVLink_obstacle_distance_message(
        scan.time_usec,
        mavlink2.MAV_DISTANCE_SENSOR_RADAR,
        list(scan.distances_cm),
        0,
        scan.min_distance_cm,
        scan.max_distance_cm,
        _SECTOR_WIDTH_DEG,
        0.0,
        mavlink2.MAV_FRAME_BODY_FRD,
    )
