"""The PD / RPD control law, written once for every axis set (paper eqs. 9, 20-28).

    e = eta - eta_d (angles by the shortest way),  e_dot = eta_dot - eta_dot_d
    tau_eta = M_eta eta_dd_d + C_eta eta_dot_d + D_eta eta_dot_d + g_eta
              - Kp e - Kd e_dot - M_eta d_hat - K_hat Sign(e_dot)        (eq. 27)
    K_hat'  = gamma ||e_dot||                                             (eq. 28)
    tau     = J^T tau_eta

on the active axes A of an axis set; every other axis gets no earth wrench
(left to passive stability or to the pilot). PD (eq. 9) is the same law with
the observer and the sign term off (``LawGains.observer`` False). ``d_hat`` is
the SM-ESO's Xi_hat (eqs. 20-26, ``sm_eso.eso_advance`` per axis), or, with
``accel_blend_rad_s`` > 0 on the linear axes the accelerometer measures, that
Xi_hat blended with the accelerometer's direct measurement of the disturbance
(``control.estimation.accel_blend``, docs/design.md §15).

The nominal model enters through one of two *model views* (``control.laws.model_views``):
the heave reduction at level attitude (docs/design.md §6, the paper's experiment, axis
set ``z``: m_z z_dd + d(w) w + g_z = tau_z, its force reaching the body as
F_z R^T e_z), or the full earth-frame model of eq. 2 for any axis set
(``core.model_earth``). Either gives the feed-forward on A, the products with
M_eta, the observer's known acceleration F + Lambda x2 + G tau_eta and the map
tau = J^T tau_eta.

Order of one step (as the paper's explicit scheme, forward Euler at the control
period): the observer is first advanced over the interval since the previous
step with the wrench actually applied there (the commanded one unless
``notify_applied`` replaced it), then the law uses that current d_hat.
Options (``rpd.RpdOptions``): K_hat bound, initial K_hat, boundary layer and
bumpless engagement (Xi_hat initialised so that the first output equals the
wrench applied before).

The step is ``law_kernel``, ``@jit`` (``core.jit``): with the ``[fast]`` extra one
call into compiled code per tick, without it the same source as Python. The law's
gains and its view's model travel as one flat float sequence (``law_constants``),
its state as one float sequence the kernel updates (``law_state``: layout ``S_*``),
the step's body wrench and per-axis terms as another (``TERMS``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol

import numpy as np

from groundstation.control.estimation.accel_blend import blend_alpha, blend_step, lag_mean
from groundstation.control.interface import (
    AxisTerms,
    ControlOutput,
    PoseMeasurement,
    TermsByColumn,
    delivered_heave_n,
    heave_wrench,
)
from groundstation.control.laws import model_views as views
from groundstation.control.laws.rpd_gains import RpdOptions
from groundstation.control.laws.sm_eso import SmEsoGains, eso_advance, heave_known_drift
from groundstation.core import frames
from groundstation.core import jit as jit_mode
from groundstation.core.frames import PITCH_LIMIT_RAD, SingularAttitudeError, ssa
from groundstation.core.jit import jit, jittable
from groundstation.core.model_earth import earth_acceleration_of, earth_fast_of, earth_mass_times_of
from groundstation.core.types import AXES, AxisSet, PoseReference

Vec = tuple[float, ...]


class ModelView(Protocol):
    """The nominal model as the law sees it on its active axes (``control.laws.model_views``)."""

    axes: AxisSet
    index: tuple[int, ...]

    def constants(self) -> list[float]:
        """The view's part of ``law_constants`` (``model_views``: kind, then its model's floats)."""


@dataclass(frozen=True)
class LawGains:
    """Gains of the law on the active axes (same order as the view's ``index``).

    Attributes:
        kp, kd: Kp and Kd per active axis (N/m, N s/m; N m/rad, N m s/rad).
        eso: observer gains per active axis.
        gamma: K_hat' = gamma ||e_dot|| (eq. 28).
        options: practical options (``rpd.RpdOptions``).
        observer: False for PD (eq. 9): no observer, no sign term, no bumpless start.
        kd_filter_hz: cut-off of the first-order low-pass on e_dot in the Kd term, Hz (0: off). The
            observer and the sign term keep the unfiltered rate. Exact discretisation at each step's dt:
            e_f += (1 - exp(-2 pi f dt)) (e_dot - e_f), started at e_dot on engagement.
        accel_blend_rad_s: crossover of the accelerometer-aided estimate on x, y, z, rad/s (0: the
            SM-ESO alone, the paper; ``accel_blend``).
        accel_filter_rad_s: wq of the blend's low-pass on the accelerometer's measurement, rad/s.
        accel_lag_s: the thrusters' lag the blend applies to the delivered wrench, s.
        accel_warmup_s: the blend's warm-up (the observer's estimate alone), s.
    """

    kp: Vec
    kd: Vec
    eso: tuple[SmEsoGains, ...]
    gamma: float
    options: RpdOptions
    observer: bool = True
    kd_filter_hz: float = 0.0
    accel_blend_rad_s: float = 0.0
    accel_filter_rad_s: float = 8.0
    accel_lag_s: float = 0.0
    accel_warmup_s: float = 2.0
    lam: Vec = field(default=(), init=False, repr=False, compare=False)
    """Lambda per active axis (eq. 20), from ``eso`` (cached)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "lam", tuple(g.lam for g in self.eso))


