"""plant.hil_wire against pymavlink: the same bytes out, the same message objects in."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink

from plant.hil_wire import HOT_MESSAGE_IDS, HilDecoder, encode, use_checked_signatures


def _f32(rng: np.random.Generator, n: int) -> list[float]:
    # float32 values (what the wire carries), with exact zeros now and then
    values = rng.normal(scale=50.0, size=n).astype(np.float32)
    values[rng.random(n) < 0.2] = 0.0
    return [float(v) for v in values]


def _random_message(kind: int, rng: np.random.Generator) -> mavlink.MAVLink_message:
    def u(bits: int) -> int:
        return int(rng.integers(0, 2**bits, dtype=np.uint64)) if rng.random() > 0.2 else 0

    def i(bits: int) -> int:
        return int(rng.integers(-(2 ** (bits - 1)), 2 ** (bits - 1))) if rng.random() > 0.2 else 0

    if kind == mavlink.MAVLINK_MSG_ID_HIL_SENSOR:
        return mavlink.MAVLink_hil_sensor_message(u(64), *_f32(rng, 13), u(32), u(8))
    if kind == mavlink.MAVLINK_MSG_ID_HIL_GPS:
        return mavlink.MAVLink_hil_gps_message(
            u(64), u(8), i(32), i(32), i(32), u(16), u(16), u(16), i(16), i(16), i(16), u(16),
            u(8), u(8), u(16),
        )  # fmt: skip
    if kind == mavlink.MAVLINK_MSG_ID_ATTITUDE:
        return mavlink.MAVLink_attitude_message(u(32), *_f32(rng, 6))
    return mavlink.MAVLink_hil_actuator_controls_message(u(64), _f32(rng, 16), u(8), u(64))


def _same_message(ours: mavlink.MAVLink_message, theirs: mavlink.MAVLink_message) -> None:
    assert type(ours) is type(theirs)
    mine, ref = dict(vars(ours)), dict(vars(theirs))
    assert vars(mine.pop("_header")) == vars(ref.pop("_header"))
    assert mine == ref  # fields, _msgbuf, _payload, _crc, _signed, ...


@pytest.mark.parametrize("kind", sorted(HOT_MESSAGE_IDS))
def test_encode_is_pymavlinks_bytes_and_decode_is_pymavlinks_message(kind):
    rng = np.random.default_rng(kind)
    decoder = HilDecoder()
    for _ in range(300):
        msg = _random_message(kind, rng)
        seq, sysid, compid = (int(v) for v in rng.integers(0, 256, size=3))
        packer = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        packer.seq = seq
        expected = msg.pack(packer)
        data = encode(msg, seq=seq, system_id=sysid, component_id=compid)
        assert data == expected
        (theirs,) = mavlink.MAVLink(None).parse_buffer(expected)
        (ours,) = decoder.decode(data)
        _same_message(ours, theirs)
        assert (ours.get_srcSystem(), ours.get_srcComponent(), ours.get_seq()) == (
            sysid,
            compid,
            seq,
        )
    assert decoder.fast == 300 and decoder.bad_crc == 0


def test_all_zero_payload_is_cut_to_one_byte_and_reads_back_as_zeros():
    msg = mavlink.MAVLink_attitude_message(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    data = encode(msg, seq=0, system_id=1, component_id=200)
    assert data[1] == 1 and len(data) == 10 + 1 + 2  # length field, header + 1 + crc
    (back,) = HilDecoder().decode(data)
    assert (back.time_boot_ms, back.roll, back.yawspeed) == (0, 0.0, 0.0)


def test_one_datagram_with_several_packets_and_a_foreign_message_in_between():
    rng = np.random.default_rng(3)
    packer = mavlink.MAVLink(None, srcSystem=1, srcComponent=200)
    parts = []
    for msg in (
        _random_message(mavlink.MAVLINK_MSG_ID_HIL_SENSOR, rng),
        mavlink.MAVLink_heartbeat_message(10, 8, 0, 0, 0, 3),
        _random_message(mavlink.MAVLINK_MSG_ID_HIL_GPS, rng),
        _random_message(mavlink.MAVLINK_MSG_ID_ATTITUDE, rng),
    ):
        parts.append(msg.pack(packer))
        packer.seq += 1
    datagram = b"".join(parts)
    decoder = HilDecoder()
    ours = decoder.decode(datagram)
    theirs = mavlink.MAVLink(None).parse_buffer(datagram)
    assert [m.get_type() for m in ours] == ["HIL_SENSOR", "HEARTBEAT", "HIL_GPS", "ATTITUDE"]
    for a, b in zip(ours, theirs, strict=True):
        _same_message(a, b)
    assert decoder.fast == 3


def test_bad_crc_is_counted_and_dropped_and_the_next_packet_still_decodes():
    rng = np.random.default_rng(4)
    first = encode(_random_message(93, rng), seq=1, system_id=1, component_id=1)
    second = encode(_random_message(93, rng), seq=2, system_id=1, component_id=1)
    corrupt = bytearray(first)
    corrupt[12] ^= 0x40  # a payload bit
    decoder = HilDecoder()
    out = decoder.decode(bytes(corrupt) + second)
    assert decoder.bad_crc == 1
    assert [m.get_seq() for m in out] == [2]


def test_signed_and_mavlink1_frames_go_to_pymavlink():
    rng = np.random.default_rng(5)
    msg = _random_message(mavlink.MAVLINK_MSG_ID_HIL_SENSOR, rng)
    signer = mavlink.MAVLink(None, srcSystem=1, srcComponent=200)
    signer.signing.secret_key = bytes(range(32))
    signer.signing.sign_outgoing = True
    signer.signing.timestamp = 1
    signed = msg.pack(signer)
    assert signed[2] & mavlink.MAVLINK_IFLAG_SIGNED
    v1 = mavlink.MAVLink_attitude_message(1234, *_f32(rng, 6)).pack(
        mavlink.MAVLink(None, srcSystem=1, srcComponent=200), force_mavlink1=True
    )
    assert v1[0] == 0xFE
    for data in (signed, v1):
        decoder = HilDecoder()
        (ours,) = decoder.decode(data)
        (theirs,) = mavlink.MAVLink(None).parse_buffer(data)
        _same_message(ours, theirs)
        assert decoder.fast == 0


def _signing(key: bytes, timestamp: int) -> mavlink.MAVLinkSigning:
    state = mavlink.MAVLinkSigning()
    state.secret_key, state.sign_outgoing, state.timestamp = key, True, timestamp
    return state


def test_a_frame_with_a_corrupted_signature_stamp_locks_no_stream_out():
    # The signature block is outside the CRC: a radio that flips a bit of its timestamp, or
    # anyone without the key, hands the receiver a frame of a far future time.
    key = bytes(range(32))
    frames = [
        encode(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), seq=k, system_id=255,
               component_id=190, signing=_signing(key, 1_000 + k))
        for k in range(3)
    ]  # fmt: skip
    forged = bytearray(frames[0])
    forged[-8] ^= 0x80  # the timestamp's top byte: some 89 years ahead
    decoder = HilDecoder(signing=_signing(key, 1_000))
    out = [
        m.get_type()
        for data in (bytes(forged), frames[1], frames[2], frames[1])
        for m in decoder.decode(data)
    ]
    assert out == ["BAD_DATA", "HEARTBEAT", "HEARTBEAT", "BAD_DATA"]  # the last one a replay
    # pymavlink's own check stores the forged time first and refuses every genuine frame
    theirs = mavlink.MAVLink(None)
    theirs.robust_parsing = True
    theirs.signing = _signing(key, 1_000)
    plain = [m.get_type() for data in (bytes(forged), frames[1]) for m in theirs.parse_buffer(data)]
    assert plain == ["BAD_DATA", "BAD_DATA"]
    ours = mavlink.MAVLink(None)
    ours.robust_parsing = True
    ours.signing = _signing(key, 1_000)
    use_checked_signatures(ours)
    mended = [m.get_type() for data in (bytes(forged), frames[1]) for m in ours.parse_buffer(data)]
    assert mended == ["BAD_DATA", "HEARTBEAT"]


def test_a_frame_cut_short_by_its_datagram_is_dropped_and_does_not_swallow_the_next():
    rng = np.random.default_rng(6)
    a = encode(_random_message(107, rng), seq=7, system_id=1, component_id=200)
    b = encode(_random_message(113, rng), seq=8, system_id=1, component_id=200)
    corrupt = bytearray(b)
    corrupt[1] = 255  # a corrupted length byte: the frame now claims more than was sent
    decoder = HilDecoder()
    out = decoder.decode(a + bytes(corrupt))
    assert [m.get_type() for m in out] == ["HIL_SENSOR", "BAD_DATA"]
    # the next datagrams decode whole, on the fast path, instead of filling the old frame
    before = decoder.fast
    assert [m.get_seq() for m in decoder.decode(b)] == [8]
    assert [m.get_seq() for m in decoder.decode(a)] == [7]
    assert decoder.fast == before + 2


def test_garbage_comes_back_as_bad_data_not_as_an_exception():
    decoder = HilDecoder()
    good = encode(mavlink.MAVLink_attitude_message(5, *[0.5] * 6), seq=3, system_id=1,
                  component_id=200)  # fmt: skip
    out = decoder.decode(b"hello" + good)
    assert [m.get_type() for m in out] == ["BAD_DATA", "ATTITUDE"]
    assert out[1].time_boot_ms == 5


_INT_RANGES = {
    "int8_t": (-128, 127),
    "uint8_t": (0, 255),
    "int16_t": (-32768, 32767),
    "uint16_t": (0, 65535),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint32_t": (0, 2**32 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
    "uint64_t": (0, 2**64 - 1),
}


def _random_scalar(rng: np.random.Generator, kind: str):
    if rng.random() < 0.2:
        return 0.0 if kind in ("float", "double") else 0  # zeros: trailing-byte truncation
    if kind in ("float", "double"):
        return float(np.float32(rng.normal(0.0, 100.0)))
    lo, hi = _INT_RANGES[kind]
    return int(rng.integers(lo, hi, endpoint=True, dtype=np.uint64 if lo == 0 else np.int64))


def _random_value(rng: np.random.Generator, kind: str, length: int):
    if kind == "char":
        return bytes(rng.integers(65, 91, int(rng.integers(0, length + 1))).tolist())
    if length:
        return [_random_scalar(rng, kind) for _ in range(length)]
    return _random_scalar(rng, kind)


def test_encode_is_pymavlinks_packet_for_every_message_of_the_dialect():
    """Any message the autopilot may stream or answer, the custom PROTOCOL_VERSION included."""
    from autopilot.node.protocol_version import MAVLink_protocol_version_message

    rng = np.random.default_rng(11)
    classes = [*mavlink.mavlink_map.values(), MAVLink_protocol_version_message]
    packer = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    checked = 0
    for cls in classes:
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
        for _ in range(3):
            values = [
                _random_value(rng, kind, lengths[name])
                for name, kind in zip(cls.fieldnames, cls.fieldtypes, strict=True)
            ]
            msg = cls(*values)
            seq = int(rng.integers(0, 256))
            packer.seq = seq
            expected = msg.pack(packer)
            assert encode(msg, seq=seq, system_id=1, component_id=1) == expected, cls.msgname
            checked += 1
    assert checked == 3 * len(classes) > 600
