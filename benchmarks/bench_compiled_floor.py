"""The floor of a compiled 50 Hz step: the kernels one step of the in-process run calls,
each called from compiled code, against the same kernels called from Python as today.

    .venv/bin/python benchmarks/bench_compiled_floor.py [--steps 20000] [--repeat 5]

A run of missions/thesis.waypoints in the thesis world (the Monte-Carlo's draw 0, PID) is
flown in-process through ``gcs.montecarlo.runner.run_one`` until it follows its path at
``--at`` seconds; there the plant's and the autopilot's state is copied, and each kernel is
timed on copies of it:

- the plant core (``plant.sim._plant_step``: dynamics, thrusters, current, IMU and GNSS);
- the filter's IMU prediction (``kalman.imu_predict``);
- the filter's GNSS update (``kalman.gnss_update``), once every plant GNSS period;
- path following (``path_following_step``: LOS, reference models, controller, allocation,
  energy).

"in a compiled loop" is a loop compiled with numba that calls the kernel ``--steps`` times:
what a step costs once no Python runs between steps (the loop kernel of plant and
autopilot until the next event). "from Python" is the same calls made from a Python loop,
each through numba's dispatcher, as the node calls them. The sum of the first column is the
floor of a step with no event; the 1000x target of the Monte-Carlo is 20 us per step, and
what the floor leaves of it is what events (GNSS fixes, radar scans, telemetry, the ground
station) may cost on average. The radar scans into the obstacle map are timed by
``bench_obstacle_map.py``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from bench_step_floor import _best_us  # the fastest round's microseconds per call
from numba import njit

from autopilot.navigation import kalman as kf
from autopilot.vehicle.path_following import OK, path_following_step
from autopilot.vehicle.vehicle import Vehicle
from gcs.montecarlo.cli import DEFAULT_SCENARIO, build_study
from gcs.montecarlo.runner import run_one
from gcs.montecarlo.study import StudyDistributions
from plant import sim as plant_sim
from plant.sim import PlantSim

ROOT = Path(__file__).resolve().parents[1]
THESIS_MISSION = ROOT / "missions" / "thesis.waypoints"
BUDGET_US = 20.0  # 1 / (1000 x 50 Hz)


class _RunStoppedError(Exception):
    """Raised from inside the run once its state is copied: the run ends there."""


def _capture(at_s: float) -> dict:
    """Copies of the plant's and the autopilot's kernel state at the first path-following
    step at or after ``at_s`` [s] of study run 0 (PID)."""
    study = build_study(
        [THESIS_MISSION], [DEFAULT_SCENARIO], controllers=("pid",), seed=2020, runs=1,
        distributions=StudyDistributions(), timeout_s=None, obstacles_as="radar",
    )  # fmt: skip
    plants: list[PlantSim] = []
    state: dict = {}
    plant_init = PlantSim.__init__
    follow = Vehicle._follow_path

    def remember_plant(self, *args, **kwargs):
        plant_init(self, *args, **kwargs)
        plants.append(self)

    def capture(self, follower, dt):
        if self.t_s >= at_s and dt > 0.0:
            nav, plant = self.nav, plants[-1]
            los_b, legs = follower.kernel_arrays
            model = nav._models[round(dt * 1e6)]
            imu = nav._last_imu
            if not nav._have_attitude:
                mode = kf.ATT_FROM_GRAVITY
            elif nav._t - nav._t_att > nav._ins_stale_s:
                mode = kf.ATT_PROPAGATE_STALE
            else:
                mode = kf.ATT_PROPAGATE
            state.update(
                plant=(plant._work.copy(), plant._consts.copy(), plant._noise.copy()),
                gnss_every=int(plant._consts[plant_sim.C_GNSS_EVERY]),
                nav=(nav._buf.copy(), nav._work.copy(), model.copy()),
                imu=(np.array(imu.accel_b), np.array(imu.gyro_b), dt, nav._min_speed, mode),
                gnss=(nav._H_full.copy(), nav._R_full.copy(), nav.north_m, nav.east_m),
                follow=(los_b.copy(), legs.copy(), self.loop.buffer.copy(),
                        self._follow_in.copy(), self._follow_out.copy()),
            )  # fmt: skip
            raise _RunStoppedError
        return follow(self, follower, dt)

    PlantSim.__init__, Vehicle._follow_path = remember_plant, capture
    try:
        run_one(study, 0, 0, "pid")
    except _RunStoppedError:
        pass
    finally:
        PlantSim.__init__, Vehicle._follow_path = plant_init, follow
    if not state:
        raise SystemExit(f"the run never followed its path after {at_s} s")
    return state


@njit(cache=True)
def _plant_loop(n, work, consts, noise, block, k0):
    k = k0
    for i in range(n):
        k += 1
        plant_sim._plant_step(work, consts, noise, block, k, i % block.shape[0], 0.6, 0.55, True)


@njit(cache=True)
def _predict_loop(n, buf, work, model, accel_b, gyro_b, dt, mode, min_speed):
    for _ in range(n):
        kf.imu_predict(buf, work, model, accel_b, gyro_b, dt, mode, min_speed)


@njit(cache=True)
def _update_loop(n, buf, work, H, R, north_m, east_m, min_speed):
    for _ in range(n):
        kf.gnss_update(buf, work, H, R, north_m, east_m, 1.0, 0.1, 0.05, min_speed)


@njit(cache=True)
def _follow_loop(n, los_b, legs, chain, inp, out):
    for _ in range(n):
        path_following_step(los_b, legs, chain, inp, out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000, help="calls per round")
    parser.add_argument("--repeat", type=int, default=5, help="rounds (the fastest kept)")
    parser.add_argument("--at", type=float, default=60.0, help="flight time of the copy [s]")
    args = parser.parse_args()
    s = _capture(args.at)
    n, repeat = args.steps, args.repeat
    block = np.empty((plant_sim.BLOCK_STEPS, plant_sim.O_N))

    def plant(compiled: bool):
        work, consts, noise = (a.copy() for a in s["plant"])
        if compiled:
            return lambda m: _plant_loop(m, work, consts, noise, block, 1)

        def loop(m):
            for i in range(m):
                plant_sim._plant_step(
                    work, consts, noise, block, 2 + i, i % block.shape[0], 0.6, 0.55, True
                )

        return loop

    def predict(compiled: bool):
        buf, work, model = (a.copy() for a in s["nav"])
        accel, gyro, dt, min_speed, mode = s["imu"]
        if compiled:
            return lambda m: _predict_loop(m, buf, work, model, accel, gyro, dt, mode, min_speed)
        step = kf.imu_predict
        return lambda m: [
            step(buf, work, model, accel, gyro, dt, mode, min_speed) for _ in range(m)
        ]

    def update(compiled: bool):
        buf, work, _ = (a.copy() for a in s["nav"])
        H, R, north, east = s["gnss"]
        ms = s["imu"][3]
        if compiled:
            return lambda m: _update_loop(m, buf, work, H, R, north, east, ms)
        step = kf.gnss_update
        return lambda m: [step(buf, work, H, R, north, east, 1.0, 0.1, 0.05, ms) for _ in range(m)]

    def follow(compiled: bool):
        los_b, legs, chain, inp, out = (a.copy() for a in s["follow"])
        status = path_following_step(los_b.copy(), legs, chain.copy(), inp, out)[0]
        if status != OK:
            raise SystemExit(f"path following at the copy returned status {status}, not OK")
        if compiled:
            return lambda m: _follow_loop(m, los_b, legs, chain, inp, out)
        step = path_following_step
        return lambda m: [step(los_b, legs, chain, inp, out) for _ in range(m)]

    every = s["gnss_every"]
    rows = (
        ("plant core", plant, 1),
        ("filter IMU prediction", predict, 1),
        (f"filter GNSS update (1 step in {every})", update, every),
        ("path following", follow, 1),
    )
    print(f"{'kernel':38s} {'compiled loop':>14s} {'from Python':>12s}  [us per 50 Hz step]")
    total_c = total_p = 0.0
    for name, make, per in rows:
        make(True)(10)  # compile and load before timing
        c = _best_us(make(True), n, repeat) / per
        p = _best_us(make(False), n // 4, repeat) / per
        total_c += c
        total_p += p
        print(f"{name:38s} {c:11.2f} us {p:9.2f} us")
    print(f"{'sum: a step without events':38s} {total_c:11.2f} us {total_p:9.2f} us")
    print(
        f"1000x real time allows {BUDGET_US:.0f} us a step: the compiled floor leaves "
        f"{BUDGET_US - total_c:.1f} us for events; the floor alone is "
        f"{1e6 / 50 / total_c:.0f}x real time"
    )


if __name__ == "__main__":
    main()
