"""The truth CSV: the same bytes whether its rows are formatted inline or by the formatter
process, every float read back exactly, and a formatter that fails is an error, not a short
file."""

from __future__ import annotations

import signal

import numpy as np
import pytest

from gcs.metrics import load_truth
from plant.scenario import load_scenario
from plant.sim import PlantSim
from plant.truth_log import TruthLogWriter

STEPS = 700  # more rows than one read of the formatter process takes


def _fly(writer: TruthLogWriter, sim: PlantSim) -> np.ndarray:
    rows = [sim.truth_row().copy()]
    writer.write(sim)
    for k in range(STEPS):
        sim.step_commands(0.8, 0.4 + 0.3 * np.sin(k / 50.0))
        rows.append(sim.truth_row().copy())
        writer.write(sim)
    writer.close()
    return np.array(rows)


@pytest.mark.parametrize("impact", [False, True])
def test_the_formatter_process_writes_the_inline_file_byte_for_byte(tmp_path, impact):
    scenario = load_scenario("missions/thesis_case2.toml")
    inline, piped = tmp_path / "inline.csv", tmp_path / "piped.csv"
    rows = _fly(TruthLogWriter(inline, impact=impact), PlantSim(scenario))
    _fly(TruthLogWriter(piped, impact=impact, formatter_process=True), PlantSim(scenario))
    assert piped.read_bytes() == inline.read_bytes()
    np.testing.assert_array_equal(load_truth(piped).rows(), rows)  # exact floats


def test_rows_given_at_once_go_through_the_formatter_process_too(tmp_path):
    rows = np.random.default_rng(7).normal(size=(300, 17)) * 1e3
    inline, piped = tmp_path / "inline.csv", tmp_path / "piped.csv"
    for path, process in ((inline, False), (piped, True)):
        writer = TruthLogWriter(path, formatter_process=process)
        writer.write_rows(rows.tolist())
        writer.close()
    assert piped.read_bytes() == inline.read_bytes()


def test_a_flush_shows_a_reader_every_row_the_formatter_process_was_given(tmp_path):
    path = tmp_path / "truth.csv"
    rows = np.random.default_rng(3).normal(size=(2 * STEPS, 17))
    writer = TruthLogWriter(path, formatter_process=True)
    written = 0
    try:
        for count in (1, 5, STEPS):  # fewer rows than one read of the process, then more
            writer.write_rows(rows[written : written + count].tolist())
            written += count
            writer.flush()
            assert len(path.read_text().splitlines()) == 1 + written  # the header and each row
    finally:
        writer.close()
    np.testing.assert_array_equal(np.loadtxt(path, delimiter=",", skiprows=1), rows[:written])


def test_a_formatter_process_that_died_is_an_error_at_close(tmp_path):
    writer = TruthLogWriter(tmp_path / "truth.csv", formatter_process=True)
    writer._formatter.send_signal(signal.SIGKILL)
    writer._formatter.wait()
    with pytest.raises(OSError):  # the pipe is broken, or the exit status says so
        for _ in range(200):  # more than the pipe's buffer holds
            writer.write_rows(np.zeros((100, 17)).tolist())
        writer.close()
