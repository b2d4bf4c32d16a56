"""The thesis mission meets the thesis' requirements (section 1.7) in a strong current.

Section 1.7 asks for a median cross-track error below 0.5 m, a median course error below
6.2 deg and convergence in ocean currents of 0.5 m/s; Case 2 (missions/thesis_case2.toml)
is the thesis' strong current, 0.5 m/s at 60 deg.
"""


def test_mission_meets_requirements_in_strong_current(sitl):
    with sitl("missions/thesis_case2.toml", controller="stc", seed=3) as boat:
        boat.upload("missions/thesis.waypoints")
        boat.arm()
        boat.set_mode("AUTO")
        boat.wait_reached(3, within_s=90)  # simulated seconds
        boat.wait_mission_complete(within_s=200)

        assert boat.truth.median_cross_track() < 0.5  # m
        assert boat.truth.median_course_error_deg() < 6.2
        assert boat.truth.distance_to(180.0, 10.0)[-1] < 4.0  # m, converged on the berth
