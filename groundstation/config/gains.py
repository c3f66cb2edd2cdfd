"""Controller gains from TOML and ``--gain``, read through the controller registry.

Gains live in ``config/controllers/<vehicle>.toml`` (or ``--gains PATH``), one
table per registered controller (``groundstation.control.registry``):

    [pd]
    kp_n_m = 66.8        # N/m
    kd_n_s_m = 133.5     # N s/m
    [rpd]
    ...                  # its schema: pd keys + SM-ESO (lam, k1, k2, mu1, mu2, scheme) + gamma, options
    [pid]
    ...

A table or key left out takes the controller's built-in default for that
vehicle. A ``[tuning]`` table (the search record ``groundstation tune`` writes
beside the gains it found) is not gains and is skipped. Unknown tables or keys, wrong types and refused values raise
``ConfigError(path, "table.key", reason)``; every check is the registry's.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from groundstation.config.load import CONFIG_DIR, ConfigError, read_toml
from groundstation.control import registry
from groundstation.control.interface import Controller
from groundstation.control.registry import GainsRecord
from groundstation.control.schema import GainsError
from groundstation.core.params import VehicleParams
from groundstation.core.types import HEAVE_ONLY, AxisSet, parse_axes

CONTROLLERS_DIR = CONFIG_DIR / "controllers"
TUNING_TABLE = "tuning"
"""The search record of a tuned gains file (``groundstation.study.tune``), not gains."""

MakeController = Callable[..., Controller]
"""``make(name, overrides, axes="z")``: a registered controller with the vehicle's gains, ``overrides``
on top, closing the loop on ``axes``."""


def gains_path_for(vehicle: str) -> Path | None:
    """The shipped gains file of a preset, or None (a TOML path's own stem is used too)."""
    path = CONTROLLERS_DIR / f"{Path(vehicle).stem}.toml"
    return path if path.exists() else None


def load_gains(
    params: VehicleParams,
    path: Path | None,
    inline: Mapping[str, Mapping[str, Any]] | None = None,
    inline_where: str = "[gains]",
) -> dict[str, GainsRecord]:
    """Gains of every registered controller for ``params``: built-in defaults, then the file's tables,
    then ``inline`` tables (a preset's ``[gains.CONTROLLER]``, ``config.flight``) over them."""
    gains = {name: spec.defaults(params) for name, spec in registry.REGISTRY.items()}
    tables: list[tuple[str, Mapping[str, Any]]] = []
    if path is not None:
        tables += [(str(path), read_toml(path))]
    if inline:
        tables += [(inline_where, inline)]
    for where, doc in tables:
        _apply_tables(gains, doc, where)
    return gains


def _apply_tables(gains: dict[str, GainsRecord], doc: Mapping[str, Any], where: str) -> None:
    for table, values in doc.items():
        if table == TUNING_TABLE:
            continue
        if table not in registry.REGISTRY:
            raise ConfigError(where, table, f"unknown controller table; expected {', '.join(registry.names())}")
        if not isinstance(values, dict):
            raise ConfigError(where, table, "must be a table of gains")
        try:
            gains[table] = registry.REGISTRY[table].resolve(values, gains[table].as_dict(), where)
        except GainsError as err:
            raise ConfigError(where, f"{table}.{err.key}", err.reason) from None


def parse_gain_overrides(items: Iterable[str], controller: str) -> dict[str, Any]:
    """``["kp_n_m=80", "scheme=implicit"]`` -> typed values, by the schema of ``controller``.

    Raises:
        ConfigError: "--gain" with the item and the reason (not KEY=VALUE, unknown gain, bad value).
    """
    try:
        schema = {g.name: g for g in registry.spec(controller).gains}
    except GainsError as err:
        raise ConfigError(err.path, err.key, err.reason) from None
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError("--gain", item, "expected KEY=VALUE")
        if key not in schema:
            raise ConfigError("--gain", key, f"unknown gain of {controller}; allowed: {', '.join(schema)}")
        try:
            out[key] = schema[key].parse(value)
        except GainsError as err:
            raise ConfigError("--gain", key, err.reason) from None
    return out


def controller_factory(
    params: VehicleParams,
    vehicle: str,
    gains_path: str | Path | None,
    inline: Mapping[str, Mapping[str, Any]] | None = None,
) -> tuple[MakeController, tuple[str, ...]]:
    """A factory ``make(name, overrides)`` building registered controllers with the vehicle's gains.

    Args:
        params: nominal vehicle parameters.
        vehicle: the preset name or path given on the command line (finds the gains file).
        gains_path: explicit gains TOML, or None for ``config/controllers/<vehicle>.toml``.
        inline: gains tables over the file's (a preset's ``[gains.*]``, ``config.flight``).

    Returns:
        The factory and the names it accepts.

    Raises:
        ConfigError: the gains file is invalid (names file, key and reason).
    """
    path = Path(gains_path) if gains_path is not None else gains_path_for(vehicle)
    loaded = load_gains(params, path, inline, f"{vehicle} [gains]")

    def make(name: str, overrides: Mapping[str, Any] | None = None, axes: str | AxisSet = HEAVE_ONLY) -> Controller:
        try:
            spec = registry.spec(name)
            record = spec.resolve(overrides or {}, loaded[name].as_dict(), "--gain")
        except GainsError as err:
            raise ConfigError(err.path, err.key, err.reason) from None
        axes = parse_axes(axes)
        if axes not in spec.axes:
            raise ConfigError(
                "--axes", ",".join(axes), f"{name} implements {' | '.join(','.join(a) for a in spec.axes)}"
            )
        return spec.build(params, record, axes)

    return make, registry.names()


def main(argv: list[str] | None = None) -> int:
    """``python -m groundstation.config.gains [VEHICLE]``: the gains table of docs/reference/gains.md (Markdown)."""
    import sys

    from groundstation.config.load import load_vehicle

    args = sys.argv[1:] if argv is None else argv
    print(registry.gains_table(load_vehicle(args[0] if args else "leonard")))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
