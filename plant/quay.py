"""The quay: a solid block the boat cannot pass, and the speed at which it hits it.

The quay of a scenario's ``[dock]`` is a rectangular block: its face is the line through the
point ``quay_offset_m`` ahead of the berth along the berth heading, normal to it, ``quay_length_m``
long, and it reaches ``QUAY_DEPTH_M`` behind the face. The hull is the Otter's rectangle
(L = 2.0 m, B = 1.08 m, centred on CO).

After each integration step the four hull corners are tested against the block. A corner inside
is a contact: the boat is moved back along the face normal by the deepest penetration, the
normal component of its velocity over ground into the quay is removed (a fendered, inelastic
contact, restitution 0) and the tangential component is reduced by Coulomb friction,
``mu`` times the normal velocity removed (the impulse ratio; fenders grip). The normal speed
removed at the first step of a contact is the impact speed.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Depth of the quay block behind its face [m].
QUAY_DEPTH_M = 5.0
#: Otter hull half-length and half-beam [m] (thesis Appendix A: L = 2.0 m, B = 1.08 m).
HULL_HALF_LENGTH_M = 1.0
HULL_HALF_BEAM_M = 0.54
#: Fender friction coefficient [-].
FENDER_MU = 0.6

# Layout of the constants array of quay_contact.
Q_FACE_N, Q_FACE_E, Q_COS, Q_SIN, Q_HALF_LENGTH, Q_DEPTH, Q_HULL_A, Q_HULL_B, Q_MU = range(9)
Q_N = 9


def quay_constants(dock) -> np.ndarray:
    """The constants of :func:`quay_contact` for a ``plant.scenario.DockPose``."""
    c, s = math.cos(dock.heading_rad), math.sin(dock.heading_rad)
    q = np.zeros(Q_N)
    q[Q_FACE_N] = dock.north_m + dock.quay_offset_m * c
    q[Q_FACE_E] = dock.east_m + dock.quay_offset_m * s
    q[Q_COS], q[Q_SIN] = c, s
    q[Q_HALF_LENGTH] = 0.5 * dock.quay_length_m
    q[Q_DEPTH] = QUAY_DEPTH_M
    q[Q_HULL_A], q[Q_HULL_B] = HULL_HALF_LENGTH_M, HULL_HALF_BEAM_M
    q[Q_MU] = FENDER_MU
    return q


@njit(cache=True)
def quay_contact(s: np.ndarray, q: np.ndarray) -> float:
    """Resolve a contact of the state ``s`` with the quay, in place.

    Parameters
    ----------
    s : ndarray, shape (14,)
        Plant state [u v w p q r x y z phi theta psi n1 n2] (body velocities [m/s], NED
        position [m], psi [rad]); position, u and v are changed on contact.
    q : ndarray, shape (Q_N,)
        :func:`quay_constants`.

    Returns
    -------
    float
        -1.0 without contact, else the normal speed into the quay removed [m/s], >= 0.
    """
    cp, sp = math.cos(s[11]), math.sin(s[11])
    c, sn = q[Q_COS], q[Q_SIN]
    depth = 0.0
    for ia in (-1.0, 1.0):
        for ib in (-1.0, 1.0):
            a, b = ia * q[Q_HULL_A], ib * q[Q_HULL_B]
            pn = s[6] + cp * a - sp * b - q[Q_FACE_N]
            pe = s[7] + sp * a + cp * b - q[Q_FACE_E]
            along = pn * c + pe * sn
            lateral = -pn * sn + pe * c
            if 0.0 < along < q[Q_DEPTH] and abs(lateral) <= q[Q_HALF_LENGTH] and along > depth:
                depth = along
    if depth <= 0.0:
        return -1.0
    s[6] -= depth * c
    s[7] -= depth * sn
    vn = cp * s[0] - sp * s[1]
    ve = sp * s[0] + cp * s[1]
    into = vn * c + ve * sn
    if into <= 0.0:
        return 0.0
    tangential = -vn * sn + ve * c
    slowed = max(abs(tangential) - q[Q_MU] * into, 0.0)
    tangential = math.copysign(slowed, tangential)
    vn = -tangential * sn
    ve = tangential * c
    s[0] = cp * vn + sp * ve
    s[1] = -sp * vn + cp * ve
    return into


@njit(cache=True)
def contact_step(
    s: np.ndarray, q: np.ndarray, in_contact: bool, truth: np.ndarray
) -> tuple[float, bool]:
    """The quay contact of one plant step, in place: :func:`quay_contact` of the state ``s``
    (14,), the corrected state copied into ``truth`` [1:15] (the step's truth row) while in
    contact. Returns (impact_mps, in_contact): the speed into the quay [m/s] at the step a
    contact begins (``in_contact`` False before it), else 0.0; and whether ``s`` touches it."""
    into = quay_contact(s, q)
    impact = into if into > 0.0 and not in_contact else 0.0
    touching = into >= 0.0
    if touching:
        for i in range(s.shape[0]):
            truth[1 + i] = s[i]
    return impact, touching
