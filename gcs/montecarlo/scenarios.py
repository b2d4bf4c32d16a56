"""The random scenario of one Monte-Carlo run (thesis 4.3, 4.7.2, 5).

Run i of mission m draws, from ``SeedSequence(study.seed, spawn_key=(m, i))`` alone (so any
run can be recomputed without the others, on any worker):

1. the initial current V_c(0) ~ U[V_c0_min, V_c0_max] and crab angle beta_c(0) ~
   U[beta_c0_min, beta_c0_max] (thesis 5: "a random value within the assumptions stated in
   1.6"), then the Gauss-Markov evolution (4.4)-(4.5) of the base scenario file, whose noise
   comes from the run's plant seed;
2. 1..n_max obstacles of safe radius R_o (4.7.2, Table 4.6), their centres "in the original
   path of the USV": uniform along the path's arc length, away from its two ends;
3. the plant seed (sensor noise, current noise), the second child of the run's SeedSequence.

The world is then set as in the thesis' chapter 5: the boat starts on the first waypoint,
heading for the second, at the base scenario's initial surge; the shore the current decays
toward (Fig. 4.5) and the dock (if the base scenario has one) are at the last waypoint.

Every controller flies the same draw. The obstacles are recorded and put into the plant's
world, where they reach the autopilot as the study's ``obstacles_as`` says: "radar", the
plant's radar sees them (OBSTACLE_DISTANCE); "fence", the radar is off and the ground station
uploads them as fence exclusion circles (:func:`run_fence`) with the fence protocol. Either
way the run's clearance and collisions are measured against where they really were.

:func:`scenario_to_toml` writes a scenario in the format of ``plant.scenario`` such that
``load_scenario`` reads back the same Scenario bit for bit (degrees are chosen so that the
loader's conversion gives back the exact radians); ``montecarlo replay`` uses it to hand one
run to the UDP SITL.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.vehicle.mission_items import MissionItem
from gcs.docking_metrics import mission_berth
from gcs.montecarlo.study import Study, StudyError
from gcs.summary import mission_targets_ne
from plant.environment import CurrentParameters
from plant.geodesy import ned_to_geodetic
from plant.radar import RadarParameters
from plant.scenario import (
    DockPose,
    InitialPose,
    Obstacle,
    Scenario,
    ScenarioError,
    ShorePoint,
    _file_keys,
)
from plant.sensors import GnssParameters, ImuParameters

__all__ = [
    "RunScenario",
    "draw_scenario",
    "path_points_ne",
    "plant_seed",
    "run_fence",
    "run_seed_sequence",
    "scenario_to_toml",
]

_DEG_TO_RAD = math.pi / 180.0  # the loader's factor: degrees in files become d * (pi / 180)


@dataclass(frozen=True)
class RunScenario:
    """The draw of one run.

    Attributes
    ----------
    scenario : Scenario
        The world of the run (its ``seed`` is the plant seed).
    V_c0_mps : float
        Initial current speed [m/s].
    beta_c0_rad : float
        Initial direction the current flows toward [rad], NED.
    obstacles : tuple of Obstacle
        The obstacles drawn (also in ``scenario.obstacles``).
    """

    scenario: Scenario
    V_c0_mps: float
    beta_c0_rad: float
    obstacles: tuple[Obstacle, ...]

    @property
    def seed(self) -> int:
        """The plant seed [-], >= 0."""
        return self.scenario.seed


def run_seed_sequence(
    study_seed: int, mission_index: int, run_index: int
) -> np.random.SeedSequence:
    """The SeedSequence of one run: ``SeedSequence(study_seed, spawn_key=(m, i))``.

    Parameters
    ----------
    study_seed, mission_index, run_index : int
        All >= 0.
    """
    for name, value in (
        ("study_seed", study_seed),
        ("mission_index", mission_index),
        ("run_index", run_index),
    ):
        if not isinstance(value, int | np.integer) or isinstance(value, bool) or value < 0:
            raise StudyError(f"run_seed_sequence: {name}: expected an integer >= 0, got {value!r}")
    return np.random.SeedSequence(int(study_seed), spawn_key=(int(mission_index), int(run_index)))


def plant_seed(study_seed: int, mission_index: int, run_index: int) -> int:
    """The plant seed of one run [-], in [0, 2**63): the second child of its SeedSequence.

    Independent of the draws, so that a run whose draw fails still has its seed recorded.
    """
    plant_ss = run_seed_sequence(study_seed, mission_index, run_index).spawn(2)[1]
    return int(plant_ss.generate_state(1, np.uint64)[0] >> np.uint64(1))


def path_points_ne(study: Study, mission_index: int) -> np.ndarray:
    """The mission's targets (north, east) [m] about its base scenario's origin, shape (K, 2).

    Raises
    ------
    StudyError
        If the mission has fewer than two targets (no path to draw on).
    """
    spec = study.missions[mission_index]
    targets = mission_targets_ne(spec.mission, spec.scenario, (0.0, 0.0))
    if len(targets) < 2:
        raise StudyError(
            f"Study.missions[{mission_index}] ({spec.name}): expected at least 2 waypoints "
            f"(a path), got {len(targets)}"
        )
    return np.asarray(targets, dtype=float)


def _point_on_path(points: np.ndarray, s: float) -> tuple[float, float]:
    """Position (north, east) [m] at arc length s [m] along the polyline ``points``."""
    legs = np.diff(points, axis=0)
    lengths = np.hypot(legs[:, 0], legs[:, 1])
    start = 0.0
    for k, length in enumerate(lengths):
        if s <= start + length or k == len(lengths) - 1:
            f = 0.0 if length == 0.0 else min(max((s - start) / length, 0.0), 1.0)
            p = points[k] + f * legs[k]
            return float(p[0]), float(p[1])
        start += length
    raise AssertionError("unreachable: the loop returns on the last leg")


def _file_angle(rad: float) -> float:
    """The angle [rad] a scenario file can hold exactly: degrees(rad) * (pi/180), within an
    ulp of ``rad``; the loader reads it back bit for bit, so a replay flies the same world."""
    return math.degrees(rad) * _DEG_TO_RAD


def draw_scenario(study: Study, mission_index: int, run_index: int) -> RunScenario:
    """The scenario of run ``run_index`` of mission ``mission_index`` (see module docstring).

    Parameters
    ----------
    study : Study
        The study (its seed and distributions; the mission's base scenario).
    mission_index : int
        Index into ``study.missions``.
    run_index : int
        Run number, >= 0 (not limited by ``study.runs``).

    Raises
    ------
    StudyError
        A mission without a path, or a path too short for the obstacle clearance.
    ScenarioError
        A draw the base scenario refuses (e.g. V_c(0) above its saturation V_max).
    """
    if not 0 <= mission_index < len(study.missions):
        raise StudyError(
            f"draw_scenario: mission_index: expected 0..{len(study.missions) - 1}, "
            f"got {mission_index!r}"
        )
    spec = study.missions[mission_index]
    base = spec.scenario
    dist = study.distributions
    draw_ss = run_seed_sequence(study.seed, mission_index, run_index).spawn(2)[0]
    rng = np.random.default_rng(draw_ss)
    # The order of the draws is part of the study's definition: do not reorder.
    V_c0 = float(rng.uniform(dist.V_c0_min_mps, dist.V_c0_max_mps))
    beta_c0 = _file_angle(float(rng.uniform(dist.beta_c0_min_rad, dist.beta_c0_max_rad)))
    n_obstacles = int(rng.integers(dist.obstacles_min, dist.obstacles_max, endpoint=True))
    points = path_points_ne(study, mission_index)
    legs = np.diff(points, axis=0)
    length = float(np.sum(np.hypot(legs[:, 0], legs[:, 1])))
    clearance = dist.obstacle_end_clearance_m
    if n_obstacles and length <= 2.0 * clearance:
        raise StudyError(
            f"StudyDistributions.obstacle_end_clearance_m: mission {spec.name!r} is "
            f"{length:.1f} m long; expected more than 2 x {clearance!r} m to place obstacles"
        )
    obstacles = []
    for _ in range(n_obstacles):
        s = float(rng.uniform(clearance, length - clearance))
        R_o = float(rng.uniform(dist.R_o_min_m, dist.R_o_max_m))
        north, east = _point_on_path(points, s)
        obstacles.append(Obstacle(north, east, R_o))

    first, second, last = points[0], points[1], points[-1]
    psi0 = _file_angle(math.atan2(second[1] - first[1], second[0] - first[0]))
    last_leg = points[-1] - points[-2]
    try:
        current = dataclasses.replace(
            base.current, V_c0=V_c0, beta_c0=beta_c0, fixed=not dist.gauss_markov
        )
    except ValueError as exc:
        raise ScenarioError(f"{base.source}: current: run {run_index}: {exc}") from exc
    dock = None
    if base.dock is not None:
        # the berth of the mission (NAV_LAND param4) if it has one, else the last leg's course
        berth = mission_berth(spec.mission, base)
        heading = math.atan2(float(last_leg[1]), float(last_leg[0])) if berth is None else berth[2]
        dock = DockPose(float(last[0]), float(last[1]), _file_angle(heading))
    scenario = dataclasses.replace(
        base,
        name=f"{base.name}-{spec.name}-run{run_index}",
        seed=plant_seed(study.seed, mission_index, run_index),
        initial=InitialPose(float(first[0]), float(first[1]), psi0, base.initial.surge_mps),
        current=current,
        obstacles=tuple(obstacles),
        shore=ShorePoint(float(last[0]), float(last[1])),
        dock=dock,
        # fence mode: the obstacles come only through the fence
        radar=base.radar
        if study.obstacles_as == "radar"
        else dataclasses.replace(base.radar, enabled=False),
    )
    return RunScenario(scenario, V_c0, beta_c0, tuple(obstacles))


def run_fence(study: Study, mission_index: int, drawn: RunScenario) -> tuple[MissionItem, ...]:
    """The fence a run uploads: the mission's own, then, in fence mode, one exclusion circle
    (MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, param1 = R_o [m], MAV_FRAME_GLOBAL) per drawn
    obstacle at its centre, converted about the run's scenario origin."""
    fence = tuple(study.missions[mission_index].fence)
    if study.obstacles_as != "fence":
        return fence
    sc = drawn.scenario
    circles = []
    for k, o in enumerate(drawn.obstacles):
        lat, lon, _ = ned_to_geodetic(
            o.north_m, o.east_m, 0.0, sc.origin_lat_rad, sc.origin_lon_rad, sc.origin_alt_m
        )
        circles.append(
            MissionItem.from_params(
                len(fence) + k,
                mavlink.MAV_FRAME_GLOBAL,
                mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
                (o.radius_m, 0.0, 0.0, 0.0, math.degrees(lat), math.degrees(lon), 0.0),
                mission_type=mavlink.MAV_MISSION_TYPE_FENCE,
            )
        )
    return fence + tuple(circles)


# ------------------------------------------------------------------------------------ TOML
def _exact_degrees(rad: float, where: str) -> float:
    """A degree value d with d * (pi/180) == rad bit for bit (what the loader computes)."""
    d = math.degrees(rad)
    candidates = [d]
    up = down = d
    for _ in range(8):
        up, down = math.nextafter(up, math.inf), math.nextafter(down, -math.inf)
        candidates += [up, down]
    for c in candidates:
        if c * _DEG_TO_RAD == rad:
            return c
    raise ScenarioError(f"{where}: {rad!r} rad has no degree value that reads back exactly")


def _toml_value(value: object, where: str) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float | np.floating | np.integer):
        v = float(value)
        if not math.isfinite(v):
            raise ScenarioError(f"{where}: expected a finite number, got {value!r}")
        return repr(v)
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_toml_value(v, f"{where}[]") for v in value) + "]"
    raise ScenarioError(f"{where}: cannot write a {type(value).__name__} to TOML")


