"""Frames a receiver has just heard, to drop one that comes again.

A radio that repeats a datagram delivers the same MAVLink frame twice: the same sender,
sequence number, message id and checksum. A sender never sends that twice on purpose (each
frame takes the next sequence number, and a re-sent request is a new frame), so a receiver
drops the copy: answered twice, it confuses the protocols (a copy of MISSION_CLEAR_ALL that
arrives after the next upload clears it, a second PARAM_VALUE echo reads as a refusal, a
second MISSION_ACK ends the next transfer). Every program's ground-station link uses it.
"""

from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pymavlink.dialects.v20 import common as mavlink

#: Frames remembered: a repeat comes within a few frames, and a sender's sequence number
#: wraps after 256.
RECENT_FRAMES = 64
#: How long a frame is remembered [s, the receiver's clock]: a radio's copy comes within a
#: fraction of a second (the fault layer's within its delay and 0.1 s hold), while a sender
#: started again numbers its frames from 0 again, and its identical frame a while later is a
#: new one (a ground station reconnecting, a test's next connection).
REPEAT_WINDOW_S = 0.5


class RepeatedFrames:
    """The last :data:`RECENT_FRAMES` frames heard on one link, each for
    :data:`REPEAT_WINDOW_S`; ``repeats`` counts the copies :meth:`heard_before` found."""

    def __init__(self) -> None:
        self._recent: deque[tuple[tuple[int, int, int, int, int], float]] = deque(
            maxlen=RECENT_FRAMES
        )
        self.repeats = 0

    def heard_before(self, msg: mavlink.MAVLink_message, now_s: float) -> bool:
        """True if ``msg`` (as parsed, with its header) repeats a frame heard within
        REPEAT_WINDOW_S before ``now_s`` [s, monotonic]; else remember it."""
        frame = (
            msg.get_srcSystem(),
            msg.get_srcComponent(),
            msg.get_seq(),
            msg.get_msgId(),
            msg.get_crc(),
        )
        if any(seen == frame and now_s - t_s <= REPEAT_WINDOW_S for seen, t_s in self._recent):
            self.repeats += 1
            return True
        self._recent.append((frame, now_s))
        return False
