"""Scenario and mission files with random contents: a clear error naming the file (and the
place, where there is one), never a traceback (hypothesis)."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gcs.mission_file import MissionFileError, read_mission_file
from plant.scenario import ScenarioError, load_scenario

REPO = Path(__file__).resolve().parents[2]
SOURCES = {
    ".waypoints": (REPO / "missions" / "thesis.waypoints").read_bytes(),
    ".plan": (REPO / "missions" / "thesis.plan").read_bytes(),
    ".toml": (REPO / "missions" / "thesis_case2.toml").read_bytes(),
}


@st.composite
def damaged(draw, source: bytes) -> bytes:
    """The real file with bytes replaced, cut, inserted or lines shuffled, or random bytes."""
    kind = draw(st.sampled_from(["replace", "cut", "insert", "lines", "random"]))
    if kind == "random":
        return draw(st.binary(max_size=400))
    data = bytearray(source)
    if kind == "cut":
        return bytes(data[: draw(st.integers(0, len(data)))])
    if kind == "lines":
        lines = bytes(data).split(b"\n")
        return b"\n".join(draw(st.permutations(lines))[: draw(st.integers(0, len(lines)))])
    for _ in range(draw(st.integers(1, 8))):
        i = draw(st.integers(0, len(data) - 1))
        chunk = draw(st.sampled_from([b"nan", b"-1", b"1e999", b"\xff", b'"', b"[", b"=", b"\t"]))
        if kind == "replace":
            data[i : i + len(chunk)] = chunk
        else:
            data[i:i] = chunk
    return bytes(data)


@pytest.mark.parametrize("suffix", sorted(SOURCES))
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow,
          HealthCheck.function_scoped_fixture])  # fmt: skip
@given(data=st.data())
def test_random_file_contents_give_a_clear_error_naming_the_file(tmp_path, suffix, data):
    path = tmp_path / f"fuzzed{suffix}"
    path.write_bytes(data.draw(damaged(SOURCES[suffix])))
    expected = ScenarioError if suffix == ".toml" else MissionFileError
    try:
        (load_scenario if suffix == ".toml" else read_mission_file)(path)
    except expected as err:
        assert path.name in str(err)
