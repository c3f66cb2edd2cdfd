"""What the simulator's MAVLink face streams, and when, the way ArduSub 4.7 does (measured on its SITL).

- Default streams before anyone asks (ArduSub's stream rates on its
  ground-station port): ATTITUDE 10 Hz, SCALED_PRESSURE2 2 Hz, VFR_HUD 10 Hz
  (simulated time); HEARTBEAT 1 Hz and SYS_STATUS 2 Hz (wall time).
  ``MAV_CMD_SET_MESSAGE_INTERVAL`` changes one (0 = its default, -1 = off).
- The depth sensor is *read* at 10 Hz (``reading_hz``; ArduSub reads its
  barometer at 10 Hz): SCALED_PRESSURE2 goes out at whatever rate is asked,
  repeating the last reading between reads, as the firmware does.
- The EKF's vertical speed: VFR_HUD ``climb`` (float, up) and
  GLOBAL_POSITION_INT ``vz`` (cm/s, truncated toward zero like ArduPilot's
  int16 cast) and ``relative_alt`` (mm), from the simulator's true vertical
  speed (a perfect EKF). LOCAL_POSITION_NED is not sent: ArduSub sends it
  only once the EKF has an origin, which a BlueROV2 without GPS lacks.
- HIGHRES_IMU (only when asked, as ArduSub): the accelerometer's specific
  force in body axes, the newest sample of the scenario's accelerometer
  (``sim_vehicle.accelerometer``, with its noise, biases, vibration and lever
  arm) that the telemetry carries; a scenario without one gets the same
  model without errors (``accelerometer.specific_force`` on the true state,
  differenced between consecutive samples); gyro from the body rates.
- EKF_STATUS_REPORT (3 Hz by default, as ArduSub 4.7 SITL sends it) with the
  firmware's start-up sequence in simulated time since the face's first
  sample (``EkfTimeline``): flags 0x400 (``EKF_UNINITIALIZED``) while its EKF
  starts, then 0 (nothing valid yet), then 0xA7 (attitude, horizontal and
  vertical velocity, absolute vertical position, constant-position mode: what
  the firmware reports once converged, without GPS), with the variances of
  that state as measured. The ground station uses the vehicle's vertical
  speed only once the flags say it is valid.

``FaceStreams`` is plain bookkeeping (time passed in); the face sends.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from drivers.mavlink import codec
from drivers.mavlink.connection import A
from groundstation.core.types import Telemetry
from sim_vehicle.accelerometer import specific_force

AT_REST = (0.0, 0.0, -codec.GRAVITY_M_S2)
"""Specific force of a level vehicle at rest, body FRD, m/s^2."""

SIM_STREAMS: dict[int, str] = {
    A.MAVLINK_MSG_ID_SCALED_PRESSURE2: "depth",
    A.MAVLINK_MSG_ID_SCALED_PRESSURE: "baro",
    A.MAVLINK_MSG_ID_ATTITUDE: "attitude",
    A.MAVLINK_MSG_ID_SCALED_IMU2: "imu",
    A.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: "servo",
    A.MAVLINK_MSG_ID_VFR_HUD: "hud",
    A.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: "global",
    A.MAVLINK_MSG_ID_EKF_STATUS_REPORT: "ekf",
    A.MAVLINK_MSG_ID_HIGHRES_IMU: "highres",
}
"""Messages sent from the simulator's samples (intervals in simulated time)."""
WALL_STREAMS: dict[int, float] = {A.MAVLINK_MSG_ID_HEARTBEAT: 1.0, A.MAVLINK_MSG_ID_SYS_STATUS: 0.5}
"""Messages sent on the wall clock, with their default intervals, s."""
DEFAULT_INTERVALS_S: dict[int, float] = {
    A.MAVLINK_MSG_ID_ATTITUDE: 0.1,
    A.MAVLINK_MSG_ID_SCALED_PRESSURE2: 0.5,
    A.MAVLINK_MSG_ID_VFR_HUD: 0.1,
    A.MAVLINK_MSG_ID_EKF_STATUS_REPORT: 1.0 / 3.0,
}
"""Simulated-time streams on by default, s (ArduSub's SRn defaults as measured on its SITL)."""
ENCLOSURE_HPA = 1000.0
DEPTH_READING_HZ = 10.0
EKF_UNINITIALIZED = 0x400
EKF_CONVERGED = A.EKF_ATTITUDE | A.EKF_VELOCITY_HORIZ | A.EKF_VELOCITY_VERT | A.EKF_POS_VERT_ABS | A.EKF_CONST_POS_MODE
"""0xA7: the flags ArduSub 4.7 SITL reports once its EKF has converged (no GPS)."""
EKF_VARIANCES = (0.0, 1e-4, 0.02, 0.02, 0.0)
"""velocity, pos_horiz, pos_vert, compass, terrain variances of a converged EKF (orders measured on the SITL:
velocity 0, horizontal 1e-4..5e-4, vertical 0.002..0.04, compass 0.002..0.1)."""


