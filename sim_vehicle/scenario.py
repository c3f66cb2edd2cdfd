"""Simulation scenarios: plant mismatch, sensors, surface and timed disturbances, from TOML.

A scenario says how the simulated vehicle differs from the preset the
controller uses (design.md §2 "nominal vs true", §6 cases), which sensors it
has, and what happens to it over time. Presets live in ``config/scenarios/``;
``load_scenario("nominal" | "disturbed" | PATH)`` reads one.

File schema (every table optional; see the presets for annotated examples)::

    name = "..."            description = "..."      extends = "nominal" (base scenario)
    [mismatch]    mass_scale, added_mass_scale, damping_scale (1 or 6 factors),
                  net_buoyancy_delta_n, thrust_scale
    [surface]     hull_height_m
    [sensors.depth]     rate_hz, latency_s, noise_m, resolution_pa, surface_pressure_pa,
                        water_density_kg_m3, assumed_density_kg_m3, offset_m
    [sensors.attitude]  rate_hz, latency_s, noise_rad, rate_noise_rad_s, gyro_bias_rad_s
    [[disturbance]]  kind = "buoyancy" (net_buoyancy_gain | delta_n) | "damping" (scale) |
                     "current" (velocity_m_s, gm_sigma_m_s, gm_tau_s) |
                     "force_step" (wrench, frame) | "force_sine" (amplitude, frequency_hz,
                     phase_rad, frame); all take start_s (default 0) and end_s (default never).

``extends`` merges the base file first (a preset name, or a path relative to
the including file): tables are merged key by key and the ``disturbance``
arrays are concatenated. Errors raise ``ConfigError`` naming
the file and the dotted key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from groundstation.config.load import (
    CONFIG_DIR,
    ConfigError,
    check_keys,
    read_toml,
    require_number,
    require_string,
    require_vector,
)
from groundstation.core.params import VehicleParams

SCENARIOS_DIR = CONFIG_DIR / "scenarios"
GRAVITY_M_S2 = 9.80665
_NEVER = math.inf


@dataclass(frozen=True)
class Mismatch:
    """How the simulated (true) vehicle differs from the preset (design.md §2).

    Attributes:
        mass_scale: factor on the rigid-body mass and inertia (weight unchanged).
        added_mass_scale: factor on the added mass.
        damping_scale: vec6 factors on linear and quadratic damping.
        net_buoyancy_delta_n: added to B, N.
        thrust_scale: factor on both thrust limits of the thruster curve.
    """

    mass_scale: float = 1.0
    added_mass_scale: float = 1.0
    damping_scale: tuple[float, ...] = (1.0,) * 6
    net_buoyancy_delta_n: float = 0.0
    thrust_scale: float = 1.0

    def apply(self, p: VehicleParams) -> VehicleParams:
        """The true plant parameters for preset ``p`` (``p`` is left unchanged)."""
        scale = np.asarray(self.damping_scale)
        tp = p.thruster
        thruster = replace(tp, max_forward_n=tp.max_forward_n * self.thrust_scale,
                           max_reverse_n=tp.max_reverse_n * self.thrust_scale)
        return replace(
            p,
            name=f"{p.name}+true",
            mass_kg=p.mass_kg * self.mass_scale,
            inertia_kg_m2=p.inertia_kg_m2 * self.mass_scale,
            added_mass=p.added_mass * self.added_mass_scale,
            linear_damping=p.linear_damping * scale,
            quadratic_damping=p.quadratic_damping * scale,
            buoyancy_n=p.buoyancy_n + self.net_buoyancy_delta_n,
            thruster=thruster,
        )


@dataclass(frozen=True)
class DepthSensorConfig:
    """Pressure depth sensor (Bar30 / MS5837-30BA class, design.md §9).

    Attributes:
        rate_hz: sample rate.
        latency_s: measurement to publication delay.
        noise_m: RMS noise expressed in metres of water.
        resolution_pa: pressure quantisation step (0.2 mbar = 20 Pa).
        surface_pressure_pa: atmospheric pressure, also the sensor's zero.
        water_density_kg_m3: true density of the water.
        assumed_density_kg_m3: density the sensor uses to convert to depth.
        offset_m: sensor position in body axes from the body origin, m.
    """

    rate_hz: float = 50.0
    latency_s: float = 0.015
    noise_m: float = 0.0015
    resolution_pa: float = 20.0
    surface_pressure_pa: float = 101325.0
    water_density_kg_m3: float = 997.0
    assumed_density_kg_m3: float = 997.0
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class AttitudeSensorConfig:
    """Attitude and rate sensor (AHRS / IMU class, design.md §9).

    Attributes:
        rate_hz: sample rate.
        latency_s: measurement to publication delay.
        noise_rad: RMS noise on roll, pitch and yaw.
        rate_noise_rad_s: RMS white noise on the body rates.
        gyro_bias_rad_s: RMS of the constant gyro bias drawn per axis at reset.
    """

    rate_hz: float = 100.0
    latency_s: float = 0.005
    noise_rad: float = math.radians(0.5)
    rate_noise_rad_s: float = 0.003
    gyro_bias_rad_s: float = 0.002


@dataclass(frozen=True)
class Disturbance:
    """One timed disturbance, active for start_s <= t < end_s.

    Attributes:
        kind: "buoyancy", "damping", "current", "force_step" or "force_sine".
        start_s, end_s: activity window in simulated time, s.
        net_buoyancy_gain: buoyancy: B += gain * (B - W) of the plant at t = 0.
        delta_n: buoyancy: B += delta_n, N (added to the gain term).
        scale: damping: vec6 factors on linear and quadratic damping.
        velocity_m_s: current: mean earth-frame (NED) velocity, m/s.
        gm_sigma_m_s: current: stationary RMS of a first-order Gauss-Markov part, m/s.
        gm_tau_s: current: its correlation time, s.
        wrench: force_step: [X, Y, Z, K, M, N], N / N m.
        amplitude: force_sine: wrench amplitude, N / N m.
        frequency_hz, phase_rad: force_sine: amplitude * sin(2 pi f (t - start) + phase).
        frame: forces: "earth" (NED, rotated into the body) or "body".
    """

    kind: str
    start_s: float = 0.0
    end_s: float = _NEVER
    net_buoyancy_gain: float = 0.0
    delta_n: float = 0.0
    scale: tuple[float, ...] = (1.0,) * 6
    velocity_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gm_sigma_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gm_tau_s: float = 60.0
    wrench: tuple[float, ...] = (0.0,) * 6
    amplitude: tuple[float, ...] = (0.0,) * 6
    frequency_hz: float = 0.0
    phase_rad: float = 0.0
    frame: str = "earth"

    def active(self, time_s: float) -> bool:
        """True while ``start_s <= time_s < end_s``."""
        return self.start_s <= time_s < self.end_s


@dataclass(frozen=True)
class Scenario:
    """Everything about a simulated run except the vehicle preset and the seed.

    Attributes:
        name: label.
        description: free text.
        mismatch: true plant versus preset.
        hull_height_m: height over which buoyancy falls as the hull breaches, m.
        depth: depth sensor settings.
        attitude: attitude sensor settings.
        disturbances: timed disturbances.
        source: file it was read from ("" if built in code).
    """

    name: str = "ideal"
    description: str = ""
    mismatch: Mismatch = field(default_factory=Mismatch)
    hull_height_m: float = 0.3
    depth: DepthSensorConfig = field(default_factory=DepthSensorConfig)
    attitude: AttitudeSensorConfig = field(default_factory=AttitudeSensorConfig)
    disturbances: tuple[Disturbance, ...] = ()
    source: str = ""

    def true_params(self, preset: VehicleParams) -> VehicleParams:
        """The plant's parameters at t = 0: the preset with the mismatch applied."""
        return self.mismatch.apply(preset)


