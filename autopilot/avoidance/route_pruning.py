"""From A*'s chain of cells to a few waypoints the boat can fly, thesis section 3.5.1 and the
weaknesses its discussion (5.4.3) names: waypoints a few metres apart let the boat cut
corners inside the acceptance radius, and sharp turns upset surge.

Three passes over the cell centres (local NED [m]), each keeping every segment clear of the
obstacles with the check margin (``autopilot.avoidance.clearance``):

1. line of sight: from each kept point, the farthest later point it sees in a straight line
   (the turning points of the path, Fig. 3.6);
2. spacing: waypoints closer than the minimum spacing (larger than the acceptance radius R)
   are merged (one dropped, or both replaced by their midpoint), or the first one slides back
   along its incoming leg until it is far enough, while the segments stay clear; a pair none
   of these can space out stays if it is at least the floor apart (R: reaching one waypoint
   never also reaches the next), and a pair closer than the floor slides back to the floor;
3. turns: a corner sharper than the boat can fly is cut into two corners of half the
   deflection, where the legs are long enough and the cut is clear. A boat at speed U with
   the largest turn rate r_max turns on a circle of radius U / r_max; starting the turn when
   the waypoint is R away (the LOS switch), it makes a deflection theta when
   (U / r_max) tan(theta / 2) <= R.

The first point is the boat's own position (where the new route starts, not a waypoint to
reach); the last is the rejoin point on the mission route. Neither moves.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from autopilot.avoidance.clearance import PackedObstacles, segment_clear


class PruningError(ValueError):
    """No waypoint list satisfies the spacing with clear segments."""


@njit(cache=True)
def _line_of_sight(points: np.ndarray, obstacles: PackedObstacles, margin: float) -> np.ndarray:
    n = points.shape[0]
    keep = [0]
    anchor = 0
    while anchor < n - 1:
        j = anchor + 1
        while j + 1 < n and segment_clear(
            (points[anchor, 0], points[anchor, 1]),
            (points[j + 1, 0], points[j + 1, 1]),
            obstacles,
            margin,
        ):
            j += 1
        keep.append(j)
        anchor = j
    out = np.empty(len(keep), dtype=np.int64)
    for k in range(len(keep)):
        out[k] = keep[k]
    return out


def max_turn_rad(speed_mps: float, rate_max_radps: float, acceptance_radius_m: float) -> float:
    """Largest deflection [rad] at a waypoint a boat at ``speed_mps`` with turn rate
    ``rate_max_radps`` flies after switching ``acceptance_radius_m`` [m] before it:
    2 atan(R r_max / U)."""
    return 2.0 * math.atan(acceptance_radius_m * rate_max_radps / max(speed_mps, 1e-3))


def deflection_rad(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    """Turn [rad] in [0, pi] at b of the route a -> b -> c."""
    u = b - a
    v = c - b
    cross = u[0] * v[1] - u[1] * v[0]
    return abs(math.atan2(cross, float(u @ v)))


def prune_route(
    cells_ne: np.ndarray,
    obstacles: PackedObstacles,
    *,
    margin_m: float,
    spacing_m: float,
    floor_m: float,
    max_turn: float,
) -> np.ndarray:
    """Waypoints (north_m, east_m) from the boat to the rejoin point.

    Parameters
    ----------
    cells_ne : ndarray, shape (n, 2)
        A*'s cell centres [m], local NED, first = the boat, last = the rejoin point; every
        consecutive pair clear.
    obstacles : PackedObstacles
        What the segments keep clear of.
    margin_m : float, keyword-only
        Clearance every segment keeps [m].
    spacing_m : float, keyword-only
        Minimum distance between consecutive waypoints after the first point [m].
    floor_m : float, keyword-only
        Distance [m] <= ``spacing_m`` at which a pair that cannot be spaced out is kept.
    max_turn : float, keyword-only
        Largest deflection at a waypoint [rad] (:func:`max_turn_rad`).

    Returns
    -------
    ndarray, shape (k, 2)
        First = the boat, last = the rejoin point.

    Raises
    ------
    PruningError
        If two waypoints closer than ``floor_m`` cannot be merged with clear segments.
    """

    def clear(a: np.ndarray, b: np.ndarray) -> bool:
        return segment_clear((a[0], a[1]), (b[0], b[1]), obstacles, margin_m)

    points = np.ascontiguousarray(cells_ne, dtype=np.float64)
    if len(points) < 2:
        raise PruningError(f"a route needs at least 2 points, got {len(points)}")
    w = [points[k] for k in _line_of_sight(points, obstacles, margin_m)]
    w = _merge_close(w, spacing_m, floor_m, clear)
    w = _limit_turns(w, spacing_m, max_turn, clear)
    return np.array(w)


def _merge_close(w: list, spacing_m: float, floor_m: float, clear) -> list:
    changed = True
    budget = 4 * len(w) + 10  # every pass drops a point or slides one back toward the boat
    while changed:
        budget -= 1
        if budget < 0:
            raise PruningError(f"waypoints could not be spaced {spacing_m:.2f} m apart")
        changed = False
        for k in range(len(w) - 1):
            if k == 0 or math.dist(w[k], w[k + 1]) >= spacing_m:
                continue
            last = k + 1 == len(w) - 1
            if not last and clear(w[k], w[k + 2]):
                del w[k + 1]
            elif clear(w[k - 1], w[k + 1]):
                del w[k]
            elif not last and _midpoint_fits(w, k, clear):
                w[k : k + 2] = [0.5 * (w[k] + w[k + 1])]
            else:
                slid = _slide_back(w[k - 1], w[k], w[k + 1], spacing_m, clear)
                gap = math.dist(w[k], w[k + 1])
                if slid is None and gap >= floor_m:
                    continue  # closer than wished, still two waypoints the boat flies
                if slid is None:
                    # closer than the floor: as far back as the floor still flies both
                    slid = _slide_back(w[k - 1], w[k], w[k + 1], floor_m, clear)
                if slid is None:
                    what = "the last waypoints" if last else f"waypoints {k} and {k + 1}"
                    raise PruningError(
                        f"{what} are {gap:.2f} m apart (expected >= {floor_m:.2f} m) and"
                        " cannot be merged clear"
                    )
                w[k] = slid
            changed = True
            break
    return w


def _midpoint_fits(w: list, k: int, clear) -> bool:
    m = 0.5 * (w[k] + w[k + 1])
    return clear(w[k - 1], m) and clear(m, w[k + 2])


def _slide_back(a: np.ndarray, b: np.ndarray, c: np.ndarray, spacing_m: float, clear):
    """The point nearest b on the (clear) leg a -> b that is ``spacing_m`` from c and sees c;
    None if there is none."""
    for t in np.linspace(1.0, 0.0, 41)[1:]:
        p = a + t * (b - a)
        if math.dist(p, c) >= spacing_m and clear(p, c):
            return p
    return None


def _limit_turns(w: list, spacing_m: float, max_turn: float, clear) -> list:
    for _ in range(4):
        changed = False
        k = 1
        while k < len(w) - 1:
            theta = deflection_rad(w[k - 1], w[k], w[k + 1])
            if theta <= max_turn:
                k += 1
                continue
            c = spacing_m / (2.0 * math.cos(0.5 * theta))
            back = w[k - 1] - w[k]
            ahead = w[k + 1] - w[k]
            l_back, l_ahead = float(np.hypot(*back)), float(np.hypot(*ahead))
            need_back = c if k - 1 == 0 else c + spacing_m
            if l_back < need_back or l_ahead < c + spacing_m:
                k += 1
                continue
            a = w[k] + back * (c / l_back)
            b = w[k] + ahead * (c / l_ahead)
            if not clear(a, b):
                k += 1
                continue
            w[k : k + 1] = [a, b]
            changed = True
            k += 2
        if not changed:
            break
    return w
