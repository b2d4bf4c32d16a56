"""Where a 50 Hz step of the in-process run goes, on the thesis mission (the Monte-Carlo's
speed target, 1000x real time per core, is 20 us per step).

    .venv/bin/python benchmarks/bench_inprocess_loop.py [--repeat 3]

Flies runs of missions/thesis.waypoints in the thesis world (the Monte-Carlo's draws, seed
2020, PID, PID-SMC and STC in turn) through ``gcs.montecarlo.runner.run_one`` and prints, for
the fastest of ``--repeat`` rounds, microseconds per simulated step of:

- the quiet steps, the steps without an event that plant and autopilot make in one
  compiled loop (``autopilot.node.quiet_steps``), and their share of the steps;
- of the other steps, the plant core (``PlantSim.step_commands``: dynamics, thrusters,
  current, sensors, radar, dock camera) and the autopilot's step (``InternalPlant._deliver``:
  the sensors as message fields, the node's handlers, the filter, guidance, the controller,
  modes and failsafes, telemetry due), both per step of all steps;
- the parts of that step: the filter, the control step (path following, docking and the
  manoeuvre's compiled step in it, avoidance checks), the radar scans into the obstacle map,
  the telemetry streams;
- the combined in-process loop (``run_one``'s wall and CPU time over its steps: the two
  above, the ground station's sequence, the truth rows, the summary), and its real-time
  factor (simulated time from arming to completion over wall time, as the study's rows give
  it).

CPU time is the steadier figure on a machine shared with other work.

``bench_sitl.py --plant internal,udp`` gives the real-time factors of ``otter-sitl run
--plant internal`` and over UDP; ``bench_montecarlo.py`` the study's runs/s on 1 and 2 workers.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from autopilot.docking.maneuver import DockingManeuver
from autopilot.navigation.estimator import NavigationFilter
from autopilot.node.internal_plant import InternalPlant
from autopilot.node.node import AutopilotNode
from autopilot.node.quiet_steps import QuietSteps
from autopilot.vehicle.vehicle import Vehicle
from gcs.montecarlo.cli import DEFAULT_SCENARIO, build_study
from gcs.montecarlo.runner import run_one
from gcs.montecarlo.study import Study, StudyDistributions
from plant.sim import PlantSim

ROOT = Path(__file__).resolve().parents[1]
THESIS_MISSION = ROOT / "missions" / "thesis.waypoints"
CONTROLLERS = ("pid", "pidsmc", "stc")
BUDGET_US = 20.0  # 1 / (1000 x 50 Hz)


class _Timed:
    """Wall time spent in one method of a class, over all its calls, while installed."""

    def __init__(self, cls: type, name: str) -> None:
        self.cls, self.name = cls, name
        self.original = getattr(cls, name)
        self.seconds = 0.0
        self.calls = 0

    def __enter__(self) -> _Timed:
        original, clock = self.original, time.perf_counter

        def timed(*args, **kwargs):
            t0 = clock()
            try:
                return original(*args, **kwargs)
            finally:
                self.seconds += clock() - t0
                self.calls += 1

        setattr(self.cls, self.name, timed)
        return self

    def __exit__(self, *exc: object) -> None:
        setattr(self.cls, self.name, self.original)


#: What the autopilot's step is made of (each timed on its own run: timers nest).
AUTOPILOT_PARTS = (
    (NavigationFilter, "handle_imu", "filter predict (IMU)"),
    (Vehicle, "handle_gnss", "filter GNSS update"),
    (Vehicle, "control_step", "control step (modes, guidance, control)"),
    (Vehicle, "_follow_path", "  of which path following"),
    (Vehicle, "_docking_step", "  of which docking"),
    (DockingManeuver, "step", "    of which the manoeuvre's compiled step"),
    (Vehicle, "_avoidance_check", "  of which avoidance checks"),
    (Vehicle, "handle_obstacle_distance", "radar scans into the obstacle map"),
    (AutopilotNode, "_stream", "telemetry streams due"),
)


def _one_run(study: Study, run_index: int, controller: str) -> dict[str, float]:
    """The figures of one run: the loop alone first, then its parts (timers cost a little)."""
    w0, c0 = time.perf_counter(), time.process_time()
    row = run_one(study, 0, run_index, controller)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    made = []
    quiet_run = QuietSteps.run

    def counted(self, *args):
        result = quiet_run(self, *args)
        made.append(result[0])
        return result

    QuietSteps.run = counted
    try:
        with (
            _Timed(PlantSim, "step_commands") as plant,
            _Timed(InternalPlant, "_deliver") as step,
            _Timed(QuietSteps, "run") as quiet,
        ):
            run_one(study, 0, run_index, controller)
    finally:
        QuietSteps.run = quiet_run
    steps = plant.calls + sum(made)
    figures = {
        "plant core (steps with an event)": plant.seconds / steps * 1e6,
        "autopilot step (steps with an event)": step.seconds / steps * 1e6,
        "quiet steps, plant and autopilot in one loop": quiet.seconds / steps * 1e6,
        "share of the steps quiet [%]": 100.0 * sum(made) / steps,
    }
    for cls, name, label in AUTOPILOT_PARTS:
        with _Timed(cls, name) as part:
            run_one(study, 0, run_index, controller)
        figures[f"  {label}"] = part.seconds / steps * 1e6
    figures["combined in-process loop"] = wall / steps * 1e6
    figures["combined in-process loop, CPU time"] = cpu / steps * 1e6
    if row["status"] != "completed":
        raise SystemExit(f"run {run_index} {controller}: {row['status']}, {row['reason']}")
    figures["real-time factor"] = row["duration_s"] / row["wall_s"]
    figures["steps"] = steps
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="rounds of three runs")
    args = parser.parse_args()
    study = build_study(
        [THESIS_MISSION],
        [DEFAULT_SCENARIO],
        controllers=CONTROLLERS,
        seed=2020,
        runs=args.repeat,
        distributions=StudyDistributions(),
        timeout_s=300.0,
    )
    run_one(study, 0, 0, "pid")  # warm-up: kernels loaded, caches filled
    loop = "combined in-process loop, CPU time"
    best: dict[str, float] | None = None
    for run_index in range(args.repeat):
        for controller in CONTROLLERS:
            figures = _one_run(study, run_index, controller)
            if best is None or figures[loop] < best[loop]:
                best = figures
            print(
                f"run {run_index} {controller:<6} {figures['steps']:.0f} steps, "
                f"{figures['combined in-process loop']:.1f} us/step wall, "
                f"{figures[loop]:.1f} us/step CPU, "
                f"{figures['real-time factor']:.0f}x real time"
            )
    assert best is not None
    print("the run of least CPU time per step:")
    for name, value in best.items():
        if name != "steps":
            unit = "x" if name == "real-time factor" else "" if "%" in name else " us/step"
            print(f"  {name:<46} {value:8.1f}{unit}")
    print(f"  (1000x real time is {BUDGET_US:.0f} us/step)")


if __name__ == "__main__":
    main()
