"""The compiled control chain against its parts stepped one by one (thesis Fig. 4.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.control.allocation import ControlAllocation
from autopilot.control.control_loop import ControlLoop
from autopilot.control.design import ControllerInputError
from autopilot.control.energy import EnergyMeter
from autopilot.control.pi_surge import PiSurgeController
from autopilot.control.pid_course import PidCourseController
from autopilot.control.pid_smc import PidSmcController
from autopilot.control.super_twisting import SuperTwistingController
from autopilot.guidance.reference_model import ThirdOrderReferenceModel
from autopilot.vehicle.configuration import (
    VesselModel,
    build_configuration,
    default_parameter_table,
)
from autopilot.vehicle.parameters import COURSE_CONTROLLER_VALUES

H = 0.02


def _config(controller: str):
    vessel = VesselModel.otter()
    table = default_parameter_table(vessel).set("CRS_CTRL", COURSE_CONTROLLER_VALUES[controller])
    return build_configuration(table, vessel)


def _inputs(n: int = 1500):
    """A turning, accelerating, noisy measurement stream and a course reference crossing 180 deg."""
    rng = np.random.default_rng(7)
    t = np.arange(n) * H
    chi = np.pi * np.sin(0.05 * t) * 1.2 + 0.01 * rng.standard_normal(n)
    r = 0.06 * np.cos(0.05 * t) + 0.005 * rng.standard_normal(n)
    u = 1.0 + 0.3 * np.sin(0.1 * t)
    chi_r = np.where(t < 10.0, 0.5, np.where(t < 20.0, 3.1, -3.0))
    u_r = np.where(t < 15.0, 1.0, 2.5)
    return chi, r, u, chi_r, u_r


@pytest.mark.parametrize("controller", ["pid", "pidsmc", "stc"])
def test_compiled_chain_equals_its_parts_stepped_one_by_one(controller):
    config = _config(controller)
    loop = ControlLoop(config)
    course_ref = ThirdOrderReferenceModel(config.course_reference, wrap=True)
    surge_ref = ThirdOrderReferenceModel(config.surge_reference)
    surge = PiSurgeController(config.surge)
    course = {
        "pid": lambda: PidCourseController(config.pid),
        "pidsmc": lambda: PidSmcController(config.pidsmc),
        "stc": lambda: SuperTwistingController(config.stc),
    }[controller]()
    allocation = ControlAllocation(config.allocation)
    energy = EnergyMeter(config.allocation)
    chi, r, u, chi_r, u_r = _inputs()
    loop.engage(chi[0], r[0], u[0])
    course_ref.reset(chi[0], r[0])
    surge_ref.reset(u[0])
    saturated = 0
    for k in range(len(chi)):
        out = loop.step(chi[k], r[k], u[k], chi_r[k], u_r[k], H)
        chi_d, chi_d_dot, chi_d_ddot = course_ref.step(chi_r[k], H)
        u_d, u_d_dot, _ = surge_ref.step(u_r[k], H)
        tau_1 = surge.step(u[k], u_d, u_d_dot, H)
        tau_6 = course.step(chi[k], r[k], chi_d, chi_d_dot, chi_d_ddot, H)
        n1, n2, sat = allocation.allocate(tau_1, tau_6)
        energy.add(tau_1, tau_6, n1, n2, u[k], H)
        assert tuple(out) == (n1, n2, tau_1, tau_6, chi_d, u_d, sat)  # bit for bit
        saturated += sat
    assert saturated > 0  # the stream reaches the propeller limits
    assert loop.energy.E_tau == energy.E_tau
    assert loop.energy.shaft_energy_proxy == energy.shaft_energy_proxy
    # the parts inside the loop expose their state like the stand-alone ones
    if controller == "stc":
        assert loop.course_controller.alpha == course.alpha > 0.0
    else:
        assert loop.course_controller.integral == course.integral != 0.0


@pytest.mark.parametrize("bad", ["chi", "r", "u", "chi_r", "u_r", "dt"])
def test_a_bad_input_raises_and_changes_nothing(bad):
    loop = ControlLoop(_config("pidsmc"))
    loop.engage(0.1, 0.0, 1.0)
    for _ in range(50):
        loop.step(0.1, 0.0, 1.0, 1.0, 1.5, H)
    before = loop._buf.copy()
    args = {"chi": 0.1, "r": 0.0, "u": 1.0, "chi_r": 1.0, "u_r": 1.5, "dt": H}
    args[bad] = -1.0 if bad == "dt" else math.nan
    with pytest.raises(ControllerInputError, match=bad):
        loop.step(**args)
    args[bad] = math.inf if bad != "dt" else math.nan
    with pytest.raises(ControllerInputError):
        loop.step(**args)
    np.testing.assert_array_equal(loop._buf, before)
    out = loop.step(0.1, 0.0, 1.0, 1.0, 1.5, H)  # and it goes on as before
    assert math.isfinite(out.tau_6)
