"""The autopilot's picture of the obstacles: circles estimated from radar returns over time,
and the fence's exclusion zones and inclusion boundary, in local NED metres.

Radar (OBSTACLE_DISTANCE, MAV_FRAME_BODY_FRD): sector i is centred on the bearing i * increment
clockwise from the bow, distances in metres here (the node converts from cm); a distance at or
beyond the maximum range means nothing seen. Each sector reports the nearest surface within it
(``plant/radar.py``), so a nearer object hides what is behind it. A scan becomes objects:

1. runs of adjacent sectors (the run may wrap past the bow) whose returns differ by less than
   ``GAP_M`` (or ``GAP_FRACTION`` of the range) are one object; a run wider than
   ``MAX_RUN_SECTORS`` (half the horizon) is cut into pieces (a wall as a row of circles). A
   one-sector run beside a nearer run, within the tangent range of the circle the two would
   give, is that circle's edge grazed by the sector, and joins it. A run whose returns no
   circle fits, and two circles either side of a cut do, is two objects (side by side, or one
   partly behind the other with no step of the gap between): it is cut there;
2. a run's edge is hidden when the sector beyond it holds a nearer object. Two runs either side
   of nearer sectors, each hidden on the side facing the other and at ranges that one circle
   behind the nearer object can give, are one object partly hidden;
3. an object spanning n sectors of width w (hidden ones between its runs included) seen at
   nearest range d gives a first circle whose edges lie inside its outer sectors: half-angle
   alpha = (n - 1) w / 2 (the midpoint of what the span allows; w / 4 for a single sector),
   radius r = d sin(alpha) / (1 - sin(alpha)) (the circle tangent to both edge rays with its
   near side at d), centre at d + r along the span's mean bearing; when its near side is hidden,
   its nearest returns lie near the tangent points: r = d tan(alpha), centre at d / cos(alpha);
4. its returns are points on the object's surface: the nearest surface in a sector lies on the
   sector's ray closest to the circle's centre, so each return is placed on its sector's edge
   toward the nearest return (or, when that return is beside a hidden edge, toward the hidden
   side), the nearest at its sector's centre, and converted to NED with the estimated pose.

Detections are associated with the nearest track whose circle they overlap (with ``GATE_M``
to spare). A track keeps the surface points of its last ``POINT_SCANS`` scans, moved to the
present with its velocity, and fits a circle to them by least squares (the algebraic fit, then
Gauss-Newton on the geometric distances). The fit is the estimate once the points span an arc
of ``FIT_MIN_ARC_RAD`` about its centre, lie on it to ``FIT_MAX_RMS_M`` and it subtends, seen
from the boat, no more than the latest object's span allows (plus one sector each side, and
the sectors of a nearer object hiding an edge) from near enough that
half a sector there is at most ``FIT_SECTOR_FRACTION`` of its radius; otherwise the running
means of the first circles are. The radius is never less than half the chord of the
latest object's returns (its two ends lie on it) and carries ``RADIUS_MARGIN_M`` for the bearing
quantisation: a circle seen up close fills many sectors, and its estimate must not shrink as
the boat nears it. The velocity is the least-squares slope of the centres of the last
``VELOCITY_WINDOW`` detections (a fitted centre drifts as its points change), zero below
``STATIC_SPEED_MPS`` (so that bearing noise does not make a rock drift) or below
``VELOCITY_SIGNIFICANCE`` standard errors of the slope, and zero when the centres lie off
their line by more than ``VELOCITY_MAX_RMS_M`` (an estimate that jumped is no
motion), and zero when the track's surface points, moved to the present with it, fit a circle
worse than left still (once they span ``FIT_MIN_ARC_RAD``: a centre that drifts only because
the view changes); the confidence is 1 - 2^-hits. A track whose centre lies inside a larger track's
circle is the same object seen in pieces (unless both were seen apart in the latest scan): its
points join the other's; tracks not seen for ``FORGET_S`` are dropped.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numba import njit

#: Returns closer than this [m] (or this fraction of the range) belong to one object.
GAP_M = 1.0
GAP_FRACTION = 0.15
#: Widest run of sectors taken as one circle (half the horizon).
MAX_RUN_SECTORS = 36
#: A run is cut in two when one circle leaves its returns off by more than this RMS [m]
#: (one and a half times the radar's default range noise) and two circles, each through at
#: least ``CUT_MIN_POINTS`` returns, leave at most this fraction of its squared residuals (one
#: circle's returns split in two keep most of theirs: only the noise is left to fit).
CUT_MIN_RMS_M = 0.15
CUT_RSS_RATIO = 0.1
CUT_MIN_POINTS = 4
#: Association gate beyond the two circles' radii [m].
GATE_M = 2.0
#: Weight of a new detection in the running means of centre and radius.
GAIN = 0.3
#: Centres kept for the velocity estimate, and the fewest used: a first circle's centre jumps
#: by up to a metre as the sectors it fills change, so the slope needs some seconds of them.
VELOCITY_WINDOW = 50
VELOCITY_MIN_SAMPLES = 25
#: A track slower than this is static [m/s]: the estimated centre of a rock wanders by up to
#: a few tenths of a m/s while it is seen from afar, and that of two rocks overlapping, whose
#: run of returns is cut in two and joined again as the boat nears them, jumps between the
#: pair and one of them at 0.2 m/s; slower movers are caught by the replans of a route that
#: became blocked.
STATIC_SPEED_MPS = 0.25
#: A velocity counts when it is this many standard errors of its slope.
VELOCITY_SIGNIFICANCE = 3.0
#: Centres further than this RMS [m] from their straight line are an estimate that jumped
#: (two objects seen as one, then apart), not a motion: the velocity stays zero.
VELOCITY_MAX_RMS_M = 1.0
#: Scans whose surface points a track keeps for its circle fit.
POINT_SCANS = 25
#: A fit counts once its points span this arc about its centre [rad] and lie on it to this
#: RMS [m] (three times the radar's default 1-sigma range noise, plant.radar).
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
    #: half the chord of the latest object's returns [m], a lower bound of the radius
    half_chord_m: float = 0.0
    #: the latest scan of it: the boat (north_m, east_m) and the widest half-angle [rad] a single
    #: circle filling its sectors can subtend, the sector width [rad]
    view: tuple[float, float, float, float] = (0.0, 0.0, math.pi, 0.0)
    history: deque = field(default_factory=lambda: deque(maxlen=VELOCITY_WINDOW))
    #: per scan, an array (k, 3) of surface points (t_s, north_m, east_m)
    points: deque = field(default_factory=lambda: deque(maxlen=POINT_SCANS))

    @property
    def confidence(self) -> float:
        """1 - 2^-hits, in (0, 1)."""
        return 1.0 - 0.5**self.hits


@njit(cache=True)
def _detect(
    d: np.ndarray,
    increment_rad: float,
    angle_offset_rad: float,
    max_range_m: float,
    min_range_m: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The objects of one scan (see the module docstring).

    Returns ``objects`` (k, 6) and ``returns`` (m, 2). Per object: its first circle (bearing
    of the centre from the bow [rad, clockwise], range of the centre [m], radius [m]); the
    half-angle [rad] of the widest circle the scan allows it (its span and one sector each
    side, and the sectors of a nearer object hiding an outer edge); the first row and the
    number of its rows in ``returns``, its surface points (bearing from the bow [rad], range
    [m])."""
    n = d.shape[0]
    start, dp = _walk(d, increment_rad, max_range_m, min_range_m)
    if start < 0:
        return np.empty((0, 6)), np.empty((0, 2))
    lo = np.empty(n, dtype=np.int64)
    hi = np.empty(n, dtype=np.int64)
    runs = _runs(dp, lo, hi)
    runs = _join_grazing_returns(dp, lo, hi, runs, increment_rad)
    cut = np.zeros(n, dtype=np.bool_)  # run k begins where a run of two objects was cut
    runs = _cut_runs_of_two(dp, lo, hi, runs, increment_rad, cut)
    hidden_lo, hidden_hi = _hidden_edges(dp, lo, hi, runs, cut)
    first, continued = _join_partly_hidden(dp, lo, hi, runs, hidden_lo, hidden_hi, increment_rad)
    objects = np.empty((runs, 6))
    returns = np.empty((n, 2))
    n_objects = 0
    n_returns = 0
    for k in range(runs):
        if continued[k]:
            continue  # the object ends at its last run
        b_lo = angle_offset_rad + ((start + lo[first[k]]) % n) * increment_rad
        n_returns = _object(
            dp, lo, hi, first, hidden_lo, hidden_hi, k, b_lo, increment_rad,
            objects[n_objects], returns, n_returns,
        )  # fmt: skip
        n_objects += 1
    return objects[:n_objects], returns[:n_returns]


