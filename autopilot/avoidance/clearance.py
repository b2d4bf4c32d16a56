"""Clearance of points and straight segments from circles, exclusion polygons and inclusion
boundaries, in local NED metres; compiled, because A*'s grid and the route pruning ask it
for tens of thousands of cells and segments per replan (thesis 3.5).

The world is packed into arrays once per replan (:class:`PackedObstacles`, a named tuple
that the compiled checks take as one argument):

- ``circles``: shape (k, 3), rows (north_m, east_m, radius_m): exclusion discs;
- ``vertices``: shape (m, 2), the vertices (north_m, east_m) of every polygon, one after the
  other; ``starts``: shape (p + 1,), polygon q owns ``vertices[starts[q]:starts[q + 1]]``;
  ``inclusion``: shape (p,), True for a boundary the boat must stay inside, False for an
  exclusion zone.

Points are (north_m, east_m) tuples. A point or segment is *clear* with a margin c [m] when
it keeps more than c from every exclusion disc and polygon (it is outside them and farther
than c from their edges) and stays inside every inclusion polygon, more than c from its
edges.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit


class PackedObstacles(NamedTuple):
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
def _point_segment_distance(p: tuple, a: tuple, b: tuple) -> float:
    px, py = p
    ax, ay = a
    bx, by = b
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
def _cross(a: tuple, b: tuple, c: tuple) -> float:
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


@njit(cache=True)
def segment_distance(a: tuple, b: tuple, c: tuple, d: tuple) -> float:
    """Distance [m] between segments a-b and c-d (0 when they cross)."""
    d1 = _cross(c, d, a)
    d2 = _cross(c, d, b)
    d3 = _cross(a, b, c)
    d4 = _cross(a, b, d)
    if ((d1 > 0.0 and d2 < 0.0) or (d1 < 0.0 and d2 > 0.0)) and (
        (d3 > 0.0 and d4 < 0.0) or (d3 < 0.0 and d4 > 0.0)
    ):
        return 0.0
    return min(
        _point_segment_distance(a, c, d),
        _point_segment_distance(b, c, d),
        _point_segment_distance(c, a, b),
        _point_segment_distance(d, a, b),
    )


@njit(cache=True)
def _vertex(vertices: np.ndarray, i: int) -> tuple[float, float]:
    return vertices[i, 0], vertices[i, 1]


@njit(cache=True)
def _inside(p: tuple, vertices: np.ndarray, s: int, e: int) -> bool:
    px, py = p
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
def segment_clear(a: tuple, b: tuple, obstacles: PackedObstacles, margin: float) -> bool:
    """True when the segment a-b [m] is clear with ``margin`` [m] (a point when a == b)."""
    circles, vertices, starts, inclusion = obstacles
    for k in range(circles.shape[0]):
        if _point_segment_distance(_vertex(circles, k), a, b) <= circles[k, 2] + margin:
            return False
    for q in range(starts.shape[0] - 1):
        s = starts[q]
        e = starts[q + 1]
        if _inside(a, vertices, s, e) != inclusion[q]:
            return False
        j = e - 1
        for i in range(s, e):
            if segment_distance(a, b, _vertex(vertices, j), _vertex(vertices, i)) <= margin:
                return False
            j = i
    return True


@njit(cache=True)
def clearance_m(p: tuple, obstacles: PackedObstacles) -> float:
    """Signed clearance [m] of a point: the distance to the nearest obstacle edge or boundary,
    negative inside an exclusion zone or outside an inclusion boundary; inf if there is none."""
    circles, vertices, starts, inclusion = obstacles
    px, py = p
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
            d = min(d, _point_segment_distance(p, _vertex(vertices, j), _vertex(vertices, i)))
            j = i
        if _inside(p, vertices, s, e) != inclusion[q]:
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
    blocked: np.ndarray, origin_ne: tuple, h: float, vertices: np.ndarray, span: tuple
) -> None:
    """Block the cells outside polygon ``vertices[span[0]:span[1]]``: column by column, the
    crossings of the column's northward ray with the edges, computed as :func:`_inside`
    computes them, so that a cell is outside here exactly when ``_inside`` says so."""
    north0_m, east0_m = origin_ne
    rows, cols = blocked.shape
    s, e = span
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
def _block_discs(
    blocked: np.ndarray, origin_ne: tuple, h: float, circles: np.ndarray, margin: float
) -> None:
    """Block the cells whose centre lies within ``margin`` [m] of an exclusion disc."""
    north0_m, east0_m = origin_ne
    rows, cols = blocked.shape
    for k in range(circles.shape[0]):
        cx, cy, reach = circles[k, 0], circles[k, 1], circles[k, 2] + margin
        i0, i1 = _cell_range(cx - reach, cx + reach, north0_m, h, rows)
        j0, j1 = _cell_range(cy - reach, cy + reach, east0_m, h, cols)
        for i in range(i0, i1):
            x = north0_m + (i + 0.5) * h
            for j in range(j0, j1):
                y = east0_m + (j + 0.5) * h
                if _point_segment_distance((cx, cy), (x, y), (x, y)) <= reach:
                    blocked[i, j] = True


@njit(cache=True)
def _polygon_hit(p: tuple, polygon: tuple, edge: int, margin: float) -> bool:
    """Point ``p`` [m] inside ``polygon`` (vertices, first, end) when ``edge`` < 0, else
    within ``margin`` [m] of its edge from the vertex before ``edge`` to ``edge``."""
    vertices, s, e = polygon
    if edge < 0:
        return _inside(p, vertices, s, e)
    before = e - 1 if edge == s else edge - 1
    return segment_distance(p, p, _vertex(vertices, before), _vertex(vertices, edge)) <= margin


@njit(cache=True)
def _block_polygon_part(
    blocked: np.ndarray, grid: tuple, polygon: tuple, edge: int, margin: float
) -> None:
    """Block the cells of ``grid`` (origin (north0, east0) [m], cell side h [m]) that
    :func:`_polygon_hit` finds for ``edge``, searched over that part's bounding box widened
    by ``margin`` [m]."""
    (north0_m, east0_m), h = grid
    vertices, s, e = polygon
    rows, cols = blocked.shape
    if edge < 0:
        n_lo, n_hi = vertices[s:e, 0].min(), vertices[s:e, 0].max()
        e_lo, e_hi = vertices[s:e, 1].min(), vertices[s:e, 1].max()
    else:
        before = e - 1 if edge == s else edge - 1
        ax, ay, bx, by = (
            vertices[before, 0],
            vertices[before, 1],
            vertices[edge, 0],
            vertices[edge, 1],
        )
        n_lo, n_hi, e_lo, e_hi = min(ax, bx), max(ax, bx), min(ay, by), max(ay, by)
    i0, i1 = _cell_range(n_lo - margin, n_hi + margin, north0_m, h, rows)
    j0, j1 = _cell_range(e_lo - margin, e_hi + margin, east0_m, h, cols)
    for i in range(i0, i1):
        x = north0_m + (i + 0.5) * h
        for j in range(j0, j1):
            if not blocked[i, j]:
                y = east0_m + (j + 0.5) * h
                if _polygon_hit((x, y), polygon, edge, margin):
                    blocked[i, j] = True


@njit(cache=True)
def rasterize(
    origin_ne: tuple, cell_m: float, shape: tuple, obstacles: PackedObstacles, margin: float
) -> np.ndarray:
    """The occupancy grid of ``shape`` (rows, cols): cell (i, j), centred at
    (north0 + (i + 0.5) h, east0 + (j + 0.5) h) for ``origin_ne`` = (north0, east0) [m] and
    ``cell_m`` = h [m], is blocked when its centre is not clear with ``margin`` [m] (the test
    of :func:`segment_clear` for a point, made obstacle by obstacle over its bounding box)."""
    circles, vertices, starts, inclusion = obstacles
    blocked = np.zeros(shape, dtype=np.bool_)
    _block_discs(blocked, origin_ne, cell_m, circles, margin)
    for q in range(starts.shape[0] - 1):
        s, e = starts[q], starts[q + 1]
        if inclusion[q]:
            _block_outside(blocked, origin_ne, cell_m, vertices, (s, e))
        else:
            _block_polygon_part(blocked, (origin_ne, cell_m), (vertices, s, e), -1, margin)
        # the band within the margin of each edge
        for n in range(s, e):
            _block_polygon_part(blocked, (origin_ne, cell_m), (vertices, s, e), n, margin)
    return blocked