# ---- the flat constants -------------------------------------------------------------
C_N, C_OBSERVER, C_GAMMA, C_KHAT_MAX, C_KHAT_INITIAL, C_PHI, C_BUMPLESS, C_FC = range(8)
C_INDEX = 8
"""Six slots: the eta index of each active axis, in order (unused slots 0)."""
C_ACTIVE = 14
"""Six slots: 1 on the active eta indices, 0 elsewhere."""
C_AXIS = 20
"""Eight per axis slot: kp, kd, lam, k1, k2, mu1, mu2, implicit (1 or 0)."""
C_BLEND = C_AXIS + 8 * 6
"""The accelerometer blend's crossover wc, rad/s (0: off), then its filter wq, rad/s, lag T, s, warm-up, s."""
C_VIEW = C_BLEND + 4
"""The view's constants (``model_views``): its kind, then its model."""

# ---- the state ------------------------------------------------------------------------
S_ENGAGED, S_KHAT, S_RATE_F_VALID, S_BUMPLESS = range(4)
S_TARGET = 4
"""Six: the body wrench the first output should equal (when ``S_BUMPLESS``)."""
S_APPLIED = 10
"""Six: the wrench applied since the last sample, in the view's form (heave: its earth force first)."""
S_LAST = 16
"""The view's evaluation at the last sample (heave: rate, roll, pitch; earth: R, T rows, sines and
cosines, drift_body, J_dot nu, eta_dot: 40 floats)."""
S_AXIS = S_LAST + 40
"""Four per axis slot: sigma_hat, xi_hat, sigma, the filtered e_dot."""
S_BLEND = S_AXIS + 4 * 6
"""Three per axis slot: the blend's e, its count of measurements (0: none), its y_f (``accel_blend``)."""
S_LAG = S_BLEND + 3 * 6
"""Six: the delivered wrench through the thrusters' lag (view's form); 1 once it is started; six: its
mean over the last interval."""
STATE_SIZE = S_LAG + 13

TERMS = 6 + 9 * 6
"""The step's output: the body wrench, then the nine ``AxisTerms`` fields, six floats each (eta order)."""
T_COMMAND, T_FF, T_P, T_D, T_DIST, T_SIGN, T_XI, T_ERROR, T_RATE = (6 + 6 * f for f in range(9))


def law_constants(view: ModelView, g: LawGains) -> Any:
    """The law's gains and the view's model as ``law_kernel`` takes them (a float array when the
    kernels are compiled, else a tuple)."""
    index = view.index
    o = g.options
    head = [
        float(len(index)),
        1.0 if g.observer else 0.0,
        g.gamma,
        o.k_hat_max,
        o.k_hat_initial,
        o.boundary_layer_m_s,
        1.0 if o.bumpless else 0.0,
        g.kd_filter_hz,
    ]
    slots = [float(i) for i in index] + [0.0] * (6 - len(index))
    active = [1.0 if i in index else 0.0 for i in range(6)]
    axes: list[float] = []
    for k in range(6):
        if k < len(index):
            e = g.eso[k]
            axes += [g.kp[k], g.kd[k], e.lam, e.k1, e.k2, e.mu1, e.mu2, 1.0 if e.scheme == "implicit" else 0.0]
        else:
            axes += [0.0] * 8
    flat = [
        float(x)
        for x in (
            *head,
            *slots,
            *active,
            *axes,
            g.accel_blend_rad_s,
            g.accel_filter_rad_s,
            g.accel_lag_s,
            g.accel_warmup_s,
            *view.constants(),
        )
    ]
    return np.array(flat, dtype=np.float64) if jit_mode.ENABLED else tuple(flat)


