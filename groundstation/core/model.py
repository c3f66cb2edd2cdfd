"""The vehicle model, one implementation for controller and simulator (docs/design.md §2, eqs. 1-7).

Body frame (paper eq. 3 and Fossen 2011):

    M nu_dot + C(nu) nu + D(nu) nu + g(eta) = tau + external

with ``eta = [x, y, z, phi, theta, psi]`` (pose, NED, z = depth down),
``nu = [u, v, w, p, q, r]`` (body velocity), ``tau`` the body wrench from the
thrusters [X, Y, Z, K, M, N] (N, N m). ``M = M_RB + M_A``; ``C = C_RB + C_A``
in Fossen's skew-symmetric ``m2c`` form; ``D(nu) = D_lin + diag(|nu|) D_quad``;
``g(eta)`` is Fossen's ``gvect`` (heave term ``-(W - B) cos(theta) cos(phi)``).

The controller calls it with the nominal parameters, the simulator with the
true ones. The matrix functions (``mass_matrix``, ``coriolis``, ``damping``,
``restoring``) are the readable reference; the float forms (``times_mass``,
``solve_mass``, ``coriolis_times``, ``damping_force``, ``gvect``) are what the
hot paths use, with matrices cached per VehicleParams instance, and the tests
hold them against the reference. ``body_acceleration`` is eq. 3 solved for
nu_dot; when M is diagonal (CG at the body origin, diagonal inertia: every
preset) it goes through ``diagonal_kernel``, the float form of eqs. 1 and 3
that the simulator's RK4 calls directly (4 calls per step). The same model in
earth-fixed coordinates (eq. 2) is ``model_earth``; its heave reduction
(docs/design.md §6) is at the end of this module.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from groundstation.core.frames import skew
from groundstation.core.jit import jittable
from groundstation.core.params import VehicleParams, frozen_array

FloatArray = NDArray[np.float64]
Rows = tuple[tuple[float, ...], ...]


@dataclass(frozen=True)
class PreparedModel:
    """The model's constant parts for one VehicleParams, cached per instance (``prepare``).

    Its methods are the float forms of the model's terms that the hot paths
    (controller steps, the simulator) call; they equal the matrix functions
    below to rounding (tests/unit/test_model.py).
    """

    mass: FloatArray  # M, read-only
    mass_rb: FloatArray  # M_RB, read-only
    mass_rows: Rows  # M as nested float tuples (fast path)
    mass_inv_rows: Rows  # M^-1 as nested float tuples (fast path)
    mass_diag: tuple[float, ...] | None  # M's diagonal when M is diagonal, else None
    mass_inv_diag: tuple[float, ...] | None  # 1 / M_ii when M is diagonal, else None
    damping_lin: tuple[float, ...]  # D_lin diagonal (fast path)
    damping_quad: tuple[float, ...]  # D_quad diagonal (fast path)
    moments_wb: tuple[float, float, float, float]  # (W - B, xgW - xbB, ygW - ybB, zgW - zbB)
    diagonal: DiagonalKernel | None  # the diagonal-M fast path, or None

    times_mass: Callable[[Sequence[float]], tuple[float, ...]]  # M x, six floats (diagonal: six products)
    solve_mass: Callable[[Sequence[float]], tuple[float, ...]]  # M^-1 x, six floats

    def damping_coefficients(self, nu: Sequence[float]) -> tuple[float, ...]:
        """The diagonal of D(nu) = D_lin + diag(|nu|) D_quad: lin_i + quad_i |nu_i| (N s/m, N m s/rad)."""
        return damping_diagonal(self.damping_lin, self.damping_quad, nu)

    def restoring(self, sin_roll: float, cos_roll: float, sin_pitch: float, cos_pitch: float) -> tuple[float, ...]:
        """g(eta) (Fossen's gvect) as six floats from the attitude's sines and cosines."""
        return gvect(self.moments_wb, sin_roll, cos_roll, sin_pitch, cos_pitch)


def _product(diag: tuple[float, ...] | None, rows: Rows) -> Callable[[Sequence[float]], tuple[float, ...]]:
    """``x -> A x`` for a 6x6 matrix A: six products when it is diagonal (``diag``), else its full rows."""
    if diag is not None:
        d0, d1, d2, d3, d4, d5 = diag

        def diagonal(x: Sequence[float]) -> tuple[float, ...]:
            a, b, c, e, f, g = x
            return (d0 * a, d1 * b, d2 * c, d3 * e, d4 * f, d5 * g)

        return diagonal

    def full(x: Sequence[float]) -> tuple[float, ...]:
        a, b, c, e, f, g = x
        return tuple([r0 * a + r1 * b + r2 * c + r3 * e + r4 * f + r5 * g for r0, r1, r2, r3, r4, r5 in rows])

    return full


_CACHE: weakref.WeakKeyDictionary[VehicleParams, PreparedModel] = weakref.WeakKeyDictionary()


def _rigid_body_mass(p: VehicleParams) -> FloatArray:
    """M_RB about the body origin (Fossen 2011 eq. 3.44), inertia given about CG."""
    m = p.mass_kg
    s_rg = skew(p.cog_m)
    out = np.zeros((6, 6))
    out[:3, :3] = m * np.eye(3)
    out[:3, 3:] = -m * s_rg
    out[3:, :3] = m * s_rg
    out[3:, 3:] = p.inertia_kg_m2 - m * s_rg @ s_rg
    return out


def prepare(p: VehicleParams) -> PreparedModel:
    """The cached constant parts of the model of ``p`` (built on first use)."""
    cached = _CACHE.get(p)
    if cached is None:
        m_rb = _rigid_body_mass(p)
        mass = m_rb + np.diag(p.added_mass)
        mass_inv = np.linalg.inv(mass)
        diagonal = _is_diagonal(mass)
        mass_rows = tuple(tuple(row) for row in mass.tolist())
        mass_inv_rows = tuple(tuple(row) for row in mass_inv.tolist())
        mass_diag = tuple(mass_rows[i][i] for i in range(6)) if diagonal else None
        mass_inv_diag = tuple(mass_inv_rows[i][i] for i in range(6)) if diagonal else None
        cached = PreparedModel(
            mass=frozen_array(mass, (6, 6), "mass"),
            mass_rb=frozen_array(m_rb, (6, 6), "mass_rb"),
            mass_rows=mass_rows,
            mass_inv_rows=mass_inv_rows,
            mass_diag=mass_diag,
            mass_inv_diag=mass_inv_diag,
            damping_lin=tuple(p.linear_damping.tolist()),
            damping_quad=tuple(p.quadratic_damping.tolist()),
            moments_wb=_hydrostatic_moments(p),
            diagonal=_diagonal_kernel(p, mass) if diagonal else None,
            times_mass=_product(mass_diag, mass_rows),
            solve_mass=_product(mass_inv_diag, mass_inv_rows),
        )
        _CACHE[p] = cached
    return cached


def mass_matrix(p: VehicleParams) -> FloatArray:
    """M = M_RB + M_A (paper eq. 3), (6, 6), read-only."""
    return prepare(p).mass


def _m2c(mass: FloatArray, nu: FloatArray) -> FloatArray:
    """Fossen's m2c: the skew-symmetric C(nu) of a symmetric mass matrix."""
    v, omega = nu[:3], nu[3:]
    a = mass[:3, :3] @ v + mass[:3, 3:] @ omega
    b = mass[3:, :3] @ v + mass[3:, 3:] @ omega
    out = np.zeros((6, 6))
    out[:3, 3:] = -skew(a)
    out[3:, :3] = -skew(a)
    out[3:, 3:] = -skew(b)
    return out


def _vec6(x: ArrayLike) -> FloatArray:
    return np.asarray(x, dtype=np.float64).reshape(6)


def coriolis_rigid_body(p: VehicleParams, nu: ArrayLike) -> FloatArray:
    """C_RB(nu), (6, 6), skew-symmetric (Fossen m2c of M_RB)."""
    return _m2c(prepare(p).mass_rb, _vec6(nu))


def coriolis_added_mass(p: VehicleParams, nu: ArrayLike) -> FloatArray:
    """C_A(nu), (6, 6), skew-symmetric (Fossen m2c of M_A = diag(added_mass))."""
    return _m2c(np.diag(p.added_mass), _vec6(nu))


def coriolis(p: VehicleParams, nu: ArrayLike) -> FloatArray:
    """C(nu) = C_RB(nu) + C_A(nu), (6, 6)."""
    return _m2c(prepare(p).mass, _vec6(nu))


def damping(p: VehicleParams, nu: ArrayLike) -> FloatArray:
    """D(nu) = D_lin + diag(|nu|) D_quad, (6, 6), positive semi-definite."""
    return np.diag(p.linear_damping + p.quadratic_damping * np.abs(_vec6(nu)))


@jittable
def damping_diagonal(lin: Sequence[float], quad: Sequence[float], nu: Sequence[float]) -> tuple[float, ...]:
    """The diagonal of D(nu) = D_lin + diag(|nu|) D_quad from its two diagonals: lin_i + quad_i |nu_i|."""
    l0, l1, l2, l3, l4, l5 = lin
    k0, k1, k2, k3, k4, k5 = quad
    n0, n1, n2, n3, n4, n5 = nu
    return (
        l0 + k0 * abs(n0),
        l1 + k1 * abs(n1),
        l2 + k2 * abs(n2),
        l3 + k3 * abs(n3),
        l4 + k4 * abs(n4),
        l5 + k5 * abs(n5),
    )


def damping_force(p: VehicleParams, nu: Sequence[float]) -> tuple[float, ...]:
    """D(nu) nu, six floats (N, N m); it opposes the motion relative to the water."""
    return tuple([d * n for d, n in zip(prepare(p).damping_coefficients(nu), nu)])


@jittable
def coriolis_times(m_nu: Sequence[float], y: Sequence[float]) -> tuple[float, ...]:
    """C(nu) y for Fossen's m2c, given ``m_nu`` = M nu: [-S(a1) y2 ; -S(a1) y1 - S(a2) y2]
    with [a1; a2] = M nu (so C(nu) nu = [omega x a1 ; v x a1 + omega x a2])."""
    a0, a1, a2, a3, a4, a5 = m_nu
    y0, y1, y2, y3, y4, y5 = y
    return (
        y4 * a2 - y5 * a1,
        y5 * a0 - y3 * a2,
        y3 * a1 - y4 * a0,
        (y1 * a2 - y2 * a1) + (y4 * a5 - y5 * a4),
        (y2 * a0 - y0 * a2) + (y5 * a3 - y3 * a5),
        (y0 * a1 - y1 * a0) + (y3 * a4 - y4 * a3),
    )


def _hydrostatic_moments(p: VehicleParams) -> tuple[float, float, float, float]:
    """(W - B, x_g W - x_b B, y_g W - y_b B, z_g W - z_b B) for gvect."""
    w, b = p.weight_n, p.buoyancy_n
    (xg, yg, zg), (xb, yb, zb) = p.cog_m.tolist(), p.cob_m.tolist()
    return (w - b, xg * w - xb * b, yg * w - yb * b, zg * w - zb * b)


def hydrostatic_moments(p: VehicleParams) -> tuple[float, float, float, float]:
    """(W - B, x_g W - x_b B, y_g W - y_b B, z_g W - z_b B), N and N m (cached), for ``gvect``."""
    return prepare(p).moments_wb


@jittable
def gvect(
    moments: tuple[float, float, float, float], sin_roll: float, cos_roll: float, sin_pitch: float, cos_pitch: float
) -> tuple[float, ...]:
    """g(eta) (Fossen's gvect) as six floats from ``hydrostatic_moments`` and the attitude's sines and cosines."""
    wb, mx, my, mz = moments
    ctsf, ctcf = cos_pitch * sin_roll, cos_pitch * cos_roll
    return (
        wb * sin_pitch,
        -wb * ctsf,
        -wb * ctcf,
        -my * ctcf + mz * ctsf,
        mz * sin_pitch + mx * ctcf,
        -mx * ctsf - my * sin_pitch,
    )


def restoring(p: VehicleParams, eta: ArrayLike) -> FloatArray:
    """Body-frame restoring vector g(eta) (Fossen gvect), vec6 N / N m.

    It is the left-hand-side term of M nu_dot + C nu + D nu + g = tau, so at
    level attitude its heave entry is B - W (negative for a heavy vehicle,
    whose weight pushes it down, +z).
    """
    e = _vec6(eta)
    roll, pitch = float(e[3]), float(e[4])
    return np.array(prepare(p).restoring(math.sin(roll), math.cos(roll), math.sin(pitch), math.cos(pitch)))


def body_acceleration(
    p: VehicleParams,
    eta: ArrayLike,
    nu: ArrayLike,
    tau_body: ArrayLike,
    external_body: ArrayLike | None = None,
) -> FloatArray:
    """nu_dot = M^-1 (tau + external - C(nu) nu - D(nu) nu - g(eta)) (paper eq. 3).

    Args:
        p: vehicle parameters (true ones in the simulator).
        eta: pose [x, y, z, roll, pitch, yaw], m / rad.
        nu: body velocity [u, v, w, p, q, r], m/s / rad/s.
        tau_body: thruster wrench in body axes [X, Y, Z, K, M, N], N / N m.
        external_body: optional extra body wrench (disturbance, tether), N / N m.

    Returns:
        nu_dot, vec6 (m/s^2, rad/s^2).
    """
    d = prepare(p)
    e, n, t = _floats(eta), _floats(nu), _floats(tau_body)
    if external_body is not None:
        t = [ti + xi for ti, xi in zip(t, _floats(external_body))]
    k = d.diagonal
    if k is not None:
        im = k.inverse_mass
        return np.array(k.derivative(e[3], e[4], e[5], *n, *[ti * mi for ti, mi in zip(t, im)])[6:])
    return np.array(
        general_acceleration(
            d.mass_rows, d.mass_inv_rows, d.damping_lin, d.damping_quad, d.moments_wb, e[3], e[4], tuple(n), tuple(t)
        )
    )


def _floats(x: ArrayLike) -> list[float]:
    """Six Python floats from a list, tuple or array (lists of floats pass through cheaply)."""
    if type(x) is list or type(x) is tuple:
        out = [float(v) for v in x]
    else:
        out = np.asarray(x, dtype=np.float64).reshape(-1).tolist()
    if len(out) != 6:
        raise ValueError(f"expected six numbers, got {len(out)}")
    return out


@jittable
def times_rows(rows: Rows, x: Sequence[float]) -> tuple[float, ...]:
    """A x for a 6x6 matrix given as six rows of six floats (``PreparedModel.mass_rows``)."""
    x0, x1, x2, x3, x4, x5 = x
    r0, r1, r2, r3, r4, r5 = rows
    return (
        r0[0] * x0 + r0[1] * x1 + r0[2] * x2 + r0[3] * x3 + r0[4] * x4 + r0[5] * x5,
        r1[0] * x0 + r1[1] * x1 + r1[2] * x2 + r1[3] * x3 + r1[4] * x4 + r1[5] * x5,
        r2[0] * x0 + r2[1] * x1 + r2[2] * x2 + r2[3] * x3 + r2[4] * x4 + r2[5] * x5,
        r3[0] * x0 + r3[1] * x1 + r3[2] * x2 + r3[3] * x3 + r3[4] * x4 + r3[5] * x5,
        r4[0] * x0 + r4[1] * x1 + r4[2] * x2 + r4[3] * x3 + r4[4] * x4 + r4[5] * x5,
        r5[0] * x0 + r5[1] * x1 + r5[2] * x2 + r5[3] * x3 + r5[4] * x4 + r5[5] * x5,
    )


@jittable
def general_acceleration(
    mass_rows: Rows,
    mass_inv_rows: Rows,
    lin: tuple[float, ...],
    quad: tuple[float, ...],
    moments: tuple[float, float, float, float],
    phi: float,
    theta: float,
    nu: tuple[float, ...],
    tau: tuple[float, ...],
) -> tuple[float, ...]:
    """nu_dot = M^-1 (tau - C(nu) nu - D(nu) nu - g(eta)) (paper eq. 3) for any symmetric M, six floats.

    Args:
        mass_rows, mass_inv_rows: M and M^-1 as rows (``PreparedModel``).
        lin, quad: D_lin's and D_quad's diagonals; moments: ``hydrostatic_moments``.
        phi, theta: roll and pitch, rad; nu: body velocity (relative to the water), six floats.
        tau: the applied body wrench (thrust plus external), N / N m.
    """
    a = times_rows(mass_rows, nu)
    cn = coriolis_times(a, nu)
    dn = damping_diagonal(lin, quad, nu)
    g = gvect(moments, math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta))
    n0, n1, n2, n3, n4, n5 = nu
    t0, t1, t2, t3, t4, t5 = tau
    rhs = (
        t0 - cn[0] - dn[0] * n0 - g[0],
        t1 - cn[1] - dn[1] * n1 - g[1],
        t2 - cn[2] - dn[2] * n2 - g[2],
        t3 - cn[3] - dn[3] * n3 - g[3],
        t4 - cn[4] - dn[4] * n4 - g[4],
        t5 - cn[5] - dn[5] * n5 - g[5],
    )
    return times_rows(mass_inv_rows, rhs)


