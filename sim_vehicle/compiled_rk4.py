"""The plant's RK4 steps compiled with numba: the same equations as ``Plant._rk4`` over ``Plant.derivative``.

Why: a 70 s run is 70 000 physics steps, four model evaluations each; in
CPython that is ~1.5-6 s per run (the float kernels of ``core.model`` are
already unrolled; an off-centre CG or a current takes the 6x6 general path at
~12 us a stage). The robustness study flies 1600 such runs, so the simulator
was ~3/4 of its CPU time. Compiled, a step costs well under a microsecond and
the Python left per step is the thrust lag and the disturbances' sampling.

What is compiled is one thing: ``rk4_steps``, ``n`` classic RK4 steps of

    eta_dot = J(eta) nu                                           (paper eq. 1)
    nu_dot  = M^-1 (tau + ext - C(nu_r) nu_r - D(nu_r) nu_r - g(eta)) - [omega x v_c, 0]   (eq. 3)

with ``nu_r = nu - [R^T V_c, 0]`` (Fossen's irrotational current), the
external wrench ``ext`` = the held scenario wrench (its earth part rotated into
the body at each step's starting attitude, as ``WrenchSource.body_wrench``)
plus the buoyancy lost above the surface at each stage (as ``Plant._external``),
and tau, the wrench and the current held over each step (zero-order hold).
Every per-step input is computed in Python beforehand exactly as the
interpreted path does (``Plant._integrate_compiled``), so the physics is the
one of ``core.model``; the constants come from ``core.model.prepare`` (M,
M^-1, damping, hydrostatic moments), never re-derived here.

It equals the interpreted path to rounding (not bit for bit: sums are in
another order), checked over every shipped scenario in
``tests/unit/test_compiled_rk4.py``. Without numba (or with
``RPD_SIM_KERNEL=python``) the plant keeps the interpreted path.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from groundstation.core import model
from groundstation.core.frames import PITCH_LIMIT_RAD
from groundstation.core.params import VehicleParams

try:  # numba is a dependency; the interpreted path stays as the reference and the fallback
    from numba import njit
except ImportError:  # pragma: no cover - exercised only where numba is missing
    njit = None

ENABLED = njit is not None and os.environ.get("RPD_SIM_KERNEL", "compiled") != "python"
"""True when the plant steps through ``rk4_steps``."""

# layout of the constants vector ``constants`` builds
_M, _MI, _DL, _DQ, _WB, _COB, _B, _HULL, _N = 0, 36, 72, 78, 84, 88, 91, 92, 93


def constants(params: VehicleParams, hull_height_m: float) -> np.ndarray:
    """The model's constants for ``rk4_steps``: M, M^-1 (rows), D_lin, D_quad, (W-B, mx, my, mz), r_b, B, hull."""
    d = model.prepare(params)
    out = np.empty(_N)
    out[_M:_MI] = np.asarray(d.mass_rows, dtype=float).reshape(-1)
    out[_MI:_DL] = np.asarray(d.mass_inv_rows, dtype=float).reshape(-1)
    out[_DL:_DQ] = d.damping_lin
    out[_DQ:_WB] = d.damping_quad
    out[_WB:_COB] = d.moments_wb
    out[_COB:_B] = params.cob_m
    out[_B] = params.buoyancy_n
    out[_HULL] = hull_height_m
    return out


def _derivative(x: np.ndarray, tau: np.ndarray, held: np.ndarray, vc: np.ndarray, c: np.ndarray,
                out: np.ndarray) -> None:  # pragma: no cover - compiled
    """``out`` = d/dt x for the inputs held over the step (see the module docstring)."""
    phi, theta, psi = x[3], x[4], x[5]
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    # R(Theta) = Rz Ry Rx (frames._rotation_rows)
    r00, r01, r02 = cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st
    r10, r11, r12 = sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf
    r20, r21, r22 = -st, ct * sf, ct * cf
    u, v, w, p, q, r = x[6], x[7], x[8], x[9], x[10], x[11]
    # eta_dot = J(eta) nu (eq. 1; frames.kinematics)
    out[0] = r00 * u + r01 * v + r02 * w
    out[1] = r10 * u + r11 * v + r12 * w
    out[2] = r20 * u + r21 * v + r22 * w
    sq_cr = sf * q + cf * r  # T(Theta) [p, q, r] (frames._euler_rates)
    out[3] = p + sq_cr * (st / ct)
    out[4] = cf * q - sf * r
    out[5] = sq_cr / ct
    # external wrench: the held one plus the buoyancy lost above the surface (Plant._external)
    e0, e1, e2, e3, e4, e5 = held[0], held[1], held[2], held[3], held[4], held[5]
    z = x[2]
    if z < 0.0:
        lost = c[_B] * min(1.0, -z / c[_HULL])
        bx, by, bz = c[_COB], c[_COB + 1], c[_COB + 2]
        xb = r00 * bx + r01 * by + r02 * bz
        yb = r10 * bx + r11 * by + r12 * bz
        m0, m1 = yb * lost, -xb * lost  # earth wrench (0, 0, lost, m0, m1, 0), rotated by R^T
        e0 += r20 * lost
        e1 += r21 * lost
        e2 += r22 * lost
        e3 += r00 * m0 + r10 * m1
        e4 += r01 * m0 + r11 * m1
        e5 += r02 * m0 + r12 * m1
    # relative velocity nu_r = nu - [R^T V_c, 0]
    cx, cy, cz = vc[0], vc[1], vc[2]
    v0 = r00 * cx + r10 * cy + r20 * cz
    v1 = r01 * cx + r11 * cy + r21 * cz
    v2 = r02 * cx + r12 * cy + r22 * cz
    n0, n1, n2 = u - v0, v - v1, w - v2
    nr = (n0, n1, n2, p, q, r)
    # a = M nu_r; C(nu_r) nu_r (model.coriolis_times); D(nu_r) nu_r; g(eta) (model.gvect)
    a = [0.0] * 6
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += c[_M + 6 * i + j] * nr[j]
        a[i] = s
    cn0 = q * a[2] - r * a[1]
    cn1 = r * a[0] - p * a[2]
    cn2 = p * a[1] - q * a[0]
    cn3 = (n1 * a[2] - n2 * a[1]) + (q * a[5] - r * a[4])
    cn4 = (n2 * a[0] - n0 * a[2]) + (r * a[3] - p * a[5])
    cn5 = (n0 * a[1] - n1 * a[0]) + (p * a[4] - q * a[3])
    wb, mx, my, mz = c[_WB], c[_WB + 1], c[_WB + 2], c[_WB + 3]
    ctsf, ctcf = ct * sf, ct * cf
    g0, g1, g2 = wb * st, -wb * ctsf, -wb * ctcf
    g3, g4, g5 = -my * ctcf + mz * ctsf, mz * st + mx * ctcf, -mx * ctsf - my * st
    rhs = (tau[0] + e0 - cn0 - (c[_DL] + c[_DQ] * abs(n0)) * n0 - g0,
           tau[1] + e1 - cn1 - (c[_DL + 1] + c[_DQ + 1] * abs(n1)) * n1 - g1,
           tau[2] + e2 - cn2 - (c[_DL + 2] + c[_DQ + 2] * abs(n2)) * n2 - g2,
           tau[3] + e3 - cn3 - (c[_DL + 3] + c[_DQ + 3] * abs(p)) * p - g3,
           tau[4] + e4 - cn4 - (c[_DL + 4] + c[_DQ + 4] * abs(q)) * q - g4,
           tau[5] + e5 - cn5 - (c[_DL + 5] + c[_DQ + 5] * abs(r)) * r - g5)
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += c[_MI + 6 * i + j] * rhs[j]
        out[6 + i] = s
    # d/dt (R^T V_c) = -omega x v_c, added back so the state stays the absolute velocity
    out[6] -= q * v2 - r * v1
    out[7] -= r * v0 - p * v2
    out[8] -= p * v1 - q * v0


