"""The uniform controller interface the control loop uses, the factory and default gains.

Every heave controller is a small object with

    name: str
    reset(meas, applied_force_n)  -> None     (bumpless (re)engagement)
    step(meas, ref, dt_s)         -> (force_n, ControlInfo)
    notify_applied(applied_force_n, saturated) -> None
    gains_dict()                  -> dict of its gains (flat, for logs / results)

``force_n`` is the earth-frame heave force, N, positive down (+z); the loop
turns it into a body wrench (``allocation.earth_heave_to_body_wrench``). The
math lives in the pure functions of ``pd.py`` / ``rpd.py``; these classes only
hold the state between ticks. ``SixDofController`` is the 6-DOF analogue
(``step(eta, eta_dot, ref6, dt_s) -> (tau_body, SixDofInfo)``).

Gains: ``default_gains(kind, params)`` (tuned per preset, see
``HEAVE_TUNING``), ``gains_from_dict`` / ``gains_to_dict`` for flat TOML or
operator dicts. Errors in a gains dict raise ``GainsError(path, key, reason)``
(a ValueError with the same fields as ``groundstation.config.load.ConfigError``; core may
not import config).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any, Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from groundstation.core import model
from groundstation.core.model import HeaveParams, heave_params, mass_matrix
from groundstation.core.params import VehicleParams
from groundstation.control.pd import PdGains, PdGains6, pd_heave_terms
from groundstation.control.rpd import (
    RpdGains,
    RpdGains6,
    RpdOptions,
    SixDofInfo,
    pd_only,
    rpd6_reset,
    rpd6_step,
    rpd_heave_reset,
    rpd_heave_step,
    with_applied,
    with_applied6,
)
from groundstation.control.sm_eso import SmEsoGains, SmEsoGains6
from groundstation.core.types import ControlInfo, DepthReference, PoseReference, axis_mask, parse_axes

FloatArray = NDArray[np.float64]
HeaveGains = PdGains | RpdGains
ControllerKind = Literal["pd", "rpd"]
KINDS = ("pd", "rpd")


class GainsError(ValueError):
    """A gains mapping is invalid: names the source, the key and the reason."""

    def __init__(self, path: str, key: str, reason: str) -> None:
        self.path, self.key, self.reason = str(path), key, reason
        super().__init__(f"{self.path}: {key}: {reason}")


@dataclass(frozen=True, slots=True)
class HeaveMeasurement:
    """What a heave controller sees each tick.

    Attributes:
        depth_m: z, m, positive down.
        depth_rate_m_s: z_dot, m/s (from ``differentiator.py``).
        roll_rad, pitch_rad: attitude, rad (used by the loop for the wrench).
    """

    depth_m: float
    depth_rate_m_s: float
    roll_rad: float = 0.0
    pitch_rad: float = 0.0


class HeaveController(Protocol):
    """The interface every depth controller offers the loop (pd, rpd, pid, ...)."""

    name: str

    def reset(self, meas: HeaveMeasurement, applied_force_n: float | None) -> None:
        """(Re)engage: restart internal state; the first output ~= applied_force_n."""

    def step(self, meas: HeaveMeasurement, ref: DepthReference, dt_s: float) -> tuple[float, ControlInfo]:
        """One tick: earth-frame heave force (N, positive down) and diagnostics."""

    def notify_applied(self, applied_force_n: float, saturated: bool) -> None:
        """The force actually delivered this tick (after allocation/saturation)."""

    def gains_dict(self) -> dict[str, Any]:
        """The controller's gains as a flat dict."""


def _finite(meas: HeaveMeasurement) -> bool:
    return math.isfinite(meas.depth_m) and math.isfinite(meas.depth_rate_m_s)


