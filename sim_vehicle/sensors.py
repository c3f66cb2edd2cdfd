"""Simulated sensors: pressure depth (Bar30 class), attitude / rates (AHRS class), position fix.

Each sensor samples the plant on its own schedule, counted in physics steps
(a 50 Hz sensor on a 1 kHz plant samples every 20th step, so the schedule
never drifts), draws its noise from its own seeded ``numpy`` Generator, and
publishes each sample ``latency_s`` after it was measured. A sample keeps its
measurement time as its stamp (``Telemetry.depth_stamp_s``,
``attitude_stamp_s``). Same seed and same plant trajectory give the same
samples, bit for bit.

Depth (docs/design.md §9): the absolute pressure at the sensor,
``p = p_surface + rho g max(z_sensor, 0)``, gets white noise of ``noise_m``
metres of water, is quantised to ``resolution_pa`` and is converted back to
depth with the sensor's assumed density: ``depth = (p_q - p_surface) /
(rho_assumed g)``. Out of the water it reads about zero.

Attitude: roll, pitch, yaw with white noise (yaw wrapped to [-pi, pi)); body
rates with white noise plus a constant gyro bias drawn per axis at reset.

Position (optional, ``[sensors.position] enabled = true``): the body
origin's north and east (eta x, y) with white noise of ``noise_m`` per axis,
like a DVL dead-reckoned or USBL fix; disabled, it samples nothing and adds
no events, so a scenario without it runs exactly as before.

Accelerometer (optional, ``[sensors.accelerometer] enabled = true``;
``sim_vehicle.accelerometer``): the specific force in body axes with its
errors, sampled at its own rate; each published sample is rotated to the
earth frame with the newest published attitude and integrated
(``core.imu.ImuIntegral``, as the MAVLink link integrates HIGHRES_IMU), so a
telemetry record carries the newest sample and the running integral however
many samples fell between two records. Its samples publish no record of
their own; disabled, it samples nothing and adds no events.

At reset every sensor is primed with one sample of the initial state,
available at once, so a client has a finite first sample.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from groundstation.core.frames import rotation_matrix, ssa
from groundstation.core.imu import ImuIntegral, Vec3, earth_acceleration
from sim_vehicle.accelerometer import Accelerometer
from sim_vehicle.scenario import (
    GRAVITY_M_S2,
    AccelerometerConfig,
    AttitudeSensorConfig,
    DepthSensorConfig,
    PositionSensorConfig,
)

IMU_GAP_S = 0.25
"""Accelerometer samples further apart than this are not integrated across (as the MAVLink link)."""


@dataclass(frozen=True, slots=True)
class DepthSample:
    """One depth measurement: value (m, positive down) and measurement time (s)."""

    depth_m: float
    stamp_s: float


@dataclass(frozen=True, slots=True)
class AttitudeSample:
    """One attitude measurement (rad, rad/s) and its measurement time (s)."""

    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    roll_rate_rad_s: float
    pitch_rate_rad_s: float
    yaw_rate_rad_s: float
    stamp_s: float


@dataclass(frozen=True, slots=True)
class AccelSample:
    """One accelerometer sample: specific force, body FRD (m/s^2), and its measurement time (s)."""

    x_m_s2: float
    y_m_s2: float
    z_m_s2: float
    stamp_s: float


@dataclass(frozen=True, slots=True)
class PositionSample:
    """One horizontal position fix: north, east (m, NED) and measurement time (s)."""

    north_m: float
    east_m: float
    stamp_s: float


def _period_steps(rate_hz: float, dt_s: float) -> int:
    return max(1, int(round(1.0 / (rate_hz * dt_s))))


class Sensors:
    """Depth, attitude and (optional) position sensors on the physics-step timeline.

    Args:
        depth: depth sensor settings.
        attitude: attitude sensor settings.
        physics_dt_s: the plant's step, s.
        seed: seeds independent generators (one per sensor).
        position: position sensor settings (None or disabled: no position fix).
        accelerometer: accelerometer settings (None or disabled: none).
    """

    def __init__(
        self,
        depth: DepthSensorConfig,
        attitude: AttitudeSensorConfig,
        physics_dt_s: float,
        seed: int = 0,
        position: PositionSensorConfig | None = None,
        accelerometer: AccelerometerConfig | None = None,
    ) -> None:
        self.depth_cfg = depth
        self.accel_cfg = accelerometer if accelerometer is not None and accelerometer.enabled else None
        acc = self.accel_cfg
        self.accel_period_steps = _period_steps(acc.rate_hz, physics_dt_s) if acc else 0
        self._acc_delay = int(round(acc.latency_s / physics_dt_s)) if acc else 0
        self.attitude_cfg = attitude
        self.position_cfg = position if position is not None and position.enabled else None
        self.dt_s = physics_dt_s
        self.depth_period_steps = _period_steps(depth.rate_hz, physics_dt_s)
        self.attitude_period_steps = _period_steps(attitude.rate_hz, physics_dt_s)
        self._depth_delay = int(round(depth.latency_s / physics_dt_s))
        self._att_delay = int(round(attitude.latency_s / physics_dt_s))
        pos = self.position_cfg
        self.position_period_steps = _period_steps(pos.rate_hz, physics_dt_s) if pos else 0
        self._pos_delay = int(round(pos.latency_s / physics_dt_s)) if pos else 0
        self._rho_g = depth.water_density_kg_m3 * GRAVITY_M_S2
        self._rho_g_assumed = depth.assumed_density_kg_m3 * GRAVITY_M_S2
        self._offset = tuple(depth.offset_m)
        self.reset(seed)

    def reset(
        self, seed: int, step_index: int = 0, eta: Sequence[float] | None = None, nu: Sequence[float] | None = None
    ) -> None:
        """New generators from ``seed``, new gyro bias, empty queues; primes every output."""
        # spawn(3) gives the same first two children as spawn(2): depth and attitude keep their streams
        # spawn(4) gives the same first three children as spawn(3): the accelerometer's is new
        depth_seq, att_seq, pos_seq, acc_seq = np.random.SeedSequence(int(seed)).spawn(4)
        self._rng_depth = np.random.default_rng(depth_seq)
        self._rng_att = np.random.default_rng(att_seq)
        self._rng_pos = np.random.default_rng(pos_seq)
        self.gyro_bias_rad_s = tuple((self._rng_att.standard_normal(3) * self.attitude_cfg.gyro_bias_rad_s).tolist())
        self._depth_queue: deque[tuple[int, DepthSample]] = deque()
        self._att_queue: deque[tuple[int, AttitudeSample]] = deque()
        self._pos_queue: deque[tuple[int, PositionSample]] = deque()
        eta = eta if eta is not None else [0.0] * 6
        nu = nu if nu is not None else [0.0] * 6
        t = step_index * self.dt_s
        self.depth = self._measure_depth(eta, t)
        self.attitude = self._measure_attitude(eta, nu, t)
        self.position: PositionSample | None = self._measure_position(eta, t) if self.position_cfg else None
        self._acc_queue: deque[tuple[int, AccelSample]] = deque()
        self.accel: AccelSample | None = None
        self.imu = ImuIntegral(IMU_GAP_S)
        """The published samples' earth-frame acceleration, integrated (``core.imu``)."""
        self._accelerometer = (
            Accelerometer(self.accel_cfg, np.random.default_rng(acc_seq)) if self.accel_cfg is not None else None
        )
        if self._accelerometer is not None:
            self._publish_accel(self._measure_accel(eta, nu, 0.0, t))

    def _schedules(self) -> list[tuple[int, int, deque]]:
        """(period, delay, queue) of every enabled sensor."""
        out: list[tuple[int, int, deque]] = [
            (self.depth_period_steps, self._depth_delay, self._depth_queue),
            (self.attitude_period_steps, self._att_delay, self._att_queue),
        ]
        if self.position_cfg is not None:
            out.append((self.position_period_steps, self._pos_delay, self._pos_queue))
        return out

    def _measure_accel(
        self, eta: Sequence[float], nu: Sequence[float], thrust_fraction: float, t: float
    ) -> AccelSample:
        assert self._accelerometer is not None
        fx, fy, fz = self._accelerometer.measure(eta, nu, thrust_fraction)
        return AccelSample(fx, fy, fz, t)

    def _publish_accel(self, sample: AccelSample) -> None:
        a = self.attitude
        f: Vec3 = (sample.x_m_s2, sample.y_m_s2, sample.z_m_s2)
        self.imu.add(sample.stamp_s, earth_acceleration(a.roll_rad, a.pitch_rad, a.yaw_rad, f))
        self.accel = sample

    def next_output_step(self, step_index: int) -> int:
        """The first physics step after ``step_index`` at which a new sample is published."""
        candidates = []
        for period, delay, queue in self._schedules():
            if queue:
                candidates.append(queue[0][0])
            candidates.append((step_index // period + 1) * period + delay)
        return max(step_index + 1, min(candidates))

    def next_event_step(self, step_index: int) -> int:
        """The first physics step after ``step_index`` at which ``update`` samples or publishes.

        ``update`` at any step before it changes nothing and returns False.
        """
        d, a = self.depth_period_steps, self.attitude_period_steps
        nxt = min((step_index // d + 1) * d, (step_index // a + 1) * a)
        if self._depth_queue:
            nxt = min(nxt, self._depth_queue[0][0])
        if self._att_queue:
            nxt = min(nxt, self._att_queue[0][0])
        if self.position_cfg is not None:
            nxt = min(nxt, (step_index // self.position_period_steps + 1) * self.position_period_steps)
            if self._pos_queue:
                nxt = min(nxt, self._pos_queue[0][0])
        if self.accel_cfg is not None:
            nxt = min(nxt, (step_index // self.accel_period_steps + 1) * self.accel_period_steps)
            if self._acc_queue:
                nxt = min(nxt, self._acc_queue[0][0])
        return max(nxt, step_index + 1)

    def update(self, step_index: int, eta: Sequence[float], nu: Sequence[float], thrust_fraction: float = 0.0) -> bool:
        """Sample what is due at ``step_index`` (plant state at that step) and publish what is ready.

        ``thrust_fraction``: the thrusters' mean |thrust| / capacity now (the accelerometer's vibration).

        Returns:
            True when a new depth, attitude or position sample became available.
        """
        t = step_index * self.dt_s
        if step_index % self.depth_period_steps == 0:
            self._depth_queue.append((step_index + self._depth_delay, self._measure_depth(eta, t)))
        if step_index % self.attitude_period_steps == 0:
            self._att_queue.append((step_index + self._att_delay, self._measure_attitude(eta, nu, t)))
        fresh = False
        while self._depth_queue and self._depth_queue[0][0] <= step_index:
            self.depth = self._depth_queue.popleft()[1]
            fresh = True
        while self._att_queue and self._att_queue[0][0] <= step_index:
            self.attitude = self._att_queue.popleft()[1]
            fresh = True
        if self.position_cfg is not None:
            if step_index % self.position_period_steps == 0:
                self._pos_queue.append((step_index + self._pos_delay, self._measure_position(eta, t)))
            while self._pos_queue and self._pos_queue[0][0] <= step_index:
                self.position = self._pos_queue.popleft()[1]
                fresh = True
        if self._accelerometer is not None:
            if step_index % self.accel_period_steps == 0:
                self._acc_queue.append((step_index + self._acc_delay, self._measure_accel(eta, nu, thrust_fraction, t)))
            while self._acc_queue and self._acc_queue[0][0] <= step_index:
                self._publish_accel(self._acc_queue.popleft()[1])
        return fresh

    def _sensor_depth_m(self, eta: Sequence[float]) -> float:
        if self._offset == (0.0, 0.0, 0.0):
            return float(eta[2])
        row = rotation_matrix(eta[3], eta[4], eta[5])[2]
        return float(eta[2]) + float(row @ np.asarray(self._offset))

    def _measure_depth(self, eta: Sequence[float], t: float) -> DepthSample:
        cfg = self.depth_cfg
        pressure = cfg.surface_pressure_pa + self._rho_g * max(self._sensor_depth_m(eta), 0.0)
        pressure += self._rng_depth.standard_normal() * cfg.noise_m * self._rho_g
        if cfg.resolution_pa > 0.0:
            pressure = round(pressure / cfg.resolution_pa) * cfg.resolution_pa
        return DepthSample((pressure - cfg.surface_pressure_pa) / self._rho_g_assumed, t)

    def _measure_attitude(self, eta: Sequence[float], nu: Sequence[float], t: float) -> AttitudeSample:
        cfg = self.attitude_cfg
        n0, n1, n2, n3, n4, n5 = self._rng_att.standard_normal(6).tolist()
        b0, b1, b2 = self.gyro_bias_rad_s
        na, nr = cfg.noise_rad, cfg.rate_noise_rad_s
        return AttitudeSample(
            ssa(float(eta[3]) + n0 * na),
            float(eta[4]) + n1 * na,
            ssa(float(eta[5]) + n2 * na),
            float(nu[3]) + b0 + n3 * nr,
            float(nu[4]) + b1 + n4 * nr,
            float(nu[5]) + b2 + n5 * nr,
            t,
        )

    def _measure_position(self, eta: Sequence[float], t: float) -> PositionSample:
        n0, n1 = self._rng_pos.standard_normal(2).tolist()
        noise = self.position_cfg.noise_m if self.position_cfg is not None else 0.0
        return PositionSample(float(eta[0]) + n0 * noise, float(eta[1]) + n1 * noise, t)


def depth_noise_floor_m(cfg: DepthSensorConfig) -> float:
    """Expected RMS depth error: white noise plus uniform quantisation, m."""
    q_m = cfg.resolution_pa / (cfg.assumed_density_kg_m3 * GRAVITY_M_S2)
    return math.hypot(cfg.noise_m, q_m / math.sqrt(12.0))
