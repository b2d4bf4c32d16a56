"""MAVLink 2 wire round trip for in-memory links.

A message built in Python has no header until it is packed; a core that reads
``get_srcSystem()`` (to reply to whoever asked, or to ignore other systems) needs one. The
in-memory link of the one-process Monte-Carlo and the tests therefore send every message
through the real wire format: packed by a sender with the given ids, parsed back by a
receiver, exactly as over UDP (CRC, MAVLink 2 payload truncation, param_id padding).
The other way, from the vehicle to the ground station, a message only gets the header it
would carry (:func:`with_header`): the ground station reads it, the flight does not depend
on it, and there are many.
"""

from __future__ import annotations

import copy
import os

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink

__all__ = ["as_received", "with_header"]


def as_received(
    msg: mavlink.MAVLink_message, src_system: int, src_component: int
) -> mavlink.MAVLink_message:
    """The message as a receiver parses it after ``src_system/src_component`` sent it.

    Parameters
    ----------
    msg : pymavlink MAVLink_message
        The message to send; left unchanged.
    src_system : int
        Sender system id, 0..255.
    src_component : int
        Sender component id, 0..255.

    Returns
    -------
    pymavlink MAVLink_message
        A new message object parsed from the packed bytes, with ``get_srcSystem()``,
        ``get_srcComponent()`` and float32-rounded float fields, as received over a link.

    Raises
    ------
    ValueError
        An id outside 0..255, or the bytes do not parse back into exactly one message.
    """
    for label, value in (("src_system", src_system), ("src_component", src_component)):
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 255:
            raise ValueError(f"{label}: expected an integer 0..255, got {value!r}")
    sender = mavlink.MAVLink(None, srcSystem=src_system, srcComponent=src_component)
    data = copy.copy(msg).pack(sender)  # a copy: packing writes the header into the object
    receiver = mavlink.MAVLink(None)
    parsed = receiver.parse_buffer(data) or []
    if len(parsed) != 1:
        raise ValueError(
            f"as_received: expected {msg.get_type()} to parse back as one message,"
            f" got {len(parsed)}"
        )
    return parsed[0]


def with_header(
    msg: mavlink.MAVLink_message, src_system: int, src_component: int
) -> mavlink.MAVLink_message:
    """``msg`` itself with the header ``src_system/src_component`` would send it with
    (sequence number 0), so that ``get_srcSystem()`` and ``get_srcComponent()`` answer;
    its fields are left as they are."""
    msg._header = mavlink.MAVLink_header(msg.get_msgId(), 0, 0, 0, 0, src_system, src_component)
    return msg