class PdHeaveController:
    """Heave PD with model feed-forward (eq. 9). Stateless between ticks.

    A non-finite measurement is rejected (counted in ``rejected``) and the
    previous output repeated.
    """

    name = "pd"
    __slots__ = ("hp", "gains", "rejected", "_last", "_saturated")

    def __init__(self, hp: HeaveParams, gains: PdGains) -> None:
        self.hp, self.gains = hp, gains
        self.rejected = 0
        self._last: tuple[float, ControlInfo] = (0.0, ControlInfo())
        self._saturated = False

    def reset(self, meas: HeaveMeasurement, applied_force_n: float | None) -> None:
        """PD has no state to initialise; nothing to do (no derivative kick: e_dot is measured)."""
        self._saturated = False

    def step(self, meas: HeaveMeasurement, ref: DepthReference, dt_s: float) -> tuple[float, ControlInfo]:
        """Eq. 9 on the heave axis."""
        if not _finite(meas):
            self.rejected += 1
            return self._last
        ff, p, d, e, e_dot = pd_heave_terms(self.hp, self.gains, meas.depth_m, meas.depth_rate_m_s, ref)
        info = ControlInfo(ff, p, d, 0.0, 0.0, 0.0, 0.0, e, e_dot, self._saturated)
        self._last = (ff + p + d, info)
        return self._last

    def notify_applied(self, applied_force_n: float, saturated: bool) -> None:
        """Only the saturation flag is kept (reported in the next ControlInfo)."""
        self._saturated = saturated

    def gains_dict(self) -> dict[str, Any]:
        """{"kp_n_m", "kd_n_s_m"}."""
        return gains_to_dict(self.gains)


class RpdHeaveController:
    """Heave RPD (eqs. 20-28): PD + SM-ESO + adaptive sign term.

    ``reset`` restarts the observer and K_hat; with ``options.bumpless`` the
    first output equals ``applied_force_n``. ``notify_applied`` replaces the
    force the observer will assume was applied over the last tick.
    """

    name = "rpd"
    __slots__ = ("hp", "gains", "state", "rejected", "_last", "_saturated")

    def __init__(self, hp: HeaveParams, gains: RpdGains) -> None:
        self.hp, self.gains = hp, gains
        self.state = rpd_heave_reset(gains)
        self.rejected = 0
        self._last: tuple[float, ControlInfo] = (0.0, ControlInfo())
        self._saturated = False

    def reset(self, meas: HeaveMeasurement, applied_force_n: float | None) -> None:
        """Restart observer and K_hat (bumpless to ``applied_force_n`` if given)."""
        target = math.nan if applied_force_n is None else float(applied_force_n)
        self.state = rpd_heave_reset(self.gains, target)
        self._saturated = False

    def step(self, meas: HeaveMeasurement, ref: DepthReference, dt_s: float) -> tuple[float, ControlInfo]:
        """Eqs. 20-28 on the heave axis (observer advanced first, see rpd.py)."""
        if not _finite(meas):
            self.rejected += 1
            return self._last
        force, info, self.state = rpd_heave_step(
            self.hp, self.gains, self.state, meas.depth_m, meas.depth_rate_m_s, ref, dt_s
        )
        if self._saturated:
            info = replace(info, saturated=True)
        self._last = (force, info)
        return self._last

    def notify_applied(self, applied_force_n: float, saturated: bool) -> None:
        """Feed the delivered force to the observer (anti-windup by construction)."""
        if math.isfinite(applied_force_n):
            self.state = with_applied(self.state, float(applied_force_n))
        self._saturated = saturated

    def gains_dict(self) -> dict[str, Any]:
        """Flat dict of PD, observer, gamma and option values."""
        return gains_to_dict(self.gains)


# ---------------------------------------------------------------------------
# Default gains


@dataclass(frozen=True, slots=True)
class HeaveTuning:
    """Design knobs from which heave gains are computed for a vehicle.

    Kp = m_z wc^2, Kd = 2 zeta wc m_z (m_z the nominal heave mass); the
    observer's linear part has a double pole at -wo (k1 = 2 wo, k2 = wo^2,
    mu2 = 1), mu1 the weight of its sliding-mode terms.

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

Chosen on the in-process loop with 2 mm RMS depth noise at 50 Hz, 10 ms
latency, 70 ms thruster lag and the Kalman depth-rate estimator: a faster
observer rejects the disturbed case better but passes more sensor noise into
Xi_hat (nominal RMSE). The BlueROV2 Heavy's tiny net buoyancy (-1 N) makes its
disturbed case mild, so it gets the faster observer. The sign term is kept
small (gamma, K_hat bound): with noisy e_dot it only adds thrust chatter.
"""


def tuned_gains(kind: str, hp: HeaveParams, t: HeaveTuning) -> HeaveGains:
    """Gains of ``kind`` ("pd" | "rpd") for heave parameters ``hp`` and tuning ``t``."""
    m = hp.mass_kg
    pd = PdGains(m * t.bandwidth_rad_s**2, 2.0 * t.damping_ratio * t.bandwidth_rad_s * m)
    if kind == "pd":
        return pd
    if kind != "rpd":
        raise ValueError(f"controller kind must be one of {KINDS}, got {kind!r}")
    eso = SmEsoGains.from_bandwidth(t.observer_rad_s, t.mu1, t.lam, t.scheme)
    return RpdGains(pd, eso, t.gamma, RpdOptions(k_hat_max=t.k_hat_max))


