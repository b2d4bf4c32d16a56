"""Obstacle avoidance on the event side of the autopilot: the switching law decides when to
avoid, A* replans the active route, the fence is watched; thesis sections 3.4, 3.5 and 4.7.1.

Two states, inside AUTO (the flight mode does not change):

- FOLLOWING: the mission route is flown. Avoidance starts when, for some obstacle circle,
  (sigma, sigma_dot) leaves the tangent cone of D (3.37)-(3.40) with the mode-change radius
  R_m = max(OA_RM_FACTOR R_o, R_o + inflation + LOS lookahead) (the thesis' 4 R_o, never so
  small that the boat is already in the inflated zone when it switches), or when the route
  ahead, within the horizon, runs into a fence polygon or out of the fence's boundary;
- AVOIDING: on entry, and again whenever the active route ahead is no longer clear (an
  obstacle seen better, a moving one), at most once per ``replan_period_s``, the route from
  the boat is replanned (``autopilot.avoidance.replanner``). The state returns to FOLLOWING
  once the law holds for every obstacle and the boat is past its replanned waypoints.

No path: the caller holds the boat with the reason. The checks run every ``check_period_s``
of simulated time while something is near, and not at all while nothing is known (no fence,
no radar return). When everything known is far, the next check waits (:meth:`quiet_s`) for
as long as the boat and the fastest obstacle, closing at most at their speeds plus
``CLOSING_MARGIN_MPS``, need to come within reach of a trigger (R_m of a circle, the horizon
of a fence polygon or boundary), at most ``MAX_QUIET_S``; a radar return or a new fence ends
the wait.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from autopilot.avoidance import replanner
from autopilot.avoidance.clearance import PackedObstacles, clearance_m
from autopilot.avoidance.obstacle_map import ObstacleMap, fit_circle
from autopilot.avoidance.replanner import (
    NoPath,
    Replan,
    ReplanParameters,
    along_track_m,
    blocked_stretch,
    predicted_circles,
    replan,
)
from autopilot.avoidance.set_based_switching import (
    first_conflict,
    in_tangent_cone,
    mode_change_radius,
    sigma_and_rate,
)
from autopilot.kernel_math import hypot_jit, py_max, py_min

#: The columns of the map's circles (``ObstacleMap.circles``) the replanner takes: north_m,
#: east_m, radius_m, v_north_mps, v_east_mps (``circles.take(MOVING_CIRCLE_COLUMNS, axis=1)``).
MOVING_CIRCLE_COLUMNS = np.array([0, 1, 2, 4, 5])
MOVING_CIRCLE_COLUMNS.setflags(write=False)
#: Added to the speeds when bounding how fast a gap can close [m/s].
CLOSING_MARGIN_MPS = 1.0
#: Longest wait between two checks [s] (a speed change cannot outrun it for long).
MAX_QUIET_S = 5.0

SEVERITY_CRITICAL = 2
SEVERITY_WARNING = 4
SEVERITY_INFO = 6


@dataclass(frozen=True)
class AvoidanceParameters:
    """Tuning of obstacle avoidance (parameters OA_*, FENCE_ACTION).

    Parameters
    ----------
    enabled : bool
        Avoid obstacles in AUTO (fence breaches and the arming check act regardless).
    rm_factor : float
        R_m / R_o (thesis 4.7.1: 4), > 1.
    horizon_m : float
        How far along the route ahead fence polygons and boundaries are looked for [m], > 0.
    lookahead_m : float
        The LOS lookahead Delta [m] (the floor of R_m).
    fence_hold : bool
        A fence breach switches to HOLD (else it is only reported).
    replan : ReplanParameters
    check_period_s : float
        Period of the checks [s of simulated time].
    replan_period_s : float
        Shortest time between two replans while avoiding [s].
    """

    enabled: bool = True
    rm_factor: float = 4.0
    horizon_m: float = 40.0
    lookahead_m: float = 4.0
    fence_hold: bool = True
    replan: ReplanParameters = field(default_factory=ReplanParameters)
    check_period_s: float = 0.1
    replan_period_s: float = 1.0

    def mode_change_radius_m(self, r_o: float) -> float:
        """R_m [m] for an obstacle of radius R_o [m]."""
        return mode_change_radius(r_o, self.rm_factor, self.replan.plan_margin_m, self.lookahead_m)


@functools.cache
def warm_up() -> None:
    """Load the avoidance's compiled functions once per process: the replanner's and the
    circle fit's. A first call costs far more than a check or a replan, so the vehicle makes
    it as soon as it knows a fence or gets a radar scan, before an obstacle is near."""
    replanner.replan(
        (0.0, 0.0),
        np.array([[0.0, 0.0], [40.0, 0.0]]),
        speed_mps=1.0,
        circles=np.array([[20.0, 0.0, 2.0, 0, 0]]),
        inclusion_polygons=(
            np.array([[-30.0, -30.0], [-30.0, 30.0], [70.0, 30.0], [70.0, -30.0]]),
        ),
        params=replanner.ReplanParameters(),
        horizon_m=40.0,
    )
    fit_circle(np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]]))


@dataclass(frozen=True)
class AvoidanceStep:
    """What one check asks of the vehicle.

    Attributes
    ----------
    texts : tuple of (int, str)
        STATUSTEXTs (severity, text).
    route : Replan | None
        A new route to fly from the boat.
    hold : str
        Non-empty: stop (HOLD) for this reason.
    """

    texts: tuple[tuple[int, str], ...] = ()
    route: Replan | None = None
    hold: str = ""


_NOTHING = AvoidanceStep()


class ObstacleAvoidance:
    """The avoidance state machine and the obstacle map it reads.

    Parameters
    ----------
    params : AvoidanceParameters
    """

    def __init__(self, params: AvoidanceParameters) -> None:
        self.params = params
        self.map = ObstacleMap()
        self.avoiding = False
        self.replans = 0
        self.routes: list[np.ndarray] = []
        self._last_replan_s = -math.inf
        self._breached = False
        self._fence_exclusion = PackedObstacles.build()
        self._fence_inclusion = PackedObstacles.build()

    @property
    def active(self) -> bool:
        """Something is known (fence or radar): the checks run."""
        return not self.map.empty

    def set_fence(self, circles: np.ndarray, exclusion: tuple, inclusion: tuple) -> None:
        """Install the fence in local NED [m] (see ``ObstacleMap.set_fence``)."""
        self.map.set_fence(circles, exclusion, inclusion)
        if self.map.has_fence:
            warm_up()
        self._fence_exclusion = PackedObstacles.build(circles, exclusion)
        self._fence_inclusion = PackedObstacles.build((), (), inclusion)
        self._breached = False

    # ------------------------------------------------------------------ fence
    def fence_violation(self, north_m: float, east_m: float) -> str:
        """Why the point [m] is not allowed by the fence ("" when it is)."""
        for packed, text in (
            (self._fence_exclusion, "inside a fence exclusion zone"),
            (self._fence_inclusion, "outside the fence boundary"),
        ):
            if not packed.empty and clearance_m((north_m, east_m), packed) < 0.0:
                return text
        return ""

    def check_fence(self, north_m: float, east_m: float) -> AvoidanceStep:
        """The breach check: a STATUSTEXT once per breach, and HOLD if FENCE_ACTION says."""
        if not self.map.has_fence:
            return _NOTHING
        reason = self.fence_violation(north_m, east_m)
        if not reason:
            self._breached = False
            return _NOTHING
        if self._breached:
            return _NOTHING
        self._breached = True
        action = ", HOLD" if self.params.fence_hold else ""
        return AvoidanceStep(
            ((SEVERITY_CRITICAL, f"Fence breach: {reason}{action}"),),
            hold=f"Fence breach: {reason}" if self.params.fence_hold else "",
        )

    def quiet_s(
        self,
        t_s: float,
        boat_ne: tuple[float, float],
        speed_mps: float,
        *,
        circles: np.ndarray | None = None,
    ) -> float:
        """How long [s] (>= check_period_s) nothing known can trigger a check: the smallest
        gap to a trigger distance over the fastest closing speed; check_period_s while
        avoiding. ``circles``: the map's at ``t_s`` if the caller has them."""
        p = self.params
        if self.avoiding:
            return p.check_period_s
        if circles is None:
            circles = self.map.circles(t_s)
        gap, v_obstacles = _circle_gap(
            circles, boat_ne[0], boat_ne[1], p.rm_factor, p.replan.plan_margin_m, p.lookahead_m
        )
        for packed in (self._fence_exclusion, self._fence_inclusion):
            if len(packed.starts) > 1:
                edges = PackedObstacles(
                    np.zeros((0, 3)),
                    packed.vertices,
                    packed.starts,
                    np.zeros(len(packed.starts) - 1, dtype=np.bool_),
                )
                d = abs(clearance_m((boat_ne[0], boat_ne[1]), edges))
                gap = min(gap, d - p.horizon_m)
        closing = speed_mps + v_obstacles + CLOSING_MARGIN_MPS
        return min(MAX_QUIET_S, max(p.check_period_s, gap / closing))

    # ------------------------------------------------------------------ avoidance
    def reset(self) -> None:
        """Back to FOLLOWING without a text (a new route or mode)."""
        self.avoiding = False

    def check(
        self,
        t_s: float,
        *,
        boat_ne: tuple[float, float],
        velocity_ne: tuple[float, float],
        speed_mps: float,
        route_ne: np.ndarray,
        on_replanned_points: bool,
        circles: np.ndarray | None = None,
    ) -> AvoidanceStep:
        """One check in AUTO.

        Parameters
        ----------
        t_s : float
            Simulated time [s].
        boat_ne, velocity_ne : (float, float), keyword-only
            Estimated position [m] and velocity [m/s], local NED.
        speed_mps : float, keyword-only
            Cruise speed [m/s].
        route_ne : ndarray, shape (n + 1, 2), keyword-only
            The route being flown [m]: the active leg's start, then the n points still to
            reach, a detour's replanned points first, then the mission's targets. A replan
            plans along it, so a detour that becomes blocked is planned round again, not only
            the mission beyond its rejoin point.
        on_replanned_points : bool, keyword-only
            The boat still steers to a replanned waypoint.
        circles : ndarray, shape (k, 6), keyword-only, optional
            The map's circles at ``t_s`` (``ObstacleMap.circles``), if the caller has them.
        """
        p = self.params
        if not p.enabled:
            self.avoiding = False
            return _NOTHING
        if circles is None:
            circles = self.map.circles(t_s)
        worst = _first_conflict(p, circles, boat_ne, velocity_ne)
        polygons = self.map.exclusion_polygons or self.map.inclusion_polygons
        if not self.avoiding:
            if worst is None and not (
                polygons
                and self._blocked(circles, boat_ne, speed_mps, route_ne, p.replan.check_margin_m)
            ):
                return _NOTHING
            self.avoiding = True
            what = (
                f"obstacle at {worst[0]:.0f},{worst[1]:.0f} m r {worst[2]:.1f} m"
                if worst is not None
                else "fence ahead"
            )
            texts = [(SEVERITY_WARNING, f"Avoid: {what}")]
        else:
            if worst is None and not on_replanned_points:
                self.avoiding = False
                return AvoidanceStep(((SEVERITY_INFO, "Avoid: clear, following the path"),))
            if t_s - self._last_replan_s < p.replan_period_s or not self._blocked(
                circles, boat_ne, speed_mps, route_ne, p.replan.replan_margin_m
            ):
                return _NOTHING
            texts = []
        result = self._replan(boat_ne, velocity_ne, speed_mps, route_ne, circles)
        return self._outcome(t_s, result, texts, fence_only=worst is None)

    def _replan(
        self,
        boat_ne: tuple[float, float],
        velocity_ne: tuple[float, float],
        speed_mps: float,
        route_ne: np.ndarray,
        circles: np.ndarray,
    ) -> Replan | NoPath | None:
        """The replanner on the map's obstacles (their velocities with them) and fence, with
        the horizon widened by the mode-change radius of the largest obstacle."""
        p = self.params
        return replan(
            boat_ne,
            route_ne,
            speed_mps=speed_mps,
            circles=circles.take(MOVING_CIRCLE_COLUMNS, axis=1),
            exclusion_polygons=self.map.exclusion_polygons,
            inclusion_polygons=self.map.inclusion_polygons,
            params=p.replan,
            horizon_m=p.horizon_m
            + 2.0 * p.mode_change_radius_m(float(circles[:, 2].max(initial=0.0))),
            velocity_ne=velocity_ne,
        )

    def _outcome(
        self, t_s: float, result: Replan | NoPath | None, texts: list, *, fence_only: bool
    ) -> AvoidanceStep:
        """What a replan asks of the vehicle, after the ``texts`` of this check."""
        if result is None:
            if fence_only and texts:
                # entered for the fence only, and the replanner has nothing to plan yet (the
                # zone lies on a later leg, planned round when that leg is flown)
                self.avoiding = False
                return _NOTHING
            return AvoidanceStep(tuple(texts))
        if isinstance(result, NoPath):
            self.avoiding = False
            return AvoidanceStep(
                (*texts, (SEVERITY_CRITICAL, f"{result.reason}, HOLD")), hold=result.reason
            )
        self.replans += 1
        self._last_replan_s = t_s
        self.routes.append(result.points_ne)
        texts.append(
            (SEVERITY_INFO, f"Replan {self.replans}: {len(result.points_ne) - 1} waypoints")
        )
        return AvoidanceStep(tuple(texts), route=result)

    def _blocked(
        self,
        circles: np.ndarray,
        boat_ne: tuple[float, float],
        speed_mps: float,
        path_ne: np.ndarray,
        margin_m: float,
    ) -> bool:
        """The route being flown is not clear by ``margin_m`` [m] within the horizon of the
        map's ``circles`` now."""
        p = self.params
        if len(path_ne) < 2:
            return False
        path_ne = np.asarray(path_ne, dtype=np.float64)
        discs = predicted_circles(
            circles.take(MOVING_CIRCLE_COLUMNS, axis=1), boat_ne, speed_mps, p.replan.plan_margin_m,
            tuple(path_ne[-1]),
        )  # fmt: skip
        packed = PackedObstacles.build(
            discs, self.map.exclusion_polygons, self.map.inclusion_polygons
        )
        if packed.empty:
            return False
        return (
            blocked_stretch(
                path_ne,
                packed,
                start_along_m=along_track_m(path_ne, boat_ne),
                margin_m=margin_m,
                step_m=0.5 * p.replan.cell_m,
                horizon_m=p.horizon_m,
            )
            is not None
        )


