"""The plant's control link: SIM_* parameters and a simulated-time hold, over MAVLink.

ArduPilot's SITL takes its faults as SIM_* parameters at run time (``SIM_GPS_DISABLE`` 1 and
the GPS falls silent; its autotest sets them with ``set_parameter``). ``otter-plant
--control udpin:HOST:PORT`` gives the plant process the same input, on a MAVLink 2 link of
its own beside the HIL link (the autopilot never sees it), sent from and to the plant's
identity (system 1, component 200):

- the parameter protocol for the plant's parameters (:data:`SIM_PARAMETERS`): PARAM_SET is
  answered with PARAM_VALUE (the value now in force; a refused value echoes the old one),
  PARAM_REQUEST_READ and PARAM_REQUEST_LIST with PARAM_VALUE. ``SIM_GPS_DISABLE`` 1 drops
  the GNSS/INS messages (HIL_GPS and ATTITUDE) of every step sent from then on, as a scenario
  outage does; 0 brings them back;
- ``COMMAND_LONG`` :data:`SIM_CMD_RUN_UNTIL` (MAV_CMD_USER_1, a user command of the MAVLink
  command set): param1 whole seconds and param2 microseconds of a simulated time G [s + us],
  or param1 = -1 to run freely again. The plant sends no new step once the last step it sent
  (and the autopilot answered) is at or past G: it holds there. It answers COMMAND_ACK
  IN_PROGRESS at once, and once it holds SYSTEM_TIME (``time_unix_usec`` = the simulated time
  of that last step [us], ``time_boot_ms`` the same in ms) followed by COMMAND_ACK ACCEPTED.
  While the autopilot withholds its answer to a step short of G (its lockstep pause), every
  resend of that step is reported the same way but with IN_PROGRESS: SYSTEM_TIME of the
  step waiting for its answer, then COMMAND_ACK IN_PROGRESS.
  While it holds it sends that step's bytes again every RESEND_PERIOD_S (wall), as a lockstep
  plant does while it waits, so the autopilot knows its plant is alive.

Determinism. A change takes effect at a step boundary: SIM_GPS_DISABLE applies to the first
step the plant sends after reading it. A ground station that sets it while the plant holds at
G (the SITL session does, :mod:`gcs.sitl_links`) therefore puts it at the step after G, the
same step in every run. Each change is written to stderr with the simulated time of the first
step it applies to (``otter-plant: t=12.340 s SIM_GPS_DISABLE 1``), for a test to check.
"""

from __future__ import annotations

import math
import os
import socket
import sys
from collections.abc import Callable
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink

from plant.hil_wire import drop_partial_frame, encode

#: MAV_CMD_USER_1: hold the plant once it has sent the step at or after a simulated time.
SIM_CMD_RUN_UNTIL = mavlink.MAV_CMD_USER_1
#: The plant's parameters: name -> (default, minimum, maximum, description).
SIM_PARAMETERS: dict[str, tuple[float, float, float, str]] = {
    "SIM_GPS_DISABLE": (
        0.0,
        0.0,
        1.0,
        "1: no GNSS/INS message (HIL_GPS, ATTITUDE) reaches the autopilot from the next step",
    ),
}
_MAX_DATAGRAM = 65535


class ControlUrlError(ValueError):
    """A ``--control`` URL that is not ``udpin:HOST:PORT``."""


def parse_control_url(url: str) -> tuple[str, int]:
    """(host, port) of ``udpin:HOST:PORT``.

    Raises
    ------
    ControlUrlError
        Another scheme, or a port outside 1..65535.
    """
    scheme, _, rest = url.partition(":")
    host, _, port = rest.rpartition(":")
    if scheme != "udpin" or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ControlUrlError(f"--control {url!r}: expected udpin:HOST:PORT")
    return host, int(port)


@dataclass
class _RunUntil:
    """A pending hold request: the time [us] and who asked (to send the ACK to)."""

    limit_usec: int
    address: tuple[str, int]


