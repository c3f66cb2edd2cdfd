"""Depth and depth rate from the depth sensor fused with the vehicle's own vertical-speed estimate.

Why: ArduSub reads its depth sensor at 10 Hz, ~2 cm noise per reading in
the shipped SITL; differentiating that alone gave a depth-rate estimate with
0.39 m/s standard deviation, so the PD/RPD derivative term (eqs. 9, 27) alone
swung the heave force by 20 N. The vehicle's EKF fuses its IMU with the same
sensor and reports its vertical speed (MAVLink LOCAL_POSITION_NED ``vz``, or
GLOBAL_POSITION_INT ``vz``) at 50 Hz with millimetres per second of noise.

``fused`` is a complementary filter in the vehicle's own time: the depth
rate is the vehicle's report as it is (no filtering, so no added lag for
the derivative terms), the depth is that rate integrated (trapezoid between
reports) and pulled towards each depth reading with the time constant
``depth_time_constant_s``::

    z_hat(t) = z_hat(t0) + int v dt,     v = the vehicle's newest rate
    on a reading z_m taken at t_m:  z_hat += (z_m + v (t - t_m) - z_hat) * min(1, dt_m / tau)

(dt_m the time since the previous reading; a reading older than the state
is brought forward along the rate). It is the steady-state Kalman filter of
z' = v_meas + w for readings much noisier than the rate: a long tau averages
the 10 Hz, ~2 cm readings (sd / sqrt(2 tau f)) while the rate keeps fast
motion. A single-model Kalman filter (z, z_dot) cannot do both: a small
process noise that smooths the depth also low-passes the rate, and the
lagging rate made the closed loop oscillate at 1-3 Hz on the firmware.

``DepthFusion`` is what the control loop holds. It runs the depth-only
estimator of ``control.estimator`` (its behaviour unchanged when the vehicle
reports no rate: the zenoh simulator) and, while fresh vehicle rates come
(``Telemetry.vehicle_depth_rate_m_s``), the fused filter, whose estimate it
then reports. ``mode = "depth_only"`` ignores vehicle rates.

Units: m (depth, positive down), m/s, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

from groundstation.control.estimator import DepthRateEstimator, DiffState, DifferentiatorParams
from groundstation.core.types import Telemetry

FusionMode = Literal["auto", "depth_only"]


@dataclass(frozen=True, slots=True)
class FusionParams:
    """Parameters of the fused estimate.

    Attributes:
        mode: "auto" (fuse the vehicle's rate when it reports one) or "depth_only".
        depth_time_constant_s: tau, how slowly the depth follows the readings, s.
        rate_timeout_s: a vehicle rate older (vehicle time) than this relative to
            the newest depth reading is not used; the depth-only estimate takes over.
    """

    mode: FusionMode = "auto"
    depth_time_constant_s: float = 3.0
    rate_timeout_s: float = 0.5

    def __post_init__(self) -> None:
        if self.mode not in ("auto", "depth_only"):
            raise ValueError(f"fusion mode must be auto|depth_only, got {self.mode!r}")
        for name in ("depth_time_constant_s", "rate_timeout_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"fusion {name} must be finite and > 0, got {value}")


class FusedState(NamedTuple):
    """Estimate at vehicle time ``t_s``: depth, the rate in use, and the last depth reading's time."""

    depth_m: float
    depth_rate_m_s: float
    t_s: float
    reading_t_s: float


def initial_fused(depth_m: float, rate_m_s: float, t_s: float) -> FusedState:
    """State from a depth estimate and a first rate at ``t_s``."""
    return FusedState(depth_m, rate_m_s, t_s, t_s)


def fuse_rate(s: FusedState, rate_m_s: float, stamp_s: float) -> FusedState:
    """A new rate report at ``stamp_s``: integrate to it (trapezoid), then use it (older ones: kept as is)."""
    h = stamp_s - s.t_s
    if h <= 0.0:
        return s._replace(depth_rate_m_s=rate_m_s)
    return FusedState(s.depth_m + 0.5 * h * (s.depth_rate_m_s + rate_m_s), rate_m_s, stamp_s, s.reading_t_s)


def fuse_depth(p: FusionParams, s: FusedState, depth_m: float, stamp_s: float) -> FusedState:
    """A depth reading taken at ``stamp_s``: pull the estimate towards it (time constant tau)."""
    if stamp_s > s.t_s:
        s = s._replace(depth_m=s.depth_m + (stamp_s - s.t_s) * s.depth_rate_m_s, t_s=stamp_s)
    aligned = depth_m + (s.t_s - stamp_s) * s.depth_rate_m_s
    weight = min(1.0, max(0.0, stamp_s - s.reading_t_s) / p.depth_time_constant_s)
    return s._replace(depth_m=s.depth_m + weight * (aligned - s.depth_m), reading_t_s=max(s.reading_t_s, stamp_s))


class DepthFusion:
    """The loop's depth / depth-rate estimate from each telemetry sample (``observe``).

    Keeps the ``DepthRateEstimator`` interface the loop and status read
    (``depth_m``, ``depth_rate_m_s``, ``reset``, ``params``).

    Args:
        params: the depth-only estimator's parameters (``differentiator``).
        fusion: the fused filter's parameters.
    """

    def __init__(self, params: DifferentiatorParams | None = None, fusion: FusionParams | None = None) -> None:
        self.depth_only = DepthRateEstimator(params)
        self.params = self.depth_only.params
        self.fusion = fusion if fusion is not None else FusionParams()
        self.fused: FusedState | None = None
        self._depth_stamp = math.nan
        self._rate_stamp = math.nan
        self.using_vehicle_rate = False

    @property
    def state(self) -> DiffState | None:
        """The depth-only estimator's state (for diagnostics)."""
        return self.depth_only.state

    def reset(self, depth_m: float, rate_m_s: float = 0.0) -> None:
        """Re-initialise at ``depth_m`` with ``rate_m_s`` (the fused filter restarts on the next rate)."""
        self.depth_only.reset(depth_m, rate_m_s)
        self.fused, self.using_vehicle_rate = None, False

    def observe(self, t: Telemetry) -> None:
        """Take the new readings of one sample, each once, in its own stamps."""
        new_depth = t.depth_stamp_s != self._depth_stamp
        if new_depth:
            if math.isnan(self._depth_stamp) or t.depth_stamp_s < self._depth_stamp:
                self.reset(t.depth_m)  # first sample, or a restarted vehicle clock
                self._rate_stamp = math.nan
            else:
                self.depth_only.update(t.depth_m, t.depth_stamp_s - self._depth_stamp)
            self._depth_stamp = t.depth_stamp_s
        rate, rate_stamp = t.vehicle_depth_rate_m_s, t.vehicle_depth_rate_stamp_s
        fresh = (self.fusion.mode == "auto" and math.isfinite(rate) and math.isfinite(rate_stamp)
                 and abs(self._depth_stamp - rate_stamp) < self.fusion.rate_timeout_s)
        if not fresh:
            self.fused, self.using_vehicle_rate = None, False
            return
        if self.fused is None:
            self.fused = initial_fused(self.depth_only.depth_m, rate, rate_stamp)
        elif new_depth:
            self.fused = fuse_depth(self.fusion, self.fused, t.depth_m, t.depth_stamp_s)
        if rate_stamp != self._rate_stamp:
            self.fused = fuse_rate(self.fused, rate, rate_stamp)
            self._rate_stamp = rate_stamp
        self.using_vehicle_rate = True

    @property
    def depth_m(self) -> float:
        """Current depth estimate, m (NaN before the first sample)."""
        return self.fused.depth_m if self.fused is not None else self.depth_only.depth_m

    @property
    def depth_rate_m_s(self) -> float:
        """Current depth-rate estimate, m/s (NaN before the first sample)."""
        return self.fused.depth_rate_m_s if self.fused is not None else self.depth_only.depth_rate_m_s
