"""Up-front checks of every command-line option (for ``groundstation.cli``).

A bad value is one line naming the option, exit 2.

``OneLineParser`` replaces argparse's usage-plus-error with a single line
(``groundstation run: error: argument --rate: must be > 0, got 0``). ``check``
runs after parsing, before anything is opened or started: numbers by the rules of
``RULES`` (every float must be finite; the named ones positive or non-negative),
files that must exist, and the specs each subcommand parses later (vehicle preset,
controller, gains, axes, trajectory, seeds, sweeps), so no traceback reaches the user.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

POSITIVE = {
    "rate",
    "duration",
    "turn_rate",
    "stale_after",
    "loop_seconds",
    "workers",
    "budget",
    "sigma0",
    "max_speed",
    "max_depth",
    "settle",
    "window",
    "target_depth",
    "step_s",
    "reply_timeout",
    "report_every",
    "days",
    "cycle",
    "log_segment",
}
"""Options (argparse dests) that must be > 0."""

NON_NEGATIVE = {"spin_us", "seed", "search_seed", "min_depth", "fit_min_depth", "instance", "grace", "depth"}
"""Options that must be >= 0."""

EXISTING_FILES = {"log_file", "signing_key", "zenoh_config"}
"""Options naming a file that must exist (and per command: ``INPUTS``)."""

INPUTS = {"report": {"log"}, "study-report": {"dir"}}
"""Arguments that are inputs only for some commands (``run --log`` is written, ``report LOG`` read)."""

CONTROLLERS = ("pd", "rpd", "pid", "adrc")


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line on stderr and exit status 2."""

    def error(self, message: str) -> NoReturn:
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _option(parser: argparse.ArgumentParser, dest: str) -> str:
    for action in parser._actions:
        if action.dest == dest:
            return action.option_strings[-1] if action.option_strings else action.dest
    return "--" + dest.replace("_", "-")


def _values(value: Any) -> list[Any]:
    return list(value) if isinstance(value, list | tuple) else [value]


