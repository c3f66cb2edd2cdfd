"""``groundstation calibrate``: fly throttle steps on an ArduSub vehicle and fit heave force against input.

What ArduSub does with MANUAL_CONTROL in MANUAL mode is read from its source
(``drivers.mavlink.codec``: ``transform_manual_control_to_rc_override``, RC
``norm_input``, ``AP_Motors6DOF`` mixing, ``calc_thrust_to_pwm``); what the
thrusters then push is the vehicle's physics, which only flying shows. So:

1. hold ``depth_m`` with PD (``hold_s``), then command one raw throttle axis
   value ``a`` (MANUAL_CONTROL z through the link's mixer inverse) for
   ``step_s`` or until the depth leaves [``min_depth_m``, ``max_depth_m``];
   repeat for every level (and once more at a = 0 with ``SIM_BUOYANCY``
   raised by ``buoyancy_check_n`` on SITL, to measure how a SIM_BUOYANCY
   newton acts in the rigid-body model);
2. check the firmware's servo outputs during each step against the PWM the
   source predicts for that input (``pwm_error_us``: scaling and mixing);
3. fit, over all steps at once, the heave equation integrated from each
   step's start (no differentiation of noisy data), with the EKF's vertical
   speed v (down) and the preset's heave mass m:

       m (v(t) - v(t0)) = F_k (t - t0) - D int v|v| dt

   (F_k the net force down of step k, D quadratic drag), in the vehicle's
   own time (the EKF stamps: SITL may run slower than the wall clock on a
   busy machine), then
   F_up(a) = -(F_k - F_0) = k a|a| outside the zero zone.

Writes ``calibration.json`` and the ``[ardusub.heave_map]`` TOML table
(``calibration.toml``); ``--write-preset`` puts the table into the preset
between ``# BEGIN heave_map`` / ``# END heave_map`` marks.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from drivers.ardusub.mixing import AXES, mix
from drivers.mavlink import codec
from groundstation.cli import values
from groundstation.config.gains import controller_factory
from groundstation.config.load import ConfigError, load_vehicle, vehicle_path
from groundstation.core.types import ThrusterCommand
from groundstation.firmware.rig import COLUMNS, Sampler, SitlRig
from groundstation.runtime.loop import ControlLoop, LoopConfig
from groundstation.runtime.safety import SafetyConfig

THROTTLE = AXES.index("throttle")
LEVELS = (0.0, 0.15, -0.15, 0.25, -0.25, 0.35, -0.35, 0.5, -0.5)


@dataclass(frozen=True)
class CalibrationConfig:
    """The step plan."""

    vehicle: str = "ardusub_sitl"
    levels: tuple[float, ...] = LEVELS
    depth_m: float = 1.5
    hold_s: float = 5.0
    step_s: float = 1.5
    min_depth_m: float = 0.6
    max_depth_m: float = 2.6
    rate_hz: float = 50.0
    zone: float = 25.0 / 400.0
    buoyancy_check_n: float = 10.0
    instance: int = 0
    sitl_params: dict[str, float] = field(default_factory=lambda: {"JS_GAIN_DEFAULT": 1.0})


def _axis_commands(rig: SitlRig, level: float) -> tuple[float, ...]:
    """Per-thruster commands whose ArduSub mix is the throttle axis at ``level`` (link inverts them back)."""
    axes = [0.0] * 6
    axes[THROTTLE] = level
    link = rig.link
    assert link is not None
    return mix(link.encoder.mixer, axes)


def _expected_pwm(rig: SitlRig, level: float) -> tuple[int, ...]:
    """SERVO PWM ArduSub's source predicts for the throttle axis at ``level`` sent as MANUAL_CONTROL."""
    link = rig.link
    assert link is not None
    enc = link.encoder
    msg = enc.encode(_axis_commands(rig, level), True)
    rc = codec.manual_control_to_rc(msg.x, msg.y, msg.z, msg.r, msg.s, msg.t, enc.gains)
    return tuple(codec.motor_pwm(o) for o in mix(enc.mixer, codec.rc_to_axes(rc)))


