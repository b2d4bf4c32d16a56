"""A faster cruise speed (parameter WP_SPEED) shortens the mission."""


def fly(sitl, **params):
    with sitl("missions/thesis_case1.toml", params=params) as boat:
        boat.upload("missions/thesis.waypoints")
        boat.arm()
        boat.set_mode("AUTO")
        return boat.wait_mission_complete(within_s=300) - boat.t_mission_s


def test_faster_cruise_speed_shortens_the_mission(sitl):
    default_s = fly(sitl)  # WP_SPEED 1.0 m/s
    faster_s = fly(sitl, WP_SPEED=1.5)

    assert faster_s < 0.8 * default_s
