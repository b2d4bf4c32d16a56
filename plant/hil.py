"""MAVLink HIL messages from and to plant readings (pure conversion, no sockets).

The plant talks to the autopilot as PX4's simulators do (docs/mavlink_interop.md):

- HIL_SENSOR for every IMU sample (accelerometer, gyro, magnetometer, barometer fields);
- HIL_GPS at the GNSS rate: position, velocity, course and the dual-antenna heading (``yaw``);
- ATTITUDE at the GNSS rate, right after HIL_GPS with the same time: roll, pitch and heading
  of the Ellipse-D INS (thesis Table 4.1: roll/pitch 0.1 deg) with the IMU angular rates.
  HIL_GPS has no roll/pitch fields and HIL_STATE_QUATERNION is by convention the simulator's
  *truth*; ATTITUDE is the message MAVLink uses for an attitude estimate, which is what a
  GNSS/INS outputs. ``time_boot_ms`` is the simulated time (time_usec // 1000).
- LANDING_TARGET for every dock camera frame (:mod:`plant.dock_camera`), in its positional
  form: frame MAV_FRAME_BODY_FRD, x/y/z of the berth point relative to the boat [m],
  q = the berth's orientation relative to the body (a rotation about z by the relative
  heading), distance, position_valid = 1, type LANDING_TARGET_TYPE_VISION_FIDUCIAL;
- OBSTACLE_DISTANCE at the radar rate, last: the radar scan (:mod:`plant.radar`);
- the answer, HIL_ACTUATOR_CONTROLS: controls[0] = left, controls[1] = right propeller,
  normalized to [-1, 1] (1 = n_max, -1 = n_min, see :mod:`plant.thrusters`), flags with
  HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP when the autopilot runs in lockstep.

Field units follow the MAVLink common dialect. Resolution of the wire format, compared with
Table 4.1: lat/lon 1e-7 deg (1.1 cm north, 0.5 cm east at 63 deg N; rounding error sd
3 mm < 2 cm), velocity 1 cm/s (sd 0.3 cm/s < 3 cm/s), heading 0.01 deg (< 0.2 deg).
Magnetometer: the constant Earth field of :class:`plant.sensors.ImuParameters` rotated into the
body frame. Barometer: the ISA pressure at the given altitude, 15 degC; the boat is on the
water surface, so these are constants for the autopilot's sake, not a sensor model.

Each sensor message is built from its fields (``*_fields`` -> :class:`HilSensorFields`, ...:
the values in the dialect's order, floats rounded to float32 once, there), and the in-process
runs hand the node those field records instead of message objects
(:func:`sensor_records`): the node's handlers read the same attributes from either, so the
values are the wire's whichever way a step arrives.
"""

from __future__ import annotations

import collections
import functools
import math
import struct
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numba import njit
from pymavlink.dialects.v20 import common as mavlink2

from plant.dock_camera import DockCameraReading
from plant.geodesy import wrap_pi
from plant.radar import RadarScan, obstacle_distance_message
from plant.sensors import GnssReading, ImuReading

if TYPE_CHECKING:
    from plant.sim import StepOutput

HIL_SENSOR_FIELDS_UPDATED = (
    mavlink2.HIL_SENSOR_UPDATED_XACC
    | mavlink2.HIL_SENSOR_UPDATED_YACC
    | mavlink2.HIL_SENSOR_UPDATED_ZACC
    | mavlink2.HIL_SENSOR_UPDATED_XGYRO
    | mavlink2.HIL_SENSOR_UPDATED_YGYRO
    | mavlink2.HIL_SENSOR_UPDATED_ZGYRO
    | mavlink2.HIL_SENSOR_UPDATED_XMAG
    | mavlink2.HIL_SENSOR_UPDATED_YMAG
    | mavlink2.HIL_SENSOR_UPDATED_ZMAG
    | mavlink2.HIL_SENSOR_UPDATED_ABS_PRESSURE
    | mavlink2.HIL_SENSOR_UPDATED_DIFF_PRESSURE
    | mavlink2.HIL_SENSOR_UPDATED_PRESSURE_ALT
    | mavlink2.HIL_SENSOR_UPDATED_TEMPERATURE
)
"""Every HIL_SENSOR field is filled: 0x1FFF."""

