"""Controller gains from TOML, command-line overrides, and the controller factory.

Gains live in ``config/controllers/<vehicle>.toml`` (or ``--gains PATH``), one
table per controller:

    [pd]
    kp_n_m = 66.8        # N/m
    kd_n_s_m = 133.5     # N s/m
    [rpd]
    ...                  # pd keys + SM-ESO (lam, k1, k2, mu1, mu2, scheme) + gamma, K_hat options
    [pid]
    ...                  # groundstation.control.pid.PidGains fields

A table or key left out takes the built-in default of that vehicle
(``groundstation.control.controllers.default_gains`` / ``pid.default_pid_gains``).
Unknown tables or keys, wrong types and refused values raise
``ConfigError(path, key, reason)``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from groundstation.config.load import CONFIG_DIR, ConfigError, read_toml
from groundstation.control import controllers as ctl
from groundstation.core.model import heave_params
from groundstation.core.params import VehicleParams
from groundstation.control.pid import PidGains, PidHeaveController, default_pid_gains, heave_thrust_capacity_n

CONTROLLERS = ("pd", "rpd", "pid")
CONTROLLERS_DIR = CONFIG_DIR / "controllers"

MakeController = Callable[[str, Mapping[str, Any] | None], Any]


def gains_path_for(vehicle: str) -> Path | None:
    """The shipped gains file of a preset, or None (a TOML path's own stem is used too)."""
    path = CONTROLLERS_DIR / f"{Path(vehicle).stem}.toml"
    return path if path.exists() else None


def _pid_gains(values: Mapping[str, Any], base: PidGains, path: str) -> PidGains:
    fields = {f.name for f in dataclasses.fields(PidGains)}
    for key, value in values.items():
        if key not in fields:
            raise ConfigError(path, f"pid.{key}", f"unknown gain; allowed: {', '.join(sorted(fields))}")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(path, f"pid.{key}", f"must be a number, got {value!r}")
    try:
        return dataclasses.replace(base, **{k: float(v) for k, v in values.items()})
    except ValueError as err:
        culprit = next((k for k in values if k in str(err)), "(table)")
        raise ConfigError(path, f"pid.{culprit}", str(err)) from None


def _heave_gains(kind: str, values: Mapping[str, Any], base: Any, path: str) -> Any:
    try:
        return ctl.gains_from_dict(kind, values, path, base=base)
    except ctl.GainsError as err:
        raise ConfigError(path, f"{kind}.{err.key}", err.reason) from None


def load_gains(params: VehicleParams, path: Path | None) -> dict[str, Any]:
    """Gains of every controller for ``params``: defaults, then the file's tables on top."""
    gains: dict[str, Any] = {k: ctl.default_gains(k, params) for k in ("pd", "rpd")}
    gains["pid"] = default_pid_gains(params)
    if path is None:
        return gains
    raw = read_toml(path)
    where = str(path)
    for table, values in raw.items():
        if table not in CONTROLLERS:
            raise ConfigError(where, table, f"unknown controller table; expected {', '.join(CONTROLLERS)}")
        if not isinstance(values, dict):
            raise ConfigError(where, table, "must be a table of gains")
        if table == "pid":
            gains["pid"] = _pid_gains(values, gains["pid"], where)
        else:
            gains[table] = _heave_gains(table, values, gains[table], where)
    return gains


def parse_gain_overrides(items: Iterable[str]) -> dict[str, Any]:
    """``["kp_n_m=80", "scheme=implicit"]`` -> ``{"kp_n_m": 80.0, "scheme": "implicit"}``."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError("--gain", item, "expected KEY=VALUE")
        text = value.strip()
        try:
            out[key.strip()] = float(text)
        except ValueError:
            out[key.strip()] = {"true": True, "false": False}.get(text.lower(), text)
    return out


def controller_factory(params: VehicleParams, vehicle: str,
                       gains_path: str | Path | None) -> tuple[MakeController, tuple[str, ...]]:
    """A factory ``make(name, overrides)`` building controllers with the vehicle's gains.

    Args:
        params: nominal vehicle parameters.
        vehicle: the preset name or path given on the command line (finds the gains file).
        gains_path: explicit gains TOML, or None for ``config/controllers/<vehicle>.toml``.

    Returns:
        The factory and the names it accepts.
    """
    path = Path(gains_path) if gains_path is not None else gains_path_for(vehicle)
    gains = load_gains(params, path)
    hp = heave_params(params)
    max_force = min(heave_thrust_capacity_n(params))

    def make(name: str, overrides: Mapping[str, Any] | None = None) -> Any:
        if name not in CONTROLLERS:
            raise ConfigError("--controller", name, f"unknown controller; choose from {', '.join(CONTROLLERS)}")
        where = "--gain"
        if name == "pid":
            g = _pid_gains(overrides or {}, gains["pid"], where)
            return PidHeaveController(g, hp, max_force)
        g = _heave_gains(name, overrides or {}, gains[name], where) if overrides else gains[name]
        return ctl.make_heave_controller(name, params, g)

    return make, CONTROLLERS
