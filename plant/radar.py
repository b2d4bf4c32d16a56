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
normal error of ``range_sigma_m`` on each return, from the radar's own Generator, added before
the clamping and the rounding to centimetres. Every scan uses one row of 72 standard normals
whether or not anything is seen (so the stream does not depend on the geometry); the rows are
drawn in blocks of ``NOISE_SCANS``, as the other sensors draw theirs, so that a scan in open
water costs no Generator call.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray
from pymavlink.dialects.v20 import common as mavlink2

__all__ = [
    "NOISE_SCANS",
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
_UINT16_MAX = 65535
NOISE_SCANS = 64
"""Scans per block of range noise drawn at once."""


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


@njit(cache=True)
def _sector_ranges_kernel(north_m, east_m, psi_rad, centres_ne, radii_m, range_m, out):
    """:func:`sector_ranges_m` into ``out`` (72,), which holds inf on entry: each circle
    visits only the sectors of its angular span."""
    w = SECTOR_WIDTH_RAD
    half = 0.5 * w
    for k in range(radii_m.size):
        R = radii_m[k]
        dn = centres_ne[k, 0] - north_m
        de = centres_ne[k, 1] - east_m
        d = math.hypot(dn, de)
        if d - R > range_m:
            continue
        if d <= R:
            out[:] = 0.0
            return
        beta = math.atan2(de, dn) - psi_rad  # bearing of the centre from the bow
        beta -= _TWO_PI * math.floor(beta / _TWO_PI)  # [0, 2 pi)
        alpha = math.asin(R / d)  # half the angular extent
        # sector i covers [(i - 1/2) w, (i + 1/2) w) and meets [beta - alpha, beta + alpha]
        first = math.floor((beta - alpha) / w - 0.5) + 1
        last = math.floor((beta + alpha) / w + 0.5)
        for i in range(first, last + 1):
            offset = i * w - beta
            delta = 0.0 if -half < offset <= half else abs(offset) - half
            if delta > alpha:
                continue
            s = d * math.sin(delta)
            r = d * math.cos(delta) - math.sqrt(max(R * R - s * s, 0.0))  # ray-circle
            j = i % SECTORS
            if r <= range_m and r < out[j]:
                out[j] = r  # occlusion: the nearest return of the sector


@njit(cache=True)
def _centimetres_kernel(r, noise, sigma_m, min_cm, max_cm, out):
    """Ranges r [m] (inf: nothing seen) plus sigma * noise, as OBSTACLE_DISTANCE distances
    [cm] into ``out``: clamped to [min_cm, max_cm], max_cm + 1 where nothing is seen."""
    for i in range(r.size):
        if math.isinf(r[i]):
            out[i] = max_cm + 1
        else:
            cm = round((r[i] + sigma_m * noise[i]) * 100.0)
            out[i] = min(max(cm, min_cm), max_cm)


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
    centres = np.ascontiguousarray(centres_ne, dtype=np.float64).reshape(-1, 2)
    radii = np.ascontiguousarray(radii_m, dtype=np.float64).reshape(-1)
    _sector_ranges_kernel(
        float(north_m), float(east_m), float(psi_rad), centres, radii, float(range_m), out
    )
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
        self._noise = np.zeros((NOISE_SCANS, SECTORS))
        self._row = NOISE_SCANS  # the first scan draws the first block
        self._ranges = np.empty(SECTORS)
        self._cm = np.empty(SECTORS, dtype=np.int64)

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
        noise = self._noise[0]  # zeros without noise
        if self._rng is not None:
            if self._row == NOISE_SCANS:
                self._rng.standard_normal(out=self._noise)
                self._row = 0
            noise = self._noise[self._row]
            self._row += 1
        if len(radii_m) == 0:  # open water
            return RadarScan(int(time_usec), self._nothing, self._min_cm, self._max_cm)
        r = self._ranges
        r.fill(np.inf)
        _sector_ranges_kernel(north_m, east_m, psi_rad, centres_ne, radii_m, self.params.range_m, r)
        sigma = self.params.range_sigma_m if self._rng is not None else 0.0
        _centimetres_kernel(r, noise, sigma, self._min_cm, self._max_cm, self._cm)
        return RadarScan(int(time_usec), tuple(self._cm.tolist()), self._min_cm, self._max_cm)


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
