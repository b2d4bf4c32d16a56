"""Weighted A* on an 8-connected occupancy grid, thesis section 3.5, (3.41) and (4.12).

The search expands the open cell of least F = G + w H (3.41), G the length of the best known
path from the start, H the octile distance to the goal (the exact length of the shortest
8-connected path on an empty grid, so admissible) and w the heuristic weight: w = 1 gives a
shortest path, w > 1 a greedier search whose path is at most w times the shortest (Pohl's
bound); the thesis uses w = 2 (4.12).

Moves are the four straight steps (length 1 cell) and the four diagonal steps (sqrt 2); a
diagonal step between two blocked cells' corners is refused (the boat would pass through
the corner they share). Ties in F go to the larger G (deeper first), then to the lower cell
index, so that the result is the same on every machine.

The open list is a binary heap with lazy deletion (a cell is pushed again when its G
improves; stale entries are skipped when popped), all in one compiled function.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_SQRT2 = math.sqrt(2.0)
# neighbour offsets (row, column) and their lengths [cells]
_DI = np.array([-1, 1, 0, 0, -1, -1, 1, 1], dtype=np.int64)
_DJ = np.array([0, 0, -1, 1, -1, 1, -1, 1], dtype=np.int64)
_COST = np.array([1.0, 1.0, 1.0, 1.0, _SQRT2, _SQRT2, _SQRT2, _SQRT2])


class GridSearchError(ValueError):
    """An A* call with inconsistent arguments (cells outside the grid, a bad weight)."""


@njit(cache=True)
def _octile(i: int, j: int, gi: int, gj: int) -> float:
    di = abs(i - gi)
    dj = abs(j - gj)
    return (max(di, dj) - min(di, dj)) + _SQRT2 * min(di, dj)


@njit(cache=True)
def _less(a: tuple[float, float, int], b: tuple[float, float, int]) -> bool:
    """Entry a (F, G, cell) comes before entry b in the open list."""
    fa, ga, ia = a
    fb, gb, ib = b
    if fa != fb:
        return fa < fb
    if ga != gb:
        return ga > gb
    return ia < ib


@njit(cache=True)
def _entry(heap: tuple, k: int) -> tuple[float, float, int]:
    """Entry k (F, G, cell) of the open list."""
    return heap[0][k], heap[1][k], heap[2][k]


@njit(cache=True)
def _heap_pop(heap: tuple, size: int) -> tuple[float, int, int]:
    """Remove the root of the open list's ``size`` entries: its G, its cell and the new size.
    The last entry sifts down from the root."""
    hf, hg, hi = heap
    g0, c = hg[0], hi[0]
    size -= 1
    if size > 0:
        lf, lg, li = hf[size], hg[size], hi[size]
        k = 0
        while True:
            child = 2 * k + 1
            if child >= size:
                break
            if child + 1 < size and _less(_entry(heap, child + 1), _entry(heap, child)):
                child += 1
            if _less(_entry(heap, child), (lf, lg, li)):
                hf[k], hg[k], hi[k] = hf[child], hg[child], hi[child]
                k = child
            else:
                break
        hf[k], hg[k], hi[k] = lf, lg, li
    return g0, c, size


@njit(cache=True)
def _heap_push(heap: tuple, size: int, entry: tuple[float, float, int]) -> tuple[tuple, int]:
    """Add the entry (F, G, cell) to the open list of ``size`` entries, doubling its arrays
    when full; the open list and its new size."""
    hf, hg, hi = heap
    if size == len(hf):
        cap = 2 * len(hf)
        hf2 = np.empty(cap)
        hg2 = np.empty(cap)
        hi2 = np.empty(cap, dtype=np.int64)
        hf2[:size] = hf[:size]
        hg2[:size] = hg[:size]
        hi2[:size] = hi[:size]
        hf, hg, hi = hf2, hg2, hi2
    nf, ng, nc = entry
    k = size
    while k > 0:
        p = (k - 1) // 2
        if _less(entry, (hf[p], hg[p], hi[p])):
            hf[k], hg[k], hi[k] = hf[p], hg[p], hi[p]
            k = p
        else:
            break
    hf[k], hg[k], hi[k] = nf, ng, nc
    return (hf, hg, hi), size + 1


@njit(cache=True)
def _trace_path(parent: np.ndarray, start: int, goal: int, cols: int) -> np.ndarray:
    """The cells (row, column) from start to goal, following ``parent`` back from the goal."""
    length = 1
    c = goal
    while c != start:
        c = parent[c]
        length += 1
    path = np.empty((length, 2), dtype=np.int64)
    c = goal
    for k in range(length - 1, -1, -1):
        path[k, 0] = c // cols
        path[k, 1] = c - (c // cols) * cols
        c = parent[c]
    return path


@njit(cache=True)
def _a_star(
    blocked: np.ndarray, start_cell: tuple[int, int], goal_cell: tuple[int, int], weight: float
) -> tuple[np.ndarray, float, int]:
    rows, cols = blocked.shape
    si, sj = start_cell
    gi, gj = goal_cell
    n = rows * cols
    g = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=np.bool_)
    start = si * cols + sj
    goal = gi * cols + gj
    g[start] = 0.0
    heap = (np.empty(1024), np.empty(1024), np.empty(1024, dtype=np.int64))
    heap, size = _heap_push(heap, 0, (weight * _octile(si, sj, gi, gj), 0.0, start))
    expanded = 0
    while size > 0:
        g0, c, size = _heap_pop(heap, size)
        if closed[c] or g0 > g[c]:
            continue  # a stale entry
        closed[c] = True
        expanded += 1
        if c == goal:
            break
        ci = c // cols
        cj = c - ci * cols
        for m in range(8):
            ni = ci + _DI[m]
            nj = cj + _DJ[m]
            if ni < 0 or nj < 0 or ni >= rows or nj >= cols or blocked[ni, nj]:
                continue
            if m >= 4 and (blocked[ci, nj] or blocked[ni, cj]):
                continue  # no squeezing diagonally past a blocked corner
            nc = ni * cols + nj
            if closed[nc]:
                continue
            ng = g0 + _COST[m]
            if ng >= g[nc]:
                continue
            g[nc] = ng
            parent[nc] = c
            heap, size = _heap_push(heap, size, (ng + weight * _octile(ni, nj, gi, gj), ng, nc))
    if not closed[goal]:
        return np.empty((0, 2), dtype=np.int64), np.inf, expanded
    return _trace_path(parent, start, goal, cols), g[goal], expanded


def a_star(
    blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int], *, weight: float = 2.0
) -> tuple[np.ndarray, float]:
    """The weighted-A* path between two free cells of a grid.

    Parameters
    ----------
    blocked : ndarray of bool, shape (rows, cols)
        True where the cell may not be entered.
    start, goal : (int, int)
        (row, column) of the first and last cell; both must be free.
    weight : float, keyword-only
        Heuristic weight w >= 1 (4.12); the path is at most w times the shortest.

    Returns
    -------
    (ndarray of int, shape (n, 2), float)
        The cells from start to goal inclusive and the path length [cells]; an empty (0, 2)
        array and inf when the goal cannot be reached.

    Raises
    ------
    GridSearchError
        A cell outside the grid or blocked, a weight below 1, or a grid that is not 2-D bool.
    """
    if blocked.ndim != 2 or blocked.dtype != np.bool_:
        raise GridSearchError(
            f"blocked must be a 2-D bool array, got ndim={blocked.ndim} dtype={blocked.dtype}"
        )
    if not (math.isfinite(weight) and weight >= 1.0):
        raise GridSearchError(f"heuristic weight must be finite and >= 1, got {weight!r}")
    rows, cols = blocked.shape
    for name, (i, j) in (("start", start), ("goal", goal)):
        if not (0 <= i < rows and 0 <= j < cols):
            raise GridSearchError(f"{name} cell {(i, j)} is outside the {rows} x {cols} grid")
        if blocked[i, j]:
            raise GridSearchError(f"{name} cell {(i, j)} is blocked")
    path, length, _ = _a_star(
        np.ascontiguousarray(blocked),
        (int(start[0]), int(start[1])),
        (int(goal[0]), int(goal[1])),
        float(weight),
    )
    return path, float(length)
