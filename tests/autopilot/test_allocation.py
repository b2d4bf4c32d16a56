"""Control allocation (thesis 3.2.5, (3.23)-(3.30)): round trips, saturation, plant agreement."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.control.allocation import (
    AllocationInputError,
    AllocationParameters,
    ControlAllocation,
)
from autopilot.control.design import DesignError
from plant.otter import OtterModel, OtterParameters
from plant.thrusters import ThrusterParameters, thrust_N


@pytest.fixture(scope="module")
def alloc():
    model = OtterModel.from_parameters(OtterParameters())
    return ControlAllocation(AllocationParameters.from_model(model, ThrusterParameters()))


def _limits(alloc):
    p = alloc.params
    return p.k_pos * p.n_max**2, -p.k_neg * p.n_min**2


def test_parameters_come_from_the_plant(alloc):
    p = alloc.params
    assert p.n_max == pytest.approx(103.93, abs=0.01)
    assert p.n_min == pytest.approx(-101.74, abs=0.01)
    assert p.y_pont_m == 0.395
    assert alloc.tau_6_max == pytest.approx(0.395 * 0.5 * (24.4 + 13.6) * 9.81)


def test_round_trip_inside_the_limits_is_exact(alloc):
    T_hi, T_lo = _limits(alloc)
    rng = np.random.default_rng(11)
    for T1, T2 in rng.uniform(T_lo, T_hi, size=(500, 2)):
        tau_1 = T1 + T2
        tau_6 = 0.395 * (T1 - T2)
        n1, n2, saturated = alloc.allocate(tau_1, tau_6)
        assert not saturated
        back = alloc.forces(n1, n2)
        assert back[0] == pytest.approx(tau_1, abs=1e-9)
        assert back[1] == pytest.approx(tau_6, abs=1e-9)


def test_agrees_with_the_plant_thrust_model_and_sign(alloc):
    p = alloc.params
    n1, n2, _ = alloc.allocate(40.0, 10.0)
    assert n1 > n2  # positive yaw (to starboard) needs more thrust on the left propeller
    T1 = thrust_N(n1, p.k_pos, p.k_neg)
    T2 = thrust_N(n2, p.k_pos, p.k_neg)
    l1, l2 = -p.y_pont_m, p.y_pont_m  # (3.27a)
    assert pytest.approx(40.0, abs=1e-9) == T1 + T2  # (3.26) first row
    assert -l1 * T1 - l2 * T2 == pytest.approx(10.0, abs=1e-9)  # (3.26) second row
    for n in (-80.0, -1.0, 0.0, 2.0, 100.0):
        assert alloc.thrust(n) == pytest.approx(thrust_N(n, p.k_pos, p.k_neg))


def test_zero_request_gives_stopped_shafts(alloc):
    n1, n2, saturated = alloc.allocate(0.0, 0.0)
    assert (abs(n1), abs(n2), saturated) == (0.0, 0.0, False)


def test_reverse_uses_k_neg(alloc):
    n1, n2, saturated = alloc.allocate(-60.0, 0.0)
    p = alloc.params
    assert n1 == pytest.approx(n2)
    assert n1 == pytest.approx(-math.sqrt(30.0 / p.k_neg))
    assert not saturated


def test_saturation_keeps_the_yaw_moment_by_reducing_surge(alloc):
    T_hi, _ = _limits(alloc)
    n1, n2, saturated = alloc.allocate(300.0, 30.0)  # more surge than both propellers give
    assert saturated
    tau_1, tau_6 = alloc.forces(n1, n2)
    assert tau_6 == pytest.approx(30.0, abs=1e-9)  # yaw met exactly
    assert tau_1 == pytest.approx(2.0 * T_hi - 30.0 / 0.395, abs=1e-9)  # surge reduced
    assert n1 == pytest.approx(alloc.params.n_max)
    # the listing's per-propeller clipping would have given both n_max: no yaw at all
    n1, n2, _ = alloc.allocate(300.0, -30.0)
    assert alloc.forces(n1, n2)[1] == pytest.approx(-30.0, abs=1e-9)


def test_strong_turn_in_reverse_raises_common_mode(alloc):
    # full reverse with a 60 N m yaw request: reverse thrust alone cannot give the difference
    n1, n2, saturated = alloc.allocate(-120.0, 60.0)
    assert saturated
    tau_1, tau_6 = alloc.forces(n1, n2)
    assert tau_6 == pytest.approx(60.0, abs=1e-9)
    assert tau_1 > -120.0


@pytest.mark.parametrize("tau_6", [200.0, -200.0, 1e9])
def test_unachievable_yaw_keeps_its_sign_at_full_authority(alloc, tau_6):
    p = alloc.params
    n1, n2, saturated = alloc.allocate(50.0, tau_6)
    assert saturated
    assert p.n_min <= n1 <= p.n_max and p.n_min <= n2 <= p.n_max
    _, got = alloc.forces(n1, n2)
    assert math.copysign(1.0, got) == math.copysign(1.0, tau_6)
    assert abs(got) == pytest.approx(alloc.tau_6_max, rel=1e-9)


def test_limits_are_never_exceeded(alloc):
    p = alloc.params
    rng = np.random.default_rng(5)
    for tau_1, tau_6 in zip(rng.uniform(-500, 500, 500), rng.uniform(-300, 300, 500), strict=True):
        n1, n2, _ = alloc.allocate(float(tau_1), float(tau_6))
        assert p.n_min <= n1 <= p.n_max
        assert p.n_min <= n2 <= p.n_max


@pytest.mark.parametrize(("tau_1", "tau_6"), [(math.nan, 0.0), (0.0, math.nan), (math.inf, 0.0)])
def test_non_finite_request_raises(alloc, tau_1, tau_6):
    with pytest.raises(AllocationInputError, match="tau_1 and tau_6 must be finite"):
        alloc.allocate(tau_1, tau_6)


def test_invalid_parameters_and_speeds():
    with pytest.raises(DesignError, match=r"AllocationParameters.n_min must be finite and < 0"):
        AllocationParameters(n_min=5.0)
    with pytest.raises(DesignError, match=r"AllocationParameters.k_pos must be finite and > 0"):
        AllocationParameters(k_pos=0.0)
    alloc = ControlAllocation(AllocationParameters())
    with pytest.raises(AllocationInputError, match="n1 and n2 must be finite"):
        alloc.forces(math.nan, 1.0)
