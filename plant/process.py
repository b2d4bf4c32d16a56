"""``otter-plant``: the plant as a MAVLink process on UDP (the shell around :mod:`plant.sim`).

Design (docs/design.md, "Time"; PX4's simulator link):

- The plant listens (default ``udpin:127.0.0.1:4560``). It sends nothing until it has heard
  a MAVLink message from the autopilot's system id (UDP: the autopilot, connecting with
  ``udpout:127.0.0.1:4560``, must send first, e.g. its HEARTBEAT; pymavlink's ``udpin`` learns
  the peer's address from it). Then it starts.
- Lockstep (default): for each IMU sample k it sends HIL_SENSOR (+ HIL_GPS and ATTITUDE when
  the GNSS is due, see :mod:`plant.hil`), then waits for a HIL_ACTUATOR_CONTROLS whose
  ``time_usec`` equals that HIL_SENSOR's and which has the LOCKSTEP flag, then integrates to
  k + 1. Without an answer it resends the *same bytes* of step k (UDP loses packets; the
  autopilot must answer duplicates idempotently) and keeps waiting, forever: the autopilot
  may pause the simulation by not answering. The wait before a resend is TCP's
  retransmission timeout (RFC 6298: smoothed round trip plus four deviations, doubled on
  each resend, a round trip measured only on an answer to a step sent once), kept between
  RESEND_MIN_S and RESEND_PERIOD_S: a lost datagram costs a few milliseconds, not a
  tenth of a second, and a paused autopilot gets one resend every RESEND_PERIOD_S.
  Resending identical bytes (same MAVLink sequence numbers) keeps the stream a function of
  the seed alone.
- Real time (``--speed X``): steps on the wall clock at X times real time, holds the last
  valid command, and uses zero thrust after 0.5 s of simulated time without one.

Identity: system id 1 (the boat's, shared with its autopilot), component 200
(MAV_COMP_ID_IMU, as PX4's Gazebo plugin sends HIL_SENSOR). The plant sends no HEARTBEAT, so
nothing can mistake it for an autopilot. Accepted input: messages from the autopilot system id
(``--autopilot-system-id``, default 1) other than the plant's own component. Other systems,
undecodable bytes, other message types, invalid or stale controls are counted, ignored and
reported on stderr at exit.

``--link-faults SPEC`` runs the link over a simulated poor radio (:mod:`plant.link_faults`):
the lockstep's resends must carry it through.

``--control udpin:HOST:PORT`` (lockstep only) opens the plant's control link
(:mod:`plant.sim_control`): SIM_* parameters at run time (``SIM_GPS_DISABLE``, as in
ArduPilot's SITL) and a hold at a simulated time, which the SITL test session uses to own
simulated time as it does with the plant in its own process. ``--hold`` starts held at the
first step (the session restarting a plant grants it time itself).

SIGINT/SIGTERM stop it cleanly: the truth log (one row per simulated state, t = 0 first) is
flushed and closed and the socket closed.
"""

from __future__ import annotations

import argparse
import math
import os
import select
import signal
import socket
import struct
import sys
import time
from collections import Counter, deque
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

os.environ.setdefault("MAVLINK20", "1")
# mavutil loads this dialect when imported ("all" by default, by far the largest); every
# connection here asks for "common".
os.environ.setdefault("MAVLINK_DIALECT", "common")

from pymavlink import mavutil

from plant.cpu_pinning import CpuPinningError, add_cpu_option, pin_to_cpu
from plant.hil import ActuatorControlsError, decode_actuator_controls, step_records
from plant.hil_wire import HilDecoder, encode
from plant.link_faults import LinkFaults, LinkFaultsError, add_link_faults_option
from plant.numba_blas import provide_blas_modules
from plant.obstacles import open_obstacle_log
from plant.program_exit import exit_program
from plant.scenario import ScenarioError, load_scenario
from plant.sim_control import ControlUrlError, SimControl
from plant.truth_log import TruthLogWriter

# The simulation core loads its compiled step when imported (numba's start among it): main()
# imports it once the command line is read and the socket is bound.
if TYPE_CHECKING:
    from plant.sim import PlantSim, StepOutput

