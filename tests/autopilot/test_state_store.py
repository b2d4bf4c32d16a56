"""Tests of the --state-dir persistence: round trips, atomic writes, clear errors."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from autopilot.vehicle.parameters import ParameterTable, default_parameter_specs
from autopilot.vehicle.state_store import StateStore, StateStoreError


@pytest.fixture
def store(tmp_path):
    return StateStore(tmp_path / "state")


def mission_items(n, seed=3):
    rng = np.random.default_rng(seed)
    return [
        {
            "seq": i,
            "frame": 6,
            "command": 16,
            "current": int(i == 0),
            "autocontinue": 1,
            "param1": 0.5,
            "param2": float(rng.uniform(1, 5)),
            "param3": 0.0,
            "param4": math.nan,  # MAVSDK: no yaw
            "x": int(rng.integers(-900_000_000, 900_000_000)),
            "y": int(rng.integers(-1_800_000_000, 1_800_000_000)),
            "z": 0.0,
        }
        for i in range(n)
    ]


def test_nothing_stored_yet(store):
    assert store.path.is_dir()
    assert store.load_parameters() == {}
    assert store.load_plan(0) == []


def test_parameter_round_trip_is_exact(store):
    table = ParameterTable(default_parameter_specs({})).update(
        {"WP_SPEED": 1.2345678, "CRS_CTRL": 1, "SYSID_THISMAV": 42}
    )
    store.save_parameters(table.to_dict())
    loaded = store.load_parameters()
    assert loaded == table.to_dict()
    assert type(loaded["CRS_CTRL"]) is int
    restored = ParameterTable(default_parameter_specs({})).restore(loaded)
    assert restored.table == table and restored.unknown == () and not restored.rejected


def test_file_has_format_and_version(store):
    store.save_parameters({"WP_SPEED": 1.0})
    document = json.loads(store.parameters_path.read_text())
    checksum = document.pop("sha256")
    assert document == {"format": "otter-sitl/parameters", "version": 2,
                        "parameters": {"WP_SPEED": 1.0}}  # fmt: skip
    assert len(checksum) == 64


def test_unknown_names_from_an_older_version_are_kept_and_reported(store):
    store.save_parameters({"WP_SPEED": 2.0, "OLD_GAIN": 3.0})
    loaded = store.load_parameters()
    assert loaded == {"OLD_GAIN": 3.0, "WP_SPEED": 2.0}
    restored = ParameterTable(default_parameter_specs({})).restore(loaded)
    assert restored.unknown == ("OLD_GAIN",)
    assert restored.table.get("WP_SPEED") == 2.0


def test_plan_round_trip_per_mission_type_with_nan(store):
    items = mission_items(12)
    fence = [{"seq": 0, "command": 5004, "param1": 30.0, "x": 1, "y": 2}]
    store.save_plan(0, items)
    store.save_plan(1, fence)
    loaded = store.load_plan(0)
    assert len(loaded) == 12
    assert all(math.isnan(item["param4"]) for item in loaded)
    strip = [{k: v for k, v in item.items() if k != "param4"} for item in items]
    assert [{k: v for k, v in item.items() if k != "param4"} for item in loaded] == strip
    assert store.load_plan(1) == fence
    assert store.load_plan(2) == []
    store.save_plan(0, [])  # a cleared mission is stored as empty
    assert store.load_plan(0) == []


def test_crash_before_replace_leaves_the_real_file_intact(store):
    store.save_parameters({"WP_SPEED": 2.0})
    # a writer killed after writing part of its temporary file, before os.replace
    leftover = store.path / ".parameters.json.crashed.tmp"
    leftover.write_text('{"format": "otter-sitl/parameters", "vers')
    assert store.load_parameters() == {"WP_SPEED": 2.0}
    store.save_parameters({"WP_SPEED": 2.5})
    assert store.load_parameters() == {"WP_SPEED": 2.5}


def test_failed_write_keeps_old_file_and_leaves_no_temp(store, monkeypatch):
    store.save_parameters({"WP_SPEED": 2.0})

    def failing_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(OSError, match="disk full"):
        store.save_parameters({"WP_SPEED": 3.0})
    monkeypatch.undo()
    assert store.load_parameters() == {"WP_SPEED": 2.0}
    assert sorted(p.name for p in store.path.iterdir()) == ["parameters.json"]


def test_corrupt_file_error_names_the_file(store):
    store.parameters_path.write_text('{"format": "otter-sitl/parameters", "version": 1, "par')
    with pytest.raises(StateStoreError, match=r"parameters\.json: corrupt or partial JSON"):
        store.load_parameters()
    store.plan_path(1).write_text("")
    with pytest.raises(StateStoreError, match=r"fence\.json: corrupt or partial JSON"):
        store.load_plan(1)


@pytest.mark.parametrize(
    ("document", "message"),
    [
        ([1, 2], "expected a JSON object, got list"),
        ({"format": "other", "version": 1}, "expected format 'otter-sitl/parameters'"),
        ({"format": "otter-sitl/parameters", "version": 3}, "expected format version 2, got 3"),
        ({"format": "otter-sitl/parameters", "version": 2, "parameters": {}, "sha256": "0"},
         "checksum mismatch"),
        ({"format": "otter-sitl/parameters", "version": 1, "parameters": []},
         "expected a 'parameters' object, got list"),
        ({"format": "otter-sitl/parameters", "version": 1, "parameters": {"A": "x"}},
         "parameter A: expected a finite number, got 'x'"),
    ],
)  # fmt: skip
def test_foreign_or_invalid_parameter_file_refused(store, document, message):
    store.parameters_path.write_text(json.dumps(document))
    with pytest.raises(StateStoreError, match=message) as error:
        store.load_parameters()
    assert str(store.parameters_path) in str(error.value)


def test_plan_file_of_another_type_refused(store):
    store.save_plan(2, [{"seq": 0}])
    os.replace(store.plan_path(2), store.plan_path(0))
    with pytest.raises(StateStoreError, match=r"mission\.json: expected mission_type 0, got 2"):
        store.load_plan(0)


def test_invalid_values_refused_before_writing(store):
    store.save_parameters({"WP_SPEED": 2.0})
    with pytest.raises(
        StateStoreError, match="parameter WP_SPEED: expected a finite number, got nan"
    ):
        store.save_parameters({"WP_SPEED": math.nan})
    with pytest.raises(StateStoreError, match="cannot store the plan as JSON"):
        store.save_plan(0, [{"seq": object()}])
    with pytest.raises(StateStoreError, match="item 0: expected a mapping with text keys"):
        store.save_plan(0, [[1, 2]])
    with pytest.raises(StateStoreError, match="mission_type: expected one of"):
        store.save_plan(3, [])
    assert store.load_parameters() == {"WP_SPEED": 2.0}
    assert store.load_plan(0) == []


def test_state_dir_that_is_a_file_refused(tmp_path):
    path = tmp_path / "file"
    path.write_text("x")
    with pytest.raises(StateStoreError, match="expected a directory, got a file"):
        StateStore(path)


def test_a_changed_byte_is_caught_by_the_checksum(store):
    store.save_plan(0, [{"seq": 0, "x": 599000000}])
    path = store.plan_path(0)
    path.write_text(path.read_text().replace("599000000", "599000001"))
    with pytest.raises(StateStoreError, match=r"mission\.json: checksum mismatch"):
        store.load_plan(0)


def test_version_1_files_without_checksum_are_still_read(store):
    store.parameters_path.write_text(
        json.dumps({"format": "otter-sitl/parameters", "version": 1, "parameters": {"A": 1}})
    )
    assert store.load_parameters() == {"A": 1}


def test_home_round_trip_and_range_checks(store):
    assert store.load_home() is None
    store.save_home((63.4, 10.4, 5.0))
    assert store.load_home() == (63.4, 10.4, 5.0)
    with pytest.raises(StateStoreError, match="home latitude/longitude out of range"):
        store.save_home((91.0, 10.4, 5.0))
    with pytest.raises(StateStoreError, match="expected a finite home"):
        store.save_home((float("nan"), 10.4, 5.0))
    assert store.load_home() == (63.4, 10.4, 5.0)  # a refused save changes nothing


def test_quarantine_moves_a_file_aside_without_overwriting_earlier_ones(store):
    for text in ("first", "second"):
        store.parameters_path.write_text(text)
        store.quarantine(store.parameters_path)
    assert not store.parameters_path.exists()
    assert (store.path / "parameters.json.corrupt-1").read_text() == "first"
    assert (store.path / "parameters.json.corrupt-2").read_text() == "second"
