"""``groundstation tune``: search a controller's gains on one case (or a set) with CMA-ES, for a stated cost.

Fair tuning means the same rule for every controller: the same case (nominal,
as in the paper; or the same set of cases, ``--case`` repeated), the same seeds (1001 by default: outside the
study's 1-20,
so no study seed is tuned on), the same cost, the same budget of flown runs
and the same search space rule: each tuned gain in log scale within a factor
10 of its shipped value (``KNOBS``; RPD's observer bandwidth wo sets k1 = 2 wo,
k2 = wo^2, as the shipped gains are made). The optimiser is CMA-ES (the
``cma`` package, Hansen's reference implementation) in the coordinates
u = log10(gain / shipped) in [-1, 1], started at u = 0 (the shipped gains)
with step ``sigma0`` decades and its default population; the shipped gains are
flown first and count in the budget, and the best gains flown are kept.

Cost of a run (lower is better; every term in mm-equivalents)::

    J = rmse_z / 1 mm + w_hf * sqrt(force_hf_power) / 1 N + w_tv * thrust_tv / (100 N/s)

RMSE against the true depth over the whole profile; ``force_hf_power`` the
heave command's power above 2 Hz (sensor noise and chattering); ``thrust_tv``
the total variation of every thruster's commanded thrust per second (wear,
heat). With several seeds, or several cases, J is the mean over every
(case, seed) run: a set of cases tunes for the average of them, the same set
for every controller (the study's ``--tune-case``). A run that leaves ARMED (FAILSAFE,
envelope) costs ``FAILED_COST``.

The gains file (``OUT/<vehicle>-<controller>.toml``) holds the complete gains
table ``[<controller>]``, loadable like ``config/controllers/<vehicle>.toml``
(``--gains``), and the search's record in ``[tuning.<controller>]``: the
cost and its terms, the start cost, the budget, seeds, weights, knobs and
bounds, the optimiser and its settings, the best cost per generation.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from groundstation.analysis import runs
from groundstation.analysis.pool import JobError, Progress, Runner, WorkerPool, stop_on_sigterm
from groundstation.analysis.runs import RunSpec
from groundstation.config.load import ConfigError, load_vehicle, read_toml
from groundstation.control import registry

DEFAULT_SEEDS = (1001,)
DEFAULT_SIGMA0 = 0.3
WEIGHTS = {"hf": 0.25, "tv": 0.25}
"""Default cost weights: per N rms of the heave command above 2 Hz, per 100 N/s of thrust variation."""
FAILED_COST = 1000.0
SPAN_DECADES = 1.0
"""Each knob ranges over shipped x 10^[-SPAN, +SPAN]."""


@dataclass(frozen=True)
class Knob:
    """One searched quantity: a gain, or a design knob mapped onto gains (``apply``)."""

    name: str
    apply: Callable[[float], dict[str, float]] | None = None
    start: Callable[[Mapping[str, Any]], float] | None = None

    def gains(self, value: float) -> dict[str, float]:
        """The gains this knob sets for ``value``."""
        return self.apply(value) if self.apply is not None else {self.name: value}

    def shipped(self, gains: Mapping[str, Any]) -> float:
        """The knob's value in the shipped gains."""
        return self.start(gains) if self.start is not None else float(gains[self.name])


def _observer(w: float) -> dict[str, float]:
    return {"k1": 2.0 * w, "k2": w * w}


D_FILTER_START_HZ = 5.0
"""Where the search of the PD / RPD D-term filter starts when the shipped gains have it off (0): 5 Hz,
AC_PID's usual D / velocity-error filter and the shipped PID's ``vel_error_filter_hz``."""


def _d_filter_start(g: Mapping[str, Any]) -> float:
    return float(g["kd_filter_hz"]) or D_FILTER_START_HZ


