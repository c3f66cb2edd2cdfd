"""Depth fusion: the vehicle's own rate removes the derivative noise of 10 Hz noisy depth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from groundstation.control.estimation.depth_fusion import (
    DepthFusion,
    FusionParams,
    fuse_depth,
    fuse_rate,
    initial_fused,
)
from groundstation.control.estimation.depth_rate import DepthRateEstimator
from groundstation.core.types import Telemetry


def _run(fusion: DepthFusion, with_rate: bool, seed: int = 3, seconds: float = 30.0) -> tuple[np.ndarray, ...]:
    """A 0.2 Hz, 0.3 m heave sine; 10 Hz depth with 2 cm noise, 50 Hz rate with 1 cm/s noise, 100 Hz loop."""
    rng = np.random.default_rng(seed)
    rate_err, depth_err = [], []
    depth_stamp, depth = 0.0, 0.0
    v_stamp, v = math.nan, math.nan
    for k in range(int(seconds * 100)):
        t = k * 0.01
        z_true = 1.0 + 0.3 * math.sin(0.4 * math.pi * t)
        v_true = 0.3 * 0.4 * math.pi * math.cos(0.4 * math.pi * t)
        if k % 10 == 0:
            depth_stamp, depth = t, z_true + rng.normal(0.0, 0.02)
        if with_rate and k % 2 == 0:
            v_stamp, v = t, v_true + rng.normal(0.0, 0.01)
        fusion.observe(
            Telemetry(
                seq=k,
                depth_m=depth,
                depth_stamp_s=depth_stamp,
                received_s=t,
                vehicle_depth_rate_m_s=v,
                vehicle_depth_rate_stamp_s=v_stamp,
            )
        )
        if t > 5.0:
            rate_err.append(fusion.depth_rate_m_s - v_true)
            depth_err.append(fusion.depth_m - z_true)
    return np.array(rate_err), np.array(depth_err)


def test_vehicle_rate_cuts_the_rate_error_tenfold_and_the_depth_error_too() -> None:
    only_rate, only_depth = _run(DepthFusion(), with_rate=False)
    fused_rate, fused_depth = _run(DepthFusion(), with_rate=True)
    assert np.std(fused_rate) < 0.1 * np.std(only_rate)
    assert np.std(fused_rate) < 0.02 and np.std(fused_depth) < np.std(only_depth)
    assert abs(np.mean(fused_depth)) < 0.01  # no lag bias on the sine


def test_without_vehicle_rate_it_is_exactly_the_depth_only_estimator() -> None:
    fusion, plain = DepthFusion(), DepthRateEstimator()
    last = math.nan
    for k in range(50):
        stamp, depth = 0.1 * k, 0.01 * k * k
        fusion.observe(Telemetry(seq=k, depth_m=depth, depth_stamp_s=stamp))
        if math.isnan(last):
            plain.reset(depth)
        else:
            plain.update(depth, stamp - last)
        last = stamp
        assert (fusion.depth_m, fusion.depth_rate_m_s) == (plain.depth_m, plain.depth_rate_m_s)
    assert not fusion.using_vehicle_rate


def test_a_repeated_reading_is_used_once_and_a_stale_rate_falls_back() -> None:
    fusion = DepthFusion()
    for k in range(60):  # 6 s of a speed that agrees with the readings: from then on it is fused
        stamp = 1.0 - 0.1 * (60 - k)
        depth = 1.0 + 0.2 * (stamp - 1.0)
        fusion.observe(
            Telemetry(
                seq=k - 60,
                depth_m=depth,
                depth_stamp_s=stamp,
                vehicle_depth_rate_m_s=0.2,
                vehicle_depth_rate_stamp_s=stamp,
            )
        )
    assert fusion.agreement.agreed
    fusion.observe(
        Telemetry(seq=1, depth_m=1.0, depth_stamp_s=1.0, vehicle_depth_rate_m_s=0.2, vehicle_depth_rate_stamp_s=1.0)
    )
    assert fusion.using_vehicle_rate and fusion.depth_rate_m_s == pytest.approx(0.2)
    before = fusion.fused
    fusion.observe(
        Telemetry(seq=2, depth_m=1.0, depth_stamp_s=1.0, vehicle_depth_rate_m_s=0.2, vehicle_depth_rate_stamp_s=1.0)
    )
    assert fusion.fused == before  # nothing new: nothing fused twice
    fusion.observe(
        Telemetry(seq=3, depth_m=1.1, depth_stamp_s=2.0, vehicle_depth_rate_m_s=0.2, vehicle_depth_rate_stamp_s=1.0)
    )  # the rate is 1 s old
    assert not fusion.using_vehicle_rate and fusion.depth_m == fusion.depth_only.depth_m
    fusion.observe(Telemetry(seq=4, depth_m=0.5, depth_stamp_s=0.1))  # the vehicle clock went back
    assert fusion.depth_m == 0.5 and fusion.depth_rate_m_s == 0.0
    depth_only = DepthFusion(fusion=FusionParams(mode="depth_only"))
    depth_only.observe(
        Telemetry(seq=1, depth_m=1.0, depth_stamp_s=1.0, vehicle_depth_rate_m_s=0.2, vehicle_depth_rate_stamp_s=1.0)
    )
    assert not depth_only.using_vehicle_rate and depth_only.depth_rate_m_s == 0.0


def test_rate_is_used_as_reported_and_readings_pull_the_depth_with_tau() -> None:
    p = FusionParams(depth_time_constant_s=2.0)
    s = initial_fused(1.0, 0.5, 10.0)
    s = fuse_rate(s, 0.5, 10.2)  # integrated: z = 1.1 at 10.2 s, the rate unfiltered
    assert (s.depth_m, s.depth_rate_m_s, s.t_s) == pytest.approx((1.1, 0.5, 10.2))
    late = fuse_depth(p, s, 1.25, 10.1)  # a reading from 10.1 s: 1.25 + 0.1 * 0.5 = 1.30 now, weight 0.1 / 2
    assert late.t_s == 10.2 and late.depth_m == pytest.approx(1.1 + 0.05 * 0.2)
    assert fuse_rate(late, -0.3, 10.2).depth_rate_m_s == -0.3  # a new rate at once: no lag
    with pytest.raises(ValueError, match="depth_time_constant_s"):
        FusionParams(depth_time_constant_s=0.0)
