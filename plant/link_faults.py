"""A poor radio link on demand: seeded loss, duplication, reordering, delay and corruption.

A thin layer under a MAVLink connection that works on datagrams (bytes in, bytes out), so
that every program can run over a bad link without a radio: ``otter-plant``,
``otter-autopilot`` and the ground station pass each datagram they send and each one they
receive through a :class:`FaultyChannel` (one per direction) built from the
``--link-faults`` specification, and the in-process link does the same with packed messages
on its virtual clock. The MAVLink protocols above must cope: the mission and parameter
protocols retry, the lockstep resends.

The specification is ``loss=P,dup=P,reorder=P,delay_ms=D,corrupt=P[,seed=N]``, every key
optional (see :meth:`LinkFaults.parse`). Per datagram, in this order:

- lost with probability ``loss``;
- otherwise sent twice with probability ``dup``;
- each copy has 1 to 3 random bytes flipped with probability ``corrupt`` (the CRC or the
  signature must catch it);
- each copy is delayed by a uniform draw in [0, ``delay_ms``] milliseconds;
- each copy is held back with probability ``reorder`` until the next datagram has gone
  (or ``REORDER_HOLD_S`` passes), so that the two arrive swapped.

Everything random comes from one ``numpy.random.Generator`` per channel seeded by
(``seed``, stream): the same seed gives the same faults for the same traffic.
"""

from __future__ import annotations

import argparse
import heapq
import math
from dataclasses import dataclass, field, fields

import numpy as np

__all__ = [
    "REORDER_HOLD_S",
    "FaultyChannel",
    "LinkFaults",
    "LinkFaultsError",
    "add_link_faults_option",
    "faults_per_link",
    "named_links",
]

REORDER_HOLD_S = 0.1
"""Longest time a reordered datagram waits for a successor [s, of the channel's clock]."""

_PROBABILITIES = ("loss", "dup", "reorder", "corrupt")


class LinkFaultsError(ValueError):
    """A ``--link-faults`` specification that cannot be understood."""