KNOBS: dict[str, tuple[Knob, ...]] = {
    "pd": (Knob("kp_n_m"), Knob("kd_n_s_m"), Knob("kd_filter_hz", start=_d_filter_start)),
    "rpd": (
        Knob("kp_n_m"),
        Knob("kd_n_s_m"),
        Knob("kd_filter_hz", start=_d_filter_start),
        Knob("observer_rad_s", _observer, lambda g: float(g["k1"]) / 2.0),
        Knob("mu1"),
        Knob("k_hat_max"),
    ),
    "pid": (Knob("pos_p_1_s"), Knob("vel_p_1_s"), Knob("accel_p_kg"), Knob("accel_i_kg_per_s")),
    "adrc": (Knob("kp_n_m"), Knob("kd_n_s_m"), Knob("wo_rad_s")),
}
"""What the search moves, per controller (every other gain stays as shipped).

PD and RPD search their D-term filter (``kd_filter_hz``) from 5 Hz when it is shipped off,
so their first candidate is the shipped gains with that filter; the PID's own filters are
ArduSub's defaults and ADRC's D term closes on its observer's rate.

The model's own numbers are not searched for any controller: RPD's m_z and
ADRC's b0 = 1 / m_z (``b0_scale`` = 1) are the same knowledge, so the comparison
stays one of observers. (Searched too, b0 dominated ADRC's search: x1.12 on b0
alone raised its nominal RMSE from 1.0 to 6.7 mm, so no candidate of the first
generations beat the start and the budget was spent there.)

The accelerometer-aided observers (``rpd_accel``, ``adrc_accel``) search the same knobs as
the observer alone plus the blend's crossover and its accelerometer filter (docs/design.md §15),
with the same budget: two more knobs in the same number of runs."""
KNOBS["rpd_accel"] = (*KNOBS["rpd"], Knob("accel_blend_rad_s"), Knob("accel_filter_rad_s"))
KNOBS["adrc_accel"] = (*KNOBS["adrc"], Knob("accel_blend_rad_s"), Knob("accel_filter_rad_s"))


@dataclass(frozen=True)
class Setting:
    """One tuning problem."""

    vehicle: str
    controller: str
    cases: tuple[str, ...] = ("nominal",)
    seeds: tuple[int, ...] = DEFAULT_SEEDS
    weights: Mapping[str, float] = field(default_factory=lambda: dict(WEIGHTS))
    rate_hz: float = 100.0
    duration_s: float = runs.DEFAULT_DURATION_S
    sensors: tuple[tuple[str, Any], ...] = ()
    """Scenario overrides of the sensor fit for every run (``RunSpec.sensors``)."""


def case_label(cases: Sequence[str]) -> str:
    """The tuning set as one name: ``nominal``, or ``nominal+waves+tether_pull``."""
    return "+".join(cases)


def cost_terms(metrics: Mapping[str, Any], weights: Mapping[str, float]) -> dict[str, float]:
    """The terms of J for one run's metrics (module docstring), and J."""
    rmse_mm = float(metrics["rmse_z_m"]) * 1e3
    hf = weights["hf"] * math.sqrt(max(0.0, float(metrics["force_hf_power_n2"])))
    tv = weights["tv"] * float(metrics["thrust_tv_n_per_s"]) / 100.0
    return {"rmse_mm": rmse_mm, "hf": hf, "tv": tv, "cost": rmse_mm + hf + tv}


def evaluate(job: tuple[Setting, dict[str, Any]]) -> dict[str, float]:
    """Mean cost terms of the gains over the setting's cases and seeds (module level: runs in the workers)."""
    setting, gains = job
    terms: list[dict[str, float]] = []
    for case, seed in [(c, s) for c in setting.cases for s in setting.seeds]:
        spec = RunSpec(
            setting.vehicle,
            case,
            setting.controller,
            seed,
            gains,
            rate_hz=setting.rate_hz,
            duration_s=setting.duration_s,
            sensors=setting.sensors,
        )
        try:
            metrics = runs.fly_inproc(spec).metrics
        except (RuntimeError, ValueError, ArithmeticError):
            metrics = {"failed": "could not fly"}
        if "failed" in metrics:
            return {"rmse_mm": math.nan, "hf": math.nan, "tv": math.nan, "cost": FAILED_COST, "failed": 1.0}
        terms.append(cost_terms(metrics, setting.weights))
    return {k: float(np.mean([t[k] for t in terms])) for k in terms[0]}


class Search:
    """The knobs of one controller in CMA-ES coordinates u = log10(value / shipped).

    ``start``: gains over the shipped ones to start from (and span the search around), e.g.
    commissioning's gains scaled to a fitted model.
    """

    def __init__(
        self, setting: Any, start: Mapping[str, Any] | None = None, knobs: Sequence[Knob] | None = None
    ) -> None:
        params = load_vehicle(setting.vehicle)
        self.spec = registry.spec(setting.controller, "--controller")
        if knobs is None and setting.controller not in KNOBS:
            raise ValueError(f"no search space declared for {setting.controller}; add it to tune.KNOBS")
        self.knobs = tuple(knobs) if knobs is not None else KNOBS[setting.controller]
        from groundstation.config.gains import gains_path_for, load_gains

        shipped = load_gains(params, gains_path_for(setting.vehicle))[setting.controller].as_dict()
        self.shipped = {**shipped, **dict(start or {})}
        self.x0 = [k.shipped(self.shipped) for k in self.knobs]
        for k, x in zip(self.knobs, self.x0):
            if not (math.isfinite(x) and x > 0.0):
                raise ValueError(
                    f"{setting.controller}.{k.name}: the shipped value {x} cannot start a log-scale search"
                )

    def gains(self, u: Sequence[float]) -> dict[str, Any]:
        """The complete gains for coordinates ``u`` (clipped to the bounds)."""
        out = dict(self.shipped)
        for k, x0, ui in zip(self.knobs, self.x0, u):
            out.update(k.gains(x0 * 10.0 ** float(np.clip(ui, -SPAN_DECADES, SPAN_DECADES))))
        if "k_hat_initial" in out and "k_hat_max" in out:
            out["k_hat_initial"] = min(out["k_hat_initial"], out["k_hat_max"])
        return out

    def bounds(self) -> dict[str, list[float]]:
        """Each knob's range, in its unit."""
        return {k.name: [x0 * 10.0**-SPAN_DECADES, x0 * 10.0**SPAN_DECADES] for k, x0 in zip(self.knobs, self.x0)}


