"""Run metrics from the plant's true state: the figures of a run's ``summary.json``.

The thesis (Torvund 2020, see README.md) section 4.5 and 5.3, and the "Controller simulations"
listing: per run the median of |cross-track error|, the median of |course error| and the energy
(4.7) ``int_0^t_end (tau_1^2 + tau_6^2) dt``. Everything here is computed from the plant's truth
log and the mission alone, never from what the autopilot reports, so a wrong estimator or a
wrong guidance implementation shows up in the figures instead of hiding in them.

Definitions (see :data:`SUMMARY_FIELD_DOCS` for the per-field text written with a summary):

- Active leg: legs run between consecutive waypoints ``waypoints_ne[k] -> waypoints_ne[k+1]``.
  The leg index is advanced as the autopilot's LOS does (thesis 3.3 and the ``lookahead_LOS``
  listing): at a sample the boat switches to the next leg when its true position is inside
  the acceptance radius of the leg's end waypoint, or when its along-track distance has
  passed the leg's end (the boat overshot the circle). Switching is checked before the
  errors of that sample are computed, and may skip several legs in one sample. The last leg
  is never left; it counts as completed once either condition holds for it.
- Cross-track error e (3.31c): ``e = -(x - x_k) sin(alpha_k) + (y - y_k) cos(alpha_k)`` with
  the true position (x north, y east) and the active leg's angle alpha_k (3.31b);
  e > 0 when the boat is to starboard (right) of the path direction.
- Course error against the LOS course: ``chi_err = wrap(chi - chi_LOS)`` with chi the TRUE
  course over ground, ``atan2(y_dot, x_dot)`` of the true NED velocity ``R(Theta) nu``
  (R(psi) [u v] at zero roll and pitch; nu is the ground-referenced body velocity of the
  truth log), and chi_LOS the LOS course (3.31a) ``alpha_k + atan(-e / Delta)`` from the true
  position: it follows from the truth and the mission alone, so every controller is judged
  against the same reference. Samples with speed over ground below 0.05 m/s are excluded: a
  stopped boat has no course.
- Course error as the thesis defines it (Table B.1 and its listing, ``chi_otter - chi_d``):
  ``chi_tilde = wrap(chi - chi_d)``, chi_d the OUTPUT OF THE AUTOPILOT'S COURSE REFERENCE MODEL
  (3.76), which the ground station sees as NAMED_VALUE_FLOAT "chi_d" (5 Hz), against the true
  course of the same time (:func:`reference_course_error`).
- Obstacles (thesis 3.4, 4.7.2): the clearance is the distance of the TRUE position to the
  nearest obstacle edge, ``min_k |p(t) - c_k(t)| - R_o,k`` with the obstacles where they
  really were (moving ones too, :mod:`plant.obstacles`), negative inside; a collision is an
  entry into a circle of radius R_o (:func:`obstacle_figures`).
- Energy (4.7): tau_1 = T1 + T2, tau_6 = -l1 T1 - l2 T2 (3.26) with the thrust of each
  propeller T_i = k_i n_i |n_i| (3.24), k_i = k_pos for n_i > 0 else k_neg (3.27b), from the
  TRUE shaft speeds n1, n2 of the truth log (what the propellers delivered, after saturation
  and shaft dynamics, rather than what the controller asked for). Integrated with forward
  Euler (4.6) as the thesis' listing does: ``sum tau(t_k)^2 (t_{k+1} - t_k)``. Dimensionless
  as in the thesis (N^2 s with the coefficients used here).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from plant.obstacles import centres_at
from plant.truth_log import TRUTH_COLUMNS

MIN_COURSE_SPEED_MPS = 0.05
"""Speed over ground below which the course is undefined and course errors are excluded [m/s]."""

L1_M = -0.395
"""Lever arm of the left propeller, l1 = -Y_pont (3.27a) [m]."""
L2_M = 0.395
"""Lever arm of the right propeller, l2 = Y_pont (3.27a) [m]."""
K_POS = 0.02216 / 2
"""Thrust coefficient of one propeller, positive rotation (3.27b) [N s^2] (per n^2)."""
K_NEG = 0.01289 / 2
"""Thrust coefficient of one propeller, negative rotation (3.27b) [N s^2] (per n^2)."""

_TWO_PI = 2.0 * math.pi

SUMMARY_FIELD_DOCS: dict[str, str] = {
    "duration_s": "time from the first to the last truth sample used [s]",
    "cross_track_median_m": (
        "median over the path-following truth samples (from the start until the docking "
        "manoeuvre takes over, 'Dock: approaching'; the docking has its own figures) of |e| "
        "[m], e the signed distance (3.31c) of the TRUE position to the active leg of the "
        "mission (leg switching as the autopilot's LOS: inside the acceptance radius of the "
        "leg end, or past it along-track), e > 0 to starboard"
    ),
    "cross_track_max_m": (
        "maximum over the path-following truth samples of |e| [m], e as cross_track_median_m"
    ),
    "los_course_error_median_deg": (
        "median of |wrap(chi - chi_LOS)| [deg] over the path-following samples (as "
        "cross_track_median_m) with speed over ground >= 0.05 m/s; "
        "chi = TRUE course over ground atan2 of the true NED velocity, chi_LOS = alpha_k + "
        "atan(-e/Delta) (3.31a) from the TRUE position (not the autopilot's reference-model "
        "chi_d: see course_error_median_deg); null when no sample moved"
    ),
    "course_samples": "number of samples with speed over ground >= 0.05 m/s used for the course",
    "path_length_m": "horizontal distance travelled by the true position [m]",
    "final_distance_m": "horizontal distance of the last true position to the last waypoint [m]",
    "legs_completed": (
        "number of legs whose end was reached (inside the acceptance radius or passed "
        "along-track), of legs_total"
    ),
    "legs_total": "number of legs in the mission (waypoints - 1)",
    "energy_tau2": (
        "energy (4.7) int (tau_1^2 + tau_6^2) dt from the TRUE shaft speeds n1, n2 of the truth "
        "log, thrust k n|n| (k_pos = 0.01108, k_neg = 0.006445), tau_1 = T1 + T2, "
        "tau_6 = -l1 T1 - l2 T2, l1 = -0.395 m, l2 = 0.395 m; forward Euler (4.6); "
        "dimensionless as in the thesis"
    ),
    "energy_tau1_sq": "the tau_1^2 part of energy_tau2 (thesis listing tau_1_int)",
    "energy_tau6_sq": "the tau_6^2 part of energy_tau2 (thesis listing tau_6_int)",
}
"""Definition of every scalar in :meth:`RunMetrics.summary`, for the summary's field docs."""