@dataclass(frozen=True)
class LinkFaults:
    """What a faulty link does to datagrams.

    Parameters
    ----------
    loss, dup, reorder, corrupt : float
        Probabilities per datagram, in [0, 1].
    delay_ms : float
        Largest added delay [ms], >= 0 (uniform in [0, delay_ms]).
    seed : int
        Seed of the fault draws, >= 0.
    """

    loss: float = 0.0
    dup: float = 0.0
    reorder: float = 0.0
    delay_ms: float = 0.0
    corrupt: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in _PROBABILITIES:
            value = getattr(self, name)
            if not (isinstance(value, int | float) and 0.0 <= value <= 1.0):
                raise LinkFaultsError(f"link faults: {name} must be in [0, 1], got {value!r}")
        if not (math.isfinite(self.delay_ms) and self.delay_ms >= 0.0):
            raise LinkFaultsError(f"link faults: delay_ms must be >= 0, got {self.delay_ms!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise LinkFaultsError(f"link faults: seed must be an integer >= 0, got {self.seed!r}")

    @classmethod
    def parse(cls, text: str) -> LinkFaults:
        """``"loss=0.3,dup=0.1,reorder=0.1,delay_ms=20,corrupt=0.05,seed=7"`` -> LinkFaults.

        Raises
        ------
        LinkFaultsError
            An unknown key, a value that is not a number, or one out of its range.
        """
        known = {f.name for f in fields(cls)}
        values: dict[str, float | int] = {}
        for part in filter(None, (p.strip() for p in text.split(","))):
            key, sep, value = part.partition("=")
            key = key.strip()
            if not sep or key not in known:
                raise LinkFaultsError(
                    f"link faults {text!r}: {part!r} is not KEY=VALUE with KEY one of "
                    + ", ".join(f.name for f in fields(cls))
                )
            try:
                values[key] = int(value) if key == "seed" else float(value)
            except ValueError:
                raise LinkFaultsError(
                    f"link faults {text!r}: {key}={value!r} is not a number"
                ) from None
            if key != "seed" and not math.isfinite(values[key]):
                raise LinkFaultsError(f"link faults {text!r}: {key}={value!r} is not finite")
        return cls(**values)

    @property
    def is_clean(self) -> bool:
        """True if the link does nothing to datagrams."""
        return not any(getattr(self, name) for name in (*_PROBABILITIES, "delay_ms"))

    def channel(self, stream: int) -> FaultyChannel:
        """A channel for one direction of one link; ``stream`` (>= 0) tells them apart."""
        return FaultyChannel(self, stream)


@dataclass
class FaultCounts:
    """What a channel did, datagram by datagram."""

    passed: int = 0
    lost: int = 0
    duplicated: int = 0
    corrupted: int = 0
    reordered: int = 0
    delayed: int = 0


@dataclass(order=True)
class _Queued:
    due_s: float
    order: int
    data: bytes = field(compare=False)
    tag: object = field(compare=False, default=None)


class FaultyChannel:
    """One direction of a faulty link: datagrams in with :meth:`push`, out with :meth:`due`.

    Parameters
    ----------
    faults : LinkFaults
        What to do.
    stream : int
        Which direction of which link (mixed into the seed), >= 0.
    """

    def __init__(self, faults: LinkFaults, stream: int) -> None:
        self.faults = faults
        self.counts = FaultCounts()
        self._rng = np.random.default_rng((faults.seed, stream))
        self._queue: list[_Queued] = []
        self._held: list[_Queued] = []
        self._order = 0

    def push(self, data: bytes, now_s: float, tag: object = None) -> None:
        """Hand one datagram to the channel at ``now_s`` [s, the caller's clock]; ``tag``
        (an address, say) comes out with it from :meth:`due_tagged`."""
        f = self.faults
        rng = self._rng
        if f.loss and rng.random() < f.loss:
            self.counts.lost += 1
            return
        copies = 1
        if f.dup and rng.random() < f.dup:
            copies = 2
            self.counts.duplicated += 1
        # A datagram that goes out releases the ones held back for it (after itself).
        held, self._held = self._held, []
        for _ in range(copies):
            copy = data
            if f.corrupt and data and rng.random() < f.corrupt:
                copy = self._corrupt(data)
                self.counts.corrupted += 1
            delay_s = rng.uniform(0.0, f.delay_ms * 1e-3) if f.delay_ms else 0.0
            if delay_s:
                self.counts.delayed += 1
            if f.reorder and rng.random() < f.reorder:
                self.counts.reordered += 1
                self._held.append(self._entry(now_s + delay_s + REORDER_HOLD_S, copy, tag))
            else:
                self._put(self._entry(now_s + delay_s, copy, tag))
        for entry in held:
            # Strictly after the datagram that overtook it.
            self._put(self._entry(max(now_s, self._queue_tail_s()), entry.data, entry.tag))
        self.counts.passed += copies

    def due(self, now_s: float) -> list[bytes]:
        """The datagrams to deliver at ``now_s``, in delivery order."""
        return [data for data, _tag in self.due_tagged(now_s)]

    def due_tagged(self, now_s: float) -> list[tuple[bytes, object]]:
        """:meth:`due`, each datagram with the tag it was pushed with."""
        for entry in [e for e in self._held if e.due_s <= now_s]:
            self._held.remove(entry)
            self._put(entry)
        out = []
        queue = self._queue
        while queue and queue[0].due_s <= now_s:
            entry = heapq.heappop(queue)
            out.append((entry.data, entry.tag))
        return out

    def transmit(self, data: bytes, now_s: float) -> list[bytes]:
        """:meth:`push` then :meth:`due`: what goes out now (the datagram, a copy, others)."""
        self.push(data, now_s)
        return self.due(now_s)

    def transmit_tagged(self, data: bytes, now_s: float, tag: object) -> list[tuple[bytes, object]]:
        """:meth:`transmit` with tags (see :meth:`push`)."""
        self.push(data, now_s, tag)
        return self.due_tagged(now_s)

    @property
    def next_due_s(self) -> float | None:
        """When the next waiting datagram is due [s], None if none waits."""
        times = [e.due_s for e in self._held]
        if self._queue:
            times.append(self._queue[0].due_s)
        return min(times) if times else None

    def _entry(self, due_s: float, data: bytes, tag: object) -> _Queued:
        self._order += 1
        return _Queued(due_s, self._order, data, tag)

    def _put(self, entry: _Queued) -> None:
        heapq.heappush(self._queue, entry)

    def _queue_tail_s(self) -> float:
        return max((e.due_s for e in self._queue), default=-math.inf)

    def _corrupt(self, data: bytes) -> bytes:
        out = bytearray(data)
        for _ in range(int(self._rng.integers(1, 4))):
            out[int(self._rng.integers(len(out)))] ^= int(self._rng.integers(1, 256))
        return bytes(out)


def faults_per_link(specs: list[str], links: tuple[str, ...]) -> dict[str, LinkFaults]:
    """``--link-faults`` options of a program with several links -> faults of each link.

    Each spec is ``LINK:KEY=VALUE,...`` for one link (``LINK`` one of ``links``) or
    ``KEY=VALUE,...`` for every link; a later option for a link replaces an earlier one.
    Each link gets its own seed stream (its position in ``links``), so two links with the
    same spec do not lose the same datagrams.

    Raises
    ------
    LinkFaultsError
        An unknown link name or a bad spec.
    """
    out: dict[str, LinkFaults] = {}
    for spec in specs:
        name, rest = _split_link(spec)
        if name is not None:
            if name not in links:
                raise LinkFaultsError(
                    f"link faults {spec!r}: no link {name!r}; expected one of {', '.join(links)}"
                )
            out[name] = LinkFaults.parse(rest)
        else:
            out.update(dict.fromkeys(links, LinkFaults.parse(rest)))
    return out


def named_links(specs: list[str]) -> set[str]:
    """The links that ``--link-faults`` options name (``LINK:SPEC``); a spec without a name
    applies to every link a program has, and names none."""
    return {name for name, _ in map(_split_link, specs) if name is not None}


def _split_link(spec: str) -> tuple[str | None, str]:
    """``LINK:SPEC`` -> (LINK, SPEC); a spec without a link name -> (None, spec)."""
    name, sep, rest = spec.partition(":")
    return (name, rest) if sep and "=" not in name else (None, spec)


def add_link_faults_option(parser: argparse.ArgumentParser, *, links: tuple[str, ...]) -> None:
    """``--link-faults`` (repeatable), as every program spells it; read it with
    :func:`faults_per_link`. ``links``: the program's link names, () for a program with one
    link (then no ``LINK:`` prefix)."""
    where = f"[LINK:] ({', '.join(links)}; none: every link) " if links else ""
    parser.add_argument(
        "--link-faults",
        action="append",
        default=[],
        metavar="[LINK:]SPEC" if links else "SPEC",
        help=f"{where}simulate a poor radio: loss=P,dup=P,reorder=P,delay_ms=D,corrupt=P,seed=N",
    )