DEFAULT_SCENARIO = Path(__file__).resolve().parent.parent / "missions" / "default.toml"
PLANT_COMPONENT_ID = mavutil.mavlink.MAV_COMP_ID_IMU
RESEND_PERIOD_S = 0.1
"""Longest wall time without an answer before the sensors of a step are sent again [s]."""
RESEND_MIN_S = 0.005
"""Shortest wall time before a resend [s]: a few times what an autopilot step takes with its
telemetry, so that an answer that is merely late is seldom resent for."""
_POLL_S = 0.05
RECV_TIMEOUT_S = 0.004
"""Lockstep, udpin: longest blocking read [s] before the stop flag and the resend deadline
are looked at again. The kernel rounds it up to its timer ticks (Linux: two ticks, 8 ms at
250 Hz), which is how late a resend may be."""
_RECV_TIMEOUT = struct.pack("ll", 0, round(RECV_TIMEOUT_S * 1e6))  # struct timeval


class _StopRequested:
    """Set by the SIGINT/SIGTERM handler; read by every wait loop."""

    def __init__(self) -> None:
        self.flag = False

    def __call__(self, signum: int, frame: object) -> None:
        self.flag = True


class PlantLink:
    """The plant's MAVLink shell: one connection, the sim, counters, the lockstep protocol.

    Parameters
    ----------
    conn : pymavlink mavfile
        The connection (``mavutil.mavlink_connection``), source ids set to the plant's.
    sim : PlantSim
        The simulation core, in its reset state.
    truth : TruthLogWriter
        Where every state goes.
    autopilot_sysid : int
        System id whose messages are accepted.
    stop : _StopRequested
        Polled by every wait.
    faults : LinkFaults, optional
        Pass every datagram through a faulty channel each way (out: stream 0, in: 1).
    control : SimControl, optional
        The control link (SIM_* parameters, hold), read at every step boundary.
    """

    def __init__(
        self,
        conn,
        sim: PlantSim,
        truth: TruthLogWriter,
        *,
        autopilot_sysid: int,
        stop: _StopRequested,
        faults: LinkFaults | None = None,
        control: SimControl | None = None,
    ) -> None:
        self.conn = conn
        self.control = control
        self.sim = sim
        self.truth = truth
        self.autopilot_sysid = autopilot_sysid
        self.stop = stop
        self.counts: Counter[str] = Counter()
        self._srtt_s: float | None = None
        self._rttvar_s = 0.0
        self._rto_s = RESEND_PERIOD_S  # until a round trip is measured (RFC 6298 (2.1))
        self.ignored_types: Counter[str] = Counter()
        # udpin learns the peer from its first datagram; other connection kinds know it.
        self.peer_heard = not getattr(conn, "udp_server", False)
        self._own = (conn.mav.srcSystem, conn.mav.srcComponent)
        self._seq = 0
        self._decoder = HilDecoder()
        self._pending: deque = deque()
        is_udpin = isinstance(conn, mavutil.mavudp) and conn.udp_server
        self._sock = conn.port if is_udpin else None
        self._clients: set | None = conn.clients if is_udpin else None
        self._pressure_alt_m = sim.scenario.origin_alt_m
        self._faults_out = self._faults_in = None
        if faults is not None and not faults.is_clean:
            self._faults_out, self._faults_in = faults.channel(0), faults.channel(1)

    # -- sending -----------------------------------------------------------------------------

    def pack(self, out: StepOutput) -> list[bytes]:
        """Encode the messages due for ``out`` once (each takes the next sequence number),
        from the fields of each: no message object."""
        bufs = []
        for msg in step_records(
            out,
            pressure_alt_m=self._pressure_alt_m,
            gps_disabled=self.control is not None and self.control.gps_disabled,
        ):
            bufs.append(
                encode(msg, seq=self._seq, system_id=self._own[0], component_id=self._own[1])
            )
            self._seq = (self._seq + 1) & 0xFF
        return bufs

    def send(self, bufs: list[bytes]) -> None:
        """Send one step's messages as one datagram (MAVLink over UDP allows several packets
        per datagram; pymavlink, MAVProxy and MAVSDK parse them all): a GNSS step's three
        messages cost one system call and one wake-up of the autopilot instead of three."""
        if not self.peer_heard or not bufs:
            return
        data = bufs[0] if len(bufs) == 1 else b"".join(bufs)
        if self._faults_out is None:
            self._send_datagram(data)
        else:
            for late in self._faults_out.transmit(data, time.monotonic()):
                self._send_datagram(late)
        self.counts["datagrams_sent"] += 1

    def _send_datagram(self, data: bytes) -> None:
        if self._clients is None:
            self.conn.write(data)
        else:
            # udpin: straight to every peer heard, as mavudp.write does without its per-call
            # clock reads; the plant's peers never time out (mavudp's default timeout 0).
            for address in self._clients:
                try:
                    self._sock.sendto(data, address)
                except OSError:
                    # ICMP "unreachable" from a peer gone away, or a full buffer: UDP is
                    # best effort, the lockstep resends.
                    self.counts["send_errors"] += 1

    # -- receiving ---------------------------------------------------------------------------

    def receive(self, deadline: float, *, block: bool = False):
        """The next usable message from the autopilot before ``deadline`` (monotonic), or None.

        Everything else is counted and dropped here. ``block`` (the lockstep's wait, udpin
        only): wait in one blocking read instead of a poll loop, see :meth:`_wait_datagram`.
        """
        pending = self._pending
        faults_in = self._faults_in
        while not self.stop.flag:
            if not pending and faults_in is not None:
                now = time.monotonic()
                for late in self._faults_out.due(now):
                    self._send_datagram(late)
                for late in faults_in.due(now):
                    pending.extend(self._decoder.decode(late))
                self.counts["malformed"] += self._decoder.bad_crc
                self._decoder.bad_crc = 0
            if not pending:
                if block and self._sock is not None:
                    data = self._wait_datagram(deadline)
                    if data is None:
                        return None
                    if not data:
                        continue
                else:
                    data = self.conn.recv()
                if not data:
                    if self.truth.pending:
                        # Idle until the answer comes: format a truth row meanwhile.
                        self.truth.write_pending()
                        continue
                    remaining = deadline - time.monotonic()
                    if remaining <= 0.0:
                        return None
                    self.conn.select(min(remaining, _POLL_S))
                    continue
                if faults_in is not None:
                    faults_in.push(data, time.monotonic())
                    continue
                pending.extend(self._decoder.decode(data))
                if self._decoder.bad_crc:
                    self.counts["malformed"] += self._decoder.bad_crc
                    self._decoder.bad_crc = 0
                continue
            msg = pending.popleft()
            mtype = msg.get_type()
            if mtype == "BAD_DATA":
                self.counts["malformed"] += 1
                continue
            src = (msg.get_srcSystem(), msg.get_srcComponent())
            if src[0] != self.autopilot_sysid or src == self._own:
                self.counts["foreign_system"] += 1
                continue
            self.peer_heard = True
            if mtype != "HIL_ACTUATOR_CONTROLS":
                self.ignored_types[mtype] += 1
                continue
            return msg
        return None

    def _wait_datagram(self, deadline: float) -> bytes | None:
        """One datagram from a peer, b"" to look again, None once ``deadline`` has passed.

        The lockstep waits here for every step, so the wait is one system call: a read that
        blocks for at most ``RECV_TIMEOUT_S`` (SO_RCVTIMEO), not a failed read, a select and a
        read: system calls are expensive (most of all in a VM), and this makes two per step
        with the send. A waiting truth row is formatted first, while the autopilot works;
        with a backlog of rows (after a pause) the read does not block.
        """
        sock = self._sock
        truth = self.truth
        flags = 0
        if truth.pending:
            truth.write_pending()
            if truth.pending:
                flags = socket.MSG_DONTWAIT
        try:
            data, address = sock.recvfrom(65535, flags)
        except (BlockingIOError, InterruptedError, ConnectionRefusedError):
            # timed out (EAGAIN), a signal, or an ICMP "unreachable" from a peer gone away
            return b"" if time.monotonic() < deadline else None
        self._clients.add(address)
        return data

    def _decode(self, msg):
        try:
            return decode_actuator_controls(msg)
        except ActuatorControlsError:
            self.counts["invalid_controls"] += 1
            return None

    # -- the two modes -----------------------------------------------------------------------

    def wait_for_peer(self) -> bool:
        """Block until the autopilot has been heard; False if stopped first."""
        while not self.peer_heard and not self.stop.flag:
            msg = self.receive(time.monotonic() + RESEND_PERIOD_S)
            if msg is not None:
                self.counts["controls_before_start"] += 1
        return not self.stop.flag

    def run_lockstep(self, out: StepOutput, end_usec: int | None) -> None:
        """Lockstep until stopped or ``end_usec`` [us] is reached."""
        if self._sock is not None:
            # The waits of :meth:`_wait_datagram`: blocking reads that time out.
            self._sock.setblocking(True)
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO, _RECV_TIMEOUT)
        sim = self.sim
        control = self.control
        command = (0.0, 0.0)
        last_sent_usec, bufs = -1, []
        while not self.stop.flag:
            if end_usec is not None and out.time_usec >= end_usec:
                return
            if control is not None:
                control.poll(out.time_usec)
                if control.holds(last_sent_usec) and not self._hold(out, last_sent_usec, bufs):
                    return  # stopped while holding
            bufs = self.pack(out)
            self.send(bufs)
            if out.imu is not None:
                answer = self._await_answer(out.imu.time_usec, bufs)
                if answer is None:
                    return  # stopped while waiting
                command = answer
            last_sent_usec = out.time_usec
            out = sim.step_commands(*command)
            self.counts["steps"] += 1
            self.truth.write(sim)

    def _hold(self, out: StepOutput, last_sent_usec: int, bufs: list[bytes]) -> bool:
        """Hold before sending ``out`` while the control link says so (SIM_CMD_RUN_UNTIL);
        False if stopped meanwhile. The truth so far is flushed first (the session reads it),
        and the last step's bytes go out again every RESEND_PERIOD_S: the autopilot answers
        a repeated step with the answer it gave, and knows its plant is alive."""
        control = self.control
        self.truth.flush()
        control.held_at(last_sent_usec)
        resend_at = time.monotonic() + RESEND_PERIOD_S
        waits = [control.sock] if self._sock is None else [control.sock, self._sock]
        while not self.stop.flag:
            timeout = max(0.0, min(RECV_TIMEOUT_S, resend_at - time.monotonic()))
            if self._sock in select.select(waits, [], [], timeout)[0]:
                self._drop_held_answers()
            control.poll(out.time_usec)
            if not control.holds(last_sent_usec):
                return True
            control.held_at(last_sent_usec)  # a repeated request
            if time.monotonic() >= resend_at:
                self.send(bufs)
                self.counts["hold_resends"] += 1
                resend_at = time.monotonic() + RESEND_PERIOD_S
        return False

    def _drop_held_answers(self) -> None:
        """Read and drop what the autopilot sent while the plant holds (its answers to the
        repeated step), so that a long hold does not fill the socket's buffer."""
        while True:
            try:
                _, address = self._sock.recvfrom(65535, socket.MSG_DONTWAIT)
            except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                return
            self._clients.add(address)
            self.counts["answers_while_held"] += 1

    def _await_answer(self, time_usec: int, bufs: list[bytes]) -> tuple[float, float] | None:
        sent = time.monotonic()
        deadline, stall_at, resent = sent + self._rto_s, sent + RESEND_PERIOD_S, False
        while not self.stop.flag:
            msg = self.receive(deadline, block=True)
            if msg is None:
                now = time.monotonic()
                if now >= deadline:
                    self.send(bufs)
                    self.counts["resends"] += 1
                    resent = True
                    self._rto_s = min(2.0 * self._rto_s, RESEND_PERIOD_S)
                    deadline = now + self._rto_s
                if now >= stall_at and self.control is not None:
                    # read (and acknowledged) while the autopilot pauses the lockstep;
                    # a change still applies from the next step
                    self.control.poll(time_usec + round(self.sim.h_s * 1e6))
                    self.control.stalled(time_usec)
                    stall_at = now + RESEND_PERIOD_S
                continue
            cmd = self._decode(msg)
            if cmd is None:
                continue
            if cmd.time_usec < time_usec:
                self.counts["stale_controls"] += 1
            elif cmd.time_usec > time_usec:
                self.counts["future_controls"] += 1
            elif not cmd.lockstep:
                self.counts["controls_without_lockstep_flag"] += 1
            else:
                if not resent:
                    self._round_trip(time.monotonic() - sent)
                return cmd.c_left, cmd.c_right
        return None

    def _round_trip(self, rtt_s: float) -> None:
        """RFC 6298 (2.2)-(2.3): the smoothed round trip and its deviation, and from them the
        wait before a resend."""
        if self._srtt_s is None:
            self._srtt_s, self._rttvar_s = rtt_s, 0.5 * rtt_s
        else:
            self._rttvar_s = 0.75 * self._rttvar_s + 0.25 * abs(self._srtt_s - rtt_s)
            self._srtt_s = 0.875 * self._srtt_s + 0.125 * rtt_s
        rto_s = self._srtt_s + 4.0 * self._rttvar_s
        self._rto_s = min(max(rto_s, RESEND_MIN_S), RESEND_PERIOD_S)

    def run_realtime(self, out: StepOutput, speed: float, end_usec: int | None) -> None:
        """Step on the wall clock at ``speed`` x real time until stopped or ``end_usec``."""
        from plant.sim import command_is_stale  # the core, loaded once the socket was bound

        sim = self.sim
        wall_per_step = sim.h_s / speed
        start = time.monotonic()
        command = (0.0, 0.0)
        last_command_usec: int | None = None
        k = 0
        while not self.stop.flag:
            if end_usec is not None and out.time_usec >= end_usec:
                return
            self.send(self.pack(out))
            k += 1
            target = start + k * wall_per_step
            while True:
                msg = self.receive(target)
                if msg is None:
                    break
                cmd = self._decode(msg)
                if cmd is None:
                    continue
                if cmd.time_usec > sim.time_usec:
                    self.counts["future_controls"] += 1
                    continue
                command = (cmd.c_left, cmd.c_right)
                last_command_usec = sim.time_usec
            if self.stop.flag:
                return
            stale = command_is_stale(last_command_usec, sim.time_usec)
            if stale and last_command_usec is not None:
                self.counts["stale_command_steps"] += 1
            out = sim.step_commands(*((0.0, 0.0) if stale else command))
            self.counts["steps"] += 1
            self.truth.write(sim)

    def report(self) -> str:
        parts = [f"{k}={v}" for k, v in sorted(self.counts.items())]
        if self.ignored_types:
            ignored = ",".join(f"{k}:{v}" for k, v in sorted(self.ignored_types.items()))
            parts.append(f"ignored_types={ignored}")
        return f"otter-plant: t={self.sim.time_s:.3f} s " + " ".join(parts)