class TruthLogError(ValueError):
    """A truth log that is missing, malformed or inconsistent."""


class MetricsInputError(ValueError):
    """Waypoints or options for :func:`compute_metrics` that are out of range."""


def wrap_pi(angle: ArrayLike) -> NDArray[np.float64]:
    """Wrap angles to (-pi, pi].

    Parameters
    ----------
    angle : float or array_like
        Angle [rad], any value.

    Returns
    -------
    ndarray
        The same angle [rad] in (-pi, pi]; +pi stays +pi, -pi becomes +pi.
    """
    return math.pi - np.mod(math.pi - np.asarray(angle, dtype=float), _TWO_PI)


@dataclass(frozen=True, eq=False)
class TruthLog:
    """The plant's true state, one array per truth CSV column, one entry per step.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Simulated time [s], strictly increasing.
    u, v, w : ndarray, shape (N,)
        Body-frame (FRD) velocity over ground, surge/sway/heave [m/s].
    p, q, r : ndarray, shape (N,)
        Body angular rates [rad/s].
    x, y, z : ndarray, shape (N,)
        Position north, east, down of the scenario origin [m], NED.
    phi, theta, psi : ndarray, shape (N,)
        Roll, pitch, yaw [rad], zyx Euler angles.
    n1, n2 : ndarray, shape (N,)
        True shaft speeds of the left and right propeller [rad/s], positive forward.
    V_c, beta_c : ndarray, shape (N,)
        Current speed [m/s] and direction [rad].
    source : str
        Where the log came from (a file name), for error messages.
    """

    t: NDArray[np.float64]
    u: NDArray[np.float64]
    v: NDArray[np.float64]
    w: NDArray[np.float64]
    p: NDArray[np.float64]
    q: NDArray[np.float64]
    r: NDArray[np.float64]
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    z: NDArray[np.float64]
    phi: NDArray[np.float64]
    theta: NDArray[np.float64]
    psi: NDArray[np.float64]
    n1: NDArray[np.float64]
    n2: NDArray[np.float64]
    V_c: NDArray[np.float64]
    beta_c: NDArray[np.float64]
    source: str = "<memory>"

    def __post_init__(self) -> None:
        n = None
        for name in TRUTH_COLUMNS:
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.ndim != 1:
                raise TruthLogError(
                    f"truth {self.source}: column {name}: expected a 1-D array, got shape "
                    f"{arr.shape}"
                )
            if n is None:
                n = arr.size
            elif arr.size != n:
                raise TruthLogError(
                    f"truth {self.source}: column {name}: expected {n} rows like column t, "
                    f"got {arr.size}"
                )
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise TruthLogError(
                    f"truth {self.source}: column {name}: expected finite values, got "
                    f"{arr[bad[0]]} in row {bad[0]}"
                )
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if n is None or n < 2:
            raise TruthLogError(f"truth {self.source}: expected at least 2 rows, got {n}")
        dt = np.diff(self.t)
        if np.any(dt <= 0.0):
            k = int(np.flatnonzero(dt <= 0.0)[0])
            raise TruthLogError(
                f"truth {self.source}: column t: expected strictly increasing times, got "
                f"t[{k}] = {self.t[k]} then t[{k + 1}] = {self.t[k + 1]}"
            )

    @classmethod
    def from_rows(cls, rows: NDArray[np.float64], source: str = "<memory>") -> TruthLog:
        """The log of truth rows, shape (N, 17) in ``TRUTH_COLUMNS`` order (the plant's
        ``truth_row()`` stacked, or the CSV read back)."""
        return cls(**{name: rows[:, i] for i, name in enumerate(TRUTH_COLUMNS)}, source=source)

    def rows(self) -> NDArray[np.float64]:
        """The log as truth rows, shape (N, 17) in ``TRUTH_COLUMNS`` order (exact floats)."""
        return np.column_stack([getattr(self, name) for name in TRUTH_COLUMNS])

    def __len__(self) -> int:
        return int(self.t.size)

    def speed_over_ground(self) -> NDArray[np.float64]:
        """Horizontal speed over ground [m/s], >= 0, from the true NED velocity."""
        x_dot, y_dot = self.ned_velocity()
        return np.hypot(x_dot, y_dot)

    def course_over_ground(self) -> NDArray[np.float64]:
        """True course over ground chi [rad] in (-pi, pi], NED, atan2(y_dot, x_dot)."""
        x_dot, y_dot = self.ned_velocity()
        return np.arctan2(y_dot, x_dot)

    def ned_velocity(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Horizontal NED velocity (x_dot north, y_dot east) [m/s] = first rows of R(Theta) nu.

        Fossen's zyx rotation (thesis 3.1); at zero roll and pitch this is R(psi) [u v].
        """
        cphi, sphi = np.cos(self.phi), np.sin(self.phi)
        cth, sth = np.cos(self.theta), np.sin(self.theta)
        cpsi, spsi = np.cos(self.psi), np.sin(self.psi)
        x_dot = (
            cpsi * cth * self.u
            + (-spsi * cphi + cpsi * sth * sphi) * self.v
            + (spsi * sphi + cpsi * cphi * sth) * self.w
        )
        y_dot = (
            spsi * cth * self.u
            + (cpsi * cphi + sphi * sth * spsi) * self.v
            + (-cpsi * sphi + sth * spsi * cphi) * self.w
        )
        return x_dot, y_dot


def load_truth(path: str | os.PathLike[str]) -> TruthLog:
    """Read the plant's truth CSV.

    Parameters
    ----------
    path : str or pathlib.Path
        CSV with a header line naming at least the columns of :data:`TRUTH_COLUMNS` (any
        order; further columns are ignored), then one row per simulation step.

    Returns
    -------
    TruthLog

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    TruthLogError
        If the header misses a column (the message names the file and the column), names
        a column twice, a row has the wrong number of fields or a non-number, or the data
        fail the :class:`TruthLog` checks.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"truth log {path}: no such file")
    with path.open() as f:
        header_line = f.readline()
    header = [name.strip() for name in header_line.strip().split(",")]
    duplicates = sorted({name for name in header if header.count(name) > 1})
    if duplicates:
        raise TruthLogError(f"truth {path}: header names column {duplicates[0]!r} twice")
    missing = [name for name in TRUTH_COLUMNS if name not in header]
    if missing:
        raise TruthLogError(
            f"truth {path}: header is missing column {missing[0]!r} (all missing: "
            f"{', '.join(missing)}); expected {','.join(TRUTH_COLUMNS)}, got "
            f"{header_line.strip()!r}"
        )
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, dtype=float)
    except ValueError as exc:
        raise TruthLogError(f"truth {path}: cannot parse the rows: {exc}") from exc
    if data.shape[0] > 0 and data.shape[1] != len(header):
        raise TruthLogError(
            f"truth {path}: expected {len(header)} fields per row like the header, got "
            f"{data.shape[1]}"
        )
    columns = {name: data[:, header.index(name)] for name in TRUTH_COLUMNS}
    return TruthLog(**columns, source=str(path))


