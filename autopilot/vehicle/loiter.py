"""LOITER: hold position against the current around a point (ArduPilot Rover's LOITER).

The law of ArduPilot Rover's ``mode_loiter.cpp``, for the references of the existing control
chain (reference models, course controller, PI surge, allocation), with the course controller
steering the heading:

- inside ``radius_m`` (LOIT_RADIUS) of the point the boat keeps the heading it has been
  given and asks for zero surge speed over ground, so the surge controller cancels the
  current's push along the heading and the boat drifts only sideways, slowly;
- outside it, it turns to the point and drives back at ``gain`` (LOIT_SPEED_GAIN) times its
  distance beyond the radius, at most the cruise speed, scaled by the heading error as
  ArduPilot does (0 deg: 100 %, 45 deg: 75 %, 90 deg or more: 50 %). The bearing it last drove
  on becomes the heading held inside the radius: a boat that came back against the current
  then faces into it.

The Otter turns on the spot, so unlike ArduPilot (LOIT_TYPE) it never reverses to the point.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from autopilot.angles import ssa


class LoiterPoint(NamedTuple):
    """Where the boat loiters and the heading it holds there.

    Attributes
    ----------
    north_m, east_m : float
        The point [m], local NED.
    heading_rad : float
        Heading held inside the radius [rad], NED, in (-pi, pi].
    """

    north_m: float
    east_m: float
    heading_rad: float


def loiter_reference(
    point: LoiterPoint,
    north_m: float,
    east_m: float,
    psi_rad: float,
    *,
    radius_m: float,
    gain_per_s: float,
    speed_max_mps: float,
) -> tuple[float, float]:
    """Heading and surge references of LOITER.

    Parameters
    ----------
    point : LoiterPoint
        The loiter point and the heading held inside the radius.
    north_m, east_m : float
        Estimated position [m], local NED.
    psi_rad : float
        Estimated heading [rad], NED.
    radius_m : float
        LOIT_RADIUS [m], > 0.
    gain_per_s : float
        LOIT_SPEED_GAIN [1/s], >= 0: speed per metre beyond the radius.
    speed_max_mps : float
        Cruise speed [m/s], >= 0: the fastest way back.

    Returns
    -------
    psi_r : float
        Heading reference [rad], NED, in (-pi, pi].
    u_r : float
        Surge reference [m/s] over ground, in [0, speed_max_mps].
    """
    d_n, d_e = point.north_m - north_m, point.east_m - east_m
    distance_m = math.hypot(d_n, d_e)
    if distance_m <= radius_m:
        return point.heading_rad, 0.0
    bearing = math.atan2(d_e, d_n)
    speed = min((distance_m - radius_m) * gain_per_s, speed_max_mps)
    heading_error = abs(ssa(bearing - psi_rad))
    return bearing, speed * (1.0 - 0.5 * min(heading_error / (0.5 * math.pi), 1.0))
