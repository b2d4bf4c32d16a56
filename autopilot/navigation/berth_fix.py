"""The boat's position from the dock camera's berth-relative measurement.

The dock camera (LANDING_TARGET, positional form, MAV_FRAME_BODY_FRD) gives the berth point
relative to the boat in the level body frame, (x, y) [m]. The berth's NED position B is known
(the mission's NAV_LAND), so the boat is at

    P = B - R(psi) [x, y]^T,    R(psi) = [[cos psi, -sin psi], [sin psi, cos psi]]

with psi the estimated heading. Its uncertainty (1-sigma per axis) is the camera's, growing
with the distance d, plus the lever of the heading uncertainty:
sigma_P^2 = (sigma_0 + k d)^2 + (d sigma_psi)^2. The filter takes P as a position measurement
(:meth:`autopilot.navigation.estimator.NavigationFilter.handle_position_fix`): near the dock
the camera is the better sensor. A fix that disagrees with the estimate by more than
GATE_SIGMAS combined sigmas is not used (:func:`is_consistent`): markers seen where the chart
does not put the berth would otherwise drag the estimate away from GNSS.
"""

from __future__ import annotations

import math
from typing import NamedTuple

#: Innovation gate of a berth fix [combined 1-sigma] (chi-square, 2 dof: P(false reject) 3e-4).
GATE_SIGMAS = 4.0


class BerthFix(NamedTuple):
    """A position measurement: north_m, east_m [m] local NED and sigma_m [m] per axis."""

    north_m: float
    east_m: float
    sigma_m: float


def berth_fix(
    berth_ne: tuple[float, float],
    psi_rad: float,
    psi_sigma_rad: float,
    x_m: float,
    y_m: float,
    *,
    sigma0_m: float,
    sigma_per_m: float,
) -> BerthFix:
    """The boat's position from the berth seen at (x_m, y_m) in the level body frame.

    Parameters
    ----------
    berth_ne : (float, float)
        Berth position (north, east) [m], local NED.
    psi_rad, psi_sigma_rad : float
        Estimated heading and its 1-sigma [rad].
    x_m, y_m : float
        Berth point relative to the boat, body FRD [m] (x forward, y starboard).
    sigma0_m, sigma_per_m : float
        Camera position noise at zero distance [m] and its growth [m/m], >= 0.
    """
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    d = math.hypot(x_m, y_m)
    sigma = math.hypot(sigma0_m + sigma_per_m * d, d * psi_sigma_rad)
    return BerthFix(berth_ne[0] - (c * x_m - s * y_m), berth_ne[1] - (s * x_m + c * y_m), sigma)


def is_consistent(fix: BerthFix, north_m: float, east_m: float, pos_sigma_m: float) -> bool:
    """True when ``fix`` lies within GATE_SIGMAS combined sigmas of the estimate (north_m,
    east_m) [m] with 1-sigma ``pos_sigma_m`` [m]."""
    gate = GATE_SIGMAS * math.hypot(fix.sigma_m, pos_sigma_m)
    return math.hypot(fix.north_m - north_m, fix.east_m - east_m) <= gate