@dataclass(frozen=True, eq=False)
class MetricSeries:
    """Per-sample errors of a run, for plots.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Simulated time [s] of each truth sample used.
    e : ndarray, shape (N,)
        Cross-track error (3.31c) [m], positive to starboard of the active leg.
    chi : ndarray, shape (N,)
        True course over ground [rad] in (-pi, pi].
    chi_los : ndarray, shape (N,)
        LOS course reference (3.31a) from the true position [rad] in (-pi, pi].
    chi_err : ndarray, shape (N,)
        wrap(chi - chi_los) [rad] in (-pi, pi]; NaN where ``course_valid`` is False.
    course_valid : ndarray of bool, shape (N,)
        True where speed over ground >= :data:`MIN_COURSE_SPEED_MPS`.
    leg : ndarray of int, shape (N,)
        Active leg index, 0 for waypoints_ne[0] -> waypoints_ne[1].
    """

    t: NDArray[np.float64]
    e: NDArray[np.float64]
    chi: NDArray[np.float64]
    chi_los: NDArray[np.float64]
    chi_err: NDArray[np.float64]
    course_valid: NDArray[np.bool_]
    leg: NDArray[np.int64]


@dataclass(frozen=True)
class RunMetrics:
    """The figures of one run, from the true state (definitions in :data:`SUMMARY_FIELD_DOCS`).

    Attributes
    ----------
    duration_s : float
        Time covered [s], >= 0.
    cross_track_median_m, cross_track_max_m : float
        Median and maximum of |e| [m], >= 0.
    los_course_error_median_deg : float or None
        Median of |chi - chi_LOS| [deg] in [0, 180]; None when the boat never reached
        0.05 m/s (no course to judge).
    course_samples : int
        Samples used for the course error.
    path_length_m : float
        Horizontal distance travelled [m].
    final_distance_m : float
        Horizontal distance from the last position to the last waypoint [m].
    legs_completed, legs_total : int
        Legs whose end was reached, and the mission's number of legs.
    energy_tau2 : float
        Energy (4.7) from the true shaft speeds, = energy_tau1_sq + energy_tau6_sq.
    energy_tau1_sq, energy_tau6_sq : float
        Its surge and yaw parts.
    series : MetricSeries
        Per-sample arrays for plots (not in the summary, not compared).
    """

    duration_s: float
    cross_track_median_m: float
    cross_track_max_m: float
    los_course_error_median_deg: float | None
    course_samples: int
    path_length_m: float
    final_distance_m: float
    legs_completed: int
    legs_total: int
    energy_tau2: float
    energy_tau1_sq: float
    energy_tau6_sq: float
    series: MetricSeries = field(repr=False, compare=False)

    def summary(self) -> dict[str, float | int | None]:
        """The scalar figures, keyed as :data:`SUMMARY_FIELD_DOCS`, ready for JSON."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "series"}


def propeller_thrust(n: ArrayLike) -> NDArray[np.float64]:
    """Thrust of one propeller T = k n|n| (3.24, 3.27b).

    Parameters
    ----------
    n : float or array_like
        Shaft speed [rad/s], positive forward.

    Returns
    -------
    ndarray
        Thrust [N], positive forward; k_pos for n > 0, k_neg otherwise.
    """
    n = np.asarray(n, dtype=float)
    return np.where(n > 0.0, K_POS, K_NEG) * n * np.abs(n)


def _check_waypoints(waypoints_ne: ArrayLike) -> NDArray[np.float64]:
    wp = np.asarray(waypoints_ne, dtype=float)
    if wp.ndim != 2 or wp.shape[1] != 2:
        raise MetricsInputError(
            f"waypoints_ne: expected shape (K, 2) of (north, east) [m], got shape {wp.shape}"
        )
    if wp.shape[0] < 2:
        raise MetricsInputError(
            f"waypoints_ne: expected at least 2 waypoints (one leg), got {wp.shape[0]}"
        )
    if not np.all(np.isfinite(wp)):
        raise MetricsInputError("waypoints_ne: expected finite coordinates, got NaN or inf")
    leg_len = np.hypot(*np.diff(wp, axis=0).T)
    if np.any(leg_len == 0.0):
        k = int(np.flatnonzero(leg_len == 0.0)[0])
        raise MetricsInputError(
            f"waypoints_ne: expected distinct consecutive waypoints, got waypoint {k} equal "
            f"to waypoint {k + 1} at {wp[k].tolist()} (a zero-length leg has no direction)"
        )
    return wp


def _active_legs(
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    wp: NDArray[np.float64],
    acceptance_radius_m: float,
) -> tuple[NDArray[np.int64], int]:
    """Leg index per sample and the number of legs completed (LOS switching, thesis 3.3).

    Leg k ends at the first sample inside the acceptance radius of waypoint k+1 or past its
    normal plane; that sample is then tested against leg k+1. Vectorized leg by leg: a Python
    loop over the samples would be slow, and numba would make the ground station load its
    compiler.
    """
    n_legs = wp.shape[0] - 1
    d = np.diff(wp, axis=0)
    leg_len = np.hypot(d[:, 0], d[:, 1])
    ux, uy = d[:, 0] / leg_len, d[:, 1] / leg_len
    r2 = acceptance_radius_m**2
    leg = np.empty(x.size, dtype=np.int64)
    k = 0
    start = 0
    last_done = False
    while True:
        xs, ys = x[start:], y[start:]
        dx_end, dy_end = xs - wp[k + 1, 0], ys - wp[k + 1, 1]
        along = (xs - wp[k, 0]) * ux[k] + (ys - wp[k, 1]) * uy[k]
        hits = np.flatnonzero((dx_end * dx_end + dy_end * dy_end <= r2) | (along >= leg_len[k]))
        if hits.size == 0:
            leg[start:] = k
            break
        i = start + int(hits[0])
        leg[start:i] = k
        if k == n_legs - 1:
            last_done = True
            leg[i:] = k
            break
        k += 1
        start = i
    legs_completed = int(leg[-1]) + (1 if last_done else 0)
    return leg, legs_completed


def _leg_cross_track(
    x: NDArray[np.float64], y: NDArray[np.float64], wp: NDArray[np.float64], leg: NDArray[np.int64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Cross-track error e (3.31c) [m] and leg angle alpha_k (3.31b) [rad] per sample."""
    p0 = wp[leg]
    d = wp[leg + 1] - p0
    alpha_k = np.arctan2(d[:, 1], d[:, 0])  # (3.31b)
    e = -(x - p0[:, 0]) * np.sin(alpha_k) + (y - p0[:, 1]) * np.cos(alpha_k)  # (3.31c)
    return e, alpha_k


