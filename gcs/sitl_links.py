"""The two links a scripted SITL boat (:mod:`gcs.sitl_session`) runs over.

Both carry real MAVLink message objects between the ground station's cores and the real
autopilot node; they differ in who owns simulated time:

- :class:`MemoryLink` (``plant="internal"``): the plant core and the autopilot node in this
  process, composed as for ``otter-autopilot --sim`` and the Monte-Carlo
  (:class:`autopilot.node.internal_plant.InternalPlant`: the plant's sensors as the fields of
  their HIL messages, rounded as on the wire, and the node's two commands; ground-station
  messages packed and parsed, as :mod:`gcs.inprocess` does). The link steps the plant itself,
  one h at a time, and looks at the ground station's condition after every step, so a wait
  ends on the very step its condition became true and ``step(seconds)`` stops exactly there.
  The link clock is simulated time, plus 1 ms for every exchange while the simulation is
  paused (the autopilot's lockstep pause while disarmed), as in the Monte-Carlo.
- :class:`UdpLink` (``plant="udp"``): ``otter-plant`` and ``otter-autopilot`` as their own
  processes, forked from this one with their modules loaded (:mod:`gcs.forked_program`;
  the plant's HIL link over UDP, docs/design.md's three programs), the ground station a
  :class:`gcs.connection.VehicleConnection` on a free port. The plant runs in lockstep with
  its control link open (:mod:`plant.sim_control`), held from its first step, and the link
  owns simulated time as the memory link does: the plant holds between two waits (and while
  the autopilot pauses the lockstep, as it does a disarmed boat's), and a wait grants it
  simulated time in slices of ``UDP_SLICE_S`` (SIM_CMD_RUN_UNTIL), each ended by a round
  trip to the autopilot (a MAV_CMD_REQUEST_MESSAGE answered after every message of the
  slice), after which the condition is judged (once a slice: a predicate may read
  ``truth``). So a wait ends at the end of the first slice after which its condition is
  true, ``step(seconds)`` and a wait's deadline end on the very step, and what the test
  sends next lands while the plant holds: at the next step, the same step in every run. A
  GNSS outage is SIM_GPS_DISABLE set while the plant holds, cleared at a hold before the step
  at its end.
  The link clock of the protocol timers is the wall clock, as for ``otter-gcs``.

Both links call ``step(msg, now_s)`` with every message from the vehicle and ``step(None,
now_s)`` as a timer; what ``step`` returns goes to the vehicle.
"""

from __future__ import annotations

import copy
import math
import os
import select
import socket
import subprocess
import time
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink

from autopilot.node.internal_plant import InternalPlant
from autopilot.node.node import COMPONENT_ID, AutopilotNode
from gcs.connection import VehicleConnection
from gcs.forked_program import ForkedProgram, start_program
from gcs.inprocess import (
    MAX_PAUSED_EXCHANGES,
    PAUSE_TICK_S,
    MemoryWire,
    exchange_while_paused,
)
from gcs.lockstep_cpu import claim_lockstep_cpu
from gcs.run_sequence import GCS_COMPONENT_ID, GCS_SYSTEM_ID
from gcs.tlog import TlogWriter
from plant.hil_wire import drop_partial_frame
from plant.scenario import Scenario
from plant.sim_control import SIM_CMD_RUN_UNTIL

#: What the ground station does with a vehicle message (or None: a timer tick).
Step = Callable[[mavlink.MAVLink_message | None, float], list]

