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
from drivers.mavlink.telemetry import DOWN_CORRECTION_S, IMU_GAP_S, TelemetryAssembler
from groundstation.config.load import load_vehicle
from groundstation.control.estimation import imu_depth_kalman as kf
from groundstation.control.estimation.depth_fusion import DepthFusion, FusionParams, fusion_from_items
from groundstation.core import frames
from groundstation.core.imu import DownCorrection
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


@pytest.mark.parametrize("rate_error_sd", [0.0, 0.005])
def test_predict_and_correct_keep_the_covariance_symmetric_and_positive(rate_error_sd: float) -> None:
    """Positive definite over the states in use: (z, w, b), and e when it has a variance."""
    p = kf.ImuKalmanParams(rate_error_sd_m_s=rate_error_sd)
    s = kf.start(p, 1.0, 0.0, 0.0)
    for k in range(1, 500):
        s = kf.predict(p, s, 0.0, 0.01 * k, p.accel_psd)
        if k % 10 == 0:
            s = kf.depth(p, s, 1.0, 0.01 * k - 0.005)
        s = kf.rate(p, s, 0.0)
    m = np.array(s.p).reshape(4, 4)
    np.testing.assert_allclose(m, m.T)
    used = 4 if rate_error_sd > 0.0 else 3
    assert np.all(np.linalg.eigvalsh(m[:used, :used]) > 0)
    assert used == 4 or not np.any(m[3])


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


def _pitched(theta_rad: float, f_earth: tuple[float, float, float]) -> tuple[float, float, float]:
    """An earth-frame (NED) specific force seen in the body axes of a vehicle pitched by ``theta_rad``."""
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    return (c * f_earth[0] - s * f_earth[2], f_earth[1], s * f_earth[0] + c * f_earth[2])


def test_the_down_correction_pulls_a_wrong_tilt_to_gravitys_within_a_few_time_constants() -> None:
    """The vehicle level (f = -g e_z), its reported attitude pitched 2 deg: the attitude alone makes
    g (1 - cos 2 deg) = 6 mm/s^2 of false vertical acceleration; after five time constants the
    corrected down is gravity's and the false acceleration is gone."""
    f = (0.0, 0.0, -GRAVITY_M_S2)
    wrong = frames.down_row(0.0, math.radians(2.0))
    assert (wrong[0] * f[0] + wrong[2] * f[2]) + GRAVITY_M_S2 == pytest.approx(5.97e-3, rel=1e-2)
    corr = DownCorrection(time_constant_s=2.0, gap_s=IMU_GAP_S)
    for k in range(1001):  # 10 s at 100 Hz
        d = corr.down(0.01 * k, wrong, f)
    assert d == pytest.approx((0.0, 0.0, 1.0), abs=0.035 * math.exp(-5.0) * 1.1)
    assert abs(sum(di * fi for di, fi in zip(d, f)) + GRAVITY_M_S2) < 1e-4
    assert math.isclose(math.hypot(*d), 1.0, rel_tol=1e-12)


def test_the_down_correction_off_is_the_attitude_and_bad_samples_do_not_move_it() -> None:
    wrong = frames.down_row(0.0, math.radians(2.0))
    level = (0.0, 0.0, -GRAVITY_M_S2)
    assert DownCorrection(0.0, IMU_GAP_S).down(0.0, wrong, level) == wrong
    corr = DownCorrection(time_constant_s=1.0, gap_s=IMU_GAP_S)
    corr.down(0.0, wrong, level)
    corr.down(0.01, wrong, (0.0, 0.0, -3.0 * GRAVITY_M_S2))  # a knock: |f| = 3 g
    corr.down(0.01 + IMU_GAP_S + 0.1, wrong, level)  # after a gap
    corr.down(0.0, wrong, level)  # time going back
    assert corr.correction == (0.0, 0.0, 0.0)
    for k in range(1, 2001):  # a steady 30 deg error is held at the limit (0.1: 5.7 deg)
        corr.down(0.01 * (k + 100), frames.down_row(0.0, math.radians(30.0)), level)
    assert math.hypot(*corr.correction) == pytest.approx(0.1)
    with pytest.raises(ValueError, match="time_constant_s"):
        DownCorrection(-1.0, IMU_GAP_S)


