"""The autopilot's picture of the obstacles: circles estimated from radar returns over time,
and the fence's exclusion zones and inclusion boundary, in local NED metres.

Radar (OBSTACLE_DISTANCE, MAV_FRAME_BODY_FRD): sector i is centred on the bearing i * increment
clockwise from the bow, distances in metres here (the node converts from cm); a distance at or
beyond the maximum range means nothing seen. A scan becomes detections:

1. runs of adjacent sectors (the run may wrap past the bow) whose returns differ by less than
   ``GAP_M`` (or ``GAP_FRACTION`` of the range) are one object; a run wider than
   ``MAX_RUN_SECTORS`` is cut into pieces (a wall as a row of circles);
2. a run of n sectors of width w seen at nearest range d is a circle whose edges lie inside its
   outer sectors: half-angle alpha = (n - 1) w / 2 (the midpoint of what the run allows; w / 4
   for a single sector), radius r = d sin(alpha) / (1 - sin(alpha)) (the circle tangent
   to both edge rays with its near side at d), centre at d + r along the run's mean bearing,
   converted to NED with the estimated pose.

Detections are associated with the nearest track whose circle they overlap (with
``GATE_M`` to spare). A track's centre and radius are running means of its detections; its
velocity is the least-squares slope of its last ``VELOCITY_WINDOW`` centres (zero below
``STATIC_SPEED_MPS``, so that bearing noise does not make a rock drift); its confidence is
1 - 2^-hits. Of two tracks whose circles overlap the one with fewer hits is dropped (an
object's edge seen alone at a grazing angle); tracks not seen for ``FORGET_S`` are dropped.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

#: Returns closer than this [m] (or this fraction of the range) belong to one object.
GAP_M = 1.0
GAP_FRACTION = 0.15
#: Widest run of sectors taken as one circle.
MAX_RUN_SECTORS = 9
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
    history: deque = field(default_factory=lambda: deque(maxlen=VELOCITY_WINDOW))

    @property
    def confidence(self) -> float:
        """1 - 2^-hits, in (0, 1)."""
        return 1.0 - 0.5**self.hits


def detections(
    distances_m: np.ndarray,
    increment_rad: float,
    angle_offset_rad: float,
    max_range_m: float,
    min_range_m: float,
) -> list[tuple[float, float, float]]:
    """Circles (bearing from the bow [rad, clockwise], range of the centre [m], radius [m])
    in one scan (see the module docstring); an empty ``distances_m`` is a scan that saw
    nothing."""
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
        out.append((mean, d_near + radius, radius))
    return out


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
        for bearing, rng, radius in found:
            b = psi_rad + bearing
            self._associate(t_s, north_m + rng * math.cos(b), east_m + rng * math.sin(b), radius)
        if found:
            self._merge_overlapping()
        if self.tracks:
            self.tracks = [tr for tr in self.tracks if t_s - tr.t_s <= FORGET_S]
        return bool(found)

    def _merge_overlapping(self) -> None:
        """Two tracks whose circles overlap are one object seen in pieces: the one with fewer
        hits is dropped (its detections were of the other's edge)."""
        tracks = sorted(self.tracks, key=lambda tr: -tr.hits)
        kept: list[Track] = []
        for tr in tracks:
            if all(
                math.hypot(tr.north_m - k.north_m, tr.east_m - k.east_m) > tr.radius_m + k.radius_m
                for k in kept
            ):
                kept.append(tr)
        self.tracks = kept

    def _associate(self, t_s: float, n: float, e: float, r: float) -> None:
        best = None
        best_d = math.inf
        for tr in self.tracks:
            dt = t_s - tr.t_s
            d = math.hypot(n - tr.north_m - tr.v_north_mps * dt, e - tr.east_m - tr.v_east_mps * dt)
            if d <= tr.radius_m + r + GATE_M and d < best_d:
                best, best_d = tr, d
        if best is None:
            if len(self.tracks) >= MAX_TRACKS:
                self.tracks.sort(key=lambda tr: tr.t_s)
                del self.tracks[0]
            tr = Track(n, e, r, t_s)
            tr.history.append((t_s, n, e))
            self.tracks.append(tr)
            return
        tr = best
        dt = t_s - tr.t_s
        pn = tr.north_m + tr.v_north_mps * dt
        pe = tr.east_m + tr.v_east_mps * dt
        tr.north_m = pn + GAIN * (n - pn)
        tr.east_m = pe + GAIN * (e - pe)
        tr.radius_m += GAIN * (r - tr.radius_m)
        tr.t_s = t_s
        tr.hits += 1
        tr.history.append((t_s, n, e))
        if len(tr.history) >= VELOCITY_MIN_SAMPLES:
            h = np.array(tr.history)
            t = h[:, 0] - h[:, 0].mean()
            denominator = float(t @ t)
            if denominator > 0.0:
                vn = float(t @ (h[:, 1] - h[:, 1].mean())) / denominator
                ve = float(t @ (h[:, 2] - h[:, 2].mean())) / denominator
                if math.hypot(vn, ve) < STATIC_SPEED_MPS:
                    vn = ve = 0.0
                tr.v_north_mps, tr.v_east_mps = vn, ve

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
