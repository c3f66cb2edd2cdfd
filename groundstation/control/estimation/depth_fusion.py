"""Depth and depth rate from the depth sensor fused with the vehicle's own vertical-speed estimate.

Why: ArduSub reads its depth sensor at 10 Hz, ~2 cm noise per reading in
the shipped SITL; differentiating that alone gave a depth-rate estimate with
0.39 m/s standard deviation, so the PD/RPD derivative term (eqs. 9, 27) alone
swung the heave force by 20 N. The vehicle's EKF fuses its IMU with the same
sensor and reports its vertical speed (MAVLink LOCAL_POSITION_NED ``vz``, or
GLOBAL_POSITION_INT ``vz``) at 50 Hz with millimetres per second of noise.

``fused`` is a complementary filter in the vehicle's own time: the depth
rate is the vehicle's report as it is (no filtering, so no added lag for
the derivative terms), the depth is that rate integrated (trapezoid between
reports) and pulled towards each depth reading with the time constant
``depth_time_constant_s``::

    z_hat(t) = z_hat(t0) + int v dt,     v = the vehicle's newest rate
    on a reading z_m taken at t_m:  z_hat += (z_m + v (t - t_m) - z_hat) * min(1, dt_m / tau)

(dt_m the time since the previous reading; a reading older than the state
is brought forward along the rate). It is the steady-state Kalman filter of
z' = v_meas + w for readings much noisier than the rate: a long tau averages
the 10 Hz, ~2 cm readings (sd / sqrt(2 tau f)) while the rate keeps fast
motion. A single-model Kalman filter (z, z_dot) cannot do both: a small
process noise that smooths the depth also low-passes the rate, and the
lagging rate made the closed loop oscillate at 1-3 Hz on the firmware.

``DepthFusion`` is what the control loop holds. It runs the depth-only
estimator of ``control.estimation.depth_rate`` (its behaviour unchanged when the vehicle
reports no rate: the zenoh simulator) and, while fresh vehicle rates come
(``Telemetry.vehicle_depth_rate_m_s``), the fused filter, whose estimate it
then reports. ``mode = "depth_only"`` ignores vehicle rates. ``mode = "model"``
runs the model-based Kalman filter of ``control.estimation.heave_kalman`` instead (the
heave force the loop applied at the previous tick drives its prediction; the
depth readings and, while fresh, the vehicle's rates correct it); it needs the
preset's heave model (``heave``) and works with or without vehicle rates.
``mode = "imu"`` runs the IMU-aided Kalman filter of ``control.estimation.imu_depth_kalman``
while fresh IMU samples come (``Telemetry.imu_velocity_down_m_s``), with the
vehicle's rate as a further, loosely weighted measurement, and the mode
"auto" estimate otherwise (the zenoh simulator sends no IMU; the MAVLink link
integrates ArduSub's HIGHRES_IMU, and our simulator's MAVLink face sends it).

Units: m (depth, positive down), m/s, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

from groundstation.control.estimation import imu_depth_kalman as imu_kf
from groundstation.control.estimation.depth_rate import DepthRateEstimator, DifferentiatorParams, DiffState
from groundstation.control.estimation.heave_kalman import HeaveKalman, HeaveKalmanParams
from groundstation.control.estimation.imu_depth_kalman import ImuKalmanParams, ImuKalmanState
from groundstation.control.estimation.settling import SpeedAgreement
from groundstation.core.model import HeaveParams
from groundstation.core.types import Telemetry

FusionMode = Literal["auto", "depth_only", "model", "imu"]
FUSION_MODES = ("auto", "depth_only", "model", "imu")


@dataclass(frozen=True, slots=True)
class FusionParams:
    """Parameters of the fused estimate.

    Attributes:
        mode: "auto" (fuse the vehicle's rate when it reports one: the complementary
            filter), "depth_only", or "model" (``heave_kalman``: the applied force,
            the depth readings and the vehicle's rate), or "imu" (``imu_depth_kalman``:
            the IMU, the depth readings and the vehicle's rate; "auto" without an IMU).
        depth_time_constant_s: tau, how slowly the depth follows the readings, s.
        rate_timeout_s: a vehicle rate older (vehicle time) than this relative to
            the newest depth reading is not used; the depth-only estimate takes over.
        kalman: the model-based filter's noise model (mode "model").
        imu: the IMU-aided filter's noise model (mode "imu").
    """

    mode: FusionMode = "auto"
    depth_time_constant_s: float = 3.0
    rate_timeout_s: float = 0.5
    kalman: HeaveKalmanParams = HeaveKalmanParams()
    imu: ImuKalmanParams = ImuKalmanParams()

    def __post_init__(self) -> None:
        if self.mode not in FUSION_MODES:
            raise ValueError(f"fusion mode must be {'|'.join(FUSION_MODES)}, got {self.mode!r}")
        for name in ("depth_time_constant_s", "rate_timeout_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"fusion {name} must be finite and > 0, got {value}")


class FusedState(NamedTuple):
    """Estimate at vehicle time ``t_s``: depth, the rate in use, and the last depth reading's time."""

    depth_m: float
    depth_rate_m_s: float
    t_s: float
    reading_t_s: float


def initial_fused(depth_m: float, rate_m_s: float, t_s: float) -> FusedState:
    """State from a depth estimate and a first rate at ``t_s``."""
    return FusedState(depth_m, rate_m_s, t_s, t_s)


def fuse_rate(s: FusedState, rate_m_s: float, stamp_s: float) -> FusedState:
    """A new rate report at ``stamp_s``: integrate to it (trapezoid), then use it (older ones: kept as is)."""
    h = stamp_s - s.t_s
    if h <= 0.0:
        return s._replace(depth_rate_m_s=rate_m_s)
    return FusedState(s.depth_m + 0.5 * h * (s.depth_rate_m_s + rate_m_s), rate_m_s, stamp_s, s.reading_t_s)


def fuse_depth(p: FusionParams, s: FusedState, depth_m: float, stamp_s: float) -> FusedState:
    """A depth reading taken at ``stamp_s``: pull the estimate towards it (time constant tau)."""
    if stamp_s > s.t_s:
        s = s._replace(depth_m=s.depth_m + (stamp_s - s.t_s) * s.depth_rate_m_s, t_s=stamp_s)
    aligned = depth_m + (s.t_s - stamp_s) * s.depth_rate_m_s
    weight = min(1.0, max(0.0, stamp_s - s.reading_t_s) / p.depth_time_constant_s)
    return s._replace(depth_m=s.depth_m + weight * (aligned - s.depth_m), reading_t_s=max(s.reading_t_s, stamp_s))


class DepthFusion:
    """The loop's depth / depth-rate estimate from each telemetry sample (``observe``).

    Keeps the ``DepthRateEstimator`` interface the loop and status read
    (``depth_m``, ``depth_rate_m_s``, ``reset``, ``params``).

    Args:
        params: the depth-only estimator's parameters (``differentiator``).
        fusion: the fused filter's parameters.
        heave: the nominal heave model (needed by mode "model").

    Raises:
        ValueError: mode "model" without a heave model.
    """

    def __init__(
        self,
        params: DifferentiatorParams | None = None,
        fusion: FusionParams | None = None,
        heave: HeaveParams | None = None,
    ) -> None:
        self.depth_only = DepthRateEstimator(params)
        self.params = self.depth_only.params
        self.fusion = fusion if fusion is not None else FusionParams()
        if self.fusion.mode == "model" and heave is None:
            raise ValueError("fusion mode 'model' needs the vehicle's heave model")
        self.kalman = HeaveKalman(self.fusion.kalman, heave) if self.fusion.mode == "model" and heave else None
        self.fused: FusedState | None = None
        self._depth_stamp = math.nan
        self._rate_stamp = math.nan
        self.using_vehicle_rate = False
        self.imu_state: ImuKalmanState | None = None
        self._imu_v = (math.nan, math.nan)  # (integrated velocity, stamp) of the last IMU sample taken
        self.using_imu = False
        self.agreement = SpeedAgreement()
        """The vehicle's speed is fused only once it agrees with the depth readings (``settling``)."""

    @property
    def state(self) -> DiffState | None:
        """The depth-only estimator's state (for diagnostics)."""
        return self.depth_only.state

    def reset(self, depth_m: float, rate_m_s: float = 0.0) -> None:
        """Re-initialise at ``depth_m`` with ``rate_m_s`` (the fused filter restarts on the next rate)."""
        self.depth_only.reset(depth_m, rate_m_s)
        self.fused, self.using_vehicle_rate = None, False
        self.imu_state, self._imu_v, self.using_imu = None, (math.nan, math.nan), False
        if self.kalman is not None:
            self.kalman.reset()

    def observe(self, t: Telemetry, applied_heave_n: float = 0.0) -> None:
        """Take the new readings of one sample, each once, in its own stamps.

        Args:
            t: the sample.
            applied_heave_n: the earth heave force the loop applied since the previous
                sample, N (+ down); only mode "model" uses it.
        """
        new_depth = t.depth_stamp_s != self._depth_stamp
        if new_depth:
            if math.isnan(self._depth_stamp) or t.depth_stamp_s < self._depth_stamp:
                self.reset(t.depth_m)  # first sample, or a restarted vehicle clock
                self._rate_stamp = math.nan
            else:
                self.depth_only.update(t.depth_m, t.depth_stamp_s - self._depth_stamp)
            self._depth_stamp = t.depth_stamp_s
        rate, rate_stamp = t.vehicle_depth_rate_m_s, t.vehicle_depth_rate_stamp_s
        if self.fusion.mode != "depth_only" and math.isfinite(rate) and math.isfinite(rate_stamp):
            self.agreement.note_speed(rate, rate_stamp)  # trusted once it agrees with the readings
            if new_depth:
                self.agreement.note_reading(t.depth_m, t.depth_stamp_s)
        elif self.agreement.seen:
            self.agreement.reset()
        fresh = (
            self.fusion.mode != "depth_only"
            and math.isfinite(rate)
            and math.isfinite(rate_stamp)
            and abs(self._depth_stamp - rate_stamp) < self.fusion.rate_timeout_s
            and self.agreement.agreed
        )
        if self.kalman is not None:
            self._observe_model(t, new_depth, fresh, applied_heave_n)
            return
        if self.fusion.mode == "imu" and self._observe_imu(t, new_depth, fresh):
            return
        if not fresh:
            self.fused, self.using_vehicle_rate = None, False
            return
        if self.fused is None:
            self.fused = initial_fused(self.depth_only.depth_m, rate, rate_stamp)
        elif new_depth:
            self.fused = fuse_depth(self.fusion, self.fused, t.depth_m, t.depth_stamp_s)
        if rate_stamp != self._rate_stamp:
            self.fused = fuse_rate(self.fused, rate, rate_stamp)
            self._rate_stamp = rate_stamp
        self.using_vehicle_rate = True

    def _observe_imu(self, t: Telemetry, new_depth: bool, fresh: bool) -> bool:
        """Mode "imu": the IMU-aided filter takes the sample; False (not used) without fresh IMU samples."""
        p = self.fusion.imu
        v, stamp = t.imu_velocity_down_m_s, t.imu_stamp_s
        if not (
            math.isfinite(v) and math.isfinite(stamp) and abs(stamp - self._depth_stamp) < self.fusion.rate_timeout_s
        ):
            self.imu_state, self._imu_v, self.using_imu = None, (math.nan, math.nan), False
            return False
        s = self.imu_state
        if s is None:
            rate = t.vehicle_depth_rate_m_s if fresh else self.depth_only.depth_rate_m_s
            s = imu_kf.start(p, self.depth_only.depth_m, rate if math.isfinite(rate) else 0.0, stamp)
            new_depth = False  # the start took this reading
        elif stamp != self._imu_v[1]:
            v0, t0 = self._imu_v
            gap = stamp - t0 > p.imu_gap_s or not math.isfinite(v0)
            s = imu_kf.predict(p, s, 0.0 if gap else v - v0, stamp, imu_kf.NO_IMU_ACCEL_PSD if gap else p.accel_psd)
        self._imu_v = (v, stamp)
        if new_depth:
            s = imu_kf.depth(p, s, t.depth_m, t.depth_stamp_s)
        if fresh and t.vehicle_depth_rate_stamp_s != self._rate_stamp:
            s = imu_kf.rate(p, s, t.vehicle_depth_rate_m_s)
            self._rate_stamp = t.vehicle_depth_rate_stamp_s
        self.imu_state, self.using_imu, self.using_vehicle_rate = s, True, fresh
        return True

    def _observe_model(self, t: Telemetry, new_depth: bool, fresh: bool, force_n: float) -> None:
        """Mode "model": the Kalman filter of ``heave_kalman`` takes the sample's new readings."""
        kf = self.kalman
        assert kf is not None
        rate, rate_stamp = t.vehicle_depth_rate_m_s, t.vehicle_depth_rate_stamp_s
        kf.with_rate = fresh
        if kf.state is None:
            kf.start(t.depth_m, rate if fresh else 0.0, t.depth_stamp_s)
            new_depth = False  # the start took this reading
        if new_depth:
            kf.depth(t.depth_m, t.depth_stamp_s, force_n)
        if fresh and rate_stamp != self._rate_stamp:
            kf.rate(rate, rate_stamp, force_n)
            self._rate_stamp = rate_stamp
        self.using_vehicle_rate = fresh

    def estimate(self) -> tuple[float, float, float, bool]:
        """(``depth_m``, ``depth_rate_m_s``, ``estimate_t_s``, ``is_fused``) read at once (the loop reads
        them every tick): from the model filter, the IMU filter, the fused rate or the depth alone."""
        kalman = self.kalman
        if kalman is not None and kalman.state is not None:
            k = kalman.state
            return k.depth_m, k.depth_rate_m_s, k.t_s, True
        if self.using_imu and self.imu_state is not None:
            i = self.imu_state
            return i.depth_m, i.depth_rate_m_s, i.t_s, True
        fused = self.fused
        if fused is not None:
            return fused.depth_m, fused.depth_rate_m_s, fused.t_s, True
        d = self.depth_only
        return d.depth_m, d.depth_rate_m_s, self._depth_stamp, self.using_imu

    @property
    def depth_m(self) -> float:
        """Current depth estimate, m (NaN before the first sample)."""
        return self.estimate()[0]

    def readiness(self) -> str | None:
        """What the estimate's inputs wait for (one line), or None: the IMU filter's bias known to
        ``ImuKalmanParams.ready_bias_sd``; a vehicle speed that has not yet agreed with the depth
        readings (``settling.SpeedAgreement``) is not fused meanwhile."""
        if self.fusion.mode == "depth_only":
            return None
        imu = self.imu_state
        if self.using_imu and imu is not None and imu.bias_sd_m_s2 > self.fusion.imu.ready_bias_sd:
            return (
                f"the depth estimate's IMU bias (known to {1000.0 * imu.bias_sd_m_s2:.1f} mm/s^2, "
                f"at most {1000.0 * self.fusion.imu.ready_bias_sd:g})"
            )
        if self.agreement.agreed or not self.agreement.seen:
            return None
        return self.agreement.problem()

    @property
    def is_fused(self) -> bool:
        """The estimate leans on more than the depth readings (the vehicle's speed, its IMU, the model)."""
        return self.estimate()[3]

    @property
    def estimate_t_s(self) -> float:
        """The vehicle time the estimate is at, s (the newest rate or IMU stamp fused; else the depth's)."""
        return self.estimate()[2]

    @property
    def depth_rate_m_s(self) -> float:
        """Current depth-rate estimate, m/s (NaN before the first sample)."""
        return self.estimate()[1]


def fusion_params(values: dict[str, object]) -> FusionParams:
    """FusionParams from flat KEY=VALUE settings: ``mode``, FusionParams' own numbers, and the
    model filter's (``heave_kalman.HeaveKalmanParams`` fields, e.g. ``force_psd``) and the
    IMU filter's (``imu_depth_kalman.ImuKalmanParams`` fields prefixed ``imu_``, e.g. ``imu_accel_psd``).

    Raises:
        ValueError: an unknown key or a refused value (naming it).
    """
    own = {"mode", "depth_time_constant_s", "rate_timeout_s"}
    kalman_keys = set(HeaveKalmanParams.__dataclass_fields__)
    imu_keys = {f"imu_{k}" for k in ImuKalmanParams.__dataclass_fields__}
    top: dict[str, object] = {}
    kalman: dict[str, float] = {}
    imu: dict[str, float] = {}
    for key, value in values.items():
        if key in own:
            top[key] = value if key == "mode" else float(value)  # type: ignore[arg-type]
        elif key in kalman_keys:
            kalman[key] = float(value)  # type: ignore[arg-type]
        elif key in imu_keys:
            imu[key.removeprefix("imu_")] = float(value)  # type: ignore[arg-type]
        else:
            raise ValueError(f"fusion key {key!r}: expected one of {', '.join(sorted(own | kalman_keys | imu_keys))}")
    return FusionParams(**top, kalman=HeaveKalmanParams(**kalman), imu=ImuKalmanParams(**imu))  # type: ignore[arg-type]


def fusion_from_items(items: list[str]) -> FusionParams:
    """FusionParams from command-line items ``["mode=model", "force_psd=0.5"]`` (``fusion_params``).

    Raises:
        ValueError: not KEY=VALUE, an unknown key, a value that is not a number, or a refused one.
    """
    values: dict[str, object] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"{item!r}: expected KEY=VALUE")
        key, value = key.strip(), value.strip()
        if key != "mode":
            try:
                values[key] = float(value)
            except ValueError:
                raise ValueError(f"fusion {key}: must be a number, got {value!r}") from None
        else:
            values[key] = value
    return fusion_params(values)
