"""Microseconds per 50 Hz autopilot step, on a recorded sensor stream, per course controller.

One step is what the Vehicle core does for one HIL_SENSOR: ``handle_imu`` (filter predict),
every 5th step also ``handle_gnss`` + ``handle_attitude`` (10 Hz filter update), then
``control_step`` (mission logic, then LOS guidance, the two reference models, PI surge + course
controller, allocation and energy meter in one compiled call,
``autopilot.vehicle.path_following``). The target: <= 15 us.

Method: the thesis Case 2 mission is sailed once in closed loop (plant + Vehicle,
``tests/support/closed_loop.py``) recording the converted sensor frames, start ->
mission complete. A fresh Vehicle then replays the frames; only the Vehicle calls are inside the
timed loop (the plant does not run; the replay gives the same commands since the Vehicle is
deterministic). Best of ``--repeat`` replays. The breakdown:

- filter: the same frames into a fresh Vehicle without ``control_step`` (includes the
  lat/lon -> NED conversion of ``handle_gnss``);
- control: total - filter (mission logic, filter output reads, the compiled step);
- for reference, the parts' classes called one at a time from Python on the recorded inputs:
  ``LosGuidance.update`` and ``ControlLoop.step`` (the same compiled functions plus one
  Python call each; the Vehicle does not go through them on a normal step).

The parts cost more inside the full loop than alone (caches and branch predictors shared with
the other parts; the filter's derived outputs are converted on the first read after each
sample, inside ``control_step``), so a split timed inside the full loop is printed as well.

Obstacle avoidance when no obstacle is near (issue target: at most 3 us more per step): the
same replay with a fence exclusion circle 2 km away (the avoidance checks then run every
0.1 s of simulated time and find nothing), and with radar scans at 5 Hz that see nothing
(``Vehicle.handle_obstacle_distance`` inside the timed loop, as the node calls it).

Run: .venv/bin/python benchmarks/bench_autopilot_step.py [--case 2] [--repeat 7]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

import autopilot.vehicle.vehicle as vehicle_module
from autopilot.control.control_loop import ControlLoop
from autopilot.guidance.los import LosGuidance
from autopilot.guidance.speed_profile import surge_ramp
from autopilot.vehicle.mission_items import MAV_MISSION_TYPE_FENCE, MissionItem, MissionPlan
from autopilot.vehicle.mission_runner import first_nav_seq, route_from
from autopilot.vehicle.path_following import (
    F_CHI_R,
    F_D_FINAL,
    I_APPROACH_RADIUS,
    I_BERTH,
    I_CHI,
    I_DT,
    I_R,
    I_U,
    I_U_CRUISE,
    I_U_DOCK,
    OK,
)
from autopilot.vehicle.vehicle import MissionState, Vehicle

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "support"))
from closed_loop import (
    CONTROLLERS,
    SensorFrame,
    deliver,
    make_vehicle,
    run_closed_loop,
)

from plant.geodesy import ned_to_geodetic

TARGET_US = 15.0
H_S = 0.02


def _started_vehicle(controller: str, frames: tuple[SensorFrame, ...]) -> Vehicle:
    """A fresh Vehicle after frame 0, armed in AUTO (what the driver did at t = 0)."""
    v = make_vehicle(controller)
    deliver(v, frames[0])
    if not v.nav_ready:
        raise RuntimeError("navigation not ready on the first frame of the recording")
    for result in (v.mission_start(), v.arm()):
        if result.result != 0:
            raise RuntimeError(f"the replay Vehicle refused to start: {result.text}")
    v.control_step()
    return v


#: Nothing seen: 72 sectors at the 50 m range + 1 cm.
_EMPTY_SCAN = np.full(72, 50.01)


def _far_fence(v: Vehicle) -> MissionPlan:
    o = v.origin
    lat, lon, _ = ned_to_geodetic(2000.0, 2000.0, 0.0, o.lat_rad, o.lon_rad, o.alt_m)
    item = MissionItem.from_params(
        0, 0, 5004, (3.0, 0, 0, 0, math.degrees(float(lat)), math.degrees(float(lon)), 0),
        mission_type=MAV_MISSION_TYPE_FENCE,
    )  # fmt: skip
    return MissionPlan(MAV_MISSION_TYPE_FENCE, (item,))


def _time_full(controller: str, frames: tuple[SensorFrame, ...], variant: str = "") -> float:
    """The replay; variant "fence": a fence zone 2 km away, "radar": empty scans at 5 Hz."""
    v = _started_vehicle(controller, frames)
    if variant == "fence":
        v.set_fence(_far_fence(v))
    handle_imu, handle_gnss, handle_attitude = v.handle_imu, v.handle_gnss, v.handle_attitude
    control_step = v.control_step
    scan = v.handle_obstacle_distance if variant == "radar" else None
    five_degrees = math.radians(5.0)
    t0 = time.perf_counter()
    for k, (imu, gnss, attitude) in enumerate(frames[1:]):
        handle_imu(imu)
        if gnss is not None:
            handle_gnss(*gnss)
            handle_attitude(attitude)
        if scan is not None and k % 10 == 0:
            scan(imu.t_s, _EMPTY_SCAN, five_degrees, 0.0, 50.0, 0.5)
        control_step()
    dt = time.perf_counter() - t0
    if v.mission_state is not MissionState.COMPLETE:
        raise RuntimeError("the replay diverged from the recording (mission not complete)")
    return dt


def _time_split(controller: str, frames: tuple[SensorFrame, ...]) -> tuple[float, float]:
    """The full replay with a clock read between the filter calls and ``control_step``
    (adds ~0.1 us per read), so that each part is timed with the other one running between."""
    v = _started_vehicle(controller, frames)
    handle_imu, handle_gnss, handle_attitude = v.handle_imu, v.handle_gnss, v.handle_attitude
    control_step = v.control_step
    clock = time.perf_counter
    t_filter = t_control = 0.0
    for imu, gnss, attitude in frames[1:]:
        t0 = clock()
        handle_imu(imu)
        if gnss is not None:
            handle_gnss(*gnss)
            handle_attitude(attitude)
        t1 = clock()
        control_step()
        t_control += clock() - t1
        t_filter += t1 - t0
    return t_filter, t_control


def _time_filter(controller: str, frames: tuple[SensorFrame, ...]) -> float:
    v = _started_vehicle(controller, frames)
    handle_imu, handle_gnss, handle_attitude = v.handle_imu, v.handle_gnss, v.handle_attitude
    t0 = time.perf_counter()
    for imu, gnss, attitude in frames[1:]:
        handle_imu(imu)
        if gnss is not None:
            handle_gnss(*gnss)
            handle_attitude(attitude)
    return time.perf_counter() - t0


def _record_parts(controller: str, frames: tuple[SensorFrame, ...]):
    """Replay once (untimed) and record the inputs of guidance and of the control chain.

    The chain's inputs come from both ways the Vehicle runs it: inside the compiled
    path-following step (the usual step; chi_r and the ramped u_r are read back from its
    output) and through ``ControlLoop.step`` (the steps in which a waypoint is reached).
    """
    v = _started_vehicle(controller, frames)
    route = route_from(v.plan, first_nav_seq(v.plan), v.origin, v.home_ne())
    path = [(t.north_m, t.east_m) for t in route]
    positions: list[tuple[float, float, float]] = []
    chain_inputs: list[tuple[float, ...]] = []
    loop_step = v.loop.step
    kernel = vehicle_module.path_following_step

    def recording_step(*args: float):
        chain_inputs.append(args)
        return loop_step(*args)

    def recording_kernel(los_b, legs, chain, inp, out):
        result = kernel(los_b, legs, chain, inp, out)
        if result[0] == OK:
            chi, r, u, dt = (float(inp[i]) for i in (I_CHI, I_R, I_U, I_DT))
            u_r = float(inp[I_U_CRUISE])
            if inp[I_BERTH] != 0.0:
                u_r = surge_ramp(u_r, inp[I_U_DOCK], inp[I_APPROACH_RADIUS], out[F_D_FINAL])
            chain_inputs.append((chi, r, u, float(out[F_CHI_R]), float(u_r), dt))
        return result

    # this instance and this untimed recording pass only
    v.loop.step = recording_step
    vehicle_module.path_following_step = recording_kernel
    try:
        t_prev = v.t_s
        for frame in frames[1:]:
            deliver(v, frame)
            if v.mission_state is MissionState.ACTIVE:
                positions.append((v.nav.north_m, v.nav.east_m, v.t_s - t_prev))
            t_prev = v.t_s
            v.control_step()
    finally:
        vehicle_module.path_following_step = kernel
    return v, path, positions, chain_inputs


def _time_guidance(v: Vehicle, path, positions) -> float:
    los = LosGuidance(path, v.config.los)
    update = los.update
    t0 = time.perf_counter()
    for north, east, dt in positions:
        update(north, east, dt)
    return time.perf_counter() - t0


def _time_chain(v: Vehicle, chain_inputs) -> float:
    loop = ControlLoop(v.config)
    chi, r, u = chain_inputs[0][:3]
    loop.engage(chi, r, u)
    step = loop.step
    t0 = time.perf_counter()
    for args in chain_inputs:
        step(*args)
    return time.perf_counter() - t0


def _best(fn, repeat: int) -> float:
    return min(fn() for _ in range(repeat))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", type=int, default=2, choices=(1, 2))
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()

    print(f"thesis case {args.case}, 50 Hz steps (GNSS/INS at 10 Hz), best of {args.repeat}")
    print(
        f"{'controller':10s} {'steps':>6s} {'total':>8s} {'filter':>8s} {'control':>8s}   "
        f"[us/step]  target <= {TARGET_US:.0f} us   (alone: LosGuidance.update, ControlLoop.step)"
    )
    for controller in CONTROLLERS:
        t0 = time.perf_counter()
        run = run_closed_loop(controller, args.case, record_frames=True)
        closed_loop_s = time.perf_counter() - t0
        frames = run.frames
        n = len(frames) - 1
        _time_full(controller, frames)  # warm-up (numba caches, allocator)
        total = _best(lambda c=controller, f=frames: _time_full(c, f), args.repeat) / n
        filt = _best(lambda c=controller, f=frames: _time_filter(c, f), args.repeat) / n
        v, path, positions, chain_inputs = _record_parts(controller, frames)
        guid = _best(lambda v=v, p=path, x=positions: _time_guidance(v, p, x), args.repeat) / len(
            positions
        )
        chain = _best(lambda v=v, x=chain_inputs: _time_chain(v, x), args.repeat) / len(
            chain_inputs
        )
        control = total - filt
        splits = [_time_split(controller, frames) for _ in range(args.repeat)]
        in_filter, in_control = min(splits, key=sum)
        flag = "ok" if total * 1e6 <= TARGET_US else "OVER"
        print(
            f"{controller:10s} {n:6d} {total * 1e6:8.2f} {filt * 1e6:8.2f} {control * 1e6:8.2f}   "
            f"{flag:4s}       (alone: {guid * 1e6:.2f}, {chain * 1e6:.2f})"
        )
        print(
            f"{'':10s} inside the full loop: filter calls {in_filter / n * 1e6:.2f} us, "
            f"control_step {in_control / n * 1e6:.2f} us"
        )
        # interleaved with the plain replay, so that a change of machine load hits all three
        best = {"": math.inf, "fence": math.inf, "radar": math.inf}
        for _ in range(args.repeat):
            for variant in best:
                best[variant] = min(best[variant], _time_full(controller, frames, variant))
        for variant, what in (("fence", "fence zone 2 km away"), ("radar", "empty radar scans")):
            print(
                f"{'':10s} avoidance, {what}: {best[variant] / n * 1e6:.2f} us/step "
                f"({(best[variant] - best['']) / n * 1e6:+.2f} us against the interleaved plain"
                f" replay, target <= +3 us)"
            )
        sim_s = run.truth_rows[-1, 0]
        print(
            f"{'':10s} whole closed loop (plant + frames + Vehicle + truth log): "
            f"{closed_loop_s / (sim_s / H_S) * 1e6:.1f} us/step, "
            f"{sim_s / closed_loop_s:.0f}x real time"
        )


if __name__ == "__main__":
    main()
