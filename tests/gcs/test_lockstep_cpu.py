"""gcs.lockstep_cpu and ``--cpu``: each UDP SITL claims a CPU of its own for its plant and
autopilot, gives it back when it ends or dies, and the programs refuse a CPU they may not use."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.lockstep_cpu import claim_lockstep_cpu
from gcs.sitl import program_commands

REPO = Path(__file__).resolve().parents[2]
CPUS = sorted(os.sched_getaffinity(0))
needs_two_cpus = pytest.mark.skipif(len(CPUS) < 2, reason="one CPU: nothing to claim")


@needs_two_cpus
def test_claims_take_distinct_cpus_until_none_is_left_and_a_release_frees_one(tmp_path):
    claims = [claim_lockstep_cpu(tmp_path) for _ in CPUS]
    assert [claim.cpu for claim in claims] == CPUS
    extra = claim_lockstep_cpu(tmp_path)
    assert extra.cpu is None  # every CPU taken: unpinned
    claims[1].release()
    claims[1].release()  # idempotent
    again = claim_lockstep_cpu(tmp_path)
    assert again.cpu == CPUS[1]
    for claim in (*claims, again):
        claim.release()


@needs_two_cpus
def test_the_claim_of_a_process_that_died_is_free_again(tmp_path):
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from pathlib import Path; "
            "from gcs.lockstep_cpu import claim_lockstep_cpu; "
            f"c = claim_lockstep_cpu(Path({str(tmp_path)!r})); print(c.cpu, flush=True); "
            "time.sleep(60)",
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert int(holder.stdout.readline()) == CPUS[0]
        with claim_lockstep_cpu(tmp_path) as meanwhile:
            assert meanwhile.cpu == CPUS[1]
    finally:
        holder.kill()
        holder.wait(timeout=30)
    with claim_lockstep_cpu(tmp_path) as after:
        assert after.cpu == CPUS[0]


def test_the_udp_programs_get_the_cpu_and_the_internal_plant_none(tmp_path):
    common = dict(seed=1, plant_port=5001, gcs_port=5002, truth_path=tmp_path / "t.csv", cpu=1)
    udp = program_commands("missions/default.toml", plant="udp", **common)
    assert [cmd[cmd.index("--cpu") + 1] for cmd, _ in udp] == ["1", "1"]
    (internal, _log), *rest = program_commands("missions/default.toml", plant="internal", **common)
    assert not rest and "--cpu" not in internal


@pytest.mark.parametrize(
    ("module", "prog"),
    [("plant.process", "otter-plant"), ("autopilot.node.process", "otter-autopilot")],
)
def test_a_program_refuses_a_cpu_it_may_not_use(module, prog):
    bad = max(CPUS) + 1
    done = subprocess.run(
        [sys.executable, "-m", module, "--cpu", str(bad)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2
    allowed = ", ".join(str(c) for c in CPUS)
    assert f"{prog}: --cpu {bad}: not one of the CPUs this process may use ({allowed})" in (
        done.stderr
    )