LOCKSTEP_FLAG = mavlink2.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
LEFT_CHANNEL = 0
"""HIL_ACTUATOR_CONTROLS.controls index of the left (port) propeller."""
RIGHT_CHANNEL = 1
"""HIL_ACTUATOR_CONTROLS.controls index of the right (starboard) propeller."""

_FLOAT32_X9 = struct.Struct("<9f")
_FLOAT32_X3 = struct.Struct("<3f")
_FLOAT32_X6 = struct.Struct("<6f")
_ISA_P0_HPA = 1013.25
_ISA_T0_DEGC = 15.0
_UINT16_MAX = 65535
_INT16_MAX = 32767


class ActuatorControlsError(ValueError):
    """A HIL_ACTUATOR_CONTROLS message cannot be used (NaN, out of range, wrong type)."""


@dataclass(frozen=True)
class ActuatorCommand:
    """A decoded HIL_ACTUATOR_CONTROLS.

    Attributes
    ----------
    time_usec : int
        The sensor time this command answers [us].
    c_left, c_right : float
        Normalized propeller commands [-], in [-1, 1]; 1 = n_max, -1 = n_min.
    lockstep : bool
        HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP was set.
    """

    time_usec: int
    c_left: float
    c_right: float
    lockstep: bool


def isa_pressure_hPa(alt_m: float) -> float:
    """ISA (troposphere) static pressure [hPa] at altitude ``alt_m`` [m] above MSL."""
    return _ISA_P0_HPA * (1.0 - 2.25577e-5 * alt_m) ** 5.25588


@functools.lru_cache(maxsize=16)
def _barometer_fields(pressure_alt_m: float, temperature_degC: float) -> tuple[float, ...]:
    """abs_pressure [hPa], pressure_alt [m] and temperature [degC], rounded to float32: the
    same for every sample of a run (the boat is on the surface), so computed once."""
    return _FLOAT32_X3.unpack(
        _FLOAT32_X3.pack(isa_pressure_hPa(pressure_alt_m), pressure_alt_m, temperature_degC)
    )


def _field_record(message_class: type[mavlink2.MAVLink_message]) -> type[tuple]:
    """A tuple class of the fields of ``message_class``: the dialect's names in the dialect's
    order, its ``get_type()``, and ``message()`` for the message object carrying them.

    A message for the node without the message object: it reads the same attributes from
    either, so both carry exactly the same values.
    """
    kind = message_class.msgname
    name = kind.title().replace("_", "") + "Fields"
    fields = collections.namedtuple(name, message_class.fieldnames)

    def get_type(self: tuple) -> str:
        """The MAVLink message name."""
        return kind

    def message(self: tuple) -> mavlink2.MAVLink_message:
        """The message object carrying these fields."""
        return message_class(*self)

    doc = f"The fields of a {kind} in the dialect's order, floats as float32 on the wire."
    namespace = {
        "__slots__": (),
        "__doc__": doc,
        "get_type": get_type,
        "message": message,
        "message_class": message_class,  # what plant.hil_wire.encode packs it as
    }
    return type(name, (fields,), namespace)


HilSensorFields = _field_record(mavlink2.MAVLink_hil_sensor_message)
HilGpsFields = _field_record(mavlink2.MAVLink_hil_gps_message)
AttitudeFields = _field_record(mavlink2.MAVLink_attitude_message)
LandingTargetFields = _field_record(mavlink2.MAVLink_landing_target_message)


#: A plant step's sensors to the autopilot: the fields of a message, or the message itself.
SensorRecord = (
    HilSensorFields
    | HilGpsFields
    | AttitudeFields
    | LandingTargetFields
    | mavlink2.MAVLink_obstacle_distance_message
)
_FIELD_RECORDS = (HilSensorFields, HilGpsFields, AttitudeFields, LandingTargetFields)