def law_state(initial_k_hat: float) -> Any:
    """A fresh state (not engaged: the next step initialises the observer)."""
    st: Any = np.zeros(STATE_SIZE) if jit_mode.ENABLED else [0.0] * STATE_SIZE
    st[S_KHAT] = initial_k_hat
    return st


def terms_buffer() -> Any:
    """Where one step writes its wrench and terms (``TERMS`` floats)."""
    return np.empty(TERMS) if jit_mode.ENABLED else [0.0] * TERMS


@jittable
def _heave_model(c: Any) -> tuple[float, float, float, float]:
    """(m_z, |Z_w|, |Z_|w|w||, g_z) of the heave view (``model_views.V_HEAVE``)."""
    o = C_VIEW + views.V_HEAVE
    return c[o], c[o + 1], c[o + 2], c[o + 3]


@jittable
def _six(c: Any, o: int) -> Vec:
    return (c[o], c[o + 1], c[o + 2], c[o + 3], c[o + 4], c[o + 5])


@jittable
def _rows(c: Any, o: int) -> Any:
    return (_six(c, o), _six(c, o + 6), _six(c, o + 12), _six(c, o + 18), _six(c, o + 24), _six(c, o + 30))


@jittable
def _three(c: Any, o: int) -> tuple[float, float, float]:
    return (c[o], c[o + 1], c[o + 2])


@jittable
def _earth_model(c: Any) -> Any:
    """(diagonal, M's diagonal, M's rows, M^-1's diagonal, M^-1's rows, D_lin, D_quad, moments) of the
    earth view (``model_views.V_EARTH``; zeros in a heave view's constants)."""
    o = C_VIEW + views.V_EARTH
    diagonal = c[o] != 0.0
    rows = _NO_ROWS if diagonal else _rows(c, o + 7)  # a diagonal M needs only its diagonals
    inv_rows = _NO_ROWS if diagonal else _rows(c, o + 49)
    return (
        diagonal,
        _six(c, o + 1),
        rows,
        _six(c, o + 43),
        inv_rows,
        _six(c, o + 85),
        _six(c, o + 91),
        (c[o + 97], c[o + 98], c[o + 99], c[o + 100]),
    )


_NO_ROWS = ((0.0,) * 6,) * 6


@jittable
def _store_attitude(st: Any, att: frames.Attitude) -> None:
    """R's rows and the sines and cosines of roll and pitch (T follows from them)."""
    o = S_LAST
    (st[o], st[o + 1], st[o + 2]), (st[o + 3], st[o + 4], st[o + 5]), (st[o + 6], st[o + 7], st[o + 8]) = att.rot
    st[o + 18], st[o + 19], st[o + 20], st[o + 21] = att.sf, att.cf, att.st, att.ct


@jittable
def _stored_attitude(st: Any) -> frames.Attitude:
    o = S_LAST
    rot = (_three(st, o), _three(st, o + 3), _three(st, o + 6))
    sf, cf, sth, cth = st[o + 18], st[o + 19], st[o + 20], st[o + 21]
    return frames.Attitude(rot, frames._transform_rows(cf, sf, cth, sth), sf, cf, sth, cth)


