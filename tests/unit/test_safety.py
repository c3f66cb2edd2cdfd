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
    m.update("vehicle link lost")
    assert m.update(None) is None and m.state == SafetyState.FAILSAFE
    assert not m.request_arm("no telemetry")[0]
    ok, _, tr = m.request_arm(None)
    assert ok and tr is not None and m.state == SafetyState.ARMED


def test_auto_rearm_policy_leaves_failsafe_when_telemetry_returns() -> None:
    m = SafetyMonitor(SafetyConfig(auto_rearm=True))
    m.request_arm(None)
    m.update("no telemetry")
    tr = m.update(None)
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
