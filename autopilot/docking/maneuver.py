"""The docking manoeuvre as one explicit state machine (thesis chapter 5, Q1/Q2).

The berth B is the mission's final NAV_LAND: position and heading psi_b (param4). The approach
line runs through B along psi_b; its entry A lies ``line_m`` before B. With t = (cos psi_b,
sin psi_b) the boat's position P has the along-line coordinate s = (P - B).t (negative before
the berth; ``-s`` is the distance still to go) and the cross-track error
e = -(P - B)_N sin psi_b + (P - B)_E cos psi_b (> 0 to starboard of the line).

::

                 inside line_m of B, |e| small
    APPROACH ------------------------------------> ALIGN
     (LOS to A, u_r ramps from cruise                | (heading: LOS + crab, u_r = DOCK_SPEED)
      to DOCK_SPEED inside DOCK_RADIUS)              | -s <= final_m and on the line
        ^                                            v
        |                                          FINAL  (heading: LOS + crab, u_r -> u_touch)
        |                                            | -s <= stop_m, or the quay stops the boat
        |   backed off to the entry A                v
     BACK_OFF <------- abort (off the line    HOLD_ON_BERTH  (heading psi_b, along-line hold,
     (reverse along    close in, markers lost        |        reverse thrust as needed)
      the line)        too long, stalled short       | on the berth for settle_s
                       of B, at rest beside B,       |
                       no settle)                    |
        |                                            v
        | attempts > DOCK_RETRIES                  DOCKED  (keeps holding)
        v
      FAILED  (the vehicle goes HOLD)

Guidance is the lookahead LOS of thesis (3.31) on the active segment: start -> A in APPROACH
with the cruise lookahead, the approach line after with the shorter ``lookahead_m`` (at
0.2 m/s the boat must converge within metres). The surge reference goes through the control
loop's third-order reference model (3.10), which turns the steps of u_r into smooth speed
changes. On the berth the course controller holds the heading (the measured heading replaces
the course: below walking speed course over ground is noise) and the surge loop holds the
along-line position with u_r = clip(k_s (-s), -DOCK_SPEED, DOCK_SPEED), which asks for
reverse thrust when the boat (or the current) carries it past the berth.

The cross-track loop of ALIGN and FINAL. On the line the cross-track error moves with the
boat's velocity through the water, U_w along the heading psi (its sway is small), plus the
current's cross component v_c:

    e_dot = U_w sin(psi - psi_b) + v_c  ~=  U_w cos(beta) (psi - psi_b - beta),
    beta  = -asin(v_c / U_w)   (the crab angle)

so the heading reference psi_r = psi_b + beta_hat + atan(-e / Delta) gives, with the heading
tracked and beta_hat = beta, e_dot = -(U_w cos(beta) / Delta) e: a first-order loop of time
constant T_e = Delta / (U_w cos beta), U_w cos beta being the water velocity's component along
the line. The heading follows psi_r with a lag of a few seconds, so T_e must be several times
that lag or the two loops ring. Delta = ``lookahead_m`` (2 m) at DOCK_SPEED (0.2 m/s) gives
T_e = 10 s when that component is the speed over ground along the line, s_dot. The surge loop
holds the speed over ground, though, so in a head current U_w = s_dot + |V_c| reaches 3-4 s_dot
and T_e falls to the heading lag; the error then rings by tenths of a metre along the line and
the boat reaches the quay beside the berth. Hence the lookahead and the crab filter's time
constant are both scaled by rho = U_w cos(psi - psi_b) / s_dot (:func:`gain_ratio`, in
[1, RHO_MAX]):

    Delta = rho lookahead_m,   tau_beta = rho CRAB_TAU_S,   so  T_e ~= lookahead_m / s_dot

whatever the current; in a cross current the crab angle makes U_w cos beta about s_dot and rho
stays near 1. The LOS term takes e + T_d e_dot (T_d = XTE_LEAD_S, e_dot = SOG sin(chi - psi_b)
from the course over ground), a lead that stands in for the heading loop's lag: a crab angle
that lags the current, which weakens toward the quay as the boat slows, shows in e_dot seconds
before it shows in e, and the boat would otherwise reach the quay beside the berth by the
tenths of a metre the lag lets it drift.

U_w comes from the surge force of the control chain: at a steady speed tau_1 = d_u U_w (4.8),
the PI's integral carrying the current's share. Where the hull's real damping at walking
speed is below the linear model's, rho comes out low, toward the still-water tuning.
beta_hat is the crab angle psi - chi low-pass filtered over tau_beta, learnt at way on
(CRAB_MIN_SPEED_MPS) with the track ahead along the line; chi must be the course of the
velocity over ground (the filter's course turns into the heading
at walking speed, which would hide the crab angle).

Backing off, the loop runs astern: e_dot = -U_w sin(psi - psi_b) + v_c, so psi_r = psi_b +
delta_hat + atan(e / Delta) turns the bow toward the error (the stern away from it) and
delta = asin(v_c / U_w) meets the current. delta_hat starts at -beta_hat at the abort and is
learnt as psi - chi + pi (astern along the line the track is psi_b + pi) with the same filter,
so that the boat backs off along the line to the entry, where the retry begins on it.

Limits: in a following current stronger than DOCK_SPEED the boat goes astern through the water
(U_w < 0), the heading's effect on e changes sign and is weak; the learnt crab angle still
points the track along the line. In a strong cross current the crab angle at DOCK_SPEED can
leave the camera's field of view, or grow faster than the filter learns it as the boat slows
into ALIGN; such an approach aborts, and the retry starts on the line with the crab angle
learnt (it is kept across attempts). Where the crab angle the current needs at DOCK_SPEED lies
outside the field of view the boat goes on without the markers (below).

Obstacles: the manoeuvre reads the circles of the obstacle map
(:meth:`DockingManeuver.see_obstacles`), inflated by the avoidance's margin (half width +
safety). The approach line ends short of the
nearest circle that crosses it: its entry A moves toward B (:func:`clear_line_m`), so that the
approach, the back-off and the retry stay on water known to be clear; a line blocked closer
than ``final_m`` to B cannot be flown and the manoeuvre fails with the obstacle named (the
vehicle goes HOLD). Backing off stops where the boat comes within the margin of a circle, as
ArduPilot's simple avoidance stops a Rover short of a proximity obstacle in either direction.

Markers: while the dock camera sees the board its fixes correct the navigation filter
(``autopilot.navigation.berth_fix``); between fixes the filter carries the position on
(GNSS, inertial), as ArduPilot Rover's DOCK mode keeps the target's last position relative to
its EKF origin. A loss counts only while the board should be in view (``camera_fov_rad``,
:data:`MARKER_AHEAD_M`): a crab angle that turns the bow away from it is foreseen, not a
fault. Once seen in an attempt, markers missed in view for longer than ``lost_s`` in total since
the last fix, inside the final distance or on the berth, abort. A boat without a camera (never a
fix) docks on GNSS alone.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import NamedTuple

import numpy as np
from numba import njit

from autopilot.angles import ssa_jit
from autopilot.guidance.speed_profile import surge_ramp_jit
from autopilot.kernel_math import hypot_jit, py_max, py_min

#: ALIGN, FINAL: slower than this over ground [m/s] (at most half the touch speed) for STALL_S
#: [s] means something stops the boat short of the berth (a berth charted inside the quay, an
#: obstruction).
STALL_SPEED_MPS = 0.05
STALL_S = 10.0
#: HOLD_ON_BERTH: at rest for BESIDE_S [s], square to the quay and at the line's end but beside
#: the berth by more than DOCK_POS_TOL, is an abort: the hold cannot move the boat sideways (it
#: is underactuated, and the fenders hold it), so waiting out DOCK_HOLD_TIME gains nothing.
BESIDE_S = 5.0
#: ALIGN, FINAL: the cross-track loop steers on e + XTE_LEAD_S e_dot [s] (module docstring).
XTE_LEAD_S = 3.0


#: ALIGN, FINAL: the crab angle is learnt while faster than CRAB_MIN_SPEED_MPS [m/s], with a
#: first-order filter of time constant rho CRAB_TAU_S [s] (module docstring).
CRAB_MIN_SPEED_MPS = 0.15
CRAB_TAU_S = 5.0
#: ... and while the track runs ahead along the line (astern, backing off): a retry begins
#: with the boat still going astern, and its psi - chi then is the reversal, not the crab angle.

#: FINAL: the crab angle's filter time constant there, over rho [s]. Inside the final
#: distance the crab angle keeps changing (the current weakens toward the quay, the boat slows
#: to the touch speed), and a filter as slow as the approach line's lags it by degrees that
#: carry the boat 0.15-0.2 m across the line by the quay face, beyond DOCK_POS_TOL.
FINAL_CRAB_TAU_S = 1.5

#: Where the autopilot expects the marker board: on the approach line MARKER_AHEAD_M [m]
#: beyond the berth (the quay face at the bow of a boat on the berth), and in view when its
#: bearing from the bow is VIEW_MARGIN_RAD [rad] inside the camera's half field of view (the
#: margin covers a board hung elsewhere on the face and the estimate's errors).
MARKER_AHEAD_M = 1.0
VIEW_MARGIN_RAD = math.radians(10.0)

#: FINAL: distance to go over which the speed falls from DOCK_SPEED to the touch speed [m].
SLOW_M = 1.0


#: Largest factor by which the cross-track loop is slowed for a fast speed through the water.
RHO_MAX = 4.0


@njit(cache=True)
def gain_ratio(s_dot_mps: float, u_water_mps: float, touch_speed_mps: float) -> float:
    """rho >= 1 [-]: how much faster the cross-track error answers the heading than at the
    speed over ground, from the speed over ground along the line ``s_dot_mps`` and the water
    velocity's component along the line ``u_water_mps`` [m/s] (module docstring), clipped to
    [1, RHO_MAX]; the speed over ground counts as at least the touch speed
    ``touch_speed_mps`` [m/s]."""
    u_g = py_max(abs(s_dot_mps), touch_speed_mps)
    return py_min(RHO_MAX, py_max(1.0, abs(u_water_mps) / u_g))


@njit(cache=True)
def _line_clear(
    berth_n: float,
    berth_e: float,
    c: float,
    s_: float,
    line_m: float,
    circles: np.ndarray,
    margin_m: float,
) -> tuple[float, int]:
    """:func:`clear_line_m` on the berth (north, east) [m] with heading cosine ``c`` and sine
    ``s_``, circles of shape (k, >= 3) (north_m, east_m, radius_m first); (clear_m, index of
    the blocker or -1)."""
    clear, blocker = line_m, -1
    for k in range(circles.shape[0]):
        dn, de = circles[k, 0] - berth_n, circles[k, 1] - berth_e
        to_go = -(dn * c + de * s_)  # of the centre, along the line toward B
        off = -dn * s_ + de * c
        reach = circles[k, 2] + margin_m
        if abs(off) >= reach:
            continue
        half = math.sqrt(reach * reach - off * off)
        if to_go + half <= 0.0:
            continue  # beyond the berth
        near = py_max(0.0, to_go - half)
        if near < clear:
            clear, blocker = near, k
    return clear, blocker


def _circles_array(circles: Sequence[Sequence[float]] | np.ndarray) -> np.ndarray:
    """Circles (north_m, east_m, radius_m) as the kernels take them: float64, (k, 3), C order."""
    return np.ascontiguousarray(np.asarray(circles, dtype=np.float64).reshape(-1, 3))


def clear_line_m(
    berth: Berth, line_m: float, circles: Sequence[Sequence[float]], margin_m: float
) -> tuple[float, tuple[float, float, float] | None]:
    """How much of the approach line before the berth is clear of obstacles [m].

    Parameters
    ----------
    berth : Berth
        The berth; the line runs through it along its heading.
    line_m : float
        Length of the line before the berth [m] (DOCK_LINE_LEN).
    circles : sequence of (north_m, east_m, radius_m)
        Obstacles [m], local NED.
    margin_m : float
        Clearance the boat keeps from their edges [m].

    Returns
    -------
    clear_m : float
        Distance before the berth [m], in [0, line_m], up to which the line keeps ``margin_m``
        from every circle: the nearest point where an inflated circle crosses it.
    blocker : (north_m, east_m, radius_m) or None
        The circle that shortens the line, None when the whole line is clear.
    """
    circles = _circles_array(circles)
    clear, k = _line_clear(
        berth.north_m,
        berth.east_m,
        math.cos(berth.heading_rad),
        math.sin(berth.heading_rad),
        line_m,
        circles,
        margin_m,
    )
    if k < 0:
        return clear, None
    n, e, r = circles[k].tolist()
    return clear, (n, e, r)


class DockPhase(IntEnum):
    """Phases of the manoeuvre (see the module diagram)."""

    APPROACH = 0
    ALIGN = 1
    FINAL = 2
    HOLD_ON_BERTH = 3
    DOCKED = 4
    BACK_OFF = 5
    FAILED = 6


class DockingError(ValueError):
    """Invalid docking parameters or berth."""


@dataclass(frozen=True)
class Berth:
    """The berth: mission sequence number, position (north_m, east_m) [m] local NED and
    heading_rad [rad] of the docked boat."""

    seq: int
    north_m: float
    east_m: float
    heading_rad: float

    def __post_init__(self) -> None:
        for name in ("north_m", "east_m", "heading_rad"):
            if not math.isfinite(getattr(self, name)):
                raise DockingError(f"Berth.{name} must be finite, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class DockingParameters:
    """Tuning of the manoeuvre (parameters DOCK_*, ``autopilot.vehicle.parameters``).

    Attributes
    ----------
    radius_m : float
        DOCK_RADIUS: distance to B inside which the speed ramps to ``speed_mps`` [m], > 0.
    speed_mps : float
        DOCK_SPEED: approach speed on the line [m/s], > 0.
    retries : int
        DOCK_RETRIES: new attempts after an abort, >= 0.
    line_m : float
        DOCK_LINE_LEN: length of the approach line before B [m], > final_m.
    final_m : float
        DOCK_FINAL_DIST: distance to go at which FINAL starts [m], > stop_m.
    xte_max_m : float
        DOCK_XTE_MAX: largest cross-track error allowed inside ``final_m`` [m], > 0.
    heading_max_rad : float
        DOCK_HDG_MAX: largest heading error allowed inside ``final_m`` [rad], > 0.
    lost_s : float
        DOCK_LOST_S: longest marker loss tolerated inside ``final_m`` and on the berth, counted
        while the board should be in view [s], > 0.
    pos_tol_m : float
        DOCK_POS_TOL: berth position tolerance for DOCKED [m], > 0.
    heading_tol_rad : float
        DOCK_HDG_TOL: berth heading tolerance for DOCKED [rad], > 0.
    settle_s : float
        DOCK_SETTLE_S: time on the berth within the tolerances before DOCKED [s], >= 0.
    hold_timeout_s : float
        DOCK_HOLD_TIME: longest HOLD_ON_BERTH before an abort [s], > settle_s.
    lookahead_m : float
        LOS lookahead on the approach line [m], > 0, for a boat whose speed through the water
        along the line is its speed over ground; scaled by rho (:func:`gain_ratio`).
    approach_lookahead_m : float
        LOS lookahead toward the line's entry, at cruise speed [m], > 0 (LOS_LOOKAHEAD).
    touch_speed_mps : float
        Speed at which the boat reaches the berth [m/s], in (0, speed_mps].
    stop_m : float
        Distance to go at which FINAL hands over to HOLD_ON_BERTH [m], > 0.
    hold_gain_ps : float
        Along-line position gain on the berth k_s [1/s], > 0.
    settle_speed_mps : float
        Largest speed over ground counted as at rest on the berth [m/s], > 0.
    press_m : float
        How far beyond the berth the along-line hold aims [m], > 0: the bow presses on the
        quay face.
    camera_fov_rad : float
        DOCK_CAM_FOV: half the dock camera's horizontal field of view [rad], in (0, pi/2];
        only a marker loss while the board should be in it counts toward ``lost_s``.
    """

    radius_m: float = 25.0
    speed_mps: float = 0.2
    retries: int = 2
    line_m: float = 10.0
    final_m: float = 4.0
    xte_max_m: float = 0.75
    heading_max_rad: float = math.radians(60.0)
    lost_s: float = 3.0
    pos_tol_m: float = 0.15
    heading_tol_rad: float = math.radians(3.0)
    settle_s: float = 2.0
    hold_timeout_s: float = 30.0
    lookahead_m: float = 2.0
    approach_lookahead_m: float = 4.0
    touch_speed_mps: float = 0.1
    stop_m: float = 0.15
    hold_gain_ps: float = 0.3
    settle_speed_mps: float = 0.05
    press_m: float = 0.1
    camera_fov_rad: float = math.radians(45.0)

    def __post_init__(self) -> None:
        for f in self.__dataclass_fields__:
            value = getattr(self, f)
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise DockingError(f"DockingParameters.{f} must be finite, got {value!r}")
            if f not in ("retries", "settle_s") and value <= 0.0:
                raise DockingError(f"DockingParameters.{f} must be > 0, got {value!r}")
        if self.retries < 0 or self.settle_s < 0.0:
            raise DockingError("DockingParameters.retries and settle_s must be >= 0")
        if not self.stop_m < self.final_m < self.line_m:
            raise DockingError(
                f"DockingParameters: expected stop_m < final_m < line_m, got {self.stop_m!r}, "
                f"{self.final_m!r}, {self.line_m!r}"
            )
        if self.touch_speed_mps > self.speed_mps:
            raise DockingError(
                f"DockingParameters.touch_speed_mps must be <= speed_mps={self.speed_mps!r}, "
                f"got {self.touch_speed_mps!r}"
            )
        if self.camera_fov_rad > math.pi / 2.0:
            raise DockingError(
                f"DockingParameters.camera_fov_rad must be <= pi/2, got {self.camera_fov_rad!r}"
            )
        if self.hold_timeout_s <= self.settle_s:
            raise DockingError("DockingParameters.hold_timeout_s must be > settle_s")


class DockCommand(NamedTuple):
    """What the control chain is asked for in one step.

    Attributes
    ----------
    chi_r : float
        Course (or, with ``heading``, heading) reference [rad], NED.
    u_r : float
        Surge reference [m/s]; negative = astern.
    heading : bool
        Control the heading psi instead of the course chi.
    """

    chi_r: float
    u_r: float
    heading: bool


class DockEvent(NamedTuple):
    """Something the user is told: ``kind`` is "abort", "retry", "docked" or "failed"."""

    kind: str
    text: str


# The manoeuvre's state and tuning in one float64 buffer, so that its step is one compiled
# call (:func:`docking_step`); "None" is NaN.
(
    K_PHASE,
    K_ATTEMPTS,
    K_PHASE_T,
    K_MOVING_T,
    K_SETTLED_SINCE,
    K_CRAB,
    K_CRAB_ASTERN,
    K_CRAB_T,
    K_RHO,
    K_LAST_FIX,
    K_UNSEEN,
    K_STEP_T,
    K_LINE_M,
    K_ENTRY_N,
    K_ENTRY_E,
    K_START_N,
    K_START_E,
    K_MARGIN,
    K_BLOCKED,
    K_BERTH_N,
    K_BERTH_E,
    K_PSI_B,
    K_COS,
    K_SIN,
    K_BLOCKER_N,
    K_BLOCKER_E,
    K_BLOCKER_R,
) = range(27)
#: Where the tuning (DockingParameters, in the order of its fields) starts in the buffer.
K_PARAMS = 27
(
    _RADIUS,
    _SPEED,
    _RETRIES,
    _LINE_LEN,
    _FINAL,
    _XTE_MAX,
    _HDG_MAX,
    _LOST,
    _POS_TOL,
    _HDG_TOL,
    _SETTLE,
    _HOLD_TIMEOUT,
    _LOOKAHEAD,
    _APPROACH_LOOKAHEAD,
    _TOUCH,
    _STOP,
    _HOLD_GAIN,
    _SETTLE_SPEED,
    _PRESS,
    _FOV,
) = range(K_PARAMS, K_PARAMS + 20)
#: Length of the buffer.
K_SIZE = K_PARAMS + 20

# What a step tells the user (rows of the events array: code and up to three numbers); the
# texts are made in Python (DockingManeuver.step) from the numbers.
(
    EV_FAILED_BLOCKED,  # the approach line is blocked (see_obstacles' blocker)
    EV_ABORT_OFF_LINE,  # |e| [m]
    EV_ABORT_HEADING,  # |heading error| [rad]
    EV_ABORT_MARKERS,  # time unseen [s]
    EV_ABORT_STOPPED,  # distance to go [m]
    EV_ABORT_NOT_SETTLED,  # distance from the berth [m]
    EV_DOCKED,  # distance [m], |heading error| [rad], attempt
    EV_FAILED,  # retries used up: the last abort's reason
    EV_RETRY,  # the attempt beginning
    EV_ABORT_BESIDE,  # distance from the berth [m]
) = range(10)
#: Most events one step can give (an abort, then the back-off's end), with room to spare.
EVENTS_MAX = 4

_APPROACH = 0
_ALIGN = 1
_FINAL_PHASE = 2
_HOLD_ON_BERTH = 3
_DOCKED = 4
_BACK_OFF = 5
_FAILED = 6


@njit(cache=True)
def _go(buf: np.ndarray, phase: int, t_s: float) -> int:
    buf[K_PHASE] = phase
    buf[K_PHASE_T] = t_s
    buf[K_MOVING_T] = t_s
    buf[K_SETTLED_SINCE] = math.nan
    return phase


@njit(cache=True)
def _event(ev: np.ndarray, n: int, code: int, a: float, b: float, c: float) -> int:
    ev[n, 0] = code
    ev[n, 1] = a
    ev[n, 2] = b
    ev[n, 3] = c
    return n + 1


@njit(cache=True)
def _abort(buf: np.ndarray, ev: np.ndarray, n: int, t_s: float, code: int, a: float) -> int:
    """An abort (its reason: ``code`` and ``a``), the back-off begins; the events' count."""
    buf[K_CRAB_ASTERN] = -buf[K_CRAB]
    n = _event(ev, n, code, a, 0.0, 0.0)
    _go(buf, _BACK_OFF, t_s)
    return n