def _fly_steps(rig: SitlRig, sampler: Sampler, cfg: CalibrationConfig) -> list[dict[str, Any]]:
    params, link = rig.params, rig.link
    assert link is not None
    make, _ = controller_factory(params, cfg.vehicle, None)
    loop_cfg = LoopConfig(
        rate_hz=cfg.rate_hz,
        controller="pd",
        controllers=("pd",),
        trajectory=f"hold:{cfg.depth_m}:100000",
        vehicle_id="cal",
        vehicle_name=params.name,
        safety=SafetyConfig(stale_after_s=1.0),
    )
    loop = ControlLoop(link, params, make, loop_cfg)
    ok, reason = loop.arm_when_ready(15.0)
    if not ok:
        raise RuntimeError(f"calibrate: could not arm: {reason}")
    plan = [(a, 0.0) for a in cfg.levels]
    if rig.admin is not None and cfg.buoyancy_check_n:
        plan.append((0.0, cfg.buoyancy_check_n))
    base_b = rig.admin.get_param("SIM_BUOYANCY") if rig.admin is not None else math.nan
    steps = []
    for k, (level, extra_b) in enumerate(plan):
        sampler.label, sampler.phase, sampler.loop = f"hold{k}", "hold", loop
        if rig.admin is not None:
            rig.admin.set_param("SIM_BUOYANCY", base_b + extra_b)
            sampler.buoyancy_n = base_b + extra_b
        loop.run(loop.t_s + cfg.hold_s)
        sampler.loop, sampler.label, sampler.phase = None, f"step{k}", "step"
        commands, expected = _axis_commands(rig, level), _expected_pwm(rig, level)
        t_end, seq, pwm_err = time.monotonic() + cfg.step_s, 0, []
        while time.monotonic() < t_end:
            seq += 1
            link.send(ThrusterCommand(seq, commands, -1, True))
            time.sleep(1.0 / cfg.rate_hz)
            servo = link.servo_pwm()
            if time.monotonic() > t_end - cfg.step_s + 0.2 and len(servo) >= params.n_thrusters:
                pwm_err.append(max(abs(a - b) for a, b in zip(servo, expected)))
            t = link.latest()
            if t is not None and not cfg.min_depth_m <= t.depth_m <= cfg.max_depth_m:
                break
        steps.append(
            {
                "index": k,
                "throttle": level,
                "extra_buoyancy_n": extra_b,
                "expected_pwm": expected,
                "pwm_error_us": max(pwm_err) if pwm_err else math.nan,
            }
        )
    if rig.admin is not None:
        rig.admin.set_param("SIM_BUOYANCY", base_b)
    sampler.label, sampler.phase, sampler.loop = "end", "hold", loop
    loop.run(loop.t_s + 2.0)
    return steps


def _ekf_series(rows: list[tuple[Any, ...]]) -> tuple[np.ndarray, np.ndarray, dict[str, tuple[float, float]]]:
    """The EKF's vertical speed once per report (vehicle time) and each label's vehicle-time span."""
    col = {c: i for i, c in enumerate(COLUMNS)}
    stamps = np.array([float(r[col["vehicle_rate_stamp_s"]]) for r in rows])
    rates = np.array([float(r[col["vehicle_rate_m_s"]]) for r in rows])
    ok = np.isfinite(stamps) & np.isfinite(rates)
    t, first = np.unique(stamps[ok], return_index=True)
    spans: dict[str, tuple[float, float]] = {}
    for r, st, good in zip(rows, stamps, ok):
        if good:
            lo, hi = spans.get(r[col["label"]], (st, st))
            spans[r[col["label"]]] = (min(lo, st), max(hi, st))
    return t, rates[ok][first], spans


def _solve(
    t: np.ndarray, v: np.ndarray, windows: list[tuple[float, float]], mass_kg: float, lag_s: float
) -> tuple[np.ndarray, float]:
    """Least squares of the integrated heave equation with the EKF read ``lag_s`` late; (solution, residual)."""
    a_rows, b_rows = [], []
    for k, (t0, t1) in enumerate(windows):
        sel = (t >= t0 + lag_s) & (t <= t1 + lag_s)
        tk, vk = t[sel] - lag_s, v[sel]
        if tk.size < 5:
            raise RuntimeError(f"calibrate: step {k} has {tk.size} EKF samples")
        vv = vk * np.abs(vk)
        integral = np.concatenate([[0.0], np.cumsum(0.5 * (vv[1:] + vv[:-1]) * np.diff(tk))])
        for i in range(1, tk.size):
            row = np.zeros(len(windows) + 1)
            row[k], row[-1] = tk[i] - tk[0], -integral[i]
            a_rows.append(row)
            b_rows.append(mass_kg * (vk[i] - vk[0]))
    a, b = np.array(a_rows), np.array(b_rows)
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    return sol, float(np.sqrt(np.mean((b - a @ sol) ** 2)))


