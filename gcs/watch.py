"""The live one-line status of ``otter-gcs watch``: what a skipper glances at.

Built from the telemetry a map and HUD expect (docs/mavlink_interop.md):
HEARTBEAT (mode from ArduPilot Rover's custom-mode table, see autopilot.vehicle.modes; the
armed bit), MISSION_CURRENT (waypoint seq/total), VFR_HUD (speed over ground),
NAV_CONTROLLER_OUTPUT (cross-track error of LOS guidance, thesis 3.3, e in (3.37)) and the
simulated clock in every ``time_boot_ms``.

Pure core: messages in, a string out; the shell decides how to print it (rewritten in
place on a terminal, one line per update otherwise).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink

from autopilot.vehicle.modes import Mode

__all__ = ["VehicleStatus", "mode_name"]


def mode_name(custom_mode: int) -> str:
    """Name of an ArduPilot Rover custom mode number (``10 -> "AUTO"``); ``"MODE(n)"`` for a
    number the boat does not have."""
    try:
        return Mode(int(custom_mode)).name
    except ValueError:
        return f"MODE({custom_mode})"


@dataclass
class VehicleStatus:
    """The latest status fields of one vehicle.

    Parameters
    ----------
    target_system, target_component : int
        The vehicle's autopilot; messages from others are ignored.

    Attributes
    ----------
    mode : str or None
        Mode name from the last HEARTBEAT.
    armed : bool or None
        SAFETY_ARMED bit of the last HEARTBEAT.
    seq, total : int or None
        MISSION_CURRENT's current item and item count.
    sog_mps : float or None
        Speed over ground [m/s] (VFR_HUD.groundspeed).
    xtrack_m : float or None
        Cross-track error [m] (NAV_CONTROLLER_OUTPUT.xtrack_error; sign as the vehicle
        reports it).
    sim_time_s : float or None
        Simulated time since boot [s], from the last ``time_boot_ms``.
    """

    target_system: int = 1
    target_component: int = 1
    mode: str | None = None
    armed: bool | None = None
    seq: int | None = None
    total: int | None = None
    sog_mps: float | None = None
    xtrack_m: float | None = None
    sim_time_s: float | None = None

    def update(self, msg: mavlink.MAVLink_message) -> bool:
        """Take one received message; True if a shown field may have changed."""
        if (msg.get_srcSystem(), msg.get_srcComponent()) != (
            self.target_system,
            self.target_component,
        ):
            return False
        kind = msg.get_type()
        time_boot_ms = getattr(msg, "time_boot_ms", None)
        if time_boot_ms is not None:
            self.sim_time_s = time_boot_ms * 1e-3
        if kind == "HEARTBEAT":
            self.mode = mode_name(msg.custom_mode)
            self.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        elif kind == "MISSION_CURRENT":
            self.seq, self.total = int(msg.seq), int(msg.total)
        elif kind == "VFR_HUD":
            self.sog_mps = float(msg.groundspeed)
        elif kind == "NAV_CONTROLLER_OUTPUT":
            self.xtrack_m = float(msg.xtrack_error)
        else:
            return time_boot_ms is not None
        return True

    def line(self) -> str:
        """``"AUTO armed wp 3/7 sog 1.02 m/s xte +0.35 m t 123.4 s"``; ``-`` for unknowns."""

        def value(x: float | None, fmt: str) -> str:
            return "-" if x is None else format(x, fmt)

        armed = "-" if self.armed is None else ("armed" if self.armed else "disarmed")
        wp = "-" if self.seq is None else f"{self.seq}/{self.total}"
        return (
            f"{self.mode or '-'} {armed} wp {wp} sog {value(self.sog_mps, '.2f')} m/s "
            f"xte {value(self.xtrack_m, '+.2f')} m t {value(self.sim_time_s, '.1f')} s"
        )
