"""The vehicle model in earth-fixed coordinates (paper eq. 2), for the 6-DOF laws (eqs. 9, 25, 27).

    M_eta eta_dd + C_eta eta_dot + D_eta eta_dot + g_eta = tau_eta,   tau_eta = J^-T tau
    M_eta = J^-T M J^-1,  C_eta = J^-T (C - M J^-1 J_dot) J^-1,  D_eta = J^-T D J^-1,  g_eta = J^-T g

It is the body-frame model of ``model`` (the one implementation of M, C, D and
g) seen through J(eta) of ``frames``; nothing here restates a model term.
Two forms:

* ``earth_frame_terms``: the matrices themselves (numpy), the readable
  reference the tests hold the fast form against;
* ``earth_terms``: matrix-free on floats, what a controller step uses: the
  products are formed as J^-T [M (nu_a - J^-1 J_dot nu_d) + C(nu) nu_d +
  D(nu) nu_d + g] with nu_d = J^-1 eta_dot_d, nu_a = J^-1 eta_dd_d, which
  equals M_eta eta_dd_d + C_eta eta_dot_d + D_eta eta_dot_d + g_eta exactly.

Both raise SingularAttitudeError at |pitch| >= pi/2 - 1e-6 (Assumption 1).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from groundstation.core import frames, model
from groundstation.core.frames import Attitude, SingularAttitudeError
from groundstation.core.jit import jittable
from groundstation.core.model import PreparedModel
from groundstation.core.params import VehicleParams

FloatArray = NDArray[np.float64]
Vec = tuple[float, ...]


@dataclass(frozen=True, eq=False)
class EarthFrameTerms:
    """The model in earth-fixed coordinates (paper eq. 2), all evaluated at one (eta, nu).

    Attributes:
        mass: M_eta = J^-T M J^-1, (6, 6).
        coriolis: C_eta = J^-T (C - M J^-1 J_dot) J^-1, (6, 6).
        damping: D_eta = J^-T D J^-1, (6, 6).
        restoring: g_eta = J^-T g, vec6.
        jacobian: J(eta), (6, 6).
        jacobian_inverse: J(eta)^-1, (6, 6).
    """

    mass: FloatArray
    coriolis: FloatArray
    damping: FloatArray
    restoring: FloatArray
    jacobian: FloatArray
    jacobian_inverse: FloatArray


def earth_frame_terms(p: VehicleParams, eta: ArrayLike, nu: ArrayLike) -> EarthFrameTerms:
    """Evaluate the earth-frame model matrices of paper eq. 2 at (eta, nu) (numpy reference).

    Raises:
        SingularAttitudeError: if |pitch| >= pi/2 - 1e-6 (Assumption 1).
    """
    e = np.asarray(eta, dtype=np.float64).reshape(6)
    n = np.asarray(nu, dtype=np.float64).reshape(6)
    j = frames.jacobian(e)
    j_inv = frames.jacobian_inverse(e)
    j_inv_t = j_inv.T
    mass = model.mass_matrix(p)
    c_body = model.coriolis(p, n) - mass @ j_inv @ frames.jacobian_derivative(e, n)
    return EarthFrameTerms(
        mass=j_inv_t @ mass @ j_inv,
        coriolis=j_inv_t @ c_body @ j_inv,
        damping=j_inv_t @ model.damping(p, n) @ j_inv,
        restoring=j_inv_t @ model.restoring(p, e),
        jacobian=j,
        jacobian_inverse=j_inv,
    )


class EarthEval(NamedTuple):
    """The nominal model pieces a 6-DOF law needs at one measured state (floats).

    Attributes:
        feedforward: M_eta eta_dd_d + C_eta eta_dot_d + D_eta eta_dot_d + g_eta (eqs. 9, 27).
        disturbance: M_eta d_hat (N, N m) (eq. 27).
        drift_body: -(C(nu) nu + D(nu) nu + g(eta)), body frame.
        jdot_nu: J_dot nu; then eta_dd = J M^-1 (tau + drift_body) + J_dot nu (eq. 25's F + G tau).
        nu: body velocity J^-1 eta_dot.
        attitude: R(Theta) and T(Theta) (J = blkdiag(R, T)).
    """

    feedforward: Vec
    disturbance: Vec
    drift_body: Vec
    jdot_nu: Vec
    nu: Vec
    attitude: Attitude

    @property
    def jacobian(self) -> FloatArray:
        """J(eta), (6, 6)."""
        out = np.zeros((6, 6))
        out[:3, :3] = self.attitude.rot
        out[3:, 3:] = self.attitude.t_mat
        return out


def earth_terms(
    m: PreparedModel,
    eta: Sequence[float],
    eta_dot: Sequence[float],
    rate_d: Sequence[float],
    accel_d: Sequence[float],
    d_hat: Sequence[float],
) -> EarthEval:
    """The nominal earth-frame terms of eqs. 2, 9, 25 and 27 at one measured state (``earth_terms_of``).

    Args:
        m: the nominal model, ``model.prepare(nominal params)``.
        eta, eta_dot: measured pose and pose rate (six floats each).
        rate_d, accel_d: desired eta_dot_d and eta_dd_d (six floats each).
        d_hat: observer disturbance estimate Xi_hat (zeros for PD).

    Raises:
        SingularAttitudeError: if |pitch| >= pi/2 - 1e-6 (Assumption 1).
    """
    _check(eta)
    ff, disturbance, drift, jdot_nu, nu, att = earth_terms_of(
        m.mass_rows,
        m.damping_lin,
        m.damping_quad,
        m.moments_wb,
        _six(eta),
        _six(eta_dot),
        _six(rate_d),
        _six(accel_d),
        _six(d_hat),
    )
    return EarthEval(ff, disturbance, drift, jdot_nu, nu, att)


def _six(x: Sequence[float]) -> Vec:
    return tuple([float(v) for v in x])


def _check(eta: Sequence[float]) -> None:
    try:
        frames.check_pitch(float(eta[4]))
    except SingularAttitudeError as err:
        raise SingularAttitudeError(f"{err}: the 6-DOF controller refuses to run there") from None


@jittable
def earth_terms_of(
    rows: model.Rows,
    lin: Vec,
    quad: Vec,
    moments: tuple[float, float, float, float],
    eta: Vec,
    eta_dot: Vec,
    rate_d: Vec,
    accel_d: Vec,
    d_hat: Vec,
) -> tuple[Vec, Vec, Vec, Vec, Vec, Attitude]:
    """``earth_terms`` on floats for any symmetric M (its rows), the pitch already checked:
    (feed-forward, M_eta d_hat, drift_body, J_dot nu, nu, attitude)."""
    att = frames.attitude_of(eta[3], eta[4], eta[5])
    nu = frames.j_inv_times(att, eta_dot)
    nu_d = frames.j_inv_times(att, rate_d)
    nu_a = frames.j_inv_times(att, accel_d)
    t_dot = frames.t_dot_entries(att, eta_dot[3], eta_dot[4])  # Euler rates = T omega = eta_dot[3:]
    # J^-1 J_dot nu_d = [omega x nu_d1 ; T^-1 T_dot nu_d2] and J_dot nu = [R (omega x nu_1) ; T_dot omega]
    w0, w1, w2 = frames.cross((nu[3], nu[4], nu[5]), (nu_d[0], nu_d[1], nu_d[2]))
    v0, v1, v2 = frames.t_inv_times(att, frames.t_dot_times(t_dot, nu_d[4], nu_d[5]))
    r0, r1, r2 = frames.rotate(att, frames.cross((nu[3], nu[4], nu[5]), (nu[0], nu[1], nu[2])))
    j3, j4, j5 = frames.t_dot_times(t_dot, nu[4], nu[5])
    q = (w0, w1, w2, v0, v1, v2)
    jdot_nu = (r0, r1, r2, j3, j4, j5)
    m_nu = model.times_rows(rows, nu)
    lhs = (nu_a[0] - q[0], nu_a[1] - q[1], nu_a[2] - q[2], nu_a[3] - q[3], nu_a[4] - q[4], nu_a[5] - q[5])
    b_ff, drift = _ff_and_drift(
        lin,
        quad,
        nu,
        nu_d,
        model.times_rows(rows, lhs),
        model.coriolis_times(m_nu, nu_d),
        model.coriolis_times(m_nu, nu),
        model.gvect(moments, att.sf, att.cf, att.st, att.ct),
    )
    disturbance = frames.j_inv_t_times(att, model.times_rows(rows, frames.j_inv_times(att, d_hat)))
    return frames.j_inv_t_times(att, b_ff), disturbance, drift, jdot_nu, nu, att


@jittable
def _ff_and_drift(lin: Vec, quad: Vec, nu: Vec, nu_d: Vec, m_lhs: Vec, c_nd: Vec, c_n: Vec, g: Vec) -> tuple[Vec, Vec]:
    """Body feed-forward M lhs + C(nu) nu_d + D(nu) nu_d + g and drift -(C(nu) nu + D(nu) nu + g).

    Written out for the six axes (a comprehension costs three times more).
    """
    d0, d1, d2, d3, d4, d5 = model.damping_diagonal(lin, quad, nu)
    n0, n1, n2, n3, n4, n5 = nu
    v0, v1, v2, v3, v4, v5 = nu_d
    b0, b1, b2, b3, b4, b5 = m_lhs
    e0, e1, e2, e3, e4, e5 = c_nd
    c0, c1, c2, c3, c4, c5 = c_n
    g0, g1, g2, g3, g4, g5 = g
    return (
        (
            b0 + e0 + d0 * v0 + g0,
            b1 + e1 + d1 * v1 + g1,
            b2 + e2 + d2 * v2 + g2,
            b3 + e3 + d3 * v3 + g3,
            b4 + e4 + d4 * v4 + g4,
            b5 + e5 + d5 * v5 + g5,
        ),
        (
            -(c0 + d0 * n0 + g0),
            -(c1 + d1 * n1 + g1),
            -(c2 + d2 * n2 + g2),
            -(c3 + d3 * n3 + g3),
            -(c4 + d4 * n4 + g4),
            -(c5 + d5 * n5 + g5),
        ),
    )


class EarthFast(NamedTuple):
    """The earth-frame terms a control step needs at one measured state (``earth_fast``).

    Attributes:
        feedforward: M_eta eta_dd_d + C_eta eta_dot_d + D_eta eta_dot_d + g_eta (eqs. 9, 27).
        drift_body: -(C(nu) nu + D(nu) nu + g(eta)), body frame.
        jdot_nu: J_dot nu (so eta_dd = J M^-1 (tau + drift_body) + J_dot nu, eq. 25's F + G tau).
        attitude: R(Theta) and T(Theta).
    """

    feedforward: Vec
    drift_body: Vec
    jdot_nu: Vec
    attitude: Attitude


def earth_fast(
    m: PreparedModel, eta: Sequence[float], eta_dot: Sequence[float], rate_d: Sequence[float], accel_d: Sequence[float]
) -> EarthFast:
    """``earth_terms`` without the disturbance product (``earth_fast_of``).

    Raises:
        SingularAttitudeError: if |pitch| >= pi/2 - 1e-6 (Assumption 1).
    """
    _check(eta)
    ff, drift, jdot_nu, att = earth_fast_of(
        m.mass_diag is not None,
        m.mass_diag or _ZERO6,
        m.mass_rows,
        m.damping_lin,
        m.damping_quad,
        m.moments_wb,
        _six(eta),
        _six(eta_dot),
        _six(rate_d),
        _six(accel_d),
    )
    return EarthFast(ff, drift, jdot_nu, att)


_ZERO6: Vec = (0.0,) * 6


@jittable
def earth_fast_of(
    diagonal: bool,
    diag: Vec,
    rows: model.Rows,
    lin: Vec,
    quad: Vec,
    moments: tuple[float, float, float, float],
    eta: Vec,
    eta_dot: Vec,
    rate_d: Vec,
    accel_d: Vec,
) -> tuple[Vec, Vec, Vec, Attitude]:
    """(feed-forward, drift_body, J_dot nu, attitude) at one measured state, the pitch already checked.

    For a diagonal M (``diag``) the same products as ``earth_terms_of`` (J^-1, J_dot, C(nu), D(nu),
    g(eta)) written out on local floats: a six-axis control step makes them once per tick, and
    at this size the calls and tuples of the composed form cost more than the arithmetic. Any
    other M (CG off the body origin, ``rows``) takes the composed form.
    """
    if not diagonal:
        ff_, _, drift_, jdot_, _, att_ = earth_terms_of(rows, lin, quad, moments, eta, eta_dot, rate_d, accel_d, _ZERO6)
        return ff_, drift_, jdot_, att_
    att = frames.attitude_of(eta[3], eta[4], eta[5])
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = att.rot
    sf, cf, st, ct = att.sf, att.cf, att.st, att.ct
    xd, yd, zd, fd, td, pd = eta_dot
    # nu = J^-1 eta_dot, nu_d = J^-1 eta_dot_d, nu_a = J^-1 eta_dd_d (R^T and the closed-form T^-1)
    u, v, w = r00 * xd + r10 * yd + r20 * zd, r01 * xd + r11 * yd + r21 * zd, r02 * xd + r12 * yd + r22 * zd
    p, q, r = fd - st * pd, cf * td + ct * sf * pd, ct * cf * pd - sf * td
    a0, a1, a2, a3, a4, a5 = rate_d
    ud, vd, wd = r00 * a0 + r10 * a1 + r20 * a2, r01 * a0 + r11 * a1 + r21 * a2, r02 * a0 + r12 * a1 + r22 * a2
    pd_, qd, rd = a3 - st * a5, cf * a4 + ct * sf * a5, ct * cf * a5 - sf * a4
    a0, a1, a2, a3, a4, a5 = accel_d
    ua, va, wa = r00 * a0 + r10 * a1 + r20 * a2, r01 * a0 + r11 * a1 + r21 * a2, r02 * a0 + r12 * a1 + r22 * a2
    pa, qa, ra = a3 - st * a5, cf * a4 + ct * sf * a5, ct * cf * a5 - sf * a4
    t01, t02, t11, t12, t21, t22 = frames.t_dot_entries(att, fd, td)
    # J^-1 J_dot nu_d = [omega x nu_d1 ; T^-1 T_dot omega_d] and J_dot nu = [R (omega x nu_1) ; T_dot omega]
    y0, y1, y2 = t01 * qd + t02 * rd, t11 * qd + t12 * rd, t21 * qd + t22 * rd
    q0, q1, q2 = q * wd - r * vd, r * ud - p * wd, p * vd - q * ud
    q3, q4, q5 = y0 - st * y2, cf * y1 + ct * sf * y2, ct * cf * y2 - sf * y1
    c0, c1, c2 = q * w - r * v, r * u - p * w, p * v - q * u
    jdot_nu = (
        r00 * c0 + r01 * c1 + r02 * c2,
        r10 * c0 + r11 * c1 + r12 * c2,
        r20 * c0 + r21 * c1 + r22 * c2,
        t01 * q + t02 * r,
        t11 * q + t12 * r,
        t21 * q + t22 * r,
    )
    m0, m1, m2, m3, m4, m5 = diag
    n0, n1, n2, n3, n4, n5 = m0 * u, m1 * v, m2 * w, m3 * p, m4 * q, m5 * r  # M nu, for C(nu) (Fossen m2c)
    d0, d1, d2, d3, d4, d5 = model.damping_diagonal(lin, quad, (u, v, w, p, q, r))
    g0, g1, g2, g3, g4, g5 = model.gvect(moments, sf, cf, st, ct)
    b0 = m0 * (ua - q0) + (qd * n2 - rd * n1) + d0 * ud + g0
    b1 = m1 * (va - q1) + (rd * n0 - pd_ * n2) + d1 * vd + g1
    b2 = m2 * (wa - q2) + (pd_ * n1 - qd * n0) + d2 * wd + g2
    b3 = m3 * (pa - q3) + (vd * n2 - wd * n1) + (qd * n5 - rd * n4) + d3 * pd_ + g3
    b4 = m4 * (qa - q4) + (wd * n0 - ud * n2) + (rd * n3 - pd_ * n5) + d4 * qd + g4
    b5 = m5 * (ra - q5) + (ud * n1 - vd * n0) + (pd_ * n4 - qd * n3) + d5 * rd + g5
    drift = (
        -((q * n2 - r * n1) + d0 * u + g0),
        -((r * n0 - p * n2) + d1 * v + g1),
        -((p * n1 - q * n0) + d2 * w + g2),
        -((v * n2 - w * n1) + (q * n5 - r * n4) + d3 * p + g3),
        -((w * n0 - u * n2) + (r * n3 - p * n5) + d4 * q + g4),
        -((u * n1 - v * n0) + (p * n4 - q * n3) + d5 * r + g5),
    )
    ff = (
        r00 * b0 + r01 * b1 + r02 * b2,
        r10 * b0 + r11 * b1 + r12 * b2,
        r20 * b0 + r21 * b1 + r22 * b2,
        b3,
        cf * b4 - sf * b5,
        ct * sf * b4 + ct * cf * b5 - st * b3,
    )
    return ff, drift, jdot_nu, att


def earth_mass_times(m: PreparedModel, att: Attitude, x: Sequence[float]) -> Vec:
    """M_eta x = J^-T M J^-1 x (paper eq. 2) at the attitude ``att``, six floats (``earth_mass_times_of``)."""
    return earth_mass_times_of(m.mass_diag is not None, m.mass_diag or _ZERO6, m.mass_rows, att, _six(x))


@jittable
def earth_mass_times_of(diagonal: bool, diag: Vec, rows: model.Rows, att: Attitude, x: Vec) -> Vec:
    """M_eta x for M's diagonal (``diagonal``) or its rows: written out for a diagonal M (one call
    per control step, for the disturbance term M_eta d_hat of eq. 27), the composed products otherwise."""
    if not diagonal:
        return frames.j_inv_t_times(att, model.times_rows(rows, frames.j_inv_times(att, x)))
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = att.rot
    sf, cf, st, ct = att.sf, att.cf, att.st, att.ct
    m0, m1, m2, m3, m4, m5 = diag
    x0, x1, x2, x3, x4, x5 = x
    b0 = m0 * (r00 * x0 + r10 * x1 + r20 * x2)  # M R^T x_lin
    b1 = m1 * (r01 * x0 + r11 * x1 + r21 * x2)
    b2 = m2 * (r02 * x0 + r12 * x1 + r22 * x2)
    b3 = m3 * (x3 - st * x5)  # M T^-1 x_ang
    b4 = m4 * (cf * x4 + ct * sf * x5)
    b5 = m5 * (ct * cf * x5 - sf * x4)
    return (
        r00 * b0 + r01 * b1 + r02 * b2,
        r10 * b0 + r11 * b1 + r12 * b2,
        r20 * b0 + r21 * b1 + r22 * b2,
        b3,
        cf * b4 - sf * b5,
        ct * sf * b4 + ct * cf * b5 - st * b3,
    )


def earth_acceleration(m: PreparedModel, ev: EarthFast, tau_body: Sequence[float]) -> Vec:
    """eta_dd = J M^-1 (tau + drift_body) + J_dot nu: the model's earth-frame acceleration under
    the body wrench ``tau_body`` at the state of ``ev`` (eq. 18's F + G tau_eta), six floats."""
    return earth_acceleration_of(
        m.mass_inv_diag is not None,
        m.mass_inv_diag or _ZERO6,
        m.mass_inv_rows,
        ev.attitude,
        ev.drift_body,
        ev.jdot_nu,
        _six(tau_body),
    )


@jittable
def earth_acceleration_of(
    diagonal: bool, inv_diag: Vec, inv_rows: model.Rows, att: Attitude, drift: Vec, jdot_nu: Vec, tau: Vec
) -> Vec:
    """``earth_acceleration`` for M^-1's diagonal (``diagonal``) or its rows."""
    t0, t1, t2, t3, t4, t5 = tau
    d0, d1, d2, d3, d4, d5 = drift
    j0, j1, j2, j3, j4, j5 = jdot_nu
    if not diagonal:
        acc = frames.j_times(att, model.times_rows(inv_rows, (t0 + d0, t1 + d1, t2 + d2, t3 + d3, t4 + d4, t5 + d5)))
        return (acc[0] + j0, acc[1] + j1, acc[2] + j2, acc[3] + j3, acc[4] + j4, acc[5] + j5)
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = att.rot
    sf, cf, st, ct = att.sf, att.cf, att.st, att.ct
    i0, i1, i2, i3, i4, i5 = inv_diag
    a0, a1, a2 = i0 * (t0 + d0), i1 * (t1 + d1), i2 * (t2 + d2)
    p, q, r = i3 * (t3 + d3), i4 * (t4 + d4), i5 * (t5 + d5)
    sq_cr = sf * q + cf * r  # T [p, q, r]
    return (
        r00 * a0 + r01 * a1 + r02 * a2 + j0,
        r10 * a0 + r11 * a1 + r12 * a2 + j1,
        r20 * a0 + r21 * a1 + r22 * a2 + j2,
        p + sq_cr * (st / ct) + j3,
        cf * q - sf * r + j4,
        sq_cr / ct + j5,
    )
