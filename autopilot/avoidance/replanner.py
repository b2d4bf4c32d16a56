"""A* replanning around obstacles, from the boat to a rejoin point on the mission route,
thesis sections 3.5 and 4.7.1.

One replan:

1. moving obstacles are swept along their estimated velocity for as long as the boat needs to
   get past them, so that the plan goes around where they will be;
2. the mission route ahead of the boat is walked in half-cell steps: the first stretch that is
   not clear of the obstacles inflated by the safety radius and the boat's half width is what
   must be avoided, and the rejoin point is the first point after it from which the route is
   clear for one waypoint spacing, moved on by one more spacing;
3. an occupancy grid of the area around boat, blocked stretch and rejoin point marks the cells
   whose centre is not clear with that inflation (a cell outside the fence's inclusion
   boundary is blocked too); weighted A* (3.41), (4.12) finds the chain of cells;
4. ``autopilot.avoidance.route_pruning`` turns the cells into a few waypoints.

Everything is in local NED metres, deterministic (no clock, no randomness).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from autopilot.avoidance.a_star import a_star
from autopilot.avoidance.clearance import PackedObstacles, rasterize, segment_clear
from autopilot.avoidance.route_pruning import PruningError, prune_route

#: The Otter's half beam [m] (1.08 m wide).
HALF_WIDTH_M = 0.54
#: Largest side of the search grid [m]: a plan needing more is refused as no path.
MAX_GRID_SIDE_M = 400.0
#: Rejoin points tried, each one waypoint spacing beyond the previous.
REJOIN_TRIES = 3
#: Obstacles slower than this are static [m/s].
STATIC_SPEED_MPS = 0.05
#: Longest prediction of a moving obstacle [s].
MAX_PREDICTION_S = 120.0
#: A replan starts where the boat will be this long [s] on along its course over ground, if
#: the way there is clear: it cannot turn at once, and a route that begins by turning across
#: an obstacle close by (or back to the other side of it) is one it would not fly.
COMMIT_S = 2.0
#: Slower than this [m/s] the boat can turn on the spot: the replan starts where it is.
COMMIT_MIN_SPEED_MPS = 0.3


@dataclass(frozen=True)
class ReplanParameters:
    """Tuning of the replanner.

    Parameters
    ----------
    safety_m : float
        Safety margin added to every obstacle's radius, beyond the boat's half width [m], > 0.
    cell_m : float
        Grid cell side [m], > 0.
    weight : float
        A* heuristic weight (4.12), >= 1.
    spacing_m : float
        Minimum waypoint spacing [m], larger than the acceptance radius.
    floor_m : float
        Closest two waypoints may be where no merge keeps ``spacing_m`` [m], <= spacing_m:
        the acceptance radius (reaching one never also reaches the next).
    max_turn_rad : float
        Largest deflection at a waypoint [rad] (``route_pruning.max_turn_rad``).
    half_width_m : float
        Half beam of the boat [m].
    """

    safety_m: float = 1.5
    cell_m: float = 0.5
    weight: float = 2.0
    spacing_m: float = 6.0
    floor_m: float = 4.0
    max_turn_rad: float = math.radians(150.0)
    half_width_m: float = HALF_WIDTH_M

    def __post_init__(self) -> None:
        for name in ("safety_m", "cell_m", "spacing_m", "floor_m", "max_turn_rad", "half_width_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"ReplanParameters.{name} must be finite and > 0, got {value!r}")
        if self.floor_m > self.spacing_m:
            raise ValueError(
                f"ReplanParameters.floor_m ({self.floor_m!r}) must be <= spacing_m "
                f"({self.spacing_m!r})"
            )
        if not (math.isfinite(self.weight) and self.weight >= 1.0):
            raise ValueError(f"ReplanParameters.weight must be >= 1, got {self.weight!r}")

    @property
    def plan_margin_m(self) -> float:
        """Clearance of the A* cells from the obstacles' edges [m]: half width + safety."""
        return self.half_width_m + self.safety_m

    @property
    def check_margin_m(self) -> float:
        """Clearance every pruned segment keeps [m]: half width + half the safety margin."""
        return self.half_width_m + 0.5 * self.safety_m

    @property
    def replan_margin_m(self) -> float:
        """Clearance under which a replanned route is planned again [m]: half width + a
        quarter of the safety margin. Below the pruned segments' clearance, so that an
        obstacle estimate refined by a few centimetres toward a segment that keeps exactly
        that clearance does not replan the detour at every check, to the other side of the
        obstacle as often as not."""
        return self.half_width_m + 0.25 * self.safety_m


