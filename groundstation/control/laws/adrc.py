"""ADRC: PD with model feed-forward + a linear extended-state observer (the rival of RPD's SM-ESO).

Active disturbance rejection control in the form ArduPilot ships it
(``libraries/AC_PID/AC_ADRC.{h,cpp}``: bandwidths ``WC``, ``WO``, control gain
``B0``, the linear zone ``DELTA`` of Han's ``fal`` and the model ``ORDR``),
written for the heave axis (order 2: depth is the double integral of the
force). The plant, as the observer sees it (NED, z depth, positive down):

    z_dd = a_known(z_dot) + b0 F + f,     b0 = b0_scale / m_z

``f`` is the *total* disturbance (what the model does not know: mismatch,
net-buoyancy error, external forces) in m/s^2, the quantity RPD's SM-ESO
calls Xi_hat (eq. 26). ``a_known = -(d(w) w + g_z) / m_z`` are the model's known
terms, the drift the SM-ESO is given too (``sm_eso.heave_drift``), so ADRC and
RPD differ only in the observer: RPD's is sliding-mode on sigma = z_dot + lam z
with the estimator's rate as input, this one is linear on the depth alone.
With ``model_terms = false`` a_known is 0 and the feed-forward keeps only the
reference acceleration: the classic "total disturbance" ADRC.

Observer (third order, poles at -wo, AC_ADRC's order-2 gains):

    e   = z1 - y
    z1' = z2 - 3 wo e
    z2' = z3 - 3 wo^2 fal(e, 1/2, delta) + a_known + b0 F_applied
    z3' = -wo^3 fal(e, 1/4, delta)

    fal(e, a, delta) = e / delta^(1-a)     for |e| <= delta
                     = |e|^a sgn(e)        otherwise      (Han's nonlinear gain)

With the default ``delta_m`` = 1 m (AC_ADRC's DELTA 1.0) every depth error of
a tracking run is inside the linear zone: the linear ESO (LESO). Explicit
Euler at the control period, as AC_ADRC, and as RPD's explicit SM-ESO: the
observer is advanced at the start of a step over the interval since the
previous one, with the force actually delivered there (``notify_applied``;
AC_ADRC feeds its limited output back the same way) and the previous
sample's e. ``y`` is the depth of the loop's estimate (the controller
interface hands every law the same ``PoseMeasurement``).

Control law (force form of AC_ADRC's order-2 law, tracking a trajectory):

    F = ff + p_term + d_term - z3 / b0
    ff = m_z z_dd_d + d(w) z_dot_d + g_z    (the PD's feed-forward, eq. 9; m_z z_dd_d alone
                                            without model terms)
    p_term = -Kp e_z, d_term = -Kd e_z_dot

AC_ADRC writes Kp = wc^2, Kd = 2 wc per unit b0; here they are the PD's gains
in N/m and N s/m (Kp = m_z wc^2, Kd = 2 m_z wc with wc = 1 rad/s is AC_ADRC's
law at WC = 1 rad/s and the shipped PD). ``feedback = "eso"`` closes the PD
part on the observer's z1, z2 (AC_ADRC: e1 = target - z1, e2 = -z2);
``"estimator"`` on the loop's depth and rate estimate, as PD and RPD do.
AC_ADRC's extra factor 1/(e^2 + 1) on z3 (e in m) differs from 1 by < 1e-4 on
these errors and is left out.

With ``accel_blend_rad_s`` > 0 the law uses z3 blended with the accelerometer's
direct measurement of f, y_a = a_meas - (a_known + b0 F_applied), by the same
complementary pair as RPD's (``control.estimation.accel_blend``, docs/design.md §15);
the observer itself is unchanged. 0 (the default) is AC_ADRC's law.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from groundstation.control import schema
from groundstation.control.estimation.accel_blend import BLEND_GAINS, blend_alpha, blend_step, lag_mean
from groundstation.control.interface import (
    AxisTerms,
    ControlOutput,
    PoseMeasurement,
    TermsByColumn,
    Vec,
    delivered_heave_n,
    heave_output,
    heave_wrench,
)
from groundstation.control.laws.default_gains import pd_defaults
from groundstation.control.laws.model_views import heave_feedforward
from groundstation.control.laws.pd_gains import PD_AXIS_GAINS, PdGains
from groundstation.control.laws.rpd_law import terms_buffer
from groundstation.control.laws.sm_eso import heave_known_drift
from groundstation.control.schema import Gain
from groundstation.core import jit as jit_mode
from groundstation.core.jit import jit, jittable
from groundstation.core.model import HeaveParams, heave_params
from groundstation.core.params import VehicleParams
from groundstation.core.types import HEAVE_ONLY, PoseReference

FEEDBACK = ("eso", "estimator")

ADRC_OWN_GAINS: schema.Schema = (
    Gain(
        "wo_rad_s", "rad/s", "observer bandwidth wo: ESO poles at -wo (AC_ADRC WO)", low=0.0, low_open=True, high=1000.0
    ),
    Gain(
        "b0_scale",
        "1",
        "b0 = b0_scale / m_z, the control gain the ESO assumes (AC_ADRC B0; 1: the model's)",
        low=0.0,
        low_open=True,
    ),
    Gain(
        "delta_m",
        "m",
        "linear zone of fal() in the ESO (AC_ADRC DELTA; 1 m: linear for every error here)",
        low=0.0,
        low_open=True,
    ),
    Gain(
        "feedback",
        "-",
        "the PD part closes on the ESO's z1, z2 (AC_ADRC) or on the loop's estimate",
        kind="choice",
        choices=FEEDBACK,
    ),
    Gain(
        "model_terms",
        "-",
        "give the ESO and feed-forward the model's known terms, as RPD has them "
        "(false: classic total-disturbance ADRC)",
        kind="bool",
    ),
    Gain("bumpless", "-", "start the observer so the first output equals the force applied before", kind="bool"),
)
"""ADRC's own gains (the rest are the PD's)."""

ADRC_GAINS: schema.Schema = schema.for_axes(PD_AXIS_GAINS, HEAVE_ONLY) + ADRC_OWN_GAINS + BLEND_GAINS
"""The heave ADRC's gains, flat: Kp, Kd and the observer's."""

DEFAULT_WO_RAD_S = {"leonard": 6.0, "bluerov2": 6.0, "bluerov2_heavy": 6.0}
"""Shipped observer bandwidth per preset (any other vehicle: 6 rad/s); see ``adrc_defaults``."""


@dataclass(frozen=True, slots=True)
class AdrcGains:
    """Heave ADRC gains (ranges in ``ADRC_GAINS``).

    Attributes:
        pd: Kp, Kd of the PD part, N/m and N s/m.
        wo_rad_s: observer bandwidth, rad/s.
        b0_scale: b0 relative to the model's 1 / m_z.
        delta_m: fal's linear zone, m.
        feedback: "eso" (z1, z2) or "estimator" (the loop's estimate) for the PD part.
        model_terms: the model's known terms in the observer and the feed-forward.
        bumpless: start the observer at the force applied before engagement.
        accel_blend_rad_s: crossover of the accelerometer-aided z3, rad/s (0: the ESO alone).
        accel_filter_rad_s: wq of its low-pass on the accelerometer's measurement, rad/s.
        accel_lag_s: the thrusters' lag it applies to the delivered force, s.
        accel_warmup_s: its warm-up (the observer's estimate alone), s.
    """

    pd: PdGains
    wo_rad_s: float
    b0_scale: float = 1.0
    delta_m: float = 1.0
    feedback: str = "eso"
    model_terms: bool = True
    bumpless: bool = True
    accel_blend_rad_s: float = 0.0
    accel_filter_rad_s: float = 8.0
    accel_lag_s: float = 0.0
    accel_warmup_s: float = 2.0

    def __post_init__(self) -> None:
        schema.check(
            ADRC_OWN_GAINS + BLEND_GAINS, {g.name: getattr(self, g.name) for g in ADRC_OWN_GAINS + BLEND_GAINS}
        )

    def as_dict(self) -> dict[str, Any]:
        """The gains by their ``ADRC_GAINS`` names."""
        return {
            "kp_n_m": self.pd.kp_n_m,
            "kd_n_s_m": self.pd.kd_n_s_m,
            **{g.name: getattr(self, g.name) for g in ADRC_OWN_GAINS},
            "accel_blend_rad_s": self.accel_blend_rad_s,
            "accel_filter_rad_s": self.accel_filter_rad_s,
            "accel_lag_s": self.accel_lag_s,
            "accel_warmup_s": self.accel_warmup_s,
        }

    @staticmethod
    def of(values: Mapping[str, Any]) -> AdrcGains:
        """From a complete flat mapping (``schema.merge`` output)."""
        v = values
        return AdrcGains(
            PdGains.uniform(float(v["kp_n_m"]), float(v["kd_n_s_m"])),
            float(v["wo_rad_s"]),
            float(v["b0_scale"]),
            float(v["delta_m"]),
            str(v["feedback"]),
            bool(v["model_terms"]),
            bool(v["bumpless"]),
            float(v["accel_blend_rad_s"]),
            float(v["accel_filter_rad_s"]),
            float(v["accel_lag_s"]),
            float(v["accel_warmup_s"]),
        )


def adrc_defaults(params: VehicleParams) -> AdrcGains:
    """The shipped ADRC gains for ``params``: the PD's Kp, Kd (AC_ADRC's law at wc = 1 rad/s) and wo.

    wo = 6 rad/s: AC_ADRC's default is wo = 2 wc (WC 6.28, WO 12.56 for a rate loop); at
    wc = 1 rad/s that is 2 rad/s, which left the payload and buoyancy steps of the
    disturbance classes to a slow integrator-like recovery; 6 rad/s is the fastest
    that keeps the depth sensor's noise (1.5 mm at 50 Hz) off the thrusters about as well
    as RPD's observer does (docs/study/index.md).
    """
    return AdrcGains(
        pd_defaults(params), DEFAULT_WO_RAD_S.get(params.name, 6.0), accel_lag_s=params.thruster.time_constant_s
    )


def adrc_accel_defaults(params: VehicleParams) -> AdrcGains:
    """ADRC's defaults with the accelerometer blend on (``default_gains.ACCEL_BLEND_RAD_S``)."""
    from dataclasses import replace

    from groundstation.control.laws.default_gains import ACCEL_BLEND_RAD_S

    return replace(adrc_defaults(params), accel_blend_rad_s=ACCEL_BLEND_RAD_S)


@jittable
def fal(e: float, alpha: float, delta: float) -> float:
    """Han's fal(e, alpha, delta): linear e / delta^(1-alpha) within delta, |e|^alpha sgn(e) beyond."""
    if abs(e) <= delta:
        return e / delta ** (1.0 - alpha)
    return math.copysign(abs(e) ** alpha, e)


class AdrcState(NamedTuple):
    """Observer state between steps (``AdrcController.state``; the kernel keeps it as floats, ``A_*``).

    Attributes:
        z1: depth estimate, m.
        z2: depth-rate estimate, m/s.
        z3: total disturbance estimate f, m/s^2.
        e: z1 - y at the last sample, m (the explicit scheme's correction).
        known_accel: a_known at the last sample, m/s^2.
        applied_force_n: earth heave force applied since the last sample, N.
        engaged: False until the first step after a reset.
        bumpless_force_n: the force the first output should equal (NaN: none).
    """

    z1: float
    z2: float
    z3: float
    e: float
    known_accel: float
    applied_force_n: float
    engaged: bool
    bumpless_force_n: float


A_Z1, A_Z2, A_Z3, A_E, A_KNOWN, A_APPLIED, A_ENGAGED, A_BUMPLESS = range(8)
"""The kernel's state: the fields of ``AdrcState`` in order (engaged 1 or 0)."""
A_BLEND_E, A_BLEND_VALID, A_BLEND_Y, A_LAG = 8, 9, 10, 11
"""Then the accelerometer blend's e, its count of measurements (0: none), its y_f, and the delivered force
through the thrusters' lag, N (``accel_blend``)."""
ADRC_STATE_SIZE = 12

K_MASS, K_LIN, K_QUAD, K_RESTORING, K_KP, K_KD, K_WO, K_B0_SCALE, K_DELTA, K_ESO, K_MODEL = range(11)
K_BLEND, K_BLEND_Q, K_LAG, K_WARMUP = 11, 12, 13, 14
"""The kernel's constants: the heave model, the gains, feedback on the ESO (1), the model terms (1)
and the blend's crossover and filter (rad/s; crossover 0: off) and lag (s)."""


def adrc_constants(hp: HeaveParams, g: AdrcGains) -> Any:
    """The heave model and the gains as ``adrc_kernel`` takes them (an array when compiled, else a tuple)."""
    flat = (
        hp.mass_kg,
        hp.linear_damping_n_s_m,
        hp.quadratic_damping_n_s2_m2,
        hp.restoring_n,
        g.pd.kp_n_m,
        g.pd.kd_n_s_m,
        g.wo_rad_s,
        g.b0_scale,
        g.delta_m,
        1.0 if g.feedback == "eso" else 0.0,
        1.0 if g.model_terms else 0.0,
        g.accel_blend_rad_s,
        g.accel_filter_rad_s,
        g.accel_lag_s,
        g.accel_warmup_s,
    )
    values = tuple(float(x) for x in flat)
    return np.array(values, dtype=np.float64) if jit_mode.ENABLED else values


def adrc_state(g: AdrcGains, applied_force_n: float = math.nan) -> Any:
    """State for (re)engagement; the next step initialises the observer on its sample."""
    st: Any = np.zeros(ADRC_STATE_SIZE) if jit_mode.ENABLED else [0.0] * ADRC_STATE_SIZE
    st[A_BUMPLESS] = applied_force_n if g.bumpless else math.nan
    return st


@jittable
def known_accel(c: Any, depth_rate_m_s: float) -> float:
    """a_known = -(d(w) w + g_z) / m_z, the model's drift (0 without model terms), m/s^2."""
    if c[K_MODEL] == 0.0:
        return 0.0
    return heave_known_drift(c[K_MASS], c[K_LIN], c[K_QUAD], c[K_RESTORING], 0.0, depth_rate_m_s)


@jit
def adrc_kernel(
    c: Any,
    st: Any,
    depth_m: float,
    depth_rate_m_s: float,
    accel_down_m_s2: float,
    z_d: float,
    rate_d: float,
    accel_d: float,
    roll_rad: float,
    pitch_rad: float,
    dt_s: float,
    out: Any,
) -> None:
    """One heave ADRC step (module docstring): the observer advanced over the last interval, then the
    law. Writes the body wrench and the heave terms into ``out`` (``rpd_law.TERMS`` layout: ``command``
    the earth heave force, N, positive down; ``disturbance_est`` z3) and advances ``st``."""
    mass, wo, delta = c[K_MASS], c[K_WO], c[K_DELTA]
    b0 = c[K_B0_SCALE] / mass
    engaged = st[A_ENGAGED] != 0.0
    if engaged and dt_s > 0.0:  # explicit Euler over the interval, with the previous sample's e
        e = st[A_E]
        z1 = st[A_Z1] + dt_s * (st[A_Z2] - 3.0 * wo * e)
        z2 = st[A_Z2] + dt_s * (st[A_Z3] - 3.0 * wo * wo * fal(e, 0.5, delta) + st[A_KNOWN] + b0 * st[A_APPLIED])
        z3 = st[A_Z3] - dt_s * wo * wo * wo * fal(e, 0.25, delta)
    elif engaged:
        z1, z2, z3 = st[A_Z1], st[A_Z2], st[A_Z3]
    else:
        z1, z2, z3 = depth_m, depth_rate_m_s, 0.0
    f_hat = z3
    if c[K_BLEND] > 0.0:  # z3 with the accelerometer's measurement of f (accel_blend, design §15)
        y_a = math.nan
        if engaged:
            x0 = st[A_LAG] if st[A_BLEND_VALID] != 0.0 else st[A_APPLIED]
            applied_mean, st[A_LAG] = lag_mean(x0, st[A_APPLIED], c[K_LAG], dt_s)
            y_a = accel_down_m_s2 - (st[A_KNOWN] + b0 * applied_mean)
        if y_a - y_a == 0.0:
            alpha_c, alpha_q = blend_alpha(c[K_BLEND], dt_s), blend_alpha(c[K_BLEND_Q], dt_s)
            warmup_steps = c[K_WARMUP] / dt_s if dt_s > 0.0 else 0.0
            st[A_BLEND_E], st[A_BLEND_Y], st[A_BLEND_VALID], f_hat = blend_step(
                alpha_c, alpha_q, warmup_steps, st[A_BLEND_E], st[A_BLEND_Y], st[A_BLEND_VALID], z3, y_a
            )
        else:
            st[A_BLEND_VALID] = 0.0
    y, w = (z1, z2) if c[K_ESO] != 0.0 else (depth_m, depth_rate_m_s)
    e_z, e_dot = y - z_d, w - rate_d  # eq. 9 on heave (the PD's law, ADRC's feedback)
    ff = heave_feedforward(mass, c[K_LIN], c[K_QUAD], c[K_RESTORING], accel_d, rate_d, w)
    p_term, d_term = -c[K_KP] * e_z, -c[K_KD] * e_dot
    if c[K_MODEL] == 0.0:
        ff = mass * accel_d
    bumpless = st[A_BUMPLESS]
    if not engaged and bumpless == bumpless:  # not NaN: start at the applied force
        z3 = f_hat = b0 * (ff + p_term + d_term - bumpless)
    dist_term = -f_hat / b0
    force = ff + p_term + d_term + dist_term
    i = 2
    out[6 + i], out[12 + i], out[18 + i], out[24 + i], out[30 + i] = force, ff, p_term, d_term, dist_term
    out[36 + i], out[42 + i], out[48 + i], out[54 + i] = 0.0, f_hat, e_z, e_dot
    out[0], out[1], out[2], out[3], out[4], out[5] = heave_wrench(force, roll_rad, pitch_rad)
    st[A_Z1], st[A_Z2], st[A_Z3], st[A_E] = z1, z2, z3, z1 - depth_m
    st[A_KNOWN], st[A_APPLIED], st[A_ENGAGED], st[A_BUMPLESS] = known_accel(c, depth_rate_m_s), force, 1.0, math.nan


class AdrcController:
    """Heave ADRC behind the controller interface: PD + feed-forward + linear ESO (module docstring).

    ``reset`` restarts the observer on the next sample; with ``bumpless`` its first
    output equals the heave force of ``applied_body``. ``notify_applied`` replaces the
    force the observer assumes was applied over the last tick (anti-windup by
    construction, as AC_ADRC feeds back its limited output). A non-finite
    measurement is rejected (counted in ``rejected``) and the previous output repeated.
    The step is ``adrc_kernel`` (``core.jit``).
    """

    axes = HEAVE_ONLY
    __slots__ = ("name", "hp", "adrc_gains", "rejected", "_constants", "_st", "_last", "_saturated", "_attitude")

    def __init__(self, hp: HeaveParams, gains: AdrcGains, name: str = "adrc") -> None:
        self.name, self.hp, self.adrc_gains = name, hp, gains
        self._constants = adrc_constants(hp, gains)
        self._st = adrc_state(gains)
        self.rejected = 0
        self._last = heave_output(AxisTerms(), PoseMeasurement.heave(0.0, 0.0))
        self._saturated = False
        self._attitude = (0.0, 0.0)

    @property
    def state(self) -> AdrcState:
        """The observer's state between steps (for displays and tests)."""
        v = [float(x) for x in self._st]
        return AdrcState(v[0], v[1], v[2], v[3], v[4], v[5], v[6] != 0.0, v[7])

    def reset(self, meas: PoseMeasurement, applied_body: Vec | None) -> None:
        """Restart the observer (bumpless to the heave force of ``applied_body`` if given)."""
        target = math.nan if applied_body is None else delivered_heave_n(applied_body, meas.eta[3], meas.eta[4])
        self._st = adrc_state(self.adrc_gains, target)
        self._saturated = False

    def step(self, meas: PoseMeasurement, ref: PoseReference, dt_s: float) -> ControlOutput:
        """The observer advanced over the last interval, then the law on the heave axis."""
        if not meas.finite_on(self.axes):
            self.rejected += 1
            return self._last
        eta, eta_dot = meas.eta, meas.eta_dot
        roll, pitch = float(eta[3]), float(eta[4])
        out = terms_buffer()
        adrc_kernel(
            self._constants,
            self._st,
            float(eta[2]),
            float(eta_dot[2]),
            float(meas.accel[2]),
            float(ref.pose[2]),
            float(ref.rate[2]),
            float(ref.accel[2]),
            roll,
            pitch,
            float(dt_s),
            out,
        )
        self._attitude = (roll, pitch)
        body = tuple(out[:6].tolist()) if jit_mode.ENABLED else tuple(out[:6])
        self._last = ControlOutput(body, HEAVE_ONLY, TermsByColumn(out, (2,)), 0.0, self._saturated)
        return self._last

    def notify_applied(self, applied_body: Vec, saturated: bool) -> None:
        """Feed the delivered heave force to the observer."""
        applied_n = delivered_heave_n(applied_body, *self._attitude)
        if math.isfinite(applied_n):
            self._st[A_APPLIED] = applied_n
        self._saturated = saturated

    def gains(self) -> dict[str, Any]:
        """Kp, Kd and the observer's gains (``ADRC_GAINS``)."""
        return self.adrc_gains.as_dict()


def build(params: VehicleParams, gains: AdrcGains, name: str = "adrc") -> AdrcController:
    """The heave ADRC on the nominal ``params`` (the registry's factory; ``name`` its registry name)."""
    return AdrcController(heave_params(params), gains, name)
