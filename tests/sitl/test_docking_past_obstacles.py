"""Docking where the thesis' obstacle generation can put an obstacle: on the berth leg, 10 m
before the berth, on the approach line, known only by radar, in a 0.4-0.5 m/s head current.

The approach line ends short of the obstacle, so the boat has 5-6 m of line; the way to its
entry runs past the obstacle, which the radar only shows fully once the boat is beside it.
"""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.slow

MISSION = "missions/thesis.waypoints"
#: The berth of the thesis mission in the scenario's NED frame [m] (north, east).
BERTH = (179.6, 10.0)


@pytest.mark.parametrize(
    ("controller", "obstacle", "current"),
    [
        ("pid", (169.8, 10.0, 2.6), {"V_c0": 0.4, "beta_c0_deg": 172.0}),
        ("pidsmc", (169.4, 10.0, 2.05), {"V_c0": 0.49, "beta_c0_deg": 174.0}),
    ],
)
def test_an_obstacle_on_the_approach_line_is_passed_and_the_boat_docks(
    sitl, controller, obstacle, current
):
    with sitl(
        "missions/thesis_case1.toml",
        controller=controller,
        seed=1,
        obstacles=[obstacle],
        current=current,
    ) as boat:
        boat.upload(MISSION)
        boat.arm()
        boat.set_mode("AUTO")
        boat.wait_docked(within_s=450)

        n, e, r = obstacle
        assert boat.truth.distance_to(n, e).min() - r > 1.0  # m of water kept to its edge
        assert boat.truth.distance_to(*BERTH).min() < 0.5