# ---------------------------------------------------------------------------
# Diagonal-M fast path: CG at the body origin, diagonal inertia and added mass.

StateDerivative = Callable[..., tuple[float, ...]]
"""``f(phi, theta, psi, u, v, w, p, q, r, a0, ..., a5) -> (eta_dot, nu_dot)`` (twelve floats)."""


class DiagonalKernel(NamedTuple):
    """The equations of motion for a diagonal M, as floats (see ``diagonal_kernel``).

    Attributes:
        inverse_mass: 1 / M_ii, six floats (kg^-1, kg^-1 m^-2).
        constants: ``KERNEL_CONSTANTS`` floats of the vehicle, the first argument of
            ``diagonal_derivative`` (every constant already divided by M_ii).
        derivative: ``diagonal_derivative`` with ``constants`` bound; its last six
            arguments are the applied acceleration a = M^-1 (tau + external).
    """

    inverse_mass: tuple[float, ...]
    constants: tuple[float, ...]
    derivative: StateDerivative


KERNEL_CONSTANTS = 40
"""Length of ``DiagonalKernel.constants``."""


def _is_diagonal(mass: FloatArray) -> bool:
    return bool(np.count_nonzero(mass - np.diag(np.diag(mass))) == 0)


def diagonal_kernel(p: VehicleParams) -> DiagonalKernel | None:
    """The float fast path of eqs. 1 and 3 when M is diagonal, else None (cached per ``p``).

    ``derivative(phi, theta, psi, u, v, w, p, q, r, a0, .., a5)`` returns
    ``eta_dot = J(eta) nu`` (paper eq. 1) followed by
    ``nu_dot = a - M^-1 (C(nu) nu + D(nu) nu + g(eta))`` (eq. 3), with every
    constant already divided by M_ii. It equals ``body_acceleration`` (and
    ``frames.jacobian(eta) @ nu``) to rounding. Fifteen positional floats in,
    a 12-tuple out, because at this size an argument record or a numpy
    vector costs more than the arithmetic (the simulator calls it 4000 times
    per simulated second; about 1.5 us a call against 12 us for the general
    path on numpy inputs). The function is ``diagonal_derivative`` with the
    vehicle's constants bound; the simulator's compiled stepping (``core.jit``) calls it too.
    """
    return prepare(p).diagonal