def hil_sensor_fields(
    reading: ImuReading,
    *,
    pressure_alt_m: float = 0.0,
    temperature_degC: float = _ISA_T0_DEGC,
    sensor_id: int = 0,
) -> HilSensorFields:
    """The HIL_SENSOR fields of one IMU reading.

    Parameters
    ----------
    reading : ImuReading
        accel_b [m/s^2] (specific force, FRD), gyro_b [rad/s], mag_b [gauss].
    pressure_alt_m : float
        Altitude for the barometer fields [m] (abs_pressure is the ISA pressure there).
    temperature_degC : float
        Temperature field [degC].
    sensor_id : int
        HIL_SENSOR.id, 0 for the first IMU.
    """
    # Round to float32 here, as the wire does, so that what is handed over in memory (the
    # in-process runs) carries exactly what the autopilot would parse from UDP. tolist() hands
    # struct Python floats (same values; indexing the arrays would make numpy scalars).
    ax, ay, az, wx, wy, wz, mx, my, mz = _FLOAT32_X9.unpack(
        _FLOAT32_X9.pack(
            *reading.accel_b.tolist(), *reading.gyro_b.tolist(), *reading.mag_b.tolist()
        )
    )
    p_abs, p_alt, temp = _barometer_fields(pressure_alt_m, temperature_degC)
    return HilSensorFields(
        int(reading.time_usec), ax, ay, az, wx, wy, wz, mx, my, mz, p_abs, 0.0, p_alt, temp,
        HIL_SENSOR_FIELDS_UPDATED, sensor_id,
    )  # fmt: skip


def hil_sensor_from_imu(
    reading: ImuReading, **options: float
) -> mavlink2.MAVLink_hil_sensor_message:
    """HIL_SENSOR from one IMU reading (``options`` as for :func:`hil_sensor_fields`)."""
    return hil_sensor_fields(reading, **options).message()


def _cdeg_0_35999(angle_rad: float) -> int:
    return round(math.degrees(angle_rad) % 360.0 * 100.0) % 36000


def _clamp_int16(value_cm: float) -> int:
    # Comparisons, not min(max()): this runs three times per fix and the builtins cost more.
    c = round(value_cm)
    if c > _INT16_MAX:
        return _INT16_MAX
    return c if c >= -_INT16_MAX else -_INT16_MAX


def _deg_e7(angle_rad: float) -> int:
    """HIL_GPS' lat and lon: degrees times 1e7, rounded."""
    return round(math.degrees(angle_rad) * 1e7)


def _gps_yaw(cdeg_0_35999: int) -> int:
    """HIL_GPS' yaw of a heading in centidegrees 0..35999: north sent as 36000, since 0 means
    not available."""
    return cdeg_0_35999 if cdeg_0_35999 != 0 else 36000


#: The scalar encodings of :func:`hil_gps_fields` compiled, for a kernel that makes the same
#: fields (``autopilot.node.quiet_steps``): the same source, the same integers.
clamp_int16_jit = njit(cache=True)(_clamp_int16)
deg_e7_jit = njit(cache=True)(_deg_e7)
cdeg_0_35999_jit = njit(cache=True)(_cdeg_0_35999)
gps_yaw_jit = njit(cache=True)(_gps_yaw)


