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
                       of B, no settle)              |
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
stays near 1. U_w comes from the surge force of the control chain: at a steady speed
tau_1 = d_u U_w (4.8), the PI's integral carrying the current's share. Where the hull's real
damping at walking speed is below the linear model's, rho comes out low, toward the
still-water tuning. beta_hat is the crab angle psi - chi low-pass filtered over tau_beta,
learnt at way on (CRAB_MIN_SPEED_MPS); chi must be the course of the velocity over ground (the
filter's course turns into the heading at walking speed, which would hide the crab angle).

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

from autopilot.angles import ssa
from autopilot.guidance.speed_profile import surge_ramp

#: ALIGN, FINAL: slower than this over ground [m/s] (at most half the touch speed) for STALL_S
#: [s] means something stops the boat short of the berth (a berth charted inside the quay, an
#: obstruction).
STALL_SPEED_MPS = 0.05
STALL_S = 10.0


#: ALIGN, FINAL: the crab angle is learnt while faster than CRAB_MIN_SPEED_MPS [m/s], with a
#: first-order filter of time constant rho CRAB_TAU_S [s] (module docstring).
CRAB_MIN_SPEED_MPS = 0.15
CRAB_TAU_S = 5.0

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


def gain_ratio(s_dot_mps: float, u_water_mps: float, params: DockingParameters) -> float:
    """rho >= 1 [-]: how much faster the cross-track error answers the heading than at the
    speed over ground, from the speed over ground along the line ``s_dot_mps`` and the water
    velocity's component along the line ``u_water_mps`` [m/s] (module docstring), clipped to
    [1, RHO_MAX]; the speed over ground counts as at least the touch speed."""
    u_g = max(abs(s_dot_mps), params.touch_speed_mps)
    return min(RHO_MAX, max(1.0, abs(u_water_mps) / u_g))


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
    c, s_ = math.cos(berth.heading_rad), math.sin(berth.heading_rad)
    clear, blocker = line_m, None
    for n, e, r in circles:
        dn, de = n - berth.north_m, e - berth.east_m
        to_go = -(dn * c + de * s_)  # of the centre, along the line toward B
        off = -dn * s_ + de * c
        reach = r + margin_m
        if abs(off) >= reach:
            continue
        half = math.sqrt(reach * reach - off * off)
        if to_go + half <= 0.0:
            continue  # beyond the berth
        near = max(0.0, to_go - half)
        if near < clear:
            clear, blocker = near, (float(n), float(e), float(r))
    return clear, blocker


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


class DockingManeuver:
    """The manoeuvre for one berth, stepped with the navigation estimate.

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
        self.phase = DockPhase.APPROACH
        self.attempts = 1
        self.t_start_s = t_s
        self.events: list[DockEvent] = []
        self._c, self._s = math.cos(berth.heading_rad), math.sin(berth.heading_rad)
        self._line_m = params.line_m
        self._entry = self._entry_at(params.line_m)
        self._circles: Sequence[Sequence[float]] = ()
        self._margin_m = 0.0
        self._blocked = ""
        self._start = start_ne
        self._phase_t = t_s
        self._moving_t = t_s
        self._settled_since: float | None = None
        self._crab = 0.0
        self._crab_astern = 0.0
        self._crab_t = t_s
        self._rho = 1.0
        self._last_fix_s: float | None = None
        self._unseen_s = 0.0
        self._step_t = t_s
        self._abort_reason = ""

    # ------------------------------------------------------------------ geometry
    def line_coordinates(self, north_m: float, east_m: float) -> tuple[float, float]:
        """(s, e) [m]: along-line coordinate (negative before B) and cross-track error."""
        dn, de = north_m - self.berth.north_m, east_m - self.berth.east_m
        return dn * self._c + de * self._s, -dn * self._s + de * self._c

    def _entry_at(self, line_m: float) -> tuple[float, float]:
        return (self.berth.north_m - line_m * self._c, self.berth.east_m - line_m * self._s)

    @property
    def line_m(self) -> float:
        """Length of the approach line in use [m]: DOCK_LINE_LEN, or less where an obstacle
        crosses it (:func:`clear_line_m`)."""
        return self._line_m

    def see_obstacles(self, circles: Sequence[Sequence[float]], margin_m: float) -> None:
        """The obstacles known now: circles (north_m, east_m, radius_m) [m], local NED, kept
        ``margin_m`` [m] clear of their edges; the approach line ends short of them. A line
        clear for less than ``final_m`` makes the next step fail (module docstring)."""
        self._circles = circles
        self._margin_m = margin_m
        line_m, blocker = clear_line_m(self.berth, self.params.line_m, circles, margin_m)
        if line_m != self._line_m:
            self._line_m = line_m
            self._entry = self._entry_at(line_m)
        self._blocked = ""
        if blocker is not None and line_m < self.params.final_m:
            self._blocked = (
                f"approach line blocked by an obstacle at {blocker[0]:.0f},{blocker[1]:.0f} m "
                f"r {blocker[2]:.1f} m, {line_m:.1f} m before the berth"
            )

    def _near_obstacle(self, north_m: float, east_m: float) -> bool:
        """The boat is within the margin of an obstacle's edge."""
        return any(
            math.hypot(north_m - n, east_m - e) - r < self._margin_m for n, e, r in self._circles
        )

    def camera_fix(self, t_s: float) -> None:
        """The dock camera saw the markers at ``t_s`` [s]."""
        self._last_fix_s = t_s
        self._unseen_s = 0.0

    @property
    def active(self) -> bool:
        """False once FAILED."""
        return self.phase is not DockPhase.FAILED

    # ------------------------------------------------------------------ the step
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
        """
        p = self.params
        s, e = self.line_coordinates(north_m, east_m)
        to_go = -s
        heading_error = ssa(psi_rad - self.berth.heading_rad)
        phase = self.phase
        # the cross-track error answers the heading with the water velocity's component
        # along the line, U_w cos(psi - psi_b); the loop is tuned for the ground's, s_dot
        u_w = u_mps if u_water_mps is None else u_water_mps
        s_dot = sog_mps * math.cos(chi_rad - self.berth.heading_rad)
        self._rho = gain_ratio(s_dot, u_w * math.cos(heading_error), p)
        if phase in (DockPhase.ALIGN, DockPhase.FINAL) and sog_mps >= CRAB_MIN_SPEED_MPS:
            # the crab angle beta = psi - chi, low-pass filtered (time constant rho CRAB_TAU_S)
            dt = max(0.0, t_s - self._crab_t)
            tau = (FINAL_CRAB_TAU_S if phase is DockPhase.FINAL else CRAB_TAU_S) * self._rho
            self._crab += min(1.0, dt / tau) * ssa(ssa(psi_rad - chi_rad) - self._crab)
        elif (
            phase is DockPhase.BACK_OFF
            and sog_mps >= CRAB_MIN_SPEED_MPS
            and math.cos(chi_rad - self.berth.heading_rad) < 0.0
        ):
            # astern along the line the track is chi = psi_b + pi: delta = psi - chi + pi
            dt = max(0.0, t_s - self._crab_t)
            tau = CRAB_TAU_S * self._rho
            delta = ssa(psi_rad - chi_rad + math.pi)
            self._crab_astern += min(1.0, dt / tau) * ssa(delta - self._crab_astern)
        self._crab_t = t_s
        if self._blocked and phase in (DockPhase.APPROACH, DockPhase.ALIGN, DockPhase.BACK_OFF):
            phase = self._go(DockPhase.FAILED, t_s)
            self.events.append(DockEvent("failed", f"Dock failed: {self._blocked}"))
            return self._references(phase, north_m, east_m, s, e, to_go, cruise_mps)
        if self._last_fix_s is not None and self._markers_expected(e, to_go, heading_error):
            self._unseen_s += max(0.0, t_s - self._step_t)
        self._step_t = t_s
        if phase is DockPhase.APPROACH:
            entry_dist = math.dist((north_m, east_m), self._entry)
            on_line = abs(e) <= p.xte_max_m and 0.0 < to_go <= self._line_m + 1.0
            if -p.stop_m < to_go <= p.final_m and not on_line:
                phase = self._check_line(t_s, e, 0.0) or phase
            elif entry_dist <= p.lookahead_m or on_line:
                phase = self._go(DockPhase.ALIGN, t_s)
        if phase is DockPhase.ALIGN and to_go <= p.final_m:
            phase = self._check_line(t_s, e, heading_error) or self._go(DockPhase.FINAL, t_s)
        if phase is DockPhase.FINAL:
            if abs(e) > p.xte_max_m or abs(heading_error) > p.heading_max_rad:
                phase = self._check_line(t_s, e, heading_error)
            elif self._markers_lost():
                phase = self._abort(t_s, f"markers lost for {self._unseen_s:.1f} s")
            elif to_go <= p.stop_m or (to_go <= 3.0 * p.stop_m and abs(u_mps) < 0.02):
                phase = self._go(DockPhase.HOLD_ON_BERTH, t_s)
        if phase in (DockPhase.ALIGN, DockPhase.FINAL):
            if sog_mps >= min(STALL_SPEED_MPS, 0.5 * p.touch_speed_mps):
                self._moving_t = t_s
            elif t_s - self._moving_t > STALL_S:
                phase = self._abort(t_s, f"stopped {to_go:.2f} m short of the berth")
        if phase is DockPhase.HOLD_ON_BERTH:
            dist = math.hypot(s, e)
            if (
                dist <= p.pos_tol_m
                and abs(heading_error) <= p.heading_tol_rad
                and (sog_mps <= p.settle_speed_mps)
            ):
                if self._settled_since is None:
                    self._settled_since = t_s
                if t_s - self._settled_since >= p.settle_s:
                    phase = self._go(DockPhase.DOCKED, t_s)
                    self.events.append(
                        DockEvent(
                            "docked",
                            f"Docked: {dist:.2f} m, {math.degrees(abs(heading_error)):.1f} deg,"
                            f" attempt {self.attempts}",
                        )
                    )
            else:
                self._settled_since = None
                if self._markers_lost():
                    phase = self._abort(t_s, f"markers lost for {self._unseen_s:.1f} s")
                elif t_s - self._phase_t > p.hold_timeout_s:
                    phase = self._abort(
                        t_s, f"not settled on the berth in {p.hold_timeout_s:g} s ({dist:.2f} m)"
                    )
        if phase is DockPhase.BACK_OFF and (
            to_go >= self._line_m or self._near_obstacle(north_m, east_m)
        ):
            if self.attempts > p.retries:
                phase = self._go(DockPhase.FAILED, t_s)
                self.events.append(DockEvent("failed", f"Dock failed: {self._abort_reason}"))
            else:
                self.attempts += 1
                self._start = (north_m, east_m)
                self._last_fix_s = None
                self._unseen_s = 0.0
                phase = self._go(DockPhase.APPROACH, t_s)
                self.events.append(DockEvent("retry", f"Dock: attempt {self.attempts}"))
        return self._references(phase, north_m, east_m, s, e, to_go, cruise_mps)

    @property
    def crab_rad(self) -> float:
        """Filtered crab angle beta = psi - chi on the approach line [rad]."""
        return self._crab

    def _references(
        self,
        phase: DockPhase,
        north_m: float,
        east_m: float,
        s: float,
        e: float,
        to_go: float,
        cruise_mps: float,
    ) -> DockCommand:
        p = self.params
        psi_b = self.berth.heading_rad
        if phase is DockPhase.APPROACH:
            a = self._start
            b = self._entry
            if math.dist(a, b) < 1e-3:
                a = (b[0] - self._c, b[1] - self._s)
            alpha = math.atan2(b[1] - a[1], b[0] - a[0])
            e_leg = -(north_m - a[0]) * math.sin(alpha) + (east_m - a[1]) * math.cos(alpha)
            chi_r = alpha + math.atan(-e_leg / p.approach_lookahead_m)  # (3.31a)
            d = math.hypot(s, e)
            u_r = surge_ramp(cruise_mps, min(p.speed_mps, cruise_mps), p.radius_m, d)
            if self.attempts > 1:
                u_r = min(u_r, p.speed_mps)  # a retry starts close in: no speeding up
            return DockCommand(ssa(chi_r), u_r, False)
        if phase in (DockPhase.ALIGN, DockPhase.FINAL):
            # Heading, not course: at walking speed the course over ground is as noisy as the
            # velocity over the speed (0.03 / 0.1 m/s: 17 deg), and the course controllers
            # answer that noise with full differential thrust, whose net forward thrust
            # (reverse is weaker) drives the boat into the quay. The heading reference is the
            # LOS course plus the crab angle learnt on the line (its course, filtered over
            # rho CRAB_TAU_S, is good where a single sample is not); the lookahead is scaled
            # by rho (module docstring: the cross-track loop).
            chi_r = psi_b + math.atan(-e / (p.lookahead_m * self._rho)) + self._crab
            # DOCK_SPEED (the crab angle into a cross current needs way on) until the last
            # SLOW_M metres, then linear to the touch speed at the berth
            u_r = p.speed_mps
            if phase is DockPhase.FINAL:
                u_r = max(p.touch_speed_mps, min(p.speed_mps, p.speed_mps * to_go / SLOW_M))
            return DockCommand(ssa(chi_r), u_r, True)
        if phase is DockPhase.BACK_OFF:
            # Astern the cross-track error answers the heading with the opposite sign,
            # e_dot = -U_w sin(psi - psi_b) + v_c: the LOS term turns the bow toward the error
            # and the current is met by delta = asin(v_c / U_w) = -beta, learnt astern from
            # the forward crab angle (module docstring), so the boat backs off along the line
            # as it approached, rather than drifting off it with the current.
            chi_r = psi_b + math.atan(e / (p.lookahead_m * self._rho)) + self._crab_astern
            return DockCommand(ssa(chi_r), -p.speed_mps, True)
        if phase is DockPhase.FAILED:
            return DockCommand(psi_b, 0.0, True)
        # HOLD_ON_BERTH, DOCKED: heading psi_b, along-line position hold aimed press_m into
        # the quay face (fender friction then holds the boat against a cross current), astern
        # when carried past the berth
        u_r = max(-p.speed_mps, min(p.speed_mps, p.hold_gain_ps * (to_go + p.press_m)))
        return DockCommand(psi_b, u_r, True)

    # ------------------------------------------------------------------ transitions
    def _go(self, phase: DockPhase, t_s: float) -> DockPhase:
        self.phase = phase
        self._phase_t = t_s
        self._moving_t = t_s
        self._settled_since = None
        return phase

    def _abort(self, t_s: float, reason: str) -> DockPhase:
        self._abort_reason = reason
        self._crab_astern = -self._crab
        self.events.append(DockEvent("abort", f"Dock abort: {reason}"))
        return self._go(DockPhase.BACK_OFF, t_s)

    def _check_line(self, t_s: float, e: float, heading_error: float) -> DockPhase | None:
        """Abort when off the approach line close in; None when on it."""
        p = self.params
        if abs(e) > p.xte_max_m:
            return self._abort(t_s, f"{abs(e):.2f} m off the approach line")
        if abs(heading_error) > p.heading_max_rad:
            return self._abort(
                t_s, f"heading {math.degrees(abs(heading_error)):.0f} deg off the berth"
            )
        return None

    def _markers_lost(self) -> bool:
        return self._last_fix_s is not None and self._unseen_s > self.params.lost_s

    def _markers_expected(self, e: float, to_go: float, heading_error: float) -> bool:
        """True when the board should be in the camera's view: its bearing from the bow,
        from the line coordinates e, to_go [m] and the heading error [rad], inside the field
        of view less the margin."""
        bearing = math.atan2(-e, max(to_go, 0.0) + MARKER_AHEAD_M) - heading_error
        return abs(bearing) <= self.params.camera_fov_rad - VIEW_MARGIN_RAD

    def drain_events(self) -> list[DockEvent]:
        """Events since the last call, oldest first."""
        events, self.events = self.events, []
        return events
