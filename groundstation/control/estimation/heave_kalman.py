"""Model-based depth estimate: a Kalman filter driven by the heave force the loop applied.

Why: on ArduSub the depth sensor is read at 10 Hz with ~1 cm noise and the
firmware's EKF reports a vertical speed whose error (~3 mm/s) is correlated
over ~0.4 s; the complementary filter of ``depth_fusion`` integrates that
speed as it is. The loop also knows the force it applied: through the heave
model (docs/design.md §2 eq. 3 reduced to heave as in §6:
``core.model.heave_acceleration``, the one heave equation the controllers and
the simulator use) that force predicts the motion, and the filter weighs the
sources by their noise. Measured on the firmware (docs/research/firmware-findings.md):
it estimates as well as the complementary filter and no better, so it is
opt-in (``depth_fusion`` mode "model").

State (vehicle time, NED, z positive down):

    x = [z, w, d, e, c]   depth (m), depth rate w = z_dot (m/s), unknown heave force d (N),
                          the error e (m) and the offset c (m) of the vehicle's integrated rate

Process (u the earth heave force the loop applied at the previous tick):

    z_dot = w
    w_dot = heave_acceleration(hp, w, u, d) + n_a     = (u + d - d(w) w - g_z) / m_z + n_a
    d_dot = n_d
    e_dot = -e / tau_e + n_e      (first-order Gauss-Markov, sd ``track_error_sd_m``)
    c_dot = n_c

with white noises of spectral densities ``accel_psd`` ((m/s^2)^2/s: the model's
error), ``force_psd`` (N^2/s: how fast the disturbance may change; while no
vehicle rate comes, ``force_psd_without_rate``) and ``track_drift_psd``
(m^2/s). The mean is propagated with the model (midpoint rule, steps of at
most ``max_step_s``); the covariance with the model's Jacobian (an extended
Kalman filter; the drag is the only nonlinearity).

Measurements:

* a depth reading z_m taken at t_m <= t (the state's time):
  z_m = z(t) - w (t - t_m) + v_z,  var(v_z) = ``depth_noise_m``^2;
* the vehicle's rate, integrated between its reports (trapezoid) since the
  filter started, I = z + e + c + v_I,  var(v_I) = ``track_noise_m``^2 (the
  integral, not the rate itself: its error is correlated, and bounded over
  seconds, which a white rate noise would misstate).

Everything is plain math on immutable states, with explicit times and no
clocks (``HeaveKalman`` holds the newest state for the loop). Units SI.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from groundstation.core.model import HeaveParams, heave_acceleration, heave_damping_n_s_m

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class HeaveKalmanParams:
    """Noise model and limits of the model-based filter.

    Attributes:
        accel_psd: white acceleration noise on w_dot, (m/s^2)^2/s.
        force_psd: random-walk rate of the unknown heave force d while the vehicle reports
            its rate, N^2/s. Large: the vehicle's IMU-fed rate sees a disturbance at once,
            the model only once d has moved, and a d slower than the rate made RPD's step
            response worse on the firmware (17 mm against 11 mm largest error after a
            +15 N buoyancy step at 0.33 N^2/s).
        force_psd_without_rate: the same without the vehicle's rate (depth readings only:
            the model is then the only source of the rate), N^2/s. Over the simulator's
            MAVLink face (10 Hz depth, no speed for the EKF's first 6 s), the paper's
            disturbed profile: 21 mm RMSE in those 6 s at 4 N^2/s, 15 mm at 100 (the
            depth-only differentiator of ``estimator``: 11 mm).
        depth_noise_m: sd of one depth reading, m (the SITL's uniform +-2 cm: 11.5 mm).
        track_error_sd_m: sd of e, the error of the vehicle's integrated rate (a
            first-order Gauss-Markov process), m (measured on ArduSub SITL's EKF: ~2 mm).
        track_error_time_s: correlation time of e, s (measured: ~1 s).
        track_drift_psd: random-walk rate of c, the integrated rate's offset, m^2/s
            (the rate's own slow bias; measured ~0.1 mm/s).
        track_noise_m: sd of the white part of the integrated rate, m.
        initial_rate_sd_m_s: initial sd of w, m/s.
        initial_force_sd_n: initial sd of d, N.
        max_step_s: longest single prediction step, s (longer gaps are split).
    """

    accel_psd: float = 0.01
    force_psd: float = 1000.0
    force_psd_without_rate: float = 100.0
    depth_noise_m: float = 0.0115
    track_error_sd_m: float = 0.0002
    track_error_time_s: float = 1.0
    track_drift_psd: float = 2e-6
    track_noise_m: float = 0.0002
    initial_rate_sd_m_s: float = 0.1
    initial_force_sd_n: float = 10.0
    max_step_s: float = 0.02

    def __post_init__(self) -> None:
        for name in (
            "accel_psd",
            "force_psd",
            "force_psd_without_rate",
            "depth_noise_m",
            "track_error_sd_m",
            "track_error_time_s",
            "track_drift_psd",
            "track_noise_m",
            "initial_rate_sd_m_s",
            "initial_force_sd_n",
            "max_step_s",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"heave Kalman {name} must be finite and > 0, got {value}")


N_STATES = 5


class KalmanState(NamedTuple):
    """Estimate at vehicle time ``t_s``: x = [z (m), w (m/s), d (N), e (m), c (m)] and its covariance."""

    x: FloatArray
    cov: FloatArray
    t_s: float

    @property
    def depth_m(self) -> float:
        """z, m."""
        return float(self.x[0])

    @property
    def depth_rate_m_s(self) -> float:
        """w, m/s."""
        return float(self.x[1])

    @property
    def force_n(self) -> float:
        """d, the unknown heave force, N."""
        return float(self.x[2])


def initial_state(
    p: HeaveKalmanParams, depth_m: float, rate_m_s: float, t_s: float, force_n: float = 0.0
) -> KalmanState:
    """State at ``t_s`` from a depth reading and a rate (the depth's variance: one reading's); the
    integrated rate's offset c is unknown (it is set by the first integrated rate)."""
    cov = np.diag([p.depth_noise_m**2, p.initial_rate_sd_m_s**2, p.initial_force_sd_n**2, p.track_error_sd_m**2, 1e4])
    return KalmanState(np.array([depth_m, rate_m_s, force_n, 0.0, 0.0]), cov, t_s)


def _step(p: HeaveKalmanParams, hp: HeaveParams, s: KalmanState, force_n: float, h: float) -> KalmanState:
    """One prediction step of ``h`` seconds with the applied force ``force_n`` held."""
    z, w, d, e, c = s.x
    a0 = heave_acceleration(hp, w, force_n, d)
    w_mid = w + 0.5 * h * a0
    a_mid = heave_acceleration(hp, w_mid, force_n, d)
    decay = math.exp(-h / p.track_error_time_s)
    x = np.array([z + h * w_mid, w + h * a_mid, d, e * decay, c])
    # Linearised continuous model of (z, w, d): A = [[0, 1, 0], [0, -k, 1/m], [0, 0, 0]],
    # k = d(d(w) w)/dw / m_z = (lin + 2 quad |w|) / m_z; Phi = I + A h + (A h)^2 / 2; e, c exact.
    m = hp.mass_kg
    k = (2.0 * heave_damping_n_s_m(hp, w) - hp.linear_damping_n_s_m) / m
    a = np.zeros((N_STATES, N_STATES))
    a[0, 1], a[1, 1], a[1, 2] = 1.0, -k, 1.0 / m
    ah = a * h
    phi = np.eye(N_STATES) + ah + 0.5 * ah @ ah
    phi[3, 3] = decay
    # Q of the white noises (Van Loan to third order): Qc h + (A Qc + Qc A^T) h^2/2 + A Qc A^T h^3/3.
    qc = np.diag([0.0, p.accel_psd, p.force_psd, 0.0, p.track_drift_psd])
    aq = a @ qc
    q = qc * h + (aq + aq.T) * (h * h / 2.0) + (aq @ a.T) * (h**3 / 3.0)
    q[3, 3] = p.track_error_sd_m**2 * (1.0 - decay * decay)
    return KalmanState(x, phi @ s.cov @ phi.T + q, s.t_s + h)


def predict(p: HeaveKalmanParams, hp: HeaveParams, s: KalmanState, force_n: float, t_s: float) -> KalmanState:
    """Bring the state to vehicle time ``t_s`` with the applied heave force ``force_n`` (N, + down) held;
    a time not after the state's leaves it as it is."""
    while t_s - s.t_s > 1e-9:
        s = _step(p, hp, s, force_n, min(p.max_step_s, t_s - s.t_s))
    return s


def _update(s: KalmanState, h: FloatArray, value: float, noise_var: float) -> KalmanState:
    """Scalar measurement ``value = h . x + v``, var(v) = ``noise_var`` (Joseph form: stays symmetric
    positive definite)."""
    ph = s.cov @ h
    gain = ph / (float(h @ ph) + noise_var)
    innov = value - float(h @ s.x)
    ikh = np.eye(N_STATES) - np.outer(gain, h)
    cov = ikh @ s.cov @ ikh.T + noise_var * np.outer(gain, gain)
    return KalmanState(s.x + gain * innov, cov, s.t_s)


def update_depth(p: HeaveKalmanParams, s: KalmanState, depth_m: float, stamp_s: float) -> KalmanState:
    """A depth reading taken at ``stamp_s`` (at most the state's time: a late reading is taken back along w)."""
    lag = max(0.0, s.t_s - stamp_s)
    return _update(s, np.array([1.0, -lag, 0.0, 0.0, 0.0]), depth_m, p.depth_noise_m**2)


def update_track(p: HeaveKalmanParams, s: KalmanState, integrated_m: float) -> KalmanState:
    """The vehicle's rate integrated since the start (``integrated_m`` = z + e + c), at the state's time."""
    return _update(s, np.array([1.0, 0.0, 0.0, 1.0, 1.0]), integrated_m, p.track_noise_m**2)


class HeaveKalman:
    """The filter as the loop holds it: readings in, each once, in their own stamps.

    Args:
        params: the noise model.
        heave: the nominal heave model (``core.model.heave_params`` of the preset).
    """

    def __init__(self, params: HeaveKalmanParams, heave: HeaveParams) -> None:
        self.params, self.heave = params, heave
        self._without_rate = replace(params, force_psd=params.force_psd_without_rate)
        self.with_rate = False
        """The vehicle's rate is coming (set by the caller): d moves at ``force_psd``, else at
        ``force_psd_without_rate``."""
        self.state: KalmanState | None = None
        self._track: tuple[float, float, float] | None = None  # (integrated rate m, last rate m/s, its stamp s)

    def reset(self) -> None:
        """Forget the state (the next reading starts it)."""
        self.state, self._track = None, None

    def start(self, depth_m: float, rate_m_s: float, t_s: float) -> None:
        """Start at a depth and rate at vehicle time ``t_s``; the unknown force starts at the one
        that holds the nominal model at rest (g_z), so a still vehicle stays still."""
        self.state = initial_state(self.params, depth_m, rate_m_s, t_s, self.heave.restoring_n)

    def depth(self, depth_m: float, stamp_s: float, force_n: float) -> None:
        """A depth reading taken at ``stamp_s``; ``force_n``: the heave force applied since the state's time."""
        assert self.state is not None
        if stamp_s > self.state.t_s:
            self.state = predict(self._process(), self.heave, self.state, force_n, stamp_s)
        self.state = update_depth(self.params, self.state, depth_m, stamp_s)

    def rate(self, rate_m_s: float, stamp_s: float, force_n: float) -> None:
        """The vehicle's rate report at ``stamp_s``: integrated (trapezoid between reports) and the
        integral taken as a measurement of z + e + c (an older report than the previous: ignored)."""
        assert self.state is not None
        if self._track is None:
            self._track = (0.0, rate_m_s, stamp_s)
        else:
            total, last_rate, last_stamp = self._track
            if stamp_s <= last_stamp:
                return
            self._track = (total + 0.5 * (stamp_s - last_stamp) * (last_rate + rate_m_s), rate_m_s, stamp_s)
        if stamp_s > self.state.t_s:
            self.state = predict(self._process(), self.heave, self.state, force_n, stamp_s)
        self.state = update_track(self.params, self.state, self._track[0])

    def advance(self, t_s: float, force_n: float) -> None:
        """Bring the estimate to ``t_s`` without a reading (no rate report: the model alone)."""
        assert self.state is not None
        self.state = predict(self._process(), self.heave, self.state, force_n, t_s)

    def _process(self) -> HeaveKalmanParams:
        return self.params if self.with_rate else self._without_rate
