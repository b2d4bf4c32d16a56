"""What the ground station does to fly one mission, as one explicit state machine.

Used by ``otter-gcs run`` over UDP and by the in-process Monte-Carlo (``gcs.inprocess``), so
both paths send the vehicle exactly the same messages in the same order::

    CONNECT   wait for the autopilot's HEARTBEAT
    PARAMS    PARAM_SET each requested parameter (e.g. CRS_CTRL), echo checked
    STREAMS   SET_MESSAGE_INTERVAL for each requested stream (the Monte-Carlo turns off
              what it does not read)
    UPLOAD    mission, then fence and rally if given (the mission protocol client)
    START     MAV_CMD_MISSION_START (selects AUTO; the boat is still disarmed)
    ARM       MAV_CMD_COMPONENT_ARM_DISARM, repeated while TEMPORARILY_REJECTED (navigation
              not ready yet); arming releases the lockstep pause
    RUNNING   until MISSION_CURRENT says COMPLETE, the vehicle says "Dock failed: ..." or
              "Mission stopped: ..." (a failsafe it will not resume from), or the mission
              timeout
    DISARM    so that the simulation pauses again and the logs end
    DONE | FAILED

Times of the events come from the vehicle: it sends SYSTEM_TIME (simulated ``time_boot_ms``)
right after arming and after completing the mission, so the result's ``t_start_s`` and
``t_complete_s`` are simulated times, identical in every run of a seed.

Pure core: ``handle(msg, now_s)`` and ``tick(now_s)`` return the messages to send; ``now_s``
is the caller's monotonic link clock.
"""

from __future__ import annotations

import math
import os
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import Enum

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink

from autopilot.vehicle.mission_items import MissionItem
from autopilot.vehicle.mission_transfer import Outgoing
from autopilot.vehicle.modes import MISSION_STOPPED
from gcs.mission_client import MissionClient, MissionTransferError
from gcs.parameter_client import ClientStep, Outcome, ParameterClient
from gcs.statustext import StatusTextAssembler

GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = mavlink.MAV_COMP_ID_MISSIONPLANNER
MISSION_STATE_COMPLETE = 5
_FLOAT32 = struct.Struct("<f")


class Phase(Enum):
    """States of :class:`RunSequence`."""

    CONNECT = "connect"
    PARAMS = "params"
    STREAMS = "streams"
    UPLOAD = "upload"
    START = "start"
    ARM = "arm"
    RUNNING = "running"
    DISARM = "disarm"
    DONE = "done"
    FAILED = "failed"


#: The phases in which a run has ended.
_ENDED = frozenset((Phase.DONE, Phase.FAILED))


@dataclass(frozen=True)
class RunPlan:
    """What to fly and how.

    Parameters
    ----------
    mission, fence, rally : sequence of MissionItem
        The plans to upload (fence and rally only when not empty).
    parameters : mapping of str to float
        Parameters to set before the start (name -> value).
    streams : mapping of int to int
        SET_MESSAGE_INTERVAL requests (message id -> interval [us], -1 off).
    timeout_s : float
        Longest mission [s of simulated time] from arming.
    command_timeout_s : float
        Wait for a COMMAND_ACK before re-sending [s of link time].
    command_retries : int
        Re-sends of an unanswered command.
    arm_retry_s : float
        Pause between arming attempts while navigation is not ready [s of link time].
    arm_attempts : int
        Arming attempts before giving up.
    """

    mission: tuple[MissionItem, ...]
    fence: tuple[MissionItem, ...] = ()
    rally: tuple[MissionItem, ...] = ()
    parameters: Mapping[str, float] = field(default_factory=dict)
    streams: Mapping[int, int] = field(default_factory=dict)
    timeout_s: float = 600.0
    command_timeout_s: float = 1.0
    command_retries: int = 8  # as VehicleConnection's commands: 30 % loss each way
    arm_retry_s: float = 0.25
    arm_attempts: int = 200

    def __post_init__(self) -> None:
        if not self.mission:
            raise ValueError("RunPlan.mission: expected at least one item, got none")
        if not (math.isfinite(self.timeout_s) and self.timeout_s > 0):
            raise ValueError(f"RunPlan.timeout_s: expected > 0 s, got {self.timeout_s!r}")