def _rk4_steps(x: np.ndarray, c: np.ndarray, taus: np.ndarray, wrenches: np.ndarray, currents: np.ndarray,
               h: float, held: np.ndarray) -> int:  # pragma: no cover - compiled
    """``taus.shape[0]`` RK4 steps of ``x`` in place; ``held`` ends as the last step's body wrench.

    Args:
        x: the 12-state [eta, nu], updated.
        c: ``constants``.
        taus: (n, 6) thrust wrench held over each step, body axes.
        wrenches: (n, 12) earth part then body part of the scenario's wrench over each step, or (0, 12): none.
        currents: (n, 3) earth-frame current over each step, or (0, 3): none.
        h: physics step, s.
        held: (6,) out.

    Returns:
        The steps done: fewer than n if a stage reached |pitch| = pi/2 (x then holds the state
        before that step; the caller re-runs it through the interpreted path, which raises).
    """
    n = taus.shape[0]
    k1 = np.empty(12)
    k2 = np.empty(12)
    k3 = np.empty(12)
    k4 = np.empty(12)
    y = np.empty(12)
    vc = np.zeros(3)
    hh = 0.5 * h
    h6 = h / 6.0
    for k in range(n):
        if not abs(x[4]) < PITCH_LIMIT_RAD:
            return k
        if wrenches.shape[0]:
            # earth part rotated into the body at the step's starting attitude (WrenchSource.body_wrench)
            cf, sf, ct, st = math.cos(x[3]), math.sin(x[3]), math.cos(x[4]), math.sin(x[4])
            cp, sp = math.cos(x[5]), math.sin(x[5])
            r00, r01, r02 = cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st
            r10, r11, r12 = sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf
            r20, r21, r22 = -st, ct * sf, ct * cf
            for b in range(2):
                ex, ey, ez = wrenches[k, 3 * b], wrenches[k, 3 * b + 1], wrenches[k, 3 * b + 2]
                held[3 * b] = r00 * ex + r10 * ey + r20 * ez + wrenches[k, 6 + 3 * b]
                held[3 * b + 1] = r01 * ex + r11 * ey + r21 * ez + wrenches[k, 7 + 3 * b]
                held[3 * b + 2] = r02 * ex + r12 * ey + r22 * ez + wrenches[k, 8 + 3 * b]
        if currents.shape[0]:
            vc[0], vc[1], vc[2] = currents[k, 0], currents[k, 1], currents[k, 2]
        tau = taus[k]
        _derivative(x, tau, held, vc, c, k1)
        for i in range(12):
            y[i] = x[i] + hh * k1[i]
        if not abs(y[4]) < PITCH_LIMIT_RAD:
            return k
        _derivative(y, tau, held, vc, c, k2)
        for i in range(12):
            y[i] = x[i] + hh * k2[i]
        if not abs(y[4]) < PITCH_LIMIT_RAD:
            return k
        _derivative(y, tau, held, vc, c, k3)
        for i in range(12):
            y[i] = x[i] + h * k3[i]
        if not abs(y[4]) < PITCH_LIMIT_RAD:
            return k
        _derivative(y, tau, held, vc, c, k4)
        for i in range(12):
            x[i] = x[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
    return n


if ENABLED:
    _derivative = njit(cache=True, nogil=True)(_derivative)
    rk4_steps: Any = njit(cache=True, nogil=True)(_rk4_steps)
else:
    rk4_steps = None