@jit
def law_kernel(
    c: Any,
    st: Any,
    eta: Vec,
    eta_dot: Vec,
    accel_m: Vec,
    pose_d: Vec,
    rate_d: Vec,
    accel_d: Vec,
    dt_s: float,
    out: Any,
) -> int:
    """One step of eqs. 20-28 (or eq. 9 without the observer) on the view's axes (module docstring).

    Writes the body wrench tau = J^T tau_eta and the per-axis terms into ``out`` (``TERMS``) and
    advances ``st`` (the commanded wrench recorded as applied; ``law_applied`` corrects it).
    Returns 0; 2 for a measurement the view cannot use (NaN or inf on an active axis, or, on the
    earth-frame view, in the attitude); 1 at |pitch| >= pi/2 - 1e-6 (Assumption 1). Nothing is
    written then.
    """
    eta, eta_dot, pose_d, rate_d, accel_d = _f6(eta), _f6(eta_dot), _f6(pose_d), _f6(rate_d), _f6(accel_d)
    accel_m = _f6(accel_m)
    n = int(c[C_N])
    earth = c[C_VIEW] != 0.0
    needed = 0.0
    for i in range(6):
        if c[C_ACTIVE + i] != 0.0:
            needed += eta[i] + eta_dot[i]
        elif earth and i > 2:  # the attitude is always needed (J)
            needed += eta[i]
    if not needed - needed == 0.0:  # every needed value finite (inf - inf and NaN are not 0)
        return 2
    observer = c[C_OBSERVER] != 0.0
    engaged = st[S_ENGAGED] != 0.0
    observe = observer and engaged
    # the view at this sample: feed-forward on each eta index, and (earth) the model terms
    ff: Vec = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    w = eta_dot[2]
    if earth:
        diagonal, diag, rows, inv_diag, inv_rows, lin, quad, moments = _earth_model(c)
        if not abs(eta[4]) < PITCH_LIMIT_RAD:
            return 1
        rate, accel = rate_d, accel_d
        masked = False
        for i in range(6):
            if c[C_ACTIVE + i] == 0.0 and (rate_d[i] != 0.0 or accel_d[i] != 0.0):
                masked = True
        if masked:  # the reference of an axis under no control never feeds forward into another
            m = _six(c, C_ACTIVE)
            rate = (
                m[0] * rate_d[0],
                m[1] * rate_d[1],
                m[2] * rate_d[2],
                m[3] * rate_d[3],
                m[4] * rate_d[4],
                m[5] * rate_d[5],
            )
            accel = (
                m[0] * accel_d[0],
                m[1] * accel_d[1],
                m[2] * accel_d[2],
                m[3] * accel_d[3],
                m[4] * accel_d[4],
                m[5] * accel_d[5],
            )
        ed: Vec = eta_dot
        total = ed[0] + ed[1] + ed[2] + ed[3] + ed[4] + ed[5]
        if not total - total == 0.0:  # a rate without a source: zero in the model terms
            ed = (
                _finite_or_0(ed[0]),
                _finite_or_0(ed[1]),
                _finite_or_0(ed[2]),
                _finite_or_0(ed[3]),
                _finite_or_0(ed[4]),
                _finite_or_0(ed[5]),
            )
        ff, drift, jdot_nu, att = earth_fast_of(diagonal, diag, rows, lin, quad, moments, eta, ed, rate, accel)
    else:
        mass, d_lin, d_quad, restoring = _heave_model(c)
        ff = (
            0.0,
            0.0,
            views.heave_feedforward(mass, d_lin, d_quad, restoring, accel_d[2], rate_d[2], w),
            0.0,
            0.0,
            0.0,
        )
    # the observer's known acceleration over the last interval (eq. 25), from the last sample's view
    acc: Vec = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    last_rate: Vec = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    if observe:
        if earth:
            last_att = _stored_attitude(st)
            last_drift = _six(st, S_LAST + 22)
            last_jdot = _six(st, S_LAST + 28)
            last_rate = _six(st, S_LAST + 34)
            acc = earth_acceleration_of(
                diagonal, inv_diag, inv_rows, last_att, last_drift, last_jdot, _six(st, S_APPLIED)
            )
        else:
            last_rate = (0.0, 0.0, st[S_LAST], 0.0, 0.0, 0.0)
    fc = c[C_FC]
    alpha = 1.0 - math.exp(-2.0 * math.pi * fc * max(dt_s, 0.0)) if fc > 0.0 and engaged else 0.0
    if fc > 0.0 and not engaged:
        alpha = 1.0  # engagement: the filter starts at the rate error
    rate_f_valid = st[S_RATE_F_VALID] != 0.0
    wc_blend = c[C_BLEND]
    alpha_blend = blend_alpha(wc_blend, dt_s) if wc_blend > 0.0 else 0.0
    alpha_q = blend_alpha(c[C_BLEND + 1], dt_s) if wc_blend > 0.0 else 0.0
    warmup_steps = c[C_BLEND + 3] / dt_s if dt_s > 0.0 else 0.0
    # the blend's known part: the delivered wrench through the thrusters' lag, its mean over the interval
    acc_lag: Vec = acc
    applied_lag = st[S_APPLIED]
    if wc_blend > 0.0:
        if not observe:
            st[S_LAG + 6] = 0.0
        else:
            started = st[S_LAG + 6] != 0.0
            nw = 6 if earth else 1
            for k in range(nw):
                u = st[S_APPLIED + k]
                st[S_LAG + 7 + k], st[S_LAG + k] = lag_mean(st[S_LAG + k] if started else u, u, c[C_BLEND + 2], dt_s)
            st[S_LAG + 6] = 1.0
            applied_lag = st[S_LAG + 7]
            if earth:
                acc_lag = earth_acceleration_of(
                    diagonal, inv_diag, inv_rows, last_att, last_drift, last_jdot, _six(st, S_LAG + 7)
                )
    norm2 = 0.0
    for k in range(n):
        i = int(c[C_INDEX + k])
        a = C_AXIS + 8 * k
        kp, kd, lam = c[a], c[a + 1], c[a + 2]
        x, xd = eta[i], eta_dot[i]
        ek, vk = x - pose_d[i], xd - rate_d[i]
        if i > 2:  # an angle: the error the shortest way round
            ek = ssa(ek)
        out[T_ERROR + i], out[T_RATE + i], out[T_FF + i] = ek, vk, ff[i]
        out[T_P + i] = -kp * ek
        vf = vk
        if alpha != 0.0:
            if rate_f_valid:
                vf = st[S_AXIS + 4 * k + 3] + alpha * (vk - st[S_AXIS + 4 * k + 3])
            st[S_AXIS + 4 * k + 3] = vf
        out[T_D + i] = -kd * vf
        norm2 += vk * vk
        if observer:
            sig = xd + lam * x  # eq. 20
            s = S_AXIS + 4 * k
            known = 0.0
            if observe:
                if earth:
                    known = acc[i] + lam * last_rate[i]
                else:
                    mass, d_lin, d_quad, restoring = _heave_model(c)
                    drift_h = heave_known_drift(mass, d_lin, d_quad, restoring, lam, last_rate[2])
                    known = drift_h + st[S_APPLIED] / mass
                sh, xi = eso_advance(
                    c[a + 3],
                    c[a + 4],
                    c[a + 5],
                    c[a + 6],
                    c[a + 7] != 0.0,
                    st[s],
                    st[s + 1],
                    st[s + 2],
                    sig,
                    known,
                    dt_s,
                )
            else:
                sh, xi = sig, 0.0
            st[s], st[s + 1], st[s + 2] = sh, xi, sig
            if wc_blend > 0.0 and i < 3:  # the accelerometer-aided estimate (accel_blend, design §15)
                b = S_BLEND + 3 * k
                if not observe:
                    y_a = math.nan
                elif earth:
                    y_a = accel_m[i] - acc_lag[i]
                else:
                    lagged = (st[S_APPLIED] - applied_lag) / c[C_VIEW + views.V_HEAVE]
                    y_a = accel_m[i] - (known - lam * last_rate[i] - lagged)
                if y_a - y_a == 0.0:
                    st[b], st[b + 2], st[b + 1], _ = blend_step(
                        alpha_blend, alpha_q, warmup_steps, st[b], st[b + 2], st[b + 1], xi, y_a
                    )
                else:
                    st[b + 1] = 0.0
    st[S_RATE_F_VALID] = 1.0 if alpha != 0.0 else 0.0
    if not observer:
        for k in range(n):
            i = int(c[C_INDEX + k])
            out[T_COMMAND + i] = out[T_FF + i] + out[T_P + i] + out[T_D + i]
            out[T_DIST + i], out[T_SIGN + i], out[T_XI + i] = 0.0, 0.0, 0.0
        st[S_KHAT] = 0.0
    else:
        k_hat = st[S_KHAT]
        if engaged:  # eq. 28, bounded by k_hat_max
            norm = abs(out[T_RATE + int(c[C_INDEX])]) if n == 1 else math.sqrt(norm2)
            k_hat = min(k_hat + max(dt_s, 0.0) * c[C_GAMMA] * norm, c[C_KHAT_MAX])
        st[S_KHAT] = k_hat
        phi = c[C_PHI]
        for k in range(n):
            i = int(c[C_INDEX + k])
            vk = out[T_RATE + i]
            if phi > 0.0:
                out[T_SIGN + i] = -k_hat * max(-1.0, min(1.0, vk / phi))
            else:  # Sign, 0 at 0
                out[T_SIGN + i] = -k_hat * (0.0 if vk == 0.0 else math.copysign(1.0, vk))
            b = S_BLEND + 3 * k
            out[T_XI + i] = st[b + 2] + st[b] if st[b + 1] != 0.0 else st[S_AXIS + 4 * k + 1]
        if not engaged and st[S_BUMPLESS] != 0.0:  # Xi_hat so that the first output is the applied wrench
            if earth:
                _bumpless_earth(c, st, n, diagonal, diag, rows, att, out)
            else:
                i = 2
                target = delivered_heave_n(_six(st, S_TARGET), eta[3], eta[4])
                out[T_XI + i] = (out[T_FF + i] + out[T_P + i] + out[T_D + i] + out[T_SIGN + i] - target) / c[
                    C_VIEW + views.V_HEAVE
                ]
            for k in range(n):
                st[S_AXIS + 4 * k + 1] = out[T_XI + int(c[C_INDEX + k])]
                b = S_BLEND + 3 * k
                if st[b + 1] != 0.0:
                    st[b] = out[T_XI + int(c[C_INDEX + k])] - st[b + 2]
        if earth:
            xi6 = _embed(c, n, out, T_XI)
            m_xi = earth_mass_times_of(diagonal, diag, rows, att, xi6)
        else:
            m_xi = (0.0, 0.0, c[C_VIEW + views.V_HEAVE] * out[T_XI + 2], 0.0, 0.0, 0.0)
        for k in range(n):
            i = int(c[C_INDEX + k])
            out[T_DIST + i] = -m_xi[i]
            out[T_COMMAND + i] = out[T_FF + i] + out[T_P + i] + out[T_D + i] + out[T_DIST + i] + out[T_SIGN + i]
    # tau = J^T tau_eta, recorded as the wrench applied until ``law_applied`` says otherwise
    if earth:
        body = frames.jt_times(att, _embed(c, n, out, T_COMMAND))
        for k in range(6):
            out[k] = body[k]
            st[S_APPLIED + k] = body[k]
        _store_attitude(st, att)
        for k in range(6):
            st[S_LAST + 22 + k] = drift[k]
            st[S_LAST + 28 + k] = jdot_nu[k]
            st[S_LAST + 34 + k] = ed[k]
    else:
        f = out[T_COMMAND + 2]
        out[0], out[1], out[2], out[3], out[4], out[5] = heave_wrench(f, eta[3], eta[4])
        st[S_APPLIED] = f
        st[S_LAST], st[S_LAST + 1], st[S_LAST + 2] = w, eta[3], eta[4]
    st[S_ENGAGED] = 1.0
    st[S_BUMPLESS] = 0.0
    return 0


