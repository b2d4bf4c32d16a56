"""In-process lockstep driver: the plant core and the autopilot's Vehicle core, no MAVLink.

Thesis chapter 5 (Cases 1 and 2) and Fig. 4.1: the plant (:class:`plant.sim.PlantSim`) is
stepped at h = 0.02 s; each step's readings go to the Vehicle in the order the lockstep SITL
delivers them (IMU, then GNSS, then INS attitude), then the Vehicle's control step answers with
the two propeller commands that the plant holds over the next step. The Vehicle runs its real
mission, navigation filter, LOS guidance, reference models, controller and allocation; only the
MAVLink encoding of :class:`autopilot.node.node.AutopilotNode` is left out.

A test harness, not a way to fly: shared by ``tests/autopilot/test_closed_loop.py`` and the
scripts ``benchmarks/thesis_cases.py`` and ``benchmarks/bench_autopilot_step.py``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from autopilot.navigation.measurements import AttitudeSample, ImuSample
from autopilot.vehicle.configuration import VesselModel, default_parameter_table
from autopilot.vehicle.mission_items import MissionPlan
from autopilot.vehicle.parameters import COURSE_CONTROLLER_VALUES
from autopilot.vehicle.vehicle import ItemReached, MissionState, Vehicle
from gcs.metrics import TruthLog, propeller_thrust
from gcs.mission_file import read_mission_file
from plant.scenario import load_scenario
from plant.sensors import GnssReading, ImuReading
from plant.sim import PlantSim

REPO_ROOT = Path(__file__).resolve().parents[2]  # the checkout: tests/support/ -> root
MISSION_FILE = REPO_ROOT / "missions" / "thesis.waypoints"
#: The thesis path (Appendix C listing) in local NED about the scenario origin, (north, east) [m].
THESIS_WAYPOINTS_NE = ((0.0, 30.0), (20.0, 30.0), (70.0, 20.0), (110.0, 20.0), (130.0, 10.0),
                       (180.0, 10.0))  # fmt: skip
#: Mission sequence numbers of those waypoints in ``missions/thesis.waypoints`` (0 is home).
THESIS_WAYPOINT_SEQS = (1, 2, 3, 4, 5, 6)
CASES = (1, 2)
CONTROLLERS = ("pid", "pidsmc", "stc")


class DriverError(RuntimeError):
    """The closed loop could not be started (a command was refused)."""


def scenario_path(case: int) -> Path:
    """``missions/thesis_case<case>.toml``; case 1 = weak current, 2 = strong current."""
    if case not in CASES:
        raise ValueError(f"case: expected one of {CASES}, got {case!r}")
    return REPO_ROOT / "missions" / f"thesis_case{case}.toml"


class SensorFrame(NamedTuple):
    """The autopilot's inputs of one plant step, already converted (what the node builds).

    Attributes
    ----------
    imu : ImuSample or None
        Specific force and angular rate, body FRD.
    gnss : tuple or None
        Arguments of :meth:`Vehicle.handle_gnss`: (t_s, lat_rad, lon_rad, alt_m, vel_ned,
        heading_rad).
    attitude : AttitudeSample or None
        INS roll and pitch [rad].
    """

    imu: ImuSample | None
    gnss: tuple[float, float, float, float, tuple[float, float, float], float] | None
    attitude: AttitudeSample | None


def sensor_frame(imu: ImuReading | None, gnss: GnssReading | None) -> SensorFrame:
    """Convert one step's plant readings to the Vehicle's inputs (SI, radians, sim time [s])."""
    imu_sample = None if imu is None else ImuSample(imu.time_usec * 1e-6, imu.accel_b, imu.gyro_b)
    if gnss is None:
        return SensorFrame(imu_sample, None, None)
    t_s = gnss.time_usec * 1e-6
    vel = (float(gnss.vel_ned[0]), float(gnss.vel_ned[1]), float(gnss.vel_ned[2]))
    fix = (t_s, gnss.lat_rad, gnss.lon_rad, gnss.alt_m, vel, gnss.heading_rad)
    return SensorFrame(imu_sample, fix, AttitudeSample(t_s, gnss.roll_rad, gnss.pitch_rad))


def deliver(vehicle: Vehicle, frame: SensorFrame) -> None:
    """Feed one frame in the SITL order: IMU, then GNSS, then attitude."""
    if frame.imu is not None:
        vehicle.handle_imu(frame.imu)
    if frame.gnss is not None:
        vehicle.handle_gnss(*frame.gnss)
    if frame.attitude is not None:
        vehicle.handle_attitude(frame.attitude)


def make_vehicle(controller: str, parameters: Mapping[str, float] | None = None) -> Vehicle:
    """A Vehicle with the default (model-derived) table, CRS_CTRL = ``controller``, the thesis
    mission loaded, and any parameter overrides applied (names as in the parameter table)."""
    if controller not in COURSE_CONTROLLER_VALUES:
        raise ValueError(
            f"controller: expected one of {tuple(COURSE_CONTROLLER_VALUES)}, got {controller!r}"
        )
    vessel = VesselModel.otter()
    table = default_parameter_table(vessel).set("CRS_CTRL", COURSE_CONTROLLER_VALUES[controller])
    for name, value in (parameters or {}).items():
        table = table.set(name, value)
    vehicle = Vehicle(vessel, table)
    vehicle.set_plan(MissionPlan(0, tuple(read_mission_file(MISSION_FILE).mission)))
    return vehicle


class EnergySnapshot(NamedTuple):
    """The autopilot's energy meter (autopilot.control.energy) at one instant.

    Attributes
    ----------
    E_tau : float
        (4.7) int (tau_1^2 + tau_6^2) dt of the commanded tau [N^2 s, mixed units].
    thrust_work_J : float
        int sum |T_i V_a| dt from the commanded shaft speeds and the estimated surge [J].
    shaft_energy_proxy : float
        int sum k_i |n_i|^3 dt [N rad].
    time_s : float
        Time the meter ran [s] (only while the controllers run).
    """

    E_tau: float
    thrust_work_J: float
    shaft_energy_proxy: float
    time_s: float


def _energy(vehicle: Vehicle) -> EnergySnapshot:
    m = vehicle.loop.energy
    return EnergySnapshot(m.E_tau, m.thrust_work_J, m.shaft_energy_proxy, m.time_s)


@dataclass(frozen=True)
class ClosedLoopRun:
    """What a closed-loop run produced.

    Attributes
    ----------
    controller : str
        "pid", "pidsmc" or "stc".
    case : int
        1 (weak current) or 2 (strong current).
    truth_rows : ndarray, shape (N, 17)
        The plant's true state in :data:`plant.truth_log.TRUTH_COLUMNS` order, from the start of the
        mission (arming) to the end of the run, one row per step.
    t_start_s : float
        Simulated time the mission started [s].
    t_complete_s : float or None
        Simulated time the mission state became COMPLETE [s]; None if it never did.
    reached : tuple of (int, float)
        (mission seq, time [s]) of every MISSION_ITEM_REACHED, in order.
    energy_complete : EnergySnapshot or None
        Energy meter at completion.
    energy_end : EnergySnapshot
        Energy meter at the end of the run.
    frames : tuple of SensorFrame
        The recorded sensor stream, one frame per step from t = 0 (empty unless recorded).
    """

    controller: str
    case: int
    truth_rows: NDArray[np.float64]
    t_start_s: float
    t_complete_s: float | None
    reached: tuple[tuple[int, float], ...]
    energy_complete: EnergySnapshot | None
    energy_end: EnergySnapshot
    frames: tuple[SensorFrame, ...] = ()

    @property
    def completed(self) -> bool:
        """The mission reached its final item."""
        return self.t_complete_s is not None

    def truth(self, t_end_s: float | None = None) -> TruthLog:
        """The true state as a :class:`gcs.metrics.TruthLog`, up to ``t_end_s`` [s] if given."""
        rows = self.truth_rows
        if t_end_s is not None:
            rows = rows[rows[:, 0] <= t_end_s + 1e-9]
        return TruthLog.from_rows(rows, f"{self.controller} case {self.case}")


def run_closed_loop(
    controller: str,
    case: int,
    *,
    t_max_s: float = 250.0,
    hold_after_complete: bool = False,
    parameters: Mapping[str, float] | None = None,
    seed: int | None = None,
    record_frames: bool = False,
) -> ClosedLoopRun:
    """Sail the thesis mission in lockstep, plant core + Vehicle core.

    Parameters
    ----------
    controller : str
        Course controller, "pid", "pidsmc" or "stc".
    case : int
        Thesis case, 1 (weak current, V_c0 = 0.1 m/s) or 2 (strong, V_c0 = 0.5 m/s).
    t_max_s : float
        Simulated time limit [s], > 0 (the thesis' 250 s).
    hold_after_complete : bool
        Keep stepping after the mission completes (docked on the thesis berth, the Vehicle
        holds it) until ``t_max_s``; False stops at completion, as the thesis' loop does.
    parameters : mapping of str to float, optional
        Parameter-table overrides (e.g. ``{"STC_ALPHA_MAX": 1000.0}``).
    seed : int, optional
        Plant seed (currents and sensor noise); default the scenario's.
    record_frames : bool
        Keep the converted sensor stream (for replay benchmarks).

    Returns
    -------
    ClosedLoopRun

    Raises
    ------
    DriverError
        If navigation never becomes ready or the Vehicle refuses mission start or arming.
    """
    if not (math.isfinite(t_max_s) and t_max_s > 0.0):
        raise ValueError(f"t_max_s: expected a finite time > 0 s, got {t_max_s!r}")
    plant = PlantSim(load_scenario(scenario_path(case)))
    out = plant.initial_output if seed is None else plant.reset(seed)
    vehicle = make_vehicle(controller, parameters)
    frames: list[SensorFrame] = []
    rows: list[NDArray[np.float64]] = []
    reached: list[tuple[int, float]] = []
    t_start: float | None = None
    t_complete: float | None = None
    energy_complete: EnergySnapshot | None = None
    while True:
        frame = sensor_frame(out.imu, out.gnss)
        if record_frames:
            frames.append(frame)
        deliver(vehicle, frame)
        if t_start is None and vehicle.nav_ready:
            for what, result in (
                ("mission start", vehicle.mission_start()),
                ("arm", vehicle.arm()),
            ):
                if result.result != 0:
                    raise DriverError(f"{what} refused at t = {plant.time_s} s: {result.text}")
            t_start = plant.time_s
        c_left, c_right = vehicle.control_step()
        t_now = plant.time_s
        for event in vehicle.drain_events():
            if isinstance(event, ItemReached):
                reached.append((event.seq, t_now))
        if t_start is not None:
            rows.append(plant.truth_row())
            if t_complete is None and vehicle.mission_state is MissionState.COMPLETE:
                t_complete = t_now
                energy_complete = _energy(vehicle)
                if not hold_after_complete:
                    break
        elif t_now > 10.0:
            raise DriverError(f"navigation not ready after {t_now} s of GNSS and IMU")
        if t_now + 0.5 * plant.h_s > t_max_s:
            break
        out = plant.step_commands(c_left, c_right)
    assert t_start is not None  # the loop only leaves through a break after the start
    return ClosedLoopRun(
        controller=controller,
        case=case,
        truth_rows=np.array(rows),
        t_start_s=t_start,
        t_complete_s=t_complete,
        reached=tuple(reached),
        energy_complete=energy_complete,
        energy_end=_energy(vehicle),
        frames=tuple(frames),
    )


def propeller_energy_truth(truth: TruthLog) -> tuple[float, float]:
    """Physical propeller figures from the TRUE state, forward Euler (4.6).

    Returns
    -------
    thrust_work_J : float
        int sum_i |T_i V_a| dt [J], V_a = surge speed relative to the water
        u - V_c cos(beta_c - psi) (no wake fraction in the Otter model).
    shaft_energy_proxy : float
        int sum_i |T_i n_i| dt = int sum_i k_i |n_i|^3 dt [N rad], shaft power up to the torque
        coefficient.
    """
    T1, T2 = propeller_thrust(truth.n1), propeller_thrust(truth.n2)
    u_r = truth.u - truth.V_c * np.cos(truth.beta_c - truth.psi)
    dt = np.diff(truth.t)
    work = (np.abs(T1) + np.abs(T2)) * np.abs(u_r)
    shaft = np.abs(T1 * truth.n1) + np.abs(T2 * truth.n2)
    return float(np.sum(work[:-1] * dt)), float(np.sum(shaft[:-1] * dt))


def reach_distances_m(
    run: ClosedLoopRun, waypoints_ne: Sequence[tuple[float, float]] = THESIS_WAYPOINTS_NE
) -> list[float]:
    """True distance [m] from the boat to each reached waypoint at the step it was reached.

    Pairs ``run.reached`` with ``waypoints_ne`` by position (the run must have reached as many
    items as there are waypoints).
    """
    rows = run.truth_rows
    out = []
    for (_, t_s), (north, east) in zip(run.reached, waypoints_ne, strict=True):
        k = int(np.searchsorted(rows[:, 0], t_s - 1e-9))
        out.append(math.hypot(rows[k, 7] - north, rows[k, 8] - east))
    return out
