"""Rigid-body kinematics: rotations, Euler-rate transform and the Jacobian (paper eq. 1).

Symbols (docs/design.md §1): ``eta = [x, y, z, phi, theta, psi]`` is the earth-fixed
pose (NED position in m, ZYX Euler roll/pitch/yaw in rad, z = depth positive
down); ``nu = [u, v, w, p, q, r]`` is the body velocity (m/s, rad/s).
``eta_dot = J(eta) nu`` with ``J = blkdiag(R(Theta), T(Theta))`` (Fossen's
Rzyx and Tzyx). ``T`` is singular at ``|theta| = pi/2`` (the paper's
Assumption 1); every function that needs ``T`` or its inverse refuses to
evaluate within ``PITCH_LIMIT_RAD`` of that and raises SingularAttitudeError.

R(Theta) and T(Theta) are written once, as float rows (``_rotation_rows``,
``_transform_rows``). Two forms use them: ``Attitude`` and the products
``j_times`` ... ``j_inv_t_times`` on six Python floats (the controllers' and
the simulator's hot paths), and the numpy matrices ``rotation_matrix``,
``jacobian`` ... (the readable reference the model's earth-frame terms and the
tests use). Pure functions; no state.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from groundstation.core.jit import jittable

FloatArray = NDArray[np.float64]
Vec = tuple[float, ...]
Rows3 = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]

PITCH_LIMIT_RAD = math.pi / 2.0 - 1e-6
"""Largest |pitch| at which T(Theta) is evaluated (Assumption 1 guard), rad."""

_TWO_PI = 2.0 * math.pi


class SingularAttitudeError(ValueError):
    """Raised when |pitch| >= pi/2 - 1e-6, where the Euler-angle Jacobian is singular."""


def check_pitch(pitch_rad: float) -> None:
    """Refuse a pitch at which T(Theta) is singular (paper Assumption 1).

    Raises:
        SingularAttitudeError: if |pitch| >= pi/2 - 1e-6 or pitch is NaN.
    """
    if not abs(pitch_rad) < PITCH_LIMIT_RAD:  # also rejects NaN
        raise SingularAttitudeError(
            f"pitch {pitch_rad!r} rad is within 1e-6 of +-pi/2: J(eta) is singular (Assumption 1)"
        )


@jittable
def ssa(angle_rad: float) -> float:
    """Smallest signed angle: wrap ``angle_rad`` into [-pi, pi).

    Args:
        angle_rad: any finite angle, rad.

    Returns:
        The equivalent angle in [-pi, pi), rad.
    """
    wrapped = (float(angle_rad) + math.pi) % _TWO_PI - math.pi
    if wrapped >= math.pi:  # float rounding of x % 2pi can return 2pi itself
        wrapped -= _TWO_PI
    return wrapped


def pose_error(eta: Sequence[float], eta_d: Sequence[float]) -> Vec:
    """e = eta - eta_d with the three angle differences wrapped by ``ssa`` (six floats)."""
    e = [a - b for a, b in zip(eta, eta_d)]
    return (e[0], e[1], e[2], ssa(e[3]), ssa(e[4]), ssa(e[5]))


def skew(v3: ArrayLike) -> FloatArray:
    """Skew-symmetric cross-product matrix S(v) with S(v) @ a == cross(v, a).

    Args:
        v3: 3-vector.

    Returns:
        (3, 3) matrix.
    """
    x, y, z = (float(c) for c in np.asarray(v3, dtype=np.float64).reshape(3))
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


@jittable
def cross(a: Sequence[float], b: Sequence[float]) -> tuple[float, float, float]:
    """a x b for 3-vectors of floats."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


# ---------------------------------------------------------------------------
# R(Theta) and T(Theta), written once


@jittable
def _rotation_rows(cphi: float, sphi: float, cth: float, sth: float, cpsi: float, spsi: float) -> Rows3:
    """R(Theta) = Rz(psi) Ry(theta) Rx(phi), body -> NED (Fossen Rzyx), as rows."""
    return (
        (cpsi * cth, -spsi * cphi + cpsi * sth * sphi, spsi * sphi + cpsi * cphi * sth),
        (spsi * cth, cpsi * cphi + sphi * sth * spsi, -cpsi * sphi + sth * spsi * cphi),
        _down(cphi, sphi, cth, sth),
    )


@jittable
def _down(cphi: float, sphi: float, cth: float, sth: float) -> tuple[float, float, float]:
    """R(Theta)'s third row, e_z^T R: it does not depend on yaw."""
    return (-sth, cth * sphi, cth * cphi)


