"""The controller registry: every controller declared once, with its gains schema and its factory.

An entry (``ControllerSpec``) names the controller, says in one line what it
is, lists its gains (``schema.Gain``: name, unit, range, meaning), gives its
built-in default gains for a vehicle and builds it behind the controller
interface (``interface.Controller``). The TOML gains files, ``--gain``, the
operator's ``set_gains``, the TUI's gains editor, ``results.json`` and the
docs' gains table all read these entries. Adding a controller is one module
(its law, its gains schema, its ``Controller`` class) plus one entry in
``REGISTRY`` (see docs/development/adding-a-controller.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

from groundstation.control import schema
from groundstation.control.interface import Controller
from groundstation.control.laws import adrc
from groundstation.control.laws.default_gains import pd_defaults, rpd_accel_defaults, rpd_defaults
from groundstation.control.laws.law_controllers import make_law_controller
from groundstation.control.laws.pd_gains import PD_GAINS, PdGains
from groundstation.control.laws.pid_axes import (
    PID_ALL_GAINS,
    PidAllGains,
    PidAxesController,
    default_pid_all_gains,
)
from groundstation.control.laws.pid_depth import PidController, heave_thrust_capacity_n
from groundstation.control.laws.rpd_gains import RPD_GAINS, RpdGains
from groundstation.control.schema import GainsError
from groundstation.core.model import heave_params
from groundstation.core.params import VehicleParams
from groundstation.core.types import HEAVE_ONLY, AxisSet, parse_axes

AXIS_SETS: tuple[AxisSet, ...] = tuple(parse_axes(a) for a in ("z", "z,yaw", "z,roll,pitch,yaw", "all"))
"""The axis sets a controller may close the loop on (``--axes``)."""


class GainsRecord(Protocol):
    """A law's gains record (e.g. ``PdGains``): checks itself when built, flattens by its schema's names."""

    def as_dict(self) -> dict[str, Any]: ...


@dataclass(frozen=True)
class ControllerSpec:
    """One controller, declared once.

    Attributes:
        name: its name on the command line, in TOML tables, logs and results (e.g. "rpd").
        title: one line: what it is, with the paper's equations.
        gains: its gains schema (every key it accepts, with unit, range and meaning).
        record: a complete flat gains dict -> the law's gains record (which checks itself).
        defaults: its built-in gains record for a vehicle.
        build: ``build(params, record, axes)``: the controller on the nominal ``params``,
            closing the loop on ``axes``.
        axes: the axis sets it implements.
    """

    name: str
    title: str
    gains: schema.Schema
    record: Callable[[Mapping[str, Any]], GainsRecord]
    defaults: Callable[[VehicleParams], GainsRecord]
    build: Callable[[VehicleParams, Any, AxisSet], Controller]
    axes: tuple[AxisSet, ...] = (HEAVE_ONLY,)

    def resolve(self, values: Mapping[str, Any], base: Mapping[str, Any] | None, path: str) -> GainsRecord:
        """The gains record of ``base`` overridden by ``values``, checked against the schema and by
        the record itself (cross-field rules, e.g. k_hat_initial <= k_hat_max).

        Raises:
            GainsError: naming ``path``, the key and the reason.
        """
        gains = schema.merge(self.gains, values, base, path)
        try:
            return self.record(gains)
        except GainsError as err:
            raise GainsError(path, err.key, err.reason) from None
        except ValueError as err:
            raise GainsError(path, schema.culprit(str(err), schema.names(self.gains)), str(err)) from None

    def make(
        self,
        params: VehicleParams,
        gains: Mapping[str, Any] | None = None,
        axes: str | AxisSet = HEAVE_ONLY,
        path: str = "(gains)",
    ) -> Controller:
        """The controller with ``gains`` over its defaults for ``params``.

        Raises:
            GainsError: bad gains; ValueError: an axis set it does not implement.
        """
        axes = parse_axes(axes)
        if axes not in self.axes:
            raise ValueError(
                f"{self.name} implements the axes {[','.join(a) for a in self.axes]}, not {','.join(axes)}"
            )
        record = self.resolve(gains or {}, self.defaults(params).as_dict(), path)
        return self.build(params, record, axes)


def _pd(params: VehicleParams, gains: PdGains, axes: AxisSet) -> Controller:
    full = rpd_defaults(params)
    return make_law_controller("pd", params, RpdGains(gains, full.eso, full.gamma, full.options), axes)


def _rpd(params: VehicleParams, gains: RpdGains, axes: AxisSet) -> Controller:
    return make_law_controller("rpd", params, gains, axes)


def _rpd_accel(params: VehicleParams, gains: RpdGains, axes: AxisSet) -> Controller:
    controller = make_law_controller("rpd", params, gains, axes)
    controller.name = "rpd_accel"
    return controller


def _adrc_accel(params: VehicleParams, gains: adrc.AdrcGains, axes: AxisSet) -> Controller:
    return adrc.build(params, gains, "adrc_accel")


def _pid(params: VehicleParams, gains: PidAllGains, axes: AxisSet) -> Controller:
    depth = PidController(gains.depth, heave_params(params), min(heave_thrust_capacity_n(params)))
    return depth if axes == HEAVE_ONLY else PidAxesController(params, gains, axes, depth)


REGISTRY: Mapping[str, ControllerSpec] = {
    spec.name: spec
    for spec in (
        ControllerSpec(
            "pd",
            "PD with model feed-forward (paper eq. 9, sign-corrected)",
            PD_GAINS,
            PdGains.of,
            pd_defaults,
            _pd,
            AXIS_SETS,
        ),
        ControllerSpec(
            "rpd",
            "Robust PD: PD + SM-ESO disturbance observer + adaptive sign term (eqs. 20-28)",
            RPD_GAINS,
            RpdGains.of,
            rpd_defaults,
            _rpd,
            AXIS_SETS,
        ),
        ControllerSpec(
            "rpd_accel",
            "RPD with the accelerometer-aided SM-ESO: Xi_hat blended with the IMU's measured disturbance "
            "(the same law and gains as rpd; docs/design.md §15)",
            RPD_GAINS,
            RpdGains.of,
            rpd_accel_defaults,
            _rpd_accel,
            AXIS_SETS,
        ),
        ControllerSpec(
            "pid",
            "ArduSub's controllers scaled to the vehicle: AC_PosControl's depth cascade, "
            "AC_AttitudeControl's angle P -> rate PID, AC_PosControl NE",
            PID_ALL_GAINS,
            PidAllGains.of,
            default_pid_all_gains,
            _pid,
            AXIS_SETS,
        ),
        ControllerSpec(
            "adrc",
            "ADRC as ArduPilot's AC_ADRC: PD + model feed-forward + linear extended-state observer",
            adrc.ADRC_GAINS,
            adrc.AdrcGains.of,
            adrc.adrc_defaults,
            lambda p, g, a: adrc.build(p, g),
        ),
        ControllerSpec(
            "adrc_accel",
            "ADRC with the accelerometer-aided ESO: z3 blended with the IMU's measured disturbance "
            "(the same law and gains as adrc; docs/design.md §15)",
            adrc.ADRC_GAINS,
            adrc.AdrcGains.of,
            adrc.adrc_accel_defaults,
            _adrc_accel,
        ),
    )
}
"""Every controller the loop can run, by name."""


def names() -> tuple[str, ...]:
    """The registered controller names, in declaration order."""
    return tuple(REGISTRY)


def spec(name: str, path: str = "--controller") -> ControllerSpec:
    """The entry of ``name``.

    Raises:
        GainsError: unknown name (naming ``path`` and the choices).
    """
    try:
        return REGISTRY[name]
    except KeyError:
        raise GainsError(path, name, f"unknown controller; choose from {', '.join(REGISTRY)}") from None


def make_controller(
    name: str, params: VehicleParams, gains: Mapping[str, Any] | None = None, axes: str | AxisSet = HEAVE_ONLY
) -> Controller:
    """The controller ``name`` on the nominal ``params``, with ``gains`` over its built-in defaults."""
    return spec(name).make(params, gains, axes)


def gains_table(params: VehicleParams) -> str:
    """The docs' gains table (Markdown): every gain of every controller, defaults for ``params``."""
    lines = [
        f"| controller | gain | axis | unit | range | default ({params.name}) | meaning |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in REGISTRY.values():
        defaults = s.defaults(params).as_dict()
        for g in s.gains:
            axis = "all" if not g.axis else ("x, y" if "xy" in g.name else g.axis)
            cells = (s.name, f"`{g.name}`", axis, g.unit, g.range_text(), _fmt(defaults[g.name]), g.doc)
            lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines)


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "inf" if math.isinf(value) else f"{value:.6g}"
    return str(value)
