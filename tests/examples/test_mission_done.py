"""What a completed mission leaves the boat doing (MIS_DONE_BEHAVE), in the strong current."""

import numpy as np
import pytest

from gcs.mission_file import MissionFile, read_mission_file
from gcs.sitl_session import WaitTimeout

CASE2 = "missions/thesis_case2.toml"


def _two_legs() -> MissionFile:
    """The thesis mission's home and first two legs, ending on waypoint 3, not a berth."""
    return MissionFile(read_mission_file("missions/thesis.waypoints").mission[:4])


@pytest.mark.parametrize(("behave", "mode"), [(0, "HOLD"), (1, "LOITER")])
def test_mis_done_behave_holds_or_loiters(sitl, behave, mode) -> None:
    with sitl(CASE2, params={"MIS_DONE_BEHAVE": behave}, plots=False) as boat:
        boat.upload(_two_legs())
        boat.arm()
        boat.set_mode("AUTO")
        t_end = boat.wait_mission_complete(within_s=120)
        end_ne = boat.truth.position_ne
        boat.step(60.0)

        truth = boat.truth
        assert boat.mode == mode and boat.armed
        drift = truth.distance_to(*end_ne)[truth.t >= t_end]
        if behave == 1:
            assert np.max(drift) < 6.0  # m: LOITER holds the last waypoint (4 m WP_RADIUS)
        else:
            assert drift[-1] > 15.0  # m: HOLD stops the propellers, the current takes it


def test_mis_done_behave_2_disarms(sitl) -> None:
    with sitl(CASE2, params={"MIS_DONE_BEHAVE": 2}, plots=False) as boat:
        boat.upload(_two_legs())
        boat.arm()
        boat.set_mode("AUTO")
        boat.wait_mission_complete(within_s=120)
        # disarmed: the lockstep autopilot holds simulated time
        with pytest.raises(WaitTimeout, match="stands still"):
            boat.step(1.0)
        texts = [text for _, text in boat.statustexts]
        assert texts[-2:] == ["Mission complete", "Disarmed"]