@dataclass(frozen=True, slots=True)
class EkfTimeline:
    """When the face's EKF_STATUS_REPORT flags change, s of simulated time after the first sample.

    Measured on ArduSub 4.7 SITL (EKF_STATUS_REPORT at 3 Hz, time from its first heartbeat):
    0x400 until ~4.5 s, 0 at ~5 s, 0xA7 from ~6 s on.

    Attributes:
        started_s: the filter leaves "uninitialised" (flags 0x400 -> 0).
        valid_s: the filter has converged (flags -> 0xA7); 0 with ``started_s`` 0: valid at once.
    """

    started_s: float = 4.5
    valid_s: float = 6.0

    def flags(self, since_boot_s: float) -> int:
        """The flags at ``since_boot_s`` after boot."""
        if since_boot_s < self.started_s:
            return EKF_UNINITIALIZED
        return EKF_CONVERGED if since_boot_s >= self.valid_s else 0


def earth_down_speed(truth: Any) -> float:
    """z_dot (m/s, + down) from the simulator's ground truth: third row of J(eta) nu."""
    if truth is None or not hasattr(truth, "nu"):
        return math.nan
    _, _, _, roll, pitch, _ = truth.eta
    u, v, w = truth.nu[:3]
    return -math.sin(pitch) * u + math.cos(pitch) * math.sin(roll) * v + math.cos(pitch) * math.cos(roll) * w