def test_the_link_corrects_the_vehicles_wrong_tilt_in_the_vertical_acceleration() -> None:
    """ATTITUDE reports 2 deg of pitch the vehicle does not have (ArduSub's EKF without a position fix):
    after settling, a real 0.5 m/s^2 down acceleration integrates to within 1 mm/s of 0.5 m/s over a
    second, where rotating by ATTITUDE alone also integrates the 6 mm/s^2 of tilted gravity."""

    def down_speed(correction_s: float) -> float:
        a = TelemetryAssembler(surface_pressure_hpa=1013.25, down_correction_s=correction_s)
        a.on_attitude(1000, (0.0, math.radians(2.0), 0.0, 0.0, 0.0, 0.0), 1.0)
        for k in range(3001):  # 30 s level at rest, then 1 s accelerating down
            a.on_imu(1_000_000 + 10_000 * k, (0.0, 0.0, -GRAVITY_M_S2), 1.0 + 0.01 * k)
        t0 = a.on_depth(31000, 1013.25 + 10.0, 31.0)
        for k in range(1, 101):
            a.on_imu(31_000_000 + 10_000 * k, (0.0, 0.0, 0.5 - GRAVITY_M_S2), 31.0 + 0.01 * k)
        t1 = a.on_depth(32000, 1013.25 + 20.0, 32.0)
        assert not isinstance(t0, str) and not isinstance(t1, str)
        return t1.imu_velocity_down_m_s - t0.imu_velocity_down_m_s

    assert down_speed(DOWN_CORRECTION_S) == pytest.approx(0.5 - 0.5 * 0.01 * 0.5, abs=1e-3)
    assert down_speed(0.0) == pytest.approx(0.5 - 0.5 * 0.01 * 0.5 + 5.6e-3, abs=1e-3)


def test_predict_is_the_kalman_propagation_f_p_ft_plus_q() -> None:
    """The hand-expanded covariance step equals F P F^T + Q written out with numpy (the speed error a
    Gauss-Markov process: phi = exp(-dt / tau), its variance held at sigma^2)."""
    p = kf.ImuKalmanParams(bias_psd=1e-6, rate_error_sd_m_s=0.005)
    a = np.random.default_rng(1).normal(size=(4, 4))
    p0 = a @ a.T
    s = kf.ImuKalmanState(1.0, 0.1, 0.01, 0.0, tuple(p0.ravel()), 0.0, 0.002)
    dt, dv = 0.013, 0.02
    s2 = kf.predict(p, s, dv, dt, p.accel_psd)
    phi = math.exp(-dt / p.rate_error_tau_s)
    f = np.array([[1.0, dt, -dt * dt / 2, 0.0], [0.0, 1.0, -dt, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, phi]])
    q = np.zeros((4, 4))
    q[:2, :2] = p.accel_psd * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    q[2, 2], q[3, 3] = p.bias_psd * dt, p.rate_error_sd_m_s**2 * (1.0 - phi * phi)
    np.testing.assert_allclose(np.array(s2.p).reshape(4, 4), f @ p0 @ f.T + q, atol=1e-15)
    assert s2.depth_rate_m_s == pytest.approx(0.1 + dv - 0.01 * dt)
    assert s2.depth_m == pytest.approx(1.0 + dt * (0.1 + s2.depth_rate_m_s) / 2)
    assert s2.rate_error_m_s == pytest.approx(0.002 * phi)


