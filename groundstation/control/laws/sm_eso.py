"""Sliding-mode extended state observer, SM-ESO (paper eqs. 18-26; docs/design.md §4).

    x1 = eta, x2 = eta_dot,  sigma = x2 + Lambda x1                      (eq. 20)
    sigma_hat' = F(x) + Lambda x2 + G(x) tau_eta - K1 Phi1(s) + Xi_hat    (eq. 25)
    Xi_hat'    = -K2 Phi2(s),   s = sigma_tilde = sigma_hat - sigma       (eq. 26)
    phi1(s) = mu1 |s|^(1/2) sgn(s) + mu2 s
    phi2(s) = (mu1^2 / 2) sgn(s) + (3/2) mu1 mu2 |s|^(1/2) sgn(s) + mu2^2 s

with F = -M_eta^-1 (C_eta eta_dot + D_eta eta_dot + g_eta), G = M_eta^-1.
``Xi_hat`` (the paper's d_hat in eq. 27) estimates the lumped disturbance in
acceleration units, M_eta^-1 w. This is Moreno's generalised super-twisting
observer; all gains are per-axis (diagonal). It needs x2, the measured rate
(from ``differentiator.py``).

Timing. ``update`` advances the observer from the previous sample to the new
one, over the interval in which ``known_accel = F + Lambda x2 + G tau_eta``
acted (F at the previous sample, tau_eta the wrench actually applied), and
takes the new sigma. Two discretisations:

* ``"explicit"`` (the paper's): forward Euler, the correction uses the
  previous sample's s, so Xi_hat at t_k depends on data up to t_{k-1}.
* ``"implicit"``: backward Euler in s (Brogliato, Polyakov, Efimov, IEEE TAC
  65(11), 2020, for super-twisting), solved in closed form with the
  set-valued sgn; the discrete sliding motion is exact (s = 0 held without
  chattering) and Xi_hat does not chatter at steady state.

One axis at a time: ``eso_advance`` (plain floats, ``@jittable``: compiled kernels
call it) is the observer step of every axis of every controller (``control.laws.rpd_law``,
``adrc``); the caller supplies ``known_accel``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

from groundstation.control import schema
from groundstation.control.schema import Gain
from groundstation.core.jit import jittable
from groundstation.core.model import HeaveParams, heave_damping

Scheme = Literal["explicit", "implicit"]
SCHEMES = ("explicit", "implicit")

ESO_GAINS: schema.Schema = (
    Gain("lam", "1/s", "Lambda of the sliding variable sigma = z_dot + lam z (eq. 20)", low=0.0, low_open=True),
    Gain("k1", "1/s", "K1, observer gain on Phi1 (eq. 25)", low=0.0),
    Gain("k2", "1/s^2", "K2, observer gain on Phi2 (eq. 26)", low=0.0),
    Gain("mu1", "1", "mu1, weight of the sliding-mode |s|^1/2 and sgn terms of phi1, phi2", low=0.0),
    Gain("mu2", "1", "mu2, weight of the linear terms of phi1, phi2", low=0.0),
    Gain(
        "scheme",
        "-",
        "observer discretisation: explicit Euler (the paper) or implicit super-twisting",
        kind="choice",
        choices=SCHEMES,
    ),
)
"""The SM-ESO's gains (eqs. 20-26), one axis."""


@dataclass(frozen=True, slots=True)
class SmEsoGains:
    """Scalar (one-axis) observer gains of eqs. 20, 25, 26.

    Attributes:
        lam: Lambda, 1/s (> 0).
        k1: K1 (>= 0).
        k2: K2 (>= 0).
        mu1: mu1 (>= 0), weight of the sliding-mode (|s|^1/2, sgn) terms.
        mu2: mu2 (>= 0), weight of the linear terms.
        scheme: "explicit" (paper) or "implicit" discretisation.
    """

    lam: float
    k1: float
    k2: float
    mu1: float
    mu2: float
    scheme: Scheme = "explicit"

    def __post_init__(self) -> None:
        schema.check(ESO_GAINS, {g.name: getattr(self, g.name) for g in ESO_GAINS})

    @staticmethod
    def from_bandwidth(
        omega_rad_s: float, mu1: float = 0.5, lam: float = 1.0, scheme: Scheme = "explicit"
    ) -> SmEsoGains:
        """Gains whose linear part (mu2 = 1) has a double pole at -omega.

        With mu2 = 1 the linearised error dynamics are s'' + k1 s' + k2 s = 0,
        so k1 = 2 omega, k2 = omega^2; ``mu1`` adds the finite-time terms.
        """
        return SmEsoGains(lam, 2.0 * omega_rad_s, omega_rad_s * omega_rad_s, mu1, 1.0, scheme)


