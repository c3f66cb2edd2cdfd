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
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from groundstation.core import frames

GRAVITY_M_S2 = 9.80665
"""Standard gravity, m/s^2 (the accelerometer's 1 g)."""

Vec3 = tuple[float, float, float]


def earth_acceleration(roll_rad: float, pitch_rad: float, yaw_rad: float, f_body: Sequence[float]) -> Vec3:
    """a = R f + g e_z: the NED acceleration (gravity removed) a specific force ``f_body`` (FRD) stands for, m/s^2."""
    att = frames.attitude(roll_rad, pitch_rad, yaw_rad)
    n, e, d = frames.rotate(att, [float(x) for x in f_body])
    return n, e, d + GRAVITY_M_S2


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
