"""The pytest plugin (gcs.pytest_plugin), run as a user runs it: pytest in a subprocess on a
test file of their own. A failing test keeps its tlog, truth and plots and its report says
where; a passing one leaves nothing; two UDP tests under pytest-xdist do not clash; the
README's example command runs as written."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
CASE1 = REPO / "missions" / "thesis_case1.toml"
MISSION = REPO / "missions" / "thesis.waypoints"


def _pytest(cwd: Path, *args: str, timeout: float = 300.0) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST_")}
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


def _user_test(path: Path, body: str) -> Path:
    path.write_text(
        textwrap.dedent(
            f"""
            CASE1 = {str(CASE1)!r}
            MISSION = {str(MISSION)!r}
            """
        )
        + textwrap.dedent(body)
    )
    return path


@pytest.mark.slow
def test_a_failing_test_keeps_tlog_truth_and_plots_and_the_report_says_where(tmp_path) -> None:
    _user_test(
        tmp_path / "test_user.py",
        """
        def test_too_strict(sitl):
            with sitl(CASE1) as boat:
                boat.upload(MISSION)
                boat.arm()
                boat.set_mode("AUTO")
                boat.wait_reached(3, within_s=90)
            assert boat.truth.max_cross_track(legs=[1, 2]) < 0.001

        def test_fine(sitl):
            with sitl(CASE1) as boat:
                boat.upload(MISSION)
                boat.arm()
                boat.set_mode("AUTO")
                boat.wait_reached(2, within_s=30)
        """,
    )
    out = tmp_path / "kept"
    done = _pytest(tmp_path, "test_user.py", "--sitl-out", str(out))
    assert done.returncode == 1, done.stdout + done.stderr
    assert "1 failed, 1 passed" in done.stdout
    kept = out / "test_user.test_too_strict"
    assert "SITL outputs" in done.stdout
    assert str(kept) in done.stdout
    names = {p.name for p in kept.iterdir()}
    assert {"run.tlog", "truth.csv", "summary.json"} <= names
    assert any(name.endswith(".png") for name in names)
    assert (kept / "run.tlog").stat().st_size > 10_000
    assert not (out / "test_user.test_fine").exists()  # passed: nothing kept


@pytest.mark.slow
def test_a_wait_timeout_in_a_user_test_names_the_kept_folder(tmp_path) -> None:
    _user_test(
        tmp_path / "test_wait.py",
        """
        def test_never_reaches(sitl):
            with sitl(CASE1, plots=False) as boat:
                boat.upload(MISSION)
                boat.arm()
                boat.set_mode("AUTO")
                boat.wait_reached(6, within_s=10)
        """,
    )
    out = tmp_path / "kept"
    done = _pytest(tmp_path, "test_wait.py", "--sitl-out", str(out))
    kept = out / "test_wait.test_never_reaches"
    assert done.returncode == 1
    assert "wait_reached(6) not seen within 10 s of simulated time" in done.stdout
    assert f"tlog, truth kept in {kept}" in done.stdout
    assert (kept / "run.tlog").exists()


@pytest.mark.slow
def test_two_udp_tests_in_parallel_do_not_clash(tmp_path) -> None:
    _user_test(
        tmp_path / "test_pair.py",
        """
        import pytest

        @pytest.mark.parametrize("seed", [1, 2])
        def test_boat(sitl, seed):
            with sitl(CASE1, seed=seed, plots=False) as boat:
                boat.upload(MISSION)
                boat.arm()
                boat.set_mode("AUTO")
                boat.wait_reached(2, within_s=30)
                assert boat.plant == "udp"
        """,
    )
    out = tmp_path / "kept"
    done = _pytest(
        tmp_path, "test_pair.py", "-n", "2", "--sitl-plant", "udp", "--sitl-keep",
        "--sitl-out", str(out),
    )  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    assert "2 passed" in done.stdout
    kept = sorted(p.name for p in out.iterdir())
    assert kept == ["test_pair.test_boat_1", "test_pair.test_boat_2"]
    for name in kept:
        assert (out / name / "plant.log").exists() and (out / name / "run.tlog").exists()
        assert (out / name / "truth.csv").stat().st_size > 10_000


@pytest.mark.slow
def test_the_readme_command_runs_as_written() -> None:
    readme = (REPO / "README.md").read_text()
    command = ".venv/bin/pytest tests/examples/test_thesis_requirements.py"
    assert f"\n{command}\n" in readme
    done = subprocess.run(
        command.split(), cwd=REPO, capture_output=True, text=True, timeout=300
    )  # writes under sitl-out/ only if it fails, in a folder of its own test name
    assert done.returncode == 0, done.stdout + done.stderr
    assert "1 passed" in done.stdout