def _diagonal_kernel(p: VehicleParams, mass: FloatArray) -> DiagonalKernel:
    """The constants of ``diagonal_derivative`` for ``p`` (see ``KERNEL_CONSTANTS``), bound to it."""
    m = np.diag(mass).tolist()
    m0, m1, m2, m3, m4, m5 = m
    i0, i1, i2, i3, i4, i5 = im = tuple(1.0 / mi for mi in m)
    lin = tuple(li / mi for li, mi in zip(p.linear_damping.tolist(), m))
    quad = tuple(ki / mi for ki, mi in zip(p.quadratic_damping.tolist(), m))
    # C(nu) nu / M_ii for diagonal M (Fossen m2c with a = M nu); see general_acceleration
    coriolis_c = (
        m1 * i0,
        m2 * i0,
        m0 * i1,
        m2 * i1,
        m0 * i2,
        m1 * i2,
        (m2 - m1) * i3,
        (m5 - m4) * i3,
        (m0 - m2) * i4,
        (m3 - m5) * i4,
        (m1 - m0) * i5,
        (m4 - m3) * i5,
    )
    # g(eta) / M_ii (Fossen gvect, see PreparedModel.restoring)
    wb, mx, my, mz = _hydrostatic_moments(p)
    restoring_c = (wb * i0, wb * i1, wb * i2, my * i3, mz * i3, mz * i4, mx * i4, mx * i5, my * i5)
    off_axis = 1.0 if (mx != 0.0 or my != 0.0) else 0.0  # CG and CB not on one body z axis
    constants = tuple(float(c) for c in (*im, *lin, *quad, *coriolis_c, *restoring_c, off_axis))
    assert len(constants) == KERNEL_CONSTANTS
    return DiagonalKernel(im, constants, partial(diagonal_derivative, constants))