class SimControl:
    """The control link of one plant process (see the module docstring).

    Parameters
    ----------
    url : str
        ``udpin:HOST:PORT`` to listen on.
    system_id, component_id : int
        The plant's identity, used for every answer.
    log : callable (str) -> None
        Where the record of each change goes (default: stderr).

    Raises
    ------
    ControlUrlError, OSError
        A bad URL, or the port cannot be bound.
    """

    def __init__(
        self,
        url: str,
        *,
        system_id: int,
        component_id: int,
        log: Callable[[str], None] | None = None,
    ) -> None:
        host, port = parse_control_url(url)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self._ids = (system_id, component_id)
        self._seq = 0
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self._log = log or (lambda text: print(text, file=sys.stderr, flush=True))
        self.values = {name: spec[0] for name, spec in SIM_PARAMETERS.items()}
        #: Hold once the last step sent is at or past this time [us]; None: run freely.
        self.limit_usec: int | None = None
        self._waiting: _RunUntil | None = None
        self._changes: list[tuple[str, float]] = []
        self.ignored = 0

    @property
    def gps_disabled(self) -> bool:
        """SIM_GPS_DISABLE is set."""
        return self.values["SIM_GPS_DISABLE"] >= 0.5

    def holds(self, last_sent_usec: int) -> bool:
        """True when no new step may be sent after the step at ``last_sent_usec`` [us]."""
        return self.limit_usec is not None and last_sent_usec >= self.limit_usec

    # ------------------------------------------------------------------ input
    def poll(self, next_step_usec: int) -> None:
        """Read every waiting datagram and act on it; changes apply from the step at
        ``next_step_usec`` [us], the next one to be sent (and are logged with its time)."""
        while True:
            try:
                data, address = self.sock.recvfrom(_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                break
            for msg in self._parser.parse_buffer(data) or []:
                self._handle(msg, address)
            drop_partial_frame(self._parser)
        for name, value in self._changes:
            self._log(f"otter-plant: t={next_step_usec * 1e-6:.3f} s {name} {value:g}")
        self._changes.clear()

    def held_at(self, last_sent_usec: int) -> None:
        """The plant holds after the step at ``last_sent_usec`` [us]: answer a waiting request."""
        if self._waiting is not None and self.holds(last_sent_usec):
            self._answer_held(self._waiting.address, last_sent_usec)
            self._waiting = None

    def stalled(self, waiting_usec: int) -> None:
        """The plant resends the step at ``waiting_usec`` [us] for want of an answer (the
        autopilot pauses the lockstep): a waiting request is told so, SYSTEM_TIME of that
        step and COMMAND_ACK IN_PROGRESS."""
        if self._waiting is not None and not self.holds(waiting_usec):
            ms = (waiting_usec // 1000) & 0xFFFFFFFF
            address = self._waiting.address
            self._send(mavlink.MAVLink_system_time_message(waiting_usec, ms), address)
            self._ack(SIM_CMD_RUN_UNTIL, mavlink.MAV_RESULT_IN_PROGRESS, address)

    def _handle(self, msg: mavlink.MAVLink_message, address: tuple[str, int]) -> None:
        kind = msg.get_type()
        if kind == "PARAM_SET":
            self._param_set(msg, address)
        elif kind == "PARAM_REQUEST_READ":
            name = _param_name(msg.param_id)
            if msg.param_index >= 0 and name not in self.values:
                names = list(self.values)
                name = names[msg.param_index] if msg.param_index < len(names) else ""
            if name in self.values:
                self._send_param(name, address)
            else:
                self.ignored += 1
        elif kind == "PARAM_REQUEST_LIST":
            for name in self.values:
                self._send_param(name, address)
        elif kind == "COMMAND_LONG":
            self._command(msg, address)
        else:
            self.ignored += 1

    def _param_set(self, msg: mavlink.MAVLink_message, address: tuple[str, int]) -> None:
        name = _param_name(msg.param_id)
        spec = SIM_PARAMETERS.get(name)
        if spec is None:
            self.ignored += 1
            return
        value = float(msg.param_value)
        if math.isfinite(value) and spec[1] <= value <= spec[2] and value != self.values[name]:
            self.values[name] = value
            self._changes.append((name, value))
        self._send_param(name, address)

    def _command(self, msg: mavlink.MAVLink_message, address: tuple[str, int]) -> None:
        if msg.command != SIM_CMD_RUN_UNTIL:
            self._ack(msg.command, mavlink.MAV_RESULT_UNSUPPORTED, address)
            return
        seconds, micros = float(msg.param1), float(msg.param2)
        if seconds == -1.0:
            self.limit_usec = None
            self._waiting = None
            self._ack(msg.command, mavlink.MAV_RESULT_ACCEPTED, address)
            return
        if not (
            math.isfinite(seconds)
            and seconds >= 0
            and seconds == int(seconds)
            and 0 <= micros < 1e6
            and micros == int(micros)
        ):
            self._ack(msg.command, mavlink.MAV_RESULT_DENIED, address)
            return
        self.limit_usec = int(seconds) * 1_000_000 + int(micros)
        self._waiting = _RunUntil(self.limit_usec, address)
        self._ack(msg.command, mavlink.MAV_RESULT_IN_PROGRESS, address)

    # ------------------------------------------------------------------ output
    def _send(self, msg: mavlink.MAVLink_message, address: tuple[str, int]) -> None:
        data = encode(msg, seq=self._seq, system_id=self._ids[0], component_id=self._ids[1])
        self._seq = (self._seq + 1) & 0xFF
        try:
            self.sock.sendto(data, address)
        except OSError:
            self.ignored += 1  # the asker is gone: UDP is best effort, it asks again

    def _send_param(self, name: str, address: tuple[str, int]) -> None:
        names = list(self.values)
        self._send(
            mavlink.MAVLink_param_value_message(
                name.encode(),
                self.values[name],
                mavlink.MAV_PARAM_TYPE_REAL32,
                len(names),
                names.index(name),
            ),
            address,
        )

    def _ack(self, command: int, result: int, address: tuple[str, int]) -> None:
        self._send(mavlink.MAVLink_command_ack_message(command, result, 0, 0, 0, 0), address)

    def _answer_held(self, address: tuple[str, int], last_sent_usec: int) -> None:
        ms = (last_sent_usec // 1000) & 0xFFFFFFFF
        self._send(mavlink.MAVLink_system_time_message(last_sent_usec, ms), address)
        self._ack(SIM_CMD_RUN_UNTIL, mavlink.MAV_RESULT_ACCEPTED, address)

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()


def _param_name(raw: bytes | str) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.rstrip("\x00")


__all__ = [
    "SIM_CMD_RUN_UNTIL",
    "SIM_PARAMETERS",
    "ControlUrlError",
    "SimControl",
    "parse_control_url",
]