@dataclass(frozen=True)
class Replan:
    """A new route around the obstacles.

    Attributes
    ----------
    points_ne : ndarray, shape (k, 2)
        From the boat (first) to the rejoin point (last) [m], local NED.
    rejoin_target : int
        Index into the route's targets of the one the rejoin point lies before (the route
        continues from the rejoin point to ``targets[rejoin_target]``).
    cells : int
        Grid cells of the search area (rows * cols).
    """

    points_ne: np.ndarray
    rejoin_target: int
    cells: int


@dataclass(frozen=True)
class NoPath:
    """No route exists; ``reason`` says why (for the STATUSTEXT); ``spacing``: a path was
    found but could not be spaced out into waypoints."""

    reason: str
    spacing: bool = False


def predicted_circles(
    circles: np.ndarray,
    boat_ne: tuple[float, float],
    speed_mps: float,
    extra_m: float,
    end_ne: tuple[float, float] | None = None,
) -> np.ndarray:
    """Discs (north_m, east_m, radius_m) of the obstacles ``circles`` (rows north_m, east_m,
    radius_m, v_north_mps, v_east_mps), a moving one repeated along its track from now until
    the boat at ``speed_mps`` could be past it (its distance plus 2 (radius + ``extra_m``) [m]),
    at most MAX_PREDICTION_S, in steps of half its radius.

    A moving obstacle whose track comes within its radius + ``extra_m`` of ``end_ne`` [m] (the
    route's end, where the boat arrives to stay) is one disc where it is now: it will have
    passed the end by the time the boat waits there, or its speed is a misestimate of
    something static (a circle fitted to a changing view drifts), and the replans follow it
    as it moves; only where it is can make the route end inside it."""
    out = []
    u = max(speed_mps, 0.1)
    for n, e, r, vn, ve in np.asarray(circles, dtype=np.float64).reshape(-1, 5):
        speed = math.hypot(vn, ve)
        if speed < STATIC_SPEED_MPS:
            out.append((n, e, r))
            continue
        horizon = min(MAX_PREDICTION_S, (math.dist(boat_ne, (n, e)) + 2.0 * (r + extra_m)) / u)
        steps = max(1, math.ceil(speed * horizon / (0.5 * r)))
        times = [horizon * k / steps for k in range(steps + 1)]
        track = [(n + vn * t, e + ve * t, r) for t in times]
        if end_ne is not None and _track_reaches(track[0][:2], track[-1][:2], end_ne, r + extra_m):
            track = track[:1]
        out.extend(track)
    return np.array(out, dtype=np.float64).reshape(-1, 3)


def _track_reaches(
    a: tuple[float, float], b: tuple[float, float], point: tuple[float, float], reach_m: float
) -> bool:
    """The segment a -> b [m] passes within ``reach_m`` [m] of ``point``."""
    dn, de = b[0] - a[0], b[1] - a[1]
    length2 = dn * dn + de * de
    t = 0.0 if length2 == 0.0 else ((point[0] - a[0]) * dn + (point[1] - a[1]) * de) / length2
    t = min(max(t, 0.0), 1.0)
    return math.dist((a[0] + t * dn, a[1] + t * de), point) <= reach_m


def blocked_stretch(
    route_ne: np.ndarray,
    packed: PackedObstacles,
    *,
    start_along_m: float,
    margin_m: float,
    step_m: float,
    horizon_m: float,
) -> tuple[float, float] | None:
    """(first, last) along-track distance [m] of the first stretch of the polyline
    ``route_ne`` that is not clear with ``margin_m``, searched from ``start_along_m`` for
    ``horizon_m`` [m]; the last = inf when the route ends inside it; None if clear."""
    route_ne = np.ascontiguousarray(route_ne, dtype=np.float64)
    found, first, last = _blocked_stretch(
        route_ne,
        _cumulative_m(route_ne),
        (float(start_along_m), float(step_m), float(horizon_m)),
        packed,
        float(margin_m),
    )
    return (first, last) if found else None


def _cumulative_m(route_ne: np.ndarray) -> np.ndarray:
    """Along-track distance [m] of each vertex of the polyline, 0 first."""
    seg = np.diff(route_ne, axis=0)
    return np.concatenate(([0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))))


