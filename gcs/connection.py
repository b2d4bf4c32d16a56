"""The ground station's MAVLink link to one vehicle, and the loop that runs pure cores over it.

The shell half of the ground station (docs/design.md, "pure cores, thin shells"): the protocol
cores (:class:`gcs.mission_client.MissionClient`, :class:`gcs.parameter_client.ParameterClient`,
:class:`gcs.run_sequence.RunSequence`) decide what to send; this module owns the socket, the
wall clock and the log. It follows what pymavlink and MAVProxy do (one connection factory
taking a URL: ``udpin:HOST:PORT`` to wait for a vehicle that sends to us, ``udpout:HOST:PORT``
to talk to a vehicle that listens) and what the MAVLink heartbeat service asks of a ground
station (https://mavlink.io/en/services/heartbeat.html): our own HEARTBEAT (MAV_TYPE_GCS) at
1 Hz of wall clock, so the vehicle's GCS failsafe sees us and a ``udpin`` vehicle learns our
address.

Every wait has a deadline on ``time.monotonic()``; every message received (and every one
sent, as MAVProxy's logs do, so a log shows the uploaded mission) goes to the optional
``.tlog`` with its wall-clock time (:mod:`gcs.tlog`).

A UDP datagram is parsed whole (a frame cut short is dropped, not completed with the next
datagram's bytes), and a frame received twice (same sender, sequence number and checksum)
is passed on once.

Two optional layers under the connection: ``link_faults`` passes every datagram sent and
received through a seeded faulty channel (:mod:`plant.link_faults`, ``--link-faults``), and
``signing_key`` signs everything we send with MAVLink 2 signing and accepts from the vehicle
only what is signed with the same key (as MAVProxy's ``signing key`` does).
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"  # before pymavlink is imported: MAVLink 2 framing
# mavutil loads this dialect when imported ("all" by default, by far the largest); every
# connection here asks for "common".
os.environ.setdefault("MAVLINK_DIALECT", "common")

import math
import socket
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from types import TracebackType

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from autopilot.vehicle.mission_transfer import Outgoing
from gcs.mission_client import ClearDone, DownloadDone, MissionClient, UploadDone
from gcs.parameter_client import ClientStep, ParameterClient, ParameterResult
from gcs.statustext import StatusTextAssembler
from gcs.tlog import TlogWriter
from plant.hil_wire import drop_partial_frame, use_checked_signatures
from plant.link_faults import LinkFaults
from plant.repeated_frames import RepeatedFrames

__all__ = [
    "CommandRefusedError",
    "LinkError",
    "OperationTimeoutError",
    "VehicleConnection",
    "VehicleUnreachable",
    "describe_command_result",
]

#: Our HEARTBEAT period [s of wall clock] (heartbeat service: 1 Hz).
HEARTBEAT_PERIOD_S = 1.0
#: Period of the cores' tick() while driving [s of wall clock].
TICK_PERIOD_S = 0.02
#: Receive buffer asked for on a UDP link [bytes] (the kernel grants at most net.core.rmem_max).
RECEIVE_BUFFER_BYTES = 8 << 20
#: MAV_CMD_COMPONENT_ARM_DISARM param2 that overrides the pre-arm checks (ArduPilot, PX4).
FORCE_ARM_MAGIC = 21196.0

#: What a ground station with a key accepts unsigned from a vehicle (MAVProxy: radio status).
_GCS_UNSIGNED_ALLOWED = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS})

#: What a driven core does with one received message (msg) or a timer tick (None).
CoreStep = Callable[[mavlink.MAVLink_message | None, float], Iterable[mavlink.MAVLink_message]]


class LinkError(ConnectionError):
    """The link itself cannot be opened (bad URL, port in use)."""


class VehicleUnreachable(ConnectionError):  # noqa: N818 - the name the brief gives
    """No HEARTBEAT from the vehicle within the deadline."""


class OperationTimeoutError(TimeoutError):
    """A driven operation did not finish within its wall-clock deadline."""


class CommandRefusedError(RuntimeError):
    """The vehicle answered a command with a COMMAND_ACK other than ACCEPTED.

    Attributes
    ----------
    command : int
        The MAV_CMD.
    result : int
        The MAV_RESULT.
    """

    def __init__(self, command: int, result: int, statustext: str | None = None) -> None:
        text = (
            f"vehicle refused {_enum_name('MAV_CMD', command)}: {describe_command_result(result)}"
        )
        if statustext:
            text += f" - vehicle says: {statustext}"
        super().__init__(text)
        self.command = command
        self.result = result


def _enum_name(enum: str, value: int) -> str:
    entry = mavlink.enums[enum].get(value)
    return entry.name if entry is not None else f"{enum} {value}"


def describe_command_result(result: int) -> str:
    """``"MAV_RESULT_TEMPORARILY_REJECTED (Command is valid, but cannot be executed at this
    time)"``: the name and first sentence from pymavlink's enums."""
    entry = mavlink.enums["MAV_RESULT"].get(result)
    if entry is None:
        return f"MAV_RESULT {result} (unknown code)"
    # the first sentence says it; the rest of pymavlink's text is advice for implementers
    first = entry.description.strip().split(". ")[0].rstrip(".")
    return f"{entry.name} ({first})"