@dataclass
class TuneResult:
    """The outcome of a search."""

    gains: dict[str, Any]
    terms: dict[str, float]
    start_terms: dict[str, float]
    evaluations: int
    history: list[float]
    record: dict[str, Any]


def tune(
    setting: Any,
    budget: int,
    sigma0: float = DEFAULT_SIGMA0,
    search_seed: int = 1,
    workers: int | None = None,
    label: str = "tune",
    runner: Runner | None = None,
    evaluate_fn: Callable[[Any], dict[str, float]] = evaluate,
    start: Mapping[str, Any] | None = None,
    knobs: Sequence[Knob] | None = None,
) -> TuneResult:
    """Search ``setting`` with CMA-ES for ``budget`` evaluations (the shipped gains first).

    Each generation's candidates are evaluated at once, over ``workers`` local processes or the
    workers of ``runner`` (a ``cluster.DaskRunner``: ``tune --cluster``); the search is the same
    either way (the candidates' costs come back in their order). ``evaluate_fn`` scores one
    ``(setting, gains)`` job (module level: it runs in the workers; default ``evaluate``, the
    simulator's cases; ``commission.twin.evaluate``, a twin); ``start`` the gains to start from
    over the shipped ones, ``knobs`` what is searched (``Search``).

    Raises:
        ValueError: budget < 1 or a controller without a declared search space.
        JobError: a run could not be flown at all (not a bad-gains run, which costs FAILED_COST).
    """
    import cma

    if budget < 1:
        raise ValueError(f"--budget must be >= 1, got {budget}")
    search = Search(setting, start, knobs)
    n = len(search.knobs)
    opts = {
        "bounds": [-SPAN_DECADES, SPAN_DECADES],
        "seed": search_seed,
        "verbose": -9,
        "maxfevals": max(1, budget - 1),
    }
    es = cma.CMAEvolutionStrategy([0.0] * n, sigma0, opts)
    progress = Progress(label, budget, "runs" if len(setting.seeds) * len(setting.cases) == 1 else "evaluations")
    t0 = time.monotonic()
    try:
        pool_cm = nullcontext(runner) if runner is not None else WorkerPool(workers)
        with stop_on_sigterm(), pool_cm as pool:
            first = pool.map([(setting, search.gains([0.0] * n))], evaluate_fn, progress)[0]
            best_u, best = [0.0] * n, first
            used, history = 1, [first["cost"]]
            while used < budget:
                xs = es.ask()
                take = xs[: budget - used]
                terms = pool.map([(setting, search.gains(x)) for x in take], evaluate_fn, progress)
                used += len(take)
                for x, t in zip(take, terms):
                    if t["cost"] < best["cost"]:
                        best_u, best = list(map(float, x)), t
                history.append(best["cost"])
                if len(take) < len(xs):
                    break
                es.tell(xs, [t["cost"] for t in terms])
    finally:
        progress.close()
    record = {
        "vehicle": setting.vehicle,
        "controller": setting.controller,
        "case": case_label(setting.cases),
        "cases": list(setting.cases),
        "seeds": list(setting.seeds),
        "duration_s": setting.duration_s,
        "rate_hz": setting.rate_hz,
        "budget": budget,
        "evaluations": used,
        "cost": best["cost"],
        "terms": best,
        "start_cost": first["cost"],
        "start_terms": first,
        "weights": dict(setting.weights),
        "cost_formula": "rmse_z/1mm + w_hf*sqrt(force_hf_power)/1N + w_tv*thrust_tv/(100 N/s)",
        "optimiser": f"CMA-ES (cma {cma.__version__})",
        "sigma0_decades": sigma0,
        "popsize": int(es.popsize),
        "search_seed": search_seed,
        "space": "log10(gain / shipped)",
        "knobs": search.bounds(),
        "best_u": best_u,
        "history_best_cost": history,
        "wall_s": round(time.monotonic() - t0, 1),
    }
    return TuneResult(search.gains(best_u), best, first, used, history, record)