def default_gains(kind: str, params: VehicleParams) -> HeaveGains:
    """Default heave gains of ``kind`` for a vehicle (preset tuning by name)."""
    tuning = HEAVE_TUNING.get(params.name, HeaveTuning())
    return tuned_gains(kind, heave_params(params), tuning)


_PD_KEYS = ("kp_n_m", "kd_n_s_m")
_ESO_KEYS = ("lam", "k1", "k2", "mu1", "mu2", "scheme")
_OPTION_KEYS = ("k_hat_max", "k_hat_initial", "boundary_layer_m_s", "bumpless")


def gains_to_dict(g: HeaveGains) -> dict[str, Any]:
    """Flat dict of a gains record (inverse of ``gains_from_dict``)."""
    if isinstance(g, PdGains):
        return {"kp_n_m": g.kp_n_m, "kd_n_s_m": g.kd_n_s_m}
    out: dict[str, Any] = gains_to_dict(g.pd)
    out.update({k: getattr(g.eso, k) for k in _ESO_KEYS})
    out["gamma"] = g.gamma
    out.update({k: getattr(g.options, k) for k in _OPTION_KEYS})
    return out


def gains_from_dict(
    kind: str, values: Mapping[str, Any], path: str = "(gains)", base: HeaveGains | None = None
) -> HeaveGains:
    """Build gains of ``kind`` from a flat mapping (TOML table or operator command).

    Keys: pd: kp_n_m, kd_n_s_m; rpd adds lam, k1, k2, mu1, mu2, scheme,
    gamma, k_hat_max, k_hat_initial, boundary_layer_m_s, bumpless. Keys
    missing from ``values`` come from ``base`` (required if ``base`` is None).

    Raises:
        GainsError: unknown kind or key, missing key, wrong type, or a value
            the gains records refuse (the reason says which).
    """
    if kind not in KINDS:
        raise GainsError(path, "kind", f"unknown controller {kind!r}; expected one of {KINDS}")
    allowed = _PD_KEYS if kind == "pd" else _PD_KEYS + _ESO_KEYS + ("gamma",) + _OPTION_KEYS
    for key in values:
        if key not in allowed:
            raise GainsError(path, str(key), f"unknown gain for {kind}; allowed: {', '.join(allowed)}")
    merged = dict(gains_to_dict(base)) if base is not None else {}
    merged.update(values)
    for key in allowed:
        if key not in merged:
            raise GainsError(path, key, "missing")
        _check_type(path, key, merged[key])
    try:
        return _build(kind, merged)
    except ValueError as exc:
        raise GainsError(path, _culprit(str(exc), allowed), str(exc)) from None


def _check_type(path: str, key: str, value: Any) -> None:
    if key == "scheme":
        if not isinstance(value, str):
            raise GainsError(path, key, f"must be a string, got {value!r}")
    elif key == "bumpless":
        if not isinstance(value, bool):
            raise GainsError(path, key, f"must be true or false, got {value!r}")
    elif isinstance(value, bool) or not isinstance(value, (int, float)):
        raise GainsError(path, key, f"must be a number, got {value!r}")
    elif math.isnan(value):
        raise GainsError(path, key, "must not be NaN")


def _culprit(message: str, keys: tuple[str, ...]) -> str:
    return next((k for k in sorted(keys, key=len, reverse=True) if k in message), "(gains)")


def _build(kind: str, v: Mapping[str, Any]) -> HeaveGains:
    pd = PdGains(float(v["kp_n_m"]), float(v["kd_n_s_m"]))
    if kind == "pd":
        return pd
    eso = SmEsoGains(float(v["lam"]), float(v["k1"]), float(v["k2"]), float(v["mu1"]),
                     float(v["mu2"]), v["scheme"])
    opts = RpdOptions(float(v["k_hat_max"]), float(v["k_hat_initial"]),
                      float(v["boundary_layer_m_s"]), bool(v["bumpless"]))
    return RpdGains(pd, eso, float(v["gamma"]), opts)


