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

from autopilot.control.allocation import AllocationParameters


class EnergyInputError(ValueError):
    """A quantity given to the energy meter is not finite, or dt is negative."""


class EnergyMeter:
    """Accumulates the three energy figures over a run.

    Parameters
    ----------
    params : AllocationParameters
        Propeller coefficients k_pos, k_neg used to turn shaft speeds into thrust.

    Attributes
    ----------
    E_tau : float
        (4.7) [N^2 s, mixed; "dimensionless" in the thesis].
    thrust_work_J : float
        int sum |T_i V_a| dt [J].
    shaft_energy_proxy : float
        int sum k_i |n_i|^3 dt [N rad].
    time_s : float
        Accumulated time [s].
    """

    __slots__ = ("E_tau", "_k_neg", "_k_pos", "shaft_energy_proxy", "thrust_work_J", "time_s")

    def __init__(self, params: AllocationParameters) -> None:
        self._k_pos = params.k_pos
        self._k_neg = params.k_neg
        self.E_tau = 0.0
        self.thrust_work_J = 0.0
        self.shaft_energy_proxy = 0.0
        self.time_s = 0.0

    def reset(self) -> None:
        """Zero all accumulators."""
        self.E_tau = 0.0
        self.thrust_work_J = 0.0
        self.shaft_energy_proxy = 0.0
        self.time_s = 0.0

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
        T_1 = (self._k_pos if n1 > 0.0 else self._k_neg) * n1 * abs(n1)
        T_2 = (self._k_pos if n2 > 0.0 else self._k_neg) * n2 * abs(n2)
        e_tau = tau_1 * tau_1 + tau_6 * tau_6  # (4.7)
        p_thrust = (abs(T_1) + abs(T_2)) * abs(u_r)
        p_shaft = abs(T_1 * n1) + abs(T_2 * n2)  # k |n|^3 = |T n|
        total = e_tau + p_thrust + p_shaft + dt
        if total - total != 0.0 or not dt >= 0.0:
            raise EnergyInputError(
                f"EnergyMeter.add: inputs must be finite and dt >= 0, got tau_1={tau_1!r}, "
                f"tau_6={tau_6!r}, n1={n1!r}, n2={n2!r}, u_r={u_r!r}, dt={dt!r}"
            )
        self.E_tau += dt * e_tau
        self.thrust_work_J += dt * p_thrust
        self.shaft_energy_proxy += dt * p_shaft
        self.time_s += dt
