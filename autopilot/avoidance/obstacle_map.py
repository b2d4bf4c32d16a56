"""The autopilot's picture of the obstacles: circles estimated from radar returns over time,
and the fence's exclusion zones and inclusion boundary, in local NED metres.

Radar (OBSTACLE_DISTANCE, MAV_FRAME_BODY_FRD): sector i is centred on the bearing i * increment
clockwise from the bow, distances in metres here (the node converts from cm); a distance at or
beyond the maximum range means nothing seen. A scan becomes detections:

1. runs of adjacent sectors (the run may wrap past the bow) whose returns differ by less than
   ``GAP_M`` (or ``GAP_FRACTION`` of the range) are one object; a run wider than
   ``MAX_RUN_SECTORS`` (half the horizon) is cut into pieces (a wall as a row of circles);
2. a run of n sectors of width w seen at nearest range d gives a first circle whose edges lie
   inside its outer sectors: half-angle alpha = (n - 1) w / 2 (the midpoint of what the run
   allows; w / 4 for a single sector), radius r = d sin(alpha) / (1 - sin(alpha)) (the circle
   tangent to both edge rays with its near side at d), centre at d + r along the run's mean
   bearing; and its returns are points on the object's surface, each placed at its sector's
   centre bearing (outside a circle whose nearest point in the sector lies on the ray closest
   to its centre: a bias to the safe side) and converted to NED with the estimated pose.

Detections are associated with the nearest track whose circle they overlap (with ``GATE_M``
to spare). A track keeps the surface points of its last ``POINT_SCANS`` scans, moved to the
present with its velocity, and fits a circle to them by least squares (the algebraic fit, then
Gauss-Newton on the geometric distances). The fit is the estimate once the points span an arc
of ``FIT_MIN_ARC_RAD`` about its centre, lie on it to ``FIT_MAX_RMS_M`` and it subtends, seen
from the boat, no more than the latest run's sectors (plus one each side) from near enough that
half a sector there is at most ``FIT_SECTOR_FRACTION`` of its radius; otherwise the running
means of the first circles are. The radius is never less than half the chord of the
latest run (its two ends lie on the object) and carries ``RADIUS_MARGIN_M`` for the bearing
quantisation: a circle seen up close fills many sectors, and its estimate must not shrink as
the boat nears it. The velocity is the least-squares slope of the centres of the last
``VELOCITY_WINDOW`` detections (a fitted centre drifts as its points change), zero below
``STATIC_SPEED_MPS`` (so that bearing noise does not make a rock drift) and zero when the
centres lie off their line by more than ``VELOCITY_MAX_RMS_M`` (an estimate that jumped is no
motion); the confidence is 1 - 2^-hits. A track whose centre lies inside a larger track's
circle is the same object seen in pieces (unless both were seen apart in the latest scan): its
points join the other's; tracks not seen for
``FORGET_S`` are dropped.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numba import njit

#: Returns closer than this [m] (or this fraction of the range) belong to one object.
GAP_M = 1.0
GAP_FRACTION = 0.15
#: Widest run of sectors taken as one circle (half the horizon).
MAX_RUN_SECTORS = 36
#: Association gate beyond the two circles' radii [m].
GATE_M = 2.0
#: Weight of a new detection in the running means of centre and radius.
GAIN = 0.3
#: Centres kept for the velocity estimate, and the fewest used.
VELOCITY_WINDOW = 20
VELOCITY_MIN_SAMPLES = 10
#: A track slower than this is static [m/s]: the estimated centre of a rock wanders by some
#: tenths of a m/s as its range and the sectors it fills change; slower movers are caught by
#: the replans of a route that became blocked.
STATIC_SPEED_MPS = 0.5
#: Centres further than this RMS [m] from their straight line are an estimate that jumped
#: (two objects seen as one, then apart), not a motion: the velocity stays zero.
VELOCITY_MAX_RMS_M = 0.5
#: Scans whose surface points a track keeps for its circle fit.
POINT_SCANS = 25
#: A fit counts once its points span this arc about its centre [rad] and lie on it to this
#: RMS [m] (the radar's range noise is a tenth of that).
FIT_MIN_ARC_RAD = math.radians(60.0)
FIT_MAX_RMS_M = 0.3
FIT_MIN_POINTS = 6
#: ... and once half a sector at the circle's range is at most this fraction of its radius.
FIT_SECTOR_FRACTION = 0.25
#: Added to every estimated radius [m]: the bearing of a return is known to its sector only.
RADIUS_MARGIN_M = 0.25
#: Confidence a track needs to count as an obstacle (two detections).
MIN_CONFIDENCE = 0.75
#: A track unseen for this long is dropped [s].
FORGET_S = 30.0
#: At most this many radar tracks (the oldest unseen dropped first).
MAX_TRACKS = 32


@dataclass
class Track:
    """One obstacle seen by the radar: centre (north_m, east_m), radius_m, velocity [m/s]."""

    north_m: float
    east_m: float
    radius_m: float
    t_s: float
    hits: int = 1
    v_north_mps: float = 0.0
    v_east_mps: float = 0.0
    #: running mean of the detections' first circles (the estimate until a fit counts) [m]
    mean_radius_m: float = 0.0
    #: half the chord of the latest run [m], a lower bound of the radius
    half_chord_m: float = 0.0
    #: the latest run: the boat (north_m, east_m) and the widest half-angle [rad] a single
    #: circle filling its sectors can subtend, the sector width [rad]
    view: tuple[float, float, float, float] = (0.0, 0.0, math.pi, 0.0)
    history: deque = field(default_factory=lambda: deque(maxlen=VELOCITY_WINDOW))
    #: per scan, an array (k, 3) of surface points (t_s, north_m, east_m)
    points: deque = field(default_factory=lambda: deque(maxlen=POINT_SCANS))

    @property
    def confidence(self) -> float:
        """1 - 2^-hits, in (0, 1)."""
        return 1.0 - 0.5**self.hits


class Detection(NamedTuple):
    """One run of a scan: its first circle (bearing from the bow [rad, clockwise], range of
    the centre [m], radius [m]) and its returns (bearing from the bow [rad], range [m])."""

    bearing_rad: float
    range_m: float
    radius_m: float
    returns: np.ndarray


def detections(
    distances_m: np.ndarray,
    increment_rad: float,
    angle_offset_rad: float,
    max_range_m: float,
    min_range_m: float,
) -> list[Detection]:
    """The runs of one scan (see the module docstring); an empty ``distances_m`` is a scan
    that saw nothing."""
    if len(distances_m) == 0:
        return []
    d = np.asarray(distances_m, dtype=np.float64)
    n = len(d)
    valid = (d >= min_range_m) & (d < max_range_m)
    if not valid.any():
        return []
    full_circle = abs(n * increment_rad - 2.0 * math.pi) < 1e-6
    # start the walk after an empty sector so that a run across the bow stays whole
    start = 0
    if full_circle and valid.all():
        start = 0
    elif full_circle:
        start = int(np.flatnonzero(~valid)[0])
    runs: list[list[int]] = []
    current: list[int] = []
    for k in range(n):
        i = (start + k) % n if full_circle else k
        if not valid[i]:
            if current:
                runs.append(current)
            current = []
            continue
        if current:
            prev = d[current[-1]]
            near = (
                abs(d[i] - prev) <= max(GAP_M, GAP_FRACTION * min(d[i], prev))
                and len(current) < MAX_RUN_SECTORS
            )
            if not near:
                runs.append(current)
                current = []
        current.append(i)
    if current:
        runs.append(current)
    out = []
    for run in runs:
        d_near = float(min(d[i] for i in run))
        bearings = [angle_offset_rad + i * increment_rad for i in run]
        mean = math.atan2(sum(math.sin(b) for b in bearings), sum(math.cos(b) for b in bearings))
        alpha = min(max(len(run) - 1, 0.5) * 0.5 * increment_rad, math.radians(80.0))
        s = math.sin(alpha)
        radius = d_near * s / (1.0 - s)
        returns = np.column_stack((bearings, d[run]))
        out.append(Detection(mean, d_near + radius, radius, returns))
    return out


def fit_circle(points_ne: np.ndarray) -> tuple[float, float, float, float, float] | None:
    """Least-squares circle through points (k, 2) [m]: the algebraic (Kasa) fit, refined by
    Gauss-Newton on the geometric distances. Returns (north_m, east_m, radius_m, rms_m,
    arc_rad), arc_rad the angle the points span about the centre; None when degenerate."""
    if len(points_ne) < 3:
        return None
    fit = _fit_circle(np.ascontiguousarray(points_ne, dtype=np.float64))
    return None if math.isnan(fit[2]) else fit


@njit(cache=True)
def _fit_circle(p: np.ndarray) -> tuple[float, float, float, float, float]:
    """:func:`fit_circle` of at least 3 points (k, 2) [m], radius NaN when degenerate. Each
    sum and least-squares solve is numpy's own (means as ``mean``: the columns in order, a
    vector pairwise; the solves by LAPACK's SVD with numpy's default cut-off), so the fit is
    the same to the last bit as numpy's."""
    k = p.shape[0]
    none = (0.0, 0.0, np.nan, 0.0, 0.0)
    mean_n = 0.0
    mean_e = 0.0
    for i in range(k):
        mean_n += p[i, 0]
        mean_e += p[i, 1]
    mean_n /= k
    mean_e /= k
    x = p[:, 0] - mean_n
    y = p[:, 1] - mean_e
    a = np.empty((k, 3))
    a[:, 0] = x
    a[:, 1] = y
    a[:, 2] = 1.0
    rcond = np.finfo(np.float64).eps * max(k, 3)
    sol = np.linalg.lstsq(a, x * x + y * y, rcond)[0]
    cx, cy = 0.5 * sol[0], 0.5 * sol[1]
    r2 = sol[2] + cx * cx + cy * cy
    if not (math.isfinite(r2) and r2 > 0.0):
        return none
    r = math.sqrt(r2)
    j = np.empty((k, 3))
    residual = np.empty(k)
    for _ in range(5):
        for i in range(k):
            dx = x[i] - cx
            dy = y[i] - cy
            rho = math.hypot(dx, dy)
            if rho < 1e-9:
                return none
            j[i, 0] = -dx / rho
            j[i, 1] = -dy / rho
            j[i, 2] = -1.0
            residual[i] = -(rho - r)
        step = np.linalg.lstsq(j, residual, rcond)[0]
        cx, cy, r = cx + step[0], cy + step[1], r + step[2]
        if not (math.isfinite(r) and r > 0.0 and math.isfinite(cx) and math.isfinite(cy)):
            return none
    angles = np.empty(k)
    for i in range(k):
        dx = x[i] - cx
        dy = y[i] - cy
        d = math.hypot(dx, dy) - r
        residual[i] = d * d
        angles[i] = math.atan2(dy, dx)
    rms = math.sqrt(_pairwise_sum(residual) / k)
    angles.sort()
    widest = angles[0] + 2.0 * math.pi - angles[k - 1]
    for i in range(1, k):
        widest = max(widest, angles[i] - angles[i - 1])
    return cx + mean_n, cy + mean_e, r, rms, 2.0 * math.pi - widest


