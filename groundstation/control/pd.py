"""PD trajectory tracking with model feed-forward (paper eq. 9, corrected; design.md §3).

    e = eta - eta_d,  e_dot = eta_dot - eta_dot_d
    tau_eta = M_eta eta_dd_d + C_eta eta_dot_d + D_eta eta_dot_d + g_eta - Kp e - Kd e_dot
    tau     = J^T tau_eta

The paper prints ``tau = -J^T [... + Kp e + Kd e_dot]``; the closed loop it
derives (eq. 10) needs the signs above. Matrices are the *nominal* ones (the
hats of eq. 7), evaluated at the measured state.

Two paths share the law:

* heave (the paper's experiment, design.md §6): plain floats,
  ``tau_z = m_z z_dd_d + d(w) z_dot_d + g_z - Kp e - Kd e_dot`` with
  ``d(w) = |Z_w| + |Z_|w|w|| |w|`` at the measured rate w and ``g_z = B - W``
  (C_eta has no heave-only term). Positive force is down (+z).
* 6-DOF (numpy): ``EarthFrameTerms`` at (eta, nu), an active-axes mask;
  inactive axes get zero earth wrench (left to passive stability).

Symbols: eta = [x, y, z, roll, pitch, yaw] (m, rad), eta_dot its rate,
tau_eta the earth-frame wrench (N, N m), tau the body wrench.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from collections.abc import Sequence
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from groundstation.core.frames import PITCH_LIMIT_RAD, SingularAttitudeError
from groundstation.core.model import EarthFrameTerms, HeaveParams, gvect, hydrostatic_moments, mass_matrix
from groundstation.core.params import VehicleParams
from groundstation.core.types import DepthReference

FloatArray = NDArray[np.float64]
ActiveAxes = Literal["heave", "heave_yaw", "all"]

_MASKS: dict[str, tuple[float, ...]] = {
    "heave": (0.0, 0.0, 1.0, 0.0, 0.0, 0.0),
    "heave_yaw": (0.0, 0.0, 1.0, 0.0, 0.0, 1.0),
    "all": (1.0, 1.0, 1.0, 1.0, 1.0, 1.0),
}


def axes_mask(active: str) -> FloatArray:
    """vec6 of 1 (controlled) / 0 (left free) for "heave", "heave_yaw" or "all".

    Raises:
        ValueError: for any other name.
    """
    try:
        mask = np.array(_MASKS[active])
    except KeyError:
        raise ValueError(f"active axes must be one of {sorted(_MASKS)}, got {active!r}") from None
    mask.setflags(write=False)
    return mask


@dataclass(frozen=True, slots=True)
class PdGains:
    """Heave PD gains (eq. 9, z entry).

    Attributes:
        kp_n_m: Kp, N/m (> 0).
        kd_n_s_m: Kd, N s/m (> 0).
    """

    kp_n_m: float
    kd_n_s_m: float

    def __post_init__(self) -> None:
        _require_positive("kp_n_m", self.kp_n_m)
        _require_positive("kd_n_s_m", self.kd_n_s_m, allow_zero=True)


def _require_positive(name: str, value: float, allow_zero: bool = False) -> None:
    ok = math.isfinite(value) and (value >= 0.0 if allow_zero else value > 0.0)
    if not ok:
        raise ValueError(f"{name} must be finite and {'>=' if allow_zero else '>'} 0, got {value}")


def heave_feedforward_n(hp: HeaveParams, depth_rate_m_s: float, ref: DepthReference) -> float:
    """m_z z_dd_d + d(w) z_dot_d + g_z, N (eq. 9 feed-forward, heave, level attitude)."""
    d_w = hp.linear_damping_n_s_m + hp.quadratic_damping_n_s2_m2 * abs(depth_rate_m_s)
    return hp.mass_kg * ref.depth_accel_m_s2 + d_w * ref.depth_rate_m_s + hp.restoring_n


def pd_heave_terms(
    hp: HeaveParams, g: PdGains, depth_m: float, depth_rate_m_s: float, ref: DepthReference
) -> tuple[float, float, float, float, float]:
    """The terms of the heave PD law (eq. 9); their sum is the force, N, positive down.

    Returns:
        (feedforward_n, p_term_n, d_term_n, error_m, error_rate_m_s) with
        p_term = -Kp e and d_term = -Kd e_dot.
    """
    e = depth_m - ref.depth_m
    e_dot = depth_rate_m_s - ref.depth_rate_m_s
    d_w = hp.linear_damping_n_s_m + hp.quadratic_damping_n_s2_m2 * abs(depth_rate_m_s)
    ff = hp.mass_kg * ref.depth_accel_m_s2 + d_w * ref.depth_rate_m_s + hp.restoring_n
    return ff, -g.kp_n_m * e, -g.kd_n_s_m * e_dot, e, e_dot


# ---------------------------------------------------------------------------
# 6-DOF path


@dataclass(frozen=True, eq=False)
class PdGains6:
    """Diagonal 6-DOF PD gains.

    Attributes:
        kp: vec6 Kp diagonal, N/m (x, y, z) and N m/rad (roll, pitch, yaw).
        kd: vec6 Kd diagonal, N s/m and N m s/rad.
    """

    kp: FloatArray
    kd: FloatArray

    def __post_init__(self) -> None:
        for name in ("kp", "kd"):
            arr = np.asarray(getattr(self, name), dtype=np.float64).reshape(6).copy()
            if not (np.all(np.isfinite(arr)) and np.all(arr >= 0.0)):
                raise ValueError(f"PD {name} must be six finite numbers >= 0, got {arr.tolist()}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

        object.__setattr__(self, "kp_tuple", tuple(self.kp.tolist()))
        object.__setattr__(self, "kd_tuple", tuple(self.kd.tolist()))

    kp_tuple: tuple[float, ...] = field(default=(), init=False, repr=False, compare=False)
    """Kp as six floats (cached)."""
    kd_tuple: tuple[float, ...] = field(default=(), init=False, repr=False, compare=False)
    """Kd as six floats (cached)."""


@dataclass(frozen=True, eq=False)
class PoseReference:
    """Desired 6-DOF trajectory sample (earth frame).

    Attributes:
        pose: eta_d = [x, y, z, roll, pitch, yaw], m / rad.
        rate: eta_dot_d, m/s / rad/s.
        accel: eta_dd_d, m/s^2 / rad/s^2.
    """

    pose: FloatArray
    rate: FloatArray
    accel: FloatArray

    @staticmethod
    def hold(pose: ArrayLike) -> PoseReference:
        """A constant pose (zero rate and acceleration)."""
        zero = np.zeros(6)
        return PoseReference(np.asarray(pose, dtype=np.float64).reshape(6), zero, zero)

    @staticmethod
    def from_depth(depth: DepthReference, pose: ArrayLike) -> PoseReference:
        """``pose`` with its z, z_dot, z_dd replaced by a depth reference sample."""
        p = np.asarray(pose, dtype=np.float64).reshape(6).copy()
        p[2] = depth.depth_m
        rate, accel = np.zeros(6), np.zeros(6)
        rate[2], accel[2] = depth.depth_rate_m_s, depth.depth_accel_m_s2
        return PoseReference(p, rate, accel)


@dataclass(frozen=True, eq=False)
class PdTerms6:
    """Earth-frame terms of the 6-DOF PD law, each vec6 (already masked).

    Attributes:
        feedforward: M_eta eta_dd_d + C_eta eta_dot_d + D_eta eta_dot_d + g_eta.
        p_term: -Kp e.
        d_term: -Kd e_dot.
        error: e = eta - eta_d (angles wrapped to [-pi, pi)).
        error_rate: e_dot = eta_dot - eta_dot_d.
    """

    feedforward: FloatArray
    p_term: FloatArray
    d_term: FloatArray
    error: FloatArray
    error_rate: FloatArray

    @property
    def wrench(self) -> FloatArray:
        """tau_eta = feedforward + p_term + d_term, vec6."""
        return self.feedforward + self.p_term + self.d_term


def pose_error(eta: FloatArray, eta_d: FloatArray) -> FloatArray:
    """e = eta - eta_d with the three angle differences wrapped to [-pi, pi)."""
    e = eta - eta_d
    e[3:] = (e[3:] + math.pi) % (2.0 * math.pi) - math.pi
    return e


def pd_earth_terms(
    terms: EarthFrameTerms,
    g: PdGains6,
    eta: FloatArray,
    eta_dot: FloatArray,
    ref: PoseReference,
    mask: FloatArray,
) -> PdTerms6:
    """The 6-DOF PD law (eq. 9) in the earth frame, inactive axes zeroed.

    Args:
        terms: nominal earth-frame model at the measured (eta, nu).
        g: diagonal gains.
        eta, eta_dot: measured pose and its rate, vec6.
        ref: desired trajectory sample.
        mask: vec6 of 1/0 from ``axes_mask``.
    """
    e = pose_error(eta, ref.pose)
    e_dot = eta_dot - ref.rate
    ff = terms.mass @ ref.accel + (terms.coriolis + terms.damping) @ ref.rate + terms.restoring
    return PdTerms6(ff * mask, -g.kp * e * mask, -g.kd * e_dot * mask, e, e_dot)


def body_wrench(terms: EarthFrameTerms, tau_eta: FloatArray) -> FloatArray:
    """tau = J^T tau_eta, the body wrench the allocation receives, vec6."""
    return terms.jacobian.T @ tau_eta



Vec = tuple[float, ...]
Rows3 = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]


@dataclass(frozen=True, eq=False)
class NominalModel:
    """Nominal parameters prepared once for the 6-DOF hot path.

    Attributes:
        params: the nominal vehicle parameters.
        mass: M = M_RB + M_A, (6, 6).
        mass_inv_rows: M^-1 as float rows.
        linear, quadratic: damping diagonals (magnitudes).
        mass_rows: M as float rows (derived).
        mass_diagonal: M's diagonal when M is diagonal (CG at the origin), else None (derived).
        moments: ``model.hydrostatic_moments`` for g(eta) (derived).
    """

    params: VehicleParams
    mass: FloatArray
    mass_inv_rows: tuple[Vec, ...]
    linear: Vec
    quadratic: Vec
    mass_rows: tuple[Vec, ...] = field(default=(), init=False, repr=False)
    mass_diagonal: Vec | None = field(default=None, init=False, repr=False)
    mass_inv_diagonal: Vec | None = field(default=None, init=False, repr=False)
    moments: tuple[float, float, float, float] = field(default=(0.0,) * 4, init=False, repr=False)

    def __post_init__(self) -> None:
        rows = tuple(tuple(row) for row in np.asarray(self.mass, dtype=np.float64).tolist())
        diag = np.count_nonzero(self.mass - np.diag(np.diag(self.mass))) == 0
        object.__setattr__(self, "mass_rows", rows)
        object.__setattr__(self, "mass_diagonal", tuple(rows[i][i] for i in range(6)) if diag else None)
        object.__setattr__(self, "mass_inv_diagonal",
                           tuple(self.mass_inv_rows[i][i] for i in range(6)) if diag else None)
        object.__setattr__(self, "moments", hydrostatic_moments(self.params))

    @staticmethod
    def of(p: VehicleParams) -> NominalModel:
        """Prepare ``p`` (inverts M once)."""
        mass = mass_matrix(p)
        inv = tuple(tuple(row) for row in np.linalg.inv(mass).tolist())
        return NominalModel(p, mass, inv, tuple(p.linear_damping.tolist()),
                            tuple(p.quadratic_damping.tolist()))

    def solve_mass(self, x: Sequence[float]) -> Vec:
        """M^-1 x."""
        a, b, c, d, e, f = x
        inv = self.mass_inv_diagonal
        if inv is not None:
            return (inv[0] * a, inv[1] * b, inv[2] * c, inv[3] * d, inv[4] * e, inv[5] * f)
        return tuple(r0 * a + r1 * b + r2 * c + r3 * d + r4 * e + r5 * f
                     for r0, r1, r2, r3, r4, r5 in self.mass_inv_rows)

    def times_mass(self, x: Sequence[float]) -> Vec:
        """M x."""
        a, b, c, d, e, f = x
        m = self.mass_diagonal
        if m is not None:
            return (m[0] * a, m[1] * b, m[2] * c, m[3] * d, m[4] * e, m[5] * f)
        return tuple(r0 * a + r1 * b + r2 * c + r3 * d + r4 * e + r5 * f
                     for r0, r1, r2, r3, r4, r5 in self.mass_rows)


class EarthEval(NamedTuple):
    """The nominal model pieces the 6-DOF laws need at one measured state (floats).

    Matrix-free: the earth-frame products of eq. 2 are formed as
    J^-T [M (nu_a - J^-1 J_dot nu_d) + C(nu) nu_d + D(nu) nu_d + g] with
    nu_d = J^-1 eta_dot_d, nu_a = J^-1 eta_dd_d, which equals
    M_eta eta_dd_d + C_eta eta_dot_d + D_eta eta_dot_d + g_eta exactly.

    Attributes:
        feedforward: M_eta eta_dd_d + C_eta eta_dot_d + D_eta eta_dot_d + g_eta.
        disturbance: M_eta d_hat (N, N m).
        drift_body: -(C(nu) nu + D(nu) nu + g(eta)), body frame.
        jdot_nu: J_dot nu; eta_dd = J M^-1 (tau + drift_body) + J_dot nu.
        nu: body velocity J^-1 eta_dot.
        rot: R(Theta) rows; t_mat: T(Theta) rows (J = blkdiag(R, T)).
    """

    feedforward: Vec
    disturbance: Vec
    drift_body: Vec
    jdot_nu: Vec
    nu: Vec
    rot: Rows3
    t_mat: Rows3

    def j_times(self, x: Sequence[float]) -> Vec:
        """J x = [R x_lin ; T x_ang]."""
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = self.rot
        (_, t01, t02), (_, t11, t12), (_, t21, t22) = self.t_mat  # T's first column is [1, 0, 0]
        x0, x1, x2, x3, x4, x5 = x
        return (r00 * x0 + r01 * x1 + r02 * x2, r10 * x0 + r11 * x1 + r12 * x2,
                r20 * x0 + r21 * x1 + r22 * x2, x3 + t01 * x4 + t02 * x5,
                t11 * x4 + t12 * x5, t21 * x4 + t22 * x5)

    def jt_times(self, x: Sequence[float]) -> Vec:
        """J^T x = [R^T x_lin ; T^T x_ang] (body wrench of an earth wrench)."""
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = self.rot
        (_, t01, t02), (_, t11, t12), (_, t21, t22) = self.t_mat
        x0, x1, x2, x3, x4, x5 = x
        return (r00 * x0 + r10 * x1 + r20 * x2, r01 * x0 + r11 * x1 + r21 * x2,
                r02 * x0 + r12 * x1 + r22 * x2, x3,
                t01 * x3 + t11 * x4 + t21 * x5, t02 * x3 + t12 * x4 + t22 * x5)

    @property
    def jacobian(self) -> FloatArray:
        """J(eta), (6, 6)."""
        return _blk(self.rot, self.t_mat)


class _Attitude(NamedTuple):
    """R(Theta) rows and the sines and cosines the transforms need (one evaluation)."""

    rot: Rows3
    sf: float
    cf: float
    st: float
    ct: float


def _to_body(a: _Attitude, x: Sequence[float]) -> Vec:
    """J^-1 x = [R^T x_lin ; T^-1 x_ang], T^-1 = [[1, 0, -st], [0, cf, ct sf], [0, -sf, ct cf]]."""
    ((r00, r01, r02), (r10, r11, r12), (r20, r21, r22)), sf, cf, st, ct = a
    x0, x1, x2, x3, x4, x5 = x
    return (r00 * x0 + r10 * x1 + r20 * x2, r01 * x0 + r11 * x1 + r21 * x2,
            r02 * x0 + r12 * x1 + r22 * x2, x3 - st * x5,
            cf * x4 + ct * sf * x5, ct * cf * x5 - sf * x4)


def _t_inv(a: _Attitude, x: Sequence[float]) -> tuple[float, float, float]:
    """T^-1 x for a 3-vector of Euler rates."""
    _, sf, cf, st, ct = a
    x0, x1, x2 = x
    return (x0 - st * x2, cf * x1 + ct * sf * x2, ct * cf * x2 - sf * x1)


def _to_earth(a: _Attitude, x: Sequence[float]) -> Vec:
    """J^-T x = [R x_lin ; T^-T x_ang] (earth wrench of a body wrench)."""
    ((r00, r01, r02), (r10, r11, r12), (r20, r21, r22)), sf, cf, st, ct = a
    x0, x1, x2, x3, x4, x5 = x
    return (r00 * x0 + r01 * x1 + r02 * x2, r10 * x0 + r11 * x1 + r12 * x2,
            r20 * x0 + r21 * x1 + r22 * x2, x3,
            cf * x4 - sf * x5, ct * sf * x4 + ct * cf * x5 - st * x3)


def evaluate_earth(
    nm: NominalModel,
    eta: Sequence[float],
    eta_dot: Sequence[float],
    ref: PoseReference,
    d_hat: Sequence[float],
) -> EarthEval:
    """Evaluate the nominal earth-frame model terms of eqs. 2, 9, 25, 27.

    Args:
        nm: nominal model (``NominalModel.of(params)``).
        eta, eta_dot: measured pose and pose rate (six floats each).
        ref: desired pose, rate and acceleration.
        d_hat: observer disturbance estimate Xi_hat (zeros for PD).

    Raises:
        SingularAttitudeError: if |pitch| >= pi/2 - 1e-6 (Assumption 1).
    """
    phi, theta, psi = float(eta[3]), float(eta[4]), float(eta[5])
    if not abs(theta) < PITCH_LIMIT_RAD:
        raise SingularAttitudeError(
            f"pitch {theta!r} rad reaches +-pi/2: the 6-DOF controller refuses to run "
            "there (J(eta) is singular, paper Assumption 1)"
        )
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    tt = st / ct
    rot = ((cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st),
           (sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf),
           (-st, ct * sf, ct * cf))
    t_mat = ((1.0, sf * tt, cf * tt), (0.0, cf, -sf), (0.0, sf / ct, cf / ct))
    att = _Attitude(rot, sf, cf, st, ct)
    ed = list(map(float, eta_dot))
    nu = _to_body(att, ed)
    nu_d = _to_body(att, ref.rate.tolist())
    nu_a = _to_body(att, ref.accel.tolist())
    nu_h = _to_body(att, d_hat)
    t_dot = _t_dot(cf, sf, ct, st, ed[3], ed[4])  # Euler rates = T omega = eta_dot[3:]
    # J^-1 J_dot nu_d = [omega x nu_d1 ; T^-1 T_dot nu_d2] and J_dot nu = [R (omega x nu_1) ; T_dot omega]
    q = _cross(nu[3:], nu_d[:3]) + _t_inv(att, _t_dot_times(t_dot, nu_d[4], nu_d[5]))
    jdot_nu = _mat3(rot, _cross(nu[3:], nu[:3])) + _t_dot_times(t_dot, nu[4], nu[5])
    a, b1, b2 = nm.times_mass(nu), nm.times_mass([x - y for x, y in zip(nu_a, q)]), nm.times_mass(nu_h)
    g = gvect(nm.moments, sf, cf, st, ct)
    b_ff, drift = _ff_and_drift(nm, nu, nu_d, b1, _m2c_times(a, nu_d), _m2c_times(a, nu), g)
    return EarthEval(_to_earth(att, b_ff), _to_earth(att, b2), drift, jdot_nu, nu, rot, t_mat)


def _ff_and_drift(nm: NominalModel, nu: Vec, nu_d: Vec, m_lhs: Vec, c_nd: Vec, c_n: Vec,
                  g: Vec) -> tuple[Vec, Vec]:
    """Body feed-forward M lhs + C(nu) nu_d + D(nu) nu_d + g and drift -(C(nu) nu + D(nu) nu + g).

    D(nu) = diag(lin + quad |nu|); written out for the six axes (a comprehension costs three times more).
    """
    l0, l1, l2, l3, l4, l5 = nm.linear
    k0, k1, k2, k3, k4, k5 = nm.quadratic
    n0, n1, n2, n3, n4, n5 = nu
    d0, d1, d2, d3, d4, d5 = (l0 + k0 * abs(n0), l1 + k1 * abs(n1), l2 + k2 * abs(n2),
                              l3 + k3 * abs(n3), l4 + k4 * abs(n4), l5 + k5 * abs(n5))
    v0, v1, v2, v3, v4, v5 = nu_d
    b0, b1, b2, b3, b4, b5 = m_lhs
    e0, e1, e2, e3, e4, e5 = c_nd
    c0, c1, c2, c3, c4, c5 = c_n
    g0, g1, g2, g3, g4, g5 = g
    return ((b0 + e0 + d0 * v0 + g0, b1 + e1 + d1 * v1 + g1, b2 + e2 + d2 * v2 + g2,
             b3 + e3 + d3 * v3 + g3, b4 + e4 + d4 * v4 + g4, b5 + e5 + d5 * v5 + g5),
            (-(c0 + d0 * n0 + g0), -(c1 + d1 * n1 + g1), -(c2 + d2 * n2 + g2),
             -(c3 + d3 * n3 + g3), -(c4 + d4 * n4 + g4), -(c5 + d5 * n5 + g5)))


def _blk(a: Rows3, b: Rows3) -> FloatArray:
    z = (0.0, 0.0, 0.0)
    return np.array([a[0] + z, a[1] + z, a[2] + z, z + b[0], z + b[1], z + b[2]])


def _mat3(m: Rows3, v: Sequence[float]) -> tuple[float, float, float]:
    """m v for 3x3 rows m."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = m
    x, y, z = v
    return (m00 * x + m01 * y + m02 * z, m10 * x + m11 * y + m12 * z, m20 * x + m21 * y + m22 * z)