class EsoState(NamedTuple):
    """Observer state at the last sample (floats, one axis).

    Attributes:
        sigma_hat: sigma estimate, m/s (rad/s).
        xi_hat: Xi_hat = d_hat, disturbance estimate, m/s^2 (rad/s^2).
        sigma: measured sigma = x2 + Lambda x1 at the last sample.
    """

    sigma_hat: float
    xi_hat: float
    sigma: float


def phi1(g: SmEsoGains, s: float) -> float:
    """phi1(s) = mu1 |s|^(1/2) sgn(s) + mu2 s."""
    return g.mu1 * math.copysign(math.sqrt(abs(s)), s) + g.mu2 * s


def phi2(g: SmEsoGains, s: float) -> float:
    """phi2(s) = mu1^2/2 sgn(s) + 3/2 mu1 mu2 |s|^(1/2) sgn(s) + mu2^2 s (sgn(0) = 0)."""
    sgn = 0.0 if s == 0.0 else math.copysign(1.0, s)
    root = math.copysign(math.sqrt(abs(s)), s)
    return 0.5 * g.mu1 * g.mu1 * sgn + 1.5 * g.mu1 * g.mu2 * root + g.mu2 * g.mu2 * s


def init_state(sigma: float, xi_hat: float = 0.0) -> EsoState:
    """State on engagement: sigma_hat = sigma (s = 0), Xi_hat given."""
    return EsoState(sigma, xi_hat, sigma)


def update(g: SmEsoGains, s: EsoState, sigma_new: float, known_accel: float, dt_s: float) -> EsoState:
    """Advance one interval ``dt_s`` and take the new measured sigma (one axis).

    Args:
        g: gains (and scheme).
        s: state at the previous sample.
        sigma_new: measured x2 + lam x1 at the new sample.
        known_accel: F + lam x2 + G tau_eta over the interval, m/s^2.
        dt_s: interval, s (<= 0: only the measurement is replaced).
    """
    sigma_hat, xi_hat = advance(g, s.sigma_hat, s.xi_hat, s.sigma, sigma_new, known_accel, dt_s)
    return EsoState(sigma_hat, xi_hat, sigma_new)


def advance(
    g: SmEsoGains, sigma_hat: float, xi_hat: float, sigma: float, sigma_new: float, known_accel: float, dt_s: float
) -> tuple[float, float]:
    """``update`` on plain floats: (sigma_hat, Xi_hat) at the new sample (``eso_advance``).

    Args:
        g: gains of this axis.
        sigma_hat, xi_hat, sigma: the state at the previous sample.
        sigma_new: measured sigma at the new sample.
        known_accel: F + lam x2 + G tau_eta over the interval.
        dt_s: interval, s (<= 0: the estimates are kept).
    """
    return eso_advance(
        g.k1, g.k2, g.mu1, g.mu2, g.scheme == "implicit", sigma_hat, xi_hat, sigma, sigma_new, known_accel, dt_s
    )


