"""The plant's simulation core: Otter physics, current and sensors stepped in simulated time.

Thesis ch. 4 (the Matlab simulator of Fig. 4.1) without the controller: each step holds the
propeller command and the current over h (zero-order hold, as the lockstep HIL link delivers
them), integrates the 6-DOF model with shaft dynamics (:func:`plant.integrator.rk4_step`),
advances the Gauss-Markov current (thesis 4.3) at the new position and produces the sensor
readings that fall due at the new time (thesis 4.2).

Pure core: no sockets, no wall clock, no global random state. Time is an integer number of
microseconds (k * h_usec), so it never drifts. All randomness comes from the scenario seed:
``SeedSequence(seed).spawn`` gives, in this fixed order, the Generators of
0 the current, 1 the IMU, 2 the GNSS/INS, 3 the radar (children are indexed, so a sensor
appended at the end does not change the streams before it).

Order within a step k -> k+1: physics with V_c(t_k), beta_c(t_k); then the current advances
to t_k+1 with the distance from the new position to the shore point; then the sensors sample
the state at t_k+1. The truth row of t_k+1 therefore holds the current that acts over the next
step. At reset the readings of t = 0 are produced with nu_dot taken as zero.

Speed: a numba call costs a fixed overhead plus a little per array argument, and creating a
numpy view costs about as much, so one step is one compiled call, :func:`_plant_step`: RK4,
current, IMU and GNSS on four packed float64 arrays (mutable state ``W_*``, constants ``C_*``,
noise, output block ``O_*``), returning a bit code of what it produced. The rest is the cost of
handing out Python objects, kept down by two choices:

- noise is drawn from each Generator in blocks into the noise array (refilled when the kernel
  reports a block used up), so no step calls a Generator;
- readings are rows of an output block of ``BLOCK_STEPS`` steps that is never written again
  once its step is past: a reading owns its arrays as if they were fresh, even if the caller
  keeps it. The views and the IMU readings of a block (whose times are known in advance) are
  made in bulk when the block is allocated, which is cheaper than slicing per step;
  only the GNSS reading, whose floats are not known in advance, is built at its step. The
  kernel writes the truth row of the step into the same block row, so that
  :meth:`PlantSim.truth_row` is a view made in bulk too, not a fresh array filled from Python
  every step (``benchmarks/bench_plant.py`` measures the step).
"""

from __future__ import annotations

import math
from itertools import repeat
from typing import NamedTuple

import numpy as np
from numba import njit

from plant.dock_camera import DockCamera, DockCameraReading
from plant.environment import (
    CC_FLOOR,
    CC_N,
    CC_RADIUS,
    CUR_BETA_C,
    CUR_N,
    CUR_V_C,
    CURRENT_NOISE_ROWS,
    GaussMarkovCurrent,
    gauss_markov_step,
    shore_decay_kernel,
)
from plant.integrator import N_STATE, RK4_WORK, rk4_step_into
from plant.obstacles import ObstacleWorld
from plant.otter import OtterModel
from plant.quay import contact_step, quay_constants
from plant.radar import Radar, RadarScan
from plant.scenario import Scenario
from plant.sensors import (
    GNSS_N_CONSTANTS,
    GNSS_N_OUT,
    GNSS_OUT_VEL,
    IMU_N_CONSTANTS,
    NOISE_BLOCK,
    Gnss,
    GnssReading,
    Imu,
    ImuReading,
    gnss_kernel,
    imu_kernel,
)
from plant.thrusters import ThrusterParameters, command_to_shaft_speed
from plant.truth_log import TRUTH_COLUMNS

__all__ = ["BLOCK_STEPS", "STALE_COMMAND_S", "PlantSim", "StepOutput", "command_is_stale"]

BLOCK_STEPS = 256
"""Steps per output block [-] (a kept reading keeps its block alive: 256 x 296 B = 74 kB)."""
STALE_COMMAND_S = 0.5
"""Real-time mode: simulated time without a command before thrust is zeroed [s]."""
_STALE_COMMAND_US = round(STALE_COMMAND_S * 1e6)

