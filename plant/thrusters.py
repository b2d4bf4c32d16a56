"""Otter propellers: asymmetric thrust, shaft-speed limits and shaft dynamics (thesis 3.2.5).

Each of the two fixed aft propellers gives the thrust (3.24)-(3.27)

    T_i = k_pos n_i |n_i|   if n_i > 0,      T_i = k_neg n_i |n_i|   otherwise,

with the shaft speed n_i [rad/s] limited to [n_min, n_max] (3.30), the limits being the speeds
that give half the measured bollard pull per propeller (24.4 kgf forward, 13.6 kgf astern).
The thesis assumed an instantaneous shaft (its section 6.2.4 lists thruster dynamics as future
work); T_n_s > 0 adds a first-order lag n_dot = (n_cmd - n) / T_n, integrated by
:mod:`plant.integrator`.

The HIL link carries a normalized command c in [-1, 1] per propeller, mapped linearly and
asymmetrically: c = 1 is n_max, c = -1 is n_min, c = 0 is a stopped shaft.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np
from numba import njit

__all__ = [
    "THR_K_NEG",
    "THR_K_POS",
    "THR_N_MAX",
    "THR_N_MIN",
    "THR_T_N",
    "ThrusterParameterError",
    "ThrusterParameters",
    "command_to_shaft_speed",
    "saturate_shaft_speed",
    "shaft_speed_derivative",
    "thrust_N",
]

# Offsets into ThrusterParameters.kernel_constants()
THR_K_POS = 0
THR_K_NEG = 1
THR_N_MIN = 2
THR_N_MAX = 3
THR_T_N = 4


class ThrusterParameterError(ValueError):
    """A thruster parameter or command is invalid."""


@dataclass(frozen=True)
class ThrusterParameters:
    """Propeller data of the Otter (``otter.m`` listing; Appendix A rounds k to 4 decimals).

    Attributes
    ----------
    k_pos : float
        Thrust coefficient for positive shaft speed [N s^2/rad^2], > 0. 0.02216/2 = 0.01108
        (Appendix A: 0.0111).
    k_neg : float
        Thrust coefficient for negative shaft speed [N s^2/rad^2], > 0. 0.01289/2 = 0.006445
        (Appendix A: 0.0064).
    T_n_s : float
        Shaft time constant [s], >= 0. 0 = instantaneous, as in the thesis; 0.1 s is what
        Fossen's later Otter simulations use.
    g : float
        Acceleration of gravity [m/s^2], > 0 (converts the bollard pull in kgf).
    bollard_pos_kgf, bollard_neg_kgf : float
        Measured bollard pull of both propellers forward / astern [kgf], > 0 (24.4 and 13.6).
    """

    k_pos: float = 0.02216 / 2
    k_neg: float = 0.01289 / 2
    T_n_s: float = 0.0
    g: float = 9.81
    bollard_pos_kgf: float = 24.4
    bollard_neg_kgf: float = 13.6

    def __post_init__(self) -> None:
        for name in ("k_pos", "k_neg", "g", "bollard_pos_kgf", "bollard_neg_kgf"):
            value = getattr(self, name)
            if not _is_finite_number(value) or value <= 0.0:
                raise ThrusterParameterError(
                    f"ThrusterParameters.{name} must be a finite number > 0, got {value!r}"
                )
        if not _is_finite_number(self.T_n_s) or self.T_n_s < 0.0:
            raise ThrusterParameterError(
                f"ThrusterParameters.T_n_s must be a finite number >= 0 s, got {self.T_n_s!r}"
            )

    @property
    def n_max(self) -> float:
        """Largest shaft speed [rad/s], (3.30a): sqrt(0.5 * 24.4 g / k_pos) = 103.93."""
        return math.sqrt(0.5 * self.bollard_pos_kgf * self.g / self.k_pos)

    @property
    def n_min(self) -> float:
        """Most negative shaft speed [rad/s], (3.30b) with the listing's sign: -101.74."""
        return -math.sqrt(0.5 * self.bollard_neg_kgf * self.g / self.k_neg)

    def kernel_constants(self) -> np.ndarray:
        """Packed float64 [k_pos, k_neg, n_min, n_max, T_n_s] for the integrator kernels."""
        out = np.empty(5)
        out[THR_K_POS] = self.k_pos
        out[THR_K_NEG] = self.k_neg
        out[THR_N_MIN] = self.n_min
        out[THR_N_MAX] = self.n_max
        out[THR_T_N] = self.T_n_s
        return out

    def command_to_shaft_speed(self, c: float | np.ndarray) -> float | np.ndarray:
        """Normalized HIL command -> shaft speed [rad/s] (:func:`command_to_shaft_speed`).

        Parameters
        ----------
        c : float or array
            Command [-]; clamped to [-1, 1]. c >= 0 gives c n_max, c < 0 gives c |n_min|
            (so c = -1 is n_min). NaN raises ThrusterParameterError.

        Returns
        -------
        float or array
            Shaft speed in [n_min, n_max] [rad/s], same shape as ``c``.
        """
        c_arr = np.asarray(c, dtype=float)
        if np.any(np.isnan(c_arr)):
            raise ThrusterParameterError(f"propeller command must not be NaN, got {c!r}")
        n_min, n_max = self.n_min, self.n_max
        n = np.array([command_to_shaft_speed(x, n_min, n_max) for x in c_arr.flat])
        return float(n[0]) if c_arr.ndim == 0 else n.reshape(c_arr.shape)


def _is_finite_number(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


@njit(cache=True)
def thrust_N(n: float, k_pos: float, k_neg: float) -> float:
    """Propeller thrust [N], positive forward, from shaft speed n [rad/s] (3.24)-(3.27b)."""
    if n > 0.0:
        return k_pos * n * abs(n)
    return k_neg * n * abs(n)


@njit(cache=True)
def command_to_shaft_speed(c: float, n_min: float, n_max: float) -> float:
    """The HIL link's command map: c in [-1, 1] (clamped) -> shaft speed [rad/s].

    Linear and asymmetric: c >= 0 gives c n_max, c < 0 gives c |n_min|, so c = -1 is n_min
    (< 0) and c = 0 a stopped shaft. The autopilot's inverse is
    ``autopilot.vehicle.path_following.shaft_speed_to_command``.
    """
    c = min(1.0, max(-1.0, c))
    return c * (n_max if c >= 0.0 else -n_min)


@njit(cache=True)
def saturate_shaft_speed(n: float, n_min: float, n_max: float) -> float:
    """Clamp a shaft speed to the physical limits [n_min, n_max] [rad/s] (3.30)."""
    if n > n_max:
        return n_max
    if n < n_min:
        return n_min
    return n


@njit(cache=True)
def shaft_speed_derivative(n: float, n_cmd: float, T_n: float) -> float:
    """First-order shaft dynamics n_dot = (n_cmd - n) / T_n [rad/s^2]; T_n > 0 [s].

    T_n = 0 (instantaneous shaft) has no derivative: the integrator then sets n = n_cmd.
    """
    if T_n <= 0.0:
        raise ValueError("shaft_speed_derivative needs T_n > 0; T_n = 0 means n = n_cmd")
    return (n_cmd - n) / T_n
