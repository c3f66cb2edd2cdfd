"""Safety state machine: behaviours named after what an operator relies on."""

from __future__ import annotations

import math

from groundstation.core.types import Telemetry
from groundstation.runtime.safety import SafetyConfig, SafetyMonitor, SafetyState, telemetry_problem

CFG = SafetyConfig(stale_after_s=0.1)


def sample(received_s: float = 10.0, depth_m: float = 0.2, **kw: float) -> Telemetry:
    return Telemetry(seq=1, depth_m=depth_m, depth_stamp_s=received_s, received_s=received_s, **kw)


def test_fresh_finite_telemetry_is_usable() -> None:
    assert telemetry_problem(sample(), 10.05, CFG) is None


def test_missing_stale_nonfinite_and_out_of_envelope_telemetry_are_named() -> None:
    assert telemetry_problem(None, 1.0, CFG) == "no telemetry"
    assert "stale" in telemetry_problem(sample(received_s=10.0), 10.2, CFG)
    assert "non-finite" in telemetry_problem(sample(depth_m=math.nan), 10.0, CFG)
    assert "envelope" in telemetry_problem(sample(depth_m=80.0), 10.0, CFG)
    assert "attitude" in telemetry_problem(sample(pitch_rad=1.5), 10.0, CFG)


def test_starts_disarmed_and_refuses_to_arm_without_telemetry() -> None:
    m = SafetyMonitor(CFG)
    assert m.state == SafetyState.DISARMED and not m.thrust_allowed
    ok, reason, tr = m.request_arm("no telemetry")
    assert not ok and "no telemetry" in reason and tr is None and m.state == SafetyState.DISARMED


def test_stale_telemetry_while_armed_enters_failsafe_with_reason() -> None:
    m = SafetyMonitor(CFG)
    assert m.request_arm(None)[0]
    tr = m.update("telemetry stale (200 ms old)")
    assert tr is not None and tr.new == SafetyState.FAILSAFE and "stale" in tr.reason
    assert not m.thrust_allowed


def test_failsafe_is_left_only_by_rearm_once_telemetry_is_fresh() -> None:
    m = SafetyMonitor(CFG)
    m.request_arm(None)
    m.update("vehicle link lost", 0.0)
    m.update("vehicle link lost", 1.0)  # beyond the grace: latched
    assert m.update(None, 1.1) is None and m.state == SafetyState.FAILSAFE
    assert not m.request_arm("no telemetry")[0]
    ok, _, tr = m.request_arm(None)
    assert ok and tr is not None and m.state == SafetyState.ARMED


def test_auto_rearm_policy_leaves_failsafe_when_telemetry_returns() -> None:
    m = SafetyMonitor(SafetyConfig(auto_rearm=True))
    m.request_arm(None)
    m.update("no telemetry", 0.0)
    m.update("no telemetry", 1.0)  # latched
    tr = m.update(None, 1.1)
    assert tr is not None and tr.new == SafetyState.ARMED


def test_disarm_is_always_accepted_even_in_failsafe() -> None:
    m = SafetyMonitor(CFG)
    m.request_arm(None)
    m.update("no telemetry")
    tr = m.disarm("E-STOP")
    assert tr is not None and m.state == SafetyState.DISARMED and tr.reason == "E-STOP"


def test_problems_while_disarmed_do_not_change_state() -> None:
    m = SafetyMonitor(CFG)
    assert m.update("no telemetry") is None and m.state == SafetyState.DISARMED


# ---- grace and recovery policy (one late sample must not end a mission) ----

GRACE = SafetyConfig(stale_after_s=0.1, grace_s=0.5)


def armed(cfg: SafetyConfig = GRACE) -> SafetyMonitor:
    m = SafetyMonitor(cfg)
    assert m.request_arm(None)[0]
    return m


def test_a_short_loss_gives_failsafe_at_once_and_resumes_by_itself_within_the_grace() -> None:
    m = armed()
    tr = m.update("telemetry stale (106 ms old)", 10.0)
    assert tr is not None and tr.new == SafetyState.FAILSAFE and not m.thrust_allowed and m.resumable
    assert m.update("telemetry stale (116 ms old)", 10.3) is None and m.state == SafetyState.FAILSAFE
    tr = m.update(None, 10.4)
    assert tr is not None and tr.new == SafetyState.ARMED and "resumed" in tr.reason and "400 ms" in tr.reason
    assert (m.dropouts, m.latches) == (1, 0)


def test_a_loss_longer_than_the_grace_latches_until_rearm() -> None:
    m = armed()
    m.update("vehicle link lost", 10.0)
    tr = m.update("vehicle link lost", 10.51)
    assert tr is not None and tr.old == tr.new == SafetyState.FAILSAFE and "latched" in tr.reason
    assert m.update(None, 10.6) is None and m.state == SafetyState.FAILSAFE and not m.resumable
    assert m.latches == 1 and m.dropouts == 0
    assert m.request_arm(None)[0] and m.state == SafetyState.ARMED and not m.latched


def test_bad_telemetry_and_envelope_latch_at_once() -> None:
    for problem in (
        "non-finite telemetry",
        "depth 60.00 m outside envelope [-0.5, 50.0] m",
        "the vehicle disarmed itself (its own failsafe)",
    ):
        m = armed()
        m.update(problem, 10.0)
        assert m.state == SafetyState.FAILSAFE and m.latched
        assert m.update(None, 10.01) is None and m.state == SafetyState.FAILSAFE


def test_a_bad_sample_during_a_graced_loss_latches() -> None:
    m = armed()
    m.update("no telemetry", 10.0)
    tr = m.update("non-finite telemetry", 10.1)
    assert tr is not None and "latched" in tr.reason and m.latched


def test_zero_grace_latches_every_loss() -> None:
    m = armed(SafetyConfig(grace_s=0.0))
    m.update("telemetry stale (200 ms old)", 1.0)
    assert m.latched and m.update(None, 1.01) is None
