"""Progress of a Monte-Carlo study on stderr, and the final table (thesis 5.3 figures per
controller).

The bar shows rows recorded of the total, runs per second and the ETA from the rate of this
session, and the counts by status::

    [##########..........]  1510/3000  50.3%  1.43 runs/s  ETA 17m22s  ok 1498 failed 10 error 2

On a terminal the bar is redrawn in place; into a file or a pipe (an overnight study with
``2> study.log``, a CI job) it is written as whole lines, one every ``log_interval_s``, so that
a three-hour study leaves a few hundred lines instead of megabytes of carriage returns.

The final table gives, per mission and controller, the rows by status and the medians over
runs of the per-run figures (as Table B.1 does).
"""

from __future__ import annotations

import statistics
import sys
import time
from collections import Counter
from collections.abc import Iterable, Mapping
from typing import TextIO

__all__ = ["ProgressBar", "final_table", "format_duration"]


def format_duration(seconds: float) -> str:
    """``1h02m03s`` / ``2m03s`` / ``3s`` for a duration [s] >= 0; ``--`` if unknown."""
    if seconds != seconds or seconds < 0 or seconds == float("inf"):
        return "--"
    s = round(seconds)
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    if h:
        return f"{h}h{m:02d}m{s:02d}s"
    if m:
        return f"{m}m{s:02d}s"
    return f"{s}s"


class ProgressBar:
    """A one-line progress bar, redrawn at most every ``min_interval_s``.

    Parameters
    ----------
    total : int
        Rows the study will have when done, >= 0.
    already : int
        Rows present before this session (resume), 0..total.
    stream : text stream
        Where to draw (default stderr).
    width : int
        Bar width in characters, >= 1.
    min_interval_s : float
        Shortest time between redraws on a terminal [s], >= 0.
    log_interval_s : float
        Shortest time between lines when ``stream`` is not a terminal [s], >= 0.
    """

    def __init__(
        self,
        total: int,
        already: int = 0,
        *,
        stream: TextIO | None = None,
        width: int = 30,
        min_interval_s: float = 0.2,
        log_interval_s: float = 30.0,
    ) -> None:
        if total < 0 or not 0 <= already <= total:
            raise ValueError(f"ProgressBar: expected 0 <= already <= total, got {already}/{total}")
        self.total = total
        self.already = already
        self.count = 0
        self.statuses: Counter[str] = Counter()
        self.stream = sys.stderr if stream is None else stream
        self.width = width
        try:
            self.interactive = bool(self.stream.isatty())
        except (AttributeError, ValueError):  # no isatty, or a closed stream
            self.interactive = False
        self.min_interval_s = min_interval_s if self.interactive else log_interval_s
        self._t0 = time.monotonic()
        self._last_draw = -float("inf")

    def __call__(self, row: Mapping[str, object]) -> None:
        """Count one recorded row and redraw if due."""
        self.count += 1
        self.statuses[str(row["status"])] += 1
        now = time.monotonic()
        if now - self._last_draw >= self.min_interval_s or self.done == self.total:
            self._last_draw = now
            if self.interactive:
                self.stream.write("\r" + self.line(now - self._t0))
            else:
                self.stream.write(self.line(now - self._t0) + "\n")
            self.stream.flush()

    @property
    def done(self) -> int:
        """Rows recorded, including those from before this session."""
        return self.already + self.count

    def line(self, elapsed_s: float) -> str:
        """The bar's text after ``elapsed_s`` [s] of this session."""
        fraction = self.done / self.total if self.total else 1.0
        filled = round(self.width * fraction)
        rate = self.count / elapsed_s if elapsed_s > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        counts = " ".join(
            f"{label} {self.statuses.get(status, 0)}"
            for label, status in (("ok", "completed"), ("failed", "failed"), ("error", "error"))
        )
        return (
            f"[{'#' * filled}{'.' * (self.width - filled)}] {self.done:>6}/{self.total}"
            f" {100 * fraction:5.1f}%  {rate:.2f} runs/s  ETA {format_duration(eta)}  {counts}"
        )

    def close(self) -> None:
        """End the bar's line (on a terminal; in a log every line is ended already)."""
        if self.interactive:
            self.stream.write("\n")
            self.stream.flush()


def _median(values: Iterable[object]) -> float | None:
    kept = [float(v) for v in values if v is not None]
    return statistics.median(kept) if kept else None


def _fmt(value: float | None, spec: str) -> str:
    return "n/a" if value is None else format(value, spec)


def final_table(rows: Iterable[Mapping[str, object]]) -> str:
    """Per mission and controller: rows by status and the medians over completed runs of
    the per-run median cross-track error [m], median course error [deg] and energy [-]."""
    groups: dict[tuple[str, str], list[Mapping[str, object]]] = {}
    for row in rows:
        groups.setdefault((str(row["mission"]), str(row["controller"])), []).append(row)
    header = (
        f"{'mission':<14} {'controller':<10} {'rows':>6} {'ok':>6} {'failed':>6} {'error':>6}"
        f" {'med e [m]':>10} {'med chi~ [deg]':>14} {'med energy':>12}"
    )
    lines = [header, "-" * len(header)]
    for (mission, controller), group in sorted(groups.items()):
        statuses = Counter(str(r["status"]) for r in group)
        ok = [r for r in group if r["status"] == "completed"]
        lines.append(
            f"{mission:<14} {controller:<10} {len(group):>6} {statuses['completed']:>6}"
            f" {statuses['failed']:>6} {statuses['error']:>6}"
            f" {_fmt(_median(r['cross_track_median_m'] for r in ok), '.4f'):>10}"
            f" {_fmt(_median(r['course_error_median_deg'] for r in ok), '.3f'):>14}"
            f" {_fmt(_median(r['energy'] for r in ok), '.0f'):>12}"
        )
    return "\n".join(lines)
