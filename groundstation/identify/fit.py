"""Fit the one-axis model RPD needs from a recorded run: pure numpy/scipy, no I/O.

An axis with the others near rest and roll and pitch near zero (docs/design.md §6,
the paper's eq. 1 reduced to one diagonal entry of M, D and g) is

    m_a q_dd = tau_a - (d_lin + d_quad |q_dot|) q_dot - b_a

- heave (``HEAVE``): q = z (m, down), tau = the thrusters' earth heave force (N),
  m_a = m - Z_wdot, b_a = B - W (N, positive floats up);
- yaw (``YAW``): q = the heading psi (rad, unwrapped), tau = the thrusters' yaw
  moment N (N m), m_a = I_z - N_rdot, b_a a constant yaw moment (N m: a tether's
  twist, an asymmetric hull in a current; no restoring in yaw).

The fit estimates theta = (m_a, d_lin, d_quad, b_a) and the measurement delay in two steps:

1. Equation error on zero-phase smoothed signals (Savitzky-Golay derivatives of
   depth, the same smoothing on the force): a linear least-squares start.
2. Output error by multiple shooting (``scipy.optimize.least_squares``): the
   run is cut into windows; each window is simulated from its own initial depth
   and rate (free parameters) with the applied force, through the ONE
   one-axis model of ``groundstation.core.model`` (``heave_acceleration``, whose
   ``HeaveParams`` hold any axis' four numbers); the residual is measured minus
   simulated position. Output error is unbiased under sensor noise, which
   biases step 1; the windows keep an open-loop integrator from drifting.

Standard errors come from the Jacobian at the optimum (Gauss-Newton
covariance scaled by the residual variance), inflated by (1 + rho) / (1 - rho)
with rho the lag-1 autocorrelation of the residuals: the loop logs each sensor
sample several times and unmodelled effects (thruster deadband, lag) make
neighbouring residuals alike, so there are fewer independent samples than
ticks. 95 % intervals are +-1.96 standard errors.

For heave, samples shallower than ``min_depth_m`` are left out (where the hull
breaches, buoyancy depends on depth and the model does not hold).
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

#: Relative standard error above which a parameter is flagged as not to be trusted.
TRUST_REL_STDERR = 0.10
#: Cap on the output-error solver's function evaluations, a guard against a fit that wanders: at the
#: shipped tolerance the heave fits of our simulator's runs and .tlogs converge in tens; commission's yaw
#: fit (its own 1e-6) took up to about 350, and one of its jackknife refits more than this (``_solve``).
MAX_EVALUATIONS = 1000


@dataclass(frozen=True)
class AxisSpec:
    """What is fitted on one axis: names, units and the excitation the guard rails ask for.

    Attributes:
        axis: "heave" or "yaw" (the name in errors and in the overlay).
        index: the axis' entry in the 6-vectors of the preset (2 heave, 5 yaw).
        parameters: names of (m_a, d_lin, d_quad, b_a), in that order.
        units: unit of each parameter, and of the delay.
        position_unit / rate_unit / accel_unit / effort_unit: of q, q_dot, q_dd and tau.
        min_span / min_speed_sd / min_top_speed / min_accel_sd: excitation needed
            (span of q, sd and max of |q_dot|, sd of q_dd).
        bias_trust_abs: absolute standard error below which b_a (which may be near 0) is trusted.
        uses_min_depth: leave out samples shallower than ``min_depth_m`` (heave only).
        solver_tol: least squares' ftol and xtol. At 1e-10 the refits of the jackknife crept along a
            flat valley for hundreds of evaluations (more than ``MAX_EVALUATIONS`` on some .tlog flights,
            and the yaw fit's tiny residuals likewise); 1e-8 stops in tens, with estimates that differ
            by less than a hundredth of their standard errors.
    """

    axis: str
    index: int
    parameters: tuple[str, str, str, str]
    units: dict[str, str]
    position_unit: str
    rate_unit: str
    accel_unit: str
    effort_unit: str
    min_span: float
    min_speed_sd: float
    min_top_speed: float
    min_accel_sd: float
    bias_trust_abs: float
    uses_min_depth: bool
    solver_tol: float = 1e-8


HEAVE = AxisSpec(
    "heave",
    2,
    ("mass_kg", "linear_damping_n_s_m", "quadratic_damping_n_s2_m2", "net_buoyancy_n"),
    {
        "mass_kg": "kg",
        "linear_damping_n_s_m": "N s/m",
        "quadratic_damping_n_s2_m2": "N s^2/m^2",
        "net_buoyancy_n": "N",
        "delay_s": "s",
    },
    "m",
    "m/s",
    "m/s^2",
    "N",
    min_span=0.1,
    min_speed_sd=0.03,
    min_top_speed=0.15,
    min_accel_sd=0.02,
    bias_trust_abs=0.3,
    uses_min_depth=True,
)
YAW = AxisSpec(
    "yaw",
    5,
    ("inertia_kg_m2", "linear_damping_n_m_s_rad", "quadratic_damping_n_m_s2_rad2", "yaw_moment_bias_n_m"),
    {
        "inertia_kg_m2": "kg m^2",
        "linear_damping_n_m_s_rad": "N m s/rad",
        "quadratic_damping_n_m_s2_rad2": "N m s^2/rad^2",
        "yaw_moment_bias_n_m": "N m",
        "delay_s": "s",
    },
    "rad",
    "rad/s",
    "rad/s^2",
    "N m",
    min_span=0.5,
    min_speed_sd=0.1,
    min_top_speed=0.4,
    min_accel_sd=0.1,
    bias_trust_abs=0.05,
    uses_min_depth=False,
)
AXIS_SPECS = {"heave": HEAVE, "yaw": YAW}
#: Parameter names of the heave fit (kept for callers that fit heave only).
HEAVE_PARAMETERS = HEAVE.parameters


class IdentifyError(ValueError):
    """The run cannot be fitted: names the axis and the reason."""

    def __init__(self, axis: str, reason: str) -> None:
        self.axis, self.reason = axis, reason
        super().__init__(f"{axis}: {reason}")


@dataclass(frozen=True)
class AxisData:
    """The samples a one-axis fit uses, one per control tick.

    Attributes:
        t_s: tick times, s, strictly increasing and evenly spaced.
        position: the measured q at the tick (the sensor's value): depth z, m, positive down; or the
            heading psi, rad, unwrapped (NED: positive turns from north to east).
        effort: the force (heave, earth frame, N, positive down) or moment (yaw, N m) the thrusters
            were commanded to deliver.
        thrust_time_constant_s: first-order lag of the thrusters, s (0: none).
        axis: which axis (units, guard rails, names).
    """

    t_s: FloatArray
    position: FloatArray
    effort: FloatArray
    thrust_time_constant_s: float = 0.0
    axis: AxisSpec = HEAVE

    @property
    def dt_s(self) -> float:
        """The tick period, s."""
        return float(np.median(np.diff(self.t_s)))


@dataclass(frozen=True)
class Excitation:
    """How much the run moved: what the guard rails judge (units of the axis: m or rad, per s, per s^2).

    Attributes:
        duration_s: length of the run, s.
        span: max - min smoothed position.
        speed_sd: standard deviation of the smoothed rate.
        speed_max: largest |rate|.
        accel_sd: standard deviation of the smoothed acceleration.
    """

    duration_s: float
    span: float
    speed_sd: float
    speed_max: float
    accel_sd: float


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
class AxisFit:
    """The result of ``fit_axis``.

    Attributes:
        axis: which axis.
        estimates: the axis' four parameters (``axis.parameters``: for heave mass_kg = m + m_A,
            linear and quadratic damping, net buoyancy B - W) and delay_s.
        excitation: what the run contained.
        residual_rms: RMS of measured minus predicted position (m or rad).
        predicted_position: the model's position at every tick (for the fit-quality figure).
        initial: the equation-error start (same names, values only).
        window_s: multiple-shooting window, s.
    """

    axis: AxisSpec
    estimates: dict[str, Estimate]
    excitation: Excitation
    residual_rms: float
    predicted_position: FloatArray
    initial: dict[str, float]
    window_s: float

    def model_params(self) -> HeaveParams:
        """The fitted one-axis model in the form the one-axis equation takes (``HeaveParams``)."""
        m, d1, d2, b = (self.estimates[k].value for k in self.axis.parameters)
        return HeaveParams(mass_kg=m, linear_damping_n_s_m=d1, quadratic_damping_n_s2_m2=d2, restoring_n=b)

    def untrusted(self) -> list[str]:
        """Names of the estimates whose intervals are too wide to trust."""
        return [k for k, e in self.estimates.items() if not e.trusted]


# --------------------------------------------------------------------------- smoothing and guard rails


def _savgol_window(dt_s: float, seconds: float, n: int) -> int:
    w = max(5, int(round(seconds / dt_s)) | 1)
    return min(w, (n - 1) | 1 if n % 2 == 0 else n)


def smoothed_states(data: AxisData, window_s: float = 0.6) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Zero-phase smoothed position, rate and acceleration (m or rad, per s, per s^2)."""
    n, dt = len(data.t_s), data.dt_s
    w = _savgol_window(dt, window_s, n)
    q = savgol_filter(data.position, w, 3)
    rate = savgol_filter(data.position, w, 3, deriv=1, delta=dt)
    acc = savgol_filter(data.position, w, 3, deriv=2, delta=dt)
    return q, rate, acc


def excitation_of(data: AxisData) -> Excitation:
    """Summarise how much the run excites the axis."""
    q, w, a = smoothed_states(data)
    return Excitation(
        duration_s=float(data.t_s[-1] - data.t_s[0]),
        span=float(np.ptp(q)),
        speed_sd=float(np.std(w)),
        speed_max=float(np.max(np.abs(w))),
        accel_sd=float(np.std(a)),
    )


def check_excitation(data: AxisData, min_duration_s: float = 30.0) -> Excitation:
    """Refuse a run that cannot identify the axis' model, saying which axis and why.

    Raises:
        IdentifyError: too short, no motion, no speed range for the two
            damping terms, or no acceleration for the mass (inertia).
    """
    a = data.axis
    if len(data.t_s) < 100:
        raise IdentifyError(a.axis, f"only {len(data.t_s)} armed ticks; need a run of at least {min_duration_s:.0f} s")
    ex = excitation_of(data)
    hint = f"fly an excitation with `groundstation identify --fly --axis {a.axis}`"
    pu, ru, au = a.position_unit, a.rate_unit, a.accel_unit
    if ex.duration_s < min_duration_s:
        raise IdentifyError(a.axis, f"the run is {ex.duration_s:.1f} s long, need >= {min_duration_s:.0f} s; {hint}")
    if ex.speed_sd < a.min_speed_sd or ex.span < a.min_span:
        raise IdentifyError(
            a.axis,
            f"the vehicle hardly moved (span {ex.span:.3f} {pu}, rate sd {ex.speed_sd:.3f} "
            f"{ru}; need >= {a.min_span:g} {pu} and >= {a.min_speed_sd:g} {ru}): a steady hold "
            f"shows only the constant term; {hint}",
        )
    if ex.speed_max < a.min_top_speed:
        raise IdentifyError(
            a.axis,
            f"top speed {ex.speed_max:.3f} {ru} < {a.min_top_speed:g} {ru}: linear and "
            f"quadratic damping cannot be told apart; {hint}",
        )
    if ex.accel_sd < a.min_accel_sd:
        raise IdentifyError(
            a.axis,
            f"acceleration sd {ex.accel_sd:.4f} {au} < {a.min_accel_sd:g} {au}: the "
            f"{a.parameters[0].split('_')[0]} is not identifiable; {hint}",
        )
    if not (np.all(np.isfinite(data.position)) and np.all(np.isfinite(data.effort))):
        raise IdentifyError(a.axis, "the run has non-finite position or force samples")
    return ex


def lagged_force(data: AxisData) -> FloatArray:
    """The commanded force through the thrusters' first-order lag (exact for piecewise-constant input)."""
    tau = data.thrust_time_constant_s
    if tau <= 0.0:
        return np.asarray(data.effort, dtype=float)
    alpha = 1.0 - math.exp(-data.dt_s / tau)
    out = np.empty_like(data.effort, dtype=float)
    acc = float(data.effort[0])
    for i, f in enumerate(data.effort):
        out[i] = acc
        acc += alpha * (float(f) - acc)
    return out


# --------------------------------------------------------------------------- step 1: equation error


def equation_error_fit(data: AxisData) -> dict[str, float]:
    """Linear least squares of m a + d1 w + d2 |w| w + (B - W) = F on smoothed signals."""
    _, w, a = smoothed_states(data)
    n = len(data.t_s)
    force = savgol_filter(lagged_force(data), _savgol_window(data.dt_s, 0.6, n), 3)
    regressors = np.column_stack([a, w, np.abs(w) * w, np.ones_like(w)])
    theta, *_ = np.linalg.lstsq(regressors, force, rcond=None)
    return dict(zip(data.axis.parameters, map(float, theta)))


# --------------------------------------------------------------------------- step 2: output error


def _windows(position: FloatArray, per_window: int, min_depth_m: float | None) -> list[tuple[int, int]]:
    """Consecutive windows of ``per_window`` ticks, all deeper than ``min_depth_m`` (if given: heave)."""
    n = len(position)
    deep = position >= min_depth_m if min_depth_m is not None else np.ones(n, dtype=bool)
    out = []
    for s in range(0, n - per_window // 2, per_window):
        e = min(s + per_window, n)
        if e - s >= 10 and bool(np.all(deep[s:e])):
            out.append((s, e))
    return out


def _simulate_windows(
    theta: FloatArray, inits: FloatArray, force: FloatArray, windows: list[tuple[int, int]], dt_s: float, length: int
) -> FloatArray:
    """Position of every window simulated from its own (q0, q_dot0), as a (windows x length) array.

    Midpoint (RK2) steps of the one one-axis model, vectorised over the windows;
    past a short window's end the values are padding, ignored by the caller.
    """
    hp = HeaveParams(
        mass_kg=float(theta[0]),
        linear_damping_n_s_m=float(theta[1]),
        quadratic_damping_n_s2_m2=float(theta[2]),
        restoring_n=float(theta[3]),
    )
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
    axis: str = "heave"
    tol: float = 1e-10

    @property
    def n_glob(self) -> int:
        return 5 if self.fit_delay else 4

    def subset(self, keep: list[int]) -> _Problem:
        return _Problem(
            self.force,
            self.depth,
            [self.windows[i] for i in keep],
            self.inits[keep],
            self.start,
            self.dt_s,
            self.fit_delay,
            self.axis,
            self.tol,
        )


def _solve(pb: _Problem, start: FloatArray | None = None, refit: bool = False) -> tuple[object, NDArray[np.bool_]]:
    """Least squares over the windows of ``pb``; returns (scipy result, residual mask).

    ``refit``: a jackknife refit, started from the full fit's optimum. One that runs out of
    evaluations has still only lowered its cost from there, so where it stopped is its estimate
    (on a yaw flight over our simulator's face one refit crawled past ``MAX_EVALUATIONS`` along a
    flat valley while the full fit converged in 345).
    """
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
    scale = np.concatenate([np.abs(pb.start[:n_glob]) + [1.0, 1.0, 1.0, 1.0, 0.01][:n_glob], np.full(2 * n_w, 0.1)])
    sol = least_squares(
        residuals,
        x0,
        jac_sparsity=_sparsity(mask, n_glob),
        bounds=(lower, upper),
        x_scale=scale,
        method="trf",
        xtol=pb.tol,
        ftol=pb.tol,
        max_nfev=MAX_EVALUATIONS,
    )
    if not sol.success and sol.status <= 0 and not (refit and sol.status == 0):
        raise IdentifyError(pb.axis, f"the fit did not converge: {sol.message}")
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
        sol, _ = _solve(pb.subset(keep), full, refit=True)
        estimates.append(np.asarray(sol.x[: pb.n_glob]))  # type: ignore[attr-defined]
    est = np.array(estimates)
    return np.sqrt((groups - 1) / groups * np.sum((est - est.mean(axis=0)) ** 2, axis=0))


def fit_axis(
    data: AxisData, window_s: float = 4.0, fit_delay: bool = True, min_depth_m: float = 0.3, jackknife_groups: int = 5
) -> AxisFit:
    """Fit (m_a, d_lin, d_quad, b_a[, delay]) of ``data.axis`` to a run; see the module docstring.

    The standard error of each parameter is the larger of the residual-based
    one (``_stderr``) and the grouped jackknife's (``_jackknife_stderr``).
    ``min_depth_m`` applies to heave only.

    Raises:
        IdentifyError: when ``check_excitation`` refuses the run or the fit fails.
    """
    spec = data.axis
    excitation = check_excitation(data)
    dt = data.dt_s
    initial = equation_error_fit(data)
    force = lagged_force(data)
    per_window = max(20, int(round(window_s / dt)))
    position = np.asarray(data.position, dtype=float)
    windows = _windows(position, per_window, min_depth_m if spec.uses_min_depth else None)
    if len(windows) < 2 * jackknife_groups:
        where = f" deeper than {min_depth_m:g} m" if spec.uses_min_depth else ""
        raise IdentifyError(
            spec.axis,
            f"only {len(windows)} windows of {window_s:g} s{where} (need {2 * jackknife_groups}); fly deeper or longer",
        )
    q_s, w_s, _ = smoothed_states(data)
    firsts = [s for s, _ in windows]
    m0, d10, d20, b0 = (initial[k] for k in spec.parameters)
    start = np.array([max(m0, 1e-3), max(d10, 0.0), max(d20, 0.0), b0, 0.01])
    pb = _Problem(
        force,
        position,
        windows,
        np.column_stack([q_s[firsts], w_s[firsts]]),
        start,
        dt,
        fit_delay,
        spec.axis,
        spec.solver_tol,
    )
    sol, mask = _solve(pb)
    x = np.asarray(sol.x)  # type: ignore[attr-defined]
    stderr = np.maximum(_stderr(sol, pb.n_glob, mask), _jackknife_stderr(pb, x, jackknife_groups))
    names = spec.parameters + (("delay_s",) if fit_delay else ())
    estimates = {name: _estimate(spec, name, float(x[i]), float(stderr[i])) for i, name in enumerate(names)}
    length = max(e - s for s, e in windows)
    predicted = _predicted(x, pb.n_glob, fit_delay, force, windows, dt, length, len(position))
    res = position - predicted
    return AxisFit(
        axis=spec,
        estimates=estimates,
        excitation=excitation,
        residual_rms=float(np.sqrt(np.nanmean(res**2))),
        predicted_position=predicted,
        initial=initial,
        window_s=window_s,
    )


def _sparsity(mask: NDArray[np.bool_], n_glob: int) -> lil_matrix:
    n_w = mask.shape[0]
    rows = int(mask.sum())
    sp = lil_matrix((rows, n_glob + 2 * n_w), dtype=int)
    sp[:, :n_glob] = 1
    r = 0
    for i in range(n_w):
        k = int(mask[i].sum())
        sp[r : r + k, n_glob + 2 * i : n_glob + 2 * i + 2] = 1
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
        g = jac[row : row + count].T @ res[row : row + count]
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


def _estimate(spec: AxisSpec, name: str, value: float, stderr: float) -> Estimate:
    if name == spec.parameters[3]:  # the constant term may be near zero
        trusted = stderr <= max(spec.bias_trust_abs, TRUST_REL_STDERR * abs(value))
    elif name == "delay_s":
        trusted = True
    else:
        trusted = value > 0.0 and stderr <= TRUST_REL_STDERR * value
    return Estimate(name, value, stderr, spec.units[name], trusted)


def _predicted(
    x: FloatArray,
    n_glob: int,
    fit_delay: bool,
    force: FloatArray,
    windows: list[tuple[int, int]],
    dt: float,
    length: int,
    n: int,
) -> FloatArray:
    inits = x[n_glob:].reshape(len(windows), 2)
    z = _delayed(_simulate_windows(x[:4], inits, force, windows, dt, length), (x[4] if fit_delay else 0.0) / dt)
    out = np.full(n, np.nan)
    for i, (s, e) in enumerate(windows):
        out[s:e] = z[i, : e - s]
    return out
