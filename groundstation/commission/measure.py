"""What commissioning measures, from the recorded samples (pure numpy; the flying is ``flights``).

Each function takes the ``vehicle.Row`` samples of one phase and returns plain
numbers, SI units:

- ``imu_noise``: the IMU's vertical acceleration at rest (gravity removed,
  earth frame, as the link integrates HIGHRES_IMU by trapezoids): its bias
  (mean), its white-noise sd from the first differences (a slow true motion
  hardly shows there; taken robustly, so a few jumps do not count) and the
  power spectral density the IMU-aided filter takes (``imu_accel_psd`` = sd^2
  x the sample interval);
- ``depth_noise``: the depth readings at a hold (each 10 Hz reading once, by
  its vehicle stamp): their noise sd (first differences / sqrt 2), and their
  offset from the vehicle's EKF depth and, in SITL, from the true depth;
- ``actuation_delay``: for each open-loop throttle edge, the time from the
  command being sent to the IMU's vertical acceleration being half-way to its
  new level at the loop (link, autopilot, motors, the IMU's own filter and the
  way back: what the loop's ``actuation_delay_s`` stands for);
- ``zero_zone``: the largest small throttle input that moved nothing (the ESCs'
  zero-thrust zone), in microseconds of servo PWM;
- ``step_forces``: the net heave force per unit mass of each open-loop throttle
  step, from the IMU's velocity change, with the drag (module ``calibrate``'s
  integrated heave equation, divided by the mass):
  ``dv = f_k dt - d int v|v| dt``, v the EKF's speed at the step's start plus
  the IMU's change; and ``thrust_map``: ``F_up = c a|a|`` per direction;
- ``depth_scale``: the depth readings' displacement over the IMU's through the heave excitation
  (1 when the depth is computed in the vehicle's water: ``BARO_SPEC_GRAV``);
- ``choose_estimator``: candidate noise figures of the IMU-aided depth filter
  scored on the flight (against the true depth where the vehicle is a
  simulator, else by predicting the readings); ``commission`` reports them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from groundstation.commission.vehicle import Row

PWM_PER_AXIS_US = 400.0
"""Servo microseconds per unit of ArduSub's throttle axis (1500 + 400 u)."""