_SEED_CURRENT, _SEED_IMU, _SEED_GNSS, _SEED_RADAR = 0, 1, 2, 3
_N_STREAMS = 4
# The dock camera's stream: a child of the scenario seed with a key of its own, apart from the
# spawned ones, so that adding it changes no other stream.
_SEED_DOCK_CAMERA_KEY = (1013,)
# NamedTuple construction through tuple.__new__ skips the generated Python __new__ on the hot
# path; the field count is fixed by construction here.
_tuple_new = tuple.__new__

# Mutable kernel state, one float64 array (W_*).
W_S = 0  # (14) plant state [u v w p q r x y z phi theta psi n1 n2]
W_S_IMU = W_S + N_STATE  # (14) state at the previous IMU sample (nu_dot over the interval)
W_RK4 = W_S_IMU + N_STATE  # RK4 scratch
W_CUR = W_RK4 + RK4_WORK  # (CUR_N) Gauss-Markov current, plant.environment CUR_* layout
W_ROW_IMU = W_CUR + CUR_N  # next unused row of the IMU / GNSS noise blocks
W_ROW_GNSS = W_ROW_IMU + 1
W_N = W_ROW_GNSS + 1

# Constants, one float64 array (C_*); the model's K and the outage windows follow at C_K.
C_H = 0  # step h [s]
C_H_USEC = 1  # step [us]
C_IMU_EVERY = 2  # IMU / GNSS period [steps]
C_GNSS_EVERY = 3
C_N_MAX = 4  # shaft speed of command +1 / -1 [rad/s] (n_min < 0)
C_N_MIN = 5
C_HAS_SHORE = 6  # 1.0: the current decays toward the shore point (north, east) [m]
C_SHORE_N = 7
C_SHORE_E = 8
C_THR = 9  # (5) ThrusterParameters.kernel_constants()
C_IMU = C_THR + 5  # Imu.constants
C_GNSS = C_IMU + IMU_N_CONSTANTS  # Gnss.constants
C_CUR = C_GNSS + GNSS_N_CONSTANTS  # GaussMarkovCurrent.kernel_constants(h)
C_N_K = C_CUR + CC_N  # length of K
C_K = C_N_K + 1  # (n_K) OtterModel.kernel_constants(), then (2 n) outages [start, end) [us]

# Noise, one float64 array: the standard normals of each stream, refilled block by block.
N_IMU = 0  # (NOISE_BLOCK, 6)
N_GNSS = N_IMU + 6 * NOISE_BLOCK  # (NOISE_BLOCK, 9)
N_CUR = N_GNSS + 9 * NOISE_BLOCK  # (CURRENT_NOISE_ROWS, 2)
N_N = N_CUR + 2 * CURRENT_NOISE_ROWS

# Output block (BLOCK_STEPS, O_N): row j holds the readings and the truth of step k0 + j.
O_IMU = 0  # (9) imu_kernel output: accel_b, gyro_b, mag_b
O_GNSS = 9  # (GNSS_N_OUT) gnss_kernel output
O_TRUTH = O_GNSS + GNSS_N_OUT  # (17) truth row, TRUTH_COLUMNS order
O_N = O_TRUTH + len(TRUTH_COLUMNS)

# Bits of the code returned by _plant_step.
_IMU_DUE, _GNSS_DUE = 1, 2
_REFILL_IMU, _REFILL_GNSS, _REFILL_CURRENT = 4, 8, 16
_REFUSED = -1  # non-finite command: nothing was changed


_PLANT_STEP_SIGNATURE = (
    "int64(float64[::1], float64[::1], float64[::1], float64[:, ::1], int64, int64,"
    " float64, float64, boolean)"
)


