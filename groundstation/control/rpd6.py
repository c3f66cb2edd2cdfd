"""Robust PD on several axes at once: eqs. 20-28 with the full pose (the 6-DOF path).

    tau_eta = M_eta eta_dd_d + C_eta eta_dot_d + D_eta eta_dot_d + g_eta
              - Kp e - Kd e_dot - M_eta d_hat - K_hat Sign(e_dot)        (eq. 27)
    K_hat'  = gamma ||e_dot|| (over the active axes)                      (eq. 28)
    tau     = J^T tau_eta

The law of ``rpd`` (same step order, same options) on every axis of an axis
set (``core.types.parse_axes``: "z", "z,yaw", "z,roll,pitch,yaw", "all");
inactive axes get zero earth wrench (left to passive stability). The model
terms are the nominal model's earth-frame terms (``core.model_earth``), on
floats per axis. PD is this law with the observer, gamma and K_hat at zero
(``pd_only``), so eq. 9 has one implementation here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, NamedTuple

import numpy as np

from groundstation.control import schema, sm_eso
from groundstation.control.interface import ControlOutput, PoseMeasurement, TermsByColumn
from groundstation.control.pd import PdGains6
from groundstation.control.rpd import RPD_OWN_GAINS, RpdOptions
from groundstation.control.sm_eso import EsoState, SmEsoGains, SmEsoGains6
from groundstation.control.tuning import HEAVE_TUNING, HeaveTuning
from groundstation.core import frames, model
from groundstation.core.model import PreparedModel
from groundstation.core.model_earth import EarthEval, earth_terms
from groundstation.core.params import VehicleParams
from groundstation.core.types import AXES, AxisSet, PoseReference, axis_mask, parse_axes

Vec = tuple[float, ...]
ControllerKind = Literal["pd", "rpd"]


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
        schema.check(RPD_OWN_GAINS, {"gamma": self.gamma})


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

    def terms_of(self, axes: tuple[int, ...]) -> TermsByColumn:
        """The terms of the axes of eta indices ``axes`` (made per axis when read)."""
        return TermsByColumn((self.tau_eta, self.feedforward, self.p_term, self.d_term, self.disturbance_term,
                              self.sign_term, self.d_hat, self.error, self.error_rate), axes)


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


def default_gains6(params: VehicleParams, tuning: HeaveTuning | None = None) -> RpdGains6:
    """Diagonal 6-DOF RPD gains: each axis tuned like heave on its own M diagonal."""
    t = tuning if tuning is not None else HEAVE_TUNING.get(params.name, HeaveTuning())
    m_diag = np.diag(model.mass_matrix(params))
    kp = m_diag * t.bandwidth_rad_s**2
    kd = 2.0 * t.damping_ratio * t.bandwidth_rad_s * m_diag
    eso = SmEsoGains6.uniform(SmEsoGains.from_bandwidth(t.observer_rad_s, t.mu1, t.lam, t.scheme))
    return RpdGains6(PdGains6(kp, kd), eso, t.gamma, RpdOptions(k_hat_max=t.k_hat_max))


class SixDofController:
    """PD or RPD on an axis set, behind the controller interface (``interface.Controller``).

    ``step`` returns the body wrench tau = J^T tau_eta and the terms of the
    active axes; ``ref=None`` holds the pose seen at engagement. The last
    step's full six-axis record is ``last_info``.

    Raises (from ``step``):
        SingularAttitudeError: if |pitch| >= pi/2 - 1e-6 (Assumption 1).
    """

    __slots__ = ("name", "axes", "model", "rpd6_gains", "mask", "state", "last_info", "_hold", "_saturated", "_pick")

    def __init__(self, params: VehicleParams, gains: RpdGains6, axes: str | AxisSet = "all",
                 kind: ControllerKind = "rpd") -> None:
        if kind == "pd":
            gains = pd_only(gains)
        elif kind != "rpd":
            raise ValueError(f"controller kind must be 'pd' or 'rpd', got {kind!r}")
        self.name = f"{kind}_6dof"
        self.axes = parse_axes(axes)
        self.model, self.rpd6_gains = model.prepare(params), gains
        self.mask = axis_mask(self.axes)
        self._pick = tuple(AXES.index(a) for a in self.axes)
        self.state = rpd6_reset(gains)
        self.last_info: SixDofInfo | None = None
        self._hold: PoseReference | None = None
        self._saturated = False

    def reset(self, meas: PoseMeasurement, applied_body: Sequence[float] | None = None) -> None:
        """Restart observer and K_hat; hold ``meas.eta`` when ``ref`` is None."""
        self.state = rpd6_reset(self.rpd6_gains, applied_body)
        self._hold = PoseReference.hold(meas.eta)
        self._saturated = False

    def step(self, meas: PoseMeasurement, ref: PoseReference | None, dt_s: float) -> ControlOutput:
        """One tick of eqs. 20-28 on the active axes (``rpd6_step``)."""
        if ref is None:
            if self._hold is None:
                self._hold = PoseReference.hold(meas.eta)
            ref = self._hold
        tau, info, self.state = rpd6_step(self.model, self.rpd6_gains, self.state, meas.eta,
                                          meas.eta_dot, ref, self.mask, dt_s)
        self.last_info = info
        return ControlOutput(tau, self.axes, info.terms_of(self._pick), info.k_hat, self._saturated)

    def notify_applied(self, applied_body: Sequence[float], saturated: bool = False) -> None:
        """The body wrench actually delivered this tick (after allocation)."""
        self.state = with_applied6(self.state, applied_body)
        self._saturated = saturated

    def gains(self) -> dict[str, Any]:
        """Kp, Kd per axis and the scalar gains (for logs)."""
        g = self.rpd6_gains
        return {"kp": list(g.pd.kp_tuple), "kd": list(g.pd.kd_tuple), "gamma": g.gamma,
                "k_hat_max": g.options.k_hat_max}


def make_six_dof_controller(params: VehicleParams, kind: ControllerKind = "rpd",
                            gains: RpdGains6 | None = None, axes: str | AxisSet = "all") -> SixDofController:
    """A 6-DOF controller with default gains unless given."""
    return SixDofController(params, gains if gains is not None else default_gains6(params), axes, kind)
