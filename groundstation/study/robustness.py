"""``groundstation study``: the robustness study in one command.

Defaults: leonard and bluerov2_heavy, every class acting on depth
(``classes.HEAVE_CLASSES``), PD, RPD, PID and ADRC, seeds 1-20, all in one
pool of workers. With ``--tune N`` every (vehicle, controller) is first tuned
on the nominal case (or the set ``--tune-case`` names, the same for every
controller) with the same budget of N runs (``groundstation tune``,
files in ``OUT/tuned/``; an existing file is kept, so an interrupted study
resumes), and the study flies those gains; ``--gains DIR`` flies gains tuned
earlier. When leonard is in the study, the paper's Table I is also flown with
the shipped gains and seed 1 (``OUT/table1/``), the reference the goals name.

With ``--cluster tcp://HOST:PORT`` the runs (and the tuning's candidates) fly
on the workers of a Dask scheduler (``analysis.cluster``; docs/guides/cluster.md)
instead of this machine's cores; the workers are checked first (the same code
and libraries as here), and results.json is the same byte for byte.

Every job flown is kept in ``OUT/cache`` as it arrives (atomically, named by
the job and the code), so the same command after an interruption (Ctrl-C, a
lost client, a lost cluster) flies only what is missing; ``--fresh`` flies
everything again. A job that raises is reported (``FAILED:`` lines, exit
status 1) with the others kept.

Writes ``OUT/<vehicle>/results.json``, ``OUT/study.json`` (the command, wall
time and CPU seconds (this process and its pool's workers, user + system) of
the tuning and of the study, the runs flown, kept and failed, the CPU seconds
of the runs flown wherever they flew (``cpu_s_flown``, ``cpu_s_per_run``),
workers, cluster, transport, load averages and the machine: not part of
results.json, so results stay a function of the seeds) and ``OUT/report.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from groundstation.analysis import runs, stats
from groundstation.analysis.classes import expand_cases
from groundstation.analysis.cluster import open_cluster
from groundstation.analysis.pool import JobError, Runner, default_workers
from groundstation.config.load import ConfigError
from groundstation.study.experiment import Plan, parse_estimator, run_plan, sensor_overrides

STUDY_VEHICLES = ("leonard", "bluerov2_heavy")
STUDY_CONTROLLERS = ("pd", "rpd", "pid", "adrc")
ACCEL_CONTROLLERS = ("pd", "rpd", "rpd_accel", "pid", "adrc", "adrc_accel")
"""The default controllers with ``--accelerometer``: the observers alone and aided, on the same sensors."""


def machine() -> str:
    """CPU model and cores of this machine, one line."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {default_workers()} cores, Python {platform.python_version()}"


def _cpu_s() -> float:
    """CPU seconds (user + system) of this process and its finished children (the pool's workers)."""
    import resource

    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _loadavg() -> list[float]:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return []


def tune_all(
    vehicles: list[str],
    controllers: list[str],
    budget: int,
    out: Path,
    workers: int | None,
    duration_s: float,
    cases: tuple[str, ...] = ("nominal",),
    runner: Runner | None = None,
    sensors: tuple[tuple[str, Any], ...] = (),
) -> dict[str, float]:
    """Tune every (vehicle, controller) without a file in ``out`` with the same budget on the same ``cases``
    (over ``workers`` local processes, or ``runner``'s); wall time per pair."""
    from groundstation.study.tune import Setting, tune, write_gains

    walls: dict[str, float] = {}
    for v in vehicles:
        for c in controllers:
            if (out / f"{Path(v).stem}-{c}.toml").exists():
                continue
            t0 = time.monotonic()
            result = tune(
                Setting(v, c, cases, duration_s=duration_s, sensors=sensors),
                budget,
                workers=workers,
                label=f"tune {c} on {Path(v).stem}",
                runner=runner,
            )
            write_gains(result, out)
            walls[f"{Path(v).stem}-{c}"] = round(time.monotonic() - t0, 1)
            print(
                f"tuned {c} on {v}: cost {result.start_terms['cost']:.3f} -> {result.terms['cost']:.3f}",
                file=sys.stderr,
            )
    return walls


def _failures(results: dict[str, dict]) -> list[str]:
    """``vehicle/case/controller/seed N: why`` of every run that could not fly (a job that raised)."""
    out = []
    for v, res in results.items():
        for case, per in res["cases"].items():
            for c, entry in per.items():
                for seed, why in entry.get("failed", {}).items():
                    if str(why).startswith("could not fly"):
                        out.append(f"{Path(v).stem}/{case}/{c}/seed {seed}: {why}")
    return out


