"""``groundstation experiment``: the paper's Table I in SITL (design.md §6, §10).

For each case, one simulated vehicle runs in lockstep: a ``sim-vehicle``
process over zenoh (``--transport zenoh``, the default) or the same simulator
in this process (``--transport inproc``; same results, see ``transports``);
for each controller the simulator is reset with the same seed and the control
loop flies the paper's depth profile, recording every tick. Gains come from ``config/controllers/<vehicle>.toml`` and are the same
in every case (tuned on the nominal case, as in the paper).

Scoring: ``rmse_z_m`` uses the simulator's *true* depth (what the vehicle
really did); ``rmse_z_meas_m`` uses the measured depth the controller saw,
which includes the sensor's noise (~1.5 mm RMS) and so has a floor the paper's
figure could not go below either.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from groundstation.config.gains import controller_factory
from groundstation.config.load import ConfigError, load_vehicle
from groundstation.runtime.loop import ControlLoop, LoopConfig
from groundstation.runtime.recorder import Recorder
from groundstation.tools.figures import RunSeries, plot_runs
from groundstation.tools.report import armed_columns, metrics_of
from groundstation.tools.transports import Run, open_case
from sim_vehicle.scenario import load_scenario

PAPER_TABLE = {"nominal": {"pd": 0.0036, "rpd": 0.00095}, "disturbed": {"pd": 0.0789, "rpd": 0.0047}}


def _progress(label: str, done: float, total: float) -> None:
    """A progress bar on a terminal; one line per finished run otherwise."""
    width = 30
    filled = int(width * done / total) if total else width
    if sys.stderr.isatty():
        end = "\n" if done >= total else ""
        sys.stderr.write(f"\r  {label:<22} [{'#' * filled}{'.' * (width - filled)}] {100 * done / total:5.1f}%{end}")
    elif done >= total:
        sys.stderr.write(f"  {label}: done\n")
    sys.stderr.flush()


def fly_one(run: Run, params: Any, make_controller: Callable[..., Any], controller: str,
            controllers: tuple[str, ...], rate_hz: float, duration_s: float, log_path: Path, label: str,
            vehicle_id: str) -> dict[str, Any]:
    """One controller on the lockstep simulator of ``run`` (reset to the surface); returns its run record."""
    cfg = LoopConfig(rate_hz=rate_hz, lockstep=True, controller=controller, controllers=controllers,
                     trajectory="paper", vehicle_id=vehicle_id, vehicle_name=params.name)
    clock = {"clock": run.clock} if run.clock is not None else {}
    with Recorder(log_path, params.n_thrusters) as rec:
        loop = ControlLoop(run.link, params, make_controller, cfg, recorder=rec, truth_depth=run.truth_depth, **clock)
        if not loop.expect_lockstep_sample(run.first_seq):
            raise RuntimeError(f"{label}: the simulator's first sample after reset never came")
        ok, reason = loop.arm_when_ready(timeout_s=10.0)
        if not ok:
            raise RuntimeError(f"{label}: could not arm: {reason}")
        chunks = 20
        for k in range(1, chunks + 1):
            loop.run(duration_s * k / chunks)
            _progress(label, k, chunks)
        summary = loop.summary()
        if summary.final_state != "ARMED" or loop.failsafe_count:
            raise RuntimeError(f"{label}: left ARMED during the run ({loop.safety.reason}); see {log_path}")
    return {"log": str(log_path), "ticks": summary.ticks, "missed_ticks": summary.missed,
            "final_state": summary.final_state}


def score_log(path: Path, rate_hz: float) -> tuple[dict[str, Any], RunSeries]:
    """Metrics of the ARMED part of a run log, against true and measured depth."""
    f, _ = armed_columns(path)
    dt = 1.0 / rate_hz
    record = metrics_of(f, "truth_depth_m", dt).as_dict()
    record["rmse_z_meas_m"] = metrics_of(f, "depth_meas_m", dt).rmse_z_m
    t0 = f["t_s"][0] if len(f["t_s"]) else 0.0
    return record, RunSeries(f["t_s"] - t0, f["truth_depth_m"], f["ref_depth_m"], f["heave_force_cmd_n"])


def _setup_record(case: str, status: dict[str, Any]) -> dict[str, Any]:
    """What the simulator did to the plant and the sensors in this case (for reviewers)."""
    scenario = load_scenario(case)
    keep = ("physics_dt_s", "esc_timeout_s", "control_period_s", "n_thrusters", "scenario", "vehicle")
    return {"scenario": asdict(scenario), "simulator": {k: status.get(k) for k in keep}}


def run_experiment(vehicle: str, cases: Sequence[str], controllers: Sequence[str], seed: int,
                   rate_hz: float, duration_s: float | None, out_dir: Path,
                   transport: str = "zenoh") -> dict[str, Any]:
    """Fly every (case, controller) pair; write results.json and the figures; return the results.

    ``transport``: "zenoh" (a ``sim-vehicle --lockstep`` process per case, the default) or
    "inproc" (the same simulator in this process); the results are the same.
    """
    params = load_vehicle(vehicle)
    make_controller, available = controller_factory(params, vehicle, None)
    for c in controllers:
        make_controller(c, None)
    duration = duration_s if duration_s is not None else 70.0
    out_dir.mkdir(parents=True, exist_ok=True)
    results: dict[str, Any] = {"vehicle": vehicle, "rate_hz": rate_hz, "seed": seed, "duration_s": duration,
                               "cases": {}, "setup": {}, "paper_table_rmse_z_m": PAPER_TABLE}
    for case in cases:
        name, vid = Path(case).stem, f"exp-{Path(case).stem}"
        with open_case(transport, vehicle, case, vid, seed) as sim:
            results["setup"][name] = _setup_record(case, sim.status())
            series: dict[str, RunSeries] = {}
            case_results: dict[str, Any] = {}
            for ctrl in controllers:
                log = out_dir / f"{name}-{ctrl}.csv"
                with sim.run(rate_hz, seed) as run:
                    flown = fly_one(run, params, make_controller, ctrl, available, rate_hz, duration, log,
                                    f"{name}/{ctrl}", vid)
                metrics, series[ctrl] = score_log(log, rate_hz)
                case_results[ctrl] = {**metrics, "ticks": flown["ticks"], "missed_ticks": flown["missed_ticks"],
                                      "log": log.name}
            results["cases"][name] = case_results
            plot_runs(series, out_dir / f"{name}.png", f"{vehicle}, {name} case: depth, error, heave force")
    results["gains"] = {c: make_controller(c, None).gains() for c in controllers}
    (out_dir / "results.json").write_text(json.dumps(results, indent=2, sort_keys=True))
    return results


def format_table(results: dict[str, Any]) -> str:
    """The table in the paper's layout (RMSE_z in m), with the paper's figures beside."""
    cases = results["cases"]
    ctrls = list(next(iter(cases.values())).keys()) if cases else []
    head = f"{'Case':<12}" + "".join(f"{c.upper() + ' RMSE_z':>16}" for c in ctrls) + f"{'paper PD':>11}{'paper RPD':>11}"
    lines = [f"Depth RMSE (true depth), {results['vehicle']}, {results['duration_s']:g} s profile", head]
    for case, runs in cases.items():
        paper = PAPER_TABLE.get(case, {})
        row = f"{case:<12}" + "".join(f"{runs[c]['rmse_z_m']:>16.5f}" for c in ctrls)
        row += f"{paper.get('pd', float('nan')):>11.5f}{paper.get('rpd', float('nan')):>11.5f}"
        lines.append(row)
    return "\n".join(lines)


def run_from_args(args: argparse.Namespace) -> int:
    """CLI entry: run, print the table, return an exit code."""
    try:
        results = run_experiment(args.vehicle, args.case or ["nominal", "disturbed"],
                                 args.controller or ["pd", "rpd"], args.seed, args.rate, args.duration,
                                 Path(args.out), getattr(args, "transport", "zenoh"))
    except (ConfigError, ValueError, RuntimeError, subprocess.SubprocessError) as err:
        print(f"groundstation experiment: {err}", file=sys.stderr)
        return 2
    print(format_table(results))
    print(f"results: {Path(args.out) / 'results.json'}")
    return 0
