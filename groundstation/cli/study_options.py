"""Options of the offline study commands: ``experiment``, ``study``, ``study-report``, ``tune``, ``tradeoff``.

Each value is checked once by its ``type=`` (``values`` and the study's own parsers below). The
runs record the specs as given (a seed list ``1-20``, a sweep ``KEY=START:STOP:N``, a case name)
in their configurations and caches, so the values are handed on as those checked specs.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from functools import partial

from groundstation.cli import values
from groundstation.cli.values import _checked

CONTROLLERS = ("pd", "rpd", "rpd_accel", "pid", "adrc", "adrc_accel")
"""The controllers the study flies."""


def controller(text: str) -> str:
    """A controller the study flies."""
    if text not in CONTROLLERS:
        raise argparse.ArgumentTypeError(f"unknown controller {text!r}; choose from {', '.join(CONTROLLERS)}")
    return text


def case(option: str) -> Callable[[str], str]:
    """A scenario name, ``PATH.toml``, ``heave`` or ``all``: every scenario it stands for loads."""

    def parse(text: str) -> str:
        from groundstation.analysis.classes import expand_cases
        from sim_vehicle.scenario import load_scenario

        for name in expand_cases([text]):
            _checked(partial(load_scenario, name), option)
        return text

    parse.__name__ = "case"
    return parse


def seeds_spec(text: str) -> str:
    """Seeds like ``1-20`` or ``1,4,9``, all >= 0 (``analysis.stats.parse_seeds``)."""
    from groundstation.analysis.stats import parse_seeds

    seeds = _checked(lambda: parse_seeds(text), "--seeds")
    if not seeds or min(seeds) < 0:
        raise argparse.ArgumentTypeError(f"expected non-negative seeds like 1-20 or 1,4,9, got {text!r}")
    return text


def sweep(text: str) -> str:
    """``KEY=START:STOP:N`` (``study.experiment.parse_sweep``)."""
    from groundstation.study.experiment import parse_sweep

    _checked(lambda: parse_sweep(text), "--sweep")
    return text


def estimator_item(text: str) -> str:
    """One ``KEY=VALUE`` of the rate estimator (``study.experiment.parse_estimator``)."""
    from groundstation.study.experiment import parse_estimator

    _checked(lambda: parse_estimator([text]), "--estimator")
    return text


def q_spec(text: str) -> str:
    """Positive Kalman white-jerk PSDs like ``0.5,0.15`` (``study.tradeoff.parse_q``)."""
    from groundstation.study.tradeoff import parse_q

    qs = _checked(lambda: parse_q(text), "--q")
    if not qs or min(qs) <= 0:
        raise argparse.ArgumentTypeError(f"expected positive PSDs like 0.5,0.15, got {text!r}")
    return text


def weight_item(text: str) -> str:
    """One ``TERM=W`` cost weight of ``tune`` (``study.tune.parse_weights``)."""
    from groundstation.study.tune import parse_weights

    _checked(lambda: parse_weights([text]), "--weight")
    return text


def gains_dir(text: str) -> str:
    """``shipped`` or a directory of tuned gains."""
    from pathlib import Path

    if text != "shipped" and not Path(text).is_dir():
        raise argparse.ArgumentTypeError(f"{text}: expected 'shipped' or a directory of tuned gains")
    return text


def axes_spec(text: str) -> str:
    """Closed-loop axes, checked (``values.axes``) and kept as the spec the runs record."""
    values.axes(text)
    return text


def experiment_options(
    p: argparse.ArgumentParser, vehicles: str, cases: str, controllers: str, seeds: str | None
) -> None:
    """The options experiment and study share (their defaults differ)."""
    p.add_argument(
        "--vehicle",
        action="append",
        default=None,
        type=values.vehicle_name,
        help=f"preset name or PATH.toml (repeatable; default {vehicles})",
    )
    p.add_argument(
        "--case",
        action="append",
        default=None,
        type=case("--case"),
        help=f"scenario name | PATH.toml | heave (every class acting on depth) | all (repeatable; default {cases})",
    )
    p.add_argument(
        "--controller",
        action="append",
        default=None,
        type=controller,
        help=f"pd | rpd | rpd_accel | pid | adrc | adrc_accel (repeatable; default {controllers})",
    )
    p.add_argument(
        "--accelerometer",
        action="store_true",
        help="every case with its accelerometer on (sensors.accelerometer.enabled = true), for every "
        "controller: the PID's acceleration loop and the *_accel observers use it",
    )
    p.add_argument("--seed", type=values.non_negative_int, default=1, help="one seed (default 1)")
    p.add_argument(
        "--seeds", default=seeds, type=seeds_spec, help="several seeds, e.g. 1-20 or 1,4,9 (overrides --seed)"
    )
    p.add_argument(
        "--sweep",
        action="append",
        default=None,
        type=sweep,
        metavar="KEY=START:STOP:N",
        help="fly every case at N values of a dotted scenario key (repeatable: their product)",
    )
    p.add_argument(
        "--gains",
        default="shipped",
        type=gains_dir,
        help="shipped (config/controllers/<vehicle>.toml) or DIR of tuned gains (groundstation tune)",
    )
    p.add_argument(
        "--estimator",
        action="append",
        default=None,
        type=estimator_item,
        metavar="KEY=VALUE",
        help="the loop's rate estimator, e.g. jerk_psd_m2_s5=0.05 (repeatable)",
    )
    p.add_argument(
        "--transport",
        default="inproc",
        choices=("inproc", "zenoh"),
        help="inproc: the simulator in each worker process, in simulated time (default, fastest); "
        "zenoh: a sim-vehicle process per job, lockstep over zenoh (same results)",
    )
    p.add_argument(
        "--workers", type=values.positive_int, default=None, help="parallel runs (default: the machine's cores)"
    )
    p.add_argument(
        "--logs",
        default="first",
        choices=("first", "all", "none"),
        help="per-tick CSV logs for the first seed (default), every seed or none",
    )
    p.add_argument("--rate", type=values.positive, default=100.0)
    p.add_argument("--duration", type=values.positive, default=None, help="shorten the profile to this many seconds")


def add_experiment_options(p: argparse.ArgumentParser) -> None:
    """The options of ``experiment``."""
    experiment_options(p, "leonard", "nominal, disturbed", "pd, rpd", None)
    p.add_argument("--report", action="store_true", help="also write the study report (report.md) beside")
    p.add_argument("--out", default="out/experiment")
    p.add_argument(
        "--axes", default="z", type=axes_spec, help="closed-loop axes (default z: the paper's Table I); e.g. z,yaw"
    )
    p.add_argument(
        "--trajectory",
        default="paper",
        help="reference (default paper); e.g. paper+heading:15=90,45=0 for the multi-axis case",
    )
    p.add_argument(
        "--turn-rate",
        type=values.positive,
        default=10.0,
        metavar="DEG_S",
        help="peak yaw rate of the heading turns, deg/s (default 10)",
    )


def add_study_options(p: argparse.ArgumentParser) -> None:
    """The options of ``study``."""
    experiment_options(
        p,
        "leonard, bluerov2_heavy",
        "heave",
        "pd, rpd, pid, adrc; with --accelerometer also rpd_accel, adrc_accel",
        "1-20",
    )
    p.add_argument(
        "--tune",
        type=values.positive_int,
        default=None,
        metavar="BUDGET",
        help="first tune every (vehicle, controller) on nominal with this many runs each, fly those gains",
    )
    p.add_argument(
        "--tune-case",
        action="append",
        default=None,
        type=case("--tune-case"),
        metavar="CASE",
        help="with --tune: the case(s) tuned on, the same set for every controller (default nominal); "
        "repeat it to tune on the mean cost over a set",
    )
    p.add_argument(
        "--fresh",
        action="store_true",
        help="fly every run again (default: reuse the runs already flown, kept in OUT/cache)",
    )
    p.add_argument(
        "--cluster",
        default=None,
        metavar="tcp://HOST:PORT",
        help="fly the runs on the workers of this Dask scheduler instead of this machine's cores "
        "(needs the cluster extra; not with --workers; docs/guides/cluster.md)",
    )
    p.add_argument("--out", default="out/study")


def add_study_report_options(p: argparse.ArgumentParser) -> None:
    """The options of ``study-report``."""
    p.add_argument("dir", type=values.existing_path)


def add_tradeoff_options(p: argparse.ArgumentParser) -> None:
    """The options of ``tradeoff``."""
    p.add_argument(
        "--vehicle",
        action="append",
        default=None,
        type=values.vehicle_name,
        help="preset (repeatable; default leonard)",
    )
    p.add_argument(
        "--case", action="append", default=None, type=case("--case"), help="cases (repeatable; default nominal, waves)"
    )
    p.add_argument("--controller", action="append", default=None, type=controller, help="default pd, rpd, pid, adrc")
    p.add_argument("--seeds", default="1-3", type=seeds_spec)
    p.add_argument(
        "--q", default="0.5,0.15,0.05", type=q_spec, help="Kalman white-jerk PSDs to fly, m^2/s^5 (0.5 shipped)"
    )
    p.add_argument(
        "--kd-filter",
        default=None,
        metavar="HZ,...",
        help="fly the PD/RPD D-term low-pass at these cut-offs instead (Hz, 0 = off), e.g. 0,5,2,1",
    )
    p.add_argument("--duration", type=values.positive, default=None, help="shorten the profile (smoke runs)")
    p.add_argument("--gains", default="shipped", type=gains_dir, help="shipped or DIR of tuned gains")
    p.add_argument("--workers", type=values.positive_int, default=None)
    p.add_argument("--out", default="out/tradeoff")


def add_tune_options(p: argparse.ArgumentParser) -> None:
    """The options of ``tune``."""
    p.add_argument("--vehicle", default="leonard", type=values.vehicle_name)
    p.add_argument("--controller", required=True, type=controller, help="pd | rpd | pid | adrc")
    p.add_argument(
        "--case",
        action="append",
        default=None,
        type=case("--case"),
        help="the case tuned on (default nominal, as in the paper); repeat it to tune on the mean cost "
        "over a set of cases",
    )
    p.add_argument(
        "--budget", type=values.positive_int, default=60, help="runs the search may fly, the same for every controller"
    )
    p.add_argument(
        "--seed",
        type=values.non_negative_int,
        action="append",
        default=None,
        help="seed(s) of the runs scored (repeatable; default 1001, outside the study's 1-20)",
    )
    p.add_argument("--search-seed", type=values.non_negative_int, default=1, help="the optimiser's own random seed")
    p.add_argument("--sigma0", type=values.positive, default=None, help="initial step, in decades of each gain")
    p.add_argument(
        "--weight",
        action="append",
        default=None,
        type=weight_item,
        metavar="TERM=W",
        help="cost weights: hf=W (per N rms above 2 Hz), tv=W (per 100 N/s of thrust variation)",
    )
    p.add_argument("--duration", type=values.positive, default=None, help="shorten the profile (smoke runs)")
    p.add_argument("--rate", type=values.positive, default=100.0)
    p.add_argument("--workers", type=values.positive_int, default=None)
    p.add_argument(
        "--cluster",
        default=None,
        metavar="tcp://HOST:PORT",
        help="evaluate each generation's candidates on the workers of this Dask scheduler instead of this "
        "machine's cores (needs the cluster extra; not with --workers; docs/guides/cluster.md)",
    )
    p.add_argument("--out", default="out/tune")
