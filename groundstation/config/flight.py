"""How a preset flies its vehicle over the vehicle's own link, and where each setting came from.

A vehicle preset may carry, beside the model, everything ``groundstation run
--link mavlink:URL`` needs to fly that vehicle at its best without tuning
flags (the simulator path, ``--link zenoh``, ignores these tables: there the
simulator's sensors are not the vehicle's, and Table I keeps its settings)::

    [control]
    axes = "z,yaw"                  # closed-loop axes (ArduSub's MANUAL stabilises nothing)
    gains = "ardusub_sitl_imu"      # config/controllers/NAME.toml, or a path relative to this file
    [gains.rpd]                     # inline gains (over the file's), one table per controller
    kp_n_m = 378.0
    [estimator]                     # the depth estimate: control/estimation/depth_fusion.fusion_params keys
    mode = "imu"
    imu_accel_psd = 1e-8
    [link]                          # the vehicle's link (MAVLink)
    actuation_delay_s = 0.03        # s, command -> response (the observer's G tau, LoopConfig)
    wrench_mapping = "force_map"    # auto | mixer | force_map (also [ardusub] wrench_mapping)
    esc_zone_us = 25                # us around 1500 with no thrust (the ESCs' zero zone)
    telemetry_rate_hz = 100         # Hz each stream is asked at (default: the control rate)
    realtime = true                 # SCHED_FIFO + wake-up latency request (default: on for a real link)
    down_correction_s = 5.0         # s, ATTITUDE's tilt pulled to the accelerometer's (core.imu; 0: off)

``resolve_flight`` merges, setting by setting, a command-line flag (given:
not None), else the preset (through its ``extends`` chain, the file that
says it), else the built-in default, and records each one's source
(``FlightSettings.sources``: ``flag --axes``, ``preset PATH [control]``,
``default``). Errors are ``ConfigError`` naming the file and the key.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from groundstation.config.load import CONFIG_DIR, ConfigError, read_toml, vehicle_path, vehicle_ref
from groundstation.control import registry
from groundstation.control.estimation.depth_fusion import fusion_params
from groundstation.core.imu import DOWN_CORRECTION_S
from groundstation.core.types import parse_axes

TABLES = ("control", "gains", "estimator", "link")
"""The preset's top-level tables this module reads (``config.load`` accepts and ignores them)."""
CONTROL_KEYS = ("axes", "gains")
LINK_KEYS = ("actuation_delay_s", "wrench_mapping", "esc_zone_us", "telemetry_rate_hz", "realtime", "down_correction_s")
WRENCH_MAPPINGS = ("auto", "mixer", "force_map")
DEFAULT_AXES = "z"
CONTROLLERS_DIR = CONFIG_DIR / "controllers"


@dataclass(frozen=True)
class FlightSettings:
    """What the loop flies with, resolved (see the module docstring).

    Attributes:
        axes: closed-loop axes, e.g. "z,yaw".
        fusion: the depth estimate's settings (``fusion_params`` keys; {} = its defaults).
        actuation_delay_s: command -> response delay the observer is told, s.
        gains_file: the gains TOML (None: the controller's built-in defaults).
        inline_gains: per controller, gains over the file's (the preset's ``[gains.*]`` tables).
        wrench_mapping: auto | mixer | force_map.
        esc_zone_us: half-width of the ESCs' zero-thrust zone around 1500 us (0: none known).
        telemetry_rate_hz: the rate asked of each stream (None: the control rate).
        realtime: real-time scheduling for the loop.
        down_correction_s: time constant over which the link pulls the autopilot's attitude's down
            direction towards the accelerometer's for the vertical acceleration, s (0: off;
            ``core.imu.DownCorrection``).
        sources: per setting name, where it came from.
    """

    axes: str = DEFAULT_AXES
    fusion: dict[str, Any] = field(default_factory=dict)
    actuation_delay_s: float = 0.0
    gains_file: Path | None = None
    inline_gains: dict[str, dict[str, Any]] = field(default_factory=dict)
    wrench_mapping: str = "auto"
    esc_zone_us: int = 0
    telemetry_rate_hz: float | None = None
    realtime: bool = False
    down_correction_s: float = DOWN_CORRECTION_S
    sources: dict[str, str] = field(default_factory=dict)

    def header(self) -> str:
        """One line: every setting with its source, for the run's start-up output and log."""
        fusion = ",".join(f"{k}={v}" for k, v in self.fusion.items()) or "defaults"
        values = {
            "axes": self.axes,
            "fusion": fusion,
            "actuation_delay_s": f"{self.actuation_delay_s:g}",
            "gains": shown(self.gains_file) if self.gains_file else "built-in",
            "wrench_mapping": self.wrench_mapping,
            "esc_zone_us": str(self.esc_zone_us),
            "telemetry_rate_hz": f"{self.telemetry_rate_hz:g}" if self.telemetry_rate_hz else "control rate",
            "realtime": "on" if self.realtime else "off",
            "down_correction_s": f"{self.down_correction_s:g}",
        }
        if self.inline_gains:
            values["gains"] += " + inline " + ",".join(sorted(self.inline_gains))
        return "; ".join(f"{k}={v} ({self.sources.get(k, 'default')})" for k, v in values.items())


