"""Ocean current (thesis 4.3) and the place where wind will go.

Current speed V_c and direction beta_c each follow a first-order Gauss-Markov process (4.4)

    V_c_dot + mu_V V_c = w_V,        beta_c_dot + mu_beta beta_c = w_beta,

with the white noise w drawn from N(0, sigma^2) and held for ``hold_s`` (the thesis' listing draws
a new w every 100 steps of 0.02 s). V_c is saturated to [V_min, V_max] (4.5), scaled down near
the shore, and both are then low-pass filtered with (4.1) to make them slowly varying.

Default noise levels, derived from the thesis' listing (Appendix C, main loop): every 2 s it sets
V_c_dot = -0.005 V_c + U(-0.25, 0.25) and beta_c_dot = -0.01 beta_c + U(-1, 1) for one Euler
step h = 0.02 s (T_v = T_beta = 1), and zero otherwise. Per 2 s that is a random increment of
std 0.02 * 0.5/sqrt(12) = 2.9e-3 m/s in V_c and 0.02 * 2/sqrt(12) = 1.15e-2 rad in beta_c, and
a mean reversion of 0.005 * 0.02 per 2 s. With w held over hold_s = 2 s the same increments need
sigma_V = 2.9e-3 / 2 = 1.44e-3 m/s^2 and sigma_beta = 1.15e-2 / 2 = 5.8e-3 rad/s, and
mu_V = 0.005 * 0.02 / 2 = 5e-5 1/s, mu_beta = 0.01 * 0.02 / 2 = 1e-4 1/s. Over 250 s (125 draws)
V_c then wanders by about 0.03 m/s and beta_c by about 0.13 rad (7 deg): slow, like Fig. 4.5.

Discretization: within a hold interval w is constant, so (4.4) is a linear ODE with constant
input and is advanced with its exact solution V(t+h) = V e^{-mu h} + (w/mu)(1 - e^{-mu h}).
That is as cheap as Euler, exact for any h, and makes the statistics independent of the plant
step. The low-pass filter (4.1) is likewise discretized exactly for a held input.

Direction: beta_c is kept unwrapped in the process and the filter and is returned wrapped to
(-pi, pi]. Saturating it to [-pi, pi] as the listing does would make the direction stick at
+-pi; wrapping the state would make the low-pass filter swing through 0 at the wrap.

Shore decay (the thesis says only that the current "decreases closer to the shore", Fig. 4.5):
within ``decay_radius_m`` of the shore the speed target is scaled by
floor + (1 - floor) * d / decay_radius_m, d being the distance to the nearest shore point; at
d = 0 it is ``floor_fraction`` of the open-water speed, from decay_radius_m on it is unscaled.
The scaling is applied before the low-pass filter, so the speed falls smoothly as the boat
approaches. 25 m is where the thesis' docking phase starts (ch. 5).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

__all__ = [
    "CurrentParameters",
    "EnvironmentParameterError",
    "GaussMarkovCurrent",
    "WindParameters",
    "shore_decay_factor",
]


class EnvironmentParameterError(ValueError):
    """An environment parameter or input is out of its valid range."""


def _finite(owner: str, name: str, value: object) -> float:
    if not isinstance(value, numbers.Real) or isinstance(value, bool) or not math.isfinite(value):
        raise EnvironmentParameterError(f"{owner}.{name} must be a finite number, got {value!r}")
    return float(value)


def _wrap_pi(angle: float) -> float:
    """Wrap an angle [rad] to (-pi, pi]."""
    wrapped = math.remainder(angle, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


@dataclass(frozen=True)
class CurrentParameters:
    """Ocean current statistics (thesis 4.3).

    Attributes
    ----------
    V_c0 : float
        Initial current speed [m/s], in [V_min, V_max].
    beta_c0 : float
        Initial direction the current flows toward, NED from north clockwise [rad], finite.
    fixed : bool
        True: constant current (no Gauss-Markov process); shore decay still applies.
    mu_V : float
        Mean-reversion rate of V_c in (4.4) [1/s], >= 0.
    sigma_V : float
        Standard deviation of the held noise w_V [m/s^2], >= 0.
    mu_beta : float
        Mean-reversion rate of beta_c [1/s], >= 0.
    sigma_beta : float
        Standard deviation of the held noise w_beta [rad/s], >= 0.
    V_min, V_max : float
        Speed saturation (4.5) [m/s], 0 <= V_min <= V_max.
    hold_s : float
        How long each noise sample is held [s], > 0.
    T_lp_s : float
        Time constant of the low-pass filter (4.1) [s], >= 0 (0 = no filter).
    decay_radius_m : float
        Distance from the shore within which the speed is reduced [m], > 0.
    floor_fraction : float
        Fraction of the open-water speed left at the shore line [-], in [0, 1].
    """

    V_c0: float = 0.2
    beta_c0: float = 0.0
    fixed: bool = False
    mu_V: float = 5e-5
    sigma_V: float = 1.44e-3
    mu_beta: float = 1e-4
    sigma_beta: float = 5.8e-3
    V_min: float = 0.0
    V_max: float = 0.5
    hold_s: float = 2.0
    T_lp_s: float = 1.0
    decay_radius_m: float = 25.0
    floor_fraction: float = 0.2

    def __post_init__(self) -> None:
        owner = "CurrentParameters"
        if not isinstance(self.fixed, bool):
            raise EnvironmentParameterError(f"{owner}.fixed must be a bool, got {self.fixed!r}")
        for name in ("V_c0", "beta_c0"):
            _finite(owner, name, getattr(self, name))
        for name in ("mu_V", "sigma_V", "mu_beta", "sigma_beta", "V_min", "T_lp_s"):
            if _finite(owner, name, getattr(self, name)) < 0.0:
                raise EnvironmentParameterError(
                    f"{owner}.{name} must be >= 0, got {getattr(self, name)!r}"
                )
        for name in ("hold_s", "decay_radius_m"):
            if _finite(owner, name, getattr(self, name)) <= 0.0:
                raise EnvironmentParameterError(
                    f"{owner}.{name} must be > 0, got {getattr(self, name)!r}"
                )
        if _finite(owner, "V_max", self.V_max) < self.V_min:
            raise EnvironmentParameterError(
                f"{owner}.V_max must be >= V_min = {self.V_min!r} m/s, got {self.V_max!r}"
            )
        if not self.V_min <= self.V_c0 <= self.V_max:
            raise EnvironmentParameterError(
                f"{owner}.V_c0 must be in [V_min, V_max] = [{self.V_min!r}, {self.V_max!r}] m/s,"
                f" got {self.V_c0!r}"
            )
        if not 0.0 <= _finite(owner, "floor_fraction", self.floor_fraction) <= 1.0:
            raise EnvironmentParameterError(
                f"{owner}.floor_fraction must be in [0, 1], got {self.floor_fraction!r}"
            )


def shore_decay_factor(distance_to_shore_m: float | None, params: CurrentParameters) -> float:
    """Speed scale near the shore, in [floor_fraction, 1] (see module docstring).

    Parameters
    ----------
    distance_to_shore_m : float or None
        Distance from the boat to the nearest shore point [m], >= 0; None = no shore.
    """
    if distance_to_shore_m is None:
        return 1.0
    d = float(distance_to_shore_m)
    if not math.isfinite(d) or d < 0.0:
        raise EnvironmentParameterError(
            f"distance_to_shore_m must be a finite number >= 0 m, got {distance_to_shore_m!r}"
        )
    a = params.floor_fraction
    return a + (1.0 - a) * min(d / params.decay_radius_m, 1.0)


class GaussMarkovCurrent:
    """Slowly varying ocean current: Gauss-Markov speed and direction, saturated and filtered.

    Parameters
    ----------
    params : CurrentParameters
        Statistics, bounds and filter.
    rng : numpy.random.Generator
        Source of all randomness; the same seed gives the same current.
    """

    def __init__(self, params: CurrentParameters, rng: np.random.Generator) -> None:
        if not isinstance(rng, np.random.Generator):
            raise EnvironmentParameterError(
                f"rng must be a numpy.random.Generator, got {type(rng).__name__}"
            )
        self._p = params
        self._rng = rng
        self._V_gm = params.V_c0  # Gauss-Markov states (4.4), before the filter
        self._beta_gm = params.beta_c0  # unwrapped
        self._V_f = params.V_c0  # low-pass filter states (4.1)
        self._beta_f = params.beta_c0
        self._w_V = 0.0
        self._w_beta = 0.0
        self._hold_left_s = 0.0  # draws the first noise sample on the first step
        self._h_s = math.nan  # step of the cached coefficients (NaN: none yet)
        self._e_V = self._g_V = self._e_beta = self._g_beta = self._a_lp = math.nan

    @property
    def params(self) -> CurrentParameters:
        """The statistics this current was built with."""
        return self._p

    @property
    def V_c(self) -> float:
        """Current speed [m/s], in [0, V_max]."""
        return self._V_f

    @property
    def beta_c(self) -> float:
        """Direction the current flows toward, NED [rad], in (-pi, pi]."""
        return _wrap_pi(self._beta_f)

    def step(self, h_s: float, distance_to_shore_m: float | None = None) -> tuple[float, float]:
        """Advance the current by h_s and return (V_c [m/s], beta_c [rad, (-pi, pi]]).

        Parameters
        ----------
        h_s : float
            Time step [s], > 0.
        distance_to_shore_m : float or None
            Boat's distance to the nearest shore point [m], >= 0; None = open water.
        """
        if h_s != self._h_s:  # per-step coefficients, recomputed only when h changes
            self._set_step(h_s)
        p = self._p
        decay = 1.0 if distance_to_shore_m is None else shore_decay_factor(distance_to_shore_m, p)

        if not p.fixed:
            # Noise is drawn at hold boundaries, i.e. at steps, so hold_s should be a multiple
            # of h; otherwise a sample lasts until the first step boundary past hold_s.
            if self._hold_left_s <= 1e-9 * p.hold_s:
                self._w_V = p.sigma_V * self._rng.standard_normal()
                self._w_beta = p.sigma_beta * self._rng.standard_normal()
                self._hold_left_s += p.hold_s
            self._hold_left_s -= h_s
            # (4.4) exact step with held w; (4.5) saturation of the speed
            V = self._e_V * self._V_gm + self._g_V * self._w_V
            self._V_gm = min(max(V, p.V_min), p.V_max)
            self._beta_gm = self._e_beta * self._beta_gm + self._g_beta * self._w_beta

        # (4.1) low-pass filter, exact for an input held over h
        a = self._a_lp
        self._V_f += a * (self._V_gm * decay - self._V_f)
        self._beta_f += a * (self._beta_gm - self._beta_f)
        return self._V_f, _wrap_pi(self._beta_f)

    def _set_step(self, h_s: float) -> None:
        h = float(h_s)
        if not math.isfinite(h) or h <= 0.0:
            raise EnvironmentParameterError(f"h_s must be a finite number > 0 s, got {h_s!r}")
        p = self._p
        self._e_V, self._g_V = _gauss_markov_coefficients(p.mu_V, h)
        self._e_beta, self._g_beta = _gauss_markov_coefficients(p.mu_beta, h)
        self._a_lp = -math.expm1(-h / p.T_lp_s) if p.T_lp_s > 0.0 else 1.0
        self._h_s = h_s


def _gauss_markov_coefficients(mu: float, h: float) -> tuple[float, float]:
    """(e, g) with x(t + h) = e x(t) + g w: exact solution of x_dot = -mu x + w, w held."""
    if mu == 0.0:
        return 1.0, h
    return math.exp(-mu * h), -math.expm1(-mu * h) / mu


@dataclass(frozen=True)
class WindParameters:
    """Wind statistics: a placeholder that must stay off until wind forces are modelled.

    The thesis neglects wind (tau_wind = 0 in (3.1), section 3.2.5). When added, the wind force
    and moment (Fossen 2011, ch. 10: relative wind speed and angle of attack, projected areas)
    enter the kernel's generalized force next to the propeller thrust, see
    ``plant.otter.otter_derivative_into`` ("tau_wind, tau_wave (3.1) would be added here").

    Attributes
    ----------
    enabled : bool
        Must be False: wind is not modelled yet, and a scenario asking for it must fail loudly.
    speed_mps : float
        Mean wind speed [m/s], >= 0.
    direction_rad : float
        Direction the wind comes from, NED from north clockwise [rad].
    """

    enabled: bool = False
    speed_mps: float = 0.0
    direction_rad: float = 0.0

    def __post_init__(self) -> None:
        if self.enabled is not False:
            raise EnvironmentParameterError(
                f"WindParameters.enabled must be False (wind forces are not modelled yet), "
                f"got {self.enabled!r}"
            )
        if _finite("WindParameters", "speed_mps", self.speed_mps) < 0.0:
            raise EnvironmentParameterError(
                f"WindParameters.speed_mps must be >= 0 m/s, got {self.speed_mps!r}"
            )
        _finite("WindParameters", "direction_rad", self.direction_rad)
