"""SITL tests for users: start a boat, drive it through MAVLink, wait in simulated time.

``Sitl(...)`` is a context manager that starts the real autopilot on a simulated Otter and
hands back a :class:`SitlBoat`, the ground station of one test (ArduPilot autotest's
``wait_mode`` / ``wait_waypoint`` and MAVSDK's test helpers, with the boat's truth at hand)::

    from gcs.sitl_session import Sitl

    with Sitl(scenario="missions/thesis_case2.toml", controller="stc", seed=3) as boat:
        boat.upload("missions/thesis.waypoints")
        boat.arm(); boat.set_mode("AUTO")
        boat.wait_reached(3, within_s=90)          # simulated seconds
        assert boat.truth.max_cross_track(legs=[1, 2]) < 1.0   # metres
        boat.wait_mode("HOLD", within_s=200)

Everything the boat is told goes through the real MAVLink protocols and the ground station's
own protocol cores: the parameter protocol (:class:`gcs.parameter_client.ParameterClient`),
the mission protocol (:class:`gcs.mission_client.MissionClient`) and COMMAND_LONG with
COMMAND_ACK and re-sends; everything the test learns about the vehicle (mode, waypoint,
reached items, texts) comes from its messages. Only :attr:`SitlBoat.truth` reads the plant.

Time. Waits count SIMULATED seconds, so a test means the same on any machine. Two plants:

- ``plant="internal"`` (default): plant core and autopilot node in this process
  (:class:`gcs.sitl_links.MemoryLink`, the Monte-Carlo's wiring). The session steps the
  simulation itself, so a wait stops on the very step its condition became true and
  ``step(seconds)`` stops exactly ``seconds`` later; commands take effect at the same
  simulated time in every run: the same seed and script give the same run, bit for bit.
- ``plant="udp"``: ``otter-plant`` and ``otter-autopilot`` as their own processes over UDP
  (:class:`gcs.sitl_links.UdpLink`). The plant holds between two calls of the test (its
  control link, :mod:`plant.sim_control`) and a wait grants it simulated time
  ``UDP_SLICE_S`` (0.5 s) at a time, judging its condition after each: a wait ends at the
  end of the first slice after which its condition is true, ``step(seconds)`` and a
  wait's deadline end on the very step, and a command lands at the next step, as in
  memory. A test timed by simulated time only (``step``, ``gnss_outage``, commands between
  them) therefore flies the internal plant's flight bit for bit while the radar and the dock
  camera see nothing (the internal plant does not pass their readings on; the UDP plant
  does); one that waits on a condition is repeatable bit for bit but may end its wait up to
  a slice later than in memory. ``truth`` is the plant's CSV up to the step the plant holds at.
  ``restart_plant`` exists only here.

In lockstep the autopilot holds simulated time while it is disarmed and its navigation is
ready: a wait on a disarmed boat cannot pass, and says so at once.

A wait that times out raises :class:`WaitTimeout` naming what was awaited, the simulated
time, the last mode and waypoint, and where the run's tlog, truth and plots were kept.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from types import TracebackType

os.environ.setdefault("MAVLINK20", "1")

import numpy as np
from pymavlink.dialects.v20 import common as mavlink
from pymavlink.dialects.v20.common import MAV_CMD_NAV_LAND

from autopilot.vehicle.mission_items import MissionItem
from autopilot.vehicle.modes import Mode, UnknownModeError, mode_from_name, mode_from_number
from autopilot.vehicle.parameters import COURSE_CONTROLLER_VALUES
from gcs.connection import describe_command_result
from gcs.mission_client import DownloadDone, MissionClient, MissionTransferError
from gcs.mission_file import MissionFile, MissionFileError, read_mission_file, write_mission_file
from gcs.parameter_client import Outcome, ParameterClient, ParameterClientError
from gcs.run_sequence import (
    GCS_COMPONENT_ID,
    GCS_SYSTEM_ID,
    MISSION_STATE_COMPLETE,
    RunResult,
)
from gcs.sitl import PLANT_MODES, SitlError
from gcs.sitl_links import LinkDown, LinkPaused, MemoryLink, UdpLink
from gcs.sitl_truth import SitlTruth
from gcs.statustext import StatusTextAssembler
from plant.environment import CurrentParameters
from plant.scenario import Obstacle, Scenario, ScenarioError, load_scenario

__all__ = ["CommandFailed", "Sitl", "SitlBoat", "SitlError", "WaitTimeout"]

#: Our HEARTBEAT period [s of link clock] (heartbeat service: 1 Hz).
HEARTBEAT_PERIOD_S = 1.0
#: COMMAND_LONG: wait for the ACK [s of link clock] and re-sends (command protocol).
COMMAND_TIMEOUT_S = 1.0
COMMAND_RETRIES = 5
#: Arming is retried while the autopilot answers TEMPORARILY_REJECTED (navigation not ready),
#: this far apart [s of simulated time], for at most ARM_WITHIN_S; and at once, at most
#: ARM_PAUSED_RETRIES times, when the lockstep pauses meanwhile (navigation became ready).
ARM_RETRY_S = 0.25
ARM_WITHIN_S = 60.0
ARM_PAUSED_RETRIES = 3
#: Streams the session asks for: the mode every 0.1 s of simulated time; off, the streams
#: neither the session nor the plots read (ATTITUDE at 10 Hz is the costliest to build).
SESSION_STREAMS_US = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 100_000,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: -1,
    mavlink.MAVLINK_MSG_ID_VFR_HUD: -1,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: -1,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: -1,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: -1,
}
#: Over UDP the simulated clock every 0.1 s, for the waits, and the plots' streams at 2 Hz:
#: at the lockstep's speed every stream is thousands of datagrams a second of wall time, and
#: a ground station that reads slower than they come falls behind the boat.
UDP_STREAMS_US = {
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: 100_000,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 500_000,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 500_000,
    mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 500_000,
    mavlink.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: 500_000,
    mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 500_000,
}
#: File keys of [current] given in degrees, and their CurrentParameters fields.
_CURRENT_DEGREE_KEYS = {"beta_c0_deg": "beta_c0", "sigma_beta_degps": "sigma_beta"}
_MISSION_TYPES = {
    "mission": mavlink.MAV_MISSION_TYPE_MISSION,
    "fence": mavlink.MAV_MISSION_TYPE_FENCE,
    "rally": mavlink.MAV_MISSION_TYPE_RALLY,
}


class WaitTimeout(AssertionError):  # noqa: N818 - pytest shows it as a failed assertion
    """A wait of :class:`SitlBoat` did not see its condition within its simulated time."""


class CommandFailed(SitlError):  # noqa: N818
    """The vehicle refused a command, a parameter or a mission transfer, or did not answer."""


# ---------------------------------------------------------------------------------------------
# Operations: protocol cores driven over the link, one at a time
# ---------------------------------------------------------------------------------------------


class _CommandExchange:
    """COMMAND_LONG until its COMMAND_ACK, re-sent with ``confirmation`` + 1 on a timeout."""

    def __init__(self, command: int, params: Sequence[float], now_s: float) -> None:
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        self.message = mavlink.MAVLink_command_long_message(1, 1, command, 0, *p)
        self.command = command
        self.deadline_s = now_s + COMMAND_TIMEOUT_S
        self.tries = 1
        self.result: int | None = None
        self.done = False

    def start(self) -> list:
        return [self.message]

    def handle(self, msg: mavlink.MAVLink_message, now_s: float) -> list:
        if msg.get_type() == "COMMAND_ACK" and msg.command == self.command:
            self.result = int(msg.result)
            self.done = True
        return []

    def tick(self, now_s: float) -> list:
        if now_s < self.deadline_s:
            return []
        if self.tries > COMMAND_RETRIES:
            self.done = True
            return []
        self.tries += 1
        self.message.confirmation = min(self.tries - 1, 255)
        self.deadline_s = now_s + COMMAND_TIMEOUT_S
        return [self.message]


class _ParameterExchange:
    """One operation of the ground station's ParameterClient."""

    def __init__(self, client: ParameterClient, first) -> None:
        self.client = client
        self.first = first
        self.result = first.finished
        self.done = first.finished is not None

    def start(self) -> list:
        return list(self.first.send)

    def _take(self, step) -> list:
        if step.finished is not None:
            self.result = step.finished
            self.done = True
        return list(step.send)

    def handle(self, msg, now_s: float) -> list:
        return self._take(self.client.handle(msg, now_s))

    def tick(self, now_s: float) -> list:
        return self._take(self.client.tick(now_s))


