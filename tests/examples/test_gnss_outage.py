"""Thirty seconds without GNSS over the second leg and its turn: dead reckoning keeps the boat
on its path, and navigation stays trusted (its 1-sigma stays below NAV_POS_SIGMAX)."""

import numpy as np


def test_gnss_outage_of_30_s_keeps_boat_within_2_m_of_path(sitl):
    with sitl("missions/thesis_case1.toml", seed=1, gnss_outages=[(20.0, 50.0)]) as boat:
        boat.upload("missions/thesis.waypoints")
        boat.arm()
        boat.set_mode("AUTO")
        boat.wait_reached(3, within_s=120)

        truth = boat.truth
        t = truth.t[truth.t >= truth.t_mission_s]
        during = (t >= 20.0) & (t <= 60.0)  # the outage and 10 s after it
        assert np.max(np.abs(truth.cross_track()[during])) < 2.0  # m
        assert not [text for _, text in boat.statustexts if text.startswith("EKF failsafe")]
