"""Python's float built-ins that numba kernels use, bit for bit the interpreter's: ``math.hypot``
(:func:`hypot_jit`), ``min`` and ``max`` (:func:`py_min`, :func:`py_max`), so that a rule moved
from Python into a kernel keeps its flights (tests/autopilot/test_kernel_math.py compares them
with the built-ins).

numba's ``math.hypot`` is the C library's, which rounds differently from CPython's (since 3.8
CPython computes the norm with extended precision, Neumaier-style compensated sums of the
split squares, and one Newton correction of the square root, ``vector_norm`` in
``Modules/mathmodule.c``). The two disagree in the last bit for about one argument pair in
two hundred, and a distance that feeds a reference (the docking speed ramp) then gives another
flight. :func:`hypot_jit` is that algorithm, in the same order of operations. numba's ``min``
and ``max`` of two floats may pick the other zero or NaN than the interpreter's, which keeps
its first argument unless the second is strictly smaller (larger).
"""

from __future__ import annotations

import math

from numba import njit

#: 2**27 + 1: Veltkamp's split of a double into two halves of 26 bits.
_T27 = 134217729.0


@njit(cache=True)
def _norm_scaled(x: float, y: float, scale: float) -> float:
    """sqrt(x^2 + y^2) of |x|, |y| < 1 after scaling by a power of two, compensated."""
    csum = 1.0
    frac1 = 0.0
    frac2 = 0.0
    frac3 = 0.0
    for v in (x * scale, y * scale):
        t = v * _T27
        hi = t - (t - v)
        lo = v - hi
        w = hi * hi
        old = csum
        csum += w
        frac1 += (old - csum) + w
        w = 2.0 * hi * lo
        old = csum
        csum += w
        frac2 += (old - csum) + w
        frac3 += lo * lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2 + frac3))
    t = h * _T27
    hi = t - (t - h)
    lo = h - hi
    w = -hi * hi
    old = csum
    csum += w
    frac1 += (old - csum) + w
    w = -2.0 * hi * lo
    old = csum
    csum += w
    frac2 += (old - csum) + w
    w = -lo * lo
    old = csum
    csum += w
    frac3 += (old - csum) + w
    w = csum - 1.0 + (frac1 + frac2 + frac3)
    return (h + w / (2.0 * h)) / scale


@njit(cache=True)
def hypot_jit(x: float, y: float) -> float:
    """sqrt(x^2 + y^2) [the unit of x and y], as ``math.hypot(x, y)`` gives it, bit for bit:
    inf if either is infinite, else NaN if either is NaN."""
    x = abs(x)
    y = abs(y)
    big = y if y > x else x
    if math.isinf(x) or math.isinf(y):
        return math.inf
    if math.isnan(x) or math.isnan(y):
        return math.nan
    if big == 0.0:
        return big
    _, e = math.frexp(big)
    if e >= -1023:
        return _norm_scaled(x, y, math.ldexp(1.0, -e))
    # subnormal: 2**-e would overflow, so divide by the larger one instead
    a = x / big
    b = y / big
    csum = 1.0
    frac1 = 0.0
    for w in (a * a, b * b):
        old = csum
        csum += w
        frac1 += (old - csum) + w
    return big * math.sqrt(csum - 1.0 + frac1)


@njit(cache=True)
def py_max(a: float, b: float) -> float:
    """Python's ``max(a, b)`` of two floats: ``a`` unless ``b > a``."""
    return b if b > a else a


@njit(cache=True)
def py_min(a: float, b: float) -> float:
    """Python's ``min(a, b)`` of two floats: ``a`` unless ``b < a``."""
    return b if b < a else a