@dataclass
class RunResult:
    """How the run went.

    Attributes
    ----------
    completed : bool
        The vehicle reported the mission COMPLETE.
    reason : str
        Why the run ended ("mission complete", "timeout after 600 s", an error).
    t_start_s, t_complete_s : float or None
        Simulated times of arming and of completion [s].
    reached : list of int
        MISSION_ITEM_REACHED sequence numbers, in order.
    statustexts : list of str
        Every STATUSTEXT the vehicle sent.
    chi_d : list of (t_s, chi_d_rad)
        The autopilot's course reference chi_d [rad] (output of its course reference model,
        NAMED_VALUE_FLOAT "chi_d") at its time_boot_ms [s], in arrival order.
    replans : int
        The avoidance's replans so far (the last NAMED_VALUE_INT "REPLANS"; 0 when none).
    replan_ms_max : float
        Its longest replan [ms of wall time] (the largest NAMED_VALUE_FLOAT "RPLN_MS"; 0 when
        none); a measurement of the machine, not of the flight.
    docked : bool
        The vehicle reported "Docked: ..." (the mission then completes on the berth).
    dock_attempts : int
        Docking attempts begun ("Dock: approaching ...", "Dock: attempt N"), 0 without one.
    t_dock_start_s : float or None
        Simulated time [s] at which the docking manoeuvre took the boat over: of the last
        chi_d before the first "Dock: approaching ..." (at most its 0.2 s period early; the
        mission's start if none came yet), None if it never docked. The path following ends
        there.
    routes : list of (t_s, points)
        The avoidance's replanned routes (DEBUG_FLOAT_ARRAY "ROUTE") at their time_usec [s]:
        points ((north_m, east_m), ...) from the boat to the rejoin point, in the autopilot's
        local NED [m], as float32 on the wire.
    home : (lat_deg, lon_deg, north_m, east_m) or None
        The last HOME_POSITION: home's position and where it lies in the autopilot's local
        NED [m] (the frame of ``routes``).
    """

    completed: bool = False
    reason: str = ""
    t_start_s: float | None = None
    t_complete_s: float | None = None
    reached: list[int] = field(default_factory=list)
    statustexts: list[str] = field(default_factory=list)
    link_t_start_s: float | None = None
    link_t_complete_s: float | None = None
    chi_d: list[tuple[float, float]] = field(default_factory=list)
    replans: int = 0
    replan_ms_max: float = 0.0
    docked: bool = False
    dock_attempts: int = 0
    t_dock_start_s: float | None = None
    routes: list[tuple[float, tuple[tuple[float, float], ...]]] = field(default_factory=list)
    home: tuple[float, float, float, float] | None = None

    def link_duration_s(self) -> float | None:
        """Link-clock time from arming to completion [s] (wall time over UDP)."""
        if self.link_t_start_s is None or self.link_t_complete_s is None:
            return None
        return self.link_t_complete_s - self.link_t_start_s


