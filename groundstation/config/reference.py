"""The ``[reference]`` table of a vehicle preset: the limits of a depth change, and their overrides.

    [reference]
    speed_down_m_s = 0.5    # m/s, largest descending rate of the depth reference (ArduSub PILOT_SPEED_DN)
    speed_up_m_s = 0.5      # m/s, largest ascending rate (ArduSub PILOT_SPEED_UP)
    accel_m_s2 = 0.5        # m/s^2, largest acceleration (ArduSub PILOT_ACCEL_Z)
    jerk_m_s3 = 2.0         # m/s^3, largest jerk (ArduPilot AC_PosControl PSC_JERK_Z)
    source = "..."          # where the numbers come from (kept as documentation)

Every key is optional: a limit the table does not give is the vehicle's
default, derived from its thrust margin (``control.reference.limits.default_limits``).
Limits whose feed-forward force (``limits.peak_force_n``: the heave mass times
the acceleration plus the drag at full speed) is more than the vertical
thrusters have left over the buoyancy offset are refused: such a depth change
saturates them. ``--reference KEY=VALUE`` (``reference_items``) overrides a
table's values on the command line, checked the same way; ``--reference off`` flies depth
changes as steps and trajectories exactly as given (what ``groundstation identify --fly`` does
for its excitation, designed for the vehicle by its own limits). A file that
``extends`` another takes the base's table key by key (``load.read_toml_extending``).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from groundstation.config.flight import shown
from groundstation.config.load import (
    VEHICLES_DIR,
    ConfigError,
    check_keys,
    list_vehicles,
    read_toml_extending,
    require_number,
    require_string,
    vehicle_path,
)
from groundstation.control.reference.limits import default_limits, peak_force_n, vertical_margins_n
from groundstation.control.reference.shaper import ShaperLimits
from groundstation.core.model import heave_params
from groundstation.core.params import VehicleParams

TABLE = "reference"
LIMIT_KEYS = ("speed_down_m_s", "speed_up_m_s", "accel_m_s2", "jerk_m_s3")
KEYS = (*LIMIT_KEYS, "source")
COMMAND_LINE = "--reference"


def _preset_ref(name_or_path: str) -> Path:
    return VEHICLES_DIR / f"{name_or_path}.toml" if name_or_path in list_vehicles() else Path(name_or_path)


def reference_table(name_or_path: str | Path) -> tuple[Path, dict[str, Any]]:
    """(the preset's file, its ``[reference]`` table, {} when it has none).

    Raises:
        ConfigError: the file cannot be read, or the table is not a table.
    """
    path = vehicle_path(name_or_path)
    doc = read_toml_extending(path, _preset_ref)
    table = doc.get(TABLE, {})
    if not isinstance(table, dict):
        raise ConfigError(path, TABLE, f"expected a table, got {type(table).__name__}")
    return path, table


def limits_from_table(
    table: Mapping[str, Any], params: VehicleParams, where: str | Path, prefix: str = TABLE
) -> ShaperLimits:
    """The limits a ``[reference]`` table gives for ``params`` (missing keys: the vehicle's defaults).

    Raises:
        ConfigError: naming ``where`` and the key: an unknown key, a value that is not a number > 0,
            or limits that ask more force than the vertical thrusters have left.
    """
    check_keys(table, KEYS, where, prefix)
    if "source" in table:
        require_string(table, "source", where, prefix)
    base = default_limits(params)
    values = {k: require_number(table, k, where, prefix, default=getattr(base, k), positive=True) for k in LIMIT_KEYS}
    limits = ShaperLimits(**values)
    for direction, asked, margin in zip(("down", "up"), peak_force_n(params, limits), vertical_margins_n(params)):
        if asked > margin:
            inertia = heave_params(params).mass_kg * limits.accel_m_s2
            key = f"speed_{direction}_m_s" if asked - inertia > inertia else "accel_m_s2"  # the larger share
            raise ConfigError(
                where,
                f"{prefix}.{key}" if prefix else key,
                f"a depth change {direction} within these limits asks up to {asked:.1f} N of the "
                f"{margin:.1f} N the vertical thrusters have left over the buoyancy offset: it would saturate "
                f"them (heave mass with added mass {heave_params(params).mass_kg:g} kg; lower accel_m_s2 or "
                f"speed_{direction}_m_s)",
            )
    return limits


def reference_items(items: Iterable[str]) -> dict[str, float]:
    """``["accel_m_s2=0.3", ...]`` (``--reference``) as a table of numbers.

    Raises:
        ValueError: not KEY=VALUE, an unknown key or a value that is not a number (naming it).
    """
    out: dict[str, float] = {}
    for item in items:
        if item.strip() == "off":  # no shaping at all (``LoopConfig.shape_depth_changes``): not a limit
            continue
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep:
            raise ValueError(f"{COMMAND_LINE} {item!r}: expected KEY=VALUE")
        if key not in LIMIT_KEYS:
            raise ValueError(f"{COMMAND_LINE} {key!r}: unknown limit; expected one of {', '.join(LIMIT_KEYS)}")
        try:
            out[key] = float(value)
        except ValueError:
            raise ValueError(f"{COMMAND_LINE} {key}: expected a number, got {value.strip()!r}") from None
    return out


def reference_limits(
    name_or_path: str | Path, params: VehicleParams, overrides: Mapping[str, float] | None = None
) -> ShaperLimits:
    """The depth-change limits of a preset (its ``[reference]`` table over the vehicle's defaults),
    with ``overrides`` (``reference_items``) over them.

    Raises:
        ConfigError: naming the file or ``--reference`` and the key, as ``limits_from_table``.
    """
    path, table = reference_table(name_or_path)
    limits = limits_from_table(table, params, path)
    if not overrides:
        return limits
    merged = {k: getattr(limits, k) for k in LIMIT_KEYS}
    merged.update(overrides)
    return limits_from_table(merged, params, COMMAND_LINE, prefix="")


def reference_header(
    name_or_path: str | Path, limits: ShaperLimits | None, overrides: Mapping[str, float] | None = None
) -> str:
    """One line for the run's settings header: the depth-change limits and where they came from
    (``--reference``, the preset's ``[reference]`` table, or the vehicle's thrust margin);
    ``limits`` None: depth changes are not shaped (``--reference off``)."""
    if limits is None:
        return f"reference=off (flag {COMMAND_LINE})"
    values = ",".join(f"{k}={getattr(limits, k):.3g}" for k in LIMIT_KEYS)
    path, table = reference_table(name_or_path)
    sources = []
    if overrides:
        sources.append(f"flag {COMMAND_LINE}")
    if any(k in table for k in LIMIT_KEYS) and set(overrides or ()) != set(LIMIT_KEYS):
        sources.append(f"preset {shown(path)} [{TABLE}]")
    if not all(k in table or k in (overrides or {}) for k in LIMIT_KEYS):
        sources.append("default (the vehicle's thrust margin)")
    return f"reference={values} ({', '.join(sources)})"
