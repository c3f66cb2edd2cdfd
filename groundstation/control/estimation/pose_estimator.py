"""The loop's state estimate: the pose and its rate from each accepted telemetry sample (the "estimate" stage).

* Depth and its rate: ``depth_fusion.DepthFusion``: the depth samples fused
  once each, in the sensor's own time stamps (irregular or missing samples are
  exact; a stamp that goes backwards restarts it), and the vehicle's own
  vertical speed while it reports one (ArduSub's EKF).
* Whether it can be trusted yet (``readiness``): a fused depth estimate must
  agree with the depth readings (``settling.SettlingMonitor``) before an arm
  request is granted.
* Attitude from the vehicle's AHRS (roll, pitch, yaw of the newest sample).
  Yaw is made continuous (``frames.unwrap``: each sample the short way from the
  previous one), so the observer's sigma = eta_dot + Lambda eta (eq. 20) never
  jumps by 2 pi Lambda when the heading crosses +-180 deg; errors, displays and
  logs wrap it again.
* Angle rates from the gyro: Theta_dot = T(Theta) [p, q, r] (eq. 1).
* x, y and their rates from a position source when the telemetry carries a
  fix (DVL / USBL-like, MAVLink LOCAL_POSITION_NED): the same constant-
  acceleration Kalman filter as depth, per axis, with the fix's noise, fused in
  the fix's own stamps and extrapolated to the newest sample's time (a fix is
  late and slow: 5-10 Hz, ~0.1 s). Without a fix for ``position_timeout_s``
  (vehicle time), or with none at all, x and y are NaN.

Units SI, NED (z depth positive down), angles rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from groundstation.control.estimation.depth_fusion import DepthFusion, FusionParams
from groundstation.control.estimation.depth_rate import DepthRateEstimator, DifferentiatorParams, predict_mean
from groundstation.control.estimation.settling import SettlingMonitor
from groundstation.control.interface import NAN6, PoseMeasurement
from groundstation.core import frames
from groundstation.core.model import HeaveParams
from groundstation.core.types import Telemetry

IMU_GAP_S = 0.25
"""Two IMU integrals further apart than this give no acceleration (the link does not integrate across it)."""

POSITION_FILTER = DifferentiatorParams(
    jerk_psd_m2_s5=0.02, meas_noise_m=0.02, initial_rate_std_m_s=0.05, initial_accel_std_m_s2=0.05
)
"""Kalman settings for a position fix: 2 cm noise, a slow vehicle (a white-jerk PSD 25x below depth's)."""


@dataclass(frozen=True, slots=True)
class PositionConfig:
    """How x, y are estimated from a position fix.

    Attributes:
        filter: the per-axis Kalman filter (``estimator.DifferentiatorParams``).
        timeout_s: x, y become unknown when the newest fix is older than this (vehicle time), s.
    """

    filter: DifferentiatorParams = field(default_factory=lambda: POSITION_FILTER)
    timeout_s: float = 1.0


class PoseEstimator:
    """Fed with every accepted telemetry sample; ``measurement()`` is what the controller sees.

    Args:
        params: the depth-rate estimator's parameters.
        fusion: fusing the vehicle's own depth rate (``depth_fusion.FusionParams``).
        position: the position filter's settings.
        heave: the nominal heave model (the depth fusion's mode "model" needs it).
    """

    __slots__ = (
        "depth",
        "position",
        "_roll_rad",
        "_pitch_rad",
        "_yaw_rad",
        "_rates",
        "_north",
        "_east",
        "_fix_stamp_s",
        "_now_s",
        "_imu",
        "_accel",
        "settling",
    )

    def __init__(
        self,
        params: DifferentiatorParams | None = None,
        fusion: FusionParams | None = None,
        position: PositionConfig | None = None,
        heave: HeaveParams | None = None,
    ) -> None:
        self.depth = DepthFusion(params, fusion, heave)
        self.position = position or PositionConfig()
        self._north = DepthRateEstimator(self.position.filter)
        self._east = DepthRateEstimator(self.position.filter)
        self._fix_stamp_s = self._now_s = math.nan
        self._roll_rad = self._pitch_rad = 0.0
        self._yaw_rad = math.nan
        self._rates = (0.0, 0.0, 0.0)
        self._imu: tuple[float, float, float, float] | None = None  # (v_n, v_e, v_d, stamp) of the last sample
        self._accel: tuple[float, ...] = NAN6
        self.settling = SettlingMonitor()
        """How far the depth readings are from the fused depth estimate (``readiness``)."""

    def update(self, t: Telemetry, applied_heave_n: float = 0.0) -> None:
        """Take one accepted sample; ``applied_heave_n``: the earth heave force applied since the
        previous one, N (the model-based depth filter's input)."""
        self._roll_rad, self._pitch_rad = t.roll_rad, t.pitch_rad
        self._yaw_rad = t.yaw_rad if math.isnan(self._yaw_rad) else frames.unwrap(self._yaw_rad, t.yaw_rad)
        self._rates = frames.euler_rates(
            t.roll_rad, t.pitch_rad, t.roll_rate_rad_s, t.pitch_rate_rad_s, t.yaw_rate_rad_s
        )
        self._now_s = max(t.depth_stamp_s, t.attitude_stamp_s) if math.isfinite(t.attitude_stamp_s) else t.depth_stamp_s
        if t.has_position() and math.isfinite(t.position_stamp_s) and t.position_stamp_s != self._fix_stamp_s:
            self._fuse_fix(t.north_m, t.east_m, t.position_stamp_s)
        self._take_imu(t)
        self.depth.observe(t, applied_heave_n)
        self.settling.note(t.depth_m, t.depth_stamp_s, *self.depth.estimate())

    def _take_imu(self, t: Telemetry) -> None:
        """The mean earth-frame acceleration since the previous sample: the IMU integral's change over
        its stamps' interval (NaN without an accelerometer, across a gap, or without a new IMU sample)."""
        if not t.has_accelerometer():
            self._imu, self._accel = None, NAN6
            return
        now = (t.imu_velocity_north_m_s, t.imu_velocity_east_m_s, t.imu_velocity_down_m_s, t.imu_stamp_s)
        last, self._imu = self._imu, now
        dt = now[3] - last[3] if last is not None else 0.0
        if last is None or not 0.0 < dt <= IMU_GAP_S:
            if last is None or dt != 0.0:
                self._accel = NAN6
            return
        self._accel = (
            (now[0] - last[0]) / dt,
            (now[1] - last[1]) / dt,
            (now[2] - last[2]) / dt,
            math.nan,
            math.nan,
            math.nan,
        )

    def readiness(self) -> str | None:
        """What the depth estimate still waits for before a dive may rely on it (one line), or None:
        a first sample, a vehicle speed that agrees with the depth readings (until then it is not fused),
        and a fused estimate that agrees with them (``settling``)."""
        if math.isnan(self.depth.depth_m):
            return "a depth reading"
        return self.depth.readiness() or self.settling.problem(self.depth.is_fused)

    def _fuse_fix(self, north_m: float, east_m: float, stamp_s: float) -> None:
        if math.isnan(self._fix_stamp_s) or stamp_s < self._fix_stamp_s:
            self._north.reset(north_m)
            self._east.reset(east_m)
        else:
            dt = stamp_s - self._fix_stamp_s
            self._north.update(north_m, dt)
            self._east.update(east_m, dt)
        self._fix_stamp_s = stamp_s

    @property
    def attitude(self) -> tuple[float, float]:
        """(roll, pitch) of the newest sample, rad (level before the first)."""
        return self._roll_rad, self._pitch_rad

    @property
    def has_position(self) -> bool:
        """A fix arrived within ``position.timeout_s`` of the newest sample (vehicle time)."""
        age = self._now_s - self._fix_stamp_s
        return age <= self.position.timeout_s  # False for NaN

    def _horizontal(self) -> tuple[float, float, float, float]:
        """(x, y, x_dot, y_dot) extrapolated to the newest sample's time, or NaN without a fresh fix."""
        if not self.has_position:
            return math.nan, math.nan, math.nan, math.nan
        ahead = max(self._now_s - self._fix_stamp_s, 0.0)
        north, east = self._north, self._east
        assert north.state is not None and east.state is not None
        x, xd = predict_mean(north.params, north.state, ahead)
        y, yd = predict_mean(east.params, east.state, ahead)
        return x, y, xd, yd

    def measurement(self) -> PoseMeasurement:
        """The estimate as a controller sees it (NaN where there is no source yet)."""
        x, y, xd, yd = self._horizontal()
        z, zd, _, _ = self.depth.estimate()
        return PoseMeasurement(
            (x, y, z, self._roll_rad, self._pitch_rad, self._yaw_rad), (xd, yd, zd, *self._rates), self._accel
        )
