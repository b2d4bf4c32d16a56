"""Chunked STATUSTEXT: what the node sends, the ground station puts back together."""

from __future__ import annotations

import pytest

from autopilot.node.node import AutopilotNode
from gcs.mavlink_wire import as_received
from gcs.statustext import StatusTextAssembler


@pytest.mark.parametrize("length", [10, 50, 58, 100, 149])
def test_long_texts_round_trip_through_chunks(length: int) -> None:
    text = "".join(chr(ord("a") + i % 26) for i in range(length))
    node = AutopilotNode()
    node.drain()
    node._status(text)
    messages = [as_received(o.message, 1, 1) for o in node.drain()]
    assert all(len(m.text) <= 50 for m in messages)
    assembler = StatusTextAssembler()
    done = [t for t in (assembler.add(m) for m in messages) if t is not None]
    assert done == [text]
