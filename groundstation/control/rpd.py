"""Robust PD: PD + SM-ESO disturbance compensation + adaptive sign term (eqs. 27-28).

    tau_eta = M_eta eta_dd_d + C_eta eta_dot_d + D_eta eta_dot_d + g_eta
              - Kp e - Kd e_dot - M_eta d_hat - K_hat Sign(e_dot)        (eq. 27)
    K_hat'  = gamma ||e_dot||                                             (eq. 28)

``d_hat`` is the SM-ESO's Xi_hat (``sm_eso.py``). Order of one step: the
observer is first advanced over the interval since the previous step, with
the wrench actually applied there (``applied`` in the state: the commanded
one unless the caller reported a saturated one) and the new sample; the law
then uses that current d_hat. For the paper's explicit scheme this is
exactly forward Euler at the control period.

Options (``RpdOptions``), defaults = the paper's law:

* ``k_hat_max`` (default inf, paper): upper bound on K_hat. As printed, K_hat
  only grows; with sensor noise it grows without bound. *Differs from the
  paper when finite.*
* ``boundary_layer_m_s`` (default 0, paper: Sign): replace Sign(e_dot) by
  sat(e_dot / phi). *Differs from the paper when > 0.*
* ``k_hat_initial`` (default 0): K_hat at engagement.
* ``bumpless`` (default True): on (re)engagement, Xi_hat is initialised so
  the first output equals the force applied just before (an engagement
  detail the paper does not discuss; with applied = nominal hover force and
  zero error it is the equilibrium disturbance estimate).
  Engagement (``reset``) always restarts the observer and resets K_hat to
  ``k_hat_initial``.

Heave path: plain floats (the paper's experiment). 6-DOF path: floats per
axis, the nominal model's earth-frame terms from ``core.model_earth``;
inactive axes get zero earth wrench. PD is this law with the observer, gamma
and K_hat at zero (``pd_only``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from groundstation.control import sm_eso
from groundstation.control.pd import PdGains, PdGains6, pd_heave_terms
from groundstation.control.sm_eso import EsoState, SmEsoGains, SmEsoGains6
from groundstation.core import frames
from groundstation.core.model import HeaveParams, PreparedModel
from groundstation.core.model_earth import EarthEval, earth_terms
from groundstation.core.types import ControlInfo, DepthReference, PoseReference

Vec = tuple[float, ...]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class RpdOptions:
    """Practical options around eqs. 27-28 (see the module docstring).

    Attributes:
        k_hat_max: upper bound on K_hat, N (inf = the paper's unbounded law).
        k_hat_initial: K_hat at engagement, N.
        boundary_layer_m_s: phi of sat(e_dot / phi), m/s (0 = Sign, the paper).
        bumpless: initialise Xi_hat so the first output equals the applied force.
    """

    k_hat_max: float = math.inf
    k_hat_initial: float = 0.0
    boundary_layer_m_s: float = 0.0
    bumpless: bool = True

    def __post_init__(self) -> None:
        if not (self.k_hat_max >= 0.0 and not math.isnan(self.k_hat_max)):
            raise ValueError(f"k_hat_max must be >= 0 (inf allowed), got {self.k_hat_max}")
        if not (math.isfinite(self.k_hat_initial) and 0.0 <= self.k_hat_initial <= self.k_hat_max):
            raise ValueError(f"k_hat_initial must be in [0, k_hat_max], got {self.k_hat_initial}")
        if not (math.isfinite(self.boundary_layer_m_s) and self.boundary_layer_m_s >= 0.0):
            raise ValueError(f"boundary_layer_m_s must be finite and >= 0, got {self.boundary_layer_m_s}")


def _sign(x: float, phi: float) -> float:
    """Sign(x) (0 at 0), or sat(x / phi) when phi > 0."""
    if phi > 0.0:
        return max(-1.0, min(1.0, x / phi))
    return 0.0 if x == 0.0 else math.copysign(1.0, x)


# ---------------------------------------------------------------------------
# Heave path


@dataclass(frozen=True, slots=True)
class RpdGains:
    """Heave RPD gains: the PD's, the observer's, and gamma of eq. 28.

    Attributes:
        pd: Kp, Kd (eq. 27 uses the PD's gains).
        eso: SM-ESO gains (eqs. 20-26).
        gamma: adaptation gain of K_hat' = gamma |e_dot|, N s/m per s (N/m).
        options: practical options (defaults = the paper's law).
    """

    pd: PdGains
    eso: SmEsoGains
    gamma: float
    options: RpdOptions = field(default_factory=RpdOptions)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.gamma) and self.gamma >= 0.0):
            raise ValueError(f"gamma must be finite and >= 0, got {self.gamma}")


class RpdHeaveState(NamedTuple):
    """Heave RPD state between steps.

    Attributes:
        eso: observer state at the last sample.
        k_hat: K_hat, N.
        applied_force_n: earth heave force applied since the last sample, N.
        drift: F + lam x2 at the last sample, m/s^2 (observer input).
        engaged: False until the first step after ``rpd_heave_reset``.
        bumpless_force_n: force the first output should equal (NaN: none).
    """

    eso: EsoState
    k_hat: float
    applied_force_n: float
    drift: float
    engaged: bool
    bumpless_force_n: float


def rpd_heave_reset(g: RpdGains, applied_force_n: float = math.nan) -> RpdHeaveState:
    """State for (re)engagement; the next step initialises the observer.

    Args:
        g: gains (K_hat starts at ``options.k_hat_initial``).
        applied_force_n: heave force applied just before engagement, N (NaN:
            none known; the bumpless initialisation is then skipped).
    """
    target = applied_force_n if g.options.bumpless else math.nan
    return RpdHeaveState(EsoState(0.0, 0.0, 0.0), g.options.k_hat_initial, 0.0, 0.0, False, target)


def rpd_heave_step(
    hp: HeaveParams,
    g: RpdGains,
    s: RpdHeaveState,
    depth_m: float,
    depth_rate_m_s: float,
    ref: DepthReference,
    dt_s: float,
) -> tuple[float, ControlInfo, RpdHeaveState]:
    """One heave RPD step (eqs. 20-28). NED: force positive down, N.

    Args:
        hp: nominal heave parameters.
        g: gains.
        s: state from the previous step (or ``rpd_heave_reset``).
        depth_m, depth_rate_m_s: measured z and z_dot (m, m/s).
        ref: desired z_d, z_dot_d, z_dd_d.
        dt_s: time since the previous step, s.

    Returns:
        (earth heave force N, diagnostics, new state). The state records the
        commanded force as applied; use ``with_applied`` to correct it.
    """
    eg = g.eso
    ff, p_term, d_term, e, e_dot = pd_heave_terms(hp, g.pd, depth_m, depth_rate_m_s, ref)
    sigma = depth_rate_m_s + eg.lam * depth_m
    if s.engaged:
        eso = sm_eso.update(eg, s.eso, sigma, s.drift + s.applied_force_n / hp.mass_kg, dt_s)
        k_hat = min(s.k_hat + max(dt_s, 0.0) * g.gamma * abs(e_dot), g.options.k_hat_max)
    else:
        eso, k_hat = sm_eso.init_state(sigma), s.k_hat
    sign_term = -k_hat * _sign(e_dot, g.options.boundary_layer_m_s)
    if not s.engaged and s.bumpless_force_n == s.bumpless_force_n:  # not NaN
        xi = (ff + p_term + d_term + sign_term - s.bumpless_force_n) / hp.mass_kg
        eso = EsoState(eso.sigma_hat, xi, eso.sigma)
    dist_term = -hp.mass_kg * eso.xi_hat
    force = ff + p_term + d_term + dist_term + sign_term
    info = ControlInfo(ff, p_term, d_term, dist_term, sign_term, eso.xi_hat, k_hat, e, e_dot)
    drift = sm_eso.heave_drift(eg, hp, depth_rate_m_s)
    return force, info, RpdHeaveState(eso, k_hat, force, drift, True, math.nan)


def with_applied(s: RpdHeaveState, applied_force_n: float) -> RpdHeaveState:
    """The state with the force actually applied (e.g. after saturation), N."""
    return s._replace(applied_force_n=applied_force_n)


# ---------------------------------------------------------------------------
# 6-DOF path (floats per axis; the model terms come from model_earth.earth_terms)


@dataclass(frozen=True, eq=False)
class RpdGains6:
    """6-DOF RPD gains (diagonal PD and observer gains, scalar gamma and K_hat).

    Attributes:
        pd: diagonal Kp, Kd.
        eso: diagonal observer gains.
        gamma: K_hat' = gamma ||e_dot|| (e_dot over the active axes).
        options: as for the heave path.
    """

    pd: PdGains6
    eso: SmEsoGains6
    gamma: float
    options: RpdOptions = field(default_factory=RpdOptions)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.gamma) and self.gamma >= 0.0):
            raise ValueError(f"gamma must be finite and >= 0, got {self.gamma}")


class SixDofInfo(NamedTuple):
    """Diagnostics of one 6-DOF step: six floats per term (earth frame, N / N m, masked).

    ``tau_eta = feedforward + p_term + d_term + disturbance_term + sign_term``.

    Attributes:
        tau_eta: earth-frame wrench commanded.
        feedforward, p_term, d_term, disturbance_term, sign_term: its terms.
        d_hat: observer Xi_hat (m/s^2, rad/s^2).
        k_hat: K_hat.
        error, error_rate: e and e_dot.
    """

    tau_eta: Vec
    feedforward: Vec
    p_term: Vec
    d_term: Vec
    disturbance_term: Vec
    sign_term: Vec
    d_hat: Vec
    k_hat: float
    error: Vec
    error_rate: Vec

    @property
    def heave(self) -> ControlInfo:
        """The z entries as the shared heave diagnostics record."""
        return ControlInfo(self.feedforward[2], self.p_term[2], self.d_term[2],
                           self.disturbance_term[2], self.sign_term[2], self.d_hat[2],
                           self.k_hat, self.error[2], self.error_rate[2])


class Rpd6State(NamedTuple):
    """6-DOF RPD state between steps (six floats per field unless noted).

    Attributes:
        sigma_hat, xi_hat, sigma: observer state per axis (see ``sm_eso.EsoState``).
        k_hat: K_hat.
        applied_body: body wrench applied since the last sample.
        last: model terms at the last sample (J, drift, J_dot nu), or None.
        eta_dot: eta_dot at the last sample.
        bumpless_body: body wrench the first output should equal (None: none).
    """

    sigma_hat: Vec
    xi_hat: Vec
    sigma: Vec
    k_hat: float
    applied_body: Vec
    last: EarthEval | None
    eta_dot: Vec
    bumpless_body: Vec | None


def rpd6_reset(g: RpdGains6, applied_body: Sequence[float] | None = None) -> Rpd6State:
    """State for (re)engagement (see ``rpd_heave_reset``); the next step initialises."""
    z = (0.0,) * 6
    target = tuple(float(x) for x in applied_body) if applied_body is not None and g.options.bumpless else None
    return Rpd6State(z, z, z, g.options.k_hat_initial, z, None, z, target)


def _observe6(g: SmEsoGains6, m: PreparedModel, s: Rpd6State, sigma: Vec, dt_s: float) -> EsoState:
    """Advance the observer over the last interval with the applied wrench (eq. 25-26)."""
    last = s.last
    if last is None:
        return sm_eso.init_state6(sigma)
    body_acc = m.solve_mass([a + d for a, d in zip(s.applied_body, last.drift_body)])
    eta_dd = frames.j_times(last.attitude, body_acc)
    known = [a + b + c * d for a, b, c, d in zip(eta_dd, last.jdot_nu, g.lam_tuple, s.eta_dot)]
    return sm_eso.update6(g, EsoState(s.sigma_hat, s.xi_hat, s.sigma), sigma, known, dt_s)  # type: ignore[arg-type]


def rpd6_step(
    m: PreparedModel,
    g: RpdGains6,
    s: Rpd6State,
    eta: Sequence[float],
    eta_dot: Sequence[float],
    ref: PoseReference,
    mask: Sequence[float],
    dt_s: float,
) -> tuple[Vec, SixDofInfo, Rpd6State]:
    """One 6-DOF RPD step (eqs. 20-28) on the active axes (mask 1) of eq. 27.

    Returns:
        (body wrench tau = J^T tau_eta, diagnostics, new state).

    Raises:
        SingularAttitudeError: if |pitch| >= pi/2 - 1e-6.
    """
    et, ed = list(map(float, eta)), tuple(map(float, eta_dot))
    sigma = tuple([d + lam * x for d, lam, x in zip(ed, g.eso.lam_tuple, et)])
    engaged = s.last is not None
    eso = _observe6(g.eso, m, s, sigma, dt_s)
    xi: Vec = eso.xi_hat  # type: ignore[assignment]
    ev = earth_terms(m, et, ed, ref.rate, ref.accel, xi)
    e = frames.pose_error(et, ref.pose)
    e_dot = tuple([a - b for a, b in zip(ed, ref.rate)])
    k_hat = s.k_hat
    if engaged and dt_s > 0.0:
        norm = math.sqrt(sum([(m * v) ** 2 for m, v in zip(mask, e_dot)]))
        k_hat = min(k_hat + dt_s * g.gamma * norm, g.options.k_hat_max)
    ff, p_t, d_t, sg_t = _pd_sign_terms(g, ev, e, e_dot, k_hat, mask)
    if not engaged and s.bumpless_body is not None:
        xi = _bumpless_xi(m, ev, ff, p_t, d_t, sg_t, s.bumpless_body, mask)
        ev = earth_terms(m, et, ed, ref.rate, ref.accel, xi)
    ds_t = tuple([-m * v for m, v in zip(mask, ev.disturbance)])
    tau_eta = _sum5(ff, p_t, d_t, ds_t, sg_t)
    tau_body = frames.jt_times(ev.attitude, tau_eta)
    info = SixDofInfo(tau_eta, ff, p_t, d_t, ds_t, sg_t, xi, k_hat, e, e_dot)
    state = Rpd6State(eso.sigma_hat, xi, sigma, k_hat, tau_body, ev, ed, None)  # type: ignore[arg-type]
    return tau_body, info, state


def _sum5(a: Vec, b: Vec, c: Vec, d: Vec, e: Vec) -> Vec:
    """a + b + c + d + e for six-float vectors, written out (a comprehension costs three times more)."""
    a0, a1, a2, a3, a4, a5 = a
    b0, b1, b2, b3, b4, b5 = b
    c0, c1, c2, c3, c4, c5 = c
    d0, d1, d2, d3, d4, d5 = d
    e0, e1, e2, e3, e4, e5 = e
    return (a0 + b0 + c0 + d0 + e0, a1 + b1 + c1 + d1 + e1, a2 + b2 + c2 + d2 + e2,
            a3 + b3 + c3 + d3 + e3, a4 + b4 + c4 + d4 + e4, a5 + b5 + c5 + d5 + e5)


def _pd_sign_terms(g: RpdGains6, ev: EarthEval, e: Vec, e_dot: Vec, k_hat: float,
                   mask: Sequence[float]) -> tuple[Vec, Vec, Vec, Vec]:
    """Masked feed-forward, -Kp e, -Kd e_dot and -K_hat Sign(e_dot) (eq. 27)."""
    phi = g.options.boundary_layer_m_s
    m0, m1, m2, m3, m4, m5 = mask
    f0, f1, f2, f3, f4, f5 = ev.feedforward
    ff = (m0 * f0, m1 * f1, m2 * f2, m3 * f3, m4 * f4, m5 * f5)
    p_t, d_t = _neg_masked_gain(mask, g.pd.kp_tuple, e), _neg_masked_gain(mask, g.pd.kd_tuple, e_dot)
    if phi > 0.0:  # _sign inlined
        sg_t = tuple([-m * k_hat * max(-1.0, min(1.0, v / phi)) for m, v in zip(mask, e_dot)])
    else:
        sg_t = tuple([-m * k_hat * (0.0 if v == 0.0 else math.copysign(1.0, v))
                      for m, v in zip(mask, e_dot)])
    return ff, p_t, d_t, sg_t


def _neg_masked_gain(mask: Sequence[float], k: Vec, x: Vec) -> Vec:
    """-mask * k * x for six axes, written out (the P and D terms of eq. 27)."""
    m0, m1, m2, m3, m4, m5 = mask
    k0, k1, k2, k3, k4, k5 = k
    x0, x1, x2, x3, x4, x5 = x
    return (-m0 * k0 * x0, -m1 * k1 * x1, -m2 * k2 * x2, -m3 * k3 * x3, -m4 * k4 * x4, -m5 * k5 * x5)


def _bumpless_xi(m: PreparedModel, ev: EarthEval, ff: Vec, p_t: Vec, d_t: Vec, sg_t: Vec,
                 applied_body: Vec, mask: Sequence[float]) -> Vec:
    """Xi_hat with M_eta Xi = mask (ff + p + d + sign - J^-T applied), so the
    first tau_eta equals J^-T applied on the active axes (M_eta^-1 = J M^-1 J^T)."""
    att = ev.attitude
    target = frames.j_inv_t_times(att, applied_body)
    y = [mask[i] * (ff[i] + p_t[i] + d_t[i] + sg_t[i] - target[i]) for i in range(6)]
    return frames.j_times(att, m.solve_mass(frames.jt_times(att, y)))


def with_applied6(s: Rpd6State, applied_body: Sequence[float]) -> Rpd6State:
    """The state with the body wrench actually applied (after allocation)."""
    return s._replace(applied_body=tuple(float(x) for x in applied_body))


def pd_only(g: RpdGains6) -> RpdGains6:
    """The 6-DOF PD of eq. 9 as RPD gains: observer, gamma and K_hat zero (one implementation of the law)."""
    zero = np.zeros(6)
    eso = SmEsoGains6(g.eso.lam, zero, zero, zero, zero, g.eso.scheme)
    return RpdGains6(g.pd, eso, 0.0, RpdOptions(bumpless=False))