@jittable
def diagonal_derivative(
    c: tuple[float, ...],
    phi: float,
    theta: float,
    psi: float,
    u: float,
    v: float,
    w: float,
    p: float,
    q: float,
    r: float,
    a0: float,
    a1: float,
    a2: float,
    a3: float,
    a4: float,
    a5: float,
) -> tuple[float, ...]:
    """d/dt [eta, nu] for a diagonal M (paper eqs. 1 and 3), twelve floats.

    Args:
        c: the vehicle's ``DiagonalKernel.constants``.
        phi, theta, psi: attitude, rad; u .. r: body velocity nu, m/s and rad/s.
        a0 .. a5: applied acceleration M^-1 (tau + external), m/s^2 and rad/s^2.
    """
    (
        _i0,
        _i1,
        _i2,
        _i3,
        _i4,
        _i5,
        l0,
        l1,
        l2,
        l3,
        l4,
        l5,
        k0,
        k1,
        k2,
        k3,
        k4,
        k5,
        c01,
        c02,
        c10,
        c12,
        c20,
        c21,
        c3vw,
        c3qr,
        c4uw,
        c4pr,
        c5uv,
        c5pq,
        g0,
        g1,
        g2,
        g3c,
        g3s,
        g4s,
        g4c,
        g5s,
        g5t,
        off_axis,
    ) = c
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    sp, cp = math.sin(psi), math.cos(psi)
    # R(Theta) nu_1 = Rz(psi) [Ry(theta) Rx(phi) nu_1]; T(Theta) omega (Fossen Rzyx, Tzyx)
    vw = sf * v + cf * w
    bx, by = ct * u + st * vw, cf * v - sf * w
    qr = sf * q + cf * r
    ctsf, ctcf = ct * sf, ct * cf
    dp = a3 - c3vw * v * w - c3qr * q * r - (l3 + k3 * abs(p)) * p - g3s * ctsf
    dq = a4 - c4uw * u * w - c4pr * p * r - (l4 + k4 * abs(q)) * q - g4s * st
    dr = a5 - c5uv * u * v - c5pq * p * q - (l5 + k5 * abs(r)) * r
    if off_axis != 0.0:
        dp += g3c * ctcf
        dq -= g4c * ctcf
        dr += g5s * ctsf + g5t * st
    return (
        cp * bx - sp * by,
        sp * bx + cp * by,
        ct * vw - st * u,
        p + qr * st / ct,
        cf * q - sf * r,
        qr / ct,
        a0 + c01 * r * v - c02 * q * w - (l0 + k0 * abs(u)) * u - g0 * st,
        a1 + c12 * p * w - c10 * r * u - (l1 + k1 * abs(v)) * v + g1 * ctsf,
        a2 + c20 * q * u - c21 * p * v - (l2 + k2 * abs(w)) * w + g2 * ctcf,
        dp,
        dq,
        dr,
    )