@njit(cache=True)
def _check_line(
    buf: np.ndarray, ev: np.ndarray, n: int, t_s: float, e: float, heading_error: float
) -> int:
    """Abort when off the approach line close in; the events' count (unchanged on the line)."""
    if abs(e) > buf[_XTE_MAX]:
        return _abort(buf, ev, n, t_s, EV_ABORT_OFF_LINE, abs(e))
    if abs(heading_error) > buf[_HDG_MAX]:
        return _abort(buf, ev, n, t_s, EV_ABORT_HEADING, abs(heading_error))
    return n


@njit(cache=True)
def _markers_lost(buf: np.ndarray) -> bool:
    return not math.isnan(buf[K_LAST_FIX]) and buf[K_UNSEEN] > buf[_LOST]


@njit(cache=True)
def _markers_expected(buf: np.ndarray, e: float, to_go: float, heading_error: float) -> bool:
    """True when the board should be in the camera's view: its bearing from the bow, from the
    line coordinates e, to_go [m] and the heading error [rad], inside the field of view less
    the margin."""
    bearing = math.atan2(-e, py_max(to_go, 0.0) + MARKER_AHEAD_M) - heading_error
    return abs(bearing) <= buf[_FOV] - VIEW_MARGIN_RAD


@njit(cache=True)
def _near_obstacle(circles: np.ndarray, margin_m: float, north_m: float, east_m: float) -> bool:
    """The boat is within the margin of an obstacle's edge."""
    for k in range(circles.shape[0]):
        d = hypot_jit(north_m - circles[k, 0], east_m - circles[k, 1])
        if d - circles[k, 2] < margin_m:
            return True
    return False