@njit(cache=True)
def _pairwise_sum(a: np.ndarray) -> float:
    """The sum of the vector ``a`` as numpy adds a contiguous vector, so that a mean here
    equals ``numpy.mean``: blocks of at most 128 in eight running sums, a longer stretch
    halved (at a multiple of 8) and its halves' sums added. The halving runs on an explicit
    stack: a cached recursive kernel does not load back."""
    lo = np.empty(64, dtype=np.int64)
    n = np.empty(64, dtype=np.int64)
    left_done = np.zeros(64, dtype=np.bool_)
    left = np.empty(64)
    top = 0
    lo[0], n[0], left_done[0] = 0, a.shape[0], False
    while True:
        if n[top] > 128:  # descend into the left half
            half = n[top] // 2
            half -= half % 8
            lo[top + 1], n[top + 1], left_done[top + 1] = lo[top], half, False
            top += 1
            continue
        total = _block_sum(a, lo[top], n[top])
        top -= 1
        while top >= 0 and left_done[top]:  # both halves of this stretch are summed
            total = left[top] + total
            top -= 1
        if top < 0:
            return total
        left[top], left_done[top] = total, True  # now its right half
        half = n[top] // 2
        half -= half % 8
        lo[top + 1], n[top + 1], left_done[top + 1] = lo[top] + half, n[top] - half, False
        top += 1


