"""The accelerometer's specific force as the earth-frame acceleration it measures, and its running integral.

An accelerometer measures the specific force f = R^T (a - g) in body axes (FRD), a
the earth-frame (NED) acceleration of its mounting point and g = (0, 0, g) gravity.
The earth-frame acceleration it stands for is therefore

    a = R(roll, pitch, yaw) f + (0, 0, g)                                (docs/design.md §15)

The vehicle side (the simulator's sensor, the MAVLink link reading HIGHRES_IMU) keeps
a running integral of a over the IMU's own samples (trapezoid in the IMU's time;
an interval longer than the gap limit is not integrated), so whoever reads the
integral at any rate gets what the IMU measured between two readings: the mean
acceleration over an interval is the integral's change over that interval's length.
One implementation, used by both (``integrate``).

The attitude a vehicle reports is its own estimate, and its tilt can be wrong by
degrees for long stretches (ArduSub's EKF with no position fix, measured on its
SITL: pitch wandering up to 2 deg while the vehicle stayed level); rotated by it,
gravity leaks into the vertical acceleration as g (1 - cos 2 deg) = 6 mm/s^2 (6-8
mm/s^2 measured over a hold) and into the horizontal as g sin 2 deg = 0.34 m/s^2.
``DownCorrection`` pulls the reported attitude's down direction towards the
accelerometer's own over a time constant of seconds: over seconds the mean
specific force of a vehicle that is not accelerating for that long points up,
f = -g R^T e_z, so the slow part of the tilt comes from gravity and the fast
part from the reported attitude (a complementary filter).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from groundstation.core import frames

GRAVITY_M_S2 = 9.80665
"""Standard gravity, m/s^2 (the accelerometer's 1 g)."""

Vec3 = tuple[float, float, float]

DOWN_CORRECTION_S = 2.0
"""The default time constant of ``DownCorrection``, s (a link's ``[link] down_correction_s``): on ArduSub's
SITL, whose EKF tilt wanders by up to 2 deg over a hold, 5 s left 2 mm of that wander in the depth
estimate and 2 s none; the cost, a horizontal acceleration a leaking as about a^2 / 2g of vertical one,
is second order."""


def earth_acceleration(roll_rad: float, pitch_rad: float, yaw_rad: float, f_body: Sequence[float]) -> Vec3:
    """a = R f + g e_z: the NED acceleration (gravity removed) a specific force ``f_body`` (FRD) stands for, m/s^2."""
    att = frames.attitude(roll_rad, pitch_rad, yaw_rad)
    n, e, d = frames.rotate(att, [float(x) for x in f_body])
    return n, e, d + GRAVITY_M_S2


def _unit(v: Vec3) -> Vec3:
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return (v[0] / n, v[1] / n, v[2] / n)


class DownCorrection:
    """The reported attitude's down direction (body FRD) corrected towards gravity's as the accelerometer sees it.

    Per IMU sample, with d_att = R(roll, pitch)^T e_z (``frames.down_row``) and the
    accelerometer's down u = -f / |f|:

        c <- c + h / (T + h) (u - d_att - c),   |c| <= max_correction
        d  = (d_att + c) / |d_att + c|

    c low-passes the difference between the two directions with time constant
    T, so d follows the reported attitude within a time constant and gravity's
    direction beyond it; the earth-down acceleration is then d . f + g. A
    sample whose |f| is outside [0.5 g, 1.5 g] (a knock, a saturated sensor) does
    not move c, and neither does one after a gap longer than ``gap_s``. The
    correction is kept in body axes: a yaw turn carries it along, which is right
    for a tilt error that stays with the body over the time constant.

    Args:
        time_constant_s: T, s; 0 turns the correction off (d = d_att).
        gap_s: samples further apart than this do not update c.
        max_correction: the largest |c| (a unit-vector difference: 0.1 is 5.7 deg).
    """

    __slots__ = ("time_constant_s", "gap_s", "max_correction", "correction", "_stamp_s")

    def __init__(self, time_constant_s: float, gap_s: float, max_correction: float = 0.1) -> None:
        if not (math.isfinite(time_constant_s) and time_constant_s >= 0.0):
            raise ValueError(f"time_constant_s must be >= 0 s, got {time_constant_s}")
        self.time_constant_s = float(time_constant_s)
        self.gap_s = float(gap_s)
        self.max_correction = float(max_correction)
        self.correction: Vec3 = (0.0, 0.0, 0.0)
        """c: the slow difference between gravity's down and the attitude's, body FRD (unit-vector terms)."""
        self._stamp_s = math.nan

    def down(self, stamp_s: float, attitude_down: Vec3, f_body: Vec3) -> Vec3:
        """Take one sample (its stamp, d_att, the specific force f); return the corrected down d (unit, body FRD)."""
        if self.time_constant_s <= 0.0:
            return attitude_down
        h = stamp_s - self._stamp_s
        norm = math.sqrt(f_body[0] * f_body[0] + f_body[1] * f_body[1] + f_body[2] * f_body[2])
        if 0.0 < h <= self.gap_s and 0.5 * GRAVITY_M_S2 <= norm <= 1.5 * GRAVITY_M_S2:
            k = h / (self.time_constant_s + h)
            cx, cy, cz = self.correction
            cx += k * (-f_body[0] / norm - attitude_down[0] - cx)
            cy += k * (-f_body[1] / norm - attitude_down[1] - cy)
            cz += k * (-f_body[2] / norm - attitude_down[2] - cz)
            size = math.sqrt(cx * cx + cy * cy + cz * cz)
            scale = min(1.0, self.max_correction / size) if size > 0.0 else 1.0
            self.correction = (cx * scale, cy * scale, cz * scale)
        if math.isnan(self._stamp_s) or stamp_s > self._stamp_s:
            self._stamp_s = float(stamp_s)
        c = self.correction
        return _unit((attitude_down[0] + c[0], attitude_down[1] + c[1], attitude_down[2] + c[2]))


class ImuIntegral:
    """The running integral of the earth-frame acceleration (NED, m/s) and the stamp of its newest sample.

    Args:
        gap_s: two samples further apart than this are not integrated across.
    """

    __slots__ = ("gap_s", "velocity", "stamp_s", "_last")

    def __init__(self, gap_s: float) -> None:
        self.gap_s = float(gap_s)
        self.velocity: Vec3 = (math.nan, math.nan, math.nan)
        """Integrated NED acceleration since the first sample (an arbitrary origin), m/s."""
        self.stamp_s = math.nan
        self._last: Vec3 = (0.0, 0.0, 0.0)

    def add(self, stamp_s: float, accel_ned: Vec3) -> bool:
        """Take one sample's earth-frame acceleration at ``stamp_s``; False (ignored) if not after the last."""
        if math.isnan(self.stamp_s):
            self.velocity = (0.0, 0.0, 0.0)
        elif not stamp_s > self.stamp_s:
            return False
        elif stamp_s - self.stamp_s <= self.gap_s:
            h = 0.5 * (stamp_s - self.stamp_s)
            v, a0 = self.velocity, self._last
            self.velocity = (
                v[0] + h * (a0[0] + accel_ned[0]),
                v[1] + h * (a0[1] + accel_ned[1]),
                v[2] + h * (a0[2] + accel_ned[2]),
            )
        self.stamp_s, self._last = float(stamp_s), accel_ned
        return True