def open_control(args: argparse.Namespace) -> SimControl | None:
    """The control link of ``--control`` (None without it), held at the first step with
    ``--hold``.

    Raises
    ------
    ControlUrlError, OSError
        A bad URL, or a port that cannot be bound.
    """
    if args.control is None:
        return None
    control = SimControl(args.control, system_id=args.system_id, component_id=args.component_id)
    if args.hold:
        control.limit_usec = 0
    return control


def _parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="otter-plant", description="Otter USV plant simulator (MAVLink HIL over UDP)."
    )
    parser.add_argument(
        "--listen",
        default="udpin:127.0.0.1:4560",
        help="pymavlink connection URL (default udpin:127.0.0.1:4560)",
    )
    parser.add_argument(
        "--scenario",
        type=Path,
        default=DEFAULT_SCENARIO,
        help=f"scenario TOML file (default {DEFAULT_SCENARIO})",
    )
    parser.add_argument("--seed", type=int, default=None, help="override the scenario seed (>= 0)")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument(
        "--lockstep",
        action="store_true",
        default=True,
        help="lockstep with the autopilot (default)",
    )
    mode.add_argument(
        "--speed", type=float, default=None, help="real-time factor X > 0 instead of lockstep"
    )
    parser.add_argument("--truth-log", type=Path, default=None, help="truth CSV, every step")
    parser.add_argument(
        "--obstacle-log",
        type=Path,
        default=None,
        help="obstacle CSV (t,index,north,east,radius): every obstacle at t = 0, the moving "
        "ones every step",
    )
    parser.add_argument(
        "--duration", type=float, default=None, help="stop after S simulated seconds"
    )
    parser.add_argument("--system-id", type=int, default=1, help="plant MAVLink system id (1)")
    parser.add_argument(
        "--component-id",
        type=int,
        default=PLANT_COMPONENT_ID,
        help=f"plant MAVLink component id ({PLANT_COMPONENT_ID}, MAV_COMP_ID_IMU)",
    )
    parser.add_argument(
        "--autopilot-system-id", type=int, default=1, help="accept messages from this system (1)"
    )
    parser.add_argument(
        "--control",
        default=None,
        metavar="udpin:HOST:PORT",
        help="control link (lockstep): SIM_* parameters at run time (SIM_GPS_DISABLE) and a "
        "hold at a simulated time, see plant.sim_control",
    )
    parser.add_argument(
        "--hold",
        action="store_true",
        help="with --control: start held after the first step, until the control link grants "
        "simulated time",
    )
    add_link_faults_option(parser, links=())
    add_cpu_option(parser)
    args = parser.parse_args(argv)
    try:
        args.faults = LinkFaults.parse(args.link_faults[-1]) if args.link_faults else None
    except LinkFaultsError as err:
        parser.error(str(err))
    if args.speed is not None and not (math.isfinite(args.speed) and args.speed > 0.0):
        parser.error(f"--speed: expected a real-time factor > 0, got {args.speed!r}")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration >= 0.0):
        parser.error(f"--duration: expected seconds >= 0, got {args.duration!r}")
    if args.seed is not None and args.seed < 0:
        parser.error(f"--seed: expected an integer >= 0, got {args.seed!r}")
    for name in ("system_id", "component_id", "autopilot_system_id"):
        value = getattr(args, name)
        if not 1 <= value <= 255:
            parser.error(f"--{name.replace('_', '-')}: expected 1..255, got {value!r}")
    if args.control is not None and args.speed is not None:
        parser.error("--control: lockstep only (a real-time plant does not hold)")
    if args.hold and args.control is None:
        parser.error("--hold needs --control")
    if args.component_id == mavutil.mavlink.MAV_COMP_ID_AUTOPILOT1:
        parser.error("--component-id: 1 is the autopilot's; the plant must not claim it")
    return args


