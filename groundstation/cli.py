"""``groundstation`` command line (design.md §10).

With no arguments: the embedded default (simulated vehicle + control loop + TUI).
Subcommands: ``run``, ``tui``, ``experiment``, ``report``, ``bench``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from drivers.zenoh_session import DEFAULT_ENDPOINT as DEFAULT_VEHICLE_ENDPOINT
from drivers.zenoh_session import DEFAULT_LOOP_ENDPOINT


def _add_run(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="the control loop alone")
    p.add_argument("--vehicle", default="leonard", help="preset name or PATH.toml (default leonard)")
    p.add_argument("--id", default="rov1", help="vehicle id, zenoh namespace auv/<id>/ (default rov1)")
    p.add_argument("--link", default="zenoh", help="zenoh | mavlink:URL (e.g. mavlink:udpin:0.0.0.0:14550)")
    p.add_argument("--connect", action="append", default=None,
                   help=f"zenoh endpoint of the vehicle or a router (repeatable; default {DEFAULT_VEHICLE_ENDPOINT})")
    p.add_argument("--listen", action="append", default=None,
                   help=f"zenoh endpoint for the TUI and scripts (repeatable; default {DEFAULT_LOOP_ENDPOINT})")
    p.add_argument("--controller", default="rpd", help="pd | rpd | pid (default rpd)")
    p.add_argument("--gains", default=None, help="controller gains TOML (default config/controllers/<vehicle>.toml)")
    p.add_argument("--gain", action="append", default=[], metavar="KEY=VALUE",
                   help="override one gain of the chosen controller (repeatable), e.g. --gain kp=80")
    p.add_argument("--trajectory", default="paper", help="paper | hold:DEPTH | PATH.csv (default paper)")
    p.add_argument("--rate", type=float, default=100.0, help="control rate, Hz (default 100, up to 1000)")
    p.add_argument("--arm", action="store_true", help="arm at start (waits for telemetry) and run the trajectory")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds of loop time")
    p.add_argument("--log", default=None, help="per-tick CSV log path (default runs/<time>-<id>.csv)")
    p.add_argument("--no-log", action="store_true", help="do not record")
    p.add_argument("--headless", action="store_true", help="print a one-line status every second")
    p.add_argument("--lockstep", action="store_true", help="run in lockstep with a simulated vehicle")
    p.add_argument("--stale-after", type=float, default=None, metavar="S",
                   help="telemetry older than S seconds means FAILSAFE (default max(3 periods, 0.1 s))")
    p.add_argument("--realtime", action="store_true", help="try SCHED_FIFO scheduling (needs privileges)")
    p.add_argument("--spin-us", type=float, default=0.0,
                   help="busy-wait this long before each deadline for lower jitter (costs CPU; default 0)")
    p.add_argument("--thrust-path", default="wrench", choices=("wrench", "pwm"),
                   help="MAVLink only: MANUAL_CONTROL wrench or per-thruster PWM pass-through")
    p.add_argument("--signing-key", default=None,
                   help="MAVLink only: file holding the 32-byte signing key (or env RPD_MAVLINK_KEY)")
    p.add_argument("--tlog", default=None, help="MAVLink only: .tlog path (default beside the log)")


def _add_tui(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("tui", help="attach the TUI to a running control loop")
    p.add_argument("--id", default="rov1")
    p.add_argument("--connect", action="append", default=None,
                   help=f"zenoh endpoint of the control loop (default {DEFAULT_LOOP_ENDPOINT})")


def _add_experiment(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("experiment", help="reproduce the paper's Table I in SITL (lockstep over zenoh)")
    p.add_argument("--vehicle", default="leonard")
    p.add_argument("--case", action="append", default=None, help="nominal | disturbed | PATH.toml (repeatable)")
    p.add_argument("--controller", action="append", default=None, help="pd | rpd | pid (repeatable)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--rate", type=float, default=100.0)
    p.add_argument("--duration", type=float, default=None, help="shorten the profile to this many seconds")
    p.add_argument("--out", default="out/experiment")


def _add_report(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="RMSE and figures from a recorded run")
    p.add_argument("log")
    p.add_argument("--out", default=None, help="directory for the figure (default beside the log)")


def _add_bench(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="performance figures -> DIR/bench.json")
    p.add_argument("--out", default="out/bench")
    p.add_argument("--quick", action="store_true", help="shorter runs (for a smoke check)")
    p.add_argument("--loop-seconds", type=float, default=None, help="seconds per loop-rate cell (default 10)")


def _add_firmware(sub: argparse._SubParsersAction) -> None:
    from groundstation.calibrate import add_arguments as add_calibrate
    from groundstation.sitl_experiment import add_arguments as add_sitl

    add_sitl(sub.add_parser("sitl-experiment", help="PD, RPD, PID and ArduSub's ALT_HOLD on the ArduSub SITL firmware"))
    add_calibrate(sub.add_parser("calibrate", help="fit heave force against MANUAL_CONTROL on an ArduSub vehicle"))


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (also used by the docs and tests)."""
    parser = argparse.ArgumentParser(
        prog="groundstation",
        description="RPD ground station. With no subcommand: simulated vehicle + control loop + TUI.")
    parser.add_argument("--vehicle", default="leonard", help="embedded default: vehicle preset")
    parser.add_argument("--scenario", default="nominal", help="embedded default: simulator scenario")
    parser.add_argument("--headless", action="store_true", help="embedded default: no TUI, print status lines")
    parser.add_argument("--duration", type=float, default=None, help="embedded default: stop after S seconds")
    sub = parser.add_subparsers(dest="command")
    for add in (_add_run, _add_tui, _add_experiment, _add_report, _add_bench, _add_firmware):
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``groundstation`` console script."""
    args = build_parser().parse_args(argv)
    if args.command is None:
        from groundstation.embedded import run_embedded

        headless = True if args.headless else None
        return run_embedded(vehicle=args.vehicle, scenario=args.scenario, headless=headless,
                            duration_s=args.duration)
    if args.command == "run":
        from groundstation.app import run_from_args

        return run_from_args(args)
    if args.command == "tui":
        from groundstation.tui.app import run_tui

        return run_tui(args.id, args.connect or [DEFAULT_LOOP_ENDPOINT])
    if args.command == "experiment":
        from groundstation.experiment import run_from_args as run_experiment

        return run_experiment(args)
    if args.command in ("sitl-experiment", "calibrate"):
        from groundstation import calibrate, sitl_experiment

        return (sitl_experiment if args.command == "sitl-experiment" else calibrate).run_from_args(args)
    if args.command == "report":
        from groundstation.report import run_from_args as run_report

        return run_report(args)
    from groundstation.bench import run_from_args as run_bench

    return run_bench(args)


if __name__ == "__main__":
    sys.exit(main())
