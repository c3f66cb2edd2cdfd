"""Optional compilation of the float kernels with numba (the ``[fast]`` extra), else plain Python.

``@jit`` marks a function written in the subset of Python that both CPython
and numba's ``nopython`` mode run the same way (floats, ints, bools, tuples,
``math``, ``for`` over ``range``; no lists, no numpy scalars, no keywords).
With numba installed and ``GROUNDSTATION_JIT`` not ``0``, the first call
imports numba, compiles the function (``numba.njit(cache=True)``, kept on
disk, so later processes load it in ~0.1 s) and every later call runs the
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
``@jit`` kernel (the TUI, a loop on a real vehicle) never import numba (~1 s
and ~110 MB).

Settings:
    GROUNDSTATION_JIT=0: never compile (the pure-Python path, as without numba).
"""

from __future__ import annotations

import functools
import importlib.metadata
import importlib.util
import os
import threading
import warnings
from collections.abc import Callable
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
            _numba = numba
        return _numba


class _Kernel:
    """A ``@jit`` function: compiled on its first call (see the module docstring)."""

    def __init__(self, fn: Callable[..., Any]) -> None:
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
                self._compiled = numba.njit(cache=True, nogil=True)(self.py_func)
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
            if _numba is None:
                _PENDING.append(fn)
            else:
                from numba.extending import register_jitable

                register_jitable(fn)
    return fn


def python_function(fn: Callable[..., Any]) -> Callable[..., Any]:
    """The interpreted function behind ``fn`` (``fn`` itself when it is not compiled)."""
    return getattr(fn, "py_func", fn)
