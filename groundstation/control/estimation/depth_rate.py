"""Depth-rate estimation from sampled depth (the z_dot that eqs. 9, 20, 27 need).

Three estimators behind one small interface, all pure (state in -> state
out, explicit ``dt_s``) and tolerant of irregular sample times: ``update``
when a depth sample arrives, ``predict`` on a control tick without one.

* ``kalman`` (default): a constant-acceleration Kalman filter (states z,
  z_dot, z_dd; white-jerk PSD ``q``; exact discretisation for any dt). It has
  no lag on ramps and constant accelerations, which is what the SM-ESO needs
  (a lagging rate is read as a disturbance); in the closed-loop heave runs it
  gave the smallest RPD tracking error on noisy depth.
* ``levant``: Levant's robust exact (super-twisting) differentiator,
  ``z0' = -l1 L^(1/2) |z0 - f|^(1/2) sgn(z0 - f) + z1``, ``z1' = -l0 L sgn(z0 - f)``,
  discretised *implicitly* (Brogliato / Polyakov / Efimov, IEEE TAC 2020;
  Mojallizadeh, Brogliato, Acary 2021): the set-valued sign is solved in
  closed form each step, so the discrete estimate does not chatter and is
  exact on signals whose second derivative is below ``L``. Its noise gain
  grows like (L * noise)^(1/2), and it fails when |z_dd| exceeds ``L``.
* ``fd_lowpass``: finite difference + first-order low-pass (the baseline).

``tests/unit/test_differentiator.py`` compares the three on a noisy sine.

``diff_kernel`` is all three on floats, ``@jit`` (``core.jit``): one call into
compiled code per sample with the ``[fast]`` extra, the same source as Python without it.

Units: depth m (positive down), rate m/s, time s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

from groundstation.core.jit import jit, jittable

DifferentiatorKind = Literal["kalman", "levant", "fd_lowpass"]


class DiffState(NamedTuple):
    """Estimator state (immutable). Unused fields stay 0 for a given kind.

    Attributes:
        depth_m: filtered depth estimate z_hat, m.
        depth_rate_m_s: depth-rate estimate z_dot_hat, m/s.
        accel_m_s2: depth-acceleration estimate (Kalman only), m/s^2.
        p00, p01, p02, p11, p12, p22: Kalman covariance of (z, z_dot, z_dd).
        anchor_m: depth at the last sample: Levant's z0 there, or the raw
            sample for fd_lowpass, m. ``predict`` extrapolates from it.
        since_sample_s: time since the last accepted sample, s.
    """

    depth_m: float
    depth_rate_m_s: float
    accel_m_s2: float = 0.0
    p00: float = 0.0
    p01: float = 0.0
    p02: float = 0.0
    p11: float = 0.0
    p12: float = 0.0
    p22: float = 0.0
    anchor_m: float = 0.0
    since_sample_s: float = 0.0


@dataclass(frozen=True, slots=True)
class DifferentiatorParams:
    """Parameters of all three estimators (only those of ``kind`` are used).

    Attributes:
        kind: "kalman" (default), "levant" or "fd_lowpass" (baseline).
        jerk_psd_m2_s5: Kalman white-jerk PSD q, m^2/s^5.
        meas_noise_m: Kalman depth-noise standard deviation, m.
        lipschitz_m_s2: Levant bound L on |z_ddot|, m/s^2.
        lambda0, lambda1: Levant gains (Levant's 1.1 and 1.5).
        lowpass_tau_s: fd_lowpass first-order filter time constant, s.
        initial_rate_std_m_s: Kalman initial rate standard deviation, m/s.
        initial_accel_std_m_s2: Kalman initial acceleration standard deviation, m/s^2.
    """

    kind: DifferentiatorKind = "kalman"
    jerk_psd_m2_s5: float = 0.5
    meas_noise_m: float = 0.002
    lipschitz_m_s2: float = 0.5
    lambda0: float = 1.1
    lambda1: float = 1.5
    lowpass_tau_s: float = 0.3
    initial_rate_std_m_s: float = 0.05
    initial_accel_std_m_s2: float = 0.1
    kernel_args: tuple[int, float, float, float, float, float, float] = field(
        default=(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), init=False, repr=False, compare=False
    )
    """The kind's code and the parameters as ``diff_kernel`` takes them first (set from the fields)."""

    def __post_init__(self) -> None:
        if self.kind not in ("kalman", "levant", "fd_lowpass"):
            raise ValueError(f"differentiator kind must be kalman|levant|fd_lowpass, got {self.kind!r}")
        for name in (
            "jerk_psd_m2_s5",
            "meas_noise_m",
            "lipschitz_m_s2",
            "lambda0",
            "lambda1",
            "lowpass_tau_s",
            "initial_rate_std_m_s",
            "initial_accel_std_m_s2",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"differentiator {name} must be finite and > 0, got {value}")
        object.__setattr__(self, "kernel_args", _kernel_args(self))


def initial_state(p: DifferentiatorParams, depth_m: float, rate_m_s: float = 0.0) -> DiffState:
    """State for a first sample ``depth_m`` (no derivative kick: rate given)."""
    r = p.meas_noise_m * p.meas_noise_m
    v = p.initial_rate_std_m_s * p.initial_rate_std_m_s
    a = p.initial_accel_std_m_s2 * p.initial_accel_std_m_s2
    return DiffState(depth_m, rate_m_s, 0.0, r, 0.0, 0.0, v, 0.0, a, depth_m, 0.0)


KIND_CODES = {"kalman": 0, "levant": 1, "fd_lowpass": 2}
"""``DifferentiatorParams.kind`` as ``diff_kernel`` takes it."""


def _kernel_args(p: DifferentiatorParams) -> tuple[int, float, float, float, float, float, float]:
    """The kind's code and the parameters ``diff_kernel`` takes first."""
    return (
        KIND_CODES[p.kind],
        p.jerk_psd_m2_s5,
        p.meas_noise_m,
        p.lipschitz_m_s2,
        p.lambda0,
        p.lambda1,
        p.lowpass_tau_s,
    )


def predict(p: DifferentiatorParams, s: DiffState, dt_s: float) -> DiffState:
    """Advance ``dt_s`` without a new sample (extrapolate; Kalman: grow P)."""
    if dt_s <= 0.0:
        return s
    # a handful of products: the jittable function as Python costs less than a call into compiled code
    return DiffState._make(_predict(p.kernel_args[0], p.jerk_psd_m2_s5, s, float(dt_s)))


def predict_mean(p: DifferentiatorParams, s: DiffState, dt_s: float) -> tuple[float, float]:
    """(depth_m, depth_rate_m_s) of ``predict(p, s, dt_s)`` (the extrapolated estimate without its
    covariance: what a reading of the estimate needs), m, m/s."""
    if dt_s <= 0.0:
        return s[0], s[1]
    return _mean_ahead(p.kernel_args[0], s, float(dt_s))


def update(p: DifferentiatorParams, s: DiffState, depth_m: float, dt_s: float) -> DiffState:
    """Take a new depth sample ``depth_m`` taken ``dt_s`` after the state's time.

    ``dt_s`` may vary from call to call (irregular sensor timing). A
    non-positive ``dt_s`` fuses the sample at the current time.
    """
    return DiffState._make(diff_kernel(*p.kernel_args, *s, float(depth_m), float(dt_s), True))


State = tuple[float, float, float, float, float, float, float, float, float, float, float]
"""``DiffState``'s fields as floats."""


@jit
def diff_kernel(
    kind: int,
    q: float,
    meas_noise_m: float,
    lipschitz_m_s2: float,
    lambda0: float,
    lambda1: float,
    lowpass_tau_s: float,
    s0: float,
    s1: float,
    s2: float,
    s3: float,
    s4: float,
    s5: float,
    s6: float,
    s7: float,
    s8: float,
    s9: float,
    s10: float,
    depth_m: float,
    dt_s: float,
    sample: bool,
) -> State:
    """``predict`` (``sample`` False) or ``update`` on the fields of a ``DiffState`` (kind: ``KIND_CODES``)."""
    s = (s0, s1, s2, s3, s4, s5, s6, s7, s8, s9, s10)
    if not sample:
        return _predict(kind, q, s, dt_s)
    if kind == 0:
        return _kalman_update(meas_noise_m, _predict(kind, q, s, dt_s), depth_m)
    span = s10 + max(dt_s, 0.0)
    if kind == 1:
        return _levant_update(lipschitz_m_s2, lambda0, lambda1, s, depth_m, span)
    return _fd_update(lowpass_tau_s, s, depth_m, span)


@jittable
def _predict(kind: int, q: float, s: State, dt_s: float) -> State:
    if dt_s <= 0.0:
        return s
    if kind != 0:
        depth, rate = _mean_ahead(kind, s, dt_s)
        return (depth, rate, s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9], s[10] + dt_s)
    return _kalman_predict(q, s, dt_s)