def run_from_args(args: argparse.Namespace) -> int:
    """CLI entry: (tune,) fly the study and Table I, write study.json and the report."""
    out = Path(args.out)
    runner = None
    try:
        runner = open_cluster(getattr(args, "cluster", None), args.workers)  # before anything is written
        vehicles = args.vehicle or list(STUDY_VEHICLES)
        sensors = sensor_overrides(args)
        controllers = args.controller or list(ACCEL_CONTROLLERS if sensors else STUDY_CONTROLLERS)
        duration = args.duration if args.duration is not None else runs.DEFAULT_DURATION_S
        gains_dir = None if args.gains in (None, "shipped") else args.gains
        meta: dict[str, Any] = {
            "command": "groundstation " + shlex.join(sys.argv[1:]),
            "machine": machine(),
            "loadavg_start": _loadavg(),
        }
        if runner is not None:
            meta["cluster"] = {"scheduler": runner.address, "workers": runner.workers, "threads": runner.slots}
        if args.tune:
            gains_dir = str(out / "tuned")
            t0, c0 = time.monotonic(), _cpu_s()
            tune_cases = tuple(dict.fromkeys(args.tune_case or ["nominal"]))
            for case in tune_cases:
                runs.load_case(case)
            meta["tune_wall_s_by_pair"] = tune_all(
                vehicles, controllers, args.tune, Path(gains_dir), args.workers, duration, tune_cases, runner, sensors
            )
            meta["tune_cases"] = list(tune_cases)
            meta["tune_wall_s"] = round(time.monotonic() - t0, 1)
            meta["tune_cpu_s"] = round(_cpu_s() - c0, 1)
            meta["tune_budget"] = args.tune
        plan = Plan(
            vehicles=vehicles,
            cases=expand_cases(args.case or ["heave"]),
            controllers=controllers,
            seeds=stats.parse_seeds(args.seeds) if args.seeds else [args.seed],
            sweeps=args.sweep or [],
            gains_dir=gains_dir,
            estimator=parse_estimator(args.estimator or []),
            rate_hz=args.rate,
            duration_s=duration,
            transport=args.transport,
            logs=args.logs,
            cache_dir=None if args.fresh else str(out / "cache"),
            ship_logs=runner is not None,
            sensors=sensors,
        )
        tally: dict[str, Any] = {}
        t0, c0 = time.monotonic(), _cpu_s()
        results = run_plan(plan, out, args.workers, label="study", runner=runner, tally=tally)
        flown = tally["runs_flown"]
        meta.update(
            wall_s=round(time.monotonic() - t0, 1),
            cpu_s=round(_cpu_s() - c0, 1),
            runs=tally["runs"],
            runs_from_cache_at_start=tally["runs_from_cache"],
            runs_flown=flown,
            runs_failed=tally["runs_failed"],
            cpu_s_flown=tally["cpu_s_flown"],
            cpu_s_per_run=round(tally["cpu_s_flown"] / flown, 3) if flown else None,
            workers=runner.slots if runner is not None else (args.workers or default_workers()),
            transport=plan.transport,
            loadavg_end=_loadavg(),
        )
        failures = _failures(results)
        if "leonard" in vehicles and args.duration is None:
            table1 = Plan(
                vehicles=["leonard"],
                cases=["nominal", "disturbed"],
                controllers=["pd", "rpd", "pid"],
                seeds=[1],
                transport=plan.transport,
                ship_logs=runner is not None,
            )
            failures += _failures(
                run_plan(table1, out / "table1", args.workers, label="Table I (shipped gains)", runner=runner)
            )
        (out / "study.json").write_text(json.dumps(meta, indent=2, sort_keys=True))
        from groundstation.study.report import write_report

        report = write_report(out)
    except (ConfigError, ValueError, RuntimeError, JobError, OSError, subprocess.SubprocessError) as err:
        print(f"groundstation study: {err}", file=sys.stderr)
        return 2
    finally:
        if runner is not None:
            runner.close()
    for line in failures:
        print(f"FAILED: {line}", file=sys.stderr)
    print(f"report: {report}  (study: {meta['wall_s'] / 60:.1f} min, {meta['runs']} runs)")
    return 1 if failures else 0