EKF_LAGS_S = np.arange(0.0, 0.155, 0.01)
"""The EKF speed lags ``fit_steps`` tries, s."""


def fit_steps(
    rows: list[tuple[Any, ...]],
    steps: list[dict[str, Any]],
    mass_kg: float,
    lags_s: np.ndarray = EKF_LAGS_S,
) -> dict[str, Any]:
    """Least squares for every step's net force F_k and the quadratic drag D (module docstring).

    The EKF's speed lags the true one by a few tens of ms; the lag that fits
    best (smallest residual, searched over ``lags_s``) is used and reported.
    """
    t, v, spans = _ekf_series(rows)
    windows = [spans[f"step{s['index']}"] for s in steps]
    fits = [(_solve(t, v, windows, mass_kg, float(lag)), float(lag)) for lag in lags_s]
    (sol, resid), lag = min(fits, key=lambda f: f[0][1])
    forces_down, drag = sol[:-1], float(sol[-1])
    base = [i for i, s in enumerate(steps) if s["throttle"] == 0.0 and s["extra_buoyancy_n"] == 0.0]
    f0 = float(forces_down[base[0]]) if base else 0.0
    pts = [(s["throttle"], -(float(forces_down[i]) - f0)) for i, s in enumerate(steps) if s["extra_buoyancy_n"] == 0.0]
    terminal = []
    for _t0, t1 in windows:
        sel = (t >= t1 - 0.3) & (t <= t1)
        terminal.append(float(np.mean(v[sel])) if sel.any() else math.nan)
    return {
        "net_force_down_n": forces_down.tolist(),
        "quadratic_drag_n_s2_m2": drag,
        "ekf_lag_s": lag,
        "residual_rms_kg_m_s": resid,
        "zero_input_force_down_n": f0,
        "points": pts,
        "terminal_speed_down_m_s": terminal,
    }


def fit_quadratic(points: list[tuple[float, float]], zone: float) -> float:
    """k in F_up = k a|a| (least squares over the points outside the zero zone)."""
    a = np.array([p[0] for p in points if abs(p[0]) > zone])
    f = np.array([p[1] for p in points if abs(p[0]) > zone])
    x = a * np.abs(a)
    return float(x @ f / (x @ x))


def heave_map_toml(k: float, zone: float, points: list[tuple[float, float]], method: str) -> str:
    """The ``[ardusub.heave_map]`` table text."""
    pts = sorted(points)
    return (
        "[ardusub.heave_map]\n"
        f"throttle = [{', '.join(f'{a:.3f}' for a, _ in pts)}]\n"
        f"force_up_n = [{', '.join(f'{f:.2f}' for _, f in pts)}]\n"
        f"quadratic_n = {k:.2f}\nzone = {zone:.4f}\nmethod = {json.dumps(method)}\n"
    )


def write_preset_section(path: Path, table: str) -> None:
    """Put ``table`` between ``# BEGIN heave_map`` and ``# END heave_map`` in the preset (appended if absent)."""
    text = path.read_text()
    block = f"# BEGIN heave_map (written by groundstation calibrate)\n{table}# END heave_map\n"
    if "# BEGIN heave_map" in text and "# END heave_map" in text:
        head, rest = text.split("# BEGIN heave_map", 1)
        tail = rest.split("# END heave_map", 1)[1].lstrip("\n")
        text = head + block + tail
    else:
        text = text.rstrip("\n") + "\n\n" + block
    path.write_text(text)