@njit(cache=True)
def _blocked_stretch(
    route_ne: np.ndarray,
    cum: np.ndarray,
    walk: tuple[float, float, float],
    obstacles: PackedObstacles,
    margin_m: float,
) -> tuple[bool, float, float]:
    """The walk of :func:`blocked_stretch`, ``walk`` = (start, step, horizon) [m]:
    (found, first, last) [m]."""
    start_m, step_m, horizon_m = walk
    total = cum[-1]
    s = start_m
    found = False
    first = 0.0
    while s <= total:
        x, y = point_at(route_ne, cum, s)
        free = segment_clear((x, y), (x, y), obstacles, margin_m)
        if not found:
            if s > start_m + horizon_m:
                return False, 0.0, 0.0
            if not free:
                found = True
                first = s
        elif free:
            return True, first, s
        s += step_m
    return found, first, np.inf


@njit(cache=True)
def point_at(route_ne: np.ndarray, cum: np.ndarray, s: float) -> tuple[float, float]:
    """The point at along-track distance ``s`` [m] of a polyline (k, 2) [m] with cumulative
    lengths ``cum`` (k,) [m]; clamped to its ends."""
    k = np.searchsorted(cum, s, side="right") - 1
    k = min(max(k, 0), len(route_ne) - 2)
    length = cum[k + 1] - cum[k]
    t = 0.0 if length <= 0.0 else min(max((s - cum[k]) / length, 0.0), 1.0)
    return (
        route_ne[k, 0] + t * (route_ne[k + 1, 0] - route_ne[k, 0]),
        route_ne[k, 1] + t * (route_ne[k + 1, 1] - route_ne[k, 1]),
    )


def along_track_m(route_ne: np.ndarray, point: tuple[float, float]) -> float:
    """Along-track distance [m] of ``point`` projected on the first leg of ``route_ne``,
    clamped to [0, leg length]."""
    a, b = route_ne[0], route_ne[1]
    d = b - a
    length = float(np.hypot(*d))
    if length == 0.0:
        return 0.0
    t = ((point[0] - a[0]) * d[0] + (point[1] - a[1]) * d[1]) / length
    return min(max(t, 0.0), length)


def replan(
    boat_ne: tuple[float, float],
    route_ne: np.ndarray,
    *,
    speed_mps: float,
    circles: np.ndarray,
    exclusion_polygons: list | tuple = (),
    inclusion_polygons: list | tuple = (),
    params: ReplanParameters,
    horizon_m: float,
    velocity_ne: tuple[float, float] = (0.0, 0.0),
) -> Replan | NoPath | None:
    """Plan around what blocks the route ahead.

    Parameters
    ----------
    boat_ne : (float, float)
        Boat position [m], local NED.
    route_ne : ndarray, shape (n + 1, 2)
        The mission route: the active leg's start, then the n targets still to reach [m].
    speed_mps : float, keyword-only
        Cruise speed [m/s] (the prediction of moving obstacles).
    circles : ndarray, shape (k, 5), keyword-only
        Obstacles (north_m, east_m, radius_m, v_north_mps, v_east_mps).
    exclusion_polygons, inclusion_polygons : sequence of ndarray (m, 2), keyword-only
        Fence polygons [m], local NED.
    params : ReplanParameters, keyword-only
    horizon_m : float, keyword-only
        How far along the route ahead of the boat a blocked stretch is looked for [m].
    velocity_ne : (float, float), keyword-only
        The boat's velocity over ground [m/s], local NED: the search starts ``COMMIT_S``
        along it (:func:`committed_start`).

    Returns
    -------
    Replan | NoPath | None
        None when the route ahead is clear within the horizon.
    """
    route_ne = np.ascontiguousarray(route_ne, dtype=np.float64)
    p = params
    inflate = p.plan_margin_m
    discs = predicted_circles(circles, boat_ne, speed_mps, inflate, tuple(route_ne[-1]))
    packed = PackedObstacles.build(discs, exclusion_polygons, inclusion_polygons)
    stretch = blocked_stretch(
        route_ne,
        packed,
        start_along_m=along_track_m(route_ne, boat_ne),
        margin_m=inflate,
        step_m=0.5 * p.cell_m,
        horizon_m=horizon_m,
    )
    if stretch is None:
        return None
    cum = _cumulative_m(route_ne)
    if stretch[0] > cum[1]:
        return None  # the way to the active target is clear: a later leg is planned there
    if math.isinf(stretch[1]):
        return NoPath("No path: the mission ends inside an obstacle")
    pad = 2.0 * p.spacing_m + inflate + float(discs[:, 2].max(initial=0.0)) + 10.0
    margin = _check_margin(np.asarray(boat_ne), packed, p)
    start = committed_start(boat_ne, velocity_ne, packed, margin)
    result = _detour(start, (route_ne, cum), stretch, packed, p, pad_m=pad)
    if isinstance(result, NoPath) or start == boat_ne:
        return result
    # the boat steers from where it is: to the route's first turn if that way is clear
    first = (float(result.points_ne[1][0]), float(result.points_ne[1][1]))
    head = [boat_ne] if segment_clear(boat_ne, first, packed, margin) else [boat_ne, start]
    return Replan(np.vstack((head, result.points_ne[1:])), result.rejoin_target, result.cells)


