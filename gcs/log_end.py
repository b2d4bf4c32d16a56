"""Where the logs of a SITL run end: at the simulated time its mission completed.

In lockstep the simulation runs on after the mission's completion while the ground station's
disarm is on its way, for as long as that takes in wall time, so the plant's logs would end at
a different step in every run of a seed. ``otter-sitl`` ends them at the completion instead
(the step of the vehicle's completion mark, ``RunResult.t_complete_s``): the same seed gives
the same files, byte for byte.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

__all__ = ["end_logs_at"]

#: Tolerance of the comparison of a row's time with the end [s]: the rows' times are
#: multiples of the step computed in floating point, the end comes in milliseconds.
_T_TOLERANCE_S = 1e-9


def end_logs_at(paths: Iterable[Path], t_end_s: float) -> None:
    """Drop every row after ``t_end_s`` [s of simulated time] from CSV logs whose first column
    is the time [s] and whose rows are in time order after one header line (``truth.csv``,
    ``obstacles.csv``); a missing file is left missing."""
    for path in paths:
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            continue
        end = len(data)
        header_end = data.find(b"\n") + 1
        while end > header_end:
            start = data.rfind(b"\n", header_end, end - 1) + 1
            start = max(start, header_end)
            if float(data[start : data.index(b",", start)]) <= t_end_s + _T_TOLERANCE_S:
                break
            end = start
        if end < len(data):
            os.truncate(path, end)