@jittable
def _f6(t: Any) -> Vec:
    """Six floats from a six-sequence of numbers (a tuple with an int in it indexes like floats after)."""
    return (float(t[0]), float(t[1]), float(t[2]), float(t[3]), float(t[4]), float(t[5]))


@jittable
def _finite_or_0(v: float) -> float:
    return v if v - v == 0.0 else 0.0


@jittable
def _embed(c: Any, n: int, out: Any, column: int) -> Vec:
    """Six floats: ``out``'s column on the active axes, 0 elsewhere."""
    v0 = v1 = v2 = v3 = v4 = v5 = 0.0
    for k in range(n):
        i = int(c[C_INDEX + k])
        x = out[column + i]
        if i == 0:
            v0 = x
        elif i == 1:
            v1 = x
        elif i == 2:
            v2 = x
        elif i == 3:
            v3 = x
        elif i == 4:
            v4 = x
        else:
            v5 = x
    return (v0, v1, v2, v3, v4, v5)


@jittable
def _unit(i: int) -> Vec:
    return (
        1.0 if i == 0 else 0.0,
        1.0 if i == 1 else 0.0,
        1.0 if i == 2 else 0.0,
        1.0 if i == 3 else 0.0,
        1.0 if i == 4 else 0.0,
        1.0 if i == 5 else 0.0,
    )


