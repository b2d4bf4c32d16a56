"""The kernels' hypot, min and max give the interpreter's bits (a distance that differs in its
last bit gives another flight once a rule moves into a kernel)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from autopilot.kernel_math import hypot_jit, py_max, py_min


@njit(cache=True)
def _hypots(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    out = np.empty(x.size)
    for i in range(x.size):
        out[i] = hypot_jit(x[i], y[i])
    return out


def test_hypot_jit_is_math_hypot_bit_for_bit_where_the_c_library_is_not():
    rng = np.random.default_rng(7)
    for scale in (1e-310, 1e-3, 1.0, 250.0, 1e300):
        x = rng.normal(size=20_000) * scale
        y = rng.normal(size=20_000) * scale * rng.uniform(0.0, 5.0, size=20_000)
        expected = np.array(list(map(math.hypot, x.tolist(), y.tolist())))
        got = _hypots(x, y)
        assert np.array_equal(got.view(np.int64), expected.view(np.int64)), scale
    # the C library's hypot, what numba's math.hypot is, differs on such a set
    x, y = rng.normal(size=20_000) * 30.0, rng.normal(size=20_000) * 30.0
    c_library = np.hypot(x, y)
    interpreter = np.array(list(map(math.hypot, x.tolist(), y.tolist())))
    assert not np.array_equal(c_library, interpreter)


def test_hypot_jit_edges_are_those_of_math_hypot():
    edges = [
        (0.0, 0.0),
        (-0.0, 0.0),
        (3.0, -4.0),
        (5e-324, 5e-324),
        (1e308, 1e308),
        (math.inf, math.nan),
        (math.nan, -math.inf),
        (2.0, math.inf),
    ]
    for x, y in edges:
        assert hypot_jit(x, y) == math.hypot(x, y), (x, y)
    assert math.isnan(hypot_jit(math.nan, 1.0))


def test_py_min_and_py_max_keep_the_argument_the_builtins_keep():
    cases = [(0.0, -0.0), (-0.0, 0.0), (1.0, 2.0), (2.0, 1.0), (math.nan, 1.0), (1.0, math.nan)]
    for a, b in cases:
        for ours, builtin in ((py_max, max), (py_min, min)):
            got, expected = ours(a, b), builtin(a, b)
            assert (math.isnan(got) and math.isnan(expected)) or (
                got == expected and math.copysign(1.0, got) == math.copysign(1.0, expected)
            ), (ours, a, b)
