"""Surge-speed reference for the approach to the final waypoint (the dock), thesis chapter 5.

The thesis cruises at 1 m/s and, inside the docking radius of the final waypoint, slows to the
docking speed of 0.2 m/s. Its listing lowers u_r by a small amount every step while inside 15 m,
which makes the speed a function of time spent there. Here the speed is a function of distance
only, a linear ramp clipped to the two speeds:

    u_r = clip(u_cruise * d / R_approach, u_dock, u_cruise)

so u_r = u_cruise for d >= R_approach, falls linearly inside, and reaches u_dock at
d = R_approach * u_dock / u_cruise (5 m with the defaults) and stays there to the berth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from numba import njit


class SpeedProfileError(ValueError):
    """Invalid speed-profile parameter or input."""


def surge_ramp(u_cruise: float, u_dock: float, approach_radius: float, distance: float) -> float:
    """u_r = clip(u_cruise d / R_approach, u_dock, u_cruise) [m/s] for a distance d >= 0 [m].

    :func:`surge_ramp_jit` is this very function compiled, for the 50 Hz kernel
    (``autopilot.vehicle.path_following``).
    """
    u = u_cruise * distance / approach_radius
    if u > u_cruise:
        return u_cruise
    if u < u_dock:
        return u_dock
    return u


surge_ramp_jit = njit(cache=True)(surge_ramp)


@dataclass(frozen=True)
class SpeedProfile:
    """Distance-based surge-speed reference.

    Parameters
    ----------
    u_cruise_mps : float
        Cruise speed [m/s], > 0 (thesis: 1.0).
    u_dock_mps : float
        Docking speed [m/s], in (0, u_cruise_mps] (thesis: 0.2).
    approach_radius_m : float
        Distance from the final waypoint where slowing starts [m], > 0 (thesis' docking radius:
        25 m).
    """

    u_cruise_mps: float = 1.0
    u_dock_mps: float = 0.2
    approach_radius_m: float = 25.0

    def __post_init__(self) -> None:
        for name in ("u_cruise_mps", "u_dock_mps", "approach_radius_m"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise SpeedProfileError(
                    f"SpeedProfile.{name} must be finite and > 0, got {value!r}"
                )
        if self.u_dock_mps > self.u_cruise_mps:
            raise SpeedProfileError(
                f"SpeedProfile.u_dock_mps must be <= u_cruise_mps={self.u_cruise_mps!r} m/s, "
                f"got {self.u_dock_mps!r}"
            )

    def surge_reference(self, distance_to_final_m: float) -> float:
        """u_r [m/s] in [u_dock_mps, u_cruise_mps] for a distance to the final waypoint [m] >= 0.

        Raises
        ------
        SpeedProfileError
            If the distance is negative or not finite.
        """
        if not (distance_to_final_m >= 0.0 and distance_to_final_m - distance_to_final_m == 0.0):
            raise SpeedProfileError(
                f"SpeedProfile.surge_reference: distance must be finite and >= 0 [m], "
                f"got {distance_to_final_m!r}"
            )
        return surge_ramp(
            self.u_cruise_mps, self.u_dock_mps, self.approach_radius_m, distance_to_final_m
        )
