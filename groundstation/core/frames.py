"""Rigid-body kinematics: rotations, Euler-rate transform and the Jacobian (paper eq. 1).

Symbols (design.md §1): ``eta = [x, y, z, phi, theta, psi]`` is the earth-fixed
pose (NED position in m, ZYX Euler roll/pitch/yaw in rad, z = depth positive
down); ``nu = [u, v, w, p, q, r]`` is the body velocity (m/s, rad/s).
``eta_dot = J(eta) nu`` with ``J = blkdiag(R(Theta), T(Theta))`` (Fossen's
Rzyx and Tzyx). ``T`` is singular at ``|theta| = pi/2`` (the paper's
Assumption 1); every function that needs ``T`` or its inverse refuses to
evaluate within ``PITCH_LIMIT_RAD`` of that and raises SingularAttitudeError.

Pure functions on numpy float64 arrays; no state.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

PITCH_LIMIT_RAD = math.pi / 2.0 - 1e-6
"""Largest |pitch| at which T(Theta) is evaluated (Assumption 1 guard), rad."""

_TWO_PI = 2.0 * math.pi


class SingularAttitudeError(ValueError):
    """Raised when |pitch| >= pi/2 - 1e-6, where the Euler-angle Jacobian is singular."""


def _check_pitch(pitch_rad: float) -> None:
    if not abs(pitch_rad) < PITCH_LIMIT_RAD:  # also rejects NaN
        raise SingularAttitudeError(
            f"pitch {pitch_rad!r} rad is within 1e-6 of +-pi/2: J(eta) is singular (Assumption 1)"
        )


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


def skew(v3: ArrayLike) -> FloatArray:
    """Skew-symmetric cross-product matrix S(v) with S(v) @ a == cross(v, a).

    Args:
        v3: 3-vector.

    Returns:
        (3, 3) matrix.
    """
    x, y, z = (float(c) for c in np.asarray(v3, dtype=np.float64).reshape(3))
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rotation_matrix(roll_rad: float, pitch_rad: float, yaw_rad: float) -> FloatArray:
    """Rotation R(Theta) = Rz(psi) Ry(theta) Rx(phi), body -> NED (Fossen Rzyx).

    Args:
        roll_rad, pitch_rad, yaw_rad: ZYX Euler angles phi, theta, psi, rad.

    Returns:
        (3, 3) orthonormal matrix; ``R @ v_body`` is ``v`` in NED.
    """
    cphi, sphi = math.cos(roll_rad), math.sin(roll_rad)
    cth, sth = math.cos(pitch_rad), math.sin(pitch_rad)
    cpsi, spsi = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array(
        [
            [cpsi * cth, -spsi * cphi + cpsi * sth * sphi, spsi * sphi + cpsi * cphi * sth],
            [spsi * cth, cpsi * cphi + sphi * sth * spsi, -cpsi * sphi + sth * spsi * cphi],
            [-sth, cth * sphi, cth * cphi],
        ]
    )


def attitude_transform(roll_rad: float, pitch_rad: float) -> FloatArray:
    """Euler-rate transform T(Theta) with Theta_dot = T @ [p, q, r] (Fossen Tzyx).

    Raises:
        SingularAttitudeError: if |pitch| >= pi/2 - 1e-6.
    """
    _check_pitch(pitch_rad)
    cphi, sphi = math.cos(roll_rad), math.sin(roll_rad)
    cth, tth = math.cos(pitch_rad), math.tan(pitch_rad)
    return np.array(
        [
            [1.0, sphi * tth, cphi * tth],
            [0.0, cphi, -sphi],
            [0.0, sphi / cth, cphi / cth],
        ]
    )


def attitude_transform_inverse(roll_rad: float, pitch_rad: float) -> FloatArray:
    """Closed-form inverse of T(Theta): [p, q, r] = T^-1 @ Theta_dot.

    Raises:
        SingularAttitudeError: if |pitch| >= pi/2 - 1e-6 (T^-1 exists there,
            but T does not, so the pair is refused consistently).
    """
    _check_pitch(pitch_rad)
    cphi, sphi = math.cos(roll_rad), math.sin(roll_rad)
    cth, sth = math.cos(pitch_rad), math.sin(pitch_rad)
    return np.array(
        [
            [1.0, 0.0, -sth],
            [0.0, cphi, cth * sphi],
            [0.0, -sphi, cth * cphi],
        ]
    )


def _blkdiag(a: FloatArray, b: FloatArray) -> FloatArray:
    out = np.zeros((6, 6))
    out[:3, :3] = a
    out[3:, 3:] = b
    return out


def _angles(eta: ArrayLike) -> tuple[float, float, float]:
    e = np.asarray(eta, dtype=np.float64).reshape(6)
    return float(e[3]), float(e[4]), float(e[5])


def jacobian(eta: ArrayLike) -> FloatArray:
    """J(eta) = blkdiag(R(Theta), T(Theta)), so eta_dot = J @ nu (paper eq. 1).

    Raises:
        SingularAttitudeError: if |pitch| >= pi/2 - 1e-6.
    """
    phi, theta, psi = _angles(eta)
    return _blkdiag(rotation_matrix(phi, theta, psi), attitude_transform(phi, theta))


def jacobian_inverse(eta: ArrayLike) -> FloatArray:
    """J(eta)^-1 = blkdiag(R^T, T^-1) in closed form (no numerical inversion).

    Raises:
        SingularAttitudeError: if |pitch| >= pi/2 - 1e-6.
    """
    phi, theta, psi = _angles(eta)
    rot = rotation_matrix(phi, theta, psi)
    return _blkdiag(rot.T, attitude_transform_inverse(phi, theta))


def _attitude_transform_derivative(
    phi: float, theta: float, phi_dot: float, theta_dot: float
) -> FloatArray:
    """d/dt T(Theta) = dT/dphi phi_dot + dT/dtheta theta_dot."""
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth, tth = math.cos(theta), math.sin(theta), math.tan(theta)
    sec2 = 1.0 / (cth * cth)
    d_dphi = np.array(
        [[0.0, cphi * tth, -sphi * tth], [0.0, -sphi, -cphi], [0.0, cphi / cth, -sphi / cth]]
    )
    d_dtheta = np.array(
        [[0.0, sphi * sec2, cphi * sec2], [0.0, 0.0, 0.0], [0.0, sphi * sth * sec2, cphi * sth * sec2]]
    )
    return d_dphi * phi_dot + d_dtheta * theta_dot


def jacobian_derivative(eta: ArrayLike, nu: ArrayLike) -> FloatArray:
    """Time derivative J_dot(eta, nu) along the motion eta_dot = J(eta) nu.

    R_dot = R S(omega) with omega = [p, q, r]; T_dot from the Euler rates
    Theta_dot = T omega. Used in C_eta (paper eq. 2).

    Raises:
        SingularAttitudeError: if |pitch| >= pi/2 - 1e-6.
    """
    phi, theta, psi = _angles(eta)
    omega = np.asarray(nu, dtype=np.float64).reshape(6)[3:]
    t_mat = attitude_transform(phi, theta)
    euler_rates = t_mat @ omega
    r_dot = rotation_matrix(phi, theta, psi) @ skew(omega)
    t_dot = _attitude_transform_derivative(phi, theta, float(euler_rates[0]), float(euler_rates[1]))
    return _blkdiag(r_dot, t_dot)
