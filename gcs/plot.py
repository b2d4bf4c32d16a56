"""Plots of a run: track over the world, course/surge tracking, propellers, cross-track error.

The figures of the thesis' results (section 5.3, Fig. 5.6-5.11: XY-plot with obstacles,
course and surge against their references, controller inputs, cross-track error), drawn
from the ground station's ``.tlog`` (what the autopilot reported) and, when given, the
plant's truth log and the run metrics computed from it (:mod:`gcs.metrics`).

Matplotlib is used through ``matplotlib.figure.Figure`` with the Agg canvas: no pyplot, no
global figure state, no screen, so plots can be drawn from worker processes and tests.

Time axes: truth samples use the plant's simulated time t; tlog telemetry uses the
autopilot's ``time_boot_ms`` (simulated time since the autopilot started). Messages without
a time field (NAV_CONTROLLER_OUTPUT, and SERVO_OUTPUT_RAW, whose 32-bit ``time_usec`` wraps
after 71 min) are placed at the latest ``time_boot_ms`` the autopilot sent before them;
those arriving before any timed message are not plotted. The two clocks share a rate but
may differ by the autopilot's start offset.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle
from numpy.typing import ArrayLike, NDArray

from gcs.metrics import RunMetrics, TruthLog, compute_metrics, wrap_pi
from gcs.tlog import iter_tlog
from plant.geodesy import geodetic_to_ned

PWM_STOP_US = 1500.0
"""SERVO_OUTPUT_RAW pulse of a stopped propeller [us]."""
PWM_HALF_RANGE_US = 500.0
"""Pulse change from stop to full n_max (2000 us) or n_min (1000 us) [us]."""

_DPI = 110
# MAVLink frames whose x/y are latitude/longitude (MAV_FRAME_GLOBAL*, incl. _INT variants).
_GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})
# Navigation commands that put the boat at x/y: NAV_WAYPOINT, LOITER_*, NAV_LAND, SPLINE.
_NAV_POSITION_COMMANDS = frozenset({16, 17, 18, 19, 21, 31, 82})
_FENCE_CIRCLE_EXCLUSION = 5004  # MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, param1 = radius [m]
_MISSION_TYPE_MISSION = 0
_MISSION_TYPE_FENCE = 1


class PlotInputError(ValueError):
    """Inputs to the plotting functions that cannot make a plot."""


class _Samples:
    """Time-stamped rows of ``width`` values, collected while reading a tlog."""

    def __init__(self, width: int) -> None:
        self.width = width
        self.t: list[float] = []
        self.v: list[tuple[float, ...]] = []

    def add(self, t_s: float, *values: float) -> None:
        self.t.append(t_s)
        self.v.append(values)

    def time(self) -> NDArray[np.float64]:
        return np.asarray(self.t, dtype=float)

    def column(self, k: int) -> NDArray[np.float64]:
        return np.asarray(self.v, dtype=float).reshape(len(self.t), self.width)[:, k]


@dataclass(frozen=True, eq=False)
class TlogSeries:
    """Telemetry time series extracted from a tlog for plotting.

    Every ``*_t`` array is the autopilot's time since boot [s]; each value array has one
    entry per time. Empty arrays when the tlog holds no such message.

    Attributes
    ----------
    local_t, local_x, local_y : ndarray
        LOCAL_POSITION_NED: estimated position north, east of the EKF origin [m].
    global_lat, global_lon : ndarray
        GLOBAL_POSITION_INT position [rad] (samples at exactly 0, 0 = no fix are dropped).
    named : dict[str, tuple[ndarray, ndarray]]
        NAMED_VALUE_FLOAT by name: ``"u_d"``, ``"u"`` [m/s], ``"chi_d"``, ``"chi"`` [rad]
        and any other name the autopilot sent, as (time [s], value).
    nav_t, nav_bearing, xtrack_error : ndarray
        NAV_CONTROLLER_OUTPUT: desired course chi_d [rad] and cross-track error [m].
    servo_t, servo_left, servo_right : ndarray
        SERVO_OUTPUT_RAW servo1/servo2 as propeller commands in [-1, 1] (1500 us = 0,
        2000 us = +1 = n_max, 1000 us = -1 = n_min); NaN for an unused output (0 us).
    mission_lat, mission_lon : ndarray
        Positions of the mission's navigation items [rad], in seq order (last MISSION_ITEM_INT
        per seq seen in either direction, cut to the last MISSION_COUNT).
    fence_circles : list of (lat [rad], lon [rad], radius [m])
        Exclusion circles of the fence, if one was transferred.
    estimated_obstacles : dict[int, tuple of float]
        The autopilot's obstacle estimates, DEBUG_FLOAT_ARRAY "OBST" by array_id, the last of
        each: (north [m], east [m], radius [m], confidence, v_north [m/s], v_east [m/s]), NED
        from home.
    routes : list of ndarray, shape (P, 2)
        The replanned routes, DEBUG_FLOAT_ARRAY "ROUTE" in arrival order: points (north,
        east) [m] from home (the array ends at the first NaN, trailing (0, 0) pairs are
        padding).
    home_lat, home_lon : float or None
        HOME_POSITION [rad], the origin of the obstacle estimates and routes; None if absent.
    """

    local_t: NDArray[np.float64]
    local_x: NDArray[np.float64]
    local_y: NDArray[np.float64]
    global_lat: NDArray[np.float64]
    global_lon: NDArray[np.float64]
    named: dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]
    nav_t: NDArray[np.float64]
    nav_bearing: NDArray[np.float64]
    xtrack_error: NDArray[np.float64]
    servo_t: NDArray[np.float64]
    servo_left: NDArray[np.float64]
    servo_right: NDArray[np.float64]
    mission_lat: NDArray[np.float64]
    mission_lon: NDArray[np.float64]
    fence_circles: list[tuple[float, float, float]]
    estimated_obstacles: dict[int, tuple[float, ...]] = field(default_factory=dict)
    routes: list[NDArray[np.float64]] = field(default_factory=list)
    home_lat: float | None = None
    home_lon: float | None = None


def _debug_name(msg) -> str:
    name = msg.name
    if isinstance(name, bytes | bytearray):
        name = name.decode("ascii", errors="replace")
    return name.rstrip("\x00")


def _route_points(data: Sequence[float]) -> NDArray[np.float64]:
    """ROUTE data [n0, e0, n1, e1, ...] as (P, 2): up to the first NaN, trailing (0, 0) cut."""
    pts = np.asarray(data, dtype=float)
    pts = pts[: pts.size - pts.size % 2].reshape(-1, 2)
    bad = np.flatnonzero(~np.all(np.isfinite(pts), axis=1))
    if bad.size:
        pts = pts[: bad[0]]
    used = np.flatnonzero(np.any(pts != 0.0, axis=1))
    return pts[: used[-1] + 1] if used.size else pts[:0]


def pwm_to_command(pwm_us: ArrayLike) -> NDArray[np.float64]:
    """SERVO_OUTPUT_RAW pulse width to a propeller command.

    Parameters
    ----------
    pwm_us : float or array_like
        Pulse width [us], 1000..2000; 0 means the output is unused.

    Returns
    -------
    ndarray
        Command in [-1, 1] for pulses in range (1500 us = 0); NaN for 0 us.
    """
    pwm = np.asarray(pwm_us, dtype=float)
    return np.where(pwm == 0.0, np.nan, (pwm - PWM_STOP_US) / PWM_HALF_RANGE_US)


def read_tlog_series(tlog_path: str | os.PathLike[str], *, autopilot_sysid: int = 1) -> TlogSeries:
    """Extract the plotted telemetry from a tlog.

    Parameters
    ----------
    tlog_path : str or pathlib.Path
        The ``.tlog`` file.
    autopilot_sysid : int
        MAVLink system id of the autopilot [1..255]; telemetry from other systems (the GCS's
        own messages) is ignored, except mission and fence items, taken from both sides.

    Returns
    -------
    TlogSeries

    Raises
    ------
    FileNotFoundError, gcs.tlog.TlogError
        If the file is missing or corrupt.
    """
    t_boot: float | None = None
    local, gpos, nav, servo = _Samples(2), _Samples(2), _Samples(2), _Samples(2)
    named: dict[str, _Samples] = {}
    mission: dict[int, tuple[int, int, int, int]] = {}
    fence: dict[int, tuple[int, int, int, int, float]] = {}
    counts: dict[int, int] = {}
    estimated: dict[int, tuple[float, ...]] = {}
    routes: list[NDArray[np.float64]] = []
    home: tuple[float, float] | None = None
    for _, msg in iter_tlog(tlog_path):
        kind = msg.get_type()
        if kind == "MISSION_COUNT":
            counts[msg.mission_type] = msg.count
            continue
        if kind == "MISSION_ITEM_INT":
            if msg.mission_type == _MISSION_TYPE_MISSION:
                mission[msg.seq] = (msg.frame, msg.command, msg.x, msg.y)
            elif msg.mission_type == _MISSION_TYPE_FENCE:
                fence[msg.seq] = (msg.frame, msg.command, msg.x, msg.y, msg.param1)
            continue
        if msg.get_srcSystem() != autopilot_sysid:
            continue
        if kind == "DEBUG_FLOAT_ARRAY":
            name = _debug_name(msg)
            if name == "OBST":
                estimated[int(msg.array_id)] = tuple(float(v) for v in msg.data[:6])
            elif name == "ROUTE":
                routes.append(_route_points(msg.data))
            continue
        if kind == "HOME_POSITION":
            home = (math.radians(msg.latitude * 1e-7), math.radians(msg.longitude * 1e-7))
            continue
        if hasattr(msg, "time_boot_ms"):
            t_boot = msg.time_boot_ms * 1e-3
        if t_boot is None:
            continue
        if kind == "LOCAL_POSITION_NED":
            local.add(t_boot, msg.x, msg.y)
        elif kind == "GLOBAL_POSITION_INT":
            if msg.lat != 0 or msg.lon != 0:
                gpos.add(t_boot, math.radians(msg.lat * 1e-7), math.radians(msg.lon * 1e-7))
        elif kind == "NAMED_VALUE_FLOAT":
            named.setdefault(msg.name, _Samples(1)).add(t_boot, msg.value)
        elif kind == "NAV_CONTROLLER_OUTPUT":
            nav.add(t_boot, math.radians(msg.nav_bearing), msg.xtrack_error)
        elif kind == "SERVO_OUTPUT_RAW":
            servo.add(t_boot, msg.servo1_raw, msg.servo2_raw)

    def cut(items: dict, mission_type: int) -> list:
        n = counts.get(mission_type)
        return [items[s] for s in sorted(items) if n is None or s < n]

    wps = [
        (x, y)
        for frame, command, x, y in cut(mission, _MISSION_TYPE_MISSION)
        if frame in _GLOBAL_FRAMES and command in _NAV_POSITION_COMMANDS and (x, y) != (0, 0)
    ]
    circles = [
        (math.radians(x * 1e-7), math.radians(y * 1e-7), float(radius))
        for frame, command, x, y, radius in cut(fence, _MISSION_TYPE_FENCE)
        if frame in _GLOBAL_FRAMES and command == _FENCE_CIRCLE_EXCLUSION
    ]
    wp = np.radians(np.asarray(wps, dtype=float).reshape(-1, 2) * 1e-7)
    return TlogSeries(
        local_t=local.time(),
        local_x=local.column(0),
        local_y=local.column(1),
        global_lat=gpos.column(0),
        global_lon=gpos.column(1),
        named={name: (smp.time(), smp.column(0)) for name, smp in named.items()},
        nav_t=nav.time(),
        nav_bearing=nav.column(0),
        xtrack_error=nav.column(1),
        servo_t=servo.time(),
        servo_left=pwm_to_command(servo.column(0)),
        servo_right=pwm_to_command(servo.column(1)),
        mission_lat=wp[:, 0],
        mission_lon=wp[:, 1],
        fence_circles=circles,
        estimated_obstacles=estimated,
        routes=routes,
        home_lat=None if home is None else home[0],
        home_lon=None if home is None else home[1],
    )


def _deg_wrapped(angle_rad: ArrayLike) -> NDArray[np.float64]:
    return np.degrees(wrap_pi(angle_rad))


def _new_figure(nrows: int = 1, *, height: float = 4.0) -> tuple[Figure, list[Axes]]:
    fig = Figure(figsize=(8.0, height * nrows), dpi=_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(nrows, 1, i + 1) for i in range(nrows)]
    return fig, axes


def _save(fig: Figure, path: Path, title: str, what: str) -> Path:
    fig.suptitle(f"{title}: {what}" if title else what)
    fig.savefig(path, format="png")
    return path


@dataclass(frozen=True, eq=False)
class TrackObstacles:
    """What the track figure draws of the obstacles, all (north, east) [m] in the track's frame.

    Attributes
    ----------
    true_rows : ndarray, shape (M, 5)
        Where the obstacles really were (obstacle-log rows, :mod:`plant.obstacles`): a static
        one as a filled circle, a moving one as its positions swept over the run.
    estimated : sequence of (north, east, radius)
        The autopilot's estimates (DEBUG_FLOAT_ARRAY "OBST"), dashed circles.
    routes : sequence of ndarray (P, 2)
        The replanned routes (DEBUG_FLOAT_ARRAY "ROUTE").
    mode_change_factor : float
        Safety circle radius R_m over R_o (the thesis' 4, 4.7.2), drawn dotted around each
        true obstacle; 0 draws none.
    """

    true_rows: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 5)))
    estimated: Sequence[tuple[float, float, float]] = ()
    routes: Sequence[NDArray[np.float64]] = ()
    mode_change_factor: float = 4.0


#: Positions of a moving obstacle drawn along its sweep.
SWEEP_POSITIONS = 8


def _draw_obstacles(ax: Axes, obstacles: TrackObstacles) -> None:
    rows = np.asarray(obstacles.true_rows, dtype=float).reshape(-1, 5)
    index = rows[:, 1].astype(int)
    labelled: set[str] = set()

    def label(text: str) -> str | None:
        if text in labelled:
            return None
        labelled.add(text)
        return text

    for k in sorted(set(index.tolist())):
        own = rows[index == k]
        radius = float(own[0, 4])
        if len(own) == 1:
            n, e = own[0, 2], own[0, 3]
            ax.add_patch(
                Circle((e, n), radius, color="tab:red", alpha=0.35, label=label("obstacle (true)"))
            )
        else:
            track_label = label("obstacle track")
            ax.plot(own[:, 3], own[:, 2], "-", color="tab:red", lw=0.8, label=track_label)
            picks = np.unique(np.linspace(0, len(own) - 1, SWEEP_POSITIONS).round().astype(int))
            for j, i in enumerate(picks):
                ax.add_patch(
                    Circle(
                        (own[i, 3], own[i, 2]),
                        radius,
                        color="tab:red",
                        alpha=0.1 + 0.35 * j / max(1, len(picks) - 1),
                        label=label("moving obstacle (true, swept)"),
                    )
                )
            n, e = own[-1, 2], own[-1, 3]
        if obstacles.mode_change_factor > 0.0:
            ax.add_patch(
                Circle(
                    (e, n),
                    obstacles.mode_change_factor * radius,
                    fill=False,
                    ls=":",
                    color="tab:red",
                    label=label(f"safety circle R_m = {obstacles.mode_change_factor:g} R_o"),
                )
            )
    for n, e, radius in obstacles.estimated:
        ax.add_patch(
            Circle(
                (e, n), radius, fill=False, ls="--", color="tab:purple",
                label=label("obstacle (autopilot's estimate)"),
            )
        )  # fmt: skip
    for route in obstacles.routes:
        if len(route):
            ax.plot(
                route[:, 1], route[:, 0], ".-", color="tab:green", lw=1.0, ms=4,
                label=label("replanned route"),
            )  # fmt: skip


def track_figure(
    title: str,
    tracks: list[tuple[NDArray[np.float64], NDArray[np.float64], str, str]],
    waypoints_ne: NDArray[np.float64] | None,
    obstacles: Sequence[tuple[float, float, float]],
    avoidance: TrackObstacles | None = None,
) -> Figure:
    """The track figure (north up): path, tracks, obstacles, estimates, routes, safety circles.

    Parameters
    ----------
    title : str
        Prefix of the title.
    tracks : list of (north, east, label, style)
        Tracks [m] to draw.
    waypoints_ne : ndarray (K, 2) or None
        The path's waypoints [m].
    obstacles : sequence of (north, east, radius)
        Circles [m] drawn filled (fence exclusion circles, or obstacles without a log).
    avoidance : TrackObstacles, optional
        True obstacles over time, the autopilot's estimates and its replanned routes.
    """
    fig, (ax,) = _new_figure(height=6.0)
    if waypoints_ne is not None and waypoints_ne.size:
        ax.plot(waypoints_ne[:, 1], waypoints_ne[:, 0], "k--", lw=1.0, label="path")
        ax.plot(waypoints_ne[:, 1], waypoints_ne[:, 0], "ks", ms=5, label="waypoints")
        for k, (n, e) in enumerate(waypoints_ne):
            ax.annotate(str(k), (e, n), textcoords="offset points", xytext=(4, 4), fontsize=8)
    for north, east, label, style in tracks:
        ax.plot(east, north, style, lw=1.4, label=label)
        ax.plot(east[:1], north[:1], "o", color=ax.lines[-1].get_color(), ms=5)
    for k, (n, e, radius) in enumerate(obstacles):
        ax.add_patch(
            Circle(
                (e, n), radius, color="tab:red", alpha=0.35, label="obstacle" if k == 0 else None
            )
        )
    if avoidance is not None:
        _draw_obstacles(ax, avoidance)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.grid(True, alpha=0.4)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)  # off the map
    fig.suptitle(f"{title}: track (north up)" if title else "track (north up)")
    return fig


def _plot_track(
    path: Path,
    title: str,
    tracks: list[tuple[NDArray[np.float64], NDArray[np.float64], str, str]],
    waypoints_ne: NDArray[np.float64] | None,
    obstacles: Sequence[tuple[float, float, float]],
    avoidance: TrackObstacles | None = None,
) -> Path:
    fig = track_figure(title, tracks, waypoints_ne, obstacles, avoidance)
    fig.savefig(path, format="png")
    return path


def _plot_course_surge(
    path: Path,
    title: str,
    tlog: TlogSeries | None,
    metrics: RunMetrics | None,
    truth: TruthLog | None,
) -> Path | None:
    course, surge = [], []
    if tlog is not None:
        for name, label, style in (("chi", "chi (estimated)", "-"), ("chi_d", "chi_d", "--")):
            if name in tlog.named:
                t, v = tlog.named[name]
                course.append((t, _deg_wrapped(v), label, style))
        if tlog.nav_t.size:
            course.append((tlog.nav_t, _deg_wrapped(tlog.nav_bearing), "nav_bearing", ":"))
        for name, label, style in (("u", "u (estimated)", "-"), ("u_d", "u_d", "--")):
            if name in tlog.named:
                t, v = tlog.named[name]
                surge.append((t, v, label, style))
    if truth is not None:
        course.append((truth.t, _deg_wrapped(truth.course_over_ground()), "chi (true)", "-"))
        surge.append((truth.t, truth.u, "u (true)", "-"))
    if metrics is not None:
        s = metrics.series
        course.append((s.t, _deg_wrapped(s.chi_los), "chi_LOS (from truth)", "-."))
    if not course and not surge:
        return None
    fig, (ax_c, ax_u) = _new_figure(2)
    for t, v, label, style in course:
        ax_c.plot(t, v, style, lw=1.1, label=label)
    for t, v, label, style in surge:
        ax_u.plot(t, v, style, lw=1.1, label=label)
    ax_c.set_ylabel("course [deg]")
    ax_c.set_ylim(-185.0, 185.0)
    ax_u.set_ylabel("surge [m/s]")
    ax_u.set_xlabel("time [s]")
    for ax in (ax_c, ax_u):
        ax.grid(True, alpha=0.4)
        if ax.lines:
            ax.legend(loc="upper right", fontsize=8)
    return _save(fig, path, title, "course and surge")


def _plot_propellers(
    path: Path, title: str, tlog: TlogSeries | None, truth: TruthLog | None
) -> Path | None:
    has_cmd = tlog is not None and tlog.servo_t.size > 0
    if not has_cmd and truth is None:
        return None
    fig, axes = _new_figure(2 if has_cmd and truth is not None else 1)
    k = 0
    if has_cmd:
        ax = axes[k]
        ax.plot(tlog.servo_t, tlog.servo_left, lw=1.1, label="left (servo1)")
        ax.plot(tlog.servo_t, tlog.servo_right, lw=1.1, label="right (servo2)")
        ax.set_ylim(-1.05, 1.05)
        ax.set_ylabel("command [-1, 1]")
        k += 1
    if truth is not None:
        ax = axes[k]
        ax.plot(truth.t, truth.n1, lw=1.1, label="n1 left (true)")
        ax.plot(truth.t, truth.n2, lw=1.1, label="n2 right (true)")
        ax.set_ylabel("shaft speed [rad/s]")
    axes[-1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.4)
        ax.legend(loc="upper right", fontsize=8)
    return _save(fig, path, title, "propellers")


def _plot_cross_track(
    path: Path, title: str, tlog: TlogSeries | None, metrics: RunMetrics | None
) -> Path | None:
    lines = []
    if tlog is not None and tlog.nav_t.size:
        lines.append((tlog.nav_t, tlog.xtrack_error, "xtrack_error (autopilot)", "-"))
    if metrics is not None:
        lines.append((metrics.series.t, metrics.series.e, "e (true, 3.31c)", "-"))
    if not lines:
        return None
    fig, (ax,) = _new_figure()
    for t, v, label, style in lines:
        ax.plot(t, v, style, lw=1.1, label=label)
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("cross-track error [m] (> 0 starboard)")
    ax.grid(True, alpha=0.4)
    ax.legend(loc="upper right", fontsize=8)
    return _save(fig, path, title, "cross-track error")


def _check_obstacles(obstacles) -> list[tuple[float, float, float]]:
    out = []
    for k, ob in enumerate(obstacles):
        if len(ob) != 3:
            raise PlotInputError(
                f"obstacles[{k}]: expected (north_m, east_m, radius_m), got {tuple(ob)!r}"
            )
        n, e, radius = (float(v) for v in ob)
        if not (math.isfinite(n) and math.isfinite(e) and math.isfinite(radius) and radius > 0):
            raise PlotInputError(
                f"obstacles[{k}]: expected finite position and radius > 0 m, got {tuple(ob)!r}"
            )
        out.append((n, e, radius))
    return out


def _out_dir(out_dir: str | os.PathLike[str]) -> Path:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return out


def plot_run(
    out_dir: str | os.PathLike[str],
    *,
    truth: TruthLog | None = None,
    tlog_path: str | os.PathLike[str] | None = None,
    waypoints_ne: ArrayLike | None = None,
    obstacles: Sequence[tuple[float, float, float]] = (),
    title: str = "",
    metrics: RunMetrics | None = None,
    origin_rad: tuple[float, float] | None = None,
    obstacle_rows: ArrayLike | None = None,
    mode_change_factor: float = 4.0,
) -> list[Path]:
    """Write the run's PNG figures.

    Parameters
    ----------
    out_dir : str or pathlib.Path
        Folder for the figures; created if missing. Existing files of the same name are
        overwritten.
    truth : TruthLog, optional
        The plant's true state: true track, course, surge and shaft speeds.
    tlog_path : str or pathlib.Path, optional
        The run's tlog: estimated track (LOCAL_POSITION_NED), chi/chi_d/u/u_d
        (NAMED_VALUE_FLOAT), nav_bearing and xtrack_error (NAV_CONTROLLER_OUTPUT), propeller
        commands (SERVO_OUTPUT_RAW).
    waypoints_ne : array_like, shape (K, 2), optional
        Mission waypoints (north, east) [m] about the truth/EKF origin. With ``truth`` and
        K >= 2 the true cross-track error and LOS course are computed (unless ``metrics``
        is given) and plotted.
    obstacles : sequence of (north_m, east_m, radius_m)
        Circular obstacles [m] drawn on the track.
    title : str
        Prefix of every figure title.
    metrics : RunMetrics, optional
        Metrics already computed for ``truth`` (saves recomputing them).
    origin_rad : (lat, lon) [rad], optional
        The truth's origin (the scenario's). Given, the estimated track is the tlog's
        GLOBAL_POSITION_INT converted about it, so that it lies in the truth's frame; else it
        is LOCAL_POSITION_NED, about the autopilot's own origin (its first fix).
    obstacle_rows : array_like, shape (M, 5), optional
        Where the obstacles really were (the plant's obstacle log, :mod:`plant.obstacles`),
        drawn instead of ``obstacles``, with their safety circles; the tlog's obstacle
        estimates (DEBUG_FLOAT_ARRAY "OBST") and replanned routes ("ROUTE") are drawn with
        them, moved from home into the truth's frame when ``origin_rad`` and the tlog's
        HOME_POSITION are known.
    mode_change_factor : float
        Safety circle radius R_m / R_o [-] (the thesis' 4), >= 0.

    Returns
    -------
    list of pathlib.Path
        The files written, among ``track.png``, ``course_surge.png``, ``propellers.png``,
        ``cross_track.png``; a figure without any data source is not written (no course
        figure without tlog or truth, no cross-track figure without the tlog's
        NAV_CONTROLLER_OUTPUT or truth plus waypoints).

    Raises
    ------
    PlotInputError
        If neither ``truth`` nor ``tlog_path`` is given, or an obstacle is malformed.
    FileNotFoundError, gcs.tlog.TlogError
        If the tlog is missing or corrupt.
    gcs.metrics.MetricsInputError
        If the waypoints are malformed.
    """
    if truth is None and tlog_path is None:
        raise PlotInputError("plot_run: expected truth or tlog_path (or both), got neither")
    obs = _check_obstacles(obstacles)
    out = _out_dir(out_dir)
    tlog = read_tlog_series(tlog_path) if tlog_path is not None else None
    wp = None if waypoints_ne is None else np.asarray(waypoints_ne, dtype=float).reshape(-1, 2)
    if metrics is None and truth is not None and wp is not None and wp.shape[0] >= 2:
        metrics = compute_metrics(truth, wp)

    tracks = []
    if truth is not None:
        tracks.append((truth.x, truth.y, "true track", "-"))
    if tlog is not None and origin_rad is not None and tlog.global_lat.size:
        zeros = np.zeros_like(tlog.global_lat)
        north, east, _ = geodetic_to_ned(
            tlog.global_lat, tlog.global_lon, zeros, origin_rad[0], origin_rad[1], 0.0
        )
        tracks.append(
            (np.asarray(north), np.asarray(east), "estimated (GLOBAL_POSITION_INT)", "--")
        )
    elif tlog is not None and tlog.local_t.size:
        tracks.append((tlog.local_x, tlog.local_y, "estimated (LOCAL_POSITION_NED)", "--"))
    avoidance = None
    reported = tlog is not None and (tlog.routes or tlog.estimated_obstacles)
    if obstacle_rows is not None or reported:
        avoidance = _avoidance(tlog, obstacle_rows, origin_rad, mode_change_factor)
    track = _plot_track(out / "track.png", title, tracks, wp, obs, avoidance)
    return [track, *_plot_time_series(out, title, tlog, metrics, truth)]


def _plot_time_series(
    out: Path,
    title: str,
    tlog: TlogSeries | None,
    metrics: RunMetrics | None,
    truth: TruthLog | None,
) -> list[Path]:
    """The course/surge, propeller and cross-track figures into ``out``, each that has data
    (from the true state where there is one, else from the tlog); their paths."""
    figures = (
        _plot_course_surge(out / "course_surge.png", title, tlog, metrics, truth),
        _plot_propellers(out / "propellers.png", title, tlog, truth),
        _plot_cross_track(out / "cross_track.png", title, tlog, metrics),
    )
    return [p for p in figures if p is not None]


def _avoidance(
    tlog: TlogSeries | None,
    obstacle_rows: ArrayLike | None,
    origin_rad: tuple[float, float] | None,
    mode_change_factor: float,
) -> TrackObstacles:
    """The obstacles, estimates and routes of :func:`plot_run`, in the truth's frame."""
    if not (math.isfinite(mode_change_factor) and mode_change_factor >= 0.0):
        raise PlotInputError(
            f"mode_change_factor: expected a finite R_m / R_o >= 0, got {mode_change_factor!r}"
        )
    rows = np.zeros((0, 5)) if obstacle_rows is None else np.asarray(obstacle_rows, float)
    if rows.size and (rows.ndim != 2 or rows.shape[1] != 5):
        raise PlotInputError(
            f"obstacle_rows: expected shape (M, 5) (t, index, north, east, radius), got "
            f"{rows.shape}"
        )
    if tlog is None:
        return TrackObstacles(rows.reshape(-1, 5), mode_change_factor=mode_change_factor)
    shift = np.zeros(2)
    if origin_rad is not None and tlog.home_lat is not None:
        n, e, _ = geodetic_to_ned(tlog.home_lat, tlog.home_lon, 0.0, *origin_rad, 0.0)
        shift = np.array([float(n), float(e)])
    estimated = [
        (v[0] + shift[0], v[1] + shift[1], v[2])
        for _, v in sorted(tlog.estimated_obstacles.items())
        if len(v) >= 3 and v[2] > 0.0
    ]
    routes = [r + shift for r in tlog.routes]
    return TrackObstacles(rows.reshape(-1, 5), estimated, routes, mode_change_factor)


def plot_tlog(
    tlog_path: str | os.PathLike[str], out_dir: str | os.PathLike[str], *, title: str = ""
) -> list[Path]:
    """Write the run's PNG figures from a tlog alone (``otter-gcs plot TLOG``).

    The track is GLOBAL_POSITION_INT converted to local north/east metres about the first
    reported position (flat Earth, :func:`plant.geodesy.geodetic_to_ned`); the waypoints and
    fence exclusion circles are the MISSION_ITEM_INT messages of a mission or fence upload or
    download in the log, converted the same way; the autopilot's obstacle estimates and
    replanned routes (DEBUG_FLOAT_ARRAY "OBST", "ROUTE") are moved from its HOME_POSITION.

    Parameters
    ----------
    tlog_path : str or pathlib.Path
        The ``.tlog`` file.
    out_dir : str or pathlib.Path
        Folder for the figures; created if missing.
    title : str
        Prefix of every figure title; default the tlog's file name.

    Returns
    -------
    list of pathlib.Path
        The files written (see :func:`plot_run`).

    Raises
    ------
    PlotInputError
        If the tlog holds no GLOBAL_POSITION_INT from the autopilot (nothing to draw a
        track from).
    FileNotFoundError, gcs.tlog.TlogError
        If the tlog is missing or corrupt.
    """
    tlog = read_tlog_series(tlog_path)
    if tlog.global_lat.size == 0:
        raise PlotInputError(
            f"tlog {tlog_path}: expected GLOBAL_POSITION_INT messages from the autopilot "
            f"(sysid 1) to draw the track, got none"
        )
    lat0, lon0 = float(tlog.global_lat[0]), float(tlog.global_lon[0])

    def to_ne(lat, lon) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        lat, lon = np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)
        north, east, _ = geodetic_to_ned(lat, lon, np.zeros_like(lat), lat0, lon0, 0.0)
        return np.asarray(north, dtype=float), np.asarray(east, dtype=float)

    north, east = to_ne(tlog.global_lat, tlog.global_lon)
    wp_n, wp_e = to_ne(tlog.mission_lat, tlog.mission_lon)
    obstacles = []
    for lat, lon, radius in tlog.fence_circles:
        n, e = to_ne([lat], [lon])
        obstacles.append((float(n[0]), float(e[0]), radius))
    title = title or Path(tlog_path).name
    out = _out_dir(out_dir)
    wp = np.column_stack([wp_n, wp_e])
    avoidance = None
    if tlog.routes or tlog.estimated_obstacles:
        # the autopilot's estimates and routes, from home into this plot's frame; no true
        # obstacles (a tlog does not know them), so no safety circles either
        avoidance = _avoidance(tlog, None, (lat0, lon0), 0.0)
    track = _plot_track(
        out / "track.png",
        title,
        [(north, east, "track (GLOBAL_POSITION_INT)", "-")],
        wp,
        _check_obstacles(obstacles),
        avoidance,
    )
    return [track, *_plot_time_series(out, title, tlog, None, None)]