def active_route_cross_track(
    truth: TruthLog,
    waypoints_ne: ArrayLike,
    routes: Sequence[tuple[float, ArrayLike]],
    *,
    t_end_s: float | None = None,
    acceptance_radius_m: float = 4.0,
) -> NDArray[np.float64]:
    """Cross-track error e (3.31c) [m] per truth sample against the route being flown, as the
    thesis' listing measures it against its replanned waypoints: the mission path until the
    first replan, then each replanned route followed by the mission's targets after the leg
    its last point (the rejoin point) lies on, from the replan's time on.

    Parameters
    ----------
    truth : TruthLog
    waypoints_ne : array_like, shape (K, 2)
        The mission path (north, east) [m] in the truth's frame (as :func:`compute_metrics`).
    routes : sequence of (t_s, points)
        Each replan's time [s] and its points (P, 2) [m] in the truth's frame, from the boat
        to the rejoin point, in time order.
    t_end_s : float, optional
        Use only samples with t <= t_end_s [s]; default the whole log.
    acceptance_radius_m : float
        LOS acceptance radius [m], > 0.

    Returns
    -------
    ndarray
        e [m] of the samples up to ``t_end_s``.
    """
    wp = _check_waypoints(waypoints_ne)
    n = len(truth) if t_end_s is None else int(np.searchsorted(truth.t, t_end_s, side="right"))
    t, x, y = truth.t[:n], truth.x[:n], truth.y[:n]
    paths = [(-math.inf, wp)]
    for t_k, points in routes:
        paths.append((t_k, _route_path(np.asarray(points, dtype=float), wp)))
    out = []
    for k, (t_k, path) in enumerate(paths):
        t_next = paths[k + 1][0] if k + 1 < len(paths) else math.inf
        sl = slice(int(np.searchsorted(t, t_k)), int(np.searchsorted(t, t_next)))
        if sl.stop <= sl.start or len(path) < 2:
            continue
        leg, _ = _active_legs(x[sl], y[sl], path, acceptance_radius_m)
        out.append(_leg_cross_track(x[sl], y[sl], path, leg)[0])
    return np.concatenate(out) if out else np.zeros(0)