# --------------------------------------------------------------------------- loading

_TOP_KEYS = ("name", "description", "extends", "mismatch", "surface", "sensors", "disturbance")
_KINDS = ("buoyancy", "damping", "current", "force_step", "force_sine")
_KIND_KEYS = {
    "buoyancy": ("net_buoyancy_gain", "delta_n"),
    "damping": ("scale",),
    "current": ("velocity_m_s", "gm_sigma_m_s", "gm_tau_s"),
    "force_step": ("wrench", "frame"),
    "force_sine": ("amplitude", "frequency_hz", "phase_rad", "frame"),
}


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """A preset name ("nominal") becomes config/scenarios/nominal.toml; a path stays."""
    text = str(name_or_path)
    if text.endswith(".toml") or "/" in text:
        return Path(text)
    return SCENARIOS_DIR / f"{text}.toml"


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Read and validate a scenario preset or file.

    Raises:
        ConfigError: naming the file, the dotted key and the reason.
    """
    path = resolve_scenario_path(name_or_path)
    raw = _read_with_base(path, seen=())
    return parse_scenario(raw, path)


def _read_with_base(path: Path, seen: tuple[Path, ...]) -> dict[str, Any]:
    raw = read_toml(path)
    base = raw.get("extends")
    if base is None:
        return raw
    if not isinstance(base, str) or not base.strip():
        raise ConfigError(path, "extends", f"expected a scenario name or path, got {base!r}")
    base_path = resolve_scenario_path(base)
    if not base_path.is_absolute():
        base_path = path.parent / base_path  # a relative path is relative to the including file
    if base_path.resolve() in seen or base_path.resolve() == path.resolve():
        raise ConfigError(path, "extends", f"circular extends through {base_path}")
    merged = _merge(_read_with_base(base_path, (*seen, path.resolve())), raw)
    merged.pop("extends", None)
    return merged


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        if key == "disturbance" and isinstance(value, list):
            out[key] = [*base.get(key, []), *value]
        elif isinstance(value, dict) and isinstance(base.get(key), dict):
            out[key] = _merge(base[key], value)
        else:
            out[key] = value
    return out


def parse_scenario(raw: dict[str, Any], path: str | Path) -> Scenario:
    """Validate a parsed scenario table (see the module docstring for the schema)."""
    check_keys(raw, _TOP_KEYS, path)
    sensors = _table(raw, "sensors", path, "")
    check_keys(sensors, ("depth", "attitude"), path, "sensors")
    surface = _table(raw, "surface", path, "")
    check_keys(surface, ("hull_height_m",), path, "surface")
    items = raw.get("disturbance", [])
    if not isinstance(items, list):
        raise ConfigError(path, "disturbance", "expected an array of tables ([[disturbance]])")
    return Scenario(
        name=require_string(raw, "name", path, default=Path(path).stem),
        description=_description(raw, path),
        mismatch=_parse_mismatch(_table(raw, "mismatch", path, ""), path),
        hull_height_m=require_number(surface, "hull_height_m", path, "surface", default=0.3, positive=True),
        depth=_parse_depth(_table(sensors, "depth", path, "sensors"), path),
        attitude=_parse_attitude(_table(sensors, "attitude", path, "sensors"), path),
        disturbances=tuple(_parse_disturbance(d, path, i) for i, d in enumerate(items)),
        source=str(path),
    )


def _description(raw: dict[str, Any], path: str | Path) -> str:
    value = raw.get("description", "")
    if not isinstance(value, str):
        raise ConfigError(path, "description", f"expected a string, got {type(value).__name__}")
    return value


def _table(raw: dict[str, Any], key: str, path: str | Path, prefix: str) -> dict[str, Any]:
    value = raw.get(key, {})
    if not isinstance(value, dict):
        full = f"{prefix}.{key}" if prefix else key
        raise ConfigError(path, full, f"expected a table, got {type(value).__name__}")
    return value


def _scale6(table: dict[str, Any], key: str, path: str | Path, prefix: str) -> tuple[float, ...]:
    if isinstance(table.get(key), int | float) and not isinstance(table.get(key), bool):
        table = {**table, key: [table[key]]}
    vec = require_vector(table, key, path, prefix, length=(1, 6), default=[1.0], minimum=0.0)
    return tuple(float(x) for x in np.broadcast_to(vec, (6,)))


def _parse_mismatch(t: dict[str, Any], path: str | Path) -> Mismatch:
    pre = "mismatch"
    check_keys(t, ("mass_scale", "added_mass_scale", "damping_scale", "net_buoyancy_delta_n",
                   "thrust_scale"), path, pre)
    return Mismatch(
        mass_scale=require_number(t, "mass_scale", path, pre, default=1.0, positive=True),
        added_mass_scale=require_number(t, "added_mass_scale", path, pre, default=1.0, minimum=0.0),
        damping_scale=_scale6(t, "damping_scale", path, pre),
        net_buoyancy_delta_n=require_number(t, "net_buoyancy_delta_n", path, pre, default=0.0),
        thrust_scale=require_number(t, "thrust_scale", path, pre, default=1.0, positive=True),
    )


def _parse_depth(t: dict[str, Any], path: str | Path) -> DepthSensorConfig:
    pre, d = "sensors.depth", DepthSensorConfig()
    check_keys(t, tuple(DepthSensorConfig.__dataclass_fields__), path, pre)
    offset = require_vector(t, "offset_m", path, pre, length=3, default=d.offset_m)
    return DepthSensorConfig(
        rate_hz=require_number(t, "rate_hz", path, pre, default=d.rate_hz, positive=True),
        latency_s=require_number(t, "latency_s", path, pre, default=d.latency_s, minimum=0.0),
        noise_m=require_number(t, "noise_m", path, pre, default=d.noise_m, minimum=0.0),
        resolution_pa=require_number(t, "resolution_pa", path, pre, default=d.resolution_pa, minimum=0.0),
        surface_pressure_pa=require_number(t, "surface_pressure_pa", path, pre,
                                           default=d.surface_pressure_pa, positive=True),
        water_density_kg_m3=require_number(t, "water_density_kg_m3", path, pre,
                                           default=d.water_density_kg_m3, positive=True),
        assumed_density_kg_m3=require_number(t, "assumed_density_kg_m3", path, pre,
                                             default=d.assumed_density_kg_m3, positive=True),
        offset_m=(float(offset[0]), float(offset[1]), float(offset[2])),
    )


def _parse_attitude(t: dict[str, Any], path: str | Path) -> AttitudeSensorConfig:
    pre, d = "sensors.attitude", AttitudeSensorConfig()
    check_keys(t, tuple(AttitudeSensorConfig.__dataclass_fields__), path, pre)
    return AttitudeSensorConfig(
        rate_hz=require_number(t, "rate_hz", path, pre, default=d.rate_hz, positive=True),
        latency_s=require_number(t, "latency_s", path, pre, default=d.latency_s, minimum=0.0),
        noise_rad=require_number(t, "noise_rad", path, pre, default=d.noise_rad, minimum=0.0),
        rate_noise_rad_s=require_number(t, "rate_noise_rad_s", path, pre, default=d.rate_noise_rad_s,
                                        minimum=0.0),
        gyro_bias_rad_s=require_number(t, "gyro_bias_rad_s", path, pre, default=d.gyro_bias_rad_s,
                                       minimum=0.0),
    )


def _vec(t: dict[str, Any], key: str, path: str | Path, pre: str, n: int, **kw: Any) -> tuple[float, ...]:
    return tuple(float(x) for x in require_vector(t, key, path, pre, length=n, default=(0.0,) * n, **kw))


def _parse_disturbance(t: Any, path: str | Path, index: int) -> Disturbance:
    pre = f"disturbance[{index}]"
    if not isinstance(t, dict):
        raise ConfigError(path, pre, "expected a table")
    kind = require_string(t, "kind", path, pre)
    if kind not in _KINDS:
        raise ConfigError(path, f"{pre}.kind", f"unknown kind {kind!r} (expected one of {', '.join(_KINDS)})")
    check_keys(t, ("kind", "start_s", "end_s", *_KIND_KEYS[kind]), path, pre)
    start = require_number(t, "start_s", path, pre, default=0.0, minimum=0.0)
    end = require_number(t, "end_s", path, pre, default=1.0e12)
    if end <= start:
        raise ConfigError(path, f"{pre}.end_s", f"must be > start_s ({start}), got {end}")
    frame = require_string(t, "frame", path, pre, default="earth")
    if frame not in ("earth", "body"):
        raise ConfigError(path, f"{pre}.frame", f"expected 'earth' or 'body', got {frame!r}")
    return Disturbance(
        kind=kind, start_s=start, end_s=end if end < 1.0e12 else _NEVER, frame=frame,
        net_buoyancy_gain=require_number(t, "net_buoyancy_gain", path, pre, default=0.0),
        delta_n=require_number(t, "delta_n", path, pre, default=0.0),
        scale=_scale6(t, "scale", path, pre),
        velocity_m_s=_vec(t, "velocity_m_s", path, pre, 3),  # type: ignore[arg-type]
        gm_sigma_m_s=_vec(t, "gm_sigma_m_s", path, pre, 3, minimum=0.0),  # type: ignore[arg-type]
        gm_tau_s=require_number(t, "gm_tau_s", path, pre, default=60.0, positive=True),
        wrench=_vec(t, "wrench", path, pre, 6),
        amplitude=_vec(t, "amplitude", path, pre, 6),
        frequency_hz=require_number(t, "frequency_hz", path, pre, default=0.0, minimum=0.0),
        phase_rad=require_number(t, "phase_rad", path, pre, default=0.0),
    )