class RunSequence:
    """The ground station's side of one mission run (see module docstring).

    Parameters
    ----------
    plan : RunPlan
        What to fly.
    target_system, target_component : int
        The autopilot (1, 1).
    """

    def __init__(self, plan: RunPlan, *, target_system: int = 1, target_component: int = 1):
        self.plan = plan
        self.target = (target_system, target_component)
        self.phase = Phase.CONNECT
        self.result = RunResult()
        self._params = ParameterClient(
            target_system=target_system, target_component=target_component
        )
        self._missions = MissionClient(
            GCS_SYSTEM_ID, GCS_COMPONENT_ID, target_system, target_component
        )
        self._param_queue = list(plan.parameters.items())
        self._stream_queue = list(plan.streams.items())
        self._upload_queue = [
            (mavlink.MAV_MISSION_TYPE_MISSION, plan.mission),
            *((mavlink.MAV_MISSION_TYPE_FENCE, plan.fence) for _ in [0] if plan.fence),
            *((mavlink.MAV_MISSION_TYPE_RALLY, plan.rally) for _ in [0] if plan.rally),
        ]
        self._command: mavlink.MAVLink_command_long_message | None = None
        self._command_deadline = math.inf
        self._command_tries = 0
        self._arm_attempts = 0
        self._arm_retry_at = math.inf
        self._time_mark_pending: str | None = None
        self.sim_time_s = 0.0
        self._statustexts = StatusTextAssembler()

    @property
    def finished(self) -> bool:
        """True in DONE or FAILED."""
        return self.phase in _ENDED

    @property
    def waiting(self) -> bool:
        """True while the mission runs with no command outstanding: :meth:`tick` has nothing
        to send, only a message from the vehicle can move the sequence on."""
        return self.phase is Phase.RUNNING and self._command is None

    # ------------------------------------------------------------------ helpers
    def _fail(self, reason: str, now_s: float) -> list[mavlink.MAVLink_message]:
        """End the run with ``reason``; a boat that may be armed is disarmed first."""
        self.result.reason = reason
        if self.phase in (Phase.RUNNING, Phase.ARM):
            self.phase = Phase.DISARM
            return self._send_command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 0.0, now_s=now_s)
        self.phase = Phase.FAILED
        return []

    def _send_command(self, command: int, *params: float, now_s: float = 0.0) -> list:
        p = [*params, *[0.0] * (7 - len(params))]
        self._command = mavlink.MAVLink_command_long_message(
            self.target[0], self.target[1], command, 0, *p
        )
        self._command_tries = 0
        self._command_deadline = now_s + self.plan.command_timeout_s
        return [self._command]

    def _next(self, now_s: float) -> list[mavlink.MAVLink_message]:
        """Advance through the phases that need no answer, start the next request."""
        while True:
            if self.phase is Phase.PARAMS:
                if self._param_queue:
                    name, value = self._param_queue.pop(0)
                    return list(self._params.start_set(name, value, now_s).send)
                self.phase = Phase.STREAMS
            if self.phase is Phase.STREAMS:
                if self._stream_queue:
                    msg_id, interval = self._stream_queue.pop(0)
                    return self._send_command(
                        mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval, now_s=now_s
                    )
                self.phase = Phase.UPLOAD
            if self.phase is Phase.UPLOAD:
                if self._upload_queue:
                    mission_type, items = self._upload_queue.pop(0)
                    return [
                        o.message for o in self._missions.start_upload(items, mission_type, now_s)
                    ]
                self.phase = Phase.START
                return self._send_command(mavlink.MAV_CMD_MISSION_START, 0.0, 0.0, now_s=now_s)
            return []

    # ------------------------------------------------------------------ inputs
    def start(self, now_s: float) -> list[mavlink.MAVLink_message]:
        """Nothing to send before the vehicle's heartbeat; kept for symmetry."""
        return []

    def handle(self, msg: mavlink.MAVLink_message, now_s: float) -> list[mavlink.MAVLink_message]:
        """One message from the vehicle: what the result records of it, then the current
        phase's answer to it."""
        if msg.get_srcSystem() != self.target[0] or msg.get_srcComponent() != self.target[1]:
            return []
        kind = msg.get_type()
        time_ms = getattr(msg, "time_boot_ms", None)
        if time_ms is not None:
            self.sim_time_s = time_ms * 1e-3
        out = self._record(kind, msg, now_s)
        return out + self._phase_answer(kind, msg, now_s)

    def _record(
        self, kind: str, msg: mavlink.MAVLink_message, now_s: float
    ) -> list[mavlink.MAVLink_message]:
        """Into the result: texts, the start and completion times, reached items, the
        avoidance's figures and routes, home; the answer to a docking text."""
        if kind == "STATUSTEXT":
            text = self._statustexts.add(msg)
            if text is not None:
                self.result.statustexts.append(text)
                return self._on_dock_text(text, now_s)
        elif kind == "SYSTEM_TIME" and self._time_mark_pending is not None:
            if self._time_mark_pending == "start" and self.result.t_start_s is None:
                self.result.t_start_s = self.sim_time_s
                self.result.link_t_start_s = now_s
            elif self._time_mark_pending == "complete":
                self.result.t_complete_s = self.sim_time_s
                self.result.link_t_complete_s = now_s
            self._time_mark_pending = None
        elif kind == "MISSION_ITEM_REACHED" and self.phase in (Phase.RUNNING, Phase.ARM):
            self.result.reached.append(msg.seq)
        elif kind in ("NAMED_VALUE_FLOAT", "NAMED_VALUE_INT"):
            self._named_value(kind, msg)
        elif kind == "DEBUG_FLOAT_ARRAY" and _text(msg.name) == "ROUTE":
            # float32 as on the wire: the in-process link hands over the node's Python floats
            data = [_float32(x) for x in msg.data]
            points = tuple(
                (n, e) for n, e in zip(data[0::2], data[1::2], strict=True) if math.isfinite(n)
            )
            self.result.routes.append((msg.time_usec * 1e-6, points))
        elif kind == "HOME_POSITION":
            self.result.home = (
                msg.latitude * 1e-7, msg.longitude * 1e-7, _float32(msg.x), _float32(msg.y)
            )  # fmt: skip
        return []

    def _phase_answer(
        self, kind: str, msg: mavlink.MAVLink_message, now_s: float
    ) -> list[mavlink.MAVLink_message]:
        """What the current phase sends on ``msg``, and its change of phase."""
        if self.phase is Phase.CONNECT:
            if kind == "HEARTBEAT":
                self.phase = Phase.PARAMS
                return self._next(now_s)
            return []
        if self.phase is Phase.PARAMS and kind == "PARAM_VALUE":
            return self._param_progress(self._params.handle(msg, now_s), now_s)
        if self.phase is Phase.UPLOAD and kind.startswith("MISSION_"):
            return self._upload_progress(self._missions.handle(msg, now_s), now_s)
        if (
            kind == "COMMAND_ACK"
            and self._command is not None
            and msg.command == self._command.command
        ):
            return self._on_ack(msg, now_s)
        if self.phase is Phase.RUNNING:
            if kind == "MISSION_CURRENT" and msg.mission_state == MISSION_STATE_COMPLETE:
                self.result.completed = True
                self.result.reason = "docked" if self.result.docked else "mission complete"
                self._time_mark_pending = "complete"
                self.phase = Phase.DISARM
                return self._send_command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, now_s=now_s)
            if (
                self.result.t_start_s is not None
                and self.sim_time_s - self.result.t_start_s > self.plan.timeout_s
            ):
                return self._fail(f"timeout after {self.plan.timeout_s:g} s", now_s)
        return []

    def _named_value(self, kind: str, msg: mavlink.MAVLink_message) -> None:
        """Record the named values the run's figures use (see :class:`RunResult`)."""
        name = _text(msg.name)
        result = self.result
        if kind == "NAMED_VALUE_FLOAT":
            # float32 as on the wire: the in-process link hands over the node's Python float
            (value,) = _FLOAT32.unpack(_FLOAT32.pack(msg.value))
            if name == "chi_d":
                result.chi_d.append((msg.time_boot_ms * 1e-3, value))
            elif name == "RPLN_MS":
                result.replan_ms_max = max(result.replan_ms_max, value)
        elif name == "REPLANS":
            result.replans = int(msg.value)

    def _on_dock_text(self, text: str, now_s: float) -> list[mavlink.MAVLink_message]:
        """Docking as the vehicle reports it: attempts, docked, or the failure that ends the
        run (the vehicle has gone HOLD); a failsafe after which the mission will not resume
        (MISSION_STOPPED) ends it too, with the vehicle's text as the reason."""
        result = self.result
        if text.startswith("Docked:"):
            result.docked = True
        elif text.startswith("Dock: approaching"):
            result.dock_attempts = max(result.dock_attempts, 1)
            if result.t_dock_start_s is None:
                # the time of the course reference last sent before the text: the same
                # samples whatever else the link carries (in process or over UDP)
                if result.chi_d:
                    result.t_dock_start_s = result.chi_d[-1][0]
                elif result.t_start_s is not None:
                    result.t_dock_start_s = result.t_start_s
                else:
                    result.t_dock_start_s = self.sim_time_s
        elif text.startswith("Dock: attempt "):
            number = text.removeprefix("Dock: attempt ").strip()
            if number.isdigit():
                result.dock_attempts = max(result.dock_attempts, int(number))
        elif text.startswith(("Dock failed:", MISSION_STOPPED)) and self.phase is Phase.RUNNING:
            return self._fail(text, now_s)
        return []

    def _param_progress(self, step: ClientStep, now_s: float) -> list[mavlink.MAVLink_message]:
        """What a step of the parameter client sends; on its end, the next phase or the
        failure (the parameter, the outcome and the reason in words)."""
        out = list(step.send)
        done = step.finished
        if done is None:
            return out
        if done.outcome is not Outcome.DONE:
            return out + self._fail(
                f"parameter {done.name}: {done.outcome.name} {done.reason}", now_s
            )
        return out + self._next(now_s)

    def _upload_progress(
        self, outgoing: Sequence[Outgoing], now_s: float
    ) -> list[mavlink.MAVLink_message]:
        """What a step of the mission client sends; once the transfers end, the next phase or
        the failure (the MISSION_ACK result in words)."""
        out = [o.message for o in outgoing]
        if not self._missions.finished:
            return out
        try:
            self._missions.result()
        except MissionTransferError as err:
            return out + self._fail(str(err), now_s)
        return out + self._next(now_s)

    def _on_ack(self, msg: mavlink.MAVLink_message, now_s: float) -> list[mavlink.MAVLink_message]:
        command = self._command.command
        result = msg.result
        self._command = None
        self._command_deadline = math.inf
        if self.phase is Phase.STREAMS:
            return self._next(now_s)  # a refused interval only costs speed
        if self.phase is Phase.START:
            if result != mavlink.MAV_RESULT_ACCEPTED:
                return self._fail(f"mission start refused ({_result_name(result)})", now_s)
            self.phase = Phase.ARM
            self._arm_attempts = 1
            return self._send_command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, now_s=now_s)
        if self.phase is Phase.ARM and command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if result == mavlink.MAV_RESULT_ACCEPTED:
                self.phase = Phase.RUNNING
                self._time_mark_pending = "start"
                return []
            if result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED:
                if self._arm_attempts >= self.plan.arm_attempts:
                    return self._fail(f"arming rejected {self._arm_attempts} times", now_s)
                self._arm_retry_at = now_s + self.plan.arm_retry_s
                return []
            return self._fail(f"arming refused ({_result_name(result)})", now_s)
        if self.phase is Phase.DISARM:
            self.phase = Phase.DONE if self.result.completed else Phase.FAILED
            return []
        return []

    def tick(self, now_s: float) -> list[mavlink.MAVLink_message]:
        """Timers: command re-sends, arming retries, protocol-client timeouts."""
        out: list[mavlink.MAVLink_message] = []
        if self.phase is Phase.PARAMS:
            out += self._param_progress(self._params.tick(now_s), now_s)
        elif self.phase is Phase.UPLOAD:
            out += self._upload_progress(self._missions.tick(now_s), now_s)
        if self.finished:
            return out
        if self._command is not None and now_s >= self._command_deadline:
            if self._command_tries >= self.plan.command_retries:
                name = _command_name(self._command.command)
                self._command = None
                if self.phase is Phase.DISARM:
                    self.phase = Phase.DONE if self.result.completed else Phase.FAILED
                    return out
                return out + self._fail(f"no COMMAND_ACK for {name}", now_s)
            self._command_tries += 1
            self._command.confirmation = min(self._command_tries, 255)
            self._command_deadline = now_s + self.plan.command_timeout_s
            out.append(self._command)
        if self.phase is Phase.ARM and self._command is None and now_s >= self._arm_retry_at:
            self._arm_retry_at = math.inf
            self._arm_attempts += 1
            out += self._send_command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, now_s=now_s)
        return out


