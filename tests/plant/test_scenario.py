"""Scenario files: the shipped missions and every kind of error naming file and key."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import pytest

from plant.scenario import Scenario, ScenarioError, load_scenario

MISSIONS = Path(__file__).resolve().parents[2] / "missions"


def test_thesis_cases_follow_chapter_5():
    c1 = load_scenario(MISSIONS / "thesis_case1.toml")
    c2 = load_scenario(MISSIONS / "thesis_case2.toml")
    assert c1.current.V_c0 == 0.1
    assert c2.current.V_c0 == 0.5
    for c in (c1, c2):
        assert c.current.beta_c0 == pytest.approx(math.radians(60.0))
        assert not c.current.fixed
        assert (c.initial.north_m, c.initial.east_m) == (0.0, 30.0)
        assert c.initial.heading_rad == 0.0
        assert c.initial.surge_mps == 1.0
        assert (c.dock.north_m, c.dock.east_m) == (180.0, 10.0)
        assert (c.shore_point.north_m, c.shore_point.east_m) == (180.0, 10.0)
        assert c.h_s == 0.02
        assert c.gnss.position_sigma_m == 0.02
        assert c.gnss.heading_sigma_rad == pytest.approx(math.radians(0.2))
        assert c.gnss.roll_pitch_sigma_rad == pytest.approx(math.radians(0.1))
        assert math.degrees(c.origin_lat_rad) == pytest.approx(63.4389)
        assert c.imu_period_steps == 1 and c.gnss_period_steps == 5
    assert c1.seed == c2.seed


def test_default_mission_has_no_current_and_default_sensors():
    d = load_scenario(MISSIONS / "default.toml")
    assert d.current.V_c0 == 0.0 and d.current.fixed
    assert d.imu.rate_hz == 50.0 and d.gnss.rate_hz == 10.0
    assert d.dock is None and d.shore_point is None
    assert d.name == "default"


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


def _match(path: Path, key: str, rest: str = "") -> str:
    return re.escape(str(path)) + r".*" + re.escape(key) + (r".*" + rest if rest else "")


@pytest.mark.parametrize(
    ("text", "key", "rest"),
    [
        ("speed = 3\n", "speed", "unknown key"),
        ("[gnss]\nrate_hzz = 10.0\n", "gnss.rate_hzz", "unknown key"),
        ("[wind]\nspeed_mps = 3.0\n", "wind", "unknown key"),
        ("[imu]\nrate_hz = 'fast'\n", "imu.rate_hz", "expected a number, got string"),
        ("[gnss]\nnoise = 1\n", "gnss.noise", "expected a bool, got integer"),
        ("seed = 1.5\n", "seed", "expected an integer"),
        ("seed = -1\n", "seed", "expected an integer >= 0"),
        ("[gnss]\nrate_hz = -10.0\n", "gnss.rate_hz", "> 0"),
        ("[imu]\nrate_hz = 30.0\n", "imu.rate_hz", "whole multiple of h_s"),
        ("h_s = 0.03\n", "imu.rate_hz", "whole multiple"),
        ("h_s = 0.01\n[gnss]\nrate_hz = 30.0\n", "gnss.rate_hz", "whole multiple"),
        ("[current]\nV_c0 = 0.9\n", "current.V_c0", r"\[V_min, V_max\]"),
        ("[current]\nbeta_c0 = 1.0\n", "current.beta_c0", "unknown key"),
        ("[gnss]\noutages_s = [[5.0, 2.0]]\n", "gnss.outages_s[0]", "start_s < end_s"),
        ("[gnss]\noutages_s = [5.0]\n", "gnss.outages_s[0]", r"\[start_s, end_s\]"),
        ("[gnss]\nheading_sigma_deg = -0.2\n", "gnss.heading_sigma_deg", ">= 0"),
        (
            "[[obstacles]]\nnorth_m = 1.0\neast_m = 2.0\nradius_m = 0.0\n",
            "obstacles[0].radius_m",
            "> 0",
        ),
        ("[[obstacles]]\nnorth_m = 1.0\neast_m = 2.0\n", "obstacles[0].radius_m", "missing"),
        ("[dock]\nnorth_m = 1.0\nheading = 3.0\n", "dock.heading", "unknown key"),
        ("[origin]\nlat_deg = 95.0\n", "origin.lat_deg", "89"),
        ("[thrusters]\nT_n_s = -0.1\n", "thrusters.T_n_s", ">= 0"),
        ("imu = 3\n", "imu", "expected a table"),
    ],
)
def test_errors_name_the_file_and_the_key(tmp_path, text, key, rest):
    path = _write(tmp_path, text)
    with pytest.raises(ScenarioError, match=_match(path, key, rest)):
        load_scenario(path)


def test_invalid_toml_and_missing_file_name_the_file(tmp_path):
    path = _write(tmp_path, "name = \n")
    with pytest.raises(ScenarioError, match=re.escape(str(path)) + ".*not valid TOML"):
        load_scenario(path)
    missing = tmp_path / "missing.toml"
    with pytest.raises(ScenarioError, match=re.escape(str(missing)) + ".*cannot read"):
        load_scenario(missing)


def test_degrees_in_the_file_become_radians(tmp_path):
    path = _write(
        tmp_path,
        "[initial]\nheading_deg = 270.0\n[gnss]\nheading_sigma_deg = 0.5\n"
        "[imu]\ngyro_bias_sigma_degps = 0.3\n[current]\nbeta_c0_deg = -90.0\n"
        "sigma_beta_degps = 1.0\n[dock]\nnorth_m = 5.0\neast_m = 6.0\nheading_deg = 90.0\n",
    )
    sc = load_scenario(path)
    assert sc.initial.heading_rad == pytest.approx(-math.pi / 2)  # wrapped to (-pi, pi]
    assert sc.gnss.heading_sigma_rad == pytest.approx(math.radians(0.5))
    assert sc.imu.gyro_bias_sigma_radps == pytest.approx(math.radians(0.3))
    assert sc.current.beta_c0 == pytest.approx(-math.pi / 2)
    assert sc.current.sigma_beta == pytest.approx(math.radians(1.0))
    assert sc.dock.heading_rad == pytest.approx(math.pi / 2)
    assert (sc.shore_point.north_m, sc.shore_point.east_m) == (5.0, 6.0)


def test_outages_and_obstacles_are_read(tmp_path):
    path = _write(
        tmp_path,
        "[gnss]\noutages_s = [[10, 20.5], [30.0, 31.0]]\n"
        "[[obstacles]]\nnorth_m = 1.0\neast_m = 2.0\nradius_m = 3.0\n"
        "[[obstacles]]\nnorth_m = -1.0\neast_m = -2.0\nradius_m = 0.5\n",
    )
    sc = load_scenario(path)
    assert sc.gnss.outages_s == ((10.0, 20.5), (30.0, 31.0))
    assert [(o.north_m, o.east_m, o.radius_m) for o in sc.obstacles] == [
        (1.0, 2.0, 3.0),
        (-1.0, -2.0, 0.5),
    ]


def test_with_overrides_for_monte_carlo():
    sc = load_scenario(MISSIONS / "thesis_case1.toml")
    mc = sc.with_overrides(seed=42, V_c0=0.37, beta_c0=-2.0)
    assert (mc.seed, mc.current.V_c0, mc.current.beta_c0) == (42, 0.37, -2.0)
    assert mc.current.mu_V == sc.current.mu_V and mc.initial == sc.initial
    assert sc.seed == 1  # the original is unchanged
    with pytest.raises(ScenarioError, match="V_c0"):
        sc.with_overrides(V_c0=0.6)
    with pytest.raises(ScenarioError, match="seed"):
        dataclasses.replace(sc, seed=-3)
    with pytest.raises(ScenarioError, match=r"imu\.rate_hz"):
        dataclasses.replace(sc, h_s=0.015)


def test_h_s_must_be_whole_microseconds():
    with pytest.raises(ScenarioError, match=r"h_s.*microseconds"):
        Scenario(h_s=0.0200005)
