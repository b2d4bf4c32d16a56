"""Percentiles of a study's per-run figures, skipping the runs that lack the figure, and
the report's cell of them."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def percentiles(values: Sequence[object], qs: Sequence[float]) -> tuple[float, ...] | None:
    """The ``qs`` percentiles (0 = smallest, 50 = median, 100 = largest; linear between
    runs, numpy's default) of the values that are not None; None if none are."""
    kept = np.asarray([float(v) for v in values if v is not None])
    if kept.size == 0:
        return None
    return tuple(float(np.percentile(kept, q)) for q in qs)


def percentile_cell(values: Sequence[object], qs: Sequence[float], spec: str, unit: str) -> str:
    """The report's cell of the ``qs`` percentiles: each formatted with ``spec``, joined by
    " / ", then ``unit`` (e.g. "0.03 / 0.09 / 0.15 m"); "n/a" if no value is there."""
    found = percentiles(values, qs)
    if found is None:
        return "n/a"
    return " / ".join(format(v, spec) for v in found) + unit
