"""The IMU-aided depth filter (control.estimation.imu_depth_kalman) and the link's IMU integral (mavlink_telemetry).

The vehicle moves on the heave equation of ``core.model`` (the one the simulator and
the controllers use) under a controller-like force and an unknown force step; it is
measured as ArduSub SITL does: 10 Hz depth with uniform +-2 cm noise, an IMU at
100 Hz whose earth-down acceleration carries a constant bias (the SITL's accelerometer
calibration gives ~0.011 m/s^2), and the EKF's vertical speed with a correlated error.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.mavlink.codec import GRAVITY_M_S2
from drivers.mavlink.telemetry import IMU_GAP_S, TelemetryAssembler
from groundstation.config.load import load_vehicle
from groundstation.control.estimation import imu_depth_kalman as kf
from groundstation.control.estimation.depth_fusion import DepthFusion, FusionParams, fusion_from_items
from groundstation.core.model import heave_acceleration, heave_params
from groundstation.core.types import Telemetry

HEAVE = heave_params(load_vehicle("ardusub_sitl"))
BIAS_M_S2 = 0.011


def _fly(
    fusion: DepthFusion, seconds: float = 60.0, seed: int = 4, imu: bool = True, gap: tuple[float, float] | None = None
) -> dict[str, np.ndarray]:
    """100 Hz ticks; the plant in 1 ms steps; the IMU integral as the link builds it."""
    rng = np.random.default_rng(seed)
    z, w, t = 1.0, 0.0, 0.0
    depth, depth_stamp, v_imu, ekf_err = z, 0.0, 0.0, 0.0
    out: dict[str, list[float]] = {"depth_err": [], "rate_err": [], "t": [], "imu": []}
    for k in range(int(seconds * 100)):
        unknown = 15.0 if t >= seconds / 2 else 0.0
        force = (
            HEAVE.restoring_n
            - 0.5 * unknown
            + 3.0 * math.sin(0.7 * t)
            + 2.0 * math.sin(2.3 * t)
            - 60.0 * (z - 1.0)
            - 30.0 * w
        )
        if k % 10 == 0:
            depth, depth_stamp = z + rng.uniform(-0.02, 0.02), t
        ekf_err = ekf_err * math.exp(-0.01 / 0.4) + rng.normal(0.0, 0.0035 * math.sqrt(1 - math.exp(-0.02 / 0.4)))
        in_gap = gap is not None and gap[0] <= t < gap[1]
        fusion.observe(
            Telemetry(
                seq=k,
                depth_m=depth,
                depth_stamp_s=depth_stamp,
                vehicle_depth_rate_m_s=w + ekf_err,
                vehicle_depth_rate_stamp_s=t,
                imu_velocity_down_m_s=v_imu if imu else math.nan,
                imu_stamp_s=(gap[0] if in_gap else t) if imu else math.nan,
            )
        )
        if t > 10.0:
            out["depth_err"].append(fusion.depth_m - z)
            out["rate_err"].append(fusion.depth_rate_m_s - w)
            out["t"].append(t)
            out["imu"].append(float(fusion.using_imu))
        for _ in range(10):
            a1 = heave_acceleration(HEAVE, w, force, unknown)
            a2 = heave_acceleration(HEAVE, w + 0.0005 * a1, force, unknown)
            v_imu += 0.001 * (0.5 * (a1 + a2) + BIAS_M_S2)  # what the IMU measured, biased
            z += 0.001 * (w + 0.00025 * (a1 + a2))
            w += 0.0005 * (a1 + a2)
            t += 0.001
    return {k: np.array(v) for k, v in out.items()}


def test_the_imu_filter_beats_the_complementary_filter_on_depth_and_rate() -> None:
    imu = _fly(DepthFusion(fusion=FusionParams(mode="imu")))
    shipped = _fly(DepthFusion(fusion=FusionParams(mode="auto")))
    assert imu["imu"].all()
    sd = {name: (np.std(r["depth_err"]), np.std(r["rate_err"])) for name, r in (("imu", imu), ("auto", shipped))}
    print({k: (f"{1e3 * a:.2f} mm", f"{1e3 * b:.2f} mm/s") for k, (a, b) in sd.items()})
    assert sd["imu"][0] < 0.75 * sd["auto"][0]  # 1.6 vs 2.8 mm here
    assert sd["imu"][1] < 0.5 * sd["auto"][1]  # 0.5 vs 3.2 mm/s here
    assert sd["imu"][0] < 0.003  # well below one reading's 11.5 mm sd
    # the 15 N step at 30 s: the IMU sees it at once, the rate does not lag
    after = (imu["t"] > 30.0) & (imu["t"] < 32.0)
    assert np.max(np.abs(imu["rate_err"][after])) < 0.01


def test_the_filter_learns_the_accelerometer_bias() -> None:
    fusion = DepthFusion(fusion=FusionParams(mode="imu"))
    _fly(fusion, seconds=40.0)
    assert fusion.imu_state is not None
    assert fusion.imu_state.bias_m_s2 == pytest.approx(BIAS_M_S2, abs=0.003)


def test_without_an_imu_it_is_the_complementary_filter() -> None:
    a = _fly(DepthFusion(fusion=FusionParams(mode="imu")), seconds=20.0, imu=False)
    b = _fly(DepthFusion(fusion=FusionParams(mode="auto")), seconds=20.0)
    assert not a["imu"].any()
    np.testing.assert_array_equal(a["depth_err"], b["depth_err"])


def test_an_imu_gap_is_not_integrated_across() -> None:
    """The IMU stops for 1 s: the filter falls back, then takes the IMU again from the new samples."""
    r = _fly(DepthFusion(fusion=FusionParams(mode="imu")), seconds=30.0, gap=(15.0, 16.0))
    during = (r["t"] > 15.6) & (r["t"] < 16.0)
    later = r["t"] > 20.0
    assert not r["imu"][during].any() and r["imu"][later].all()
    assert np.std(r["depth_err"][later]) < 0.004


def test_predict_and_correct_keep_the_covariance_symmetric_and_positive() -> None:
    p = kf.ImuKalmanParams()
    s = kf.start(p, 1.0, 0.0, 0.0)
    for k in range(1, 500):
        s = kf.predict(p, s, 0.0, 0.01 * k, p.accel_psd)
        if k % 10 == 0:
            s = kf.depth(p, s, 1.0, 0.01 * k - 0.005)
        s = kf.rate(p, s, 0.0)
    m = np.array(s.p).reshape(3, 3)
    np.testing.assert_allclose(m, m.T)
    assert np.all(np.linalg.eigvalsh(m) > 0)


def test_params_are_checked_and_set_by_name() -> None:
    f = fusion_from_items(["mode=imu", "imu_accel_psd=1e-8", "imu_rate_var=inf"])
    assert f.mode == "imu" and f.imu.accel_psd == 1e-8 and math.isinf(f.imu.rate_var)
    with pytest.raises(ValueError, match="depth_sd_m"):
        fusion_from_items(["imu_depth_sd_m=0"])
    with pytest.raises(ValueError, match="imu_nonsense"):
        fusion_from_items(["imu_nonsense=1"])


def _assembler_with_depth() -> TelemetryAssembler:
    a = TelemetryAssembler(surface_pressure_hpa=1013.25)
    a.on_attitude(1000, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 1.0)
    return a


def test_the_link_integrates_highres_imu_in_the_earth_frame() -> None:
    """At rest level: f = (0, 0, -g), a_down = 0. Pitched 0.3 rad and accelerating 1 m/s^2 down:
    the specific force in the body frame rotates back to a_down = 1."""
    a = _assembler_with_depth()
    for k in range(11):
        assert a.on_imu(1_000_000 + 10_000 * k, (0.0, 0.0, -GRAVITY_M_S2), 1.0 + 0.01 * k) is None
    t = a.on_depth(1100, 1013.25 + 10.0, 1.1)
    assert not isinstance(t, str)
    assert t.imu_velocity_down_m_s == pytest.approx(0.0, abs=1e-12) and t.imu_stamp_s == pytest.approx(1.1)
    theta = 0.3
    a.on_attitude(1110, (0.0, theta, 0.0, 0.0, 0.0, 0.0), 1.11)
    f_earth = np.array([0.0, 0.0, 1.0 - GRAVITY_M_S2])  # specific force: a - g, down axis
    rot = np.array([[math.cos(theta), 0.0, -math.sin(theta)], [0.0, 1.0, 0.0], [math.sin(theta), 0.0, math.cos(theta)]])
    f_body = rot @ f_earth  # earth -> body for a pure pitch
    for k in range(1, 101):
        a.on_imu(1_100_000 + 10_000 * k, tuple(f_body), 1.1 + 0.01 * k)
    t = a.on_depth(2100, 1013.25 + 20.0, 2.1)
    assert not isinstance(t, str)
    assert t.imu_velocity_down_m_s == pytest.approx(1.0 - 0.5 * 0.01 * 1.0, abs=1e-9)  # first interval half-ramped


def test_the_link_integrates_north_and_east_with_the_heading_and_carries_the_newest_reading() -> None:
    """Heading east (yaw pi/2), accelerating 0.5 m/s^2 forward: the east integral grows, north stays."""
    a = _assembler_with_depth()
    a.on_attitude(1000, (0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.0), 1.0)
    for k in range(101):
        assert a.on_imu(1_000_000 + 10_000 * k, (0.5, 0.0, -GRAVITY_M_S2), 1.0 + 0.01 * k) is None
    t = a.on_depth(2000, 1013.25 + 10.0, 2.0)
    assert not isinstance(t, str) and t.has_accelerometer()
    assert t.imu_velocity_east_m_s == pytest.approx(0.5, abs=1e-9)
    assert t.imu_velocity_north_m_s == pytest.approx(0.0, abs=1e-9)
    assert (t.accel_x_m_s2, t.accel_y_m_s2, t.accel_z_m_s2) == (0.5, 0.0, -GRAVITY_M_S2)


def test_the_link_refuses_bad_imu_samples_and_skips_gaps() -> None:
    a = _assembler_with_depth()
    assert a.on_imu(1_000_000, (0.0, 0.0, -GRAVITY_M_S2 + 1.0), 1.0) is None
    assert a.on_imu(1_010_000, (math.nan, 0.0, 0.0), 1.01) == "imu out of range"
    assert a.on_imu(1_010_000, (0.0, 0.0, 1e6), 1.01) == "imu out of range"
    assert a.on_imu(1_000_000, (0.0, 0.0, -GRAVITY_M_S2), 1.02) == "imu stale"
    gap_us = int((IMU_GAP_S + 0.1) * 1e6)
    assert a.on_imu(1_000_000 + gap_us, (0.0, 0.0, -GRAVITY_M_S2 + 1.0), 1.5) is None
    t = a.on_depth(1500, 1013.25 + 10.0, 1.5)
    assert not isinstance(t, str) and t.imu_velocity_down_m_s == 0.0  # nothing integrated across the gap


def test_predict_is_the_kalman_propagation_f_p_ft_plus_q() -> None:
    """The hand-expanded covariance step equals F P F^T + Q written out with numpy."""
    p = kf.ImuKalmanParams(bias_psd=1e-6)
    a = np.random.default_rng(1).normal(size=(3, 3))
    p0 = a @ a.T
    s = kf.ImuKalmanState(1.0, 0.1, 0.01, 0.0, tuple(p0.ravel()))
    dt, dv = 0.013, 0.02
    s2 = kf.predict(p, s, dv, dt, p.accel_psd)
    f = np.array([[1.0, dt, -dt * dt / 2], [0.0, 1.0, -dt], [0.0, 0.0, 1.0]])
    q = p.accel_psd * np.array([[dt**3 / 3, dt**2 / 2, 0], [dt**2 / 2, dt, 0], [0, 0, 0]]) + np.diag(
        [0.0, 0.0, p.bias_psd * dt]
    )
    np.testing.assert_allclose(np.array(s2.p).reshape(3, 3), f @ p0 @ f.T + q, atol=1e-15)
    assert s2.depth_rate_m_s == pytest.approx(0.1 + dv - 0.01 * dt)
    assert s2.depth_m == pytest.approx(1.0 + dt * (0.1 + s2.depth_rate_m_s) / 2)