@jittable
def _bumpless_earth(
    c: Any, st: Any, n: int, diagonal: bool, diag: Vec, rows: Any, att: frames.Attitude, out: Any
) -> None:
    """Xi_hat on A (into ``out``'s Xi column) with (M_eta Xi)_A = ff + p + d + sign - (J^-T target)_A."""
    target = frames.j_inv_t_times(att, _six(st, S_TARGET))
    a = np.zeros((6, 7))  # [M_eta on A | right-hand side], solved by elimination with partial pivoting
    for k in range(n):
        col = earth_mass_times_of(diagonal, diag, rows, att, _unit(int(c[C_INDEX + k])))
        for r in range(n):
            a[r, k] = col[int(c[C_INDEX + r])]
    for r in range(n):
        i = int(c[C_INDEX + r])
        a[r, n] = out[T_FF + i] + out[T_P + i] + out[T_D + i] + out[T_SIGN + i] - target[i]
    solve_in_place(a, n)
    for k in range(n):
        out[T_XI + int(c[C_INDEX + k])] = a[k, n]


@jittable
def solve_in_place(a: Any, n: int) -> None:
    """Solve the n x n system [A | b] held in ``a`` (n rows, column n the right-hand side) by
    Gaussian elimination with partial pivoting; the solution replaces column n."""
    for p in range(n):
        best, pivot = abs(a[p, p]), p
        for r in range(p + 1, n):
            if abs(a[r, p]) > best:
                best, pivot = abs(a[r, p]), r
        if pivot != p:
            for k in range(n + 1):
                a[p, k], a[pivot, k] = a[pivot, k], a[p, k]
        for r in range(p + 1, n):
            f = a[r, p] / a[p, p]
            for k in range(p, n + 1):
                a[r, k] -= f * a[p, k]
    for p in range(n - 1, -1, -1):
        s = a[p, n]
        for k in range(p + 1, n):
            s -= a[p, k] * a[k, n]
        a[p, n] = s / a[p, p]


