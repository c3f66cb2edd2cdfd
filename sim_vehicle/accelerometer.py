"""The simulated accelerometer: specific force at the sensor in body axes (FRD), with its errors.

Each sample is the mean specific force over the sample's interval T = 1 / rate_hz at
the mounting point r (body axes, from the body origin), the kinematics of a point of
a rigid body (docs/design.md §15):

    a_o   = (R_k v_k - R_{k-1} v_{k-1}) / T       earth-frame acceleration of the origin
    alpha = (omega_k - omega_{k-1}) / T            angular acceleration (body)
    f     = R_k^T (a_o - g e_z) + alpha x r + omega x (omega x r)
          + b + b_walk + n_white + n_vib

with v the body linear velocity, omega the body rates, g e_z gravity (NED). The
velocity difference makes the integral of the samples exactly the true velocity
change of a sensor at the origin. Errors: constant bias b, random-walk bias
(b_walk += sigma_walk sqrt(T) N(0, 1) per sample), white noise of density N
(N sqrt(rate_hz) RMS per sample: the mean over T of white noise of that density),
and thruster vibration, white, ``vibration_m_s2`` RMS at full thrust scaled by the
thrusters' mean |thrust| / capacity. One model: the zenoh face publishes its samples
(integrated, ``core.imu``), the MAVLink face sends them as HIGHRES_IMU. A seeded
``numpy`` Generator of its own draws every error.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from groundstation.core import frames
from groundstation.core.imu import GRAVITY_M_S2, Vec3
from sim_vehicle.scenario import AccelerometerConfig


def _cross(a: Sequence[float], b: Sequence[float]) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def specific_force(
    eta: Sequence[float],
    nu: Sequence[float],
    previous: tuple[Vec3, Vec3] | None,
    interval_s: float,
    offset_m: Sequence[float] = (0.0, 0.0, 0.0),
) -> tuple[Vec3, tuple[Vec3, Vec3]]:
    """The true mean specific force (body FRD, m/s^2) over the last ``interval_s`` and the kinematic
    state to keep for the next sample ((NED velocity, body rates) now).

    ``previous`` None (the first sample): the vehicle taken as unaccelerated over the interval.
    """
    att = frames.attitude(float(eta[3]), float(eta[4]), float(eta[5]))
    v = frames.rotate(att, [float(x) for x in nu[:3]])
    w: Vec3 = (float(nu[3]), float(nu[4]), float(nu[5]))
    if previous is None or not interval_s > 0.0:
        a: Vec3 = (0.0, 0.0, 0.0)
        alpha: Vec3 = (0.0, 0.0, 0.0)
    else:
        (v0, w0) = previous
        a = ((v[0] - v0[0]) / interval_s, (v[1] - v0[1]) / interval_s, (v[2] - v0[2]) / interval_s)
        alpha = ((w[0] - w0[0]) / interval_s, (w[1] - w0[1]) / interval_s, (w[2] - w0[2]) / interval_s)
    f = frames.to_body(att.rot, (a[0], a[1], a[2] - GRAVITY_M_S2))
    if offset_m[0] or offset_m[1] or offset_m[2]:
        t1 = _cross(alpha, offset_m)
        t2 = _cross(w, _cross(w, offset_m))
        f = (f[0] + t1[0] + t2[0], f[1] + t1[1] + t2[1], f[2] + t1[2] + t2[2])
    return f, (v, w)


class Accelerometer:
    """The accelerometer's errors on the true specific force, sample by sample (module docstring).

    Args:
        cfg: its settings.
        rng: the generator of its errors (seeded by the caller).
    """

    def __init__(self, cfg: AccelerometerConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.interval_s = 1.0 / cfg.rate_hz
        self._rng = rng
        self._previous: tuple[Vec3, Vec3] | None = None
        self.walk: Vec3 = (0.0, 0.0, 0.0)
        """The random-walk part of the bias now, m/s^2."""

    def measure(self, eta: Sequence[float], nu: Sequence[float], thrust_fraction: float) -> Vec3:
        """One sample (body FRD, m/s^2) of the plant state now; ``thrust_fraction`` in [0, 1] scales vibration."""
        cfg = self.cfg
        f, self._previous = specific_force(eta, nu, self._previous, self.interval_s, cfg.offset_m)
        n = self._rng.standard_normal(9).tolist()
        step = cfg.bias_walk_m_s2_rt_s * math.sqrt(self.interval_s)
        w = self.walk = (self.walk[0] + step * n[0], self.walk[1] + step * n[1], self.walk[2] + step * n[2])
        white = cfg.noise_density_m_s2_rt_hz * math.sqrt(cfg.rate_hz)
        vib = cfg.vibration_m_s2 * min(max(thrust_fraction, 0.0), 1.0)
        b = cfg.bias_m_s2
        return (
            f[0] + b[0] + w[0] + white * n[3] + vib * n[6],
            f[1] + b[1] + w[1] + white * n[4] + vib * n[7],
            f[2] + b[2] + w[2] + white * n[5] + vib * n[8],
        )