def shown(path: Path | str) -> str:
    """A path as the user would type it: relative to the working directory when under it."""
    p = Path(path)
    try:
        return str(p.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(p)


def _extends_chain(path: Path) -> list[tuple[Path, dict[str, Any]]]:
    """The preset and the files it extends, the preset first (each file's own table, unmerged)."""
    chain: list[tuple[Path, dict[str, Any]]] = []
    seen: set[Path] = set()
    current: Path | None = path
    while current is not None:
        if current.resolve() in seen:
            raise ConfigError(path, "extends", f"circular extends through {current}")
        seen.add(current.resolve())
        doc = read_toml(current)
        chain.append((current, doc))
        base = doc.get("extends")
        if base is None:
            break
        if not isinstance(base, str) or not base.strip():
            raise ConfigError(current, "extends", f"expected a preset name or path, got {base!r}")
        nxt = Path(vehicle_ref(base))
        current = nxt if nxt.is_absolute() else current.parent / nxt
    return chain


def _table(doc: Mapping[str, Any], name: str, path: Path) -> dict[str, Any]:
    value = doc.get(name, {})
    if not isinstance(value, dict):
        raise ConfigError(path, name, f"expected a table, got {type(value).__name__}")
    return value


def _lookup(chain: list[tuple[Path, dict[str, Any]]], table: str, key: str) -> tuple[Any, Path] | None:
    """The value of ``[table] key`` nearest the preset in the chain, and the file that says it."""
    for path, doc in chain:
        t = _table(doc, table, path)
        if key in t:
            return t[key], path
    return None


def gains_file_ref(value: Any, declared_in: Path) -> Path:
    """``[control] gains``: a name in config/controllers/, else a path relative to the declaring file.

    Raises:
        ConfigError: not a string, or no such file.
    """
    if not isinstance(value, str) or not value.strip():
        raise ConfigError(declared_in, "control.gains", f"expected a gains file name or path, got {value!r}")
    named = CONTROLLERS_DIR / f"{value}.toml"
    if "/" not in value and not value.endswith(".toml") and named.is_file():
        return named
    path = Path(value)
    path = path if path.is_absolute() else declared_in.parent / path
    if not path.is_file():
        raise ConfigError(declared_in, "control.gains", f"no such gains file {value!r} (looked for {path})")
    return path


def _inline_gains(chain: list[tuple[Path, dict[str, Any]]]) -> tuple[dict[str, dict[str, Any]], str]:
    """The ``[gains.CONTROLLER]`` tables merged along the chain (nearest wins key by key), and their files."""
    out: dict[str, dict[str, Any]] = {}
    files: list[str] = []
    for path, doc in reversed(chain):
        table = _table(doc, "gains", path)
        for name, values in table.items():
            if name not in registry.REGISTRY:
                raise ConfigError(path, f"gains.{name}", f"unknown controller; expected {', '.join(registry.names())}")
            if not isinstance(values, dict):
                raise ConfigError(path, f"gains.{name}", "must be a table of gains")
            out.setdefault(name, {}).update(values)
        if table:
            files.append(shown(path))
    return out, ", ".join(files)


def _check_keys(chain: list[tuple[Path, dict[str, Any]]]) -> None:
    for path, doc in chain:
        for table, allowed in (("control", CONTROL_KEYS), ("link", LINK_KEYS)):
            for key in _table(doc, table, path):
                if key not in allowed:
                    raise ConfigError(path, f"{table}.{key}", f"unknown key (allowed: {', '.join(allowed)})")


def _number(value: Any, path: Path, key: str, low: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not low <= float(value) <= high:
        raise ConfigError(path, key, f"expected a number in [{low:g}, {high:g}], got {value!r}")
    return float(value)


def resolve_flight(
    vehicle: str | Path, link: str, flags: Mapping[str, Any] | None = None, lockstep: bool = False
) -> FlightSettings:
    """The settings the loop flies with on ``link`` ("zenoh" or "mavlink:..."), and their sources.

    Args:
        vehicle: preset name or path.
        link: the ``--link`` value; the preset's tables apply to a MAVLink link only.
        lockstep: the loop runs in lockstep with a simulator (then not real time by default).
        flags: command-line values, None where not given: ``axes`` (str), ``fusion`` (list of
            KEY=VALUE or a dict), ``actuation_delay_s``, ``gains`` (path), ``wrench_mapping``
            ("auto" counts as not given), ``realtime`` (bool).

    Raises:
        ConfigError: a bad table or value in the preset (file, key, reason), or a bad flag.
    """
    flags = dict(flags or {})
    path = vehicle_path(vehicle)
    chain = _extends_chain(path)
    _check_keys(chain)
    real = str(link).startswith("mavlink:")
    sources: dict[str, str] = {}
    values: dict[str, Any] = {}

    def preset(table: str, key: str) -> tuple[Any, Path] | None:
        return _lookup(chain, table, key) if real else None

    def choose(name: str, flag: str, table: str, key: str, default: Any) -> Any:
        if flags.get(name) is not None:
            sources[name] = f"flag {flag}"
            return flags[name]
        found = preset(table, key)
        if found is not None:
            sources[name] = f"preset {shown(found[1])} [{table}]"
            return found[0]
        sources[name] = "default"
        return default

    axes = choose("axes", "--axes", "control", "axes", DEFAULT_AXES)
    try:
        values["axes"] = ",".join(parse_axes(axes))
    except (TypeError, ValueError) as err:
        where = preset("control", "axes")
        raise ConfigError(
            where[1] if where and flags.get("axes") is None else "--axes", "control.axes", str(err)
        ) from None
    values["fusion"] = _fusion(flags.get("fusion"), chain if real else [], sources)
    delay = choose("actuation_delay_s", "--actuation-delay", "link", "actuation_delay_s", 0.0)
    values["actuation_delay_s"] = _number(delay, path, "link.actuation_delay_s", 0.0, 1.0)
    mapping = choose("wrench_mapping", "--wrench-mapping", "link", "wrench_mapping", "auto")
    if mapping not in WRENCH_MAPPINGS:
        raise ConfigError(path, "link.wrench_mapping", f"must be one of {', '.join(WRENCH_MAPPINGS)}, got {mapping!r}")
    values["wrench_mapping"] = mapping
    zone = choose("esc_zone_us", "--esc-zone-us", "link", "esc_zone_us", 0)
    values["esc_zone_us"] = int(_number(zone, path, "link.esc_zone_us", 0, 200))
    rate = choose("telemetry_rate_hz", "--telemetry-rate", "link", "telemetry_rate_hz", None)
    values["telemetry_rate_hz"] = None if rate is None else _number(rate, path, "link.telemetry_rate_hz", 0.1, 1000)
    realtime = choose("realtime", "--realtime", "link", "realtime", real and not lockstep)
    if not isinstance(realtime, bool):
        raise ConfigError(path, "link.realtime", f"expected true or false, got {realtime!r}")
    if lockstep and flags.get("realtime") is None:
        realtime, sources["realtime"] = False, "default in lockstep with a simulator"
    elif sources["realtime"] == "default" and real:
        sources["realtime"] = "default for a real link"
    values["realtime"] = realtime
    correction = choose("down_correction_s", "--down-correction", "link", "down_correction_s", DOWN_CORRECTION_S)
    values["down_correction_s"] = _number(correction, path, "link.down_correction_s", 0.0, 600.0)
    values["gains_file"], values["inline_gains"] = _gains(flags.get("gains"), vehicle, chain, real, sources)
    return FlightSettings(**values, sources=sources)


def _fusion(flag: Any, chain: list[tuple[Path, dict[str, Any]]], sources: dict[str, str]) -> dict[str, Any]:
    """The estimator's settings: the preset's ``[estimator]`` (merged along its chain), then the flags'."""
    merged: dict[str, Any] = {}
    files: list[str] = []
    for path, doc in reversed(chain):
        table = _table(doc, "estimator", path)
        merged.update(table)
        if table:
            files.append(shown(path))
        try:
            fusion_params(merged)
        except (TypeError, ValueError) as err:
            raise ConfigError(path, "estimator", str(err)) from None
    given: dict[str, Any] = {}
    if isinstance(flag, Mapping):
        given = dict(flag)
    elif flag:
        for item in flag:
            key, _, value = str(item).partition("=")
            given[key.strip()] = value.strip() if key.strip() == "mode" else float(value)
    if given and files:
        sources["fusion"] = f"preset {', '.join(files)} [estimator], flag --fusion"
    elif given:
        sources["fusion"] = "flag --fusion"
    elif files:
        sources["fusion"] = f"preset {', '.join(files)} [estimator]"
    else:
        sources["fusion"] = "default"
    merged.update(given)
    try:
        fusion_params(merged)
    except (TypeError, ValueError) as err:
        raise ConfigError("--fusion", "fusion", str(err)) from None
    return merged


def _gains(
    flag: Any, vehicle: str | Path, chain: list[tuple[Path, dict[str, Any]]], real: bool, sources: dict[str, str]
) -> tuple[Path | None, dict[str, dict[str, Any]]]:
    """The gains file (flag, the preset's ``[control] gains``, else config/controllers/<name>.toml) and inline gains."""
    if flag is not None:
        sources["gains"] = "flag --gains"
        return Path(flag), {}
    found = _lookup(chain, "control", "gains") if real else None
    inline, files = _inline_gains(chain) if real else ({}, "")
    if found is not None:
        sources["gains"] = f"preset {shown(found[1])} [control]"
        path: Path | None = gains_file_ref(found[0], found[1])
    else:
        path = CONTROLLERS_DIR / f"{Path(str(vehicle)).stem}.toml"
        path = path if path.is_file() else None
        sources["gains"] = "default (config/controllers/<preset name>.toml)" if path else "default (built-in)"
    if inline:
        sources["gains"] += f", inline [gains] in {files}"
    return path, inline
