"""Depth and depth rate from the depth sensor and the vehicle's IMU: a four-state Kalman filter (pure).

Why: on ArduSub the depth sensor is read at 10 Hz with ~1.2 cm of white noise
per reading (the shipped SITL); the EKF's vertical speed the complementary
filter of ``depth_fusion`` integrates carries ~3.5 mm/s of error, so that
filter cannot average the readings for longer than ~3 s and its depth is
~2 mm from the truth. The IMU measures the acceleration itself: on the SITL,
integrated twice over 10 s it stays within 0.1 mm of the true motion once a
constant bias is removed. With it the filter can average the readings for
much longer while the rate follows the motion at once (no added lag for the
derivative and observer terms, eqs. 9, 25, 27).

State x = (z, w, b, e): depth (m, down), depth rate (m/s), the bias of the
IMU's earth-down acceleration (m/s^2; on the SITL ~0.011 m/s^2 from the
accelerometer calibration offsets and scale), and the slowly varying error of
the vehicle's own vertical speed (m/s; ArduSub's EKF speed stays a few mm/s
off for seconds after a move), a first-order Gauss-Markov process of time
constant tau (``rate_error_tau_s``) and sd sigma (``rate_error_sd_m_s``).
Between IMU samples, with the measured velocity increment dv over dt
(``Telemetry.imu_velocity_down_m_s`` differences) and phi = exp(-dt / tau)::

    w+ = w + dv - b dt,   z+ = z + dt (w + w+) / 2,   b+ = b,   e+ = phi e
    F = [[1, dt, -dt^2/2, 0], [0, 1, -dt, 0], [0, 0, 1, 0], [0, 0, 0, phi]]
    Q = accel_psd [[dt^3/3, dt^2/2, 0, 0], [dt^2/2, dt, 0, 0], 0, 0] + diag(0, 0, bias_psd dt, sigma^2 (1 - phi^2))

A depth reading z_m taken at t_m <= t is brought forward along the rate
(y = z_m + (t - t_m) w - z: the reading measures z - (t - t_m) w, H = (1, -(t - t_m), 0, 0)); the
vehicle's own vertical speed, when given, measures w + e (H = (0, 1, 0, 1)) with the white variance
``rate_var + (rate_rel_sd w_r)^2``, w_r the larger of |w| and the recent speed (its peak, decaying
over ``rate_memory_s``): the EKF's speed lags a fast motion (on the SITL it was 0.1 m/s off in a dive
at 0.4 m/s). The error state takes the slow part of the EKF's error: the readings correct it over
seconds while the EKF's speed still gives the fast part of the motion, so the EKF's error becomes
neither a false bias nor a false motion. With sigma = 0 the error state stays 0 and the filter is
the three-state (z, w, b) one. Without fresh IMU samples the filter predicts with dv = 0 and the
process noise of ``no_imu_accel_psd`` (the loop then normally uses the complementary filter:
``depth_fusion``).

Units: m, m/s, m/s^2, s (vehicle time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple


@dataclass(frozen=True, slots=True)
class ImuKalmanParams:
    """Noise model of the IMU-aided filter.

    Attributes:
        depth_sd_m: standard deviation of one depth reading, m.
        accel_psd: power spectral density of the IMU's acceleration error, (m/s^2)^2 / Hz.
        bias_psd: random walk of the acceleration bias, (m/s^2)^2 / s.
        rate_var: variance of the vehicle's own vertical speed at rest, (m/s)^2 (inf: not used). On
            ArduSub's SITL, weighting it less at every speed (1e-3) spared the BlueROV2's first dive
            but cost the Heavy's buoyancy step (0.35-0.43 x ALT_HOLD at 1e-4, 0.60-0.66 x at 1e-3);
            ``rate_memory_s`` weights it less only after a move.
        rate_rel_sd: relative error of the vehicle's speed, 1 (its variance grows with the speed:
            with the larger of the present speed and the recent one, ``rate_memory_s``).
        rate_memory_s: how long a move's speed keeps inflating that variance, s: the speed's peak,
            decaying over this time constant (0, the default: the present speed only). After a move
            ArduSub's EKF speed stays a few mm/s off for seconds; replayed over ArduSub's SITL
            flights, 10 s took the estimate's error against the true depth over the 35 s after the
            first dive from 5.5-7.3 mm to 2.3-4.1 mm (five runs, both frames). Flown on the
            commissioned Heavy it took that dive from 13-20 mm of overshoot to 3-5 mm, but the
            buoyancy step 35 s later from 0.35-0.43 to 0.54-0.58 x ALT_HOLD (the memory not yet gone).
        initial_bias_sd: bias uncertainty at the start, m/s^2.
        ready_bias_sd: bias uncertainty below which a dive may rely on the estimate, m/s^2
            (``depth_fusion.DepthFusion.readiness``). The filter starts knowing nothing of the bias
            (``initial_bias_sd``) and learns it from the readings: with 10 Hz readings of 1.1 cm of
            noise, at rest, it is known to 1 mm/s^2 after about 6 s; carried through a 4 s dive,
            1 mm/s^2 is at most 8 mm of depth before the readings correct it.
        rate_error_sd_m_s: sd of the slowly varying error of the vehicle's own speed, m/s (0, the
            default: none, the three-state filter). Replayed over ArduSub's SITL flights, 5 mm/s took
            the estimate's error against the true depth over the 35 s after the first dive from
            5.5-6.4 mm to 3.7-5.3 mm (four runs, both frames), the step's unchanged. Flown on the
            commissioned frames it took the first dive to 0-3 mm of overshoot, within 1 cm after
            3.5-3.9 s (Heavy; BlueROV2 with its water set right 3.5-3.6 s, for fresh 8.4-9.0 s), but
            held the buoyancy step at 0.53-0.68 x ALT_HOLD on the Heavy (0.35-0.43 without) and
            0.45-0.60 x on the BlueROV2 (0.38-0.46): as every lower weight on the EKF's speed did, so
            it stays an option.
        rate_error_tau_s: its time constant, s.
        imu_gap_s: an IMU stamp step longer than this is a gap (no increment used across it), s.
    """

    depth_sd_m: float = 0.012
    accel_psd: float = 1e-8
    bias_psd: float = 1e-9
    rate_var: float = 1e-4
    rate_rel_sd: float = 1.0
    rate_memory_s: float = 0.0
    initial_bias_sd: float = 0.05
    ready_bias_sd: float = 0.001
    rate_error_sd_m_s: float = 0.0
    rate_error_tau_s: float = 10.0
    imu_gap_s: float = 0.25

    def __post_init__(self) -> None:
        for name in (
            "depth_sd_m",
            "accel_psd",
            "rate_var",
            "initial_bias_sd",
            "ready_bias_sd",
            "rate_error_tau_s",
            "imu_gap_s",
        ):
            value = getattr(self, name)
            if not (value > 0.0 and not math.isnan(value)):
                raise ValueError(f"imu filter {name} must be > 0, got {value}")
        for name in ("bias_psd", "rate_rel_sd", "rate_memory_s", "rate_error_sd_m_s"):
            value = getattr(self, name)
            if not (value >= 0.0 and math.isfinite(value)):
                raise ValueError(f"imu filter {name} must be finite and >= 0, got {value}")


NO_IMU_ACCEL_PSD = 1.0
"""Process noise while no IMU sample comes ((m/s^2)^2/Hz): the rate then follows the readings."""


class ImuKalmanState(NamedTuple):
    """Estimate at vehicle time ``t_s``: depth, rate, bias and the vehicle speed's error, their covariance
    (row-major 4x4 over z, w, b, e) and the recent speed (the peak of |w|, decaying over
    ``ImuKalmanParams.rate_memory_s``), m/s."""

    depth_m: float
    depth_rate_m_s: float
    bias_m_s2: float
    t_s: float
    p: tuple[float, ...]
    recent_speed_m_s: float = 0.0
    rate_error_m_s: float = 0.0

    @property
    def bias_sd_m_s2(self) -> float:
        """Standard deviation of the bias estimate, m/s^2."""
        return math.sqrt(max(self.p[10], 0.0))


def start(p: ImuKalmanParams, depth_m: float, rate_m_s: float, t_s: float) -> ImuKalmanState:
    """State on the first reading: the reading's depth, the given rate, no bias, no speed error (its
    stationary variance)."""
    p0 = [0.0] * 16
    p0[0], p0[5], p0[10], p0[15] = p.depth_sd_m**2, 0.25, p.initial_bias_sd**2, p.rate_error_sd_m_s**2
    return ImuKalmanState(depth_m, rate_m_s, 0.0, t_s, tuple(p0), abs(rate_m_s))


def predict(p: ImuKalmanParams, s: ImuKalmanState, dv_m_s: float, t_s: float, accel_psd: float) -> ImuKalmanState:
    """Advance to ``t_s`` with the IMU's velocity increment ``dv_m_s`` over the interval."""
    dt = t_s - s.t_s
    if dt <= 0.0:
        return s
    z, w, b = s.depth_m, s.depth_rate_m_s, s.bias_m_s2
    w_new = w + dv_m_s - b * dt
    z_new = z + 0.5 * dt * (w + w_new)
    p00, p01, p02, p03, _, p11, p12, p13, _, _, p22, p23, _, _, _, p33 = s.p
    h = -0.5 * dt * dt
    # F P F^T, F = [[1, dt, h, 0], [0, 1, -dt, 0], [0, 0, 1, 0], [0, 0, 0, phi]]
    a00 = p00 + dt * p01 + h * p02
    a01 = p01 + dt * p11 + h * p12
    a02 = p02 + dt * p12 + h * p22
    a11 = p11 - dt * p12
    a12 = p12 - dt * p22
    n00 = a00 + dt * a01 + h * a02
    n01 = a01 - dt * a02
    n11 = a11 - dt * a12
    q = accel_psd
    n00 += q * dt**3 / 3.0
    n01 += q * dt * dt / 2.0
    n11 += q * dt
    n22 = p22 + p.bias_psd * dt
    sd_e = p.rate_error_sd_m_s
    if sd_e > 0.0:
        phi = math.exp(-dt / p.rate_error_tau_s)
        n03 = phi * (p03 + dt * p13 + h * p23)
        n13 = phi * (p13 - dt * p23)
        n23 = phi * p23
        n33 = phi * phi * p33 + sd_e * sd_e * (1.0 - phi * phi)
        e = phi * s.rate_error_m_s
    else:
        n03 = n13 = n23 = n33 = e = 0.0
    memory = math.exp(-dt / p.rate_memory_s) if p.rate_memory_s > 0.0 else 0.0
    recent = max(abs(w_new), s.recent_speed_m_s * memory)
    cov = (n00, n01, a02, n03, n01, n11, a12, n13, a02, a12, n22, n23, n03, n13, n23, n33)
    return ImuKalmanState(z_new, w_new, b, t_s, cov, recent, e)


