"""Telemetry streams of the autopilot: which message goes out when, in simulated time.

Rates are in simulated time (the autopilot's clock is the last sensor ``time_usec``), so a
lockstep run at 200x real time sends 200x as many messages per wall second: that is what a
log of the run should contain. ``SET_MESSAGE_INTERVAL`` changes a stream (interval in us,
-1 stops it, 0 restores the default) as the MAVLink message-interval service defines.
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink

#: Default intervals [us of simulated time] of the streamed messages.
DEFAULT_INTERVALS_US: dict[int, int] = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1_000_000,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1_000_000,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: 1_000_000,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 200_000,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 200_000,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 200_000,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 100_000,
    mavlink.MAVLINK_MSG_ID_VFR_HUD: 200_000,
    mavlink.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: 200_000,
    mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 200_000,
    mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 200_000,
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: 1_000_000,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 5_000_000,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1_000_000,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 2_000_000,
    # obstacle avoidance (AVOID, REPLANS; OBST), sent once it knows an obstacle or fence
    mavlink.MAVLINK_MSG_ID_NAMED_VALUE_INT: 1_000_000,
    mavlink.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY: 1_000_000,
}


class MessageIntervalError(ValueError):
    """A SET_MESSAGE_INTERVAL request the autopilot cannot honour."""


class TelemetrySchedule:
    """When each stream is next due.

    Parameters
    ----------
    intervals_us : dict[int, int] | None
        Message id -> interval [us]; None uses :data:`DEFAULT_INTERVALS_US`.
    """

    #: Shortest interval accepted [us]: one control step at 50 Hz.
    MIN_INTERVAL_US = 20_000

    def __init__(self, intervals_us: dict[int, int] | None = None) -> None:
        self._defaults = dict(DEFAULT_INTERVALS_US if intervals_us is None else intervals_us)
        self._intervals = dict(self._defaults)
        self._next_due: dict[int, int] = {}
        self._earliest = 0

    @property
    def next_due_usec(self) -> int:
        """The earliest time [us] at which a stream is due (2**62 when none is): before it,
        :meth:`due` has nothing."""
        return self._earliest

    def interval_us(self, msg_id: int) -> int:
        """Current interval of a stream [us]; -1 when stopped or not streamed."""
        return self._intervals.get(msg_id, -1)

    def set_interval(self, msg_id: int, interval_us: int, now_usec: int) -> None:
        """Apply SET_MESSAGE_INTERVAL semantics: -1 stop, 0 default, >0 interval [us].

        Raises
        ------
        MessageIntervalError
            For a message that is not a stream or an interval below one control step.
        """
        if msg_id not in self._defaults:
            raise MessageIntervalError(f"message id {msg_id} is not a telemetry stream")
        if interval_us == -1:
            self._intervals[msg_id] = -1
            self._next_due.pop(msg_id, None)
        elif interval_us == 0:
            self._intervals[msg_id] = self._defaults[msg_id]
            self._next_due[msg_id] = now_usec
        elif interval_us < self.MIN_INTERVAL_US:
            raise MessageIntervalError(
                f"interval {interval_us} us for message {msg_id} is below the control step; "
                f"expected >= {self.MIN_INTERVAL_US} us"
            )
        else:
            self._intervals[msg_id] = int(interval_us)
            self._next_due[msg_id] = now_usec
        self._earliest = min(self._next_due.values(), default=1 << 62)

    def restart_clock(self) -> None:
        """Simulated time starts again (a restarted plant): every stream is due at once."""
        self._next_due = dict.fromkeys(self._next_due, 0)
        self._earliest = 0

    def due(self, now_usec: int) -> list[int]:
        """Message ids due at ``now_usec``, and schedule their next time."""
        if now_usec < self._earliest:
            return []
        due: list[int] = []
        for msg_id, interval in self._intervals.items():
            if interval <= 0:
                continue
            next_due = self._next_due.get(msg_id)
            if next_due is None or now_usec >= next_due:
                due.append(msg_id)
                # Keep the phase; after a pause (a jump in time) restart from now.
                following = (next_due or now_usec) + interval
                self._next_due[msg_id] = following if following > now_usec else now_usec + interval
        self._earliest = min(self._next_due.values(), default=1 << 62)
        return due
