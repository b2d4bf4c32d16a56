"""The stored FENCE plan in local NED metres, as obstacle avoidance reads it.

Exclusion circles stay discs (centre, radius); exclusion polygons and the inclusion polygon(s)
become vertex arrays; an inclusion circle becomes the regular polygon of
``INCLUSION_CIRCLE_SIDES`` sides inscribed in it (inside the circle everywhere, so the route
that stays inside the polygon stays inside the circle).
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.vehicle.mission_items import MissionPlan
from autopilot.vehicle.mission_runner import Origin

INCLUSION_CIRCLE_SIDES = 48


def fence_in_ned(
    plan: MissionPlan, origin: Origin
) -> tuple[np.ndarray, tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
    """(exclusion discs (k, 3) of (north_m, east_m, radius_m), exclusion polygons, inclusion
    polygons (each (m, 2) of (north_m, east_m))) of a FENCE plan."""
    discs = []
    exclusion: list[np.ndarray] = []
    inclusion: list[np.ndarray] = []
    for circle in plan.fence_circles():
        n, e = origin.to_ned(circle.latitude_deg, circle.longitude_deg)
        if circle.inclusion:
            a = np.linspace(0.0, 2.0 * math.pi, INCLUSION_CIRCLE_SIDES, endpoint=False)
            r = circle.radius_m
            inclusion.append(np.column_stack((n + r * np.cos(a), e + r * np.sin(a))))
        else:
            discs.append((n, e, circle.radius_m))
    for polygon in plan.fence_polygons():
        vertices = np.array([origin.to_ned(lat, lon) for lat, lon in polygon.vertices_deg])
        (inclusion if polygon.inclusion else exclusion).append(vertices)
    return np.array(discs, dtype=np.float64).reshape(-1, 3), tuple(exclusion), tuple(inclusion)
