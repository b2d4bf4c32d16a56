"""Third-order reference models (thesis 3.10, (3.75)-(3.78)) and their tuning (section 4.6)."""

from __future__ import annotations

import itertools
import math

import pytest

from autopilot.guidance.reference_model import (
    ReferenceModelError,
    ReferenceModelParameters,
    ThirdOrderReferenceModel,
)

H = 0.02  # the thesis' sampling time [s]


def _run(model, x_r, t_end):
    return [model.step(x_r, H) for _ in range(round(t_end / H))]


def _first_time(outs, predicate):
    for i, o in enumerate(outs):
        if predicate(o):
            return i * H
    raise AssertionError("never reached")


def test_course_0_to_90_deg_takes_about_5_s_within_its_limits():
    params = ReferenceModelParameters.course()
    model = ThirdOrderReferenceModel(params, wrap=True)
    target = math.radians(90.0)
    outs = _run(model, target, 30.0)
    # "takes" = first time x_d reaches 98 % of the step (section 4.6: "5 seconds")
    t98 = _first_time(outs, lambda o: o.x_d >= 0.98 * target)
    t95 = _first_time(outs, lambda o: o.x_d >= 0.95 * target)
    assert 4.5 <= t98 <= 5.5
    assert 4.0 <= t95 <= 6.0
    assert max(o.x_d for o in outs) < target * 1.001  # no visible overshoot
    assert outs[-1].x_d == pytest.approx(target, abs=1e-4)
    assert max(abs(o.x_d_dot) for o in outs) <= params.rate_max
    assert max(abs(o.x_d_ddot) for o in outs) <= params.accel_max
    # the acceleration limit is actually active in this manoeuvre
    assert max(abs(o.x_d_ddot) for o in outs) == pytest.approx(params.accel_max)


def test_surge_1_to_2_mps_takes_about_5_s():
    params = ReferenceModelParameters.surge()
    model = ThirdOrderReferenceModel(params, x0=1.0)
    outs = _run(model, 2.0, 30.0)
    t98 = _first_time(outs, lambda o: o.x_d >= 1.98)
    t99 = _first_time(outs, lambda o: o.x_d >= 1.99)
    assert 3.8 <= t98 <= 5.2
    assert t99 <= 5.5
    assert max(o.x_d for o in outs) <= 2.0 + 1e-9
    assert max(abs(o.x_d_dot) for o in outs) <= params.rate_max
    assert max(abs(o.x_d_ddot) for o in outs) <= params.accel_max


def test_rate_limit_pins_the_rate_and_the_acceleration_output_stays_consistent():
    params = ReferenceModelParameters(omega_n=2.0, zeta=1.0, rate_max=0.5, accel_max=1.0)
    model = ThirdOrderReferenceModel(params)
    outs = _run(model, 20.0, 80.0)
    assert max(abs(o.x_d_dot) for o in outs) == pytest.approx(0.5)
    assert max(abs(o.x_d_ddot) for o in outs) <= 1.0
    pinned = [o for o in outs if o.x_d_dot == 0.5]
    assert len(pinned) > 1500  # cruising at the rate limit for > 30 s
    # while the rate is pinned the acceleration output does not push it further
    assert all(o.x_d_ddot <= 0.0 for o in pinned)
    # forward Euler: x_d advances by exactly h x_d_dot, x_d_dot by h x_d_ddot unless pinned
    for a, b in itertools.pairwise(outs):
        assert b.x_d == pytest.approx(a.x_d + H * a.x_d_dot, abs=1e-12)
    # settles on the target without a wound-up overshoot
    assert outs[-1].x_d == pytest.approx(20.0, abs=1e-6)
    assert max(o.x_d for o in outs) < 20.0 + 1e-6


def test_course_model_goes_the_short_way_across_180_deg():
    model = ThirdOrderReferenceModel(
        ReferenceModelParameters.course(), wrap=True, x0=math.radians(170.0)
    )
    outs = _run(model, math.radians(-170.0), 20.0)
    assert all(-math.pi < o.x_d <= math.pi for o in outs)
    # turns to starboard through 180 deg (zeta = 0.9 allows a 1e-4 rad/s undershoot at the end)
    assert min(o.x_d_dot for o in outs) > -1e-4
    assert max(o.x_d_dot for o in outs) > 0.1
    assert all(abs(o.x_d) > math.radians(165.0) for o in outs)  # never sweeps through 0
    assert outs[-1].x_d == pytest.approx(math.radians(-170.0), abs=1e-3)


def test_reset_and_dt_clamp():
    params = ReferenceModelParameters.course()
    model = ThirdOrderReferenceModel(params, wrap=True)
    model.reset(3.0 * math.pi, 5.0, -5.0)
    st = model.state
    assert st.x_d == pytest.approx(math.pi)
    assert st.x_d_dot == params.rate_max
    assert st.x_d_ddot == -params.accel_max
    model.reset(0.0, 0.2)
    model.step(0.0, 100.0)  # clamped to dt_max = 0.1 s
    assert model.state.x_d == pytest.approx(0.1 * 0.2)
    before = model.state
    model.step(1.0, 0.0)  # dt = 0: nothing moves
    assert model.state == before


def test_invalid_inputs_raise_and_leave_the_state():
    model = ThirdOrderReferenceModel(ReferenceModelParameters.surge(), x0=1.0)
    before = model.state
    with pytest.raises(ReferenceModelError, match="x_r must be finite"):
        model.step(math.nan, H)
    with pytest.raises(ReferenceModelError, match="dt must be >= 0"):
        model.step(1.0, -H)
    with pytest.raises(ReferenceModelError, match="dt must be >= 0"):
        model.step(1.0, math.nan)
    with pytest.raises(ReferenceModelError, match="state must be finite"):
        model.reset(math.inf)
    assert model.state == before
    with pytest.raises(ReferenceModelError, match=r"omega_n must be finite and > 0, got 0.0"):
        ReferenceModelParameters(omega_n=0.0)
    with pytest.raises(ReferenceModelError, match="accel_max"):
        ReferenceModelParameters(accel_max=-1.0)
