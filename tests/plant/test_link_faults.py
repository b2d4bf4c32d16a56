"""The seeded faulty link: parsing, rates, reordering, corruption, determinism."""

from __future__ import annotations

import pytest

from plant.link_faults import REORDER_HOLD_S, LinkFaults, LinkFaultsError, faults_per_link


def _run(faults: LinkFaults, n: int = 5000, stream: int = 0) -> list[bytes]:
    channel = faults.channel(stream)
    out: list[bytes] = []
    for i in range(n):
        out += channel.transmit(i.to_bytes(4, "big") * 4, i * 0.01)
    out += channel.due(n * 0.01 + 10.0)
    return out


def test_parse_reads_every_key_and_rejects_bad_ones():
    f = LinkFaults.parse("loss=0.3, dup=0.1,reorder=0.2,delay_ms=20,corrupt=0.05,seed=7")
    assert (f.loss, f.dup, f.reorder, f.delay_ms, f.corrupt, f.seed) == (
        0.3,
        0.1,
        0.2,
        20.0,
        0.05,
        7,
    )
    assert LinkFaults.parse("").is_clean
    with pytest.raises(LinkFaultsError, match=r"'lost=0\.3' is not KEY=VALUE"):
        LinkFaults.parse("lost=0.3")
    with pytest.raises(LinkFaultsError, match=r"loss must be in \[0, 1\], got 1.5"):
        LinkFaults.parse("loss=1.5")
    with pytest.raises(LinkFaultsError, match="delay_ms='x' is not a number"):
        LinkFaults.parse("delay_ms=x")
    with pytest.raises(LinkFaultsError, match="delay_ms='nan' is not finite"):
        LinkFaults.parse("delay_ms=nan")


def test_per_link_specs_name_their_link():
    both = faults_per_link(["loss=0.1", "gcs:loss=0.3"], ("plant", "gcs"))
    assert both["plant"].loss == 0.1 and both["gcs"].loss == 0.3
    with pytest.raises(LinkFaultsError, match="no link 'radio'; expected one of plant, gcs"):
        faults_per_link(["radio:loss=0.1"], ("plant", "gcs"))


def test_loss_and_duplicate_rates_match_the_probabilities():
    out = _run(LinkFaults(loss=0.3, dup=0.2, seed=1), n=20000)
    # E[delivered] = n (1 - loss)(1 + dup) = 16800; 4 sigma ~ 330
    assert abs(len(out) - 16800) < 330
    assert len(set(out)) == pytest.approx(20000 * 0.7, rel=0.02)


def test_same_seed_same_faults_other_seed_or_stream_other_faults():
    faults = LinkFaults(loss=0.3, dup=0.1, reorder=0.1, delay_ms=30, corrupt=0.1, seed=5)
    assert _run(faults) == _run(faults)
    assert _run(faults) != _run(faults, stream=1)
    assert _run(faults) != _run(LinkFaults(**{**faults.__dict__, "seed": 6}))


def test_reordered_datagrams_arrive_after_their_successor():
    channel = LinkFaults(reorder=1.0).channel(0)
    assert channel.transmit(b"a", 0.0) == []  # held back
    # b is held too; pushing it releases a, whose successor went into the channel
    assert channel.transmit(b"b", 0.001) == [b"a"]
    assert channel.due(0.05) == []
    assert channel.due(0.001 + REORDER_HOLD_S) == [b"b"]  # no successor: released late
    swapped = LinkFaults(reorder=0.5, seed=4).channel(0)
    out = [d for i in range(100) for d in swapped.transmit(bytes([i]), i * 1e-3)]
    out += swapped.due(1.0)
    assert sorted(out) == [bytes([i]) for i in range(100)] and out != sorted(out)


def test_delay_stays_within_its_bound_and_keeps_every_datagram():
    channel = LinkFaults(delay_ms=50, seed=3).channel(0)
    for i in range(200):
        assert all(d != bytes([i]) for d in channel.transmit(bytes([i]), 0.0))
    assert channel.next_due_s <= 0.05
    assert sorted(channel.due(0.05)) == [bytes([i]) for i in range(200)]


def test_corruption_changes_bytes_but_not_length():
    out = _run(LinkFaults(corrupt=1.0, seed=2), n=500)
    originals = {i.to_bytes(4, "big") * 4 for i in range(500)}
    assert len(out) == 500
    assert all(len(d) == 16 and d not in originals for d in out)
