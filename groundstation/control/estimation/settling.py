"""Whether the fused depth estimate can be trusted yet: its agreement with the depth sensor (pure).

Why: the fused estimates (``depth_fusion``: the complementary filter, the
model and IMU filters) lean on the vehicle's own vertical speed or its IMU
and pull towards the depth readings only slowly (``depth_time_constant_s``,
3 s), so an input that is off makes the estimate off for that long and more.
Measured on ArduSub 4.7 SITL: its EKF reports its vertical velocity valid
about 6 s after boot, but that speed is still 1-6 cm/s off for another ~8 s;
integrated by the complementary filter, the estimate was 2-6 cm from the
depth readings (and the true depth) for over 10 s, and a dive armed then
overshot and crept back. On the same firmware 30 s after boot the same dive
kept the estimate within 5 mm of the readings.

``SettlingMonitor`` follows the residual of each new depth reading against
the estimate at the reading's time (the estimate brought back along its
rate) as an exponential mean over ``time_constant_s`` (vehicle time). The
estimate is settled when it has been fused for ``min_fused_s`` and that mean
is within ``tolerance_m``: with ~2 cm of noise per 10 Hz reading, the mean's
own noise is ~2.6 mm. A depth-only estimate (no vehicle speed, no IMU)
follows the readings by construction and is settled at once.

Units: m, s (vehicle time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class SettlingParams:
    """When a fused depth estimate counts as settled.

    Attributes:
        time_constant_s: averaging time of the residual mean, s.
        tolerance_m: largest |mean residual| of a settled estimate, m.
        min_fused_s: shortest time the estimate must have been fused, s.
    """

    time_constant_s: float = 3.0
    tolerance_m: float = 0.006
    min_fused_s: float = 3.0


class SettlingMonitor:
    """The mean residual of the depth readings against a fused estimate (module docstring)."""

    __slots__ = ("params", "mean_m", "since_s", "last_stamp_s")

    def __init__(self, params: SettlingParams | None = None) -> None:
        self.params = params or SettlingParams()
        self.mean_m = math.nan
        self.since_s = math.nan
        self.last_stamp_s = math.nan

    def note(
        self, reading_m: float, stamp_s: float, estimate_m: float, rate_m_s: float, estimate_t_s: float, fused: bool
    ) -> None:
        """A sample's depth reading (taken at ``stamp_s``) and the estimate after it (at
        ``estimate_t_s``, moving at ``rate_m_s``); ``fused``: the estimate leans on more than the
        readings. A reading already noted is skipped."""
        if not fused:
            self.mean_m = self.since_s = self.last_stamp_s = math.nan
            return
        if stamp_s == self.last_stamp_s:
            return
        residual = reading_m - (estimate_m - (estimate_t_s - stamp_s) * rate_m_s)
        if not math.isfinite(residual):
            return
        if math.isnan(self.since_s):
            self.since_s, self.mean_m = stamp_s, residual
        else:
            weight = min(1.0, max(0.0, stamp_s - self.last_stamp_s) / self.params.time_constant_s)
            self.mean_m += weight * (residual - self.mean_m)
        self.last_stamp_s = stamp_s

    @property
    def fused_s(self) -> float:
        """How long the estimate has been fused, s (0 when it is not)."""
        return 0.0 if math.isnan(self.since_s) else self.last_stamp_s - self.since_s

    def problem(self, fused: bool) -> str | None:
        """What the estimate waits for (one line), or None when it is settled (or not fused)."""
        if not fused:
            return None
        p = self.params
        if math.isnan(self.since_s) or self.fused_s < p.min_fused_s:
            return f"the depth estimate to settle (fused {self.fused_s:.1f} of {p.min_fused_s:g} s)"
        if abs(self.mean_m) > p.tolerance_m:
            return (
                f"the depth estimate to agree with the depth sensor ({100.0 * self.mean_m:+.1f} cm, "
                f"at most {100.0 * p.tolerance_m:g} cm: the vehicle's vertical speed or IMU is still converging)"
            )
        return None
