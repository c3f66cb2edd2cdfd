"""Robust PD: PD + SM-ESO disturbance compensation + adaptive sign term (eqs. 27-28).

    tau_eta = M_eta eta_dd_d + C_eta eta_dot_d + D_eta eta_dot_d + g_eta
              - Kp e - Kd e_dot - M_eta d_hat - K_hat Sign(e_dot)        (eq. 27)
    K_hat'  = gamma ||e_dot||                                             (eq. 28)

``d_hat`` is the SM-ESO's Xi_hat (``sm_eso.py``), or with ``accel_blend_rad_s`` > 0
that Xi_hat blended with the accelerometer's measurement of the disturbance on the
linear axes (``control.estimation.accel_blend``, docs/design.md §15; 0, the default,
is the paper's observer). Order of one step: the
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

This module declares RPD's gains and options; the law is ``control.laws.rpd_law`` (one
implementation for every axis set), its controllers are built by ``control.laws.law_controllers``.
K_hat is one scalar for all active axes, as in the paper (eq. 28 uses ||e_dot||),
so it is in N on the force axes and N m on the moment axes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from groundstation.control import schema
from groundstation.control.estimation.accel_blend import BLEND_GAINS
from groundstation.control.laws.pd_gains import PD_GAINS, PdGains
from groundstation.control.laws.sm_eso import ESO_GAINS, SmEsoGains
from groundstation.control.schema import Gain

OPTION_GAINS: schema.Schema = (
    Gain("k_hat_max", "N", "upper bound on K_hat (inf: the paper's unbounded eq. 28)", low=0.0, allow_inf=True),
    Gain("k_hat_initial", "N", "K_hat at engagement (<= k_hat_max)", low=0.0),
    Gain("boundary_layer_m_s", "m/s", "phi of sat(e_dot / phi) in place of Sign (0: Sign, the paper)", low=0.0),
    Gain("bumpless", "-", "start the observer so the first output equals the force applied before", kind="bool"),
)
"""RPD's practical options (not in the paper when they differ from the defaults)."""

RPD_OWN_GAINS: schema.Schema = (Gain("gamma", "N/m", "adaptation gain of K_hat' = gamma |e_dot| (eq. 28)", low=0.0),)

ESO_XY_GAINS: schema.Schema = (
    Gain("lam_xy", "1/s", "Lambda of sigma on x and y (eq. 20)", low=0.0, low_open=True, axis="x"),
    Gain(
        "k1_xy",
        "1/s",
        "K1 on x and y (eq. 25): a position fix is slow and late, so its observer is slower",
        low=0.0,
        axis="x",
    ),
    Gain("k2_xy", "1/s^2", "K2 on x and y (eq. 26)", low=0.0, axis="x"),
)
"""The observer's gains on the horizontal axes (mu1, mu2 and the scheme are shared)."""

RPD_GAINS: schema.Schema = PD_GAINS + ESO_GAINS + ESO_XY_GAINS + BLEND_GAINS + RPD_OWN_GAINS + OPTION_GAINS
"""RPD's gains, flat: the PD's, the observer's (and its accelerometer blend), gamma and the options."""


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
            raise schema.GainsError(
                "(gains)", "k_hat_initial", f"must be <= k_hat_max ({self.k_hat_max}), got {self.k_hat_initial}"
            )


@dataclass(frozen=True, slots=True)
class RpdGains:
    """RPD gains: the PD's (per axis), the observer's (the same on every axis), and gamma of eq. 28.

    Attributes:
        pd: Kp, Kd per axis (eq. 27 uses the PD's gains).
        eso: SM-ESO gains (eqs. 20-26), used on each active axis but x and y.
        eso_xy: the observer on x and y (None: ``eso``), slower: a position fix is 5-10 Hz and late.
        accel_blend_rad_s: crossover wc of the accelerometer-aided estimate, rad/s (0: the paper's SM-ESO).
        accel_filter_rad_s: wq of its low-pass on the accelerometer's measurement, rad/s.
        accel_lag_s: the thrusters' lag it applies to the delivered wrench, s.
        accel_warmup_s: its warm-up (the observer's estimate alone), s.
        gamma: adaptation gain of K_hat' = gamma |e_dot|, N s/m per s (N/m).
        options: practical options (defaults = the paper's law).
    """

    pd: PdGains
    eso: SmEsoGains
    gamma: float
    options: RpdOptions = field(default_factory=RpdOptions)
    eso_xy: SmEsoGains | None = None
    accel_blend_rad_s: float = 0.0
    accel_filter_rad_s: float = 8.0
    accel_lag_s: float = 0.0
    accel_warmup_s: float = 2.0

    def __post_init__(self) -> None:
        schema.check(RPD_OWN_GAINS, {"gamma": self.gamma})
        schema.check(BLEND_GAINS, {g.name: getattr(self, g.name) for g in BLEND_GAINS})

    @property
    def horizontal(self) -> SmEsoGains:
        """The observer's gains on x and y."""
        return self.eso_xy if self.eso_xy is not None else self.eso

    def as_dict(self) -> dict[str, Any]:
        """The gains by their ``RPD_GAINS`` names."""
        h = self.horizontal
        return {
            **self.pd.as_dict(),
            **{g.name: getattr(self.eso, g.name) for g in ESO_GAINS},
            "lam_xy": h.lam,
            "k1_xy": h.k1,
            "k2_xy": h.k2,
            "accel_blend_rad_s": self.accel_blend_rad_s,
            "accel_filter_rad_s": self.accel_filter_rad_s,
            "accel_lag_s": self.accel_lag_s,
            "accel_warmup_s": self.accel_warmup_s,
            "gamma": self.gamma,
            **{g.name: getattr(self.options, g.name) for g in OPTION_GAINS},
        }

    @staticmethod
    def of(values: Mapping[str, Any]) -> RpdGains:
        """From a complete flat mapping (``schema.merge`` output)."""
        v = values
        eso = SmEsoGains(float(v["lam"]), float(v["k1"]), float(v["k2"]), float(v["mu1"]), float(v["mu2"]), v["scheme"])
        opts = RpdOptions(
            float(v["k_hat_max"]), float(v["k_hat_initial"]), float(v["boundary_layer_m_s"]), bool(v["bumpless"])
        )
        eso_xy = SmEsoGains(float(v["lam_xy"]), float(v["k1_xy"]), float(v["k2_xy"]), eso.mu1, eso.mu2, eso.scheme)
        return RpdGains(
            PdGains.of(v),
            eso,
            float(v["gamma"]),
            opts,
            eso_xy,
            float(v["accel_blend_rad_s"]),
            float(v["accel_filter_rad_s"]),
            float(v["accel_lag_s"]),
            float(v["accel_warmup_s"]),
        )
