"""What the boat truly did so far in a scripted SITL run, as numpy arrays and figures.

:class:`SitlTruth` is the plant's true state of every step (the columns of
:data:`gcs.metrics.TRUTH_COLUMNS`: ``t, u, v, w, p, q, r, x, y, z, phi, theta, psi, n1, n2,
V_c, beta_c``; SI units, radians, NED about the scenario origin) with the figures a test
asserts on. Errors are measured as :mod:`gcs.metrics` measures them (thesis 3.3, (3.31)):
from the truth and the mission alone, never from what the autopilot reports.

Legs are named by the mission item they start from: leg k runs from item k to the next
navigation item (leg 1 of ``missions/thesis.waypoints`` is item 1 -> item 2); leg 0 runs from
where the boat was when the mission started to the first navigation item.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np
from numpy.typing import NDArray
from pymavlink.dialects.v20.common import MAV_CMD_NAV_LAND, MAV_CMD_NAV_WAYPOINT

from autopilot.vehicle.mission_items import MissionItem
from gcs.metrics import TRUTH_COLUMNS, RunMetrics, TruthLog, compute_metrics
from gcs.summary import item_ne
from plant.scenario import Scenario

MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION = 5003
MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION = 5004


class TruthQueryError(ValueError):
    """A question the truth so far cannot answer (no such leg, not sailed yet, bad fence)."""


class SitlTruth:
    """The true state so far (see the module docstring).

    Parameters
    ----------
    rows : ndarray, shape (N, 17)
        Truth rows in TRUTH_COLUMNS order, t = 0 first.
    scenario : Scenario
        The world (its origin converts the mission's latitudes and longitudes).
    mission : sequence of MissionItem
        The mission uploaded last (seq 0 = home), empty if none.
    t_mission_s : float or None
        Simulated time the mission started [s] (AUTO entered armed); None if it has not.

    Attributes
    ----------
    t, u, v, w, p, q, r, x, y, z, phi, theta, psi, n1, n2, V_c, beta_c : ndarray, shape (N,)
        The columns of the truth log (see :class:`gcs.metrics.TruthLog`).
    """

    def __init__(
        self,
        rows: NDArray[np.float64],
        scenario: Scenario,
        mission: Sequence[MissionItem],
        t_mission_s: float | None,
    ) -> None:
        self.rows = np.asarray(rows, dtype=float).reshape(-1, len(TRUTH_COLUMNS))
        self.rows.setflags(write=False)
        for i, name in enumerate(TRUTH_COLUMNS):
            setattr(self, name, self.rows[:, i])
        self.scenario = scenario
        self.mission = tuple(mission)
        self.t_mission_s = t_mission_s

    def __len__(self) -> int:
        return int(self.rows.shape[0])

    def log(self) -> TruthLog:
        """The rows as a :class:`gcs.metrics.TruthLog` (needs at least two rows)."""
        return TruthLog.from_rows(self.rows)

    @property
    def position_ne(self) -> tuple[float, float]:
        """The last true position (north, east) [m] about the scenario origin."""
        return float(self.x[-1]), float(self.y[-1])

    def waypoints(self) -> list[tuple[int, tuple[float, float]]]:
        """(seq, (north, east) [m]) of the mission's waypoints and berth, in order."""
        return [
            (item.seq, item_ne(item, self.scenario))
            for item in self.mission[1:]
            if item.command in (MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LAND)
        ]

    def distance_to(self, north_m: float, east_m: float) -> NDArray[np.float64]:
        """Horizontal distance of every sample from (north_m, east_m) [m], >= 0."""
        return np.hypot(self.x - north_m, self.y - east_m)

    # ------------------------------------------------------------------ path following
    def _mission_metrics(self) -> tuple[RunMetrics, list[int]]:
        if self.t_mission_s is None:
            raise TruthQueryError("the mission has not started: no legs sailed yet")
        points = self.waypoints()
        if not points:
            raise TruthQueryError("no mission with waypoints was uploaded")
        keep = self.t >= self.t_mission_s
        if np.count_nonzero(keep) < 2:
            raise TruthQueryError(
                f"the mission started at t={self.t_mission_s:.2f} s: no truth after it yet"
            )
        sel = self.rows[keep]
        start = (float(sel[0, 7]), float(sel[0, 8]))
        seqs = [0, *(seq for seq, _ in points)]
        path = [start, *(ne for _, ne in points)]
        if math.dist(path[0], path[1]) < 1e-6:  # started on the first waypoint
            seqs.pop(0)
            path.pop(0)
        log = TruthLog.from_rows(sel)
        return compute_metrics(log, path), seqs

    def cross_track(self, legs: Iterable[int] | None = None) -> NDArray[np.float64]:
        """Cross-track error (3.31c) of every sample since the mission started [m], positive
        to starboard of the active leg; only the samples on ``legs`` (names: see the module
        docstring) if given."""
        metrics, seqs = self._mission_metrics()
        e = metrics.series.e
        if legs is None:
            return e
        wanted = list(legs)
        index = []
        for leg in wanted:
            if leg not in seqs[:-1]:
                raise TruthQueryError(
                    f"leg {leg}: expected one of {seqs[:-1]} (a leg is named by the mission "
                    "item it starts from)"
                )
            index.append(seqs.index(leg))
        on = np.isin(metrics.series.leg, index)
        sailed = set(metrics.series.leg[on].tolist())
        missing = [leg for leg, i in zip(wanted, index, strict=True) if i not in sailed]
        if missing:
            raise TruthQueryError(f"leg {missing[0]} has not been sailed yet")
        return e[on]

    def max_cross_track(self, legs: Iterable[int] | None = None) -> float:
        """Largest |cross-track error| [m] since the mission started, on ``legs`` if given."""
        return float(np.max(np.abs(self.cross_track(legs))))

    def median_cross_track(self, legs: Iterable[int] | None = None) -> float:
        """Median |cross-track error| [m] since the mission started, on ``legs`` if given
        (thesis 1.7 asks < 0.5 m)."""
        return float(np.median(np.abs(self.cross_track(legs))))

    def median_course_error_deg(self) -> float:
        """Median |chi - chi_LOS| since the mission started [deg] (thesis 1.7 asks < 6.2)."""
        metrics, _ = self._mission_metrics()
        if metrics.los_course_error_median_deg is None:
            raise TruthQueryError("the boat has not moved: no course to judge")
        return metrics.los_course_error_median_deg

    # ------------------------------------------------------------------ fences
    def fence_breach_m(self, fence: Sequence[MissionItem]) -> float:
        """How far the boat went outside an inclusion zone or into an exclusion zone of
        ``fence`` (MAV_MISSION_TYPE_FENCE items: circles 5003/5004, polygons 5001/5002) [m];
        0.0 if it never did. Over the whole truth so far."""
        worst = 0.0
        xy = np.column_stack((self.x, self.y))
        for command, zone in _fence_zones(fence):
            if command in (
                MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
                MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
            ):
                centre, radius = item_ne(zone[0], self.scenario), zone[0].param1
                d = np.hypot(xy[:, 0] - centre[0], xy[:, 1] - centre[1]) - radius
                depth = d if command == MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION else -d
            else:
                poly = np.array([item_ne(item, self.scenario) for item in zone])
                inside = _inside_polygon(xy, poly)
                edge = _distance_to_polygon(xy, poly)
                if command == MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION:
                    depth = np.where(inside, -edge, edge)
                else:
                    depth = np.where(inside, edge, -edge)
            worst = max(worst, float(np.max(depth, initial=0.0)))
        return worst


def _fence_zones(fence: Sequence[MissionItem]):
    """(command, items) per fence zone: a circle's one item, a polygon's vertices."""
    items = list(fence)
    i = 0
    while i < len(items):
        item = items[i]
        if item.command in (MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION):
            if not item.param1 > 0:
                raise TruthQueryError(f"fence item {item.seq}: expected a radius > 0 m")
            yield item.command, [item]
            i += 1
        elif item.command in (
            MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
        ):
            count = int(item.param1)
            if count < 3 or i + count > len(items):
                raise TruthQueryError(f"fence item {item.seq}: polygon of {count} vertices")
            yield item.command, items[i : i + count]
            i += count
        else:
            i += 1


def _inside_polygon(xy: NDArray[np.float64], poly: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Even-odd rule for every point of xy (N, 2) against the polygon (K, 2)."""
    x, y = xy[:, 0], xy[:, 1]
    inside = np.zeros(len(xy), dtype=bool)
    for (x1, y1), (x2, y2) in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        crosses = (y1 > y) != (y2 > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
        inside ^= crosses & (x < x_at)
    return inside


def _distance_to_polygon(xy: NDArray[np.float64], poly: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance of every point to the polygon's boundary [m]."""
    best = np.full(len(xy), np.inf)
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        ab = b - a
        s = np.clip(((xy - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
        best = np.minimum(best, np.hypot(*(xy - (a + s[:, None] * ab)).T))
    return best
