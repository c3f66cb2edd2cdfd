"""``groundstation sitl-experiment``: PD, RPD (also accelerometer-aided), PID and ArduSub's ALT_HOLD on the firmware.

One ArduSub SITL (``SitlRig``) flies every controller in turn through the
same scenario, in one run:

1. ``settle_s`` holding ``target_depth_m`` (our controllers fly there from
   wherever the previous one left the vehicle; ``althold`` is flown there by
   RPD, then the vehicle is switched to ALT_HOLD, which holds the depth it
   has at that moment, with neutral pilot input);
2. at the step, ``SIM_BUOYANCY`` goes from ``buoyancy_n`` to
   ``buoyancy_n + step_n`` (a payload dropped: the net force pushing the
   vehicle up grows) through the admin port, and stays there for
   ``window_s``; then it is put back.

Scored on the simulator's true depth (SIM_STATE) over the step window:
the depth-error standard deviation (``err_sd_m``; sd of true depth minus
the reference, so ALT_HOLD's own target offset does not count), its RMS and
largest value, and the standard deviation of the heave force the firmware
actually applied (``force_sd_n``, from SERVO_OUTPUT_RAW through the
preset's thrusters, the same measure for every controller), plus the same
figures over the last ``hold_s`` before the step (steady holding: a limit
cycle shows as a large force sd and frequent error zero crossings there).
Writes ``results.json``, ``samples.csv`` and the loop logs to ``out``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from drivers.ardusub.sitl import free_instance
from groundstation.cli import values
from groundstation.config.gains import controller_factory
from groundstation.config.load import ConfigError, load_vehicle
from groundstation.config.reference import reference_limits
from groundstation.control.estimation.depth_fusion import fusion_params
from groundstation.core.types import ThrusterCommand
from groundstation.firmware.rig import COLUMNS, Sampler, SitlRig
from groundstation.logs.csv_recorder import Recorder
from groundstation.runtime.ardusub_setup import mavlink_link_options
from groundstation.runtime.loop import ControlLoop, LoopConfig
from groundstation.runtime.safety import SafetyConfig

CONTROLLERS = ("pd", "rpd", "rpd_accel", "pid", "althold")
ALT_HOLD_CARRIER = "rpd"


@dataclass(frozen=True)
class SitlExperimentConfig:
    """The scenario (the same for every controller)."""

    vehicle: str = "ardusub_sitl"
    controllers: tuple[str, ...] = CONTROLLERS
    target_depth_m: float = 1.0
    buoyancy_n: float = 1.0
    step_n: float = 15.0
    settle_s: float = 25.0
    window_s: float = 25.0
    hold_s: float = 10.0
    rate_hz: float = 100.0
    instance: int | None = None
    sitl_params: dict[str, float] = field(default_factory=lambda: {"JS_GAIN_DEFAULT": 1.0})
    gains: str | None = None
    fusion: dict[str, Any] = field(default_factory=dict)
    wrench_mapping: str = "auto"
    actuation_delay_s: float = 0.0
    scheduling: str = "normal"
    """How the run was scheduled (recorded, not acted on here): ``normal``, or what ``--realtime`` got."""


def _loop_cfg(cfg: SitlExperimentConfig, controller: str, name: str) -> LoopConfig:
    return LoopConfig(
        rate_hz=cfg.rate_hz,
        controller=controller,
        controllers=("pd", "rpd", "rpd_accel", "pid"),
        trajectory=f"hold:{cfg.target_depth_m}:{10 * (cfg.settle_s + cfg.window_s)}",
        vehicle_id="sitl",
        vehicle_name=name,
        fusion=fusion_params(cfg.fusion),
        reference_limits=reference_limits(cfg.vehicle, load_vehicle(cfg.vehicle)),
        actuation_delay_s=cfg.actuation_delay_s,
        # generous: the SITL pauses on a busy machine (1 s seen at load average 25)
        safety=SafetyConfig(stale_after_s=2.0),
    )


def _step_later(rig: SitlRig, sampler: Sampler, cfg: SitlExperimentConfig, delay_s: float) -> threading.Thread:
    """Raise SIM_BUOYANCY by the step after ``delay_s`` (from another thread, so the loop keeps ticking)."""

    def run() -> None:
        time.sleep(delay_s)
        assert rig.admin is not None
        sampler.phase = "step"
        rig.admin.set_param("SIM_BUOYANCY", cfg.buoyancy_n + cfg.step_n)
        sampler.buoyancy_n = cfg.buoyancy_n + cfg.step_n

    th = threading.Thread(target=run, name="buoyancy-step", daemon=True)
    th.start()
    return th


def _fly_ours(
    rig: SitlRig, sampler: Sampler, cfg: SitlExperimentConfig, make: Any, controller: str, log: Path
) -> dict[str, Any]:
    params = rig.params
    with Recorder(log, params.n_thrusters) as rec:
        loop = ControlLoop(
            rig.link, params, make, _loop_cfg(cfg, controller, params.name), recorder=rec, truth_depth=rig.truth_depth
        )
        ok, reason = loop.arm_when_ready(15.0)
        if not ok:
            raise RuntimeError(f"{controller}: could not arm: {reason}")
        sampler.loop, sampler.phase, sampler.ref_depth_m = loop, "settle", cfg.target_depth_m
        stepper = _step_later(rig, sampler, cfg, cfg.settle_s)
        summary = loop.run(loop.t_s + cfg.settle_s + cfg.window_s)  # from the arming on
        sampler.phase, sampler.loop = "done", None
        stepper.join()
    if summary.final_state != "ARMED" or loop.failsafe_count:
        raise RuntimeError(f"{controller}: left ARMED ({loop.safety.reason}); see {log}")
    return {"ticks": summary.ticks, "missed_ticks": summary.missed, "log": log.name, "gains": loop.controller.gains()}


def _fly_althold(rig: SitlRig, sampler: Sampler, cfg: SitlExperimentConfig, make: Any, log: Path) -> dict[str, Any]:
    """RPD flies to the target, then ArduSub's ALT_HOLD holds it with neutral pilot input."""
    params, link = rig.params, rig.link
    assert link is not None
    with Recorder(log, params.n_thrusters) as rec:
        loop = ControlLoop(
            link, params, make, _loop_cfg(cfg, ALT_HOLD_CARRIER, params.name), recorder=rec, truth_depth=rig.truth_depth
        )
        ok, reason = loop.arm_when_ready(15.0)
        if not ok:
            raise RuntimeError(f"althold: could not arm: {reason}")
        sampler.loop, sampler.phase, sampler.ref_depth_m = loop, "approach", cfg.target_depth_m
        loop.run(loop.t_s + cfg.settle_s / 2.0)
        sampler.loop = None
    ok, reason = link.request_mode("ALT_HOLD", 3.0)
    if not ok:
        raise RuntimeError(f"althold: the vehicle refused ALT_HOLD: {reason}")
    sampler.phase, sampler.ref_depth_m = "settle", rig.truth_depth()
    neutral = (0.0,) * params.n_thrusters
    stepper = _step_later(rig, sampler, cfg, cfg.settle_s / 2.0)
    t_end, seq, period = time.monotonic() + cfg.settle_s / 2.0 + cfg.window_s, 0, 1.0 / cfg.rate_hz
    while time.monotonic() < t_end:  # neutral sticks: z = 500, the pilot-input failsafe stays quiet
        seq += 1
        link.send(ThrusterCommand(seq, neutral, -1, True))
        time.sleep(period)
    sampler.phase = "done"
    stepper.join()
    ok, reason = link.request_mode("MANUAL", 3.0)
    if not ok:
        raise RuntimeError(f"althold: cannot return to MANUAL: {reason}")
    return {"carrier": ALT_HOLD_CARRIER, "log": log.name, "althold_reference_m": sampler.ref_depth_m}


