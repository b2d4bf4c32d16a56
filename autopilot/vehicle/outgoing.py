"""What a protocol core hands its shell to send: a message and whom it answers."""

from __future__ import annotations

import os
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink

Address = tuple[int, int]
"""(system id, component id) of a MAVLink component."""


@dataclass(frozen=True)
class Outgoing:
    """A message for the shell to send.

    Attributes
    ----------
    message : pymavlink MAVLink_message
        The message, not yet packed (the shell packs it with its own ids).
    target : tuple[int, int] or None
        (system, component) it answers, so the shell replies on that link; None means
        every ground-station link.
    """

    message: mavlink.MAVLink_message
    target: Address | None