@njit(cache=True)
def _see(buf: np.ndarray, circles: np.ndarray, margin_m: float) -> None:
    """The obstacles known now (see :meth:`DockingManeuver.see_obstacles`): the line's
    length and entry, and whether it is blocked (by the circle ``K_BLOCKER_*``)."""
    buf[K_MARGIN] = margin_m
    c, s_ = buf[K_COS], buf[K_SIN]
    line_m, k = _line_clear(
        buf[K_BERTH_N], buf[K_BERTH_E], c, s_, buf[_LINE_LEN], circles, margin_m
    )
    if line_m != buf[K_LINE_M]:
        _set_line(buf, line_m)
    buf[K_BLOCKED] = 0.0
    if k >= 0 and line_m < buf[_FINAL]:
        buf[K_BLOCKED] = 1.0
        buf[K_BLOCKER_N] = circles[k, 0]
        buf[K_BLOCKER_E] = circles[k, 1]
        buf[K_BLOCKER_R] = circles[k, 2]


@njit(cache=True)
def _set_line(buf: np.ndarray, line_m: float) -> None:
    """The approach line ``line_m`` [m] long before the berth, and its entry A."""
    buf[K_LINE_M] = line_m
    buf[K_ENTRY_N] = buf[K_BERTH_N] - line_m * buf[K_COS]
    buf[K_ENTRY_E] = buf[K_BERTH_E] - line_m * buf[K_SIN]


