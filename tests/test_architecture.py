"""The architecture, checked: imports go one way between the layers, no module circle, pure math loads no I/O.

Layers (docs, "Architecture"), each importing only those it lists (and itself):

    groundstation.core      physics and data                          -> nothing of the project
    groundstation.control   laws, estimation, reference, allocation   -> core
    groundstation.config    reads the TOML files of config/           -> core, control
    drivers                 vehicle links                             -> core
    sim_vehicle             the simulated vehicle                     -> core, config, drivers
    groundstation.logs      the tick record, log writers and readers  -> core, control, drivers
    groundstation.runtime   the loop process                          -> core, control, config, drivers, logs
    groundstation.client    the loop's client (scripts, TUI, tools)   -> core, drivers
    groundstation.tui       the operator console                      -> core, control, drivers, client
    groundstation.cli.values  argument value types (argparse type=)   -> core, control, config, drivers
    groundstation.launch    starting processes                        -> core, config, drivers, client, tui, cli.values
    groundstation.foxglove  live status and layouts for Foxglove      -> core, drivers, client, logs
    groundstation.analysis  scored runs, metrics, statistics, figures -> the loop's layers, sim_vehicle, launch
    groundstation.firmware  the real ArduSub firmware rigged          -> the loop's layers, sim_vehicle, analysis
    groundstation.identify  identification and calibration            -> as firmware, and firmware
    groundstation.bench     performance figures beside anchors        -> as analysis, and analysis
    groundstation.study     experiment, study, tuning, trade-off      -> as analysis, and analysis
    groundstation.commission  an ArduSub vehicle measured, tuned, verified -> as identify, and identify, study
    groundstation.cli       the command line                          -> anything

The offline tools (analysis and above) may use the loop's layers and ``cli.values`` (each
command's ``add_arguments`` may use the value types); nothing
below them imports them, and none of them imports the TUI but through
``launch``.

The static part reads every ``import`` of every module (also inside functions
and under TYPE_CHECKING: a deferred import is still a dependency). Static
checks cannot see what an import loads at run time, so the pure modules are
also imported in a fresh interpreter and ``sys.modules`` is inspected
(harlequin's test_import_hygiene idea).
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("groundstation", "drivers", "sim_vehicle")

LOOP = {
    "groundstation.core",
    "groundstation.control",
    "groundstation.config",
    "drivers",
    "groundstation.logs",
    "groundstation.runtime",
    "groundstation.client",
}
VALUES = "groundstation.cli.values"
OFFLINE = LOOP | {"sim_vehicle", "groundstation.launch", VALUES}
ALLOWED: dict[str, set[str]] = {
    "groundstation.core": set(),
    "groundstation.control": {"groundstation.core"},
    "groundstation.config": {"groundstation.core", "groundstation.control"},
    "drivers": {"groundstation.core"},
    "sim_vehicle": {"groundstation.core", "groundstation.config", "drivers"},
    "groundstation.logs": {"groundstation.core", "groundstation.control", "drivers"},
    "groundstation.runtime": {
        "groundstation.core",
        "groundstation.control",
        "groundstation.config",
        "drivers",
        "groundstation.logs",
    },
    "groundstation.client": {"groundstation.core", "drivers"},
    "groundstation.tui": {"groundstation.core", "groundstation.control", "drivers", "groundstation.client"},
    VALUES: {"groundstation.core", "groundstation.control", "groundstation.config", "drivers"},
    "groundstation.launch": {
        "groundstation.core",
        "groundstation.config",
        "drivers",
        "groundstation.client",
        "groundstation.tui",
        VALUES,
    },
    "groundstation.foxglove": {"groundstation.core", "drivers", "groundstation.client", "groundstation.logs"},
    "groundstation.analysis": OFFLINE,
    "groundstation.firmware": OFFLINE | {"groundstation.analysis"},
    "groundstation.identify": OFFLINE | {"groundstation.analysis", "groundstation.firmware"},
    "groundstation.bench": OFFLINE | {"groundstation.analysis"},
    "groundstation.study": OFFLINE | {"groundstation.analysis"},
    "groundstation.commission": OFFLINE
    | {"groundstation.analysis", "groundstation.firmware", "groundstation.identify", "groundstation.study"},
}
ALL = set(ALLOWED)
ALLOWED["groundstation.cli"] = ALL

FORBIDDEN_LIBRARIES = ("zenoh", "pymavlink", "textual", "matplotlib")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


MODULES = _modules()


def _resolve(name: str) -> str | None:
    """The project module ``name`` refers to (a module, else its package), or None if not ours."""
    while name:
        if name in MODULES:
            return name
        name = name.rpartition(".")[0]
    return None


def _imports(path: Path) -> set[str]:
    """Every project module ``path`` imports, anywhere in the file."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        out.update(m for m in map(_resolve, names) if m is not None)
    return out


GRAPH = {name: _imports(path) - {name} for name, path in MODULES.items()}