def _imu_accel(rows: Sequence[Row]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(host time, vehicle time, vertical acceleration m/s^2) at each new IMU stamp."""
    t_host, t_veh, acc = [], [], []
    prev_v, prev_s = math.nan, math.nan
    for r in rows:
        v, s = r.telemetry.imu_velocity_down_m_s, r.telemetry.imu_stamp_s
        if not (math.isfinite(v) and math.isfinite(s)):
            continue
        if math.isfinite(prev_s) and s > prev_s:
            t_host.append(r.t_s)
            t_veh.append(s)
            acc.append((v - prev_v) / (s - prev_s))
        if not math.isfinite(prev_s) or s > prev_s:
            prev_v, prev_s = v, s
    return np.asarray(t_host), np.asarray(t_veh), np.asarray(acc)


@dataclass(frozen=True)
class ImuNoise:
    """The IMU's vertical acceleration at rest."""

    bias_m_s2: float
    sd_m_s2: float
    psd: float
    samples: int
    interval_s: float


MAD_TO_SD = 1.4826
"""A normal distribution's sd over its median absolute deviation."""


def imu_noise(rows: Sequence[Row] | Sequence[Sequence[Row]], skip_s: float = 0.2) -> ImuNoise:
    """Bias, white-noise sd and PSD of the IMU's vertical acceleration (see the module docstring).

    ``rows``: one window's samples, or several windows (e.g. constant open-loop throttle steps:
    the thrusters run, so their vibration counts, while the command does not move; the first
    ``skip_s`` of each is left out).

    Raises:
        ValueError: fewer than 50 IMU samples.
    """
    windows = [rows] if not rows or isinstance(rows[0], Row) else rows
    diffs, accel, dts = [], [], []
    for w in windows:
        _, t, a = _imu_accel(w)  # type: ignore[arg-type]
        if len(windows) > 1 and t.size:
            keep = t >= t[0] + skip_s
            t, a = t[keep], a[keep]
        if a.size > 2:
            diffs.append(np.diff(a))
            accel.append(a)
            dts.append(np.diff(t))
    n = sum(a.size for a in accel)
    if n < 50:
        raise ValueError(f"only {n} IMU samples: is HIGHRES_IMU streaming?")
    dt = float(np.median(np.concatenate(dts)))
    # the link integrates the IMU by trapezoids, so each acceleration seen is the mean of two samples: for a
    # white noise of sd s, its first differences have sd s / sqrt(2) (not s sqrt(2)). Their sd is taken
    # robustly (1.4826 x the median absolute deviation): a few jumps (an attitude message late, a knock)
    # made the sd at rest 0.24 m/s^2 on one flight where the sensor's noise was 0.0006 m/s^2
    d = np.concatenate(diffs)
    sd = float(MAD_TO_SD * np.median(np.abs(d - np.median(d))) * math.sqrt(2.0))
    return ImuNoise(float(np.mean(np.concatenate(accel))), sd, sd * sd * dt, int(n), dt)


@dataclass(frozen=True)
class DepthNoise:
    """The depth readings at a hold."""

    sd_m: float
    readings: int
    rate_hz: float
    offset_ekf_m: float
    offset_truth_m: float


def depth_noise(rows: Sequence[Row]) -> DepthNoise:
    """Noise sd, rate and offsets of the depth readings (see the module docstring).

    Raises:
        ValueError: fewer than 20 distinct readings.
    """
    seen: dict[float, Row] = {}
    for r in rows:
        seen.setdefault(r.telemetry.depth_stamp_s, r)
    readings = [seen[k] for k in sorted(seen)]
    if len(readings) < 20:
        raise ValueError(f"only {len(readings)} depth readings at the hold")
    z = np.array([r.telemetry.depth_m for r in readings])
    stamps = np.array(sorted(seen))
    ekf = np.array([r.ekf_depth_m for r in readings])
    truth = np.array([r.truth_m for r in readings])
    sd = float(np.std(np.diff(z)) / math.sqrt(2.0))
    rate = (len(stamps) - 1) / float(stamps[-1] - stamps[0]) if stamps[-1] > stamps[0] else math.nan
    off_ekf = float(np.nanmean(z - ekf)) if np.isfinite(ekf).any() else math.nan
    off_truth = float(np.nanmean(z - truth)) if np.isfinite(truth).any() else math.nan
    return DepthNoise(sd, len(readings), rate, off_ekf, off_truth)


@dataclass(frozen=True)
class DepthScale:
    """How far the depth readings move per metre the IMU measured (``depth_scale``).

    Attributes:
        ratio: the readings' displacement over the IMU's (1: the depth is computed in the vehicle's water).
        stderr: its standard error.
        readings: the readings it rests on.
    """

    ratio: float
    stderr: float
    readings: int

    def water_differs(self, tolerance: float = 0.01) -> bool:
        """The ratio is off 1 by more than ``tolerance`` and by more than three standard errors."""
        off = abs(self.ratio - 1.0)
        return math.isfinite(off) and off > tolerance and off > 3.0 * self.stderr


def depth_scale(rows: Sequence[Row], window_s: float = 20.0) -> DepthScale:
    """The depth readings' displacement over the IMU's, through a flight with vertical motion.

    The depth comes from pressure through the water's density (ArduSub: 9800 Pa per metre times
    ``BARO_SPEC_GRAV``); the IMU measures the motion itself. The IMU's velocity (``Telemetry``'s
    integral, m/s down) is integrated to a displacement Z(t) and each distinct reading fitted as
    ``z = k Z + c0 + c1 t + c2 t^2``, one quadratic per ``window_s`` (the IMU's bias and the start
    of the integral; longer windows separate k from them better), k common: least squares, its
    standard error from the residuals. In sea water with the fresh-water setting k = 1.025.

    Raises:
        ValueError: too few readings or IMU samples, or too little motion to tell.
    """
    readings: dict[float, float] = {}
    imu: dict[float, float] = {}
    for r in rows:
        t = r.telemetry
        readings.setdefault(t.depth_stamp_s, t.depth_m)
        if math.isfinite(t.imu_stamp_s) and math.isfinite(t.imu_velocity_down_m_s):
            imu.setdefault(t.imu_stamp_s, t.imu_velocity_down_m_s)
    if len(readings) < 50 or len(imu) < 50:
        raise ValueError(f"{len(readings)} depth readings and {len(imu)} IMU samples: too few for the depth's scale")
    it = np.array(sorted(imu))
    iv = np.array([imu[k] for k in it])
    displacement = np.concatenate([[0.0], np.cumsum(0.5 * (iv[1:] + iv[:-1]) * np.diff(it))])
    rt = np.array(sorted(k for k in readings if it[0] <= k <= it[-1]))
    z = np.array([readings[k] for k in rt])
    windows = np.floor((rt - rt[0]) / window_s).astype(int)
    n_w = int(windows.max()) + 1
    design = np.zeros((rt.size, 1 + 3 * n_w))
    design[:, 0] = np.interp(rt, it, displacement)
    local = rt - (rt[0] + windows * window_s)
    rows_ix = np.arange(rt.size)
    for power in range(3):
        design[rows_ix, 1 + 3 * windows + power] = local**power
    keep = np.any(design[:, 1:] != 0.0, axis=0)
    design = np.column_stack([design[:, 0], design[:, 1:][:, keep]])
    coef, *_ = np.linalg.lstsq(design, z, rcond=None)
    residual = z - design @ coef
    dof = rt.size - design.shape[1]
    if dof < 20:
        raise ValueError("too few readings per window for the depth's scale")
    cov = np.linalg.pinv(design.T @ design) * float(residual @ residual) / dof
    stderr = math.sqrt(max(float(cov[0, 0]), 0.0))
    if not stderr < 0.05:
        raise ValueError(f"too little vertical motion to tell the depth's scale (+-{stderr:.2f})")
    return DepthScale(float(coef[0]), stderr, int(rt.size))


def actuation_delay(
    rows: Sequence[Row], edges: Sequence[float], pre_s: float = 0.15, plateau_s: tuple[float, float] = (0.15, 0.3)
) -> list[float]:
    """Command -> half-way IMU response times, s, one per edge (host send times); NaN where unclear.

    Before the edge the acceleration is at one level (the median over ``pre_s``), on the plateau
    (``plateau_s`` after it) at another; the pulse shows when the two differ by more than four
    standard errors of their difference (the samples' own noise: 0.18 m/s^2 on ArduSub's SITL Heavy
    armed, where a 0.15 throttle pulse moves the level by about 0.3 m/s^2). The response time is the
    change point: where the samples from the edge to the plateau's end split best (least squares)
    into a part at the first level and a part at the second, which for a ramp is its half-way point,
    and is not fooled by one noisy sample crossing half-way early.
    """
    t, _, a = _imu_accel(rows)
    out = []
    for t0 in edges:
        before = a[(t >= t0 - pre_s) & (t < t0)]
        after = a[(t >= t0 + plateau_s[0]) & (t < t0 + plateau_s[1])]
        if before.size < 3 or after.size < 3:
            out.append(math.nan)
            continue
        base, level = float(np.median(before)), float(np.median(after))
        stderr = math.sqrt(float(np.var(before)) / before.size + float(np.var(after)) / after.size) + 1e-6
        if abs(level - base) < 4.0 * stderr:
            out.append(math.nan)
            continue
        sel = (t >= t0) & (t < t0 + plateau_s[1])
        ts, xs = t[sel], a[sel]
        if xs.size < 2:
            out.append(math.nan)
            continue
        # cost of splitting before sample k: the first k at the base level, the rest at the new one
        at_base = np.concatenate([[0.0], np.cumsum((xs - base) ** 2)])
        at_level = np.concatenate([np.cumsum(((xs - level) ** 2)[::-1])[::-1], [0.0]])
        k = int(np.argmin(at_base + at_level))
        if k == 0:
            out.append(float(ts[0] - t0))
        elif k == xs.size:
            out.append(math.nan)  # never reached the new level inside the window
        else:
            out.append(float(0.5 * (ts[k - 1] + ts[k]) - t0))
    return out


@dataclass(frozen=True)
class ZoneWindow:
    """One small open-loop throttle input and the acceleration change it caused."""

    level: float
    accel_change_m_s2: float
    noise_m_s2: float


def window_accel(rows: Sequence[Row], skip_s: float = 0.25) -> tuple[float, float]:
    """Mean vertical acceleration over a window's samples (the first ``skip_s`` left out) and its sd."""
    t, _, a = _imu_accel(rows)
    if t.size == 0:
        return math.nan, math.nan
    sel = t >= t[0] + skip_s
    x = a[sel] if sel.sum() >= 3 else a
    return float(np.mean(x)), float(np.std(x) / math.sqrt(max(1, x.size)))


def zero_zone(windows: Sequence[ZoneWindow], min_change_m_s2: float = 0.01) -> float:
    """The zero-thrust zone's half-width, us: between the largest level that moved nothing and the
    smallest that moved the vehicle (NaN if every level moved it or none did)."""
    moved = {}
    for w in windows:
        threshold = max(min_change_m_s2, 4.0 * w.noise_m_s2)
        moved.setdefault(abs(w.level), []).append(abs(w.accel_change_m_s2) > threshold)
    levels = sorted(moved)
    still = [lv for lv in levels if not any(moved[lv])]
    moving = [lv for lv in levels if all(moved[lv])]
    if not still or not moving:
        return math.nan
    lo = max(still)
    hi = min([lv for lv in moving if lv > lo], default=math.nan)
    return 0.5 * (lo + hi) * PWM_PER_AXIS_US if math.isfinite(hi) else math.nan


@dataclass(frozen=True)
class StepForces:
    """Net heave force per unit mass of each throttle step (+ down), and the drag per unit mass."""

    levels: tuple[float, ...]
    force_per_mass: tuple[float, ...]
    drag_per_mass: float
    residual_m_s: float


def step_forces(steps: Sequence[tuple[float, Sequence[Row]]], skip_s: float = 0.1) -> StepForces:
    """Least squares of ``dv = f_k dt - d int v|v| dt`` over every step (vehicle time, IMU velocity).

    Args:
        steps: (throttle level, the step's samples) in flying order.

    Raises:
        ValueError: a step with too few IMU samples.
    """
    rows_a, rows_b = [], []
    n = len(steps)
    for k, (_level, rows) in enumerate(steps):
        pts = [
            (r.telemetry.imu_stamp_s, r.telemetry.imu_velocity_down_m_s, r.telemetry.vehicle_depth_rate_m_s)
            for r in rows
            if math.isfinite(r.telemetry.imu_stamp_s) and math.isfinite(r.telemetry.imu_velocity_down_m_s)
        ]
        uniq: dict[float, tuple[float, float]] = {}
        for s, v, w in pts:
            uniq.setdefault(s, (v, w))
        ts = np.array(sorted(uniq))
        if ts.size < 10:
            raise ValueError(f"throttle step {k}: only {ts.size} IMU samples")
        ts = ts[ts >= ts[0] + skip_s]
        vi = np.array([uniq[s][0] for s in ts])
        w0 = uniq[ts[0]][1]
        v = (w0 if math.isfinite(w0) else 0.0) + (vi - vi[0])
        vv = v * np.abs(v)
        integral = np.concatenate([[0.0], np.cumsum(0.5 * (vv[1:] + vv[:-1]) * np.diff(ts))])
        for i in range(1, ts.size):
            row = np.zeros(n + 1)
            row[k], row[-1] = ts[i] - ts[0], -integral[i]
            rows_a.append(row)
            rows_b.append(v[i] - v[0])
    a, b = np.array(rows_a), np.array(rows_b)
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    resid = float(np.sqrt(np.mean((b - a @ sol) ** 2)))
    return StepForces(tuple(float(s[0]) for s in steps), tuple(map(float, sol[:-1])), float(sol[-1]), resid)


@dataclass(frozen=True)
class ThrustMap:
    """Up-force per unit mass against the throttle axis a: ``c_up a|a|`` (a > 0), ``c_down a|a|`` (a < 0)."""

    c_up_per_kg: float
    c_down_per_kg: float
    neutral_force_per_kg: float
    points: tuple[tuple[float, float], ...]


def thrust_map(forces: StepForces, zone: float) -> ThrustMap:
    """Fit the two directions of the heave thrust map from the steps (outside the zone ``zone``, axis units).

    Raises:
        ValueError: no neutral step, or a direction without steps.
    """
    neutral = [f for lv, f in zip(forces.levels, forces.force_per_mass) if lv == 0.0]
    if not neutral:
        raise ValueError("the throttle steps need a neutral one (the net buoyancy)")
    f0 = float(np.mean(neutral))
    pts = tuple((lv, -(f - f0)) for lv, f in zip(forces.levels, forces.force_per_mass) if lv != 0.0)

    def fit(sign: float) -> float:
        sel = [(a, u) for a, u in pts if a * sign > zone]
        if not sel:
            raise ValueError(f"no throttle step {'up' if sign > 0 else 'down'} outside the zero zone")
        x = np.array([a * abs(a) for a, _ in sel])
        y = np.array([u for _, u in sel])
        return float(x @ y / (x @ x))

    return ThrustMap(fit(1.0), fit(-1.0), f0, pts)


PSD_CANDIDATES = (1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4)
"""The IMU noise densities the flight chooses from, (m/s^2)^2/Hz."""

BIAS_PSD_CANDIDATES = (1e-11, 1e-10, 1e-9)
"""The accelerometer bias random walks the flight chooses from, (m/s^2)^2/s."""

HOLD_PHASES = ("hold", "delay-hold", "zone-hold", "steps-hold")
"""The flight's phases where the loop holds a depth (what the chosen estimate is scored on, with truth)."""

SCORED_SPEED_M_S = 0.05
"""Samples where the true depth moves faster than this are not scored (the estimate's and SIM_STATE's
stamps differ by up to a sample: at speed that, not the estimate, would dominate the error), m/s."""

TRUTH_SCORED = "the error against the true depth (SIM_STATE) at the flight's holds, sd (its mean removed)"
PREDICTION_SCORED = "the error of 1 s predictions of the depth readings from the IMU alone, rms"


@dataclass(frozen=True)
class EstimatorChoice:
    """The IMU-aided depth filter's noise figures chosen from a flight.

    Attributes:
        accel_psd: IMU acceleration noise density, (m/s^2)^2/Hz (``imu_accel_psd``).
        bias_psd: accelerometer bias random walk, (m/s^2)^2/s (``imu_bias_psd``).
        scores_m: per (accel_psd, bias_psd) candidate, its error, m (``scored_on`` says which).
        scored_on: what the candidates were scored on (``TRUTH_SCORED`` or ``PREDICTION_SCORED``).
    """

    accel_psd: float
    bias_psd: float
    scores_m: dict[tuple[float, float], float]
    scored_on: str


def choose_estimator(
    rows: Sequence[Row],
    depth_sd_m: float,
    accel_candidates: Sequence[float] = PSD_CANDIDATES,
    bias_candidates: Sequence[float] = BIAS_PSD_CANDIDATES,
    horizon_s: float = 1.0,
    every: int = 3,
) -> EstimatorChoice:
    """The IMU-aided depth filter's (accel_psd, bias_psd) that scores best on the flight's own samples.

    ``commission`` writes neither choice: it gives one ``accel_candidates``, the accelerometer's own
    noise at rest, and reports the bias random walks' scores beside the steady bias it writes. On
    ArduSub's SITL the density and the bias walk that scored best against the true depth at the
    flight's holds (1e-7, 1e-9) each held a buoyancy step worse than the sensor's noise and a steady bias.

    For each candidate pair, the loop's IMU-aided filter (``control.estimation``'s, as the loop runs
    it) is run over the recorded samples. Where the vehicle reports its true depth (a simulator's
    SIM_STATE), a candidate is scored on what the loop holds on: the estimate's error against the true
    depth at the flight's holds (``HOLD_PHASES``, slow samples only), its mean (the depth sensor's
    offset, which no filter removes) taken out. A vehicle has no truth: from the filter's state at every
    ``every``-th reading the IMU alone carries it ``horizon_s`` ahead (``imu_depth_kalman.predict``, the
    filter's own model) and the error against the reading there is scored. A density that trusts the
    IMU too much drifts on its bias and noise, one that trusts it too little follows the noisy
    readings: both score worse.
    """
    from groundstation.control.estimation.imu_depth_kalman import ImuKalmanParams

    truth = _truth_samples(rows)
    scores: dict[tuple[float, float], float] = {}
    for a in accel_candidates:
        for b in bias_candidates:
            p = ImuKalmanParams(accel_psd=a, bias_psd=b, depth_sd_m=max(depth_sd_m, 1e-4))
            scores[(a, b)] = (
                _truth_error(rows, p, truth) if truth is not None else _prediction_error(rows, p, horizon_s, every)
            )
    best = min(scores, key=lambda c: scores[c])
    return EstimatorChoice(best[0], best[1], scores, TRUTH_SCORED if truth is not None else PREDICTION_SCORED)


def _fusion(p: Any) -> Any:
    from groundstation.control.estimation.depth_fusion import DepthFusion, FusionParams

    return DepthFusion(fusion=FusionParams(mode="imu", imu=p))


def _truth_samples(rows: Sequence[Row]) -> set[int] | None:
    """Indices of the rows scored against the true depth (a new reading, at a hold, slow), or None
    when the flight has no truth for most of its holds."""
    held = [i for i, r in enumerate(rows) if r.phase in HOLD_PHASES]
    known = [i for i in held if math.isfinite(rows[i].truth_m)]
    if not held or len(known) < 0.5 * len(held):
        return None
    t = np.array([rows[i].t_s for i in known])
    z = np.array([rows[i].truth_m for i in known])
    speed = np.abs(np.gradient(z, t)) if len(known) > 2 else np.zeros(len(known))
    slow = {i for i, v in zip(known, speed) if v < SCORED_SPEED_M_S}
    new_reading, last = set(), math.nan
    for i, r in enumerate(rows):
        if r.telemetry.depth_stamp_s != last:
            last = r.telemetry.depth_stamp_s
            new_reading.add(i)
    return slow & new_reading


def _truth_error(rows: Sequence[Row], p: Any, scored: set[int], warm_up: int = 50) -> float:
    fusion, errors, count, last = _fusion(p), [], 0, math.nan
    for i, r in enumerate(rows):
        fusion.observe(r.telemetry)
        if r.telemetry.depth_stamp_s != last:
            last = r.telemetry.depth_stamp_s
            count += 1
        if i in scored and count > warm_up and fusion.imu_state is not None:
            errors.append(fusion.depth_m - r.truth_m)
    return float(np.std(errors)) if len(errors) > 10 else math.inf


def _prediction_error(rows: Sequence[Row], p: Any, horizon_s: float, every: int) -> float:
    from groundstation.control.estimation import imu_depth_kalman as kf

    imu: dict[float, float] = {}
    readings: dict[float, float] = {}
    for r in rows:
        t = r.telemetry
        if math.isfinite(t.imu_stamp_s) and math.isfinite(t.imu_velocity_down_m_s):
            imu.setdefault(t.imu_stamp_s, t.imu_velocity_down_m_s)
        readings.setdefault(t.depth_stamp_s, t.depth_m)
    it = np.array(sorted(imu))
    iv = np.array([imu[k] for k in it])
    rt = np.array(sorted(readings))
    rz = np.array([readings[k] for k in rt])
    fusion = _fusion(p)
    anchors: list[Any] = []
    last_stamp, count = math.nan, 0
    for r in rows:
        t = r.telemetry
        fusion.observe(t)
        if t.depth_stamp_s != last_stamp:
            last_stamp = t.depth_stamp_s
            count += 1
            if count % every == 0 and fusion.imu_state is not None and count > 50:
                anchors.append(fusion.imu_state)
    errors = []
    for s in anchors:
        target = s.t_s + horizon_s
        k = int(np.searchsorted(rt, target))
        if k >= rt.size:
            break
        lo, hi = int(np.searchsorted(it, s.t_s, side="right")), int(np.searchsorted(it, rt[k], side="right"))
        state, v0 = s, float(np.interp(s.t_s, it, iv))
        for j in range(lo, hi):
            if it[j] - state.t_s > p.imu_gap_s:
                break
            state = kf.predict(p, state, float(iv[j]) - v0, float(it[j]), p.accel_psd)
            v0 = float(iv[j])
        else:
            state = state._replace(depth_m=state.depth_m + state.depth_rate_m_s * (rt[k] - state.t_s))
            errors.append(rz[k] - state.depth_m)
    return float(np.sqrt(np.mean(np.square(errors)))) if errors else math.inf
