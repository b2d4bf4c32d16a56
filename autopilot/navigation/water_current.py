"""The ocean current seen from the boat: velocity over ground minus velocity through the water.

With the current as relative velocity (thesis (4.2)), the boat's velocity over ground in NED is

    v_NE = R(psi) [u_r, v_r]^T + V_c [cos(beta_c), sin(beta_c)]^T

with [u_r, v_r] the surge and sway through the water and beta_c the direction the current
flows toward. The navigation filter gives v_NE and psi; the surge through the water comes from
the surge model the controllers are designed with, m_u u_dot + d_u u = tau_1 (4.8): on a
straight leg at a steady speed the surge force the control chain asks for balances the hull's
damping, u_r = tau_1 / d_u, and the sway through the water is small. So each sample taken on a
straight leg while navigation is trusted,

    V_c [cos(beta_c), sin(beta_c)] = v_NE - (tau_1 / d_u) [cos(psi), sin(psi)],      (*)

is averaged by a first-order low-pass filter (4.1) whose time constant is long against the
surge transients (T_u = m_u / d_u = 0.8 s for the Otter) and short against the current's own
wandering (thesis 4.3: about 0.03 m/s and 7 deg in 250 s). The estimate is what a boat whose
position is no longer trusted heads into at low thrust, to stay near where it was.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class CurrentEstimatorParameters:
    """Tuning of :class:`CurrentEstimator`. SI units.

    Attributes
    ----------
    time_constant_s : float
        Time constant of the low-pass filter (4.1) [s], > 0. Default 20.
    max_yaw_rate_radps : float
        Samples are taken only while the yaw rate is below this [rad/s], > 0 (straight legs:
        in a turn the sway through the water is not small). Default 0.05.
    min_samples_s : float
        The estimate is valid after this much sampled time [s], >= 0. Default 10.
    """

    time_constant_s: float = 20.0
    max_yaw_rate_radps: float = 0.05
    min_samples_s: float = 10.0

    def __post_init__(self) -> None:
        for name in ("time_constant_s", "max_yaw_rate_radps"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")
        if not (math.isfinite(self.min_samples_s) and self.min_samples_s >= 0.0):
            raise ValueError(f"min_samples_s must be finite and >= 0, got {self.min_samples_s!r}")


class CurrentEstimator:
    """Low-pass estimate of the current's velocity over ground (module docstring, (*))."""

    def __init__(self, params: CurrentEstimatorParameters | None = None) -> None:
        self.params = CurrentEstimatorParameters() if params is None else params
        self.reset()

    def reset(self) -> None:
        """Forget the estimate."""
        self._vn = 0.0
        self._ve = 0.0
        self._sampled_s = 0.0
        self._t: float | None = None

    def update(
        self,
        t_s: float,
        vel_n_mps: float,
        vel_e_mps: float,
        psi_rad: float,
        r_radps: float,
        surge_through_water_mps: float,
    ) -> None:
        """One sample of (*) at time ``t_s`` [s]: velocity over ground [m/s] NED, heading
        [rad], yaw rate [rad/s] and the surge speed through the water [m/s] (tau_1 / d_u).
        Skipped in a turn; a sample later than the previous one by dt is weighted
        dt / (T + dt), the exact first-order filter for a value held over dt."""
        last, self._t = self._t, t_s
        values = (vel_n_mps, vel_e_mps, psi_rad, r_radps, surge_through_water_mps)
        if last is None or not t_s > last or not all(math.isfinite(v) for v in values):
            return
        if abs(r_radps) > self.params.max_yaw_rate_radps:
            return
        dt = t_s - last
        vn = vel_n_mps - surge_through_water_mps * math.cos(psi_rad)
        ve = vel_e_mps - surge_through_water_mps * math.sin(psi_rad)
        if self._sampled_s == 0.0:
            self._vn, self._ve = vn, ve
        else:
            k = dt / (self.params.time_constant_s + dt)
            self._vn += k * (vn - self._vn)
            self._ve += k * (ve - self._ve)
        self._sampled_s += dt

    @property
    def valid(self) -> bool:
        """True once ``min_samples_s`` of samples have been averaged."""
        return self._sampled_s >= self.params.min_samples_s

    @property
    def velocity_ne(self) -> tuple[float, float]:
        """Current velocity over ground (north, east) [m/s]; (0, 0) before any sample."""
        return self._vn, self._ve

    @property
    def speed_mps(self) -> float:
        """Current speed V_c [m/s], >= 0."""
        return math.hypot(self._vn, self._ve)

    @property
    def direction_rad(self) -> float:
        """Direction the current flows toward, beta_c [rad] in (-pi, pi], clockwise from
        north."""
        return math.atan2(self._ve, self._vn)