def _layer(module: str) -> str | None:
    """The layer of a module: the longest key of ALLOWED it lies in."""
    hits = [k for k in ALLOWED if module == k or module.startswith(k + ".")]
    return max(hits, key=len) if hits else None


def test_every_module_belongs_to_a_layer() -> None:
    loose = [m for m in MODULES if _layer(m) is None and m not in ("groundstation",)]
    assert not loose, f"modules outside every layer of the README: {loose}"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_go_one_way_between_layers(module: str) -> None:
    own = _layer(module)
    if own is None:
        return
    wrong = sorted(
        f"{module} -> {dep}"
        for dep in GRAPH[module]
        if (dep_layer := _layer(dep)) not in (own, None) and dep_layer not in ALLOWED[own]
    )
    assert not wrong, f"imports against the layering ({own} may import {sorted(ALLOWED[own])}): {wrong}"


def test_no_module_imports_itself_through_others() -> None:
    """No import circle (Tarjan's strongly connected components of the module graph)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in GRAPH[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * len(GRAPH)))
    for v in sorted(GRAPH):
        if v not in index:
            visit(v)
    assert not circles, f"import circles: {circles}"


def test_the_checker_sees_a_wrong_way_import(tmp_path: Path) -> None:
    """The static check itself: a core module that imported the runtime would be caught."""
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from groundstation.runtime.loop import ControlLoop\n    return ControlLoop\n")
    assert _imports(bad) == {"groundstation.runtime.loop"}
    assert _layer("groundstation.runtime.loop") not in ALLOWED[_layer("groundstation.core.model") or ""]


PURE = sorted(
    m for m in MODULES if _layer(m) in ("groundstation.core", "groundstation.control", "groundstation.config")
) + [
    "drivers.zenoh.wire",
    "drivers.mavlink.codec",
    "drivers.ardusub.mixing",
    "drivers.mavlink.output",
    "drivers.mavlink.telemetry",
    "drivers.mavlink.signing",
    "drivers.mavlink.tlog",
    "drivers.mavlink.streams",
    "groundstation.runtime.safety",
    "groundstation.logs.tick_record",
    "groundstation.analysis.metrics",
    "sim_vehicle.simulation",
    "sim_vehicle.inproc",
]


def _loaded_after_import(module: str) -> set[str]:
    code = f"import sys, {module}; print('\\n'.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    return {m.split(".")[0] for m in out.stdout.split()}


@pytest.mark.parametrize("module", PURE)
def test_pure_module_loads_no_io_library(module: str) -> None:
    loaded = _loaded_after_import(module)
    assert not loaded & set(FORBIDDEN_LIBRARIES), f"{module} pulls in {sorted(loaded & set(FORBIDDEN_LIBRARIES))}"


def test_control_loop_does_not_load_the_tui() -> None:
    loaded = _loaded_after_import("groundstation.runtime.loop")
    assert "textual" not in loaded and "matplotlib" not in loaded


PYMAVLINK_MODULE = "drivers.mavlink.connection"
"""The one module that imports pymavlink; the rest of the project goes through its names."""


def _third_party_imports(path: Path) -> set[str]:
    """The top-level names of every ``import`` in ``path`` (anywhere in the file)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module.split(".")[0])
    return out


def test_one_module_imports_pymavlink() -> None:
    files = [p for pkg in (*PACKAGES, "tests") for p in sorted((ROOT / pkg).rglob("*.py"))]
    importers = sorted(
        str(p.relative_to(ROOT))
        for p in files
        if "pymavlink" in _third_party_imports(p) and _module_name(p) != PYMAVLINK_MODULE
    )
    assert not importers, (
        f"pymavlink imported outside {PYMAVLINK_MODULE} (use its A, mavutil(), mavlink_connection): {importers}"
    )


def test_importing_the_links_changes_no_environment_and_loads_no_mavutil() -> None:
    """No import-time side effect: ``os.environ`` as it was, pymavlink's ``mavutil`` not loaded until a connection;
    the connection, once made, speaks MAVLink 2."""
    modules = sorted(
        m
        for m in MODULES
        if m.startswith(("drivers", "sim_vehicle.mavlink_face")) or m.startswith("groundstation.logs.tlog")
    )
    code = (
        "import os, sys\n"
        "before = dict(os.environ)\n"
        f"for m in {modules!r}: __import__(m)\n"
        "changed = sorted(k for k in set(before) | set(os.environ) if before.get(k) != os.environ.get(k))\n"
        "print('changed', changed)\n"
        "print('mavutil', 'pymavlink.mavutil' in sys.modules)\n"
        "from drivers.mavlink.connection import mavlink_connection\n"
        "conn = mavlink_connection('udpin:127.0.0.1:0')\n"
        "print('wire', conn.WIRE_PROTOCOL_VERSION, conn.mav.__module__)\n"
        "conn.close()\n"
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAVLINK")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env)
    assert out.returncode == 0, out.stderr
    assert "changed []" in out.stdout, out.stdout
    assert "mavutil False" in out.stdout, out.stdout
    assert "wire 2.0 pymavlink.dialects.v20.ardupilotmega" in out.stdout, out.stdout
