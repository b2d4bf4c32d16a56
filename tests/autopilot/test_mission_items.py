"""Tests of autopilot.vehicle.mission_items: items, plans, validation codes, home rule."""

import math
import os

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink

from autopilot.vehicle.mission_items import (
    MissionItem,
    MissionItemError,
    MissionLimits,
    MissionPlan,
    MissionRejected,
    mission_result_name,
    resolve_set_current,
    split_home,
    validate_plan,
)
from gcs.mavlink_wire import as_received

LAT0 = 634_300_000  # 63.43 deg N (Trondheim harbour), degE7
LON0 = 103_900_000  # 10.39 deg E


def wp(seq, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, **kw):
    kw.setdefault("x", LAT0 + 1000 * seq)
    kw.setdefault("y", LON0 + 1000 * seq)
    return MissionItem(seq, frame, mavlink.MAV_CMD_NAV_WAYPOINT, **kw)


def mavproxy_plan():
    """Home at seq 0 in frame 0 (absolute alt), waypoints in frame 3, a speed, the berth."""
    return [
        wp(0, mavlink.MAV_FRAME_GLOBAL, z=12.0, current=1),
        wp(1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT),
        MissionItem(2, mavlink.MAV_FRAME_MISSION, mavlink.MAV_CMD_DO_CHANGE_SPEED, param2=1.5),
        wp(3, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT),
        MissionItem(
            4, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_CMD_NAV_LAND,
            param4=270.0, x=LAT0 + 9000, y=LON0 + 9000,
        ),
    ]  # fmt: skip


def mavsdk_plan():
    """No home; waypoints in frame 6 with hold 0.5, acceptance radius 2 and NaN yaw."""
    return [wp(i, param1=0.5, param2=2.0, param4=math.nan, current=int(i == 0)) for i in range(4)]


def rejected_code(items, mission_type=mavlink.MAV_MISSION_TYPE_MISSION, **limits):
    with pytest.raises(MissionRejected) as info:
        validate_plan(items, mission_type, MissionLimits(**limits))
    return info.value.result_code


# ------------------------------------------------------------------ MissionItem
def test_item_round_trips_through_the_wire_as_mission_item_int():
    item = wp(7, param1=0.5, param2=2.0, param4=math.nan, z=-1.25, autocontinue=0)
    received = as_received(item.to_message(255, 190), 1, 1)
    assert received.get_type() == "MISSION_ITEM_INT"
    assert (received.target_system, received.target_component) == (255, 190)
    assert MissionItem.from_message(received) == item
    assert math.isnan(MissionItem.from_message(received).param4)


def test_legacy_mission_item_degrees_become_degE7():
    legacy = mavlink.MAVLink_mission_item_message(
        1, 1, 2, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, 16, 0, 1, 0, 2, 0, 0,
        63.4312345, 10.3954321, 5.0, 0,
    )  # fmt: skip
    item = MissionItem.from_message(as_received(legacy, 255, 190))
    # float32 on the wire keeps ~7 significant digits: 63.43123 deg is within 4e-6 deg
    assert abs(item.x - 634_312_345) < 50
    assert abs(item.y - 103_954_321) < 50
    assert item.seq == 2 and item.z == 5.0


def test_legacy_item_position_that_cannot_fit_int32_is_rejected():
    legacy = mavlink.MAVLink_mission_item_message(
        1, 1, 0, mavlink.MAV_FRAME_GLOBAL, 16, 0, 1, 0, 0, 0, 0, 300.0, 10.0, 0.0, 0
    )
    with pytest.raises(MissionRejected, match="INVALID_PARAM5_X") as info:
        MissionItem.from_message(legacy)
    assert info.value.result_code == mavlink.MAV_MISSION_INVALID_PARAM5_X


def test_floats_are_held_at_float32_precision_and_nan_items_compare_equal():
    item = wp(0, param2=0.1)
    assert item.param2 == pytest.approx(0.1, abs=1e-8) and item.param2 != 0.1
    assert wp(0, param4=math.nan) == wp(0, param4=math.nan)
    assert hash(wp(0, param4=math.nan)) == hash(wp(0, param4=math.nan))
    assert wp(0, param4=math.nan) != wp(0, param4=0.0)


def test_params_unscale_the_position_per_frame():
    assert wp(0, x=634_312_345).params()[4] == pytest.approx(63.4312345, abs=1e-12)
    do = MissionItem(0, mavlink.MAV_FRAME_MISSION, 178, x=3, y=4)
    assert do.params()[4:6] == (3.0, 4.0)
    local = MissionItem.from_params(0, mavlink.MAV_FRAME_LOCAL_NED, 16, [0, 0, 0, 0, 1.5, -2.0, 0])
    assert (local.x, local.y) == (15_000, -20_000)  # metres * 1e4 (spec)


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("seq", 70_000, r"seq must be in \[0, 65535\], got 70000"),
        ("x", 2**31, r"x must be in"),
        ("frame", 1.5, r"frame must be an integer"),
        ("z", 1e39, r"z must fit a float32"),
        ("param1", "fast", r"param1 must be a number"),
    ],
)
def test_item_fields_outside_the_message_are_refused(field, value, match):
    kwargs = {"seq": 0, "frame": 6, "command": 16, field: value}
    with pytest.raises(MissionItemError, match=match):
        MissionItem(**kwargs)