class _MissionExchange:
    """One operation of the ground station's MissionClient."""

    def __init__(self, client: MissionClient, first: list) -> None:
        self.client = client
        self.first = first
        self.done = False

    def start(self) -> list:
        return [o.message for o in self.first]

    def handle(self, msg, now_s: float) -> list:
        out = [o.message for o in self.client.handle(msg, now_s)]
        self.done = self.client.finished
        return out

    def tick(self, now_s: float) -> list:
        out = [o.message for o in self.client.tick(now_s)]
        self.done = self.client.finished
        return out


# ---------------------------------------------------------------------------------------------
# The boat
# ---------------------------------------------------------------------------------------------


class SitlBoat:
    """The ground station of one SITL test; made by :class:`Sitl`, not directly.

    Attributes
    ----------
    mode : str
        The vehicle's mode from its last HEARTBEAT ("MANUAL", "HOLD", "AUTO", "RTL", "GUIDED";
        "" before the first).
    armed : bool
        From the last HEARTBEAT.
    mission_seq : int
        MISSION_CURRENT.seq: the item the boat is heading for.
    mission_state : int
        MISSION_CURRENT.mission_state (MISSION_STATE: 5 = complete).
    reached : list of (int, float)
        (seq, simulated time [s]) of every MISSION_ITEM_REACHED (or, if that message was
        lost on the way, of MISSION_CURRENT moving past the item during the mission).
    statustexts : list of (float, str)
        (simulated time [s], text) of every STATUSTEXT.
    """

    def __init__(self, session: Sitl, link: MemoryLink | UdpLink, scenario: Scenario) -> None:
        self._session = session
        self._link = link
        self.scenario = scenario
        self.mode = ""
        self.armed = False
        self.mission_seq = 0
        self.mission_state = 0
        self.reached: list[tuple[int, float]] = []
        self.statustexts: list[tuple[float, str]] = []
        self.mission: tuple[MissionItem, ...] = ()
        self.mission_name = "mission"
        self.fence: tuple[MissionItem, ...] = ()
        self.t_armed_s: float | None = None
        self.t_mission_s: float | None = None
        self.t_complete_s: float | None = None
        #: (start, end) [s of simulated time] of every outage :meth:`gnss_outage` caused.
        self.gnss_outages: list[tuple[float, float]] = []
        self._heard = False
        self._texts = StatusTextAssembler()
        self._params = ParameterClient()
        self._missions = MissionClient(GCS_SYSTEM_ID, GCS_COMPONENT_ID, 1, 1)
        self._op = None
        self._next_heartbeat_s = -math.inf
        self._silent_until_s = -math.inf
        self._truth: SitlTruth | None = None

    # ------------------------------------------------------------------ the link's step
    def _step(self, msg: mavlink.MAVLink_message | None, now_s: float) -> list:
        out: list = []
        if msg is not None:
            self._observe(msg)
            if self._op is not None and not self._op.done:
                out = self._op.handle(msg, now_s)
        else:
            if self._op is not None and not self._op.done:
                out = self._op.tick(now_s)
            if now_s >= self._next_heartbeat_s and now_s >= self._silent_until_s:
                self._next_heartbeat_s = now_s + HEARTBEAT_PERIOD_S
                out = [_gcs_heartbeat(), *out]
        return [] if now_s < self._silent_until_s else out

    def _observe(self, msg: mavlink.MAVLink_message) -> None:
        if (msg.get_srcSystem(), msg.get_srcComponent()) != (1, 1):
            return
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            self._heard = True
            try:
                self.mode = mode_from_number(msg.custom_mode).name
            except UnknownModeError:
                self.mode = f"mode {msg.custom_mode}"
            armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            if armed and not self.armed:
                self.t_armed_s = self.sim_time_s
            self.armed = armed
            self._mark_mission_start()
        elif kind == "MISSION_CURRENT":
            seq = int(msg.seq)
            if (
                seq > self.mission_seq
                and self.t_mission_s is not None
                and self.armed
                and self.mode == "AUTO"
                and (not self.reached or self.reached[-1][0] != self.mission_seq)
            ):
                # The item was reached (its MISSION_ITEM_REACHED comes first, but a UDP
                # datagram can be lost): ArduPilot's autotest waits on MISSION_CURRENT too.
                self.reached.append((self.mission_seq, self.sim_time_s))
            self.mission_seq = seq
            if msg.mission_state == MISSION_STATE_COMPLETE and self.t_complete_s is None:
                self.t_complete_s = self.sim_time_s
            self.mission_state = int(msg.mission_state)
        elif kind == "MISSION_ITEM_REACHED":
            if not self.reached or self.reached[-1][0] != msg.seq:
                self.reached.append((int(msg.seq), self.sim_time_s))
        elif kind == "STATUSTEXT":
            text = self._texts.add(msg)
            if text is not None:
                self.statustexts.append((self.sim_time_s, text))

    def _mark_mission_start(self) -> None:
        if self.t_mission_s is None and self.armed and self.mode == "AUTO":
            self.t_mission_s = self.sim_time_s

    def _operate(self, op, what: str):
        """Send an operation's first messages and drive it to its end."""
        self._op = op
        try:
            silent = self._link.link_time_s() < self._silent_until_s
            self._link.send([] if silent else op.start(), self._step)
            self._link.run(
                lambda: op.done,
                self._step,
                deadline_usec=None,
                busy=lambda: not op.done,
                advance=False,
            )
        except LinkDown as err:
            raise CommandFailed(f"{what}: {err}{self._kept_note()}") from err
        finally:
            self._op = None
        return op

    # ------------------------------------------------------------------ state
    @property
    def sim_time_s(self) -> float:
        """Simulated time [s]: the plant's (internal), the vehicle's last stamp (UDP)."""
        return self._link.sim_time_s

    @property
    def plant(self) -> str:
        """The plant: "internal" or "udp"."""
        return self._session.plant

    @property
    def truth(self) -> SitlTruth:
        """The true state so far (arrays and figures, see :class:`gcs.sitl_truth.SitlTruth`)."""
        rows = self._link.truth_rows()
        cached = self._truth
        if (
            cached is None
            or len(cached) != len(rows)
            or cached.t_mission_s != self.t_mission_s
            or cached.mission != self.mission
        ):
            self._truth = SitlTruth(rows, self.scenario, self.mission, self.t_mission_s)
        return self._truth

    def summary(self) -> dict[str, object]:
        """The run's ``summary.json`` figures so far (:func:`gcs.summary.summarize`: mission
        duration from arming to completion, cross-track and course errors, energy)."""
        from gcs.summary import summarize

        return summarize(
            mission_name=self.mission_name,
            mission_items=self.mission,
            scenario=self.scenario,
            controller=self._session.controller,
            seed=self.scenario.seed,
            result=self._result(),
            truth_rows=self._link.truth_rows(),
            wall_s=0.0,
        )

    def _result(self) -> RunResult:
        completed = self.t_complete_s is not None
        return RunResult(
            completed=completed,
            reason="mission complete" if completed else "mission not complete",
            t_start_s=self.t_armed_s,
            t_complete_s=self.t_complete_s,
            reached=[seq for seq, _ in self.reached],
            statustexts=[text for _, text in self.statustexts],
        )

    # ------------------------------------------------------------------ parameters
    def param_get(self, name: str) -> float:
        """The vehicle's value of parameter ``name`` (parameter protocol: PARAM_REQUEST_READ).

        Raises
        ------
        CommandFailed
            Unknown parameter or no answer.
        """
        result = self._param(name, None)
        return float(result.value.value)

    def param_set(self, name: str, value: float) -> float:
        """Set parameter ``name`` (PARAM_SET, echo checked); returns the vehicle's new value.

        Raises
        ------
        CommandFailed
            The vehicle refused the value (it names its current one), the name is unknown,
            or no answer.
        """
        return float(self._param(name, value).value.value)

    def _param(self, name: str, value: float | None):
        now = self._link.link_time_s()
        try:
            first = (
                self._params.start_get(name, now)
                if value is None
                else self._params.start_set(name, value, now)
            )
        except ParameterClientError as err:
            raise CommandFailed(str(err)) from err
        what = f"param {'get' if value is None else 'set'} {name}"
        result = self._operate(_ParameterExchange(self._params, first), what).result
        if result.outcome is not Outcome.DONE:
            current = "" if result.value is None else f" (the vehicle keeps {result.value.value})"
            raise CommandFailed(
                f"{what}{'' if value is None else f' = {value}'}: "
                f"{result.outcome.name} {result.reason}{current}"
            )
        return result

    # ------------------------------------------------------------------ plans
    def upload(self, plan: str | os.PathLike[str] | MissionFile) -> MissionFile:
        """Upload a ``.waypoints`` or ``.plan`` file (or a MissionFile): its mission, and its
        fence and rally points if it has them (mission protocol). Returns what was sent.

        Raises
        ------
        CommandFailed
            An unreadable file, or the vehicle refused (the MAV_MISSION_RESULT in words).
        """
        if not isinstance(plan, MissionFile):
            self.mission_name = Path(plan).name
            try:
                plan = read_mission_file(plan)
            except MissionFileError as err:
                raise CommandFailed(str(err)) from err
        for kind in ("mission", "fence", "rally"):
            items = getattr(plan, kind)
            if items:
                self._transfer(
                    lambda now, items=items, kind=kind: self._missions.start_upload(
                        items, _MISSION_TYPES[kind], now
                    ),
                    f"upload {kind}",
                )
                if kind == "mission":
                    self.mission = tuple(items)
                elif kind == "fence":
                    self.fence = tuple(items)
        return plan

    def download(self, path: str | os.PathLike[str] | None = None) -> MissionFile:
        """Download the vehicle's mission, fence and rally points (mission protocol); written
        to ``path`` (``.plan``; ``.waypoints`` holds the mission only) if given."""
        kinds = ("mission", "fence", "rally")
        if path is not None and Path(path).suffix.lower() in (".waypoints", ".txt"):
            kinds = ("mission",)
        got: dict[str, tuple[MissionItem, ...]] = {}
        for kind in kinds:
            done = self._transfer(
                lambda now, kind=kind: self._missions.start_download(_MISSION_TYPES[kind], now),
                f"download {kind}",
            )
            assert isinstance(done, DownloadDone)
            got[kind] = done.items
        contents = MissionFile(**got)
        if path is not None:
            try:
                write_mission_file(path, contents)
            except MissionFileError as err:
                raise CommandFailed(str(err)) from err
        return contents

    def clear(self, kind: str = "mission") -> None:
        """MISSION_CLEAR_ALL of ``kind``: "mission", "fence", "rally" or "all"."""
        mission_type = mavlink.MAV_MISSION_TYPE_ALL if kind == "all" else _MISSION_TYPES.get(kind)
        if mission_type is None:
            raise CommandFailed(f"clear {kind!r}: expected mission, fence, rally or all")
        self._transfer(lambda now: self._missions.start_clear(mission_type, now), f"clear {kind}")
        if kind in ("mission", "all"):
            self.mission = ()
        if kind in ("fence", "all"):
            self.fence = ()

    def _transfer(self, start: Callable[[float], list], what: str):
        self._operate(_MissionExchange(self._missions, start(self._link.link_time_s())), what)
        try:
            return self._missions.result()
        except MissionTransferError as err:
            raise CommandFailed(f"{what}: {err}") from err

    # ------------------------------------------------------------------ commands
    def command(self, command: int, *params: float) -> int:
        """COMMAND_LONG ``command`` (MAV_CMD) with up to 7 params; returns the MAV_RESULT of
        its COMMAND_ACK (re-sent COMMAND_RETRIES times without one).

        Raises
        ------
        CommandFailed
            No COMMAND_ACK after every re-send.
        """
        if len(params) > 7:
            raise CommandFailed(f"command {command}: expected at most 7 params, got {len(params)}")
        op = self._operate(
            _CommandExchange(command, params, self._link.link_time_s()), _command_name(command)
        )
        if op.result is None:
            raise CommandFailed(
                f"no COMMAND_ACK for {_command_name(command)} after {op.tries} tries"
                f"{self._kept_note()}"
            )
        return op.result

    def _command_accepted(self, command: int, *params: float) -> None:
        result = self.command(command, *params)
        if result != mavlink.MAV_RESULT_ACCEPTED:
            raise CommandFailed(
                f"vehicle refused {_command_name(command)}: {describe_command_result(result)}"
                f"{self._last_text_note()}"
            )

    def arm(self, *, force: bool = False) -> None:
        """Arm (MAV_CMD_COMPONENT_ARM_DISARM), retried every ARM_RETRY_S while the autopilot
        answers TEMPORARILY_REJECTED (navigation not ready), for up to ARM_WITHIN_S of
        simulated time. Arming releases the lockstep pause: simulated time runs.

        Raises
        ------
        CommandFailed
            Refused, or still not ready after ARM_WITHIN_S.
        """
        t0 = self.sim_time_s
        paused_retries = 0
        while True:
            result = self.command(
                mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 21196.0 if force else 0.0
            )
            if result == mavlink.MAV_RESULT_ACCEPTED:
                break
            if (
                result != mavlink.MAV_RESULT_TEMPORARILY_REJECTED
                or self.sim_time_s - t0 > ARM_WITHIN_S
                or paused_retries > ARM_PAUSED_RETRIES
            ):
                raise CommandFailed(
                    f"arming refused at t={self.sim_time_s:.2f} s: "
                    f"{describe_command_result(result)}{self._last_text_note()}"
                )
            target = self._link.sim_time_usec + round(ARM_RETRY_S * 1e6)
            try:
                self._link.run(
                    lambda target=target: self._link.sim_time_usec >= target,
                    self._step,
                    deadline_usec=None,
                    busy=_idle,
                )
            except LinkPaused:
                # Navigation became ready after the refusal, and the lockstep pauses a
                # disarmed boat from then on: time waits for this very command.
                paused_retries += 1
        # The ACK says it: no wait for the HEARTBEAT, so that what comes next lands at the
        # step the boat was armed at, whichever the plant.
        self.armed = True
        self.t_armed_s = self.sim_time_s
        self._mark_mission_start()

    def disarm(self, *, force: bool = False) -> None:
        """Disarm: the propellers stop and, in lockstep, simulated time stands still."""
        self._command_accepted(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 21196.0 if force else 0.0)
        self.armed = False

    def set_mode(self, name: str) -> None:
        """MAV_CMD_DO_SET_MODE with ArduPilot Rover's custom mode (MANUAL, HOLD, LOITER, DOCK,
        AUTO, RTL, GUIDED).

        Raises
        ------
        CommandFailed
            An unknown mode name, or the vehicle refused (e.g. AUTO without a mission).
        """
        try:
            mode = mode_from_name(name)
        except UnknownModeError as err:
            raise CommandFailed(str(err)) from err
        self._command_accepted(
            mavlink.MAV_CMD_DO_SET_MODE,
            float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
            float(mode.value),
        )
        self.mode = mode.name
        self._mark_mission_start()

    def mission_start(self) -> None:
        """MAV_CMD_MISSION_START: AUTO from the first item (armed or not)."""
        self._command_accepted(mavlink.MAV_CMD_MISSION_START, 0.0, 0.0)
        self.mode = Mode.AUTO.name
        self._mark_mission_start()

    # ------------------------------------------------------------------ faults
    def gnss_outage(self, duration_s: float) -> tuple[float, float]:
        """From the next step on, no GNSS/INS message reaches the autopilot for
        ``duration_s`` [s of simulated time], as in a scenario outage. With ``plant="udp"``
        the plant process is told so on its control link (SIM_GPS_DISABLE, as ArduPilot's
        SITL takes it) while it holds, so both plants drop the same steps. Returns the
        window (start, end) [s], start <= t < end, also kept in :attr:`gnss_outages`.

        Raises
        ------
        CommandFailed
            The UDP plant did not answer on its control link.
        """
        _check_duration("gnss_outage", duration_s)
        try:
            start, end = self._link.gnss_outage(round(duration_s * 1e6), self._step)
        except LinkDown as err:
            raise CommandFailed(f"gnss_outage: {err}{self._kept_note()}") from err
        self.gnss_outages.append((start * 1e-6, end * 1e-6))
        return start * 1e-6, end * 1e-6

    def gcs_silence(self, duration_s: float) -> None:
        """The ground station sends nothing, not even its HEARTBEAT, for ``duration_s`` [s
        of the autopilot's link clock: simulated time with ``plant="internal"``, wall time
        over UDP, where the autopilot times its GCS failsafe on its own clock]."""
        _check_duration("gcs_silence", duration_s)
        self._silent_until_s = self._link.link_time_s() + duration_s

    def restart_plant(self) -> None:
        """Kill the plant process (SIGKILL, as a crash) and start it again (``plant="udp"``
        only): a new world from t = 0, the boat back at its start. Returns once the
        autopilot has said so (STATUSTEXT "Plant restarted: time went back from ... s to
        0.00 s; navigation reset, HOLD"): it resets its navigation and holds until
        navigation is ready again, then acts as FS_CLEAR_ACTION says (LOITER, or AUTO from
        the item it was flying to). Afterwards :attr:`sim_time_s` and :attr:`truth` are the
        new plant's (``truth-before-restart-N.csv`` in the run's folder keeps the old one);
        :attr:`reached`, :attr:`statustexts` and :attr:`gnss_outages` keep their times of the
        first plant. A GNSS outage ends with the plant it was given to: the new one starts
        with its GNSS, as a new world would (call :meth:`gnss_outage` again for one there).

        Raises
        ------
        SitlError
            ``plant="internal"``: there is no plant process to restart.
        CommandFailed
            The new plant did not start, or the autopilot did not report the restart.
        """
        if self.plant != "udp":
            raise SitlError(
                "restart_plant needs plant='udp': the internal plant runs inside the test's "
                "process, so there is no plant process to kill and start again"
            )
        try:
            self._link.restart_plant(self._step)
        except LinkDown as err:
            raise CommandFailed(f"restart_plant: {err}{self._kept_note()}") from err
        self._truth = None
        if self.t_mission_s is not None:
            self.t_mission_s = 0.0

    # ------------------------------------------------------------------ time and waits
    def step(self, seconds: float) -> None:
        """Advance simulated time by ``seconds`` [s] and stop (internal: exactly, to the
        plant step; UDP: at the first message at or past it, the boat sails on).

        Raises
        ------
        WaitTimeout
            Simulated time stands still (disarmed in lockstep).
        """
        _check_duration("step", seconds)
        target = self._link.sim_time_usec + round(seconds * 1e6)
        self._wait(_idle, target, f"step({seconds:g})", reaching_deadline_is_success=True)

    def wait_until(
        self, predicate: Callable[[SitlBoat], bool], within_s: float, *, what: str | None = None
    ) -> float:
        """Wait until ``predicate(boat)`` is true, for at most ``within_s`` simulated seconds;
        returns the simulated time it became true [s]. The predicate is checked after every
        plant step (internal) or every slice of UDP_SLICE_S (UDP): keep it cheap (``boat.mode``,
        ``boat.sim_time_s``, ``boat.truth.position_ne`` ...).

        Raises
        ------
        WaitTimeout
            Not true within ``within_s``, or simulated time stands still.
        """
        name = what or getattr(predicate, "__name__", "predicate")
        return self._await(lambda: bool(predicate(self)), within_s, f"wait_until({name})")

    def wait_mode(self, name: str, within_s: float) -> float:
        """Wait until the vehicle's HEARTBEAT says mode ``name``; the simulated time [s]."""
        try:
            mode = mode_from_name(name).name
        except UnknownModeError as err:
            raise SitlError(str(err)) from err
        return self._await(lambda: self.mode == mode, within_s, f"wait_mode({mode!r})")

    def wait_reached(self, seq: int, within_s: float) -> float:
        """Wait for MISSION_ITEM_REACHED of item ``seq``; the simulated time [s] it came."""
        seen = len(self.reached)
        if any(s == seq for s, _ in self.reached):
            return next(t for s, t in self.reached if s == seq)
        self._await(
            lambda: any(s == seq for s, _ in self.reached[seen:]),
            within_s,
            f"wait_reached({seq})",
        )
        return self.reached[-1][1]

    def wait_mission_complete(self, within_s: float) -> float:
        """Wait until MISSION_CURRENT says the mission is complete; the simulated time [s]."""
        self._await(lambda: self.t_complete_s is not None, within_s, "wait_mission_complete()")
        return float(self.t_complete_s)

    def wait_docked(self, within_s: float) -> float:
        """Wait until the boat says it docked: STATUSTEXT "Docked: ...", then
        MISSION_ITEM_REACHED of the berth (the mission's NAV_LAND) and the mission complete.
        Returns the simulated time of the "Docked" text [s].

        Raises
        ------
        SitlError
            The uploaded mission has no NAV_LAND (no berth to dock at).
        WaitTimeout
            Not docked within ``within_s`` (a "Dock abort"/"Dock failed" text is named).
        """
        berths = [item.seq for item in self.mission if item.command == MAV_CMD_NAV_LAND]
        if not berths:
            raise SitlError("wait_docked: the uploaded mission has no NAV_LAND item (no berth)")
        berth = berths[-1]
        seen_texts, seen_reached = len(self.statustexts), len(self.reached)

        def docked() -> bool:
            texts = [t for t, text in self.statustexts[seen_texts:] if text.startswith("Docked")]
            return (
                bool(texts)
                and any(s == berth for s, t in self.reached[seen_reached:] if t >= texts[0])
                and self.mission_state == MISSION_STATE_COMPLETE
            )

        self._await(docked, within_s, f"wait_docked() at item {berth}")
        return next(t for t, text in self.statustexts[seen_texts:] if text.startswith("Docked"))

    def _await(self, condition: Callable[[], bool], within_s: float, what: str) -> float:
        _check_duration(what, within_s)
        t0 = self.sim_time_s
        self._wait(condition, self._link.sim_time_usec + round(within_s * 1e6), what, within_s, t0)
        return self.sim_time_s

    def _wait(
        self,
        condition: Callable[[], bool],
        deadline_usec: int | None,
        what: str,
        within_s: float | None = None,
        t0: float | None = None,
        *,
        reaching_deadline_is_success: bool = False,
    ) -> None:
        t0 = self.sim_time_s if t0 is None else t0
        try:
            ok = self._link.run(condition, self._step, deadline_usec=deadline_usec, busy=_idle)
        except LinkPaused:
            raise WaitTimeout(
                f"{what}: simulated time stands still at t={self.sim_time_s:.2f} s (the boat "
                f"is disarmed: the autopilot holds the lockstep until it is armed); "
                f"{self._describe()}{self._kept_note(save=True)}"
            ) from None
        except LinkDown as err:
            raise WaitTimeout(
                f"{what}: {err}; {self._describe()}{self._kept_note(save=True)}"
            ) from err
        if not ok and not reaching_deadline_is_success:
            raise WaitTimeout(
                f"{what} not seen within {within_s:g} s of simulated time "
                f"(t={t0:.2f} -> {self.sim_time_s:.2f} s); {self._describe()}"
                f"{self._kept_note(save=True)}"
            )

    def _describe(self) -> str:
        reached = [seq for seq, _ in self.reached]
        text = (
            f"last mode {self.mode or 'none yet'}, {'armed' if self.armed else 'disarmed'}, "
            f"waypoint {self.mission_seq}, reached {reached}"
        )
        return text + self._last_text_note()

    def _last_text_note(self) -> str:
        return f", last text {self.statustexts[-1][1]!r}" if self.statustexts else ""

    def _kept_note(self, *, save: bool = False) -> str:
        where = self._session.save_outputs() if save else self._session.kept_dir
        if where is None:
            return ""
        plots = " and plots" if self._session.plots else ""
        return f"; tlog, truth{plots} kept in {where}"