#: A mission target this close to a route's rejoin point [m] is that point (float32 on the
#: wire, the autopilot's origin a GNSS fix).
_REJOIN_TOLERANCE_M = 0.5


def _route_path(points: NDArray[np.float64], wp: NDArray[np.float64]) -> NDArray[np.float64]:
    """A replanned route continued by the mission's targets after the leg of ``wp`` nearest
    to its last point; consecutive points closer than 1 mm merged."""
    rejoin = points[-1]
    a, b = wp[:-1], wp[1:]
    d = b - a
    along = np.clip(np.sum((rejoin - a) * d, axis=1) / np.sum(d * d, axis=1), 0.0, 1.0)
    foot = a + along[:, None] * d
    leg = int(np.argmin(np.hypot(*(foot - rejoin).T)))
    rest = wp[leg + 1 :]
    if len(rest) and math.dist(rest[0], rejoin) <= _REJOIN_TOLERANCE_M:
        rest = rest[1:]
    path = [p for p in np.vstack((points, rest))]
    merged = [path[0]]
    for p in path[1:]:
        if math.dist(merged[-1], p) >= 1e-3:
            merged.append(p)
    return np.array(merged).reshape(-1, 2)


def compute_metrics(
    truth: TruthLog,
    waypoints_ne: ArrayLike,
    *,
    t_end_s: float | None = None,
    acceptance_radius_m: float = 4.0,
    lookahead_m: float = 4.0,
) -> RunMetrics:
    """Cross-track, course and energy figures of a run from the true state.

    Parameters
    ----------
    truth : TruthLog
        The plant's true state.
    waypoints_ne : array_like, shape (K, 2)
        Mission waypoints (north, east) [m] about the truth log's origin, K >= 2, in the
        order they are sailed; leg k runs from waypoint k to waypoint k + 1. If the
        autopilot's first leg starts at the boat's position, put that position first.
    t_end_s : float, optional
        Use only samples with t <= t_end_s [s] (e.g. the time the boat docked); must be
        >= the first sample's time. Default: the whole log.
    acceptance_radius_m : float
        Radius around a leg's end waypoint inside which the next leg becomes active [m],
        > 0; the autopilot's default is 4 m.
    lookahead_m : float
        LOS lookahead distance Delta (3.31a) [m], > 0; 4 m = two boat lengths.

    Returns
    -------
    RunMetrics

    Raises
    ------
    MetricsInputError
        If the waypoints are not (K >= 2, 2) finite and distinct, a distance is not > 0, or
        t_end_s is before the first sample.
    """
    if not (math.isfinite(acceptance_radius_m) and acceptance_radius_m > 0.0):
        raise MetricsInputError(
            f"acceptance_radius_m: expected a finite value > 0 m, got {acceptance_radius_m!r}"
        )
    if not (math.isfinite(lookahead_m) and lookahead_m > 0.0):
        raise MetricsInputError(f"lookahead_m: expected a finite value > 0 m, got {lookahead_m!r}")
    wp = _check_waypoints(waypoints_ne)

    n = len(truth)
    if t_end_s is not None:
        if not (math.isfinite(t_end_s) and t_end_s >= truth.t[0]):
            raise MetricsInputError(
                f"t_end_s: expected a finite time >= the first truth sample {truth.t[0]} s, "
                f"got {t_end_s!r}"
            )
        n = int(np.searchsorted(truth.t, t_end_s, side="right"))
    sl = slice(0, n)
    t, x, y = truth.t[sl], truth.x[sl], truth.y[sl]

    leg, legs_completed = _active_legs(x, y, wp, acceptance_radius_m)
    e, alpha_k = _leg_cross_track(x, y, wp, leg)
    chi_los = wrap_pi(alpha_k + np.arctan(-e / lookahead_m))  # (3.31a)

    x_dot, y_dot = truth.ned_velocity()
    x_dot, y_dot = x_dot[sl], y_dot[sl]
    chi = np.arctan2(y_dot, x_dot)
    course_valid = np.hypot(x_dot, y_dot) >= MIN_COURSE_SPEED_MPS
    chi_err = np.where(course_valid, wrap_pi(chi - chi_los), np.nan)

    # (4.7) with forward Euler (4.6): tau at step k held over [t_k, t_k+1).
    T1, T2 = propeller_thrust(truth.n1[sl]), propeller_thrust(truth.n2[sl])
    tau_1 = T1 + T2  # (3.26)
    tau_6 = -L1_M * T1 - L2_M * T2  # (3.26)
    dt = np.diff(t)
    energy_tau1_sq = float(np.sum(tau_1[:-1] ** 2 * dt))
    energy_tau6_sq = float(np.sum(tau_6[:-1] ** 2 * dt))

    abs_e = np.abs(e)
    course_samples = int(np.count_nonzero(course_valid))
    course_median = (
        float(np.degrees(np.median(np.abs(chi_err[course_valid])))) if course_samples else None
    )
    return RunMetrics(
        duration_s=float(t[-1] - t[0]),
        cross_track_median_m=float(np.median(abs_e)),
        cross_track_max_m=float(np.max(abs_e)),
        los_course_error_median_deg=course_median,
        course_samples=course_samples,
        path_length_m=float(np.sum(np.hypot(np.diff(x), np.diff(y)))),
        final_distance_m=float(np.hypot(x[-1] - wp[-1, 0], y[-1] - wp[-1, 1])),
        legs_completed=legs_completed,
        legs_total=int(wp.shape[0] - 1),
        energy_tau2=energy_tau1_sq + energy_tau6_sq,
        energy_tau1_sq=energy_tau1_sq,
        energy_tau6_sq=energy_tau6_sq,
        series=MetricSeries(
            t=t,
            e=e,
            chi=chi,
            chi_los=chi_los,
            chi_err=chi_err,
            course_valid=course_valid,
            leg=leg,
        ),
    )


