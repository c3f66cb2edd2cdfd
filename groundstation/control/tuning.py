"""Default heave gains of PD and RPD for a vehicle, from a few design knobs (``HeaveTuning``).

Kp = m_z wc^2, Kd = 2 zeta wc m_z (m_z the nominal heave mass, ``model.heave_params``);
the observer's linear part has a double pole at -wo (k1 = 2 wo, k2 = wo^2, mu2 = 1),
mu1 the weight of its sliding-mode terms. The shipped gains files
(``config/controllers/<vehicle>.toml``) hold these values, rounded.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from groundstation.control.pd import PdGains
from groundstation.control.rpd import RpdGains, RpdOptions
from groundstation.control.sm_eso import SmEsoGains
from groundstation.core.model import heave_params
from groundstation.core.params import VehicleParams


@dataclass(frozen=True, slots=True)
class HeaveTuning:
    """Design knobs from which heave gains are computed for a vehicle.

    Attributes:
        bandwidth_rad_s: wc, closed-loop PD natural frequency, rad/s.
        damping_ratio: zeta.
        observer_rad_s: wo, rad/s.
        mu1: sliding-mode weight of the observer.
        lam: Lambda of eq. 20, 1/s.
        gamma: K_hat adaptation gain (eq. 28), N/m.
        k_hat_max: K_hat bound, N (inf: the paper's law).
        scheme: observer discretisation.
    """

    bandwidth_rad_s: float = 1.0
    damping_ratio: float = 1.0
    observer_rad_s: float = 4.0
    mu1: float = 0.05
    lam: float = 1.0
    gamma: float = 0.1
    k_hat_max: float = 0.5
    scheme: Literal["explicit", "implicit"] = "explicit"


HEAVE_TUNING: dict[str, HeaveTuning] = {
    "leonard": HeaveTuning(observer_rad_s=3.0),
    "bluerov2": HeaveTuning(observer_rad_s=3.0),
    "bluerov2_heavy": HeaveTuning(observer_rad_s=4.0),
}
"""Per-preset tuning; any other vehicle uses ``HeaveTuning()``.

Chosen on a heave-only stand with 2 mm RMS depth noise at 50 Hz, 10 ms latency,
70 ms thruster lag and the Kalman depth-rate estimator, and confirmed on the
shipped simulator (README, Table I): a faster observer rejects the disturbed
case better but passes more sensor noise into Xi_hat (nominal RMSE). The
BlueROV2 Heavy's tiny net buoyancy (-1 N) makes its disturbed case mild, so it
gets the faster observer. The sign term is kept small (gamma, K_hat bound):
with noisy e_dot it only adds thrust chatter.
"""


def tuning_of(params: VehicleParams) -> HeaveTuning:
    """The tuning of a preset (by name), else the generic one."""
    return HEAVE_TUNING.get(params.name, HeaveTuning())


def pd_defaults(params: VehicleParams, t: HeaveTuning | None = None) -> PdGains:
    """Heave PD gains for ``params``: Kp = m_z wc^2, Kd = 2 zeta wc m_z."""
    t = t or tuning_of(params)
    m = heave_params(params).mass_kg
    return PdGains(m * t.bandwidth_rad_s**2, 2.0 * t.damping_ratio * t.bandwidth_rad_s * m)


def rpd_defaults(params: VehicleParams, t: HeaveTuning | None = None) -> RpdGains:
    """Heave RPD gains for ``params``: the PD's, the observer at wo, gamma and the K_hat bound."""
    t = t or tuning_of(params)
    eso = SmEsoGains.from_bandwidth(t.observer_rad_s, t.mu1, t.lam, t.scheme)
    return RpdGains(pd_defaults(params, t), eso, t.gamma, RpdOptions(k_hat_max=t.k_hat_max))