def test_latitude_accessor_needs_a_global_frame():
    assert wp(0, x=634_300_000).latitude_deg == 63.43
    with pytest.raises(MissionItemError, match="needs a global frame"):
        _ = MissionItem(0, mavlink.MAV_FRAME_MISSION, 178).latitude_deg


# ------------------------------------------------------------------ validate_plan
def test_client_style_plans_are_accepted():
    validate_plan(mavproxy_plan(), mavlink.MAV_MISSION_TYPE_MISSION)
    validate_plan(mavsdk_plan(), mavlink.MAV_MISSION_TYPE_MISSION)
    validate_plan([], mavlink.MAV_MISSION_TYPE_MISSION)


@pytest.mark.parametrize(
    ("change", "code"),
    [
        (lambda p: p.__setitem__(3, MissionItem(3, 2, 183)), mavlink.MAV_MISSION_UNSUPPORTED),
        (lambda p: p.__setitem__(1, wp(1, x=1_000_000_000)), mavlink.MAV_MISSION_INVALID_PARAM5_X),
        (lambda p: p.__setitem__(1, wp(1, y=-1_810_000_000)), mavlink.MAV_MISSION_INVALID_PARAM6_Y),
        (lambda p: p.__setitem__(1, wp(1, frame=1)), mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
        (lambda p: p.__setitem__(1, wp(5)), mavlink.MAV_MISSION_INVALID_SEQUENCE),
        (lambda p: p.__setitem__(1, wp(1, z=math.nan)), mavlink.MAV_MISSION_INVALID),
        (lambda p: p.__setitem__(1, wp(1, param2=math.nan)), mavlink.MAV_MISSION_INVALID),
        (lambda p: p.__setitem__(1, wp(1, param4=400.0)), mavlink.MAV_MISSION_INVALID_PARAM4),
        (lambda p: p.__setitem__(1, wp(1, param4=math.inf)), mavlink.MAV_MISSION_INVALID_PARAM4),
        (lambda p: p.__setitem__(1, wp(1, param1=-1.0)), mavlink.MAV_MISSION_INVALID_PARAM1),
        (lambda p: p.__setitem__(1, wp(1, param2=-0.5)), mavlink.MAV_MISSION_INVALID_PARAM2),
        (
            lambda p: p.__setitem__(2, MissionItem(2, 2, 178, param2=0.0)),
            mavlink.MAV_MISSION_INVALID_PARAM2,
        ),
        (
            lambda p: p.__setitem__(2, MissionItem(2, 2, 178, param2=11.0)),
            mavlink.MAV_MISSION_INVALID_PARAM2,
        ),
        (
            lambda p: p.__setitem__(4, MissionItem(4, 3, 21, param4=90.0)),
            mavlink.MAV_MISSION_INVALID_PARAM5_X,
        ),
        (
            lambda p: p.__setitem__(4, MissionItem(4, 2, 21, x=LAT0, y=LON0)),
            mavlink.MAV_MISSION_UNSUPPORTED_FRAME,
        ),
        (lambda p: p.__setitem__(1, wp(1, mission_type=1)), mavlink.MAV_MISSION_INVALID),
    ],
)
def test_bad_items_get_the_right_mission_result(change, code):
    plan = mavproxy_plan()
    change(plan)
    assert rejected_code(plan) == code


def test_speed_change_sentinels_and_nan_yaw_on_the_berth_are_allowed():
    plan = mavproxy_plan()
    plan[2] = MissionItem(2, 2, 178, param1=1.0, param2=-1.0, param3=math.nan)
    plan[4] = MissionItem(4, 3, 21, param4=math.nan, x=LAT0, y=LON0)
    validate_plan(plan, mavlink.MAV_MISSION_TYPE_MISSION)
    plan[2] = MissionItem(2, 3, 178, param2=-2.0)  # frame 3, as Mission Planner files have it
    validate_plan(plan, mavlink.MAV_MISSION_TYPE_MISSION)


def test_too_many_items_is_no_space_and_the_message_says_the_limit():
    items = [wp(i) for i in range(11)]
    with pytest.raises(MissionRejected, match="11 items, at most 10") as info:
        validate_plan(items, 0, MissionLimits(max_items=10))
    assert info.value.result_code == mavlink.MAV_MISSION_NO_SPACE
    assert info.value.detail == "11 items, at most 10"


def test_unsupported_mission_type_and_commands_of_another_type():
    assert rejected_code([], mission_type=7) == mavlink.MAV_MISSION_UNSUPPORTED
    rally_in_mission = [MissionItem(0, 0, mavlink.MAV_CMD_NAV_RALLY_POINT, x=LAT0, y=LON0)]
    assert rejected_code(rally_in_mission) == mavlink.MAV_MISSION_UNSUPPORTED


def fence_vertex(seq, count, command=mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION):
    return MissionItem(seq, 0, command, param1=count, x=LAT0 + 10_000 * seq, y=LON0, mission_type=1)


def fence_circle(seq, radius, inclusion=False):
    command = 5003 if inclusion else 5004
    return MissionItem(seq, 5, command, param1=radius, x=LAT0, y=LON0 + 500, mission_type=1)


def test_fence_polygons_and_circles_validate_and_read_back():
    items = [fence_vertex(i, 4) for i in range(4)]
    items += [fence_vertex(4 + i, 3, command=5002) for i in range(3)]
    items.append(fence_circle(7, 25.0))
    plan = MissionPlan(mavlink.MAV_MISSION_TYPE_FENCE, items)
    polygons = plan.fence_polygons()
    assert [(p.inclusion, len(p.vertices_deg)) for p in polygons] == [(True, 4), (False, 3)]
    assert polygons[0].vertices_deg[1] == (63.431, 10.39)
    (circle,) = plan.fence_circles()
    assert (circle.inclusion, circle.radius_m, circle.longitude_deg) == (False, 25.0, 10.39005)


@pytest.mark.parametrize(
    ("items", "match"),
    [
        ([fence_vertex(0, 4), fence_vertex(1, 4), fence_vertex(2, 4)], "has 3 of 4 vertices"),
        ([fence_vertex(0, 3), fence_vertex(1, 4), fence_vertex(2, 3)], "needs 3 vertices"),
        ([fence_vertex(0, 2), fence_vertex(1, 2)], "vertex count 2"),
        ([fence_circle(0, 0.0)], "radius 0.0 m"),
        ([fence_circle(0, math.nan)], "radius nan m"),
    ],
)
def test_bad_fences_are_invalid_param1(items, match):
    with pytest.raises(MissionRejected, match=match) as info:
        validate_plan(items, mavlink.MAV_MISSION_TYPE_FENCE)
    assert info.value.result_code == mavlink.MAV_MISSION_INVALID_PARAM1


def test_rally_points():
    rally = [MissionItem(i, 3, 5100, x=LAT0, y=LON0 + i, z=5.0, mission_type=2) for i in range(2)]
    plan = MissionPlan(mavlink.MAV_MISSION_TYPE_RALLY, rally)
    assert plan.rally_points() == tuple(rally)
    bad = [MissionItem(0, 3, 5100, x=LAT0 * 2, y=LON0, mission_type=2)]
    assert rejected_code(bad, mission_type=2) == mavlink.MAV_MISSION_INVALID_PARAM5_X


def test_plan_construction_validates_and_is_immutable():
    with pytest.raises(MissionRejected, match="MAV_MISSION_UNSUPPORTED: seq 0: command 183"):
        MissionPlan(0, [MissionItem(0, 2, 183)])
    plan = MissionPlan(0, mavsdk_plan())
    assert plan.count == 4 and len(plan) == 4 and plan[2].seq == 2
    with pytest.raises(AttributeError):
        plan.items = ()  # type: ignore[misc]


# ------------------------------------------------------------------ home, set current
def test_split_home_mavproxy_style_has_home_mavsdk_style_has_none():
    home, nav = split_home(MissionPlan(0, mavproxy_plan()))
    assert home is not None and home.seq == 0 and home.z == 12.0
    assert [i.seq for i in nav] == [1, 2, 3, 4]
    home, nav = split_home(mavsdk_plan())
    assert home is None and len(nav) == 4 and nav[0].frame == 6


def test_a_single_frame0_waypoint_is_a_destination_not_a_home():
    home, nav = split_home([wp(0, frame=mavlink.MAV_FRAME_GLOBAL)])
    assert home is None and len(nav) == 1


def test_resolve_set_current():
    with_home = MissionPlan(0, mavproxy_plan())
    assert resolve_set_current(with_home, 0) == 1  # home is never driven to
    assert resolve_set_current(with_home, 3) == 3
    assert resolve_set_current(MissionPlan(0, mavsdk_plan()), 0) == 0
    with pytest.raises(MissionRejected, match=r"seq 5 not in 0\.\.4"):
        resolve_set_current(with_home, 5)
    with pytest.raises(MissionRejected, match="no mission stored"):
        resolve_set_current(MissionPlan(0), 0)


def test_limits_validation_and_result_names():
    with pytest.raises(ValueError, match="max_items must be an int in"):
        MissionLimits(max_items=0)
    with pytest.raises(ValueError, match="max_speed_mps must be finite and > 0, got nan"):
        MissionLimits(max_speed_mps=math.nan)
    assert mission_result_name(13) == "MAV_MISSION_INVALID_SEQUENCE"
    assert mission_result_name(99) == "MAV_MISSION_RESULT(99)"