def _correct(
    s: ImuKalmanState, ph: tuple[float, float, float, float], hph: float, y: float, r: float
) -> ImuKalmanState:
    """Scalar measurement update: innovation ``y`` of variance ``hph + r``, with ``ph`` = P h^T and ``hph``
    = h P h^T for the measurement's row h. P - P h^T h P / (h P h^T + r) is symmetric: its upper
    triangle is computed and mirrored."""
    sv = hph + r
    if not sv > 0.0:
        return s
    p0, p1, p2, p3 = ph
    k0, k1, k2, k3 = p0 / sv, p1 / sv, p2 / sv, p3 / sv
    P = s.p
    n00, n01, n02, n03 = P[0] - k0 * p0, P[1] - k0 * p1, P[2] - k0 * p2, P[3] - k0 * p3
    n11, n12, n13 = P[5] - k1 * p1, P[6] - k1 * p2, P[7] - k1 * p3
    n22, n23, n33 = P[10] - k2 * p2, P[11] - k2 * p3, P[15] - k3 * p3
    cov = (n00, n01, n02, n03, n01, n11, n12, n13, n02, n12, n22, n23, n03, n13, n23, n33)
    return ImuKalmanState(
        s.depth_m + k0 * y,
        s.depth_rate_m_s + k1 * y,
        s.bias_m_s2 + k2 * y,
        s.t_s,
        cov,
        s.recent_speed_m_s,
        s.rate_error_m_s + k3 * y,
    )


