"""The dock camera: the thesis' stereo camera reading the fiducial markers on the dock.

Thesis chapter 1.2 and 5 give the Otter a stereo camera for the docking; what reaches the
autopilot is the relative pose of the berth that a marker detector (ArUco/AprilTag boards)
computes. The model:

- the marker board hangs on the quay face, on the approach line (``DockPose.quay_offset_m``
  ahead of the berth point); the camera sits at the boat's origin CO looking along the bow;
- a frame is produced every 1 / ``rate_hz`` while the board is within ``range_m`` of the camera,
  within +-``fov_half_rad`` of the bow and the camera is on the water side of the face; frames
  in an outage window or lost at random (``dropout_probability``) are not produced;
- each frame gives the berth point relative to the boat in the body frame (FRD, level: the
  heading rotation only; the boat's roll and pitch are below a degree) and the berth heading
  relative to the boat's heading, with white noise whose sigma grows linearly with the distance
  to the board (stereo depth error grows with range):
  sigma_p = position_sigma_m + position_sigma_per_m d, sigma_psi = heading_sigma_rad +
  heading_sigma_rad_per_m d.

Randomness: one Generator of its own (``plant.sim`` seeds it apart from the other sensors), and
every frame time draws the same five numbers (a uniform, four normals) whether or not the board
is seen, so that the stream does not depend on the trajectory.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from plant.geodesy import wrap_pi, wrap_pi_kernel

__all__ = ["DockCamera", "DockCameraParameters", "DockCameraReading"]


@dataclass(frozen=True)
class DockCameraParameters:
    """Rate, reach and noise of the dock camera.

    Attributes
    ----------
    rate_hz : float
        Frame rate [Hz], > 0 (default 10); its period must be a whole number of plant steps.
    range_m : float
        Largest camera-to-board distance at which the markers are read [m], > 0 (default 25).
    fov_half_rad : float
        Half the horizontal field of view [rad], in (0, pi/2] (default 45 deg).
    position_sigma_m : float
        1-sigma noise of each position axis at zero distance [m], >= 0 (default 0.01).
    position_sigma_per_m : float
        Growth of that sigma per metre of distance [m/m], >= 0 (default 0.004: 0.11 m at 25 m).
    heading_sigma_rad : float
        1-sigma noise of the relative heading at zero distance [rad], >= 0 (default 0.5 deg).
    heading_sigma_rad_per_m : float
        Its growth per metre [rad/m], >= 0 (default 0.05 deg/m).
    dropout_probability : float
        Chance that a frame is lost [-], in [0, 1) (default 0).
    outages_s : tuple of (start_s, end_s)
        Windows [start, end) of simulated time [s] without frames (markers hidden).
    noise : bool
        False: exact readings (tests of the geometry).
    """

    rate_hz: float = 10.0
    range_m: float = 25.0
    fov_half_rad: float = math.radians(45.0)
    position_sigma_m: float = 0.01
    position_sigma_per_m: float = 0.004
    heading_sigma_rad: float = math.radians(0.5)
    heading_sigma_rad_per_m: float = math.radians(0.05)
    dropout_probability: float = 0.0
    outages_s: tuple[tuple[float, float], ...] = ()
    noise: bool = True

    def __post_init__(self) -> None:
        for name in ("rate_hz", "range_m", "fov_half_rad"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name}: expected a finite number > 0, got {value!r}")
        if self.fov_half_rad > math.pi / 2.0:
            raise ValueError(
                f"fov_half_rad: expected at most pi/2 (90 deg), got {self.fov_half_rad!r}"
            )
        for name in (
            "position_sigma_m",
            "position_sigma_per_m",
            "heading_sigma_rad",
            "heading_sigma_rad_per_m",
        ):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name}: expected a finite number >= 0, got {value!r}")
        if not 0.0 <= self.dropout_probability < 1.0:
            raise ValueError(
                f"dropout_probability: expected a value in [0, 1), got {self.dropout_probability!r}"
            )
        windows = []
        for i, window in enumerate(self.outages_s):
            if len(window) != 2:
                raise ValueError(f"outages_s[{i}]: expected (start_s, end_s), got {window!r}")
            start, end = float(window[0]), float(window[1])
            if not (math.isfinite(start) and math.isfinite(end) and 0.0 <= start < end):
                raise ValueError(f"outages_s[{i}]: expected 0 <= start_s < end_s, got {window!r}")
            windows.append((start, end))
        object.__setattr__(self, "outages_s", tuple(windows))


class DockCameraReading(NamedTuple):
    """One frame: the berth point relative to the boat.

    Attributes
    ----------
    time_usec : int
        Simulated time of the frame [us].
    x_m, y_m, z_m : float
        Berth point in the boat's body frame (FRD, level) [m]: x forward, y starboard, z down.
    yaw_rad : float
        Berth heading minus boat heading [rad], (-pi, pi].
    distance_m : float
        Distance to the berth point [m], the norm of (x, y, z).
    """

    time_usec: int
    x_m: float
    y_m: float
    z_m: float
    yaw_rad: float
    distance_m: float


class DockCamera:
    """The camera of one run, looking for the board of ``dock``.

    Parameters
    ----------
    params : DockCameraParameters
        Rate, reach and noise.
    dock : plant.scenario.DockPose
        The berth and its quay (north_m, east_m, heading_rad, quay_offset_m).
    rng : numpy.random.Generator or None
        The camera's own stream; None (or ``params.noise`` False) gives exact readings.
    """

    def __init__(self, params: DockCameraParameters, dock, rng: np.random.Generator | None):
        self.params = params
        self.dock = dock
        self._rng = rng if params.noise else None
        c, s = math.cos(dock.heading_rad), math.sin(dock.heading_rad)
        self._board = (dock.north_m + dock.quay_offset_m * c, dock.east_m + dock.quay_offset_m * s)
        self._normal = (c, s)  # into the quay
        self._view = self.view
        self._outages = tuple((round(a * 1e6), round(b * 1e6)) for a, b in params.outages_s)

    @property
    def view(self) -> np.ndarray:
        """(board north_m, east_m, the face's normal into the quay (north, east), range_m,
        fov_half_rad): what :func:`board_in_view` takes."""
        return np.array(
            (*self._board, *self._normal, self.params.range_m, self.params.fov_half_rad)
        )

    def in_view(self, north_m: float, east_m: float, psi_rad: float) -> bool:
        """True when the board is within range and field of view of a camera at (north, east)
        [m] with heading psi [rad], on the water side of the quay face."""
        return board_in_view(self._view, north_m, east_m, psi_rad)

    def _draws(self) -> tuple[float, list[float] | None]:
        """The numbers every frame time draws, seen or not: the dropout's uniform and the
        four normals of the noise."""
        rng = self._rng
        if rng is None:
            return 1.0, None
        return rng.random(), rng.standard_normal(4).tolist()

    def skip_frames(self, frames: int) -> None:
        """``frames`` frame times at which the board was not in view, made elsewhere
        (``autopilot.node.quiet_steps``): their draws."""
        for _ in range(frames):
            self._draws()

    def observe(
        self, time_usec: int, north_m: float, east_m: float, down_m: float, psi_rad: float
    ) -> DockCameraReading | None:
        """The frame due at ``time_usec`` for the true pose, None when the board is not seen.

        Parameters
        ----------
        time_usec : int
            Frame time [us].
        north_m, east_m, down_m : float
            True position of CO [m], NED.
        psi_rad : float
            True heading [rad].
        """
        p = self.params
        dropout, g = self._draws()
        if any(a <= time_usec < b for a, b in self._outages):
            return None
        if dropout < p.dropout_probability:
            return None
        if not self.in_view(north_m, east_m, psi_rad):
            return None
        d = self.dock
        dn, de = d.north_m - north_m, d.east_m - east_m
        c, s = math.cos(psi_rad), math.sin(psi_rad)
        x, y, z = c * dn + s * de, -s * dn + c * de, -down_m
        yaw = wrap_pi(d.heading_rad - psi_rad)
        if g is not None:
            board = math.hypot(self._board[0] - north_m, self._board[1] - east_m)
            sigma_p = p.position_sigma_m + p.position_sigma_per_m * board
            sigma_psi = p.heading_sigma_rad + p.heading_sigma_rad_per_m * board
            x += sigma_p * g[0]
            y += sigma_p * g[1]
            z += sigma_p * g[2]
            yaw = wrap_pi(yaw + sigma_psi * g[3])
        return DockCameraReading(int(time_usec), x, y, z, yaw, math.sqrt(x * x + y * y + z * z))


@njit(cache=True)
def board_in_view(view: np.ndarray, north_m: float, east_m: float, psi_rad: float) -> bool:
    """True when the board of ``view`` (:attr:`DockCamera.view`) is within range and field of
    view of a camera at (north, east) [m] with heading psi [rad], on the water side of the
    quay face."""
    dn, de = view[0] - north_m, view[1] - east_m
    if dn * view[2] + de * view[3] <= 0.0:
        return False  # at or behind the face
    if math.hypot(dn, de) > view[4]:
        return False
    bearing = wrap_pi_kernel(math.atan2(de, dn) - psi_rad)
    return abs(bearing) <= view[5]
