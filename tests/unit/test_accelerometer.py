"""The simulated accelerometer: kinematics (gravity, lever arm), its errors, its integral, and the scenario keys."""

from __future__ import annotations

import math

import numpy as np
import pytest

from groundstation.config.load import ConfigError, load_vehicle
from groundstation.core.imu import GRAVITY_M_S2, ImuIntegral, earth_acceleration
from sim_vehicle.accelerometer import Accelerometer, specific_force
from sim_vehicle.scenario import AccelerometerConfig, load_scenario
from sim_vehicle.simulation import Simulation

LEVEL = (0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
IDEAL = {
    "sensors.accelerometer.enabled": True,
    "sensors.accelerometer.noise_density_m_s2_rt_hz": 0.0,
    "sensors.accelerometer.bias_m_s2": [0.0, 0.0, 0.0],
    "sensors.accelerometer.bias_walk_m_s2_rt_s": 0.0,
    "sensors.accelerometer.vibration_m_s2": 0.0,
    "sensors.attitude.noise_rad": 0.0,
}


def test_at_rest_it_reads_minus_g_along_the_body_down_axis_and_tilted_it_shares_it() -> None:
    f, _ = specific_force(LEVEL, (0.0,) * 6, None, 0.01)
    assert f == pytest.approx((0.0, 0.0, -GRAVITY_M_S2))
    pitch = 0.3
    f, _ = specific_force((0.0, 0.0, 1.0, 0.0, pitch, 0.0), (0.0,) * 6, None, 0.01)
    assert f == pytest.approx((GRAVITY_M_S2 * math.sin(pitch), 0.0, -GRAVITY_M_S2 * math.cos(pitch)))
    # and the earth-frame acceleration it stands for is zero at either attitude
    assert earth_acceleration(0.0, pitch, 0.7, f) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)


def test_the_velocity_change_over_the_interval_is_the_acceleration_it_measures() -> None:
    _, state = specific_force(LEVEL, (0.0,) * 6, None, 0.01)
    f, _ = specific_force(LEVEL, (0.0, 0.0, 0.02, 0.0, 0.0, 0.0), state, 0.01)
    assert f[2] == pytest.approx(2.0 - GRAVITY_M_S2)  # 0.02 m/s in 10 ms down: 2 m/s^2


def test_an_offset_sensor_feels_the_centripetal_and_tangential_terms() -> None:
    r = (0.2, 0.0, 0.0)
    spin = (0.0, 0.0, 0.0, 0.0, 0.0, 1.5)  # yaw rate 1.5 rad/s, steady
    _, state = specific_force(LEVEL, spin, None, 0.01, r)
    f, _ = specific_force(LEVEL, spin, state, 0.01, r)
    assert f[0] == pytest.approx(-(1.5**2) * 0.2)  # omega x (omega x r): towards the axis
    spin_up = (0.0, 0.0, 0.0, 0.0, 0.0, 1.5 + 0.02)  # alpha = 2 rad/s^2 about z
    f, _ = specific_force(LEVEL, spin_up, state, 0.01, r)
    assert f[1] == pytest.approx(2.0 * 0.2)  # alpha x r along +y
    assert f[0] == pytest.approx(-((1.52) ** 2) * 0.2)


def test_its_errors_have_the_configured_sizes() -> None:
    cfg = AccelerometerConfig(
        enabled=True, noise_density_m_s2_rt_hz=0.001, bias_m_s2=(0.05, 0.0, -0.02), bias_walk_m_s2_rt_s=0.0
    )
    sensor = Accelerometer(cfg, np.random.default_rng(3))
    samples = np.array([sensor.measure(LEVEL, (0.0,) * 6, 0.0) for _ in range(20000)])
    assert samples[:, 0].mean() == pytest.approx(0.05, abs=2e-4)
    assert samples[:, 2].mean() == pytest.approx(-GRAVITY_M_S2 - 0.02, abs=2e-4)
    assert samples[:, 1].std() == pytest.approx(0.001 * math.sqrt(100.0), rel=0.05)  # density x sqrt(rate)
    loud = Accelerometer(
        AccelerometerConfig(
            enabled=True,
            noise_density_m_s2_rt_hz=0.0,
            bias_walk_m_s2_rt_s=0.0,
            vibration_m_s2=0.3,
            bias_m_s2=(0.0,) * 3,
        ),
        np.random.default_rng(3),
    )
    half = np.array([loud.measure(LEVEL, (0.0,) * 6, 0.5) for _ in range(20000)])
    assert half[:, 1].std() == pytest.approx(0.15, rel=0.05)  # vibration scales with thrust
    assert np.all(np.array([loud.measure(LEVEL, (0.0,) * 6, 0.0) for _ in range(100)])[:, 1] == 0.0)