#: Plant steps between two node timer ticks while the simulation runs (0.1 s at 50 Hz).
NODE_TICK_STEPS = 5
#: Ground-station timer period over UDP [s of wall clock].
UDP_TICK_S = 0.02
#: Wall time without any message from the vehicle after which the UDP link counts as lost [s].
UDP_LINK_TIMEOUT_S = 10.0
#: Wall time for the programs to start and the autopilot's first HEARTBEAT [s] (their
#: imports take long on a loaded machine).
UDP_START_TIMEOUT_S = 60.0
#: Reports of the plant (one a resend, RESEND_PERIOD_S apart) that it still waits for an
#: answer the autopilot has decided on, after which a disarmed boat's lockstep counts as
#: paused.
PAUSED_STALL_REPORTS = 3
#: Simulated time a wait grants the UDP plant at once [s]: a wait ends at most this long
#: after its condition became true.
UDP_SLICE_S = 0.5
#: Wall time before the autopilot is asked again for the end of a slice [s].
COMMAND_RESEND_S = 1.0
#: Wall time between two sends of a control request without an answer [s].
CONTROL_RESEND_S = 0.2
#: Wall time for the plant's control link to answer at all [s].
CONTROL_TIMEOUT_S = 10.0
#: Wall time for the autopilot to report a restarted plant [s].
RESTART_TIMEOUT_S = 30.0
#: The autopilot's STATUSTEXT on a restarted plant (autopilot.vehicle.vehicle).
PLANT_RESTARTED_TEXT = "Plant restarted"


class LinkPaused(RuntimeError):  # noqa: N818 - a state, not a failure of the link
    """Simulated time stands still (the autopilot's lockstep pause) and nothing is in flight."""


class LinkDown(RuntimeError):  # noqa: N818
    """The vehicle stopped talking (a program died, or the in-memory exchange is stuck)."""


