"""Clearance of points and straight segments from circles, exclusion polygons and inclusion
boundaries, in local NED metres; compiled, because A*'s grid and the route pruning ask it
for tens of thousands of cells and segments per replan (thesis 3.5).

The world is packed into arrays once per replan (:class:`PackedObstacles`):

- ``circles``: shape (k, 3), rows (north_m, east_m, radius_m): exclusion discs;
- ``vertices``: shape (m, 2), the vertices (north_m, east_m) of every polygon, one after the
  other; ``starts``: shape (p + 1,), polygon q owns ``vertices[starts[q]:starts[q + 1]]``;
  ``inclusion``: shape (p,), True for a boundary the boat must stay inside, False for an
  exclusion zone.

A point or segment is *clear* with a margin c [m] when it keeps more than c from every
exclusion disc and polygon (it is outside them and farther than c from their edges) and
stays inside every inclusion polygon, more than c from its edges.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit


@dataclass(frozen=True)
class PackedObstacles:
    """Obstacles and boundaries as the compiled checks read them (see the module docstring)."""

    circles: np.ndarray
    vertices: np.ndarray
    starts: np.ndarray
    inclusion: np.ndarray

    @classmethod
    def build(
        cls,
        circles: np.ndarray | list | tuple = (),
        exclusion_polygons: list | tuple = (),
        inclusion_polygons: list | tuple = (),
    ) -> PackedObstacles:
        """Pack discs (north_m, east_m, radius_m) and polygons (sequences of (north_m,
        east_m) vertices, at least 3 each) into arrays."""
        c = np.asarray(circles, dtype=np.float64).reshape(-1, 3)
        polygons = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in exclusion_polygons]
        flags = [False] * len(polygons)
        polygons += [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in inclusion_polygons]
        flags += [True] * (len(polygons) - len(flags))
        for q, p in enumerate(polygons):
            if len(p) < 3:
                raise ValueError(f"polygon {q} needs at least 3 vertices, got {len(p)}")
        starts = np.zeros(len(polygons) + 1, dtype=np.int64)
        for q, p in enumerate(polygons):
            starts[q + 1] = starts[q] + len(p)
        vertices = np.concatenate(polygons) if polygons else np.zeros((0, 2))
        return cls(np.ascontiguousarray(c), vertices, starts, np.array(flags, dtype=np.bool_))

    @property
    def empty(self) -> bool:
        """True when there is nothing to keep clear of."""
        return len(self.circles) == 0 and len(self.starts) == 1


@njit(cache=True)
def _point_segment_distance(px: float, py: float, ax: float, ay: float, bx: float, by: float):
    dx = bx - ax
    dy = by - ay
    d2 = dx * dx + dy * dy
    t = 0.0
    if d2 > 0.0:
        t = ((px - ax) * dx + (py - ay) * dy) / d2
        t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
    ex = ax + t * dx - px
    ey = ay + t * dy - py
    return math.sqrt(ex * ex + ey * ey)


@njit(cache=True)
def _cross(ax: float, ay: float, bx: float, by: float, cx: float, cy: float) -> float:
    return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)


@njit(cache=True)
def segment_distance(ax, ay, bx, by, cx, cy, dx, dy) -> float:
    """Distance [m] between segments a-b and c-d (0 when they cross)."""
    d1 = _cross(cx, cy, dx, dy, ax, ay)
    d2 = _cross(cx, cy, dx, dy, bx, by)
    d3 = _cross(ax, ay, bx, by, cx, cy)
    d4 = _cross(ax, ay, bx, by, dx, dy)
    if ((d1 > 0.0 and d2 < 0.0) or (d1 < 0.0 and d2 > 0.0)) and (
        (d3 > 0.0 and d4 < 0.0) or (d3 < 0.0 and d4 > 0.0)
    ):
        return 0.0
    return min(
        _point_segment_distance(ax, ay, cx, cy, dx, dy),
        _point_segment_distance(bx, by, cx, cy, dx, dy),
        _point_segment_distance(cx, cy, ax, ay, bx, by),
        _point_segment_distance(dx, dy, ax, ay, bx, by),
    )


@njit(cache=True)
def _inside(px: float, py: float, vertices: np.ndarray, s: int, e: int) -> bool:
    inside = False
    j = e - 1
    for i in range(s, e):
        xi, yi = vertices[i, 0], vertices[i, 1]
        xj, yj = vertices[j, 0], vertices[j, 1]
        if (yi > py) != (yj > py) and px < (xj - xi) * (py - yi) / (yj - yi) + xi:
            inside = not inside
        j = i
    return inside


@njit(cache=True)
def segment_clear(
    ax: float,
    ay: float,
    bx: float,
    by: float,
    circles: np.ndarray,
    vertices: np.ndarray,
    starts: np.ndarray,
    inclusion: np.ndarray,
    margin: float,
) -> bool:
    """True when the segment a-b [m] is clear with ``margin`` [m] (a point when a == b)."""
    for k in range(circles.shape[0]):
        if (
            _point_segment_distance(circles[k, 0], circles[k, 1], ax, ay, bx, by)
            <= circles[k, 2] + margin
        ):
            return False
    for q in range(starts.shape[0] - 1):
        s = starts[q]
        e = starts[q + 1]
        if _inside(ax, ay, vertices, s, e) != inclusion[q]:
            return False
        j = e - 1
        for i in range(s, e):
            d = segment_distance(
                ax, ay, bx, by, vertices[j, 0], vertices[j, 1], vertices[i, 0], vertices[i, 1]
            )
            if d <= margin:
                return False
            j = i
    return True


@njit(cache=True)
def clearance_m(
    px: float,
    py: float,
    circles: np.ndarray,
    vertices: np.ndarray,
    starts: np.ndarray,
    inclusion: np.ndarray,
) -> float:
    """Signed clearance [m] of a point: the distance to the nearest obstacle edge or boundary,
    negative inside an exclusion zone or outside an inclusion boundary; inf if there is none."""
    best = np.inf
    for k in range(circles.shape[0]):
        d = math.hypot(px - circles[k, 0], py - circles[k, 1]) - circles[k, 2]
        if d < best:
            best = d
    for q in range(starts.shape[0] - 1):
        s = starts[q]
        e = starts[q + 1]
        d = np.inf
        j = e - 1
        for i in range(s, e):
            d = min(
                d,
                _point_segment_distance(
                    px, py, vertices[j, 0], vertices[j, 1], vertices[i, 0], vertices[i, 1]
                ),
            )
            j = i
        if _inside(px, py, vertices, s, e) != inclusion[q]:
            d = -d
        if d < best:
            best = d
    return best


@njit(cache=True)
def _cell_range(lo: float, hi: float, origin: float, h: float, n: int) -> tuple[int, int]:
    """Cells whose centre origin + (k + 0.5) h lies in [lo, hi]: k in [first, last)."""
    first = math.ceil((lo - origin) / h - 0.5)
    last = math.floor((hi - origin) / h - 0.5) + 1
    return max(first, 0), min(last, n)


@njit(cache=True)
def _block_outside(
    blocked: np.ndarray,
    north0_m: float,
    east0_m: float,
    h: float,
    vertices: np.ndarray,
    s: int,
    e: int,
) -> None:
    """Block the cells outside polygon s..e: column by column, the crossings of the column's
    northward ray with the edges, computed as :func:`_inside` computes them, so that a cell
    is outside here exactly when ``_inside`` says so."""
    rows, cols = blocked.shape
    crossings = np.empty(e - s)
    for j in range(cols):
        py = east0_m + (j + 0.5) * h
        count = 0
        m = e - 1
        for n in range(s, e):
            xi, yi = vertices[n, 0], vertices[n, 1]
            xj, yj = vertices[m, 0], vertices[m, 1]
            if (yi > py) != (yj > py):
                crossings[count] = (xj - xi) * (py - yi) / (yj - yi) + xi
                count += 1
            m = n
        xs = np.sort(crossings[:count])
        k = 0  # crossings at or below the cell centre
        for i in range(rows):
            px = north0_m + (i + 0.5) * h
            while k < count and not px < xs[k]:
                k += 1
            if (count - k) % 2 == 0:  # an even number of crossings north of it: outside
                blocked[i, j] = True


@njit(cache=True)
def rasterize(
    north0_m: float,
    east0_m: float,
    cell_m: float,
    rows: int,
    cols: int,
    circles: np.ndarray,
    vertices: np.ndarray,
    starts: np.ndarray,
    inclusion: np.ndarray,
    margin: float,
) -> np.ndarray:
    """The occupancy grid: cell (i, j), centred at (north0 + (i + 0.5) h, east0 + (j + 0.5) h),
    is blocked when its centre is not clear with ``margin`` [m] (the test of
    :func:`segment_clear` for a point, made obstacle by obstacle over its bounding box)."""
    h = cell_m
    blocked = np.zeros((rows, cols), dtype=np.bool_)
    for k in range(circles.shape[0]):
        cx, cy, reach = circles[k, 0], circles[k, 1], circles[k, 2] + margin
        i0, i1 = _cell_range(cx - reach, cx + reach, north0_m, h, rows)
        j0, j1 = _cell_range(cy - reach, cy + reach, east0_m, h, cols)
        for i in range(i0, i1):
            x = north0_m + (i + 0.5) * h
            for j in range(j0, j1):
                y = east0_m + (j + 0.5) * h
                if _point_segment_distance(cx, cy, x, y, x, y) <= reach:
                    blocked[i, j] = True
    for q in range(starts.shape[0] - 1):
        s = starts[q]
        e = starts[q + 1]
        if inclusion[q]:
            _block_outside(blocked, north0_m, east0_m, h, vertices, s, e)
        else:
            i0, i1 = _cell_range(
                vertices[s:e, 0].min() - margin, vertices[s:e, 0].max() + margin, north0_m, h, rows
            )
            j0, j1 = _cell_range(
                vertices[s:e, 1].min() - margin, vertices[s:e, 1].max() + margin, east0_m, h, cols
            )
            for i in range(i0, i1):
                x = north0_m + (i + 0.5) * h
                for j in range(j0, j1):
                    if not blocked[i, j]:
                        y = east0_m + (j + 0.5) * h
                        if _inside(x, y, vertices, s, e):
                            blocked[i, j] = True
        # the band within the margin of each edge
        m = e - 1
        for n in range(s, e):
            ax, ay, bx, by = vertices[m, 0], vertices[m, 1], vertices[n, 0], vertices[n, 1]
            i0, i1 = _cell_range(min(ax, bx) - margin, max(ax, bx) + margin, north0_m, h, rows)
            j0, j1 = _cell_range(min(ay, by) - margin, max(ay, by) + margin, east0_m, h, cols)
            for i in range(i0, i1):
                x = north0_m + (i + 0.5) * h
                for j in range(j0, j1):
                    if not blocked[i, j]:
                        y = east0_m + (j + 0.5) * h
                        if segment_distance(x, y, x, y, ax, ay, bx, by) <= margin:
                            blocked[i, j] = True
            m = n
    return blocked
