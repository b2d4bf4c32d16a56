"""Draws of the thesis study (``otter-gcs montecarlo --missions missions/thesis.waypoints
--runs 10000 --seed 2020``) whose geometry once defeated the autopilot, flown in-process
through the real run of the study: each must dock without touching an obstacle.

- run 2695, PID: two obstacles overlapping each other beside the second leg;
- run 3327, STC: three obstacles along the second leg, the first passed close on its west
  side while the second comes into view;
- run 841, STC: two obstacles overlapping on the first leg, approached head on;
- run 1882, PID-SMC: a 0.49 m/s current from ahead and across the berth, whose approach line
  an obstacle shortens to 6.4 m; every attempt met the quay 0.16-0.21 m beside the berth;
- run 6904, PID: two obstacles overlapping across the last leg, passed on their east side:
  the centre of their circle, biased by the view, drifted east as the boat turned past them,
  and its slope, taken for a velocity, swept them across that detour, to their west side.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.montecarlo.cli import DEFAULT_SCENARIO, build_study
from gcs.montecarlo.runner import run_one
from gcs.montecarlo.study import StudyDistributions

MISSION = Path(__file__).resolve().parents[2] / "missions" / "thesis.waypoints"


@pytest.fixture(scope="module")
def thesis_study():
    return build_study(
        [MISSION],
        [DEFAULT_SCENARIO],
        controllers=("pid", "pidsmc", "stc"),
        seed=2020,
        runs=10_000,
        distributions=StudyDistributions(),
        timeout_s=None,
        obstacles_as="radar",
    )


@pytest.mark.parametrize(
    ("controller", "run"),
    [("pid", 2695), ("stc", 3327), ("stc", 841), ("pidsmc", 1882), ("pid", 6904)],
)
def test_a_hard_draw_of_the_thesis_study_docks_without_a_collision(
    thesis_study, controller: str, run: int
) -> None:
    row = run_one(thesis_study, 0, run, controller)
    assert row["collisions"] == 0, row["reason"]
    assert row["min_clearance_m"] > 0.0
    assert (row["status"], row["docked"]) == ("completed", 1), row["reason"]
