"""Fit the heave model RPD needs from a recorded run: pure numpy/scipy, no I/O.

The heave axis with roll and pitch near zero (design.md §6, the paper's eq. 1
reduced to z) is

    m_z z_dd = tau_z - (d_lin + d_quad |z_dot|) z_dot - (B - W),    m_z = m - Z_wdot

with tau_z the thrusters' heave force (N, positive down) and B - W the net
buoyancy (N, positive floats up). The fit estimates theta = (m_z, d_lin,
d_quad, B - W) and the measurement delay in two steps:

1. Equation error on zero-phase smoothed signals (Savitzky-Golay derivatives of
   depth, the same smoothing on the force): a linear least-squares start.
2. Output error by multiple shooting (``scipy.optimize.least_squares``): the
   run is cut into windows; each window is simulated from its own initial depth
   and depth rate (free parameters) with the applied force, through the ONE
   heave model of ``groundstation.core.model``; the residual is measured minus
   simulated depth. Output error is unbiased under depth-sensor noise, which
   biases step 1; the windows keep an open-loop integrator from drifting.

Standard errors come from the Jacobian at the optimum (Gauss-Newton
covariance scaled by the residual variance), inflated by (1 + rho) / (1 - rho)
with rho the lag-1 autocorrelation of the residuals: the loop logs each sensor
sample several times and unmodelled effects (thruster deadband, lag) make
neighbouring residuals alike, so there are fewer independent samples than
ticks. 95 % intervals are +-1.96 standard errors.

Samples shallower than ``min_depth_m`` are left out (where the hull breaches,
buoyancy depends on depth and the model does not hold).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares
from scipy.signal import savgol_filter
from scipy.sparse import lil_matrix

from groundstation.core.model import HeaveParams, heave_acceleration

FloatArray = NDArray[np.float64]

#: Parameter names of the heave fit, in the order of ``HeaveFit.values``.
HEAVE_PARAMETERS = ("mass_kg", "linear_damping_n_s_m", "quadratic_damping_n_s2_m2", "net_buoyancy_n")
UNITS = {"mass_kg": "kg", "linear_damping_n_s_m": "N s/m", "quadratic_damping_n_s2_m2": "N s^2/m^2",
         "net_buoyancy_n": "N", "delay_s": "s"}
#: Relative standard error above which a parameter is flagged as not to be trusted.
TRUST_REL_STDERR = 0.10
#: ... or, for the net buoyancy (which may be near zero), this absolute standard error, N.
TRUST_ABS_STDERR_N = 0.3


class IdentifyError(ValueError):
    """The run cannot be fitted: names the axis and the reason."""

    def __init__(self, axis: str, reason: str) -> None:
        self.axis, self.reason = axis, reason
        super().__init__(f"{axis}: {reason}")


@dataclass(frozen=True)
class HeaveData:
    """The samples a heave fit uses, one per control tick.

    Attributes:
        t_s: tick times, s, strictly increasing and evenly spaced.
        depth_m: measured depth z, m, positive down (the sensor's value at the tick).
        force_n: heave force the thrusters were commanded to deliver, earth frame, N, positive down.
        thrust_time_constant_s: first-order lag of the thrusters, s (0: none).
    """

    t_s: FloatArray
    depth_m: FloatArray
    force_n: FloatArray
    thrust_time_constant_s: float = 0.0

    @property
    def dt_s(self) -> float:
        """The tick period, s."""
        return float(np.median(np.diff(self.t_s)))


@dataclass(frozen=True)
class Excitation:
    """How much the run moved: what the guard rails judge.

    Attributes:
        duration_s: length of the run, s.
        depth_span_m: max - min smoothed depth, m.
        speed_sd_m_s: standard deviation of the smoothed depth rate, m/s.
        speed_max_m_s: largest |depth rate|, m/s.
        accel_sd_m_s2: standard deviation of the smoothed acceleration, m/s^2.
    """

    duration_s: float
    depth_span_m: float
    speed_sd_m_s: float
    speed_max_m_s: float
    accel_sd_m_s2: float


@dataclass(frozen=True)
class Estimate:
    """One fitted number: value, standard error, unit and whether to trust it."""

    name: str
    value: float
    stderr: float
    unit: str
    trusted: bool

    @property
    def interval(self) -> tuple[float, float]:
        """95 % interval, value +- 1.96 standard errors."""
        return self.value - 1.96 * self.stderr, self.value + 1.96 * self.stderr


@dataclass(frozen=True)
class HeaveFit:
    """The result of ``fit_heave``.

    Attributes:
        estimates: mass_kg (m + m_A), linear and quadratic damping, net buoyancy (B - W), delay_s.
        excitation: what the run contained.
        residual_rms_m: RMS of measured minus predicted depth, m.
        predicted_depth_m: the model's depth at every tick (for the fit-quality figure), m.
        initial: the equation-error start (same names, values only).
        window_s: multiple-shooting window, s.
    """

    estimates: dict[str, Estimate]
    excitation: Excitation
    residual_rms_m: float
    predicted_depth_m: FloatArray
    initial: dict[str, float]
    window_s: float

    def heave_params(self) -> HeaveParams:
        """The fitted heave model as the controller's ``HeaveParams``."""
        v = {k: e.value for k, e in self.estimates.items()}
        return HeaveParams(mass_kg=v["mass_kg"], linear_damping_n_s_m=v["linear_damping_n_s_m"],
                           quadratic_damping_n_s2_m2=v["quadratic_damping_n_s2_m2"],
                           restoring_n=v["net_buoyancy_n"])

    def untrusted(self) -> list[str]:
        """Names of the estimates whose intervals are too wide to trust."""
        return [k for k, e in self.estimates.items() if not e.trusted]


# --------------------------------------------------------------------------- smoothing and guard rails

def _savgol_window(dt_s: float, seconds: float, n: int) -> int:
    w = max(5, int(round(seconds / dt_s)) | 1)
    return min(w, (n - 1) | 1 if n % 2 == 0 else n)


def smoothed_states(data: HeaveData, window_s: float = 0.6) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Zero-phase smoothed depth, depth rate and acceleration (m, m/s, m/s^2)."""
    n, dt = len(data.t_s), data.dt_s
    w = _savgol_window(dt, window_s, n)
    z = savgol_filter(data.depth_m, w, 3)
    w_rate = savgol_filter(data.depth_m, w, 3, deriv=1, delta=dt)
    acc = savgol_filter(data.depth_m, w, 3, deriv=2, delta=dt)
    return z, w_rate, acc


def excitation_of(data: HeaveData) -> Excitation:
    """Summarise how much the run excites the heave axis."""
    z, w, a = smoothed_states(data)
    return Excitation(duration_s=float(data.t_s[-1] - data.t_s[0]), depth_span_m=float(np.ptp(z)),
                      speed_sd_m_s=float(np.std(w)), speed_max_m_s=float(np.max(np.abs(w))),
                      accel_sd_m_s2=float(np.std(a)))


def check_excitation(data: HeaveData, min_duration_s: float = 30.0) -> Excitation:
    """Refuse a run that cannot identify the heave model, saying why.

    Raises:
        IdentifyError: too short, no motion, no speed range for the two
            damping terms, or no acceleration for the mass.
    """
    if len(data.t_s) < 100:
        raise IdentifyError("heave", f"only {len(data.t_s)} armed ticks; need a run of at least {min_duration_s:.0f} s")
    ex = excitation_of(data)
    hint = "fly an excitation with `groundstation identify --fly`"
    if ex.duration_s < min_duration_s:
        raise IdentifyError("heave", f"the run is {ex.duration_s:.1f} s long, need >= {min_duration_s:.0f} s; {hint}")
    if ex.speed_sd_m_s < 0.03 or ex.depth_span_m < 0.1:
        raise IdentifyError("heave", f"the vehicle hardly moved (depth span {ex.depth_span_m:.3f} m, depth-rate "
                                     f"sd {ex.speed_sd_m_s:.3f} m/s; need >= 0.1 m and >= 0.03 m/s): a steady hold "
                                     f"shows only the net buoyancy; {hint}")
    if ex.speed_max_m_s < 0.15:
        raise IdentifyError("heave", f"top speed {ex.speed_max_m_s:.3f} m/s < 0.15 m/s: linear and quadratic damping "
                                     f"cannot be told apart; {hint}")
    if ex.accel_sd_m_s2 < 0.02:
        raise IdentifyError("heave", f"acceleration sd {ex.accel_sd_m_s2:.4f} m/s^2 < 0.02 m/s^2: the mass is not "
                                     f"identifiable; {hint}")
    if not (np.all(np.isfinite(data.depth_m)) and np.all(np.isfinite(data.force_n))):
        raise IdentifyError("heave", "the run has non-finite depth or force samples")
    return ex


def lagged_force(data: HeaveData) -> FloatArray:
    """The commanded force through the thrusters' first-order lag (exact for piecewise-constant input)."""
    tau = data.thrust_time_constant_s
    if tau <= 0.0:
        return np.asarray(data.force_n, dtype=float)
    alpha = 1.0 - math.exp(-data.dt_s / tau)
    out = np.empty_like(data.force_n, dtype=float)
    acc = float(data.force_n[0])
    for i, f in enumerate(data.force_n):
        out[i] = acc
        acc += alpha * (float(f) - acc)
    return out


# --------------------------------------------------------------------------- step 1: equation error

def equation_error_fit(data: HeaveData) -> dict[str, float]:
    """Linear least squares of m a + d1 w + d2 |w| w + (B - W) = F on smoothed signals."""
    _, w, a = smoothed_states(data)
    n = len(data.t_s)
    force = savgol_filter(lagged_force(data), _savgol_window(data.dt_s, 0.6, n), 3)
    regressors = np.column_stack([a, w, np.abs(w) * w, np.ones_like(w)])
    theta, *_ = np.linalg.lstsq(regressors, force, rcond=None)
    return dict(zip(HEAVE_PARAMETERS, map(float, theta)))


# --------------------------------------------------------------------------- step 2: output error

def _windows(depth_m: FloatArray, per_window: int, min_depth_m: float) -> list[tuple[int, int]]:
    """Consecutive windows of ``per_window`` ticks, all deeper than ``min_depth_m``."""
    n = len(depth_m)
    deep = depth_m >= min_depth_m
    out = []
    for s in range(0, n - per_window // 2, per_window):
        e = min(s + per_window, n)
        if e - s >= 10 and bool(np.all(deep[s:e])):
            out.append((s, e))
    return out


def _simulate_windows(theta: FloatArray, inits: FloatArray, force: FloatArray, windows: list[tuple[int, int]],
                      dt_s: float, length: int) -> FloatArray:
    """Depth of every window simulated from its own (z0, w0), as a (windows x length) array.

    Midpoint (RK2) steps of the one heave model, vectorised over the windows;
    past a short window's end the values are padding, ignored by the caller.
    """
    hp = HeaveParams(mass_kg=float(theta[0]), linear_damping_n_s_m=float(theta[1]),
                     quadratic_damping_n_s2_m2=float(theta[2]), restoring_n=float(theta[3]))
    starts = np.array([s for s, _ in windows])
    idx = np.minimum(starts[:, None] + np.arange(length)[None, :], len(force) - 1)
    f = force[idx]
    z = np.empty((len(windows), length))
    zk, wk = inits[:, 0].copy(), inits[:, 1].copy()
    for k in range(length):
        z[:, k] = zk
        a1 = heave_acceleration(hp, wk, f[:, k])
        w_mid = wk + 0.5 * dt_s * a1
        a2 = heave_acceleration(hp, w_mid, f[:, k])
        zk = zk + dt_s * w_mid
        wk = wk + dt_s * a2
    return z


def _delayed(z: FloatArray, delay_steps: float) -> FloatArray:
    """z at (k - delay) by linear interpolation along each row (held at the start)."""
    if delay_steps <= 0.0:
        return z
    k = np.arange(z.shape[1]) - delay_steps
    k0 = np.clip(np.floor(k).astype(int), 0, z.shape[1] - 1)
    k1 = np.clip(k0 + 1, 0, z.shape[1] - 1)
    frac = np.clip(k - np.floor(k), 0.0, 1.0)
    frac = np.where(k < 0, 0.0, frac)
    return z[:, k0] * (1.0 - frac) + z[:, k1] * frac


@dataclass(frozen=True)
class _Problem:
    """The output-error problem over a set of windows."""

    force: FloatArray
    depth: FloatArray
    windows: list[tuple[int, int]]
    inits: FloatArray
    start: FloatArray
    dt_s: float
    fit_delay: bool

    @property
    def n_glob(self) -> int:
        return 5 if self.fit_delay else 4

    def subset(self, keep: list[int]) -> "_Problem":
        return _Problem(self.force, self.depth, [self.windows[i] for i in keep], self.inits[keep], self.start,
                        self.dt_s, self.fit_delay)


def _solve(pb: _Problem, start: FloatArray | None = None) -> tuple[object, NDArray[np.bool_]]:
    """Least squares over the windows of ``pb``; returns (scipy result, residual mask)."""
    n_w, n_glob, dt = len(pb.windows), pb.n_glob, pb.dt_s
    length = max(e - s for s, e in pb.windows)
    mask = np.zeros((n_w, length), dtype=bool)
    measured = np.zeros((n_w, length))
    for i, (s, e) in enumerate(pb.windows):
        mask[i, : e - s] = True
        measured[i, : e - s] = pb.depth[s:e]
    glob = pb.start if start is None else start

    def residuals(x: FloatArray) -> FloatArray:
        delay = x[4] if pb.fit_delay else 0.0
        z = _simulate_windows(x[:4], x[n_glob:].reshape(n_w, 2), pb.force, pb.windows, dt, length)
        return (measured - _delayed(z, delay / dt))[mask]

    lower = np.concatenate([[1e-3, 0.0, 0.0, -np.inf, 0.0][:n_glob], np.full(2 * n_w, -np.inf)])
    upper = np.concatenate([[np.inf, np.inf, np.inf, np.inf, 0.3][:n_glob], np.full(2 * n_w, np.inf)])
    x0 = np.clip(np.concatenate([glob[:n_glob], pb.inits.ravel()]), lower + 1e-9, upper - 1e-9)
    scale = np.concatenate([np.abs(pb.start[:n_glob]) + [1.0, 1.0, 1.0, 1.0, 0.01][:n_glob],
                            np.full(2 * n_w, 0.1)])
    sol = least_squares(residuals, x0, jac_sparsity=_sparsity(mask, n_glob), bounds=(lower, upper),
                        x_scale=scale, method="trf", xtol=1e-10, ftol=1e-10, max_nfev=200)
    if not sol.success and sol.status <= 0:
        raise IdentifyError("heave", f"the fit did not converge: {sol.message}")
    return sol, mask


def _jackknife_stderr(pb: _Problem, full: FloatArray, groups: int) -> FloatArray:
    """Grouped delete-one jackknife over interleaved windows (window i in group i mod G).

    Captures what the residual-based errors miss: how much the estimate moves
    with the data it rests on, unmodelled effects included.
    """
    n_w = len(pb.windows)
    estimates = []
    for g in range(groups):
        keep = [i for i in range(n_w) if i % groups != g]
        sol, _ = _solve(pb.subset(keep), full)
        estimates.append(np.asarray(sol.x[: pb.n_glob]))  # type: ignore[attr-defined]
    est = np.array(estimates)
    return np.sqrt((groups - 1) / groups * np.sum((est - est.mean(axis=0)) ** 2, axis=0))


def fit_heave(data: HeaveData, window_s: float = 4.0, fit_delay: bool = True, min_depth_m: float = 0.3,
              jackknife_groups: int = 5) -> HeaveFit:
    """Fit (m_z, d_lin, d_quad, B - W[, delay]) to a run; see the module docstring.

    The standard error of each parameter is the larger of the residual-based
    one (``_stderr``) and the grouped jackknife's (``_jackknife_stderr``).

    Raises:
        IdentifyError: when ``check_excitation`` refuses the run or the fit fails.
    """
    excitation = check_excitation(data)
    dt = data.dt_s
    initial = equation_error_fit(data)
    force = lagged_force(data)
    per_window = max(20, int(round(window_s / dt)))
    depth = np.asarray(data.depth_m, dtype=float)
    windows = _windows(depth, per_window, min_depth_m)
    if len(windows) < 2 * jackknife_groups:
        raise IdentifyError("heave", f"only {len(windows)} windows of {window_s:g} s deeper than {min_depth_m:g} m "
                                     f"(need {2 * jackknife_groups}); fly deeper or longer")
    z_s, w_s, _ = smoothed_states(data)
    firsts = [s for s, _ in windows]
    start = np.array([max(initial["mass_kg"], 1e-3), max(initial["linear_damping_n_s_m"], 0.0),
                      max(initial["quadratic_damping_n_s2_m2"], 0.0), initial["net_buoyancy_n"], 0.01])
    pb = _Problem(force, depth, windows, np.column_stack([z_s[firsts], w_s[firsts]]), start, dt, fit_delay)
    sol, mask = _solve(pb)
    x = np.asarray(sol.x)  # type: ignore[attr-defined]
    stderr = np.maximum(_stderr(sol, pb.n_glob, mask), _jackknife_stderr(pb, x, jackknife_groups))
    names = HEAVE_PARAMETERS + (("delay_s",) if fit_delay else ())
    estimates = {name: _estimate(name, float(x[i]), float(stderr[i])) for i, name in enumerate(names)}
    length = max(e - s for s, e in windows)
    predicted = _predicted(x, pb.n_glob, fit_delay, force, windows, dt, length, len(depth))
    res = depth - predicted
    return HeaveFit(estimates=estimates, excitation=excitation, residual_rms_m=float(np.sqrt(np.nanmean(res ** 2))),
                    predicted_depth_m=predicted, initial=initial, window_s=window_s)


def _sparsity(mask: NDArray[np.bool_], n_glob: int) -> lil_matrix:
    n_w = mask.shape[0]
    rows = int(mask.sum())
    sp = lil_matrix((rows, n_glob + 2 * n_w), dtype=int)
    sp[:, :n_glob] = 1
    r = 0
    for i in range(n_w):
        k = int(mask[i].sum())
        sp[r:r + k, n_glob + 2 * i: n_glob + 2 * i + 2] = 1
        r += k
    return sp


def _stderr(sol: object, n_glob: int, mask: NDArray[np.bool_]) -> FloatArray:
    """Cluster-robust (sandwich) standard errors of the global parameters, windows as clusters.

    Residuals within a window are correlated (repeated sensor samples,
    unmodelled thruster effects); the sandwich (J'J)^-1 (sum_w J_w' r_w r_w' J_w) (J'J)^-1
    allows for that, where the plain Gauss-Newton covariance would be too narrow.
    The larger of the two is used.
    """
    jac = sol.jac.toarray() if hasattr(sol.jac, "toarray") else np.asarray(sol.jac)  # type: ignore[attr-defined]
    res = np.asarray(sol.fun)  # type: ignore[attr-defined]
    dof = max(1, len(res) - jac.shape[1])
    bread = np.linalg.pinv(jac.T @ jac)
    rho = _lag1_autocorrelation(res, mask)
    plain = bread * float(res @ res) / dof * (1.0 + rho) / (1.0 - rho)
    meat = np.zeros_like(bread)
    row = 0
    for count in mask.sum(axis=1):
        g = jac[row:row + count].T @ res[row:row + count]
        meat += np.outer(g, g)
        row += count
    n_w = mask.shape[0]
    sandwich = bread @ meat @ bread * n_w / max(1, n_w - 1)
    var = np.maximum(np.diag(plain), np.diag(sandwich))[:n_glob]
    return np.sqrt(np.clip(var, 0.0, None))


def _lag1_autocorrelation(res: FloatArray, mask: NDArray[np.bool_]) -> float:
    """Lag-1 autocorrelation of the residuals within windows, clipped to [0, 0.999]."""
    grid = np.full(mask.shape, np.nan)
    grid[mask] = res
    a, b = grid[:, :-1].ravel(), grid[:, 1:].ravel()
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 3 or float(np.var(res)) == 0.0:
        return 0.0
    rho = float(np.corrcoef(a[ok], b[ok])[0, 1])
    return min(max(rho, 0.0), 0.999)


def _estimate(name: str, value: float, stderr: float) -> Estimate:
    if name == "net_buoyancy_n":
        trusted = stderr <= max(TRUST_ABS_STDERR_N, TRUST_REL_STDERR * abs(value))
    elif name == "delay_s":
        trusted = True
    else:
        trusted = value > 0.0 and stderr <= TRUST_REL_STDERR * value
    return Estimate(name, value, stderr, UNITS[name], trusted)


def _predicted(x: FloatArray, n_glob: int, fit_delay: bool, force: FloatArray, windows: list[tuple[int, int]],
               dt: float, length: int, n: int) -> FloatArray:
    inits = x[n_glob:].reshape(len(windows), 2)
    z = _delayed(_simulate_windows(x[:4], inits, force, windows, dt, length), (x[4] if fit_delay else 0.0) / dt)
    out = np.full(n, np.nan)
    for i, (s, e) in enumerate(windows):
        out[s:e] = z[i, : e - s]
    return out