# ---------------------------------------------------------------------------
# Heave-only fast path (docs/design.md §6): phi = theta = 0, only z and w move.


@dataclass(frozen=True)
class HeaveParams:
    """Scalar heave model m_z z_dd + d(w) w + g_z = tau_z + w_ext (docs/design.md §6).

    Attributes:
        mass_kg: m_z = m + |Z_wdot|, kg.
        linear_damping_n_s_m: |Z_w|, N s/m.
        quadratic_damping_n_s2_m2: |Z_|w|w|, N s^2/m^2.
        restoring_n: g_z = B - W, N (the heave entry of g(eta) at level
            attitude; positive buoyancy gives g_z > 0, which pushes up, -z).
    """

    mass_kg: float
    linear_damping_n_s_m: float
    quadratic_damping_n_s2_m2: float
    restoring_n: float


def heave_params(p: VehicleParams) -> HeaveParams:
    """Reduce VehicleParams to the heave axis (exact when CG/CB have x = y = 0)."""
    return HeaveParams(
        mass_kg=float(mass_matrix(p)[2, 2]),
        linear_damping_n_s_m=float(p.linear_damping[2]),
        quadratic_damping_n_s2_m2=float(p.quadratic_damping[2]),
        restoring_n=p.buoyancy_n - p.weight_n,
    )


