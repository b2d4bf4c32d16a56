"""Plots from a synthetic run logged with real pymavlink messages, and from a truth log."""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import math
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread
from pymavlink.dialects.v20 import common as mavlink2

from gcs.metrics import TruthLog, compute_metrics
from gcs.plot import PlotInputError, plot_run, plot_tlog, pwm_to_command, read_tlog_series
from gcs.tlog import TlogWriter
from plant.geodesy import ned_to_geodetic
from plant.truth_log import TRUTH_COLUMNS

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
LAT0, LON0 = math.radians(63.4400), math.radians(10.4000)
T0_US = 1_700_000_000_000_000
WAYPOINTS_NE = np.array([[0.0, 0.0], [40.0, 0.0], [40.0, 30.0]])
FENCE = (20.0, 10.0, 3.0)  # exclusion circle north, east, radius [m]


def deg_e7(lat_rad: float) -> int:
    return round(math.degrees(lat_rad) * 1e7)


def boat_position(t: float) -> tuple[float, float]:
    """1 m/s along the path, 0.5 m to starboard: north 0..40 then east."""
    s = t * 1.0
    if s <= 40.0:
        return s, 0.5
    return 39.5, s - 40.0


def build_tlog(path: Path, *, with_position: bool = True) -> None:
    ap = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    with TlogWriter(path) as log:
        clock = [T0_US]

        def put(mav, msg):
            msg.pack(mav)
            clock[0] += 1000
            log.write(msg, clock[0])

        # Mission upload by the GCS: a stale 4th item from an earlier upload is cut by COUNT.
        put(gcs, gcs.mission_item_int_encode(1, 1, 3, 3, 16, 0, 1, 0, 4, 0, 0, 1, 2, 0.0, 0))
        put(gcs, gcs.mission_count_encode(1, 1, 3, 0))
        for seq, (n, e) in enumerate(WAYPOINTS_NE):
            lat, lon, _ = ned_to_geodetic(n, e, 0.0, LAT0, LON0, 0.0)
            item = gcs.mission_item_int_encode(
                1, 1, seq, 6, 16, int(seq == 0), 1, 0.5, 4.0, 0, math.nan,
                deg_e7(lat), deg_e7(lon), 0.0, 0,
            )  # fmt: skip
            put(gcs, item)
        lat, lon, _ = ned_to_geodetic(FENCE[0], FENCE[1], 0.0, LAT0, LON0, 0.0)
        put(gcs, gcs.mission_count_encode(1, 1, 1, 1))
        fence = gcs.mission_item_int_encode(
            1, 1, 0, 5, 5004, 0, 1, FENCE[2], 0, 0, 0, deg_e7(lat), deg_e7(lon), 0.0, 1
        )
        put(gcs, fence)
        # Before any timed message: a NAV_CONTROLLER_OUTPUT with no time cannot be placed.
        put(ap, ap.nav_controller_output_encode(0, 0, 0, 0, 0, 0, 0, 99.0))
        for k in range(0, 351):
            t = 0.2 * k
            t_ms = round(t * 1000)
            n, e = boat_position(t)
            chi = 0.0 if n < 39.5 else math.pi / 2
            if with_position:
                lat, lon, _ = ned_to_geodetic(n, e, 0.0, LAT0, LON0, 0.0)
                put(ap, ap.global_position_int_encode(
                    t_ms, deg_e7(lat), deg_e7(lon), 0, 0, 100, 0, 0, round(math.degrees(chi) * 100)
                ))  # fmt: skip
            put(ap, ap.local_position_ned_encode(t_ms, n, e, 0.0, 1.0, 0.0, 0.0))
            for name, value in (("u_d", 1.0), ("u", 0.98), ("chi_d", chi - 0.05), ("chi", chi)):
                put(ap, ap.named_value_float_encode(t_ms, name.encode(), value))
            put(ap, ap.nav_controller_output_encode(
                0, 0, round(math.degrees(chi - 0.05)), 0, 10, 0, 0, 0.5
            ))  # fmt: skip
            put(ap, ap.servo_output_raw_encode(t_ms * 1000, 0, 1750, 1650, *([0] * 6)))
            # The GCS's own heartbeat carries no telemetry and must not shift the clock.
            put(gcs, gcs.heartbeat_encode(6, 8, 0, 0, 0))


