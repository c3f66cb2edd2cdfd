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
            return f"the depth estimate (settling, {self.fused_s:.1f} of {p.min_fused_s:g} s)"
        if abs(self.mean_m) > p.tolerance_m:
            return (
                f"the depth estimate ({100.0 * self.mean_m:+.1f} cm off the depth sensor, "
                f"at most {100.0 * p.tolerance_m:g} cm)"
            )
        return None


@dataclass(frozen=True, slots=True)
class AgreementParams:
    """When the vehicle's own vertical speed agrees with the depth sensor (``SpeedAgreement``).

    Attributes:
        time_constant_s: weighting time of the drift fit, s.
        min_span_s: the fit needs readings over at least this long, s.
        tolerance_m_s: largest |drift| of an agreeing speed, m/s.
    """

    time_constant_s: float = 3.0
    min_span_s: float = 4.0
    tolerance_m_s: float = 0.005


class SpeedAgreement:
    """Does the vehicle's vertical speed agree with the depth readings? (latched once it does)

    The speed is integrated in its own stamps (trapezoid) and, at each new depth
    reading, the reading minus that integral is fitted by a straight line
    (least squares, weights decaying over ``time_constant_s`` of vehicle time):
    minus its slope is how fast the two drift apart, the speed's bias (``drift_m_s``,
    + when the speed says the vehicle descends faster than the depth does). With ~2 cm of
    noise per 10 Hz reading the slope's own noise is ~3 mm/s. Once it is within
    ``tolerance_m_s`` over ``min_span_s`` the speed is trusted (``agreed``) until
    ``reset`` (the speed went missing: an EKF restart, a vehicle reboot).
    On ArduSub 4.7 SITL the EKF's speed drifted 1-3 cm/s from the depth sensor
    for the first ~3 s after it reported it valid, then within 3 mm/s.
    """

    __slots__ = ("params", "agreed", "drift_m_s", "_integral", "_rate", "_t0", "_t_last", "_sums")

    def __init__(self, params: AgreementParams | None = None) -> None:
        self.params = params or AgreementParams()
        self.reset()

    def reset(self) -> None:
        """Forget everything (the speed is not trusted until it agrees again)."""
        self.agreed = False
        self.drift_m_s = math.nan
        self._integral = 0.0
        self._rate: tuple[float, float] | None = None  # (speed, stamp) integrated up to
        self._t0 = self._t_last = math.nan
        self._sums = (0.0, 0.0, 0.0, 0.0, 0.0)  # weighted sum of 1, t, t^2, y, t y

    @property
    def seen(self) -> bool:
        """A speed has come since the last ``reset``."""
        return self._rate is not None

    def note_speed(self, rate_m_s: float, stamp_s: float) -> None:
        """A vehicle speed report (m/s, down) at ``stamp_s``; older or repeated stamps are skipped."""
        if self.agreed:
            return
        last = self._rate
        if last is not None and stamp_s <= last[1]:
            return
        if last is not None:
            self._integral += 0.5 * (stamp_s - last[1]) * (rate_m_s + last[0])
        self._rate = (rate_m_s, stamp_s)

    def note_reading(self, depth_m: float, stamp_s: float) -> None:
        """A new depth reading taken at ``stamp_s`` (after the speeds up to then)."""
        if self.agreed or self._rate is None or stamp_s == self._t_last:
            return
        y = depth_m - (self._integral + (stamp_s - self._rate[1]) * self._rate[0])
        if math.isnan(self._t0):
            self._t0 = stamp_s
        t = stamp_s - self._t0
        decay = math.exp(-max(0.0, stamp_s - self._t_last) / self.params.time_constant_s) if self._sums[0] else 1.0
        s0, s1, s2, sy, sty = (x * decay for x in self._sums)
        self._sums = (s0 + 1.0, s1 + t, s2 + t * t, sy + y, sty + t * y)
        self._t_last = stamp_s
        s0, s1, s2, sy, sty = self._sums
        den = s0 * s2 - s1 * s1
        if den > 0.0:
            self.drift_m_s = -(s0 * sty - s1 * sy) / den  # the slope of reading - integral is minus the bias
        p = self.params
        if t >= p.min_span_s and abs(self.drift_m_s) <= p.tolerance_m_s:
            self.agreed = True

    def problem(self) -> str | None:
        """What the speed waits for (one line), or None once it agrees."""
        if self.agreed:
            return None
        span = 0.0 if math.isnan(self._t0) else self._t_last - self._t0
        if span < self.params.min_span_s or math.isnan(self.drift_m_s):
            return f"the vehicle's vertical speed (checked {span:.1f} of {self.params.min_span_s:g} s)"
        return (
            f"the vehicle's vertical speed ({100.0 * self.drift_m_s:+.1f} cm/s off the depth sensor, "
            f"at most {100.0 * self.params.tolerance_m_s:g}: its EKF is converging)"
        )
