"""A receiver drops the copy of a frame the radio repeated, and nothing a sender sent anew."""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink

from plant.repeated_frames import RECENT_FRAMES, REPEAT_WINDOW_S, RepeatedFrames


def _frames(count: int, system_id: int = 255):
    """``count`` identical CLEAR_ALL requests as one sender packs them, each a new frame."""
    sender = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=190)
    receiver = mavlink.MAVLink(None)
    data = b""
    for _ in range(count):
        data += mavlink.MAVLink_mission_clear_all_message(1, 1, 0).pack(sender)
        sender.seq = (sender.seq + 1) % 256  # as MAVLink.send numbers each frame
    return receiver.parse_buffer(data)


def test_a_copy_is_dropped_and_a_resent_request_is_not():
    repeated = RepeatedFrames()
    first, resent = _frames(2)  # the same request sent twice: two sequence numbers
    assert not repeated.heard_before(first, 0.0)
    assert repeated.heard_before(first, 0.1)  # the radio's copy of it
    assert not repeated.heard_before(resent, 0.1)
    (other_sender,) = _frames(1, system_id=254)  # sequence number 0 too, another sender
    assert not repeated.heard_before(other_sender, 0.1)
    assert repeated.repeats == 1


def test_a_copy_is_recognised_within_the_last_frames_only():
    repeated = RepeatedFrames()
    frames = _frames(RECENT_FRAMES + 1)
    for frame in frames:
        assert not repeated.heard_before(frame, 0.0)
    assert repeated.heard_before(frames[1], 0.0)  # RECENT_FRAMES frames back
    assert not repeated.heard_before(frames[0], 0.0)  # forgotten: a sequence number comes back


def test_the_same_frame_later_is_a_sender_started_again():
    """A ground station that connects again numbers its frames from 0 again: its request,
    identical to one of its first connection's, is a new one once REPEAT_WINDOW_S has
    passed."""
    repeated = RepeatedFrames()
    (request,) = _frames(1)
    assert not repeated.heard_before(request, 10.0)
    assert repeated.heard_before(request, 10.0 + REPEAT_WINDOW_S)
    assert not repeated.heard_before(request, 10.0 + 2.0 * REPEAT_WINDOW_S + 0.01)
    assert repeated.repeats == 1