class FaceStreams:
    """Intervals, due times and the held depth reading of the face.

    Args:
        reading_hz: depth-sensor read rate (None: every simulator sample is a reading).
        defaults: simulated-time streams on before anyone asks, {msg id: interval s}.
    """

    def __init__(
        self, reading_hz: float | None = DEPTH_READING_HZ, defaults: Mapping[int, float] | None = None
    ) -> None:
        self.reading_period_s = 1.0 / reading_hz if reading_hz else 0.0
        self.defaults = dict(DEFAULT_INTERVALS_S if defaults is None else defaults)
        self.intervals: dict[int, float] = dict(self.defaults)
        self.wall_intervals: dict[int, float] = dict(WALL_STREAMS)
        self._next_due: dict[int, float] = {}
        self._next_wall: dict[int, float] = {}
        self._reading: tuple[float, float] | None = None  # (depth m, sim time s) of the held reading
        self._kinematics: tuple[float, Any] | None = None  # (sim time, kinematic state of the ideal model)
        self.specific_force: tuple[float, float, float] = AT_REST
        """The accelerometer's newest reading (``accelerometer``), body FRD, m/s^2."""

    def set_interval(self, msg_id: int, interval_us: float) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL semantics: -1 off, 0 default, else us. False: not streamable."""
        if msg_id in WALL_STREAMS:
            self.wall_intervals[msg_id] = WALL_STREAMS[msg_id] if interval_us <= 0 else interval_us / 1e6
            return True
        if msg_id not in SIM_STREAMS:
            return False
        if interval_us < 0 or (interval_us == 0 and msg_id not in self.defaults):
            self.intervals.pop(msg_id, None)
        else:
            self.intervals[msg_id] = self.defaults[msg_id] if interval_us == 0 else interval_us / 1e6
        self._next_due.pop(msg_id, None)
        return True

    def due(self, t_s: float) -> list[int]:
        """Simulated-time streams due at ``t_s`` (depth last: it completes a ground-station sample)."""
        out = []
        for msg_id, iv in self.intervals.items():
            if t_s + min(1e-3, iv / 4.0) >= self._next_due.get(msg_id, -math.inf):  # tolerate float drift
                nxt = self._next_due.get(msg_id, t_s) + iv
                self._next_due[msg_id] = nxt if nxt > t_s else t_s + iv
                out.append(msg_id)
        out.sort(key=lambda m: m == A.MAVLINK_MSG_ID_SCALED_PRESSURE2)
        return out

    def wall_due(self, now_s: float) -> list[int]:
        """Wall-clock streams due at ``now_s``."""
        out = []
        for msg_id, iv in self.wall_intervals.items():
            if now_s >= self._next_wall.get(msg_id, -math.inf):
                self._next_wall[msg_id] = now_s + iv
                out.append(msg_id)
        return out

    def send_wall_now(self, msg_id: int) -> None:
        """Make a wall stream due at once (e.g. a heartbeat after an arm)."""
        self._next_wall[msg_id] = -math.inf

    def accelerometer(self, truth: Any, t_s: float, t: Telemetry | None = None) -> tuple[float, float, float]:
        """The specific force at sample ``t_s`` (kept in ``specific_force``): the telemetry's accelerometer
        reading when it carries one, else the error-free model on the true state over the interval since
        the previous sample. Only while HIGHRES_IMU is streamed: otherwise nothing is computed and the
        next reading starts afresh."""
        if A.MAVLINK_MSG_ID_HIGHRES_IMU not in self.intervals:
            self._kinematics = None
            return self.specific_force
        if t is not None and t.has_accelerometer():
            self.specific_force = (t.accel_x_m_s2, t.accel_y_m_s2, t.accel_z_m_s2)
            return self.specific_force
        if truth is None or not hasattr(truth, "nu"):
            return self.specific_force
        prev = self._kinematics
        if prev is not None and not t_s > prev[0]:
            return self.specific_force
        f, state = specific_force(truth.eta, truth.nu, prev[1] if prev else None, t_s - prev[0] if prev else 0.0)
        self._kinematics = (t_s, state)
        if prev is not None:
            self.specific_force = f
        return self.specific_force

    def reading(self, t: Telemetry, t_s: float) -> float:
        """The depth the sensor last read at sim time ``t_s`` (a new read every ``reading_period_s``)."""
        held = self._reading
        if held is None or t_s - held[1] >= self.reading_period_s - 1e-9 or t_s < held[1]:
            held = self._reading = (t.depth_m, t_s)
        return held[0]


def stream_message(
    mav: Any,
    kind: str,
    t: Telemetry,
    truth: Any,
    boot_ms: int,
    depth_m: float,
    servo: tuple[int, ...],
    surface_hpa: float,
    cfg: codec.DepthConfig,
    ekf: EkfTimeline = EkfTimeline(),
    specific_force: tuple[float, float, float] = AT_REST,
) -> Any:
    """The pymavlink message of one streamed ``kind`` for a simulator sample."""
    if kind == "highres":
        fx, fy, fz = specific_force
        return mav.highres_imu_encode(
            boot_ms * 1000,
            fx,
            fy,
            fz,
            t.roll_rate_rad_s,
            t.pitch_rate_rad_s,
            t.yaw_rate_rad_s,
            0.0,
            0.0,
            0.0,
            codec.pressure_from_depth(depth_m, surface_hpa, cfg),
            0.0,
            0.0,
            15.0,
            0b1_1100_0111_1111,
        )
    if kind == "ekf":
        return mav.ekf_status_report_encode(ekf.flags(boot_ms / 1000.0), *EKF_VARIANCES)
    if kind == "depth":
        press = codec.pressure_from_depth(depth_m, surface_hpa, cfg)
        return mav.scaled_pressure2_encode(boot_ms, press, press - surface_hpa, 1500)
    if kind == "baro":
        return mav.scaled_pressure_encode(boot_ms, ENCLOSURE_HPA, 0.0, 2500)
    if kind == "attitude":
        return mav.attitude_encode(
            boot_ms, t.roll_rad, t.pitch_rad, t.yaw_rad, t.roll_rate_rad_s, t.pitch_rate_rad_s, t.yaw_rate_rad_s
        )
    if kind == "imu":
        return mav.scaled_imu2_encode(
            boot_ms,
            *codec.imu_fields(t.roll_rad, t.pitch_rad, (t.roll_rate_rad_s, t.pitch_rate_rad_s, t.yaw_rate_rad_s)),
        )
    vz = earth_down_speed(truth)
    vz = 0.0 if not math.isfinite(vz) else vz
    if kind == "hud":
        return mav.vfr_hud_encode(0.0, 0.0, int(math.degrees(t.yaw_rad)) % 360, 0, -depth_m, -vz)
    if kind == "global":
        z_true = float(truth.eta[2]) if truth is not None and hasattr(truth, "eta") else depth_m
        return mav.global_position_int_encode(
            boot_ms,
            0,
            0,
            int(-z_true * 1000),
            int(-z_true * 1000),
            0,
            0,
            int(vz * 100.0),
            int(math.degrees(t.yaw_rad) * 100) % 36000,
        )
    padded = list(servo[:16]) + [0] * (16 - min(16, len(servo)))
    return mav.servo_output_raw_encode(boot_ms * 1000 % 2**32, 0, *padded)
