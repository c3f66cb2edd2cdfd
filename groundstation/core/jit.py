"""Optional compilation of the float kernels with numba (the ``[fast]`` extra), else plain Python.

``@jit`` marks a function written in the subset of Python that both CPython
and numba's ``nopython`` mode run the same way (floats, ints, tuples, ``math``,
loops; no lists of mixed types, no numpy scalars, no keyword-only arguments).
With numba importable and ``GROUNDSTATION_JIT`` not ``0`` it returns
``numba.njit(cache=True)`` of the function (compiled on the first call per
argument types, cached on disk); otherwise the function itself, unchanged. So
there is one implementation of each equation: the source below the decorator
is what runs, compiled or interpreted, and ``python_function`` gives the
interpreted one for comparisons. Compiled and interpreted results agree to
rounding (~1e-13 relative: libm's sin and cos, no fast-math), not bit for bit.

Settings:
    GROUNDSTATION_JIT=0: never compile (the pure-Python path, as without numba).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

ENV = "GROUNDSTATION_JIT"


def _numba() -> Any:
    if os.environ.get(ENV, "1").strip() == "0":
        return None
    try:
        import numba
    except ImportError:
        return None
    return numba


_NUMBA = _numba()
ENABLED: bool = _NUMBA is not None
"""True when ``@jit`` compiles (numba importable and not switched off)."""

BACKEND: str = f"numba {_NUMBA.__version__}" if _NUMBA is not None else "python"
"""What runs the kernels: ``numba X.Y`` or ``python``."""


def jit(fn: F) -> F:
    """Compile ``fn`` with numba when enabled (see the module docstring), else return it unchanged."""
    if _NUMBA is None:
        return fn
    return _NUMBA.njit(cache=True, nogil=True)(fn)  # type: ignore[no-any-return]


def python_function(fn: Callable[..., Any]) -> Callable[..., Any]:
    """The interpreted function behind ``fn`` (``fn`` itself when it is not compiled)."""
    return getattr(fn, "py_func", fn)
