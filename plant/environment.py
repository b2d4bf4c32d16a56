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

Speed: one step is the allocation-free kernel :func:`gauss_markov_step` on a packed state
(``CUR_*`` layout) and packed coefficients (``CC_*``), with the held noise taken from a block of
standard normals drawn ``CURRENT_NOISE_ROWS`` draws at a time from the Generator.
:class:`GaussMarkovCurrent` wraps it for Python; :mod:`plant.sim` calls the same kernel inside
its fused plant step, so that the current costs no extra call from Python.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np
from numba import njit

from plant.geodesy import wrap_pi_kernel

__all__ = [
    "CC_FLOOR",
    "CC_N",
    "CC_RADIUS",
    "CURRENT_NOISE_ROWS",
    "CUR_BETA_C",
    "CUR_N",
    "CUR_V_C",
    "CurrentParameters",
    "EnvironmentParameterError",
    "GaussMarkovCurrent",
    "WindParameters",
    "gauss_markov_step",
    "shore_decay_factor",
    "shore_decay_kernel",
]

CURRENT_NOISE_ROWS = 64
"""Held-noise draws (w_V, w_beta) taken from the Generator at a time [-] (128 s at hold 2 s)."""

# Layout of the packed current state (see GaussMarkovCurrent.kernel_state).
CUR_V_GM = 0  # Gauss-Markov speed (4.4), saturated (4.5), before the filter [m/s]
CUR_BETA_GM = 1  # Gauss-Markov direction, unwrapped [rad]
CUR_V_F = 2  # low-pass filter states (4.1) [m/s], [rad] (unwrapped)
CUR_BETA_F = 3
CUR_W_V = 4  # held noise w_V [m/s^2], w_beta [rad/s]
CUR_W_BETA = 5
CUR_HOLD_LEFT = 6  # time left before the next noise draw [s]
CUR_ROW = 7  # next unused row of the noise block [-]
CUR_V_C = 8  # output: V_c = V_f [m/s]
CUR_BETA_C = 9  # output: beta_c = beta_f wrapped to (-pi, pi] [rad]
CUR_N = 10

# Layout of the packed coefficients (see GaussMarkovCurrent.kernel_constants).
CC_E_V = 0  # (4.4) exact step x(t+h) = e x + g w, speed ...
CC_G_V = 1
CC_E_BETA = 2  # ... and direction
CC_G_BETA = 3
CC_A_LP = 4  # (4.1) low-pass gain per step [-]
CC_SIGMA_V = 5  # [m/s^2]
CC_SIGMA_BETA = 6  # [rad/s]
CC_V_MIN = 7  # (4.5) [m/s]
CC_V_MAX = 8
CC_HOLD = 9  # hold_s [s]
CC_H = 10  # step h [s]
CC_FIXED = 11  # 1.0: fixed current (no Gauss-Markov process)
CC_FLOOR = 12  # shore decay floor_fraction [-]
CC_RADIUS = 13  # shore decay_radius_m [m]
CC_N = 14


class EnvironmentParameterError(ValueError):
    """An environment parameter or input is out of its valid range."""


def _finite(owner: str, name: str, value: object) -> float:
    if not isinstance(value, numbers.Real) or isinstance(value, bool) or not math.isfinite(value):
        raise EnvironmentParameterError(f"{owner}.{name} must be a finite number, got {value!r}")
    return float(value)


@njit(cache=True)
def shore_decay_kernel(d_m: float, floor_fraction: float, decay_radius_m: float) -> float:
    """Speed scale floor + (1 - floor) min(d / decay_radius_m, 1) [-], d_m >= 0 unchecked.

    The compiled core of :func:`shore_decay_factor` (see the module docstring), callable from
    the fused plant kernel.
    """
    return floor_fraction + (1.0 - floor_fraction) * min(d_m / decay_radius_m, 1.0)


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
    return shore_decay_kernel(d, params.floor_fraction, params.decay_radius_m)