def committed_start(
    boat_ne: tuple[float, float],
    velocity_ne: tuple[float, float],
    packed: PackedObstacles,
    margin_m: float,
) -> tuple[float, float]:
    """Where a replan's search starts (north_m, east_m) [m]: ``COMMIT_S`` on along the
    velocity over ground ``velocity_ne`` [m/s] from ``boat_ne`` [m] if the way there keeps
    ``margin_m`` [m] (the clearance the boat has now, up to the pruned segments'), else the
    boat itself."""
    speed = math.hypot(*velocity_ne)
    if speed < COMMIT_MIN_SPEED_MPS:
        return boat_ne
    ahead = (
        boat_ne[0] + COMMIT_S * velocity_ne[0],
        boat_ne[1] + COMMIT_S * velocity_ne[1],
    )
    return ahead if segment_clear(boat_ne, ahead, packed, margin_m) else boat_ne


def _detour(
    boat_ne: tuple[float, float],
    polyline: tuple[np.ndarray, np.ndarray],
    stretch: tuple[float, float],
    packed: PackedObstacles,
    p: ReplanParameters,
    *,
    pad_m: float,
) -> Replan | NoPath:
    """Steps 2 to 4 of a replan round the blocked ``stretch`` (first, last) [m] along the
    mission route (``polyline``: its vertices (k, 2) [m] and cumulative lengths [m]): the
    rejoin point after it, the search area round the boat, the stretch and the rejoin point
    padded by ``pad_m`` [m], and the route in it; a rejoin point further on when the pruning
    cannot space the waypoints out."""
    route_ne, cum = polyline
    first, last = stretch
    route: np.ndarray | NoPath = NoPath("No path: no clear rejoin point on the route")
    for attempt in range(REJOIN_TRIES):
        # a route the pruning cannot space out may fit with the rejoin point further on
        rejoin_s = _rejoin_along(polyline, last, packed, p)
        if rejoin_s is None:
            return route
        rejoin = point_at(route_ne, cum, rejoin_s)
        # the search area: boat, the blocked stretch and the rejoin point, padded
        samples = [
            boat_ne,
            rejoin,
            *(point_at(route_ne, cum, s) for s in np.linspace(first, last, 8)),
        ]
        lo = np.min(samples, axis=0) - pad_m
        hi = np.max(samples, axis=0) + pad_m
        if np.any(hi - lo > MAX_GRID_SIDE_M):
            return NoPath("No path: the detour would leave the search area")
        route = route_in_area(
            packed, lo, hi, boat_ne=boat_ne, goal_ne=rejoin, params=p, floor_m=p.spacing_m
        )
        final = rejoin_s >= cum[-1] or attempt == REJOIN_TRIES - 1
        if isinstance(route, NoPath) and route.spacing and final:
            # no rejoin point further on: waypoints closer than the spacing, beyond the floor
            route = route_in_area(
                packed, lo, hi, boat_ne=boat_ne, goal_ne=rejoin, params=p, floor_m=p.floor_m
            )
        if not isinstance(route, NoPath):
            target = min(int(np.searchsorted(cum, rejoin_s, side="left")), len(route_ne) - 1) - 1
            cells = math.ceil((hi[0] - lo[0]) / p.cell_m) * math.ceil((hi[1] - lo[1]) / p.cell_m)
            return Replan(route, max(target, 0), cells)
        if not route.spacing or final:
            return route
        last = rejoin_s
    return route