#: The summary.json figures beyond :class:`RunMetrics`: the thesis' course error, obstacles,
#: extra length and the avoidance's telemetry.
REFERENCE_FIELD_DOCS: dict[str, str] = {
    "course_error_median_deg": (
        "the thesis' chi~ (Table B.1): median of |wrap(chi - chi_d)| [deg], chi_d the output of "
        "the autopilot's course reference model (NAMED_VALUE_FLOAT chi_d, 5 Hz), chi the TRUE "
        "course over ground at the same time, over the path-following samples (as "
        "cross_track_median_m) with speed over ground >= 0.05 m/s; "
        "null when the autopilot sent no chi_d while moving"
    ),
    "route_cross_track_median_m": (
        "median over the path-following samples (as cross_track_median_m) of |e| [m], e against "
        "the route being flown: the mission path until the first replan, then each replanned "
        "route (DEBUG_FLOAT_ARRAY ROUTE, from its time on) continued by the mission's targets "
        "after its rejoin point, as the thesis' listing measures e against its active "
        "waypoints; null without samples"
    ),
    "min_clearance_m": (
        "min over time and obstacles of |p - c_k| - R_o,k [m]: TRUE position p to the nearest "
        "obstacle edge, with the obstacles where they really were (moving ones too); negative "
        "inside an obstacle; null without obstacles"
    ),
    "collisions": "entries of the TRUE position into any obstacle's circle of radius R_o",
    "extra_length_m": (
        "path_length_m minus the length of the mission's own path (from the start through "
        "every waypoint) [m]; negative when the boat cuts corners inside the acceptance radii "
        "and ends on the last one's edge"
    ),
    "replans": "replans of the autopilot's avoidance (its NAMED_VALUE_INT REPLANS; 0 if none)",
    "replan_ms_max": (
        "longest replan [ms of wall time] (NAMED_VALUE_FLOAT RPLN_MS; 0 if none); measures the "
        "machine, left out of comparisons"
    ),
}


