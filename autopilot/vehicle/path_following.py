"""The 50 Hz path-following step in one compiled call: LOS guidance, speed profile, control chain.

Thesis Fig. 4.1 from position to propellers: LOS (3.31) gives chi_r, the surge reference is
the cruise speed or, toward a berth, the distance ramp of ``autopilot.guidance.speed_profile``,
and the control chain (reference models, PI surge, course controller, allocation, energy,
``autopilot.control.control_loop``) gives the shaft speeds, scaled here to the HIL commands in
[-1, 1]. Each part is the very function its class runs (``los_step``, ``surge_ramp_jit``,
``control_chain_step``); this kernel only strings them together, because at 50 Hz the
Python calls between the parts cost more than the parts (``benchmarks/bench_autopilot_step.py``).

A step in which a waypoint is reached is not finished here: the mission logic must run first
(it may change the cruise speed, the berth flag or the route, or end the mission), so the
kernel returns ``REACHED`` after the LOS part and the Vehicle completes the step in Python
with the same chain (``ControlLoop.step``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from autopilot.control.control_loop import control_chain_step
from autopilot.guidance.los import LOS_FINAL, LOS_K, los_step
from autopilot.guidance.speed_profile import surge_ramp_jit

#: Status of :func:`path_following_step`.
OK, REACHED, BAD_POSITION, BAD_CONTROL_INPUT = range(4)

# Layout of the input array: the estimate and dt, the references, the command scaling.
(
    I_NORTH,
    I_EAST,
    I_CHI,
    I_R,
    I_U,
    I_DT,
    I_U_CRUISE,
    I_BERTH,
    I_U_DOCK,
    I_APPROACH_RADIUS,
    I_INV_N_MAX,
    I_INV_N_MIN_ABS,
) = range(12)
#: Length of the input array.
I_SIZE = 12

# Layout of the output array: the LOS output, then the chain's.
(
    F_CHI_R,
    F_E,
    F_ALONG,
    F_D_WAYPOINT,
    F_D_FINAL,
    F_LEG,
    F_FINAL,
    F_N1,
    F_N2,
    F_TAU_1,
    F_TAU_6,
    F_CHI_D,
    F_U_D,
    F_SATURATED,
) = range(14)
#: Length of the output array.
F_SIZE = 14


def shaft_speed_to_command(n: float, inv_n_max: float, inv_n_min_abs: float) -> float:
    """Shaft speed n [rad/s] -> HIL command in [-1, 1] (1 = n_max, -1 = n_min), the inverse of
    the plant's ``plant.thrusters.command_to_shaft_speed``; 1 / n_max and 1 / |n_min| [s/rad]
    given. :func:`path_following_step` runs this source compiled."""
    c = n * inv_n_max if n >= 0.0 else n * inv_n_min_abs
    return 1.0 if c > 1.0 else (-1.0 if c < -1.0 else c)


#: :func:`shaft_speed_to_command` compiled, for the kernels that give HIL commands.
shaft_speed_command_jit = njit(cache=True)(shaft_speed_to_command)


@njit(cache=True)
def path_following_step(
    los_b: np.ndarray,
    legs: np.ndarray,
    chain: np.ndarray,
    inp: np.ndarray,
    out: np.ndarray,
) -> tuple[int, float, float]:
    """One step; (status, left command, right command), commands in [-1, 1].

    Parameters
    ----------
    los_b, legs : ndarray
        The LosGuidance's buffer and legs (``autopilot.guidance.los``).
    chain : ndarray
        The ControlLoop's buffer (``autopilot.control.control_loop``).
    inp : ndarray, shape (I_SIZE,)
        The inputs (layout ``I_*``): estimated position ``I_NORTH``, ``I_EAST`` [m], local
        NED; estimated course ``I_CHI`` [rad], yaw rate ``I_R`` [rad/s], surge speed ``I_U``
        [m/s]; ``I_DT`` the time since the previous step [s], >= 0; ``I_U_CRUISE`` the
        cruise speed [m/s]; ``I_BERTH`` 1.0 when the active target is a berth (the surge
        reference then ramps down with the distance to it), else 0.0; ``I_U_DOCK`` and
        ``I_APPROACH_RADIUS``, docking speed [m/s] and ramp radius [m] of the speed profile
        (used with ``I_BERTH``); ``I_INV_N_MAX``, ``I_INV_N_MIN_ABS``, 1 / n_max and
        1 / |n_min| [s/rad] of the command scaling.
    out : ndarray, shape (F_SIZE,)
        Receives the LOS and chain outputs (layout ``F_*``).

    Returns
    -------
    (int, float, float)
        OK: the commands; REACHED: waypoints were reached (LOS state advanced, ``out`` has the
        LOS part, the chain untouched, commands 0); BAD_POSITION / BAD_CONTROL_INPUT: a
        non-finite input or a negative dt, nothing changed.
    """
    north_m = inp[I_NORTH]
    east_m = inp[I_EAST]
    chi = inp[I_CHI]
    r = inp[I_R]
    u = inp[I_U]
    dt = inp[I_DT]
    u_cruise = inp[I_U_CRUISE]
    if north_m - north_m != 0.0 or east_m - east_m != 0.0 or not dt >= 0.0:
        return BAD_POSITION, 0.0, 0.0
    if (chi - chi) + (r - r) + (u - u) + (u_cruise - u_cruise) != 0.0:
        return BAD_CONTROL_INPUT, 0.0, 0.0
    k_before = los_b[LOS_K]
    final_before = los_b[LOS_FINAL]
    chi_r, e, along, d_wp, d_final, k, final = los_step(los_b, legs, north_m, east_m, dt)
    out[F_CHI_R] = chi_r
    out[F_E] = e
    out[F_ALONG] = along
    out[F_D_WAYPOINT] = d_wp
    out[F_D_FINAL] = d_final
    out[F_LEG] = k
    out[F_FINAL] = 1.0 if final else 0.0
    if k != k_before or out[F_FINAL] != final_before:
        return REACHED, 0.0, 0.0
    if inp[I_BERTH] != 0.0:
        u_r = surge_ramp_jit(u_cruise, inp[I_U_DOCK], inp[I_APPROACH_RADIUS], d_final)
    else:
        u_r = u_cruise
    ok, n1, n2, tau_1, tau_6, chi_d, u_d, saturated = control_chain_step(
        chain, chi, r, u, chi_r, u_r, dt
    )
    if not ok:
        return BAD_CONTROL_INPUT, 0.0, 0.0
    out[F_N1] = n1
    out[F_N2] = n2
    out[F_TAU_1] = tau_1
    out[F_TAU_6] = tau_6
    out[F_CHI_D] = chi_d
    out[F_U_D] = u_d
    out[F_SATURATED] = 1.0 if saturated else 0.0
    inv_n_max = inp[I_INV_N_MAX]
    inv_n_min_abs = inp[I_INV_N_MIN_ABS]
    return (
        OK,
        shaft_speed_command_jit(n1, inv_n_max, inv_n_min_abs),
        shaft_speed_command_jit(n2, inv_n_max, inv_n_min_abs),
    )
