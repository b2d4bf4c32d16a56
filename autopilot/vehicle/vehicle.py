"""The boat's brain as a pure core: modes, arming, failsafes, mission execution, control.

Inputs come only as calls (sensor samples, commands from the node) with simulated time taken
from the samples; outputs are propeller commands and a queue of events for the node to turn
into MAVLink (STATUSTEXT, MISSION_ITEM_REACHED, MISSION_CURRENT). No clock, socket or global.

Modes (ArduPilot Rover numbering, see ``autopilot.vehicle.modes``):

- MANUAL: MANUAL_CONTROL sticks drive the propellers (x = forward, r = yaw); no input for
  ``MANUAL_TIMEOUT_S`` of simulated time stops them.
- HOLD: propellers stopped (ArduPilot Rover's HOLD for a boat without a motor brake).
- AUTO: fly the MISSION plan from its current item (``autopilot.vehicle.mission_runner``).
- GUIDED: go to a point (SET_POSITION_TARGET_GLOBAL_INT, DO_REPOSITION) and stop there.
- RTL: go home and switch to HOLD.

Failsafes: the navigation filter losing trust (FS_EKF_ACTION) and the ground station falling
silent for FS_GCS_TIMEOUT seconds of *link* time (FS_GCS_ENABLE, FS_ACTION). Link time is the
shell's monotonic clock: a GCS heartbeat arrives once a wall-clock second whatever the
simulation speed, so simulated time would trip the failsafe at any speed-up.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from enum import IntEnum
from typing import NamedTuple

import numpy as np

from autopilot.control.control_loop import ControlLoop, ControlOutput
from autopilot.control.design import ControllerInputError
from autopilot.guidance.los import LosGuidance, LosOutput, PathError
from autopilot.guidance.speed_profile import SpeedProfile
from autopilot.navigation.estimator import NavigationFilter
from autopilot.navigation.measurements import AttitudeSample, GnssSample, ImuSample
from autopilot.vehicle.configuration import (
    AutopilotConfiguration,
    VesselModel,
    build_configuration,
)
from autopilot.vehicle.mission_items import MissionPlan, MissionRejected, resolve_set_current
from autopilot.vehicle.mission_runner import (
    MissionRunError,
    Origin,
    Target,
    first_nav_seq,
    route_from,
)
from autopilot.vehicle.modes import Mode
from autopilot.vehicle.parameters import ParameterTable
from autopilot.vehicle.path_following import (
    BAD_POSITION,
    F_SIZE,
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


Event = StatusText | ItemReached | MissionCurrentChanged | TimeMark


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
        self._los_in_out = False
        self._output_in_out = False
        self._last_los: LosOutput | None = None
        self._last_output: ControlOutput | None = None
        self._los: LosGuidance | None = None
        self._route: tuple[Target, ...] = ()
        self._route_offset = 0  # path index of _route[0]
        self._berth = False
        self._manual = (0.0, 0.0, -math.inf)  # x, r in [-1, 1], time [s]
        self._engaged = False
        self._last_control_t: float | None = None
        self._gcs_last_heard_s: float | None = None
        self._gcs_failsafe = False
        self._ekf_failsafe = False
        self._entering: Mode | None = None
        self._speed_profile = None
        self._ekf_action_hold = table.get("FS_EKF_ACTION") == 1
        self._inv_n_max = 1.0 / vessel.thrusters.n_max
        self._inv_n_min_abs = -1.0 / vessel.thrusters.n_min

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
        self._speed_profile = None
        self._ekf_action_hold = table.get("FS_EKF_ACTION") == 1
        self.loop = ControlLoop(config)
        if self._los is not None:
            self._los = LosGuidance(
                self._los.waypoints, config.los, active_index=self._los.active_index
            )
        self._engaged = False

    # ------------------------------------------------------------------ sensors
    def handle_imu(self, sample: ImuSample) -> None:
        """Predict the filter with an IMU sample; the control step follows at this time."""
        self.nav.handle_imu(sample)
        self.t_s = sample.t_s

    def handle_gnss(
        self,
        t_s: float,
        lat_rad: float,
        lon_rad: float,
        alt_m: float,
        vel_ned: np.ndarray,
        heading_rad: float | None,
    ) -> None:
        """A GNSS fix; the first one sets the local NED origin (and home if none)."""
        if self.origin is None:
            self.origin = Origin(lat_rad, lon_rad, alt_m)
            if self.home is None:
                self.home = (math.degrees(lat_rad), math.degrees(lon_rad), alt_m)
        o = self.origin
        north, east, down = geodetic_to_ned(lat_rad, lon_rad, alt_m, o.lat_rad, o.lon_rad, o.alt_m)
        self.nav.handle_gnss(
            GnssSample(t_s, float(north), float(east), float(down), vel_ned, heading_rad)
        )

    def handle_attitude(self, sample: AttitudeSample) -> None:
        """Roll/pitch of the INS."""
        self.nav.handle_attitude(sample)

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
        """A GCS or navigation failsafe has acted and not cleared (HEARTBEAT: CRITICAL)."""
        return self._gcs_failsafe or self._ekf_failsafe

    @property
    def last_los(self) -> LosOutput | None:
        """The guidance output of the latest step that followed a path (None before any)."""
        if self._los_in_out:
            o = self._follow_out.tolist()
            self._last_los = LosOutput(*o[:5], int(o[5]), (), o[6] != 0.0)
            self._los_in_out = False
        return self._last_los

    @property
    def last_output(self) -> ControlOutput | None:
        """The control chain's output of the latest step, None if it did not run."""
        if self._output_in_out:
            o = self._follow_out.tolist()
            self._last_output = ControlOutput(*o[7:13], o[13] != 0.0)
            self._output_in_out = False
        return self._last_output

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
            self._enter(Mode.AUTO)

    # ------------------------------------------------------------------ commands
    def arm(self, *, force: bool = False) -> CommandResult:
        """Arm (ARMING_CHECK and navigation readiness unless forced)."""
        if self.armed:
            return ACCEPTED
        if not force and self.table.get("ARMING_CHECK") and not self.nav_ready:
            return CommandResult(
                MAV_RESULT_TEMPORARILY_REJECTED, "PreArm: navigation not ready (no trusted fix)"
            )
        if not force and not self.nav.initialized:
            return CommandResult(MAV_RESULT_TEMPORARILY_REJECTED, "PreArm: no GNSS fix yet")
        if self.home is None:
            self.home = self.position_geodetic()
        self.armed = True
        self._gcs_failsafe = self._ekf_failsafe = False
        self._say("Armed")
        self.events.append(TimeMark())
        self._enter(self.mode)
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
        if mode is Mode.AUTO and first_nav_seq(self.plan) is None:
            return CommandResult(MAV_RESULT_FAILED, "AUTO: no mission loaded")
        if mode is self.mode:
            return ACCEPTED
        self.mode = mode
        self._say(f"Mode {mode.name}")
        if mode is not Mode.AUTO and self.mission_state is MissionState.ACTIVE:
            self.mission_state = MissionState.PAUSED
            self.events.append(MissionCurrentChanged())
        self._enter(mode)
        return ACCEPTED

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
        if self.mode is not Mode.AUTO:
            self.mode = Mode.AUTO
            self._say("Mode AUTO")
        self._enter(Mode.AUTO)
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
            self._enter(Mode.AUTO)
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
        if self.mode is not Mode.GUIDED:
            self.mode = Mode.GUIDED
            self._say("Mode GUIDED")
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
            self._say("GCS link regained", SEVERITY_NOTICE)

    def check_link(self, link_time_s: float) -> None:
        """GCS failsafe check on the link clock (called by the node's timer)."""
        if (
            not self.armed
            or not self.table.get("FS_GCS_ENABLE")
            or self._gcs_last_heard_s is None
            or self._gcs_failsafe
        ):
            return
        if link_time_s - self._gcs_last_heard_s > self.table.get("FS_GCS_TIMEOUT"):
            self._gcs_failsafe = True
            action = Mode.RTL if self.table.get("FS_ACTION") == 1 else Mode.HOLD
            self._say(f"GCS failsafe: no heartbeat, {action.name}", SEVERITY_CRITICAL)
            self.mode = action
            self._enter(action)

    # ------------------------------------------------------------------ mode logic
    def _enter(self, mode: Mode) -> None:
        # The route is built at the next control step, from the estimate of that step: a
        # command's effect then does not depend on when between two steps it arrived.
        self._engaged = False
        self._los = None
        self._entering = mode if self.armed else None

    def _enter_now(self) -> None:
        mode, self._entering = self._entering, None
        if mode is Mode.AUTO:
            self._start_route()
        elif mode is Mode.RTL:
            self._go_point(self.home_ne())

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
            self.mode = Mode.HOLD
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
        self._berth = target.berth
        self.mission_seq = target.seq
        self.events.append(MissionCurrentChanged())

    def _go_point(self, target: tuple[float, float]) -> None:
        here = self.position_ne()
        self._route = ()
        self._berth = False
        if math.dist(here, target) < max(ARRIVAL_RADIUS_M, 1e-3):
            self._los = None
            return
        self._los = LosGuidance([here, target], self.config.los)
        self._engaged = False

    def _finish_mission(self) -> None:
        self.mission_state = MissionState.COMPLETE
        self.events.append(MissionCurrentChanged())
        self._say("Mission complete")
        self.events.append(TimeMark())
        self.mode = Mode.HOLD
        self._los = None
        if self.table.get("MIS_DONE_BEHAVE") == 1:
            self.disarm()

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
        self._output_in_out = False
        self._last_output = None
        nav = self.nav
        if not self.armed or not nav.initialized:
            self.commands = _STOPPED
            return _STOPPED
        if self._entering is not None:
            self._enter_now()
        mode = self.mode
        if mode is _MANUAL:
            x, r, t_in = self._manual
            if t - t_in > MANUAL_TIMEOUT_S:
                x = r = 0.0
            self.commands = (max(-1.0, min(1.0, x + r)), max(-1.0, min(1.0, x - r)))
            return self.commands
        follower = self._los
        if mode is _HOLD or follower is None:
            self.commands = _STOPPED
            return _STOPPED
        if self._ekf_action_hold and not nav.trustworthy:
            if not self._ekf_failsafe:
                self._ekf_failsafe = True
                self._say("EKF failsafe: position not trustworthy, HOLD", SEVERITY_CRITICAL)
                self.mode = Mode.HOLD
                self._enter(Mode.HOLD)
            self.commands = _STOPPED
            return _STOPPED
        chi, r, u = nav.chi_rad, nav.r_radps, nav.u_mps
        north, east = nav.north_m, nav.east_m
        loop = self.loop
        if not self._engaged:
            loop.engage(chi, r, u)
            self._engaged = True
        los_b, legs = follower.kernel_arrays
        out = self._follow_out
        u_cruise = self.cruise_speed_mps
        berth = self._berth
        u_dock = radius = 0.0
        if berth:
            profile = self._berth_profile(u_cruise)
            u_dock, radius = profile.u_dock_mps, profile.approach_radius_m
        status, c1, c2 = path_following_step(
            los_b,
            legs,
            loop.buffer,
            out,
            north,
            east,
            chi,
            r,
            u,
            u_cruise,
            berth,
            u_dock,
            radius,
            dt,
            self._inv_n_max,
            self._inv_n_min_abs,
        )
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

    def _berth_profile(self, u_cruise: float) -> SpeedProfile:
        profile = self._speed_profile
        if profile is None or profile.u_cruise_mps != u_cruise:
            profile = self._speed_profile = self.config.speed_profile(u_cruise)
        return profile

    def _finish_reached_step(
        self, follower: LosGuidance, chi: float, r: float, u: float, dt: float
    ) -> tuple[float, float]:
        """The rest of a step in which waypoints were reached: the mission logic first (it may
        change speed, berth or route, or end the mission), then the chain."""
        o = self._follow_out.tolist()
        los = follower.output((*o[:5], int(o[5]), o[6] != 0.0))
        self._los_in_out = False
        self._last_los = los
        self._on_reached(los.reached)
        if self._los is None:
            self.commands = _STOPPED
            return _STOPPED
        u_r = self.cruise_speed_mps
        if self._berth:
            u_r = self._berth_profile(u_r).surge_reference(los.distance_to_final_m)
        out = self.loop.step(chi, r, u, los.chi_r, u_r, dt)
        self._last_output = out
        inv_max, inv_min = self._inv_n_max, self._inv_n_min_abs
        self.commands = (
            shaft_speed_to_command(out.n1, inv_max, inv_min),
            shaft_speed_to_command(out.n2, inv_max, inv_min),
        )
        return self.commands

    def _on_reached(self, reached: Iterable[int]) -> None:
        for path_index in reached:
            if self.mode is Mode.AUTO and self._route:
                route_index = path_index - self._route_offset
                if 0 <= route_index < len(self._route):
                    target = self._route[route_index]
                    self.events.append(ItemReached(target.seq))
                    if route_index + 1 < len(self._route):
                        self._activate(route_index + 1)
                    else:
                        self._finish_mission()
                        return
            elif path_index == 1:
                # GUIDED / RTL destination
                self._los = None
                if self.mode is Mode.RTL:
                    self._say("Reached home")
                    self.mode = Mode.HOLD
                else:
                    self._say("Guided: reached target")
                return
