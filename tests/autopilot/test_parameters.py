"""Tests of the parameter declarations and the immutable table."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest

from autopilot.vehicle.parameters import (
    MODEL_DERIVED_NAMES,
    MavParamType,
    ParameterError,
    ParameterSpec,
    ParameterTable,
    default_parameter_specs,
    main,
    render_markdown,
)

DOCS = Path(__file__).resolve().parents[2] / "docs" / "parameters.md"

REQUIRED = [
    "SYSID_THISMAV",
    "SYSID_MYGCS",
    "CRS_CTRL",
    "LOS_MODE",
    "LOS_LOOKAHEAD",
    "LOS_ILOS_SIGMA",
    "WP_RADIUS",
    "WP_SPEED",
    "DOCK_RADIUS",
    "DOCK_SPEED",
    "DOCK_RETRIES",
    "DOCK_LINE_LEN",
    "DOCK_FINAL_DIST",
    "DOCK_XTE_MAX",
    "DOCK_HDG_MAX",
    "DOCK_LOST_S",
    "DOCK_POS_TOL",
    "DOCK_HDG_TOL",
    "DOCK_SETTLE_S",
    "DOCK_HOLD_TIME",
    "DOCK_CAM_NSE",
    "DOCK_CAM_NSE_PM",
    "DOCK_CAM_FOV",
    "MIS_DONE_BEHAVE",
    "LOIT_RADIUS",
    "LOIT_SPEED_GAIN",
    "SPD_KP",
    "SPD_KI",
    "SPD_IMAX",
    "CRS_PID_KP",
    "CRS_PID_KI",
    "CRS_PID_KD",
    "CRS_PID_IMAX",
    "SMC_LAMBDA",
    "SMC_KD",
    "SMC_EPS",
    "SMC_R1",
    "SMC_R2",
    "SMC_BLAYER",
    "STC_OMEGA",
    "STC_GAMMA",
    "STC_EPS",
    "STC_ALPHA_M",
    "STC_ALPHA_MAX",
    "STC_LAMBDA1",
    "STC_LAMBDA2",
    "STC_EPS_SAT",
    "CRS_REF_WN",
    "CRS_REF_ZETA",
    "CRS_REF_RMAX",
    "CRS_REF_AMAX",
    "SPD_REF_WN",
    "SPD_REF_ZETA",
    "SPD_REF_RMAX",
    "SPD_REF_AMAX",
    "NAV_ACC_NSE",
    "NAV_ACCB_NSE",
    "NAV_GYR_NSE",
    "NAV_GYRB_NSE",
    "NAV_AGYR_NSE",
    "NAV_AGYRB_NSE",
    "NAV_GPS_P_NSE",
    "NAV_GPS_V_NSE",
    "NAV_HDG_NSE",
    "NAV_POS_SIGMAX",
    "FS_GCS_ENABLE",
    "FS_GCS_TIMEOUT",
    "FS_ACTION",
    "FS_EKF_ACTION",
    "FS_CLEAR_ACTION",
    "FS_PLANT_TIMEOUT",
    "ARMING_CHECK",
    "OA_ENABLE",
    "OA_RM_FACTOR",
    "OA_SAFETY_M",
    "OA_ASTAR_W",
    "OA_CELL_M",
    "OA_HORIZON_M",
    "FENCE_ACTION",
]


def real(name="WP_SPEED", default=1.0, minimum=0.2, maximum=3.0, **kw) -> ParameterSpec:
    return ParameterSpec(name, MavParamType.REAL32, default, minimum, maximum, "m/s", "speed", **kw)


@pytest.fixture
def table() -> ParameterTable:
    return ParameterTable(default_parameter_specs({}))


# -- declarations ----------------------------------------------------------------------


def test_sixteen_character_name_is_accepted_seventeen_refused():
    assert real("ABCDEFGHIJKLMNOP").name == "ABCDEFGHIJKLMNOP"
    with pytest.raises(
        ParameterError, match=r"expected 1\.\.16 characters, got 'ABCDEFGHIJKLMNOPQ'"
    ):
        real("ABCDEFGHIJKLMNOPQ")


@pytest.mark.parametrize("name", ["wp_speed", "1WP", "WP-SPEED", "WP SPEED", "_WP"])
def test_name_charset_refused(name):
    with pytest.raises(ParameterError, match="expected upper case letters"):
        real(name)


def test_default_outside_range_refused():
    with pytest.raises(
        ParameterError, match=r"WP_SPEED default: expected a value in \[0.2, 3\], got 5"
    ):
        real(default=5.0)


def test_inverted_range_and_nan_default_refused():
    with pytest.raises(ParameterError, match="expected minimum <= maximum"):
        real(minimum=3.0, maximum=0.2, default=1.0)
    with pytest.raises(ParameterError, match="default: expected a finite number, got nan"):
        real(default=math.nan)


def test_integer_declarations_checked():
    with pytest.raises(ParameterError, match=r"default: expected an integer for INT8, got 1\.5"):
        ParameterSpec("X", MavParamType.INT8, 1.5, 0, 2, "", "x")
    with pytest.raises(ParameterError, match=r"maximum: expected 0\.\.255 for UINT8, got 256"):
        ParameterSpec("X", MavParamType.UINT8, 1, 0, 256, "", "x")
    with pytest.raises(ParameterError, match="expected an integer mav_type for an enumeration"):
        ParameterSpec("X", MavParamType.REAL32, 0, 0, 1, "", "x", values={0: "a", 1: "b"})
    with pytest.raises(ParameterError, match=r"range: expected \[0, 2\] to match the enumeration"):
        ParameterSpec("X", MavParamType.INT8, 0, 0, 3, "", "x", values={0: "a", 1: "b", 2: "c"})
    with pytest.raises(ParameterError, match="mav_type: expected one of"):
        ParameterSpec("X", 4, 0, 0, 1, "", "x")


def test_real32_declaration_is_rounded_to_float32():
    spec = real(default=0.7, minimum=0.7)
    assert spec.default == float(np.float32(0.7)) != 0.7
    # the float32 of the minimum itself must be settable
    assert spec.coerce(0.7) == spec.minimum


def test_table_refuses_duplicates_and_empty():
    with pytest.raises(ParameterError, match="expected unique names, got WP_SPEED twice"):
        ParameterTable([real(), real()])
    with pytest.raises(ParameterError, match="expected at least one spec"):
        ParameterTable([])


# -- the declared table ------------------------------------------------------------------


def test_every_required_parameter_is_declared(table):
    missing = sorted(set(REQUIRED) - set(table.names))
    assert missing == []
    assert len(table) == len(REQUIRED) == 79
    assert all(len(name) <= 16 for name in table.names)


def test_index_order_is_alphabetical_and_stable(table):
    assert list(table.names) == sorted(table.names)
    again = ParameterTable(reversed(default_parameter_specs({})))
    assert again.names == table.names
    assert table.index_of(table.names[7]) == 7
    assert table.name_at(0) == "ARMING_CHECK"


def test_thesis_defaults(table):
    assert table.get("CRS_CTRL") == 2
    assert table.spec("CRS_CTRL").values == {0: "PID", 1: "PID-SMC", 2: "STC"}
    assert table.get("WP_SPEED") == pytest.approx(1.0)
    assert table.get("STC_OMEGA") == pytest.approx(17.0)
    assert table.get("SPD_KP") == pytest.approx(239.3, rel=1e-7)
    assert table.get("NAV_HDG_NSE") == pytest.approx(math.radians(0.2), rel=1e-7)
    assert table.get("SYSID_MYGCS") == 255
    assert table.spec("SYSID_THISMAV").reboot_required


def test_model_defaults_replace_gain_defaults_keep_ranges():
    specs = {s.name: s for s in default_parameter_specs({"CRS_PID_KP": 300.0, "SMC_KD": 70.0})}
    assert specs["CRS_PID_KP"].default == 300.0
    assert specs["SMC_KD"].default == 70.0
    assert (specs["CRS_PID_KP"].minimum, specs["CRS_PID_KP"].maximum) == (0.0, 5000.0)
    assert "CRS_CTRL" not in MODEL_DERIVED_NAMES and "SPD_KI" in MODEL_DERIVED_NAMES


def test_model_defaults_unknown_or_out_of_range_refused():
    with pytest.raises(
        ParameterError, match=r"model_defaults: expected names among .* got \['WP_SPEED'\]"
    ):
        default_parameter_specs({"WP_SPEED": 1.5})
    with pytest.raises(
        ParameterError, match=r"CRS_PID_KP default: expected a value in \[0, 5000\], got 9000"
    ):
        default_parameter_specs({"CRS_PID_KP": 9000.0})


# -- values ----------------------------------------------------------------------------


def test_set_returns_new_table_and_leaves_old_unchanged(table):
    changed = table.set("WP_SPEED", 2.5)
    assert changed.get("WP_SPEED") == 2.5
    assert table.get("WP_SPEED") == pytest.approx(1.0)
    assert changed != table
    assert changed.names == table.names


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        ("WP_SPEED", 3.5, r"WP_SPEED: expected a value in \[0.2, 3\] m/s, got 3.5"),
        ("WP_SPEED", 0.0, r"expected a value in \[0.2, 3\] m/s, got 0"),
        ("WP_SPEED", math.nan, "WP_SPEED: expected a finite number, got nan"),
        ("WP_SPEED", math.inf, "expected a finite number, got inf"),
        ("CRS_CTRL", 1.5, r"CRS_CTRL: expected an integer \(INT8\), got 1.5"),
        ("CRS_CTRL", 3, r"CRS_CTRL: expected a value in \[0, 2\], got 3"),
        ("CRS_CTRL", -1, r"expected a value in \[0, 2\], got -1"),
        ("SYSID_THISMAV", 0, r"SYSID_THISMAV: expected a value in \[1, 255\], got 0"),
        ("NO_SUCH_PARAM", 1.0, "unknown parameter 'NO_SUCH_PARAM'"),
        ("WP_SPEED", "fast", "expected a number, got str"),
        ("WP_SPEED", True, "expected a number, got bool"),
    ],
)
def test_invalid_set_refused_and_table_unchanged(table, name, value, message):
    before = table.to_dict()
    with pytest.raises(ParameterError, match=message):
        table.set(name, value)
    assert table.to_dict() == before


def test_enumeration_refuses_gaps():
    spec = ParameterSpec("MODE", MavParamType.INT8, 0, 0, 4, "", "m", values={0: "A", 4: "B"})
    assert spec.coerce(4.0) == 4
    with pytest.raises(ParameterError, match="MODE: expected one of 0 A, 4 B, got 2"):
        spec.coerce(2)


def test_integer_value_stored_as_int_real_as_float32(table):
    assert type(table.set("CRS_CTRL", 1.0).get("CRS_CTRL")) is int
    stored = table.set("WP_SPEED", 1.1).get("WP_SPEED")
    assert stored == float(np.float32(1.1)) and stored != 1.1


def test_update_is_all_or_nothing(table):
    with pytest.raises(ParameterError, match="WP_SPEED"):
        table.update({"CRS_CTRL": 0, "WP_SPEED": 99.0})
    assert table.get("CRS_CTRL") == 2
    both = table.update({"CRS_CTRL": 0, "WP_SPEED": 2.0})
    assert (both.get("CRS_CTRL"), both.get("WP_SPEED")) == (0, 2.0)


def test_to_dict_from_dict_round_trip_on_seeded_values(table):
    rng = np.random.default_rng(7)
    changes = {}
    for spec in table.specs:
        if spec.values is not None:
            changes[spec.name] = int(rng.choice(list(spec.values)))
        elif spec.is_integer:
            changes[spec.name] = int(rng.integers(spec.minimum, spec.maximum + 1))
        else:
            changes[spec.name] = float(rng.uniform(spec.minimum, spec.maximum))
    changed = table.update(changes)
    back = ParameterTable.from_dict(default_parameter_specs({}), changed.to_dict())
    assert back == changed
    assert list(changed.to_dict()) == list(table.names)
    assert changed.defaults() == table


def test_from_dict_strict_about_unknown_names():
    with pytest.raises(ParameterError, match=r"unknown parameter\(s\) OLD_PARAM"):
        ParameterTable.from_dict(default_parameter_specs({}), {"OLD_PARAM": 1.0})


def test_restore_reports_unknown_and_rejected(table):
    restored = table.restore({"WP_SPEED": 2.0, "OLD_PARAM": 1.0, "CRS_CTRL": 7})
    assert restored.unknown == ("OLD_PARAM",)
    assert set(restored.rejected) == {"CRS_CTRL"}
    assert "expected a value in [0, 2], got 7" in restored.rejected["CRS_CTRL"]
    assert restored.table.get("WP_SPEED") == 2.0
    assert restored.table.get("CRS_CTRL") == 2


# -- documentation -----------------------------------------------------------------------


def test_docs_table_is_generated_from_the_declarations():
    from autopilot.vehicle.configuration import VesselModel, model_derived_defaults

    specs = default_parameter_specs(model_derived_defaults(VesselModel.otter()))
    assert DOCS.read_text(encoding="utf-8") == render_markdown(specs)


def test_markdown_command_prints_every_parameter(capsys):
    assert main(["--markdown"]) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.startswith("| ") and "`" in line]
    assert len(rows) == 79
    assert "| 1 | `CRS_CTRL` | INT8 | 2 | 0 .. 2 | - |" in out
    assert "Values: 0 = PID, 1 = PID-SMC, 2 = STC." in out


# -- one declaration drives the configuration -------------------------------------------


def _configured(config, path: str):
    for name in path.split("."):
        config = getattr(config, name)
    return config


def _otter_table_and_configuration():
    from autopilot.vehicle.configuration import (
        VesselModel,
        build_configuration,
        default_parameter_table,
    )

    vessel = VesselModel.otter()
    table = default_parameter_table(vessel)
    return vessel, table, build_configuration(table, vessel)


def test_every_declared_path_is_a_configuration_field_and_reads_back_the_value():
    _, table, config = _otter_table_and_configuration()
    mapped = [spec for spec in table.specs if spec.config is not None]
    # SYSID_THISMAV is the node's identity, read by name where it is used
    unmapped = {spec.name for spec in table.specs} - {spec.name for spec in mapped}
    assert unmapped == {"SYSID_THISMAV"}
    for spec in mapped:
        value = table.get(spec.name)
        expected = value if spec.to_config is None else spec.to_config(value)
        assert _configured(config, spec.config) == expected, spec.name


def test_a_set_parameter_reaches_its_field_and_nothing_else():
    from autopilot.vehicle.configuration import build_configuration

    vessel, table, before = _otter_table_and_configuration()
    after = build_configuration(table.set("STC_ALPHA_MAX", 1000.0).set("FS_ACTION", 1), vessel)
    assert after.stc.alpha_max == 1000.0
    assert after.failsafe.gcs_action_rtl is True
    assert after.stc == dataclasses.replace(before.stc, alpha_max=1000.0)
    assert after.failsafe == dataclasses.replace(before.failsafe, gcs_action_rtl=True)
    assert after.pid == before.pid and after.navigation == before.navigation


def test_model_derived_defaults_are_the_design_blocks_values():
    from autopilot.control.super_twisting import StcGains
    from autopilot.vehicle.configuration import VesselModel, model_derived_defaults

    vessel = VesselModel.otter()
    defaults = model_derived_defaults(vessel)
    assert set(defaults) == MODEL_DERIVED_NAMES
    stc = StcGains.from_model(vessel.hull, vessel.thrusters)
    assert defaults["STC_ALPHA_MAX"] == stc.alpha_max  # N m/(rad/s)^0.5, as StcGains has it


def test_equation_labels_are_the_ones_the_controllers_cite():
    import inspect

    from autopilot.control import design, pid_course, pid_smc, super_twisting

    _, table, config = _otter_table_and_configuration()
    design_source = inspect.getsource(design)
    checked = 0
    for spec in table.specs:
        if spec.equation is None:
            continue
        block = spec.config.rpartition(".")[0]
        if block:
            sources = [inspect.getsource(inspect.getmodule(type(getattr(config, block))))]
        else:  # CRS_CTRL: the three course controllers
            sources = [inspect.getsource(m) for m in (pid_course, pid_smc, super_twisting)]
        for label in re.findall(r"\(\d\.\d+[a-z]?\)", spec.equation):
            assert any(label in s for s in [*sources, design_source]), (spec.name, label)
            checked += 1
        for label in re.findall(r"\((\d\.\d+[a-z]?)[,)]", spec.description):
            if label.startswith("3."):  # the controllers' equations, not the tuning tables
                assert any(f"({label})" in s for s in sources), (spec.name, label)
    assert checked >= 30