def _open_link(url: str, system_id: int, component_id: int) -> mavutil.mavfile:
    """pymavlink's link for ``url`` under our ids, with a receive buffer of
    RECEIVE_BUFFER_BYTES on a socket.

    Raises
    ------
    LinkError
        ``url`` cannot be opened.
    """
    try:
        link = mavutil.mavlink_connection(
            url,
            source_system=system_id,
            source_component=component_id,
            dialect="common",
            autoreconnect=False,
        )
    except (OSError, ValueError, AttributeError, IndexError) as err:
        # pymavlink raises whatever its URL split or socket call raised
        raise LinkError(f"cannot open link {url!r}: {err}") from err
    port = getattr(link, "port", None)
    if isinstance(port, socket.socket):
        # Lockstep telemetry comes many times faster than real time, and some of the run's
        # figures (chi_d) are computed from it: a ground station that loses the CPU for a
        # moment must find it still queued, not dropped (the kernel caps this at rmem_max).
        port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
    return link


class VehicleConnection:
    """A MAVLink 2 link from this ground station to one vehicle.

    Parameters
    ----------
    url : str
        pymavlink connection string: ``udpin:HOST:PORT`` (bind; the vehicle sends to us),
        ``udpout:HOST:PORT`` (the vehicle listens there), ``tcp:HOST:PORT``, a serial device.
    system_id, component_id : int
        Our MAVLink identity, 1..255 / 0..255 (255/190: MAV_COMP_ID_MISSIONPLANNER).
    target_system, target_component : int
        The vehicle's autopilot (1/1).
    tlog_path : pathlib.Path, optional
        Log every message received and sent to this ``.tlog``.
    heartbeat_period_s : float
        Our HEARTBEAT period [s of wall clock], > 0.
    link_faults : LinkFaults, optional
        Simulate a poor radio under the connection (datagrams out: stream 0, in: stream 1).
    signing_key : bytes, optional
        32-byte MAVLink 2 secret key: sign what we send; accept only signed messages.

    Raises
    ------
    LinkError
        The URL cannot be opened (unknown form, port already in use, ...).
    """

    def __init__(
        self,
        url: str,
        *,
        system_id: int = 255,
        component_id: int = mavlink.MAV_COMP_ID_MISSIONPLANNER,
        target_system: int = 1,
        target_component: int = mavlink.MAV_COMP_ID_AUTOPILOT1,
        tlog_path: Path | None = None,
        heartbeat_period_s: float = HEARTBEAT_PERIOD_S,
        link_faults: LinkFaults | None = None,
        signing_key: bytes | None = None,
    ) -> None:
        for label, value, low in (
            ("system_id", system_id, 1),
            ("component_id", component_id, 0),
            ("target_system", target_system, 1),
            ("target_component", target_component, 0),
        ):
            if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= 255:
                raise ValueError(f"{label}: expected an integer {low}..255, got {value!r}")
        if not (math.isfinite(heartbeat_period_s) and heartbeat_period_s > 0):
            raise ValueError(f"heartbeat_period_s: expected > 0 s, got {heartbeat_period_s!r}")
        self.url = url
        self.system_id = system_id
        self.component_id = component_id
        self.target_system = target_system
        self.target_component = target_component
        self.heartbeat_period_s = heartbeat_period_s
        self.received = 0
        self.bad_data = 0
        self._repeated = RepeatedFrames()
        self.last_statustext: str | None = None
        self._statustexts = StatusTextAssembler()
        self.last_heartbeat: mavlink.MAVLink_heartbeat_message | None = None
        self._link = _open_link(url, system_id, component_id)
        if signing_key is not None:
            self._sign(signing_key)
        self._faults = None
        if link_faults is not None and not link_faults.is_clean:
            self._install_faults(link_faults)
        self._datagrams = isinstance(self._link, mavutil.mavudp)
        if self._datagrams:
            self._parse_whole_datagrams()
        self._tlog: TlogWriter | None = None
        if tlog_path is not None:
            try:
                self._tlog = TlogWriter(tlog_path)
            except OSError as err:
                self._link.close()
                raise LinkError(f"cannot create tlog {tlog_path}: {err}") from err
        self._next_heartbeat_s = time.monotonic()
        self._closed = False

    def _sign(self, key: bytes) -> None:
        """MAVLink 2 signing with ``key`` (32 bytes): every message out signed, only the
        _GCS_UNSIGNED_ALLOWED ones taken unsigned."""
        self._link.setup_signing(
            key,
            sign_outgoing=True,
            allow_unsigned_callback=lambda _mav, msg_id: msg_id in _GCS_UNSIGNED_ALLOWED,
            link_id=0,
        )
        use_checked_signatures(self._link.mav)

    def _install_faults(self, faults: LinkFaults) -> None:
        """Put the faulty channels between pymavlink and its socket (its recv and write)."""
        link = self._link
        outbound, inbound = faults.channel(0), faults.channel(1)
        raw_recv, raw_write = link.recv, link.write
        ready: list[bytes] = []

        def write(buf: bytes) -> None:
            for data in outbound.transmit(bytes(buf), time.monotonic()):
                raw_write(data)

        def recv(n: int | None = None) -> bytes:
            now = time.monotonic()
            for data in outbound.due(now):
                raw_write(data)
            if not ready:
                data = raw_recv()
                if data:
                    inbound.push(bytes(data), now)
                ready.extend(inbound.due(now))
            return ready.pop(0) if ready else b""

        link.recv, link.write = recv, write
        self._faults = (outbound, inbound)

    def _parse_whole_datagrams(self) -> None:
        """Let pymavlink's stream parser finish one datagram before it reads the next.

        A UDP datagram carries whole frames. pymavlink appends each datagram to what is
        left of the last, so a frame whose length byte was corrupted would swallow the
        frames of the datagrams after it; with this, :meth:`recv` drops such a remainder.
        """
        link = self._link
        raw_recv = link.recv

        def recv(n: int | None = None) -> bytes:
            return b"" if link.mav.buf_len() else raw_recv(n)

        link.recv = recv

    @property
    def signing_refused(self) -> int:
        """Messages refused by signing (unsigned, another key, replayed); 0 without a key."""
        return self._link.mav.signing.reject_count

    def _next_fault_due_s(self) -> float | None:
        if self._faults is None:
            return None
        times = [t for t in (c.next_due_s for c in self._faults) if t is not None]
        return min(times) if times else None

    # ------------------------------------------------------------------ lifetime
    def __enter__(self) -> VehicleConnection:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        """Close the socket and the tlog; closing twice is allowed."""
        if self._closed:
            return
        self._closed = True
        try:
            self._link.close()
        finally:
            if self._tlog is not None:
                self._tlog.close()

    @property
    def local_port(self) -> int:
        """The UDP port our socket is bound to (``udpin:127.0.0.1:0`` lets the kernel pick a
        free one, which nobody else can take between choosing and binding it)."""
        return int(self._link.port.getsockname()[1])

    def fileno(self) -> int:
        """The socket's file descriptor (for ``select`` beside other sockets)."""
        return self._link.port.fileno()

    @property
    def target(self) -> tuple[int, int]:
        """(system, component) of the vehicle's autopilot."""
        return (self.target_system, self.target_component)

    def is_from_vehicle(self, msg: mavlink.MAVLink_message) -> bool:
        """True if ``msg`` was sent by the target autopilot."""
        return (msg.get_srcSystem(), msg.get_srcComponent()) == self.target

    # ------------------------------------------------------------------ send / receive
    def send(self, msg: mavlink.MAVLink_message) -> None:
        """Pack ``msg`` with our identity and send it (and log it)."""
        self._link.mav.send(msg)
        if self._tlog is not None:
            self._tlog.write(msg, time.time_ns() // 1000)

    def send_all(self, messages: Iterable[mavlink.MAVLink_message]) -> None:
        """Send each message in order."""
        for msg in messages:
            self.send(msg)

    def send_heartbeat(self) -> None:
        """Our HEARTBEAT now (MAV_TYPE_GCS, no autopilot)."""
        self.send(
            mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_GCS,
                mavlink.MAV_AUTOPILOT_INVALID,
                0,
                0,
                mavlink.MAV_STATE_ACTIVE,
                3,
            )
        )

    def service(self) -> None:
        """Send our HEARTBEAT if it is due (called by every wait of this class)."""
        now = time.monotonic()
        if now >= self._next_heartbeat_s:
            self.send_heartbeat()
            # no burst after a long pause: the next one is a period from now
            self._next_heartbeat_s = max(self._next_heartbeat_s + self.heartbeat_period_s, now)

    @property
    def duplicates(self) -> int:
        """Copies of the vehicle's frames that the link repeated, dropped by :meth:`recv`."""
        return self._repeated.repeats

    def recv(self, timeout_s: float) -> mavlink.MAVLink_message | None:
        """The next message from any sender, or None after ``timeout_s`` [s] of wall clock.

        Corrupt packets (pymavlink's BAD_DATA) are counted in ``bad_data`` and skipped, and
        so are copies of a frame just heard (``duplicates``, :mod:`plant.repeated_frames`).
        Our HEARTBEAT keeps going out while waiting.
        """
        deadline = time.monotonic() + max(timeout_s, 0.0)
        while True:
            self.service()
            msg = self._link.recv_msg()
            if msg is not None:
                if msg.get_type() == "BAD_DATA":
                    self.bad_data += 1
                    continue
                if self._repeated.heard_before(msg, time.monotonic()):
                    continue
                self.received += 1
                if self._tlog is not None:
                    self._tlog.write(msg, time.time_ns() // 1000)
                if msg.get_type() == "STATUSTEXT" and self.is_from_vehicle(msg):
                    text = self._statustexts.add(msg)
                    if text is not None:
                        self.last_statustext = text
                return msg
            if self._datagrams and self._link.mav.buf_len():
                drop_partial_frame(self._link.mav)
                self.bad_data += 1
                continue
            now = time.monotonic()
            if now >= deadline:
                return None
            wait = min(deadline, self._next_heartbeat_s) - now
            fault_due = self._next_fault_due_s()
            if fault_due is not None:
                wait = min(wait, fault_due - now)
            self._link.select(max(wait, 0.0))

    def wait_heartbeat(self, timeout_s: float) -> mavlink.MAVLink_message:
        """Wait for the vehicle's HEARTBEAT.

        Parameters
        ----------
        timeout_s : float
            Longest wait [s of wall clock], >= 0.

        Raises
        ------
        VehicleUnreachable
            No HEARTBEAT from target_system/target_component within ``timeout_s``.
        """
        deadline = time.monotonic() + timeout_s
        next_request = time.monotonic()
        while True:
            now = time.monotonic()
            if now >= next_request:
                # Ask for it rather than wait up to a period for the next one (REQUEST_MESSAGE
                # may name any message); on a udpin link this goes out once a peer was heard.
                self.service()
                self.send(self._request_heartbeat())
                next_request = now + self.heartbeat_period_s
            remaining = deadline - now
            if remaining <= 0:
                refused = self.signing_refused
                raise VehicleUnreachable(
                    f"no HEARTBEAT from system {self.target_system} on {self.url} within "
                    f"{timeout_s:g} s: "
                    + (
                        f"{refused} messages refused, unsigned or signed with another key: "
                        "does the vehicle have the same signing key?"
                        if refused
                        else "is otter-autopilot running and sending there?"
                    )
                )
            msg = self.recv(min(remaining, next_request - now))
            if msg is not None and msg.get_type() == "HEARTBEAT" and self.is_from_vehicle(msg):
                self.last_heartbeat = msg
                return msg

    def _request_heartbeat(self) -> mavlink.MAVLink_command_long_message:
        return mavlink.MAVLink_command_long_message(
            self.target_system,
            self.target_component,
            mavlink.MAV_CMD_REQUEST_MESSAGE,
            0,
            float(mavlink.MAVLINK_MSG_ID_HEARTBEAT),
            0,
            0,
            0,
            0,
            0,
            0,
        )

    # ------------------------------------------------------------------ running cores
    def drive(
        self,
        core_step: CoreStep,
        done: Callable[[], bool],
        timeout_s: float,
        *,
        what: str = "operation",
        tick_s: float = TICK_PERIOD_S,
    ) -> None:
        """Run a pure core against the link until ``done()`` or the deadline.

        Parameters
        ----------
        core_step : callable (msg or None, now_s) -> iterable of messages
            Called with each received message (the core's ``handle``) and with None every
            ``tick_s`` (its ``tick``); ``now_s`` is ``time.monotonic()``. What it returns
            is sent at once. The caller has sent the core's ``start`` output already.
        done : callable () -> bool
            True once the core has finished.
        timeout_s : float
            Wall-clock limit [s] (the cores have their own protocol timeouts; this is
            the backstop).
        what : str
            Named in the timeout error.
        tick_s : float
            Tick period [s], > 0.

        Raises
        ------
        OperationTimeoutError
            ``done()`` still False after ``timeout_s``.
        """
        start = time.monotonic()
        deadline = start + timeout_s
        next_tick = start
        while not done():
            now = time.monotonic()
            if now >= deadline:
                raise OperationTimeoutError(f"{what}: not finished within {timeout_s:g} s")
            if now >= next_tick:
                self.send_all(core_step(None, now))
                next_tick = max(next_tick + tick_s, now)
                continue
            msg = self.recv(min(next_tick, deadline) - now)
            if msg is not None:
                self.send_all(core_step(msg, time.monotonic()))

    def run_mission_operation(
        self, client: MissionClient, start: Sequence[Outgoing], timeout_s: float = 120.0
    ) -> UploadDone | DownloadDone | ClearDone:
        """Send a MissionClient's ``start_*`` output and drive it to its result.

        Raises
        ------
        gcs.mission_client.MissionTransferError
            The vehicle refused, or stopped answering (the client's retries).
        OperationTimeoutError
            The backstop ``timeout_s`` [s] passed.
        """

        def step(msg: mavlink.MAVLink_message | None, now_s: float) -> list:
            out = client.tick(now_s) if msg is None else client.handle(msg, now_s)
            return [o.message for o in out]

        self.send_all(o.message for o in start)
        self.drive(step, lambda: client.finished, timeout_s, what="mission transfer")
        return client.result()

    def run_parameter_operation(
        self, client: ParameterClient, start: ClientStep, timeout_s: float = 120.0
    ) -> ParameterResult:
        """Send a ParameterClient's ``start_*`` step and drive it to its result.

        Returns
        -------
        ParameterResult
            DONE, REFUSED, FAILED or TIMEOUT (the caller decides what each means).

        Raises
        ------
        OperationTimeoutError
            The backstop ``timeout_s`` [s] passed.
        """
        finished: list[ParameterResult] = []
        if start.finished is not None:
            return start.finished

        def step(msg: mavlink.MAVLink_message | None, now_s: float) -> tuple:
            result = client.tick(now_s) if msg is None else client.handle(msg, now_s)
            if result.finished is not None:
                finished.append(result.finished)
            return result.send

        self.send_all(start.send)
        self.drive(step, lambda: bool(finished), timeout_s, what="parameter transfer")
        return finished[0]

    def command(
        self,
        command: int,
        params: Sequence[float] = (),
        *,
        timeout_s: float = 1.0,
        retries: int = 8,
    ) -> int:
        """Send COMMAND_LONG and return the MAV_RESULT of its COMMAND_ACK.

        Re-sent with ``confirmation`` incremented (command protocol) after each ``timeout_s``
        [s] without an ACK, ``retries`` times (8: at 30 % loss each way half the round
        trips fail, and 9 tries lose 2 commands in 1000).

        Parameters
        ----------
        command : int
            MAV_CMD.
        params : sequence of up to 7 floats
            param1..param7 (missing ones are 0).

        Raises
        ------
        OperationTimeoutError
            No COMMAND_ACK for ``command`` after all retries.
        """
        if len(params) > 7:
            raise ValueError(f"params: expected at most 7 values, got {len(params)}")
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        for confirmation in range(retries + 1):
            self.send(
                mavlink.MAVLink_command_long_message(
                    self.target_system, self.target_component, command, confirmation, *p
                )
            )
            deadline = time.monotonic() + timeout_s
            while (remaining := deadline - time.monotonic()) > 0:
                msg = self.recv(remaining)
                if (
                    msg is not None
                    and msg.get_type() == "COMMAND_ACK"
                    and self.is_from_vehicle(msg)
                    and msg.command == command
                ):
                    return int(msg.result)
        raise OperationTimeoutError(
            f"no COMMAND_ACK for {_enum_name('MAV_CMD', command)} from system "
            f"{self.target_system} after {retries + 1} tries of {timeout_s:g} s"
        )

    def command_accepted(
        self,
        command: int,
        params: Sequence[float] = (),
        *,
        timeout_s: float = 1.0,
        retries: int = 8,
    ) -> None:
        """:meth:`command`, raising :class:`CommandRefusedError` unless the ACK is ACCEPTED.

        The refusal names the vehicle's STATUSTEXT if one follows the ACK within 0.2 s
        (the autopilot explains a refusal that way).
        """
        self.last_statustext = None
        result = self.command(command, params, timeout_s=timeout_s, retries=retries)
        if result != mavlink.MAV_RESULT_ACCEPTED:
            deadline = time.monotonic() + 0.2
            while self.last_statustext is None and (left := deadline - time.monotonic()) > 0:
                self.recv(left)
            raise CommandRefusedError(command, result, self.last_statustext)
