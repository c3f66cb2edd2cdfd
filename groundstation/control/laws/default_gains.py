"""Default gains of PD and RPD for a vehicle, from a few design knobs (``HeaveTuning``).

Per axis i: Kp_i = M_ii wc^2, Kd_i = 2 zeta wc M_ii, with M_ii the nominal mass
(inertia) of that axis including added mass (``model.mass_matrix``; for depth
m_z, ``model.heave_params``) and wc the bandwidth of its kind: depth and the
horizontal axes at ``bandwidth_rad_s``, the three angles at
``attitude_bandwidth_rad_s``;
the observer's linear part has a double pole at -wo (k1 = 2 wo, k2 = wo^2, mu2 = 1),
mu1 the weight of its sliding-mode terms. The shipped gains files
(``config/controllers/<vehicle>.toml``) hold these values, rounded.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from groundstation.control.laws.pd_gains import PdGains
from groundstation.control.laws.rpd_gains import RpdGains, RpdOptions
from groundstation.control.laws.sm_eso import SmEsoGains
from groundstation.core.model import heave_params, mass_matrix
from groundstation.core.params import VehicleParams


@dataclass(frozen=True, slots=True)
class HeaveTuning:
    """Design knobs from which heave gains are computed for a vehicle.

    Attributes:
        bandwidth_rad_s: wc, closed-loop PD natural frequency of depth, rad/s.
        horizontal_bandwidth_rad_s: wc of x and y, rad/s (slower: the position fix is 5-10 Hz and late).
        attitude_bandwidth_rad_s: wc of roll, pitch and yaw, rad/s.
        damping_ratio: zeta.
        observer_rad_s: wo, rad/s.
        horizontal_observer_rad_s: wo on x and y, rad/s.
        mu1: sliding-mode weight of the observer.
        lam: Lambda of eq. 20, 1/s.
        gamma: K_hat adaptation gain (eq. 28), N/m.
        k_hat_max: K_hat bound, N (inf: the paper's law).
        scheme: observer discretisation.
    """

    bandwidth_rad_s: float = 1.0
    horizontal_bandwidth_rad_s: float = 0.5
    attitude_bandwidth_rad_s: float = 2.0
    damping_ratio: float = 1.0
    observer_rad_s: float = 4.0
    horizontal_observer_rad_s: float = 1.0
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
shipped simulator (docs/research/table-1.md): a faster observer rejects the disturbed
case better but passes more sensor noise into Xi_hat (nominal RMSE). The
BlueROV2 Heavy's tiny net buoyancy (-1 N) makes its disturbed case mild, so it
gets the faster observer. The sign term is kept small (gamma, K_hat bound):
with noisy e_dot it only adds thrust chatter.
"""


def tuning_of(params: VehicleParams) -> HeaveTuning:
    """The tuning of a preset (by name), else the generic one."""
    return HEAVE_TUNING.get(params.name, HeaveTuning())


def pd_defaults(params: VehicleParams, t: HeaveTuning | None = None) -> PdGains:
    """PD gains for ``params``: Kp_i = M_ii wc^2, Kd_i = 2 zeta wc M_ii per axis (depth: m_z)."""
    t = t or tuning_of(params)
    masses = [float(m) for m in np.diag(mass_matrix(params))]
    masses[2] = heave_params(params).mass_kg
    wc = (t.horizontal_bandwidth_rad_s,) * 2 + (t.bandwidth_rad_s,) + (t.attitude_bandwidth_rad_s,) * 3
    return PdGains(
        tuple(m * w**2 for m, w in zip(masses, wc)), tuple(2.0 * t.damping_ratio * w * m for m, w in zip(masses, wc))
    )


def rpd_defaults(params: VehicleParams, t: HeaveTuning | None = None) -> RpdGains:
    """RPD gains for ``params``: the PD's, the observer at wo, gamma and the K_hat bound."""
    t = t or tuning_of(params)
    eso = SmEsoGains.from_bandwidth(t.observer_rad_s, t.mu1, t.lam, t.scheme)
    eso_xy = SmEsoGains.from_bandwidth(t.horizontal_observer_rad_s, t.mu1, t.lam, t.scheme)
    return RpdGains(
        pd_defaults(params, t),
        eso,
        t.gamma,
        RpdOptions(k_hat_max=t.k_hat_max),
        eso_xy,
        accel_lag_s=params.thruster.time_constant_s,
    )


ACCEL_BLEND_RAD_S = 1.0
"""Crossover of the accelerometer-aided estimate of ``rpd_accel`` and ``adrc_accel``, rad/s
(docs/design.md §15): below the depth observer's bandwidth (3-4 rad/s), so the blend takes
the observer where it is right, and high enough that a step disturbance is the accelerometer's
within ~1 s; an accelerometer bias b still leaves no DC error (H(0) = 0)."""


def rpd_accel_defaults(params: VehicleParams, t: HeaveTuning | None = None) -> RpdGains:
    """RPD's defaults with the accelerometer blend on (``ACCEL_BLEND_RAD_S``)."""
    return replace(rpd_defaults(params, t), accel_blend_rad_s=ACCEL_BLEND_RAD_S)
