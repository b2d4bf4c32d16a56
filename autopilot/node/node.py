"""The autopilot's MAVLink node as a pure core: messages in, messages out.

Two sides, as in PX4's SITL (``docs/mavlink_interop.md``):

- the plant (HIL): HIL_GPS and ATTITUDE feed the navigation filter, every HIL_SENSOR is one
  control step answered by one HIL_ACTUATOR_CONTROLS with the same ``time_usec``. The node's
  clock is that ``time_usec``; telemetry streams are due in simulated time.
- the ground stations: heartbeat, commands (COMMAND_LONG/COMMAND_INT, each ACKed), the
  mission protocol (``autopilot.vehicle.mission_transfer``), the parameter protocol
  (``autopilot.vehicle.parameter_protocol``), MANUAL_CONTROL, SET_POSITION_TARGET_GLOBAL_INT,
  SET_MODE.
  Protocol timers run on a *link* clock given by the caller (the shell's monotonic clock, or
  a virtual clock in the in-process Monte-Carlo).

Lockstep pause: while the vehicle is disarmed and its navigation is ready, the answer to the
plant's step is withheld (``release_actuator`` hands it out once armed), so simulated time
stands still while a ground station uploads and arms: every run of a seed is identical. A
plant on the wall clock (``otter-plant --speed X``, ``--sim --speed X``, or any simulator that
does not wait) shows itself by sending the next step while the answer to the last one was
withheld, which a lockstep plant never does: from then on every step is answered, so that the
boat is controlled and its telemetry flows while the plant's time runs on.

The same node runs in the ``otter-autopilot`` process (UDP) and in the in-process runs
(``--sim`` and the Monte-Carlo), so both paths execute identical code. In process the plant's
sensors arrive as the fields of their messages (``plant.hil.sensor_records``, float32 as on
the wire) and the answer is the two commands (:meth:`AutopilotNode.handle_plant_step`,
:meth:`AutopilotNode.release_commands`); the handlers read the same attributes from a field
record as from a message, so every check, counter and the lockstep pause are the same code.
"""

from __future__ import annotations

import math
import os
import struct
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink

from autopilot.navigation.measurements import AttitudeSample, ImuSample, MeasurementError
from autopilot.node import telemetry_messages
from autopilot.node.protocol_version import (
    MAVLINK_MSG_ID_PROTOCOL_VERSION,
)
from autopilot.node.telemetry import MessageIntervalError, TelemetrySchedule
from autopilot.node.telemetry_messages import NodeState
from autopilot.vehicle.configuration import VesselModel, default_parameter_table
from autopilot.vehicle.mission_items import MissionPlan
from autopilot.vehicle.mission_transfer import MissionTransfer
from autopilot.vehicle.modes import Mode, UnknownModeError, mode_from_number
from autopilot.vehicle.parameter_protocol import (
    Outgoing,
    ParameterChanged,
    ParameterProtocol,
    ParameterRefused,
    ParameterUnknown,
)
from autopilot.vehicle.parameters import ParameterTable
from autopilot.vehicle.state_store import (
    Persist,
    SaveHome,
    SaveParameters,
    SavePlan,
    StoredState,
)
from autopilot.vehicle.vehicle import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    MAV_RESULT_UNSUPPORTED,
    SEVERITY_INFO,
    SEVERITY_WARNING,
    CommandResult,
    ItemReached,
    MissionCurrentChanged,
    Replanned,
    StatusText,
    TimeMark,
    Vehicle,
)
from plant.hil import (
    AttitudeFields,
    HilGpsFields,
    HilSensorFields,
    LandingTargetFields,
    SensorRecord,
)

COMPONENT_ID = mavlink.MAV_COMP_ID_AUTOPILOT1
_FLOAT32 = struct.Struct("<ff")
#: The most silence of the plant one check of FS_PLANT_TIMEOUT counts, as a fraction of that
#: timeout: a longer gap between two checks is the autopilot's own stall (a loaded machine, a
#: paused VM), in which the plant may have been held up as long as we were and its keep-alive
#: may be waiting to be sent; a lost plant is reported after several checks of our own.
PLANT_SILENCE_PER_CHECK = 0.25
#: A radar scan that saw nothing (every sector beyond max_distance or not covered).
_NOTHING_SEEN = np.zeros(0)
#: HIL_GPS fixes beyond this latitude [deg] are refused (and those far from the origin,
#: ``autopilot.vehicle.vehicle.GNSS_RANGE_M``).
GNSS_LAT_LIMIT_DEG = 89.0
_UINT16_MAX = 65535
_INT16_MAX = 32767
#: Legacy request commands and the message each asks for (others: REQUEST_MESSAGE param1).
_REQUEST_COMMAND_MESSAGES = {
    mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
    mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION: MAVLINK_MSG_ID_PROTOCOL_VERSION,
    mavlink.MAV_CMD_GET_HOME_POSITION: mavlink.MAVLINK_MSG_ID_HOME_POSITION,
}
#: Commands whose param1/param2 are whole numbers (ids, indices, intervals, actions).
_INTEGER_PARAM_COMMANDS = frozenset(
    {
        mavlink.MAV_CMD_DO_SET_MODE,
        mavlink.MAV_CMD_MISSION_START,
        mavlink.MAV_CMD_DO_SET_MISSION_CURRENT,
        mavlink.MAV_CMD_REQUEST_MESSAGE,
        mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
        mavlink.MAV_CMD_GET_MESSAGE_INTERVAL,
        mavlink.MAV_CMD_PREFLIGHT_STORAGE,
    }
)
_FTP_NAK = 129
_FTP_ERR_FILE_NOT_FOUND = 10
_FTP_ERR_UNKNOWN_COMMAND = 7
_FTP_OPEN_OPCODES = {4, 6, 7, 11}  # OpenFileRO, CreateFile, OpenFileWO, ... (mavlink FTP)