def make_heave_controller(
    kind: str, params: VehicleParams, gains: HeaveGains | None = None
) -> PdHeaveController | RpdHeaveController:
    """A heave controller of ``kind`` ("pd" | "rpd") on the nominal ``params``.

    Raises:
        ValueError: unknown kind, or gains of the wrong type for it.
    """
    g = default_gains(kind, params) if gains is None else gains
    hp = heave_params(params)
    if kind == "pd":
        if isinstance(g, RpdGains):
            g = g.pd
        if not isinstance(g, PdGains):
            raise ValueError(f"pd controller needs PdGains, got {type(g).__name__}")
        return PdHeaveController(hp, g)
    if kind == "rpd":
        if not isinstance(g, RpdGains):
            raise ValueError(f"rpd controller needs RpdGains, got {type(g).__name__}")
        return RpdHeaveController(hp, g)
    raise ValueError(f"controller kind must be one of {KINDS}, got {kind!r}")


# ---------------------------------------------------------------------------
# 6-DOF


def default_gains6(params: VehicleParams, tuning: HeaveTuning | None = None) -> RpdGains6:
    """Diagonal 6-DOF RPD gains: each axis tuned like heave on its own M diagonal."""
    t = tuning if tuning is not None else HEAVE_TUNING.get(params.name, HeaveTuning())
    m_diag = np.diag(mass_matrix(params))
    kp = m_diag * t.bandwidth_rad_s**2
    kd = 2.0 * t.damping_ratio * t.bandwidth_rad_s * m_diag
    eso = SmEsoGains6.uniform(SmEsoGains.from_bandwidth(t.observer_rad_s, t.mu1, t.lam, t.scheme))
    return RpdGains6(PdGains6(kp, kd), eso, t.gamma, RpdOptions(k_hat_max=t.k_hat_max))


class SixDofController:
    """6-DOF PD or RPD on the active axes (``parse_axes``: "z", "z,yaw", ..., "all").

    ``step(eta, eta_dot, ref, dt_s)`` returns the body wrench tau = J^T tau_eta
    (numpy vec6) and a ``SixDofInfo``; ``ref=None`` holds the pose seen at
    engagement. PD is RPD with the observer, gamma and K_hat at zero (same
    code path).

    Raises (from ``step``):
        SingularAttitudeError: if |pitch| >= pi/2 - 1e-6 (Assumption 1).
    """

    __slots__ = ("name", "model", "gains", "mask", "state", "_hold")

    def __init__(self, params: VehicleParams, gains: RpdGains6, axes: str = "all",
                 kind: ControllerKind = "rpd") -> None:
        if kind == "pd":
            gains = pd_only(gains)
        elif kind != "rpd":
            raise ValueError(f"controller kind must be one of {KINDS}, got {kind!r}")
        self.name = f"{kind}_6dof"
        self.model, self.gains = model.prepare(params), gains
        self.mask = axis_mask(parse_axes(axes))
        self.state = rpd6_reset(gains)
        self._hold: PoseReference | None = None

    def reset(self, eta: ArrayLike, applied_body: ArrayLike | None = None) -> None:
        """Restart observer and K_hat; hold ``eta`` when ``ref`` is None."""
        target = None if applied_body is None else np.asarray(applied_body, dtype=np.float64).reshape(6)
        self.state = rpd6_reset(self.gains, None if target is None else target.tolist())
        self._hold = PoseReference.hold(eta)

    def step(self, eta: ArrayLike, eta_dot: ArrayLike, ref: PoseReference | None,
             dt_s: float) -> tuple[FloatArray, SixDofInfo]:
        """One tick of eqs. 20-28 (6-DOF); see ``rpd.rpd6_step``."""
        if ref is None:
            if self._hold is None:
                self._hold = PoseReference.hold(eta)
            ref = self._hold
        tau, info, self.state = rpd6_step(self.model, self.gains, self.state, _floats6(eta),
                                          _floats6(eta_dot), ref, self.mask, dt_s)
        return np.array(tau), info

    def notify_applied(self, applied_body: ArrayLike) -> None:
        """The body wrench actually delivered this tick (after allocation)."""
        self.state = with_applied6(self.state, _floats6(applied_body))


def _floats6(x: ArrayLike) -> list[float]:
    out = x.tolist() if isinstance(x, np.ndarray) else [float(v) for v in x]  # type: ignore[union-attr]
    if len(out) != 6:
        raise ValueError(f"expected six numbers, got {len(out)}")
    return out


def make_six_dof_controller(params: VehicleParams, kind: ControllerKind = "rpd",
                            gains: RpdGains6 | None = None, axes: str = "all") -> SixDofController:
    """A 6-DOF controller with default gains unless given."""
    return SixDofController(params, gains if gains is not None else default_gains6(params), axes, kind)

