"""The control chain of one step, thesis Fig. 4.1: reference models -> controllers -> allocation.

Guidance gives the course reference chi_r and the surge reference u_r; the third-order
reference models (3.76)/(3.77) smooth them into (chi_d, chi_d_dot, chi_d_ddot) and
(u_d, u_d_dot); the PI surge controller (3.44a) and the selected course controller (PID
(3.44b), PID-SMC (3.64) or STC (3.72)) give tau_1 and tau_6; control allocation (3.26)-(3.30)
turns them into the two shaft speeds. The energy figures (4.7) accumulate on the way.

The chain is engaged with :meth:`ControlLoop.engage`, which restarts the reference models from
the measured course and speed and clears every integrator and adaptive gain, as PX4 and
ArduPilot do when a controller becomes active (STYLE rule 5).
"""

from __future__ import annotations

from typing import NamedTuple

from autopilot.control.allocation import ControlAllocation
from autopilot.control.course_controller import CourseController
from autopilot.control.energy import EnergyMeter
from autopilot.control.pi_surge import PiSurgeController
from autopilot.control.pid_course import PidCourseController
from autopilot.control.pid_smc import PidSmcController
from autopilot.control.super_twisting import SuperTwistingController
from autopilot.guidance.reference_model import ThirdOrderReferenceModel
from autopilot.vehicle.configuration import AutopilotConfiguration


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


def _course_controller(config: AutopilotConfiguration) -> CourseController:
    if config.course_controller == "pid":
        return PidCourseController(config.pid)
    if config.course_controller == "pidsmc":
        return PidSmcController(config.pidsmc)
    return SuperTwistingController(config.stc)


class ControlLoop:
    """Reference models, surge and course controllers and allocation, stepped together.

    Parameters
    ----------
    config : AutopilotConfiguration
        Gains and limits (from the parameter table).
    """

    def __init__(self, config: AutopilotConfiguration) -> None:
        self.config = config
        self._course_ref = ThirdOrderReferenceModel(config.course_reference, wrap=True)
        self._surge_ref = ThirdOrderReferenceModel(config.surge_reference)
        self._surge = PiSurgeController(config.surge)
        self._course = _course_controller(config)
        self._allocation = ControlAllocation(config.allocation)
        self.energy = EnergyMeter(config.allocation)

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
        """
        chi_d, chi_d_dot, chi_d_ddot = self._course_ref.step(chi_r, dt)
        u_d, u_d_dot, _ = self._surge_ref.step(u_r, dt)
        tau_1 = self._surge.step(u, u_d, u_d_dot, dt)
        tau_6 = self._course.step(chi, r, chi_d, chi_d_dot, chi_d_ddot, dt)
        n1, n2, saturated = self._allocation.allocate(tau_1, tau_6)
        self.energy.add(tau_1, tau_6, n1, n2, u, dt)
        return ControlOutput(n1, n2, tau_1, tau_6, chi_d, u_d, saturated)
