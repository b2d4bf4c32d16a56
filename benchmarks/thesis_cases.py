"""Thesis Tables 5.1 and 5.2 reproduced: the three course controllers on Cases 1 and 2.

Each run is the in-process lockstep loop of ``tests/support/closed_loop.py`` (plant
core + the autopilot's Vehicle core, the mission of ``missions/thesis.waypoints``, the scenarios
``missions/thesis_case1.toml`` / ``thesis_case2.toml``). Errors are judged from the TRUE state by
``gcs.metrics.compute_metrics``; the figures per controller and case are

- median |e| [m] and median |chi - chi_LOS| [deg] (thesis' Median e, Median chi~);
- E(4.7) = int (tau_1^2 + tau_6^2) dt of the COMMANDED tau (the autopilot's energy meter), the
  thesis' "energy consumption";
- the physical propeller figures from the true state: thrust work int sum |T_i V_a| dt [J] with
  V_a the surge speed through the water, and the shaft-power proxy int sum k |n|^3 dt [N rad].

Two windows: "to goal" = start -> mission complete (the thesis' Matlab loop breaks when the goal
is reached, so its 250 s is an upper bound, not the integration window), and "250 s" = a fixed
250 s with the boat in HOLD (propellers stopped, drifting) after completion.

Run: .venv/bin/python benchmarks/thesis_cases.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from gcs.metrics import compute_metrics

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "support"))
from closed_loop import (
    CASES,
    CONTROLLERS,
    THESIS_WAYPOINTS_NE,
    propeller_energy_truth,
    run_closed_loop,
)

T_MAX_S = 250.0
LABEL = {"pid": "PID", "pidsmc": "PID-SMC", "stc": "STC"}
#: Thesis Table 5.1 (case 1) and Table 5.2 (case 2): median e [m], median chi~ [deg], energy.
THESIS = {
    1: {
        "pid": (0.067, 0.91, 1_198_466),
        "pidsmc": (0.024, 0.28, 1_188_604),
        "stc": (0.025, 0.23, 1_189_946),
    },
    2: {
        "pid": (0.461, 5.44, 2_144_215),
        "pidsmc": (0.164, 1.78, 2_149_471),
        "stc": (0.047, 0.49, 2_134_574),
    },
}


def _ordering(values: dict[str, float]) -> str:
    """'yes' if STC <= PID-SMC < PID holds for these figures."""
    holds = values["stc"] <= values["pidsmc"] < values["pid"]
    return "yes" if holds else "NO"


def main() -> None:
    results: dict[tuple[str, int], dict[str, float]] = {}
    t0 = time.perf_counter()
    for case in CASES:
        for controller in CONTROLLERS:
            run = run_closed_loop(controller, case, t_max_s=T_MAX_S, hold_after_complete=True)
            if not run.completed or run.energy_complete is None:
                raise RuntimeError(f"{controller} case {case}: mission not complete in 250 s")
            goal = run.truth(run.t_complete_s)
            m_goal = compute_metrics(goal, THESIS_WAYPOINTS_NE)
            full = run.truth()
            m_full = compute_metrics(full, THESIS_WAYPOINTS_NE)
            work_goal, shaft_goal = propeller_energy_truth(goal)
            work_full, shaft_full = propeller_energy_truth(full)
            results[controller, case] = {
                "t_goal": run.t_complete_s - run.t_start_s,
                "e": m_goal.cross_track_median_m,
                "chi": m_goal.los_course_error_median_deg or float("nan"),
                "E": run.energy_complete.E_tau,
                "E_truth": m_goal.energy_tau2,
                "W": work_goal,
                "P": shaft_goal,
                "e250": m_full.cross_track_median_m,
                "chi250": m_full.los_course_error_median_deg or float("nan"),
                "E250": run.energy_end.E_tau,
                "W250": work_full,
                "P250": shaft_full,
            }
    wall = time.perf_counter() - t0

    for case in CASES:
        table = "5.1 (weak current, V_c0 = 0.1 m/s)" if case == 1 else "5.2 (strong, 0.5 m/s)"
        print(f"\nCase {case}, thesis Table {table}")
        print("  window start -> mission complete (as the thesis' loop)")
        print(
            f"  {'controller':10s} {'t_goal':>7s} {'med e':>8s} {'med chi~':>9s} "
            f"{'E(4.7) cmd':>12s} {'E(4.7) true':>12s} {'W_prop [J]':>11s} "
            f"{'shaft proxy':>12s} | {'thesis e':>8s} {'chi~':>6s} {'E(4.7)':>11s}"
        )
        for c in CONTROLLERS:
            r = results[c, case]
            th_e, th_chi, th_E = THESIS[case][c]
            print(
                f"  {LABEL[c]:10s} {r['t_goal']:6.1f}s {r['e']:7.3f}m {r['chi']:8.2f}° "
                f"{r['E']:12,.0f} {r['E_truth']:12,.0f} {r['W']:11,.0f} {r['P']:12,.0f} | "
                f"{th_e:7.3f}m {th_chi:5.2f}° {th_E:11,}"
            )
        print("  window fixed 250 s (HOLD, propellers stopped, after completion)")
        for c in CONTROLLERS:
            r = results[c, case]
            print(
                f"  {LABEL[c]:10s} {'':7s} {r['e250']:7.3f}m {r['chi250']:8.2f}° "
                f"{r['E250']:12,.0f} {'':12s} {r['W250']:11,.0f} {r['P250']:12,.0f}"
            )
        print("  STC <= PID-SMC < PID ?", end="")
        for key, name in (("e", "median e"), ("chi", "median chi~"), ("E", "E(4.7)")):
            ours = _ordering({c: results[c, case][key] for c in CONTROLLERS})
            index = ("e", "chi", "E").index(key)
            theirs = _ordering({c: THESIS[case][c][index] for c in CONTROLLERS})
            print(f"  {name}: {ours} (thesis {theirs})", end=";")
        print()
    print(f"\n6 runs of {T_MAX_S:.0f} s simulated in {wall:.1f} s wall")


if __name__ == "__main__":
    main()