@jittable
def eso_advance(
    k1: float,
    k2: float,
    mu1: float,
    mu2: float,
    implicit: bool,
    sigma_hat: float,
    xi_hat: float,
    sigma: float,
    sigma_new: float,
    known_accel: float,
    dt_s: float,
) -> tuple[float, float]:
    """One observer step on floats, the one every axis of every controller uses (the gains of
    ``SmEsoGains``, ``implicit`` for its scheme; see ``advance``)."""
    if dt_s <= 0.0:
        return sigma_hat, xi_hat
    h = dt_s
    if not implicit:  # phi1, phi2 inlined (hot path): one sqrt
        err = sigma_hat - sigma
        root = math.sqrt(abs(err))
        if err < 0.0:
            root, sgn = -root, -1.0
        else:
            sgn = 1.0 if err > 0.0 else 0.0
        p1 = mu1 * root + mu2 * err
        p2 = 0.5 * mu1 * mu1 * sgn + 1.5 * mu1 * mu2 * root + mu2 * mu2 * err
        return sigma_hat + h * (known_accel + xi_hat - k1 * p1), xi_hat - h * k2 * p2
    return _implicit(k1, k2, mu1, mu2, sigma_hat, xi_hat, sigma_new, known_accel, h)


@jittable
def _implicit(
    k1: float,
    k2: float,
    mu1: float,
    mu2: float,
    sigma_hat: float,
    xi_hat: float,
    sigma_new: float,
    known_accel: float,
    h: float,
) -> tuple[float, float]:
    """Backward Euler in s: s+ + h k1 phi1(s+) + h^2 k2 phi2(s+) = a, closed form.

    a = sigma_hat + h (known + xi) - sigma_new. Collecting terms:
    A s + B |s|^(1/2) sgn(s) + C Sgn(s) = a with A = 1 + h k1 mu2 + h^2 k2 mu2^2,
    B = h mu1 (k1 + 3/2 h k2 mu2), C = h^2 k2 mu1^2 / 2. If |a| <= C then s+ = 0
    and Sgn(s+) = a / C; else |s+|^(1/2) is the positive root of
    A r^2 + B r - (|a| - C) = 0.
    """
    a = sigma_hat + h * (known_accel + xi_hat) - sigma_new
    c_sgn = 0.5 * h * h * k2 * mu1 * mu1
    if a == 0.0:
        err = root = sgn = 0.0
    elif abs(a) <= c_sgn:
        err, root, sgn = 0.0, 0.0, a / c_sgn
    else:
        a_lin = 1.0 + h * k1 * mu2 + h * h * k2 * mu2 * mu2
        b_root = h * mu1 * (k1 + 1.5 * h * k2 * mu2)
        excess = abs(a) - c_sgn
        r = 2.0 * excess / (b_root + math.sqrt(b_root * b_root + 4.0 * a_lin * excess))
        sgn = 1.0 if a > 0.0 else -1.0
        err, root = sgn * r * r, sgn * r
    phi2_val = 0.5 * mu1 * mu1 * sgn + 1.5 * mu1 * mu2 * root + mu2 * mu2 * err
    return sigma_new + err, xi_hat - h * k2 * phi2_val


# ---------------------------------------------------------------------------
# Heave path (docs/design.md §6): F = -(d(w) w + g_z) / m_z, G = 1 / m_z.


def heave_sigma(g: SmEsoGains, depth_m: float, depth_rate_m_s: float) -> float:
    """sigma = z_dot + lam z (eq. 20, heave), m/s."""
    return depth_rate_m_s + g.lam * depth_m


def heave_drift(g: SmEsoGains, hp: HeaveParams, depth_rate_m_s: float) -> float:
    """F + lam x2 for heave: -(d(w) w + g_z) / m_z + lam w, m/s^2 (G = 1 / m_z)."""
    return heave_known_drift(
        hp.mass_kg, hp.linear_damping_n_s_m, hp.quadratic_damping_n_s2_m2, hp.restoring_n, g.lam, depth_rate_m_s
    )


@jittable
def heave_known_drift(mass_kg: float, lin: float, quad: float, restoring_n: float, lam: float, w: float) -> float:
    """``heave_drift`` on the heave model's floats (m_z, |Z_w|, |Z_|w|w||, g_z) and Lambda."""
    return -(heave_damping(lin, quad, w) * w + restoring_n) / mass_kg + lam * w