@njit(cache=True)
def _references(
    buf: np.ndarray,
    phase: int,
    north_m: float,
    east_m: float,
    s: float,
    e: float,
    to_go: float,
    cruise_mps: float,
    e_dot: float,
) -> tuple[float, float, bool]:
    """(chi_r [rad], u_r [m/s], heading) of ``phase`` (DockCommand's fields); ``e_dot`` the
    cross-track error's rate [m/s]."""
    psi_b = buf[K_PSI_B]
    speed = buf[_SPEED]
    if phase == _APPROACH:
        a0, a1 = buf[K_START_N], buf[K_START_E]
        b0, b1 = buf[K_ENTRY_N], buf[K_ENTRY_E]
        if hypot_jit(a0 - b0, a1 - b1) < 1e-3:
            a0, a1 = b0 - buf[K_COS], b1 - buf[K_SIN]
        alpha = math.atan2(b1 - a1, b0 - a0)
        e_leg = -(north_m - a0) * math.sin(alpha) + (east_m - a1) * math.cos(alpha)
        chi_r = alpha + math.atan(-e_leg / buf[_APPROACH_LOOKAHEAD])  # (3.31a)
        d = hypot_jit(s, e)
        u_r = surge_ramp_jit(cruise_mps, py_min(speed, cruise_mps), buf[_RADIUS], d)
        if buf[K_ATTEMPTS] > 1.0:
            u_r = py_min(u_r, speed)  # a retry starts close in: no speeding up
        return ssa_jit(chi_r), u_r, False
    if phase in (_ALIGN, _FINAL_PHASE):
        # Heading, not course: at walking speed the course over ground is as noisy as the
        # velocity over the speed (0.03 / 0.1 m/s: 17 deg), and the course controllers
        # answer that noise with full differential thrust, whose net forward thrust
        # (reverse is weaker) drives the boat into the quay. The heading reference is the
        # LOS course plus the crab angle learnt on the line (its course, filtered over
        # rho CRAB_TAU_S, is good where a single sample is not); the lookahead is scaled
        # by rho and led by e_dot (module docstring: the cross-track loop).
        e_led = e + XTE_LEAD_S * e_dot
        chi_r = psi_b + math.atan(-e_led / (buf[_LOOKAHEAD] * buf[K_RHO])) + buf[K_CRAB]
        # DOCK_SPEED (the crab angle into a cross current needs way on) until the last
        # SLOW_M metres, then linear to the touch speed at the berth
        u_r = speed
        if phase == _FINAL_PHASE:
            u_r = py_max(buf[_TOUCH], py_min(speed, speed * to_go / SLOW_M))
        return ssa_jit(chi_r), u_r, True
    if phase == _BACK_OFF:
        # Astern the cross-track error answers the heading with the opposite sign,
        # e_dot = -U_w sin(psi - psi_b) + v_c: the LOS term turns the bow toward the error
        # and the current is met by delta = asin(v_c / U_w) = -beta, learnt astern from
        # the forward crab angle (module docstring), so the boat backs off along the line
        # as it approached, rather than drifting off it with the current.
        chi_r = psi_b + math.atan(e / (buf[_LOOKAHEAD] * buf[K_RHO])) + buf[K_CRAB_ASTERN]
        return ssa_jit(chi_r), -speed, True
    if phase == _FAILED:
        return psi_b, 0.0, True
    # HOLD_ON_BERTH, DOCKED: heading psi_b, along-line position hold aimed press_m into
    # the quay face (fender friction then holds the boat against a cross current), astern
    # when carried past the berth
    u_r = py_max(-speed, py_min(speed, buf[_HOLD_GAIN] * (to_go + buf[_PRESS])))
    return psi_b, u_r, True