@njit(cache=True)
def gauss_markov_step(x: np.ndarray, c: np.ndarray, noise: np.ndarray, decay: float) -> bool:
    """Advance the packed current state by one step h (allocation-free kernel).

    Parameters
    ----------
    x : (CUR_N,) float64 array
        Current state (``CUR_*`` layout), updated in place; x[CUR_V_C], x[CUR_BETA_C] receive
        V_c [m/s] and beta_c [rad, (-pi, pi]] after the step.
    c : (CC_N,) float64 array
        Coefficients for the step h (``CC_*`` layout).
    noise : (rows, 2) float64 array
        Standard normal samples for (w_V, w_beta); row x[CUR_ROW] is the next one used.
    decay : float
        Shore scale of the speed target [-], in [floor_fraction, 1] (1 in open water).

    Returns
    -------
    bool
        True when this step used the last row of ``noise``: refill it before the next step
        (x[CUR_ROW] is already back at 0).
    """
    exhausted = False
    if c[CC_FIXED] == 0.0:
        # Noise is drawn at hold boundaries, i.e. at steps, so hold_s should be a multiple
        # of h; otherwise a sample lasts until the first step boundary past hold_s.
        if x[CUR_HOLD_LEFT] <= 1e-9 * c[CC_HOLD]:
            row = int(x[CUR_ROW])
            x[CUR_W_V] = c[CC_SIGMA_V] * noise[row, 0]
            x[CUR_W_BETA] = c[CC_SIGMA_BETA] * noise[row, 1]
            row += 1
            if row == noise.shape[0]:
                row = 0
                exhausted = True
            x[CUR_ROW] = row
            x[CUR_HOLD_LEFT] += c[CC_HOLD]
        x[CUR_HOLD_LEFT] -= c[CC_H]
        # (4.4) exact step with held w; (4.5) saturation of the speed
        V = c[CC_E_V] * x[CUR_V_GM] + c[CC_G_V] * x[CUR_W_V]
        x[CUR_V_GM] = min(max(V, c[CC_V_MIN]), c[CC_V_MAX])
        x[CUR_BETA_GM] = c[CC_E_BETA] * x[CUR_BETA_GM] + c[CC_G_BETA] * x[CUR_W_BETA]
    # (4.1) low-pass filter, exact for an input held over h
    a = c[CC_A_LP]
    x[CUR_V_F] += a * (x[CUR_V_GM] * decay - x[CUR_V_F])
    x[CUR_BETA_F] += a * (x[CUR_BETA_GM] - x[CUR_BETA_F])
    x[CUR_V_C] = x[CUR_V_F]
    x[CUR_BETA_C] = wrap_pi_kernel(x[CUR_BETA_F])
    return exhausted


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
        self._x = self.kernel_state()
        self._noise = np.empty((CURRENT_NOISE_ROWS, 2))
        self._noise_drawn = False  # the first block is drawn on the first step
        self._h_s = math.nan  # step of the cached coefficients (NaN: none yet)
        self._c = np.full(CC_N, math.nan)

    @property
    def params(self) -> CurrentParameters:
        """The statistics this current was built with."""
        return self._p

    @property
    def V_c(self) -> float:
        """Current speed [m/s], in [0, V_max]."""
        return float(self._x[CUR_V_C])

    @property
    def beta_c(self) -> float:
        """Direction the current flows toward, NED [rad], in (-pi, pi]."""
        return float(self._x[CUR_BETA_C])

    def kernel_state(self) -> np.ndarray:
        """The initial packed state for :func:`gauss_markov_step`, (CUR_N,) float64 (new).

        Both Gauss-Markov and filter states start at (V_c0, beta_c0); the first step draws the
        first noise sample (hold time left 0, noise row 0).
        """
        p = self._p
        x = np.zeros(CUR_N)
        x[CUR_V_GM] = x[CUR_V_F] = x[CUR_V_C] = p.V_c0
        x[CUR_BETA_GM] = x[CUR_BETA_F] = p.beta_c0
        x[CUR_BETA_C] = wrap_pi_kernel(p.beta_c0)
        return x

    def kernel_constants(self, h_s: float) -> np.ndarray:
        """Packed coefficients of one step h_s [s] (> 0) for :func:`gauss_markov_step` (new)."""
        h = float(h_s)
        if not math.isfinite(h) or h <= 0.0:
            raise EnvironmentParameterError(f"h_s must be a finite number > 0 s, got {h_s!r}")
        p = self._p
        c = np.empty(CC_N)
        c[CC_E_V], c[CC_G_V] = _gauss_markov_coefficients(p.mu_V, h)
        c[CC_E_BETA], c[CC_G_BETA] = _gauss_markov_coefficients(p.mu_beta, h)
        c[CC_A_LP] = -math.expm1(-h / p.T_lp_s) if p.T_lp_s > 0.0 else 1.0
        c[CC_SIGMA_V] = p.sigma_V
        c[CC_SIGMA_BETA] = p.sigma_beta
        c[CC_V_MIN] = p.V_min
        c[CC_V_MAX] = p.V_max
        c[CC_HOLD] = p.hold_s
        c[CC_H] = h
        c[CC_FIXED] = 1.0 if p.fixed else 0.0
        c[CC_FLOOR] = p.floor_fraction
        c[CC_RADIUS] = p.decay_radius_m
        return c

    def fill_noise(self, out: np.ndarray) -> None:
        """Fill ``out`` (rows, 2), C-contiguous float64, with standard normals from the Generator.

        Column 0 feeds w_V, column 1 w_beta (one row per hold interval).
        """
        self._rng.standard_normal(out=out)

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
            self._c = self.kernel_constants(h_s)
            self._h_s = h_s
        decay = shore_decay_factor(distance_to_shore_m, self._p)
        if not self._noise_drawn:
            self.fill_noise(self._noise)
            self._noise_drawn = True
        if gauss_markov_step(self._x, self._c, self._noise, decay):
            self.fill_noise(self._noise)
        return float(self._x[CUR_V_C]), float(self._x[CUR_BETA_C])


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
