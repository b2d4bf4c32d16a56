"""Cost per 50 Hz step of the guidance and control chain (LOS, two reference models, PI surge,
course controller, allocation), each piece alone and the whole chain, from Python.

Run: .venv/bin/python benchmarks/bench_control.py [--steps N]
"""

from __future__ import annotations

import argparse
import math
import time

from autopilot.control.allocation import AllocationParameters, ControlAllocation
from autopilot.control.course_controller import COURSE_CONTROLLERS, make_course_controller
from autopilot.control.pi_surge import PiSurgeController, SurgeGains
from autopilot.guidance.los import LosGuidance, LosParameters
from autopilot.guidance.reference_model import ReferenceModelParameters, ThirdOrderReferenceModel
from plant.otter import OtterModel, OtterParameters
from plant.thrusters import ThrusterParameters

H = 0.02
WAYPOINTS = [(0.0, 30.0), (20.0, 30.0), (70.0, 20.0), (110.0, 20.0), (130.0, 10.0), (180.0, 10.0)]


def _time_us(fn, steps: int) -> float:
    best = math.inf
    for _ in range(5):
        t0 = time.perf_counter()
        fn(steps)
        best = min(best, time.perf_counter() - t0)
    return best / steps * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=50_000)
    steps = parser.parse_args().steps

    model = OtterModel.from_parameters(OtterParameters())
    thrusters = ThrusterParameters()
    xs = [0.02 * i for i in range(steps)]  # positions along the first leg, 1 m/s

    def bench_los(n, integral=False):
        los = LosGuidance(WAYPOINTS, LosParameters(integral=integral, acceptance_radius_m=0.5))
        upd = los.update
        for i in range(n):
            upd(xs[i % 1000], 30.3, H)

    def bench_ref(n):
        ref = ThirdOrderReferenceModel(ReferenceModelParameters.course(), wrap=True)
        step = ref.step
        for i in range(n):
            step(1.0 if (i // 500) % 2 else -1.0, H)

    def bench_surge(n):
        c = PiSurgeController(SurgeGains.from_model(model, thrusters))
        step = c.step
        for _ in range(n):
            step(0.98, 1.0, 0.0, H)

    def bench_course(name):
        def run(n):
            c = make_course_controller(name, model, thrusters)
            step = c.step
            for i in range(n):
                step(0.01 * (i % 7), 0.001, 0.0, 0.0, 0.0, H)

        return run

    def bench_alloc(n):
        a = ControlAllocation(AllocationParameters.from_model(model, thrusters))
        allocate = a.allocate
        for i in range(n):
            allocate(80.0, 0.1 * (i % 200) - 10.0)

    def bench_chain(name):
        def run(n):
            los = LosGuidance(WAYPOINTS)
            ref_chi = ThirdOrderReferenceModel(ReferenceModelParameters.course(), wrap=True)
            ref_u = ThirdOrderReferenceModel(ReferenceModelParameters.surge(), x0=1.0)
            surge = PiSurgeController(SurgeGains.from_model(model, thrusters))
            course = make_course_controller(name, model, thrusters)
            alloc = ControlAllocation(AllocationParameters.from_model(model, thrusters))
            # bound methods, as a node's loop would hold them
            los_update, chi_step, u_step = los.update, ref_chi.step, ref_u.step
            surge_step, course_step, allocate = surge.step, course.step, alloc.allocate
            for i in range(n):
                g = los_update(xs[i % 1000], 30.3, H)
                chi_d, chi_d_dot, chi_d_ddot = chi_step(g.chi_r, H)
                u_d, u_d_dot, _ = u_step(1.0, H)
                tau_1 = surge_step(0.99, u_d, u_d_dot, H)
                tau_6 = course_step(0.01, 0.001, chi_d, chi_d_dot, chi_d_ddot, H)
                allocate(tau_1, tau_6)

        return run

    def bench_loop(n):
        for i in range(n):
            xs[i % 1000]

    rows = [
        ("empty loop (overhead)", bench_loop),
        ("LOS update", bench_los),
        ("ILOS update", lambda n: bench_los(n, integral=True)),
        ("reference model step", bench_ref),
        ("PI surge step", bench_surge),
        *[(f"course {name} step", bench_course(name)) for name in COURSE_CONTROLLERS],
        ("allocation", bench_alloc),
        *[(f"chain ({name})", bench_chain(name)) for name in COURSE_CONTROLLERS],
    ]
    print(f"us per step, best of 5 runs of {steps} steps")
    for label, fn in rows:
        print(f"  {label:<24s} {_time_us(fn, steps):6.2f}")


if __name__ == "__main__":
    main()
