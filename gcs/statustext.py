"""Reassembly of chunked STATUSTEXT messages (MAVLink 2).

A text longer than 50 characters travels as several STATUSTEXT messages with the same
non-zero ``id`` and increasing ``chunk_seq``; the last chunk is the one shorter than 50
characters (a text of exactly a multiple of 50 ends with an empty chunk). ``id == 0`` is a
text in one message.
"""

from __future__ import annotations

from dataclasses import dataclass, field

CHUNK_LENGTH = 50


@dataclass
class StatusTextAssembler:
    """Collects chunks per (sender system, id); :meth:`add` returns each complete text."""

    _pending: dict[tuple[int, int], list[str]] = field(default_factory=dict)

    def add(self, msg: object) -> str | None:
        """Feed one STATUSTEXT; the whole text once it is complete, else None."""
        text = msg.text if isinstance(msg.text, str) else msg.text.decode("utf-8", "replace")
        text = text.split("\x00", 1)[0]
        text_id = getattr(msg, "id", 0) or 0
        if text_id == 0:
            return text
        key = (msg.get_srcSystem(), text_id)
        parts = self._pending.setdefault(key, [])
        if getattr(msg, "chunk_seq", 0) == 0:
            parts.clear()
        parts.append(text)
        if len(text.encode("utf-8")) < CHUNK_LENGTH:
            del self._pending[key]
            return "".join(parts)
        return None
