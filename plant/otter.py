"""Otter USV 6-DOF model: constant matrices and the equations of motion (thesis section 3.2).

The model is the one of the thesis, eq. (3.1) with currents as relative velocity (4.2)-(4.3),

    M nu_dot + C(nu) nu_r + D nu_r + d_cf(nu_r) + G eta + g_0 = tau,
    eta_dot = J(eta) nu,

transcribed term by term from Fossen's MSS ``otter.m`` as listed in the thesis' Appendix C
(revision 2019-10-14). Where the thesis text and the listing disagree, the listing wins, because
it is the code that produced the thesis' figures and its Appendix A numbers:

- added mass in roll, pitch and yaw uses the inertia, K_pdot = -0.2 Ig[0, 0] etc.; the text's
  (3.10d-f) "-0.2 R44" is a typo (it would not even have the unit of an inertia);
- the listing's Ig is already moved to CO (parallel axis) and is then moved again with H(r_g);
  that double counting is what gives N_r = -90.53 (Appendix A) and is kept;
- C is built from the absolute velocity nu but multiplied by nu_r (thesis (4.3) writes
  C(nu_r) nu_r). Later MSS versions also add the current's body-frame rotation term
  (Dnu_c = [r v_c, -r u_c, 0, 0, 0, 0]); the thesis did not, so neither do we;
- the ballast vector is g_0 = [0, 0, 0, 0, 320, 0] (a pitch trim moment) while Appendix A lists
  K_ballast = -320 (roll) and M_ballast = 0. The listing's vector is used.

The constants are built once by :meth:`OtterModel.from_parameters`; the per-step work is the
allocation-free numba kernel :func:`otter_derivative_into` (``otter_derivative`` is the
allocating convenience form). State x = [u v w p q r x y z phi theta psi] (body FRD velocities,
NED position and ZYX Euler angles), SI units, radians.

References
----------
The thesis (Torvund 2020, see README.md) ch. 3.2, 4.3, Appendix A and C; T. I. Fossen, Handbook
of Marine Craft Hydrodynamics and Motion Control (2011), MSS toolbox ``otter.m``, ``m2c.m``,
``Hoerner.m``.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from importlib import resources

import numpy as np
from numba import njit

__all__ = [
    "Hmtrx",
    "OtterModel",
    "OtterParameterError",
    "OtterParameters",
    "Rzyx",
    "Smtrx",
    "Tzyx",
    "hoerner_cd2d",
    "m2c",
    "otter_derivative",
    "otter_derivative_into",
]


class OtterParameterError(ValueError):
    """An Otter hull parameter is out of its valid range."""


# ---------------------------------------------------------------------------------------------
# Parameters (Appendix A, listing "Main data")
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class OtterParameters:
    """Physical parameters of the Otter USV (thesis Table A.1 and the ``otter.m`` listing).

    Attributes
    ----------
    m : float
        Hull mass [kg], > 0.
    mp : float
        Payload mass [kg], >= 0 (the listing allows up to 45 kg).
    rp : tuple of 3 float
        Payload location from CO, body FRD [m].
    rg : tuple of 3 float
        Hull centre of gravity from CO, body FRD [m] (hull only; payload is added in the model).
    L, B : float
        Length and beam [m], > 0.
    R44, R55, R66 : float or None
        Radii of gyration [m], > 0; None gives the listing's 0.4 B, 0.25 L, 0.25 L.
    T_yaw : float
        Yaw time constant defining N_r = -M66 / T_yaw [s], > 0.
    U_max : float
        Maximum forward speed defining X_u = -24.4 g / U_max [m/s], > 0 (6 knots).
    B_pont : float
        Beam of one pontoon [m], > 0.
    y_pont : float
        Distance from centre line to the pontoon waterline-area centre [m], in (0, B/2);
        also the propeller lever arm (3.27a).
    Cw_pont, Cb_pont : float
        Waterline-area and block coefficients of one pontoon [-], in (0, 1].
    rho : float
        Water density [kg/m^3], > 0.
    g : float
        Acceleration of gravity [m/s^2], > 0.
    LCF : float
        Longitudinal centre of flotation from CO, positive forward [m] (r_f = [LCF, 0, 0]).
    g_0 : tuple of 6 float
        Ballast/trim load vector (3.18) [N, N, N, N m, N m, N m]. The listing's value
        [0, 0, 0, 0, 320, 0] (pitch trim, about -7 deg bow-up at rest); Appendix A instead
        names K_ballast = -320, a roll term: the listing is followed.
    """

    m: float = 55.0
    mp: float = 0.0
    rp: tuple[float, float, float] = (0.0, 0.0, -0.35)
    rg: tuple[float, float, float] = (0.2, 0.0, -0.2)
    L: float = 2.0
    B: float = 1.08
    R44: float | None = None
    R55: float | None = None
    R66: float | None = None
    T_yaw: float = 0.5
    U_max: float = 6 * 0.5144
    B_pont: float = 0.25
    y_pont: float = 0.395
    Cw_pont: float = 0.75
    Cb_pont: float = 0.4
    rho: float = 1025.0
    g: float = 9.81
    LCF: float = -0.2
    g_0: tuple[float, float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 320.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("L", "B"):
            _require_positive(name, getattr(self, name), "m")
        # Radii of gyration default to the listing's hull proportions.
        defaults = {"R44": 0.4 * self.B, "R55": 0.25 * self.L, "R66": 0.25 * self.L}
        for name, value in defaults.items():
            if getattr(self, name) is None:
                object.__setattr__(self, name, float(value))
        _require_positive("m", self.m, "kg")
        _require_finite("mp", self.mp)
        if self.mp < 0.0:
            raise OtterParameterError(f"OtterParameters.mp must be >= 0 kg, got {self.mp!r}")
        units = {
            "R44": "m",
            "R55": "m",
            "R66": "m",
            "T_yaw": "s",
            "U_max": "m/s",
            "B_pont": "m",
            "y_pont": "m",
            "rho": "kg/m^3",
            "g": "m/s^2",
        }
        for name, unit in units.items():
            _require_positive(name, getattr(self, name), unit)
        for name in ("Cw_pont", "Cb_pont"):
            value = getattr(self, name)
            _require_finite(name, value)
            if not 0.0 < value <= 1.0:
                raise OtterParameterError(
                    f"OtterParameters.{name} must be in (0, 1], got {value!r}"
                )
        if self.y_pont >= 0.5 * self.B:
            raise OtterParameterError(
                f"OtterParameters.y_pont must be < B/2 = {0.5 * self.B!r} m, got {self.y_pont!r}"
            )
        _require_finite("LCF", self.LCF)
        for name, size in (("rp", 3), ("rg", 3), ("g_0", 6)):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (size,) or not np.all(np.isfinite(value)):
                raise OtterParameterError(
                    f"OtterParameters.{name} must be {size} finite numbers, "
                    f"got {getattr(self, name)!r}"
                )
            object.__setattr__(self, name, tuple(float(v) for v in value))


def _require_finite(name: str, value: float) -> None:
    if not isinstance(value, numbers.Real) or isinstance(value, bool) or not math.isfinite(value):
        raise OtterParameterError(f"OtterParameters.{name} must be a finite number, got {value!r}")


def _require_positive(name: str, value: float, unit: str) -> None:
    _require_finite(name, value)
    if value <= 0.0:
        raise OtterParameterError(f"OtterParameters.{name} must be > 0 {unit}, got {value!r}")


# ---------------------------------------------------------------------------------------------
# Matrix helpers (MSS Smtrx, Hmtrx, m2c, body2ned)
# ---------------------------------------------------------------------------------------------


@njit(cache=True)
def Smtrx(a: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix S(a) with S(a) b = a x b (MSS ``Smtrx``); a (3,) -> (3, 3)."""
    return np.array(
        [
            [0.0, -a[2], a[1]],
            [a[2], 0.0, -a[0]],
            [-a[1], a[0], 0.0],
        ]
    )


