"""Tests of gcs.mission_file: QGC WPL 110 and QGroundControl .plan, round trips, errors."""

import json
import math
import os

import pytest

os.environ["MAVLINK20"] = "1"

from autopilot.vehicle.mission_items import MissionItem, MissionPlan, split_home
from gcs.mission_file import (
    MissionFile,
    MissionFileError,
    format_plan,
    format_waypoints,
    parse_plan,
    parse_waypoints,
    read_mission_file,
    write_mission_file,
)

# As MAVProxy writes it: home in frame 0 (absolute altitude), waypoints in frame 3.
WAYPOINTS = (
    "QGC WPL 110\n"
    "0\t1\t0\t16\t0\t0\t0\t0\t63.4389029\t10.3995831\t12.5\t1\n"
    "1\t0\t3\t16\t0.5\t2\t0\t0\t63.4391\t10.40012\t0\t1\n"
    "2\t0\t2\t178\t1\t1.2\t-1\t0\t0\t0\t0\t1\n"
    "3\t0\t3\t21\t0\t0\t0\tnan\t63.4402\t10.4018\t0\t1\n"
)

PLAN = {
    "fileType": "Plan",
    "geoFence": {
        "circles": [
            {"circle": {"center": [63.4395, 10.4005], "radius": 12.5}, "inclusion": False,
             "version": 1}
        ],
        "polygons": [
            {"inclusion": True, "version": 1,
             "polygon": [[63.43, 10.39], [63.45, 10.39], [63.45, 10.41], [63.43, 10.41]]}
        ],
        "version": 2,
    },
    "groundStation": "QGroundControl",
    "mission": {
        "cruiseSpeed": 15,
        "firmwareType": 3,
        "hoverSpeed": 5,
        "items": [
            {"autoContinue": True, "command": 16, "doJumpId": 1, "frame": 3,
             "params": [0, 0, 0, None, 63.4391, 10.40012, 0], "type": "SimpleItem",
             "Altitude": 0, "AltitudeMode": 1, "AMSLAltAboveTerrain": None},
            {"autoContinue": True, "command": 21, "doJumpId": 2, "frame": 3,
             "params": [0, 0, 0, 95.0, 63.4402, 10.4018, 0], "type": "SimpleItem"},
        ],
        "plannedHomePosition": [63.4389029, 10.3995831, 12.5],
        "vehicleType": 11,
        "version": 2,
    },
    "rallyPoints": {"points": [[63.4385, 10.3990, 0], [63.4410, 10.4030, 0]], "version": 2},
    "version": 1,
}  # fmt: skip


def plan_text(mutate=None):
    data = json.loads(json.dumps(PLAN))
    if mutate is not None:
        mutate(data)
    return json.dumps(data)


# ------------------------------------------------------------------ .waypoints
def test_waypoints_are_read_into_degE7_items_with_frames_as_written():
    mission = parse_waypoints(WAYPOINTS).mission
    assert [i.seq for i in mission] == [0, 1, 2, 3]
    assert [(i.frame, i.command) for i in mission] == [(0, 16), (3, 16), (2, 178), (3, 21)]
    assert (mission[0].x, mission[0].y, mission[0].z, mission[0].current) == (
        634_389_029, 103_995_831, 12.5, 1,
    )  # fmt: skip
    assert mission[1].param1 == 0.5 and mission[1].param2 == 2.0
    assert mission[2].param2 == pytest.approx(1.2, abs=1e-7) and mission[2].param3 == -1.0
    assert math.isnan(mission[3].param4)
    home, nav = split_home(mission)
    assert home == mission[0] and len(nav) == 3
    MissionPlan(0, mission)  # a valid plan for the vehicle


def test_waypoints_round_trip_is_exact():
    first = parse_waypoints(WAYPOINTS)
    text = format_waypoints(first.mission)
    assert text.splitlines()[0] == "QGC WPL 110"
    assert text.splitlines()[1].split("\t") == [
        "0", "1", "0", "16", "0", "0", "0", "0", "63.4389029", "10.3995831", "12.5", "1",
    ]  # fmt: skip
    again = parse_waypoints(text)
    assert again == first
    assert format_waypoints(again.mission) == text


