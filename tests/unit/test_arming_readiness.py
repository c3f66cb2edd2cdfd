"""Arming waits for what a dive needs: the deferred request of the safety monitor, the vehicle's
vertical speed checked against the depth sensor, the fused estimate's agreement with the readings,
and the depth computed in the vehicle's own water."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.mavlink import codec
from drivers.mavlink.telemetry import TelemetryAssembler
from groundstation.control.estimation.depth_fusion import DepthFusion, FusionParams
from groundstation.control.estimation.pose_estimator import PoseEstimator
from groundstation.control.estimation.settling import SettlingMonitor, SpeedAgreement
from groundstation.core.types import Telemetry
from groundstation.runtime.safety import SafetyConfig, SafetyMonitor, SafetyState

CFG = SafetyConfig(arm_wait_s=10.0)


def test_an_arm_request_waits_for_what_is_not_ready_and_arms_when_it_is() -> None:
    m = SafetyMonitor(CFG)
    ok, reason, tr = m.request_arm(None, "the vehicle's EKF", 0.0)
    assert ok and tr is None and m.arming and m.state == SafetyState.DISARMED
    assert reason == m.reason == "arming: waiting for the vehicle's EKF"
    assert m.update(None, 1.0, "the depth estimate to settle") is None
    assert m.reason == "arming: waiting for the depth estimate to settle" and not m.thrust_allowed
    tr = m.update(None, 2.0, None)
    assert tr is not None and tr.new == SafetyState.ARMED and tr.reason == "operator armed" and not m.arming


def test_a_waiting_arm_gives_up_after_its_wait_saying_what_was_not_ready() -> None:
    m = SafetyMonitor(CFG)
    m.request_arm(None, "the vehicle to arm", 0.0)
    assert m.update("telemetry stale (300 ms old)", 5.0, None) is None  # a loss keeps it waiting
    assert m.arming and "waiting for telemetry" in m.reason
    tr = m.update(None, 10.5, "the vehicle to arm")
    assert tr is not None and tr.new == SafetyState.DISARMED and not m.arming
    assert m.reason == "not armed: the vehicle to arm after 10 s"


def test_a_disarm_or_a_bad_sample_cancels_a_waiting_arm() -> None:
    m = SafetyMonitor(CFG)
    m.request_arm(None, "x", 0.0)
    tr = m.disarm()
    assert tr is not None and "arming cancelled" in tr.reason and not m.arming
    m.request_arm(None, "x", 0.0)
    tr = m.update("depth 80.00 m outside envelope [-0.5, 50.0] m", 1.0, "x")
    assert tr is not None and m.reason.startswith("not armed: depth 80.00 m") and m.state == SafetyState.DISARMED


def readings(rng: np.random.Generator, bias_m_s: float, seconds: float = 8.0, noise_m: float = 0.02):
    """(speed samples at 50 Hz, depth readings at 10 Hz) of a vehicle bobbing 2 cm, the speed off by ``bias``."""
    t50 = np.arange(0.0, seconds, 0.02)
    z = lambda t: 0.15 + 0.02 * np.sin(2 * np.pi * t / 10.0)  # noqa: E731
    v = lambda t: 0.02 * 2 * np.pi / 10.0 * np.cos(2 * np.pi * t / 10.0)  # noqa: E731
    t10 = np.arange(0.0, seconds, 0.1)
    return [(t, v(t) + bias_m_s) for t in t50], [(t, z(t) + rng.normal(0.0, noise_m)) for t in t10]


@pytest.mark.parametrize("bias,agrees", [(0.0, True), (0.03, False), (-0.02, False)])
def test_the_vehicles_speed_is_trusted_only_once_it_agrees_with_the_depth_readings(bias: float, agrees: bool) -> None:
    speeds, depths = readings(np.random.default_rng(3), bias)
    a = SpeedAgreement()
    for t, z in depths:
        for ts, v in speeds:
            if t - 0.1 < ts <= t:
                a.note_speed(v, ts)
        a.note_reading(z, t)
    assert a.agreed is agrees
    if not agrees:
        assert a.drift_m_s == pytest.approx(bias, abs=0.006)
        assert f"vertical speed ({100 * a.drift_m_s:+.1f} cm/s off the depth sensor" in a.problem()
    a.reset()
    assert not a.agreed and not a.seen and "(checked 0.0 of 4 s)" in a.problem()


def sample(seq: int, t: float, depth_m: float, rate: float = math.nan) -> Telemetry:
    return Telemetry(
        seq=seq,
        depth_m=depth_m,
        depth_stamp_s=t,
        received_s=t,
        vehicle_depth_rate_m_s=rate,
        vehicle_depth_rate_stamp_s=t if math.isfinite(rate) else math.nan,
    )


def test_a_biased_vehicle_speed_is_not_fused_and_arming_waits_for_it() -> None:
    est = PoseEstimator(fusion=FusionParams())
    rng = np.random.default_rng(5)
    for k in range(80):  # 8 s at rest, the vehicle's speed 3 cm/s off
        est.update(sample(k, 0.1 * k, 0.5 + rng.normal(0.0, 0.02), 0.03))
    assert not est.depth.using_vehicle_rate and not est.depth.is_fused
    assert "off the depth sensor" in est.readiness() and "EKF is converging" in est.readiness()
    est2 = PoseEstimator(fusion=FusionParams())
    for k in range(120):  # 12 s, the speed right: fused after the check, settled 3 s later
        est2.update(sample(k, 0.1 * k, 0.5 + rng.normal(0.0, 0.02), 0.0))
    assert est2.depth.using_vehicle_rate and est2.readiness() is None


def test_a_depth_only_estimate_is_ready_at_its_first_reading() -> None:
    est = PoseEstimator()
    assert est.readiness() == "a depth reading"
    est.update(sample(1, 0.0, 0.2))
    assert est.readiness() is None  # the simulator: no vehicle speed, no IMU


def test_the_settling_monitor_names_the_offset_of_a_fused_estimate() -> None:
    m = SettlingMonitor()
    for k in range(60):
        m.note(0.52, 0.1 * k, 0.50, 0.0, 0.1 * k, fused=True)  # the readings 2 cm deeper than the estimate
    assert m.fused_s == pytest.approx(5.9) and "(+2.0 cm off the depth sensor" in m.problem(True)
    assert m.problem(False) is None
    m.note(0.5, 7.0, 0.5, 0.0, 7.0, fused=False)
    assert "(settling, 0.0 of 3 s)" in m.problem(True)


def test_depth_is_computed_in_the_vehicles_own_water() -> None:
    a = TelemetryAssembler(surface_pressure_hpa=1013.25)
    sea = 1013.25 + 10042.0 / 100.0  # 1 m of the SITL's sea water: 1024 kg/m^3 x g
    t = a.on_depth(100, sea, 0.1)
    assert not isinstance(t, str) and t.depth_m == pytest.approx(1.0271, abs=1e-3)  # fresh water assumed: 2.7 % off
    assert a.set_specific_gravity(1.024)  # ArduSub's BARO_SPEC_GRAV for sea water
    t = a.on_depth(200, sea + 0.5, 0.2)
    assert not isinstance(t, str) and t.depth_m == pytest.approx((10042.0 + 50.0) / 10035.2, abs=1e-6)
    assert not a.set_specific_gravity(2.0) and a.cfg.water_density_kg_m3 == pytest.approx(
        9800.0 * 1.024 / codec.GRAVITY_M_S2
    )


def test_depth_only_mode_never_waits_for_the_vehicles_speed() -> None:
    fusion = DepthFusion(None, FusionParams(mode="depth_only"))
    for k in range(5):
        fusion.observe(sample(k, 0.1 * k, 0.3, 0.05))
    assert fusion.readiness() is None and not fusion.is_fused


def test_an_imu_estimate_is_ready_once_its_bias_is_known_and_knows_it_then() -> None:
    from groundstation.control.estimation.imu_depth_kalman import ImuKalmanParams

    params = ImuKalmanParams(depth_sd_m=0.011, accel_psd=1e-8, bias_psd=1e-11)
    est = PoseEstimator(fusion=FusionParams(mode="imu", imu=params))
    rng = np.random.default_rng(7)
    bias, waits, ready_at = -0.011, [], math.nan  # ArduSub's SITL: its earth-down acceleration 0.011 m/s^2 off
    noise = rng.normal(0.0, 0.011, 150)
    for k in range(1500):  # 15 s at rest: IMU at 100 Hz, a depth reading every 10th sample
        t = 0.01 * k
        est.update(
            Telemetry(
                seq=k,
                depth_m=0.5 + noise[k // 10],
                depth_stamp_s=0.1 * (k // 10),
                received_s=t,
                imu_velocity_down_m_s=bias * t,
                imu_stamp_s=t,
            )
        )
        problem = est.readiness()
        if problem is not None:
            waits.append(problem)
        elif math.isnan(ready_at):
            ready_at = t
    assert "the depth estimate's IMU bias (known to" in waits[0] and "at most 1)" in waits[0]
    print(f"ready {ready_at:.2f} s after the first sample")
    assert 3.0 < ready_at < 12.0, ready_at  # not at once, and not for ever
    assert est.readiness() is None
    assert est.depth.imu_state.bias_m_s2 == pytest.approx(bias, abs=0.002)