@njit(cache=True)
def docking_step(
    buf: np.ndarray,
    circles: np.ndarray,
    see: bool,
    margin_m: float,
    ev: np.ndarray,
    t_s: float,
    north_m: float,
    east_m: float,
    psi_rad: float,
    chi_rad: float,
    u_mps: float,
    sog_mps: float,
    cruise_mps: float,
    u_water_mps: float,
) -> tuple[float, float, bool, int]:
    """One control step of the manoeuvre on its buffer ``buf`` (layout ``K_*``): phase
    transitions, then the references (see :meth:`DockingManeuver.step` for the inputs;
    ``u_water_mps`` NaN: taken as ``u_mps``). ``circles`` (k, >= 3) are the obstacles known,
    seen now (``see``, kept ``margin_m`` [m] clear) or last seen. Returns (chi_r [rad],
    u_r [m/s], heading, the number of events written to the rows of ``ev``, codes ``EV_*``).
    """
    n_ev = 0
    if see:
        _see(buf, circles, margin_m)
    dn, de = north_m - buf[K_BERTH_N], east_m - buf[K_BERTH_E]
    c, s_ = buf[K_COS], buf[K_SIN]
    s, e = dn * c + de * s_, -dn * s_ + de * c
    to_go = -s
    psi_b = buf[K_PSI_B]
    e_dot = sog_mps * math.sin(chi_rad - psi_b)
    heading_error = ssa_jit(psi_rad - psi_b)
    phase = int(buf[K_PHASE])
    _learn_crab(buf, phase, t_s, psi_rad, chi_rad, u_mps, sog_mps, u_water_mps, heading_error)
    if buf[K_BLOCKED] != 0.0 and phase in (_APPROACH, _ALIGN, _BACK_OFF):
        phase = _go(buf, _FAILED, t_s)
        n_ev = _event(ev, n_ev, EV_FAILED_BLOCKED, 0.0, 0.0, 0.0)
        chi_r, u_r, heading = _references(
            buf, phase, north_m, east_m, s, e, to_go, cruise_mps, e_dot
        )
        return chi_r, u_r, heading, n_ev
    if not math.isnan(buf[K_LAST_FIX]) and _markers_expected(buf, e, to_go, heading_error):
        buf[K_UNSEEN] += py_max(0.0, t_s - buf[K_STEP_T])
    buf[K_STEP_T] = t_s
    phase, n_ev = _on_the_way(
        buf, ev, n_ev, phase, t_s, north_m, east_m, e, to_go, heading_error, u_mps, sog_mps
    )
    if phase == _HOLD_ON_BERTH:
        phase, n_ev = _on_berth(buf, ev, n_ev, t_s, s, e, heading_error, sog_mps)
    if phase == _BACK_OFF and (
        to_go >= buf[K_LINE_M] or _near_obstacle(circles, buf[K_MARGIN], north_m, east_m)
    ):
        phase, n_ev = _backed_off(buf, ev, n_ev, t_s, north_m, east_m)
    chi_r, u_r, heading = _references(buf, phase, north_m, east_m, s, e, to_go, cruise_mps, e_dot)
    return chi_r, u_r, heading, n_ev


