"""The figures of one mission run (``summary.json``), from the plant's true state.

Both the UDP SITL (``otter-sitl``, truth from the plant's CSV) and the in-process
Monte-Carlo (truth rows in memory) call :func:`summarize`; the CSV stores floats with
``repr``, so the two give bit-identical summaries for one seed.

The path the errors are measured against is the autopilot's: the mission's targets converted
about the *scenario* origin (the truth's frame), preceded by the boat's true position when the
mission started, unless the first target was already within the acceptance radius there (then
the path starts at that target, as ``autopilot.vehicle.mission_runner`` does).

The thesis' course error chi~ = chi - chi_d needs the autopilot's course reference chi_d: the
ground station records it from the NAMED_VALUE_FLOAT "chi_d" telemetry (``RunResult.chi_d``),
as it records the avoidance's REPLANS and RPLN_MS. The obstacles are taken where they really
were: the plant's obstacle log, or, without one, the scenario's obstacles moved by their
velocities (the same numbers, :class:`plant.obstacles.ObstacleWorld`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from pymavlink.dialects.v20.common import (
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_WAYPOINT,
)

from autopilot.vehicle.mission_items import MissionItem, split_home
from gcs.docking_metrics import DOCK_KEYS, dock_metrics, mission_berth
from gcs.metrics import (
    TruthLog,
    active_route_cross_track,
    compute_metrics,
    obstacle_figures,
    reference_course_error,
)
from gcs.run_sequence import RunResult
from plant.geodesy import geodetic_to_ned
from plant.obstacles import ObstacleWorld
from plant.scenario import Scenario

#: Keys of summary.json besides the metrics, and what they mean.
SUMMARY_KEYS = (
    "mission",
    "scenario",
    "controller",
    "seed",
    "completed",
    "reason",
    "duration_s",
    "cross_track_median_m",
    "cross_track_max_m",
    "route_cross_track_median_m",
    "course_error_median_deg",
    "los_course_error_median_deg",
    "energy",
    "path_length_m",
    "extra_length_m",
    "min_clearance_m",
    "collisions",
    "replans",
    "replan_ms_max",
    "waypoints_reached",
    "real_time_factor",
    *DOCK_KEYS,
)
#: Keys that measure the machine, not the flight (left out of :func:`comparable`).
WALL_TIME_KEYS = ("real_time_factor", "replan_ms_max")


def item_ne(item: MissionItem, scenario: Scenario) -> tuple[float, float]:
    """(north, east) [m] of a mission item's latitude and longitude about the scenario
    origin (the truth's frame)."""
    n, e, _ = geodetic_to_ned(
        math.radians(item.latitude_deg),
        math.radians(item.longitude_deg),
        scenario.origin_alt_m,
        scenario.origin_lat_rad,
        scenario.origin_lon_rad,
        scenario.origin_alt_m,
    )
    return float(n), float(e)


def mission_targets_ne(
    items: Sequence[MissionItem], scenario: Scenario, home_ne: tuple[float, float]
) -> list[tuple[float, float]]:
    """The mission's target positions (north, east) [m] about the scenario origin."""
    _, nav = split_home(items)
    targets: list[tuple[float, float]] = []
    for item in nav:
        if item.command == MAV_CMD_NAV_RETURN_TO_LAUNCH:
            targets.append(home_ne)
            break
        if item.command not in (MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LAND):
            continue
        targets.append(item_ne(item, scenario))
        if item.command == MAV_CMD_NAV_LAND:
            break
    return targets


def routes_in_truth_frame(
    result: RunResult, scenario: Scenario, start_ne: tuple[float, float]
) -> list[tuple[float, np.ndarray]]:
    """The replanned routes of ``result`` (autopilot's local NED) about the scenario origin:
    moved by where the autopilot's origin lies, from its HOME_POSITION (home's position and
    local NED); without one, the boat's true start ``start_ne`` [m] (the origin is the
    boat's first GNSS fix)."""
    if result.home is None:
        shift = np.asarray(start_ne, dtype=float)
    else:
        lat, lon, north, east = result.home
        n, e, _ = geodetic_to_ned(
            math.radians(lat), math.radians(lon), scenario.origin_alt_m,
            scenario.origin_lat_rad, scenario.origin_lon_rad, scenario.origin_alt_m,
        )  # fmt: skip
        shift = np.array([float(n) - north, float(e) - east])
    return [(t, np.asarray(points, dtype=float) + shift) for t, points in result.routes]


def truth_between(rows: np.ndarray, t0: float, t1: float | None, source: str) -> TruthLog:
    """TruthLog of the rows with t0 <= t <= t1 (rows as (N, 17) in TRUTH_COLUMNS order)."""
    t = rows[:, 0]
    keep = t >= t0
    if t1 is not None:
        keep &= t <= t1 + 1e-9
    return TruthLog.from_rows(rows[keep], source)


def summarize(
    *,
    mission_name: str,
    mission_items: Sequence[MissionItem],
    scenario: Scenario,
    controller: str,
    seed: int,
    result: RunResult,
    truth_rows: np.ndarray,
    wall_s: float,
    acceptance_radius_m: float = 4.0,
    obstacle_rows: np.ndarray | None = None,
    impacts_mps: np.ndarray | None = None,
) -> dict[str, object]:
    """summary.json of a run.

    Parameters
    ----------
    truth_rows : ndarray, shape (N, 17)
        The truth log, columns as TRUTH_COLUMNS.
    wall_s : float
        Wall time of the run [s], for ``real_time_factor``.
    obstacle_rows : ndarray, shape (M, 5), optional
        The plant's obstacle log (:mod:`plant.obstacles`); None: the scenario's obstacles
        moved by their velocities at the truth's times.
    impacts_mps : ndarray, shape (N,), optional
        The truth log's ``impact_mps`` (scenarios with a quay), for the docking figures
        (``gcs.docking_metrics``).
    """
    summary: dict[str, object] = {
        "mission": mission_name,
        "scenario": scenario.name,
        "controller": controller,
        "seed": seed,
        "completed": bool(result.completed),
        "reason": result.reason,
        "waypoints_reached": list(result.reached),
        "replans": int(result.replans),
        "replan_ms_max": float(result.replan_ms_max),
    }
    summary.update(
        dock_metrics(
            truth_rows=truth_rows,
            impacts_mps=impacts_mps,
            berth=mission_berth(mission_items, scenario),
            docked=result.docked,
            t_docked_s=result.t_complete_s,
            attempts=result.dock_attempts,
        )
    )
    t0 = result.t_start_s
    if t0 is None or len(truth_rows) < 2:
        summary.update(
            duration_s=0.0,
            cross_track_median_m=None,
            cross_track_max_m=None,
            route_cross_track_median_m=None,
            course_error_median_deg=None,
            los_course_error_median_deg=None,
            min_clearance_m=None,
            collisions=0,
            energy=None,
            real_time_factor=None,
        )
        return summary
    t1 = result.t_complete_s
    truth = truth_between(truth_rows, t0, t1, scenario.name)
    start = (float(truth.x[0]), float(truth.y[0]))
    home = (float(truth_rows[0, 7]), float(truth_rows[0, 8]))
    targets = mission_targets_ne(mission_items, scenario, home)
    path = list(targets)
    while len(path) > 1 and math.dist(start, path[0]) <= acceptance_radius_m:
        path.pop(0)
    if len(targets) > len(path):
        path.insert(0, targets[len(targets) - len(path) - 1])
    else:
        path.insert(0, start)
    metrics = compute_metrics(truth, path, acceptance_radius_m=acceptance_radius_m)
    figures = metrics.summary()
    duration = float(truth.t[-1] - truth.t[0])
    # The errors measure path following (thesis Table B.1): they end where the docking
    # manoeuvre takes the boat over, which has its own figures (gcs.docking_metrics).
    # reference_course_error leaves out the chi_d of the arming instant itself.
    following = figures
    chi_d = result.chi_d
    t_dock = result.t_dock_start_s
    if t_dock is not None:
        chi_d = [sample for sample in chi_d if sample[0] <= t_dock]
        if np.count_nonzero(truth.t <= t_dock) >= 2:
            following = compute_metrics(
                truth, path, t_end_s=t_dock, acceptance_radius_m=acceptance_radius_m
            ).summary()
        else:  # docked from the start: no path following to measure
            following = dict.fromkeys(figures)
    chi_tilde_deg, _ = reference_course_error(truth, chi_d)
    route_e = active_route_cross_track(
        truth, path, routes_in_truth_frame(result, scenario, home), t_end_s=t_dock,
        acceptance_radius_m=acceptance_radius_m,
    )  # fmt: skip
    if obstacle_rows is None:
        obstacle_rows = ObstacleWorld(scenario.obstacles).track(truth_rows[:, 0])
    min_clearance, collisions = obstacle_figures(truth, obstacle_rows)
    legs = np.diff(np.asarray(path, dtype=float), axis=0)
    mission_length = float(np.sum(np.hypot(legs[:, 0], legs[:, 1])))
    summary.update(
        duration_s=duration,
        cross_track_median_m=following["cross_track_median_m"],
        cross_track_max_m=following["cross_track_max_m"],
        route_cross_track_median_m=float(np.median(np.abs(route_e))) if len(route_e) else None,
        course_error_median_deg=chi_tilde_deg,
        los_course_error_median_deg=following["los_course_error_median_deg"],
        energy=figures["energy_tau2"],
        path_length_m=figures["path_length_m"],
        extra_length_m=figures["path_length_m"] - mission_length,
        min_clearance_m=min_clearance,
        collisions=collisions,
        final_distance_m=figures["final_distance_m"],
        legs_completed=figures["legs_completed"],
        legs_total=figures["legs_total"],
        real_time_factor=(duration / wall_s) if wall_s > 0 else None,
    )
    return summary


def comparable(summary: dict[str, object]) -> dict[str, object]:
    """The summary without the fields that depend on the machine (:data:`WALL_TIME_KEYS`)."""
    return {k: v for k, v in summary.items() if k not in WALL_TIME_KEYS}


def readable(value: float | None, digits: int = 2) -> str:
    """``value`` to ``digits`` significant figures, never in exponent form, as a person reads a
    measured figure (0.017805 -> "0.018", 0.4712 -> "0.47", 123.4 -> "123"); "n/a" for None."""
    if value is None:
        return "n/a"
    if value == 0.0 or not math.isfinite(value):
        return f"{value:g}"
    decimals = max(0, digits - 1 - math.floor(math.log10(abs(value))))
    return f"{value:.{decimals}f}"


def result_line(summary: dict[str, object]) -> str:
    """The one line a run ends with: completion, median errors, real-time factor (rounded to
    what they mean; summary.json keeps every digit)."""
    rtf = summary["real_time_factor"]
    return (
        f"{'completed' if summary['completed'] else 'NOT completed'} ({summary['reason']}); "
        f"median cross-track {readable(summary['cross_track_median_m'])} m, "
        f"median course error {readable(summary['course_error_median_deg'])} deg, "
        f"real-time factor {'n/a' if rtf is None else f'{rtf:.0f}x'}"
    )
