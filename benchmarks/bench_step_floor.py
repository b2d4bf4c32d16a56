"""The floor of an in-process Monte-Carlo step: what every 50 Hz step costs before the autopilot
does anything (the Monte-Carlo's speed target, 1000x real time per core, is 20 us per step).

    .venv/bin/python benchmarks/bench_step_floor.py [--steps 12500]

Prints microseconds per step of the plant core (``PlantSim.step_commands``: dynamics,
thrusters, current, sensor noise), of the fields of its HIL messages as the in-process runs hand
them to the node (``plant.hil.sensor_records``: HIL_SENSOR every step, HIL_GPS + ATTITUDE every
fifth, float32 as on the wire), and what is left of the 20 us for the autopilot node (filter,
guidance, control, modes, telemetry) and the ground station. For comparison it also prints the
message objects a memory link of messages would build (``plant.hil.sensor_messages`` and the
HIL_ACTUATOR_CONTROLS answer), which the in-process runs do not. ``bench_estimator.py`` and
``bench_control.py`` give the autopilot's compiled kernels alone, ``bench_inprocess_loop.py``
the whole step and its parts.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from plant.hil import sensor_messages, sensor_records
from plant.scenario import load_scenario
from plant.sim import PlantSim

SCENARIO = Path(__file__).resolve().parents[1] / "missions" / "thesis_case1.toml"
BUDGET_US = 20.0  # 1 / (1000 x 50 Hz)


def _best_us(fn, steps: int, repeat: int = 5) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn(steps)
        best = min(best, time.perf_counter() - t0)
    return best / steps * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=12_500, help="steps per measurement")
    args = parser.parse_args()
    plant = PlantSim(load_scenario(SCENARIO))
    plant.reset(1)

    def plant_steps(n: int) -> None:
        for _ in range(n):
            plant.step_commands(0.30, 0.31)

    # 50 consecutive outputs (10 GNSS samples among them), converted over and over
    outputs = [plant.step_commands(0.30, 0.31) for _ in range(50)]

    def records(n: int) -> None:
        for k in range(n):
            out = outputs[k % 50]
            sensor_records(out.imu, out.gnss, pressure_alt_m=0.0)

    def messages(n: int) -> None:
        for k in range(n):
            out = outputs[k % 50]
            sensor_messages(out.imu, out.gnss, pressure_alt_m=0.0)

    def answers(n: int) -> None:
        for _ in range(n):
            controls = [0.0] * 16
            controls[0], controls[1] = 0.30, 0.31
            mavlink.MAVLink_hil_actuator_controls_message(1, controls, 129, 1)

    parts = {
        "plant core step": _best_us(plant_steps, args.steps),
        "plant HIL fields (GNSS steps amortized)": _best_us(records, args.steps),
    }
    for name, us in parts.items():
        print(f"{name:<44} {us:6.2f} us/step")
    print("not in the in-process runs:")
    for name, fn in (
        ("plant HIL message objects", messages),
        ("HIL_ACTUATOR_CONTROLS answer object", answers),
    ):
        print(f"  {name:<42} {_best_us(fn, args.steps):6.2f} us/step")
    total = sum(parts.values())
    print(f"{'sum':<44} {total:6.2f} us/step")
    print(
        f"left of the {BUDGET_US:.0f} us of 1000x real time for the autopilot node and the "
        f"ground station: {BUDGET_US - total:.2f} us/step"
    )


if __name__ == "__main__":
    main()