@njit(cache=True)
def Hmtrx(r: np.ndarray) -> np.ndarray:
    """System transformation H(r) = [[I, S(r)^T], [0, I]] (3.7); r (3,) [m] -> (6, 6).

    With r = r_g from CO to CG, M_CO = H(r)^T M_CG H(r).
    """
    H = np.eye(6)
    H[0:3, 3:6] = Smtrx(r).T
    return H


@njit(cache=True)
def Rzyx(phi: float, theta: float, psi: float) -> np.ndarray:
    """Rotation matrix BODY -> NED for ZYX Euler angles [rad] (MSS ``body2ned``); (3, 3)."""
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cpsi, spsi = math.cos(psi), math.sin(psi)
    return np.array(
        [
            [cpsi * cth, -spsi * cphi + cpsi * sth * sphi, spsi * sphi + cpsi * cphi * sth],
            [spsi * cth, cpsi * cphi + sphi * sth * spsi, -cpsi * sphi + sth * spsi * cphi],
            [-sth, cth * sphi, cth * cphi],
        ]
    )


@njit(cache=True)
def Tzyx(phi: float, theta: float) -> np.ndarray:
    """Euler-angle rate transformation [phi, theta, psi]_dot = T [p, q, r]; singular at
    theta = +-pi/2; angles [rad]; (3, 3)."""
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    return np.array(
        [
            [1.0, sphi * sth / cth, cphi * sth / cth],
            [0.0, cphi, -sphi],
            [0.0, sphi / cth, cphi / cth],
        ]
    )