def depth(p: ImuKalmanParams, s: ImuKalmanState, depth_m: float, stamp_s: float) -> ImuKalmanState:
    """A depth reading taken at ``stamp_s`` (at most the state's time: brought forward along w)."""
    lag = max(0.0, s.t_s - stamp_s)
    y = depth_m + lag * s.depth_rate_m_s - s.depth_m
    P = s.p  # h = (1, -lag, 0, 0)
    ph = (P[0] - lag * P[1], P[4] - lag * P[5], P[8] - lag * P[9], P[12] - lag * P[13])
    return _correct(s, ph, ph[0] - lag * ph[1], y, p.depth_sd_m * p.depth_sd_m)


def rate(p: ImuKalmanParams, s: ImuKalmanState, rate_m_s: float) -> ImuKalmanState:
    """The vehicle's own vertical speed (at the state's time): it measures w + e; its white variance grows
    with the larger of the present and the recent speed (``ImuKalmanParams.rate_memory_s``)."""
    if math.isinf(p.rate_var):
        return s
    r = p.rate_var + (p.rate_rel_sd * max(abs(s.depth_rate_m_s), s.recent_speed_m_s)) ** 2
    y = rate_m_s - s.depth_rate_m_s - s.rate_error_m_s
    P = s.p  # h = (0, 1, 0, 1)
    ph = (P[1] + P[3], P[5] + P[7], P[9] + P[11], P[13] + P[15])
    return _correct(s, ph, ph[1] + ph[3], y, r)
