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


def earth_terms(m: PreparedModel, eta: Sequence[float], eta_dot: Sequence[float],
                rate_d: Sequence[float], accel_d: Sequence[float], d_hat: Sequence[float]) -> EarthEval:
    """The nominal earth-frame terms of eqs. 2, 9, 25 and 27 at one measured state.

    Args:
        m: the nominal model, ``model.prepare(nominal params)``.
        eta, eta_dot: measured pose and pose rate (six floats each).
        rate_d, accel_d: desired eta_dot_d and eta_dd_d (six floats each).
        d_hat: observer disturbance estimate Xi_hat (zeros for PD).

    Raises:
        SingularAttitudeError: if |pitch| >= pi/2 - 1e-6 (Assumption 1).
    """
    try:
        att = frames.attitude(float(eta[3]), float(eta[4]), float(eta[5]))
    except SingularAttitudeError as err:
        raise SingularAttitudeError(f"{err}: the 6-DOF controller refuses to run there") from None
    ed = list(map(float, eta_dot))
    nu = frames.j_inv_times(att, ed)
    nu_d = frames.j_inv_times(att, rate_d)
    nu_a = frames.j_inv_times(att, accel_d)
    t_dot = frames.t_dot_entries(att, ed[3], ed[4])  # Euler rates = T omega = eta_dot[3:]
    # J^-1 J_dot nu_d = [omega x nu_d1 ; T^-1 T_dot nu_d2] and J_dot nu = [R (omega x nu_1) ; T_dot omega]
    q = frames.cross(nu[3:], nu_d[:3]) + frames.t_inv_times(att, frames.t_dot_times(t_dot, nu_d[4], nu_d[5]))
    jdot_nu = frames.rotate(att, frames.cross(nu[3:], nu[:3])) + frames.t_dot_times(t_dot, nu[4], nu[5])
    m_nu = m.times_mass(nu)
    b_ff, drift = _ff_and_drift(m, nu, nu_d, m.times_mass([x - y for x, y in zip(nu_a, q)]),
                                model.coriolis_times(m_nu, nu_d), model.coriolis_times(m_nu, nu),
                                model.gvect(m.moments_wb, att.sf, att.cf, att.st, att.ct))
    disturbance = frames.j_inv_t_times(att, m.times_mass(frames.j_inv_times(att, d_hat)))
    return EarthEval(frames.j_inv_t_times(att, b_ff), disturbance, drift, jdot_nu, nu, att)


def _ff_and_drift(m: PreparedModel, nu: Vec, nu_d: Vec, m_lhs: Vec, c_nd: Vec, c_n: Vec,
                  g: Vec) -> tuple[Vec, Vec]:
    """Body feed-forward M lhs + C(nu) nu_d + D(nu) nu_d + g and drift -(C(nu) nu + D(nu) nu + g).

    Written out for the six axes (a comprehension costs three times more).
    """
    d0, d1, d2, d3, d4, d5 = m.damping_coefficients(nu)
    n0, n1, n2, n3, n4, n5 = nu
    v0, v1, v2, v3, v4, v5 = nu_d
    b0, b1, b2, b3, b4, b5 = m_lhs
    e0, e1, e2, e3, e4, e5 = c_nd
    c0, c1, c2, c3, c4, c5 = c_n
    g0, g1, g2, g3, g4, g5 = g
    return ((b0 + e0 + d0 * v0 + g0, b1 + e1 + d1 * v1 + g1, b2 + e2 + d2 * v2 + g2,
             b3 + e3 + d3 * v3 + g3, b4 + e4 + d4 * v4 + g4, b5 + e5 + d5 * v5 + g5),
            (-(c0 + d0 * n0 + g0), -(c1 + d1 * n1 + g1), -(c2 + d2 * n2 + g2),
             -(c3 + d3 * n3 + g3), -(c4 + d4 * n4 + g4), -(c5 + d5 * n5 + g5)))
