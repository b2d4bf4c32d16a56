"""Thesis Q1: the slowest docking speed at which the Otter stays controllable in a current.

Sweeps the docking speed DOCK_SPEED against the initial current speed V_c0 (direction
beta_c0 = 60 deg, crossing the approach line as in the thesis cases; Gauss-Markov evolution and
the decay toward the shore of the scenario) and docks, for each cell, on the thesis berth from
the last waypoint of the thesis path (130, 10) m -> berth (180, 10) m, heading north. Each run
is the in-process lockstep of ``gcs.inprocess`` (the real autopilot node, plant core and ground
station sequence); the figures come from the true state (``gcs.docking_metrics``).

Writes ``q1_table.csv`` (one row per cell: docked, attempts, position / heading / pose errors,
impact speed, docking time) and ``q1_heatmap.png`` (docking success and position error over
the grid) into ``--out``, and prints the table.

Run: .venv/bin/python benchmarks/docking_speed_sweep.py --out out/q1 [--controller stc]
     [--speeds 0.05,0.1,0.15,0.2,0.3] [--currents 0,0.1,0.2,0.3,0.4,0.5] [--workers 2]
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import math
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from autopilot.control.course_controller import COURSE_CONTROLLER_VALUES
from autopilot.vehicle.mission_items import MissionItem
from gcs.docking_metrics import DOCK_KEYS, dock_metrics, mission_berth
from gcs.inprocess import run_in_process
from gcs.run_sequence import RunPlan, quiet_streams
from plant.geodesy import ned_to_geodetic
from plant.scenario import InitialPose, load_scenario

SCENARIO = Path(__file__).resolve().parents[1] / "missions" / "thesis_case1.toml"
START_NE = (130.0, 10.0)
BERTH_NE = (180.0, 10.0)
BETA_C0_RAD = math.radians(60.0)
TIMEOUT_S = 600.0


def _item(seq: int, command: int, ne: tuple[float, float], origin) -> MissionItem:
    lat, lon, _ = ned_to_geodetic(ne[0], ne[1], 0.0, *origin)
    return MissionItem(
        seq, 3, command, param4=0.0,
        x=round(math.degrees(float(lat)) * 1e7), y=round(math.degrees(float(lon)) * 1e7),
    )  # fmt: skip


def run_cell(controller: str, speed_mps: float, current_mps: float) -> dict[str, object]:
    """One docking at DOCK_SPEED ``speed_mps`` [m/s] with V_c0 ``current_mps`` [m/s]."""
    base = load_scenario(SCENARIO)
    scenario = dataclasses.replace(
        base.with_overrides(V_c0=current_mps, beta_c0=BETA_C0_RAD),
        initial=InitialPose(*START_NE, 0.0, 1.0),
    )
    mission = [
        _item(0, 16, START_NE, scenario.origin),
        _item(1, 16, START_NE, scenario.origin),
        _item(2, 21, BERTH_NE, scenario.origin),
    ]
    plan = RunPlan(
        mission,
        parameters={
            "CRS_CTRL": float(COURSE_CONTROLLER_VALUES[controller]),
            "DOCK_SPEED": speed_mps,
        },
        streams=quiet_streams(),
        timeout_s=TIMEOUT_S,
    )
    run = run_in_process(scenario, plan)
    result = run.sequence.result
    figures = dock_metrics(
        truth_rows=run.truth,
        impacts_mps=run.impacts,
        berth=mission_berth(mission, scenario),
        docked=result.docked,
        t_docked_s=result.t_complete_s,
        attempts=result.dock_attempts,
    )
    return {
        "controller": controller,
        "dock_speed_mps": speed_mps,
        "V_c0_mps": current_mps,
        "reason": result.reason,
        **figures,
    }


def _cell(row: dict, key: str, spec: str) -> str:
    return "-" if row[key] is None else format(row[key], spec)


def _floats(text: str) -> list[float]:
    return [float(v) for v in text.split(",") if v.strip()]


def _heatmap(rows: list[dict], speeds: list[float], currents: list[float], path: Path) -> None:
    from matplotlib.figure import Figure

    success = np.full((len(speeds), len(currents)), np.nan)
    error = np.full_like(success, np.nan)
    for r in rows:
        i, j = speeds.index(r["dock_speed_mps"]), currents.index(r["V_c0_mps"])
        success[i, j] = 1.0 if r["docked"] else 0.0
        if r["dock_position_error_m"] is not None:
            error[i, j] = r["dock_position_error_m"]
    fig = Figure(figsize=(10, 4.2), layout="constrained")
    for ax, data, title, cmap in zip(
        fig.subplots(1, 2),
        (success, error),
        ("Docked (1) / not (0)", "Position error when docked [m]"),
        ("RdYlGn", "viridis"),
        strict=True,
    ):
        image = ax.imshow(data, origin="lower", aspect="auto", cmap=cmap)
        ax.set_xticks(range(len(currents)), [f"{c:g}" for c in currents])
        ax.set_yticks(range(len(speeds)), [f"{s:g}" for s in speeds])
        ax.set_xlabel("Initial current V_c0 [m/s]")
        ax.set_ylabel("DOCK_SPEED [m/s]")
        ax.set_title(title, fontsize=9)
        fig.colorbar(image, ax=ax)
    fig.suptitle(f"Thesis Q1: docking speed x current ({rows[0]['controller']})")
    fig.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--controller", choices=sorted(COURSE_CONTROLLER_VALUES), default="stc")
    parser.add_argument("--speeds", type=_floats, default=[0.05, 0.1, 0.15, 0.2, 0.3])
    parser.add_argument("--currents", type=_floats, default=[0.0, 0.1, 0.2, 0.3, 0.4, 0.5])
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    cells = [(args.controller, s, c) for s in args.speeds for c in args.currents]
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        rows = list(pool.map(run_cell, *zip(*cells, strict=True)))
    columns = ["controller", "dock_speed_mps", "V_c0_mps", "reason", *DOCK_KEYS]
    with open(args.out / "q1_table.csv", "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
    _heatmap(rows, args.speeds, args.currents, args.out / "q1_heatmap.png")
    print(f"{'speed':>6} {'V_c0':>5} {'docked':>6} {'att':>3} {'d [m]':>7} {'h [deg]':>7} "
          f"{'impact':>7} {'time [s]':>8}  reason")  # fmt: skip
    for r in rows:
        print(
            f"{r['dock_speed_mps']:6.2f} {r['V_c0_mps']:5.2f} {r['docked']!s:>6} "
            f"{r['dock_attempts']:3d} {_cell(r, 'dock_position_error_m', '7.3f'):>7} "
            f"{_cell(r, 'dock_heading_error_deg', '7.2f'):>7} "
            f"{_cell(r, 'impact_speed_mps', '7.3f'):>7} {_cell(r, 'dock_time_s', '8.1f'):>8}  "
            f"{r['reason']}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