def heading_of_gps_yaw(yaw_cdeg: int) -> float:
    """The heading [rad] of HIL_GPS' yaw [cdeg], 1..36000 (36000 = north; 0, not available,
    is the caller's)."""
    return math.radians((yaw_cdeg % 36000) / 100.0)


#: :func:`heading_of_gps_yaw` compiled, for a kernel that takes fixes as the node does.
heading_of_gps_yaw_jit = njit(cache=True)(heading_of_gps_yaw)


def _float32_pair(a: float, b: float) -> tuple[float, float]:
    """Round two values to float32, what the wire carries (in-process == UDP, bit for bit)."""
    return _FLOAT32.unpack(_FLOAT32.pack(a, b))


class CommandArgs(NamedTuple):
    """The arguments of a COMMAND_LONG or COMMAND_INT, in one form.

    Attributes
    ----------
    command : int
        MAV_CMD.
    p : tuple of 4 float
        param1..param4.
    x_deg, y_deg : float
        Latitude and longitude [deg] (COMMAND_INT's x, y in degE7; COMMAND_LONG's param5, 6).
    z : float
        Altitude [m] (param7 or z).
    """

    command: int
    p: tuple[float, float, float, float]
    x_deg: float
    y_deg: float
    z: float

    @classmethod
    def of(cls, msg: mavlink.MAVLink_message) -> CommandArgs:
        """The arguments of ``msg`` (COMMAND_LONG or COMMAND_INT)."""
        p = (msg.param1, msg.param2, msg.param3, msg.param4)
        if msg.get_type() == "COMMAND_INT":
            return cls(msg.command, p, msg.x * 1e-7, msg.y * 1e-7, msg.z)
        return cls(msg.command, p, msg.param5, msg.param6, msg.param7)


#: A command handler's answer: its result and the messages it asked for.
CommandReply = tuple[CommandResult, list[mavlink.MAVLink_message]]


#: The time field of each plant message besides HIL_SENSOR. A message no later than the last
#: one of its kind handled is a copy: a plant that resends a step whose answer it missed
#: resends all its messages, and a radar scan or a camera fix handled twice is a different
#: flight from the one where the answer arrived.
_PLANT_TIME_FIELDS = {
    "HIL_GPS": "time_usec",
    "ATTITUDE": "time_boot_ms",
    "OBSTACLE_DISTANCE": "time_usec",
    "LANDING_TARGET": "time_usec",
}


@dataclass
class NodeCounters:
    """What the node ignored, for the shell's diagnostics."""

    stale_sensor: int = 0
    repeated_sensor: int = 0
    bad_sensor: int = 0
    foreign: int = 0
    unsupported_commands: int = 0
    gnss_fixes: int = 0
    first_pause_usec: int = -1
    free_running_usec: int = -1
    signing_refused: int = 0