def hil_gps_fields(
    reading: GnssReading,
    *,
    fix_type: int = mavlink2.GPS_FIX_TYPE_RTK_FIXED,
    eph: int = 80,
    epv: int = 120,
    satellites_visible: int = 20,
    gps_id: int = 0,
) -> HilGpsFields:
    """The HIL_GPS fields of one GNSS/INS reading.

    Parameters
    ----------
    reading : GnssReading
        Position [rad, rad, m], velocity NED [m/s], course and heading [rad].
    fix_type : int
        GPS_FIX_TYPE; 6 = RTK fixed (the Ellipse-D's RTK mode), 3 = 3-D fix.
    eph, epv : int
        HDOP and VDOP times 100 (0.8 and 1.2: typical open-sky figures).
    satellites_visible : int
        Number of satellites.
    gps_id : int
        HIL_GPS.id, 0 for the first receiver.

    Notes
    -----
    ``cog`` is in centidegrees 0..35999; ``yaw`` (the dual-antenna heading) likewise, except
    that north is sent as 36000 because 0 means "not available".
    """
    # Python floats: round() of a numpy scalar costs ten times more (same result).
    v = reading.vel_ned.tolist()
    return HilGpsFields(
        int(reading.time_usec),  # time_usec
        fix_type,
        _deg_e7(reading.lat_rad),  # lat
        _deg_e7(reading.lon_rad),  # lon
        round(reading.alt_m * 1e3),  # alt
        eph,
        epv,
        min(_UINT16_MAX - 1, round(reading.sog_mps * 100.0)),  # vel
        _clamp_int16(v[0] * 100.0),  # vn
        _clamp_int16(v[1] * 100.0),  # ve
        _clamp_int16(v[2] * 100.0),  # vd
        _cdeg_0_35999(reading.cog_rad),  # cog
        satellites_visible,
        gps_id,  # id
        _gps_yaw(_cdeg_0_35999(reading.heading_rad)),  # yaw
    )


def hil_gps_from_gnss(reading: GnssReading, **options: int) -> mavlink2.MAVLink_hil_gps_message:
    """HIL_GPS from one GNSS/INS reading (``options`` as for :func:`hil_gps_fields`)."""
    return hil_gps_fields(reading, **options).message()