def test_without_a_speed_error_it_is_the_three_state_filter() -> None:
    """sigma = 0: the speed's error stays 0 with no variance and the filter is the (z, w, b) one: a rate
    report moves the estimate as the three-state update does (its gain p_ww / (p_ww + r))."""
    p = kf.ImuKalmanParams()
    assert p.rate_error_sd_m_s == 0.0  # the default
    s = kf.start(p, 1.0, 0.0, 0.0)
    for k in range(1, 200):
        s = kf.predict(p, s, 0.0, 0.01 * k, p.accel_psd)
        if k % 10 == 0:
            s = kf.depth(p, s, 1.0, 0.01 * k)
    assert s.rate_error_m_s == 0.0 and all(s.p[4 * i + 3] == 0.0 for i in range(4))
    p_ww = s.p[5]
    moved = kf.rate(p, s, 0.01).depth_rate_m_s - s.depth_rate_m_s
    assert moved == pytest.approx((0.01 - s.depth_rate_m_s) * p_ww / (p_ww + p.rate_var), rel=1e-9)


def test_a_steady_error_of_the_vehicles_speed_is_learnt_not_taken_as_motion() -> None:
    """At rest the vehicle's speed report is 5 mm/s off for 30 s (ArduSub's EKF after a move): the error
    state takes it and the depth stays put, where the three-state filter leans on the report and the
    depth drifts until the readings pull it back."""

    def drift(params: kf.ImuKalmanParams) -> float:
        s = kf.start(params, 1.0, 0.0, 0.0)
        worst = 0.0
        for k in range(1, 6001):
            t = 0.01 * k
            s = kf.predict(params, s, 0.0, t, params.accel_psd)
            if k % 10 == 0:
                s = kf.depth(params, s, 1.0, t)  # the readings say it does not move (noise-free here)
            s = kf.rate(params, s, 0.005 if t > 30.0 else 0.0)
            if t > 30.0:
                worst = max(worst, abs(s.depth_m - 1.0))
        return worst

    with_error, three_state = drift(kf.ImuKalmanParams(rate_error_sd_m_s=0.005)), drift(kf.ImuKalmanParams())
    print(f"worst depth drift: {1e3 * with_error:.2f} mm with the error state, {1e3 * three_state:.2f} mm without")
    assert with_error < 0.5 * three_state


def test_after_a_move_the_vehicles_speed_counts_less_for_the_memorys_time() -> None:
    """The recent speed is the peak of |w|, decaying over ``rate_memory_s``; the vehicle's speed report
    is weighted by the larger of it and the present speed: at rest right after a 0.3 m/s move it
    hardly moves the estimate, 60 s later (or with no memory) it moves it as at rest."""
    settled = tuple(np.diag([1e-5, 1e-4, 1e-6, 2.5e-5]).ravel())  # a filter that has run a while

    def stop_then_rest(params: kf.ImuKalmanParams, rest_s: float) -> kf.ImuKalmanState:
        s = kf.ImuKalmanState(1.0, 0.3, 0.0, 0.0, settled, 0.3)
        s = kf.predict(params, s, -0.3, 0.1, params.accel_psd)  # the IMU says it stopped
        for k in range(int(round(rest_s / 0.1))):
            s = kf.predict(params, s, 0.0, 0.1 * (k + 2), params.accel_psd)
        return s

    def pull(s: kf.ImuKalmanState, params: kf.ImuKalmanParams) -> float:
        """How far a report 1 cm/s off moves the estimate's rate, m/s."""
        return kf.rate(params, s, s.depth_rate_m_s + 0.01).depth_rate_m_s - s.depth_rate_m_s

    memory, forgetful = kf.ImuKalmanParams(rate_memory_s=10.0), kf.ImuKalmanParams(rate_memory_s=0.0)
    just_stopped = stop_then_rest(memory, 0.0)
    assert just_stopped.depth_rate_m_s == pytest.approx(0.0, abs=1e-9)
    assert just_stopped.recent_speed_m_s == pytest.approx(0.3 * math.exp(-0.01), rel=1e-6)
    assert stop_then_rest(forgetful, 0.0).recent_speed_m_s == pytest.approx(0.0, abs=1e-9)
    assert pull(just_stopped, memory) < 0.05 * pull(stop_then_rest(forgetful, 0.0), forgetful)
    later = stop_then_rest(memory, 60.0)
    assert later.recent_speed_m_s == pytest.approx(0.3 * math.exp(-6.01), rel=1e-3)
    assert pull(later, memory) == pytest.approx(pull(stop_then_rest(forgetful, 60.0), forgetful), rel=0.1)
