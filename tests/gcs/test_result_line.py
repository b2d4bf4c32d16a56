"""The line a run ends with: figures rounded to what they mean (summary.json keeps them all)."""

from __future__ import annotations

import pytest

from gcs.summary import readable, result_line


@pytest.mark.parametrize(
    ("value", "text"),
    [(0.017805300595333584, "0.018"), (0.4712, "0.47"), (5.91, "5.9"), (27.295, "27"),
     (123.4, "123"), (-0.0123, "-0.012"), (0.0, "0"), (None, "n/a")],
)  # fmt: skip
def test_readable_gives_two_significant_figures_without_exponents(value, text):
    assert readable(value) == text


def test_result_line_rounds_what_a_person_reads():
    summary = {
        "completed": True,
        "reason": "mission complete",
        "cross_track_median_m": 0.017805300595333584,
        "course_error_median_deg": 0.47123456,
        "real_time_factor": 27.29501747863978,
    }
    assert result_line(summary) == (
        "completed (mission complete); median cross-track 0.018 m, median course error "
        "0.47 deg, real-time factor 27x"
    )
    assert result_line({**summary, "completed": False, "real_time_factor": None}).startswith(
        "NOT completed"
    )
