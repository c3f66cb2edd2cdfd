"""Depth changes through the loop's operator commands, on the shipped simulator (in process, lockstep):
the hold at arming, a hold while holding and a nudge mid-move are shaped references within the
vehicle's limits, the thrusters never saturate, and each change ends at the depth asked."""

from __future__ import annotations

import numpy as np

from tests.integration.loop_helpers import inproc_loop

VEHICLE = "bluerov2"


def track(rows: list, since_tick: int) -> tuple[np.ndarray, np.ndarray]:
    """(reference (z, z_dot, z_dd), true depth) of the ARMED ticks from ``since_tick`` on."""
    part = [r for r in rows if r.tick >= since_tick and r.state == "ARMED"]
    ref = np.array([(r.reference.pose[2], r.reference.rate[2], r.reference.accel[2]) for r in part])
    return ref, np.array([r.truth_depth_m for r in part])


def test_holds_and_nudges_are_shaped_within_the_vehicles_limits_and_never_saturate() -> None:
    loop, _, records = inproc_loop(VEHICLE, "nominal", "rpd", trajectory="hold:0.6:600")
    limits = loop.reference.limits  # the vehicle's defaults, from its thrust margin
    assert limits is not None
    dt = loop.period_s
    loop.run(loop.t_s + 8.0)  # the hold at arming: from the surface to 0.6 m
    start = loop.tick_count
    ok, reason = loop.handle("hold", {"depth_m": 1.4}, loop.clock())
    assert ok and reason == "holding 1.400 m"
    loop.run(loop.t_s + 1.5)  # mid-move: a nudge continues from the reference, adding to the target
    ok, reason = loop.handle("nudge", {"axis": "z", "delta_m": -0.3}, loop.clock())
    assert ok and reason == "holding 1.100 m"
    loop.run(loop.t_s + 10.0)
    ref, truth = track(records.rows, 0)
    z, v, a = ref.T
    assert v.max() <= limits.speed_down_m_s + 1e-9 and -v.min() <= limits.speed_up_m_s + 1e-9
    assert np.abs(a).max() <= limits.accel_m_s2 + 1e-9
    assert np.abs(np.diff(a)).max() <= limits.jerk_m_s3 * dt * (1 + 1e-9)  # continuous accel: bounded jerk
    assert np.abs(np.diff(z)).max() <= max(limits.speed_down_m_s, limits.speed_up_m_s) * dt * (1 + 1e-9)
    assert z[0] < 0.1 and z.max() < 1.4  # from where the vehicle was; turned back before 1.4 m
    assert not any(r.saturated for r in records.rows if r.state == "ARMED")
    assert z[-1] == 1.4 - 0.3 and abs(truth[-100:].mean() - 1.1) < 0.01  # exactly the depth asked, held
    after, _ = track(records.rows, start)
    assert after[0, 0] == 0.6  # the hold while holding started from the hold, not from a step