@njit(cache=True)
def _block_sum(a: np.ndarray, lo: int, n: int) -> float:
    """numpy's sum of a[lo:lo + n] for n <= 128: eight running sums from n = 8 on."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r = a[lo : lo + 8].copy()
    i = 8
    while i < n - n % 8:
        for q in range(8):
            r[q] += a[lo + i + q]
        i += 8
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


class ObstacleMap:
    """Radar tracks and fence geometry (local NED [m])."""

    def __init__(self) -> None:
        self.tracks: list[Track] = []
        self.scans = 0
        self.fence_circles = np.zeros((0, 3))  # exclusion discs (north_m, east_m, radius_m)
        self.exclusion_polygons: tuple[np.ndarray, ...] = ()
        self.inclusion_polygons: tuple[np.ndarray, ...] = ()

    @property
    def has_fence(self) -> bool:
        """True when a fence zone or boundary is stored."""
        return bool(len(self.fence_circles) or self.exclusion_polygons or self.inclusion_polygons)

    @property
    def empty(self) -> bool:
        """Nothing known: no fence, no radar scan yet."""
        return not self.has_fence and self.scans == 0

    def set_fence(
        self,
        circles: np.ndarray,
        exclusion_polygons: tuple[np.ndarray, ...],
        inclusion_polygons: tuple[np.ndarray, ...],
    ) -> None:
        """Replace the fence: exclusion discs (k, 3) and polygons (m, 2) [m], local NED."""
        self.fence_circles = np.asarray(circles, dtype=np.float64).reshape(-1, 3)
        self.exclusion_polygons = tuple(exclusion_polygons)
        self.inclusion_polygons = tuple(inclusion_polygons)

    def add_scan(
        self,
        t_s: float,
        north_m: float,
        east_m: float,
        psi_rad: float,
        distances_m: np.ndarray,
        increment_rad: float,
        angle_offset_rad: float,
        max_range_m: float,
        min_range_m: float,
    ) -> bool:
        """One radar scan from the boat at (north_m, east_m) with heading psi_rad [rad];
        True when it saw something."""
        self.scans += 1
        found = detections(distances_m, increment_rad, angle_offset_rad, max_range_m, min_range_m)
        updated: list[Track] = []
        for det in found:
            b = psi_rad + det.bearing_rad
            bearings = psi_rad + det.returns[:, 0]
            points = np.column_stack(
                (
                    np.full(len(bearings), t_s),
                    north_m + det.returns[:, 1] * np.cos(bearings),
                    east_m + det.returns[:, 1] * np.sin(bearings),
                )
            )
            track = self._associate(
                t_s,
                north_m + det.range_m * math.cos(b),
                east_m + det.range_m * math.sin(b),
                det.radius_m,
                points,
                updated,
            )
            half = (len(det.returns) + 2) * 0.5 * increment_rad
            track.view = (north_m, east_m, half, increment_rad)
            updated.append(track)
        for track in updated:
            _estimate(track, t_s)
        if found:
            self._merge_overlapping(t_s, updated)
        if self.tracks:
            self.tracks = [tr for tr in self.tracks if t_s - tr.t_s <= FORGET_S]
        return bool(found)

    def _merge_overlapping(self, t_s: float, seen: list[Track]) -> None:
        """A track whose centre lies inside a larger track's circle is the same object seen
        in pieces: its points join the larger one's; unless both were seen apart in the
        latest scan (two objects)."""
        tracks = sorted(self.tracks, key=lambda tr: -tr.radius_m)
        kept: list[Track] = []
        for tr in tracks:
            into = next(
                (
                    k
                    for k in kept
                    if math.hypot(tr.north_m - k.north_m, tr.east_m - k.east_m) < k.radius_m
                    and not (tr in seen and k in seen)
                ),
                None,
            )
            if into is None:
                kept.append(tr)
                continue
            into.points.extend(tr.points)
            into.hits += tr.hits
            into.t_s = max(into.t_s, tr.t_s)
            _estimate(into, t_s)
        self.tracks = kept

    def _associate(
        self, t_s: float, n: float, e: float, r: float, points: np.ndarray, taken: list[Track]
    ) -> Track:
        """The track the detection updates, or a new one; a track ``taken`` by another run of
        the same scan is another object."""
        best = None
        best_d = math.inf
        for tr in self.tracks:
            if tr in taken:
                continue
            dt = t_s - tr.t_s
            d = math.hypot(n - tr.north_m - tr.v_north_mps * dt, e - tr.east_m - tr.v_east_mps * dt)
            if d <= tr.radius_m + r + GATE_M and d < best_d:
                best, best_d = tr, d
        chord = 0.5 * math.hypot(points[-1, 1] - points[0, 1], points[-1, 2] - points[0, 2])
        if best is None:
            if len(self.tracks) >= MAX_TRACKS:
                self.tracks.sort(key=lambda tr: tr.t_s)
                del self.tracks[0]
            tr = Track(n, e, r, t_s, mean_radius_m=r, half_chord_m=chord)
            tr.history.append((t_s, n, e))
            tr.points.append(points)
            self.tracks.append(tr)
            return tr
        tr = best
        dt = t_s - tr.t_s
        pn = tr.north_m + tr.v_north_mps * dt
        pe = tr.east_m + tr.v_east_mps * dt
        tr.north_m = pn + GAIN * (n - pn)
        tr.east_m = pe + GAIN * (e - pe)
        tr.mean_radius_m += GAIN * (r - tr.mean_radius_m)
        tr.half_chord_m = chord if tr.t_s < t_s else max(tr.half_chord_m, chord)
        tr.t_s = t_s
        tr.hits += 1
        tr.points.append(points)
        tr.history.append((t_s, n, e))
        return tr

    def circles(self, t_s: float) -> np.ndarray:
        """Obstacles now, shape (k, 6): (north_m, east_m, radius_m, confidence, v_north_mps,
        v_east_mps); the fence's exclusion discs first (confidence 1), then the radar tracks
        with confidence >= MIN_CONFIDENCE, their centres moved to ``t_s`` [s]."""
        rows = [(n, e, r, 1.0, 0.0, 0.0) for n, e, r in self.fence_circles]
        for tr in self.tracks:
            if tr.confidence >= MIN_CONFIDENCE:
                dt = t_s - tr.t_s
                rows.append(
                    (
                        tr.north_m + tr.v_north_mps * dt,
                        tr.east_m + tr.v_east_mps * dt,
                        tr.radius_m,
                        tr.confidence,
                        tr.v_north_mps,
                        tr.v_east_mps,
                    )
                )
        return np.array(rows, dtype=np.float64).reshape(-1, 6)


def _estimate(tr: Track, t_s: float) -> None:
    """The track's circle and velocity after the scan at ``t_s`` [s]: the fit of its points
    moved to ``t_s`` with its velocity once it counts, else the running means; then the
    velocity from the centres."""
    pts = np.concatenate(tr.points)
    age = t_s - pts[:, 0]
    ne = np.column_stack((pts[:, 1] + tr.v_north_mps * age, pts[:, 2] + tr.v_east_mps * age))
    fit = fit_circle(ne) if len(ne) >= FIT_MIN_POINTS else None
    radius = tr.mean_radius_m
    if fit is not None and fit[3] <= FIT_MAX_RMS_M and fit[4] >= FIT_MIN_ARC_RAD:
        # the fit must look from the boat no wider than the latest run (two objects seen as
        # one from afar and apart up close fit one large circle that the scan contradicts)
        # and be near enough that a sector is narrow beside the circle
        d = math.hypot(fit[0] - tr.view[0], fit[1] - tr.view[1])
        if (
            d > fit[2]
            and math.asin(fit[2] / d) <= tr.view[2]
            and d * math.sin(0.5 * tr.view[3]) <= FIT_SECTOR_FRACTION * fit[2]
        ):
            tr.north_m, tr.east_m, radius = fit[0], fit[1], fit[2]
    tr.radius_m = max(radius, tr.half_chord_m) + RADIUS_MARGIN_M
    if len(tr.history) >= VELOCITY_MIN_SAMPLES:
        h = np.array(tr.history)
        t = h[:, 0] - h[:, 0].mean()
        denominator = float(t @ t)
        if denominator > 0.0:
            vn = float(t @ (h[:, 1] - h[:, 1].mean())) / denominator
            ve = float(t @ (h[:, 2] - h[:, 2].mean())) / denominator
            off_n = h[:, 1] - h[:, 1].mean() - vn * t
            off_e = h[:, 2] - h[:, 2].mean() - ve * t
            if (
                math.hypot(vn, ve) < STATIC_SPEED_MPS
                or float(np.sqrt(np.mean(off_n**2 + off_e**2))) > VELOCITY_MAX_RMS_M
            ):
                vn = ve = 0.0
            tr.v_north_mps, tr.v_east_mps = vn, ve