@jittable
def _mean_ahead(kind: int, s: State, dt_s: float) -> tuple[float, float]:
    """The estimate's depth and rate ``dt_s`` > 0 ahead: Kalman x+ = F x (constant acceleration), the
    others from the last sample's anchor at the rate held."""
    if kind != 0:
        return s[9] + (s[10] + dt_s) * s[1], s[1]
    h = dt_s
    h2 = 0.5 * h * h
    return s[0] + h * s[1] + h2 * s[2], s[1] + h * s[2]


@jittable
def _kalman_predict(q: float, s: State, h: float) -> State:
    """x+ = F x (``_mean_ahead``), P+ = F P F^T + Q for the constant-acceleration model (white jerk q)."""
    _, _, a, p00, p01, p02, p11, p12, p22, anchor, since = s
    z_ahead, v_ahead = _mean_ahead(0, s, h)
    h2 = 0.5 * h * h
    r00 = p00 + h * p01 + h2 * p02
    r01 = p01 + h * p11 + h2 * p12
    r02 = p02 + h * p12 + h2 * p22
    r11 = p11 + h * p12
    r12 = p12 + h * p22
    qh = q * h
    return (
        z_ahead,
        v_ahead,
        a,
        r00 + h * r01 + h2 * r02 + qh * (h * h * h * h) / 20.0,
        r01 + h * r02 + qh * (h * h * h) / 8.0,
        r02 + qh * h * h / 6.0,
        r11 + h * r12 + qh * h * h / 3.0,
        r12 + qh * h / 2.0,
        p22 + qh,
        anchor,
        since + h,
    )


