"""MAVProxy driven through its console on pipes, for the tests (headless: commands typed on
stdin, replies read from stdout, every wait with a deadline)."""

from __future__ import annotations

import queue
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

MAVPROXY = Path(sys.executable).parent / "mavproxy.py"


class MavproxyConsole:
    """MAVProxy with its console on pipes; every wait has a deadline."""

    def __init__(self, master_url: str, workdir: Path) -> None:
        self.proc = subprocess.Popen(
            [
                sys.executable,
                str(MAVPROXY),
                "--master",
                master_url,
                "--source-system",
                "255",
                "--state-basedir",
                str(workdir),
            ],
            cwd=workdir,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
        )
        self.lines: list[str] = []
        self._queue: queue.Queue[str | None] = queue.Queue()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self._queue.put(line.rstrip("\n"))
        self._queue.put(None)

    def send(self, command: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def expect(self, pattern: str, timeout_s: float) -> re.Match:
        """The first new output line matching ``pattern``."""
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            try:
                line = self._queue.get(timeout=left)
            except queue.Empty:
                break
            if line is None:
                break
            self.lines.append(line)
            match = re.search(pattern, line)
            if match:
                return match
        tail = "\n".join(self.lines[-15:])
        raise AssertionError(f"MAVProxy printed no {pattern!r} within {timeout_s} s:\n{tail}")

    def stop(self) -> None:
        if self.proc.poll() is None:
            try:
                self.send("exit")
                self.proc.wait(10)
            except (BrokenPipeError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait(10)
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        self._reader.join(10)
        if self.proc.stdout is not None:
            self.proc.stdout.close()


def same_items(got, expected, tol_deg: float) -> None:
    """Assert two plans are the same item for item, positions within ``tol_deg``."""
    assert len(got) == len(expected)
    for a, b in zip(got, expected, strict=True):
        assert (a.seq, a.frame, a.command, a.current, a.autocontinue) == (
            b.seq,
            b.frame,
            b.command,
            b.current,
            b.autocontinue,
        )
        assert (a.param1, a.param2, a.param3, a.param4, a.z) == (
            b.param1,
            b.param2,
            b.param3,
            b.param4,
            b.z,
        )
        assert abs(a.x - b.x) * 1e-7 <= tol_deg and abs(a.y - b.y) * 1e-7 <= tol_deg
