"""The heave model from the IMU: what the vehicle's accelerometer says the thrust did, during the excitation.

``identify``'s output-error fit reads the depth sensor only: at 10 Hz with a
centimetre of noise the heave mass comes out within about 10 % (95 %) from a
minute of excitation. The IMU measures the acceleration itself, a hundred
times a second, so commissioning (which requires an IMU) fits the heave
equation directly (design.md §6, eq. 1 reduced to heave):

    F_z = m a + d1 w + d2 |w| w + b

on a 20 Hz grid of the excitation's stretch of the ``.tlog``: ``F_z`` the
earth-frame heave force the ESCs' PWM made (the thrusters as measured, the
zero zone), ``a`` the IMU's earth-frame vertical acceleration (HIGHRES_IMU
rotated by ATTITUDE, gravity added back, averaged over each grid step), ``w``
the vertical speed. The accelerometer's bias and the speed come from the depth
readings: over 8 s windows the readings are matched by the doubly integrated
acceleration with its own start depth and speed per window and one bias for
all (linear least squares), so neither drifts. Then linear least squares for
(m, d1, d2, b); standard errors by a delete-one jackknife over 10 s blocks.
The result is an ``identify.fit.AxisFit`` (heave), like the output-error fit's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from drivers.mavlink.codec import DepthConfig, depth_from_pressure
from drivers.mavlink.connection import mavlink_connection
from groundstation.core.params import VehicleParams
from groundstation.identify.fit import (
    HEAVE,
    TRUST_REL_STDERR,
    AxisData,
    AxisFit,
    Estimate,
    IdentifyError,
    excitation_of,
)
from groundstation.identify.tlog_heave import earth_heave_force_n, read_tlog_signals, servo_thrusts_n

GRAVITY_M_S2 = 9.80665
GRID_S = 0.05
SHOOT_S = 8.0
BLOCK_S = 10.0
MIN_DEPTH_M = 0.3
DELAYS_S = np.arange(0.0, 0.081, 0.005)
"""The force-to-IMU delays tried, s (the one that fits best is used)."""


def _imu(path: Path, t0: float, t1: float, sysid: int = 1) -> np.ndarray:
    """(vehicle time s, body specific force x, y, z) of every HIGHRES_IMU between vehicle times t0 and t1."""
    conn = mavlink_connection(str(path))
    out = []
    while (msg := conn.recv_match(type="HIGHRES_IMU")) is not None:
        if msg.get_srcSystem() != sysid:
            continue
        t = msg.time_usec / 1e6
        if t0 <= t <= t1:
            out.append((t, msg.xacc, msg.yacc, msg.zacc))
    return np.array(out, dtype=float).reshape(-1, 4)


def _held(grid: np.ndarray, t: Sequence[float], values: np.ndarray) -> np.ndarray:
    idx = np.clip(np.searchsorted(np.asarray(t), grid + 1e-6, side="right") - 1, 0, len(t) - 1)
    return values[idx]


def imu_heave_fit(
    tlog: Path,
    params: VehicleParams,
    window_unix_s: tuple[float, float],
    zone_us: int,
    directions: Sequence[float] | None = None,
    depth: DepthConfig = DepthConfig(),
) -> AxisFit:
    """The heave model of the excitation from the IMU (module docstring).

    Raises:
        IdentifyError: no IMU or depth in the stretch, or too little excitation.
    """
    sig = read_tlog_signals(tlog)
    off = sig.boot_minus_unix_s
    t0, t1 = window_unix_s[0] + off, window_unix_s[1] + off
    imu = _imu(tlog, t0, t1)
    if imu.shape[0] < 200:
        raise IdentifyError("heave", f"{tlog}: only {imu.shape[0]} HIGHRES_IMU samples in the excitation")
    tp = np.asarray(sig.pressure.t_s)
    press = np.asarray(sig.pressure.values, dtype=float)
    armed_t = [t for t, a in zip(sig.armed.t_s, sig.armed.values, strict=True) if a]
    first_armed = armed_t[0] if armed_t else tp[0]
    surface = press[(tp < first_armed) & (tp <= tp[0] + 2.0)]
    if surface.size == 0:
        raise IdentifyError("heave", f"{tlog}: no depth readings before arming (the surface pressure)")
    surface_hpa = float(np.median(surface))
    grid = np.arange(max(t0, imu[0, 0]), min(t1, imu[-1, 0]), GRID_S)
    # the IMU's earth-down acceleration, averaged over each grid step (gravity added back)
    ti = imu[:, 0]
    ai_att = _held(ti, sig.attitude.t_s, np.asarray(sig.attitude.values, dtype=float))
    r, p = ai_att[:, 0], ai_att[:, 1]
    down = np.column_stack([-np.sin(p), np.sin(r) * np.cos(p), np.cos(r) * np.cos(p)])
    a_imu = np.sum(down * imu[:, 1:4], axis=1) + GRAVITY_M_S2
    bins = np.clip(np.searchsorted(grid, ti, side="right") - 1, 0, grid.size - 1)
    counts = np.bincount(bins, minlength=grid.size)
    a = np.bincount(bins, weights=a_imu, minlength=grid.size) / np.maximum(counts, 1)
    a = np.where(counts > 0, a, np.nan)
    # the heave force at each servo output, then at each IMU sample ``delay`` earlier, averaged the same way
    st = np.asarray(sig.servo.t_s)
    sv = np.asarray(sig.servo.values, dtype=int)
    in_win = (st >= grid[0] - 1.0) & (st <= grid[-1])
    st, sv = st[in_win], sv[in_win]
    s_att = _held(st, sig.attitude.t_s, np.asarray(sig.attitude.values, dtype=float))
    f_servo = np.array(
        [
            earth_heave_force_n(params, servo_thrusts_n(params, pwm, zone_us, directions), at[0], at[1])
            for pwm, at in zip(sv, s_att, strict=True)
        ]
    )

    def binned_force(delay: float) -> np.ndarray:
        f_imu = _held(ti - delay, list(st), f_servo)
        return np.bincount(bins, weights=f_imu, minlength=grid.size) / np.maximum(counts, 1)

    # the depth readings (each once, by its stamp) inside the grid
    seen: dict[float, float] = {}
    for t, v in zip(tp, press, strict=True):
        if grid[0] <= t <= grid[-1]:
            seen.setdefault(float(t), depth_from_pressure(float(v), surface_hpa, depth))
    rt = np.array(sorted(seen))
    rz = np.array([seen[k] for k in rt])
    keep = np.isfinite(a)
    a = np.where(keep, a, 0.0)
    beta, w, z = _bias_and_speed(grid, a, rt, rz)
    deep = z >= MIN_DEPTH_M
    sel = keep & deep
    if sel.sum() < 200:
        raise IdentifyError("heave", "fewer than 10 s of the excitation deeper than the hull's breaching depth")
    acc = a - beta
    x = np.column_stack([acc, w, w * np.abs(w), np.ones_like(w)])[sel]
    fits = []
    for delay in DELAYS_S:  # the force acts this long before the IMU shows it (its own filter)
        force = binned_force(delay)
        th, *_ = np.linalg.lstsq(x, force[sel], rcond=None)
        fits.append((float(np.mean((force[sel] - x @ th) ** 2)), float(delay), th, force))
    _, delay, theta, force = min(fits, key=lambda f: f[0])
    y = force[sel]
    data = AxisData(grid - grid[0], z, force, 0.0, HEAVE)
    excitation = excitation_of(data)
    blocks = np.floor((grid[sel] - grid[0]) / BLOCK_S).astype(int)
    groups = np.unique(blocks)
    jack = []
    for g in groups:
        m = blocks != g
        th, *_ = np.linalg.lstsq(x[m], y[m], rcond=None)
        jack.append(th)
    jack = np.array(jack)
    n = len(groups)
    stderr = np.sqrt((n - 1) / n * np.sum((jack - jack.mean(axis=0)) ** 2, axis=0)) if n > 2 else np.full(4, math.inf)
    names = HEAVE.parameters
    estimates = {}
    for i, name in enumerate(names):
        value, se = float(theta[i]), float(stderr[i])
        trusted = (
            se <= max(HEAVE.bias_trust_abs, TRUST_REL_STDERR * abs(value))
            if i == 3
            else (value > 0 and se <= TRUST_REL_STDERR * value)
        )
        estimates[name] = Estimate(name, value, se, HEAVE.units[name], trusted)
    estimates["delay_s"] = Estimate("delay_s", delay, 0.0, "s", True)
    residual = y - x @ theta
    return AxisFit(
        axis=HEAVE,
        estimates=estimates,
        excitation=excitation,
        residual_rms=float(np.sqrt(np.mean(residual**2))),
        predicted_position=np.full(grid.size, np.nan),
        initial={"imu_bias_m_s2": beta, "force_residual_rms_n": float(np.sqrt(np.mean(residual**2)))},
        window_s=BLOCK_S,
    )


def _bias_and_speed(
    grid: np.ndarray, a: np.ndarray, rt: np.ndarray, rz: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray]:
    """The accelerometer bias (one), and the vertical speed and depth on the grid, from the readings."""
    dt = np.diff(grid, prepend=grid[0])
    windows = np.floor((grid - grid[0]) / SHOOT_S).astype(int)
    n_w = int(windows.max()) + 1
    # per window k: z(t) = z0_k + v0_k (t - tk) + I2(t) - beta (t - tk)^2 / 2, I2 the double integral of a
    i1 = np.zeros_like(grid)
    i2 = np.zeros_like(grid)
    starts = np.zeros(n_w)
    for k in range(n_w):
        idx = np.nonzero(windows == k)[0]
        starts[k] = grid[idx[0]]
        v = np.concatenate([[0.0], np.cumsum(0.5 * (a[idx][1:] + a[idx][:-1]) * dt[idx][1:])])
        i1[idx] = v
        i2[idx] = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * dt[idx][1:])])
    j = np.clip(np.searchsorted(grid, rt), 0, grid.size - 1)
    kw = windows[j]
    tau = rt - starts[kw]
    cols = np.zeros((rt.size, 2 * n_w + 1))
    cols[np.arange(rt.size), 2 * kw] = 1.0
    cols[np.arange(rt.size), 2 * kw + 1] = tau
    cols[:, -1] = -0.5 * tau**2
    sol, *_ = np.linalg.lstsq(cols, rz - i2[j], rcond=None)
    beta = float(sol[-1])
    tg = grid - starts[windows]
    w = sol[2 * windows + 1] + i1 - beta * tg
    z = sol[2 * windows] + sol[2 * windows + 1] * tg + i2 - 0.5 * beta * tg**2
    return beta, w, z