@jittable
def _kalman_update(meas_noise_m: float, s: State, depth_m: float) -> State:
    """Measurement update with H = [1, 0, 0], R = meas_noise^2."""
    z, v, a, p00, p01, p02, p11, p12, p22, _, _ = s
    innov_var = p00 + meas_noise_m * meas_noise_m
    k0, k1, k2 = p00 / innov_var, p01 / innov_var, p02 / innov_var
    resid = depth_m - z
    return (
        z + k0 * resid,
        v + k1 * resid,
        a + k2 * resid,
        p00 - k0 * p00,
        p01 - k0 * p01,
        p02 - k0 * p02,
        p11 - k1 * p01,
        p12 - k1 * p02,
        p22 - k2 * p02,
        depth_m,
        0.0,
    )


@jittable
def _levant_update(lip: float, lambda0: float, lambda1: float, s: State, depth_m: float, h: float) -> State:
    """Implicit Euler of the super-twisting differentiator, solved in closed form.

    One step over the whole sample interval h (predicts do not move the
    anchor). With e+ = z0+ - f+: e+ + c |e+|^(1/2) sgn(e+) + b Sgn(e+) = a,
    where a = z0 + h z1 - f+, c = h l1 L^(1/2), b = h^2 l0 L. If |a| <= b then
    e+ = 0 and the set-valued Sgn takes the value a / b; otherwise |e+|^(1/2)
    is the positive root of r^2 + c r - (|a| - b) = 0.
    """
    if h <= 0.0:
        return (depth_m, s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], depth_m, 0.0)
    a = s[9] + h * s[1] - depth_m
    b = h * h * lambda0 * lip
    if abs(a) <= b:
        err, sgn = 0.0, a / b
    else:
        c = h * lambda1 * math.sqrt(lip)
        excess = abs(a) - b
        root = 2.0 * excess / (c + math.sqrt(c * c + 4.0 * excess))
        sgn = 1.0 if a > 0.0 else -1.0
        err = sgn * root * root
    rate = s[1] - h * lambda0 * lip * sgn
    return (depth_m + err, rate, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, depth_m + err, 0.0)


@jittable
def _fd_update(lowpass_tau_s: float, s: State, depth_m: float, h: float) -> State:
    """Baseline: finite difference over the sample interval, first-order low-pass."""
    if h <= 0.0:
        return (depth_m, s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], depth_m, 0.0)
    raw_rate = (depth_m - s[9]) / h
    alpha = h / (lowpass_tau_s + h)
    rate = s[1] + alpha * (raw_rate - s[1])
    return (depth_m, rate, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, depth_m, 0.0)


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
