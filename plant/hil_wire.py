"""MAVLink 2 wire codec for the four messages of the HIL lockstep loop (shared/DESIGN.md, "Time").

Every simulated step crosses the plant <-> autopilot link as HIL_SENSOR (+ HIL_GPS and ATTITUDE
at the GNSS rate) one way and HIL_ACTUATOR_CONTROLS the other. pymavlink's generic packer and
parser spend most of their time in per-byte Python bookkeeping (some 8 us to pack and 19 us to
parse a message); this module does the same work for those four ids with one precompiled
``struct.Struct`` per payload and one CRC call, and leaves everything else to pymavlink.

Wire format (MAVLink 2, https://mavlink.io/en/guide/serialization.html):

- header: magic 0xFD, payload length, incompat_flags, compat_flags, sequence, system id,
  component id, 24-bit message id (little-endian);
- payload: the fields sorted by type size (largest first, stable), extension fields last in
  declaration order; trailing zero bytes are cut off (at least one byte stays);
- checksum: CRC-16/MCRF4XX (X.25) over header (without the magic) and payload, then over the
  message's CRC_EXTRA byte; little-endian.

:func:`encode` gives the bytes pymavlink's ``msg.pack(mav)`` gives (unsigned packets).
:class:`HilDecoder` returns the same pymavlink message objects (class, field values, header,
``_msgbuf``, ``_payload``, ``_crc``) pymavlink's parser returns, and hands every frame it does
not fast-path (other ids, signed packets, MAVLink 1, garbage, a frame cut short) to a pymavlink
parser, so the result of a datagram equals what ``parse_buffer`` would give, except that a hot
frame with a bad checksum is counted in ``bad_crc`` and dropped instead of returned as
BAD_DATA.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Callable
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")

from fastcrc.crc16 import mcrf4xx
from pymavlink.dialects.v20 import common as mavlink

MAGIC_V2 = 0xFD
HEADER_LEN = 10
"""MAVLink 2 header, magic included [bytes]."""
CHECKSUM_LEN = 2

_HEADER_AFTER_MAGIC = struct.Struct("<BBBBBBHB")  # len, incompat, compat, seq, sys, comp, id
_CHECKSUM = struct.Struct("<H")

Message = mavlink.MAVLink_message


class HilWireError(ValueError):
    """A message that this codec does not encode (an id outside :data:`HOT_MESSAGE_IDS`)."""


@dataclass(frozen=True)
class _WireSpec:
    """How one message id is laid out on the wire.

    Attributes
    ----------
    cls : type
        The pymavlink message class.
    payload : struct.Struct
        The full (untruncated) payload in wire order.
    crc_extra : bytes
        CRC_EXTRA of the message definition, as one byte.
    fields : callable
        Message -> tuple of payload values in wire order.
    build : callable
        Tuple of payload values in wire order -> message (pymavlink's constructor).
    """

    cls: type
    payload: struct.Struct
    crc_extra: bytes
    fields: Callable[[Message], tuple]
    build: Callable[[tuple], Message]


def _hil_sensor_fields(m: Message) -> tuple:
    return (
        m.time_usec, m.xacc, m.yacc, m.zacc, m.xgyro, m.ygyro, m.zgyro, m.xmag, m.ymag, m.zmag,
        m.abs_pressure, m.diff_pressure, m.pressure_alt, m.temperature, m.fields_updated, m.id,
    )  # fmt: skip


def _hil_gps_fields(m: Message) -> tuple:
    # uint64, 3 x int32, 3 x uint16, 3 x int16, uint16 (cog), 3 x uint8, then the extension yaw
    return (
        m.time_usec, m.lat, m.lon, m.alt, m.eph, m.epv, m.vel, m.vn, m.ve, m.vd, m.cog,
        m.fix_type, m.satellites_visible, m.id, m.yaw,
    )  # fmt: skip


def _hil_gps_build(v: tuple) -> Message:
    return mavlink.MAVLink_hil_gps_message(
        v[0], v[11], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8], v[9], v[10], v[12], v[13],
        v[14],
    )  # fmt: skip


def _attitude_fields(m: Message) -> tuple:
    return (m.time_boot_ms, m.roll, m.pitch, m.yaw, m.rollspeed, m.pitchspeed, m.yawspeed)


def _actuator_fields(m: Message) -> tuple:
    # uint64 time_usec, uint64 flags, float[16] controls, uint8 mode
    return (m.time_usec, m.flags, *m.controls[:16], m.mode)


def _actuator_build(v: tuple) -> Message:
    return mavlink.MAVLink_hil_actuator_controls_message(v[0], list(v[2:18]), v[18], v[1])


_SPECS: dict[int, _WireSpec] = {
    mavlink.MAVLINK_MSG_ID_HIL_SENSOR: _WireSpec(
        mavlink.MAVLink_hil_sensor_message,
        struct.Struct("<QfffffffffffffIB"),
        bytes((108,)),
        _hil_sensor_fields,
        lambda v: mavlink.MAVLink_hil_sensor_message(*v),
    ),
    mavlink.MAVLINK_MSG_ID_HIL_GPS: _WireSpec(
        mavlink.MAVLink_hil_gps_message,
        struct.Struct("<QiiiHHHhhhHBBBH"),
        bytes((124,)),
        _hil_gps_fields,
        _hil_gps_build,
    ),
    mavlink.MAVLINK_MSG_ID_ATTITUDE: _WireSpec(
        mavlink.MAVLink_attitude_message,
        struct.Struct("<Iffffff"),
        bytes((39,)),
        _attitude_fields,
        lambda v: mavlink.MAVLink_attitude_message(*v),
    ),
    mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS: _WireSpec(
        mavlink.MAVLink_hil_actuator_controls_message,
        struct.Struct("<QQ16fB"),
        bytes((47,)),
        _actuator_fields,
        _actuator_build,
    ),
}

_SPECS_BY_CLASS: dict[type, _WireSpec] = {spec.cls: spec for spec in _SPECS.values()}

HOT_MESSAGE_IDS = frozenset(_SPECS)
"""HIL_SENSOR (107), HIL_GPS (113), ATTITUDE (30), HIL_ACTUATOR_CONTROLS (93)."""


def encode(msg: Message, *, seq: int, system_id: int, component_id: int) -> bytes:
    """One unsigned MAVLink 2 packet, byte for byte what pymavlink's ``msg.pack`` gives.

    Parameters
    ----------
    msg : pymavlink message
        HIL_SENSOR, HIL_GPS, ATTITUDE or HIL_ACTUATOR_CONTROLS.
    seq : int
        Packet sequence number, 0..255.
    system_id, component_id : int
        Sender identity, 0..255.

    Raises
    ------
    HilWireError
        ``msg`` is of another type.
    struct.error
        A field out of its wire type's range (as pymavlink's packer raises).
    """
    # By class: HIL_SENSOR and HIL_GPS have a field named ``id`` that hides the class's.
    spec = _SPECS_BY_CLASS.get(type(msg))
    if spec is None:
        raise HilWireError(
            f"encode: expected one of HIL_SENSOR, HIL_GPS, ATTITUDE, HIL_ACTUATOR_CONTROLS, "
            f"got {msg.get_type()}"
        )
    # MAVLink 2 drops trailing zero bytes of the payload but sends at least one.
    payload = spec.payload.pack(*spec.fields(msg)).rstrip(b"\x00") or b"\x00"
    msgid = spec.cls.id
    core = (
        _HEADER_AFTER_MAGIC.pack(
            len(payload), 0, 0, seq, system_id, component_id, msgid & 0xFFFF, msgid >> 16
        )
        + payload
    )
    return b"\xfd" + core + _CHECKSUM.pack(mcrf4xx(core + spec.crc_extra))


class HilDecoder:
    """MAVLink byte stream -> pymavlink messages, fast for :data:`HOT_MESSAGE_IDS`.

    One decoder per byte stream (per peer): a frame that a datagram leaves incomplete waits,
    in the pymavlink fallback parser, for the bytes of the next one, as pymavlink's own
    stream parser does.

    Attributes
    ----------
    bad_crc : int
        Hot frames dropped for a bad checksum (counted, never returned).
    fast : int
        Messages decoded by the fast path.
    """

    def __init__(self) -> None:
        # robust_parsing: garbage comes back as BAD_DATA messages instead of exceptions, so
        # one bad frame cannot hide the good frames after it in the same datagram.
        self._fallback = mavlink.MAVLink(None)
        self._fallback.robust_parsing = True
        self.bad_crc = 0
        self.fast = 0

    def decode(self, data: bytes) -> list[Message]:
        """Every message completed by ``data`` (one datagram or one read), in order.

        BAD_DATA messages (from the fallback parser) are returned for the caller to count.
        """
        out: list[Message] = []
        end_of_data = len(data)
        i = 0
        fallback = self._fallback
        while i < end_of_data:
            if fallback.buf_len() == 0 and data[i] == MAGIC_V2 and i + HEADER_LEN <= end_of_data:
                mlen = data[i + 1]
                end = i + HEADER_LEN + mlen + CHECKSUM_LEN
                spec = _SPECS.get(data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16)
                # incompat_flags 0: unsigned, nothing we would have to reject.
                if spec is not None and data[i + 2] == 0 and end <= end_of_data:
                    msg = self._decode_frame(data, i, end, mlen, spec)
                    if msg is not None:
                        out.append(msg)
                    i = end
                    continue
                if data[i + 2] == 0 and end <= end_of_data:
                    # A whole unsigned frame of another id: pymavlink parses exactly it.
                    out.extend(fallback.parse_buffer(data[i:end]) or ())
                    i = end
                    continue
            # Signed, MAVLink 1, garbage or a frame cut short: pymavlink takes the rest.
            out.extend(fallback.parse_buffer(data[i:]) or ())
            break
        return out

    def _decode_frame(
        self, data: bytes, i: int, end: int, mlen: int, spec: _WireSpec
    ) -> Message | None:
        frame = data[i:end]
        crc = frame[-2] | frame[-1] << 8
        if mcrf4xx(frame[1:-2] + spec.crc_extra) != crc:
            self.bad_crc += 1
            return None
        size = spec.payload.size
        payload = frame[HEADER_LEN:-CHECKSUM_LEN]
        # Undo the trailing-zero truncation; a longer payload (a newer dialect's extensions)
        # is cut to the fields we know, as pymavlink does.
        payload = payload + bytes(size - mlen) if mlen < size else payload[:size]
        msg = spec.build(spec.payload.unpack(payload))
        msgbuf = bytearray(frame)
        msg._msgbuf = msgbuf
        msg._payload = msgbuf[6:-CHECKSUM_LEN]  # sic: what pymavlink's decode stores
        msg._crc = crc
        msg._signed = False
        msg._header = mavlink.MAVLink_header(
            spec.cls.id, 0, frame[3], mlen, frame[4], frame[5], frame[6]
        )
        self.fast += 1
        return msg