@jit
def law_applied(c: Any, st: Any, b0: float, b1: float, b2: float, b3: float, b4: float, b5: float) -> None:
    """The body wrench actually delivered over the last tick, in the view's form (heave: its earth
    force at the last sample's attitude, NaN if not finite), for the next step's observer."""
    if st[S_ENGAGED] == 0.0:
        return
    if c[C_VIEW] != 0.0:
        st[S_APPLIED], st[S_APPLIED + 1], st[S_APPLIED + 2] = b0, b1, b2
        st[S_APPLIED + 3], st[S_APPLIED + 4], st[S_APPLIED + 5] = b3, b4, b5
        return
    applied_n = delivered_heave_n((b0, b1, b2, b3, b4, b5), st[S_LAST + 1], st[S_LAST + 2])
    st[S_APPLIED] = applied_n if applied_n - applied_n == 0.0 else math.nan


class LawState(NamedTuple):
    """The law's state between steps, as figures (per active axis unless noted).

    Attributes:
        sigma_hat, xi_hat, sigma: observer state at the last sample (eqs. 20, 25, 26).
        k_hat: K_hat.
        applied: the wrench applied since the last sample, in the view's form (heave: its earth
            force, N; earth: the body wrench).
        engaged: a step ran since the last reset.
    """

    sigma_hat: Vec
    xi_hat: Vec
    sigma: Vec
    k_hat: float
    applied: Any
    engaged: bool


