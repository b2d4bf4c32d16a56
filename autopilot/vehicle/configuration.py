"""From the parameter table to the configuration of every core, in one place.

The parameter table (``autopilot.vehicle.parameters``) says, for every parameter, which field of
:class:`AutopilotConfiguration` it sets; this module reads that path both ways. The controller
gains' defaults are derived from the vessel model (pole placement (4.10) on the
linear models (4.8)/(4.9), Tables 4.2-4.4), so a change of payload retunes them; the parameter
table then holds what the user set. :func:`model_derived_defaults` computes the derived values
for the table's declaration, :func:`build_configuration` turns a table back into the frozen
configurations of the navigation filter, the guidance and the controllers.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from autopilot.avoidance.obstacle_avoidance import AvoidanceParameters
from autopilot.avoidance.replanner import ReplanParameters
from autopilot.avoidance.route_pruning import max_turn_rad
from autopilot.control.allocation import AllocationParameters
from autopilot.control.design import HullModel, PropellerModel
from autopilot.control.pi_surge import SurgeGains
from autopilot.control.pid_course import PidCourseGains
from autopilot.control.pid_smc import PidSmcGains
from autopilot.control.super_twisting import StcGains
from autopilot.docking.maneuver import DockingParameters
from autopilot.guidance.los import LosParameters
from autopilot.guidance.reference_model import ReferenceModelParameters
from autopilot.navigation.estimator import NavigationParameters
from autopilot.vehicle.parameters import (
    MODEL_DERIVED_NAMES,
    ParameterTable,
    default_parameter_specs,
)


@dataclass(frozen=True)
class VesselModel:
    """The vessel model the autopilot is designed for (hull and propellers).

    The autopilot's own model, not the simulator's: a model-mismatch study gives the autopilot
    another ``VesselModel`` and leaves the plant as it is.
    """

    hull: HullModel
    thrusters: PropellerModel

    @classmethod
    def otter(cls) -> VesselModel:
        """The thesis' Otter without payload (Appendix A)."""
        return cls(HullModel(), PropellerModel())


@dataclass(frozen=True)
class FailsafeConfiguration:
    """Arming and failsafe rules, converted once from their parameters.

    Attributes
    ----------
    arming_check : bool
        ARMING_CHECK: pre-arm checks before arming.
    gcs_enabled : bool
        FS_GCS_ENABLE: the GCS failsafe acts while armed.
    gcs_timeout_s : float
        FS_GCS_TIMEOUT: time without a HEARTBEAT from ``gcs_system_id`` before it acts [s].
    gcs_system_id : int
        SYSID_MYGCS: the ground station whose HEARTBEAT counts.
    gcs_action_rtl : bool
        FS_ACTION: return to launch (else hold).
    ekf_action_hold : bool
        FS_EKF_ACTION: hold once the navigation filter is no longer trusted (else report).
    mission_done : int
        MIS_DONE_BEHAVE: 0 HOLD, 1 LOITER, 2 HOLD and disarm once the mission is complete.
    clear_resume : bool
        FS_CLEAR_ACTION: resume AUTO when a failsafe clears (else LOITER where the boat is).
    plant_timeout_s : float
        FS_PLANT_TIMEOUT: link time without a sensor step from the plant, while it is not
        waiting for our answer, before the plant link counts as lost [s].
    """

    arming_check: bool
    gcs_enabled: bool
    gcs_timeout_s: float
    gcs_system_id: int
    gcs_action_rtl: bool
    ekf_action_hold: bool
    mission_done: int
    clear_resume: bool
    plant_timeout_s: float


@dataclass(frozen=True)
class AutopilotConfiguration:
    """Everything the cores need, derived from one parameter table."""

    course_controller: str
    surge: SurgeGains
    pid: PidCourseGains
    pidsmc: PidSmcGains
    stc: StcGains
    course_reference: ReferenceModelParameters
    surge_reference: ReferenceModelParameters
    los: LosParameters
    cruise_speed_mps: float
    allocation: AllocationParameters
    navigation: NavigationParameters
    failsafe: FailsafeConfiguration
    avoidance: AvoidanceParameters
    docking: DockingParameters
    dock_camera_sigma_m: float
    dock_camera_sigma_per_m: float
    loiter_radius_m: float
    loiter_speed_gain: float


def _design_blocks(vessel: VesselModel) -> dict[str, object]:
    """The configuration blocks before the table is applied: gains and limits derived from the
    design model (pole placement (4.10), actuator authority, the hull's half width the
    avoidance keeps clear), the other cores' own defaults."""
    hull, thrusters = vessel.hull, vessel.thrusters
    return {
        "surge": SurgeGains.from_model(hull, thrusters),
        "pid": PidCourseGains.from_model(hull, thrusters),
        "pidsmc": PidSmcGains.from_model(hull, thrusters),
        "stc": StcGains.from_model(hull, thrusters),
        "course_reference": ReferenceModelParameters.course(),
        "surge_reference": ReferenceModelParameters.surge(),
        "los": LosParameters(),
        "navigation": NavigationParameters(),
        "avoidance": AvoidanceParameters(replan=ReplanParameters(half_width_m=0.5 * hull.beam_m)),
        "docking": DockingParameters(),
    }


