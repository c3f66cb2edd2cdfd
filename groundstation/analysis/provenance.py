"""What code flies a run: the package's version, a digest of its sources and shipped files, the libraries.

A run is a function of its job and of the code that flies it. ``code_digest``
names that code: a SHA-256 over every ``.py`` file of ``groundstation``,
``drivers`` and ``sim_vehicle`` and every shipped TOML file (presets,
scenarios, gains), by relative path, so two installs with one digest fly the
same runs. The study's cache keys its entries with it (a run flown by other code
is flown again, never mixed in), and ``fingerprint`` adds what else decides the
floats or the transfer of a run between machines (Python, numpy, the kernels'
backend, Dask), which every worker of a cluster must share with its client
(``cluster.connect``).
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import platform
from pathlib import Path

PACKAGE = "rpd-groundstation"
"""The distribution's name (``pip install rpd-groundstation``)."""

SOURCE_PACKAGES = ("groundstation", "drivers", "sim_vehicle")


def _package_dir(name: str) -> Path:
    module = __import__(name)
    return Path(module.__file__).resolve().parent


@functools.lru_cache(maxsize=1)
def code_digest() -> str:
    """12 hex digits of SHA-256 over the sources and shipped files (module docstring); computed once."""
    from groundstation.config.load import CONFIG_DIR

    roots = [(name, _package_dir(name), "*.py") for name in SOURCE_PACKAGES] + [("config", CONFIG_DIR, "*.toml")]
    h = hashlib.sha256()
    for label, root, pattern in roots:
        for path in sorted(root.rglob(pattern)):
            if "__pycache__" in path.parts:
                continue
            h.update(f"{label}/{path.relative_to(root).as_posix()}\0".encode())
            h.update(path.read_bytes())
            h.update(b"\0")
    return h.hexdigest()[:12]


def package_version() -> str:
    """The installed distribution's version (``source`` when run from a tree that is not installed)."""
    try:
        return importlib.metadata.version(PACKAGE)
    except importlib.metadata.PackageNotFoundError:
        return "source"


def _version(module: str) -> str:
    try:
        return importlib.metadata.version(module)
    except importlib.metadata.PackageNotFoundError:
        return "absent"


@functools.lru_cache(maxsize=1)
def _fingerprint() -> tuple[tuple[str, str], ...]:
    from groundstation.core.jit import BACKEND

    return (
        (PACKAGE, f"{package_version()} (code {code_digest()})"),
        ("python", ".".join(platform.python_version_tuple()[:2])),
        ("numpy", _version("numpy")),
        ("scipy", _version("scipy")),
        ("kernels", BACKEND),
        ("distributed", _version("distributed")),
    )


def fingerprint() -> dict[str, str]:
    """What must be the same on a client and its workers, by name (module docstring)."""
    return dict(_fingerprint())


def fingerprint_digest() -> str:
    """``fingerprint`` in 16 hex digits (sent back with every result a worker computes)."""
    return hashlib.sha256(repr(_fingerprint()).encode()).hexdigest()[:16]
