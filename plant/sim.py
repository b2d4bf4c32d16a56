"""The plant's simulation core: Otter physics, current and sensors stepped in simulated time.

Thesis ch. 4 (the Matlab simulator of Fig. 4.1) without the controller: each step holds the
propeller command and the current over h (zero-order hold, as the lockstep HIL link delivers
them), integrates the 6-DOF model with shaft dynamics (:func:`plant.integrator.rk4_step`),
advances the Gauss-Markov current (thesis 4.3) at the new position and produces the sensor
readings that fall due at the new time (thesis 4.2).

Pure core: no sockets, no wall clock, no global random state. Time is an integer number of
microseconds (k * h_usec), so it never drifts. All randomness comes from the scenario seed:
``SeedSequence(seed).spawn`` gives, in this fixed order, the Generators of
0 the current, 1 the IMU, 2 the GNSS/INS (children are indexed, so a future sensor appended
at the end does not change these streams).

Order within a step k -> k+1: physics with V_c(t_k), beta_c(t_k); then the current advances
to t_k+1 with the distance from the new position to the shore point; then the sensors sample
the state at t_k+1. The truth row of t_k+1 therefore holds the current that acts over the next
step. At reset the readings of t = 0 are produced with nu_dot taken as zero.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from plant.environment import GaussMarkovCurrent
from plant.integrator import rk4_step
from plant.otter import OtterModel
from plant.scenario import Scenario
from plant.sensors import Gnss, GnssReading, Imu, ImuReading, imu_kernel
from plant.thrusters import ThrusterParameters

__all__ = ["TRUTH_COLUMNS", "PlantSim", "StepOutput"]

TRUTH_COLUMNS = (
    "t", "u", "v", "w", "p", "q", "r", "x", "y", "z", "phi", "theta", "psi", "n1", "n2",
    "V_c", "beta_c",
)  # fmt: skip
"""Columns of :meth:`PlantSim.truth_row` and of the truth log."""

_SEED_CURRENT, _SEED_IMU, _SEED_GNSS = 0, 1, 2
# NamedTuple construction through tuple.__new__ skips the generated Python __new__ (0.4 us a
# reading on the hot path); the field count is fixed by construction here.
_tuple_new = tuple.__new__
_N_STREAMS = 3


@njit(cache=True)
def _advance(
    s_prev, s_next, n_cmd, V_c, beta_c, h, K, thr, s_ref, imu_h, imu_c, noise, row, imu_out
):
    """One RK4 step s_prev -> s_next and, if row >= 0, the IMU sample at s_next.

    Fused so that a step costs one call from Python (see :func:`plant.integrator.rk4_step`
    and :func:`plant.sensors.imu_kernel` for the arguments; s_ref is the state of the previous
    IMU sample, imu_h the time since it).
    """
    rk4_step(s_prev, n_cmd, V_c, beta_c, h, K, thr, s_next)
    if row >= 0:
        imu_kernel(s_ref, s_next, imu_h, imu_c, noise, row, imu_out)


class StepOutput(NamedTuple):
    """What one step (or the reset) produced.

    Attributes
    ----------
    time_usec : int
        Simulated time after the step [us].
    imu : ImuReading or None
        The IMU sample due at this time, None between samples.
    gnss : GnssReading or None
        The GNSS/INS sample due at this time, None between samples and in outages.
    """

    time_usec: int
    imu: ImuReading | None
    gnss: GnssReading | None


class PlantSim:
    """The Otter plant of one scenario, stepped one h at a time.

    Parameters
    ----------
    scenario : Scenario
        The world: step, initial pose, current, thruster lag, sensors, seed.

    Notes
    -----
    Built in the reset state of the scenario seed; :meth:`reset` returns the readings of
    t = 0, which the HIL link sends before the first command.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.model = OtterModel.from_parameters()
        self.thrusters = ThrusterParameters(T_n_s=scenario.thruster_T_n_s)
        self._K = self.model.kernel_constants()
        self._thr = self.thrusters.kernel_constants()
        self._n_max = self.thrusters.n_max
        self._n_min_abs = -self.thrusters.n_min
        self._h = scenario.h_s
        self._h_usec = scenario.h_usec
        self._imu_every = scenario.imu_period_steps
        self._gnss_every = scenario.gnss_period_steps
        shore = scenario.shore_point
        self._shore = None if shore is None else (shore.north_m, shore.east_m)
        self._n_cmd = np.zeros(2)
        self._s = np.zeros(14)
        self._s_spare = np.zeros(14)
        self._s_last_imu = np.zeros(14)
        G, g_0 = self.model.G, self.model.g_0
        self._eta_trim = tuple(float(v) for v in np.linalg.solve(G[2:5, 2:5], -g_0[2:5]))
        self.initial_output = self.reset()

    # -- state -----------------------------------------------------------------------------

    @property
    def time_usec(self) -> int:
        """Simulated time [us]."""
        return self._k * self._h_usec

    @property
    def time_s(self) -> float:
        """Simulated time [s]."""
        return self._k * self._h_usec * 1e-6

    @property
    def step_count(self) -> int:
        """Steps taken since the reset."""
        return self._k

    @property
    def state(self) -> np.ndarray:
        """A copy of the true state [u v w p q r x y z phi theta psi n1 n2] (14,).

        Body FRD velocities [m/s, rad/s], NED position [m], Euler angles [rad] (psi not
        wrapped), shaft speeds [rad/s].
        """
        return self._s.copy()

    @property
    def V_c(self) -> float:
        """Current speed acting over the next step [m/s]."""
        return self._V_c

    @property
    def beta_c(self) -> float:
        """Direction the current flows toward [rad], NED, (-pi, pi]."""
        return self._beta_c

    @property
    def h_s(self) -> float:
        """Step [s]."""
        return self._h

    def truth_row(self) -> np.ndarray:
        """The true state for the log: (17,) float array in :data:`TRUTH_COLUMNS` order.

        t [s], the 14 states (psi unwrapped), V_c [m/s], beta_c [rad].
        """
        row = np.empty(17)
        row[0] = self.time_s
        row[1:15] = self._s
        row[15] = self._V_c
        row[16] = self._beta_c
        return row

    # -- stepping --------------------------------------------------------------------------

    def reset(self, seed: int | None = None) -> StepOutput:
        """Restart from the scenario's initial state with fresh Generators.

        Parameters
        ----------
        seed : int or None
            Random seed, >= 0; None uses the scenario seed.

        Returns
        -------
        StepOutput
            The readings of t = 0 (IMU and, unless in an outage, GNSS).
        """
        sc = self.scenario
        seed = sc.seed if seed is None else seed
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise ValueError(f"seed: expected an integer >= 0, got {seed!r}")
        self.seed = seed
        streams = np.random.SeedSequence(seed).spawn(_N_STREAMS)
        rngs = [np.random.default_rng(s) for s in streams]
        self._current = GaussMarkovCurrent(sc.current, rngs[_SEED_CURRENT])
        self._imu = Imu(sc.imu, rngs[_SEED_IMU] if sc.imu.noise else None)
        self._gnss = Gnss(sc.gnss, sc.origin, rngs[_SEED_GNSS] if sc.gnss.noise else None)
        self._k = 0
        s = self._s
        s[:] = 0.0
        s[0] = sc.initial.surge_mps
        s[6] = sc.initial.north_m
        s[7] = sc.initial.east_m
        s[11] = sc.initial.heading_rad
        # Start floating at rest in heave, roll and pitch: G eta + g_0 = 0 (3.19), so that a
        # run does not begin with the transient of a hull dropped onto the water.
        s[8], s[9], s[10] = self._eta_trim
        self._s_last_imu[:] = s
        self._V_c = self._current.V_c
        self._beta_c = self._current.beta_c
        # A fixed current in open water never changes: skip the call (the same values).
        self._current_varies = not (sc.current.fixed and self._shore is None)
        imu = self._imu.sample(0, s, s, self._h)
        gnss = None if self._gnss.in_outage(0) else self._gnss.sample(0, s)
        return StepOutput(0, imu, gnss)

    def step(self, n_cmd_left: float, n_cmd_right: float) -> StepOutput:
        """Advance one step h with the commanded shaft speeds held.

        Parameters
        ----------
        n_cmd_left, n_cmd_right : float
            Commanded shaft speeds [rad/s] of the left and right propeller, finite; saturated
            to [n_min, n_max] by the integrator.

        Returns
        -------
        StepOutput
            Time after the step and the readings due at that time.
        """
        if not (math.isfinite(n_cmd_left) and math.isfinite(n_cmd_right)):
            raise ValueError(
                f"n_cmd: expected finite shaft speeds [rad/s], got {n_cmd_left!r}, {n_cmd_right!r}"
            )
        n = self._n_cmd
        n[0] = n_cmd_left
        n[1] = n_cmd_right
        s_prev, s_next = self._s, self._s_spare
        self._s, self._s_spare = s_next, s_prev
        self._k = k = self._k + 1
        t = k * self._h_usec
        imu_every = self._imu_every
        if k % imu_every == 0:
            block, row = self._imu.noise.next_row()
            out = np.empty(9)
            s_ref = s_prev if imu_every == 1 else self._s_last_imu
            _advance(
                s_prev,
                s_next,
                n,
                self._V_c,
                self._beta_c,
                self._h,
                self._K,
                self._thr,
                s_ref,
                imu_every * self._h,
                self._imu.constants,
                block,
                row,
                out,
            )
            imu = _tuple_new(ImuReading, (t, out[0:3], out[3:6], out[6:9]))
            if imu_every != 1:
                self._s_last_imu[:] = s_next
        else:
            rk4_step(s_prev, n, self._V_c, self._beta_c, self._h, self._K, self._thr, s_next)
            imu = None
        if self._current_varies:
            if self._shore is None:
                d_shore = None
            else:
                d_shore = math.hypot(s_next[6] - self._shore[0], s_next[7] - self._shore[1])
            self._V_c, self._beta_c = self._current.step(self._h, d_shore)
        gnss = None
        if k % self._gnss_every == 0 and not self._gnss.in_outage(t):
            gnss = self._gnss.sample(t, s_next)
        return _tuple_new(StepOutput, (t, imu, gnss))

    def step_commands(self, c_left: float, c_right: float) -> StepOutput:
        """Advance one step with normalized HIL commands.

        Parameters
        ----------
        c_left, c_right : float
            Propeller commands in [-1, 1] (clamped): 1 = n_max, -1 = n_min, 0 = stopped.
        """
        if not (math.isfinite(c_left) and math.isfinite(c_right)):
            raise ValueError(f"commands: expected finite values, got {c_left!r}, {c_right!r}")
        return self.step(
            self._command_to_shaft_speed(c_left), self._command_to_shaft_speed(c_right)
        )

    def _command_to_shaft_speed(self, c: float) -> float:
        # Same map as ThrusterParameters.command_to_shaft_speed, without the array machinery.
        c = min(1.0, max(-1.0, c))
        return c * self._n_max if c >= 0.0 else c * self._n_min_abs
