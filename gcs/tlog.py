"""Telemetry logs in pymavlink's ``.tlog`` format: the ground station's record of a run.

A ``.tlog`` is a flat sequence of records, each an 8-byte big-endian unsigned timestamp in
microseconds since the Unix epoch followed by one raw MAVLink packet exactly as it was on
the wire (``msg.get_msgbuf()``). That is the format pymavlink's ``mavutil.mavlink_connection``
(``mavlogfile``), ``mavlogdump.py``, MAVProxy and QGroundControl's log replay read, so a run
logged here can be inspected with the field's usual tools.

Timestamp source: the caller passes it. The ground station passes the wall-clock time at
which it received (or sent) the packet, because that is what the tlog format means and what
pymavlink's tools print and use to skip corrupt records (they reject jumps of more than three
days). Simulated time is carried inside the packets themselves (``time_boot_ms``,
``time_usec``); keeping the writer free of any clock keeps it a pure file format.

This module serves the run logging of the design (docs/design.md, "The ground station"); the
metrics and plots built from the log follow thesis sections 4.5 and 5.3.
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"  # before pymavlink is imported: MAVLink 2 framing
# mavutil loads this dialect when imported ("all" by default, by far the largest); every
# connection here asks for "common".
os.environ.setdefault("MAVLINK_DIALECT", "common")

import struct
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import BinaryIO, Protocol

from pymavlink import mavutil

TIMESTAMP_US_MAX = 2**64 - 1
"""Largest timestamp a tlog record can hold [us]."""

_TIMESTAMP = struct.Struct(">Q")  # 8-byte big-endian uint64, pymavlink's mavlogfile layout
_MAVLINK_MAGIC = (0xFD, 0xFE)  # MAVLink 2 and MAVLink 1 start-of-frame bytes


class TlogError(ValueError):
    """A tlog record or message that cannot be written or read."""


class PackedMessage(Protocol):
    """Anything with the raw packet bytes of one MAVLink message (a pymavlink message)."""

    def get_msgbuf(self) -> bytes | bytearray | None: ...

    def get_type(self) -> str: ...


def _check_timestamp(timestamp_us: int) -> int:
    if isinstance(timestamp_us, bool) or not isinstance(timestamp_us, int):
        raise TlogError(
            f"timestamp_us: expected an int number of microseconds since the Unix epoch, "
            f"got {type(timestamp_us).__name__} {timestamp_us!r}"
        )
    if not 0 <= timestamp_us <= TIMESTAMP_US_MAX:
        raise TlogError(
            f"timestamp_us: expected 0 <= timestamp_us <= {TIMESTAMP_US_MAX}, got {timestamp_us}"
        )
    return timestamp_us


class TlogWriter:
    """Write MAVLink packets to a ``.tlog`` file, one timestamped record per packet.

    Use as a context manager; the file is flushed and closed on exit, also on an exception.

    Parameters
    ----------
    path : str or pathlib.Path
        File to create; an existing file is truncated. The parent folder must exist.

    Examples
    --------
    >>> with TlogWriter("run.tlog") as log:                      # doctest: +SKIP
    ...     log.write(msg, timestamp_us=time.time_ns() // 1000)  # wall clock at reception
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._file: BinaryIO | None = self.path.open("wb")
        self.records_written = 0

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        """True once :meth:`close` has run."""
        return self._file is None

    def write(self, msg: PackedMessage, timestamp_us: int) -> None:
        """Append one message as received or sent.

        Parameters
        ----------
        msg : pymavlink message
            A message that went over the wire: decoded by a ``MAVLink`` parser or packed
            with ``msg.pack(mav)``. Its ``get_msgbuf()`` bytes are written unchanged.
        timestamp_us : int
            Record time [us] since the Unix epoch, in [0, 2**64 - 1]. The ground station
            passes the wall-clock time of reception (``time.time_ns() // 1000``).

        Raises
        ------
        TlogError
            If the message was never packed, its buffer is not a MAVLink frame, the
            timestamp is out of range, or the writer is closed.
        """
        buf = msg.get_msgbuf()
        if buf is None or len(buf) == 0:
            raise TlogError(
                f"msg: expected a packed MAVLink message (get_msgbuf() with bytes), got "
                f"{msg.get_type()} without a packet buffer; pack it with msg.pack(mav) first"
            )
        self.write_packet(bytes(buf), timestamp_us)

    def write_packet(self, packet: bytes, timestamp_us: int) -> None:
        """Append one raw MAVLink packet.

        Parameters
        ----------
        packet : bytes
            One complete MAVLink 1 or 2 frame, starting with 0xFE or 0xFD.
        timestamp_us : int
            Record time [us] since the Unix epoch, in [0, 2**64 - 1].

        Raises
        ------
        TlogError
            If the packet is empty or does not start with a MAVLink magic byte, the
            timestamp is out of range, or the writer is closed.
        """
        if self._file is None:
            raise TlogError(f"TlogWriter for {self.path}: write after close")
        if len(packet) == 0 or packet[0] not in _MAVLINK_MAGIC:
            first = f"0x{packet[0]:02X}" if packet else "nothing"
            raise TlogError(
                f"packet: expected a MAVLink frame starting with 0xFD or 0xFE, got {first}"
            )
        self._file.write(_TIMESTAMP.pack(_check_timestamp(timestamp_us)))
        self._file.write(packet)
        self.records_written += 1

    def flush(self) -> None:
        """Push buffered records to the operating system (a crash loses nothing older)."""
        if self._file is None:
            raise TlogError(f"TlogWriter for {self.path}: flush after close")
        self._file.flush()

    def close(self) -> None:
        """Flush and close the file; closing twice is allowed."""
        if self._file is not None:
            self._file.flush()
            self._file.close()
            self._file = None


def iter_tlog(path: str | os.PathLike[str]) -> Iterator[tuple[int, object]]:
    """Read a ``.tlog`` back with pymavlink, record by record.

    Parameters
    ----------
    path : str or pathlib.Path
        The ``.tlog`` file.

    Yields
    ------
    timestamp_us : int
        Record time [us] since the Unix epoch, as written.
    msg : pymavlink message
        The decoded message (dialect ``common``, MAVLink 2).

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    TlogError
        If a record does not decode (pymavlink reports BAD_DATA): the log is corrupt or
        holds messages outside the ``common`` dialect.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"tlog {path}: no such file")
    conn = mavutil.mavlink_connection(str(path), dialect="common")
    try:
        index = 0
        while True:
            msg = conn.recv_match(blocking=False)
            if msg is None:
                return
            if msg.get_type() == "BAD_DATA":
                raise TlogError(
                    f"tlog {path}: record {index} does not decode as MAVLink 2 common: "
                    f"{getattr(msg, 'reason', 'bad data')}"
                )
            # mavlogfile stores the time as float seconds; at epoch magnitudes (1.7e9 s) the
            # float spacing is 0.24 us, so rounding recovers the written integer exactly.
            yield round(msg._timestamp * 1e6), msg
            index += 1
    finally:
        conn.close()
