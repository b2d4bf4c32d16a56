"""Weighted A* (thesis 3.5, (3.41), (4.12)) against Dijkstra on the same 8-connected graph."""

import math

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from autopilot.avoidance.a_star import GridSearchError, a_star


def _graph(blocked: np.ndarray) -> coo_matrix:
    rows, cols = blocked.shape
    src, dst, w = [], [], []
    for i in range(rows):
        for j in range(cols):
            if blocked[i, j]:
                continue
            for di, dj in ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)):
                ni, nj = i + di, j + dj
                if not (0 <= ni < rows and 0 <= nj < cols) or blocked[ni, nj]:
                    continue
                if di and dj and (blocked[i, nj] or blocked[ni, j]):
                    continue
                src.append(i * cols + j)
                dst.append(ni * cols + nj)
                w.append(math.sqrt(2.0) if di and dj else 1.0)
    n = rows * cols
    return coo_matrix((w, (src, dst)), shape=(n, n)).tocsr()


def _random_case(rng: np.random.Generator):
    rows, cols = rng.integers(8, 30, size=2)
    blocked = rng.random((rows, cols)) < rng.uniform(0.1, 0.4)
    free = np.argwhere(~blocked)
    a, b = rng.choice(len(free), size=2, replace=False)
    return blocked, tuple(free[a]), tuple(free[b])


def _path_length(path: np.ndarray) -> float:
    steps = np.abs(np.diff(path, axis=0))
    assert np.all(steps.max(axis=1) == 1)  # one 8-connected move at a time
    return float(np.sum(np.where(steps.sum(axis=1) == 2, math.sqrt(2.0), 1.0)))


@pytest.mark.parametrize("seed", range(40))
def test_weight_one_gives_the_shortest_path_and_weight_two_at_most_twice_it(seed):
    rng = np.random.default_rng(seed)
    blocked, start, goal = _random_case(rng)
    cols = blocked.shape[1]
    exact = dijkstra(_graph(blocked), indices=start[0] * cols + start[1])[goal[0] * cols + goal[1]]
    path1, length1 = a_star(blocked, start, goal, weight=1.0)
    path2, length2 = a_star(blocked, start, goal, weight=2.0)
    if math.isinf(exact):
        assert math.isinf(length1) and math.isinf(length2)
        assert path1.shape == (0, 2) and path2.shape == (0, 2)
        return
    assert length1 == pytest.approx(exact, abs=1e-9)
    assert exact - 1e-9 <= length2 <= 2.0 * exact + 1e-9
    for path, length in ((path1, length1), (path2, length2)):
        assert tuple(path[0]) == start and tuple(path[-1]) == goal
        assert not blocked[path[:, 0], path[:, 1]].any()  # never enters a blocked cell
        assert _path_length(path) == pytest.approx(length, abs=1e-9)


def test_no_diagonal_squeeze_between_two_blocked_cells():
    blocked = np.array([[False, True], [True, False]])
    path, length = a_star(blocked, (0, 0), (1, 1), weight=1.0)
    assert math.isinf(length) and len(path) == 0


def test_bad_calls_say_what_is_wrong():
    blocked = np.zeros((4, 4), dtype=bool)
    blocked[2, 2] = True
    with pytest.raises(GridSearchError, match="goal cell \\(2, 2\\) is blocked"):
        a_star(blocked, (0, 0), (2, 2))
    with pytest.raises(GridSearchError, match="outside the 4 x 4 grid"):
        a_star(blocked, (0, 0), (4, 0))
    with pytest.raises(GridSearchError, match="weight must be finite and >= 1"):
        a_star(blocked, (0, 0), (3, 3), weight=0.5)
    with pytest.raises(GridSearchError, match="2-D bool"):
        a_star(blocked.astype(int), (0, 0), (3, 3))
