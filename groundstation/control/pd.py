"""PD trajectory tracking with model feed-forward (paper eq. 9, corrected; design.md §3).

    e = eta - eta_d,  e_dot = eta_dot - eta_dot_d
    tau_eta = M_eta eta_dd_d + C_eta eta_dot_d + D_eta eta_dot_d + g_eta - Kp e - Kd e_dot
    tau     = J^T tau_eta

The paper prints ``tau = -J^T [... + Kp e + Kd e_dot]``; the closed loop it
derives (eq. 10) needs the signs above. Matrices are the *nominal* ones (the
hats of eq. 7), evaluated at the measured state; they come from the one model
(``core.model``, ``core.model_earth``).

Two paths share the law:

* heave (the paper's experiment, design.md §6): plain floats,
  ``tau_z = m_z z_dd_d + d(w) z_dot_d + g_z - Kp e - Kd e_dot`` with d(w) the
  heave damping of the model at the measured rate w and ``g_z = B - W``
  (C_eta has no heave-only term). Positive force is down (+z).
* 6-DOF: RPD with the observer, gamma and K_hat at zero (``rpd.rpd6_step``;
  ``rpd.pd_only`` makes those gains), so the law has one implementation.

Symbols: eta = [x, y, z, roll, pitch, yaw] (m, rad), eta_dot its rate,
tau_eta the earth-frame wrench (N, N m), tau the body wrench.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from groundstation.control import schema
from groundstation.control.interface import AxisTerms, ControlOutput, PoseMeasurement, Vec, heave_output
from groundstation.control.schema import Gain
from groundstation.core.model import HeaveParams, heave_damping_n_s_m
from groundstation.core.types import HEAVE_ONLY, DepthSample, PoseReference

FloatArray = NDArray[np.float64]

PD_GAINS: schema.Schema = (
    Gain("kp_n_m", "N/m", "Kp, force per depth error (eq. 9)", low=0.0, low_open=True),
    Gain("kd_n_s_m", "N s/m", "Kd, force per depth-rate error (eq. 9)", low=0.0),
)
"""The heave PD's gains."""


@dataclass(frozen=True, slots=True)
class PdGains:
    """Heave PD gains (eq. 9, z entry), ranges in ``PD_GAINS``.

    Attributes:
        kp_n_m: Kp, N/m (> 0).
        kd_n_s_m: Kd, N s/m (>= 0).
    """

    kp_n_m: float
    kd_n_s_m: float

    def __post_init__(self) -> None:
        schema.check(PD_GAINS, {"kp_n_m": self.kp_n_m, "kd_n_s_m": self.kd_n_s_m})

    def as_dict(self) -> dict[str, Any]:
        """The gains by their ``PD_GAINS`` names."""
        return {"kp_n_m": self.kp_n_m, "kd_n_s_m": self.kd_n_s_m}

    @staticmethod
    def of(values: Mapping[str, Any]) -> PdGains:
        """From a complete flat mapping (``schema.merge`` output)."""
        return PdGains(float(values["kp_n_m"]), float(values["kd_n_s_m"]))


def pd_heave_terms(
    hp: HeaveParams, g: PdGains, depth_m: float, depth_rate_m_s: float, ref: DepthSample
) -> tuple[float, float, float, float, float]:
    """The terms of the heave PD law (eq. 9); their sum is the force, N, positive down.

    Returns:
        (feedforward_n, p_term_n, d_term_n, error_m, error_rate_m_s) with
        feedforward = m_z z_dd_d + d(w) z_dot_d + g_z, p_term = -Kp e and
        d_term = -Kd e_dot.
    """
    e = depth_m - ref.depth_m
    e_dot = depth_rate_m_s - ref.depth_rate_m_s
    d_w = heave_damping_n_s_m(hp, depth_rate_m_s)
    ff = hp.mass_kg * ref.depth_accel_m_s2 + d_w * ref.depth_rate_m_s + hp.restoring_n
    return ff, -g.kp_n_m * e, -g.kd_n_s_m * e_dot, e, e_dot


class PdController:
    """Heave PD with model feed-forward (eq. 9) behind the controller interface. Stateless between ticks.

    A non-finite measurement is rejected (counted in ``rejected``) and the
    previous output repeated. No derivative kick: e_dot is measured.
    """

    name = "pd"
    axes = HEAVE_ONLY
    __slots__ = ("hp", "pd_gains", "rejected", "_last", "_saturated")

    def __init__(self, hp: HeaveParams, gains: PdGains) -> None:
        self.hp, self.pd_gains = hp, gains
        self.rejected = 0
        self._last = heave_output(AxisTerms(), PoseMeasurement.heave(0.0, 0.0))
        self._saturated = False

    def reset(self, meas: PoseMeasurement, applied_body: Vec | None) -> None:
        """PD has no state to initialise (the loop hides a switch with a decaying offset)."""
        self._saturated = False

    def step(self, meas: PoseMeasurement, ref: PoseReference, dt_s: float) -> ControlOutput:
        """Eq. 9 on the heave axis."""
        z, w = meas.eta[2], meas.eta_dot[2]
        if not (math.isfinite(z) and math.isfinite(w)):
            self.rejected += 1
            return self._last
        ff, p, d, e, e_dot = pd_heave_terms(self.hp, self.pd_gains, z, w, ref)
        self._last = heave_output(AxisTerms(ff + p + d, ff, p, d, 0.0, 0.0, 0.0, e, e_dot), meas, 0.0,
                                  self._saturated)
        return self._last

    def notify_applied(self, applied_body: Vec, saturated: bool) -> None:
        """Only the saturation flag is kept (reported in the next output)."""
        self._saturated = saturated

    def gains(self) -> dict[str, Any]:
        """{"kp_n_m", "kd_n_s_m"}."""
        return self.pd_gains.as_dict()


@dataclass(frozen=True, eq=False)
class PdGains6:
    """Diagonal 6-DOF PD gains.

    Attributes:
        kp: vec6 Kp diagonal, N/m (x, y, z) and N m/rad (roll, pitch, yaw).
        kd: vec6 Kd diagonal, N s/m and N m s/rad.
    """

    kp: FloatArray
    kd: FloatArray

    def __post_init__(self) -> None:
        for name in ("kp", "kd"):
            arr = np.asarray(getattr(self, name), dtype=np.float64).reshape(6).copy()
            if not (np.all(np.isfinite(arr)) and np.all(arr >= 0.0)):
                raise ValueError(f"PD {name} must be six finite numbers >= 0, got {arr.tolist()}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

        object.__setattr__(self, "kp_tuple", tuple(self.kp.tolist()))
        object.__setattr__(self, "kd_tuple", tuple(self.kd.tolist()))

    kp_tuple: tuple[float, ...] = field(default=(), init=False, repr=False, compare=False)
    """Kp as six floats (cached)."""
    kd_tuple: tuple[float, ...] = field(default=(), init=False, repr=False, compare=False)
    """Kd as six floats (cached)."""