def _section(title: str, obj: object, where: str) -> list[str]:
    lines = [f"[{title}]"]
    for file_key, (name, factor) in _file_keys(type(obj)).items():
        value = getattr(obj, name)
        if factor != 1.0:
            value = _exact_degrees(value, f"{where}.{file_key}")
        lines.append(f"{file_key} = {_toml_value(value, f'{where}.{file_key}')}")
    return lines


def _string(value: str) -> str:
    return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'


def scenario_to_toml(scenario: Scenario) -> str:
    """The scenario file text of ``scenario`` (format of :mod:`plant.scenario`).

    ``load_scenario`` of the text gives back ``scenario`` (but for its ``source``) bit for bit.

    Raises
    ------
    ScenarioError
        A value TOML cannot hold (not finite).
    """
    s = scenario
    where = s.name
    lines = [
        f"# Scenario {s.name}, written by gcs.montecarlo.scenarios.scenario_to_toml",
        f"name = {_string(s.name)}",
        f"seed = {int(s.seed)}",
        f"h_s = {_toml_value(s.h_s, 'h_s')}",
        "",
        "[origin]",
        f"lat_deg = {_toml_value(_exact_degrees(s.origin_lat_rad, 'origin.lat_deg'), 'lat')}",
        f"lon_deg = {_toml_value(_exact_degrees(s.origin_lon_rad, 'origin.lon_deg'), 'lon')}",
        f"alt_m = {_toml_value(s.origin_alt_m, 'origin.alt_m')}",
        "",
        "[initial]",
        f"north_m = {_toml_value(s.initial.north_m, 'initial.north_m')}",
        f"east_m = {_toml_value(s.initial.east_m, 'initial.east_m')}",
        "heading_deg = "
        + _toml_value(_exact_degrees(s.initial.heading_rad, "initial.heading_deg"), "heading"),
        f"surge_mps = {_toml_value(s.initial.surge_mps, 'initial.surge_mps')}",
        "",
    ]
    if not isinstance(s.current, CurrentParameters):
        raise ScenarioError(f"{where}: current: expected CurrentParameters")
    lines += [*_section("current", s.current, "current"), ""]
    lines += ["[thrusters]", f"T_n_s = {_toml_value(s.thruster_T_n_s, 'thrusters.T_n_s')}", ""]
    if not isinstance(s.imu, ImuParameters) or not isinstance(s.gnss, GnssParameters):
        raise ScenarioError(f"{where}: imu/gnss: expected ImuParameters/GnssParameters")
    lines += [*_section("imu", s.imu, "imu"), ""]
    lines += [*_section("gnss", s.gnss, "gnss"), ""]
    for k, o in enumerate(s.obstacles):
        lines += [
            "[[obstacles]]",
            f"north_m = {_toml_value(o.north_m, f'obstacles[{k}].north_m')}",
            f"east_m = {_toml_value(o.east_m, f'obstacles[{k}].east_m')}",
            f"radius_m = {_toml_value(o.radius_m, f'obstacles[{k}].radius_m')}",
        ]
        # velocities and the radar only when set: a base scenario's text (in a stored study
        # definition) stays what it was before they existed
        if o.north_mps or o.east_mps:
            lines += [
                f"north_mps = {_toml_value(o.north_mps, f'obstacles[{k}].north_mps')}",
                f"east_mps = {_toml_value(o.east_mps, f'obstacles[{k}].east_mps')}",
            ]
        lines.append("")
    if s.radar != RadarParameters():
        lines += [*_section("radar", s.radar, "radar"), ""]
    if s.dock is not None:
        heading = _exact_degrees(s.dock.heading_rad, "dock.heading_deg")
        lines += [
            "[dock]",
            f"north_m = {_toml_value(s.dock.north_m, 'dock.north_m')}",
            f"east_m = {_toml_value(s.dock.east_m, 'dock.east_m')}",
            f"heading_deg = {_toml_value(heading, 'dock.heading_deg')}",
            "",
        ]
    if s.shore is not None:
        lines += [
            "[shore]",
            f"north_m = {_toml_value(s.shore.north_m, 'shore.north_m')}",
            f"east_m = {_toml_value(s.shore.east_m, 'shore.east_m')}",
            "",
        ]
    return "\n".join(lines)
