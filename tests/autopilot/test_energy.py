"""Energy figures: the thesis' (4.7) and the physical propeller energies."""

from __future__ import annotations

import math

import pytest

from autopilot.control.allocation import AllocationParameters
from autopilot.control.energy import EnergyInputError, EnergyMeter


def test_constant_inputs_accumulate_the_expected_figures():
    p = AllocationParameters()
    meter = EnergyMeter(p)
    for _ in range(500):  # 10 s at 50 Hz
        meter.add(100.0, 20.0, 60.0, 60.0, 1.5, 0.02)
    assert meter.time_s == pytest.approx(10.0)
    assert meter.E_tau == pytest.approx((100.0**2 + 20.0**2) * 10.0)  # (4.7)
    thrust = p.k_pos * 60.0**2
    assert meter.thrust_work_J == pytest.approx(2.0 * thrust * 1.5 * 10.0)
    assert meter.shaft_energy_proxy == pytest.approx(2.0 * p.k_pos * 60.0**3 * 10.0)


def test_reverse_propeller_uses_k_neg_and_counts_magnitudes():
    p = AllocationParameters()
    meter = EnergyMeter(p)
    meter.add(0.0, 0.0, -50.0, 50.0, -0.5, 1.0)
    assert meter.thrust_work_J == pytest.approx((p.k_neg + p.k_pos) * 2500.0 * 0.5)
    assert meter.shaft_energy_proxy == pytest.approx((p.k_neg + p.k_pos) * 125000.0)
    assert meter.E_tau == 0.0


def test_bollard_pull_costs_shaft_energy_but_no_thrust_work():
    meter = EnergyMeter(AllocationParameters())
    meter.add(200.0, 0.0, 100.0, 100.0, 0.0, 1.0)
    assert meter.thrust_work_J == 0.0
    assert meter.shaft_energy_proxy > 0.0


def test_invalid_inputs_raise_and_reset():
    meter = EnergyMeter(AllocationParameters())
    meter.add(1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
    with pytest.raises(EnergyInputError, match="inputs must be finite and dt >= 0"):
        meter.add(math.nan, 0.0, 0.0, 0.0, 0.0, 0.02)
    with pytest.raises(EnergyInputError, match=r"dt=-0\.02"):
        meter.add(0.0, 0.0, 0.0, 0.0, 0.0, -0.02)
    assert meter.E_tau == pytest.approx(2.0)
    meter.reset()
    assert (meter.E_tau, meter.thrust_work_J, meter.shaft_energy_proxy, meter.time_s) == (
        0.0,
        0.0,
        0.0,
        0.0,
    )
