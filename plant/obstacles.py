"""The world's obstacles over time: circles, static or moving at a constant velocity.

Thesis 3.4-3.5 and 4.7.2 model an obstacle as a circle of safe radius R_o. A scenario's
``[[obstacles]]`` give each circle's centre at t = 0 and, optionally, a constant NED velocity
(``north_mps``, ``east_mps``); the centre at time t is ``c(t) = c(0) + v t``. The plant moves
them with its own clock (its step times k h), so the radar, the obstacle log and the metrics
all use the same positions.

The obstacle log (``obstacles.csv`` beside ``truth.csv``) holds where they really were::

    t,index,north,east,radius
    0.0,0,155.0,10.0,3.0        <- every obstacle at t = 0
    0.02,1,40.3,-2.1,2.0        <- then every moving obstacle at every step

A static obstacle has its t = 0 row only: it stays there. :func:`centres_at` reads either form
(the file, or the rows of :meth:`ObstacleWorld.log_rows` in memory) back to positions at any
time.
"""

from __future__ import annotations

from pathlib import Path
from typing import TextIO

import numpy as np
from numpy.typing import ArrayLike, NDArray

from plant.scenario import Obstacle
from plant.truth_log import format_row

__all__ = [
    "OBSTACLE_COLUMNS",
    "ObstacleLog",
    "ObstacleWorld",
    "centres_at",
    "load_obstacle_log",
]

OBSTACLE_COLUMNS = ("t", "index", "north", "east", "radius")
"""Columns of the obstacle log: t [s], obstacle index, centre north, east [m], radius [m]."""


class ObstacleWorld:
    """The obstacles of a scenario as arrays, positioned at any simulated time.

    Parameters
    ----------
    obstacles : sequence of Obstacle
        Centres at t = 0 [m] (NED), velocities [m/s] (NED), radii R_o [m].
    """

    def __init__(self, obstacles: tuple[Obstacle, ...]) -> None:
        self.count = len(obstacles)
        self.centres0 = np.array([(o.north_m, o.east_m) for o in obstacles], float).reshape(-1, 2)
        self.velocities = np.array([(o.north_mps, o.east_mps) for o in obstacles], float).reshape(
            -1, 2
        )
        self.radii = np.array([o.radius_m for o in obstacles], float)
        self.moving = np.flatnonzero(np.any(self.velocities != 0.0, axis=1))

    def centres(self, t_s: float) -> NDArray[np.float64]:
        """Centres (north, east) [m] at simulated time ``t_s`` [s], shape (count, 2)."""
        if self.moving.size == 0:
            return self.centres0
        return self.centres0 + self.velocities * t_s

    def log_rows(self, t_s: float, *, first: bool = False) -> list[tuple[float, ...]]:
        """Obstacle-log rows of time ``t_s`` [s]: every obstacle when ``first``, else the
        moving ones (see the module docstring)."""
        indices = range(self.count) if first else self.moving.tolist()
        c = self.centres(t_s)
        return [
            (t_s, float(i), float(c[i, 0]), float(c[i, 1]), float(self.radii[i])) for i in indices
        ]

    def track(self, t_s: ArrayLike) -> NDArray[np.float64]:
        """Obstacle-log rows (N, 5) of a run whose states were at the times ``t_s`` [s]
        (the first time gets every obstacle, the others the moving ones): what
        :class:`ObstacleLog` writes, computed at once (the in-process Monte-Carlo)."""
        t = np.asarray(t_s, dtype=float)
        rows = self.log_rows(float(t[0]), first=True) if t.size else []
        for t_k in t[1:].tolist() if self.moving.size else ():
            rows += self.log_rows(t_k)
        return np.array(rows, dtype=float).reshape(-1, len(OBSTACLE_COLUMNS))


def centres_at(
    rows: ArrayLike, t_s: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Obstacle centres at the times ``t_s`` from obstacle-log rows.

    Parameters
    ----------
    rows : array_like, shape (M, 5)
        Obstacle-log rows (:data:`OBSTACLE_COLUMNS`), in time order per obstacle.
    t_s : array_like, shape (N,)
        Times [s].

    Returns
    -------
    north, east : ndarray, shape (N, K)
        Centre of obstacle k at t_s[n] [m], linear between logged rows (a static obstacle's
        single row holds for ever); K = number of obstacles (largest index + 1).
    radius : ndarray, shape (K,)
        Radii [m].
    """
    r = np.asarray(rows, dtype=float).reshape(-1, len(OBSTACLE_COLUMNS))
    t = np.asarray(t_s, dtype=float)
    if r.size == 0:
        return np.zeros((t.size, 0)), np.zeros((t.size, 0)), np.zeros(0)
    index = r[:, 1].astype(int)
    k_count = int(index.max()) + 1
    north = np.empty((t.size, k_count))
    east = np.empty((t.size, k_count))
    radius = np.empty(k_count)
    for k in range(k_count):
        own = r[index == k]
        if own.size == 0:
            raise ValueError(f"obstacle log: no row for obstacle {k} (indices 0..{k_count - 1})")
        north[:, k] = np.interp(t, own[:, 0], own[:, 2])
        east[:, k] = np.interp(t, own[:, 0], own[:, 3])
        radius[k] = own[0, 4]
    return north, east, radius


def open_obstacle_log(path: Path | None, world: ObstacleWorld) -> ObstacleLog | None:
    """The obstacle log of ``--obstacle-log`` at ``path``, or None without the option (both
    plants, ``otter-plant`` and ``otter-autopilot --sim``)."""
    return None if path is None else ObstacleLog(path, world)


class ObstacleLog:
    """The obstacle log file (see the module docstring); rows written as the plant steps.

    Parameters
    ----------
    path : Path
        The CSV file (created or overwritten).
    world : ObstacleWorld
        The obstacles.
    """

    def __init__(self, path: Path, world: ObstacleWorld) -> None:
        self._world = world
        self._fh: TextIO | None = open(path, "w", encoding="ascii", newline="\n")  # noqa: SIM115
        self._fh.write(",".join(OBSTACLE_COLUMNS) + "\n")
        self._first = True

    def write(self, t_s: float) -> None:
        """The rows of simulated time ``t_s`` [s] (every obstacle the first time)."""
        if self._fh is None or (not self._first and self._world.moving.size == 0):
            return
        for row in self._world.log_rows(t_s, first=self._first):
            self._fh.write(format_row(row))
        self._first = False

    def flush(self) -> None:
        """Hand what is written to the OS (a reader sees every row so far)."""
        if self._fh is not None:
            self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def load_obstacle_log(path: str | Path) -> NDArray[np.float64]:
    """The rows (M, 5) of an obstacle log file (:data:`OBSTACLE_COLUMNS`).

    Raises
    ------
    FileNotFoundError
        No such file.
    ValueError
        A header other than :data:`OBSTACLE_COLUMNS`, or rows that are not 5 numbers.
    """
    path = Path(path)
    with path.open(encoding="ascii") as fh:
        header = fh.readline().strip()
        empty = not fh.read(1)
    if header != ",".join(OBSTACLE_COLUMNS):
        raise ValueError(
            f"obstacle log {path}: expected the header {','.join(OBSTACLE_COLUMNS)!r}, "
            f"got {header!r}"
        )
    if empty:  # a world without obstacles
        return np.zeros((0, len(OBSTACLE_COLUMNS)))
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, dtype=float)
    if data.size and data.shape[1] != len(OBSTACLE_COLUMNS):
        raise ValueError(f"obstacle log {path}: expected 5 fields per row, got {data.shape[1]}")
    return data.reshape(-1, len(OBSTACLE_COLUMNS))