def route_in_area(
    packed: PackedObstacles,
    lo: np.ndarray,
    hi: np.ndarray,
    *,
    boat_ne: tuple[float, float],
    goal_ne: tuple[float, float],
    params: ReplanParameters,
    floor_m: float,
) -> np.ndarray | NoPath:
    """Steps 3 and 4 of a replan: the grid over the rectangle ``lo``..``hi`` (south-west and
    north-east corners, (north_m, east_m)), A* from the boat to the goal, pruning with
    ``floor_m`` [m] as the closest waypoints may be; the waypoints (k, 2) [m] from the boat
    to the goal, or why there are none."""
    p = params
    h = p.cell_m
    rows = math.ceil((hi[0] - lo[0]) / h)
    cols = math.ceil((hi[1] - lo[1]) / h)
    blocked = rasterize((lo[0], lo[1]), h, (rows, cols), packed, p.plan_margin_m)
    start = _nearest_free(blocked, lo, h, boat_ne)
    goal = _nearest_free(blocked, lo, h, goal_ne)
    if start is None:
        return NoPath("No path: the boat is enclosed by obstacles")
    if goal is None:
        return NoPath("No path: the rejoin point is enclosed")
    cells, length = a_star(blocked, start, goal, weight=p.weight)
    if not math.isfinite(length):
        return NoPath("No path: obstacles block the way")
    points = lo + (cells + 0.5) * h
    points = (
        np.vstack((boat_ne, points[1:-1], goal_ne))
        if len(points) > 2
        else np.array([boat_ne, goal_ne])
    )
    try:
        return prune_route(
            points, packed, margin_m=_check_margin(points[0], packed, p),
            spacing_m=p.spacing_m, floor_m=floor_m, max_turn=p.max_turn_rad,
        )  # fmt: skip
    except PruningError as err:
        return NoPath(f"No path: {err}", spacing=True)


def _check_margin(boat: np.ndarray, packed: PackedObstacles, p: ReplanParameters) -> float:
    # A boat already inside the check margin (an obstacle seen late) must still get a route
    # out: the segments keep at least what the boat has now.
    here = (boat[0], boat[1])
    margin = p.check_margin_m
    while margin > 0.0 and not segment_clear(here, here, packed, margin):
        margin -= 0.25
    return max(margin, 0.0)


def _rejoin_along(
    polyline: tuple[np.ndarray, np.ndarray],
    last_blocked_m: float,
    packed: PackedObstacles,
    p: ReplanParameters,
) -> float | None:
    """Along-track distance of the rejoin point on the route (``polyline``: vertices (k, 2)
    [m] and cumulative lengths [m]): the route clear with the plan margin from it for one
    spacing, one spacing after the blocked stretch (or the route's end)."""
    route_ne, cum = polyline
    margin_m = p.plan_margin_m
    total = cum[-1]
    step = 0.5 * p.cell_m
    s = last_blocked_m
    while s <= total:
        clear_from = s
        ok = True
        t = s
        while t <= min(s + p.spacing_m, total):
            x, y = point_at(route_ne, cum, t)
            if not segment_clear((x, y), (x, y), packed, margin_m):
                ok = False
                s = t + step
                break
            t += step
        if ok:
            return min(clear_from + p.spacing_m, total)
    return None


def _nearest_free(
    blocked: np.ndarray, lo: np.ndarray, h: float, point: tuple[float, float]
) -> tuple[int, int] | None:
    rows, cols = blocked.shape
    i = min(max(int((point[0] - lo[0]) / h), 0), rows - 1)
    j = min(max(int((point[1] - lo[1]) / h), 0), cols - 1)
    if not blocked[i, j]:
        return i, j
    reach = math.ceil(10.0 / h)
    i0, i1 = max(i - reach, 0), min(i + reach + 1, rows)
    j0, j1 = max(j - reach, 0), min(j + reach + 1, cols)
    free = np.argwhere(~blocked[i0:i1, j0:j1])
    if len(free) == 0:
        return None
    d2 = (free[:, 0] + i0 - i) ** 2 + (free[:, 1] + j0 - j) ** 2
    k = int(np.argmin(d2))
    return int(free[k, 0] + i0), int(free[k, 1] + j0)