def test_the_bias_walks_as_a_random_walk() -> None:
    cfg = AccelerometerConfig(
        enabled=True, noise_density_m_s2_rt_hz=0.0, bias_m_s2=(0.0,) * 3, bias_walk_m_s2_rt_s=0.01
    )
    ends = []
    for seed in range(200):
        sensor = Accelerometer(cfg, np.random.default_rng(seed))
        for _ in range(400):  # 4 s at 100 Hz
            sensor.measure(LEVEL, (0.0,) * 6, 0.0)
        ends.append(sensor.walk[0])
    assert np.std(ends) == pytest.approx(0.01 * math.sqrt(4.0), rel=0.15)


def test_the_simulators_integral_follows_the_true_velocity_and_leaves_the_other_sensors_alone() -> None:
    params = load_vehicle("leonard")
    on = Simulation(params, load_scenario("nominal", IDEAL), seed=4, initial_depth_m=1.0)
    off = Simulation(params, load_scenario("nominal", {"sensors.attitude.noise_rad": 0.0}), seed=4, initial_depth_m=1.0)
    for sim in (on, off):
        sim.command([0.4] * sim.n_thrusters, True)
    t0 = on.telemetry(0)
    w0 = on.truth(0).nu[2]
    for _ in range(150):
        on.run(10)
        off.run(10)
    t1, w1 = on.telemetry(1), on.truth(1).nu[2]
    assert t1.has_accelerometer() and not off.telemetry(1).has_accelerometer()
    assert t1.imu_stamp_s > t0.imu_stamp_s
    # level flight (tiny attitude): the down integral's change is the true heave speed's, to a trapezoid's error
    assert t1.imu_velocity_down_m_s - t0.imu_velocity_down_m_s == pytest.approx(w1 - w0, abs=1e-3)
    assert abs(w1 - w0) > 0.01  # the vehicle did accelerate
    # the depth and attitude samples are those of the same seed without an accelerometer
    a, b = on.telemetry(2), off.telemetry(2)
    assert (a.depth_m, a.roll_rad, a.yaw_rate_rad_s) == (b.depth_m, b.roll_rad, b.yaw_rate_rad_s)


def test_the_integral_skips_a_gap_and_refuses_time_going_back() -> None:
    imu = ImuIntegral(0.25)
    assert imu.add(1.0, (0.0, 0.0, 1.0)) and imu.velocity == (0.0, 0.0, 0.0)
    assert imu.add(1.1, (0.0, 0.0, 1.0)) and imu.velocity[2] == pytest.approx(0.1)
    assert not imu.add(1.05, (0.0, 0.0, 1.0))
    assert imu.add(2.0, (0.0, 0.0, 5.0)) and imu.velocity[2] == pytest.approx(0.1)  # a gap: not integrated


@pytest.mark.parametrize(
    ("key", "value", "reason"),
    [
        ("sensors.accelerometer.rate_hz", 0.0, "rate_hz"),
        ("sensors.accelerometer.bias_m_s2", [0.0, 9.0, 0.0], r"bias_m_s2\[1\]"),
        ("sensors.accelerometer.enabled", "yes", "enabled"),
        ("sensors.accelerometer.noise", 1.0, "noise"),
    ],
)
def test_bad_accelerometer_keys_name_the_key(key: str, value: object, reason: str) -> None:
    with pytest.raises(ConfigError, match=reason):
        load_scenario("nominal", {key: value})
