"""The course-controller interface and selection by name, thesis sections 3.6, 3.8 and 3.9.

The autopilot's course controller is chosen by a parameter: "pid" (3.44b), "pidsmc" (3.57)-(3.66)
or "stc" (3.71)-(3.74). All three take the same inputs and return the yaw moment tau_6:

    step(chi, r, chi_d, chi_d_dot, chi_d_ddot, dt) -> tau_6 [N m]

with the course error chi_tilde = ssa(chi - chi_d) in (-pi, pi] and, as in the thesis' listing,
the yaw rate r used for the course rate: r_tilde = r - chi_d_dot (chi_dot = r for a constant crab
angle, (3.43)).
"""

from __future__ import annotations

from typing import Protocol

from autopilot.control.course_controller_names import (  # noqa: F401 - re-exported
    COURSE_CONTROLLER_VALUES,
    COURSE_CONTROLLERS,
)
from autopilot.control.design import HullModel, PropellerModel
from autopilot.control.pid_course import PidCourseController, PidCourseGains
from autopilot.control.pid_smc import PidSmcController, PidSmcGains
from autopilot.control.super_twisting import StcGains, SuperTwistingController


class UnknownControllerError(ValueError):
    """The course-controller name is not one of COURSE_CONTROLLERS."""


class CourseController(Protocol):
    """What every course controller provides."""

    def step(
        self, chi: float, r: float, chi_d: float, chi_d_dot: float, chi_d_ddot: float, dt: float
    ) -> float:
        """One control step.

        Parameters
        ----------
        chi : float
            Measured course over ground [rad], NED, any value (wrapped inside).
        r : float
            Measured yaw rate [rad/s], positive turning to starboard.
        chi_d, chi_d_dot, chi_d_ddot : float
            Desired course [rad], rate [rad/s] and acceleration [rad/s^2] from the reference model.
        dt : float
            Control period [s], >= 0, clamped to the controller's dt_max; 0 integrates nothing.

        Returns
        -------
        float
            tau_6 [N m] in [-tau_6_max, tau_6_max], positive = yaw to starboard.

        Raises
        ------
        autopilot.control.design.ControllerInputError
            If dt is negative or NaN or an input is not finite (the state is left unchanged).
        """
        ...

    def reset(self) -> None:
        """Clear integrators and adaptive gains (call on mode change or after inactivity)."""
        ...


def make_course_controller(
    name: str, model: HullModel, thrusters: PropellerModel, *, dt_max: float = 0.1
) -> CourseController:
    """Build the named course controller with gains derived from the model.

    Parameters
    ----------
    name : str
        "pid" (PID with feed-forward), "pidsmc" (PID sliding mode) or "stc" (adaptive-gain
        super-twisting); case-sensitive.
    model : HullModel
        Plant model (``plant.otter.OtterModel``).
    thrusters : PropellerModel
        Thruster parameters (``plant.thrusters.ThrusterParameters``).
    dt_max : float, default 0.1
        Step clamp [s].

    Raises
    ------
    UnknownControllerError
        If ``name`` is not in COURSE_CONTROLLERS.
    """
    if name == "pid":
        return PidCourseController(PidCourseGains.from_model(model, thrusters, dt_max=dt_max))
    if name == "pidsmc":
        return PidSmcController(PidSmcGains.from_model(model, thrusters, dt_max=dt_max))
    if name == "stc":
        return SuperTwistingController(StcGains.from_model(model, thrusters, dt_max=dt_max))
    raise UnknownControllerError(
        f"course controller must be one of {COURSE_CONTROLLERS}, got {name!r}"
    )