def attitude_fields(reading: GnssReading, gyro_b: np.ndarray) -> AttitudeFields:
    """The ATTITUDE fields of a GNSS/INS reading (see :func:`attitude_from_ins`)."""
    roll, pitch, yaw, p, q, r = _FLOAT32_X6.unpack(
        _FLOAT32_X6.pack(
            reading.roll_rad,
            reading.pitch_rad,
            reading.heading_rad,
            # Python floats from an array: unpacking it would make numpy scalars, slowly
            *(gyro_b.tolist() if type(gyro_b) is np.ndarray else gyro_b),
        )
    )  # float32 as on the wire (see hil_sensor_fields)
    return AttitudeFields((int(reading.time_usec) // 1000) & 0xFFFFFFFF, roll, pitch, yaw, p, q, r)


def attitude_from_ins(
    reading: GnssReading, gyro_b: np.ndarray
) -> mavlink2.MAVLink_attitude_message:
    """ATTITUDE carrying the INS roll, pitch and heading of a GNSS/INS reading.

    Parameters
    ----------
    reading : GnssReading
        roll_rad, pitch_rad, heading_rad [rad], (-pi, pi].
    gyro_b : ndarray, shape (3,)
        Body rates p, q, r [rad/s] for rollspeed/pitchspeed/yawspeed (the IMU sample of the
        same time).
    """
    return attitude_fields(reading, gyro_b).message()


def landing_target_fields(reading: DockCameraReading) -> LandingTargetFields:
    """The LANDING_TARGET fields of one dock camera frame (see
    :func:`landing_target_from_camera`)."""
    x, y, z, yaw, distance = (
        reading.x_m,
        reading.y_m,
        reading.z_m,
        reading.yaw_rad,
        reading.distance_m,
    )
    angle_x = math.atan2(y, x)
    angle_y = math.atan2(z, math.hypot(x, y))
    q = [math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)]
    f = _FLOAT32_X9.unpack(
        _FLOAT32_X9.pack(angle_x, angle_y, distance, x, y, z, *q[:1], *q[3:], 0.0)
    )
    return LandingTargetFields(
        int(reading.time_usec), 0, mavlink2.MAV_FRAME_BODY_FRD, f[0], f[1], f[2], 0.0, 0.0,
        f[3], f[4], f[5], [f[6], 0.0, 0.0, f[7]], mavlink2.LANDING_TARGET_TYPE_VISION_FIDUCIAL, 1,
    )  # fmt: skip


def landing_target_from_camera(
    reading: DockCameraReading,
) -> mavlink2.MAVLink_landing_target_message:
    """LANDING_TARGET (positional form) from one dock camera frame.

    ``angle_x`` / ``angle_y`` carry the bearing and elevation of the berth point [rad] for
    readers of the angular form; floats are rounded to float32 as on the wire.
    """
    return landing_target_fields(reading).message()


def sensor_records(
    imu: ImuReading | None,
    gnss: GnssReading | None,
    *,
    pressure_alt_m: float = 0.0,
    radar: RadarScan | None = None,
    camera: DockCameraReading | None = None,
) -> list[SensorRecord]:
    """Every message due for one plant step, in sending order, as the fields it carries
    (OBSTACLE_DISTANCE as its message object).

    HIL_SENSOR (if an IMU reading), then HIL_GPS and ATTITUDE (if a GNSS reading), then
    LANDING_TARGET (if a dock camera frame) and OBSTACLE_DISTANCE (if a radar scan). ATTITUDE
    needs body rates: it takes them from the IMU reading of the same step, or zeros when the
    GNSS sample falls between IMU samples.
    """
    out: list[SensorRecord] = []
    if imu is not None:
        out.append(hil_sensor_fields(imu, pressure_alt_m=pressure_alt_m))
    if gnss is not None:
        out.append(hil_gps_fields(gnss))
        gyro = imu.gyro_b if imu is not None else np.zeros(3)
        out.append(attitude_fields(gnss, gyro))
    if camera is not None:
        out.append(landing_target_fields(camera))
    if radar is not None:
        out.append(obstacle_distance_message(radar))
    return out


def step_records(
    out: StepOutput, *, pressure_alt_m: float = 0.0, gps_disabled: bool = False
) -> list[SensorRecord]:
    """Every message due for the plant step ``out``, in sending order, as the fields it
    carries (:func:`sensor_records`), the one way every plant hands a step's sensors on.

    Parameters
    ----------
    out : plant.sim.StepOutput
        What the step (or the reset) produced.
    pressure_alt_m : float
        Altitude of the barometer fields [m] (the scenario's origin altitude).
    gps_disabled : bool
        SIM_GPS_DISABLE: the GNSS/INS messages (HIL_GPS, ATTITUDE) are dropped, as a
        scenario outage drops them.
    """
    return sensor_records(
        out.imu,
        None if gps_disabled else out.gnss,
        pressure_alt_m=pressure_alt_m,
        radar=out.radar,
        camera=out.camera,
    )


def sensor_messages(
    imu: ImuReading | None,
    gnss: GnssReading | None,
    *,
    pressure_alt_m: float = 0.0,
    radar: RadarScan | None = None,
    camera: DockCameraReading | None = None,
) -> list[mavlink2.MAVLink_message]:
    """Every message due for one plant step, in sending order (:func:`sensor_records` as
    message objects)."""
    return [
        r.message() if isinstance(r, _FIELD_RECORDS) else r
        for r in sensor_records(
            imu, gnss, pressure_alt_m=pressure_alt_m, radar=radar, camera=camera
        )
    ]


def actuator_controls_message(
    time_usec: int, c_left: float, c_right: float, *, lockstep: bool = True, mode: int = 0
) -> mavlink2.MAVLink_hil_actuator_controls_message:
    """HIL_ACTUATOR_CONTROLS answering the sensors of ``time_usec`` (the autopilot's side).

    Parameters
    ----------
    time_usec : int
        time_usec of the HIL_SENSOR being answered [us].
    c_left, c_right : float
        Normalized propeller commands in [-1, 1].
    lockstep : bool
        Set HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP.
    mode : int
        MAV_MODE_FLAG bits (arming state).
    """
    for name, c in (("c_left", c_left), ("c_right", c_right)):
        if not (math.isfinite(c) and -1.0 <= c <= 1.0):
            raise ActuatorControlsError(f"{name}: expected a number in [-1, 1], got {c!r}")
    controls = [0.0] * 16
    controls[LEFT_CHANNEL] = float(c_left)
    controls[RIGHT_CHANNEL] = float(c_right)
    return mavlink2.MAVLink_hil_actuator_controls_message(
        time_usec=int(time_usec),
        controls=controls,
        mode=mode,
        flags=LOCKSTEP_FLAG if lockstep else 0,
    )


def decode_actuator_controls(msg: mavlink2.MAVLink_message) -> ActuatorCommand:
    """Left/right propeller commands from a HIL_ACTUATOR_CONTROLS message.

    Raises
    ------
    ActuatorControlsError
        Not a HIL_ACTUATOR_CONTROLS, or a NaN/inf or out-of-range [-1, 1] left/right command.
    """
    if msg.get_type() != "HIL_ACTUATOR_CONTROLS":
        raise ActuatorControlsError(
            f"expected a HIL_ACTUATOR_CONTROLS message, got {msg.get_type()}"
        )
    c_left = float(msg.controls[LEFT_CHANNEL])
    c_right = float(msg.controls[RIGHT_CHANNEL])
    for name, c in (("controls[0] (left)", c_left), ("controls[1] (right)", c_right)):
        if not (math.isfinite(c) and -1.0 <= c <= 1.0):
            raise ActuatorControlsError(f"{name}: expected a number in [-1, 1], got {c!r}")
    return ActuatorCommand(
        time_usec=int(msg.time_usec),
        c_left=c_left,
        c_right=c_right,
        lockstep=bool(int(msg.flags) & LOCKSTEP_FLAG),
    )


def imu_from_hil_sensor(msg: mavlink2.MAVLink_message) -> ImuReading:
    """ImuReading from a HIL_SENSOR (the autopilot's side; float32 resolution)."""
    if msg.get_type() != "HIL_SENSOR":
        raise ValueError(f"expected a HIL_SENSOR message, got {msg.get_type()}")
    return ImuReading(
        int(msg.time_usec),
        np.array([msg.xacc, msg.yacc, msg.zacc], dtype=np.float64),
        np.array([msg.xgyro, msg.ygyro, msg.zgyro], dtype=np.float64),
        np.array([msg.xmag, msg.ymag, msg.zmag], dtype=np.float64),
    )


def gnss_from_hil_gps(
    gps: mavlink2.MAVLink_message, attitude: mavlink2.MAVLink_message
) -> GnssReading:
    """GnssReading from a HIL_GPS and the ATTITUDE of the same time (the autopilot's side).

    Raises ValueError for other message types, a HIL_GPS without heading (yaw 0) or an
    ATTITUDE whose time_boot_ms is not the HIL_GPS time_usec // 1000.
    """
    if gps.get_type() != "HIL_GPS" or attitude.get_type() != "ATTITUDE":
        raise ValueError(
            f"expected HIL_GPS and ATTITUDE, got {gps.get_type()} and {attitude.get_type()}"
        )
    if gps.yaw == 0:
        raise ValueError("HIL_GPS.yaw: expected a heading 1..36000 cdeg, got 0 (not available)")
    if attitude.time_boot_ms != (int(gps.time_usec) // 1000) & 0xFFFFFFFF:
        raise ValueError(
            f"ATTITUDE.time_boot_ms: expected {int(gps.time_usec) // 1000} (HIL_GPS time), "
            f"got {attitude.time_boot_ms}"
        )
    vel = np.array([gps.vn, gps.ve, gps.vd], dtype=np.float64) / 100.0
    return GnssReading(
        int(gps.time_usec),
        math.radians(gps.lat * 1e-7),
        math.radians(gps.lon * 1e-7),
        gps.alt / 1000.0,
        vel,
        gps.vel / 100.0,
        wrap_pi(math.radians(gps.cog / 100.0)),
        wrap_pi(math.radians(gps.yaw / 100.0)),
        float(attitude.roll),
        float(attitude.pitch),
    )
