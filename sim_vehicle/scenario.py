"""Simulation scenarios: plant mismatch, sensors, surface and timed disturbances, from TOML.

A scenario says how the simulated vehicle differs from the preset the
controller uses (docs/design.md §2 "nominal vs true", §6 cases), which sensors it
has, and what happens to it over time. Presets live in ``config/scenarios/``
(docs/guides/configuration.md); ``load_scenario("nominal" | "disturbed" | PATH)`` reads one.

File schema (every table optional; see the presets for annotated examples)::

    name = "..."            description = "..."      extends = "nominal" (base scenario)
    [mismatch]    mass_scale, added_mass_scale, damping_scale (1 or 6 factors),
                  net_buoyancy_delta_n, thrust_scale (every thruster),
                  cog_shift_m (3, added to the preset's r_g: a roll / pitch moment through g(eta))
    [mismatch.thrust_scale_by_thruster]   THRUSTER_NAME = factor (a weakened thruster, e.g. T5 = 0.5)
    [surface]     hull_height_m
    [sensors.depth]     rate_hz, latency_s, noise_m, resolution_pa, surface_pressure_pa,
                        water_density_kg_m3, assumed_density_kg_m3, offset_m
    [sensors.attitude]  rate_hz, latency_s, noise_rad, rate_noise_rad_s, gyro_bias_rad_s
    [sensors.position]  enabled (default false), rate_hz, latency_s, noise_m (DVL/USBL-like x, y fix)
    [[disturbance]]     kind = ... (see ``sim_vehicle.disturbances``), start_s, end_s, ...

``extends`` merges the base file first (a preset name, or a path relative to
the including file): tables are merged key by key and the ``disturbance``
arrays are concatenated (base first). Errors raise ``ConfigError`` naming
the file and the dotted key.

Overrides (parameter sweeps, ``sim-vehicle --set``): ``scenario_with(table,
path, key, value)`` is the pure function that sets one dotted key
(``mismatch.thrust_scale``, ``disturbance[1].wrench[5]``,
``sensors.position.rate_hz``, ``mismatch.thrust_scale_by_thruster.T5``) in a
scenario's merged table and validates the result exactly as a file value.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from groundstation.config.load import (
    CONFIG_DIR,
    ConfigError,
    check_keys,
    read_toml_extending,
    require_number,
    require_string,
    require_vector,
)
from groundstation.core.params import VehicleParams
from sim_vehicle.disturbances import Disturbance, parse_disturbance, scale6
from sim_vehicle.overrides import override_table, parse_assignment

__all__ = ["Disturbance", "Scenario", "load_scenario", "parse_assignment", "read_scenario_table", "scenario_with"]

SCENARIOS_DIR = CONFIG_DIR / "scenarios"
GRAVITY_M_S2 = 9.80665


@dataclass(frozen=True)
class Mismatch:
    """How the simulated (true) vehicle differs from the preset (docs/design.md §2).

    Attributes:
        mass_scale: factor on the rigid-body mass and inertia (weight unchanged).
        added_mass_scale: factor on the added mass.
        damping_scale: vec6 factors on linear and quadratic damping.
        net_buoyancy_delta_n: added to B, N.
        thrust_scale: factor on both thrust limits of the thruster curve.
        cog_shift_m: added to the preset's centre of gravity r_g (body axes), m:
            an off-centre payload; the restoring term g(eta) then carries a roll /
            pitch moment W (r_g x ...) and M_RB its off-diagonal terms.
        thrust_scale_by_thruster: (thruster name, factor) pairs: that thruster
            delivers ``factor`` times its curve's thrust (fouled or damaged
            propeller); on top of ``thrust_scale``.
    """

    mass_scale: float = 1.0
    added_mass_scale: float = 1.0
    damping_scale: tuple[float, ...] = (1.0,) * 6
    net_buoyancy_delta_n: float = 0.0
    thrust_scale: float = 1.0
    cog_shift_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    thrust_scale_by_thruster: tuple[tuple[str, float], ...] = ()

    def apply(self, p: VehicleParams) -> VehicleParams:
        """The true plant parameters for preset ``p`` (``p`` is left unchanged)."""
        scale = np.asarray(self.damping_scale)
        tp = p.thruster
        thruster = replace(
            tp, max_forward_n=tp.max_forward_n * self.thrust_scale, max_reverse_n=tp.max_reverse_n * self.thrust_scale
        )
        return replace(
            p,
            name=f"{p.name}+true",
            mass_kg=p.mass_kg * self.mass_scale,
            inertia_kg_m2=p.inertia_kg_m2 * self.mass_scale,
            added_mass=p.added_mass * self.added_mass_scale,
            linear_damping=p.linear_damping * scale,
            quadratic_damping=p.quadratic_damping * scale,
            buoyancy_n=p.buoyancy_n + self.net_buoyancy_delta_n,
            cog_m=p.cog_m + np.asarray(self.cog_shift_m) if any(self.cog_shift_m) else p.cog_m,
            thruster=thruster,
        )


@dataclass(frozen=True)
class DepthSensorConfig:
    """Pressure depth sensor (Bar30 / MS5837-30BA class, docs/design.md §9).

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
    """Attitude and rate sensor (AHRS / IMU class, docs/design.md §9).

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
class PositionSensorConfig:
    """Horizontal position fix (DVL dead-reckoning / USBL class), off unless ``enabled``.

    Attributes:
        enabled: the vehicle has a position source (Telemetry.north_m / east_m
            are NaN without one).
        rate_hz: fix rate (DVL-based fixes 5-10 Hz; USBL 1-2 Hz).
        latency_s: measurement to publication delay, s.
        noise_m: RMS white noise on north and east, m.
    """

    enabled: bool = False
    rate_hz: float = 5.0
    latency_s: float = 0.1
    noise_m: float = 0.02


@dataclass(frozen=True)
class AccelerometerConfig:
    """Accelerometer (the IMU's, MEMS class; docs/design.md §15), off unless ``enabled``.

    Figures by default: the TDK InvenSense ICM-20602 of the Blue Robotics Navigator
    (noise density 100 ug/sqrt(Hz), datasheet DS-000176). Its zero-g offset (+-25 mg
    initial tolerance, InvenSense's figure for this family) is mostly removed by the
    autopilot's accelerometer calibration; ``bias_m_s2`` is a residual of 2-5 mg. The
    bias walk (1e-4 m/s^2/sqrt(s), 0.8 mg after a minute) and the vibration
    (0.1 m/s^2 RMS at full thrust, after ArduPilot's 20 Hz INS_ACCEL_FILTER) are
    assumptions of the consumer-MEMS order, not datasheet figures.

    Attributes:
        enabled: the vehicle has an accelerometer (Telemetry's accel fields are NaN without one).
        rate_hz: sample rate (ArduSub streams HIGHRES_IMU at up to 100 Hz on request).
        latency_s: measurement to publication delay, s.
        noise_density_m_s2_rt_hz: white noise density, m/s^2/sqrt(Hz); each sample, the mean
            over its interval, gets noise_density sqrt(rate_hz) RMS per axis.
        bias_m_s2: constant bias per body axis (x, y, z FRD), m/s^2.
        bias_walk_m_s2_rt_s: random-walk bias density, m/s^2/sqrt(s) per axis (the bias drifts
            by this times sqrt(t)).
        vibration_m_s2: RMS white noise per axis at full thrust on every thruster, m/s^2,
            scaled by the mean |thrust| / capacity of the thrusters (thruster vibration).
        offset_m: mounting point in body axes from the body origin, m (the lever arm: the
            sensor feels alpha x r + omega x (omega x r) too).
    """

    enabled: bool = False
    rate_hz: float = 100.0
    latency_s: float = 0.005
    noise_density_m_s2_rt_hz: float = 100e-6 * GRAVITY_M_S2
    bias_m_s2: tuple[float, float, float] = (0.02, -0.02, 0.05)
    bias_walk_m_s2_rt_s: float = 1e-4
    vibration_m_s2: float = 0.1
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)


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
        position: horizontal position sensor settings (off by default).
        accelerometer: the IMU's accelerometer (off by default).
    """

    name: str = "ideal"
    description: str = ""
    mismatch: Mismatch = field(default_factory=Mismatch)
    hull_height_m: float = 0.3
    depth: DepthSensorConfig = field(default_factory=DepthSensorConfig)
    attitude: AttitudeSensorConfig = field(default_factory=AttitudeSensorConfig)
    disturbances: tuple[Disturbance, ...] = ()
    source: str = ""
    position: PositionSensorConfig = field(default_factory=PositionSensorConfig)
    accelerometer: AccelerometerConfig = field(default_factory=AccelerometerConfig)

    def true_params(self, preset: VehicleParams) -> VehicleParams:
        """The plant's parameters at t = 0: the preset with the mismatch applied.

        Raises:
            ConfigError: if the mismatch names a thruster the preset does not have.
        """
        self.thruster_gains(preset)
        return self.mismatch.apply(preset)

    def thruster_gains(self, preset: VehicleParams) -> tuple[float, ...]:
        """Per-thruster thrust factor, in the preset's thruster order (1 where not named).

        Raises:
            ConfigError: naming ``mismatch.thrust_scale_by_thruster.NAME`` for an unknown thruster.
        """
        names = preset.thruster_names
        gains = [1.0] * len(names)
        for name, factor in self.mismatch.thrust_scale_by_thruster:
            if name not in names:
                raise ConfigError(
                    self.source or "(scenario)",
                    f"mismatch.thrust_scale_by_thruster.{name}",
                    f"no thruster {name!r} on {preset.name} (it has {', '.join(names)})",
                )
            gains[names.index(name)] *= factor
        return tuple(gains)


# --------------------------------------------------------------------------- loading

_TOP_KEYS = ("name", "description", "extends", "mismatch", "surface", "sensors", "disturbance")


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """A preset name ("nominal") becomes config/scenarios/nominal.toml; a path stays."""
    text = str(name_or_path)
    if text.endswith(".toml") or "/" in text:
        return Path(text)
    return SCENARIOS_DIR / f"{text}.toml"


def list_scenarios() -> list[str]:
    """Names of the scenario presets shipped in config/scenarios/."""
    return sorted(p.stem for p in SCENARIOS_DIR.glob("*.toml"))


def load_scenario(name_or_path: str | Path, overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Read and validate a scenario preset or file, with optional dotted-key ``overrides``.

    Raises:
        ConfigError: naming the file, the dotted key and the reason.
    """
    raw, path = read_scenario_table(name_or_path)
    for key, value in (overrides or {}).items():
        raw = override_table(raw, key, value, path)
    return parse_scenario(raw, path)


def read_scenario_table(name_or_path: str | Path) -> tuple[dict[str, Any], Path]:
    """The merged (``extends`` resolved) TOML table of a scenario, and its path (the only I/O)."""
    path = resolve_scenario_path(name_or_path)
    return read_toml_extending(path, resolve_scenario_path, concat_keys=("disturbance",)), path


def scenario_with(raw: Mapping[str, Any], path: str | Path, key: str, value: Any) -> Scenario:
    """The scenario of the merged table ``raw`` with dotted ``key`` set to ``value`` (pure).

    ``raw`` is left unchanged. The value is validated as if the file said it.

    Raises:
        ConfigError: naming ``path`` and ``key`` (a path that does not exist, or an invalid value).
    """
    return parse_scenario(override_table(raw, key, value, path), path)


def parse_scenario(raw: Mapping[str, Any], path: str | Path) -> Scenario:
    """Validate a parsed scenario table (see the module docstring for the schema)."""
    check_keys(raw, _TOP_KEYS, path)
    sensors = _table(raw, "sensors", path, "")
    check_keys(sensors, ("depth", "attitude", "position", "accelerometer"), path, "sensors")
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
        position=_parse_position(_table(sensors, "position", path, "sensors"), path),
        accelerometer=_parse_accelerometer(_table(sensors, "accelerometer", path, "sensors"), path),
        disturbances=tuple(parse_disturbance(d, path, i) for i, d in enumerate(items)),
        source=str(path),
    )


def _description(raw: Mapping[str, Any], path: str | Path) -> str:
    value = raw.get("description", "")
    if not isinstance(value, str):
        raise ConfigError(path, "description", f"expected a string, got {type(value).__name__}")
    return value


def _table(raw: Mapping[str, Any], key: str, path: str | Path, prefix: str) -> dict[str, Any]:
    value = raw.get(key, {})
    if not isinstance(value, dict):
        full = f"{prefix}.{key}" if prefix else key
        raise ConfigError(path, full, f"expected a table, got {type(value).__name__}")
    return value


def _parse_mismatch(t: dict[str, Any], path: str | Path) -> Mismatch:
    pre = "mismatch"
    check_keys(
        t,
        (
            "mass_scale",
            "added_mass_scale",
            "damping_scale",
            "net_buoyancy_delta_n",
            "thrust_scale",
            "cog_shift_m",
            "thrust_scale_by_thruster",
        ),
        path,
        pre,
    )
    cog = require_vector(t, "cog_shift_m", path, pre, length=3, default=(0.0, 0.0, 0.0))
    for i, x in enumerate(cog.tolist()):
        if abs(x) > 0.5:
            raise ConfigError(path, f"{pre}.cog_shift_m[{i}]", f"must be within +-0.5 m, got {x!r}")
    return Mismatch(
        mass_scale=require_number(t, "mass_scale", path, pre, default=1.0, positive=True),
        added_mass_scale=require_number(t, "added_mass_scale", path, pre, default=1.0, minimum=0.0),
        damping_scale=scale6(t, "damping_scale", path, pre),
        net_buoyancy_delta_n=require_number(t, "net_buoyancy_delta_n", path, pre, default=0.0),
        thrust_scale=require_number(t, "thrust_scale", path, pre, default=1.0, positive=True),
        cog_shift_m=(float(cog[0]), float(cog[1]), float(cog[2])),
        thrust_scale_by_thruster=_per_thruster(_table(t, "thrust_scale_by_thruster", path, pre), path),
    )


def _per_thruster(t: dict[str, Any], path: str | Path) -> tuple[tuple[str, float], ...]:
    pre = "mismatch.thrust_scale_by_thruster"
    return tuple((name, require_number(t, name, path, pre, minimum=0.0)) for name in sorted(t))


def _parse_depth(t: dict[str, Any], path: str | Path) -> DepthSensorConfig:
    pre, d = "sensors.depth", DepthSensorConfig()
    check_keys(t, tuple(DepthSensorConfig.__dataclass_fields__), path, pre)
    offset = require_vector(t, "offset_m", path, pre, length=3, default=d.offset_m)
    return DepthSensorConfig(
        rate_hz=require_number(t, "rate_hz", path, pre, default=d.rate_hz, positive=True),
        latency_s=require_number(t, "latency_s", path, pre, default=d.latency_s, minimum=0.0),
        noise_m=require_number(t, "noise_m", path, pre, default=d.noise_m, minimum=0.0),
        resolution_pa=require_number(t, "resolution_pa", path, pre, default=d.resolution_pa, minimum=0.0),
        surface_pressure_pa=require_number(
            t, "surface_pressure_pa", path, pre, default=d.surface_pressure_pa, positive=True
        ),
        water_density_kg_m3=require_number(
            t, "water_density_kg_m3", path, pre, default=d.water_density_kg_m3, positive=True
        ),
        assumed_density_kg_m3=require_number(
            t, "assumed_density_kg_m3", path, pre, default=d.assumed_density_kg_m3, positive=True
        ),
        offset_m=(float(offset[0]), float(offset[1]), float(offset[2])),
    )


def _parse_attitude(t: dict[str, Any], path: str | Path) -> AttitudeSensorConfig:
    pre, d = "sensors.attitude", AttitudeSensorConfig()
    check_keys(t, tuple(AttitudeSensorConfig.__dataclass_fields__), path, pre)
    return AttitudeSensorConfig(
        rate_hz=require_number(t, "rate_hz", path, pre, default=d.rate_hz, positive=True),
        latency_s=require_number(t, "latency_s", path, pre, default=d.latency_s, minimum=0.0),
        noise_rad=require_number(t, "noise_rad", path, pre, default=d.noise_rad, minimum=0.0),
        rate_noise_rad_s=require_number(t, "rate_noise_rad_s", path, pre, default=d.rate_noise_rad_s, minimum=0.0),
        gyro_bias_rad_s=require_number(t, "gyro_bias_rad_s", path, pre, default=d.gyro_bias_rad_s, minimum=0.0),
    )


def _parse_position(t: dict[str, Any], path: str | Path) -> PositionSensorConfig:
    pre, d = "sensors.position", PositionSensorConfig()
    check_keys(t, tuple(PositionSensorConfig.__dataclass_fields__), path, pre)
    enabled = t.get("enabled", d.enabled)
    if not isinstance(enabled, bool):
        raise ConfigError(path, f"{pre}.enabled", f"expected true or false, got {enabled!r}")
    rate = require_number(t, "rate_hz", path, pre, default=d.rate_hz, positive=True)
    if rate > 100.0:
        raise ConfigError(path, f"{pre}.rate_hz", f"must be <= 100 Hz (a position fix, not an IMU), got {rate!r}")
    return PositionSensorConfig(
        enabled=enabled,
        rate_hz=rate,
        latency_s=require_number(t, "latency_s", path, pre, default=d.latency_s, minimum=0.0),
        noise_m=require_number(t, "noise_m", path, pre, default=d.noise_m, minimum=0.0),
    )


def _parse_accelerometer(t: dict[str, Any], path: str | Path) -> AccelerometerConfig:
    pre, d = "sensors.accelerometer", AccelerometerConfig()
    check_keys(t, tuple(AccelerometerConfig.__dataclass_fields__), path, pre)
    enabled = t.get("enabled", d.enabled)
    if not isinstance(enabled, bool):
        raise ConfigError(path, f"{pre}.enabled", f"expected true or false, got {enabled!r}")
    bias = require_vector(t, "bias_m_s2", path, pre, length=3, default=d.bias_m_s2)
    offset = require_vector(t, "offset_m", path, pre, length=3, default=d.offset_m)
    for key, vec, bound in (("bias_m_s2", bias, 5.0), ("offset_m", offset, 2.0)):
        for i, x in enumerate(vec.tolist()):
            if abs(x) > bound:
                raise ConfigError(path, f"{pre}.{key}[{i}]", f"must be within +-{bound}, got {x!r}")
    return AccelerometerConfig(
        enabled=enabled,
        rate_hz=require_number(t, "rate_hz", path, pre, default=d.rate_hz, positive=True),
        latency_s=require_number(t, "latency_s", path, pre, default=d.latency_s, minimum=0.0),
        noise_density_m_s2_rt_hz=require_number(
            t, "noise_density_m_s2_rt_hz", path, pre, default=d.noise_density_m_s2_rt_hz, minimum=0.0
        ),
        bias_m_s2=(float(bias[0]), float(bias[1]), float(bias[2])),
        bias_walk_m_s2_rt_s=require_number(
            t, "bias_walk_m_s2_rt_s", path, pre, default=d.bias_walk_m_s2_rt_s, minimum=0.0
        ),
        vibration_m_s2=require_number(t, "vibration_m_s2", path, pre, default=d.vibration_m_s2, minimum=0.0),
        offset_m=(float(offset[0]), float(offset[1]), float(offset[2])),
    )
