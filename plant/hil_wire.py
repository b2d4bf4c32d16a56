"""MAVLink 2 wire codec: fast packing of any message, fast parsing of the HIL lockstep four.

Every simulated step crosses the plant <-> autopilot link as HIL_SENSOR (+ HIL_GPS and ATTITUDE
at the GNSS rate) one way and HIL_ACTUATOR_CONTROLS the other, and the autopilot streams its
telemetry to the ground stations. pymavlink's generic packer and parser spend most of their
time in per-message Python bookkeeping, which at 50 Hz outweighs the simulation itself; this
module packs with the message class's precompiled ``struct.Struct``, one field getter and one
CRC call (any message of the dialect, :func:`encode`), parses the four HIL ids the same way
(:class:`HilDecoder`), and leaves everything else to pymavlink.

Wire format (MAVLink 2, https://mavlink.io/en/guide/serialization.html):

- header: magic 0xFD, payload length, incompat_flags, compat_flags, sequence, system id,
  component id, 24-bit message id (little-endian);
- payload: the fields sorted by type size (largest first, stable), extension fields last in
  declaration order; trailing zero bytes are cut off (at least one byte stays);
- checksum: CRC-16/MCRF4XX (X.25) over header (without the magic) and payload, then over the
  message's CRC_EXTRA byte; little-endian.

:func:`encode` gives the bytes pymavlink's ``msg.pack(mav)`` gives, signed (MAVLink 2 signing)
or not.
:class:`HilDecoder` returns the same pymavlink message objects (class, field values, header,
``_msgbuf``, ``_payload``, ``_crc``) pymavlink's parser returns, and hands every frame it does
not fast-path (other ids, signed packets, MAVLink 1, garbage, a frame cut short) to a pymavlink
parser, so the result of a datagram equals what ``parse_buffer`` would give, except that a hot
frame with a bad checksum is counted in ``bad_crc`` and dropped instead of returned as
BAD_DATA.
"""

from __future__ import annotations

import functools
import hashlib
import operator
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
_SIGNATURE_STAMP = struct.Struct("<BQ")  # link id, timestamp (6 of its 8 bytes are sent)
_STAMP_PARTS = struct.Struct("<IH")  # the 48-bit timestamp as sent: low 32 bits, high 16
_NEW_STREAM_SLACK = 6_000_000  # one minute [10 us], as the C library and pymavlink allow
_IFLAG_SIGNED = 0x01
_CUT_SHORT = "Frame cut short at the end of its datagram"

