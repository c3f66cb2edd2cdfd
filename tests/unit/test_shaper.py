"""The depth-change shaper: limits respected, continuity, re-planning mid-move, targets reached exactly."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from groundstation.control.reference.shaper import (
    DepthShaper,
    ShaperError,
    ShaperLimits,
    plan_rate,
    plan_stop,
)
from groundstation.core.types import DepthReference

LIMITS = ShaperLimits(speed_down_m_s=0.5, speed_up_m_s=0.4, accel_m_s2=1.0, jerk_m_s3=5.0)
DT = 0.001


def fly(shaper: DepthShaper, seconds: float, dt: float = DT) -> np.ndarray:
    """(z, z_dot, z_dd) sampled every ``dt`` for ``seconds``."""
    out = []
    for _ in range(round(seconds / dt)):
        s = shaper.sample(dt)
        out.append((s.depth_m, s.depth_rate_m_s, s.depth_accel_m_s2))
    return np.array(out)


def assert_within(track: np.ndarray, lim: ShaperLimits, dt: float = DT) -> None:
    """Rates, accelerations and jerks within the limits, and the three continuous from sample to sample."""
    z, v, a = track.T
    assert v.max() <= lim.speed_down_m_s + 1e-9 and v.min() >= -lim.speed_up_m_s - 1e-9
    assert np.abs(a).max() <= lim.accel_m_s2 + 1e-9
    assert np.abs(np.diff(a)).max() <= lim.jerk_m_s3 * dt * (1 + 1e-9)  # z_dd continuous: bounded jerk
    assert np.abs(np.diff(v)).max() <= lim.accel_m_s2 * dt * (1 + 1e-9)  # z_dot continuous
    assert np.abs(np.diff(z)).max() <= max(lim.speed_down_m_s, lim.speed_up_m_s) * dt * (1 + 1e-9)


@pytest.mark.parametrize("target", [0.5, -0.3, 2.0, 0.001])
def test_a_change_from_rest_stays_within_the_limits_and_ends_exactly_at_rest_at_the_target(target: float) -> None:
    shaper = DepthShaper(LIMITS, 0.0)
    shaper.go_to(target)
    track = fly(shaper, 8.0)
    assert_within(track, LIMITS)
    assert tuple(track[-1]) == (target, 0.0, 0.0)  # exactly: the loop follows a hold again from there
    assert shaper.at_rest and shaper.state == DepthReference(target)
    assert np.all(np.diff(track[:, 0]) * np.sign(target) >= -1e-12)  # monotonic: no overshoot from rest


def test_a_long_change_cruises_at_the_speed_limit_and_takes_the_time_of_the_double_s_profile() -> None:
    lim = ShaperLimits(0.5, 0.5, 0.5, 1.0)
    plan = plan_stop(DepthReference(0.0), 3.0, lim)
    # to 0.5 m/s: jerk 0.5 s, accel held 0.5 s, jerk 0.5 s (1.5 s, 0.375 m), the same to rest;
    # the cruise covers the other 2.25 m at 0.5 m/s in 4.5 s
    assert plan.duration_s == pytest.approx(2 * 1.5 + 4.5)
    assert plan.sample(3.0).depth_rate_m_s == pytest.approx(0.5)


def test_a_new_target_in_the_middle_of_a_move_continues_from_the_reference_in_use() -> None:
    shaper = DepthShaper(LIMITS, 0.0)
    shaper.go_to(1.0)
    first = fly(shaper, 0.7)  # accelerating down
    shaper.go_to(0.2)  # behind the reference: it brakes, comes back, stops there
    second = fly(shaper, 8.0)
    track = np.vstack([first, second])
    assert_within(track, LIMITS)
    assert tuple(track[-1]) == (0.2, 0.0, 0.0)
    assert first[-1, 1] > 0.2 and track[:, 0].max() > 0.2  # it was moving past 0.2 m: a reversal


def test_re_planning_at_random_moments_always_meets_the_limits_and_the_last_target() -> None:
    rng = random.Random(7)
    for _ in range(40):
        lim = ShaperLimits(rng.uniform(0.1, 1.0), rng.uniform(0.1, 1.0), rng.uniform(0.1, 2.0), rng.uniform(0.2, 10.0))
        shaper = DepthShaper(lim, 0.0)
        parts, target = [], 0.0
        for _ in range(4):
            target = rng.uniform(-2.0, 2.0)
            shaper.go_to(target)
            parts.append(fly(shaper, rng.uniform(0.05, 2.0), 0.002))
        parts.append(fly(shaper, 30.0, 0.002))
        track = np.vstack(parts)
        assert_within(track, lim, 0.002)
        assert tuple(track[-1]) == (target, 0.0, 0.0)


def test_a_rate_plan_reaches_the_stick_rate_and_braking_holds_where_it_stops() -> None:
    shaper = DepthShaper(LIMITS, 1.0)
    shaper.move_at(-0.3)  # the pilot's stick: rise at 0.3 m/s
    rising = fly(shaper, 2.0)
    assert rising[-1, 1] == pytest.approx(-0.3) and rising[-1, 2] == 0.0 and shaper.target_m is None
    stop = shaper.stop_depth_m
    shaper.brake()
    braking = fly(shaper, 2.0)
    track = np.vstack([rising, braking])
    assert_within(track, LIMITS)
    assert tuple(track[-1]) == (stop, 0.0, 0.0) and shaper.at_rest
    assert plan_rate(DepthReference(0.0), 9.0, LIMITS).end.depth_rate_m_s == LIMITS.speed_down_m_s  # clipped


def test_lower_limits_under_a_running_change_are_met_from_there() -> None:
    shaper = DepthShaper(LIMITS, 0.0)
    shaper.go_to(2.0)
    fast = fly(shaper, 1.0)
    slow = ShaperLimits(0.2, 0.2, 0.3, 1.0)
    shaper.use_limits(slow)
    after = fly(shaper, 20.0)
    assert tuple(after[-1]) == (2.0, 0.0, 0.0)
    assert after[-1000:, 1].max() <= 0.2 + 1e-9 and np.abs(np.diff(after[:, 2])).max() <= 1.0 * DT * (1 + 1e-9)
    assert np.abs(np.diff(np.vstack([fast, after])[:, 1])).max() <= LIMITS.accel_m_s2 * DT * (1 + 1e-9)


def test_a_reset_holds_the_depth_found_without_shaping_from_the_old_reference() -> None:
    shaper = DepthShaper(LIMITS, 0.0)
    shaper.go_to(1.0)
    fly(shaper, 0.5)
    shaper.reset(0.3)
    assert shaper.sample(0.01) == DepthReference(0.3) and shaper.at_rest


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_limits_that_are_not_finite_and_positive_are_refused_naming_them(bad: float) -> None:
    with pytest.raises(ShaperError, match="accel_m_s2"):
        ShaperLimits(0.5, 0.5, bad, 1.0)
    with pytest.raises(ShaperError, match="unknown depth-change limit 'speed'"):
        LIMITS.replace(speed=1.0)