@jittable
def _transform_rows(cphi: float, sphi: float, cth: float, sth: float) -> Rows3:
    """T(Theta) with Theta_dot = T [p, q, r] (Fossen Tzyx), as rows."""
    tth = sth / cth
    return ((1.0, sphi * tth, cphi * tth), (0.0, cphi, -sphi), (0.0, sphi / cth, cphi / cth))


@jittable
def rotation_rows(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Rows3:
    """R(Theta) as three rows of floats (``R @ v_body`` is ``v`` in NED)."""
    return _rotation_rows(
        math.cos(roll_rad),
        math.sin(roll_rad),
        math.cos(pitch_rad),
        math.sin(pitch_rad),
        math.cos(yaw_rad),
        math.sin(yaw_rad),
    )


@jittable
def down_row(roll_rad: float, pitch_rad: float) -> tuple[float, float, float]:
    """The third row of R(Theta): e_z^T R, the NED-down component of a body vector (yaw-free)."""
    return _down(math.cos(roll_rad), math.sin(roll_rad), math.cos(pitch_rad), math.sin(pitch_rad))


class Attitude(NamedTuple):
    """R(Theta) and T(Theta) at one attitude, evaluated once for the float products below.

    Attributes:
        rot: R(Theta) rows.
        t_mat: T(Theta) rows.
        sf, cf, st, ct: sin and cos of roll and pitch.
    """

    rot: Rows3
    t_mat: Rows3
    sf: float
    cf: float
    st: float
    ct: float


def attitude(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Attitude:
    """R(Theta) and T(Theta) at (phi, theta, psi).

    Raises:
        SingularAttitudeError: if |pitch| >= pi/2 - 1e-6.
    """
    if not abs(pitch_rad) < PITCH_LIMIT_RAD:
        check_pitch(pitch_rad)
    return attitude_of(roll_rad, pitch_rad, yaw_rad)


@jittable
def attitude_of(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Attitude:
    """``attitude`` without the pitch check (the caller has made it: compiled kernels return a code)."""
    cf, sf, ct, st = math.cos(roll_rad), math.sin(roll_rad), math.cos(pitch_rad), math.sin(pitch_rad)
    rot = _rotation_rows(cf, sf, ct, st, math.cos(yaw_rad), math.sin(yaw_rad))
    return Attitude(rot, _transform_rows(cf, sf, ct, st), sf, cf, st, ct)


@jittable
def rotate(a: Attitude, x: Sequence[float]) -> tuple[float, float, float]:
    """R x: a body 3-vector in NED."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = a.rot
    x0, x1, x2 = x[0], x[1], x[2]
    return (r00 * x0 + r01 * x1 + r02 * x2, r10 * x0 + r11 * x1 + r12 * x2, r20 * x0 + r21 * x1 + r22 * x2)


@jittable
def to_body(rot: Rows3, x: Sequence[float]) -> tuple[float, float, float]:
    """R^T x: an NED 3-vector in body axes (``rot`` from ``rotation_rows``)."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rot
    x0, x1, x2 = x[0], x[1], x[2]
    return (r00 * x0 + r10 * x1 + r20 * x2, r01 * x0 + r11 * x1 + r21 * x2, r02 * x0 + r12 * x1 + r22 * x2)


@jittable
def _euler_rates(
    sf: float, cf: float, st: float, ct: float, p: float, q: float, r: float
) -> tuple[float, float, float]:
    """T(Theta) [p, q, r]: the Euler-angle rates of body rates (T's rows, multiplied out)."""
    sq_cr = sf * q + cf * r
    return (p + sq_cr * (st / ct), cf * q - sf * r, sq_cr / ct)


def euler_rates(roll_rad: float, pitch_rad: float, p: float, q: float, r: float) -> tuple[float, float, float]:
    """Theta_dot = T(Theta) [p, q, r]: roll, pitch and yaw rates (rad/s) of the body rates (a gyro's).

    Raises:
        SingularAttitudeError: if |pitch| >= pi/2 - 1e-6.
    """
    check_pitch(pitch_rad)
    return _euler_rates(math.sin(roll_rad), math.cos(roll_rad), math.sin(pitch_rad), math.cos(pitch_rad), p, q, r)


@jittable
def unwrap(previous_rad: float, angle_rad: float) -> float:
    """``angle_rad`` moved by whole turns to lie within pi of ``previous_rad`` (the short way from it):
    a continuous angle from wrapped samples."""
    return previous_rad + ssa(angle_rad - previous_rad)


# The four products below are written out (no helper calls): the 6-DOF controller makes
# about ten of them per step, and at this size a call costs more than the arithmetic.


@jittable
def j_times(a: Attitude, x: Sequence[float]) -> Vec:
    """J x = [R x_lin ; T x_ang] (eq. 1: eta_dot = J nu), six floats."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = a.rot
    x0, x1, x2, x3, x4, x5 = x
    sf, cf, st, ct = a.sf, a.cf, a.st, a.ct
    sq_cr = sf * x4 + cf * x5
    return (
        r00 * x0 + r01 * x1 + r02 * x2,
        r10 * x0 + r11 * x1 + r12 * x2,
        r20 * x0 + r21 * x1 + r22 * x2,
        x3 + sq_cr * (st / ct),
        cf * x4 - sf * x5,
        sq_cr / ct,
    )


@jittable
def jt_times(a: Attitude, x: Sequence[float]) -> Vec:
    """J^T x = [R^T x_lin ; T^T x_ang]: the body wrench of an earth-frame wrench (tau = J^T tau_eta)."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = a.rot
    (_, t01, t02), (_, t11, t12), (_, t21, t22) = a.t_mat  # T's first column is [1, 0, 0]
    x0, x1, x2, x3, x4, x5 = x
    return (
        r00 * x0 + r10 * x1 + r20 * x2,
        r01 * x0 + r11 * x1 + r21 * x2,
        r02 * x0 + r12 * x1 + r22 * x2,
        x3,
        t01 * x3 + t11 * x4 + t21 * x5,
        t02 * x3 + t12 * x4 + t22 * x5,
    )


@jittable
def j_inv_times(a: Attitude, x: Sequence[float]) -> Vec:
    """J^-1 x = [R^T x_lin ; T^-1 x_ang], T^-1 = [[1, 0, -st], [0, cf, ct sf], [0, -sf, ct cf]]."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = a.rot
    sf, cf, st, ct = a.sf, a.cf, a.st, a.ct
    x0, x1, x2, x3, x4, x5 = x
    return (
        r00 * x0 + r10 * x1 + r20 * x2,
        r01 * x0 + r11 * x1 + r21 * x2,
        r02 * x0 + r12 * x1 + r22 * x2,
        x3 - st * x5,
        cf * x4 + ct * sf * x5,
        ct * cf * x5 - sf * x4,
    )


@jittable
def t_inv_times(a: Attitude, x: Sequence[float]) -> tuple[float, float, float]:
    """T^-1 x for three Euler rates (the angular half of ``j_inv_times``)."""
    j = j_inv_times(a, (0.0, 0.0, 0.0, x[0], x[1], x[2]))
    return (j[3], j[4], j[5])


@jittable
def j_inv_t_times(a: Attitude, x: Sequence[float]) -> Vec:
    """J^-T x = [R x_lin ; T^-T x_ang]: the earth-frame wrench of a body wrench."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = a.rot
    sf, cf, st, ct = a.sf, a.cf, a.st, a.ct
    x0, x1, x2, x3, x4, x5 = x
    return (
        r00 * x0 + r01 * x1 + r02 * x2,
        r10 * x0 + r11 * x1 + r12 * x2,
        r20 * x0 + r21 * x1 + r22 * x2,
        x3,
        cf * x4 - sf * x5,
        ct * sf * x4 + ct * cf * x5 - st * x3,
    )


@jittable
def t_dot_entries(a: Attitude, roll_rate: float, pitch_rate: float) -> Vec:
    """d/dt T(Theta) for Euler rates (phi_dot, theta_dot): its entries (0,1), (0,2), (1,1),
    (1,2), (2,1), (2,2) (the first column is zero)."""
    cf, sf, ct, st = a.cf, a.sf, a.ct, a.st
    tt, sec2 = st / ct, 1.0 / (ct * ct)
    return (
        cf * tt * roll_rate + sf * sec2 * pitch_rate,
        -sf * tt * roll_rate + cf * sec2 * pitch_rate,
        -sf * roll_rate,
        -cf * roll_rate,
        cf / ct * roll_rate + sf * st * sec2 * pitch_rate,
        -sf / ct * roll_rate + cf * st * sec2 * pitch_rate,
    )


@jittable
def t_dot_times(t_dot: Vec, y1: float, y2: float) -> tuple[float, float, float]:
    """T_dot y for y = [y0, y1, y2] (T_dot's first column is zero, so y0 does not enter)."""
    t01, t02, t11, t12, t21, t22 = t_dot
    return (t01 * y1 + t02 * y2, t11 * y1 + t12 * y2, t21 * y1 + t22 * y2)


def kinematics(eta: Sequence[float], nu: Sequence[float]) -> tuple[list[float], Rows3]:
    """eta_dot = J(eta) nu (paper eq. 1) as a list of floats, and R(Theta) as rows.

    Raises:
        SingularAttitudeError: within 1e-6 of |pitch| = pi/2 (Assumption 1).
    """
    theta = eta[4]
    if not abs(theta) < PITCH_LIMIT_RAD:
        check_pitch(theta)
    u, v, w, p, q, r = nu
    eta_dot, rot = body_kinematics(eta[3], theta, eta[5], u, v, w, p, q, r)
    return list(eta_dot), rot


@jittable
def body_kinematics(
    phi: float, theta: float, psi: float, u: float, v: float, w: float, p: float, q: float, r: float
) -> tuple[tuple[float, ...], Rows3]:
    """(eta_dot = J(eta) nu, R(Theta) as rows) on floats, without the pitch check (``kinematics`` has it)."""
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    rot = _rotation_rows(cf, sf, ct, st, math.cos(psi), math.sin(psi))
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rot
    e3, e4, e5 = _euler_rates(sf, cf, st, ct, p, q, r)
    return (r00 * u + r01 * v + r02 * w, r10 * u + r11 * v + r12 * w, r20 * u + r21 * v + r22 * w, e3, e4, e5), rot


# ---------------------------------------------------------------------------
# numpy forms (the reference)


def rotation_matrix(roll_rad: float, pitch_rad: float, yaw_rad: float) -> FloatArray:
    """Rotation R(Theta) = Rz(psi) Ry(theta) Rx(phi), body -> NED (Fossen Rzyx).

    Args:
        roll_rad, pitch_rad, yaw_rad: ZYX Euler angles phi, theta, psi, rad.

    Returns:
        (3, 3) orthonormal matrix; ``R @ v_body`` is ``v`` in NED.
    """
    return np.array(rotation_rows(roll_rad, pitch_rad, yaw_rad))


def attitude_transform(roll_rad: float, pitch_rad: float) -> FloatArray:
    """Euler-rate transform T(Theta) with Theta_dot = T @ [p, q, r] (Fossen Tzyx).

    Raises:
        SingularAttitudeError: if |pitch| >= pi/2 - 1e-6.
    """
    return np.array(attitude(roll_rad, pitch_rad, 0.0).t_mat)


def attitude_transform_inverse(roll_rad: float, pitch_rad: float) -> FloatArray:
    """Closed-form inverse of T(Theta): [p, q, r] = T^-1 @ Theta_dot.

    Raises:
        SingularAttitudeError: if |pitch| >= pi/2 - 1e-6 (T^-1 exists there,
            but T does not, so the pair is refused consistently).
    """
    a = attitude(roll_rad, pitch_rad, 0.0)
    return np.array([t_inv_times(a, col) for col in np.eye(3).tolist()]).T


def _blkdiag(a: ArrayLike, b: ArrayLike) -> FloatArray:
    out = np.zeros((6, 6))
    out[:3, :3] = a
    out[3:, 3:] = b
    return out


def _attitude_of(eta: ArrayLike) -> Attitude:
    e = np.asarray(eta, dtype=np.float64).reshape(6)
    return attitude(float(e[3]), float(e[4]), float(e[5]))


def jacobian(eta: ArrayLike) -> FloatArray:
    """J(eta) = blkdiag(R(Theta), T(Theta)), so eta_dot = J @ nu (paper eq. 1).

    Raises:
        SingularAttitudeError: if |pitch| >= pi/2 - 1e-6.
    """
    a = _attitude_of(eta)
    return _blkdiag(a.rot, a.t_mat)


def jacobian_inverse(eta: ArrayLike) -> FloatArray:
    """J(eta)^-1 = blkdiag(R^T, T^-1) in closed form (no numerical inversion).

    Raises:
        SingularAttitudeError: if |pitch| >= pi/2 - 1e-6.
    """
    e = np.asarray(eta, dtype=np.float64).reshape(6)
    a = _attitude_of(e)
    return _blkdiag(np.array(a.rot).T, attitude_transform_inverse(float(e[3]), float(e[4])))


def jacobian_derivative(eta: ArrayLike, nu: ArrayLike) -> FloatArray:
    """Time derivative J_dot(eta, nu) along the motion eta_dot = J(eta) nu.

    R_dot = R S(omega) with omega = [p, q, r]; T_dot from the Euler rates
    Theta_dot = T omega. Used in C_eta (paper eq. 2).

    Raises:
        SingularAttitudeError: if |pitch| >= pi/2 - 1e-6.
    """
    a = _attitude_of(eta)
    omega = np.asarray(nu, dtype=np.float64).reshape(6)[3:]
    euler_rates = np.array(a.t_mat) @ omega
    r_dot = np.array(a.rot) @ skew(omega)
    t01, t02, t11, t12, t21, t22 = t_dot_entries(a, float(euler_rates[0]), float(euler_rates[1]))
    return _blkdiag(r_dot, [[0.0, t01, t02], [0.0, t11, t12], [0.0, t21, t22]])