def test_blank_separated_files_and_blank_lines_are_read():
    text = WAYPOINTS.replace("\t", "  ").replace("\n1 ", "\n\n1 ")
    assert parse_waypoints(text) == parse_waypoints(WAYPOINTS)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("QGC WPL 100\n", r"f.waypoints, line 1: header must be 'QGC WPL 110', got 'QGC WPL 100'"),
        ("", r"line 1: header must be"),
        (WAYPOINTS + "4\t0\t3\t16\t0\t0\t0\t0\t63.4\t10.4\t0\n",
         r"line 6: expected 12 columns, got 11"),
        (WAYPOINTS.replace("0.5", "half"), r"line 3: column 'param1' is not a number: 'half'"),
        (WAYPOINTS.replace("63.4391", "100.0"), r"line 3: latitude 100.0 out of range \[-90, 90\]"),
        (WAYPOINTS.replace("10.4018", "-181"), r"line 5: longitude -181.0 out of range"),
        (WAYPOINTS.replace("\n2\t0\t2", "\n7\t0\t2"), r"line 4: seq 7, expected 2"),
        (WAYPOINTS.replace("\n2\t0\t2\t178", "\n2\t0\t2\t17.8"),
         r"line 4: column 'command' must be an integer, got 17.8"),
        (WAYPOINTS.replace("\t-1\t", "\t1e39\t"), r"line 4: MissionItem.param3 must fit a float32"),
    ],
)  # fmt: skip
def test_bad_waypoints_files_name_the_line(text, match):
    with pytest.raises(MissionFileError, match=match):
        parse_waypoints(text, source="f.waypoints")


# ------------------------------------------------------------------ .plan
def test_plan_home_becomes_seq0_and_fence_and_rally_are_numbered_per_type():
    contents = parse_plan(plan_text())
    mission = contents.mission
    assert [(i.seq, i.frame, i.command) for i in mission] == [(0, 0, 16), (1, 3, 16), (2, 3, 21)]
    assert (mission[0].x, mission[0].y, mission[0].z, mission[0].current) == (
        634_389_029, 103_995_831, 12.5, 1,
    )  # fmt: skip
    assert math.isnan(mission[1].param4)  # null in the file
    assert mission[2].param4 == 95.0
    fence = contents.fence
    assert [(i.seq, i.command, i.param1) for i in fence] == [
        (0, 5001, 4.0), (1, 5001, 4.0), (2, 5001, 4.0), (3, 5001, 4.0), (4, 5004, 12.5),
    ]  # fmt: skip
    assert {i.mission_type for i in fence} == {1} and fence[4].x == 634_395_000
    assert [(i.seq, i.frame, i.command, i.mission_type) for i in contents.rally] == [
        (0, 3, 5100, 2), (1, 3, 5100, 2),
    ]  # fmt: skip
    MissionPlan(0, mission), MissionPlan(1, fence), MissionPlan(2, contents.rally)


def test_plan_is_written_with_the_versions_qgc_writes_and_reads_back_equal():
    contents = parse_plan(plan_text())
    text = format_plan(contents)
    data = json.loads(text)
    assert (data["fileType"], data["version"]) == ("Plan", 1)
    assert data["mission"]["version"] == 2
    assert data["geoFence"]["version"] == 2 and data["rallyPoints"]["version"] == 2
    assert data["mission"]["plannedHomePosition"] == [63.4389029, 10.3995831, 12.5]
    first = data["mission"]["items"][0]
    assert first["params"][3] is None and first["type"] == "SimpleItem"
    assert [item["doJumpId"] for item in data["mission"]["items"]] == [1, 2]
    assert data["geoFence"]["circles"][0]["circle"] == {
        "center": [63.4395, 10.4005],
        "radius": 12.5,
    }
    assert len(data["geoFence"]["polygons"][0]["polygon"]) == 4
    assert "NaN" not in text
    assert parse_plan(text) == contents
    assert format_plan(parse_plan(text)) == text


def test_a_downloaded_set_written_back_gives_equivalent_files(tmp_path):
    # items as a vehicle returns them: MISSION_ITEM_INT fields, float32 params
    mission = parse_waypoints(WAYPOINTS).mission
    downloaded = MissionFile(mission=mission, fence=parse_plan(plan_text()).fence,
                             rally=parse_plan(plan_text()).rally)  # fmt: skip
    write_mission_file(tmp_path / "m.plan", downloaded)
    assert read_mission_file(tmp_path / "m.plan") == downloaded
    write_mission_file(tmp_path / "m.waypoints", MissionFile(mission=mission))
    assert read_mission_file(tmp_path / "m.waypoints").mission == mission