def _cross(a: Sequence[float], b: Sequence[float]) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _t_dot(cf: float, sf: float, ct: float, st: float, phi_dot: float, theta_dot: float) -> Vec:
    """d/dt T(Theta) (Fossen Tzyx) for Euler rates phi_dot, theta_dot: its entries
    (0,1), (0,2), (1,1), (1,2), (2,1), (2,2) (the first column is zero)."""
    tt, sec2 = st / ct, 1.0 / (ct * ct)
    return (cf * tt * phi_dot + sf * sec2 * theta_dot, -sf * tt * phi_dot + cf * sec2 * theta_dot,
            -sf * phi_dot, -cf * phi_dot,
            cf / ct * phi_dot + sf * st * sec2 * theta_dot, -sf / ct * phi_dot + cf * st * sec2 * theta_dot)


def _t_dot_times(t_dot: Vec, y1: float, y2: float) -> tuple[float, float, float]:
    """T_dot y for y = [y0, y1, y2] (T_dot's first column is zero, so y0 does not enter)."""
    t01, t02, t11, t12, t21, t22 = t_dot
    return (t01 * y1 + t02 * y2, t11 * y1 + t12 * y2, t21 * y1 + t22 * y2)


def _m2c_times(a: Sequence[float], y: Sequence[float]) -> tuple[float, ...]:
    """C(nu) y for Fossen's m2c with a = M nu: [-a1 x y2 ; -a1 x y1 - a2 x y2] (as y x a)."""
    a0, a1, a2, a3, a4, a5 = a
    y0, y1, y2, y3, y4, y5 = y
    return (y4 * a2 - y5 * a1, y5 * a0 - y3 * a2, y3 * a1 - y4 * a0,
            (y1 * a2 - y2 * a1) + (y4 * a5 - y5 * a4),
            (y2 * a0 - y0 * a2) + (y5 * a3 - y3 * a5),
            (y0 * a1 - y1 * a0) + (y3 * a4 - y4 * a3))
