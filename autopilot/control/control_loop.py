"""The control chain of one step, thesis Fig. 4.1: reference models -> controllers -> allocation.

Guidance gives the course reference chi_r and the surge reference u_r; the third-order
reference models (3.76)/(3.77) smooth them into (chi_d, chi_d_dot, chi_d_ddot) and
(u_d, u_d_dot); the PI surge controller (3.44a) and the selected course controller (PID
(3.44b), PID-SMC (3.64) or STC (3.72)) give tau_1 and tau_6; control allocation (3.26)-(3.30)
turns them into the two shaft speeds. The energy figures (4.7) accumulate on the way.

The chain is engaged with :meth:`ControlLoop.engage`, which restarts the reference models from
the measured course and speed and clears every integrator and adaptive gain, as PX4 and
ArduPilot do when a controller becomes active (STYLE rule 5).

Speed: each part keeps its gains and state in a view of one float64 buffer and has its step as
a numba function; :func:`control_chain_step` calls them all in one compiled call, because six
Python calls at 50 Hz would cost more than the equations (``benchmarks/bench_control.py``
measures both). The parts' classes stay the interface for
reading their state (integrals, sliding variables, energy) and for using one part alone; they
run the very same functions, so there is one implementation of each equation.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from autopilot.control.allocation import AL_SIZE, ControlAllocation, allocate_yaw_first
from autopilot.control.course_controller import CourseController
from autopilot.control.design import ControllerInputError
from autopilot.control.energy import EN_SIZE, EnergyMeter, energy_add
from autopilot.control.pi_surge import SU_SIZE, PiSurgeController, pi_surge_step
from autopilot.control.pid_course import PC_SIZE, PidCourseController, pid_course_step
from autopilot.control.pid_smc import PS_SIZE, PidSmcController, pid_smc_step
from autopilot.control.super_twisting import ST_SIZE, SuperTwistingController, stc_step
from autopilot.guidance.reference_model import RM_SIZE, ThirdOrderReferenceModel, reference_step
from autopilot.vehicle.configuration import AutopilotConfiguration
from autopilot.vehicle.parameters import COURSE_CONTROLLER_VALUES

_new_tuple = tuple.__new__  # builds a NamedTuple without its slower Python-level __new__

# Blocks of the chain's buffer, in order: course and surge reference models, surge controller,
# course controller (room for the largest), allocation, energy meter, then which course
# controller runs (COURSE_CONTROLLER_VALUES).
O_COURSE_REF = 0
O_SURGE_REF = O_COURSE_REF + RM_SIZE
O_SURGE = O_SURGE_REF + RM_SIZE
O_COURSE = O_SURGE + SU_SIZE
O_ALLOCATION = O_COURSE + max(PC_SIZE, PS_SIZE, ST_SIZE)
O_ENERGY = O_ALLOCATION + AL_SIZE
O_KIND = O_ENERGY + EN_SIZE
#: Length of the chain's buffer.
CHAIN_SIZE = O_KIND + 1

_KIND_PID = float(COURSE_CONTROLLER_VALUES["pid"])
_KIND_PIDSMC = float(COURSE_CONTROLLER_VALUES["pidsmc"])


@njit(cache=True)
def control_chain_step(
    buf: np.ndarray, chi: float, r: float, u: float, chi_r: float, u_r: float, dt: float
) -> tuple[bool, float, float, float, float, float, float, bool]:
    """One period of the chain on buffer ``buf`` (layout ``O_*``), see ControlLoop.step.

    Returns (ok, n1, n2, tau_1, tau_6, chi_d, u_d, saturated); ok is False, with nothing
    changed, if an input is not finite or dt is negative or NaN.
    """
    if not dt >= 0.0 or (chi - chi) + (r - r) + (u - u) + (chi_r - chi_r) + (u_r - u_r) != 0.0:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False
    chi_d, chi_d_dot, chi_d_ddot = reference_step(buf[O_COURSE_REF:O_SURGE_REF], chi_r, dt)
    u_d, u_d_dot, _ = reference_step(buf[O_SURGE_REF:O_SURGE], u_r, dt)
    tau_1 = pi_surge_step(buf[O_SURGE:O_COURSE], u, u_d, u_d_dot, dt)
    kind = buf[O_KIND]
    if kind == _KIND_PID:
        course = buf[O_COURSE : O_COURSE + PC_SIZE]
        tau_6 = pid_course_step(course, chi, r, chi_d, chi_d_dot, chi_d_ddot, dt)
    elif kind == _KIND_PIDSMC:
        course = buf[O_COURSE : O_COURSE + PS_SIZE]
        tau_6 = pid_smc_step(course, chi, r, chi_d, chi_d_dot, chi_d_ddot, dt)
    else:
        course = buf[O_COURSE : O_COURSE + ST_SIZE]
        tau_6 = stc_step(course, chi, r, chi_d, chi_d_dot, chi_d_ddot, dt)
    n1, n2, saturated = allocate_yaw_first(buf[O_ALLOCATION:O_ENERGY], tau_1, tau_6)
    energy_add(buf[O_ENERGY:O_KIND], tau_1, tau_6, n1, n2, u, dt)
    return True, n1, n2, tau_1, tau_6, chi_d, u_d, saturated


class ControlOutput(NamedTuple):
    """One step of the chain.

    Attributes
    ----------
    n1, n2 : float
        Left and right shaft speed commands [rad/s] in [n_min, n_max].
    tau_1 : float
        Surge force asked of the allocation [N].
    tau_6 : float
        Yaw moment asked of the allocation [N m], positive to starboard.
    chi_d : float
        Desired course from the reference model [rad], (-pi, pi].
    u_d : float
        Desired surge speed from the reference model [m/s].
    saturated : bool
        The allocation had to reduce the request.
    """

    n1: float
    n2: float
    tau_1: float
    tau_6: float
    chi_d: float
    u_d: float
    saturated: bool


def _course_controller(config: AutopilotConfiguration, buf: np.ndarray) -> CourseController:
    buf[O_KIND] = COURSE_CONTROLLER_VALUES[config.course_controller]
    if config.course_controller == "pid":
        return PidCourseController(config.pid, buf[O_COURSE : O_COURSE + PC_SIZE])
    if config.course_controller == "pidsmc":
        return PidSmcController(config.pidsmc, buf[O_COURSE : O_COURSE + PS_SIZE])
    return SuperTwistingController(config.stc, buf[O_COURSE : O_COURSE + ST_SIZE])


class ControlLoop:
    """Reference models, surge and course controllers and allocation, stepped together.

    Parameters
    ----------
    config : AutopilotConfiguration
        Gains and limits (from the parameter table).
    """

    def __init__(self, config: AutopilotConfiguration) -> None:
        self.config = config
        buf = self._buf = np.zeros(CHAIN_SIZE)
        self._course_ref = ThirdOrderReferenceModel(
            config.course_reference, wrap=True, buffer=buf[O_COURSE_REF:O_SURGE_REF]
        )
        self._surge_ref = ThirdOrderReferenceModel(
            config.surge_reference, buffer=buf[O_SURGE_REF:O_SURGE]
        )
        self._surge = PiSurgeController(config.surge, buf[O_SURGE:O_COURSE])
        self._course = _course_controller(config, buf)
        self._allocation = ControlAllocation(config.allocation, buf[O_ALLOCATION:O_ENERGY])
        self.energy = EnergyMeter(config.allocation, buf[O_ENERGY:O_KIND])

    @property
    def buffer(self) -> np.ndarray:
        """The chain's buffer (layout ``O_*``), for a caller that compiles the chain into a
        larger step (``autopilot.vehicle.path_following``)."""
        return self._buf

    @property
    def course_controller(self) -> CourseController:
        """The active course controller."""
        return self._course

    def engage(self, chi: float, r: float, u: float) -> None:
        """Restart from the measured state: course chi [rad], yaw rate r [rad/s], surge u [m/s]."""
        self._course_ref.reset(chi, r)
        self._surge_ref.reset(u)
        self._surge.reset()
        self._course.reset()

    def step(
        self, chi: float, r: float, u: float, chi_r: float, u_r: float, dt: float
    ) -> ControlOutput:
        """One control period.

        Parameters
        ----------
        chi : float
            Estimated course over ground [rad], NED.
        r : float
            Estimated yaw rate [rad/s], positive to starboard.
        u : float
            Estimated surge speed [m/s].
        chi_r : float
            Course reference from guidance [rad].
        u_r : float
            Surge reference from guidance [m/s].
        dt : float
            Period [s], >= 0 (clamped by each core).

        Raises
        ------
        ControllerInputError
            If an input is not finite or dt is negative or NaN (nothing is changed).
        """
        out = control_chain_step(self._buf, chi, r, u, chi_r, u_r, dt)
        if not out[0]:
            raise ControllerInputError(
                f"ControlLoop.step: inputs must be finite and dt >= 0, got chi={chi!r}, "
                f"r={r!r}, u={u!r}, chi_r={chi_r!r}, u_r={u_r!r}, dt={dt!r}"
            )
        return _new_tuple(ControlOutput, out[1:])