def _stats(t: np.ndarray, err: np.ndarray, force: np.ndarray) -> dict[str, float]:
    ok = np.isfinite(err)
    e = err[ok]
    crossings = int(np.count_nonzero(np.diff(np.sign(e - e.mean())) != 0)) if e.size > 1 else 0
    span = float(t[-1] - t[0]) if t.size > 1 else math.nan
    f = force[np.isfinite(force)]
    return {
        "err_sd_m": float(np.std(e)),
        "err_rms_m": float(np.sqrt(np.mean(e**2))),
        "err_max_abs_m": float(np.max(np.abs(e))),
        "err_mean_m": float(np.mean(e)),
        "err_max_dev_m": float(np.max(np.abs(e - e.mean()))),
        "force_sd_n": float(np.std(f)) if f.size else math.nan,
        "force_mean_n": float(np.mean(f)) if f.size else math.nan,
        "err_crossings_per_s": crossings / span if span and span > 0 else math.nan,
        "samples": int(e.size),
    }


def score(rows: list[tuple[Any, ...]], label: str, hold_s: float) -> dict[str, Any]:
    """Step-window and pre-step figures of one controller's rows (see the module docstring)."""
    col = {c: i for i, c in enumerate(COLUMNS)}
    mine = [r for r in rows if r[col["label"]] == label]
    out: dict[str, Any] = {}
    for phase, key in (("step", "step"), ("settle", "hold")):
        sel = [r for r in mine if r[col["phase"]] == phase]
        if phase == "settle" and sel:
            last = sel[-1][col["t_s"]]
            sel = [r for r in sel if r[col["t_s"]] >= last - hold_s]
        if not sel:
            continue
        a = np.array(
            [
                [
                    float(r[col[k]])
                    for k in ("t_s", "truth_depth_m", "ref_depth_m", "depth_meas_m", "force_servo_n", "force_cmd_n")
                ]
                for r in sel
            ]
        )
        out[key] = _stats(a[:, 0], a[:, 1] - a[:, 2], a[:, 4])
        out[key]["err_sd_meas_m"] = float(np.nanstd(a[:, 3] - a[:, 2]))
        out[key]["force_cmd_sd_n"] = float(np.nanstd(a[:, 5])) if np.isfinite(a[:, 5]).any() else math.nan
    return out


