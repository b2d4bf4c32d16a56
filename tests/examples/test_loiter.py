"""LOITER holds the boat against the thesis' strong current (Case 2: 0.5 m/s toward 60 deg)."""

import numpy as np


def test_loiter_holds_station_in_the_strong_current(sitl):
    with sitl("missions/thesis_case2.toml", plots=False) as boat:
        boat.arm()
        boat.set_mode("LOITER")
        boat.step(1.0)
        n0, e0 = boat.truth.position_ne
        boat.step(150.0)

        truth = boat.truth
        after = truth.t >= truth.t[-1] - 100.0  # once it has come back from its initial run
        distance = truth.distance_to(n0, e0)[after]
        assert boat.mode == "LOITER"
        # HOLD (propellers stopped) drifts 0.5 m/s x 150 s = 75 m; LOITER stays near its point
        assert np.max(distance) < 4.0  # m
        assert np.median(distance) < 2.5  # m, about LOIT_RADIUS (2 m)
