"""PD trajectory tracking with model feed-forward (paper eq. 9, corrected; docs/design.md §3): its gains.

    e = eta - eta_d,  e_dot = eta_dot - eta_dot_d
    tau_eta = M_eta eta_dd_d + C_eta eta_dot_d + D_eta eta_dot_d + g_eta - Kp e - Kd e_dot
    tau     = J^T tau_eta

The paper prints ``tau = -J^T [... + Kp e + Kd e_dot]``; the closed loop it
derives (eq. 10) needs the signs above. The law itself is ``control.laws.rpd_law``
(eq. 27 with the observer and the sign term off: one implementation of both
laws), on a model view (``control.laws.model_views``): the heave reduction for the axis
set ``z`` (docs/design.md §6: tau_z = m_z z_dd_d + d(w) z_dot_d + g_z - Kp e - Kd
e_dot, positive force down), the full earth-frame model for the others.

This module declares the PD's gains: a diagonal Kp and Kd, one pair per pose
axis. Depth keeps the names it always had (``kp_n_m``, ``kd_n_s_m``); the other
axes carry their name (``kp_yaw_nm_rad`` ...). A controller reports the gains of
its active axes only.

Symbols: eta = [x, y, z, roll, pitch, yaw] (m, rad), eta_dot its rate,
tau_eta the earth-frame wrench (N, N m), tau the body wrench.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from groundstation.control import schema
from groundstation.control.schema import Gain
from groundstation.core.types import AXES

Vec = tuple[float, ...]

_LINEAR = ("N/m", "N s/m", "force per {what} error", "m")
_ANGULAR = ("N m/rad", "N m s/rad", "moment per {what} error", "rad")


def gain_names(axis: str) -> tuple[str, str]:
    """(Kp name, Kd name) of ``axis``: ``kp_n_m`` / ``kd_n_s_m`` for depth, e.g.
    ``kp_x_n_m`` / ``kd_x_n_s_m`` and ``kp_yaw_nm_rad`` / ``kd_yaw_nm_s_rad`` for the others."""
    if axis == "z":
        return "kp_n_m", "kd_n_s_m"
    if AXES.index(axis) < 3:
        return f"kp_{axis}_n_m", f"kd_{axis}_n_s_m"
    return f"kp_{axis}_nm_rad", f"kd_{axis}_nm_s_rad"


def _axis_gains(axis: str) -> schema.Schema:
    kp_unit, kd_unit, doc, _ = _LINEAR if AXES.index(axis) < 3 else _ANGULAR
    what = "depth" if axis == "z" else axis
    kp, kd = gain_names(axis)
    return (
        Gain(kp, kp_unit, f"Kp, {doc.format(what=what)} (eq. 9)", low=0.0, low_open=True, axis=axis),
        Gain(kd, kd_unit, f"Kd, {doc.format(what=what + '-rate')} (eq. 9)", low=0.0, axis=axis),
    )


PD_AXIS_ORDER = ("z", "x", "y", "roll", "pitch", "yaw")
"""The order of the per-axis gains in the schema (depth first, as it always was)."""

D_FILTER_GAIN = Gain(
    "kd_filter_hz",
    "Hz",
    "first-order low-pass on the rate error of the Kd term, every axis (0: off, eq. 9 as printed)",
    low=0.0,
)
"""The practitioner's filtered derivative (as AC_PID's D filter): keeps rate noise off the thrusters."""

PD_AXIS_GAINS: schema.Schema = tuple(g for a in PD_AXIS_ORDER for g in _axis_gains(a))
"""Kp, Kd per pose axis (ADRC's law takes these; its D term closes on the observer's rate)."""

PD_GAINS: schema.Schema = PD_AXIS_GAINS + (D_FILTER_GAIN,)
"""The PD's gains: Kp, Kd per pose axis and the D-term filter."""


@dataclass(frozen=True, slots=True)
class PdGains:
    """Diagonal PD gains (eq. 9), six floats each in eta order; ranges in ``PD_GAINS``.

    Attributes:
        kp: Kp diagonal, N/m (x, y, z) and N m/rad (roll, pitch, yaw), each > 0.
        kd: Kd diagonal, N s/m and N m s/rad, each >= 0.
        kd_filter_hz: cut-off of the first-order low-pass on the rate error the Kd term uses, Hz
            (0: unfiltered, the paper's law).
    """

    kp: Vec
    kd: Vec
    kd_filter_hz: float = 0.0

    def __post_init__(self) -> None:
        for name in ("kp", "kd"):
            values = tuple(float(v) for v in getattr(self, name))
            if len(values) != 6:
                raise ValueError(f"PD {name} must have six entries (eta order), got {len(values)}")
            object.__setattr__(self, name, values)
        object.__setattr__(self, "kd_filter_hz", float(self.kd_filter_hz))
        schema.check(PD_GAINS, self.as_dict())

    @property
    def kp_n_m(self) -> float:
        """Depth Kp, N/m."""
        return self.kp[2]

    @property
    def kd_n_s_m(self) -> float:
        """Depth Kd, N s/m."""
        return self.kd[2]

    def on(self, index: Sequence[int]) -> tuple[Vec, Vec]:
        """(Kp, Kd) on the eta indices ``index``."""
        return tuple(self.kp[i] for i in index), tuple(self.kd[i] for i in index)

    def as_dict(self) -> dict[str, Any]:
        """The gains by their ``PD_GAINS`` names."""
        out: dict[str, Any] = {}
        for axis in PD_AXIS_ORDER:
            i = AXES.index(axis)
            kp, kd = gain_names(axis)
            out[kp], out[kd] = self.kp[i], self.kd[i]
        out["kd_filter_hz"] = self.kd_filter_hz
        return out

    @staticmethod
    def of(values: Mapping[str, Any]) -> PdGains:
        """From a complete flat mapping (``schema.merge`` output)."""
        names = [gain_names(a) for a in AXES]
        return PdGains(
            tuple(float(values[kp]) for kp, _ in names),
            tuple(float(values[kd]) for _, kd in names),
            float(values.get("kd_filter_hz", 0.0)),
        )

    @staticmethod
    def uniform(kp: float, kd: float) -> PdGains:
        """The same Kp, Kd on every axis (tests, examples)."""
        return PdGains((kp,) * 6, (kd,) * 6)