@njit(cache=True)
def _learn_crab(
    buf: np.ndarray,
    phase: int,
    t_s: float,
    psi_rad: float,
    chi_rad: float,
    u_mps: float,
    sog_mps: float,
    u_water_mps: float,
    heading_error: float,
) -> None:
    """The gain ratio rho, and the crab angle (ahead) or its astern twin (backing off)
    learnt from psi - chi at way on with the track along the line (module docstring)."""
    psi_b = buf[K_PSI_B]
    # the cross-track error answers the heading with the water velocity's component
    # along the line, U_w cos(psi - psi_b); the loop is tuned for the ground's, s_dot
    u_w = u_mps if math.isnan(u_water_mps) else u_water_mps
    s_dot = sog_mps * math.cos(chi_rad - psi_b)
    rho = gain_ratio(s_dot, u_w * math.cos(heading_error), buf[_TOUCH])
    buf[K_RHO] = rho
    along = math.cos(chi_rad - psi_b)
    if phase in (_ALIGN, _FINAL_PHASE) and sog_mps >= CRAB_MIN_SPEED_MPS and along > 0.0:
        # the crab angle beta = psi - chi, low-pass filtered (time constant rho CRAB_TAU_S)
        dt = py_max(0.0, t_s - buf[K_CRAB_T])
        tau = (FINAL_CRAB_TAU_S if phase == _FINAL_PHASE else CRAB_TAU_S) * rho
        crab = buf[K_CRAB]
        buf[K_CRAB] = crab + py_min(1.0, dt / tau) * ssa_jit(ssa_jit(psi_rad - chi_rad) - crab)
    elif phase == _BACK_OFF and sog_mps >= CRAB_MIN_SPEED_MPS and along < 0.0:
        # astern along the line the track is chi = psi_b + pi: delta = psi - chi + pi
        dt = py_max(0.0, t_s - buf[K_CRAB_T])
        tau = CRAB_TAU_S * rho
        delta = ssa_jit(psi_rad - chi_rad + math.pi)
        astern = buf[K_CRAB_ASTERN]
        buf[K_CRAB_ASTERN] = astern + py_min(1.0, dt / tau) * ssa_jit(delta - astern)
    buf[K_CRAB_T] = t_s


@njit(cache=True)
def _on_the_way(
    buf: np.ndarray,
    ev: np.ndarray,
    n_ev: int,
    phase: int,
    t_s: float,
    north_m: float,
    east_m: float,
    e: float,
    to_go: float,
    heading_error: float,
    u_mps: float,
    sog_mps: float,
) -> tuple[int, int]:
    """The transitions of APPROACH, ALIGN and FINAL (module diagram); (phase, events)."""
    final_m = buf[_FINAL]
    stop_m = buf[_STOP]
    if phase == _APPROACH:
        entry_dist = hypot_jit(north_m - buf[K_ENTRY_N], east_m - buf[K_ENTRY_E])
        on_line = abs(e) <= buf[_XTE_MAX] and 0.0 < to_go <= buf[K_LINE_M] + 1.0
        if -stop_m < to_go <= final_m and not on_line:
            n_ev = _check_line(buf, ev, n_ev, t_s, e, 0.0)
            phase = int(buf[K_PHASE])
        elif entry_dist <= buf[_LOOKAHEAD] or on_line:
            phase = _go(buf, _ALIGN, t_s)
    if phase == _ALIGN and to_go <= final_m:
        before = n_ev
        n_ev = _check_line(buf, ev, n_ev, t_s, e, heading_error)
        phase = int(buf[K_PHASE]) if n_ev != before else _go(buf, _FINAL_PHASE, t_s)
    if phase == _FINAL_PHASE:
        if abs(e) > buf[_XTE_MAX] or abs(heading_error) > buf[_HDG_MAX]:
            n_ev = _check_line(buf, ev, n_ev, t_s, e, heading_error)
            phase = int(buf[K_PHASE])
        elif _markers_lost(buf):
            n_ev = _abort(buf, ev, n_ev, t_s, EV_ABORT_MARKERS, buf[K_UNSEEN])
            phase = _BACK_OFF
        elif to_go <= stop_m or (to_go <= 3.0 * stop_m and abs(u_mps) < 0.02):
            phase = _go(buf, _HOLD_ON_BERTH, t_s)
    if phase in (_ALIGN, _FINAL_PHASE):
        if sog_mps >= py_min(STALL_SPEED_MPS, 0.5 * buf[_TOUCH]):
            buf[K_MOVING_T] = t_s
        elif t_s - buf[K_MOVING_T] > STALL_S:
            n_ev = _abort(buf, ev, n_ev, t_s, EV_ABORT_STOPPED, to_go)
            phase = _BACK_OFF
    return phase, n_ev