def run_sitl_experiment(cfg: SitlExperimentConfig, out_dir: Path) -> dict[str, Any]:
    """Fly every controller through the buoyancy step on one firmware run; write and return the results."""
    params = load_vehicle(cfg.vehicle)
    make, _ = controller_factory(params, cfg.vehicle, cfg.gains)
    for c in cfg.controllers:
        if c not in CONTROLLERS:
            raise ValueError(f"controller {c!r}: choose from {', '.join(CONTROLLERS)}")
        if c != "althold":
            make(c, None)
    out_dir.mkdir(parents=True, exist_ok=True)
    results: dict[str, Any] = {"config": asdict(cfg), "runs": {}}
    link_options = mavlink_link_options(cfg.vehicle, params, cfg.wrench_mapping)
    instance = cfg.instance if cfg.instance is not None else free_instance()
    with SitlRig(
        params,
        instance,
        {"SIM_BUOYANCY": cfg.buoyancy_n, **cfg.sitl_params},
        cfg.rate_hz,
        link_options=link_options,
        log_dir=out_dir,
    ) as rig:
        rig.wait_ready()
        assert rig.admin is not None
        sampler = Sampler(rig)
        try:
            for c in cfg.controllers:
                sampler.label, sampler.buoyancy_n = c, cfg.buoyancy_n
                rig.admin.set_param("SIM_BUOYANCY", cfg.buoyancy_n)
                log = out_dir / f"{c}.csv"
                run = (
                    _fly_althold(rig, sampler, cfg, make, log)
                    if c == "althold"
                    else _fly_ours(rig, sampler, cfg, make, c, log)
                )
                rig.admin.set_param("SIM_BUOYANCY", cfg.buoyancy_n)
                results["runs"][c] = {**run, **score(sampler.rows, c, cfg.hold_s)}
                _progress(c, results["runs"][c])
        finally:
            sampler.stop()
            sampler.write_csv(out_dir / "samples.csv")
        results["link"] = rig.link.stats().detail if rig.link is not None else {}
    if "althold" in results["runs"]:
        ref = results["runs"]["althold"]["step"]["err_sd_m"]
        for r in results["runs"].values():
            r["err_sd_vs_althold"] = r["step"]["err_sd_m"] / ref if ref > 0 else math.nan
    (out_dir / "results.json").write_text(json.dumps(results, indent=2, sort_keys=True, default=str))
    return results


def _progress(name: str, run: dict[str, Any]) -> None:
    s = run.get("step", {})
    sys.stderr.write(
        f"  {name}: step err sd {1e3 * s.get('err_sd_m', math.nan):.1f} mm, "
        f"force sd {s.get('force_sd_n', math.nan):.2f} N\n"
    )
    sys.stderr.flush()