def yaw_params(p: VehicleParams) -> HeaveParams:
    """Reduce VehicleParams to the yaw axis in the one-axis form of ``HeaveParams``:
    I_z - N_rdot (kg m^2, about the body origin), |N_r| (N m s/rad), |N_|r|r| (N m s^2/rad^2),
    and no restoring moment (exact at level attitude with the other axes at rest)."""
    return HeaveParams(
        mass_kg=float(mass_matrix(p)[5, 5]),
        linear_damping_n_s_m=float(p.linear_damping[5]),
        quadratic_damping_n_s2_m2=float(p.quadratic_damping[5]),
        restoring_n=0.0,
    )


def rigid_body_diagonal(p: VehicleParams, index: int) -> float:
    """Entry ``index`` of M_RB's diagonal (kg or kg m^2): the part of M that is not added mass."""
    return float(_rigid_body_mass(p)[index, index])


def heave_damping_n_s_m(hp: HeaveParams, depth_rate_m_s: float) -> float:
    """d(w) = |Z_w| + |Z_|w|w|| |w|, N s/m: the heave entry of D(nu) (eq. 3) at w."""
    return heave_damping(hp.linear_damping_n_s_m, hp.quadratic_damping_n_s2_m2, depth_rate_m_s)


@jittable
def heave_damping(linear_n_s_m: float, quadratic_n_s2_m2: float, depth_rate_m_s: float) -> float:
    """``heave_damping_n_s_m`` on the two coefficients' floats."""
    return linear_n_s_m + quadratic_n_s2_m2 * abs(depth_rate_m_s)


def heave_damping_force_n(hp: HeaveParams, depth_rate_m_s: float) -> float:
    """d(w) w, N (opposes the motion)."""
    return heave_damping_n_s_m(hp, depth_rate_m_s) * depth_rate_m_s


def heave_acceleration(hp: HeaveParams, depth_rate_m_s: float, force_n: float, external_n: float = 0.0) -> float:
    """z_dd = (tau_z + external - d(w) w - g_z) / m_z, m/s^2 (positive = accelerating down).

    Args:
        hp: heave parameters.
        depth_rate_m_s: w = z_dot, m/s (positive down).
        force_n: thruster heave force tau_z, N (positive down).
        external_n: extra heave force (disturbance), N (positive down).
    """
    drag_n = heave_damping_force_n(hp, depth_rate_m_s)
    return (force_n + external_n - drag_n - hp.restoring_n) / hp.mass_kg