@njit(cache=True)
def _on_berth(
    buf: np.ndarray,
    ev: np.ndarray,
    n_ev: int,
    t_s: float,
    s: float,
    e: float,
    heading_error: float,
    sog_mps: float,
) -> tuple[int, int]:
    """HOLD_ON_BERTH: DOCKED once settled for settle_s, an abort when the markers are lost, the
    boat rests beside the berth (BESIDE_S) or the hold times out; (phase, events)."""
    phase = _HOLD_ON_BERTH
    dist = hypot_jit(s, e)
    # at rest and square to the quay: on the berth that is settled, beside it (at the line's
    # end) it is the end of what the hold can do (BESIDE_S)
    at_rest = abs(heading_error) <= buf[_HDG_TOL] and sog_mps <= buf[_SETTLE_SPEED]
    settled = at_rest and dist <= buf[_POS_TOL]
    if not (at_rest and abs(s) <= buf[_POS_TOL] and not settled):
        buf[K_MOVING_T] = t_s  # not at rest beside the berth
    if settled:
        if math.isnan(buf[K_SETTLED_SINCE]):
            buf[K_SETTLED_SINCE] = t_s
        if t_s - buf[K_SETTLED_SINCE] >= buf[_SETTLE]:
            phase = _go(buf, _DOCKED, t_s)
            n_ev = _event(ev, n_ev, EV_DOCKED, dist, abs(heading_error), buf[K_ATTEMPTS])
    else:
        buf[K_SETTLED_SINCE] = math.nan
        if _markers_lost(buf):
            n_ev = _abort(buf, ev, n_ev, t_s, EV_ABORT_MARKERS, buf[K_UNSEEN])
            phase = _BACK_OFF
        elif t_s - buf[K_MOVING_T] > BESIDE_S:
            n_ev = _abort(buf, ev, n_ev, t_s, EV_ABORT_BESIDE, dist)
            phase = _BACK_OFF
        elif t_s - buf[K_PHASE_T] > buf[_HOLD_TIMEOUT]:
            n_ev = _abort(buf, ev, n_ev, t_s, EV_ABORT_NOT_SETTLED, dist)
            phase = _BACK_OFF
    return phase, n_ev


@njit(cache=True)
def _backed_off(
    buf: np.ndarray, ev: np.ndarray, n_ev: int, t_s: float, north_m: float, east_m: float
) -> tuple[int, int]:
    """BACK_OFF at the entry (or stopped short of an obstacle): the next attempt from here,
    or FAILED after DOCK_RETRIES; (phase, events)."""
    if buf[K_ATTEMPTS] > buf[_RETRIES]:
        phase = _go(buf, _FAILED, t_s)
        return phase, _event(ev, n_ev, EV_FAILED, 0.0, 0.0, 0.0)
    buf[K_ATTEMPTS] += 1.0
    buf[K_START_N] = north_m
    buf[K_START_E] = east_m
    buf[K_LAST_FIX] = math.nan
    buf[K_UNSEEN] = 0.0
    phase = _go(buf, _APPROACH, t_s)
    return phase, _event(ev, n_ev, EV_RETRY, buf[K_ATTEMPTS], 0.0, 0.0)


_new_tuple = tuple.__new__  # builds a NamedTuple without its slower Python-level __new__


