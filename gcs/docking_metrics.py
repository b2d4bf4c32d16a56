"""How well a run docked, from the plant's true state.

The berth is the mission's NAV_LAND (position about the scenario origin, heading param4;
without param4 the direction of the leg that arrives there). At the moment the vehicle
reported the mission complete on the berth ("Docked: ...") the true pose gives

- d = |p - p_berth| [m], the position error of CO;
- h = |ssa(psi - psi_berth)| [rad], the heading error;
- E = d + 0.75^d h, the pose error of the VRX docking task's scoring (d in m, h in rad);

and the whole run gives the largest speed into the quay at the start of a contact
(``impact_mps`` of the truth log) and the time from the first entry into the docking radius
to docked.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20.common import MAV_CMD_NAV_LAND

from autopilot.vehicle.mission_items import MissionItem, split_home
from gcs.metrics import TruthLogError
from plant.scenario import Scenario
from plant.truth_log import IMPACT_COLUMN

#: Keys of the docking figures in summary.json and the Monte-Carlo rows.
DOCK_KEYS = (
    "docked",
    "dock_position_error_m",
    "dock_heading_error_deg",
    "dock_pose_error",
    "impact_speed_mps",
    "dock_time_s",
    "dock_attempts",
)


def mission_berth(
    items: Sequence[MissionItem], scenario: Scenario
) -> tuple[float, float, float] | None:
    """(north_m, east_m, heading_rad) of the mission's first NAV_LAND about the scenario
    origin, None without one."""
    from gcs.summary import item_ne  # the summary imports this module

    _, nav = split_home(items)
    previous = None
    for item in nav:
        n, e = item_ne(item, scenario)
        if item.command == MAV_CMD_NAV_LAND:
            if not math.isnan(item.param4):
                heading = math.radians(item.param4)
            elif previous is not None:
                heading = math.atan2(float(e) - previous[1], float(n) - previous[0])
            else:
                heading = 0.0
            return float(n), float(e), heading
        previous = (float(n), float(e))
    return None


def load_impacts(path: str | os.PathLike[str]) -> np.ndarray | None:
    """The ``impact_mps`` column of a truth CSV, None when the file has none (no quay)."""
    path = Path(path)
    with path.open() as f:
        header = [name.strip() for name in f.readline().strip().split(",")]
    if IMPACT_COLUMN not in header:
        return None
    try:
        return np.loadtxt(
            path, delimiter=",", skiprows=1, ndmin=1, usecols=header.index(IMPACT_COLUMN)
        )
    except ValueError as exc:
        raise TruthLogError(f"truth {path}: cannot parse {IMPACT_COLUMN}: {exc}") from exc


def dock_metrics(
    *,
    truth_rows: np.ndarray,
    impacts_mps: np.ndarray | None,
    berth: tuple[float, float, float] | None,
    docked: bool,
    t_docked_s: float | None,
    attempts: int,
    dock_radius_m: float = 25.0,
) -> dict[str, object]:
    """The DOCK_KEYS figures of a run (None where they do not apply).

    Parameters
    ----------
    truth_rows : ndarray, shape (N, 17)
        Truth log, TRUTH_COLUMNS order (x, y in columns 7, 8, psi in 12).
    impacts_mps : ndarray, shape (N,), or None
        Speed into the quay at the start of each contact [m/s] (0 elsewhere); None without
        a quay.
    berth : (north_m, east_m, heading_rad) or None
        The mission's berth; None: a mission without NAV_LAND (every figure None).
    docked : bool
        The vehicle reported "Docked".
    t_docked_s : float or None
        Simulated time of the docking (the mission-complete time mark) [s].
    attempts : int
        Docking attempts begun.
    dock_radius_m : float
        DOCK_RADIUS [m], for ``dock_time_s``.
    """
    figures: dict[str, object] = dict.fromkeys(DOCK_KEYS)
    if berth is None:
        return figures
    figures["docked"] = bool(docked)
    figures["dock_attempts"] = int(attempts)
    if impacts_mps is not None and len(impacts_mps):
        figures["impact_speed_mps"] = float(np.max(impacts_mps))
    if not docked or t_docked_s is None or len(truth_rows) == 0:
        return figures
    t = truth_rows[:, 0]
    i = min(int(np.searchsorted(t, t_docked_s - 1e-9)), len(t) - 1)
    row = truth_rows[i]
    d = math.hypot(row[7] - berth[0], row[8] - berth[1])
    psi = float(row[12])
    h = abs(math.remainder(psi - berth[2], 2.0 * math.pi))
    figures["dock_position_error_m"] = d
    figures["dock_heading_error_deg"] = math.degrees(h)
    figures["dock_pose_error"] = d + 0.75**d * h
    inside = np.hypot(truth_rows[: i + 1, 7] - berth[0], truth_rows[: i + 1, 8] - berth[1])
    first = int(np.argmax(inside <= dock_radius_m)) if np.any(inside <= dock_radius_m) else i
    figures["dock_time_s"] = float(t[i] - t[first])
    return figures