def synthetic_truth(duration_s: float = 70.0, h: float = 0.02) -> TruthLog:
    t = np.arange(0.0, duration_s, h)
    pos = np.array([boat_position(tk) for tk in t])
    cols = {name: np.zeros_like(t) for name in TRUTH_COLUMNS}
    cols.update(t=t, x=pos[:, 0], y=pos[:, 1], u=np.ones_like(t))
    cols["psi"] = np.where(pos[:, 0] < 39.5, 0.0, math.pi / 2)
    cols["n1"] = np.full_like(t, 60.0)
    cols["n2"] = np.full_like(t, 55.0)
    return TruthLog(**cols)


def assert_real_png(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, f"{path.name} is not a PNG"
    assert len(data) > 15_000, f"{path.name} is only {len(data)} bytes"
    img = imread(path)
    inked = np.mean(np.any(img[:, :, :3] < 0.9, axis=2))
    assert inked > 0.02, f"{path.name}: only {inked:.1%} of pixels drawn"


@pytest.fixture(scope="module")
def tlog_path(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("tlog") / "run.tlog"
    build_tlog(path)
    return path


def test_read_tlog_series_extracts_the_telemetry(tlog_path):
    s = read_tlog_series(tlog_path)
    assert s.local_t.size == 351
    assert s.local_t[-1] == pytest.approx(70.0)
    assert s.local_x[100] == pytest.approx(20.0, abs=1e-4)
    assert s.named["chi_d"][1][0] == pytest.approx(-0.05)
    assert set(s.named) == {"u_d", "u", "chi_d", "chi"}
    assert s.nav_t.size == 351  # the untimed one before the first time_boot_ms is dropped
    assert s.nav_t[5] == pytest.approx(1.0)
    assert np.all(s.xtrack_error == pytest.approx(0.5))
    assert s.nav_bearing[0] == pytest.approx(math.radians(-3.0))
    assert s.servo_left == pytest.approx(np.full(351, 0.5))
    assert s.servo_right == pytest.approx(np.full(351, 0.3))
    assert s.mission_lat.size == 3  # seq 3 from the earlier upload is cut by MISSION_COUNT
    lat, lon, _ = ned_to_geodetic(40.0, 30.0, 0.0, LAT0, LON0, 0.0)
    assert s.mission_lat[2] == pytest.approx(lat, abs=2e-9)
    assert s.mission_lon[2] == pytest.approx(lon, abs=2e-9)
    assert len(s.fence_circles) == 1 and s.fence_circles[0][2] == pytest.approx(3.0)


def test_plot_tlog_writes_four_real_pngs(tlog_path, tmp_path):
    written = plot_tlog(tlog_path, tmp_path / "plots")
    assert [p.name for p in written] == [
        "track.png",
        "course_surge.png",
        "propellers.png",
        "cross_track.png",
    ]
    for p in written:
        assert p.parent == tmp_path / "plots"
        assert_real_png(p)


def test_plot_tlog_without_positions_fails_loudly(tmp_path):
    path = tmp_path / "nopos.tlog"
    build_tlog(path, with_position=False)
    with pytest.raises(PlotInputError, match="GLOBAL_POSITION_INT"):
        plot_tlog(path, tmp_path / "plots")


def test_plot_run_from_truth_and_tlog(tlog_path, tmp_path):
    truth = synthetic_truth()
    written = plot_run(
        tmp_path,
        truth=truth,
        tlog_path=tlog_path,
        waypoints_ne=WAYPOINTS_NE,
        obstacles=[FENCE],
        title="synthetic",
    )
    assert [p.name for p in written] == [
        "track.png",
        "course_surge.png",
        "propellers.png",
        "cross_track.png",
    ]
    for p in written:
        assert_real_png(p)


def test_plot_run_truth_only_without_waypoints_has_no_cross_track(tmp_path):
    written = plot_run(tmp_path, truth=synthetic_truth(20.0))
    assert [p.name for p in written] == ["track.png", "course_surge.png", "propellers.png"]
    for p in written:
        assert_real_png(p)


def test_plot_run_uses_given_metrics(tmp_path):
    truth = synthetic_truth(30.0)
    metrics = compute_metrics(truth, WAYPOINTS_NE)
    assert metrics.cross_track_median_m == pytest.approx(0.5)
    written = plot_run(tmp_path, truth=truth, waypoints_ne=WAYPOINTS_NE, metrics=metrics)
    assert (tmp_path / "cross_track.png") in written


def test_plot_run_bad_inputs(tmp_path):
    with pytest.raises(PlotInputError, match="got neither"):
        plot_run(tmp_path)
    with pytest.raises(PlotInputError, match=r"obstacles\[0\].*radius > 0"):
        plot_run(tmp_path, truth=synthetic_truth(2.0), obstacles=[(0.0, 0.0, -1.0)])
    with pytest.raises(PlotInputError, match=r"obstacles\[1\]: expected \(north_m"):
        plot_run(tmp_path, truth=synthetic_truth(2.0), obstacles=[(0.0, 0.0, 1.0), (1.0, 2.0)])
    with pytest.raises(FileNotFoundError, match="nowhere"):
        plot_run(tmp_path, tlog_path=tmp_path / "nowhere.tlog")


def test_pwm_to_command_edges():
    assert pwm_to_command([1000, 1500, 2000]) == pytest.approx([-1.0, 0.0, 1.0])
    assert np.isnan(pwm_to_command(0))


def test_track_draws_true_moving_estimated_obstacles_routes_and_safety_circles(tmp_path):
    from matplotlib.patches import Circle

    from gcs.plot import TrackObstacles, track_figure

    ap = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    path = tmp_path / "avoid.tlog"
    home_ne = (10.0, -5.0)  # home is 10 m north, 5 m west of the scenario origin
    hlat, hlon, _ = ned_to_geodetic(*home_ne, 0.0, LAT0, LON0, 0.0)
    route = [2.0, 0.0, 10.0, 6.0, 20.0, 0.0] + [0.0] * 52  # 3 points, zero padding
    with TlogWriter(path) as log:
        for k, msg in enumerate(
            [
                ap.home_position_encode(
                    deg_e7(hlat), deg_e7(hlon), 0, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0
                ),
                ap.debug_float_array_encode(0, b"OBST", 0, [1.0, 1.0, 1.0, 0.2, 0, 0] + [0.0] * 52),
                ap.debug_float_array_encode(0, b"OBST", 0, [9.0, 2.0, 2.5, 0.9, 0, 0] + [0.0] * 52),
                ap.debug_float_array_encode(0, b"ROUTE", 1, route),
            ]
        ):
            msg.pack(ap)
            log.write(msg, T0_US + 1000 * k)
    series = read_tlog_series(path)
    assert series.estimated_obstacles == {0: (9.0, 2.0, 2.5, pytest.approx(0.9), 0.0, 0.0)}
    np.testing.assert_allclose(series.routes[0], [[2.0, 0.0], [10.0, 6.0], [20.0, 0.0]])
    # obstacle 0 static at (20, 0), obstacle 1 moving east 1 m/s from (30, -10) for 10 s
    rows = [[0.0, 0, 20.0, 0.0, 2.0]] + [[t, 1, 30.0, -10.0 + t, 1.5] for t in range(11)]
    avoidance = TrackObstacles(
        np.array(rows, float),
        estimated=[(9.0 + home_ne[0], 2.0 + home_ne[1], 2.5)],
        routes=[series.routes[0] + home_ne],
    )
    fig = track_figure("t", [], None, (), avoidance)
    (ax,) = fig.axes
    circles = [p for p in ax.patches if isinstance(p, Circle)]
    filled = [c for c in circles if c.get_fill()]
    static = [c for c in filled if c.radius == 2.0]
    assert len(static) == 1 and static[0].center == (0.0, 20.0)  # (east, north)
    swept = [c for c in filled if c.radius == 1.5]
    assert len(swept) == 8 and {c.center[1] for c in swept} == {30.0}
    assert min(c.center[0] for c in swept) == -10.0 and max(c.center[0] for c in swept) == 0.0
    safety = sorted(c.radius for c in circles if not c.get_fill() and c.get_linestyle() == ":")
    assert safety == [6.0, 8.0]  # R_m = 4 R_o around both, the moving one where it ended
    (estimate,) = [c for c in circles if c.get_linestyle() == "--"]
    assert estimate.center == (-3.0, 19.0) and estimate.radius == 2.5
    labels = {line.get_label(): line for line in ax.lines}
    np.testing.assert_allclose(
        labels["replanned route"].get_xydata(), [[-5, 12], [1, 20], [-5, 30]]
    )
    assert "obstacle track" in labels
    written = plot_run(
        tmp_path / "out", tlog_path=path, obstacle_rows=rows, origin_rad=(LAT0, LON0),
        truth=None,
    )  # fmt: skip
    assert written[0].name == "track.png" and written[0].read_bytes()[:8] == PNG_MAGIC