class MemoryLink:
    """Plant core and autopilot node in this process (see the module docstring).

    Parameters
    ----------
    scenario : Scenario
        The world, with its seed.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        #: The HEARTBEAT the link waited for before it was ready (None: the session hears it).
        self.first_heartbeat: mavlink.MAVLink_message | None = None
        self.node = AutopilotNode(None, pause_when_disarmed=True)
        # the plant's first sensors reach the node here
        self._internal = InternalPlant(scenario, self.node, None, keep_truth=True)
        self.plant = self._internal.sim
        self._vehicle = self.node.system_id
        self._row_buffer = np.empty((4096, len(self._internal.truth_rows[0])))
        self._rows_copied = 0
        #: (link time [us], message) of every message either way, packed when saved.
        self.log: list[tuple[int, mavlink.MAVLink_message]] = []
        self._pause_offset_s = 0.0
        self._gnss_windows: list[tuple[int, int]] = []
        self._steps_since_tick = 0
        self._started = False

    # ------------------------------------------------------------------ clocks
    @property
    def sim_time_s(self) -> float:
        """Simulated time [s] (the plant's)."""
        return self.plant.time_s

    @property
    def sim_time_usec(self) -> int:
        """Simulated time [us]."""
        return self.plant.time_usec

    def link_time_s(self) -> float:
        """The protocol timers' clock [s]: simulated time plus the paused exchanges."""
        return self.plant.time_s + self._pause_offset_s

    @property
    def paused(self) -> bool:
        """True while the autopilot withholds its answer (lockstep pause)."""
        return not self._internal.answer_due

    # ------------------------------------------------------------------ faults
    def gnss_outage(self, duration_usec: int, step: Step) -> tuple[int, int]:
        """No GNSS/INS message reaches the autopilot from the next step for ``duration_usec``
        [us of simulated time] (the plant's SIM_GPS_DISABLE, as :meth:`UdpLink.gnss_outage`);
        returns the window (start, end) [us], start <= t < end."""
        window = (self.plant.time_usec, self.plant.time_usec + duration_usec)
        self._gnss_windows.append(window)
        return window

    # ------------------------------------------------------------------ exchange

    def send(self, messages: Iterable[mavlink.MAVLink_message], step: Step) -> None:
        """Ground-station messages to the vehicle; its answers go back through ``step``."""
        self._wire(step).to_vehicle(messages, self.link_time_s())

    def _wire(self, step: Step) -> MemoryWire:
        """The in-memory link to the ground station ``step``, logging every message."""
        return MemoryWire(self.node, step, self.log)

    def run(
        self,
        until: Callable[[], bool],
        step: Step,
        *,
        deadline_usec: int | None,
        busy: Callable[[], bool],
        advance: bool = True,
    ) -> bool:
        """Step the simulation until ``until()`` (True) or the deadline (False).

        Parameters
        ----------
        until : callable () -> bool
            Checked before the first step and after every step and exchange.
        step : Step
            The ground station.
        deadline_usec : int or None
            Simulated time at which to stop [us].
        busy : callable () -> bool
            True while the ground station waits for an answer; while the simulation is
            paused that is what may still change something.
        advance : bool
            False for an operation: in memory it is answered within the step it was sent
            in, so this changes nothing here (see :meth:`UdpLink.run`).

        Raises
        ------
        LinkPaused
            The simulation is paused and the ground station is not ``busy``.
        LinkDown
            Paused for MAX_PAUSED_EXCHANGES exchanges with the ground station still busy.
        """
        wire = self._wire(step)
        if not self._started:
            self._started = True
            wire.to_gcs(self.node.drain(), self.link_time_s())
        paused = 0
        internal, plant, node = self._internal, self.plant, self.node
        h_usec = self.scenario.h_usec
        while not until():
            if internal.answer_due:
                paused = 0
                if deadline_usec is not None and plant.time_usec >= deadline_usec:
                    return False
                if self._gnss_windows:  # SIM_GPS_DISABLE for the step about to be made
                    t_next = plant.time_usec + h_usec
                    internal.gps_disabled = _in_gnss_outage(self._gnss_windows, t_next)
                internal.step_lockstep()
                now = self.link_time_s()
                wire.to_gcs(node.drain(), now)
                self._steps_since_tick += 1
                if self._steps_since_tick >= NODE_TICK_STEPS:
                    self._steps_since_tick = 0
                    wire.to_gcs(node.tick(now), now)
                wire.to_vehicle(step(None, now), now)
                if not internal.answer_due:
                    internal.accept(node.release_commands())
                    wire.to_gcs(node.drain(), now)
                continue
            # an armed boat releases the step it held (the arm came in between)
            internal.accept(node.release_commands())
            if internal.answer_due:
                wire.to_gcs(node.drain(), self.link_time_s())
                continue
            if not busy():
                raise LinkPaused(f"simulation paused at t={plant.time_s:.2f} s")
            paused += 1
            if paused > MAX_PAUSED_EXCHANGES:
                raise LinkDown(
                    f"simulation paused at t={plant.time_s:.2f} s for {paused} exchanges "
                    "with the ground station still waiting for an answer"
                )
            self._pause_offset_s += PAUSE_TICK_S
            now = self.link_time_s()
            exchange_while_paused(internal, wire, lambda t: step(None, t), now)
        return True

    def truth_rows(self) -> np.ndarray:
        """The true state of every step so far, (N, 17) in TRUTH_COLUMNS order (a view of a
        buffer that grows by doubling: a call costs the rows added since the last one)."""
        rows = self._internal.truth_rows
        n, done = len(rows), self._rows_copied
        if n > len(self._row_buffer):
            grown = np.empty((max(2 * len(self._row_buffer), n), self._row_buffer.shape[1]))
            grown[:done] = self._row_buffer[:done]
            self._row_buffer = grown
        if n > done:
            self._row_buffer[done:n] = rows[done:n]
            self._rows_copied = n
        return self._row_buffer[:n]

    def write_tlog(self, path: Path) -> None:
        """Every message of the run, both ways, as a ``.tlog`` (link-clock timestamps)."""
        senders = {
            GCS_SYSTEM_ID: mavlink.MAVLink(None, srcSystem=GCS_SYSTEM_ID),
            self._vehicle: mavlink.MAVLink(None, srcSystem=self._vehicle),
        }
        with TlogWriter(path) as tlog:
            for t_usec, msg in self.log:
                if msg.get_msgbuf() is None or not len(msg.get_msgbuf()):
                    sender = senders[self._vehicle]
                    sender.srcComponent = COMPONENT_ID
                    msg = copy.copy(msg)
                    msg.pack(sender)
                tlog.write(msg, t_usec)

    def close(self) -> None:
        """Nothing to stop in memory."""


class UdpLink:
    """``otter-plant`` and ``otter-autopilot`` processes, the ground station over UDP.

    Parameters
    ----------
    scenario_path : Path
        Scenario file the plant reads (the caller writes the overridden scenario there).
    seed : int
        The plant's seed.
    run_dir : Path
        Where the programs' logs, ``truth.csv`` and ``run.tlog`` go.

    Raises
    ------
    LinkDown
        A program did not start, or no HEARTBEAT within UDP_START_TIMEOUT_S.
    """

    def __init__(self, scenario_path: Path, seed: int, run_dir: Path, h_usec: int) -> None:
        from gcs.sitl import free_udp_port, program_commands, stop_program

        self._stop_program = stop_program
        self._free_udp_port = free_udp_port
        self.h_usec = h_usec
        self.run_dir = run_dir
        self.restarts = 0
        self._gnss_windows: list[tuple[int, int]] = []
        self._gps_disabled = False
        self._ctl = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._ctl.bind(("127.0.0.1", 0))
        self._ctl.setblocking(False)
        self._ctl_parser = mavlink.MAVLink(
            None, srcSystem=GCS_SYSTEM_ID, srcComponent=GCS_COMPONENT_ID
        )
        self._ctl_parser.robust_parsing = True
        self._ctl_port = free_udp_port()
        self._ctl_replies: list[mavlink.MAVLink_message] = []
        self.truth_path = run_dir / "truth.csv"
        self.tlog_path = run_dir / "run.tlog"
        # our socket first, on a port the kernel picks: nobody else can take it before us
        self.conn = VehicleConnection(
            "udpin:127.0.0.1:0",
            system_id=GCS_SYSTEM_ID,
            component_id=GCS_COMPONENT_ID,
            tlog_path=self.tlog_path,
            heartbeat_period_s=1e9,  # the session sends its own, so that it can fall silent
        )
        gcs_port = self.conn.local_port
        self._lockstep_cpu = claim_lockstep_cpu()
        commands = program_commands(
            scenario_path,
            seed=seed,
            plant_port=free_udp_port(),
            gcs_port=gcs_port,
            truth_path=self.truth_path,
            obstacle_path=run_dir / "obstacles.csv",
            plant="udp",
            plant_control_port=self._ctl_port,
            cpu=self._lockstep_cpu.cpu,
        )
        commands[0][0].append("--hold")  # simulated time runs only within waits
        self._plant_cmd = [arg for arg in commands[0][0] if arg != "--hold"]
        self.processes: list[ForkedProgram | subprocess.Popen] = []
        self._logs = []
        self._closed = False
        self.first_heartbeat = self._start_programs(commands)
        self.sim_time_usec = 0
        self._last_heard = time.monotonic()
        self._next_tick = time.monotonic()
        self._vehicle_armed = False
        self._barrier_acked = False
        self._restart_seen = False
        self._started = False

    def _start_programs(
        self, commands: list[tuple[list[str], str]]
    ) -> mavlink.MAVLink_heartbeat_message:
        """Start the programs (each with its log in the run's folder; the autopilot first in
        :attr:`processes`, so that it is stopped first) and wait for the first HEARTBEAT.

        Raises
        ------
        LinkDown
            A program did not start, or no HEARTBEAT within UDP_START_TIMEOUT_S (the link
            is then closed).
        """
        try:
            for cmd, log_name in commands:
                log = open(self.run_dir / log_name, "w")  # noqa: SIM115 - closed in close()
                self._logs.append(log)
                self.processes.insert(0, start_program(cmd, log))
            return self.conn.wait_heartbeat(UDP_START_TIMEOUT_S)
        except Exception as err:
            self.close()
            raise LinkDown(f"SITL programs did not start: {err} (logs in {self.run_dir})") from err

    @property
    def sim_time_s(self) -> float:
        """Simulated time [s], as the vehicle's last message stamped it."""
        return self.sim_time_usec * 1e-6

    def link_time_s(self) -> float:
        """The protocol timers' clock: wall time [s]."""
        return time.monotonic()

    def gnss_outage(self, duration_usec: int, step: Step) -> tuple[int, int]:
        """No GNSS/INS message reaches the autopilot from the step after the hold for
        ``duration_usec`` [us of simulated time] (SIM_GPS_DISABLE, as
        :meth:`MemoryLink.gnss_outage`); returns the window (start, end) [us]."""
        window = (self.sim_time_usec, self.sim_time_usec + duration_usec)
        self._gnss_windows.append(window)
        self._apply_gnss(step)
        return window

    def _apply_gnss(self, step: Step) -> None:
        """SIM_GPS_DISABLE as the outages want it for the step after the hold."""
        off = _in_gnss_outage(self._gnss_windows, self.sim_time_usec + self.h_usec)
        if off != self._gps_disabled:
            self._set_sim_parameter("SIM_GPS_DISABLE", 1.0 if off else 0.0, step)
            self._gps_disabled = off

    def _next_gnss_change_usec(self) -> int | None:
        """The step before the next outage end after the hold [us]: the plant must hold there
        so that the step at the end has its GNSS again."""
        now, h = self.sim_time_usec, self.h_usec
        holds = [math.ceil(b / h) * h - h for a, b in self._gnss_windows if b > now + h]
        later = [t for t in holds if t > now]
        return min(later) if later else None

    # ------------------------------------------------------------------ the control link
    def _control_send(self, msg: mavlink.MAVLink_message) -> None:
        self._ctl.sendto(msg.pack(self._ctl_parser), ("127.0.0.1", self._ctl_port))

    def _control_read(self) -> None:
        while True:
            try:
                data = self._ctl.recv(65535)
            except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                return
            self._ctl_replies.extend(
                m for m in self._ctl_parser.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"
            )
            drop_partial_frame(self._ctl_parser)

    def _run_until_message(self, t_usec: int) -> mavlink.MAVLink_command_long_message:
        seconds, micros = divmod(t_usec, 1_000_000)
        return mavlink.MAVLink_command_long_message(
            1, 0, SIM_CMD_RUN_UNTIL, 0, float(seconds), float(micros), 0, 0, 0, 0, 0
        )

    def _control_exchange(
        self,
        request: mavlink.MAVLink_message,
        answered: Callable[[mavlink.MAVLink_message], bool],
        step: Step,
        what: str,
    ) -> None:
        """Send a control request (again every CONTROL_RESEND_S) until ``answered`` says
        yes to a reply, serving the ground station meanwhile."""
        self._ctl_replies.clear()
        self._control_send(request)
        sent = start = time.monotonic()
        while True:
            for reply in self._ctl_replies:
                if answered(reply):
                    self._ctl_replies.clear()
                    return
            self._ctl_replies.clear()
            now = time.monotonic()
            if now - start > CONTROL_TIMEOUT_S:
                raise LinkDown(f"the plant did not answer {what} in {CONTROL_TIMEOUT_S:g} s")
            if now - sent > CONTROL_RESEND_S:
                self._control_send(request)
                sent = now
            self._serve_once(step, now + UDP_TICK_S)

    def _set_sim_parameter(self, name: str, value: float, step: Step) -> None:
        request = mavlink.MAVLink_param_set_message(
            1, 0, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32
        )
        self._control_exchange(
            request,
            lambda m: (
                m.get_type() == "PARAM_VALUE" and m.param_id == name and m.param_value == value
            ),
            step,
            f"{name} = {value:g}",
        )

    def _hold_after_current(self, step: Step) -> None:
        """Hold the plant once the step it waits for an answer to is done (the autopilot
        withholds it: lockstep pause)."""
        held: list[int] = []

        def answered(reply: mavlink.MAVLink_message) -> bool:
            if reply.get_type() == "SYSTEM_TIME":
                held.append(int(reply.time_unix_usec))
            return reply.get_type() == "COMMAND_ACK" and reply.command == SIM_CMD_RUN_UNTIL

        self._control_exchange(
            self._run_until_message(self.sim_time_usec), answered, step, "a hold"
        )
        if held:
            self.sim_time_usec = max(self.sim_time_usec, held[-1])

    def send(self, messages: Iterable[mavlink.MAVLink_message], step: Step) -> None:
        """Ground-station messages to the vehicle."""
        self.conn.send_all(messages)

    def _observe(self, msg: mavlink.MAVLink_message) -> None:
        if not self.conn.is_from_vehicle(msg):
            return
        now = time.monotonic()
        self._last_heard = now
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            self._vehicle_armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        elif kind == "COMMAND_ACK" and msg.command == mavlink.MAV_CMD_REQUEST_MESSAGE:
            self._barrier_acked = True
        elif kind == "STATUSTEXT" and msg.text.startswith(PLANT_RESTARTED_TEXT):
            self._restart_seen = True
            self.sim_time_usec = 0  # the new plant's time; later messages stamp it
        time_ms = getattr(msg, "time_boot_ms", None)
        if time_ms is not None and time_ms * 1000 > self.sim_time_usec:
            self.sim_time_usec = time_ms * 1000

    def run(
        self,
        until: Callable[[], bool],
        step: Step,
        *,
        deadline_usec: int | None,
        busy: Callable[[], bool],
        advance: bool = True,
    ) -> bool:
        """Serve the link until ``until()`` (True) or simulated time reaches the deadline
        (False); the same contract as :meth:`MemoryLink.run`. Once the plant holds, only a
        run that may ``advance`` grants it time, slice by slice; an operation (``advance``
        False) is carried out while it holds."""
        for process in self.processes:
            if process.poll() is not None:
                raise LinkDown(f"{process.args[2]} exited with status {process.returncode}")
        if not self._started:
            # The plant holds after its first step (--hold) once the autopilot has answered
            # it: from there on the session starts, as the memory link starts after step 0.
            self._started = True
            self._advance_to(0, step, _never)
        if not advance:
            return self._serve(until, step, deadline_usec=deadline_usec, busy=busy)
        seen = until()
        while not seen:
            if deadline_usec is not None and self.sim_time_usec >= deadline_usec:
                return False
            target = self.sim_time_usec + round(UDP_SLICE_S * 1e6)
            if deadline_usec is not None:
                target = min(target, deadline_usec)
            change = self._next_gnss_change_usec()
            if change is not None:
                target = min(target, change)
            paused = not self._advance_to(target, step, busy)
            self._apply_gnss(step)
            seen = until()
            if paused and not seen:
                raise LinkPaused(f"simulation paused at t={self.sim_time_s:.2f} s")
        return True

    def _serve(
        self,
        until: Callable[[], bool],
        step: Step,
        *,
        deadline_usec: int | None,
        busy: Callable[[], bool],
    ) -> bool:
        """Serve the ground station while the plant holds (an operation)."""
        while not until():
            now = time.monotonic()
            if deadline_usec is not None and self.sim_time_usec >= deadline_usec:
                return False
            self._check_alive(now)
            self._serve_once(step, now + UDP_TICK_S)
        return True

    def _check_alive(self, now: float) -> None:
        if now - self._last_heard > UDP_LINK_TIMEOUT_S:
            raise LinkDown(
                f"nothing from the autopilot for {now - self._last_heard:.1f} s "
                f"(logs in {self.run_dir})"
            )

    def _serve_once(self, step: Step, until_s: float) -> bool:
        """One message from the vehicle through ``step`` (True), or the timer tick once
        ``until_s`` [monotonic] has passed with none; control-link replies are collected."""
        msg = self.conn.recv(0.0)
        if msg is None:
            now = time.monotonic()
            if now >= self._next_tick:
                self.conn.send_all(step(None, now))
                self._next_tick = max(self._next_tick + UDP_TICK_S, now)
                return False
            wait = max(0.0, min(until_s, self._next_tick) - now)
            readable = select.select([self.conn.fileno(), self._ctl], [], [], wait)[0]
            if self._ctl in readable:
                self._control_read()
            return False
        self._observe(msg)
        self.conn.send_all(step(msg, time.monotonic()))
        return True

    def _await_plant(self, step: Step, until_s: float) -> None:
        """While the plant runs a slice: sleep until its control link reports or ``until_s``
        [monotonic] passes, then take in every vehicle message that came meanwhile (and the
        timer tick). Not woken by each of the vehicle's datagrams, the ground station leaves
        both cores to the lockstep, and the autopilot's sends to it wake nobody."""
        wait = max(0.0, min(until_s, self._next_tick) - time.monotonic())
        if select.select([self._ctl], [], [], wait)[0]:
            self._control_read()
        while self._serve_once(step, 0.0):
            pass

    def _advance_to(self, target_usec: int, step: Step, busy: Callable[[], bool]) -> bool:
        """Let the plant run until it has sent the step at or after ``target_usec`` and holds,
        then make sure every message of that stretch is in; False if the autopilot paused
        the lockstep (a disarmed boat) first: the plant then holds after that step."""
        request = self._run_until_message(target_usec)
        self._ctl_replies.clear()
        self._control_send(request)
        sent = time.monotonic()
        held: int | None = None
        candidate: int | None = None
        stalls = 0  # reports that the plant waits for an answer the autopilot has decided on
        while held is None:
            self._control_read()  # also while the vehicle's messages keep coming
            for reply in self._ctl_replies:
                kind = reply.get_type()
                if kind == "SYSTEM_TIME":
                    candidate = int(reply.time_unix_usec)
                    continue
                if kind == "COMMAND_ACK" and reply.command == SIM_CMD_RUN_UNTIL:
                    if reply.result == mavlink.MAV_RESULT_ACCEPTED and (
                        candidate is not None and candidate >= target_usec
                    ):
                        held = candidate
                    elif reply.result == mavlink.MAV_RESULT_IN_PROGRESS and candidate is not None:
                        # The plant still waits for the answer to the step at candidate. Once
                        # the autopilot has stamped a message with that step's time, it has
                        # decided on that answer (it stamps only after): withheld.
                        decided = self.sim_time_usec >= candidate // 1000 * 1000
                        stalls = stalls + 1 if decided else 0
                candidate = None
            self._ctl_replies.clear()
            if held is not None:
                break
            now = time.monotonic()
            self._check_alive(now)
            if stalls >= PAUSED_STALL_REPORTS and not busy() and not self._vehicle_armed:
                # the autopilot pauses the lockstep (disarmed): hold once it answers
                self._hold_after_current(step)
                self._barrier(step)
                return False
            if now - sent > CONTROL_RESEND_S * 5:
                self._control_send(request)  # lost on the way (it is idempotent)
                sent = now
            self._await_plant(step, now + UDP_TICK_S)
        self._barrier(step)
        self.sim_time_usec = held
        return True

    def _barrier(self, step: Step) -> None:
        """MAV_CMD_REQUEST_MESSAGE(SYSTEM_TIME) to the autopilot and every message until its
        COMMAND_ACK: the autopilot answers it after the messages of the steps before."""
        request = mavlink.MAVLink_command_long_message(
            1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
            float(mavlink.MAVLINK_MSG_ID_SYSTEM_TIME), 0, 0, 0, 0, 0, 0,
        )  # fmt: skip
        self.conn.send(request)
        self._barrier_acked = False
        sent = time.monotonic()
        while not self._barrier_acked:
            now = time.monotonic()
            self._check_alive(now)
            if now - sent > COMMAND_RESEND_S:
                self.conn.send(request)
                sent = now
            self._serve_once(step, now + UDP_TICK_S)

    def truth_rows(self) -> np.ndarray:
        """The rows the plant has written to ``truth.csv`` (N, 17): while the programs run,
        those up to the simulated time of the vehicle's last message (the plant is ahead of
        what the ground station has read), all of them once closed."""
        from gcs.sitl import truth_rows

        if not self.truth_path.exists():
            return np.empty((0, 17))
        try:
            rows = truth_rows(self.truth_path)
        except ValueError:  # fewer than two rows yet, or a row being written
            text = self.truth_path.read_text().splitlines()[1:]
            rows = np.array(
                [r.split(",") for r in text if r.count(",") == 16], dtype=float
            ).reshape(-1, 17)
        if self._closed:
            return rows
        return rows[rows[:, 0] <= self.sim_time_usec * 1e-6 + 1e-9]

    def restart_plant(self, step: Step) -> Path:
        """Kill the plant process (SIGKILL, as a crash) and start it again, held at its first
        step; return once the autopilot has reported the restart (its STATUSTEXT
        "Plant restarted: ..."). The old plant's truth is kept as ``truth-before-restart-N.csv``
        (N = 1, 2, ...: every state up to the hold it was killed at); the new one writes
        ``truth.csv`` from its t = 0. Returns the old truth's path.

        Raises
        ------
        LinkDown
            The new plant did not start, or the autopilot did not report it within
            RESTART_TIMEOUT_S.
        """
        plant = self.processes[-1]
        plant.kill()
        plant.wait(timeout=RESTART_TIMEOUT_S)
        self.restarts += 1
        kept = self.run_dir / f"truth-before-restart-{self.restarts}.csv"
        self.truth_path.rename(kept)
        self._ctl_port = self._free_udp_port()
        cmd = list(self._plant_cmd)
        cmd[cmd.index("--control") + 1] = f"udpin:127.0.0.1:{self._ctl_port}"
        log = open(self.run_dir / f"plant-{self.restarts + 1}.log", "w")  # noqa: SIM115
        self._logs.append(log)
        self.processes[-1] = start_program([*cmd, "--hold"], log)
        self._restart_seen = False
        self._gnss_windows.clear()
        self._gps_disabled = False
        deadline = time.monotonic() + RESTART_TIMEOUT_S
        while not self._restart_seen:
            now = time.monotonic()
            self._check_alive(now)
            if now > deadline or self.processes[-1].poll() is not None:
                raise LinkDown(
                    f"no {PLANT_RESTARTED_TEXT!r} from the autopilot within "
                    f"{RESTART_TIMEOUT_S:g} s of the new plant's start (logs in {self.run_dir})"
                )
            self._serve_once(step, now + UDP_TICK_S)
        self._barrier(step)  # the rest of the text, the HEARTBEAT in HOLD
        self.sim_time_usec = 0  # --hold: the new plant holds after its first step (t = 0)
        return kept

    def close(self) -> None:
        """Stop the programs (the autopilot first: the plant waits for it), close the link."""
        self._closed = True
        for process in self.processes:
            self._stop_program(process)
        for log in self._logs:
            log.close()
        self.conn.close()
        self._ctl.close()
        self._lockstep_cpu.release()


def _in_gnss_outage(windows: list[tuple[int, int]], t_usec: int) -> bool:
    """True when the step at ``t_usec`` [us] falls in one of the GNSS outage windows (start,
    end) [us], start <= t < end."""
    return any(a <= t_usec < b for a, b in windows)


def _never() -> bool:
    return False


__all__ = ["LinkDown", "LinkPaused", "MemoryLink", "UdpLink"]
