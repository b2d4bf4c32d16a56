"""The compiled path-following step against guidance and chain stepped one by one."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.control.control_loop import ControlLoop
from autopilot.guidance.los import LosGuidance, LosParameters
from autopilot.guidance.speed_profile import SpeedProfile
from autopilot.vehicle.configuration import (
    VesselModel,
    build_configuration,
    default_parameter_table,
)
from autopilot.vehicle.parameters import COURSE_CONTROLLER_VALUES
from autopilot.vehicle.path_following import (
    BAD_CONTROL_INPUT,
    BAD_POSITION,
    F_D_FINAL,
    F_N1,
    F_N2,
    F_SIZE,
    I_APPROACH_RADIUS,
    I_BERTH,
    I_CHI,
    I_DT,
    I_EAST,
    I_INV_N_MAX,
    I_INV_N_MIN_ABS,
    I_NORTH,
    I_R,
    I_SIZE,
    I_U,
    I_U_CRUISE,
    I_U_DOCK,
    OK,
    REACHED,
    path_following_step,
)

H = 0.02
PATH = [(0.0, 30.0), (20.0, 30.0), (70.0, 20.0), (110.0, 20.0)]  # thesis path, first legs


def _config(controller: str):
    vessel = VesselModel.otter()
    table = default_parameter_table(vessel).set("CRS_CTRL", COURSE_CONTROLLER_VALUES[controller])
    return build_configuration(table, vessel), vessel.thrusters


def _step(los, loop, out, thr, north, east, chi, r, u, dt=H, *, berth=False):
    los_b, legs = los.kernel_arrays
    inp = np.zeros(I_SIZE)
    inp[[I_NORTH, I_EAST, I_CHI, I_R, I_U, I_DT]] = (north, east, chi, r, u, dt)
    inp[I_U_CRUISE] = 1.0  # cruise speed [m/s]
    inp[I_BERTH] = 1.0 if berth else 0.0
    inp[I_U_DOCK] = 0.2  # docking speed [m/s]
    inp[I_APPROACH_RADIUS] = 25.0  # ramp radius [m]
    inp[I_INV_N_MAX] = 1.0 / thr.n_max
    inp[I_INV_N_MIN_ABS] = -1.0 / thr.n_min
    return path_following_step(los_b, legs, loop.buffer, inp, out)


def _track(n: int):
    """A boat drifting along the path with a sideways wiggle: waypoints get reached."""
    t = np.arange(n) * H
    north = 0.9 * t
    east = 30.0 - 0.1 * north * (north > 20.0) + 1.5 * np.sin(0.2 * t)
    chi = np.arctan2(np.gradient(east), np.gradient(north))
    r = np.gradient(chi) / H
    u = 0.9 + 0.05 * np.sin(0.3 * t)
    return north, east, chi, r, u


@pytest.mark.parametrize(("controller", "ilos"), [("pid", False), ("pidsmc", True), ("stc", False)])
def test_compiled_step_equals_guidance_and_chain_stepped_one_by_one(controller, ilos):
    config, thr = _config(controller)
    los_params = LosParameters(integral=ilos)
    fast_los, slow_los = LosGuidance(PATH, los_params), LosGuidance(PATH, los_params)
    fast_loop, slow_loop = ControlLoop(config), ControlLoop(config)
    profile = SpeedProfile(1.0, 0.2, 25.0)
    out = np.zeros(F_SIZE)
    north, east, chi, r, u = _track(6000)
    fast_loop.engage(chi[0], r[0], u[0])
    slow_loop.engage(chi[0], r[0], u[0])
    reached_steps = 0
    for k in range(len(north)):
        berth = k > 2000  # the ramp toward the final waypoint in the second half
        status, c1, c2 = _step(
            fast_los, fast_loop, out, thr, north[k], east[k], chi[k], r[k], u[k], berth=berth
        )
        los = slow_los.update(north[k], east[k], H)
        if los.reached:
            assert status == REACHED
            reached_steps += 1
            fast_out = fast_los.output((*out[:5], int(out[5]), out[6] != 0.0))
            assert fast_out == los
            continue  # the Vehicle finishes such a step in Python (ControlLoop.step)
        assert status == OK
        u_r = profile.surge_reference(los.distance_to_final_m) if berth else 1.0
        ref = slow_loop.step(chi[k], r[k], u[k], los.chi_r, u_r, H)
        assert (out[F_N1], out[F_N2]) == (ref.n1, ref.n2)  # bit for bit
        assert out[F_D_FINAL] == los.distance_to_final_m
        assert -1.0 <= c1 <= 1.0 and -1.0 <= c2 <= 1.0
        # 1 = n_max, -1 = n_min (the plant's map), as the Vehicle scales it
        assert c1 == ref.n1 * (1.0 / thr.n_max if ref.n1 >= 0.0 else -1.0 / thr.n_min)
    assert reached_steps == 3  # every waypoint, each reported once
    assert fast_loop.energy.E_tau == slow_loop.energy.E_tau


@pytest.mark.parametrize(
    ("field", "status"),
    [
        ("north", BAD_POSITION),
        ("dt", BAD_POSITION),
        ("chi", BAD_CONTROL_INPUT),
        ("u", BAD_CONTROL_INPUT),
    ],
)
def test_a_bad_input_changes_nothing(field, status):
    config, thr = _config("stc")
    los = LosGuidance(PATH)
    loop = ControlLoop(config)
    loop.engage(0.0, 0.0, 1.0)
    out = np.zeros(F_SIZE)
    los_b = los.kernel_arrays[0]
    args = {"north": 5.0, "east": 30.5, "chi": 0.1, "r": 0.0, "u": 1.0, "dt": H}
    for _ in range(20):
        _step(los, loop, out, thr, *args.values())
    before = (los_b.copy(), loop.buffer.copy(), out.copy())
    args[field] = -H if field == "dt" else math.nan
    result = _step(los, loop, out, thr, *args.values())
    assert result == (status, 0.0, 0.0)
    for a, b in zip(before, (los_b, loop.buffer, out), strict=True):
        np.testing.assert_array_equal(a, b)
