"""The autopilot's angle wrapping: the smallest signed angle, in (-pi, pi].

Thesis section 3.3 states that atan2 confines angles to (-pi, pi]; every wrapped angle of the
autopilot (course, heading, course errors) uses :func:`ssa` in Python or :func:`ssa_jit` in the
numba kernels of the filter, guidance and controllers (the same C ``fmod``, so bit-identical:
tests/autopilot/test_angles.py), so that the half-open convention is the same everywhere
(Fossen, Handbook of Marine Craft Hydrodynamics and Motion Control, 2nd ed., "ssa", the
smallest signed angle). The plant (``plant.geodesy.wrap_pi``) and the ground station
(``gcs.metrics.wrap_pi``, on arrays) have one each: neither imports the autopilot's cores.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_PI = math.pi
_TWO_PI = 2.0 * math.pi


def ssa(angle: float) -> float:
    """Wrap an angle to the smallest signed angle in (-pi, pi].

    Parameters
    ----------
    angle : float
        Any finite angle [rad].

    Returns
    -------
    float
        The equivalent angle [rad] in (-pi, pi]; -pi maps to +pi. A NaN passes through as NaN
        (callers check their outputs); an infinite angle raises ``ValueError`` (from ``math.fmod``).

    Examples
    --------
    >>> ssa(3.0 * math.pi) == math.pi
    True
    >>> round(ssa(math.radians(350.0)), 12) == round(math.radians(-10.0), 12)
    True
    """
    # fmod keeps the sign of its first argument: shift so that the result of fmod lies in
    # (-2 pi, 2 pi), fold non-positive values up, shift back. -pi + 2 pi k lands on +pi.
    a = math.fmod(angle + _PI, _TWO_PI)
    if a <= 0.0:
        a += _TWO_PI
    return a - _PI


@njit(cache=True)
def ssa_jit(angle: float) -> float:
    """:func:`ssa` for numba kernels, bit for bit (numba has no ``math.fmod``; ``np.fmod`` on
    scalars is the same C function). Called from Python it costs a dispatch: use ``ssa`` there."""
    a = np.fmod(angle + _PI, _TWO_PI)
    if a <= 0.0:
        a += _TWO_PI
    return a - _PI
