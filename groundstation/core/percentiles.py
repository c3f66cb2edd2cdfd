"""Percentiles by the nearest-rank rule: the one definition the loop's status, the simulator's
latency figures, the soak and the benchmarks (figures and anchors alike) use.

The q-th percentile of n samples is the smallest sample with at least q % of the samples at or
below it: the ``ceil(q / 100 * n)``-th in ascending order (1-based; the first for q = 0).
Every figure is a value that was measured (a p99 lateness is a tick that happened), never one
interpolated between two; with few samples that matters (of 100 samples, p99 is the 99th).
Pure Python, no numpy: ``sim_vehicle`` and the loop process use it as well.
"""

from __future__ import annotations

import math
from collections.abc import Iterable


def percentiles(samples: Iterable[float], *qs: float, empty: float = 0.0) -> tuple[float, ...]:
    """The ``qs``-th percentiles (0-100) of ``samples`` by the nearest-rank rule, from one sort.

    ``empty`` for each when there is no sample (0.0: a status with no tick yet; NaN where an
    empty figure must not read as a measured zero).
    """
    ordered = sorted(samples)
    n = len(ordered)
    if not n:
        return (empty,) * len(qs)
    return tuple(float(ordered[min(n - 1, max(0, math.ceil(q / 100.0 * n) - 1))]) for q in qs)


def percentile(samples: Iterable[float], q: float, empty: float = 0.0) -> float:
    """The q-th percentile (0-100) of ``samples`` by the nearest-rank rule (``empty`` with no sample)."""
    return percentiles(samples, q, empty=empty)[0]