# ---------------------------------------------------------------------------- the gains file


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} to TOML")


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else _toml_value(k)


def gains_toml(result: TuneResult) -> str:
    """The gains file's text (module docstring)."""
    r = result.record
    c = r["controller"]
    lines = [
        f"# Gains of {c} for {r['vehicle']}, tuned by `groundstation tune` on the {r['case']} case",
        f"# (CMA-ES, {r['evaluations']} runs of a {r['budget']}-run budget; cost {r['cost']:.4f}, "
        f"shipped gains {r['start_cost']:.4f}).",
        "# Load with --gains DIR (experiment, study) or --gains FILE (run). [tuning.*] is the search record.",
        "",
        f"[{c}]",
    ]
    lines += [f"{_key(k)} = {_toml_value(v)}" for k, v in result.gains.items()]
    lines += ["", f"[tuning.{c}]"]
    lines += [f"{_key(k)} = {_toml_value(v)}" for k, v in r.items()]
    return "\n".join(lines) + "\n"


def write_gains(result: TuneResult, out_dir: Path) -> Path:
    """Write ``OUT/<vehicle>-<controller>.toml``; returns its path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{Path(result.record['vehicle']).stem}-{result.record['controller']}.toml"
    path.write_text(gains_toml(result), encoding="utf-8")
    return path


def read_tuned(path: Path, controller: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """The gains of ``controller`` in a tuned file and a summary of its search record.

    Raises:
        ConfigError: no such table, or gains the registry refuses (file, key, reason).
    """
    raw = read_toml(path)
    if controller not in raw or not isinstance(raw[controller], dict):
        raise ConfigError(path, controller, "no gains table for this controller")
    try:
        registry.spec(controller).resolve(raw[controller], None, str(path))
    except ValueError as err:
        raise ConfigError(path, f"{controller}", str(err)) from None
    rec = raw.get("tuning", {}).get(controller, {})
    summary = {
        k: rec[k] for k in ("case", "budget", "evaluations", "cost", "start_cost", "seeds", "optimiser") if k in rec
    }
    return dict(raw[controller]), summary


def parse_weights(items: Sequence[str] | None) -> dict[str, float]:
    """``["hf=2", "tv=0.5"]`` -> the cost weights (the defaults for the terms not given).

    Raises:
        ConfigError: not TERM=W, an unknown term, or a weight that is not finite and >= 0.
    """
    out = dict(WEIGHTS)
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or key.strip() not in WEIGHTS:
            raise ConfigError("--weight", item, f"expected TERM=W with TERM one of {', '.join(WEIGHTS)}")
        try:
            w = float(value)
        except ValueError:
            raise ConfigError("--weight", key, f"must be a number, got {value!r}") from None
        if not (math.isfinite(w) and w >= 0.0):
            raise ConfigError("--weight", key, f"must be finite and >= 0, got {value!r}")
        out[key.strip()] = w
    return out


def run_from_args(args: argparse.Namespace) -> int:
    """CLI entry: tune, write the gains file, print the outcome."""
    from groundstation.analysis.cluster import open_cluster

    runner = None
    try:
        runner = open_cluster(getattr(args, "cluster", None), args.workers)
        cases = tuple(dict.fromkeys(args.case or ["nominal"]))
        setting = Setting(
            args.vehicle,
            args.controller,
            cases,
            tuple(args.seed or DEFAULT_SEEDS),
            parse_weights(args.weight),
            args.rate,
            args.duration if args.duration is not None else runs.DEFAULT_DURATION_S,
        )
        for case in setting.cases:
            runs.load_case(case)
        result = tune(
            setting,
            args.budget,
            args.sigma0 or DEFAULT_SIGMA0,
            args.search_seed,
            args.workers,
            f"tune {args.controller} on {Path(args.vehicle).stem}",
            runner,
        )
        path = write_gains(result, Path(args.out))
    except (ConfigError, ValueError, RuntimeError, JobError) as err:
        print(f"groundstation tune: {err}", file=sys.stderr)
        return 2
    finally:
        if runner is not None:
            runner.close()
    s, b = result.start_terms, result.terms
    print(
        f"{args.controller} on {args.vehicle}, {case_label(setting.cases)}: "
        f"cost {s['cost']:.4f} (shipped) -> {b['cost']:.4f} "
        f"after {result.evaluations} runs; RMSE {s['rmse_mm']:.3f} -> {b['rmse_mm']:.3f} mm"
    )
    print(f"gains: {path}")
    return 0
