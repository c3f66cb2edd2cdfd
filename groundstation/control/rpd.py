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

This module is the heave path (plain floats, the paper's experiment) and its
controller; the 6-DOF path of the same law is ``rpd6``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from groundstation.control import schema, sm_eso
from groundstation.control.interface import (
    AxisTerms,
    ControlOutput,
    PoseMeasurement,
    Vec,
    delivered_heave_n,
    heave_output,
)
from groundstation.control.pd import PD_GAINS, PdGains, pd_heave_terms
from groundstation.control.schema import Gain
from groundstation.control.sm_eso import ESO_GAINS, EsoState, SmEsoGains
from groundstation.core.model import HeaveParams
from groundstation.core.types import HEAVE_ONLY, DepthSample, PoseReference

OPTION_GAINS: schema.Schema = (
    Gain("k_hat_max", "N", "upper bound on K_hat (inf: the paper's unbounded eq. 28)", low=0.0, allow_inf=True),
    Gain("k_hat_initial", "N", "K_hat at engagement (<= k_hat_max)", low=0.0),
    Gain("boundary_layer_m_s", "m/s", "phi of sat(e_dot / phi) in place of Sign (0: Sign, the paper)", low=0.0),
    Gain("bumpless", "-", "start the observer so the first output equals the force applied before",
         kind="bool"),
)
"""RPD's practical options (not in the paper when they differ from the defaults)."""

RPD_OWN_GAINS: schema.Schema = (
    Gain("gamma", "N/m", "adaptation gain of K_hat' = gamma |e_dot| (eq. 28)", low=0.0),
)

RPD_GAINS: schema.Schema = PD_GAINS + ESO_GAINS + RPD_OWN_GAINS + OPTION_GAINS
"""The heave RPD's gains, flat: the PD's, the observer's, gamma and the options."""


@dataclass(frozen=True, slots=True)
class RpdOptions:
    """Practical options around eqs. 27-28 (see the module docstring; ranges in ``OPTION_GAINS``).

    Attributes:
        k_hat_max: upper bound on K_hat, N (inf = the paper's unbounded law).
        k_hat_initial: K_hat at engagement, N (<= k_hat_max).
        boundary_layer_m_s: phi of sat(e_dot / phi), m/s (0 = Sign, the paper).
        bumpless: initialise Xi_hat so the first output equals the applied force.
    """

    k_hat_max: float = math.inf
    k_hat_initial: float = 0.0
    boundary_layer_m_s: float = 0.0
    bumpless: bool = True

    def __post_init__(self) -> None:
        schema.check(OPTION_GAINS, {g.name: getattr(self, g.name) for g in OPTION_GAINS})
        if not self.k_hat_initial <= self.k_hat_max:
            raise schema.GainsError("(gains)", "k_hat_initial",
                                    f"must be <= k_hat_max ({self.k_hat_max}), got {self.k_hat_initial}")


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
        schema.check(RPD_OWN_GAINS, {"gamma": self.gamma})

    def as_dict(self) -> dict[str, Any]:
        """The gains by their ``RPD_GAINS`` names."""
        return {**self.pd.as_dict(), **{g.name: getattr(self.eso, g.name) for g in ESO_GAINS},
                "gamma": self.gamma, **{g.name: getattr(self.options, g.name) for g in OPTION_GAINS}}

    @staticmethod
    def of(values: Mapping[str, Any]) -> RpdGains:
        """From a complete flat mapping (``schema.merge`` output)."""
        v = values
        eso = SmEsoGains(float(v["lam"]), float(v["k1"]), float(v["k2"]), float(v["mu1"]), float(v["mu2"]),
                         v["scheme"])
        opts = RpdOptions(float(v["k_hat_max"]), float(v["k_hat_initial"]), float(v["boundary_layer_m_s"]),
                          bool(v["bumpless"]))
        return RpdGains(PdGains.of(v), eso, float(v["gamma"]), opts)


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
    ref: DepthSample,
    dt_s: float,
) -> tuple[AxisTerms, RpdHeaveState]:
    """One heave RPD step (eqs. 20-28). NED: force positive down, N.

    Args:
        hp: nominal heave parameters.
        g: gains.
        s: state from the previous step (or ``rpd_heave_reset``).
        depth_m, depth_rate_m_s: measured z and z_dot (m, m/s).
        ref: desired z_d, z_dot_d, z_dd_d.
        dt_s: time since the previous step, s.

    Returns:
        (the terms, whose ``command`` is the earth heave force, N; new state).
        The state records the commanded force as applied; use ``with_applied``
        to correct it. K_hat is ``state.k_hat``.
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
    terms = AxisTerms(force, ff, p_term, d_term, dist_term, sign_term, eso.xi_hat, e, e_dot)
    drift = sm_eso.heave_drift(eg, hp, depth_rate_m_s)
    return terms, RpdHeaveState(eso, k_hat, force, drift, True, math.nan)


def with_applied(s: RpdHeaveState, applied_force_n: float) -> RpdHeaveState:
    """The state with the force actually applied (e.g. after saturation), N."""
    return s._replace(applied_force_n=applied_force_n)


class RpdController:
    """Heave RPD (eqs. 20-28) behind the controller interface: PD + SM-ESO + adaptive sign term.

    ``reset`` restarts the observer and K_hat; with ``options.bumpless`` the
    first output equals the heave force of ``applied_body``. ``notify_applied``
    replaces the force the observer will assume was applied over the last tick
    (anti-windup by construction). A non-finite measurement is rejected
    (counted in ``rejected``) and the previous output repeated.
    """

    name = "rpd"
    axes = HEAVE_ONLY
    __slots__ = ("hp", "rpd_gains", "state", "rejected", "_last", "_saturated", "_meas")

    def __init__(self, hp: HeaveParams, gains: RpdGains) -> None:
        self.hp, self.rpd_gains = hp, gains
        self.state = rpd_heave_reset(gains)
        self.rejected = 0
        self._last = heave_output(AxisTerms(), PoseMeasurement.heave(0.0, 0.0))
        self._saturated = False
        self._meas = PoseMeasurement.heave(0.0, 0.0)

    def reset(self, meas: PoseMeasurement, applied_body: Vec | None) -> None:
        """Restart observer and K_hat (bumpless to the heave force of ``applied_body`` if given)."""
        roll, pitch = meas.eta[3], meas.eta[4]
        target = math.nan if applied_body is None else delivered_heave_n(applied_body, roll, pitch)
        self.state = rpd_heave_reset(self.rpd_gains, target)
        self._saturated = False

    def step(self, meas: PoseMeasurement, ref: PoseReference, dt_s: float) -> ControlOutput:
        """Eqs. 20-28 on the heave axis (observer advanced first, see the module docstring)."""
        z, w = meas.eta[2], meas.eta_dot[2]
        if not (math.isfinite(z) and math.isfinite(w)):
            self.rejected += 1
            return self._last
        terms, self.state = rpd_heave_step(self.hp, self.rpd_gains, self.state, z, w, ref, dt_s)
        self._meas = meas
        self._last = heave_output(terms, meas, self.state.k_hat, self._saturated)
        return self._last

    def notify_applied(self, applied_body: Vec, saturated: bool) -> None:
        """Feed the delivered heave force to the observer."""
        applied_n = delivered_heave_n(applied_body, self._meas.eta[3], self._meas.eta[4])
        if math.isfinite(applied_n):
            self.state = with_applied(self.state, applied_n)
        self._saturated = saturated

    def gains(self) -> dict[str, Any]:
        """Flat dict of the PD, observer, gamma and option values (``RPD_GAINS``)."""
        return self.rpd_gains.as_dict()

