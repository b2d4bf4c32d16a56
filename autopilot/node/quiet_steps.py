"""Lockstep steps of the internal plant with nothing for Python to do, in one compiled loop.

Most 50 Hz steps of a run are alike: the plant steps, its IMU reading reaches the node, the
filter predicts, guidance (path following, or the docking manoeuvre) and the control chain give
the commands of the next step, perhaps a GNSS/INS fix updates the filter, and nothing else
happens: no radar scan, no dock camera frame that sees the board, no telemetry due, no waypoint
reached or phase of the manoeuvre changed, no timer of the vehicle due. Each of those steps
costs far more in the Python that carries its values from one kernel to the next than in the
kernels. :func:`quiet_steps` runs such steps back to back in one compiled call: the plant's step
kernel (``plant.sim._plant_step``), the quay contact (``plant.quay``), the filter's prediction
(``kalman.imu_predict``), then path following (``path_following_step``) or the manoeuvre's step
and the control chain (``docking_step``, ``control_chain_step``), then a fix's HIL_GPS and
ATTITUDE (``kalman.gnss_update``, ``kalman.attitude_update``), with the values each hands on
rounded as the wire rounds them (the IMU and attitude fields and the commands to float32, the
fix to HIL_GPS' integers), so that every step is bit for bit the step the node would make of the
same sensors. A camera frame that does not see the board (``dock_camera.board_in_view``) only
draws its numbers, which Python draws after the loop. It stops before the first step that has an
event, which Python then makes in full, and after a step whose autopilot side needs Python (a
waypoint reached, an event of the manoeuvre, a camera frame that sees the board, a sensor value
not finite or a fix a handler would refuse, navigation no longer trusted under FS_EKF_ACTION
HOLD): that step's autopilot state is put back as it was before it, and Python gives the step
its sensors.

:class:`QuietSteps` decides when the loop may run (:meth:`QuietSteps.run`): the vehicle armed
and following a path or docking, with no loiter, failsafe or mode change pending, the node
answering in lockstep with nothing waiting to be sent. Everything the loop changed is written
back into the node, the vehicle, the manoeuvre, the filter and the plant as the steps left it;
the caller takes their truth rows (:attr:`QuietSteps.truth_rows`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from autopilot.avoidance.obstacle_map import circles_at
from autopilot.control.control_loop import ControlOutput, control_chain_step
from autopilot.docking.maneuver import docking_step
from autopilot.navigation import kalman as kf
from autopilot.navigation.estimator import MAX_DEAD_RECKONING_S
from autopilot.navigation.measurements import ImuSample
from autopilot.node.node import GNSS_LAT_LIMIT_DEG, heading_of_gps_yaw_jit
from autopilot.vehicle.modes import Mode
from autopilot.vehicle.path_following import (
    I_CHI,
    I_DT,
    I_EAST,
    I_NORTH,
    I_R,
    I_U,
    I_U_CRUISE,
    OK,
    path_following_step,
    shaft_speed_command_jit,
)
from autopilot.vehicle.vehicle import DOCK_COURSE_MIN_MPS, GNSS_RANGE_M
from plant import sim as plant_sim
from plant.dock_camera import board_in_view
from plant.geodesy import metres_per_radian, wrap_pi_kernel
from plant.hil import (
    cdeg_0_35999_jit,
    clamp_int16_jit,
    deg_e7_jit,
    gps_yaw_jit,
    hil_gps_fields,
)
from plant.quay import contact_step
from plant.sensors import GNSS_OUT_VEL

#: How the loop stopped: before a step Python makes in full, or after a step whose plant part
#: it made (and whose autopilot part Python makes).
BEFORE_STEP, AFTER_PLANT = 0, 1
#: The steps of a berth leg stop this far [m] outside the radius of its handover to the
#: docking manoeuvre (a step moves the boat a few centimetres).
BERTH_SLACK_M = 1.0

# Layout of the loop's scalar inputs and outputs (one float64 array).
(
    S_K, S_K0, S_H_USEC, S_IMU_EVERY, S_GNSS_EVERY, S_RADAR_EVERY, S_CAMERA_EVERY,
    S_IN_CONTACT, S_STOP_USEC, S_LIMIT_USEC, S_AVOID_NEXT_S, S_CURRENT_NEXT_S,
    S_NAV_T, S_T_IMU, S_T_ATT, S_HAVE_ATTITUDE, S_INS_STALE_S, S_IMU_DT_MAX_S,
    S_MIN_SPEED, S_MODEL_KEY, S_TRUST_CHECKED, S_POS_SIGMA_MAX, S_LAST_CONTROL_T,
    S_C_LEFT, S_C_RIGHT, S_V_LEFT, S_V_RIGHT, S_CODE, S_BERTH_N, S_BERTH_E, S_BERTH_NEAR_M,
    S_MAX_STEPS, S_DOCKING, S_SEE, S_N_FENCE, S_MARGIN_M, S_TAU_1, S_D_U, S_HEADING_MODE,
    S_CRUISE, S_INV_N_MAX, S_INV_N_MIN_ABS, S_GNSS_OK, S_T_GNSS, S_GNSS_LATENCY_S,
    S_LAT0, S_LON0, S_H0, S_M_PER_RAD_LAT, S_M_PER_RAD_LON, S_ATT_VAR, S_GPS_STAMP,
    S_ATT_STAMP, S_N_GNSS, S_K_GNSS, S_CAMERA_OK, S_CAMERA_SKIPPED, S_CODE_AFTER,
) = range(58)  # fmt: skip
S_OUT = 58  # the docking step's ControlOutput (n1, n2, tau_1, tau_6, chi_d, u_d, saturated)
S_IMU = S_OUT + 7  # the last step's accel_b, gyro_b (float32 values), 6 entries
S_SIZE = S_IMU + 6


@njit(cache=True)
def _float32(x: float) -> float:
    return float(np.float32(x))


@njit(cache=True)
def _gnss_and_attitude(
    s: np.ndarray,
    reading: np.ndarray,
    t_usec: float,
    nav_buf: np.ndarray,
    nav_work: np.ndarray,
    H: np.ndarray,
    R: np.ndarray,
) -> bool:
    """The HIL_GPS and ATTITUDE of a step with a GNSS/INS reading (row ``reading`` of the
    plant's block, layout ``plant.sensors.GNSS_OUT_*``) through the node, the vehicle and
    the filter as their handlers take them (``plant.hil.hil_gps_fields`` and
    ``attitude_fields`` on the wire, ``AutopilotNode._on_gps``, ``Vehicle.handle_gnss``,
    ``NavigationFilter.handle_gnss`` and ``handle_attitude``); False, with the filter not yet
    changed, where a handler would refuse or count the message."""
    # HIL_GPS on the wire: 1e-7 deg, mm, cm/s, centidegrees (north sent as 36000)
    lat_i = deg_e7_jit(reading[0])
    lon_i = deg_e7_jit(reading[1])
    alt_i = round(reading[2] * 1e3)
    v_i = np.empty(3)
    for i in range(3):
        v_i[i] = clamp_int16_jit(reading[GNSS_OUT_VEL + i] * 100.0)
    lat_deg, lon_deg = lat_i * 1e-7, lon_i * 1e-7
    if not (abs(lat_deg) <= GNSS_LAT_LIMIT_DEG and abs(lon_deg) <= 180.0):
        return False
    heading = heading_of_gps_yaw_jit(gps_yaw_jit(cdeg_0_35999_jit(reading[5])))
    # Vehicle.handle_gnss: geodesy.geodetic_to_ned about the vehicle's origin
    north = (math.radians(lat_deg) - s[S_LAT0]) * s[S_M_PER_RAD_LAT]
    east = wrap_pi_kernel(math.radians(lon_deg) - s[S_LON0]) * s[S_M_PER_RAD_LON]
    down = s[S_H0] - alt_i * 1e-3
    vn, ve, vd = v_i[0] * 0.01, v_i[1] * 0.01, v_i[2] * 0.01
    if math.hypot(north, east) > GNSS_RANGE_M or not math.isfinite(
        north + east + down + vn + ve + vd + heading
    ):
        return False
    t = t_usec * 1e-6
    nav_t = t  # the filter's time: this step's IMU sample came first
    if t <= s[S_T_GNSS] or t < nav_t - s[S_GNSS_LATENCY_S] or t > nav_t:
        return False
    if t_usec <= s[S_GPS_STAMP]:
        return False
    # ATTITUDE, float32 on the wire, stamped in ms
    t_ms = (int(t_usec) // 1000) & 0xFFFFFFFF
    roll, pitch = _float32(reading[6]), _float32(reading[7])
    if t_ms <= s[S_ATT_STAMP] or not t_ms * 1e-3 > s[S_T_ATT] or not math.isfinite(roll + pitch):
        return False
    kf.gnss_update(nav_buf, nav_work, H, R, north, east, vn, ve, heading, s[S_MIN_SPEED])
    kf.attitude_update(nav_buf[kf.B_ATT : kf.B_ATT + kf.NA], roll, pitch, s[S_ATT_VAR])
    s[S_T_GNSS] = t
    s[S_GPS_STAMP] = t_usec
    s[S_ATT_STAMP] = t_ms
    s[S_T_ATT] = t_ms * 1e-3
    return True


@njit(cache=True)
def quiet_steps(
    s: np.ndarray,
    plant_work: np.ndarray,
    plant_consts: np.ndarray,
    plant_noise: np.ndarray,
    block: np.ndarray,
    quay: np.ndarray,
    nav_buf: np.ndarray,
    nav_work: np.ndarray,
    model: np.ndarray,
    los_b: np.ndarray,
    legs: np.ndarray,
    chain: np.ndarray,
    follow_in: np.ndarray,
    follow_out: np.ndarray,
    impacts: np.ndarray,
    dock_buf: np.ndarray,
    dock_events: np.ndarray,
    dock_circles: np.ndarray,
    circle_rows: np.ndarray,
    circle_seen_s: np.ndarray,
    H: np.ndarray,
    R: np.ndarray,
    camera_view: np.ndarray,
) -> tuple[int, int]:
    """Quiet steps from step ``s[S_K]`` on; (steps made, BEFORE_STEP or AFTER_PLANT).

    ``s`` (S_SIZE,) holds the scalars of the plant, the filter, the vehicle and the node
    (layout ``S_*``) and is updated to the last step made in full; ``impacts`` receives the
    speed into the quay of each step made [m/s]. The other arrays are those of the plant
    (``plant.sim``, its quay), the filter (``kalman``: state, scratch, the process model of a
    step, H and R of a fix with heading), path following, the docking manoeuvre (its buffer,
    events and the circles it last saw), the obstacles where last seen
    (``ObstacleMap.circle_rows``) and the dock camera's view (``DockCamera.view``); those of
    the guidance not flown are placeholders. All are changed in place.
    """
    h_usec = s[S_H_USEC]
    k = int(s[S_K])
    k0 = int(s[S_K0])
    imu_every = int(s[S_IMU_EVERY])
    gnss_every = int(s[S_GNSS_EVERY])
    radar_every = int(s[S_RADAR_EVERY])
    camera_every = int(s[S_CAMERA_EVERY])
    in_contact = s[S_IN_CONTACT] != 0.0
    has_quay = quay.shape[0] > 0
    nav_t = s[S_NAV_T]
    t_imu = s[S_T_IMU]
    c_left, c_right = s[S_C_LEFT], s[S_C_RIGHT]
    ps = plant_work[plant_sim.W_S : plant_sim.W_S + plant_sim.N_STATE]
    nav_saved = np.empty_like(nav_buf)
    los_saved = np.empty_like(los_b)
    out_saved = np.empty_like(follow_out)
    dock_saved = np.empty_like(dock_buf)
    chain_saved = np.empty_like(chain)
    gnss_ok = s[S_GNSS_OK] != 0.0
    s[S_N_GNSS] = 0.0
    s[S_CAMERA_SKIPPED] = 0.0
    out = np.zeros(7)  # the docking step's ControlOutput, kept once the step is made
    camera_ok = s[S_CAMERA_OK] != 0.0
    seen_state = np.empty_like(ps)
    seen_truth = np.empty(17)
    docking = s[S_DOCKING] != 0.0
    see = s[S_SEE] != 0.0
    circles = np.empty_like(circle_rows)
    imu = np.empty(6)
    made = 0
    while True:
        # -- what makes step k + 1 an event, known before it is made
        kn = k + 1
        j = kn - k0
        t_usec = kn * h_usec  # exact: integers below 2^53
        if (
            j >= block.shape[0]
            or kn % imu_every != 0
            or (kn % gnss_every == 0 and not gnss_ok)
            or (radar_every > 0 and kn % radar_every == 0)
            or (has_quay and kn % camera_every == 0 and not camera_ok)
            or t_usec >= s[S_STOP_USEC]
            or k * h_usec >= s[S_LIMIT_USEC]
            or made >= s[S_MAX_STEPS]
        ):
            return made, BEFORE_STEP
        t = t_usec * 1e-6
        dt_nav = t - nav_t
        d = nav_buf[kf.B_D : kf.B_D + kf.ND]
        near = s[S_BERTH_NEAR_M]
        if near > 0.0 and math.hypot(d[kf.D_N] - s[S_BERTH_N], d[kf.D_E] - s[S_BERTH_E]) <= near:
            return made, BEFORE_STEP
        if (
            t >= s[S_AVOID_NEXT_S]
            or t >= s[S_CURRENT_NEXT_S]
            or not t > t_imu
            or not dt_nav > 0.0
            or dt_nav > MAX_DEAD_RECKONING_S
            or dt_nav > s[S_IMU_DT_MAX_S]
            or np.rint(dt_nav * 1e6) != s[S_MODEL_KEY]
        ):
            return made, BEFORE_STEP
        # -- the plant's step
        code = plant_sim._plant_step(
            plant_work, plant_consts, plant_noise, block, kn, j, c_left, c_right, True
        )
        if code < 0:
            return made, BEFORE_STEP  # never: the commands were finite
        # a dock camera frame: Python's (its draws and its reading) where the board is seen
        # from the state the quay contact leaves
        frame = has_quay and kn % camera_every == 0
        if frame:
            seen_state[:] = ps
            contact_step(seen_state, quay, in_contact, seen_truth)
            if board_in_view(camera_view, seen_state[6], seen_state[7], seen_state[11]):
                s[S_K] = kn
                s[S_CODE_AFTER] = code
                return made, AFTER_PLANT
        # -- the node: HIL_SENSOR's fields, float32 on the wire
        row = block[j, plant_sim.O_IMU : plant_sim.O_IMU + 6]
        total = 0.0
        for i in range(6):
            imu[i] = _float32(row[i])
            total += imu[i]
        if not math.isfinite(total):
            s[S_K] = kn
            s[S_CODE_AFTER] = code
            return made, AFTER_PLANT
        # -- the filter's prediction, then path following; put back if Python is needed
        nav_saved[:] = nav_buf
        los_saved[:] = los_b
        out_saved[:] = follow_out
        gnss_due = code & plant_sim._GNSS_DUE != 0
        if gnss_due:
            chain_saved[:] = chain
        mode = kf.ATT_PROPAGATE
        if s[S_HAVE_ATTITUDE] == 0.0:
            mode = kf.ATT_FROM_GRAVITY
        elif nav_t - s[S_T_ATT] > s[S_INS_STALE_S]:
            mode = kf.ATT_PROPAGATE_STALE
        status = kf.imu_predict(
            nav_buf, nav_work, model, imu[0:3], imu[3:6], dt_nav, mode, s[S_MIN_SPEED]
        )
        ok = status == kf.STATUS_OK and (
            s[S_TRUST_CHECKED] == 0.0 or kf.position_trusted(d, s[S_POS_SIGMA_MAX])
        )
        v_left = v_right = 0.0
        if ok:
            last = s[S_LAST_CONTROL_T]
            dt = t - last if t > last else 0.0
            if docking:
                # Vehicle._docking_step: the manoeuvre's step, then the chain
                dock_saved[:] = dock_buf
                psi, sog = d[kf.D_PSI], d[kf.D_SOG]
                course = psi
                if sog >= DOCK_COURSE_MIN_MPS:
                    course = math.atan2(d[kf.D_VE], d[kf.D_VN])
                if see:
                    circles_at(circle_rows, circle_seen_s, int(s[S_N_FENCE]), t, circles)
                chi_r, u_r, heading, n_events = docking_step(
                    dock_buf, circles if see else dock_circles, see, s[S_MARGIN_M],
                    dock_events, t, d[kf.D_N], d[kf.D_E], psi, course, d[kf.D_U], sog,
                    s[S_CRUISE], s[S_TAU_1] / s[S_D_U],
                )  # fmt: skip
                ok = n_events == 0 and heading == (s[S_HEADING_MODE] != 0.0)
                if ok:
                    chi = psi if heading else course
                    ok, n1, n2, tau_1, tau_6, chi_d, u_d, saturated = control_chain_step(
                        chain, chi, d[kf.D_R], d[kf.D_U], chi_r, u_r, dt
                    )
                    if ok:
                        v_left = shaft_speed_command_jit(n1, s[S_INV_N_MAX], s[S_INV_N_MIN_ABS])
                        v_right = shaft_speed_command_jit(n2, s[S_INV_N_MAX], s[S_INV_N_MIN_ABS])
                        out[0], out[1], out[2], out[3], out[4], out[5] = (
                            n1, n2, tau_1, tau_6, chi_d, u_d
                        )  # fmt: skip
                        out[6] = 1.0 if saturated else 0.0
            else:
                follow_in[I_NORTH] = d[kf.D_N]
                follow_in[I_EAST] = d[kf.D_E]
                follow_in[I_CHI] = d[kf.D_CHI]
                follow_in[I_R] = d[kf.D_R]
                follow_in[I_U] = d[kf.D_U]
                follow_in[I_DT] = dt
                status, v_left, v_right = path_following_step(
                    los_b, legs, chain, follow_in, follow_out
                )
                ok = status == OK
        if ok and gnss_due:
            reading = block[j, plant_sim.O_GNSS :]
            ok = _gnss_and_attitude(s, reading, t_usec, nav_buf, nav_work, H, R)
        if not ok:
            nav_buf[:] = nav_saved
            if gnss_due:
                chain[:] = chain_saved
            if docking:
                dock_buf[:] = dock_saved
            else:
                los_b[:] = los_saved
                follow_out[:] = out_saved
            s[S_K] = kn
            s[S_CODE_AFTER] = code
            return made, AFTER_PLANT
        # -- the rest of the plant's step: its quay contact
        impact = 0.0
        if has_quay:
            impact, in_contact = contact_step(
                ps, quay, in_contact, block[j, plant_sim.O_TRUTH : plant_sim.O_TRUTH + 17]
            )
        impacts[made] = impact
        if docking:
            s[S_TAU_1] = out[2]  # the next step's estimate of the speed through the water
            s[S_OUT : S_OUT + 7] = out
        if frame:
            s[S_CAMERA_SKIPPED] += 1.0
        if gnss_due:
            s[S_N_GNSS] += 1.0
            s[S_K_GNSS] = kn
        made += 1
        k = kn
        nav_t = t_imu = t
        c_left, c_right = _float32(v_left), _float32(v_right)
        s[S_K] = k
        s[S_IN_CONTACT] = 1.0 if in_contact else 0.0
        s[S_NAV_T] = nav_t
        s[S_T_IMU] = t_imu
        s[S_LAST_CONTROL_T] = t
        s[S_C_LEFT], s[S_C_RIGHT] = c_left, c_right
        s[S_V_LEFT], s[S_V_RIGHT] = v_left, v_right
        s[S_CODE] = code
        for i in range(6):
            s[S_IMU + i] = imu[i]
        if code >= plant_sim._REFILL_IMU:
            return made, BEFORE_STEP  # a noise block to draw again before the next step


class QuietSteps:
    """The quiet steps of one internal plant and its node (:func:`quiet_steps`).

    Parameters
    ----------
    sim : plant.sim.PlantSim
        The plant core.
    node : AutopilotNode
        The node it is composed with in lockstep.
    """

    def __init__(self, sim: plant_sim.PlantSim, node) -> None:
        self.sim = sim
        self.node = node
        s = self._s = np.zeros(S_SIZE)
        # the plant's steps and sensor rates, fixed with its scenario
        s[S_H_USEC] = sim._h_usec
        s[S_IMU_EVERY] = sim._imu_every
        s[S_GNSS_EVERY] = sim._gnss_every
        s[S_RADAR_EVERY] = sim._radar_every
        s[S_CAMERA_EVERY] = sim._camera_every if sim._quay is not None else 0
        s[S_MODEL_KEY] = sim._h_usec
        self._impacts = np.zeros(plant_sim.BLOCK_STEPS)
        self._no_quay = np.zeros(0)
        self._camera_view = np.zeros(6) if sim._camera is None else sim._camera.view
        self._no_los = (np.zeros(1), np.zeros((1, 1)))
        self._no_dock = (np.zeros(1), np.zeros((1, 4)), np.zeros((0, 3)))
        self._no_circles = (np.zeros((0, 6)), np.zeros(0))

    def _ready(self) -> bool:
        """True when the next steps may be quiet: the vehicle armed and following its path or
        docking (``Vehicle.control_step`` goes straight to ``_follow_path`` or
        ``_docking_step``) with nothing pending, the node answering in lockstep with nothing
        to send."""
        node = self.node
        vehicle = node.vehicle
        nav = vehicle.nav
        return (
            node.time_usec >= 0
            and node.plant_waits
            and not node.plant_link_lost
            and not node._time_mark_due
            and not node.has_output
            and vehicle.armed
            and not vehicle.events
            and nav.initialized
            and not vehicle._restart_failsafe
            and vehicle._entering is None
            and vehicle.mode is not Mode.MANUAL
            and vehicle.mode is not Mode.HOLD
            and not vehicle._ekf_failsafe
            and vehicle._loiter is None
            and (
                (vehicle._docking is None and vehicle._los is not None)
                or (vehicle._docking is not None and vehicle._dock_tau_1 is not None)
            )
            and vehicle._engaged
            and vehicle._last_control_t is not None
        )

    def run(self, limit_usec: int, max_steps: int, gnss: bool = True) -> tuple[int, int]:
        """At most ``max_steps`` quiet steps while the simulated time before a step is below
        ``limit_usec`` [us]; (steps made in full, BEFORE_STEP or AFTER_PLANT), everything
        they changed written back (:attr:`truth_rows` and :attr:`impacts` theirs). ``gnss``:
        the plant's GNSS/INS readings reach the node (no SIM_GPS_DISABLE). After AFTER_PLANT
        the plant has made the kernel part of the step after them: :meth:`finish_plant_step`
        makes the rest, and the node is given its sensors."""
        self.truth_rows: list = []
        self.impacts: list = []
        if not self._ready():
            return 0, BEFORE_STEP
        sim, node = self.sim, self.node
        vehicle = node.vehicle
        nav = vehicle.nav
        model = nav._models.get(sim._h_usec)
        if model is None:
            return 0, BEFORE_STEP
        s = self._s
        s[S_K] = sim._k
        s[S_K0] = sim._k0
        s[S_IN_CONTACT] = 1.0 if sim._in_contact else 0.0
        s[S_STOP_USEC] = node.schedule.next_due_usec
        s[S_LIMIT_USEC] = limit_usec
        s[S_MAX_STEPS] = max_steps
        s[S_AVOID_NEXT_S] = vehicle._avoid_next_s
        s[S_CURRENT_NEXT_S] = vehicle._current_next_s
        s[S_NAV_T] = nav._t
        s[S_T_IMU] = nav._t_imu
        s[S_T_ATT] = nav._t_att
        s[S_HAVE_ATTITUDE] = 1.0 if nav._have_attitude else 0.0
        s[S_INS_STALE_S] = nav._ins_stale_s
        s[S_IMU_DT_MAX_S] = nav._imu_dt_max_s
        s[S_MIN_SPEED] = nav._min_speed
        s[S_TRUST_CHECKED] = 1.0 if vehicle._ekf_action_hold else 0.0
        s[S_POS_SIGMA_MAX] = nav.params.pos_sigma_max_m
        s[S_LAST_CONTROL_T] = vehicle._last_control_t
        s[S_C_LEFT], s[S_C_RIGHT] = node._commands
        s[S_BERTH_NEAR_M] = 0.0
        berth = vehicle.docking_radius_ne
        if berth is not None:
            # the berth leg's handover to the docking manoeuvre is Python's
            # (Vehicle._docking_due): the steps stop a metre before its radius
            s[S_BERTH_N], s[S_BERTH_E], radius = berth
            s[S_BERTH_NEAR_M] = radius + BERTH_SLACK_M
        follow_in = vehicle._follow_in
        follow_in[I_U_CRUISE] = vehicle.cruise_speed_mps
        docking = vehicle._docking
        s[S_DOCKING] = 0.0 if docking is None else 1.0
        obstacles = vehicle.avoidance.map
        see = docking is not None and not obstacles.empty
        s[S_SEE] = 1.0 if see else 0.0
        if docking is None:
            los_b, legs = vehicle._los.kernel_arrays
            dock_buf, dock_events, dock_circles = self._no_dock
            rows, seen_s = self._no_circles
        else:
            los_b, legs = self._no_los
            dock_buf, dock_events, dock_circles = docking.kernel_arrays
            rows, seen_s, n_fence = obstacles.circle_rows()
            s[S_N_FENCE] = n_fence
            s[S_MARGIN_M] = vehicle._dock_margin_m
            s[S_TAU_1] = vehicle._dock_tau_1
            s[S_D_U] = vehicle.config.surge.d_u
            s[S_HEADING_MODE] = 1.0 if vehicle._dock_heading_mode else 0.0
            s[S_CRUISE] = vehicle.cruise_speed_mps
            s[S_INV_N_MAX] = vehicle._inv_n_max
            s[S_INV_N_MIN_ABS] = vehicle._inv_n_min_abs
        origin = vehicle.origin
        s[S_GNSS_OK] = 0.0
        if gnss and origin is not None and nav._have_attitude:
            stamps = node._plant_stamps
            s[S_GNSS_OK] = 1.0
            s[S_T_GNSS] = nav._t_gnss
            s[S_GNSS_LATENCY_S] = nav.params.gnss_max_latency_s
            s[S_LAT0], s[S_LON0], s[S_H0] = origin.lat_rad, origin.lon_rad, origin.alt_m
            s[S_M_PER_RAD_LAT], s[S_M_PER_RAD_LON] = metres_per_radian(
                origin.lat_rad, origin.lon_rad, origin.alt_m
            )
            s[S_ATT_VAR] = nav.params.ins_roll_pitch_sigma_rad**2
            s[S_GPS_STAMP] = stamps.get("HIL_GPS", -1)
            s[S_ATT_STAMP] = stamps.get("ATTITUDE", -1)
        s[S_CAMERA_OK] = 1.0 if sim._camera is not None else 0.0
        j_first = sim._k + 1 - sim._k0
        made, how = quiet_steps(
            s, sim._work, sim._consts, sim._noise, sim._block,
            self._no_quay if sim._quay is None else sim._quay,
            nav._buf, nav._work, model, los_b, legs, vehicle.loop.buffer, follow_in,
            vehicle._follow_out, self._impacts, dock_buf, dock_events, dock_circles, rows,
            seen_s, nav._H_full, nav._R_full, self._camera_view,
        )  # fmt: skip
        if made:
            self._write_back(made, j_first)
            if s[S_CAMERA_SKIPPED]:
                sim._camera.skip_frames(int(s[S_CAMERA_SKIPPED]))
            if s[S_N_GNSS]:
                self._gnss_written_back(int(s[S_N_GNSS]), int(s[S_K_GNSS]))
            if docking is not None:
                out = s[S_OUT : S_OUT + 7].tolist()
                out[6] = out[6] != 0.0
                vehicle._last_output = ControlOutput(*out)
                vehicle._dock_tau_1 = out[2]
                vehicle._output_in_out = False
                if see:
                    docking.saw(obstacles.circles(vehicle.t_s))
            self.truth_rows = sim._truth_pool[j_first : j_first + made]
            self.impacts = self._impacts[:made].tolist()
        return made, how

    def _gnss_written_back(self, fixes: int, k: int) -> None:
        """The node and the filter after ``fixes`` GNSS/INS readings of quiet steps, the last
        at step ``k``."""
        s, sim, node = self._s, self.sim, self.node
        nav = node.vehicle.nav
        node._plant_stamps["HIL_GPS"] = int(s[S_GPS_STAMP])
        node._plant_stamps["ATTITUDE"] = int(s[S_ATT_STAMP])
        node._last_gps = hil_gps_fields(sim._gnss_reading(k, k - sim._k0))
        node.counters.gnss_fixes += fixes
        nav._t_gnss = s[S_T_GNSS]
        nav._t_att = s[S_T_ATT]

    def finish_plant_step(self) -> plant_sim.StepOutput:
        """The rest of the plant's step that the loop stopped after (AFTER_PLANT)."""
        k = int(self._s[S_K])
        return self.sim._step_done(k, k - self.sim._k0, int(self._s[S_CODE_AFTER]))

    def step_output(self) -> plant_sim.StepOutput:
        """What the last quiet step produced: its IMU reading and no other."""
        sim = self.sim
        return plant_sim.StepOutput(
            sim.time_usec, sim._imu_pool[sim._k - sim._k0], None, None, None
        )

    def _write_back(self, made: int, j_first: int) -> None:
        """The node, the vehicle, the filter and the plant as ``made`` quiet steps left them,
        the first in row ``j_first`` of the plant's block."""
        s, sim, node = self._s, self.sim, self.node
        vehicle = node.vehicle
        nav = vehicle.nav
        k = sim._k + made
        j = j_first + made - 1
        sim._kernel_steps_done(k, j, int(s[S_CODE]))
        sim.impact_mps = float(self._impacts[made - 1])
        sim._in_contact = s[S_IN_CONTACT] != 0.0
        t_usec = k * sim._h_usec
        t = t_usec * 1e-6
        imu = np.array(s[S_IMU : S_IMU + 6])
        nav._t_imu = nav._t = t
        nav._last_imu = ImuSample(t, imu[0:3], imu[3:6])
        nav._estimate = None
        nav._d_list = None
        vehicle.t_s = t
        vehicle._last_control_t = t
        if vehicle._docking is None:
            vehicle._output_in_out = vehicle._los_in_out = True
            vehicle._last_output = None
        vehicle.commands = (float(s[S_V_LEFT]), float(s[S_V_RIGHT]))
        node.time_usec = t_usec
        node._plant_stepped = True
        node._commands = (float(s[S_C_LEFT]), float(s[S_C_RIGHT]))
        node._answer = None
        node._answered_usec = t_usec