def run_calibration(cfg: CalibrationConfig, out_dir: Path) -> dict[str, Any]:
    """Fly the plan on a fresh SITL, fit, write ``calibration.json`` and ``calibration.toml``."""
    params = load_vehicle(cfg.vehicle)
    out_dir.mkdir(parents=True, exist_ok=True)
    with SitlRig(params, cfg.instance, cfg.sitl_params, cfg.rate_hz, log_dir=out_dir) as rig:
        rig.wait_ready()
        sampler = Sampler(rig)
        try:
            steps = _fly_steps(rig, sampler, cfg)
        finally:
            sampler.stop()
            sampler.write_csv(out_dir / "samples.csv")
        gains = rig.link.encoder.gains if rig.link is not None else None
    heave_mass = params.mass_kg + params.added_mass[2]
    fit = fit_steps(sampler.rows, steps, heave_mass)
    k = fit_quadratic(fit["points"], cfg.zone)
    checks = [s for s in steps if s["extra_buoyancy_n"]]
    ratio = math.nan
    if checks:
        f_extra = fit["net_force_down_n"][checks[0]["index"]]
        ratio = -(f_extra - fit["zero_input_force_down_n"]) / checks[0]["extra_buoyancy_n"]
    source_k = float(np.sum(np.clip(params.allocation[2], 0, None))) * params.thruster.max_forward_n
    drag_model = float(params.quadratic_damping[2])
    for s, v_meas in zip(steps, fit["terminal_speed_down_m_s"]):  # the preset's own prediction, steady state
        f_down = -source_k * s["throttle"] * abs(s["throttle"]) - params.net_buoyancy_n
        s["terminal_speed_down_m_s"] = v_meas
        s["preset_terminal_speed_down_m_s"] = (
            math.copysign(math.sqrt(abs(f_down) / drag_model), f_down)
            if drag_model > 0 and not s["extra_buoyancy_n"]
            else math.nan
        )
    method = (
        f"groundstation calibrate on ArduSub SITL ({datetime.now(UTC):%Y-%m-%d}), MANUAL mode, "
        f"JS gain {gains.gain if gains else '?'}, throttle steps {list(cfg.levels)} of {cfg.step_s} s from a "
        f"{cfg.depth_m} m PD hold; fit m dv = F dt - D int v|v| dt on the EKF vz (read "
        f"{fit['ekf_lag_s']:.2f} s late), m = {heave_mass} kg; fitted drag {fit['quadratic_drag_n_s2_m2']:.1f} "
        f"N s^2/m^2; source (SIM_Submarine) k = {source_k:.2f} N"
    )
    result = {
        "config": asdict(cfg),
        "steps": steps,
        "fit": fit,
        "quadratic_n": k,
        "source_quadratic_n": source_k,
        "buoyancy_force_per_sim_newton": ratio,
        "max_pwm_error_us": max(s["pwm_error_us"] for s in steps),
        "method": method,
    }
    (out_dir / "calibration.json").write_text(json.dumps(result, indent=2, default=str))
    (out_dir / "calibration.toml").write_text(heave_map_toml(k, cfg.zone, fit["points"], method))
    return result


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``groundstation calibrate``."""
    d = CalibrationConfig()
    p.add_argument(
        "--vehicle",
        default=d.vehicle,
        type=values.vehicle_name,
        help=f"preset (its heave mass is used; default {d.vehicle})",
    )
    p.add_argument(
        "--depth", type=values.non_negative, default=d.depth_m, help="m, where the steps start (default 1.5)"
    )
    p.add_argument("--step", type=values.positive, default=d.step_s, help="s per step (default 1.5)")
    p.add_argument("--instance", type=values.int_in(0, 9), default=d.instance, help="SITL instance 0..9 (default 0)")
    p.add_argument("--write-preset", action="store_true", help="store the fitted map in the preset file")
    p.add_argument("--out", default="out/calibrate")


def run_from_args(args: argparse.Namespace) -> int:
    """CLI entry (on the ArduSub SITL firmware)."""
    from drivers.ardusub.sitl import find_run_sitl

    if find_run_sitl() is None:
        print("groundstation calibrate: ArduSub SITL not found (../shared/ardusub/run-sitl)", file=sys.stderr)
        return 2
    cfg = CalibrationConfig(vehicle=args.vehicle, depth_m=args.depth, step_s=args.step, instance=args.instance)
    try:
        r = run_calibration(cfg, Path(args.out))
    except (ConfigError, ValueError, RuntimeError, TimeoutError) as err:
        print(f"groundstation calibrate: {err}", file=sys.stderr)
        return 2
    print(
        f"heave: F_up = {r['quadratic_n']:.2f} N * a|a| (source: {r['source_quadratic_n']:.2f}); "
        f"drag {r['fit']['quadratic_drag_n_s2_m2']:.1f} N s^2/m^2; one SIM_BUOYANCY newton = "
        f"{r['buoyancy_force_per_sim_newton']:.3f} N; servo PWM vs source <= {r['max_pwm_error_us']} us"
    )
    if args.write_preset:
        write_preset_section(vehicle_path(args.vehicle), (Path(args.out) / "calibration.toml").read_text())
        print(f"written to {vehicle_path(args.vehicle)}")
    return 0