def reference_course_error(truth: TruthLog, chi_d_samples: ArrayLike) -> tuple[float | None, int]:
    """The thesis' course error chi~ = chi - chi_d (Table B.1 and its listing).

    Parameters
    ----------
    truth : TruthLog
        The plant's true state.
    chi_d_samples : array_like, shape (M, 2)
        (t [s], chi_d [rad]): the autopilot's course reference (its reference model's output)
        at its times; only samples after the truth's first instant and up to its last are
        used. The first instant is where a lockstep run was paused before the start: the
        autopilot repeats its telemetry of that instant at the wall clock's pace for as long
        as the pause lasts, so how many of them a ground station holds depends on the machine.

    Returns
    -------
    median_deg : float or None
        Median of |wrap(chi(t) - chi_d(t))| [deg] in [0, 180], chi the TRUE course over ground
        at the truth sample of t (the latest at or before t); None without a usable sample.
    samples : int
        Samples used (inside the truth's span, speed over ground >= 0.05 m/s).
    """
    ref = np.asarray(chi_d_samples, dtype=float).reshape(-1, 2)
    t = truth.t
    keep = (ref[:, 0] > t[0] + 1e-9) & (ref[:, 0] <= t[-1] + 1e-9)
    ref = ref[keep]
    if ref.size == 0:
        return None, 0
    k = np.clip(np.searchsorted(t, ref[:, 0] + 1e-9, side="right") - 1, 0, t.size - 1)
    x_dot, y_dot = truth.ned_velocity()
    moving = np.hypot(x_dot[k], y_dot[k]) >= MIN_COURSE_SPEED_MPS
    if not np.any(moving):
        return None, 0
    chi = np.arctan2(y_dot[k], x_dot[k])
    err = np.abs(wrap_pi(chi[moving] - ref[moving, 1]))
    return float(np.degrees(np.median(err))), int(np.count_nonzero(moving))


def obstacle_figures(truth: TruthLog, obstacle_rows: ArrayLike) -> tuple[float | None, int]:
    """Clearance and collisions of the true track among the obstacles (thesis 3.4, 4.7.2).

    Parameters
    ----------
    truth : TruthLog
        The plant's true state.
    obstacle_rows : array_like, shape (M, 5)
        Where the obstacles were: obstacle-log rows (t, index, north, east, radius), see
        :mod:`plant.obstacles`.

    Returns
    -------
    min_clearance_m : float or None
        min over samples and obstacles of |p - c_k| - R_o,k [m], negative inside; None
        without obstacles.
    collisions : int
        Entries into any circle: per obstacle, the samples inside whose previous sample was
        outside (a first sample inside counts as one), summed over the obstacles.
    """
    north, east, radius = centres_at(obstacle_rows, truth.t)
    if radius.size == 0:
        return None, 0
    gap = np.hypot(truth.x[:, None] - north, truth.y[:, None] - east) - radius  # (N, K)
    inside = gap < 0.0
    entries = inside[0].sum() + np.count_nonzero(inside[1:] & ~inside[:-1])
    return float(gap.min()), int(entries)