def main(argv: list[str] | None = None) -> int:
    """Run the plant; returns the exit status (0 clean stop, 2 bad arguments/scenario)."""
    args = _parse_args(argv)
    try:
        pin_to_cpu(args.cpu)
    except CpuPinningError as exc:
        print(f"otter-plant: {exc}", file=sys.stderr)
        return 2
    try:
        scenario = load_scenario(args.scenario)
        if args.seed is not None:
            scenario = scenario.with_overrides(seed=args.seed)
    except ScenarioError as exc:
        print(f"otter-plant: {exc}", file=sys.stderr)
        return 2
    try:
        control = open_control(args)
    except (ControlUrlError, OSError) as exc:
        print(f"otter-plant: {exc}", file=sys.stderr)
        return 2
    # Bound before the core loads: an autopilot's first HEARTBEAT waits in the socket.
    conn = mavutil.mavlink_connection(
        args.listen,
        source_system=args.system_id,
        source_component=args.component_id,
        dialect="common",
    )
    provide_blas_modules()  # before the core's kernels load: see plant.numba_blas
    from plant.sim import PlantSim

    sim = PlantSim(scenario)
    out = sim.initial_output

    stop = _StopRequested()
    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    truth = TruthLogWriter(
        args.truth_log,
        obstacle_log=open_obstacle_log(args.obstacle_log, sim.world),
        impact=scenario.dock is not None,
    )
    link = PlantLink(
        conn,
        sim,
        truth,
        autopilot_sysid=args.autopilot_system_id,
        stop=stop,
        faults=args.faults,
        control=control,
    )
    end_usec = None if args.duration is None else round(args.duration * 1e6)
    try:
        truth.write(sim)
        if link.wait_for_peer():
            if args.speed is None:
                link.run_lockstep(out, end_usec)
            else:
                link.run_realtime(out, args.speed, end_usec)
    finally:
        truth.close()
        conn.close()
        if control is not None:
            control.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        print(link.report(), file=sys.stderr)
    return 0


def run() -> NoReturn:
    """The ``otter-plant`` command: :func:`main`, its files closed, then out without the
    interpreter's teardown (:func:`plant.program_exit.exit_program`)."""
    exit_program(main())


if __name__ == "__main__":
    run()
