"""Energy bookkeeping of a run, thesis section 4.5, (4.7), plus two physical figures.

1. ``E_tau = int (tau_1^2 + tau_6^2) dt`` (4.7), the thesis' figure for comparing controllers
   (Tables 5.1, 5.2, B.1). It mixes N^2 s and (N m)^2 s; the thesis calls it dimensionless.
2. ``thrust_work_J = int sum_i |T_i V_a| dt`` [J], the useful propulsive work, with the advance
   speed V_a taken as the surge speed relative to the water (no wake fraction: the Otter model has
   none). It is zero at bollard pull, so it underrates manoeuvring at low speed.
3. ``shaft_energy_proxy = int sum_i k_i |n_i|^3 dt`` [N rad/s * s = N rad]: shaft power is
   Q n with torque Q proportional to n |n|, so the power is proportional to |n|^3; with the thrust
   coefficient k_i as the constant this is T_i |n_i| integrated over time. A proxy for electrical
   energy up to the (unknown) torque coefficient and efficiency; counts bollard pull.

Forward Euler accumulation, as all integrals in the thesis (4.6).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from autopilot.control.allocation import AllocationParameters
from autopilot.control.design import kernel_buffer

# Layout of the meter's float64 buffer: the thrust coefficients, then the four accumulators.
EN_K_POS, EN_K_NEG, EN_E_TAU, EN_THRUST_WORK, EN_SHAFT, EN_TIME = range(6)
#: Length of the energy meter's buffer.
EN_SIZE = 6


class EnergyInputError(ValueError):
    """A quantity given to the energy meter is not finite, or dt is negative."""


@njit(cache=True)
def energy_add(
    b: np.ndarray, tau_1: float, tau_6: float, n1: float, n2: float, u_r: float, dt: float
) -> bool:
    """Accumulate one step into buffer ``b`` (layout ``EN_*``); False, with nothing
    accumulated, if an input is not finite or dt < 0."""
    k_pos = b[EN_K_POS]
    k_neg = b[EN_K_NEG]
    T_1 = (k_pos if n1 > 0.0 else k_neg) * n1 * abs(n1)
    T_2 = (k_pos if n2 > 0.0 else k_neg) * n2 * abs(n2)
    e_tau = tau_1 * tau_1 + tau_6 * tau_6  # (4.7)
    p_thrust = (abs(T_1) + abs(T_2)) * abs(u_r)
    p_shaft = abs(T_1 * n1) + abs(T_2 * n2)  # k |n|^3 = |T n|
    total = e_tau + p_thrust + p_shaft + dt
    if total - total != 0.0 or not dt >= 0.0:
        return False
    b[EN_E_TAU] += dt * e_tau
    b[EN_THRUST_WORK] += dt * p_thrust
    b[EN_SHAFT] += dt * p_shaft
    b[EN_TIME] += dt
    return True


class EnergyMeter:
    """Accumulates the three energy figures over a run.

    Parameters
    ----------
    params : AllocationParameters
        Propeller coefficients k_pos, k_neg used to turn shaft speeds into thrust.
    buffer : ndarray, optional
        Float64 view of length ``EN_SIZE`` (the control chain's shared buffer); a new array by
        default.
    """

    __slots__ = ("_b",)

    def __init__(self, params: AllocationParameters, buffer: np.ndarray | None = None) -> None:
        b = self._b = kernel_buffer("EnergyMeter", EN_SIZE, buffer)
        b[EN_K_POS] = params.k_pos
        b[EN_K_NEG] = params.k_neg
        self.reset()

    @property
    def E_tau(self) -> float:
        """(4.7) int (tau_1^2 + tau_6^2) dt [N^2 s, mixed; "dimensionless" in the thesis]."""
        return float(self._b[EN_E_TAU])

    @property
    def thrust_work_J(self) -> float:
        """int sum |T_i V_a| dt [J]."""
        return float(self._b[EN_THRUST_WORK])

    @property
    def shaft_energy_proxy(self) -> float:
        """int sum k_i |n_i|^3 dt [N rad]."""
        return float(self._b[EN_SHAFT])

    @property
    def time_s(self) -> float:
        """Accumulated time [s]."""
        return float(self._b[EN_TIME])

    def reset(self) -> None:
        """Zero all accumulators."""
        self._b[EN_E_TAU : EN_TIME + 1] = 0.0

    def add(self, tau_1: float, tau_6: float, n1: float, n2: float, u_r: float, dt: float) -> None:
        """Accumulate one step.

        Parameters
        ----------
        tau_1 : float
            Commanded surge force [N].
        tau_6 : float
            Commanded yaw moment [N m].
        n1, n2 : float
            Left and right shaft speeds [rad/s] (commanded or measured).
        u_r : float
            Surge speed relative to water [m/s], the advance speed V_a.
        dt : float
            Step [s], >= 0.

        Raises
        ------
        EnergyInputError
            On a non-finite input or negative dt (nothing is accumulated).
        """
        args = (float(tau_1), float(tau_6), float(n1), float(n2), float(u_r), float(dt))
        if not energy_add(self._b, *args):
            raise EnergyInputError(
                f"EnergyMeter.add: inputs must be finite and dt >= 0, got tau_1={tau_1!r}, "
                f"tau_6={tau_6!r}, n1={n1!r}, n2={n2!r}, u_r={u_r!r}, dt={dt!r}"
            )