def _numbers(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    for dest, value in vars(args).items():
        for v in _values(value):
            if isinstance(v, bool) or not isinstance(v, int | float):
                continue
            opt = _option(parser, dest)
            if not math.isfinite(v):
                parser.error(f"argument {opt}: must be a finite number, got {v}")
            if dest in POSITIVE and v <= 0:
                parser.error(f"argument {opt}: must be > 0, got {v:g}")
            if dest in NON_NEGATIVE and v < 0:
                parser.error(f"argument {opt}: must be >= 0, got {v:g}")


def _files(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    dests = EXISTING_FILES | INPUTS.get(args.command, set())
    for dest in dests:
        value = getattr(args, dest, None)
        if value is not None and not Path(value).exists():
            parser.error(f"argument {_option(parser, dest)}: {value}: no such file")


def _try(parser: argparse.ArgumentParser, opt: str, fn: Callable[[], Any]) -> Any:
    try:
        return fn()
    except Exception as err:  # each spec parser raises its own error type; all mean "bad value"
        text = str(err).replace("\n", " ")
        text = text[len(opt) + 2 :] if text.startswith(f"{opt}: ") else text
        parser.error(f"argument {opt}: {text}")


def _run_specs(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """``run`` / ``identify``: vehicle, controller, gains, axes, trajectory, link."""
    from groundstation.config.gains import controller_factory, parse_gain_overrides
    from groundstation.config.load import load_vehicle
    from groundstation.control.reference.pose_profiles import parse_pose_trajectory
    from groundstation.core.types import parse_axes

    if args.rate > 1000:
        parser.error(f"argument --rate: at most 1000 Hz, got {args.rate:g}")
    if args.link != "zenoh" and not (args.link.startswith("mavlink:") and len(args.link) > len("mavlink:")):
        parser.error(f"argument --link: expected 'zenoh' or 'mavlink:URL', got {args.link!r}")
    if args.gains is not None and not Path(args.gains).is_file():
        parser.error(f"argument --gains: {args.gains}: no such file")
    params = _try(parser, "--vehicle", lambda: load_vehicle(args.vehicle))
    _, names = _try(parser, "--gains", lambda: controller_factory(params, args.vehicle, args.gains))
    if args.controller not in names:
        parser.error(f"argument --controller: unknown controller {args.controller!r}; choose from {', '.join(names)}")
    _try(parser, "--gain", lambda: parse_gain_overrides(args.gain, args.controller))
    if args.axes is not None:
        _try(parser, "--axes", lambda: parse_axes(args.axes))
    from groundstation.config.flight import resolve_flight

    _try(parser, "--vehicle", lambda: resolve_flight(args.vehicle, args.link, {"axes": args.axes}))
    if getattr(args, "trajectory", None) is not None:
        _try(parser, "--trajectory", lambda: parse_pose_trajectory(args.trajectory, math.radians(args.turn_rate)))


def _study_specs(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """``experiment`` / ``study`` / ``tradeoff`` / ``tune``: vehicles, controllers, seeds, sweeps."""
    from groundstation.analysis import stats
    from groundstation.config.load import load_vehicle

    for vehicle in _values(getattr(args, "vehicle", None) or []):
        _try(parser, "--vehicle", lambda v=vehicle: load_vehicle(v))
    if getattr(args, "case", None):
        from groundstation.analysis.classes import expand_cases
        from sim_vehicle.scenario import load_scenario

        for case in expand_cases(_values(args.case)):
            _try(parser, "--case", lambda c=case: load_scenario(c))
    for case in _values(getattr(args, "tune_case", None) or []):
        from sim_vehicle.scenario import load_scenario

        _try(parser, "--tune-case", lambda c=case: load_scenario(c))
    for name in _values(getattr(args, "controller", None) or []):
        if name not in CONTROLLERS:
            parser.error(f"argument --controller: unknown controller {name!r}; choose from {', '.join(CONTROLLERS)}")
    if isinstance(getattr(args, "seeds", None), str):
        seeds = _try(parser, "--seeds", lambda: stats.parse_seeds(args.seeds))
        if not seeds or min(seeds) < 0:
            parser.error(f"argument --seeds: expected non-negative seeds like 1-20 or 1,4,9, got {args.seeds!r}")
    if getattr(args, "sweep", None):
        from groundstation.study.experiment import parse_sweep

        for item in args.sweep:
            _try(parser, "--sweep", lambda i=item: parse_sweep(i))
    if getattr(args, "estimator", None):
        from groundstation.study.experiment import parse_estimator

        _try(parser, "--estimator", lambda: parse_estimator(args.estimator))
    if getattr(args, "q", None) is not None:
        from groundstation.study.tradeoff import parse_q

        qs = _try(parser, "--q", lambda: parse_q(args.q))
        if not qs or min(qs) <= 0:
            parser.error(f"argument --q: expected positive PSDs like 0.5,0.15, got {args.q!r}")
    if getattr(args, "weight", None):
        from groundstation.study.tune import _weights

        _try(parser, "--weight", lambda: _weights(args.weight))
    if getattr(args, "gains", None) not in (None, "shipped") and not Path(args.gains).is_dir():
        parser.error(f"argument --gains: {args.gains}: expected 'shipped' or a directory of tuned gains")


ENDPOINT_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws", "unixsock-stream", "serial")


def _names(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Vehicle ids (a zenoh key chunk) and zenoh endpoints (``proto/address``)."""
    for dest in ("id", "relayed_id"):
        value = getattr(args, dest, None)
        if isinstance(value, str) and (not value or any(c in value for c in "/*$?# ")):
            parser.error(f"argument {_option(parser, dest)}: {value!r} must be non-empty, without / * $ ? # or spaces")
    if getattr(args, "command", None) == "fault-relay" and args.link == "udp":
        return
    for dest in ("connect", "listen"):
        for ep in getattr(args, dest, None) or []:
            proto, sep, address = str(ep).partition("/")
            if not sep or proto not in ENDPOINT_PROTOCOLS or not address:
                parser.error(
                    f"argument {_option(parser, dest)}: {ep!r} is not a zenoh endpoint "
                    f"(PROTOCOL/ADDRESS, e.g. tcp/127.0.0.1:7447)"
                )


def check(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Every check of the chosen subcommand (exits 2 with one line on the first bad value)."""
    sub = parser
    if args.command is not None:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                sub = action.choices[args.command]
    _numbers(sub, args)
    _files(sub, args)
    _names(sub, args)
    if getattr(args, "fusion", None):  # run, identify, sitl-experiment
        from groundstation.control.estimation.depth_fusion import fusion_from_items

        _try(sub, "--fusion", lambda: fusion_from_items(args.fusion))
    if args.command in ("run", "identify"):
        _run_specs(sub, args)
    elif args.command in ("experiment", "study", "tradeoff", "tune"):
        _study_specs(sub, args)
    if args.command == "fault-relay":
        from drivers.faults.injection import parse_faults

        for opt in ("up", "down"):
            _try(sub, f"--{opt}", lambda o=opt: parse_faults(getattr(args, o)))
        for opt in ("listen_port", "loop_port"):
            if not 1 <= getattr(args, opt) <= 65535:
                sub.error(f"argument --{opt.replace('_', '-')}: expected a port 1..65535, got {getattr(args, opt)}")
    if (
        args.command in ("sitl-experiment", "calibrate") and args.instance is not None and not 0 <= args.instance <= 9
    ):  # None: a free instance
        sub.error(f"argument --instance: expected 0..9, got {args.instance}")