class DockingManeuver:
    """The manoeuvre for one berth, stepped with the navigation estimate: its state machine
    is :func:`docking_step` on the buffer this class owns; the texts of its events are made
    here.

    Parameters
    ----------
    berth : Berth
        Where to dock.
    params : DockingParameters
        Tuning.
    start_ne : (float, float)
        Where the boat is when docking begins (north, east) [m].
    t_s : float
        Simulated time of the start [s].
    """

    def __init__(
        self, berth: Berth, params: DockingParameters, start_ne: tuple[float, float], t_s: float
    ) -> None:
        self.berth = berth
        self.params = params
        self.t_start_s = t_s
        self.events: list[DockEvent] = []
        buf = self._buf = np.zeros(K_SIZE)
        buf[K_PARAMS:] = [float(getattr(params, f)) for f in params.__dataclass_fields__]
        buf[K_PHASE] = DockPhase.APPROACH
        buf[K_ATTEMPTS] = 1.0
        buf[K_BERTH_N] = berth.north_m
        buf[K_BERTH_E] = berth.east_m
        buf[K_PSI_B] = berth.heading_rad
        buf[K_COS] = math.cos(berth.heading_rad)
        buf[K_SIN] = math.sin(berth.heading_rad)
        _set_line(buf, params.line_m)
        buf[K_START_N], buf[K_START_E] = start_ne
        buf[K_PHASE_T] = buf[K_MOVING_T] = buf[K_CRAB_T] = buf[K_STEP_T] = t_s
        buf[K_SETTLED_SINCE] = buf[K_LAST_FIX] = math.nan
        buf[K_RHO] = 1.0
        self._circles = _circles_array(())
        self._events = np.zeros((EVENTS_MAX, 4))
        self._abort_reason = ""

    # ------------------------------------------------------------------ geometry
    def line_coordinates(self, north_m: float, east_m: float) -> tuple[float, float]:
        """(s, e) [m]: along-line coordinate (negative before B) and cross-track error."""
        b = self._buf
        c, s_ = b[K_COS], b[K_SIN]
        dn, de = north_m - self.berth.north_m, east_m - self.berth.east_m
        return float(dn * c + de * s_), float(-dn * s_ + de * c)

    @property
    def line_m(self) -> float:
        """Length of the approach line in use [m]: DOCK_LINE_LEN, or less where an obstacle
        crosses it (:func:`clear_line_m`)."""
        return float(self._buf[K_LINE_M])

    @property
    def phase(self) -> DockPhase:
        """The phase (module diagram)."""
        return DockPhase(int(self._buf[K_PHASE]))

    @phase.setter
    def phase(self, phase: DockPhase) -> None:
        self._buf[K_PHASE] = phase

    @property
    def attempts(self) -> int:
        """Attempts begun, this one included."""
        return int(self._buf[K_ATTEMPTS])

    def see_obstacles(self, circles: Sequence[Sequence[float]], margin_m: float) -> None:
        """The obstacles known now: circles (north_m, east_m, radius_m) [m], local NED, kept
        ``margin_m`` [m] clear of their edges; the approach line ends short of them. A line
        clear for less than ``final_m`` makes the next step fail (module docstring).
        :meth:`step` takes them too, in the same call."""
        self._circles = circles = _circles_array(circles)
        _see(self._buf, circles, margin_m)

    def camera_fix(self, t_s: float) -> None:
        """The dock camera saw the markers at ``t_s`` [s]."""
        self._buf[K_LAST_FIX] = t_s
        self._buf[K_UNSEEN] = 0.0

    @property
    def active(self) -> bool:
        """False once FAILED."""
        return self._buf[K_PHASE] != _FAILED

    # ------------------------------------------------------------------ the step
    @property
    def kernel_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(buffer, events, circles last seen): the arrays :func:`docking_step` takes, for a
        caller that compiles the manoeuvre's step into a larger one
        (``autopilot.node.quiet_steps``); it reports what it saw with :meth:`saw`."""
        return self._buf, self._events, self._circles

    def saw(self, circles: np.ndarray) -> None:
        """The obstacles seen by the last step made outside :meth:`step` (rows as there)."""
        self._circles = circles

    def step(
        self,
        t_s: float,
        north_m: float,
        east_m: float,
        psi_rad: float,
        chi_rad: float,
        u_mps: float,
        sog_mps: float,
        cruise_mps: float,
        u_water_mps: float | None = None,
        circles: np.ndarray | None = None,
        margin_m: float = 0.0,
    ) -> DockCommand:
        """One control step: phase transitions, then the references.

        Parameters
        ----------
        t_s : float
            Simulated time [s].
        north_m, east_m : float
            Estimated position [m], local NED.
        psi_rad, chi_rad : float
            Estimated heading and course over ground [rad].
        u_mps, sog_mps : float
            Estimated surge speed and speed over ground [m/s].
        cruise_mps : float
            Cruise speed [m/s] (APPROACH ramps from it).
        u_water_mps : float or None
            Estimated surge speed through the water U_w [m/s] (None: taken as ``u_mps``); it
            sets the gain of the cross-track loop (:func:`gain_ratio`).
        circles : ndarray, shape (k, >= 3), optional
            The obstacles known now, float64 in C order, rows beginning (north_m, east_m,
            radius_m) [m] (the rows of ``ObstacleMap.circles`` will do), kept ``margin_m``
            [m] clear; None: those last seen.
        """
        see = circles is not None
        if see:
            self._circles = circles
        chi_r, u_r, heading, n_events = docking_step(
            self._buf, self._circles, see, margin_m, self._events, t_s, north_m, east_m,
            psi_rad, chi_rad, u_mps, sog_mps, cruise_mps,
            math.nan if u_water_mps is None else u_water_mps,
        )  # fmt: skip
        if n_events:
            self._tell(n_events)
        return _new_tuple(DockCommand, (chi_r, u_r, heading))

    def _tell(self, n_events: int) -> None:
        """The texts of the step's events (codes ``EV_*`` with their numbers)."""
        for code, a, b, c in self._events[:n_events].tolist():
            if code == EV_FAILED_BLOCKED:
                self.events.append(DockEvent("failed", f"Dock failed: {self._blocked()}"))
            elif code == EV_DOCKED:
                text = f"Docked: {a:.2f} m, {math.degrees(b):.1f} deg, attempt {int(c)}"
                self.events.append(DockEvent("docked", text))
            elif code == EV_FAILED:
                self.events.append(DockEvent("failed", f"Dock failed: {self._abort_reason}"))
            elif code == EV_RETRY:
                self.events.append(DockEvent("retry", f"Dock: attempt {int(a)}"))
            else:
                self._abort_reason = self._abort_text(int(code), a)
                self.events.append(DockEvent("abort", f"Dock abort: {self._abort_reason}"))

    def _blocked(self) -> str:
        n, e, r, line_m = self._buf[[K_BLOCKER_N, K_BLOCKER_E, K_BLOCKER_R, K_LINE_M]].tolist()
        return (
            f"approach line blocked by an obstacle at {n:.0f},{e:.0f} m r {r:.1f} m, "
            f"{line_m:.1f} m before the berth"
        )

    def _abort_text(self, code: int, a: float) -> str:
        if code == EV_ABORT_OFF_LINE:
            return f"{a:.2f} m off the approach line"
        if code == EV_ABORT_HEADING:
            return f"heading {math.degrees(a):.0f} deg off the berth"
        if code == EV_ABORT_MARKERS:
            return f"markers lost for {a:.1f} s"
        if code == EV_ABORT_STOPPED:
            return f"stopped {a:.2f} m short of the berth"
        if code == EV_ABORT_BESIDE:
            return f"at rest {a:.2f} m beside the berth"
        timeout = self.params.hold_timeout_s
        return f"not settled on the berth in {timeout:g} s ({a:.2f} m)"

    @property
    def crab_rad(self) -> float:
        """Filtered crab angle beta = psi - chi on the approach line [rad]."""
        return float(self._buf[K_CRAB])

    def drain_events(self) -> list[DockEvent]:
        """Events since the last call, oldest first."""
        events, self.events = self.events, []
        return events
