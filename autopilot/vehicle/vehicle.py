"""The boat's brain as a pure core: modes, arming, failsafes, mission execution, control.

Inputs come only as calls (sensor samples, commands from the node) with simulated time taken
from the samples; outputs are propeller commands and a queue of events for the node to turn
into MAVLink (STATUSTEXT, MISSION_ITEM_REACHED, MISSION_CURRENT). No clock, socket or global.

Modes (ArduPilot Rover numbering, see ``autopilot.vehicle.modes``):

- MANUAL: MANUAL_CONTROL sticks drive the propellers (x = forward, r = yaw); no input for
  ``MANUAL_TIMEOUT_S`` of simulated time stops them.
- HOLD: propellers stopped (ArduPilot Rover's HOLD for a boat without a motor brake); after
  a navigation failsafe the boat heads into the estimated current at low thrust (below).
- LOITER: hold position against the current around the point where it was entered
  (``autopilot.vehicle.loiter``, ArduPilot Rover's mode_loiter.cpp, LOIT_RADIUS).
- AUTO: fly the MISSION plan from its current item (``autopilot.vehicle.mission_runner``);
  once complete, MIS_DONE_BEHAVE says what follows (HOLD, LOITER, HOLD and disarm), except
  that a mission ending on its berth ends docked.
- GUIDED: go to a point (SET_POSITION_TARGET_GLOBAL_INT, DO_REPOSITION) and loiter there.
- RTL: go home and loiter there (as ArduPilot Rover boats do, the mode stays RTL or GUIDED
  while the boat loiters at the destination).
- DOCK: dock on the mission's berth (its NAV_LAND) from where the boat is
  (``autopilot.docking.maneuver``). AUTO enters the same manoeuvre when the berth leg starts;
  the mode then stays AUTO.

Obstacle avoidance (``autopilot.avoidance``) stays in AUTO: radar scans and the fence feed its
map, its checks run on the step every ``check_period_s`` of simulated time (never while
nothing is known, so that a flight without obstacles runs exactly the code it always ran),
and a replan replaces the *active* route (guidance's waypoints) while the uploaded mission and
MISSION_CURRENT stay as they are. A fence breach holds the boat (FENCE_ACTION).

Failsafes: the navigation filter losing trust (FS_EKF_ACTION) and the ground station falling
silent for FS_GCS_TIMEOUT seconds of *link* time (FS_GCS_ENABLE, FS_ACTION). Link time is the
shell's monotonic clock: a GCS heartbeat arrives once a wall-clock second whatever the
simulation speed, so simulated time would trip the failsafe at any speed-up. The navigation
failsafe is checked on the step, in simulated time (the filter's clock). While navigation is
not trusted the boat does not stop dead: HOLD heads into the current estimated while it was
trusted (``autopilot.navigation.water_current``) at its speed through the water, at most
UNTRUSTED_SPEED_MAX_MPS, taken from the surge model (4.8) rather than the dead-reckoned
velocity; without an estimate yet it keeps the heading it had at zero surge speed over
ground. When a failsafe clears, FS_CLEAR_ACTION chooses LOITER where the boat is, or AUTO
from the mission item it was flying to. A failsafe after which the mission will not resume
(FS_CLEAR_ACTION = LOITER) says so once, in a STATUSTEXT starting with
``autopilot.vehicle.modes.MISSION_STOPPED`` (``Dock failed: ...`` is the other end of a
mission short of its goal); so does an AUTO mission that the obstacle avoidance holds (no
path, or a fence breach with FENCE_ACTION = HOLD). A ground station's run ends on either.

The plant link (FS_PLANT_TIMEOUT, checked by the node on the link clock): a plant that sends
no sensor step for that long, while it is not waiting for our answer, is reported lost
(HEARTBEAT CRITICAL) and reported regained when its steps come back; nothing is commanded
meanwhile, as nothing asks (a lockstep plant stands still, a real-time one zeroes its thrust
once the commands go stale). A plant whose time goes back after that has restarted: a new
world, in which the filter's estimate is stale. The filter is reset and the boat holds
(propellers stopped) until navigation is ready again on the new plant's data; then
FS_CLEAR_ACTION acts, as for the other failsafes.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from enum import Enum, IntEnum
from typing import NamedTuple

import numpy as np

from autopilot.avoidance.obstacle_avoidance import (
    MOVING_CIRCLE_COLUMNS,
    ObstacleAvoidance,
    warm_up,
)
from autopilot.avoidance.replanner import Replan
from autopilot.control.control_loop import ControlLoop, ControlOutput
from autopilot.control.design import ControllerInputError
from autopilot.docking.handover import approach_clear
from autopilot.docking.maneuver import Berth, DockingManeuver, DockPhase
from autopilot.guidance.los import LosGuidance, LosOutput, PathError
from autopilot.navigation.berth_fix import berth_fix, is_consistent
from autopilot.navigation.estimator import NavigationFilter
from autopilot.navigation.measurements import AttitudeSample, GnssSample, ImuSample
from autopilot.navigation.water_current import CurrentEstimator
from autopilot.vehicle.configuration import (
    AutopilotConfiguration,
    VesselModel,
    build_configuration,
)
from autopilot.vehicle.fence_geometry import fence_in_ned
from autopilot.vehicle.loiter import LoiterPoint, loiter_reference
from autopilot.vehicle.mission_items import (
    MAV_MISSION_TYPE_FENCE,
    MissionPlan,
    MissionRejected,
    resolve_set_current,
)
from autopilot.vehicle.mission_runner import (
    MissionRunError,
    Origin,
    Target,
    first_nav_seq,
    route_from,
)
from autopilot.vehicle.modes import MISSION_STOPPED, Mode
from autopilot.vehicle.parameters import ParameterTable
from autopilot.vehicle.path_following import (
    BAD_POSITION,
    F_ALONG,
    F_CHI_D,
    F_CHI_R,
    F_D_FINAL,
    F_D_WAYPOINT,
    F_E,
    F_FINAL,
    F_LEG,
    F_N1,
    F_N2,
    F_SATURATED,
    F_SIZE,
    F_TAU_1,
    F_TAU_6,
    F_U_D,
    I_CHI,
    I_DT,
    I_EAST,
    I_INV_N_MAX,
    I_INV_N_MIN_ABS,
    I_NORTH,
    I_R,
    I_SIZE,
    I_U,
    I_U_CRUISE,
    OK,
    REACHED,
    path_following_step,
    shaft_speed_to_command,
)
from plant.geodesy import geodetic_to_ned, ned_to_geodetic

# MAV_RESULT values (common.xml)
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4

# MAV_SEVERITY values
SEVERITY_CRITICAL = 2
SEVERITY_ERROR = 3
SEVERITY_WARNING = 4
SEVERITY_NOTICE = 5
SEVERITY_INFO = 6

#: Manual sticks older than this stop the propellers [s of simulated time].
MANUAL_TIMEOUT_S = 1.0
#: Heading uncertainty below which navigation is ready to arm [rad].
READY_HEADING_SIGMA_RAD = math.radians(2.0)
_STOPPED = (0.0, 0.0)
_MANUAL = Mode.MANUAL
_HOLD = Mode.HOLD

#: MIS_DONE_BEHAVE values (0 is HOLD).
DONE_LOITER, DONE_HOLD_DISARM = 1, 2

#: The current estimate is sampled this often [s of simulated time] while navigation is
#: trusted and its latest GNSS fix is younger than CURRENT_GNSS_MAX_AGE_S [s].
CURRENT_SAMPLE_S = 1.0
CURRENT_GNSS_MAX_AGE_S = 0.5
#: While navigation is not trusted the boat heads into the estimated current at its speed
#: through the water, but no faster than this [m/s]: low thrust.
UNTRUSTED_SPEED_MAX_MPS = 0.5
#: Docking approach: slower than this over ground the course is taken as the heading [m/s].
DOCK_COURSE_MIN_MPS = 0.05

#: A GNSS fix farther than this from the local NED origin [m] is refused (the far side of the
#: Earth is a broken or hostile sensor, not a boat).
GNSS_RANGE_M = 100_000.0

#: A GUIDED/RTL target closer than this is "there" [m] (the waypoint acceptance radius is used
#: when larger).
ARRIVAL_RADIUS_M = 2.0


class MissionState(IntEnum):
    """MISSION_CURRENT.mission_state (MISSION_STATE enum)."""

    UNKNOWN = 0
    NO_MISSION = 1
    NOT_STARTED = 2
    ACTIVE = 3
    PAUSED = 4
    COMPLETE = 5


class AutoPhase(Enum):
    """What AUTO is doing (:attr:`Vehicle.auto_phase`), a state machine of its own::

        ENTERING    AUTO chosen (or re-entered: new plan, new current item, arming); the
                    route is built at the next control step, from the current item (items
                    within the acceptance radius count as reached); no route -> HOLD
        ROUTE       path following (LOS guidance and the control chain in one compiled step)
                    along the mission's targets, each reached -> MISSION_ITEM_REACHED and the
                    next one; an avoidance replan -> DETOUR; the berth's leg -> BERTH_LEG;
                    the last target -> COMPLETE
        DETOUR      path following on the replanned points round the obstacles, back to
                    ROUTE (or BERTH_LEG) at the rejoin point; a detour on the berth leg ->
                    DOCKING as BERTH_LEG does; no path or a fence breach (FENCE_ACTION HOLD)
                    -> HOLD
        BERTH_LEG   path following toward the berth (NAV_LAND) until the boat is inside the
                    docking radius with a clear straight way to the approach line's entry
                    (``autopilot.docking.handover``) -> DOCKING; a replan -> DETOUR
        DOCKING     the docking manoeuvre (``autopilot.docking.maneuver``); docked ->
                    COMPLETE; failed ("Dock failed: ...") -> HOLD
        COMPLETE    MIS_DONE_BEHAVE: HOLD, LOITER at the last waypoint, or HOLD and disarm;
                    docked: AUTO holds the berth

    A failsafe, or any other mode chosen, leaves AUTO from every phase; a failsafe that
    clears with FS_CLEAR_ACTION = AUTO comes back through ENTERING at the item it left.
    """

    ENTERING = "entering"
    ROUTE = "route"
    DETOUR = "detour"
    BERTH_LEG = "berth leg"
    DOCKING = "docking"
    COMPLETE = "complete"


@dataclass(frozen=True)
class Transition:
    """How a mode change is carried out (:meth:`Vehicle._change_mode`); the module's
    ``_REQUESTED`` .. ``_SILENT`` name the six ways the vehicle changes mode.

    Attributes
    ----------
    checked : bool
        A request: refused if the mode cannot be entered, a no-op if it is the mode already.
    announce : bool
        "Mode X" STATUSTEXT when the mode changes.
    pause_mission : bool
        An ACTIVE mission left for a mode other than AUTO becomes PAUSED.
    enter : bool
        Exit of the old mode and deferred entry of the new one; False: the caller sets the
        new mode's state itself.
    """

    checked: bool = False
    announce: bool = False
    pause_mission: bool = False
    enter: bool = False


#: A mode the user asked for (DO_SET_MODE, and a fence breach's HOLD).
_REQUESTED = Transition(checked=True, announce=True, pause_mission=True, enter=True)
#: MISSION_START: AUTO, entered again from its new current item when it is AUTO already.
_STARTED = Transition(announce=True, enter=True)
#: The mode already, entered again: a new plan or current item in AUTO, arming.
_REENTER = Transition(enter=True)
#: A failsafe acting or clearing: its own STATUSTEXT names the mode; an ACTIVE mission is
#: paused by the failsafe (it keeps the item to resume), not here.
_FAILSAFE = Transition(enter=True)
#: Announced, the new mode's state set by the caller: GUIDED's target, LOITER at a finished
#: mission's last waypoint, HOLD after a failed docking (the caller pauses the mission).
_ANNOUNCED = Transition(announce=True)
#: A silent HOLD: after an AUTO or DOCK entry that found no route or berth, and at the end of
#: a mission (MIS_DONE_BEHAVE HOLD); the guidance is gone already, the avoidance keeps its
#: state, the HEARTBEAT shows the mode.
_SILENT = Transition()


class CommandResult(NamedTuple):
    """Outcome of a command: a MAV_RESULT and a text for the user ("" = nothing to say)."""

    result: int
    text: str = ""


ACCEPTED = CommandResult(MAV_RESULT_ACCEPTED)


@dataclass(frozen=True)
class StatusText:
    """A message for the user (STATUSTEXT)."""

    severity: int
    text: str


@dataclass(frozen=True)
class ItemReached:
    """A mission item was reached (MISSION_ITEM_REACHED)."""

    seq: int


@dataclass(frozen=True)
class MissionCurrentChanged:
    """The current mission item or the mission state changed (MISSION_CURRENT on change)."""


@dataclass(frozen=True)
class TimeMark:
    """Something a log reader wants to time exactly happened now (SYSTEM_TIME follows)."""


@dataclass(frozen=True)
class Replanned:
    """The active route was replanned (DEBUG_FLOAT_ARRAY "ROUTE").

    Attributes
    ----------
    number : int
        Replans so far, this one included.
    points_ne : tuple of (float, float)
        The detour to be flown [m], local NED: from the boat to its rejoin point on the
        mission's route, through the points of an earlier detour it rejoins.
    """

    number: int
    points_ne: tuple[tuple[float, float], ...]


Event = StatusText | ItemReached | MissionCurrentChanged | TimeMark | Replanned


class Vehicle:
    """Modes, arming, failsafes, mission execution and the control chain.

    Parameters
    ----------
    vessel : VesselModel
        The model the controllers are designed for.
    table : ParameterTable
        Parameter values.
    """

    def __init__(self, vessel: VesselModel, table: ParameterTable) -> None:
        self.vessel = vessel
        self.table = table
        self.config: AutopilotConfiguration = build_configuration(table, vessel)
        self.nav = NavigationFilter(self.config.navigation)
        self.loop = ControlLoop(self.config)
        self.mode = Mode.HOLD
        self.armed = False
        self.origin: Origin | None = None
        self.home: tuple[float, float, float] | None = None  # lat deg, lon deg, alt m
        self.plan = MissionPlan(0)
        self.mission_seq = 0
        self.mission_state = MissionState.NO_MISSION
        self.cruise_speed_mps = self.config.cruise_speed_mps
        self.events: list[Event] = []
        self.t_s = 0.0
        self.commands = (0.0, 0.0)
        # The compiled step leaves its outputs in _follow_out; last_los / last_output are
        # built from it only when read (telemetry rates), else they are the objects below.
        self._follow_out = np.zeros(F_SIZE)
        self._follow_in = np.zeros(I_SIZE)  # the berth ramp's inputs stay 0 (off)
        self._los_in_out = False
        self._output_in_out = False
        self._last_los: LosOutput | None = None
        self._last_output: ControlOutput | None = None
        self._los: LosGuidance | None = None
        self._route: tuple[Target, ...] = ()
        self._route_offset = 0  # path index of _route[0]
        self._docking: DockingManeuver | None = None
        self._dock_tau_1: float | None = None
        # The berth leg's target and start, flown by path following (and avoidance) until the
        # boat is inside the docking radius, then handed to the docking manoeuvre.
        self._berth_leg: tuple[Target, tuple[float, float]] | None = None
        self.rejected_berth_fixes = 0
        """Dock camera fixes not fused: too far from the estimate (berth_fix.is_consistent)."""
        self._dock_heading_mode = False
        self._manual = (0.0, 0.0, -math.inf)  # x, r in [-1, 1], time [s]
        self._engaged = False
        self._last_control_t: float | None = None
        self._init_failsafe_state()
        # LOITER's point (and RTL's and GUIDED's at their destination); None when not loitering
        self._loiter: LoiterPoint | None = None
        self._hold_heading_rad: float | None = None  # HOLD's heading in a navigation failsafe
        self.current = CurrentEstimator()
        """The ocean current, estimated while navigation is trusted (water_current)."""
        self._current_next_s = 0.0
        self._u_water_mps = 0.0  # surge through the water of the model (4.8), untrusted HOLD
        self._entering: Mode | None = None
        self._ekf_action_hold = self.config.failsafe.ekf_action_hold
        self._inv_n_max = 1.0 / vessel.thrusters.n_max
        self._inv_n_min_abs = -1.0 / vessel.thrusters.n_min
        self._follow_in[I_INV_N_MAX] = self._inv_n_max
        self._follow_in[I_INV_N_MIN_ABS] = self._inv_n_min_abs
        self._init_avoidance_state()
        #: The shell's wall clock [s] for RPLN_MS (a measurement only, never a decision).
        self.replan_timer = None
        self.replan_ms_max = 0.0

    def _init_failsafe_state(self) -> None:
        """The failsafes' state before anything is heard: none active."""
        self._gcs_last_heard_s: float | None = None
        self._gcs_failsafe = False
        self._ekf_failsafe = False
        self._failsafe_mission_seq: int | None = None  # the item AUTO was flying to, if any
        self._failsafe_mode: Mode | None = None  # the mode the latest failsafe chose
        self._plant_lost = False
        # the restart that holds the boat until navigation is ready again ("Plant restart",
        # "Navigation restart"), "" when none
        self._restart_failsafe = ""

    def _init_avoidance_state(self) -> None:
        """The avoidance and the route state it reads."""
        # the next check time [s] (inf while nothing is known), the fence plan,
        # the start of the route's first mission leg, the route index of the active target
        self.avoidance = ObstacleAvoidance(self.config.avoidance)
        self._avoid_next_s = math.inf
        self._fence_plan = MissionPlan(MAV_MISSION_TYPE_FENCE)
        self._route_index = 0

    # ------------------------------------------------------------------ configuration
    def apply_parameters(self, table: ParameterTable) -> None:
        """Reconfigure from a new parameter table (controllers re-engaged from the state)."""
        config = build_configuration(table, self.vessel)
        self.table = table
        if config.navigation != self.config.navigation:
            self.events.append(
                StatusText(SEVERITY_INFO, "Navigation noise parameters apply after restart")
            )
        self.config = config
        self.cruise_speed_mps = config.cruise_speed_mps
        self._ekf_action_hold = config.failsafe.ekf_action_hold
        self.loop = ControlLoop(config)
        self.avoidance.params = config.avoidance
        if self._los is not None:
            self._los = LosGuidance(
                self._los.waypoints, config.los, active_index=self._los.active_index
            )
        self._engaged = False

    # ------------------------------------------------------------------ sensors
    def handle_imu(self, sample: ImuSample) -> None:
        """Predict the filter with an IMU sample; the control step follows at this time."""
        nav = self.nav
        was_initialized = nav.initialized
        nav.handle_imu(sample)
        if was_initialized and not nav.initialized:
            self._navigation_restarted(self.t_s, sample.t_s)
        self.t_s = sample.t_s

    def _navigation_restarted(self, last_s: float, now_s: float) -> None:
        """The filter started again: the sensors' time jumped from ``last_s`` to ``now_s``
        [s], beyond what it dead-reckons across. The boat holds until navigation is ready
        (then FS_CLEAR_ACTION), as after a plant restart."""
        self._say(
            f"Navigation restarted: sensor time jumped from {last_s:.2f} s to {now_s:.2f} s, HOLD",
            SEVERITY_CRITICAL,
        )
        self._hold_until_navigation("Navigation restart")

    def _hold_until_navigation(self, cause: str) -> None:
        """An armed boat holds until navigation is ready again, then FS_CLEAR_ACTION acts:
        the ``cause`` failsafe ("Plant restart", "Navigation restart")."""
        if self.armed:
            self._restart_failsafe = cause
            self._failsafe_acts(Mode.HOLD, cause)

    def handle_gnss(
        self,
        t_s: float,
        lat_rad: float,
        lon_rad: float,
        alt_m: float,
        vel_ned: np.ndarray,
        heading_rad: float | None,
    ) -> bool:
        """A GNSS fix (latitude, longitude [rad], altitude [m], NED velocity [m/s], heading
        [rad] or None); the first one sets the local NED origin (and home if none). False,
        nothing done, for a fix farther than GNSS_RANGE_M from the origin."""
        if self.origin is None:
            self.origin = Origin(lat_rad, lon_rad, alt_m)
            if self.home is None:
                self.home = (math.degrees(lat_rad), math.degrees(lon_rad), alt_m)
            self._install_fence()
        o = self.origin
        north, east, down = geodetic_to_ned(lat_rad, lon_rad, alt_m, o.lat_rad, o.lon_rad, o.alt_m)
        north, east = float(north), float(east)
        if math.hypot(north, east) > GNSS_RANGE_M:
            return False
        self.nav.handle_gnss(GnssSample(t_s, north, east, float(down), vel_ned, heading_rad))
        return True

    def handle_attitude(self, sample: AttitudeSample) -> None:
        """Roll/pitch of the INS."""
        self.nav.handle_attitude(sample)

    def handle_landing_target(self, t_s: float, x_m: float, y_m: float) -> None:
        """A dock camera fix: the berth point at (x_m, y_m) [m] in the level body frame (FRD)
        at ``t_s`` [s]. While docking it corrects the filter's position
        (``autopilot.navigation.berth_fix``); otherwise there is no berth to refer it to."""
        docking = self._docking
        if docking is None or not self.nav.initialized:
            return
        b = docking.berth
        fix = berth_fix(
            (b.north_m, b.east_m),
            self.nav.psi_rad,
            self.nav.psi_sigma_rad,
            x_m,
            y_m,
            sigma0_m=self.config.dock_camera_sigma_m,
            sigma_per_m=self.config.dock_camera_sigma_per_m,
        )
        if is_consistent(fix, self.nav.north_m, self.nav.east_m, self.nav.pos_sigma_m):
            self.nav.handle_position_fix(t_s, fix.north_m, fix.east_m, fix.sigma_m)
        else:
            self.rejected_berth_fixes += 1
        docking.camera_fix(t_s)

    @property
    def docking(self) -> DockingManeuver | None:
        """The docking manoeuvre in progress (AUTO's berth leg or DOCK), None otherwise."""
        return self._docking

    # ------------------------------------------------------------------ state
    @property
    def nav_ready(self) -> bool:
        """Navigation good enough to arm: initialized, trusted, heading converged."""
        nav = self.nav
        return nav.initialized and nav.trustworthy and nav.psi_sigma_rad < READY_HEADING_SIGMA_RAD

    @property
    def lockstep_paused(self) -> bool:
        """True while simulated time should stand still (disarmed and ready).

        In lockstep the autopilot withholds its actuator answer in this state, so that ground
        station actions (upload, mode, arm) take effect at the same simulated time in every run.
        """
        return not self.armed and self.nav_ready

    @property
    def in_failsafe(self) -> bool:
        """A GCS, navigation or plant link failsafe has acted and not cleared (HEARTBEAT:
        CRITICAL)."""
        return (
            self._gcs_failsafe
            or self._ekf_failsafe
            or self._plant_lost
            or bool(self._restart_failsafe)
        )

    @property
    def last_los(self) -> LosOutput | None:
        """The guidance output of the latest step that followed a path (None before any)."""
        if self._los_in_out:
            self._last_los = self._los_from_out(())
            self._los_in_out = False
        return self._last_los

    def _los_from_out(self, reached: tuple[int, ...]) -> LosOutput:
        """The LOS part of the compiled step's output (layout ``F_*``)."""
        o = self._follow_out.tolist()
        return LosOutput(
            o[F_CHI_R], o[F_E], o[F_ALONG], o[F_D_WAYPOINT], o[F_D_FINAL], int(o[F_LEG]),
            reached, o[F_FINAL] != 0.0,
        )  # fmt: skip

    @property
    def last_output(self) -> ControlOutput | None:
        """The control chain's output of the latest step, None if it did not run."""
        if self._output_in_out:
            o = self._follow_out.tolist()
            self._last_output = ControlOutput(
                o[F_N1], o[F_N2], o[F_TAU_1], o[F_TAU_6], o[F_CHI_D], o[F_U_D],
                o[F_SATURATED] != 0.0,
            )  # fmt: skip
            self._output_in_out = False
        return self._last_output

    @property
    def auto_phase(self) -> AutoPhase | None:
        """AUTO's phase (:class:`AutoPhase`), None in any other mode."""
        if self.mode is not Mode.AUTO:
            return None
        if self.mission_state is MissionState.COMPLETE:
            return AutoPhase.COMPLETE
        if self._docking is not None:
            return AutoPhase.DOCKING
        los = self._los
        if los is None:
            return AutoPhase.ENTERING
        if los.active_index < self._route_offset:
            return AutoPhase.DETOUR
        if self._berth_leg is not None:
            return AutoPhase.BERTH_LEG
        return AutoPhase.ROUTE

    @property
    def target_ne(self) -> tuple[float, float] | None:
        """The point guidance steers to (north, east) [m], None when not following a path."""
        if self._los is None:
            return None
        return self._los.waypoints[self._los.active_index]

    def position_ne(self) -> tuple[float, float]:
        """Estimated (north, east) [m]."""
        return self.nav.north_m, self.nav.east_m

    def position_geodetic(self) -> tuple[float, float, float]:
        """Estimated latitude, longitude [deg] and altitude [m]."""
        o = self.origin
        if o is None or not self.nav.initialized:
            return (math.nan, math.nan, math.nan)
        lat, lon, alt = ned_to_geodetic(
            self.nav.north_m, self.nav.east_m, 0.0, o.lat_rad, o.lon_rad, o.alt_m
        )
        return math.degrees(float(lat)), math.degrees(float(lon)), float(alt)

    def home_ne(self) -> tuple[float, float]:
        """Home in local (north, east) [m]."""
        if self.home is None or self.origin is None:
            return self.position_ne()
        return self.origin.to_ned(self.home[0], self.home[1])

    @property
    def active_target_seq(self) -> int:
        """Sequence number of the item being flown to (MISSION_CURRENT.seq)."""
        return self.mission_seq

    def _say(self, text: str, severity: int = SEVERITY_INFO) -> None:
        self.events.append(StatusText(severity, text))

    def drain_events(self) -> list[Event]:
        """Events since the last call, oldest first."""
        events, self.events = self.events, []
        return events

    # ------------------------------------------------------------------ plans
    def set_plan(self, plan: MissionPlan) -> None:
        """Install a new MISSION plan (after an accepted upload or at start-up)."""
        self.plan = plan
        first = first_nav_seq(plan)
        self.mission_seq = first if first is not None else 0
        self.mission_state = (
            MissionState.NOT_STARTED if first is not None else MissionState.NO_MISSION
        )
        self.events.append(MissionCurrentChanged())
        if self.mode is Mode.AUTO and self.armed:
            self._change_mode(Mode.AUTO, _REENTER)

    # ------------------------------------------------------------------ commands
    def arm(self, *, force: bool = False) -> CommandResult:
        """Arm (ARMING_CHECK and navigation readiness unless forced)."""
        if self.armed:
            return ACCEPTED
        if not force and self.config.failsafe.arming_check and not self.nav_ready:
            return CommandResult(
                MAV_RESULT_TEMPORARILY_REJECTED, "PreArm: navigation not ready (no trusted fix)"
            )
        if not force and not self.nav.initialized:
            return CommandResult(MAV_RESULT_TEMPORARILY_REJECTED, "PreArm: no GNSS fix yet")
        if not force and self.nav.initialized:
            reason = self.avoidance.fence_violation(*self.position_ne())
            if reason:
                return CommandResult(MAV_RESULT_DENIED, f"PreArm: {reason}")
        if self.home is None:
            self.home = self.position_geodetic()
        self.armed = True
        self._gcs_failsafe = self._ekf_failsafe = False
        self._restart_failsafe = ""
        self._hold_heading_rad = self._failsafe_mission_seq = None
        self._say("Armed")
        self.events.append(TimeMark())
        self._change_mode(self.mode, _REENTER)
        return ACCEPTED

    def disarm(self, *, force: bool = False) -> CommandResult:
        """Disarm: propellers stop."""
        if not self.armed:
            return ACCEPTED
        self.armed = False
        self._engaged = False
        self.commands = (0.0, 0.0)
        self._say("Disarmed")
        self.events.append(TimeMark())
        return ACCEPTED

    def set_mode(self, mode: Mode) -> CommandResult:
        """Change mode. AUTO needs a mission; GUIDED is entered by a target command."""
        return self._change_mode(mode, _REQUESTED)

    def mission_start(self, first: int = 0, last: int = 0) -> CommandResult:
        """MAV_CMD_MISSION_START: AUTO from ``first`` (0 = the first item)."""
        nav_first = first_nav_seq(self.plan)
        if nav_first is None:
            return CommandResult(MAV_RESULT_DENIED, "Mission start: no mission loaded")
        seq = nav_first
        if first > 0:
            try:
                seq = resolve_set_current(self.plan, int(first))
            except MissionRejected as err:
                return CommandResult(MAV_RESULT_DENIED, f"Mission start: {err}")
        self.mission_seq = seq
        self.mission_state = MissionState.NOT_STARTED
        self.events.append(MissionCurrentChanged())
        self._change_mode(Mode.AUTO, _STARTED)
        return ACCEPTED

    def set_mission_current(self, seq: int) -> CommandResult:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT."""
        try:
            resolved = resolve_set_current(self.plan, int(seq))
        except MissionRejected as err:
            return CommandResult(MAV_RESULT_DENIED, f"Set mission current: {err}")
        self.mission_seq = resolved
        if self.mission_state is MissionState.COMPLETE:
            self.mission_state = MissionState.NOT_STARTED
        self.events.append(MissionCurrentChanged())
        if self.mode is Mode.AUTO and self.armed:
            self._change_mode(Mode.AUTO, _REENTER)
        return ACCEPTED

    def change_speed(self, speed_mps: float) -> CommandResult:
        """DO_CHANGE_SPEED: new cruise speed [m/s]; -1 or 0 = unchanged."""
        if speed_mps in (-1.0, 0.0) or math.isnan(speed_mps):
            return ACCEPTED
        spec = self.table.spec("WP_SPEED")
        if not spec.minimum <= speed_mps <= spec.maximum:
            return CommandResult(
                MAV_RESULT_DENIED,
                f"Change speed: {speed_mps:.2f} m/s outside {spec.minimum}..{spec.maximum} m/s",
            )
        self.cruise_speed_mps = float(speed_mps)
        self._say(f"Speed {speed_mps:.2f} m/s")
        return ACCEPTED

    def set_home(self, lat_deg: float, lon_deg: float, alt_m: float) -> CommandResult:
        """DO_SET_HOME at a position [deg, deg, m]."""
        if not (-90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0):
            return CommandResult(MAV_RESULT_DENIED, "Set home: latitude/longitude out of range")
        if not math.isfinite(alt_m):
            return CommandResult(MAV_RESULT_DENIED, "Set home: altitude is not a number")
        self.home = (float(lat_deg), float(lon_deg), float(alt_m))
        self._say("Home set")
        return ACCEPTED

    def set_home_here(self) -> CommandResult:
        """DO_SET_HOME at the current position."""
        if not self.nav.initialized:
            return CommandResult(MAV_RESULT_TEMPORARILY_REJECTED, "Set home: no position yet")
        return self.set_home(*self.position_geodetic())

    def go_to(
        self, lat_deg: float, lon_deg: float, speed_mps: float | None = None
    ) -> CommandResult:
        """GUIDED to a point (SET_POSITION_TARGET_GLOBAL_INT, DO_REPOSITION)."""
        if not (-90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0):
            return CommandResult(MAV_RESULT_DENIED, "Guided: latitude/longitude out of range")
        if self.origin is None or not self.nav.initialized:
            return CommandResult(MAV_RESULT_TEMPORARILY_REJECTED, "Guided: no position yet")
        if speed_mps is not None and speed_mps > 0.0:
            result = self.change_speed(speed_mps)
            if result.result != MAV_RESULT_ACCEPTED:
                return result
        target = self.origin.to_ned(lat_deg, lon_deg)
        self._change_mode(Mode.GUIDED, _ANNOUNCED)
        self._go_point(target)
        return ACCEPTED

    def manual_input(self, x: float, r: float) -> None:
        """MANUAL_CONTROL sticks: x forward, r yaw, each in [-1, 1]."""
        self._manual = (max(-1.0, min(1.0, x)), max(-1.0, min(1.0, r)), self.t_s)

    def gcs_heard(self, link_time_s: float) -> None:
        """A heartbeat from the ground station (link clock [s])."""
        self._gcs_last_heard_s = link_time_s
        if self._gcs_failsafe:
            self._gcs_failsafe = False
            self._failsafe_cleared("GCS link regained")

    def check_link(self, link_time_s: float) -> None:
        """GCS failsafe check on the link clock (called by the node's timer)."""
        if (
            not self.armed
            or not self.config.failsafe.gcs_enabled
            or self._gcs_last_heard_s is None
            or self._gcs_failsafe
        ):
            return
        if link_time_s - self._gcs_last_heard_s > self.config.failsafe.gcs_timeout_s:
            self._gcs_failsafe = True
            action = Mode.RTL if self.config.failsafe.gcs_action_rtl else Mode.HOLD
            self._say(f"GCS failsafe: no heartbeat, {action.name}", SEVERITY_CRITICAL)
            self._failsafe_acts(action, "GCS")

    def plant_lost(self, silent_s: float) -> None:
        """The node heard no sensor step for ``silent_s`` [s of link clock] (FS_PLANT_TIMEOUT)."""
        if not self._plant_lost:
            self._plant_lost = True
            self._say(f"Plant link lost: no sensor data for {silent_s:.1f} s", SEVERITY_CRITICAL)

    def plant_regained(self) -> None:
        """Sensor steps again, the plant's time going on: the same plant, nothing is stale."""
        if self._plant_lost:
            self._plant_lost = False
            if self._failsafe_mode is not None:
                self._failsafe_cleared("Plant link regained")
            else:
                self._say("Plant link regained", SEVERITY_NOTICE)

    def plant_restarted(self, last_s: float, now_s: float) -> None:
        """A lost plant is back with its time gone back from ``last_s`` to ``now_s`` [s]: a
        new world. The filter starts again from the new plant's data and the boat holds
        until navigation is ready (then FS_CLEAR_ACTION)."""
        self._plant_lost = False
        self.nav = NavigationFilter(self.config.navigation)
        self.current.reset()
        self._current_next_s = 0.0
        self._last_control_t = None
        self._hold_heading_rad = None
        self._manual = (0.0, 0.0, -math.inf)
        if math.isfinite(self._avoid_next_s):
            self._avoid_next_s = 0.0
        self._say(
            f"Plant restarted: time went back from {last_s:.2f} s to {now_s:.2f} s; "
            "navigation reset, HOLD",
            SEVERITY_CRITICAL,
        )
        self._hold_until_navigation("Plant restart")

    def _failsafe_acts(self, action: Mode, cause: str) -> None:
        """The ``cause`` failsafe ("EKF", "GCS") switches to ``action``: the mission item AUTO
        was flying to is kept for FS_CLEAR_ACTION, and a mission that will not resume says so
        (MISSION_STOPPED)."""
        if self._failsafe_mission_seq is None and self.mission_state is MissionState.ACTIVE:
            self._failsafe_mission_seq = self.mission_seq
            self.mission_state = MissionState.PAUSED
            self.events.append(MissionCurrentChanged())
            if not self.config.failsafe.clear_resume:
                self._say(
                    f"{MISSION_STOPPED} {cause} failsafe, {action.name}; FS_CLEAR_ACTION"
                    " is LOITER, the mission will not resume",
                    SEVERITY_CRITICAL,
                )
        self._failsafe_mode = action
        self._change_mode(action, _FAILSAFE)

    def _ekf_failsafe_cleared(self) -> None:
        self._ekf_failsafe = False
        self._hold_heading_rad = None
        self._failsafe_cleared("EKF failsafe cleared: position trusted")

    def _failsafe_cleared(self, text: str) -> None:
        """A failsafe has cleared: once none is left, FS_CLEAR_ACTION acts if the boat is still
        in the mode the failsafe chose (a mode the user chose meanwhile stays)."""
        if self.in_failsafe or self.mode is not self._failsafe_mode:
            self._say(text, SEVERITY_NOTICE)
            if not self.in_failsafe:
                self._failsafe_mission_seq = self._failsafe_mode = None
            return
        seq, self._failsafe_mission_seq = self._failsafe_mission_seq, None
        self._failsafe_mode = None
        if self.config.failsafe.clear_resume and seq is not None:
            self._say(f"{text}, resuming AUTO at item {seq}", SEVERITY_NOTICE)
            self.mission_seq = seq
            self._change_mode(Mode.AUTO, _FAILSAFE)
        else:
            self._say(f"{text}, LOITER", SEVERITY_NOTICE)
            self._change_mode(Mode.LOITER, _FAILSAFE)

    # ------------------------------------------------------------------ mode logic
    def _change_mode(self, mode: Mode, how: Transition) -> CommandResult:
        """The one place the mode changes: to ``mode``, the way ``how`` says.

        In this order: the checks of a requested mode (refused: nothing changes; the mode
        it already is: accepted, nothing changes), the mode, its "Mode X" STATUSTEXT if it
        changed, a mission ACTIVE left for a mode other than AUTO marked PAUSED, then the
        exit of the old mode (its guidance, docking, loiter point and avoidance state
        dropped) and the entry of the new one, deferred to the next control step (armed
        only). A transition without ``how.enter`` leaves the old state to the caller, which
        sets the new mode's own (GUIDED's target, a loiter point, a stop); see
        :class:`Transition` for which transition skips what.
        """
        if how.checked:
            refusal = self._mode_refusal(mode)
            if refusal is not None:
                return refusal
            if mode is self.mode:
                return ACCEPTED
        changed = mode is not self.mode
        self.mode = mode
        if how.announce and changed:
            self._say(f"Mode {mode.name}")
        if (
            how.pause_mission
            and mode is not Mode.AUTO
            and self.mission_state is MissionState.ACTIVE
        ):
            self.mission_state = MissionState.PAUSED
            self.events.append(MissionCurrentChanged())
        if how.enter:
            self._exit_mode()
            # The new mode's route is built at the next control step, from the estimate of that
            # step: a command's effect then does not depend on when between two steps it arrived.
            self._entering = mode if self.armed else None
            self.avoidance.reset()
        return ACCEPTED

    def _mode_refusal(self, mode: Mode) -> CommandResult | None:
        """Why a requested ``mode`` cannot be entered, None if it can: AUTO needs a mission,
        DOCK a berth."""
        if mode is Mode.AUTO and first_nav_seq(self.plan) is None:
            return CommandResult(MAV_RESULT_FAILED, "AUTO: no mission loaded")
        if mode is Mode.DOCK and self._plan_berth() is None:
            return CommandResult(
                MAV_RESULT_FAILED, "DOCK: no berth (NAV_LAND) in the mission, or no position"
            )
        return None

    def _exit_mode(self) -> None:
        """Drop the state of the mode being left: guidance, docking, berth leg, loiter point,
        and the chain's engagement."""
        self._engaged = False
        self._los = None
        self._docking = None
        self._berth_leg = None
        self._loiter = None

    def _enter_now(self) -> None:
        """The deferred entry of the mode (at the control step after the transition)."""
        mode, self._entering = self._entering, None
        if mode is Mode.AUTO:
            self._start_route()
        elif mode is Mode.RTL:
            self._go_point(self.home_ne())
        elif mode is Mode.LOITER:
            self._start_loiter(self.position_ne())
        elif mode is Mode.DOCK:
            target = self._plan_berth()
            if target is None:
                self._say("DOCK: no berth (NAV_LAND) in the mission", SEVERITY_WARNING)
                self._change_mode(Mode.HOLD, _SILENT)
                return
            self.mission_seq = target.seq
            self.mission_state = MissionState.ACTIVE
            self.events.append(MissionCurrentChanged())
            self._begin_docking(target, self.position_ne())

    def _start_route(self) -> None:
        if self.mission_state is MissionState.COMPLETE:
            first = first_nav_seq(self.plan)
            self.mission_seq = first if first is not None else 0
        if not self.nav.initialized or self.origin is None:
            return
        try:
            route = route_from(self.plan, self.mission_seq, self.origin, self.home_ne())
        except MissionRunError as err:
            self._say(f"Mission: {err}", SEVERITY_WARNING)
            self._change_mode(Mode.HOLD, _SILENT)
            return
        here = self.position_ne()
        radius = self.config.los.acceptance_radius_m
        points = [(t.north_m, t.east_m) for t in route]
        reached_at_start: list[Target] = []
        while len(points) > 1 and math.dist(here, points[0]) <= radius:
            reached_at_start.append(route[0])
            route = route[1:]
            points = points[1:]
        if reached_at_start:
            last = reached_at_start[-1]
            path = [(last.north_m, last.east_m), *points]
        else:
            path = [here, *points]
        if math.dist(path[0], path[1]) < 1e-3:
            # A repeated waypoint would be a zero-length leg (LOS refuses it): steer from
            # where the boat is, or, if it is on the target too, from 1 m south of it.
            path[0] = here if math.dist(here, path[1]) >= 1e-3 else (path[1][0] - 1.0, path[1][1])
        self._route = route
        self._route_offset = 1
        self._los = LosGuidance(path, self.config.los)
        self.mission_state = MissionState.ACTIVE
        self.events.append(TimeMark())
        for target in reached_at_start:
            self.events.append(ItemReached(target.seq))
        self._activate(0)

    def _activate(self, index: int) -> None:
        target = self._route[index]
        if target.speed_mps is not None:
            self.cruise_speed_mps = target.speed_mps
        self._route_index = index
        self.mission_seq = target.seq
        self.events.append(MissionCurrentChanged())
        self._berth_leg = None
        if target.berth and self.mode is Mode.AUTO:
            self._berth_leg = (target, self._berth_leg_start(index))

    def _berth_leg_start(self, index: int) -> tuple[float, float]:
        """Where the berth leg of ``_route[index]`` starts (north, east) [m]: the mission's
        waypoint before the berth, also after an avoidance replan whose route begins at the
        berth (a berth without a heading is approached along that leg, not from wherever the
        boat was when it replanned); the boat's position if the berth is the first target."""
        if index > 0:
            previous = self._route[index - 1]
            return (previous.north_m, previous.east_m)
        first = first_nav_seq(self.plan)
        if first is not None and self.origin is not None:
            try:
                mission = route_from(self.plan, first, self.origin, self.home_ne())
            except MissionRunError:
                mission = []
            seqs = [t.seq for t in mission]
            k = seqs.index(self._route[index].seq) if self._route[index].seq in seqs else 0
            if k > 0:
                return (mission[k - 1].north_m, mission[k - 1].east_m)
        return self.position_ne()

    @property
    def docking_radius_ne(self) -> tuple[float, float, float] | None:
        """On a berth leg: the berth (north_m, east_m) [m], local NED, and the radius [m]
        inside which the leg becomes the docking manoeuvre (:meth:`_docking_due`); else None."""
        if self._berth_leg is None:
            return None
        target = self._berth_leg[0]
        radius = max(self.config.docking.radius_m, self.config.los.acceptance_radius_m + 1.0)
        return target.north_m, target.east_m, radius

    def _docking_due(self) -> bool:
        """The berth leg becomes the docking manoeuvre inside the docking radius (at least one
        acceptance radius beyond the waypoint's, so that path following never reaches the berth
        itself), once the straight way from the boat to the approach line's entry is clear:
        also in the middle of an avoidance detour, whose rejoin point can lie past the entry
        (``autopilot.docking.handover``)."""
        north, east, radius = self.docking_radius_ne
        if math.dist(self.position_ne(), (north, east)) > radius:
            return False
        target, start = self._berth_leg
        return self._approach_clear(
            self._berth(target, start), self.config.avoidance.replan.check_margin_m
        )

    def _approach_clear(self, berth: Berth, margin_m: float) -> bool:
        """The straight way from the boat to the approach line's entry of ``berth`` keeps
        ``margin_m`` [m] from every known obstacle's edge (``autopilot.docking.handover``)."""
        m = self.avoidance.map
        if m.empty:
            return True
        return approach_clear(
            self.position_ne(), berth, self.config.docking.line_m,
            m.circles(self.t_s).take(MOVING_CIRCLE_COLUMNS, axis=1), self.cruise_speed_mps,
            self.config.avoidance.replan.plan_margin_m, margin_m, m.exclusion_polygons,
            m.inclusion_polygons,
        )  # fmt: skip

    def _approach_blocked(self) -> bool:
        """In AUTO, the docking's APPROACH has its straight way to the approach line blocked
        by an obstacle seen since it began: within the replan margin, as a detour is planned
        again, below the clearance the handover asks, so that the two do not alternate."""
        docking = self._docking
        return (
            docking is not None
            and self.mode is Mode.AUTO
            and docking.phase is DockPhase.APPROACH
            and bool(self._route)
            and not self._approach_clear(
                docking.berth, self.config.avoidance.replan.replan_margin_m
            )
        )

    def _resume_berth_leg(self) -> None:
        """Path following takes the berth leg back from a blocked APPROACH: its avoidance
        plans round the obstacle, and the docking takes over again once the straight way to
        the approach line is clear (:meth:`_docking_due`)."""
        self._docking = None
        self._engaged = False
        self._fly_route(self._route[self._route_index :], [self.position_ne()])
        self._say("Dock: way to the approach line blocked, avoiding", SEVERITY_WARNING)

    @property
    def _dock_margin_m(self) -> float:
        """Clearance the docking keeps from obstacle edges [m]: the avoidance's plan margin
        (half width + safety)."""
        return self.config.avoidance.replan.plan_margin_m

    @staticmethod
    def _berth(target: Target, start: tuple[float, float]) -> Berth:
        """The berth of ``target``; one without a heading (NAV_LAND param4 NaN) is approached
        along the line from ``start`` (north, east) [m]."""
        heading = target.heading_rad
        if heading is None:
            heading = math.atan2(target.east_m - start[1], target.north_m - start[0])
        return Berth(target.seq, target.north_m, target.east_m, heading)

    def _plan_berth(self) -> Target | None:
        """The berth of the stored mission (its first NAV_LAND) in local NED, None if it has
        none or there is no position yet."""
        first = first_nav_seq(self.plan)
        if first is None or self.origin is None:
            return None
        try:
            route = route_from(self.plan, first, self.origin, self.home_ne())
        except MissionRunError:
            return None
        return route[-1] if route[-1].berth else None

    def _dock_berth_leg(self) -> None:
        """The berth leg path following flew becomes the docking manoeuvre: a detour handed
        over ends with it, the docking keeping its own clearance."""
        target, start = self._berth_leg
        self._berth_leg = None
        self.avoidance.reset()
        self._begin_docking(target, start)

    def _begin_docking(self, target: Target, start: tuple[float, float]) -> None:
        """Hand the boat to the docking manoeuvre for the berth ``target``; a berth without
        a heading (NAV_LAND param4 NaN) is approached along the line from ``start``."""
        berth = self._berth(target, start)
        self._docking = DockingManeuver(berth, self.config.docking, self.position_ne(), self.t_s)
        self._dock_tau_1 = None
        self._los = None
        self._engaged = False
        self._say(f"Dock: approaching berth {target.seq}")

    def _go_point(self, target: tuple[float, float]) -> None:
        here = self.position_ne()
        self._route = ()
        self._docking = None
        self._berth_leg = None
        self._loiter = None
        self._engaged = False
        if math.dist(here, target) < max(ARRIVAL_RADIUS_M, 1e-3):
            self._los = None
            self._start_loiter(target)
            return
        self._los = LosGuidance([here, target], self.config.los)

    def _finish_mission(self, last_ne: tuple[float, float] | None = None) -> None:
        """Mission complete at its last waypoint ``last_ne`` (north, east) [m]: MIS_DONE_BEHAVE
        says HOLD or LOITER there; None: docked, the boat keeps holding its berth in its mode."""
        self.mission_state = MissionState.COMPLETE
        self.events.append(MissionCurrentChanged())
        self._say("Mission complete")
        self.events.append(TimeMark())
        behave = self.config.failsafe.mission_done
        if last_ne is not None:
            self._los = None
            if behave == DONE_LOITER:
                self._change_mode(Mode.LOITER, _ANNOUNCED)
                self._start_loiter(last_ne)
            else:
                self._change_mode(Mode.HOLD, _SILENT)
        if behave == DONE_HOLD_DISARM:
            self.disarm()

    def _start_loiter(self, point_ne: tuple[float, float]) -> None:
        """Loiter at ``point_ne`` (north, east) [m], holding the present heading inside the
        radius; the chain is engaged afresh on the heading."""
        self._loiter = LoiterPoint(float(point_ne[0]), float(point_ne[1]), self.nav.psi_rad)
        self._engaged = False

    # ------------------------------------------------------------------ the step
    def control_step(self) -> tuple[float, float]:
        """Propeller commands in [-1, 1] (left, right) for the latest sensor time.

        Raises
        ------
        autopilot.guidance.los.PathError
            If the estimated position is not finite.
        autopilot.control.design.ControllerInputError
            If the estimated course, yaw rate or speed is not finite.
        """
        # The 50 Hz path: locals instead of repeated attribute and enum lookups, and guidance
        # + chain in one compiled call (autopilot.vehicle.path_following).
        t = self.t_s
        last = self._last_control_t
        dt = 0.0 if last is None or not t > last else t - last
        self._last_control_t = t
        if t >= self._current_next_s:
            self._sample_current(t)
        self._output_in_out = False
        self._last_output = None
        nav = self.nav
        if not self.armed or not nav.initialized:
            self.commands = _STOPPED
            return _STOPPED
        if self._restart_failsafe:
            if not self.nav_ready:
                self.commands = _STOPPED
                return _STOPPED
            restart, self._restart_failsafe = self._restart_failsafe, ""
            self._failsafe_cleared(f"{restart} failsafe cleared: navigation ready")
        if self._entering is not None:
            self._enter_now()
        if t >= self._avoid_next_s:
            self._avoidance_check(t)
        mode = self.mode
        if mode is _MANUAL:
            return self._manual_step(t)
        if self._ekf_failsafe and nav.trustworthy:
            self._ekf_failsafe_cleared()
            mode = self.mode
            if self._entering is not None:
                self._enter_now()
        docking = self._docking
        loiter = self._loiter
        if mode is _HOLD:
            if self._hold_heading_rad is not None:
                return self._untrusted_step(dt)
            self.commands = _STOPPED
            return _STOPPED
        if self._los is None and docking is None and loiter is None:
            self.commands = _STOPPED
            return _STOPPED
        if self._ekf_action_hold and not nav.trustworthy:
            return self._ekf_failsafe_step(dt)
        if loiter is not None:
            return self._loiter_step(loiter, dt)
        if docking is None and self._berth_leg is not None and self._docking_due():
            self._dock_berth_leg()
            docking = self._docking
        if docking is not None:
            return self._docking_step(docking, dt)
        return self._follow_path(self._los, dt)

    def _ekf_failsafe_step(self, dt: float) -> tuple[float, float]:
        """Navigation not trusted (FS_EKF_ACTION HOLD): the failsafe acts once, and the boat
        heads into the estimated current (:meth:`_untrusted_step`), also in a mode chosen
        during the failsafe, until navigation is trusted again."""
        if not self._ekf_failsafe:
            nav = self.nav
            self._ekf_failsafe = True
            self._say("EKF failsafe: position not trustworthy, HOLD", SEVERITY_CRITICAL)
            self._hold_heading_rad = nav.psi_rad
            # surge through the water: over ground minus the current's part along the bow
            vc_n, vc_e = self.current.velocity_ne
            c, s = math.cos(nav.psi_rad), math.sin(nav.psi_rad)
            self._u_water_mps = nav.u_mps - (c * vc_n + s * vc_e)
            self._failsafe_acts(Mode.HOLD, "EKF")
        return self._untrusted_step(dt)

    def _manual_step(self, t: float) -> tuple[float, float]:
        """MANUAL: the sticks mixed to the two propellers, stopped once they are older than
        MANUAL_TIMEOUT_S at ``t`` [s]."""
        x, r, t_in = self._manual
        if t - t_in > MANUAL_TIMEOUT_S:
            x = r = 0.0
        self.commands = (max(-1.0, min(1.0, x + r)), max(-1.0, min(1.0, x - r)))
        return self.commands

    def _follow_path(self, follower: LosGuidance, dt: float) -> tuple[float, float]:
        """Path following on ``follower``: LOS guidance and the control chain in one compiled
        step (inputs and outputs in the ``I_*`` / ``F_*`` layouts of
        ``autopilot.vehicle.path_following``); a step that reaches a waypoint is finished in
        Python (:meth:`_finish_reached_step`)."""
        nav = self.nav
        chi, r, u = nav.chi_rad, nav.r_radps, nav.u_mps
        north, east = nav.north_m, nav.east_m
        loop = self.loop
        if not self._engaged:
            loop.engage(chi, r, u)
            self._engaged = True
        los_b, legs = follower.kernel_arrays
        u_cruise = self.cruise_speed_mps
        # the kernel's berth ramp stays off (I_BERTH = 0): a berth leg is flown by the docking
        # manoeuvre
        inp = self._follow_in
        inp[I_NORTH] = north
        inp[I_EAST] = east
        inp[I_CHI] = chi
        inp[I_R] = r
        inp[I_U] = u
        inp[I_U_CRUISE] = u_cruise
        inp[I_DT] = dt
        status, c1, c2 = path_following_step(los_b, legs, loop.buffer, inp, self._follow_out)
        if status == OK:
            self._los_in_out = self._output_in_out = True
            self.commands = commands = (c1, c2)
            return commands
        if status == REACHED:
            return self._finish_reached_step(follower, chi, r, u, dt)
        if status == BAD_POSITION:
            raise PathError(
                f"Vehicle.control_step: position must be finite and dt >= 0, got "
                f"({north!r}, {east!r}), dt={dt!r}"
            )
        raise ControllerInputError(
            f"Vehicle.control_step: chi={chi!r}, r={r!r}, u={u!r}, cruise speed "
            f"{u_cruise!r} must be finite"
        )

    def _docking_step(self, docking: DockingManeuver, dt: float) -> tuple[float, float]:
        """A step of the docking manoeuvre: its references through the control chain, its
        events to the user and the mission."""
        nav = self.nav
        # The filter's course turns into the heading below NAV's min_speed_for_course (0.2 m/s,
        # DOCK_SPEED): crabbing into a current at that speed it would jump by the crab angle,
        # so the manoeuvre (its crab angle) and the approach take the course from the velocity
        # down to DOCK_COURSE_MIN_MPS.
        psi, sog = nav.psi_rad, nav.sog_mps
        course = psi
        if sog >= DOCK_COURSE_MIN_MPS:
            course = math.atan2(nav.vel_e, nav.vel_n)
        m = self.avoidance.map
        circles = None if m.empty else m.circles(self.t_s)
        cmd = docking.step(
            self.t_s, nav.north_m, nav.east_m, psi, course, nav.u_mps, sog,
            self.cruise_speed_mps, self._water_speed_mps(), circles, self._dock_margin_m,
        )  # fmt: skip
        if docking.events:
            for event in docking.drain_events():
                if event.kind == "docked":
                    self._say(event.text)
                    self.events.append(ItemReached(docking.berth.seq))
                    self._finish_mission()
                elif event.kind == "failed":
                    self._say(event.text, SEVERITY_WARNING)
                    self._change_mode(Mode.HOLD, _ANNOUNCED)
                    self._docking = None
                    self.mission_state = MissionState.PAUSED
                    self.events.append(MissionCurrentChanged())
                    self.commands = _STOPPED
                    return _STOPPED
                else:
                    severity = SEVERITY_WARNING if event.kind == "abort" else SEVERITY_INFO
                    self._say(event.text, severity)
        # Course over ground on the way in, heading on the berth and astern.
        chi = psi if cmd.heading else course
        r, u = nav.r_radps, nav.u_mps
        if not self._engaged or cmd.heading != self._dock_heading_mode:
            self.loop.engage(chi, r, u)
            self._engaged = True
            self._dock_heading_mode = cmd.heading
        commands = self._chain_step(chi, r, u, cmd.chi_r, cmd.u_r, dt)
        self._dock_tau_1 = self._last_output.tau_1
        return commands

    def _water_speed_mps(self) -> float | None:
        """Surge speed through the water U_w [m/s] from the surge force the control chain
        asked for in the previous docking step: at a steady speed the force balances the
        hull's damping, tau_1 = d_u U_w (4.8). None before the first docking step."""
        tau_1 = self._dock_tau_1
        return None if tau_1 is None else tau_1 / self.config.surge.d_u

    def _chain_step(
        self, chi: float, r: float, u: float, chi_r: float, u_r: float, dt: float
    ) -> tuple[float, float]:
        """The control chain outside the compiled step (ControlLoop.step): its output kept for
        telemetry, the shaft speeds as HIL commands in [-1, 1]."""
        out = self.loop.step(chi, r, u, chi_r, u_r, dt)
        self._last_output = out
        inv_max, inv_min = self._inv_n_max, self._inv_n_min_abs
        self.commands = (
            shaft_speed_to_command(out.n1, inv_max, inv_min),
            shaft_speed_to_command(out.n2, inv_max, inv_min),
        )
        return self.commands

    def _sample_current(self, t: float) -> None:
        """A sample of the current estimate from the chain's surge force of the step before,
        u_r = tau_1 / d_u (4.8), while navigation is trusted and fed by GNSS."""
        self._current_next_s = t + CURRENT_SAMPLE_S
        nav = self.nav
        out = self.last_output
        if out is None or not nav.trustworthy or nav.time_since_gnss_s > CURRENT_GNSS_MAX_AGE_S:
            return
        u_r = out.tau_1 / self.config.surge.d_u
        self.current.update(t, nav.vel_n, nav.vel_e, nav.psi_rad, nav.r_radps, u_r)

    def _untrusted_step(self, dt: float) -> tuple[float, float]:
        """HOLD while navigation is not trusted: head into the estimated current and ask for
        a surge speed through the water equal to its speed (at most UNTRUSTED_SPEED_MAX_MPS),
        so that the boat stays near where it lost trust instead of drifting off. The speed
        through the water is the surge model's response to the chain's own force,
        m_u u_dot + d_u u = tau_1 (4.8), not the dead-reckoned speed, whose error grows
        without GNSS. Without a current estimate: the heading it had, at zero surge speed over
        ground (dead reckoned)."""
        current = self.current
        if not current.valid:
            return self._heading_step(self._hold_heading_rad, 0.0, dt)
        nav = self.nav
        psi, r, u = nav.psi_rad, nav.r_radps, self._u_water_mps
        psi_r = math.atan2(-math.sin(current.direction_rad), -math.cos(current.direction_rad))
        u_r = min(current.speed_mps, UNTRUSTED_SPEED_MAX_MPS)
        if not self._engaged:
            self.loop.engage(psi, r, u)
            self._engaged = True
        commands = self._chain_step(psi, r, u, psi_r, u_r, dt)
        surge = self.config.surge
        self._u_water_mps = u + dt * (self._last_output.tau_1 - surge.d_u * u) / surge.m_u
        return commands

    def _heading_step(self, psi_r: float, u_r: float, dt: float) -> tuple[float, float]:
        """The control chain steering the heading to ``psi_r`` [rad] at the surge speed over
        ground ``u_r`` [m/s] (LOITER, and HOLD in a navigation failsafe)."""
        nav = self.nav
        psi, r, u = nav.psi_rad, nav.r_radps, nav.u_mps
        if not self._engaged:
            self.loop.engage(psi, r, u)
            self._engaged = True
        return self._chain_step(psi, r, u, psi_r, u_r, dt)

    def _loiter_step(self, point: LoiterPoint, dt: float) -> tuple[float, float]:
        """A step of LOITER (``autopilot.vehicle.loiter``) at ``point``."""
        nav = self.nav
        config = self.config
        psi_r, u_r = loiter_reference(
            point,
            nav.north_m,
            nav.east_m,
            nav.psi_rad,
            radius_m=config.loiter_radius_m,
            gain_per_s=config.loiter_speed_gain,
            speed_max_mps=self.cruise_speed_mps,
        )
        if psi_r != point.heading_rad:
            self._loiter = point._replace(heading_rad=psi_r)
        return self._heading_step(psi_r, u_r, dt)

    def _finish_reached_step(
        self, follower: LosGuidance, chi: float, r: float, u: float, dt: float
    ) -> tuple[float, float]:
        """The rest of a step in which waypoints were reached: the mission logic first (it may
        change speed, berth or route, or end the mission), then the chain."""
        o = self._follow_out.tolist()
        los = follower.output(
            (o[F_CHI_R], o[F_E], o[F_ALONG], o[F_D_WAYPOINT], o[F_D_FINAL], int(o[F_LEG]),
             o[F_FINAL] != 0.0)
        )  # fmt: skip
        self._los_in_out = False
        self._last_los = los
        self._on_reached(los.reached)
        if self._docking is not None:
            return self._docking_step(self._docking, dt)
        if self._loiter is not None:
            return self._loiter_step(self._loiter, dt)
        if self._los is None:
            self.commands = _STOPPED
            return _STOPPED
        return self._chain_step(chi, r, u, los.chi_r, self.cruise_speed_mps, dt)

    def _on_reached(self, reached: Iterable[int]) -> None:
        for path_index in reached:
            if self.mode is Mode.AUTO and self._route:
                route_index = path_index - self._route_offset
                if 0 <= route_index < len(self._route):
                    target = self._route[route_index]
                    if target.berth and self._berth_leg is not None:
                        # a berth leg ends docked, not at the acceptance radius: an obstacle
                        # kept the docking from taking over on the way, so it does here
                        self._dock_berth_leg()
                        return
                    self.events.append(ItemReached(target.seq))
                    if route_index + 1 < len(self._route):
                        self._activate(route_index + 1)
                    else:
                        self._finish_mission((target.north_m, target.east_m))
                        return
            elif path_index == 1:
                # GUIDED / RTL destination: the boat loiters there, in its mode
                destination = self._los.waypoints[1]
                self._los = None
                self._start_loiter(destination)
                if self.mode is Mode.RTL:
                    self._say("Reached home")
                else:
                    self._say("Guided: reached target")
                return

    # ------------------------------------------------------------------ avoidance hooks
    def set_fence(self, plan: MissionPlan) -> None:
        """Install a FENCE plan (after an accepted upload or at start-up); it takes effect in
        local NED once the origin is known."""
        self._fence_plan = plan
        self._install_fence()

    def _install_fence(self) -> None:
        if self.origin is None:
            return
        self.avoidance.set_fence(*fence_in_ned(self._fence_plan, self.origin))
        self._avoid_next_s = self.t_s if self.avoidance.active else math.inf

    def handle_obstacle_distance(
        self,
        t_s: float,
        distances_m: np.ndarray,
        increment_rad: float,
        angle_offset_rad: float,
        max_range_m: float,
        min_range_m: float,
    ) -> None:
        """A radar scan (OBSTACLE_DISTANCE, body frame, sector i at angle_offset + i *
        increment clockwise from the bow [rad], distances [m]), placed with the estimated
        pose; ignored before the filter has a position."""
        nav = self.nav
        if not nav.initialized:
            return
        if self._avoid_next_s == math.inf:
            warm_up()
        seen = self.avoidance.map.add_scan(
            t_s, nav.north_m, nav.east_m, nav.psi_rad, distances_m, increment_rad,
            angle_offset_rad, max_range_m, min_range_m,
        )  # fmt: skip
        if seen or self._avoid_next_s == math.inf:
            self._avoid_next_s = min(self._avoid_next_s, self.t_s)

    def _avoidance_check(self, t: float) -> None:
        """The checks of ``autopilot.avoidance.obstacle_avoidance`` at their period."""
        avoid = self.avoidance
        here = self.position_ne()
        circles = avoid.map.circles(t)
        if self._approach_blocked():
            self._resume_berth_leg()
        step = avoid.check_fence(*here)
        if not step.hold and self.mode is Mode.AUTO and self._route and self._los is not None:
            los = self._los
            detour_left = self._route_offset - los.active_index
            path = np.array(los.waypoints[los.active_index - 1 :])
            nav = self.nav
            t0 = self.replan_timer() if self.replan_timer is not None else 0.0
            step = avoid.check(
                t,
                boat_ne=here,
                velocity_ne=(nav.vel_n, nav.vel_e),
                speed_mps=self.cruise_speed_mps,
                route_ne=path,
                on_replanned_points=detour_left > 0,
                circles=circles,
            )
            if step.route is not None and self.replan_timer is not None:
                self.replan_ms_max = max(self.replan_ms_max, 1e3 * (self.replan_timer() - t0))
        speed = max(self.cruise_speed_mps, self.nav.sog_mps)
        self._avoid_next_s = t + avoid.quiet_s(t, here, speed, circles=circles)
        for severity, text in step.texts:
            self._say(text, severity)
        if step.hold:
            stopped = self.mode is Mode.AUTO and self.mission_state is MissionState.ACTIVE
            self.set_mode(Mode.HOLD)
            if stopped:  # nothing resumes it: a ground station's run ends here
                self._say(f"{MISSION_STOPPED} {step.hold}, HOLD", SEVERITY_CRITICAL)
        elif step.route is not None:
            self._fly_replanned(step.route, max(detour_left, 0))

    def _fly_replanned(self, plan: Replan, detour_left: int) -> None:
        """Guidance on the replanned points, then on along the route the replan was made on
        (the ``detour_left`` points of an earlier detour still ahead, then the mission's
        targets) from the point its rejoin point lies before; mission targets skipped over
        (inside an inflated obstacle) count as reached."""
        los = self._los
        detour = [tuple(p) for p in los.waypoints[los.active_index : self._route_offset]]
        kept = detour[plan.rejoin_target :]  # the earlier detour's points beyond the rejoin
        route = self._route[self._route_index :]
        skipped = max(plan.rejoin_target - detour_left, 0)
        for target in route[:skipped]:
            text = f"Avoid: waypoint {target.seq} too close to an obstacle, skipped"
            self._say(text, SEVERITY_WARNING)
            self.events.append(ItemReached(target.seq))
        route = route[skipped:]
        points: list[tuple[float, float]] = []
        for p in (*plan.points_ne, *kept):
            if not points or math.dist(points[-1], p) >= 1e-3:
                points.append((float(p[0]), float(p[1])))
        flown = tuple(points)  # the detour as flown, its last point on the mission's route
        if len(points) > 1 and math.dist(points[-1], (route[0].north_m, route[0].east_m)) < 1e-3:
            points.pop()
        self._fly_route(route, points)
        self.events.append(Replanned(self.avoidance.replans, flown))

    def _fly_route(self, route: Sequence[Target], lead_ne: list[tuple[float, float]]) -> None:
        """Guidance on the points ``lead_ne`` (north, east) [m], then on the mission targets
        ``route``, the first of them active."""
        self._route = route
        self._route_offset = len(lead_ne)
        path = [*lead_ne, *((g.north_m, g.east_m) for g in route)]
        self._los = LosGuidance(path, self.config.los)
        self._activate(0)