@njit(cache=True)
def _walk(
    d: np.ndarray, increment_rad: float, max_range_m: float, min_range_m: float
) -> tuple[int, np.ndarray]:
    """(start, ranges): the sectors walked from an empty one ``start`` (so that a run across
    the bow stays whole), the range at each walk position [m], inf where nothing is seen;
    start -1 when nothing is."""
    n = d.shape[0]
    valid = np.empty(n, dtype=np.bool_)
    n_valid = 0
    for i in range(n):
        valid[i] = min_range_m <= d[i] < max_range_m
        n_valid += valid[i]
    dp = np.empty(n)
    if n_valid == 0:
        return -1, dp
    start = 0
    if abs(n * increment_rad - 2.0 * math.pi) < 1e-6 and n_valid < n:
        while valid[start]:
            start += 1
    for p in range(n):
        i = (start + p) % n
        dp[p] = d[i] if valid[i] else math.inf
    return start, dp


@njit(cache=True)
def _runs(dp: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> int:
    """Runs [lo, hi] of adjacent walk positions whose returns lie within the gap of each other
    (at most ``MAX_RUN_SECTORS`` wide), written to ``lo``, ``hi``; returns their number."""
    runs = 0
    for p in range(dp.shape[0]):
        if dp[p] == math.inf:
            continue
        if runs > 0 and hi[runs - 1] == p - 1:
            near = abs(dp[p] - dp[p - 1]) <= _gap(dp[p], dp[p - 1])
            if near and p - lo[runs - 1] < MAX_RUN_SECTORS:
                hi[runs - 1] = p
                continue
        lo[runs] = p
        hi[runs] = p
        runs += 1
    return runs


@njit(cache=True)
def _hidden_edges(
    dp: np.ndarray, lo: np.ndarray, hi: np.ndarray, runs: int, cut: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per run, the sectors of the nearer run hiding its low and its high edge (0: not
    hidden). An edge is hidden when the sector beyond it holds a nearer object (nearer by the
    gap, or at all across a cut): the object may go on behind it."""
    hidden_lo = np.zeros(runs, dtype=np.int64)
    hidden_hi = np.zeros(runs, dtype=np.int64)
    for k in range(runs):
        if k > 0 and hi[k - 1] == lo[k] - 1:
            a, b = dp[lo[k] - 1], dp[lo[k]]
            if _in_front(a, b) or (cut[k] and a < b):
                hidden_lo[k] = hi[k - 1] - lo[k - 1] + 1
        if k + 1 < runs and lo[k + 1] == hi[k] + 1:
            a, b = dp[hi[k] + 1], dp[hi[k]]
            if _in_front(a, b) or (cut[k + 1] and a < b):
                hidden_hi[k] = hi[k + 1] - lo[k + 1] + 1
    return hidden_lo, hidden_hi


@njit(cache=True)
def _join_partly_hidden(
    dp: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    runs: int,
    hidden_lo: np.ndarray,
    hidden_hi: np.ndarray,
    increment_rad: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(first, continued): per run, the first run of its object, and whether a later run is
    of the same object. A run whose near edge is hidden, and the run before the nearer
    sectors whose far edge is hidden, at ranges one circle behind them can give, are one
    object partly hidden."""
    first = np.arange(runs)
    continued = np.zeros(runs, dtype=np.bool_)
    for k in range(runs):
        if hidden_lo[k] == 0:
            continue
        j = k - 1
        while j >= 0 and (hidden_hi[j] == 0 or continued[j]):
            j -= 1
        if j < 0:
            continue
        a, b = dp[hi[j]], dp[lo[k]]
        behind = True
        for p in range(hi[j] + 1, lo[k]):
            if not _in_front(dp[p], min(a, b)):
                behind = False
                break
        gap_rad = (lo[k] - hi[j]) * increment_rad
        if (
            behind
            and hi[k] - lo[first[j]] < MAX_RUN_SECTORS
            and abs(a - b) <= _gap(a, b) + min(a, b) * gap_rad
            and _hidden_behind(dp, lo, hi, first, j, k, increment_rad)
        ):
            first[k] = first[j]
            continued[j] = True
    return first, continued


@njit(cache=True)
def _object(
    dp: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    first: np.ndarray,
    hidden_lo: np.ndarray,
    hidden_hi: np.ndarray,
    k: int,
    b_lo: float,
    increment_rad: float,
    row: np.ndarray,
    returns: np.ndarray,
    n_returns: int,
) -> int:
    """The object whose last run is ``k`` (its first sector at bearing ``b_lo`` [rad]):
    its row of ``_detect``'s objects written to ``row``, its returns to ``returns`` from row
    ``n_returns`` on; returns the rows of ``returns`` then filled."""
    p_lo, p_hi = lo[first[k]], hi[k]
    # the nearest return; the circle's centre lies in its sector, or beyond the edge
    # of a nearer object hiding it
    p_near = -1
    for m in range(first[k], k + 1):
        if first[m] != first[k]:
            continue
        for p in range(lo[m], hi[m] + 1):
            if p_near < 0 or dp[p] < dp[p_near]:
                p_near = p
    q = float(p_near)
    for m in range(first[k], k + 1):
        if first[m] == first[k] and p_near == hi[m] and hidden_hi[m] > 0:
            q += 0.5
        if first[m] == first[k] and p_near == lo[m] and hidden_lo[m] > 0:
            q -= 0.5
    row0 = n_returns
    for m in range(first[k], k + 1):
        if first[m] != first[k]:
            continue
        for p in range(lo[m], hi[m] + 1):
            returns[n_returns, 0] = b_lo + (p - p_lo + _toward_centre(p, q)) * increment_rad
            returns[n_returns, 1] = dp[p]
            n_returns += 1
    span = p_hi - p_lo + 1
    alpha, radius = _first_circle(dp[p_near], span, increment_rad)
    centre = dp[p_near] + radius
    if first[k] != k and q != p_near:
        # seen either side of a nearer object, its near side hidden: the nearest returns
        # are near the tangent points of the span's edge rays
        radius = dp[p_near] * math.tan(alpha)
        centre = dp[p_near] / math.cos(alpha)
    row[0] = b_lo + 0.5 * (span - 1) * increment_rad
    row[1] = centre
    row[2] = radius
    row[3] = (span + 2 + hidden_lo[first[k]] + hidden_hi[k]) * 0.5 * increment_rad
    row[4] = row0
    row[5] = n_returns - row0
    return n_returns


@njit(cache=True)
def _hidden_behind(
    dp: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    first: np.ndarray,
    j: int,
    k: int,
    increment_rad: float,
) -> bool:
    """The circle that runs ``j`` (with its object's earlier runs) and ``k`` would give as
    one object partly hidden (step 3 of the module docstring: tangent points at the nearest
    of their returns) lies behind the nearer returns between them: else the nearer object
    would not hide it, and the runs are two objects."""
    p_lo = lo[first[j]]
    d_near = math.inf
    for m in range(first[j], k + 1):
        if m == k or (m <= j and first[m] == first[j]):
            for p in range(lo[m], hi[m] + 1):
                d_near = min(d_near, dp[p])
    alpha = _first_circle(d_near, hi[k] - p_lo + 1, increment_rad)[0]
    r = d_near * math.tan(alpha)
    centre = d_near / math.cos(alpha)
    middle = p_lo + 0.5 * (hi[k] - p_lo)
    for p in range(hi[j] + 1, lo[k]):
        off = abs(p - middle) * increment_rad
        across = centre * math.sin(off)
        if across < r and dp[p] >= centre * math.cos(off) - math.sqrt(r * r - across * across):
            return False
    return True


@njit(cache=True)
def _join_grazing_returns(
    dp: np.ndarray, lo: np.ndarray, hi: np.ndarray, runs: int, increment_rad: float
) -> int:
    """Join to its neighbour a one-sector run beside a nearer run that is that run's grazing
    edge: a sector that only touches a circle sees it near the tangent, further than the gap
    beyond its neighbour, and within the tangent range of the circle the joined run gives.
    Edits the runs ``lo``, ``hi`` (walk positions) in place; returns their number."""
    keep = np.ones(runs, dtype=np.bool_)
    for k in range(runs):
        if hi[k] != lo[k]:
            continue
        for j in (k - 1, k + 1):
            if j < 0 or j >= runs or not keep[j] or hi[j] - lo[j] + 1 >= MAX_RUN_SECTORS:
                continue
            if not (hi[j] == lo[k] - 1 or lo[j] == hi[k] + 1):
                continue
            d_near = dp[lo[j]]
            for p in range(lo[j], hi[j] + 1):
                d_near = min(d_near, dp[p])
            if not _in_front(d_near, dp[lo[k]]):
                continue
            r = _first_circle(d_near, hi[j] - lo[j] + 2, increment_rad)[1]
            if dp[lo[k]] <= math.sqrt((d_near + r) ** 2 - r * r):
                lo[j] = min(lo[j], lo[k])
                hi[j] = max(hi[j], hi[k])
                keep[k] = False
                break
    m = 0
    for k in range(runs):
        if keep[k]:
            lo[m], hi[m] = lo[k], hi[k]
            m += 1
    return m


@njit(cache=True)
def _cut_runs_of_two(
    dp: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    runs: int,
    increment_rad: float,
    cut: np.ndarray,
) -> int:
    """Cut in two every run that is two objects side by side (or one partly behind the
    other with no step of the gap between them): its returns lie off one circle by more than
    ``CUT_MIN_RMS_M`` and two circles, one either side of a cut, leave at most
    ``CUT_RSS_RATIO`` of the one circle's squared residuals; each piece is tested again.
    Edits the runs ``lo``, ``hi`` (walk positions) in place and marks ``cut[k]`` where run k
    begins at a cut; returns their number."""
    k = 0
    while k < runs:
        a, b = lo[k], hi[k]
        s = _best_cut(dp, a, b, increment_rad)
        if s < 0:
            k += 1
            continue
        for m in range(runs, k + 1, -1):
            lo[m], hi[m], cut[m] = lo[m - 1], hi[m - 1], cut[m - 1]
        hi[k] = s - 1
        lo[k + 1], hi[k + 1], cut[k + 1] = s, b, True
        runs += 1
    return runs


@njit(cache=True)
def _best_cut(dp: np.ndarray, a: int, b: int, increment_rad: float) -> int:
    """The walk position where run [a, b] is cut into two objects, or -1 (see
    :func:`_cut_runs_of_two`)."""
    n = b - a + 1
    if n < 2 * CUT_MIN_POINTS:
        return -1
    one = _arc_rss(dp, a, b, increment_rad)
    if not (n * CUT_MIN_RMS_M**2 < one < math.inf):
        return -1
    best = math.inf
    s_best = -1
    for s in range(a + CUT_MIN_POINTS, b - CUT_MIN_POINTS + 2):
        two = _arc_rss(dp, a, s - 1, increment_rad) + _arc_rss(dp, s, b, increment_rad)
        if two < best:
            best, s_best = two, s
    return s_best if best <= CUT_RSS_RATIO * one else -1


@njit(cache=True)
def _arc_rss(dp: np.ndarray, a: int, b: int, increment_rad: float) -> float:
    """Sum of squared distances [m^2] of the returns of walk positions [a, b] (placed on their
    sectors' edges toward the nearest, step 4 of the module docstring) from the circle fitted
    to them; inf when they fix no circle."""
    q = a
    for p in range(a, b + 1):
        if dp[p] < dp[q]:
            q = p
    xy = np.empty((b - a + 1, 2))
    for p in range(a, b + 1):
        bearing = (p + _toward_centre(p, q)) * increment_rad
        xy[p - a, 0] = dp[p] * math.cos(bearing)
        xy[p - a, 1] = dp[p] * math.sin(bearing)
    fit = _fit_circle(xy)
    return math.inf if math.isnan(fit[2]) else fit[3] ** 2 * (b - a + 1)


@njit(cache=True)
def _toward_centre(p: int, q: float) -> float:
    """Where in sector ``p`` its return lies [sectors from its centre bearing], the circle's
    centre lying in sector ``q`` (a half for the edge of a hidden side): the nearest surface
    in a sector lies on its ray closest to the centre, its edge toward ``q``."""
    return 0.0 if p == q else (0.5 if p < q else -0.5)


@njit(cache=True)
def _first_circle(d_near_m: float, span: int, increment_rad: float) -> tuple[float, float]:
    """(half-angle [rad], radius [m]) of the first circle of ``span`` sectors seen at nearest
    range ``d_near_m`` [m]: tangent to the edge rays, its near side at d_near_m (see the
    module docstring)."""
    alpha = min(max(span - 1, 0.5) * 0.5 * increment_rad, math.radians(80.0))
    s = math.sin(alpha)
    return alpha, d_near_m * s / (1.0 - s)


@njit(cache=True)
def _gap(a: float, b: float) -> float:
    """Returns at ranges a and b [m] closer than this [m] belong to one object."""
    return max(GAP_M, GAP_FRACTION * min(a, b))


@njit(cache=True)
def _in_front(near: float, far: float) -> bool:
    """A return at ``near`` [m] is of an object in front of one at ``far`` [m]."""
    return near < far - _gap(near, far)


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
    """:func:`fit_circle` of at least 3 points (k, 2) [m], radius NaN when degenerate."""
    k = p.shape[0]
    none = (0.0, 0.0, np.nan, 0.0, 0.0)
    mean_n = 0.0
    mean_e = 0.0
    for i in range(k):
        mean_n += p[i, 0]
        mean_e += p[i, 1]
    mean_n /= k
    mean_e /= k
    # centred, so that the algebraic fit's columns are well scaled
    x = p[:, 0] - mean_n
    y = p[:, 1] - mean_e
    a = np.empty((k, 3))
    a[:, 0] = x
    a[:, 1] = y
    a[:, 2] = 1.0
    sol = np.empty(3)
    if not _least_squares_3(a, x * x + y * y, sol):
        return none
    cx, cy = 0.5 * sol[0], 0.5 * sol[1]
    r2 = sol[2] + cx * cx + cy * cy
    if not (math.isfinite(r2) and r2 > 0.0):
        return none
    r = math.sqrt(r2)
    residual = np.empty(k)
    for _ in range(5):
        for i in range(k):
            dx = x[i] - cx
            dy = y[i] - cy
            rho = math.hypot(dx, dy)
            if rho < 1e-9:
                return none
            a[i, 0] = -dx / rho
            a[i, 1] = -dy / rho
            a[i, 2] = -1.0
            residual[i] = -(rho - r)
        if not _least_squares_3(a, residual, sol):
            return none
        cx, cy, r = cx + sol[0], cy + sol[1], r + sol[2]
        if not (math.isfinite(r) and r > 0.0 and math.isfinite(cx) and math.isfinite(cy)):
            return none
    angles = np.empty(k)
    sum_squares = 0.0
    for i in range(k):
        dx = x[i] - cx
        dy = y[i] - cy
        d = math.hypot(dx, dy) - r
        sum_squares += d * d
        angles[i] = math.atan2(dy, dx)
    angles.sort()
    widest = angles[0] + 2.0 * math.pi - angles[k - 1]
    for i in range(1, k):
        widest = max(widest, angles[i] - angles[i - 1])
    return cx + mean_n, cy + mean_e, r, math.sqrt(sum_squares / k), 2.0 * math.pi - widest


@njit(cache=True)
def _least_squares_3(a: np.ndarray, b: np.ndarray, x: np.ndarray) -> bool:
    """x (3,) minimising |a x - b| for a (k, 3), k >= 3, by a QR factorisation (modified
    Gram-Schmidt; ``a`` is overwritten by Q). False when a column is, to 1e-10 of its
    length, a combination of the ones before it (the points do not fix a circle)."""
    k = a.shape[0]
    r = np.zeros((3, 3))
    for j in range(3):
        length = 0.0
        for i in range(k):
            length += a[i, j] * a[i, j]
        for m in range(j):
            dot = 0.0
            for i in range(k):
                dot += a[i, m] * a[i, j]
            r[m, j] = dot
            for i in range(k):
                a[i, j] -= dot * a[i, m]
        norm = 0.0
        for i in range(k):
            norm += a[i, j] * a[i, j]
        norm = math.sqrt(norm)
        if not norm > 1e-10 * math.sqrt(length):
            return False
        r[j, j] = norm
        for i in range(k):
            a[i, j] /= norm
    for j in range(2, -1, -1):
        s = 0.0
        for i in range(k):
            s += a[i, j] * b[i]
        for m in range(j + 1, 3):
            s -= r[j, m] * x[m]
        x[j] = s / r[j, j]
    return True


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
        d = np.ascontiguousarray(distances_m, dtype=np.float64)
        objects, returns = _detect(d, increment_rad, angle_offset_rad, max_range_m, min_range_m)
        updated: list[Track] = []
        for bearing, range_m, radius_m, half_rad, row0, rows in objects:
            b = psi_rad + bearing
            seen = returns[int(row0) : int(row0 + rows)]
            bearings = psi_rad + seen[:, 0]
            points = np.column_stack(
                (
                    np.full(len(bearings), t_s),
                    north_m + seen[:, 1] * np.cos(bearings),
                    east_m + seen[:, 1] * np.sin(bearings),
                )
            )
            track = self._associate(
                t_s,
                north_m + range_m * math.cos(b),
                east_m + range_m * math.sin(b),
                radius_m,
                points,
                updated,
            )
            track.view = (north_m, east_m, half_rad, increment_rad)
            updated.append(track)
        for track in updated:
            _estimate(track, t_s)
        if len(objects):
            self._merge_overlapping(t_s, updated)
        if self.tracks:
            self.tracks = [tr for tr in self.tracks if t_s - tr.t_s <= FORGET_S]
        return len(objects) > 0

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
            if tr.hits > into.hits:
                # the centres of the track seen longer give the velocity: a piece's few
                # centres, off the object's by up to its radius and seconds apart, would
                # make a rock drift
                into.history = tr.history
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
        rows, seen_s, n_fence = self.circle_rows()
        circles_at(rows, seen_s, n_fence, t_s, rows)
        return rows

    def circle_rows(self) -> tuple[np.ndarray, np.ndarray, int]:
        """The rows of :meth:`circles` where each obstacle was last seen: (rows (k, 6), the
        time each was seen [s] (k,), the number of fence rows first), for
        :func:`circles_at`."""
        rows = [(n, e, r, 1.0, 0.0, 0.0) for n, e, r in self.fence_circles]
        seen_s = [0.0] * len(rows)
        n_fence = len(rows)
        for tr in self.tracks:
            if tr.confidence >= MIN_CONFIDENCE:
                rows.append(
                    (tr.north_m, tr.east_m, tr.radius_m, tr.confidence, tr.v_north_mps,
                     tr.v_east_mps)
                )  # fmt: skip
                seen_s.append(tr.t_s)
        return np.array(rows, dtype=np.float64).reshape(-1, 6), np.array(seen_s), n_fence


@njit(cache=True)
def circles_at(
    rows: np.ndarray, seen_s: np.ndarray, n_fence: int, t_s: float, out: np.ndarray
) -> None:
    """:meth:`ObstacleMap.circles` at ``t_s`` [s] into ``out`` (k, 6) from
    :meth:`ObstacleMap.circle_rows`: the radar tracks' centres moved along their velocity.
    ``out`` may be ``rows`` itself."""
    for i in range(rows.shape[0]):
        for c in range(6):
            out[i, c] = rows[i, c]
    for i in range(n_fence, rows.shape[0]):
        dt = t_s - seen_s[i]
        out[i, 0] = rows[i, 0] + rows[i, 4] * dt
        out[i, 1] = rows[i, 1] + rows[i, 5] * dt


def _estimate(tr: Track, t_s: float) -> None:
    """The track's circle and velocity after the scan at ``t_s`` [s] (:func:`_estimate_circle`)."""
    tr.north_m, tr.east_m, tr.radius_m, tr.v_north_mps, tr.v_east_mps = _estimate_circle(
        np.concatenate(tr.points),
        np.array(tr.history).reshape(-1, 3),
        t_s,
        tr.north_m,
        tr.east_m,
        tr.v_north_mps,
        tr.v_east_mps,
        tr.mean_radius_m,
        tr.half_chord_m,
        *tr.view,
    )


@njit(cache=True)
def _estimate_circle(
    points: np.ndarray,
    history: np.ndarray,
    t_s: float,
    north_m: float,
    east_m: float,
    v_north_mps: float,
    v_east_mps: float,
    mean_radius_m: float,
    half_chord_m: float,
    view_north_m: float,
    view_east_m: float,
    view_half_rad: float,
    sector_rad: float,
) -> tuple[float, float, float, float, float]:
    """A track's (north_m, east_m, radius_m, v_north_mps, v_east_mps) after the scan at
    ``t_s`` [s]: the fit of its surface points (k, 3) (t_s, north_m, east_m), moved to ``t_s``
    with its velocity, once it counts, else the running means (its centre, ``mean_radius_m``);
    then the velocity from its centres ``history`` (h, 3) (t_s, north_m, east_m)."""
    k = points.shape[0]
    radius = mean_radius_m
    if k >= FIT_MIN_POINTS:
        fn, fe, fr, rms, arc = _fit_moved(points, t_s, v_north_mps, v_east_mps)
        if not math.isnan(fr) and rms <= FIT_MAX_RMS_M and arc >= FIT_MIN_ARC_RAD:
            # the fit must look from the boat no wider than the latest scan allows (two
            # objects seen as one from afar and apart up close fit one large circle that the
            # scan contradicts) and be near enough that a sector is narrow beside the circle
            d = math.hypot(fn - view_north_m, fe - view_east_m)
            if (
                d > fr
                and math.asin(fr / d) <= view_half_rad
                and d * math.sin(0.5 * sector_rad) <= FIT_SECTOR_FRACTION * fr
            ):
                north_m, east_m, radius = fn, fe, fr
    radius = max(radius, half_chord_m) + RADIUS_MARGIN_M
    h = history.shape[0]
    if h >= VELOCITY_MIN_SAMPLES:
        mt = mn = me = 0.0
        for i in range(h):
            mt += history[i, 0]
            mn += history[i, 1]
            me += history[i, 2]
        mt /= h
        mn /= h
        me /= h
        tt = tn = te = 0.0
        for i in range(h):
            t = history[i, 0] - mt
            tt += t * t
            tn += t * (history[i, 1] - mn)
            te += t * (history[i, 2] - me)
        if tt > 0.0:
            vn, ve = tn / tt, te / tt
            off = 0.0
            for i in range(h):
                t = history[i, 0] - mt
                off_n = history[i, 1] - mn - vn * t
                off_e = history[i, 2] - me - ve * t
                off += off_n * off_n + off_e * off_e
            speed = math.hypot(vn, ve)
            # the slope's standard error per axis, from the centres' scatter about the line
            se = math.sqrt(off / (2.0 * (h - 2)) / tt)
            if (
                speed < STATIC_SPEED_MPS
                or speed < VELOCITY_SIGNIFICANCE * se
                or math.sqrt(off / h) > VELOCITY_MAX_RMS_M
            ):
                vn = ve = 0.0
            elif k >= FIT_MIN_POINTS:
                # a centre biased by the view drifts as the boat nears a rock (two rocks
                # overlapping above all) and its slope passes every test above; but the
                # surface points, moved to now with that velocity, smear what they fit still
                still = _fit_moved(points, t_s, 0.0, 0.0)
                if not math.isnan(still[2]) and still[4] >= FIT_MIN_ARC_RAD:
                    moved = _fit_moved(points, t_s, vn, ve)
                    if math.isnan(moved[2]) or still[3] <= moved[3]:
                        vn = ve = 0.0
            v_north_mps, v_east_mps = vn, ve
    return north_m, east_m, radius, v_north_mps, v_east_mps


@njit(cache=True)
def _fit_moved(
    points: np.ndarray, t_s: float, v_north_mps: float, v_east_mps: float
) -> tuple[float, float, float, float, float]:
    """:func:`_fit_circle` of surface points (k, 3) (t_s, north_m, east_m), k >= 3, each
    moved to ``t_s`` [s] with the velocity (v_north_mps, v_east_mps) [m/s]."""
    k = points.shape[0]
    ne = np.empty((k, 2))
    for i in range(k):
        age = t_s - points[i, 0]
        ne[i, 0] = points[i, 1] + v_north_mps * age
        ne[i, 1] = points[i, 2] + v_east_mps * age
    return _fit_circle(ne)
