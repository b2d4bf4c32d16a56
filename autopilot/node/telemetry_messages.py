"""What each telemetry message says: pure functions of the vehicle's state and the node's.

One function per message (``heartbeat``, ``global_position_int``, ...), each ``f(vehicle,
node_state) -> message`` (or a list of them), with no clock, socket or counter of its own;
:func:`build` is the one entry the node uses, for streams (``autopilot.node.telemetry`` says
when) and for REQUEST_MESSAGE alike. Units on the wire are MAVLink's (centidegrees,
degE7, mm, cm/s); the vehicle's are SI and radians (``autopilot.vehicle.vehicle``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import NamedTuple

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink

from autopilot.angles import ssa
from autopilot.node.protocol_version import (
    MAVLINK_MSG_ID_PROTOCOL_VERSION,
    protocol_version_message,
)
from autopilot.vehicle.modes import Mode
from autopilot.vehicle.vehicle import Replanned, Vehicle

FLIGHT_SW_VERSION = (0 << 24) | (1 << 16) | (0 << 8) | 255  # 0.1.0 official
CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)
#: Sensor bits reported in SYS_STATUS (present, enabled and healthy when working).
SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_GPS
    | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mavlink.MAV_SYS_STATUS_GEOFENCE
    | mavlink.MAV_SYS_STATUS_AHRS
)
_NAV_SENSORS = mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_AHRS
#: Pre-arm checks (MAVSDK's is_armable): present and enabled always, healthy when they pass.
_PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK
#: Streams that need a navigation solution.
_NEEDS_POSITION = frozenset(
    {
        mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
        mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
        mavlink.MAVLINK_MSG_ID_ATTITUDE,
        mavlink.MAVLINK_MSG_ID_VFR_HUD,
        mavlink.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT,
        mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT,
    }
)
_UINT16_MAX = 65535
_INT16_MAX = 32767


class NodeState(NamedTuple):
    """What telemetry says besides the vehicle's state: the node's side.

    Attributes
    ----------
    time_usec : int
        Simulated time of the latest plant step [us]; -1 before the first.
    system_id : int
        SYSID_THISMAV.
    last_gps : MAVLink_hil_gps_message or None
        The latest HIL_GPS fix taken (GPS_RAW_INT repeats it); None before the first.
    signing_refused : int
        Messages refused by MAVLink 2 signing so far (SYS_STATUS.errors_count1).
    """

    time_usec: int
    system_id: int
    last_gps: mavlink.MAVLink_message | None
    signing_refused: int

    @property
    def time_boot_ms(self) -> int:
        """Simulated time [ms] (uint32 wrap)."""
        return (max(self.time_usec, 0) // 1000) & 0xFFFFFFFF


Builder = Callable[[Vehicle, NodeState], "mavlink.MAVLink_message | list[mavlink.MAVLink_message]"]


def _cdeg(angle_rad: float) -> int:
    """Heading in centidegrees 0..35999."""
    return round(math.degrees(angle_rad) * 100.0) % 36000


def _deg_int(angle_rad: float) -> int:
    return round(math.degrees(angle_rad)) % 360


def heartbeat(v: Vehicle, s: NodeState) -> mavlink.MAVLink_heartbeat_message:
    """HEARTBEAT: boat, ArduPilot numbering (see autopilot.vehicle.modes)."""
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if v.armed:
        base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    if v.mode is Mode.MANUAL:
        base |= mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    elif v.mode in (Mode.AUTO, Mode.RTL, Mode.DOCK, Mode.LOITER):
        base |= mavlink.MAV_MODE_FLAG_AUTO_ENABLED | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
    elif v.mode is Mode.GUIDED:
        base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
    base |= mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED if v.mode is not Mode.MANUAL else 0
    if not v.nav.initialized:
        status = mavlink.MAV_STATE_BOOT
    elif v.in_failsafe:
        status = mavlink.MAV_STATE_CRITICAL
    else:
        status = mavlink.MAV_STATE_ACTIVE if v.armed else mavlink.MAV_STATE_STANDBY
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_SURFACE_BOAT,
        mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
        base,
        int(v.mode),
        status,
        3,
    )


def sys_status(v: Vehicle, s: NodeState) -> mavlink.MAVLink_sys_status_message:
    """SYS_STATUS: sensors present and enabled, navigation and pre-arm health."""
    health = SENSORS if v.nav.initialized and v.nav.trustworthy else SENSORS & ~_NAV_SENSORS
    if v.nav_ready or v.armed:
        health |= _PREARM
    # errors_count1: messages refused by MAVLink 2 signing (unsigned, wrong key, replay).
    refused = min(s.signing_refused, _UINT16_MAX)
    return mavlink.MAVLink_sys_status_message(
        SENSORS | _PREARM, SENSORS | _PREARM, health, 0, _UINT16_MAX, -1, -1, 0, 0, refused,
        0, 0, 0,
    )  # fmt: skip


def system_time(v: Vehicle, s: NodeState) -> mavlink.MAVLink_system_time_message:
    """SYSTEM_TIME: simulated time since boot (no Unix time)."""
    return mavlink.MAVLink_system_time_message(0, s.time_boot_ms)


def mission_current(v: Vehicle, s: NodeState) -> mavlink.MAVLink_mission_current_message:
    """MISSION_CURRENT: current item, item count, MISSION_STATE, AUTO or not."""
    return mavlink.MAVLink_mission_current_message(
        v.mission_seq, v.plan.count, int(v.mission_state), 1 if v.mode is Mode.AUTO else 0
    )


def extended_sys_state(v: Vehicle, s: NodeState) -> mavlink.MAVLink_extended_sys_state_message:
    """EXTENDED_SYS_STATE: a boat is neither VTOL nor landed."""
    return mavlink.MAVLink_extended_sys_state_message(
        mavlink.MAV_VTOL_STATE_UNDEFINED, mavlink.MAV_LANDED_STATE_UNDEFINED
    )


def battery_status(v: Vehicle, s: NodeState) -> mavlink.MAVLink_battery_status_message:
    """BATTERY_STATUS with every field unknown."""
    # No battery model: every field says "unknown", as the spec defines it.
    return mavlink.MAVLink_battery_status_message(
        0, 0, 0, _INT16_MAX, [_UINT16_MAX] * 10, -1, -1, -1, -1, 0, 0, [0, 0, 0, 0], 0, 0
    )


def autopilot_version(v: Vehicle, s: NodeState) -> mavlink.MAVLink_autopilot_version_message:
    """AUTOPILOT_VERSION: capabilities, version, a uid from the system id."""
    return mavlink.MAVLink_autopilot_version_message(
        CAPABILITIES,
        FLIGHT_SW_VERSION,
        0,
        0,
        0,
        [0] * 8,
        [0] * 8,
        [0] * 8,
        0,
        0,
        0x4F54544552000000 + s.system_id,
        [0] * 18,
    )


def servo_output_raw(v: Vehicle, s: NodeState) -> mavlink.MAVLink_servo_output_raw_message:
    """SERVO_OUTPUT_RAW: the two propeller commands as 1000..2000 us pulses."""
    c1, c2 = v.commands
    return mavlink.MAVLink_servo_output_raw_message(
        max(s.time_usec, 0) & 0xFFFFFFFF,
        0,
        round(1500 + 500 * c1),
        round(1500 + 500 * c2),
        0,
        0,
        0,
        0,
        0,
        0,
    )


def gps_raw_int(v: Vehicle, s: NodeState) -> mavlink.MAVLink_gps_raw_int_message:
    """GPS_RAW_INT: the latest HIL_GPS fix, with fixed accuracy figures."""
    g = s.last_gps
    return mavlink.MAVLink_gps_raw_int_message(
        g.time_usec,
        g.fix_type,
        g.lat,
        g.lon,
        g.alt,
        g.eph,
        g.epv,
        g.vel,
        g.cog,
        g.satellites_visible,
        g.alt,
        20,
        40,
        3,
        20,
        g.yaw,
    )


def global_position_int(v: Vehicle, s: NodeState) -> mavlink.MAVLink_global_position_int_message:
    """GLOBAL_POSITION_INT: estimated position, velocity [cm/s], heading [cdeg]."""
    nav = v.nav
    lat, lon, alt = v.position_geodetic()
    home_alt = v.home[2] if v.home else alt
    return mavlink.MAVLink_global_position_int_message(
        s.time_boot_ms,
        round(lat * 1e7),
        round(lon * 1e7),
        round(alt * 1000),
        round((alt - home_alt) * 1000),
        round(nav.vel_n * 100),
        round(nav.vel_e * 100),
        0,
        _cdeg(nav.psi_rad),
    )


def local_position_ned(v: Vehicle, s: NodeState) -> mavlink.MAVLink_local_position_ned_message:
    """LOCAL_POSITION_NED: estimated position [m] and velocity [m/s] about the origin."""
    nav = v.nav
    return mavlink.MAVLink_local_position_ned_message(
        s.time_boot_ms, nav.north_m, nav.east_m, 0.0, nav.vel_n, nav.vel_e, 0.0
    )


def attitude(v: Vehicle, s: NodeState) -> mavlink.MAVLink_attitude_message:
    """ATTITUDE: estimated roll, pitch, heading [rad] and yaw rate [rad/s]."""
    est = v.nav.estimate()
    return mavlink.MAVLink_attitude_message(
        s.time_boot_ms, est.roll_rad, est.pitch_rad, est.psi_rad, 0.0, 0.0, est.r_radps
    )


def vfr_hud(v: Vehicle, s: NodeState) -> mavlink.MAVLink_vfr_hud_message:
    """VFR_HUD: speed through the water and over ground [m/s], heading [deg], throttle [%]."""
    # VFR_HUD.throttle is uint16 percent: reversing propellers read as 0.
    throttle = min(100, max(0, round(50.0 * (v.commands[0] + v.commands[1]))))
    return mavlink.MAVLink_vfr_hud_message(
        max(v.nav.u_mps, 0.0), v.nav.sog_mps, _deg_int(v.nav.psi_rad), throttle, 0.0, 0.0
    )


def nav_controller_output(
    v: Vehicle, s: NodeState
) -> mavlink.MAVLink_nav_controller_output_message:
    """NAV_CONTROLLER_OUTPUT: desired course, bearing and distance to the target, speed and
    cross-track errors."""
    los, out = v.last_los, v.last_output
    if los is None or out is None:
        return mavlink.MAVLink_nav_controller_output_message(
            0.0, 0.0, _deg_int(v.nav.chi_rad) if v.nav.initialized else 0, 0, 0, 0.0, 0.0, 0.0
        )
    bearing = 0
    target = v.target_ne
    if target is not None:
        n, e = target
        bearing = _deg_int(math.atan2(e - v.nav.east_m, n - v.nav.north_m))
    return mavlink.MAVLink_nav_controller_output_message(
        0.0,
        0.0,
        round(math.degrees(ssa(out.chi_d))),
        bearing,
        min(int(los.distance_to_waypoint_m), _UINT16_MAX),
        0.0,
        out.u_d - v.nav.u_mps,
        los.e,
    )


def named_values(v: Vehicle, s: NodeState) -> list[mavlink.MAVLink_message]:
    """NAMED_VALUE_FLOAT u, chi (u_d, chi_d while the chain runs; RPLN_MS with avoidance)."""
    t = s.time_boot_ms
    values = [("u", v.nav.u_mps), ("chi", v.nav.chi_rad)]
    if v.last_output is not None:
        values += [("u_d", v.last_output.u_d), ("chi_d", v.last_output.chi_d)]
    if v.avoidance.active:
        values.append(("RPLN_MS", v.replan_ms_max))
    return [mavlink.MAVLink_named_value_float_message(t, name.encode(), x) for name, x in values]


def avoidance_values(v: Vehicle, s: NodeState) -> list[mavlink.MAVLink_message]:
    """NAMED_VALUE_INT AVOID (0 following, 1 avoiding) and REPLANS, once avoidance knows
    something (fence or radar)."""
    a = v.avoidance
    if not a.active:
        return []
    t = s.time_boot_ms
    return [
        mavlink.MAVLink_named_value_int_message(t, b"AVOID", int(a.avoiding)),
        mavlink.MAVLink_named_value_int_message(t, b"REPLANS", a.replans),
    ]


def obstacles(v: Vehicle, s: NodeState) -> list[mavlink.MAVLink_message]:
    """DEBUG_FLOAT_ARRAY "OBST" per estimated obstacle: [north_m, east_m, radius_m,
    confidence, v_north_mps, v_east_mps], array_id = obstacle index."""
    if not v.avoidance.active:
        return []
    t = max(s.time_usec, 0)
    circles = v.avoidance.map.circles(t * 1e-6)
    return [
        mavlink.MAVLink_debug_float_array_message(
            t, b"OBST", k, [float(x) for x in row] + [0.0] * 52
        )
        for k, row in enumerate(circles[:_UINT16_MAX])
    ]


def route(event: Replanned, s: NodeState) -> mavlink.MAVLink_debug_float_array_message:
    """DEBUG_FLOAT_ARRAY "ROUTE": [n0, e0, n1, e1, ...] of up to 29 points, NaN after."""
    data = [float(x) for p in event.points_ne[:29] for x in p]
    data += [math.nan] * (58 - len(data))
    return mavlink.MAVLink_debug_float_array_message(
        max(s.time_usec, 0), b"ROUTE", event.number & 0xFFFF, data
    )


def home_position(v: Vehicle, s: NodeState) -> mavlink.MAVLink_home_position_message:
    """HOME_POSITION: home in degE7 and mm, and in local NED [m]."""
    lat, lon, alt = v.home
    n, e = v.home_ne()
    return mavlink.MAVLink_home_position_message(
        round(lat * 1e7),
        round(lon * 1e7),
        round(alt * 1000),
        n,
        e,
        0.0,
        [1.0, 0.0, 0.0, 0.0],
        0.0,
        0.0,
        0.0,
        max(s.time_usec, 0),
    )


def protocol_version(v: Vehicle, s: NodeState) -> mavlink.MAVLink_message:
    """PROTOCOL_VERSION (MAVLink 2, this dialect)."""
    return protocol_version_message()


#: The builder of each message a stream or REQUEST_MESSAGE can ask for.
BUILDERS: dict[int, Builder] = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: heartbeat,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: system_time,
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: mission_current,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: battery_status,
    mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION: autopilot_version,
    MAVLINK_MSG_ID_PROTOCOL_VERSION: protocol_version,
    mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: servo_output_raw,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: gps_raw_int,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_ned,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: attitude,
    mavlink.MAVLINK_MSG_ID_VFR_HUD: vfr_hud,
    mavlink.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: nav_controller_output,
    mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: named_values,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: home_position,
    mavlink.MAVLINK_MSG_ID_NAMED_VALUE_INT: avoidance_values,
    mavlink.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY: obstacles,
}


def build(msg_id: int, v: Vehicle, s: NodeState) -> list[mavlink.MAVLink_message]:
    """The messages of one stream (or REQUEST_MESSAGE) for the current state; [] if the
    message is not one the vehicle sends or the state has nothing to say yet (no position
    before the first fix, no GPS_RAW_INT before a fix, no HOME_POSITION before home)."""
    builder = BUILDERS.get(msg_id)
    if builder is None:
        return []
    if msg_id in _NEEDS_POSITION and not v.nav.initialized:
        return []
    if msg_id == mavlink.MAVLINK_MSG_ID_GPS_RAW_INT and s.last_gps is None:
        return []
    if msg_id == mavlink.MAVLINK_MSG_ID_HOME_POSITION and (v.home is None or v.origin is None):
        return []
    result = builder(v, s)
    return result if isinstance(result, list) else [result]