@njit(_PLANT_STEP_SIGNATURE, cache=True)
def _plant_step(work, consts, noise, block, k, j, a_left, a_right, normalized):
    """Step k-1 -> k of the whole plant in one call (k = 0: only the readings of the reset).

    Parameters
    ----------
    work, consts, noise : float64 arrays
        Kernel state (W_*), constants (C_*), noise (N_*), see the module.
    block : (BLOCK_STEPS, O_N) float64 array
        Output block; row ``j`` receives the readings due at step k and its truth row.
    k : int
        Step number after this step, >= 0.
    j : int
        Row of step k in ``block``.
    a_left, a_right : float
        Propeller commands: shaft speeds [rad/s] (saturated by the integrator), or, when
        ``normalized``, HIL commands in [-1, 1] (clamped; 1 = n_max, -1 = n_min).
    normalized : bool
        Which of the two the commands are.

    Returns
    -------
    int
        _REFUSED (-1) for a non-finite command (nothing changed), else the bits _IMU_DUE and
        _GNSS_DUE (what row j now holds) and _REFILL_* (a noise block used up: refill it
        before the next step).
    """
    if not (math.isfinite(a_left) and math.isfinite(a_right)):
        return _REFUSED
    s = work[W_S : W_S + N_STATE]
    x_cur = work[W_CUR : W_CUR + CUR_N]
    n_K = int(consts[C_N_K])
    K = consts[C_K : C_K + n_K]
    thr = consts[C_THR : C_THR + 5]
    cur_c = consts[C_CUR : C_CUR + CC_N]
    h = consts[C_H]
    code = 0
    if k > 0:
        n1, n2 = a_left, a_right
        if normalized:
            n1 = command_to_shaft_speed(n1, consts[C_N_MIN], consts[C_N_MAX])
            n2 = command_to_shaft_speed(n2, consts[C_N_MIN], consts[C_N_MAX])
        # physics over the step with the current of its start held (zero-order hold)
        V_c, beta_c = x_cur[CUR_V_C], x_cur[CUR_BETA_C]
        rk4_step_into(s, n1, n2, V_c, beta_c, h, K, thr, work[W_RK4 : W_RK4 + RK4_WORK], s)
        decay = 1.0
        if consts[C_HAS_SHORE] != 0.0:
            d = math.hypot(s[6] - consts[C_SHORE_N], s[7] - consts[C_SHORE_E])
            decay = shore_decay_kernel(d, cur_c[CC_FLOOR], cur_c[CC_RADIUS])
        noise_cur = noise[N_CUR:N_N].reshape((CURRENT_NOISE_ROWS, 2))
        if gauss_markov_step(x_cur, cur_c, noise_cur, decay):
            code |= _REFILL_CURRENT

    imu_every = int(consts[C_IMU_EVERY])
    if k % imu_every == 0:
        s_ref = work[W_S_IMU : W_S_IMU + N_STATE]
        row = int(work[W_ROW_IMU])
        noise_imu = noise[N_IMU:N_GNSS].reshape((NOISE_BLOCK, 6))
        imu_c = consts[C_IMU : C_IMU + IMU_N_CONSTANTS]
        imu_kernel(s_ref, s, imu_every * h, imu_c, noise_imu, row, block[j, O_IMU : O_IMU + 9])
        for i in range(N_STATE):
            s_ref[i] = s[i]
        work[W_ROW_IMU] = (row + 1) % NOISE_BLOCK
        code |= _IMU_DUE if row + 1 < NOISE_BLOCK else _IMU_DUE | _REFILL_IMU

    if k % int(consts[C_GNSS_EVERY]) == 0:
        t_usec = k * consts[C_H_USEC]  # exact: integers below 2^53
        outages = consts[C_K + n_K :]
        in_outage = False
        for i in range(0, outages.size, 2):
            in_outage |= outages[i] <= t_usec < outages[i + 1]  # [start, end)
        if not in_outage:
            row = int(work[W_ROW_GNSS])
            noise_gnss = noise[N_GNSS:N_CUR].reshape((NOISE_BLOCK, 9))
            gnss_c = consts[C_GNSS : C_GNSS + GNSS_N_CONSTANTS]
            gnss_kernel(s, gnss_c, noise_gnss, row, block[j, O_GNSS : O_GNSS + GNSS_N_OUT])
            work[W_ROW_GNSS] = (row + 1) % NOISE_BLOCK
            code |= _GNSS_DUE if row + 1 < NOISE_BLOCK else _GNSS_DUE | _REFILL_GNSS

    # the truth row of step k (PlantSim.truth_row): t [s] as PlantSim.time_s computes it
    truth = block[j, O_TRUTH : O_TRUTH + 17]
    truth[0] = k * consts[C_H_USEC] * 1e-6
    for i in range(N_STATE):
        truth[1 + i] = s[i]
    truth[15] = x_cur[CUR_V_C]
    truth[16] = x_cur[CUR_BETA_C]
    return code


