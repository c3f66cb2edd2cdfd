"""Optional compilation of the float kernels with numba (the ``[fast]`` extra), else plain Python.

``@jit`` marks a function written in the subset of Python that both CPython
and numba's ``nopython`` mode run the same way (floats, ints, bools, tuples,
``math``, ``for`` over ``range``; no lists, no numpy scalars, no keywords).
With numba installed and ``GROUNDSTATION_JIT`` not ``0``, the first call
imports numba, compiles the function (``numba.njit(cache=True)``, kept on
disk under ``~/.cache/rpd-groundstation/numba-<digest of the kernels' source>``
unless ``NUMBA_CACHE_DIR`` is set, so later processes load it in ~0.3 s) and
every later call runs the
compiled code; otherwise the function runs as written. So there is one
implementation of each equation: the source under the decorator is what runs,
compiled or interpreted, and ``python_function`` gives the interpreted one for
comparisons. ``@jittable`` marks a small helper that Python callers keep
calling as plain Python (no dispatch cost, e.g. from the controller's tick)
and that compiled kernels can call too (numba's ``register_jitable``).

Compiled and interpreted results are the same IEEE operations in the same
order (no fast-math, the same libm sin and cos): on this machine (x86-64,
numba 0.68) they are equal bit for bit over every shipped scenario; the tests
allow 1e-9 for other platforms. Processes that never call a
``@jit`` kernel (the TUI) never import numba (~1 s and ~110 MB); the control
loop calls its kernels once when it is built (``ControlLoop._warm_up``), so the
compile or the cache load happens before its first tick.

Kernels: the simulator's stepping (``sim_vehicle.stepping``) and the control
tick's stages: ``control.allocation.allocate_into``, ``control.laws.rpd_law.law_kernel``
(PD and RPD on both model views), ``control.laws.pid_depth.pid_kernel``,
``control.laws.adrc.adrc_kernel``, ``control.estimation.depth_rate.diff_kernel``.
Each takes its constants and its state as flat float arrays (tuples or lists
when interpreted) and updates the state in place or returns floats, so one
call per stage and tick crosses into compiled code.

Settings:
    GROUNDSTATION_JIT=0: never compile (the pure-Python path, as without numba).
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import importlib.util
import os
import tempfile
import threading
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

ENV = "GROUNDSTATION_JIT"


def _available() -> bool:
    if os.environ.get(ENV, "1").strip() == "0":
        return False
    try:
        return importlib.util.find_spec("numba") is not None
    except (ImportError, ValueError, AttributeError):  # e.g. sys.modules["numba"] = None
        return False


ENABLED: bool = _available()
"""True when ``@jit`` kernels are compiled (numba installed and not switched off)."""


def _backend() -> str:
    if not ENABLED:
        return "python"
    try:
        return f"numba {importlib.metadata.version('numba')}"
    except importlib.metadata.PackageNotFoundError:
        return "numba"


BACKEND: str = _backend()
"""What runs the kernels: ``numba X.Y`` or ``python`` (``python`` too if importing numba fails)."""

_PENDING: list[Callable[..., Any]] = []
_SOURCES: set[str] = set()
"""Files defining ``@jit`` / ``@jittable`` functions: their contents key the on-disk cache (``_cache_dir``)."""
_LOCK = threading.RLock()
_numba: Any = None


def _load() -> Any:
    """Import numba once and register the ``@jittable`` helpers with it (None if it cannot be imported)."""
    global _numba, BACKEND
    with _LOCK:
        if _numba is None:
            try:
                import numba
                from numba.extending import register_jitable
            except Exception as err:  # an installed but broken numba: run as Python, say why
                warnings.warn(f"numba did not import ({err}); the simulator runs as pure Python", stacklevel=3)
                BACKEND = "python"
                return None

            for fn in _PENDING:
                register_jitable(fn)
            _PENDING.clear()
            if not os.environ.get("NUMBA_CACHE_DIR"):
                numba.config.CACHE_DIR = _cache_dir()
            _numba = numba
        return _numba


def _cache_dir() -> str:
    """Where compiled kernels are kept: a folder named by a digest of every kernel source file.

    numba's own cache checks only the timestamp of the compiled function's file, not of the
    functions it calls in other files (``model.py`` under ``stepping.integrate``): keyed by
    all of them, an edit anywhere compiles afresh instead of loading stale code.
    """
    digest = hashlib.sha256()
    for path in sorted(_SOURCES):
        try:
            digest.update(path.encode() + b"\0" + Path(path).read_bytes())
        except OSError:
            digest.update(path.encode())
    roots = []
    try:
        roots.append(Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "rpd-groundstation")
    except RuntimeError:  # no home directory
        pass
    roots.append(Path(tempfile.gettempdir()) / f"rpd-groundstation-{getattr(os, 'getuid', lambda: 0)()}")
    for root in roots:
        folder = root / f"numba-{digest.hexdigest()[:16]}"
        try:
            folder.mkdir(parents=True, exist_ok=True)
            return str(folder)
        except OSError:
            continue
    return ""


class _Kernel:
    """A ``@jit`` function: compiled on its first call (see the module docstring)."""

    def __init__(self, fn: Callable[..., Any]) -> None:
        _SOURCES.add(fn.__code__.co_filename)
        self.py_func = fn
        self._compiled: Any = None
        functools.update_wrapper(self, fn)

    def __call__(self, *args: Any) -> Any:
        compiled = self._compiled
        if compiled is None:
            compiled = self.dispatcher()
        return compiled(*args)

    def dispatcher(self) -> Any:
        """The numba dispatcher (made on first use; the ``@jit`` kernels it calls are made first).

        numba types a global by its value, so each kernel this one calls through a
        module global is replaced in that namespace by its dispatcher.
        """
        with _LOCK:
            if self._compiled is None:
                numba = _load()
                if numba is None:
                    self._compiled = self.py_func
                    return self._compiled
                names = self.py_func.__globals__
                for name in self.py_func.__code__.co_names:
                    dep = names.get(name)
                    if isinstance(dep, _Kernel):
                        names[name] = dep.dispatcher()
                try:
                    self._compiled = numba.njit(cache=True, nogil=True)(self.py_func)
                except RuntimeError:  # no writable cache location (read-only install and home): compile per process
                    self._compiled = numba.njit(cache=False, nogil=True)(self.py_func)
                if names.get(self.py_func.__name__) is self:
                    # Python callers in the kernel's own module (the control tick's stages) call the
                    # dispatcher directly from now on, without this wrapper's extra call (~0.15 us).
                    names[self.py_func.__name__] = self._compiled
            return self._compiled


def jit(fn: F) -> F:
    """Compile ``fn`` with numba on its first call when enabled (module docstring), else return it unchanged."""
    if not ENABLED:
        return fn
    return _Kernel(fn)  # type: ignore[return-value]


def jittable(fn: F) -> F:
    """``fn`` unchanged for Python callers, and callable from ``@jit`` kernels when compiling."""
    if ENABLED:
        with _LOCK:
            _SOURCES.add(fn.__code__.co_filename)
            if _numba is None:
                _PENDING.append(fn)
            else:
                from numba.extending import register_jitable

                register_jitable(fn)
    return fn


def python_function(fn: Callable[..., Any]) -> Callable[..., Any]:
    """The interpreted function behind ``fn`` (``fn`` itself when it is not compiled)."""
    return getattr(fn, "py_func", fn)