class LawController:
    """The law on a model view behind the controller interface (``interface.Controller``).

    ``reset`` restarts the observer and K_hat (bumpless to ``applied_body`` when the
    options ask for it); ``notify_applied`` feeds the delivered wrench back to the
    observer (anti-windup by construction). A measurement the view cannot use (NaN on
    an axis it needs) is rejected, counted in ``rejected``, and the previous output
    repeated. ``ref=None`` holds the pose seen at engagement.

    Args:
        name: the registry name ("pd", "rpd").
        view: the model view (its axes are the controller's).
        gains: the law's gains on those axes.
        gains_dict: the flat gains reported by ``gains()`` (the registry's keys).
    """

    __slots__ = (
        "name",
        "axes",
        "view",
        "law_gains",
        "rejected",
        "_constants",
        "_st",
        "_gains_dict",
        "_last",
        "_saturated",
        "_hold",
    )

    def __init__(self, name: str, view: ModelView, gains: LawGains, gains_dict: dict[str, Any] | None = None) -> None:
        n = len(view.index)
        if not (len(gains.kp) == len(gains.kd) == len(gains.eso) == n):
            raise ValueError(f"{name}: gains for {len(gains.kp)} axes, the view has {n}")
        self.name, self.axes, self.view, self.law_gains = name, view.axes, view, gains
        self._constants = law_constants(view, gains)
        self._st = law_state(gains.options.k_hat_initial)
        self.rejected = 0
        self._gains_dict = dict(gains_dict or {})
        self._last = ControlOutput((0.0,) * 6, view.axes, tuple(AxisTerms() for _ in range(n)))
        self._saturated = False
        self._hold: PoseReference | None = None

    @property
    def state(self) -> LawState:
        """The state between steps (for displays and tests; the kernel keeps it as floats)."""
        st, n = self._st, len(self.view.index)
        axis = [[float(st[S_AXIS + 4 * k + j]) for k in range(n)] for j in range(3)]
        earth = self._constants[C_VIEW] != 0.0
        applied = tuple(float(st[S_APPLIED + k]) for k in range(6)) if earth else float(st[S_APPLIED])
        return LawState(
            tuple(axis[0]), tuple(axis[1]), tuple(axis[2]), float(st[S_KHAT]), applied, st[S_ENGAGED] != 0.0
        )

    def reset(self, meas: PoseMeasurement, applied_body: Sequence[float] | None = None) -> None:
        """Restart observer and K_hat; hold ``meas.eta`` when a step gets no reference."""
        g = self.law_gains
        self._st = st = law_state(g.options.k_hat_initial)
        if applied_body is not None and g.observer and g.options.bumpless:
            st[S_BUMPLESS] = 1.0
            for k, x in enumerate(applied_body):
                st[S_TARGET + k] = float(x)
        self._hold = PoseReference.hold(tuple(0.0 if x != x else x for x in meas.eta))
        self._saturated = False

    def step(self, meas: PoseMeasurement, ref: PoseReference | None, dt_s: float) -> ControlOutput:
        """One tick of the law (``law_kernel``).

        Raises:
            SingularAttitudeError: at |pitch| >= pi/2 - 1e-6 (Assumption 1) on the earth-frame view.
        """
        if ref is None:
            if self._hold is None:
                self._hold = PoseReference.hold(tuple(0.0 if x != x else x for x in meas.eta))
            ref = self._hold
        out = terms_buffer()
        eta = meas.eta
        code = law_kernel(
            self._constants, self._st, eta, meas.eta_dot, meas.accel, ref.pose, ref.rate, ref.accel, dt_s, out
        )
        if code == 2:
            self.rejected += 1
            return self._last
        if code:
            frames.check_pitch(eta[4])
            raise SingularAttitudeError(f"pitch {eta[4]!r} rad: the 6-DOF controller refuses to run there")
        body = tuple(out[:6].tolist()) if jit_mode.ENABLED else tuple(out[:6])
        self._last = ControlOutput(body, self.axes, TermsByColumn(out, self.view.index), self._k_hat(), self._saturated)
        return self._last

    def _k_hat(self) -> float:
        return float(self._st[S_KHAT])

    def notify_applied(self, applied_body: Sequence[float], saturated: bool = False) -> None:
        """The body wrench actually delivered this tick (after allocation)."""
        b0, b1, b2, b3, b4, b5 = applied_body
        law_applied(self._constants, self._st, float(b0), float(b1), float(b2), float(b3), float(b4), float(b5))
        self._saturated = saturated

    def gains(self) -> dict[str, Any]:
        """The gains by the registry's names (those of the active axes and the shared ones)."""
        return dict(self._gains_dict)


def axis_index(axes: AxisSet) -> tuple[int, ...]:
    """eta indices of an axis set."""
    return tuple(AXES.index(a) for a in axes)
