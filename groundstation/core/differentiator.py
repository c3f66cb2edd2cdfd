"""Depth-rate estimation from sampled depth (the z_dot that eqs. 9, 20, 27 need).

Two estimators behind one small interface, both pure (state in -> state out,
explicit ``dt_s``) and both tolerant of irregular sample times: ``update``
when a depth sample arrives, ``predict`` on a control tick without one.

* ``levant``: Levant's robust exact (super-twisting) differentiator,
  ``z0' = -l1 L^(1/2) |z0 - f|^(1/2) sgn(z0 - f) + z1``, ``z1' = -l0 L sgn(z0 - f)``,
  discretised *implicitly* (Brogliato / Polyakov / Efimov, IEEE TAC 2020;
  Mojallizadeh, Brogliato, Acary 2021): the set-valued sign is solved in
  closed form each step, so the discrete estimate does not chatter and is
  exact on signals whose second derivative is below ``L``.
* ``kalman``: a constant-velocity Kalman filter (white-acceleration model,
  continuous PSD ``q``). On noisy depth (2 mm RMS at 20-50 Hz) it gives a
  markedly smaller rate error than the Levant differentiator (whose noise
  gain grows like (L * noise)^(1/2)) and than finite difference + low-pass;
  ``tests/unit/test_differentiator.py`` measures the three. It is the default.

Units: depth m (positive down), rate m/s, time s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

DifferentiatorKind = Literal["kalman", "levant", "fd_lowpass"]


class DiffState(NamedTuple):
    """Estimator state (immutable). Unused fields stay 0 for a given kind.

    Attributes:
        depth_m: filtered depth estimate z_hat, m.
        depth_rate_m_s: depth-rate estimate z_dot_hat, m/s.
        p00, p01, p11: Kalman covariance of (z, z_dot) (m^2, m^2/s, m^2/s^2).
        anchor_m: depth at the last sample: Levant's z0 there, or the raw
            sample for fd_lowpass, m. ``predict`` extrapolates from it.
        since_sample_s: time since the last accepted sample, s.
    """

    depth_m: float
    depth_rate_m_s: float
    p00: float = 0.0
    p01: float = 0.0
    p11: float = 0.0
    anchor_m: float = 0.0
    since_sample_s: float = 0.0


@dataclass(frozen=True, slots=True)
class DifferentiatorParams:
    """Parameters of all three estimators (only those of ``kind`` are used).

    Attributes:
        kind: "kalman" (default), "levant" or "fd_lowpass" (baseline).
        accel_psd_m2_s3: Kalman white-acceleration PSD q, m^2/s^3.
        meas_noise_m: Kalman depth-noise standard deviation, m.
        lipschitz_m_s2: Levant bound L on |z_ddot|, m/s^2.
        lambda0, lambda1: Levant gains (Levant's 1.1 and 1.5).
        lowpass_tau_s: fd_lowpass first-order filter time constant, s.
        initial_rate_std_m_s: Kalman initial rate standard deviation, m/s.
    """

    kind: DifferentiatorKind = "kalman"
    accel_psd_m2_s3: float = 0.02
    meas_noise_m: float = 0.002
    lipschitz_m_s2: float = 0.5
    lambda0: float = 1.1
    lambda1: float = 1.5
    lowpass_tau_s: float = 0.15
    initial_rate_std_m_s: float = 0.1

    def __post_init__(self) -> None:
        if self.kind not in ("kalman", "levant", "fd_lowpass"):
            raise ValueError(f"differentiator kind must be kalman|levant|fd_lowpass, got {self.kind!r}")
        for name in ("accel_psd_m2_s3", "meas_noise_m", "lipschitz_m_s2", "lambda0",
                     "lambda1", "lowpass_tau_s", "initial_rate_std_m_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"differentiator {name} must be finite and > 0, got {value}")


def initial_state(p: DifferentiatorParams, depth_m: float, rate_m_s: float = 0.0) -> DiffState:
    """State for a first sample ``depth_m`` (no derivative kick: rate given)."""
    r = p.meas_noise_m * p.meas_noise_m
    v = p.initial_rate_std_m_s * p.initial_rate_std_m_s
    return DiffState(depth_m, rate_m_s, r, 0.0, v, depth_m, 0.0)


def predict(p: DifferentiatorParams, s: DiffState, dt_s: float) -> DiffState:
    """Advance ``dt_s`` without a new sample (constant-rate extrapolation)."""
    if dt_s <= 0.0:
        return s
    z = s.depth_m + dt_s * s.depth_rate_m_s
    since = s.since_sample_s + dt_s
    if p.kind != "kalman":
        z = s.anchor_m + since * s.depth_rate_m_s
        return s._replace(depth_m=z, since_sample_s=since)
    q = p.accel_psd_m2_s3
    h = dt_s
    p00 = s.p00 + h * (2.0 * s.p01 + h * s.p11) + q * h * h * h / 3.0
    p01 = s.p01 + h * s.p11 + q * h * h / 2.0
    p11 = s.p11 + q * h
    return DiffState(z, s.depth_rate_m_s, p00, p01, p11, s.anchor_m, since)


def update(p: DifferentiatorParams, s: DiffState, depth_m: float, dt_s: float) -> DiffState:
    """Take a new depth sample ``depth_m`` taken ``dt_s`` after the state's time.

    ``dt_s`` may vary from call to call (irregular sensor timing). A
    non-positive ``dt_s`` fuses the sample at the current time.
    """
    if p.kind == "kalman":
        return _kalman_update(p, predict(p, s, dt_s), depth_m)
    span = s.since_sample_s + max(dt_s, 0.0)
    if p.kind == "levant":
        return _levant_update(p, s, depth_m, span)
    return _fd_update(p, s, depth_m, span)


def _kalman_update(p: DifferentiatorParams, s: DiffState, depth_m: float) -> DiffState:
    r = p.meas_noise_m * p.meas_noise_m
    innov_var = s.p00 + r
    k0 = s.p00 / innov_var
    k1 = s.p01 / innov_var
    resid = depth_m - s.depth_m
    return DiffState(
        s.depth_m + k0 * resid,
        s.depth_rate_m_s + k1 * resid,
        (1.0 - k0) * s.p00,
        (1.0 - k0) * s.p01,
        s.p11 - k1 * s.p01,
        depth_m,
        0.0,
    )


def _levant_update(p: DifferentiatorParams, s: DiffState, depth_m: float, h: float) -> DiffState:
    """Implicit Euler of the super-twisting differentiator, solved in closed form.

    One step over the whole sample interval h (predicts do not move the
    anchor). With e+ = z0+ - f+: e+ + c |e+|^(1/2) sgn(e+) + b Sgn(e+) = a,
    where a = z0 + h z1 - f+, c = h l1 L^(1/2), b = h^2 l0 L. If |a| <= b then
    e+ = 0 and the set-valued Sgn takes the value a / b; otherwise |e+|^(1/2)
    is the positive root of r^2 + c r - (|a| - b) = 0.
    """
    if h <= 0.0:
        return s._replace(depth_m=depth_m, anchor_m=depth_m, since_sample_s=0.0)
    lip = p.lipschitz_m_s2
    a = s.anchor_m + h * s.depth_rate_m_s - depth_m
    b = h * h * p.lambda0 * lip
    if abs(a) <= b:
        err, sgn = 0.0, a / b
    else:
        c = h * p.lambda1 * math.sqrt(lip)
        excess = abs(a) - b
        root = 2.0 * excess / (c + math.sqrt(c * c + 4.0 * excess))
        sgn = 1.0 if a > 0.0 else -1.0
        err = sgn * root * root
    rate = s.depth_rate_m_s - h * p.lambda0 * lip * sgn
    return DiffState(depth_m + err, rate, 0.0, 0.0, 0.0, depth_m + err, 0.0)


def _fd_update(p: DifferentiatorParams, s: DiffState, depth_m: float, h: float) -> DiffState:
    """Baseline: finite difference over the sample interval, first-order low-pass."""
    span = h
    if span <= 0.0:
        return s._replace(depth_m=depth_m, anchor_m=depth_m, since_sample_s=0.0)
    raw_rate = (depth_m - s.anchor_m) / span
    alpha = span / (p.lowpass_tau_s + span)
    rate = s.depth_rate_m_s + alpha * (raw_rate - s.depth_rate_m_s)
    return DiffState(depth_m, rate, 0.0, 0.0, 0.0, depth_m, 0.0)


class DepthRateEstimator:
    """Thin stateful wrapper the control loop holds; all math is in the functions.

    Usage: ``est.update(depth_m, dt_s)`` on a new sample, ``est.predict(dt_s)``
    on a tick without one; read ``est.depth_m`` and ``est.depth_rate_m_s``.
    The first ``update`` (or ``reset``) initialises with zero rate.
    """

    __slots__ = ("params", "state")

    def __init__(self, params: DifferentiatorParams | None = None) -> None:
        self.params = params if params is not None else DifferentiatorParams()
        self.state: DiffState | None = None

    def reset(self, depth_m: float, rate_m_s: float = 0.0) -> None:
        """Re-initialise at ``depth_m`` with ``rate_m_s``."""
        self.state = initial_state(self.params, depth_m, rate_m_s)

    def update(self, depth_m: float, dt_s: float) -> DiffState:
        """Fuse a sample taken ``dt_s`` after the previous update/predict."""
        if self.state is None:
            self.reset(depth_m)
        else:
            self.state = update(self.params, self.state, depth_m, dt_s)
        assert self.state is not None
        return self.state

    def predict(self, dt_s: float) -> DiffState:
        """Advance ``dt_s`` with no new sample (no-op before the first sample)."""
        if self.state is not None:
            self.state = predict(self.params, self.state, dt_s)
        return self.state if self.state is not None else DiffState(math.nan, math.nan)

    @property
    def depth_m(self) -> float:
        """Current depth estimate, m (NaN before the first sample)."""
        return self.state.depth_m if self.state is not None else math.nan

    @property
    def depth_rate_m_s(self) -> float:
        """Current depth-rate estimate, m/s (NaN before the first sample)."""
        return self.state.depth_rate_m_s if self.state is not None else math.nan