def _first_conflict(
    p: AvoidanceParameters,
    circles: np.ndarray,
    boat_ne: tuple[float, float],
    velocity_ne: tuple[float, float],
) -> tuple[float, float, float] | None:
    """The first obstacle (north_m, east_m, radius_m) whose relative motion leaves the tangent
    cone of its mode-change radius (set-based switching); None while following is safe.

    Raises
    ------
    ValueError
        If an obstacle's radius or its sigma is not valid (``in_tangent_cone``).
    """
    k = first_conflict(
        circles, boat_ne[0], boat_ne[1], velocity_ne[0], velocity_ne[1], p.rm_factor,
        p.replan.plan_margin_m, p.lookahead_m,
    )  # fmt: skip
    if k == -1:
        return None
    row = circles[k if k >= 0 else -2 - k].tolist()
    n, e, r = row[:3]
    if k < -1:
        sigma, rate = sigma_and_rate(boat_ne, velocity_ne, (n, e), (row[4], row[5]))
        try:
            in_tangent_cone(sigma, rate, r, p.mode_change_radius_m(r))
        except ValueError as exc:
            raise ValueError(
                f"{exc}, for the obstacle at {n!r}, {e!r}, boat at {boat_ne!r} moving "
                f"{velocity_ne!r}"
            ) from exc
    return (n, e, r)


@njit(cache=True)
def _circle_gap(
    circles: np.ndarray,
    north_m: float,
    east_m: float,
    rm_factor: float,
    margin_m: float,
    lookahead_m: float,
) -> tuple[float, float]:
    """(gap [m], speed [m/s]): the smallest distance from the boat at (north_m, east_m) [m]
    to a mode-change radius of ``circles`` (k, 6, ``ObstacleMap.circles``; inf if none), and
    the fastest obstacle's speed (0 if none)."""
    gap = math.inf
    v_obstacles = 0.0
    for k in range(circles.shape[0]):
        r_m = mode_change_radius(circles[k, 2], rm_factor, margin_m, lookahead_m)
        gap = py_min(gap, hypot_jit(north_m - circles[k, 0], east_m - circles[k, 1]) - r_m)
        v_obstacles = py_max(v_obstacles, hypot_jit(circles[k, 4], circles[k, 5]))
    return gap, v_obstacles