def format_table(results: dict[str, Any]) -> str:
    """One line per controller: step window and pre-step hold figures."""
    cfg = results["config"]
    lines = [
        f"ArduSub SITL, {cfg['vehicle']}, hold {cfg['target_depth_m']} m, SIM_BUOYANCY "
        f"{cfg['buoyancy_n']} -> {cfg['buoyancy_n'] + cfg['step_n']} N (true depth)",
        f"{'controller':<10}{'err sd mm':>11}{'max dev mm':>12}{'force sd N':>12}{'vs ALT_HOLD':>13}"
        f"{'hold err sd':>13}{'hold F sd':>11}",
    ]
    for c, r in results["runs"].items():
        s, h = r.get("step", {}), r.get("hold", {})
        lines.append(
            f"{c:<10}{1e3 * s.get('err_sd_m', math.nan):>11.1f}{1e3 * s.get('err_max_dev_m', math.nan):>12.1f}"
            f"{s.get('force_sd_n', math.nan):>12.2f}{r.get('err_sd_vs_althold', math.nan):>13.2f}"
            f"{1e3 * h.get('err_sd_m', math.nan):>13.1f}{h.get('force_sd_n', math.nan):>11.2f}"
        )
    return "\n".join(lines)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``groundstation sitl-experiment``."""
    d = SitlExperimentConfig()
    p.add_argument(
        "--vehicle",
        default=d.vehicle,
        type=values.vehicle_name,
        help=f"preset the loop flies with (default {d.vehicle})",
    )
    p.add_argument(
        "--controller",
        action="append",
        default=None,
        choices=CONTROLLERS,
        help="pd | rpd | rpd_accel | pid | althold (repeatable; default all five)",
    )
    p.add_argument("--target-depth", type=values.positive, default=d.target_depth_m, help="m (default 1.0)")
    p.add_argument(
        "--buoyancy", type=values.finite, default=d.buoyancy_n, help="SIM_BUOYANCY before the step, N (default 1)"
    )
    p.add_argument("--step", type=values.finite, default=d.step_n, help="SIM_BUOYANCY step, N (default +15)")
    p.add_argument("--settle", type=values.positive, default=d.settle_s, help="s holding before the step (default 25)")
    p.add_argument("--window", type=values.positive, default=d.window_s, help="s scored after the step (default 25)")
    p.add_argument(
        "--rate",
        type=values.positive,
        default=d.rate_hz,
        help="control rate and telemetry rate asked of the firmware, Hz (default 100)",
    )
    p.add_argument(
        "--instance", type=values.int_in(0, 9), default=d.instance, help="SITL instance 0..9 (default: a free one)"
    )
    p.add_argument(
        "--wrench-mapping",
        default=d.wrench_mapping,
        choices=("auto", "mixer", "force_map"),
        help="force -> MANUAL_CONTROL (default auto: force_map if the preset holds a measured heave map)",
    )
    p.add_argument(
        "--gains",
        default=None,
        type=values.existing_file,
        help="controller gains TOML (default config/controllers/<vehicle>.toml)",
    )
    p.add_argument(
        "--sitl-param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="extra firmware parameter (repeatable; default JS_GAIN_DEFAULT=1)",
    )
    p.add_argument(
        "--actuation-delay",
        type=values.non_negative,
        default=0.0,
        metavar="S",
        help="the loop's actuation delay (groundstation run --actuation-delay), s (default 0)",
    )
    p.add_argument(
        "--fusion",
        action="append",
        default=[],
        type=values.fusion_item,
        metavar="KEY=VALUE",
        help="depth estimate (control/estimation/depth_fusion.py fusion_params): mode=auto|depth_only|model|imu "
        "and the filters' numbers, e.g. force_psd=4, imu_accel_psd=1e-8 (repeatable)",
    )
    p.add_argument(
        "--realtime",
        action="store_true",
        help="run this process's threads and the firmware it starts on SCHED_FIFO (where permitted): "
        "on a busy shared machine the firmware and the loop are then not starved, as on a vehicle "
        "with its own processor (the outcome is recorded in results.json)",
    )
    p.add_argument("--out", default="out/sitl-experiment")


def run_from_args(args: argparse.Namespace) -> int:
    """CLI entry: run, print the table, return an exit code."""
    from drivers.ardusub.sitl import find_run_sitl

    if find_run_sitl() is None:
        print(
            "groundstation sitl-experiment: ArduSub SITL not found: set RPD_ARDUSUB_RUN_SITL to its run-sitl wrapper",
            file=sys.stderr,
        )
        return 2
    scheduling = "normal"
    if args.realtime:  # before any thread or the firmware starts: all of them inherit it
        from drivers.host.realtime import LOOP_THREADS_PRIORITY, inherited_fifo

        scheduling = inherited_fifo(LOOP_THREADS_PRIORITY)
        print(f"groundstation sitl-experiment: --realtime: {scheduling}", file=sys.stderr)
    try:
        extra = {k: float(v) for k, _, v in (s.partition("=") for s in args.sitl_param)}
        fusion = {k: (v if k == "mode" else float(v)) for k, _, v in (s.partition("=") for s in args.fusion)}
        cfg = SitlExperimentConfig(
            vehicle=args.vehicle,
            controllers=tuple(args.controller or CONTROLLERS),
            target_depth_m=args.target_depth,
            buoyancy_n=args.buoyancy,
            step_n=args.step,
            settle_s=args.settle,
            window_s=args.window,
            rate_hz=args.rate,
            instance=args.instance,
            gains=args.gains,
            fusion=fusion,
            wrench_mapping=args.wrench_mapping,
            scheduling=scheduling,
            actuation_delay_s=args.actuation_delay,
            sitl_params={"JS_GAIN_DEFAULT": 1.0, **extra},
        )
        results = run_sitl_experiment(cfg, Path(args.out))
    except (ConfigError, ValueError, RuntimeError, TimeoutError, FileNotFoundError) as err:
        print(f"groundstation sitl-experiment: {err}", file=sys.stderr)
        return 2
    print(format_table(results))
    print(f"results: {Path(args.out) / 'results.json'}")
    return 0