class AutopilotNode:
    """MAVLink node core of the autopilot.

    Parameters
    ----------
    vessel : VesselModel
        The boat the controllers are designed for.
    table : ParameterTable, optional
        Parameter values; defaults derived from ``vessel``.
    stored : StoredState, optional
        What the state directory (``--state-dir``) held at start
        (``autopilot.vehicle.state_store.load_state``); with it the node asks its shell to
        keep parameters, plans and a home set by command (:meth:`drain_saves`). None keeps
        them in memory only.
    pause_when_disarmed : bool
        Withhold the actuator answer while disarmed and ready (lockstep determinism), as long
        as the plant waits for it (see :attr:`plant_waits`).
    """

    def __init__(
        self,
        vessel: VesselModel | None = None,
        table: ParameterTable | None = None,
        *,
        stored: StoredState | None = None,
        pause_when_disarmed: bool = True,
    ) -> None:
        self.vessel = vessel or VesselModel.otter()
        #: Persistent: the shell carries out the saves (False: nothing is kept).
        self.persistent = stored is not None
        self._saves: list[Persist] = []
        self.pause_when_disarmed = pause_when_disarmed
        #: False once the plant sent a step without our answer to the previous one.
        self.plant_waits = True
        table = table or default_parameter_table(self.vessel)
        plans: dict[int, MissionPlan] = {}
        #: The parameter values in storage, as last loaded or saved (PREFLIGHT_STORAGE read).
        self._stored_parameters: Mapping[str, float | int] = {}
        self.notices: list[str] = []
        if stored is not None:
            table, plans = stored.table, dict(stored.plans)
            self._stored_parameters = stored.parameters
            self.notices = list(stored.notices)
        self.vehicle = Vehicle(self.vessel, table)
        if stored is not None and stored.home is not None:
            self.vehicle.set_home(*stored.home)
        self.system_id = int(table.get("SYSID_THISMAV"))
        self.params = ParameterProtocol(
            table, system_id=self.system_id, component_id=COMPONENT_ID, on_event=self._on_param
        )
        self.missions = MissionTransfer(
            self.system_id, COMPONENT_ID, plans=plans, on_plan_changed=self._on_plan_changed
        )
        self.vehicle.set_plan(self.missions.plan(mavlink.MAV_MISSION_TYPE_MISSION))
        self.vehicle.set_fence(self.missions.plan(mavlink.MAV_MISSION_TYPE_FENCE))
        self.vehicle.replan_timer = time.perf_counter  # RPLN_MS: wall time, telemetry only
        self.vehicle.drain_events()
        self.schedule = TelemetrySchedule()
        self.counters = NodeCounters()
        self.time_usec = -1
        self._answered_usec = -1
        self._plant_stamps: dict[str, int] = {}  # kind -> time field of the last one handled
        # the answer to the step of _answered_usec: its commands, its arming state, its
        # HIL_ACTUATOR_CONTROLS (built when a message is asked for)
        self._commands: tuple[float, float] | None = None
        self._answer_base_mode = 0
        self._answer: mavlink.MAVLink_message | None = None
        self._outbox: list[Outgoing] = []
        self._pending_events: list[Outgoing] = []
        self._last_gps: mavlink.MAVLink_message | None = None
        # Streams on the link clock while simulated time stands still (see tick).
        self._link_schedule = TelemetrySchedule()
        self._time_usec_at_tick = -2
        # plant link: a current sensor step since the last tick; the link time of the last
        # tick that found one, of the last check, and the silence counted since (see
        # _check_plant)
        self._plant_stepped = False
        self._plant_heard_s: float | None = None
        self._plant_checked_s = 0.0
        self._plant_silence_s = 0.0
        self._plant_lost = False
        self._time_mark_due = False
        self._statustext_id = 0
        # Start-up notices (a state file not loaded, ...) go out when the first ground
        # station is heard: at start-up nobody may be listening yet.
        self._unannounced = list(self.notices)

    # ------------------------------------------------------------------ persistence
    def drain_saves(self) -> list[Persist]:
        """What the shell should keep since the last call, oldest first
        (``StateStore.carry_out``); always empty without a state directory."""
        saves, self._saves = self._saves, []
        return saves

    def _save(self, event: Persist) -> None:
        if self.persistent:
            if isinstance(event, SaveParameters):
                self._stored_parameters = event.values
            self._saves.append(event)

    def _on_plan_changed(self, plan: MissionPlan) -> None:
        self._save(SavePlan.of(plan))
        if plan.mission_type == mavlink.MAV_MISSION_TYPE_MISSION:
            self.vehicle.set_plan(plan)
        elif plan.mission_type == mavlink.MAV_MISSION_TYPE_FENCE:
            self.vehicle.set_fence(plan)

    def _on_param(self, event: object) -> None:
        if isinstance(event, ParameterChanged):
            self._save(SaveParameters(event.table.to_dict()))
            self.vehicle.apply_parameters(event.table)
            self._status(f"{event.name} set to {event.new_value:g}")
        elif isinstance(event, ParameterRefused):
            self._status(f"{event.name}: {event.reason}", SEVERITY_WARNING)
        elif isinstance(event, ParameterUnknown):
            self._status(f"Unknown parameter {event.name or event.index}", SEVERITY_WARNING)

    # ------------------------------------------------------------------ plant side
    def handle_plant(self, msg: mavlink.MAVLink_message) -> mavlink.MAVLink_message | None:
        """Process a message from the plant; returns the actuator answer, if one is due."""
        return None if self._plant_input(msg) is None else self._answer_message()

    def handle_plant_messages(
        self, messages: Iterable[mavlink.MAVLink_message]
    ) -> mavlink.MAVLink_message | None:
        """The messages of one plant step, in order (what one plant datagram carries); the
        actuator answer one of them produced, if any."""
        return None if self.handle_plant_step(messages) is None else self._answer_message()

    def handle_plant_step(
        self, records: Iterable[SensorRecord | mavlink.MAVLink_message]
    ) -> tuple[float, float] | None:
        """The messages of one plant step, in order, as message objects or as the fields they
        carry (``plant.hil.sensor_records``: the in-process plant builds no message); the
        propeller commands (left, right) in [-1, 1], float32 as HIL_ACTUATOR_CONTROLS carries
        them, if one of them was answered.

        Each record goes through the handler of its message: the same checks, counters and
        lockstep pause as a message from UDP.
        """
        commands = None
        for record in records:
            answered = self._plant_input(record)
            if answered is not None:
                commands = answered
        return commands

    def _plant_input(
        self, msg: SensorRecord | mavlink.MAVLink_message
    ) -> tuple[float, float] | None:
        """One plant message (or its fields) to its handler; the commands if it was answered."""
        kind = msg.get_type()
        if kind == "HIL_SENSOR":
            return self._on_sensor(msg)
        field = _PLANT_TIME_FIELDS.get(kind)
        if field is not None:
            stamp = getattr(msg, field)
            if stamp <= self._plant_stamps.get(kind, -1):
                self.counters.repeated_sensor += 1
                return None
            self._plant_stamps[kind] = stamp
        if kind == "HIL_GPS":
            self._on_gps(msg)
        elif kind == "OBSTACLE_DISTANCE":
            self._on_obstacle_distance(msg)
        elif kind == "ATTITUDE":
            self._on_attitude(msg)
        elif kind == "LANDING_TARGET":
            self._on_landing_target(msg)
        else:
            self.counters.foreign += 1
        return None

    def _on_attitude(self, msg: AttitudeFields | mavlink.MAVLink_message) -> None:
        """The INS roll and pitch."""
        try:
            sample = AttitudeSample(msg.time_boot_ms * 1e-3, float(msg.roll), float(msg.pitch))
        except MeasurementError:
            self.counters.bad_sensor += 1  # NaN/Inf attitude
            return
        self.vehicle.handle_attitude(sample)

    def _on_landing_target(self, msg: LandingTargetFields | mavlink.MAVLink_message) -> None:
        """The dock camera's berth fix (positional LANDING_TARGET in MAV_FRAME_BODY_FRD)."""
        if msg.position_valid != 1 or msg.frame != mavlink.MAV_FRAME_BODY_FRD:
            self.counters.foreign += 1
            return
        x, y = float(msg.x), float(msg.y)
        if not (math.isfinite(x) and math.isfinite(y)):
            self.counters.bad_sensor += 1
            return
        self.vehicle.handle_landing_target(msg.time_usec * 1e-6, x, y)

    def _on_gps(self, msg: HilGpsFields | mavlink.MAVLink_message) -> None:
        if msg.fix_type < mavlink.GPS_FIX_TYPE_3D_FIX:
            return
        lat_deg, lon_deg = msg.lat * 1e-7, msg.lon * 1e-7
        # The local flat-Earth frame holds within +-89 deg latitude; a fix far from the
        # origin (the far side of the Earth, the vehicle's range check) is a broken or hostile
        # sensor, not a boat.
        heading = None if msg.yaw == 0 else heading_of_gps_yaw(msg.yaw)
        if not (abs(lat_deg) <= GNSS_LAT_LIMIT_DEG and abs(lon_deg) <= 180.0) or not (
            self.vehicle.handle_gnss(
                msg.time_usec * 1e-6,
                math.radians(lat_deg),
                math.radians(lon_deg),
                msg.alt * 1e-3,
                np.array((msg.vn * 0.01, msg.ve * 0.01, msg.vd * 0.01)),
                heading,
            )
        ):
            self.counters.bad_sensor += 1
            return
        self._last_gps = msg
        self.counters.gnss_fixes += 1

    def _on_obstacle_distance(self, msg: mavlink.MAVLink_message) -> None:
        """Radar scan: BODY_FRD sectors of increment_f (or increment) deg from angle_offset,
        distances [cm], max_distance + 1 (or more) = nothing seen."""
        if msg.frame != mavlink.MAV_FRAME_BODY_FRD or msg.max_distance <= 0:
            self.counters.bad_sensor += 1
            return
        increment = msg.increment_f if msg.increment_f > 0.0 else float(msg.increment)
        if increment <= 0.0:
            self.counters.bad_sensor += 1
            return
        raw = msg.distances
        if min(raw) > msg.max_distance:
            distances = _NOTHING_SEEN  # the usual scan: one comparison, no array
        else:
            distances = np.array(raw, dtype=np.float64)
            used = distances != _UINT16_MAX  # UINT16_MAX: sector not covered by the sensor
            distances = distances[: int(np.flatnonzero(used)[-1]) + 1] * 0.01
        self.vehicle.handle_obstacle_distance(
            msg.time_usec * 1e-6,
            distances,
            math.radians(increment),
            math.radians(msg.angle_offset),
            msg.max_distance * 0.01,
            msg.min_distance * 0.01,
        )

    def _on_sensor(
        self, msg: HilSensorFields | mavlink.MAVLink_message
    ) -> tuple[float, float] | None:
        t_usec = int(msg.time_usec)
        if t_usec == self.time_usec:
            # The plant repeated a step (lost answer, or we paused): answer once released.
            self._plant_step_heard()
            if self._answered_usec == t_usec:
                return self._commands
            return self.release_commands()
        if t_usec < self.time_usec:
            if not self._plant_lost:
                self.counters.stale_sensor += 1
                return None
            self._plant_restarted(t_usec)
        values = (msg.xacc, msg.yacc, msg.zacc, msg.xgyro, msg.ygyro, msg.zgyro)
        # The fields are float32 on the wire (|x| < 3.5e38; the in-process plant rounds them
        # the same way), so their sum is finite exactly when all six are: one check, not six.
        if not math.isfinite(sum(values)):
            self.counters.bad_sensor += 1
            return None
        if self.plant_waits and self.time_usec >= 0 and self._answered_usec != self.time_usec:
            self._plant_runs_free()
        self._plant_step_heard()
        self.time_usec = t_usec
        # One array for both vectors: making an array costs more than taking two views of it.
        imu = np.array(values)
        self.vehicle.handle_imu(ImuSample(t_usec * 1e-6, imu[0:3], imu[3:6]))
        return self.release_commands()

    @property
    def plant_link_lost(self) -> bool:
        """No sensor step for FS_PLANT_TIMEOUT (see :meth:`tick`), none since."""
        return self._plant_lost

    def _plant_step_heard(self) -> None:
        self._plant_stepped = True
        if self._plant_lost:
            self._plant_lost = False
            self.vehicle.plant_regained()

    def _plant_restarted(self, t_usec: int) -> None:
        """A lost plant is back with its time gone back: a new plant. Its steps are ours
        from now on (time base, streams); the vehicle resets its navigation."""
        self.vehicle.plant_restarted(self.time_usec * 1e-6, t_usec * 1e-6)
        self._plant_lost = False
        self.time_usec = self._answered_usec = -1
        self._plant_stamps.clear()
        self._commands = None
        self._answer = None
        self.schedule.restart_clock()
        self._time_mark_due = True

    def _check_plant(self, link_time_s: float) -> None:
        """FS_PLANT_TIMEOUT on the link clock: no sensor step while the plant does not wait
        for an answer of ours (lockstep pause) is a lost plant link. The silence is counted
        on our own running time: each check while the plant owes us a step adds the link
        time since the last check, but at most PLANT_SILENCE_PER_CHECK of the timeout (a
        held plant's keep-alive, one every ``plant.process.RESEND_PERIOD_S``, does not come
        while the machine starves us both)."""
        timeout_s = self.vehicle.config.failsafe.plant_timeout_s
        gap_s = link_time_s - self._plant_checked_s
        self._plant_checked_s = link_time_s
        if self._plant_stepped or self._plant_heard_s is None:
            self._plant_stepped = False
            self._plant_silence_s = 0.0
            if self.time_usec >= 0:
                self._plant_heard_s = link_time_s
            return
        if self._answered_usec != self.time_usec:
            return  # withheld: the plant waits for us, its silence is ours
        self._plant_silence_s += min(max(gap_s, 0.0), PLANT_SILENCE_PER_CHECK * timeout_s)
        if not self._plant_lost and self._plant_silence_s > timeout_s:
            self._plant_lost = True
            self.vehicle.plant_lost(link_time_s - self._plant_heard_s)

    def _plant_runs_free(self) -> None:
        """The plant stepped on without the answer we withheld: it does not wait for us."""
        self.plant_waits = False
        self.counters.free_running_usec = self.time_usec
        self._status("Plant runs on its own clock: lockstep pause off")

    def release_actuator(self) -> mavlink.MAVLink_message | None:
        """The answer to the current step (HIL_ACTUATOR_CONTROLS), unless the lockstep pause
        holds it back or it was given already (:meth:`release_commands`)."""
        return None if self.release_commands() is None else self._answer_message()

    def release_commands(self) -> tuple[float, float] | None:
        """The propeller commands (left, right) in [-1, 1] answering the current step, float32
        as HIL_ACTUATOR_CONTROLS carries them; None while the lockstep pause holds them back,
        before the first step and once the step was answered."""
        if self.time_usec < 0 or self._answered_usec == self.time_usec:
            return None
        if self.pause_when_disarmed and self.plant_waits and self.vehicle.lockstep_paused:
            if self.counters.first_pause_usec < 0:
                self.counters.first_pause_usec = self.time_usec
            self._collect_events()
            return None
        commands = self._commands = _float32_pair(*self.vehicle.control_step())
        self._answer_base_mode = mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.vehicle.armed else 0
        self._answer = None
        self._answered_usec = self.time_usec
        self._collect_events()
        if self._time_mark_due:
            self._time_mark_due = False
            self._outbox.append(
                Outgoing(telemetry_messages.system_time(self.vehicle, self.node_state()), None)
            )
        if self.time_usec >= self.schedule.next_due_usec:  # most steps have none due
            self._stream(self.time_usec)
        return commands

    @property
    def answered_commands(self) -> tuple[float, float] | None:
        """The propeller commands (left, right) of the last step answered, float32 as
        HIL_ACTUATOR_CONTROLS carries them; None before the first."""
        return self._commands

    def _answer_message(self) -> mavlink.MAVLink_hil_actuator_controls_message:
        """HIL_ACTUATOR_CONTROLS of the last answered step (:meth:`release_commands`)."""
        if self._answer is None:
            controls = [0.0] * 16
            controls[0], controls[1] = self._commands
            self._answer = mavlink.MAVLink_hil_actuator_controls_message(
                self._answered_usec,
                controls,
                self._answer_base_mode | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP,
            )
        return self._answer

    # ------------------------------------------------------------------ telemetry out
    @property
    def has_output(self) -> bool:
        """True when :meth:`drain` has messages for the ground stations."""
        return bool(self._outbox)

    def drain(self) -> list[Outgoing]:
        """Messages for the ground stations produced since the last call."""
        out, self._outbox = self._outbox, []
        return out

    def _status(self, text: str, severity: int = SEVERITY_INFO) -> None:
        """STATUSTEXT; longer than 50 characters it is sent in chunks with a common id, as
        MAVLink 2 defines (clients that do not reassemble still see the first 50)."""
        data = text.encode("utf-8", errors="replace")
        if len(data) <= 50:
            self._outbox.append(
                Outgoing(mavlink.MAVLink_statustext_message(severity, data, 0, 0), None)
            )
            return
        self._statustext_id = self._statustext_id % 65535 + 1
        # The last chunk is the short one; a multiple of 50 ends with an empty chunk.
        for chunk, start in enumerate(range(0, len(data) + 1, 50)):
            part = data[start : start + 50]
            self._outbox.append(
                Outgoing(
                    mavlink.MAVLink_statustext_message(severity, part, self._statustext_id, chunk),
                    None,
                )
            )

    def _collect_events(self) -> None:
        if not self.vehicle.events:  # the usual 50 Hz case
            return
        for event in self.vehicle.drain_events():
            if isinstance(event, StatusText):
                self._status(event.text, event.severity)
            elif isinstance(event, ItemReached):
                self._outbox.append(
                    Outgoing(mavlink.MAVLink_mission_item_reached_message(event.seq), None)
                )
            elif isinstance(event, MissionCurrentChanged):
                self._outbox.append(Outgoing(self._mission_current(), None))
            elif isinstance(event, Replanned):
                self._outbox.append(
                    Outgoing(telemetry_messages.route(event, self.node_state()), None)
                )
            elif isinstance(event, TimeMark):
                # Stamped with the next control step: that is when the event takes effect,
                # whether the command arrived just before the step (UDP) or just after the
                # previous one (in process).
                self._time_mark_due = True

    def _stream(self, now_usec: int, schedule: TelemetrySchedule | None = None) -> None:
        # A ground station times an event by the first SYSTEM_TIME after it. While the current
        # step is answered and a time mark waits for the next one (a plant slow to send it),
        # a SYSTEM_TIME of the standing time would be taken for the mark: it is left out.
        mark_waits = self._time_mark_due and self._answered_usec == self.time_usec
        for msg_id in (schedule or self.schedule).due(now_usec):
            if mark_waits and msg_id == mavlink.MAVLINK_MSG_ID_SYSTEM_TIME:
                continue
            self._outbox.extend(Outgoing(m, None) for m in self.build(msg_id))

    def build(self, msg_id: int) -> list[mavlink.MAVLink_message]:
        """The messages of one stream (or REQUEST_MESSAGE) for the current state
        (``autopilot.node.telemetry_messages.build``)."""
        return telemetry_messages.build(msg_id, self.vehicle, self.node_state())

    def node_state(self) -> NodeState:
        """The node's side of what telemetry says."""
        return NodeState(
            self.time_usec, self.system_id, self._last_gps, self.counters.signing_refused
        )

    @property
    def time_boot_ms(self) -> int:
        """Simulated time [ms] (uint32 wrap)."""
        return self.node_state().time_boot_ms

    def heartbeat(self) -> mavlink.MAVLink_heartbeat_message:
        """HEARTBEAT: boat, ArduPilot numbering (see autopilot.vehicle.modes)."""
        return telemetry_messages.heartbeat(self.vehicle, self.node_state())

    def _mission_current(self) -> mavlink.MAVLink_mission_current_message:
        return telemetry_messages.mission_current(self.vehicle, self.node_state())

    # ------------------------------------------------------------------ GCS side
    def handle_gcs(self, msg: mavlink.MAVLink_message, link_time_s: float) -> list[Outgoing]:
        """Process one message from a ground station; returns the replies (and any events)."""
        kind = msg.get_type()
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        out: list[Outgoing] = []
        if kind == "HEARTBEAT":
            # The GCS failsafe watches the ground station of SYSID_MYGCS, as ArduPilot does.
            gcs_system_id = self.vehicle.config.failsafe.gcs_system_id
            if msg.type == mavlink.MAV_TYPE_GCS and sender[0] == gcs_system_id:
                self.vehicle.gcs_heard(link_time_s)
            if self._unannounced and msg.type == mavlink.MAV_TYPE_GCS:
                for text in self._unannounced:
                    self._status(text, SEVERITY_WARNING)
                self._unannounced = []
        elif kind in ("COMMAND_LONG", "COMMAND_INT"):
            if self._for_us(msg):
                out.extend(self._command(msg, sender))
        elif kind.startswith("PARAM_"):
            out.extend(self.params.handle(msg, link_time_s))
        elif kind == "MISSION_SET_CURRENT":
            if self._for_us(msg):
                result = self.vehicle.set_mission_current(msg.seq)
                if result.text:
                    self._status(result.text, SEVERITY_WARNING)
                out.append(Outgoing(self._mission_current(), sender))
        elif kind.startswith("MISSION_"):
            out.extend(self.missions.handle(msg, link_time_s))
        elif kind == "MANUAL_CONTROL":
            if msg.target == self.system_id:
                self.vehicle.manual_input(msg.x / 1000.0, msg.r / 1000.0)
        elif kind == "SET_MODE":
            # The deprecated message, answered as ArduPilot does: a COMMAND_ACK whose command
            # is the message id (11).
            if msg.target_system == self.system_id:
                result = self._set_mode(msg.base_mode, msg.custom_mode)
                if result.text:
                    self._status(result.text, SEVERITY_WARNING)
                ack = mavlink.MAVLink_command_ack_message(
                    mavlink.MAVLINK_MSG_ID_SET_MODE, result.result, 0, 0, sender[0], sender[1]
                )
                out.append(Outgoing(ack, sender))
        elif kind == "SET_POSITION_TARGET_GLOBAL_INT":
            if self._for_us(msg) and not (msg.type_mask & 0b111):
                result = self.vehicle.go_to(msg.lat_int * 1e-7, msg.lon_int * 1e-7)
                if result.text:
                    self._status(result.text, SEVERITY_WARNING)
        elif kind == "FILE_TRANSFER_PROTOCOL" and msg.target_system in (0, self.system_id):
            out.append(self._ftp_nak(msg, sender))
        out.extend(self._events_now())
        return out

    def tick(self, link_time_s: float) -> list[Outgoing]:
        """Timers on the link clock: protocol retries, the GCS failsafe, and telemetry while
        simulated time stands still (lockstep pause, or no plant yet): the streams then run
        on the link clock from the current state, so that ground stations see the boat, its
        position and its status before it is armed (MAVSDK waits for a position)."""
        out = self.missions.tick(link_time_s)
        self.vehicle.check_link(link_time_s)
        self._check_plant(link_time_s)
        stalled = self.time_usec == self._time_usec_at_tick
        self._time_usec_at_tick = self.time_usec
        if stalled:
            self._stream(round(link_time_s * 1e6), self._link_schedule)
        out.extend(self._events_now())
        return out

    def _events_now(self) -> list[Outgoing]:
        self._collect_events()
        return self.drain()

    def _for_us(self, msg: mavlink.MAVLink_message) -> bool:
        if msg.target_system not in (0, self.system_id):
            return False
        return msg.target_component in (0, COMPONENT_ID)

    def _ftp_nak(self, msg: mavlink.MAVLink_message, sender: tuple[int, int]) -> Outgoing:
        # We do not implement MAVFTP; answering NAK lets MAVProxy fall back to the parameter
        # protocol at once instead of waiting ~11 s for a timeout.
        payload = bytearray(msg.payload)
        seq = payload[0] | (payload[1] << 8)
        opcode = payload[3]
        error = _FTP_ERR_FILE_NOT_FOUND if opcode in _FTP_OPEN_OPCODES else _FTP_ERR_UNKNOWN_COMMAND
        reply = bytearray(251)
        reply[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
        reply[2] = payload[2]
        reply[3] = _FTP_NAK
        reply[4] = 1
        reply[5] = opcode
        reply[12] = error
        return Outgoing(
            mavlink.MAVLink_file_transfer_protocol_message(0, sender[0], sender[1], list(reply)),
            sender,
        )

    # ------------------------------------------------------------------ commands
    def _command(self, msg: mavlink.MAVLink_message, sender: tuple[int, int]) -> list[Outgoing]:
        """COMMAND_LONG / COMMAND_INT: the handler of its MAV_CMD (:data:`_COMMANDS`), its
        COMMAND_ACK and any messages it asked for."""
        cmd = msg.command
        args = CommandArgs.of(msg)
        extra: list[mavlink.MAVLink_message] = []
        handler = _COMMANDS.get(cmd)
        if cmd in _INTEGER_PARAM_COMMANDS and not all(
            math.isfinite(x) and abs(x) < 2**31 for x in args.p[:2]
        ):
            result = CommandResult(MAV_RESULT_DENIED, "Command parameter is not a number")
        elif handler is None:
            self.counters.unsupported_commands += 1
            result = CommandResult(MAV_RESULT_UNSUPPORTED)
        else:
            result, extra = handler(self, args)
        if result.text:
            self._status(result.text, SEVERITY_WARNING if result.result else SEVERITY_INFO)
        ack = mavlink.MAVLink_command_ack_message(cmd, result.result, 0, 0, sender[0], sender[1])
        return [Outgoing(ack, sender), *(Outgoing(m, sender) for m in extra)]

    def _cmd_arm_disarm(self, a: CommandArgs) -> CommandReply:
        # param2 21196: forced (ArduPilot's magic number), no pre-arm checks
        force = abs(a.p[1] - 21196.0) < 0.5
        v = self.vehicle
        return (v.arm(force=force) if a.p[0] >= 0.5 else v.disarm(force=force)), []

    def _cmd_set_mode(self, a: CommandArgs) -> CommandReply:
        return self._set_mode(a.p[0], a.p[1]), []

    def _cmd_mission_start(self, a: CommandArgs) -> CommandReply:
        return self.vehicle.mission_start(int(a.p[0]), int(a.p[1])), []

    def _cmd_set_mission_current(self, a: CommandArgs) -> CommandReply:
        return self.vehicle.set_mission_current(int(a.p[0])), []

    def _cmd_change_speed(self, a: CommandArgs) -> CommandReply:
        return self.vehicle.change_speed(float(a.p[1])), []

    def _cmd_return_to_launch(self, a: CommandArgs) -> CommandReply:
        return self.vehicle.set_mode(Mode.RTL), []

    def _cmd_set_home(self, a: CommandArgs) -> CommandReply:
        v = self.vehicle
        result = v.set_home_here() if a.p[0] >= 0.5 else v.set_home(a.x_deg, a.y_deg, a.z)
        if result.result == MAV_RESULT_ACCEPTED:
            # A home set by command survives a restart (the first fix's does not).
            self._save(SaveHome(v.home))
        return result, []

    def _cmd_reposition(self, a: CommandArgs) -> CommandReply:
        speed = None if a.p[0] <= 0 or math.isnan(a.p[0]) else float(a.p[0])
        return self.vehicle.go_to(a.x_deg, a.y_deg, speed), []

    def _cmd_request_message(self, a: CommandArgs) -> CommandReply:
        msg_id = _REQUEST_COMMAND_MESSAGES.get(a.command)
        extra = self.build(int(a.p[0]) if msg_id is None else msg_id)
        return CommandResult(MAV_RESULT_ACCEPTED if extra else MAV_RESULT_DENIED), extra

    def _cmd_set_message_interval(self, a: CommandArgs) -> CommandReply:
        try:
            self.schedule.set_interval(int(a.p[0]), int(a.p[1]), max(self.time_usec, 0))
            self._link_schedule.set_interval(int(a.p[0]), int(a.p[1]), 0)
        except MessageIntervalError as err:
            return CommandResult(MAV_RESULT_DENIED, str(err)[:50]), []
        return CommandResult(MAV_RESULT_ACCEPTED), []

    def _cmd_get_message_interval(self, a: CommandArgs) -> CommandReply:
        msg_id = int(a.p[0])
        interval = mavlink.MAVLink_message_interval_message(
            msg_id, self.schedule.interval_us(msg_id)
        )
        return CommandResult(MAV_RESULT_ACCEPTED), [interval]

    def _cmd_preflight_storage(self, a: CommandArgs) -> CommandReply:
        return self._preflight_storage(int(a.p[0])), []

    def _set_mode(self, base_mode: float, custom_mode: float) -> CommandResult:
        if not int(base_mode) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return CommandResult(MAV_RESULT_UNSUPPORTED, "Set mode: only custom modes")
        try:
            mode = mode_from_number(int(custom_mode))
        except UnknownModeError:
            return CommandResult(MAV_RESULT_UNSUPPORTED, f"Set mode: no mode {int(custom_mode)}")
        # GUIDED without a target stops the propellers until SET_POSITION_TARGET/DO_REPOSITION.
        return self.vehicle.set_mode(mode)

    def _preflight_storage(self, action: int) -> CommandResult:
        table = self.params.table
        if action == 0:  # read from storage (the node is its only writer: what it last kept)
            if not self.persistent:
                return CommandResult(MAV_RESULT_FAILED, "No state directory")
            restored = table.restore(self._stored_parameters)
            self.replace_parameters(restored.table)
            return CommandResult(MAV_RESULT_ACCEPTED, "Parameters loaded")
        if action == 1:  # write to storage
            if not self.persistent:
                return CommandResult(MAV_RESULT_FAILED, "No state directory")
            self._save(SaveParameters(table.to_dict()))
            return CommandResult(MAV_RESULT_ACCEPTED, "Parameters saved")
        if action == 2:  # reset to defaults
            self.replace_parameters(table.defaults())
            self._save(SaveParameters(self.params.table.to_dict()))
            return CommandResult(MAV_RESULT_ACCEPTED, "Parameters reset to defaults")
        return CommandResult(MAV_RESULT_UNSUPPORTED, f"Storage action {action} unsupported")

    def signing_refused(self, total: int) -> None:
        """The shell's count of messages refused by MAVLink 2 signing so far; the first
        refusal is announced (STATUSTEXT), the count goes out in SYS_STATUS.errors_count1."""
        if total > self.counters.signing_refused:
            if self.counters.signing_refused == 0:
                self._status("Unsigned or badly signed message refused", SEVERITY_WARNING)
            self.counters.signing_refused = total

    def replace_parameters(self, table: ParameterTable) -> None:
        """Install a whole parameter table (start-up overrides, PREFLIGHT_STORAGE)."""
        self.params = ParameterProtocol(
            table, system_id=self.system_id, component_id=COMPONENT_ID, on_event=self._on_param
        )
        self.vehicle.apply_parameters(table)


#: The node's commands: MAV_CMD -> handler (COMMAND_LONG and COMMAND_INT alike); any other
#: command is answered MAV_RESULT_UNSUPPORTED.
_COMMANDS: dict[int, Callable[[AutopilotNode, CommandArgs], CommandReply]] = {
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM: AutopilotNode._cmd_arm_disarm,
    mavlink.MAV_CMD_DO_SET_MODE: AutopilotNode._cmd_set_mode,
    mavlink.MAV_CMD_MISSION_START: AutopilotNode._cmd_mission_start,
    mavlink.MAV_CMD_DO_SET_MISSION_CURRENT: AutopilotNode._cmd_set_mission_current,
    mavlink.MAV_CMD_DO_CHANGE_SPEED: AutopilotNode._cmd_change_speed,
    mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: AutopilotNode._cmd_return_to_launch,
    mavlink.MAV_CMD_DO_SET_HOME: AutopilotNode._cmd_set_home,
    mavlink.MAV_CMD_DO_REPOSITION: AutopilotNode._cmd_reposition,
    mavlink.MAV_CMD_REQUEST_MESSAGE: AutopilotNode._cmd_request_message,
    mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: AutopilotNode._cmd_request_message,
    mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION: AutopilotNode._cmd_request_message,
    mavlink.MAV_CMD_GET_HOME_POSITION: AutopilotNode._cmd_request_message,
    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: AutopilotNode._cmd_set_message_interval,
    mavlink.MAV_CMD_GET_MESSAGE_INTERVAL: AutopilotNode._cmd_get_message_interval,
    mavlink.MAV_CMD_PREFLIGHT_STORAGE: AutopilotNode._cmd_preflight_storage,
}
