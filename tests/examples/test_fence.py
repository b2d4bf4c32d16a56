"""The boat stays inside the geofence of its plan (an inclusion polygon around the route)."""

from gcs.mission_file import read_mission_file


def test_boat_stays_inside_the_fence(sitl):
    plan = read_mission_file("missions/thesis_fence.plan")
    # case 2's strong current, and its buoy on the last leg, inside the 16 m corridor
    with sitl("missions/thesis_case2.toml") as boat:
        boat.upload(plan)  # mission and fence
        assert boat.download().fence == plan.fence  # the vehicle stored the fence
        boat.arm()
        boat.set_mode("AUTO")
        boat.wait_mission_complete(within_s=300)

        assert boat.truth.fence_breach_m(plan.fence) == 0.0  # m outside the fence
