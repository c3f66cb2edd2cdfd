"""The distribution as a user installs it: a wheel, installed non-editable into a fresh virtual environment.

``make`` installs the project editable, which reads packages and data from the
checkout and so hides a package or data file the wheel lacks (a ``pip install .``
once had no TUI: ``groundstation.tui.widgets`` was missing). Here the wheel is
built, installed with ``--no-deps`` into a new venv (its third-party
dependencies are taken from this environment through a path entry, so no
download is needed beyond the build backend), and exercised from a directory
outside the checkout: both console scripts, the TUI app, and every shipped
preset, scenario and gains file, read from the installed copy. A second venv
installs the wheel as ``pip install`` does, with its core dependencies from the
package index and no extra: the loop, the links and the TUI run there, and the
offline tools name the extra they need.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tomllib
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_of_the_tree_is_in_the_wheel_s_package_list() -> None:
    """Fast check of the same failure: a folder with an ``__init__.py`` that pyproject does not list."""
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for top in ("groundstation", "drivers", "sim_vehicle")
        for p in (ROOT / top).rglob("__init__.py")
    }
    assert found <= listed, f"packages missing from pyproject.toml: {sorted(found - listed)}"
    assert not (ROOT / "config" / "__init__.py").exists(), "config/ is data, not an importable package"


def _run(argv: list[str], cwd: Path, timeout_s: float = 300.0) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    out = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout_s)
    assert out.returncode == 0, f"{' '.join(argv)} failed:\n{out.stdout}\n{out.stderr}"
    return out


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The wheel, built from a clean copy of the checkout (setuptools would reuse a stale build/ of
    the checkout, hiding a missing package)."""
    work = tmp_path_factory.mktemp("wheel")
    src = work / "src"
    shutil.copytree(
        ROOT,
        src,
        ignore=shutil.ignore_patterns(
            ".git", ".venv", "build", "*.egg-info", "out", "runs", "__pycache__", ".pytest_cache"
        ),
    )
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(work / "dist"), str(src)], work)
    return next((work / "dist").glob("rpd_groundstation-*.whl"))


@pytest.fixture(scope="module")
def installed(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh venv with the wheel installed; returns its bin directory."""
    work = tmp_path_factory.mktemp("packaging")
    env_dir = work / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    site = Path(
        _run(
            [str(env_dir / "bin" / "python"), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], work
        ).stdout.strip()
    )
    deps = Path(sysconfig.get_paths()["purelib"])  # numpy, zenoh, textual, ... of this environment
    (site / "zz_test_dependencies.pth").write_text(f"{deps}\n")
    _run(
        [str(env_dir / "bin" / "python"), "-m", "pip", "install", "--no-deps", "--no-index", "--quiet", str(wheel)],
        work,
    )
    return env_dir / "bin"


CHECK = r"""
import json, pathlib, sys
import groundstation, drivers, sim_vehicle
from groundstation.config import load
from groundstation.config.gains import gains_path_for, load_gains
from groundstation.tui.app import GroundStationApp, make_app
from sim_vehicle.scenario import SCENARIOS_DIR, load_scenario
here = pathlib.Path(sys.prefix).resolve()
files = {m.__name__: str(pathlib.Path(m.__file__).resolve()) for m in (groundstation, drivers, sim_vehicle, load)}
assert all(f.startswith(str(here)) for f in files.values()), files
assert str(load.CONFIG_DIR).startswith(str(here)), load.CONFIG_DIR
try:
    import config
    sys.exit(f"a top-level 'config' package was installed: {config}")
except ImportError:
    pass
presets = load.list_vehicles()
vehicles = {name: load.load_vehicle(name) for name in presets}
gains = {name: sorted(load_gains(p, gains_path_for(name))) for name, p in vehicles.items()}
scenarios = sorted(load_scenario(p.stem).name for p in SCENARIOS_DIR.glob("*.toml"))
css = pathlib.Path(sys.modules[GroundStationApp.__module__].__file__).parent / "app.tcss"
assert css.exists(), css
print(json.dumps({"presets": presets, "scenarios": scenarios, "gains": gains, "files": files}))
"""


@pytest.mark.slow
def test_the_installed_wheel_runs_both_commands_the_tui_and_reads_every_shipped_file(
    installed: Path, tmp_path: Path
) -> None:
    assert "embedded default" in _run([str(installed / "groundstation"), "--help"], tmp_path).stdout
    assert "--lockstep" in _run([str(installed / "sim-vehicle"), "--help"], tmp_path).stdout
    for sub in ("run", "tui", "experiment", "study", "study-report", "tune", "tradeoff", "report", "bench"):
        _run([str(installed / "groundstation"), sub, "--help"], tmp_path)
    found = json.loads(_run([str(installed / "python"), "-c", CHECK], tmp_path).stdout)
    shipped = sorted(p.stem for p in (ROOT / "config" / "vehicles").glob("*.toml"))
    assert found["presets"] == shipped
    assert found["scenarios"] == sorted(p.stem for p in (ROOT / "config" / "scenarios").glob("*.toml"))
    from groundstation.control import registry

    assert all(g == sorted(registry.names()) for g in found["gains"].values()), found["gains"]
    assert set(found["gains"]) <= {p.stem for p in (ROOT / "config" / "controllers").glob("*.toml")}


@pytest.fixture(scope="module")
def core_only(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh venv with the wheel and its core dependencies only (``pip install WHEEL``, no extras)."""
    work = tmp_path_factory.mktemp("core-only")
    env_dir = work / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    _run([str(env_dir / "bin" / "python"), "-m", "pip", "install", "--quiet", str(wheel)], work, timeout_s=900.0)
    return env_dir / "bin"


@pytest.mark.slow
def test_without_extras_the_loop_the_links_and_the_tui_run_and_the_study_names_its_extra(
    core_only: Path, tmp_path: Path
) -> None:
    """``pip install`` with no extra: no scipy, cma or matplotlib; ``run --help``, a short headless run of
    simulator + loop and the TUI's import work; ``study`` says which extra to install, in one line, exit 2."""
    python = str(core_only / "python")
    absent = "import importlib.util as u; print([m for m in ('scipy', 'cma', 'matplotlib') if u.find_spec(m)])"
    assert _run([python, "-c", absent], tmp_path).stdout.strip() == "[]"
    assert "--lockstep" in _run([str(core_only / "groundstation"), "run", "--help"], tmp_path).stdout
    run = _run([str(core_only / "groundstation"), "--headless", "--duration", "3"], tmp_path, timeout_s=300.0)
    assert "ARMED" in run.stdout, run.stdout
    _run([python, "-c", "from groundstation.tui.app import GroundStationApp, make_app"], tmp_path)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    study = subprocess.run(
        [str(core_only / "groundstation"), "study"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120
    )
    lines = study.stderr.strip().splitlines()
    assert study.returncode == 2 and len(lines) == 1, study.stderr
    assert "'analysis' extra" in lines[0] and "pip install" in lines[0] and "Traceback" not in study.stderr
