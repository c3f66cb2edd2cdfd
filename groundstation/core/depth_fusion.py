"""Depth and depth rate from the depth sensor fused with the vehicle's own vertical-speed estimate.

Why: ArduSub reads its depth sensor at 10 Hz, ~2 cm noise per reading in
the shipped SITL; differentiating that alone gave a depth-rate estimate with
0.39 m/s standard deviation, so the PD/RPD derivative term (eqs. 9, 27) alone
swung the heave force by 20 N. The vehicle's EKF fuses its IMU with the same
sensor and reports its vertical speed (MAVLink LOCAL_POSITION_NED ``vz``, or
GLOBAL_POSITION_INT ``vz``) at 50 Hz with millimetres per second of noise.

``fused`` (a plain 2-state Kalman filter, constant-velocity model): state
x = (z, z_dot), white-acceleration PSD ``q``::

    F = [[1, h], [0, 1]],   Q = q [[h^3/3, h^2/2], [h^2/2, h]]
    depth reading:  H = [1, 0], R = depth_noise_m^2
    vehicle rate:   H = [0, 1], R = rate_noise_m_s^2

Each measurement is fused at its own vehicle-clock stamp (the filter is
predicted to it); one older than the filter's time (the two streams
interleave) is brought forward along the current rate, its variance grown
by the rate's uncertainty over that span. Everything is pure: state in,
state out, explicit times, no clock.

``DepthFusion`` is what the control loop holds. It runs the depth-only
estimator of ``differentiator`` (its behaviour unchanged when the vehicle
reports no rate: the zenoh simulator) and, while fresh vehicle rates come
(``Telemetry.vehicle_depth_rate_m_s``), the fused filter, whose estimate it
then reports. ``mode = "depth_only"`` ignores vehicle rates.

Units: m (depth, positive down), m/s, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

from groundstation.core.differentiator import DepthRateEstimator, DiffState, DifferentiatorParams
from groundstation.core.types import Telemetry

FusionMode = Literal["auto", "depth_only"]


@dataclass(frozen=True, slots=True)
class FusionParams:
    """Parameters of the fused filter.

    Attributes:
        mode: "auto" (fuse the vehicle's rate when it reports one) or "depth_only".
        accel_psd_m2_s3: white-acceleration PSD q of the constant-velocity model, m^2/s^3.
        depth_noise_m: standard deviation of one depth reading, m.
        rate_noise_m_s: standard deviation of one vehicle rate report, m/s.
        rate_timeout_s: a vehicle rate older (vehicle time) than this relative to
            the newest depth reading is not used; the depth-only estimate takes over.
    """

    mode: FusionMode = "auto"
    accel_psd_m2_s3: float = 0.5
    depth_noise_m: float = 0.02
    rate_noise_m_s: float = 0.01
    rate_timeout_s: float = 0.5

    def __post_init__(self) -> None:
        if self.mode not in ("auto", "depth_only"):
            raise ValueError(f"fusion mode must be auto|depth_only, got {self.mode!r}")
        for name in ("accel_psd_m2_s3", "depth_noise_m", "rate_noise_m_s", "rate_timeout_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"fusion {name} must be finite and > 0, got {value}")


class FusedState(NamedTuple):
    """Filter state at vehicle time ``t_s``: (z, z_dot) and the covariance (p00, p01, p11)."""

    depth_m: float
    depth_rate_m_s: float
    p00: float
    p01: float
    p11: float
    t_s: float


def initial_fused(p: FusionParams, depth_m: float, rate_m_s: float, t_s: float) -> FusedState:
    """State from a first depth reading and rate at ``t_s``."""
    return FusedState(depth_m, rate_m_s, p.depth_noise_m**2, 0.0, p.rate_noise_m_s**2, t_s)


def predict_fused(p: FusionParams, s: FusedState, t_s: float) -> FusedState:
    """Advance the state to vehicle time ``t_s`` (no-op if ``t_s`` is not later)."""
    h = t_s - s.t_s
    if h <= 0.0:
        return s
    q = p.accel_psd_m2_s3
    p00 = s.p00 + 2.0 * h * s.p01 + h * h * s.p11 + q * h**3 / 3.0
    p01 = s.p01 + h * s.p11 + q * h * h / 2.0
    p11 = s.p11 + q * h
    return FusedState(s.depth_m + h * s.depth_rate_m_s, s.depth_rate_m_s, p00, p01, p11, t_s)


def fuse_depth(p: FusionParams, s: FusedState, depth_m: float, stamp_s: float) -> FusedState:
    """Fuse one depth reading taken at vehicle time ``stamp_s``."""
    s = predict_fused(p, s, stamp_s)
    lag = s.t_s - stamp_s  # > 0: the reading is older than the state
    z = depth_m + lag * s.depth_rate_m_s
    r = p.depth_noise_m**2 + lag * lag * s.p11
    innov = s.p00 + r
    k0, k1 = s.p00 / innov, s.p01 / innov
    resid = z - s.depth_m
    return FusedState(s.depth_m + k0 * resid, s.depth_rate_m_s + k1 * resid,
                      s.p00 - k0 * s.p00, s.p01 - k0 * s.p01, s.p11 - k1 * s.p01, s.t_s)


def fuse_rate(p: FusionParams, s: FusedState, rate_m_s: float, stamp_s: float) -> FusedState:
    """Fuse one vehicle depth-rate report made at vehicle time ``stamp_s``."""
    s = predict_fused(p, s, stamp_s)
    lag = s.t_s - stamp_s
    r = p.rate_noise_m_s**2 + lag * p.accel_psd_m2_s3
    innov = s.p11 + r
    k0, k1 = s.p01 / innov, s.p11 / innov
    resid = rate_m_s - s.depth_rate_m_s
    return FusedState(s.depth_m + k0 * resid, s.depth_rate_m_s + k1 * resid,
                      s.p00 - k0 * s.p01, s.p01 - k0 * s.p11, s.p11 - k1 * s.p11, s.t_s)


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
            self.fused = initial_fused(self.fusion, self.depth_only.depth_m, rate, rate_stamp)
        elif new_depth:
            self.fused = fuse_depth(self.fusion, self.fused, t.depth_m, t.depth_stamp_s)
        if rate_stamp != self._rate_stamp:
            self.fused = fuse_rate(self.fusion, self.fused, rate, rate_stamp)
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