def _result_name(result: int) -> str:
    entry = mavlink.enums["MAV_RESULT"].get(result)
    return entry.name if entry else str(result)


def _command_name(command: int) -> str:
    entry = mavlink.enums["MAV_CMD"].get(command)
    return entry.name if entry else str(command)


def _float32(value: float) -> float:
    """``value`` rounded to float32, as the wire carries it."""
    return _FLOAT32.unpack(_FLOAT32.pack(value))[0]


def _text(name: str | bytes) -> str:
    """A MAVLink char array as text (bytes in memory, as the node built it)."""
    if isinstance(name, bytes | bytearray):
        name = name.decode("ascii", errors="replace")
    return name.rstrip("\x00")


def quiet_streams() -> dict[int, int]:
    """SET_MESSAGE_INTERVAL requests that stop every stream a mission run does not read
    (the in-process Monte-Carlo uses them: fewer messages, same flight)."""
    from autopilot.node.telemetry import DEFAULT_INTERVALS_US

    keep = {
        mavlink.MAVLINK_MSG_ID_HEARTBEAT,
        mavlink.MAVLINK_MSG_ID_MISSION_CURRENT,
        mavlink.MAVLINK_MSG_ID_SYSTEM_TIME,
        # chi_d and the avoidance's replan figures (RunResult)
        mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT,
        mavlink.MAVLINK_MSG_ID_NAMED_VALUE_INT,
        # the frame of the replanned routes
        mavlink.MAVLINK_MSG_ID_HOME_POSITION,
    }
    return {msg_id: -1 for msg_id in DEFAULT_INTERVALS_US if msg_id not in keep}


def run_plan_from_file(
    mission: Sequence[MissionItem],
    fence: Sequence[MissionItem] = (),
    rally: Sequence[MissionItem] = (),
    **kwargs: object,
) -> RunPlan:
    """RunPlan from the items of a mission file."""
    return RunPlan(tuple(mission), tuple(fence), tuple(rally), **kwargs)