def _idle() -> bool:
    return False


def _check_duration(what: str, seconds: float) -> None:
    if isinstance(seconds, bool) or not isinstance(seconds, int | float):
        raise SitlError(f"{what}: expected a duration in seconds, got {seconds!r}")
    if not (math.isfinite(seconds) and seconds >= 0):
        raise SitlError(f"{what}: expected a finite duration >= 0 s, got {seconds!r}")


def _command_name(command: int) -> str:
    entry = mavlink.enums["MAV_CMD"].get(command)
    return entry.name if entry else f"MAV_CMD {command}"


def _gcs_heartbeat() -> mavlink.MAVLink_heartbeat_message:
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE, 3
    )


# ---------------------------------------------------------------------------------------------
# The session
# ---------------------------------------------------------------------------------------------


def scenario_for_test(
    scenario: str | os.PathLike[str] | Scenario,
    *,
    seed: int | None = None,
    current: Mapping[str, float] | None = None,
    gnss_outages: Iterable[tuple[float, float]] | None = None,
    obstacles: Iterable[tuple[float, float, float]] | None = None,
) -> Scenario:
    """A scenario with a test's changes.

    Parameters
    ----------
    scenario : path or Scenario
        The base world.
    seed : int, optional
        New seed, >= 0.
    current : mapping, optional
        [current] keys as in a scenario file: CurrentParameters fields (SI, radians) or the
        file's degree keys ``beta_c0_deg``, ``sigma_beta_degps``; e.g. ``{"V_c0": 0.4,
        "beta_c0_deg": 90, "fixed": True}``.
    gnss_outages : iterable of (start_s, end_s), optional
        GNSS outage windows [s of simulated time] (replace the scenario's).
    obstacles : iterable of (north_m, east_m, radius_m), optional
        Circular obstacles (replace the scenario's).

    Raises
    ------
    SitlError
        An unreadable scenario or a value it does not accept (the key is named).
    """
    try:
        base = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        changes: dict[str, object] = {}
        if seed is not None:
            changes["seed"] = seed
        if current is not None:
            fields = {f.name for f in dataclasses.fields(CurrentParameters)}
            values: dict[str, object] = {}
            for key, value in current.items():
                if key in _CURRENT_DEGREE_KEYS:
                    values[_CURRENT_DEGREE_KEYS[key]] = math.radians(value)
                elif key in fields:
                    values[key] = value
                else:
                    known = ", ".join(sorted(fields | set(_CURRENT_DEGREE_KEYS)))
                    raise SitlError(f"current: unknown key {key!r}; expected one of {known}")
            changes["current"] = dataclasses.replace(base.current, **values)
        if gnss_outages is not None:
            windows = tuple(tuple(float(t) for t in w) for w in gnss_outages)
            changes["gnss"] = dataclasses.replace(base.gnss, outages_s=windows)
        if obstacles is not None:
            changes["obstacles"] = tuple(Obstacle(*map(float, o)) for o in obstacles)
        return dataclasses.replace(base, **changes) if changes else base
    except (ScenarioError, ValueError, TypeError, OSError) as err:
        if isinstance(err, SitlError):
            raise
        raise SitlError(f"scenario {scenario}: {err}") from err