def _native_entry(dispatcher):
    """The compiled entry point of a numba dispatcher built for exactly one signature.

    Calling it skips the dispatcher's type resolution of every argument, a good part of a
    call's cost. The signature then fixes the argument types: the arrays
    passed are always the private C-contiguous float64 arrays of PlantSim, and an argument of
    a wrong type still raises TypeError while it is unboxed.
    """
    (signature,) = dispatcher.signatures
    return dispatcher.overloads[signature].entry_point


_plant_step_native = _native_entry(_plant_step)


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
    radar : RadarScan or None
        The radar scan due at this time (:mod:`plant.radar`), None between scans or with
        the radar off.
    camera : DockCameraReading or None
        The dock camera frame due at this time, None between frames, without a dock or when
        the markers are not seen.
    """

    time_usec: int
    imu: ImuReading | None
    gnss: GnssReading | None
    radar: RadarScan | None = None
    camera: DockCameraReading | None = None


def command_is_stale(command_usec: int | None, now_usec: int) -> bool:
    """Real-time mode (``otter-plant --speed``, ``otter-autopilot --sim --speed``): True when
    no command came yet, or the last one is older than ``STALE_COMMAND_S`` of simulated time
    (times in us): the plant then uses zero thrust."""
    return command_usec is None or now_usec - command_usec > _STALE_COMMAND_US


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
        self._h = scenario.h_s
        self._h_usec = scenario.h_usec
        self._imu_every = scenario.imu_period_steps
        self._gnss_every = scenario.gnss_period_steps
        self.world = ObstacleWorld(scenario.obstacles)
        self._radar_every = scenario.radar_period_steps
        self._work = np.zeros(W_N)
        self._noise = np.zeros(N_N)
        # Views of the noise array in the shape each stream draws into (C-contiguous).
        self._noise_imu = self._noise[N_IMU:N_GNSS].reshape(NOISE_BLOCK, 6)
        self._noise_gnss = self._noise[N_GNSS:N_CUR].reshape(NOISE_BLOCK, 9)
        self._noise_cur = self._noise[N_CUR:N_N].reshape(CURRENT_NOISE_ROWS, 2)
        self._consts = self._constants()
        dock = scenario.dock
        self._quay = None if dock is None else quay_constants(dock)
        self._camera_every = scenario.dock_camera_period_steps
        self._camera: DockCamera | None = None
        self.impact_mps = 0.0
        """Speed into the quay [m/s] at the step a contact began, 0.0 at other steps."""
        self._in_contact = False
        G, g_0 = self.model.G, self.model.g_0
        self._eta_trim = tuple(float(v) for v in np.linalg.solve(G[2:5, 2:5], -g_0[2:5]))
        self.initial_output = self.reset()

    def _constants(self) -> np.ndarray:
        """The C_* array; the IMU and current parts are filled at each reset."""
        sc = self.scenario
        K = self.model.kernel_constants()
        outages = [round(t * 1e6) for window in sc.gnss.outages_s for t in window]
        c = np.zeros(C_K + K.size + len(outages))
        c[C_H] = self._h
        c[C_H_USEC] = self._h_usec
        c[C_IMU_EVERY] = self._imu_every
        c[C_GNSS_EVERY] = self._gnss_every
        c[C_N_MAX] = self.thrusters.n_max
        c[C_N_MIN] = self.thrusters.n_min
        shore = sc.shore_point
        if shore is not None:
            c[C_HAS_SHORE], c[C_SHORE_N], c[C_SHORE_E] = 1.0, shore.north_m, shore.east_m
        c[C_THR : C_THR + 5] = self.thrusters.kernel_constants()
        c[C_N_K] = K.size
        c[C_K : C_K + K.size] = K
        c[C_K + K.size :] = outages
        return c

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
        return self._work[W_S : W_S + N_STATE].copy()

    @property
    def V_c(self) -> float:
        """Current speed acting over the next step [m/s]."""
        return float(self._work[W_CUR + CUR_V_C])

    @property
    def beta_c(self) -> float:
        """Direction the current flows toward [rad], NED, (-pi, pi]."""
        return float(self._work[W_CUR + CUR_BETA_C])

    @property
    def h_s(self) -> float:
        """Step [s]."""
        return self._h

    def obstacle_centres(self) -> np.ndarray:
        """Where the obstacles are now: centres (north, east) [m], NED, shape (K, 2)."""
        return self.world.centres(self.time_s)

    def truth_row(self) -> np.ndarray:
        """The true state for the log: (17,) float array in ``plant.truth_log.TRUTH_COLUMNS`` order.

        t [s], the 14 states (psi unwrapped), V_c [m/s], beta_c [rad]. Written by the step
        kernel into the output block, which the plant never writes again once the step is
        past: the row can be kept as if it were a fresh copy (and costs no copy at 50 Hz).
        """
        return self._truth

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
        self._radar = Radar(sc.radar, rngs[_SEED_RADAR])
        c = self._consts
        c[C_IMU : C_IMU + IMU_N_CONSTANTS] = self._imu.constants  # this run's turn-on bias
        c[C_GNSS : C_GNSS + GNSS_N_CONSTANTS] = self._gnss.constants
        c[C_CUR : C_CUR + CC_N] = self._current.kernel_constants(self._h)
        self._imu.noise.fill(self._noise_imu)
        self._gnss.noise.fill(self._noise_gnss)
        self._current.fill_noise(self._noise_cur)
        if sc.dock is not None:
            camera_rng = np.random.default_rng(
                np.random.SeedSequence(seed, spawn_key=_SEED_DOCK_CAMERA_KEY)
            )
            self._camera = DockCamera(sc.dock_camera, sc.dock, camera_rng)
        self.impact_mps = 0.0
        self._in_contact = False
        w = self._work
        w[:] = 0.0
        s = w[W_S : W_S + N_STATE]
        s[0] = sc.initial.surge_mps
        s[6] = sc.initial.north_m
        s[7] = sc.initial.east_m
        s[11] = sc.initial.heading_rad
        # Start floating at rest in heave, roll and pitch: G eta + g_0 = 0 (3.19), so that a
        # run does not begin with the transient of a hull dropped onto the water.
        s[8], s[9], s[10] = self._eta_trim
        w[W_S_IMU : W_S_IMU + N_STATE] = s
        w[W_CUR : W_CUR + CUR_N] = self._current.kernel_state()
        self._k = -1
        self._new_block(0)
        return self._advance(0.0, 0.0, False)  # k = 0: the readings only, no physics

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
        return self._advance(n_cmd_left, n_cmd_right, False)

    def step_commands(self, c_left: float, c_right: float) -> StepOutput:
        """Advance one step with normalized HIL commands.

        Parameters
        ----------
        c_left, c_right : float
            Propeller commands in [-1, 1] (clamped): 1 = n_max, -1 = n_min, 0 = stopped.
        """
        return self._advance(c_left, c_right, True)

    def _advance(self, a_left: float, a_right: float, normalized: bool) -> StepOutput:
        k = self._k + 1
        j = k - self._k0
        if j == BLOCK_STEPS:
            self._new_block(k)
            j = 0
        code = _plant_step_native(
            self._work, self._consts, self._noise, self._block, k, j, a_left, a_right, normalized
        )
        if code < 0:
            if normalized:
                raise ValueError(f"commands: expected finite values, got {a_left!r}, {a_right!r}")
            raise ValueError(
                f"n_cmd: expected finite shaft speeds [rad/s], got {a_left!r}, {a_right!r}"
            )
        return self._step_done(k, j, code)

    def _step_done(self, k: int, j: int, code: int) -> StepOutput:
        """Step k after its kernel (row ``j`` of the block, ``code`` the kernel's bits): the
        readings due, the quay contact, the radar scan."""
        self._kernel_steps_done(k, j, code)
        gnss = self._gnss_reading(k, j) if code & _GNSS_DUE else None
        camera = None
        if self._quay is not None:
            camera = self._dock_step(k)
        radar = None
        if self._radar_every and k % self._radar_every == 0:
            radar = self._radar_scan(k)
        # the pool holds the IMU reading of every step the IMU samples at, None elsewhere
        return _tuple_new(StepOutput, (k * self._h_usec, self._imu_pool[j], gnss, radar, camera))

    def _gnss_reading(self, k: int, j: int) -> GnssReading:
        """The GNSS/INS reading of step k (row ``j`` of the block), which had one."""
        lat, lon, alt, sog, cog, psi, phi, theta = self._gnss_floats[j].tolist()
        return _tuple_new(
            GnssReading,
            (k * self._h_usec, lat, lon, alt, self._gnss_vel[j], sog, cog, psi, phi, theta),
        )

    def _kernel_steps_done(self, k: int, j: int, code: int) -> None:
        """The plant's time after kernel steps up to step k (row ``j``), the noise blocks the
        last of them (``code``) used up drawn again."""
        self._k = k
        self._truth = self._truth_pool[j]
        if code >= _REFILL_IMU:  # any of the _REFILL_* bits
            self._refill(code)

    def _radar_scan(self, k: int) -> RadarScan:
        """The radar scan of step k from the true pose among the obstacles where they are."""
        s = self._work
        world = self.world
        return self._radar.scan(
            k * self._h_usec,
            float(s[W_S + 6]),
            float(s[W_S + 7]),
            float(s[W_S + 11]),
            world.centres(k * self._h_usec * 1e-6),
            world.radii,
        )

    def _dock_step(self, k: int) -> DockCameraReading | None:
        """The quay contact of step k (the truth row follows the corrected state) and the
        dock camera frame due at it."""
        s = self._work[W_S : W_S + N_STATE]
        self.impact_mps, self._in_contact = contact_step(
            s, self._quay, self._in_contact, self._truth
        )
        if k % self._camera_every != 0:
            return None
        v = s.tolist()
        return self._camera.observe(k * self._h_usec, v[6], v[7], v[8], v[11])

    def _new_block(self, k0: int) -> None:
        """A fresh output block for steps k0 .. k0 + BLOCK_STEPS - 1, with its views."""
        block = np.empty((BLOCK_STEPS, O_N))
        self._block = block
        self._k0 = k0
        self._truth_pool = list(block[:, O_TRUTH:])  # row views, made in bulk
        h_usec = self._h_usec
        p = self._imu_every
        first = -k0 % p  # first row whose step is an IMU step
        rows = block[first::p, O_IMU : O_IMU + 9]
        times = range((k0 + first) * h_usec, (k0 + BLOCK_STEPS) * h_usec, p * h_usec)
        pool = [None] * BLOCK_STEPS
        fields = zip(times, rows[:, 0:3], rows[:, 3:6], rows[:, 6:9], strict=True)
        pool[first::p] = map(_tuple_new, repeat(ImuReading), fields)
        self._imu_pool = pool
        p = self._gnss_every
        first = -k0 % p
        rows = block[first::p, O_GNSS : O_GNSS + GNSS_N_OUT]
        self._gnss_floats = [None] * BLOCK_STEPS
        self._gnss_floats[first::p] = rows[:, :GNSS_OUT_VEL]
        self._gnss_vel = [None] * BLOCK_STEPS
        self._gnss_vel[first::p] = rows[:, GNSS_OUT_VEL:]

    def _refill(self, code: int) -> None:
        """Draw the noise blocks the kernel used up (in place, before the next step)."""
        if code & _REFILL_IMU:
            self._imu.noise.fill(self._noise_imu)
        if code & _REFILL_GNSS:
            self._gnss.noise.fill(self._noise_gnss)
        if code & _REFILL_CURRENT:
            self._current.fill_noise(self._noise_cur)
