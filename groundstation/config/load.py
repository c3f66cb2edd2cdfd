"""Load and validate TOML configuration; vehicle presets live in config/vehicles/.

Every failure raises ``ConfigError`` naming the file, the key and the reason
(``"PATH: KEY: REASON"``). Keys are dotted TOML paths (``vehicle.mass_kg``,
``thrusters[2].direction``, 0-based); ``(file)`` stands for the whole file.

The generic helpers (``read_toml``, ``check_keys``, ``require_table``,
``require_number``, ``require_vector``, ``require_string``) are meant for the
other loaders (scenarios, controllers) too.

Vehicle file schema (see the presets for annotated examples):

    [vehicle]        name, mass_kg, inertia_kg_m2 (3 = diagonal, or 3x3), cog_m, cob_m,
                     exactly one of displaced_volume_m3 | buoyancy_n | net_buoyancy_n,
                     optional weight_n (default m g), gravity_m_s2 (9.81),
                     water_density_kg_m3 (1000), description,
                     optional max_depth_m (the vehicle's rated depth, m; ``depth_rating_m``)
    [hydrodynamics]  added_mass, linear_damping, quadratic_damping: 6 magnitudes >= 0
    [thruster_model] max_forward_n, max_reverse_n, deadband, time_constant_s,
                     optional exponent (2), description
    [[thrusters]]    name, position_m (body axes from the origin), direction
                     (thrust on the vehicle for a positive command; normalised on load)
    [allocation]     optional: matrix = 6 rows x n thrusters; then [[thrusters]]
                     carry only a name and the geometry is not used
    [control], [gains], [estimator], [link]
                     optional: how the vehicle is flown over its own link (``config.flight``)
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from groundstation.core.model import mass_matrix
from groundstation.core.params import ThrusterParams, VehicleParams


def _shipped_config_dir() -> Path:
    """The shipped TOML files: the wheel's copy (``groundstation/config/data``), else the checkout's ``config/``."""
    here = Path(__file__).resolve().parent
    installed = here / "data"
    return installed if installed.is_dir() else here.parents[1] / "config"


CONFIG_DIR = _shipped_config_dir()
"""Where the shipped presets, scenarios and gains files are (data, not a Python package)."""
VEHICLES_DIR = CONFIG_DIR / "vehicles"
FILE_KEY = "(file)"
_NO_DEFAULT: Any = object()


class ConfigError(ValueError):
    """A configuration file is unreadable or invalid.

    Attributes:
        path: the file, as given.
        key: dotted key inside the file, or ``(file)``.
        reason: what is wrong, in words.
    """

    def __init__(self, path: str | Path, key: str, reason: str) -> None:
        self.path = str(path)
        self.key = key
        self.reason = reason
        super().__init__(f"{self.path}: {key}: {reason}")


# --------------------------------------------------------------------------- generic helpers


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file.

    Raises:
        ConfigError: if the file is missing, unreadable or not valid TOML.
    """
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(path, FILE_KEY, "no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, FILE_KEY, f"not valid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(path, FILE_KEY, f"cannot read: {exc}") from None


def read_toml_extending(
    path: Path,
    resolve: Any,
    concat_keys: tuple[str, ...] = (),
    exclusive_groups: tuple[tuple[str, tuple[str, ...]], ...] = (),
    _seen: tuple[Path, ...] = (),
) -> dict[str, Any]:
    """Read a TOML file whose optional ``extends = "NAME|PATH"`` names a base file read first.

    The base is merged under the file: tables key by key, arrays and values
    replaced, except the arrays of ``concat_keys`` (top level), which are
    concatenated. ``exclusive_groups`` lists (table, keys) of which a file gives
    at most one: when the file gives one, the base's others are dropped (e.g.
    a vehicle overlay's ``net_buoyancy_n`` replaces the base's ``displaced_volume_m3``).

    Args:
        path: the file.
        resolve: maps an ``extends`` value to a path (a preset name or a path);
            a relative path is taken relative to the including file.

    Raises:
        ConfigError: unreadable file, bad ``extends`` value, or a circular chain.
    """
    raw = read_toml(path)
    base = raw.get("extends")
    if base is None:
        return raw
    if not isinstance(base, str) or not base.strip():
        raise ConfigError(path, "extends", f"expected a preset name or path, got {base!r}")
    base_path = Path(resolve(base))
    if not base_path.is_absolute():
        base_path = path.parent / base_path  # a relative path is relative to the including file
    if base_path.resolve() in _seen or base_path.resolve() == path.resolve():
        raise ConfigError(path, "extends", f"circular extends through {base_path}")
    base_doc = read_toml_extending(base_path, resolve, concat_keys, exclusive_groups, (*_seen, path.resolve()))
    for table, keys in exclusive_groups:
        if any(k in raw.get(table, {}) for k in keys) and isinstance(base_doc.get(table), dict):
            base_doc[table] = {k: v for k, v in base_doc[table].items() if k not in keys}
    merged = _merge_tables(base_doc, raw, concat_keys)
    merged.pop("extends", None)
    return merged


def _merge_tables(base: dict[str, Any], over: dict[str, Any], concat_keys: tuple[str, ...]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        if key in concat_keys and isinstance(value, list):
            out[key] = [*base.get(key, []), *value]
        elif isinstance(value, dict) and isinstance(base.get(key), dict):
            out[key] = _merge_tables(base[key], value, ())
        else:
            out[key] = value
    return out


def check_keys(
    table: Mapping[str, Any],
    allowed: Iterable[str],
    path: str | Path,
    prefix: str = "",
    required: Iterable[str] = (),
) -> None:
    """Reject keys of ``table`` not in ``allowed`` and report missing ``required`` ones."""
    allowed_set = set(allowed)
    for key in table:
        if key not in allowed_set:
            raise ConfigError(path, _join(prefix, key), f"unknown key (allowed: {', '.join(sorted(allowed_set))})")
    for key in required:
        if key not in table:
            raise ConfigError(path, _join(prefix, key), "missing required key")


def require_table(table: Mapping[str, Any], key: str, path: str | Path, prefix: str = "") -> dict[str, Any]:
    """The sub-table ``table[key]``; missing or not a table is an error."""
    if key not in table:
        raise ConfigError(path, _join(prefix, key), "missing required table")
    value = table[key]
    if not isinstance(value, dict):
        raise ConfigError(path, _join(prefix, key), f"expected a table, got {type(value).__name__}")
    return value


def _as_number(value: Any, path: str | Path, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(path, key, f"expected a number, got {type(value).__name__} {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise ConfigError(path, key, f"must be finite, got {value!r}")
    return x


def _check_bounds(x: float, path: str | Path, key: str, minimum: float | None, positive: bool) -> None:
    if positive and not x > 0.0:
        raise ConfigError(path, key, f"must be > 0, got {x!r}")
    if minimum is not None and x < minimum:
        raise ConfigError(path, key, f"must be >= {minimum!r}, got {x!r}")


def require_number(
    table: Mapping[str, Any],
    key: str,
    path: str | Path,
    prefix: str = "",
    *,
    default: float = _NO_DEFAULT,
    minimum: float | None = None,
    positive: bool = False,
) -> float:
    """A finite number (int or float, not bool) at ``table[key]``, optionally bounded.

    Args:
        default: value when the key is absent; without it the key is required.
        minimum: inclusive lower bound.
        positive: require > 0.
    """
    full = _join(prefix, key)
    if key not in table:
        if default is _NO_DEFAULT:
            raise ConfigError(path, full, "missing required key")
        return float(default)
    x = _as_number(table[key], path, full)
    _check_bounds(x, path, full, minimum, positive)
    return x


def require_vector(
    table: Mapping[str, Any],
    key: str,
    path: str | Path,
    prefix: str = "",
    *,
    length: int | Iterable[int],
    default: Iterable[float] | None = None,
    minimum: float | None = None,
) -> NDArray[np.float64]:
    """A list of finite numbers of the given length (or one of several lengths)."""
    full = _join(prefix, key)
    if key not in table:
        if default is None:
            raise ConfigError(path, full, "missing required key")
        return np.array(list(default), dtype=np.float64)
    value = table[key]
    lengths = (length,) if isinstance(length, int) else tuple(length)
    if not isinstance(value, list):
        raise ConfigError(
            path, full, f"expected a list of {' or '.join(map(str, lengths))} numbers, got {type(value).__name__}"
        )
    if len(value) not in lengths:
        raise ConfigError(path, full, f"expected {' or '.join(map(str, lengths))} numbers, got {len(value)}")
    out = np.array([_as_number(v, path, f"{full}[{i}]") for i, v in enumerate(value)])
    for i, x in enumerate(out.tolist()):
        _check_bounds(x, path, f"{full}[{i}]", minimum, positive=False)
    return out


def require_matrix(
    table: Mapping[str, Any],
    key: str,
    path: str | Path,
    prefix: str = "",
    *,
    shape: tuple[int, int],
    hint: str = "",
) -> NDArray[np.float64]:
    """A list of ``shape[0]`` lists of ``shape[1]`` finite numbers; ``hint`` explains the shape."""
    full = _join(prefix, key)
    if key not in table:
        raise ConfigError(path, full, "missing required key")
    rows = table[key]
    if not isinstance(rows, list) or len(rows) != shape[0] or not all(isinstance(r, list) for r in rows):
        got = f"{len(rows)} entries" if isinstance(rows, list) else type(rows).__name__
        raise ConfigError(path, full, f"expected {shape[0]} rows of {shape[1]} numbers{hint}, got {got}")
    for i, row in enumerate(rows):
        if len(row) != shape[1]:
            raise ConfigError(path, f"{full}[{i}]", f"expected {shape[1]} numbers{hint}, got {len(row)}")
    return np.array(
        [[_as_number(v, path, f"{full}[{i}][{j}]") for j, v in enumerate(row)] for i, row in enumerate(rows)]
    )


def require_string(
    table: Mapping[str, Any], key: str, path: str | Path, prefix: str = "", *, default: str | None = None
) -> str:
    """A non-empty string at ``table[key]``."""
    full = _join(prefix, key)
    if key not in table:
        if default is None:
            raise ConfigError(path, full, "missing required key")
        return default
    value = table[key]
    if not isinstance(value, str) or not value.strip():
        raise ConfigError(path, full, f"expected a non-empty string, got {value!r}")
    return value


# --------------------------------------------------------------------------- vehicle files

_VEHICLE_KEYS = (
    "name",
    "description",
    "mass_kg",
    "weight_n",
    "gravity_m_s2",
    "water_density_kg_m3",
    "displaced_volume_m3",
    "buoyancy_n",
    "net_buoyancy_n",
    "inertia_kg_m2",
    "cog_m",
    "cob_m",
    "max_depth_m",
)
_BUOYANCY_KEYS = ("displaced_volume_m3", "buoyancy_n", "net_buoyancy_n")
_HYDRO_KEYS = ("added_mass", "linear_damping", "quadratic_damping")
_THRUSTER_MODEL_KEYS = ("description", "max_forward_n", "max_reverse_n", "deadband", "time_constant_s", "exponent")
_TOP_KEYS = (
    "vehicle",
    "hydrodynamics",
    "thruster_model",
    "thrusters",
    "allocation",
    "identification",
    "commission",
    "ardusub",
    "control",
    "gains",
    "estimator",
    "link",
    "reference",
)
"""Top-level tables of a vehicle file; ``[control]``, ``[gains]``, ``[estimator]`` and ``[link]`` (how the
vehicle is flown over its own link) are read by ``config.flight``, ``[ardusub]`` by ``runtime.ardusub_setup``,
``[reference]`` (the limits of a depth change) by ``config.reference``, ``[identification]`` and
``[commission]`` are provenance."""
HEAVE_TOLERANCE = 1e-6


def vehicle_ref(name_or_path: str) -> Path:
    """An ``extends`` value: a preset name, else a path (not checked here)."""
    return VEHICLES_DIR / f"{name_or_path}.toml" if name_or_path in list_vehicles() else Path(name_or_path)


def list_vehicles() -> list[str]:
    """Names of the vehicle presets shipped in config/vehicles/."""
    return sorted(p.stem for p in VEHICLES_DIR.glob("*.toml"))


def vehicle_path(name_or_path: str | Path) -> Path:
    """The preset file for a preset name, else ``name_or_path`` as a path."""
    text = str(name_or_path)
    if text in list_vehicles():
        return VEHICLES_DIR / f"{text}.toml"
    path = Path(text)
    if not path.exists():
        raise ConfigError(text, FILE_KEY, f"no such file or vehicle preset (presets: {', '.join(list_vehicles())})")
    return path


def load_vehicle(name_or_path: str | Path) -> VehicleParams:
    """Load and validate a vehicle: a preset name (see ``list_vehicles``) or a TOML path.

    A file may start with ``extends = "PRESET|PATH"`` and give only what differs
    (an overlay, as ``groundstation identify`` writes): see ``read_toml_extending``.
    An ``[identification]`` table (provenance of identified numbers) is kept as
    documentation and not interpreted.

    Raises:
        ConfigError: naming the file, the key and the reason.
    """
    path = vehicle_path(name_or_path)
    doc = read_toml_extending(path, vehicle_ref, exclusive_groups=(("vehicle", _BUOYANCY_KEYS),))
    check_keys(doc, _TOP_KEYS, path, required=("vehicle", "hydrodynamics", "thruster_model", "thrusters"))
    vehicle = require_table(doc, "vehicle", path)
    hydro = require_table(doc, "hydrodynamics", path)
    check_keys(vehicle, _VEHICLE_KEYS, path, "vehicle")
    check_keys(hydro, _HYDRO_KEYS, path, "hydrodynamics", required=_HYDRO_KEYS)
    mass_kg = require_number(vehicle, "mass_kg", path, "vehicle", positive=True)
    require_number(vehicle, "max_depth_m", path, "vehicle", default=math.inf, positive=True)
    weight_n, buoyancy_n = _hydrostatics(vehicle, mass_kg, path)
    names, allocation = _thrusters(doc, path)
    params = VehicleParams(
        name=require_string(vehicle, "name", path, "vehicle"),
        mass_kg=mass_kg,
        weight_n=weight_n,
        buoyancy_n=buoyancy_n,
        inertia_kg_m2=_inertia(vehicle, path),
        cog_m=require_vector(vehicle, "cog_m", path, "vehicle", length=3),
        cob_m=require_vector(vehicle, "cob_m", path, "vehicle", length=3),
        **{key: require_vector(hydro, key, path, "hydrodynamics", length=6, minimum=0.0) for key in _HYDRO_KEYS},
        allocation=allocation,
        thruster=_thruster_model(doc, path),
        thruster_names=names,
    )
    _check_mass_matrix(params, path)
    return params


def depth_rating_m(name_or_path: str | Path) -> float:
    """The vehicle's rated depth ``[vehicle] max_depth_m`` (through ``extends``), m; inf if the preset has none."""
    path = vehicle_path(name_or_path)
    doc = read_toml_extending(path, vehicle_ref, exclusive_groups=(("vehicle", _BUOYANCY_KEYS),))
    vehicle = doc.get("vehicle", {})
    return require_number(vehicle, "max_depth_m", path, "vehicle", default=math.inf, positive=True)


def _hydrostatics(vehicle: Mapping[str, Any], mass_kg: float, path: Path) -> tuple[float, float]:
    """(W, B) in N from mass, optional weight and one buoyancy specification."""
    g = require_number(vehicle, "gravity_m_s2", path, "vehicle", default=9.81, positive=True)
    rho = require_number(vehicle, "water_density_kg_m3", path, "vehicle", default=1000.0, positive=True)
    weight_n = require_number(vehicle, "weight_n", path, "vehicle", default=mass_kg * g, positive=True)
    given = [k for k in _BUOYANCY_KEYS if k in vehicle]
    if len(given) != 1:
        key = "vehicle." + (given[1] if len(given) > 1 else _BUOYANCY_KEYS[0])
        raise ConfigError(path, key, f"give exactly one of {', '.join(_BUOYANCY_KEYS)} (got {len(given)})")
    if given[0] == "displaced_volume_m3":
        return weight_n, rho * g * require_number(vehicle, given[0], path, "vehicle", positive=True)
    if given[0] == "buoyancy_n":
        return weight_n, require_number(vehicle, given[0], path, "vehicle", positive=True)
    return weight_n, weight_n + require_number(vehicle, given[0], path, "vehicle")


def _inertia(vehicle: Mapping[str, Any], path: Path) -> NDArray[np.float64]:
    value = vehicle.get("inertia_kg_m2")
    if isinstance(value, list) and value and all(isinstance(row, list) for row in value):
        return require_matrix(vehicle, "inertia_kg_m2", path, "vehicle", shape=(3, 3))
    return np.diag(require_vector(vehicle, "inertia_kg_m2", path, "vehicle", length=3))


def _thruster_model(doc: Mapping[str, Any], path: Path) -> ThrusterParams:
    table = require_table(doc, "thruster_model", path)
    pre = "thruster_model"
    check_keys(table, _THRUSTER_MODEL_KEYS, path, pre)
    deadband = require_number(table, "deadband", path, pre, minimum=0.0)
    if deadband >= 1.0:
        raise ConfigError(path, f"{pre}.deadband", f"must be < 1 (normalised command), got {deadband!r}")
    return ThrusterParams(
        max_forward_n=require_number(table, "max_forward_n", path, pre, positive=True),
        max_reverse_n=require_number(table, "max_reverse_n", path, pre, positive=True),
        deadband=deadband,
        time_constant_s=require_number(table, "time_constant_s", path, pre, minimum=0.0),
        exponent=require_number(table, "exponent", path, pre, default=2.0, positive=True),
    )


def _thrusters(doc: Mapping[str, Any], path: Path) -> tuple[tuple[str, ...], NDArray[np.float64]]:
    """Thruster names and the (6, n) allocation, from geometry or an explicit matrix."""
    entries = doc["thrusters"]
    if not isinstance(entries, list) or not entries or not all(isinstance(e, dict) for e in entries):
        raise ConfigError(path, "thrusters", "expected one or more [[thrusters]] tables")
    explicit = "allocation" in doc
    allowed = ("name",) if explicit else ("name", "position_m", "direction")
    names: list[str] = []
    columns: list[NDArray[np.float64]] = []
    for i, entry in enumerate(entries):
        pre = f"thrusters[{i}]"
        check_keys(entry, allowed, path, pre, required=allowed)
        name = require_string(entry, "name", path, pre)
        if name in names:
            raise ConfigError(path, f"{pre}.name", f"duplicate thruster name {name!r}")
        names.append(name)
        if not explicit:
            columns.append(_geometry_column(entry, path, pre))
    if explicit:
        table = require_table(doc, "allocation", path)
        check_keys(table, ("matrix",), path, "allocation", required=("matrix",))
        hint = f" (6 wrench rows x {len(names)} columns, one per [[thrusters]] entry)"
        allocation = require_matrix(table, "matrix", path, "allocation", shape=(6, len(names)), hint=hint)
        key = "allocation.matrix"
    else:
        allocation, key = np.column_stack(columns), "thrusters"
    _check_heave(allocation, path, key)
    return tuple(names), allocation


def _geometry_column(entry: Mapping[str, Any], path: Path, prefix: str) -> NDArray[np.float64]:
    """[direction; position x direction]: the body wrench of 1 N from this thruster."""
    position = require_vector(entry, "position_m", path, prefix, length=3)
    direction = require_vector(entry, "direction", path, prefix, length=3)
    norm = float(np.linalg.norm(direction))
    if norm < 1e-9:
        raise ConfigError(path, f"{prefix}.direction", "must be a non-zero vector")
    direction = direction / norm
    return np.concatenate([direction, np.cross(position, direction)])


def _check_heave(allocation: NDArray[np.float64], path: Path, key: str) -> None:
    """The allocation must be able to produce a pure heave force (the depth axis)."""
    if np.all(np.abs(allocation[2]) < HEAVE_TOLERANCE):
        raise ConfigError(path, key, "allocation cannot produce heave: row 2 (Z force) is all zero")
    heave = np.zeros(6)
    heave[2] = 1.0
    forces, *_ = np.linalg.lstsq(allocation, heave, rcond=None)
    residual = float(np.linalg.norm(allocation @ forces - heave))
    if residual > HEAVE_TOLERANCE:
        raise ConfigError(
            path,
            key,
            f"allocation cannot produce a pure heave force without other "
            f"wrench components (rank-deficient for heave, residual {residual:.3g})",
        )


def _check_mass_matrix(params: VehicleParams, path: Path) -> None:
    """M = M_RB + M_A must be symmetric positive-definite (docs/design.md §2)."""
    inertia = params.inertia_kg_m2
    if not np.allclose(inertia, inertia.T, rtol=0.0, atol=1e-12):
        raise ConfigError(path, "vehicle.inertia_kg_m2", "inertia tensor is not symmetric")
    eigenvalues = np.linalg.eigvalsh(mass_matrix(params))
    if not np.all(eigenvalues > 0.0):
        key = "vehicle.inertia_kg_m2" if np.any(np.linalg.eigvalsh(inertia) <= 0.0) else "hydrodynamics.added_mass"
        raise ConfigError(
            path,
            key,
            f"mass matrix M = M_RB + M_A is not positive-definite (smallest eigenvalue {eigenvalues.min():.3g})",
        )