@njit(cache=True)
def m2c(M: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """Coriolis-centripetal matrix of a 6x6 inertia matrix M at velocity nu (MSS ``m2c``).

    C = [[0, -S(M11 nu1 + M12 nu2)], [-S(M11 nu1 + M12 nu2), -S(M21 nu1 + M22 nu2)]], with the
    symmetric part of M. For the diagonal M_A this is (3.9).
    """
    Ms = 0.5 * (M + M.T)
    dt1 = Ms[0:3, 0:3] @ nu[0:3] + Ms[0:3, 3:6] @ nu[3:6]
    dt2 = Ms[3:6, 0:3] @ nu[0:3] + Ms[3:6, 3:6] @ nu[3:6]
    C = np.zeros((6, 6))
    C[0:3, 3:6] = -Smtrx(dt1)
    C[3:6, 0:3] = -Smtrx(dt1)
    C[3:6, 3:6] = -Smtrx(dt2)
    return C


# ---------------------------------------------------------------------------------------------
# Hoerner cross-flow drag (MSS Hoerner.m), table shipped in plant/data
# ---------------------------------------------------------------------------------------------


def _load_hoerner_table() -> tuple[np.ndarray, np.ndarray]:
    text = resources.files("plant").joinpath("data/hoerner_cd2d.csv").read_text()
    rows = [
        line.split(",")
        for line in text.splitlines()
        if line.strip() and not line.startswith("#") and not line.startswith("b_over_2t")
    ]
    table = np.array(rows, dtype=float)
    return table[:, 0].copy(), table[:, 1].copy()


_HOERNER_RATIO, _HOERNER_CD = _load_hoerner_table()


def hoerner_cd2d(B: float, T: float) -> float:
    """Hoerner's 2-D cross-flow drag coefficient of a section of beam B and draft T [m].

    Linear interpolation in the digitized curve versus B / (2 T); outside the table the end
    values are held (MSS ``interp1`` would return NaN there).
    """
    if not (B > 0.0 and T > 0.0):
        raise OtterParameterError(f"hoerner_cd2d needs B > 0 and T > 0 m, got B={B!r}, T={T!r}")
    return float(np.interp(B / (2.0 * T), _HOERNER_RATIO, _HOERNER_CD))


# ---------------------------------------------------------------------------------------------
# Packed constants for the kernels: offsets into K (float64 vector)
# ---------------------------------------------------------------------------------------------

K_MINV = 0  # (36) M^-1, row major
K_G = 36  # (36) restoring matrix G in CO, row major (3.16)
K_G0 = 72  # (6) ballast vector g_0 (3.18)
K_IG = 78  # (9) Ig, the listing's hull + payload inertia about CO, row major
K_RG = 87  # (3) CG of hull + payload from CO [m]
K_MASS = 90  # m + mp [kg]
K_MA = 91  # (6) diagonal of M_A = -diag(Xudot, ..., Nrdot) (3.8)
K_DAMP = 97  # (6) X_u, Y_v, Z_w, K_p, M_q, N_r (3.21)
K_CF = 103  # 0.5 rho T Cd_2D dx, cross-flow coefficient per strip [kg/m^2 * m]
K_L1 = 104  # lever arm of the left propeller l1 = -y_pont [m] (3.27a)
K_L2 = 105  # lever arm of the right propeller l2 = +y_pont [m]
K_NSTRIP = 106  # number of cross-flow strips
K_XSTRIP = 107  # strip positions x_L [m] follow

N_STRIPS = 11  # listing: for xL = -L/2:dx:L/2 with dx = L/10 -> 11 stations, each weighted dx


# ---------------------------------------------------------------------------------------------
# The model (constant part)
# ---------------------------------------------------------------------------------------------


def _read_only(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class OtterModel:
    """Constant matrices and coefficients of the Otter model, built once from parameters.

    Build with :meth:`from_parameters`. All arrays are read-only. Symbols follow the thesis
    (SNAME): hydrodynamic derivatives X_u, X_udot, ... are negative numbers, matrices are in CO.

    Attributes used by the autopilot's controller design: ``mass_kg``, ``M``, ``X_u``, ``N_r``,
    ``X_udot``, ``N_rdot``, ``Iz_kgm2``, ``y_pont``.
    """

    params: OtterParameters
    mass_kg: float  # m + mp [kg]
    rg_m: np.ndarray  # CG of hull + payload from CO, body [m] (3,)
    Ig: np.ndarray  # (3, 3) listing's "hull + payload in CO" inertia [kg m^2]
    MRB_CG: np.ndarray  # (6, 6) (3.3a)
    H_rg: np.ndarray  # (6, 6) H(r_g) (3.7)
    MRB: np.ndarray  # (6, 6) (3.6a)
    X_udot: float
    Y_vdot: float
    Z_wdot: float
    K_pdot: float
    M_qdot: float
    N_rdot: float
    MA: np.ndarray  # (6, 6) (3.8)
    M: np.ndarray  # (6, 6) (3.11a)
    M_inv: np.ndarray  # (6, 6)
    T_m: float  # draft [m]
    nabla: float  # displaced volume [m^3] (3.14a)
    Aw_pont: float  # waterline area of one pontoon [m^2] (3.14b)
    GM_T: float  # transverse metacentric height [m]
    GM_L: float  # longitudinal metacentric height [m]
    G33: float  # [N/m] (3.13a)
    G44: float  # [N m/rad] (3.13b)
    G55: float  # [N m/rad] (3.13c)
    G: np.ndarray  # (6, 6) restoring matrix in CO (3.16)
    g_0: np.ndarray  # (6,) ballast (3.18)
    omega_heave: float  # [rad/s] (3.12a)
    omega_roll: float  # [rad/s] (3.12b)
    omega_pitch: float  # [rad/s] (3.12c)
    X_u: float  # [N s/m] (3.21a)
    Y_v: float
    Z_w: float
    K_p: float
    M_q: float
    N_r: float  # [N m s/rad] (3.21f)
    Cd_2D: float  # Hoerner 2-D drag coefficient of one pontoon [-]
    dx_m: float  # strip width [m]
    x_strips_m: np.ndarray  # (11,) strip stations [m]
    l1: float  # left propeller lever arm [m] (3.27a)
    l2: float  # right propeller lever arm [m]
    _K: np.ndarray = field(repr=False)

    @property
    def y_pont(self) -> float:
        """Pontoon (and propeller) lateral offset from the centre line [m]."""
        return self.params.y_pont

    @property
    def Iz_kgm2(self) -> float:
        """Yaw entry of the system inertia matrix, M[5, 5] [kg m^2] (rigid body + added mass).

        45.265 kg m^2 for the defaults. The thesis' controller design hard-codes
        I_z = 45.126 kg m^2 (with m_chi = I_z - N_rdot = 72.24), which is approximately M[5, 5];
        exposing it under this name lets controller design and plant use the same number.
        Note that M[5, 5] already contains the added inertia -N_rdot = 27.115 kg m^2, which the
        thesis' m_chi = I_z - N_rdot then counts a second time.
        """
        return float(self.M[5, 5])

    @classmethod
    def from_parameters(cls, p: OtterParameters | None = None) -> OtterModel:
        """Build all constant matrices as the ``otter.m`` listing does.

        Parameters
        ----------
        p : OtterParameters or None
            Hull parameters; None gives the thesis defaults.
        """
        p = OtterParameters() if p is None else p
        m, mp = p.m, p.mp
        mt = m + mp
        rp = np.array(p.rp)
        rg_hull = np.array(p.rg)

        # Inertia dyadic, volume displacement and draft
        nabla = mt / p.rho  # (3.14a)
        T = nabla / (2.0 * p.Cb_pont * p.B_pont * p.L)
        Ig_CG = m * np.diag([p.R44**2, p.R55**2, p.R66**2])  # (3.5), hull only in CG
        rg = (m * rg_hull + mp * rp) / mt  # CG corrected for payload
        S_rg, S_rp = Smtrx(rg), Smtrx(rp)
        # The listing moves Ig to CO here (parallel axis) and again with H(rg) below: the double
        # counting is deliberate, it reproduces N_r = -90.53 of Appendix A.
        Ig = Ig_CG - m * S_rg @ S_rg - mp * S_rp @ S_rp

        MRB_CG = np.zeros((6, 6))
        MRB_CG[0:3, 0:3] = mt * np.eye(3)  # (3.3a)
        MRB_CG[3:6, 3:6] = Ig
        H = Hmtrx(rg)
        MRB = H.T @ MRB_CG @ H  # (3.6a)

        # (3.10) added mass, "best practise"; rotational terms from Ig (listing), not R44..R66
        X_udot = -0.1 * m
        Y_vdot = -1.5 * m
        Z_wdot = -1.0 * m
        K_pdot = -0.2 * Ig[0, 0]
        M_qdot = -0.8 * Ig[1, 1]
        N_rdot = -1.7 * Ig[2, 2]
        MA = -np.diag([X_udot, Y_vdot, Z_wdot, K_pdot, M_qdot, N_rdot])  # (3.8)
        M = MRB + MA  # (3.11a)

        # Hydrostatics (Fossen 2011, listing)
        Aw_pont = p.Cw_pont * p.L * p.B_pont  # (3.14b)
        Cw = p.Cw_pont
        I_T = (
            2.0 * (1.0 / 12.0) * p.L * p.B_pont**3 * (6.0 * Cw**3 / ((1.0 + Cw) * (1.0 + 2.0 * Cw)))
            + 2.0 * Aw_pont * p.y_pont**2
        )
        I_L = 0.8 * 2.0 * (1.0 / 12.0) * p.B_pont * p.L**3
        KB = (1.0 / 3.0) * (5.0 * T / 2.0 - 0.5 * nabla / (p.L * p.B_pont))
        KM_T = KB + I_T / nabla
        KM_L = KB + I_L / nabla
        KG = T - rg[2]
        GM_T = KM_T - KG
        GM_L = KM_L - KG
        G33 = p.rho * p.g * (2.0 * Aw_pont)  # (3.13a)
        G44 = p.rho * p.g * nabla * GM_T  # (3.13b)
        G55 = p.rho * p.g * nabla * GM_L  # (3.13c)
        G_CF = np.diag([0.0, 0.0, G33, G44, G55, 0.0])
        H_f = Hmtrx(np.array([p.LCF, 0.0, 0.0]))
        G = H_f.T @ G_CF @ H_f  # (3.16)

        # (3.12) natural frequencies
        w3 = math.sqrt(G33 / M[2, 2])
        w4 = math.sqrt(G44 / M[3, 3])
        w5 = math.sqrt(G55 / M[4, 4])

        # (3.21) linear damping; surge from the 24.4 kgf bollard pull reaching U_max
        X_u = -24.4 * p.g / p.U_max
        Y_v = 0.0
        Z_w = -2.0 * 0.3 * w3 * M[2, 2]  # relative damping 0.3 in heave
        K_p = -2.0 * 0.2 * w4 * M[3, 3]  # 0.2 in roll
        M_q = -2.0 * 0.4 * w5 * M[4, 4]  # 0.4 in pitch
        N_r = -M[5, 5] / p.T_yaw

        # (3.22) cross-flow drag: the listing sums 11 stations xL = -L/2:dx:L/2, each weighted by
        # dx = L/10 (a rectangle rule over 1.1 L). Kept as is: it is part of the tuned model.
        Cd_2D = hoerner_cd2d(p.B_pont, T)
        dx = p.L / 10.0
        x_strips = -p.L / 2.0 + dx * np.arange(N_STRIPS)
        l1, l2 = -p.y_pont, p.y_pont

        K = np.zeros(K_XSTRIP + N_STRIPS)
        K[K_MINV : K_MINV + 36] = np.linalg.inv(M).ravel()
        K[K_G : K_G + 36] = G.ravel()
        K[K_G0 : K_G0 + 6] = p.g_0
        K[K_IG : K_IG + 9] = Ig.ravel()
        K[K_RG : K_RG + 3] = rg
        K[K_MASS] = mt
        K[K_MA : K_MA + 6] = np.diag(MA)
        K[K_DAMP : K_DAMP + 6] = (X_u, Y_v, Z_w, K_p, M_q, N_r)
        K[K_CF] = 0.5 * p.rho * T * Cd_2D * dx
        K[K_L1] = l1
        K[K_L2] = l2
        K[K_NSTRIP] = N_STRIPS
        K[K_XSTRIP : K_XSTRIP + N_STRIPS] = x_strips

        return cls(
            params=p,
            mass_kg=float(mt),
            rg_m=_read_only(rg),
            Ig=_read_only(Ig),
            MRB_CG=_read_only(MRB_CG),
            H_rg=_read_only(H),
            MRB=_read_only(MRB),
            X_udot=float(X_udot),
            Y_vdot=float(Y_vdot),
            Z_wdot=float(Z_wdot),
            K_pdot=float(K_pdot),
            M_qdot=float(M_qdot),
            N_rdot=float(N_rdot),
            MA=_read_only(MA),
            M=_read_only(M),
            M_inv=_read_only(np.linalg.inv(M)),
            T_m=float(T),
            nabla=float(nabla),
            Aw_pont=float(Aw_pont),
            GM_T=float(GM_T),
            GM_L=float(GM_L),
            G33=float(G33),
            G44=float(G44),
            G55=float(G55),
            G=_read_only(G),
            g_0=_read_only(np.array(p.g_0)),
            omega_heave=w3,
            omega_roll=w4,
            omega_pitch=w5,
            X_u=float(X_u),
            Y_v=float(Y_v),
            Z_w=float(Z_w),
            K_p=float(K_p),
            M_q=float(M_q),
            N_r=float(N_r),
            Cd_2D=Cd_2D,
            dx_m=float(dx),
            x_strips_m=_read_only(x_strips),
            l1=float(l1),
            l2=float(l2),
            _K=_read_only(K),
        )

    def kernel_constants(self) -> np.ndarray:
        """Packed float64 constants for :func:`otter_derivative` and the integrator kernels.

        A fresh writable copy; the layout is given by the module's ``K_*`` offsets.
        """
        return np.array(self._K, dtype=np.float64)

    def derivative(
        self, x: np.ndarray, thrust: np.ndarray, V_c: float = 0.0, beta_c: float = 0.0
    ) -> np.ndarray:
        """State derivative x_dot of the 12-state model (thin wrapper on the kernel).

        Parameters
        ----------
        x : (12,) array
            [u v w p q r] body FRD [m/s, rad/s], [x y z] NED [m], [phi theta psi] [rad].
        thrust : (2,) array
            Propeller thrusts [T1 left, T2 right] [N], positive forward.
        V_c : float
            Current speed [m/s], >= 0.
        beta_c : float
            Direction the current flows toward, NED, from north clockwise [rad].

        Returns
        -------
        (12,) array
            x_dot in the same units per second.
        """
        x = np.ascontiguousarray(x, dtype=np.float64)
        thrust = np.ascontiguousarray(thrust, dtype=np.float64)
        if x.shape != (12,) or thrust.shape != (2,):
            raise ValueError(
                f"x must have shape (12,) and thrust (2,); got {x.shape} and {thrust.shape}"
            )
        return otter_derivative(x, thrust, float(V_c), float(beta_c), self._K)


# ---------------------------------------------------------------------------------------------
# The derivative kernel
# ---------------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _cross(ax, ay, az, bx, by, bz):
    """a x b as a tuple (allocation-free S(a) b)."""
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@njit(cache=True)
def otter_derivative_into(
    x: np.ndarray,
    T1: float,
    T2: float,
    V_c: float,
    beta_c: float,
    K: np.ndarray,
    out: np.ndarray,
) -> None:
    """Write x_dot[0:12] of the Otter model into ``out`` (allocation-free kernel).

    Parameters
    ----------
    x : (>= 12,) float64 array
        State; only x[0:12] is read (so the integrator's 14-state vector can be passed).
    T1, T2 : float
        Left and right propeller thrust [N], positive forward.
    V_c : float
        Current speed [m/s].
    beta_c : float
        Direction the current flows toward, NED [rad].
    K : float64 array
        :meth:`OtterModel.kernel_constants`.
    out : (>= 12,) float64 array
        Receives x_dot in out[0:12].
    """
    u, v, w, p, q, r = x[0], x[1], x[2], x[3], x[4], x[5]
    phi, theta, psi = x[9], x[10], x[11]

    # (4.2) current in BODY: only surge and sway; heave/roll/pitch/yaw relative = absolute
    u_c = V_c * math.cos(beta_c - psi)
    v_c = V_c * math.sin(beta_c - psi)
    u_r = u - u_c
    v_r = v - v_c

    # (3.25)-(3.26) propeller forces; tau_wind, tau_wave (3.1) would be added here (wind is
    # not modelled yet, see plant.environment.WindParameters)
    f0 = T1 + T2
    f1 = 0.0
    f2 = 0.0
    f3 = 0.0
    f4 = 0.0
    f5 = -K[K_L1] * T1 - K[K_L2] * T2

    # (3.20)-(3.21) linear damping with relative surge/sway velocity
    f0 += K[K_DAMP + 0] * u_r
    f1 += K[K_DAMP + 1] * v_r
    f2 += K[K_DAMP + 2] * w
    f3 += K[K_DAMP + 3] * p
    f4 += K[K_DAMP + 4] * q
    f5 += K[K_DAMP + 5] * r

    # (3.22) cross-flow drag strips (listing: 11 stations, each weighted dx)
    cf = K[K_CF]
    n_strip = int(K[K_NSTRIP])
    for i in range(n_strip):
        xL = K[K_XSTRIP + i]
        vx = v_r + xL * r
        Ucf = abs(vx) * vx
        f1 -= cf * Ucf
        f5 -= cf * xL * Ucf

    # C(nu) nu_r, C = C_RB + C_A from absolute nu (listing), times nu_r
    # C_RB = H(rg)^T C_RB^CG H(rg) (3.6b): velocity of CG a = nu_r1 + nu2 x rg, then
    # C_RB^CG [a; nu2] = [mt nu2 x a; -(Ig nu2) x nu2], then H^T adds rg x (top) to the moment.
    mt = K[K_MASS]
    gx, gy, gz = K[K_RG], K[K_RG + 1], K[K_RG + 2]
    cx, cy, cz = _cross(p, q, r, gx, gy, gz)
    ax, ay, az = u_r + cx, v_r + cy, w + cz
    t0, t1, t2 = _cross(p, q, r, ax, ay, az)
    c0, c1, c2 = mt * t0, mt * t1, mt * t2
    Igp = K[K_IG + 0] * p + K[K_IG + 1] * q + K[K_IG + 2] * r
    Igq = K[K_IG + 3] * p + K[K_IG + 4] * q + K[K_IG + 5] * r
    Igr = K[K_IG + 6] * p + K[K_IG + 7] * q + K[K_IG + 8] * r
    m0, m1, m2 = _cross(Igp, Igq, Igr, p, q, r)
    m0, m1, m2 = -m0, -m1, -m2
    h0, h1, h2 = _cross(gx, gy, gz, c0, c1, c2)
    m0 += h0
    m1 += h1
    m2 += h2
    # C_A = m2c(M_A, nu) (3.9): with d1 = M_A11 nu1, d2 = M_A22 nu2,
    # C_A nu_r = [-d1 x nu_r2; -d1 x nu_r1 - d2 x nu_r2]
    d10, d11, d12 = K[K_MA] * u, K[K_MA + 1] * v, K[K_MA + 2] * w
    d20, d21, d22 = K[K_MA + 3] * p, K[K_MA + 4] * q, K[K_MA + 5] * r
    e0, e1, e2 = _cross(d10, d11, d12, p, q, r)
    c0 -= e0
    c1 -= e1
    c2 -= e2
    e0, e1, e2 = _cross(d10, d11, d12, u_r, v_r, w)
    k0, k1, k2 = _cross(d20, d21, d22, p, q, r)
    m0 -= e0 + k0
    m1 -= e1 + k1
    m2 -= e2 + k2
    f0 -= c0
    f1 -= c1
    f2 -= c2
    f3 -= m0
    f4 -= m1
    f5 -= m2

    # (3.17) restoring G eta and (3.18) ballast g_0; then nu_dot = M^-1 (...)
    f = (f0, f1, f2, f3, f4, f5)
    for i in range(6):
        acc = 0.0
        for j in range(6):
            acc += K[K_G + 6 * i + j] * x[6 + j]
        out[i] = -acc - K[K_G0 + i]
    for i in range(6):
        out[i] += f[i]
    g0_, g1_, g2_, g3_, g4_, g5_ = out[0], out[1], out[2], out[3], out[4], out[5]
    for i in range(6):
        b = K_MINV + 6 * i
        out[i] = (
            K[b] * g0_
            + K[b + 1] * g1_
            + K[b + 2] * g2_
            + K[b + 3] * g3_
            + K[b + 4] * g4_
            + K[b + 5] * g5_
        )

    # Kinematics: p_dot = Rzyx nu1, Theta_dot = Tzyx nu2 (MSS body2ned)
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cpsi, spsi = math.cos(psi), math.sin(psi)
    out[6] = (
        cpsi * cth * u
        + (-spsi * cphi + cpsi * sth * sphi) * v
        + (spsi * sphi + cpsi * cphi * sth) * w
    )
    out[7] = (
        spsi * cth * u
        + (cpsi * cphi + sphi * sth * spsi) * v
        + (-cpsi * sphi + sth * spsi * cphi) * w
    )
    out[8] = -sth * u + cth * sphi * v + cth * cphi * w
    out[9] = p + (sphi * sth / cth) * q + (cphi * sth / cth) * r
    out[10] = cphi * q - sphi * r
    out[11] = (sphi / cth) * q + (cphi / cth) * r


@njit(cache=True)
def otter_derivative(
    x: np.ndarray, tau_thrust: np.ndarray, V_c: float, beta_c: float, K: np.ndarray
) -> np.ndarray:
    """x_dot (12,) of the Otter model; see :func:`otter_derivative_into`.

    Parameters
    ----------
    x : (>= 12,) float64 array
        [u v w p q r x y z phi theta psi] (body FRD velocities, NED position, ZYX Euler).
    tau_thrust : (2,) float64 array
        Propeller thrusts [T1 left, T2 right] [N].
    V_c : float
        Current speed [m/s].
    beta_c : float
        Direction the current flows toward, NED [rad]: u_c = V_c cos(beta_c - psi),
        v_c = V_c sin(beta_c - psi).
    K : float64 array
        :meth:`OtterModel.kernel_constants`.
    """
    out = np.empty(12)
    otter_derivative_into(x, tau_thrust[0], tau_thrust[1], V_c, beta_c, K, out)
    return out
