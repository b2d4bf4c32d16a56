"""The logs of a SITL run end at the mission's completion (gcs.log_end)."""

from pathlib import Path

from gcs.log_end import end_logs_at


def _log(path: Path, times: list[float]) -> None:
    path.write_text("t,x\n" + "".join(f"{t!r},{i}.5\n" for i, t in enumerate(times)))


def test_rows_after_the_end_are_dropped_and_the_rest_kept_byte_for_byte(tmp_path: Path) -> None:
    truth, obstacles = tmp_path / "truth.csv", tmp_path / "obstacles.csv"
    times = [k * 20_000 * 1e-6 for k in range(12)]  # as the plant computes them
    _log(truth, times)
    _log(obstacles, [0.0])
    kept = truth.read_text().splitlines(keepends=True)[:9]  # header, t = 0 .. 0.14 s
    end_logs_at((truth, obstacles, tmp_path / "missing.csv"), 0.14)
    assert truth.read_text() == "".join(kept)
    assert obstacles.read_text() == "t,x\n0.0,0.5\n"
    assert not (tmp_path / "missing.csv").exists()


def test_a_log_that_ends_before_the_end_is_left_alone(tmp_path: Path) -> None:
    truth = tmp_path / "truth.csv"
    _log(truth, [0.0, 0.02, 0.04])
    before = truth.read_bytes()
    end_logs_at((truth,), 10.0)
    assert truth.read_bytes() == before
    header_only = tmp_path / "empty.csv"
    header_only.write_text("t,x\n")
    end_logs_at((header_only,), 0.0)
    assert header_only.read_text() == "t,x\n"
