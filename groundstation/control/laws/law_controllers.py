"""PD and RPD controllers on an axis set: the one law (``control.laws.rpd_law``) on the right model view.

    "z"                 -> the heave reduction (``views.HeaveView``, docs/design.md §6), the paper's experiment
    "z,yaw", "z,roll,pitch,yaw", "all", any other set
                        -> the earth-frame model (``views.EarthView``, eq. 2)

``make_law_controller`` is what the registry builds for "pd" and "rpd";
``make_six_dof_controller`` always uses the earth-frame model (also for "z"),
the 6-DOF path the benchmarks and the oracle tests call. PD is the law with the
observer and the sign term off (``observer=False``), so eq. 9 and eq. 27 have
one implementation. Gains: ``rpd.RpdGains`` (diagonal Kp, Kd per axis, one set
of observer gains for every axis, scalar gamma and K_hat as in the paper).
"""

from __future__ import annotations

from typing import Literal

from groundstation.control import schema
from groundstation.control.laws.default_gains import HeaveTuning, rpd_defaults
from groundstation.control.laws.model_views import EarthView, HeaveView, ModelViewLike
from groundstation.control.laws.pd_gains import PD_GAINS
from groundstation.control.laws.rpd_gains import RPD_GAINS, RpdGains, RpdOptions
from groundstation.control.laws.rpd_law import LawController, LawGains
from groundstation.core.model import heave_params
from groundstation.core.params import VehicleParams
from groundstation.core.types import HEAVE_ONLY, AxisSet, parse_axes

ControllerKind = Literal["pd", "rpd"]


def law_gains(g: RpdGains, index: tuple[int, ...], observer: bool) -> LawGains:
    """The law's gains on the eta indices ``index`` (the observer's: x, y have their own)."""
    kp, kd = g.pd.on(index)
    return LawGains(
        kp,
        kd,
        tuple(g.horizontal if i < 2 else g.eso for i in index),
        g.gamma,
        g.options,
        observer,
        g.pd.kd_filter_hz,
        g.accel_blend_rad_s if observer else 0.0,
        g.accel_filter_rad_s,
        g.accel_lag_s,
        g.accel_warmup_s,
    )


def view_for(params: VehicleParams, axes: AxisSet) -> ModelViewLike:
    """The model view of an axis set: the heave reduction for "z", the earth-frame model otherwise."""
    return HeaveView(heave_params(params)) if axes == HEAVE_ONLY else EarthView(params, axes)


def make_law_controller(
    kind: ControllerKind,
    params: VehicleParams,
    gains: RpdGains,
    axes: str | AxisSet = HEAVE_ONLY,
    view: ModelViewLike | None = None,
) -> LawController:
    """PD or RPD on ``axes`` (``view`` overrides the model view).

    Raises:
        ValueError: an unknown kind or axis name.
    """
    if kind not in ("pd", "rpd"):
        raise ValueError(f"controller kind must be 'pd' or 'rpd', got {kind!r}")
    axes = parse_axes(axes)
    view = view if view is not None else view_for(params, axes)
    flat = gains.as_dict()
    keys = schema.names(schema.for_axes(PD_GAINS if kind == "pd" else RPD_GAINS, axes))
    return LawController(kind, view, law_gains(gains, view.index, kind == "rpd"), {k: flat[k] for k in keys})


def default_gains6(params: VehicleParams, tuning: HeaveTuning | None = None) -> RpdGains:
    """RPD gains on every axis: each axis tuned like heave on its own M diagonal (``tuning``)."""
    return rpd_defaults(params, tuning)


def pd_only(g: RpdGains) -> RpdGains:
    """The same gains with no sign term and no bumpless start (the PD controller ignores the observer)."""
    return RpdGains(
        g.pd,
        g.eso,
        0.0,
        RpdOptions(bumpless=False),
        g.eso_xy,
        0.0,
        g.accel_filter_rad_s,
        g.accel_lag_s,
        g.accel_warmup_s,
    )


def make_six_dof_controller(
    params: VehicleParams, kind: ControllerKind = "rpd", gains: RpdGains | None = None, axes: str | AxisSet = "all"
) -> LawController:
    """PD or RPD on the earth-frame model (also for "z"), default gains unless given."""
    g = gains if gains is not None else default_gains6(params)
    return make_law_controller(kind, params, g, axes, EarthView(params, axes))