def test_a_mission_without_home_needs_a_planned_home_for_plan():
    mavsdk = tuple(
        MissionItem(i, 6, 16, param4=math.nan, x=634_300_000 + i, y=103_900_000) for i in range(3)
    )
    with pytest.raises(MissionFileError, match="no home item at seq 0 and no planned_home"):
        format_plan(MissionFile(mission=mavsdk))
    text = format_plan(MissionFile(mission=mavsdk), planned_home=(63.43, 10.39, 5.0))
    back = parse_plan(text).mission
    assert back[0].frame == 0 and back[0].z == 5.0
    assert [i.frame for i in back[1:]] == [6, 6, 6] and back[1].x == mavsdk[0].x


@pytest.mark.parametrize(
    ("mutate", "match"),
    [
        (lambda d: d.update(fileType="Mission"), r"\$\.fileType: fileType must be 'Plan'"),
        (lambda d: d.update(version=3), r"\$\.version: version 3 not supported, expected 1"),
        (lambda d: d["mission"]["items"].append({"type": "ComplexItem",
                                                 "complexItemType": "survey"}),
         r"\$\.mission\.items\[2\]: complex item type 'survey' is not supported"),
        (lambda d: d["mission"]["items"][1].update(type="Fancy"),
         r"\$\.mission\.items\[1\]\.type: unknown item type 'Fancy'"),
        (lambda d: d["mission"]["items"][0]["params"].__setitem__(4, 100.0),
         r"\$\.mission\.items\[0\]\.params: latitude 100.0 out of range"),
        (lambda d: d["mission"]["items"][0]["params"].pop(),
         r"\$\.mission\.items\[0\]\.params: expected 7 numbers, got 6"),
        (lambda d: d["mission"]["items"][0].pop("command"),
         r"\$\.mission\.items\[0\]: missing key 'command'"),
        (lambda d: d["mission"]["items"][0].update(frame="3"),
         r"\$\.mission\.items\[0\]\.frame: expected a number, got '3'"),
        (lambda d: d["geoFence"]["circles"][0]["circle"].update(radius=0),
         r"\$\.geoFence\.circles\[0\]\.circle\.radius: radius must be > 0 m"),
        (lambda d: d["geoFence"]["polygons"][0]["polygon"].__setitem__(1, [95.0, 10.0]),
         r"\$\.geoFence\.polygons\[0\]\.polygon\[1\]: latitude 95.0"),
        (lambda d: d["geoFence"]["polygons"][0].update(polygon=[[63.4, 10.4]] * 2),
         r"\$\.geoFence\.polygons\[0\]\.polygon: a polygon needs >= 3 vertices, got 2"),
        (lambda d: d["rallyPoints"]["points"].__setitem__(0, [63.4, 10.4]),
         r"\$\.rallyPoints\.points\[0\]: expected 3 numbers, got 2"),
        (lambda d: d["mission"]["plannedHomePosition"].__setitem__(1, 200.0),
         r"\$\.mission\.plannedHomePosition: longitude 200.0 out of range"),
    ],
)  # fmt: skip
def test_bad_plan_files_name_the_json_path(mutate, match):
    with pytest.raises(MissionFileError, match=r"x\.plan: " + match):
        parse_plan(plan_text(mutate), source="x.plan")


def test_invalid_json_names_line_and_column():
    with pytest.raises(MissionFileError, match=r"x\.plan, line 2 column 5: invalid JSON"):
        parse_plan('{"fileType": "Plan",\n    oops}', source="x.plan")


def test_file_dispatch_and_what_a_format_cannot_hold(tmp_path):
    contents = parse_plan(plan_text())
    with pytest.raises(MissionFileError, match="holds mission items only; 5 fence and 2 rally"):
        write_mission_file(tmp_path / "a.waypoints", contents)
    with pytest.raises(MissionFileError, match=r"unknown mission file type '\.kml'"):
        write_mission_file(tmp_path / "a.kml", contents)
    (tmp_path / "b.kml").write_text("x")
    with pytest.raises(MissionFileError, match=r"unknown mission file type '\.kml'"):
        read_mission_file(tmp_path / "b.kml")
    with pytest.raises(MissionFileError, match="cannot read"):
        read_mission_file(tmp_path / "missing.plan")
    with pytest.raises(MissionFileError, match="mission items only, got mission_type 1"):
        format_waypoints(contents.fence)
    with pytest.raises(
        ValueError, match=r"MissionFile.fence\[0\] must have seq 0 and mission_type 1"
    ):
        MissionFile(fence=contents.rally)