class Sitl:
    """A SITL boat for one test: ``with Sitl(...) as boat:`` (see the module docstring).

    Parameters
    ----------
    scenario : path or Scenario
        The world (``missions/*.toml``).
    controller : str
        Course controller: "pid", "pidsmc" or "stc" (parameter CRS_CTRL, set at the start).
    plant : str
        "internal" (in this process, fast, exact waits) or "udp" (the three programs).
    seed, current, gnss_outages, obstacles :
        Changes to the scenario, see :func:`scenario_for_test`.
    params : mapping of str to float, optional
        Parameters to set at the start (parameter protocol), after CRS_CTRL.
    out_dir : path, optional
        Where the run's outputs are kept (``run.tlog``, ``truth.csv``, ``summary.json``, the
        plots): written on failure (a wait that timed out, an exception out of the ``with``)
        or always with ``keep=True``. Default: a new temporary folder.
    keep : bool
        Keep the outputs of a run that passed too.
    plots : bool
        Draw the PNG figures into the kept outputs (matplotlib, loaded only then).
    discard_on_success : bool
        Delete a UDP run's folder when the ``with`` ends without an exception and ``keep``
        is False (the pytest plugin decides itself, after the test's last assertion).

    Raises
    ------
    SitlError
        Bad controller, plant or scenario; programs that would not start.
    """

    def __init__(
        self,
        scenario: str | os.PathLike[str] | Scenario = "missions/default.toml",
        *,
        controller: str = "stc",
        plant: str = "internal",
        seed: int | None = None,
        current: Mapping[str, float] | None = None,
        gnss_outages: Iterable[tuple[float, float]] | None = None,
        obstacles: Iterable[tuple[float, float, float]] | None = None,
        params: Mapping[str, float] | None = None,
        out_dir: str | os.PathLike[str] | None = None,
        keep: bool = False,
        plots: bool = True,
        discard_on_success: bool = True,
    ) -> None:
        if controller not in COURSE_CONTROLLER_VALUES:
            raise SitlError(
                f"controller {controller!r}: expected one of {', '.join(COURSE_CONTROLLER_VALUES)}"
            )
        if plant not in PLANT_MODES:
            raise SitlError(f"plant {plant!r}: expected one of {', '.join(PLANT_MODES)}")
        self.scenario = scenario_for_test(
            scenario, seed=seed, current=current, gnss_outages=gnss_outages, obstacles=obstacles
        )
        self.controller = controller
        self.plant = plant
        self.params = dict(params or {})
        self._out_dir = Path(out_dir) if out_dir is not None else None
        self.keep = keep
        self.plots = plots
        self.discard_on_success = discard_on_success
        self.kept_dir: Path | None = None
        self.boat: SitlBoat | None = None
        self._link: MemoryLink | UdpLink | None = None
        self._run_dir: Path | None = None

    @property
    def out_dir(self) -> Path:
        """The outputs folder (made on first use)."""
        if self._out_dir is None:
            self._out_dir = Path(tempfile.mkdtemp(prefix="otter-sitl-"))
        return self._out_dir

    def __enter__(self) -> SitlBoat:
        if self.plant == "internal":
            self._link = MemoryLink(self.scenario)
        else:
            from gcs.montecarlo.scenarios import scenario_to_toml

            self._run_dir = self.out_dir
            self._run_dir.mkdir(parents=True, exist_ok=True)
            scenario_path = self._run_dir / "scenario.toml"
            scenario_path.write_text(scenario_to_toml(self.scenario), encoding="utf-8")
            try:
                self._link = UdpLink(
                    scenario_path,
                    self.scenario.seed,
                    self._run_dir,
                    h_usec=round(self.scenario.h_s * 1e6),
                )
            except LinkDown as err:
                raise SitlError(str(err)) from err
        boat = SitlBoat(self, self._link, self.scenario)
        self.boat = boat
        if self._link.first_heartbeat is not None:
            # A paused lockstep may send the next one only much later.
            boat._observe(self._link.first_heartbeat)
        try:
            boat._await(lambda: boat._heard, 10.0, "the vehicle's first HEARTBEAT")
            streams = dict(SESSION_STREAMS_US)
            if self.plant == "udp":
                streams.update(UDP_STREAMS_US)
            for msg_id, interval in streams.items():
                boat._command_accepted(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval)
            boat.param_set("CRS_CTRL", float(COURSE_CONTROLLER_VALUES[self.controller]))
            for name, value in self.params.items():
                boat.param_set(name, value)
        except BaseException:
            self.save_outputs()
            self._close()
            raise
        return boat

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        failed = exc_type is not None
        try:
            if self.plant == "udp":
                self._close()  # the plant writes the whole truth as it stops
            if failed or self.keep:
                self.save_outputs()
        finally:
            self._close()
            if not failed and not self.keep and self.discard_on_success:
                self.discard()

    def _close(self) -> None:
        if self._link is not None:
            self._link.close()

    def save_outputs(self) -> Path | None:
        """Write the run's tlog, truth, summary and (with ``plots``) figures into
        :attr:`out_dir`; returns it (None before the boat started). Again later, it rewrites
        them with what happened since."""
        boat, link = self.boat, self._link
        if boat is None or link is None:
            return None
        out = self.out_dir
        out.mkdir(parents=True, exist_ok=True)
        rows = link.truth_rows()
        if isinstance(link, MemoryLink):
            link.write_tlog(out / "run.tlog")
            _write_truth_csv(out / "truth.csv", rows)
        summary = boat.summary() if boat.mission else {}
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        if self.plots and len(rows) >= 2 and boat.mission:
            self._plot(out, rows)
        self.kept_dir = out
        return out

    def _plot(self, out: Path, rows: np.ndarray) -> None:
        from gcs.sitl import plot_outputs

        plot_outputs(
            out, self.boat.mission, self.scenario, rows, self.boat._result(), out / "run.tlog"
        )

    def discard(self) -> None:
        """Delete the outputs folder (a UDP run writes into it while it flies)."""
        if self._out_dir is not None and self._out_dir.exists() and self.kept_dir is None:
            shutil.rmtree(self._out_dir, ignore_errors=True)


def _write_truth_csv(path: Path, rows: np.ndarray) -> None:
    """The truth rows in the plant's CSV format (read back bit for bit)."""
    from plant.truth_log import TruthLogWriter

    writer = TruthLogWriter(path)
    writer.write_rows(rows.tolist())
    writer.close()
