"""RTL in the middle of the mission brings the boat home, where it loiters."""


def test_rtl_brings_the_boat_home(sitl):
    with sitl("missions/thesis_case1.toml") as boat:
        boat.upload("missions/thesis.waypoints")
        boat.arm()
        boat.set_mode("AUTO")
        boat.wait_reached(3, within_s=90)
        home_n, home_e = boat.truth.x[0], boat.truth.y[0]

        boat.set_mode("RTL")
        boat.wait_until(lambda b: b.truth.distance_to(home_n, home_e)[-1] < 3.0, within_s=120)
        boat.step(30.0)  # as ArduPilot Rover boats do, RTL loiters at home (LOIT_RADIUS)

        assert boat.mode == "RTL"
        assert boat.truth.distance_to(home_n, home_e)[-1] < 4.0  # m
        assert any(text == "Reached home" for _, text in boat.statustexts)