Message = mavlink.MAVLink_message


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
    build : callable
        Tuple of payload values in wire order -> message (pymavlink's constructor).
    """

    cls: type
    payload: struct.Struct
    crc_extra: bytes
    build: Callable[[tuple], Message]


def payload_fields(cls: type) -> Callable[[Message], tuple]:
    """A getter of a message class's payload values in wire order, flat.

    From the class's generated metadata: fields in ``ordered_fieldnames`` (wire) order, char
    arrays as their raw bytes (pymavlink keeps them in ``_<name>_raw``), numeric arrays
    expanded; what the class's own ``pack`` hands its ``unpacker``.
    """
    types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
    names = []
    arrays = []
    for i, (name, length) in enumerate(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True)):
        if length and types[name] == "char":
            names.append(f"_{name}_raw")
        else:
            names.append(name)
            if length:
                arrays.append(i)
    get = operator.attrgetter(*names)
    if len(names) == 1:
        single = names[0]
        if arrays:
            return lambda m: tuple(getattr(m, single))
        return lambda m: (getattr(m, single),)
    if not arrays:
        return get

    def flat(m: Message) -> tuple:
        values = list(get(m))
        for i in reversed(arrays):
            values[i : i + 1] = values[i]
        return tuple(values)

    return flat


def _hil_gps_build(v: tuple) -> Message:
    return mavlink.MAVLink_hil_gps_message(
        v[0], v[11], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8], v[9], v[10], v[12], v[13],
        v[14],
    )  # fmt: skip


def _actuator_build(v: tuple) -> Message:
    return mavlink.MAVLink_hil_actuator_controls_message(v[0], list(v[2:18]), v[18], v[1])


def _spec(cls: type, build: Callable[[tuple], Message]) -> _WireSpec:
    return _WireSpec(cls, cls.unpacker, bytes((cls.crc_extra,)), build)


_SPECS: dict[int, _WireSpec] = {
    spec.cls.id: spec
    for spec in (
        _spec(mavlink.MAVLink_hil_sensor_message, lambda v: mavlink.MAVLink_hil_sensor_message(*v)),
        _spec(mavlink.MAVLink_hil_gps_message, _hil_gps_build),
        _spec(mavlink.MAVLink_attitude_message, lambda v: mavlink.MAVLink_attitude_message(*v)),
        _spec(mavlink.MAVLink_hil_actuator_controls_message, _actuator_build),
    )
}

HOT_MESSAGE_IDS = frozenset(_SPECS)
"""HIL_SENSOR (107), HIL_GPS (113), ATTITUDE (30), HIL_ACTUATOR_CONTROLS (93)."""


_PACKERS: dict[type, tuple[struct.Struct, bytes, Callable[[Message], tuple], int]] = {}


def _packer(cls: type) -> tuple[struct.Struct, bytes, Callable[[Message], tuple], int]:
    packer = _PACKERS.get(cls)
    if packer is None:
        # a record of a message's fields (plant.hil) packs as the message it stands for; the
        # id by class: HIL_SENSOR and HIL_GPS have a field named ``id`` that hides the class's
        wire = getattr(cls, "message_class", cls)
        packer = _PACKERS[cls] = (
            wire.unpacker,
            bytes((wire.crc_extra,)),
            payload_fields(wire),
            wire.id,
        )
    return packer


def encode(
    msg: Message,
    *,
    seq: int,
    system_id: int,
    component_id: int,
    signing: mavlink.MAVLinkSigning | None = None,
) -> bytes:
    """One MAVLink 2 packet, byte for byte what pymavlink's ``msg.pack`` gives.

    Parameters
    ----------
    msg : pymavlink message
        Any message of the dialect (or a class generated the same way), or a record of one's
        fields (``plant.hil.HilSensorFields`` and the like: its ``message_class``).
    seq : int
        Packet sequence number, 0..255.
    system_id, component_id : int
        Sender identity, 0..255.
    signing : pymavlink MAVLinkSigning, optional
        Sign the packet with its key, link id and timestamp (which then grows by one, as
        pymavlink's ``sign_packet`` does); None: unsigned.

    Raises
    ------
    struct.error
        A field out of its wire type's range (as pymavlink's packer raises).

    Notes
    -----
    Unlike ``msg.pack``, the message object is left as it is (no header or buffer is stored
    on it).
    """
    payload_struct, crc_extra, fields, msgid = _packer(type(msg))
    # MAVLink 2 drops trailing zero bytes of the payload but sends at least one.
    payload = payload_struct.pack(*fields(msg)).rstrip(b"\x00") or b"\x00"
    incompat = 0 if signing is None else _IFLAG_SIGNED
    core = (
        _HEADER_AFTER_MAGIC.pack(
            len(payload), incompat, 0, seq, system_id, component_id, msgid & 0xFFFF, msgid >> 16
        )
        + payload
    )
    frame = b"\xfd" + core + _CHECKSUM.pack(mcrf4xx(core + crc_extra))
    if signing is None:
        return frame
    # Signature block: link id, 48-bit timestamp, SHA-256(key + frame + both)[:6].
    stamp = _SIGNATURE_STAMP.pack(signing.link_id, signing.timestamp)[:7]
    signing.timestamp += 1
    digest = hashlib.sha256(signing.secret_key + frame + stamp).digest()
    return frame + stamp + digest[:6]


def check_signature(
    parser: mavlink.MAVLink, msgbuf: bytearray, src_system: int, src_component: int
) -> bool:
    """The MAVLink 2 signature check of a received frame, in the reference C library's order
    (``mavlink_signature_check``): the signature first, then the replay check; only a frame
    that passes both moves its stream's timestamp (and ours).

    pymavlink's own ``check_signature`` stores the timestamp before it compares the
    signature. The signature block is outside the CRC, so one frame whose timestamp bytes a
    radio corrupted, or one forged by anyone without the key, would set the stream's
    timestamp into the future and every genuine frame after it would be refused as a replay.
    Install it on a parser with :func:`use_checked_signatures`.

    Parameters
    ----------
    parser : pymavlink MAVLink
        The parser whose ``signing`` state (key, stream timestamps) is used.
    msgbuf : bytearray
        The whole frame, signature block included.
    src_system, src_component : int
        Its sender.
    """
    signing = parser.signing
    digest = hashlib.sha256(signing.secret_key + bytes(msgbuf[:-6])).digest()
    if digest[:6] != bytes(msgbuf[-6:]):
        return False
    link_id = msgbuf[-13]
    low, high = _STAMP_PARTS.unpack(msgbuf[-12:-6])
    timestamp = low | high << 32
    stream = (link_id, src_system, src_component)
    last = signing.stream_timestamps.get(stream)
    if last is not None:
        if timestamp <= last:
            return False  # a replay, or a frame reordered behind a newer one
    elif timestamp + _NEW_STREAM_SLACK < signing.timestamp:
        return False  # a new stream more than a minute behind our clock
    signing.stream_timestamps[stream] = timestamp
    signing.timestamp = max(signing.timestamp, timestamp)
    return True


def use_checked_signatures(parser: mavlink.MAVLink) -> None:
    """Make ``parser`` check signatures with :func:`check_signature` (pymavlink calls
    ``parser.check_signature`` for every signed frame once its ``signing`` has a key)."""
    parser.check_signature = functools.partial(check_signature, parser)


def drop_partial_frame(parser: mavlink.MAVLink) -> bytes:
    """Empty a pymavlink parser's buffer and return what it held: the start of a frame its
    datagram cut short, which must not be completed with the next datagram's bytes."""
    rest = bytes(parser.buf[parser.buf_index :])
    parser.buf = bytearray()
    parser.buf_index = 0
    parser.expected_length = mavlink.HEADER_LEN_V1 + 2
    return rest


class HilDecoder:
    """MAVLink byte stream -> pymavlink messages, fast for :data:`HOT_MESSAGE_IDS`.

    One decoder per peer; :meth:`decode` takes one UDP datagram at a time. A datagram carries
    whole frames, so a frame it leaves incomplete (its length byte corrupted, say) is
    returned as BAD_DATA and dropped, never completed with the bytes of the next datagram:
    a stream parser would swallow up to 280 bytes of the frames that follow, seconds of a
    ground station's traffic.

    Parameters
    ----------
    signing : pymavlink MAVLinkSigning, optional
        Check MAVLink 2 signatures with it (every frame then goes through pymavlink; a
        refused frame comes back as BAD_DATA with reason "Invalid signature").

    Attributes
    ----------
    bad_crc : int
        Hot frames dropped for a bad checksum (counted, never returned).
    fast : int
        Messages decoded by the fast path.
    """

    def __init__(self, signing: mavlink.MAVLinkSigning | None = None) -> None:
        # With a signing state every frame goes through pymavlink, which checks signatures
        # (and refuses unsigned frames its allow_unsigned_callback does not allow).
        self._fast = signing is None
        # robust_parsing: garbage comes back as BAD_DATA messages instead of exceptions, so
        # one bad frame cannot hide the good frames after it in the same datagram.
        self._fallback = mavlink.MAVLink(None)
        self._fallback.robust_parsing = True
        if signing is not None:
            self._fallback.signing = signing
            use_checked_signatures(self._fallback)
        self.bad_crc = 0
        self.fast = 0

    def decode(self, data: bytes) -> list[Message]:
        """Every message in ``data`` (one datagram), in order.

        BAD_DATA messages (garbage, refused signatures, a frame cut short at the end) are
        returned for the caller to count.
        """
        out: list[Message] = []
        end_of_data = len(data)
        i = 0
        fallback = self._fallback
        while i < end_of_data:
            if (
                self._fast
                and fallback.buf_len() == 0
                and data[i] == MAGIC_V2
                and i + HEADER_LEN <= end_of_data
            ):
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
        if fallback.buf_len():
            out.append(mavlink.MAVLink_bad_data(drop_partial_frame(fallback), _CUT_SHORT))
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
