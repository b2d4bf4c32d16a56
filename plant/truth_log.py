"""The plant's truth log: the true state of every step, as a CSV with one schema.

``otter-plant --truth-log`` and ``otter-autopilot --sim --truth-log`` write it with
:class:`TruthLogWriter`; the ground station reads it back (``gcs.metrics.load_truth``) and
keeps the same rows in memory for in-process runs, all in :data:`TRUTH_COLUMNS` order: t [s],
the body velocities u, v, w [m/s] and rates p, q, r [rad/s], the NED position x, y, z [m], the
Euler angles phi, theta, psi [rad] (psi unwrapped), the shaft speeds n1, n2 [rad/s] and the
current V_c [m/s], beta_c [rad].
"""

from __future__ import annotations

import subprocess
import sys
from array import array
from collections import deque
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

if TYPE_CHECKING:
    import numpy as np

    from plant.obstacles import ObstacleLog
    from plant.sim import PlantSim

__all__ = ["IMPACT_COLUMN", "TRUTH_COLUMNS", "TruthLogWriter", "format_row"]

TRUTH_COLUMNS: tuple[str, ...] = (
    "t", "u", "v", "w", "p", "q", "r", "x", "y", "z", "phi", "theta", "psi", "n1", "n2",
    "V_c", "beta_c",
)  # fmt: skip
"""Columns of ``PlantSim.truth_row`` and of the truth CSV, in order."""

_FLUSH_MARK = b"\x5a\x5a\x5a\x5a\xe5\xf7\xf4\x7f"
"""A signalling NaN with a payload of its own (little-endian float64): no arithmetic produces
one, so a row of them in the formatter's stream can only be :meth:`TruthLogWriter.flush`."""

IMPACT_COLUMN = "impact_mps"
"""Truth log column after TRUTH_COLUMNS in scenarios with a quay: the speed into the quay at
the step a contact began [m/s] (``PlantSim.impact_mps``), 0 at every other step."""


def format_row(values: Iterable[float]) -> str:
    """One CSV line of floats, newline included. repr() is the shortest text that reads back
    as the same float: metrics computed from the file equal those computed in memory, bit for
    bit."""
    return ",".join(map(repr, values)) + "\n"


