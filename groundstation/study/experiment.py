"""``groundstation experiment``: the paper's Table I in SITL, and the study over seeds, cases and sweeps.

Every (vehicle, case, sweep point, seed, controller) is one run of the paper's
depth profile (``runs.fly_*``): the simulator is reset to the surface with the
seed, the control loop arms and flies it, and the run is scored against the
simulator's true depth. The jobs (one per vehicle, case point and seed, with
every controller inside) run in parallel over the machine's cores
(``pool.run_parallel``) or the workers of a Dask cluster (``study --cluster``,
``cluster.DaskRunner``), in-process by default or each against its own
``sim-vehicle`` over zenoh (``--transport zenoh``); the same seeds give the same
``results.json`` in every case, byte for byte.

A job that raises does not stop the others: its runs are reported failed with the
reason (``failed`` in results.json, a ``FAILED:`` line, exit status 1) and are
not kept in the cache, so the next run of the command flies them again.

Gains: ``shipped`` (``config/controllers/<vehicle>.toml``) or tuned
(``--gains DIR``: the files ``groundstation tune`` wrote, ``DIR/<vehicle>-<controller>.toml``),
the same in every case: tuned on the nominal case, as in the paper.
``results.json`` says which (``gains_source``).

``results.json`` (docs/design.md §10, names kept; one per vehicle): per case and
controller every metric as the mean over the seeds (a single seed: its value),
``stats`` (mean, sd, 95 % interval per metric), ``per_seed``; per case the paired
ratios of every other controller to RPD (``ratios["pd/rpd"]``...); the gains and
their source, the scenario of each case and the paper's table.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import pickle
import subprocess
import sys
import tempfile
import zlib
from collections.abc import Mapping, Sequence
from contextlib import nullcontext
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from groundstation.analysis import runs, stats
from groundstation.analysis.axes_scoring import axis_figures, format_axes_table
from groundstation.analysis.figures import RunSeries, plot_runs
from groundstation.analysis.pool import JobError, JobFailure, Runner, WorkerPool, default_workers, run_parallel
from groundstation.analysis.provenance import code_digest
from groundstation.analysis.runs import RunResult, RunSpec, case_key
from groundstation.config.load import ConfigError, load_vehicle
from groundstation.control import registry
from groundstation.core.types import HEAVE_ONLY, parse_axes

PAPER_TABLE = {"nominal": {"pd": 0.0036, "rpd": 0.00095}, "disturbed": {"pd": 0.0789, "rpd": 0.0047}}
PHYSICS_DT_S = 0.001
ESC_TIMEOUT_S = 0.25
REFERENCE_CONTROLLER = "rpd"
"""Ratios are every other controller's metric over this one's, paired by seed."""
AIDED_REFERENCE = "rpd_accel"
"""When flown, also every other controller's metric over this one's (``c/rpd_accel``)."""

SCALAR_METRICS = (
    "rmse_z_m",
    "rmse_z_meas_m",
    "max_abs_err_z_m",
    "mean_abs_force_n",
    "force_sq_integral_n2s",
    "chattering_n_per_s",
    "thrust_tv_n_per_s",
    "force_hf_power_n2",
    "duration_s",
    "ticks",
    "missed_ticks",
)
_N_HEAVE_METRICS = len(SCALAR_METRICS)
SCALAR_METRICS += tuple(runs.AXIS_METRICS.values())  # present in multi-axis runs only
RATIO_METRICS = ("rmse_z_m", "max_abs_err_z_m", "thrust_tv_n_per_s", "force_hf_power_n2", "chattering_n_per_s")


@dataclass(frozen=True)
class Job:
    """One seed of one case point of one vehicle, for every controller (a worker's unit).

    Attributes:
        specs: the runs, one per controller, sharing vehicle, case, overrides and seed.
        transport: "inproc" or "zenoh".
        logs: per controller, the CSV log to write (None: none).
        keep_series: return the time series (for the case's figure).
        cache_dir: where the study keeps the jobs flown (``cache_path``; None: no cache).
        ship_logs: send the logs back with the results instead of writing them where the worker
            runs (a cluster's worker need not see this machine's files).
    """

    specs: tuple[RunSpec, ...]
    transport: str = "inproc"
    logs: Mapping[str, str | None] = field(default_factory=dict)
    keep_series: bool = False
    cache_dir: str | None = None
    ship_logs: bool = False

    def __str__(self) -> str:
        s = self.specs[0]
        return f"{Path(s.vehicle).stem}/{case_key(s.case, s.overrides)}/seed {s.seed}"


@dataclass
class FlownJob:
    """What a worker sends back for a job: its runs, and with ``ship_logs`` their CSV logs.

    Attributes:
        results: one per controller, ``log`` naming the job's log path (where this machine writes it).
        logs: the job's log path -> the log's bytes, zlib-compressed (``ship_logs`` only).
    """

    results: list[RunResult]
    logs: dict[str, bytes] = field(default_factory=dict)


def fly_job(job: Job) -> FlownJob:
    """Fly every run of ``job`` (module level: it runs in the worker processes, or a cluster's workers).

    The logs go to the job's paths, or with ``ship_logs`` into a temporary folder from which they
    travel back compressed; nothing is read from or written to the cache here (``store_flown``,
    on this machine, does that).
    """
    wanted = {c: p for c, p in job.logs.items() if p}
    if not job.ship_logs:
        return FlownJob(runs.fly(job.specs, job.transport, {c: Path(p) for c, p in wanted.items()}, job.keep_series))
    with tempfile.TemporaryDirectory(prefix="groundstation-logs-") as tmp:
        local = {c: Path(tmp) / f"{c}.csv" for c in wanted}
        results = runs.fly(job.specs, job.transport, local, job.keep_series)
        logs = {wanted[c]: zlib.compress(path.read_bytes(), 1) for c, path in local.items() if path.exists()}
    for r in results:
        if r.log is not None:
            r.log = Path(wanted[r.spec.controller])
    return FlownJob(results, logs)


def write_atomically(path: Path, data: bytes) -> None:
    """``path`` holds ``data`` whole or is left as it was (a temporary file beside it, then renamed)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def store_flown(job: Job, flown: FlownJob) -> list[RunResult]:
    """On this machine, as a job's results arrive: write its shipped logs, then its cache entry.

    Both writes are atomic and the entry is named by the job (``cache_path``), so a job completed
    twice (a worker lost after finishing it) writes the same file twice, harmlessly; an entry
    exists only once its logs do.
    """
    for path, data in flown.logs.items():
        write_atomically(Path(path), zlib.decompress(data))
    cached = cache_path(job)
    if cached is not None:
        write_atomically(cached, pickle.dumps(flown.results))
    return flown.results


def cache_path(job: Job) -> Path | None:
    """Where the study keeps ``job``'s results: a hash of the job and of the code (``provenance.code_digest``)
    under ``cache_dir``, so a run flown by other code is flown again rather than mixed in."""
    if job.cache_dir is None:
        return None
    key = replace(job, cache_dir=None, logs={}, transport="any", ship_logs=False)
    text = f"{code_digest()}|{key!r}"
    return Path(job.cache_dir) / (hashlib.sha256(text.encode()).hexdigest()[:24] + ".pkl")


def load_cached(job: Job) -> list[RunResult] | None:
    """``job``'s results from the cache, or None (none kept, or an entry that does not read)."""
    path = cache_path(job)
    if path is None or not path.exists():
        return None
    try:
        results = pickle.loads(path.read_bytes())
    except Exception:  # unreadable: fly it again (the new entry replaces it)
        return None
    return results if isinstance(results, list) and len(results) == len(job.specs) else None


def failed_results(job: Job, failure: JobFailure) -> list[RunResult]:
    """The runs of a job that raised: each failed with the reason (not cached: flown again next time)."""
    return [RunResult(spec, {"failed": f"could not fly: {failure.reason}"}) for spec in job.specs]


# ---------------------------------------------------------------------------- the plan


def parse_sweep(text: str) -> tuple[str, list[float]]:
    """``KEY=START:STOP:N`` -> (KEY, N evenly spaced values from START to STOP).

    Raises:
        ValueError: not in that form, or N < 1.
    """
    key, sep, rng = text.partition("=")
    parts = rng.split(":")
    if not sep or not key.strip() or len(parts) != 3:
        raise ValueError(f"--sweep: {text!r}: expected KEY=START:STOP:N, e.g. mismatch.thrust_scale=0.5:1:6")
    try:
        start, stop, n = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise ValueError(f"--sweep: {text!r}: START and STOP must be numbers and N an integer") from None
    if n < 1:
        raise ValueError(f"--sweep: {text!r}: N must be >= 1")
    return key.strip(), [float(v) for v in np.linspace(start, stop, n)]


def case_points(cases: Sequence[str], sweeps: Sequence[str]) -> list[tuple[str, tuple[tuple[str, Any], ...]]]:
    """Every (case, overrides) to fly: each case once, or at every point of the sweeps' product."""
    axes = [parse_sweep(s) for s in sweeps]
    points: list[tuple[tuple[str, Any], ...]] = [()]
    for key, values in axes:
        points = [(*p, (key, v)) for p in points for v in values]
    return [(case, p) for case in cases for p in points]


def gains_for(vehicle: str, controllers: Sequence[str], gains_dir: str | None) -> tuple[dict[str, dict], dict]:
    """Per controller the gains to fly (over the shipped ones) and where they come from.

    Raises:
        ConfigError: a tuned file is missing or invalid.
    """
    from groundstation.study.tune import read_tuned

    gains: dict[str, dict] = {}
    source: dict[str, Any] = {}
    for c in controllers:
        if gains_dir is None:
            gains[c], source[c] = {}, "shipped"
            continue
        path = Path(gains_dir) / f"{Path(vehicle).stem}-{c}.toml"
        if not path.exists():
            raise ConfigError(
                path,
                "(file)",
                f"no tuned gains for {c} on {Path(vehicle).stem} "
                f"(run groundstation tune --vehicle {vehicle} --controller {c})",
            )
        gains[c], record = read_tuned(path, c)
        source[c] = {"tuned": str(path), **record}
    return gains, source


@dataclass
class Plan:
    """What an experiment flies (one or more vehicles)."""

    vehicles: list[str]
    cases: list[str]
    controllers: list[str]
    seeds: list[int]
    sweeps: list[str] = field(default_factory=list)
    gains_dir: str | None = None
    estimator: dict[str, Any] = field(default_factory=dict)
    gain_overrides: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Per controller, gains over the shipped or tuned ones (``tradeoff --kd-filter``)."""
    rate_hz: float = 100.0
    duration_s: float = runs.DEFAULT_DURATION_S
    transport: str = "inproc"
    logs: str = "first"
    axes: str = "z"
    trajectory: str = "paper"
    turn_rate_deg_s: float = 10.0
    sensors: tuple[tuple[str, Any], ...] = ()
    """Scenario overrides of the sensor fit for every run (``RunSpec.sensors``; ``--accelerometer``)."""

    @property
    def multi_axis(self) -> bool:
        """More than depth under closed-loop control."""
        return parse_axes(self.axes) != HEAVE_ONLY

    cache_dir: str | None = None
    ship_logs: bool = False
    """Workers send the logs back (a cluster) instead of writing them (``Job.ship_logs``)."""

    def out_dir(self, out: Path, vehicle: str) -> Path:
        """One vehicle: ``out`` itself; several: ``out/<vehicle>``."""
        return out if len(self.vehicles) == 1 else out / Path(vehicle).stem

    def jobs(self, out: Path) -> list[Job]:
        """Every job, in a fixed order (vehicle, case point, seed)."""
        jobs = []
        for vehicle in self.vehicles:
            gains, _ = gains_for(vehicle, self.controllers, self.gains_dir)
            for case, overrides in case_points(self.cases, self.sweeps):
                for seed in self.seeds:
                    first = seed == self.seeds[0]
                    specs = tuple(
                        RunSpec(
                            vehicle,
                            case,
                            c,
                            seed,
                            {**gains[c], **self.gain_overrides.get(c, {})},
                            overrides,
                            dict(self.estimator),
                            self.rate_hz,
                            self.duration_s,
                            self.axes,
                            self.trajectory,
                            self.turn_rate_deg_s,
                            self.sensors,
                        )
                        for c in self.controllers
                    )
                    logs = (
                        {
                            c: str(self.out_dir(out, vehicle) / _log_name(case_key(case, overrides), c, seed, first))
                            for c in self.controllers
                        }
                        if (self.logs == "all" or (self.logs == "first" and first))
                        else {}
                    )
                    jobs.append(
                        Job(
                            specs,
                            self.transport,
                            logs,
                            keep_series=first,
                            cache_dir=self.cache_dir,
                            ship_logs=self.ship_logs,
                        )
                    )
        return jobs


def _log_name(case: str, controller: str, seed: int, first: bool) -> str:
    safe = "".join(ch if ch.isalnum() or ch in "-_.=" else "_" for ch in case)
    return f"{safe}-{controller}.csv" if first else f"{safe}-{controller}-s{seed}.csv"


# ---------------------------------------------------------------------------- aggregation


def _mean_value(values: list[Any]) -> Any:
    """The mean over seeds of one metric (element-wise for per-hold lists; ints stay ints when all equal)."""
    if all(isinstance(v, list) for v in values):
        width = min(len(v) for v in values)
        return [_mean_value([v[i] for v in values]) for i in range(width)]
    finite = [v for v in values if v is not None and isinstance(v, int | float) and math.isfinite(v)]
    if not finite:
        return None
    if all(isinstance(v, int) and not isinstance(v, bool) for v in finite) and len(set(finite)) == 1:
        return finite[0]
    return float(np.mean(finite))


def aggregate(results: Sequence[RunResult], controllers: Sequence[str], seeds: Sequence[int]) -> dict[str, Any]:
    """``cases`` and ``ratios`` of results.json for one vehicle's runs."""
    by_case: dict[str, dict[str, dict[int, RunResult]]] = {}
    for r in results:
        key = case_key(r.spec.case, r.spec.overrides)
        by_case.setdefault(key, {}).setdefault(r.spec.controller, {})[r.spec.seed] = r
    cases: dict[str, Any] = {}
    ratios: dict[str, Any] = {}
    for key, per_ctrl in by_case.items():
        cases[key] = {}
        # the metrics of a flown run of this case (of any controller): a controller none of whose seeds
        # flew still lists them all (None), so tables and reports show it as failed
        flown_names = next(
            (list(r.metrics) for per in per_ctrl.values() for r in per.values() if "failed" not in r.metrics),
            list(SCALAR_METRICS[:_N_HEAVE_METRICS]),
        )
        for c in controllers:
            seeded = [per_ctrl[c][s] for s in seeds]
            names = next((list(r.metrics) for r in seeded if "failed" not in r.metrics), flown_names)
            names = [m for m in names if m != "failed"]
            entry = {m: _mean_value([r.metrics.get(m) for r in seeded]) for m in names}
            entry["stats"] = {
                m: stats.summary([r.metrics.get(m) for r in seeded]) for m in SCALAR_METRICS if m in names
            }
            entry["per_seed"] = {
                str(s): {m: r.metrics.get(m) for m in SCALAR_METRICS if m in names} for s, r in zip(seeds, seeded)
            }
            if seeded[0].log is not None:
                entry["log"] = seeded[0].log.name
            failures = {str(s): r.metrics["failed"] for s, r in zip(seeds, seeded) if "failed" in r.metrics}
            if failures:
                entry["failed"] = failures
            cases[key][c] = entry
        for reference in (REFERENCE_CONTROLLER, AIDED_REFERENCE):
            if reference not in per_ctrl:
                continue
            ref = [per_ctrl[reference][s].metrics for s in seeds]
            ratios.setdefault(key, {}).update(
                {
                    f"{c}/{reference}": {
                        m: stats.paired_ratio([per_ctrl[c][s].metrics.get(m) for s in seeds], [x.get(m) for x in ref])
                        for m in RATIO_METRICS
                    }
                    for c in controllers
                    if c != reference
                }
            )
    return {"cases": cases, "ratios": ratios}


def _setup_record(
    vehicle: str,
    case: str,
    overrides: Sequence[tuple[str, Any]],
    rate_hz: float,
    sensors: Sequence[tuple[str, Any]] = (),
) -> dict[str, Any]:
    """What the simulator did to the plant and the sensors in this case (for reviewers)."""
    params = load_vehicle(vehicle)
    scenario = runs.load_case(case, (*sensors, *overrides))
    return {
        "scenario": _jsonable(asdict(scenario)),
        "simulator": {
            "physics_dt_s": PHYSICS_DT_S,
            "esc_timeout_s": ESC_TIMEOUT_S,
            "control_period_s": 1.0 / rate_hz,
            "n_thrusters": params.n_thrusters,
            "scenario": scenario.name,
            "vehicle": params.name,
        },
        "overrides": {k: v for k, v in overrides},
    }


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        return x.item()
    return x


def vehicle_results(plan: Plan, vehicle: str, results: Sequence[RunResult]) -> dict[str, Any]:
    """results.json of one vehicle."""
    mine = [r for r in results if r.spec.vehicle == vehicle]
    gains, source = gains_for(vehicle, plan.controllers, plan.gains_dir)
    params = load_vehicle(vehicle)
    make = registry.spec
    out: dict[str, Any] = {
        "vehicle": vehicle,
        "rate_hz": plan.rate_hz,
        "seed": plan.seeds[0],
        "seeds": list(plan.seeds),
        "duration_s": plan.duration_s,
        "controllers": list(plan.controllers),
        **aggregate(mine, plan.controllers, plan.seeds),
        "gains": {c: make(c).make(params, gains[c], plan.axes).gains() for c in plan.controllers},
        "gains_source": source,
        "estimator": {**asdict(runs.DifferentiatorParams()), **plan.estimator},
        "setup": {
            case_key(c, o): _setup_record(vehicle, c, o, plan.rate_hz, plan.sensors)
            for c, o in case_points(plan.cases, plan.sweeps)
        },
        "paper_table_rmse_z_m": PAPER_TABLE,
    }
    if plan.sensors:  # an experiment with the scenarios' own sensors writes exactly what it always did
        out["sensors"] = {k: v for k, v in plan.sensors}
    if plan.multi_axis:  # a heave-only experiment writes exactly what it always did
        out.update(
            axes=",".join(parse_axes(plan.axes)), trajectory=plan.trajectory, turn_rate_deg_s=plan.turn_rate_deg_s
        )
    return _jsonable(out)


def run_plan(
    plan: Plan,
    out: Path,
    workers: int | None = None,
    label: str = "experiment",
    runner: Runner | None = None,
    tally: dict[str, Any] | None = None,
) -> dict[str, dict]:
    """Fly the plan; write results.json (per vehicle) and a figure per case; return results by vehicle.

    Args:
        workers: local worker processes (default: the cores), when no ``runner`` is given.
        runner: fly the jobs there instead (e.g. a ``cluster.DaskRunner``; kept open).
        tally: filled with ``runs``, ``runs_flown``, ``runs_from_cache``, ``runs_failed`` (of jobs that
            raised) and ``cpu_s_flown`` (CPU seconds of the jobs flown, wherever they flew).
    """
    for v in plan.vehicles:
        params = load_vehicle(v)
        for c in plan.controllers:
            registry.spec(c, "--controller").make(params)
        for case, overrides in case_points(plan.cases, plan.sweeps):
            runs.load_case(case, overrides)  # a bad case or override is refused before anything flies
    jobs = plan.jobs(out)
    for v in plan.vehicles:
        plan.out_dir(out, v).mkdir(parents=True, exist_ok=True)
    flown: list[Any] = [load_cached(j) for j in jobs]
    # flown seed by seed (every vehicle and case of seed 1, then of seed 2, ...), so an interrupted run
    # leaves complete first seeds in the cache; the results keep the plan's order
    order = sorted(
        (i for i in range(len(jobs)) if flown[i] is None), key=lambda i: (plan.seeds.index(jobs[i].specs[0].seed), i)
    )
    n_cached = sum(len(jobs[i].specs) for i in range(len(jobs)) if flown[i] is not None)
    if n_cached and order:
        print(
            f"{label}: {n_cached} runs kept from an earlier run, {sum(len(jobs[i].specs) for i in order)} to fly",
            file=sys.stderr,
        )
    pool = (
        nullcontext(runner) if runner is not None else WorkerPool(min(workers or default_workers(), max(1, len(order))))
    )
    with pool as used:
        cpu0 = used.cpu_s
        by_seed = run_parallel(
            [jobs[i] for i in order],
            fly_job,
            label=label,
            weight=lambda j: len(j.specs),
            describe=str,
            runner=used,
            keep_going=True,
            on_result=store_flown,
        )
        cpu_s = used.cpu_s - cpu0
    n_failed = 0
    for k, i in enumerate(order):
        if isinstance(by_seed[k], JobFailure):
            flown[i] = failed_results(jobs[i], by_seed[k])
            n_failed += len(jobs[i].specs)
        else:
            flown[i] = by_seed[k]
    if tally is not None:
        total = sum(len(j.specs) for j in jobs)
        tally.update(
            runs=total,
            runs_from_cache=n_cached,
            runs_flown=total - n_cached - n_failed,
            runs_failed=n_failed,
            cpu_s_flown=round(cpu_s, 2),
        )
    results = [r for batch in flown for r in batch]
    by_vehicle: dict[str, dict] = {}
    for v in plan.vehicles:
        res = vehicle_results(plan, v, results)
        d = plan.out_dir(out, v)
        (d / "results.json").write_text(json.dumps(res, indent=2, sort_keys=True))
        _figures(v, [r for r in results if r.spec.vehicle == v and r.series is not None], d)
        if plan.multi_axis:
            axis_figures(
                v,
                [r for r in results if r.spec.vehicle == v and r.series is not None and r.log],
                d,
                parse_axes(plan.axes),
            )
        by_vehicle[v] = res
    return by_vehicle


def _figures(vehicle: str, results: Sequence[RunResult], out_dir: Path) -> None:
    """One figure per case point: the first seed's runs of every controller."""
    by_case: dict[str, dict[str, RunSeries]] = {}
    for r in results:
        if r.series is not None:
            by_case.setdefault(case_key(r.spec.case, r.spec.overrides), {})[r.spec.controller] = r.series
    for key, series in by_case.items():
        safe = "".join(ch if ch.isalnum() or ch in "-_.=" else "_" for ch in key)
        seed = results[0].spec.seed
        plot_runs(
            series, out_dir / f"{safe}.png", f"{Path(vehicle).stem}, {key} (seed {seed}): depth, error, heave force"
        )


# ---------------------------------------------------------------------------- output


def format_table(results: dict[str, Any]) -> str:
    """Depth RMSE per case and controller (mean over seeds, +- 95 % half-interval when there are several)."""
    cases, ctrls = results["cases"], results.get("controllers") or list(next(iter(results["cases"].values())))
    n = len(results.get("seeds", [results["seed"]]))
    head = (
        f"{'Case':<24}" + "".join(f"{c.upper() + ' RMSE_z':>20}" for c in ctrls) + f"{'paper PD':>10}{'paper RPD':>10}"
    )
    title = (
        f"Depth RMSE (true depth, m), {results['vehicle']}, {results['duration_s']:g} s profile, "
        f"{n} seed{'s' if n > 1 else ''}" + (" (mean +- 95 % CI half-width)" if n > 1 else "")
    )
    lines = [title, head]
    for case, per in cases.items():
        paper = PAPER_TABLE.get(case, {})
        cells = []
        for c in ctrls:
            st = per[c]["stats"]["rmse_z_m"]
            ci = st.get("ci95")
            cells.append(
                "failed"
                if st["mean"] is None
                else f"{st['mean']:.5f}" + (f" +-{(ci[1] - ci[0]) / 2:.5f}" if ci else "")
            )
        row = f"{case:<24}" + "".join(f"{x:>20}" for x in cells)
        row += f"{paper.get('pd', float('nan')):>10.5f}{paper.get('rpd', float('nan')):>10.5f}"
        lines.append(row)
    return "\n".join(lines)


def _plan_from_args(args: argparse.Namespace) -> Plan:
    from groundstation.analysis.classes import expand_cases

    seeds = stats.parse_seeds(args.seeds) if args.seeds else [args.seed]
    return Plan(
        vehicles=args.vehicle or ["leonard"],
        cases=expand_cases(args.case or ["nominal", "disturbed"]),
        controllers=args.controller or ["pd", "rpd"],
        seeds=seeds,
        sweeps=args.sweep or [],
        gains_dir=None if args.gains in (None, "shipped") else args.gains,
        estimator=parse_estimator(args.estimator or []),
        rate_hz=args.rate,
        duration_s=args.duration if args.duration is not None else runs.DEFAULT_DURATION_S,
        transport=args.transport,
        logs=args.logs,
        axes=getattr(args, "axes", "z"),
        trajectory=getattr(args, "trajectory", "paper"),
        turn_rate_deg_s=getattr(args, "turn_rate", 10.0),
        sensors=sensor_overrides(args),
    )


ACCELEROMETER_ON = (("sensors.accelerometer.enabled", True),)
"""The sensor fit of ``--accelerometer``: every case's accelerometer on (its own figures)."""


def sensor_overrides(args: argparse.Namespace) -> tuple[tuple[str, Any], ...]:
    """The sensor overrides the options ask for (``--accelerometer``)."""
    return ACCELEROMETER_ON if getattr(args, "accelerometer", False) else ()


def parse_estimator(items: Sequence[str]) -> dict[str, Any]:
    """``["jerk_psd_m2_s5=0.05"]`` -> the rate estimator's fields (``DifferentiatorParams``).

    Raises:
        ConfigError: not KEY=VALUE, an unknown field or a refused value.
    """
    fields = {f for f in asdict(runs.DifferentiatorParams())}
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or key not in fields:
            raise ConfigError("--estimator", item, f"expected KEY=VALUE with KEY one of {', '.join(sorted(fields))}")
        out[key] = value.strip() if key == "kind" else _number(value, key)
    try:
        runs.DifferentiatorParams(**out)
    except ValueError as err:
        raise ConfigError("--estimator", ",".join(out), str(err)) from None
    return out


def _number(text: str, key: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ConfigError("--estimator", key, f"must be a number, got {text!r}") from None


def run_from_args(args: argparse.Namespace) -> int:
    """CLI entry: fly the plan, print the table(s), return an exit code."""
    try:
        plan = _plan_from_args(args)
        results = run_plan(plan, Path(args.out), args.workers)
        if getattr(args, "report", False):
            from groundstation.study.report import write_report

            report = write_report(Path(args.out))
    except (ConfigError, ValueError, RuntimeError, JobError, subprocess.SubprocessError) as err:
        print(f"groundstation experiment: {err}", file=sys.stderr)
        return 2
    failed = 0
    for v, res in results.items():
        print(format_table(res))
        if "axes" in res:
            print(format_axes_table(res))
        for case, per in res["cases"].items():
            for c, entry in per.items():
                for seed, why in entry.get("failed", {}).items():
                    failed += 1
                    print(f"FAILED: {v}/{case}/{c}/seed {seed}: {why}", file=sys.stderr)
        print(
            f"results: {plan.out_dir(Path(args.out), v) / 'results.json'}  (gains: "
            f"{'shipped' if plan.gains_dir is None else 'tuned, ' + plan.gains_dir}; transport {plan.transport})"
        )
    if getattr(args, "report", False):
        print(f"report: {report}")
    return 1 if failed else 0
