"""SITL programs forked from the test's process (gcs.forked_program) behave as started ones:
their output goes to their log, their exit status and their end by a signal come back."""

from __future__ import annotations

import signal
import subprocess
import sys

import pytest

from gcs.forked_program import ForkedProgram, start_program


def _program(tmp_path, *argv: str) -> tuple[ForkedProgram | subprocess.Popen, object]:
    log = open(tmp_path / "program.log", "w")  # noqa: SIM115 - closed by the caller
    return start_program([sys.executable, "-m", "plant.process", *argv], log), log


def test_a_forked_program_writes_its_log_and_returns_its_status(tmp_path):
    program, log = _program(tmp_path, "--seed", "-1")
    assert isinstance(program, ForkedProgram)
    assert program.wait(timeout=30) == 2  # argparse's status for a bad option
    log.close()
    assert (
        "otter-plant: error: --seed: expected an integer >= 0, got -1"
        in (tmp_path / "program.log").read_text()
    )


def test_a_forked_program_runs_until_killed(tmp_path):
    program, log = _program(tmp_path, "--listen", "udpin:127.0.0.1:0")
    with pytest.raises(subprocess.TimeoutExpired):
        program.wait(timeout=0.5)  # waiting for an autopilot
    assert program.poll() is None
    program.kill()
    assert program.wait(timeout=30) == -signal.SIGKILL
    program.kill()  # ended and waited for: nothing to signal
    log.close()


def test_other_commands_start_as_usual(tmp_path):
    with open(tmp_path / "program.log", "w") as log:
        program = start_program([sys.executable, "-c", "print('hello')"], log)
        assert isinstance(program, subprocess.Popen)
        assert program.wait(timeout=30) == 0
    assert (tmp_path / "program.log").read_text() == "hello\n"
