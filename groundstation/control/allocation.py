"""Thrust allocation: body wrench -> thruster forces -> normalised commands.

``tau = B f`` (docs/design.md §1, ``VehicleParams.allocation``). The unconstrained
solution is the weighted pseudo-inverse ``f = pinv(W^1/2 B) W^1/2 tau``,
which minimises the weighted wrench error and then the thrust norm; an axis
weight of 0 leaves that axis free (e.g. a vehicle with no pitch authority).

Saturation priorities: the wrench is split into a priority part (by default
its heave force Z and the moments K, M, N: depth and attitude) and the rest
(surge X and sway Y). If the full solution exceeds a thruster limit, the rest
gives way first (scaled by the largest alpha in [0, 1] that fits); only if the
priority part alone does not fit is it scaled too (depth and attitude
together). The result reports the achieved wrench and the shortfall on every
axis (commanded minus achieved).
Forces are then mapped to commands in [-1, 1] by the inverse thruster curve.

``allocate_into`` is the whole computation on floats, ``@jit`` (``core.jit``):
compiled with the ``[fast]`` extra, the same source as Python without it.

Units: N and N m, body axes (SNAME), NED earth frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from groundstation.core import jit as jit_mode
from groundstation.core.jit import jit, jittable
from groundstation.core.params import ThrusterParams, VehicleParams
from groundstation.core.thruster import curve_command, thrust_limits

FloatArray = NDArray[np.float64]

HEAVE = 2
"""Index of the heave force Z in a body wrench [X, Y, Z, K, M, N]."""

PRIORITY_AXES = (2, 3, 4, 5)
"""Body axes that keep their share when the thrusters saturate: Z (depth) and K, M, N (attitude)."""


@dataclass(frozen=True, eq=False)
class Allocator:
    """Precomputed allocation for one vehicle.

    Attributes:
        matrix: B, (6, n), tau = B @ f.
        pinv: weighted pseudo-inverse, (n, 6), f = pinv @ tau.
        min_n, max_n: per-thruster thrust limits, N (min negative).
        thruster: curve used to turn forces into commands.
        weights: vec6 axis weights used in ``pinv``.
        pinv_priority: ``pinv`` with the X and Y columns zeroed: the forces of the priority part.
        constants: everything ``allocate_into`` needs, flat (``allocation_constants``).
        n: the thruster count (``n_thrusters``, kept: read every tick).
    """

    matrix: FloatArray
    pinv: FloatArray
    min_n: float
    max_n: float
    thruster: ThrusterParams
    weights: FloatArray
    pinv_priority: FloatArray = field(init=False, repr=False)
    constants: Any = field(init=False, repr=False)
    n: int = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # pinv restricted to the priority axes (the X and Y columns zeroed): f_prio = pinv_priority @ tau
        keep = np.zeros(6)
        keep[list(PRIORITY_AXES)] = 1.0
        object.__setattr__(self, "pinv_priority", np.ascontiguousarray(np.asarray(self.pinv) * keep[None, :]))
        object.__setattr__(self, "constants", allocation_constants(self))
        object.__setattr__(self, "n", self.n_thrusters)

    @property
    def n_thrusters(self) -> int:
        """Thruster count n."""
        return int(self.matrix.shape[1])


def allocation_constants(a: Allocator) -> Any:
    """The allocator as ``allocate_into`` takes it: [n, min_n, max_n, the curve's max forward, max
    reverse, deadband and exponent, pinv (n x 6, rows), pinv_priority (n x 6), B (6 x n, rows)]
    (a float array when the kernels are compiled, else a tuple)."""
    tp = a.thruster
    head = (a.matrix.shape[1], a.min_n, a.max_n, tp.max_forward_n, tp.max_reverse_n, tp.deadband, tp.exponent)
    flat = [float(v) for v in head]
    for m in (a.pinv, a.pinv_priority, a.matrix):
        flat.extend(np.asarray(m, dtype=np.float64).reshape(-1).tolist())
    return np.array(flat, dtype=np.float64) if jit_mode.ENABLED else tuple(flat)


class AllocationResult(NamedTuple):
    """Outcome of one allocation: the kernel's output as it wrote it, each figure read from it.

    Attributes:
        values: ``allocate_into``'s output: forces [0, n), commands [n, 2n), achieved wrench
            [2n, 2n + 6), shortfall [2n + 6, 2n + 12) (a float array when compiled, else a list).
        n: the thruster count.
        saturated: a thruster limit forced the wrench to be reduced.
        rest_scale: factor applied to the non-priority wrench (1 = all of it).
    """

    values: Any
    n: int
    saturated: bool
    rest_scale: float

    @property
    def forces_n(self) -> FloatArray:
        """Thrust per thruster, N, within the limits."""
        return np.asarray(self.values[: self.n], dtype=np.float64)

    @property
    def commands(self) -> tuple[float, ...]:
        """Normalised command per thruster, in [-1, 1]."""
        n = self.n
        return tuple(_floats(self.values[n : 2 * n]))

    @property
    def achieved_wrench(self) -> FloatArray:
        """B @ forces_n, body wrench, N / N m."""
        n = self.n
        return np.asarray(self.values[2 * n : 2 * n + 6], dtype=np.float64)

    @property
    def achieved(self) -> tuple[float, ...]:
        """``achieved_wrench`` as six Python floats."""
        n = self.n
        return tuple(_floats(self.values[2 * n : 2 * n + 6]))

    @property
    def shortfall(self) -> tuple[float, ...]:
        """Commanded minus achieved body wrench on every axis [X, Y, Z, K, M, N]."""
        n = self.n
        return tuple(_floats(self.values[2 * n + 6 : 2 * n + 12]))

    @property
    def heave_shortfall_n(self) -> float:
        """Commanded minus achieved body heave force Z, N."""
        return float(self.values[2 * self.n + 6 + HEAVE])

    def __eq__(self, other: object) -> bool:  # a record of one allocation: the same one, not equal floats
        return self is other

    def __ne__(self, other: object) -> bool:
        return self is not other

    def __hash__(self) -> int:
        return object.__hash__(self)


def _floats(values: Any) -> list[float]:
    """A slice of the output as Python floats."""
    return values.tolist() if isinstance(values, np.ndarray) else list(values)


def make_allocator(params: VehicleParams, weights: ArrayLike | None = None, rcond: float = 1e-9) -> Allocator:
    """Build the allocator of ``params`` (weights: vec6 >= 0, default all 1).

    Raises:
        ValueError: if a weight is negative/non-finite or B has no heave authority.
    """
    w = np.ones(6) if weights is None else np.asarray(weights, dtype=np.float64).reshape(6)
    if not (np.all(np.isfinite(w)) and np.all(w >= 0.0)):
        raise ValueError(f"allocation weights must be finite and >= 0, got {w.tolist()}")
    b = np.asarray(params.allocation, dtype=np.float64)
    sqrt_w = np.sqrt(w)
    pinv = np.linalg.pinv(sqrt_w[:, None] * b, rcond=rcond) * sqrt_w[None, :]
    if not np.any(np.abs(b[HEAVE]) > 0.0):
        raise ValueError(f"{params.name}: allocation matrix has no heave authority (row Z is 0)")
    lo, hi = thrust_limits(params.thruster)
    return Allocator(b, pinv, lo, hi, params.thruster, w)


def thrust_capacity(params: VehicleParams, axis: int) -> tuple[float, float]:
    """(positive, negative) pure force or moment along body axis ``axis`` the thrusters give, both >= 0.

    The minimum-norm allocation of a unit wrench on that axis is ``f = pinv(B)[:, axis]``;
    each direction is limited by the first thruster to reach its forward or reverse
    limit. (0, 0) when B cannot produce that axis on its own (no authority).
    """
    b = np.asarray(params.allocation, dtype=np.float64)
    col = np.linalg.pinv(b)[:, axis]
    if np.linalg.norm(b @ col - np.eye(6)[axis]) > 1e-6:
        return 0.0, 0.0
    fwd, rev = params.thruster.max_forward_n, params.thruster.max_reverse_n
    used = [c for c in col.tolist() if abs(c) > 1e-12]
    pos = min((fwd / c if c > 0.0 else rev / -c) for c in used)
    neg = min((rev / c if c > 0.0 else fwd / -c) for c in used)
    return pos, neg


def allocate(a: Allocator, tau_body: ArrayLike, priority: ArrayLike | None = None) -> AllocationResult:
    """Thruster forces and commands for a body wrench, depth and attitude kept first (``allocate_into``).

    Args:
        a: the vehicle's allocator.
        tau_body: desired body wrench [X, Y, Z, K, M, N], N / N m.
        priority: the part of ``tau_body`` to keep when saturating (default:
            its Z, K, M, N components, ``PRIORITY_AXES``).

    Raises:
        ValueError: if the wrench is not six finite numbers.
    """
    tau = tau_body if type(tau_body) is tuple and len(tau_body) == 6 else _six(tau_body)
    t0, t1, t2, t3, t4, t5 = tau
    n = a.n
    out = np.empty(2 * n + 12) if jit_mode.ENABLED else [0.0] * (2 * n + 12)
    if priority is None:
        done = allocate_into(a.constants, t0, t1, t2, t3, t4, t5, False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, out)
    else:
        p0, p1, p2, p3, p4, p5 = _six(priority)
        done = allocate_into(a.constants, t0, t1, t2, t3, t4, t5, True, p0, p1, p2, p3, p4, p5, out)
    if done < 0.0:
        raise ValueError(f"allocation: non-finite wrench {list(tau)}")
    return AllocationResult(out, n, done < 1.0, done)


def _six(x: ArrayLike) -> list[float]:
    out = (
        [float(v) for v in x]
        if type(x) is list or type(x) is tuple
        else np.asarray(x, dtype=np.float64).reshape(-1).tolist()
    )
    if len(out) != 6:
        raise ValueError(f"allocation: expected a six-number wrench, got {len(out)}")
    return out


FIT_TOL = 1e-9
"""A force this far beyond a limit still fits, N (rounding of the pseudo-inverse)."""


@jit
def allocate_into(
    c: Any,
    t0: float,
    t1: float,
    t2: float,
    t3: float,
    t4: float,
    t5: float,
    has_priority: bool,
    p0: float,
    p1: float,
    p2: float,
    p3: float,
    p4: float,
    p5: float,
    out: Any,
) -> float:
    """The allocation (module docstring) into ``out``: forces [0, n), commands [n, 2n), the achieved
    wrench B f [2n, 2n + 6), the shortfall tau - B f [2n + 6, 2n + 12); returns the scale of the
    non-priority part: 1 when no thruster saturated (a saturated allocation always scales it below
    1), or -1 for a wrench that is not finite.

    Args:
        c: ``allocation_constants``; t0 .. t5: the body wrench tau.
        has_priority, p0 .. p5: the part of tau to keep when saturating (else Z, K, M, N of tau).
    """
    if not (t0 - t0 == 0.0 and t1 - t1 == 0.0 and t2 - t2 == 0.0 and t3 - t3 == 0.0 and t4 - t4 == 0.0):
        return -1.0
    if not t5 - t5 == 0.0:
        return -1.0
    n = int(c[0])
    lo, hi = c[1], c[2]
    pinv, prio_rows, b_rows = 7, 7 + 6 * n, 7 + 12 * n
    fits = True
    for i in range(n):  # f = pinv tau
        o = pinv + 6 * i
        f = c[o] * t0 + c[o + 1] * t1 + c[o + 2] * t2 + c[o + 3] * t3 + c[o + 4] * t4 + c[o + 5] * t5
        out[i] = f
        if f < lo - FIT_TOL or f > hi + FIT_TOL:
            fits = False
    saturated, rest_scale = False, 1.0
    if not fits:
        # the priority part's forces in out[n, 2n), the rest's in out[2n, 3n) is not needed: rest = full - prio
        for i in range(n):
            if has_priority:
                o = pinv + 6 * i
                q = c[o] * p0 + c[o + 1] * p1 + c[o + 2] * p2 + c[o + 3] * p3 + c[o + 4] * p4 + c[o + 5] * p5
            else:
                o = prio_rows + 6 * i
                q = c[o] * t0 + c[o + 1] * t1 + c[o + 2] * t2 + c[o + 3] * t3 + c[o + 4] * t4 + c[o + 5] * t5
            out[n + i] = q
        saturated, rest_scale = _saturate(out, n, lo, hi)
    for i in range(n):
        out[n + i] = curve_command(c[3], c[4], c[5], c[6], out[i])
    tau = (t0, t1, t2, t3, t4, t5)
    for k in range(6):  # achieved = B f, shortfall = tau - B f
        o = b_rows + n * k
        s = 0.0
        for i in range(n):
            s += c[o + i] * out[i]
        out[2 * n + k] = s
        out[2 * n + 6 + k] = tau[k] - s
    return rest_scale if saturated else 1.0


@jittable
def _saturate(out: Any, n: int, lo: float, hi: float) -> tuple[bool, float]:
    """Forces that fit (into out[0, n)) from the full ones (out[0, n)) and the priority part's
    (out[n, 2n)): the rest gives way first, scaled by the largest alpha in [0, 1] that fits; only if
    the priority part alone does not fit is it scaled too. Returns (saturated, rest scale)."""
    full_fits, prio_fits = True, True
    for i in range(n):
        prio = out[n + i]
        rest = out[i] - prio
        full = prio + rest
        out[i] = rest  # out[0, n) holds the rest from here on
        if full < lo - FIT_TOL or full > hi + FIT_TOL:
            full_fits = False
        if prio < lo - FIT_TOL or prio > hi + FIT_TOL:
            prio_fits = False
    if full_fits:
        for i in range(n):
            out[i] = out[n + i] + out[i]
        return False, 1.0
    if prio_fits:
        alpha = _max_scale(out, n, 1.0, lo, hi)
        for i in range(n):
            out[i] = _clip(out[n + i] + alpha * out[i], lo, hi)
        return True, alpha
    for i in range(n):  # the rest goes; the priority part becomes what is scaled
        out[i] = out[n + i]
        out[n + i] = 0.0
    beta = _max_scale(out, n, 0.0, lo, hi)
    for i in range(n):
        out[i] = _clip(beta * out[i], lo, hi)
    return True, 0.0


@jittable
def _max_scale(out: Any, n: int, base_weight: float, lo: float, hi: float) -> float:
    """Largest s in [0, 1] with lo <= base + s * extra <= hi, base = base_weight * out[n + i] and
    extra = out[i] (base must fit)."""
    scale = 1.0
    for i in range(n):
        b, e = base_weight * out[n + i], out[i]
        if e > 0.0:
            scale = min(scale, (hi - b) / e)
        elif e < 0.0:
            scale = min(scale, (lo - b) / e)
    return max(0.0, scale)


@jittable
def _clip(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v