#: The blocks with fields derived from other blocks' values (:func:`_derived_changes`).
_DERIVED_BLOCKS = ("avoidance", "docking")


def model_derived_defaults(vessel: VesselModel) -> dict[str, float]:
    """Parameter defaults derived from the vessel model (gains and reference models): the value
    each :data:`MODEL_DERIVED_NAMES` parameter's ``config`` path has before the table is
    applied."""
    blocks = _design_blocks(vessel)
    defaults = {}
    for spec in default_parameter_specs({}):
        if spec.name in MODEL_DERIVED_NAMES:
            block, _, name = spec.config.partition(".")
            defaults[spec.name] = getattr(blocks[block], name)
    return defaults


def default_parameter_table(vessel: VesselModel) -> ParameterTable:
    """The parameter table with model-derived defaults."""
    return ParameterTable(default_parameter_specs(model_derived_defaults(vessel)))


def build_configuration(table: ParameterTable, vessel: VesselModel) -> AutopilotConfiguration:
    """Turn parameter values into the cores' frozen configurations.

    Every parameter with a ``config`` path sets that field (through its ``to_config``); the
    design blocks keep what no parameter sets (output ranges, step clamps), and the
    avoidance's and docking's derived fields follow from the guidance they serve
    (:func:`_derived_changes`).

    Raises
    ------
    ValueError
        (from the dataclasses' validation) if a combination of values is inconsistent.
    """
    blocks = _design_blocks(vessel)
    changes: dict[str, dict] = {name: {} for name in (*blocks, "failsafe")}
    top: dict[str, object] = {}
    for spec in table.specs:
        if spec.config is None:
            continue
        value = table.get(spec.name)
        if spec.to_config is not None:
            value = spec.to_config(value)
        *path, name = spec.config.split(".")
        target = changes[path[0]] if path else top
        for part in path[1:]:
            target = target.setdefault(part, {})
        target[name] = value
    configured = {
        name: _replaced(base, changes[name])
        for name, base in blocks.items()
        if name not in _DERIVED_BLOCKS
    }
    docking_speed = changes["docking"].get("speed_mps", blocks["docking"].speed_mps)
    for name, derived in _derived_changes(configured, top, docking_speed).items():
        configured[name] = _replaced(blocks[name], _merged(changes[name], derived))
    return AutopilotConfiguration(
        **configured,
        **top,
        failsafe=FailsafeConfiguration(**changes["failsafe"]),
        allocation=AllocationParameters.from_model(vessel.hull, vessel.thrusters),
    )


def _replaced(base: object, changes: dict) -> object:
    """``base`` with ``changes`` applied, a nested dict changing a nested block, each block
    built (and validated) once."""
    return dataclasses.replace(
        base,
        **{
            name: _replaced(getattr(base, name), value) if isinstance(value, dict) else value
            for name, value in changes.items()
        },
    )


def _merged(a: dict, b: dict) -> dict:
    """The nested dicts ``a`` and ``b`` in one (``b`` wins)."""
    out = dict(a)
    for name, value in b.items():
        out[name] = _merged(out.get(name, {}), value) if isinstance(value, dict) else value
    return out


#: Waypoint spacing of a replanned route as a multiple of the acceptance radius (> 1, so
#: that reaching one replanned waypoint never also reaches the next: no cut corners).
SPACING_PER_RADIUS = 1.5


def _turn_rate(course_reference: ReferenceModelParameters) -> float:
    """The course rate [rad/s] a replanned corner may ask for: the mean rate of a 90 deg
    turn of the course reference model under its acceleration limit a (half accelerating,
    half braking: 0.5 sqrt(a pi / 2)), at most its rate limit."""
    return min(
        course_reference.rate_max, 0.5 * math.sqrt(0.5 * math.pi * course_reference.accel_max)
    )


def _derived_changes(
    configured: dict[str, object], top: dict[str, object], docking_speed_mps: float
) -> dict[str, dict]:
    """The avoidance's and docking's fields that follow from the guidance they serve: the
    LOS lookahead, a replanned route's spacing, floor and corner limit from the acceptance
    radius, cruise speed and course reference model, and the speed the berth is touched at
    (at most the docking speed)."""
    los: LosParameters = configured["los"]
    radius = los.acceptance_radius_m
    turn_rate = _turn_rate(configured["course_reference"])
    return {
        "avoidance": {
            "lookahead_m": los.lookahead_m,
            "replan": {
                "spacing_m": SPACING_PER_RADIUS * radius,
                "floor_m": radius,
                "max_turn_rad": max_turn_rad(top["cruise_speed_mps"], turn_rate, radius),
            },
        },
        "docking": {
            "touch_speed_mps": min(0.1, docking_speed_mps),
            "approach_lookahead_m": los.lookahead_m,
        },
    }
