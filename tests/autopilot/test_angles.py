"""ssa and its compiled twin give the same bits (the controllers' kernels use the twin)."""

from __future__ import annotations

import math

import numpy as np

from autopilot.angles import ssa, ssa_jit


def test_ssa_jit_is_ssa_bit_for_bit_edges_included():
    rng = np.random.default_rng(3)
    angles = [
        *rng.uniform(-40.0, 40.0, 20_000),
        math.pi,
        -math.pi,
        3.0 * math.pi,
        -3.0 * math.pi,
        0.0,
        -0.0,
        1e-300,
        math.nextafter(math.pi, 4.0),
        math.nextafter(-math.pi, -4.0),
    ]
    for a in angles:
        assert ssa_jit(a) == ssa(a), a
    assert ssa_jit(-math.pi) == math.pi  # half-open at -pi, as ssa
    assert math.isnan(ssa_jit(math.inf))  # kernels check their outputs for NaN