class TruthLogWriter:
    """CSV truth log: header ``t,u,...,beta_c`` (``,impact_mps`` with ``impact``), one row per
    simulated state.

    Formatting a row (17 shortest-repr floats) costs about as much as a plant step, so it is
    kept off the lockstep's critical path, in one of two ways:

    - inline (the default): the rows are kept as numbers when a step ends and formatted while
      the plant waits for the autopilot (:meth:`write_pending`); at most ``max_pending`` rows
      wait, and :meth:`close` writes every one;
    - ``formatter_process=True``, for a plant that never waits (inside the autopilot): the
      rows go as raw float64 through a pipe to a child process (``python -m
      plant.truth_log``) that formats and writes them on another core; :meth:`flush` and
      :meth:`close` wait for it to have written every row.

    Parameters
    ----------
    path : Path or None
        The CSV to write (created or truncated); None writes nothing.
    max_pending : int
        Rows that may wait unformatted before :meth:`write` formats them at once.
    obstacle_log : ObstacleLog or None
        Where the obstacles' true positions go at the same states (a second file, so that the
        truth CSV keeps its schema); None logs none.
    impact : bool
        Add the :data:`IMPACT_COLUMN` (a scenario with a quay).
    formatter_process : bool
        Format in a child process (see above).

    Raises
    ------
    OSError
        The file cannot be written, or the formatter process failed (at :meth:`close`, or at
        :meth:`write` once it is gone).
    """

    def __init__(
        self,
        path: Path | None,
        *,
        max_pending: int = 4096,
        obstacle_log: ObstacleLog | None = None,
        impact: bool = False,
        formatter_process: bool = False,
    ) -> None:
        self._fh: TextIO | None = None
        self._formatter: subprocess.Popen | None = None
        self._pending: deque[list[float]] = deque()
        self._max_pending = max_pending
        self._obstacles = obstacle_log
        self._impact = impact
        if path is None:
            return
        columns = (*TRUTH_COLUMNS, IMPACT_COLUMN) if impact else TRUTH_COLUMNS
        self._fh = open(path, "w", encoding="ascii", newline="\n")  # noqa: SIM115
        self._fh.write(",".join(columns) + "\n")
        if formatter_process:
            self._fh.close()
            self._fh = None
            self._formatter = subprocess.Popen(
                [sys.executable, "-m", "plant.truth_log", str(path), str(len(columns))],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                bufsize=1 << 16,
            )
            self._flush_row = _FLUSH_MARK * len(columns)

    @property
    def discards(self) -> bool:
        """True when the rows go nowhere (no path, no obstacle log)."""
        return self._fh is None and self._formatter is None and self._obstacles is None

    @property
    def pending(self) -> int:
        """Rows taken but not yet formatted."""
        return len(self._pending)

    def write(self, sim: PlantSim) -> None:
        """Take the current state of ``sim`` as the next row."""
        self.write_step(sim.time_s, sim.truth_row(), sim.impact_mps)

    def write_step(self, t_s: float, truth: np.ndarray, impact_mps: float) -> None:
        """Take the plant's step at ``t_s`` [s] as the next row: its truth row (17,) float64
        (``PlantSim.truth_row``) and its speed into the quay [m/s] (``PlantSim.impact_mps``)."""
        if self._obstacles is not None:
            self._obstacles.write(t_s)
        if self._formatter is not None:
            self._formatter.stdin.write(truth.tobytes())
            if self._impact:
                self._formatter.stdin.write(array("d", (impact_mps,)).tobytes())
            return
        if self._fh is None:
            return
        row = truth.tolist()
        if self._impact:
            row.append(impact_mps)
        self._pending.append(row)
        if len(self._pending) > self._max_pending:
            self.write_pending(len(self._pending))

    def write_rows(self, rows: Sequence[Sequence[float]]) -> None:
        """Take truth rows (each in :data:`TRUTH_COLUMNS` order) as the next rows."""
        if self._formatter is not None:
            for row in rows:
                self._formatter.stdin.write(array("d", map(float, row)).tobytes())
        elif self._fh is not None:
            self._pending.extend(list(map(float, row)) for row in rows)
            self.write_pending(len(self._pending))

    def write_pending(self, rows: int = 1) -> None:
        """Format and write up to ``rows`` of the waiting rows, oldest first."""
        pending, fh = self._pending, self._fh
        for _ in range(min(rows, len(pending))):
            fh.write(format_row(pending.popleft()))

    def flush(self) -> None:
        """Write every waiting row and hand the file to the OS: a reader of the file (a
        ground station while the plant holds) sees every state so far. With the formatter
        process, wait until it has written them.

        Raises
        ------
        OSError
            The formatter process is gone.
        """
        if self._obstacles is not None:
            self._obstacles.flush()
        if self._fh is not None:
            self.write_pending(len(self._pending))
            self._fh.flush()
        if self._formatter is not None:
            self._formatter.stdin.write(self._flush_row)
            self._formatter.stdin.flush()
            if self._formatter.stdout.read(1) != b"\n":
                raise OSError("the truth log's formatter process exited before the flush")

    def close(self) -> None:
        """Write every waiting row and close the files."""
        if self._obstacles is not None:
            self._obstacles.close()
        if self._fh is not None:
            self.write_pending(len(self._pending))
            self._fh.flush()
            self._fh.close()
            self._fh = None
        if self._formatter is not None:
            formatter, self._formatter = self._formatter, None
            try:
                formatter.stdin.close()
            finally:
                status = formatter.wait()
            if status != 0:
                raise OSError(f"the truth log's formatter process exited with status {status}")


def _format_stream(path: Path, columns: int) -> None:
    """The formatter process: float64 rows of ``columns`` values from stdin, appended to
    ``path`` as CSV lines until stdin closes (a row cut short by a sender that died is
    dropped). A row of :data:`_FLUSH_MARK` is a flush: the file is flushed and a newline
    written to stdout."""
    row_bytes = 8 * columns
    flush_row = _FLUSH_MARK * columns
    source, acks = sys.stdin.buffer, sys.stdout.buffer
    rest = b""
    with open(path, "a", encoding="ascii", newline="\n") as fh:
        while chunk := source.read1(row_bytes * 256):
            data = rest + chunk
            whole = len(data) - len(data) % row_bytes
            rest = data[whole:]
            start = search = 0
            while (mark := data.find(flush_row, search, whole)) >= 0:
                if mark % row_bytes:  # the bytes of two rows: not a mark
                    search = mark + 1
                    continue
                _format_rows(fh, data[start:mark], columns)
                fh.flush()
                acks.write(b"\n")
                acks.flush()
                start = search = mark + row_bytes
            _format_rows(fh, data[start:whole], columns)


def _format_rows(fh: TextIO, data: bytes, columns: int) -> None:
    values = array("d", data)
    for k in range(0, len(values), columns):
        fh.write(format_row(values[k : k + columns]))


if __name__ == "__main__":
    _format_stream(Path(sys.argv[1]), int(sys.argv[2]))
