"""``groundstation`` command line (design.md §10).

With no arguments: the embedded default (simulated vehicle + control loop + TUI).
Subcommands: ``run``, ``tui``, ``experiment``, ``study``, ``study-report``, ``tune``, ``tradeoff``, ``report``,
``convert``,
``bench``, ``identify``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from drivers.zenoh.session import DEFAULT_ENDPOINT as DEFAULT_VEHICLE_ENDPOINT
from drivers.zenoh.session import DEFAULT_LOOP_ENDPOINT
from groundstation.cli.checks import OneLineParser, check


def _add_run(sub: argparse._SubParsersAction) -> None:
    _run_options(sub.add_parser("run", help="the control loop alone"))


def _run_options(p: argparse.ArgumentParser) -> None:
    """The options of ``run`` (``identify --fly`` takes them too)."""
    p.add_argument("--vehicle", default="leonard", help="preset name or PATH.toml (default leonard)")
    p.add_argument("--id", default="rov1", help="vehicle id, zenoh namespace auv/<id>/ (default rov1)")
    p.add_argument("--link", default="zenoh", help="zenoh | mavlink:URL (e.g. mavlink:udpin:0.0.0.0:14550)")
    p.add_argument(
        "--connect",
        action="append",
        default=None,
        help=f"zenoh endpoint of the vehicle or a router (repeatable; default {DEFAULT_VEHICLE_ENDPOINT})",
    )
    p.add_argument(
        "--listen",
        action="append",
        default=None,
        help=f"zenoh endpoint for the TUI and scripts (repeatable; default {DEFAULT_LOOP_ENDPOINT})",
    )
    p.add_argument("--controller", default="rpd", help="pd | rpd | pid | adrc (default rpd)")
    p.add_argument(
        "--gains",
        default=None,
        help="controller gains TOML (default: the preset's [control] gains on a MAVLink link, "
        "else config/controllers/<vehicle>.toml)",
    )
    p.add_argument(
        "--gain",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one gain of the chosen controller (repeatable), e.g. --gain kp_n_m=80",
    )
    p.add_argument(
        "--axes",
        default=None,
        help="closed-loop axes: z | z,yaw | z,roll,pitch,yaw | all (all needs a position fix; "
        "default: the preset's [control] axes on a MAVLink link, else z)",
    )
    p.add_argument(
        "--trajectory",
        default="paper",
        help="paper | hold:DEPTH | hold | PATH.csv, optionally +heading:T=DEG,... (default paper)",
    )
    p.add_argument(
        "--turn-rate",
        type=float,
        default=10.0,
        metavar="DEG_S",
        help="peak yaw rate of the trajectory's heading turns, deg/s (default 10)",
    )
    p.add_argument("--rate", type=float, default=100.0, help="control rate, Hz (default 100, up to 1000)")
    p.add_argument("--arm", action="store_true", help="arm at start (waits for telemetry) and run the trajectory")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds of loop time")
    p.add_argument("--log", default=None, help="per-tick CSV log path (default runs/<time>-<id>.csv)")
    p.add_argument(
        "--log-format",
        default="both",
        choices=("csv", "mcap", "both"),
        help="run log format: CSV, MCAP (Foxglove, PlotJuggler) or both, side by side (default both)",
    )
    p.add_argument(
        "--log-segment",
        type=float,
        default=600.0,
        metavar="S",
        help="start a new MCAP segment (PATH.001.mcap, ...) every S s of loop time: bounded "
        "memory; the log tools read the set as one (default 600)",
    )
    p.add_argument("--no-log", action="store_true", help="do not record")
    p.add_argument("--headless", action="store_true", help="print a one-line status every second")
    p.add_argument("--lockstep", action="store_true", help="run in lockstep with a simulated vehicle")
    p.add_argument(
        "--stale-after",
        type=float,
        default=None,
        metavar="S",
        help="telemetry older than S seconds means FAILSAFE (default max(3 periods, 0.1 s))",
    )
    p.add_argument(
        "--grace",
        type=float,
        default=0.5,
        metavar="S",
        help="a telemetry loss shorter than S s resumes by itself, holding the pose found; "
        "longer latches FAILSAFE until re-arm (0: every loss latches; default 0.5)",
    )
    p.add_argument(
        "--fusion",
        action="append",
        default=None,
        metavar="KEY=VALUE",
        help="depth estimate (groundstation/control/estimation/depth_fusion.py): mode=auto (the vehicle's rate "
        "fused when it reports one; default) | depth_only | model (heave-model Kalman filter fed "
        "the applied force) | imu (Kalman filter on the vehicle's HIGHRES_IMU acceleration; auto "
        "without one), and the filters' numbers, e.g. force_psd=0.3, imu_accel_psd=1e-8 (repeatable; "
        "over the preset's [estimator] on a MAVLink link)",
    )
    p.add_argument(
        "--actuation-delay",
        type=float,
        default=None,
        metavar="S",
        help="how long a command takes to act on the vehicle, s: the observer is told the wrench "
        "delivered this long ago (default: the preset's [link] actuation_delay_s on a MAVLink link, else 0)",
    )
    p.add_argument(
        "--realtime",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="try SCHED_FIFO scheduling and hold a 0 us CPU wake-up latency request (needs privileges; "
        "default: on for a MAVLink link unless the preset's [link] realtime says otherwise, off on zenoh)",
    )
    p.add_argument(
        "--spin-us",
        type=float,
        default=0.0,
        help="busy-wait this long before each deadline for lower jitter (costs CPU; default 0)",
    )
    p.add_argument(
        "--thrust-path",
        default="wrench",
        choices=("wrench", "pwm"),
        help="MAVLink only: MANUAL_CONTROL wrench or per-thruster PWM pass-through",
    )
    p.add_argument(
        "--wrench-mapping",
        default="auto",
        choices=("auto", "mixer", "force_map"),
        help="MAVLink wrench path only: force -> pilot input by the inverse mixer, or by the preset's "
        "calibrated force map (auto: force_map if the preset holds a measured [ardusub.heave_map])",
    )
    p.add_argument(
        "--signing-key",
        default=None,
        help="MAVLink only: file holding the 32-byte signing key (or env RPD_MAVLINK_KEY)",
    )
    p.add_argument("--tlog", default=None, help="MAVLink only: .tlog path (default beside the log)")
    p.add_argument(
        "--zenoh-config",
        default=None,
        metavar="FILE",
        help="zenoh security settings (TLS/mTLS, user-password, ACL) from groundstation security-init",
    )


def _add_identify(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("identify", help="fly an excitation and/or fit the heave model from a run; write a preset")
    p.add_argument(
        "log_file",
        nargs="?",
        metavar="LOG",
        help="run log to fit: .csv, .mcap, or a MAVLink .tlog (ours or any ArduSub one)",
    )
    p.add_argument("--fly", action="store_true", help="arm and fly the excitation under PD first (run options apply)")
    p.add_argument("--no-fit", action="store_true", help="with --fly: only fly and record")
    p.add_argument("--out", default=None, help="preset overlay to write (default LOG.identified.toml)")
    p.add_argument("--keep-untrusted", action="store_true", help="write estimates with too-wide intervals too")
    p.add_argument("--min-depth", type=float, default=0.5, help="excitation: shallowest depth, m (default 0.5)")
    p.add_argument("--max-depth", type=float, default=1.3, help="excitation: deepest depth, m (default 1.3)")
    p.add_argument("--max-speed", type=float, default=0.35, help="excitation: fastest depth rate, m/s (default 0.35)")
    p.add_argument(
        "--fit-min-depth",
        type=float,
        default=0.3,
        help="fit: ignore samples shallower than this, m (hull breaching; default 0.3)",
    )
    p.add_argument(
        "--axis",
        choices=("heave", "yaw"),
        default="heave",
        help="axis to excite and fit (default heave; yaw flies heading turns with depth held, --axes z,yaw)",
    )
    p.add_argument(
        "--yaw-center",
        type=float,
        default=0.0,
        help="yaw excitation: heading the turns swing about, deg (NED, default 0: north)",
    )
    p.add_argument(
        "--max-yaw-rate", type=float, default=35.0, help="yaw excitation: fastest heading rate, deg/s (default 35)"
    )
    p.add_argument(
        "--esc-zone-us",
        type=int,
        default=0,
        help="fit a .tlog: servo PWM within this of 1500 us gives no thrust (25 on ArduSub's SITL; default 0)",
    )
    _run_options(p)


def _add_tui(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("tui", help="attach the TUI to a running control loop")
    p.add_argument("--id", default="rov1")
    p.add_argument(
        "--connect",
        action="append",
        default=None,
        help=f"zenoh endpoint of the control loop (default {DEFAULT_LOOP_ENDPOINT})",
    )
    p.add_argument(
        "--zenoh-config",
        default=None,
        metavar="FILE",
        help="zenoh security settings (TLS/mTLS, user-password) from groundstation security-init",
    )
    p.add_argument("--name", default=None, help="operator name shown to the others (default user@host)")


def _add_soak(sub: argparse._SubParsersAction) -> None:
    from groundstation.launch.soak import add_arguments

    add_arguments(
        sub.add_parser(
            "soak",
            help="hours of simulator + loop + client: missed ticks, lateness, "
            "FAILSAFE, reconnects, memory, log rows per period",
        )
    )


def _add_fault_relay(sub: argparse._SubParsersAction) -> None:
    from groundstation.launch.fault_relay_command import add_arguments

    add_arguments(
        sub.add_parser(
            "fault-relay",
            help="delay, jitter, loss, duplication, reordering, corruption "
            "between vehicle and loop (zenoh or MAVLink UDP)",
        )
    )


def _add_security(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("security-init", help="a CA, certificates, passwords and zenoh configs (mTLS + ACL)")
    p.add_argument("dir", metavar="DIR", help="where to write them (created)")
    p.add_argument(
        "--operator",
        action="append",
        default=None,
        metavar="NAME",
        help="an identity that may command the loop (repeatable; default operator)",
    )
    p.add_argument(
        "--watcher", action="append", default=None, metavar="NAME", help="an identity that may only watch (repeatable)"
    )
    p.add_argument(
        "--host",
        action="append",
        default=None,
        metavar="HOST",
        help="DNS name or IP the certificates are valid for (repeatable; default localhost, 127.0.0.1)",
    )
    p.add_argument("--days", type=int, default=365, help="validity, days (default 365)")
    p.add_argument(
        "--passwords",
        action="store_true",
        help="also user-password authentication (then on every link: the vehicle needs vehicle.json5)",
    )


def _experiment_options(
    p: argparse.ArgumentParser, vehicles: str, cases: str, controllers: str, seeds: str | None
) -> None:
    """The options experiment and study share (their defaults differ)."""
    p.add_argument(
        "--vehicle", action="append", default=None, help=f"preset name or PATH.toml (repeatable; default {vehicles})"
    )
    p.add_argument(
        "--case",
        action="append",
        default=None,
        help=f"scenario name | PATH.toml | heave (every class acting on depth) | all (repeatable; default {cases})",
    )
    p.add_argument(
        "--controller", action="append", default=None, help=f"pd | rpd | pid | adrc (repeatable; default {controllers})"
    )
    p.add_argument("--seed", type=int, default=1, help="one seed (default 1)")
    p.add_argument("--seeds", default=seeds, help="several seeds, e.g. 1-20 or 1,4,9 (overrides --seed)")
    p.add_argument(
        "--sweep",
        action="append",
        default=None,
        metavar="KEY=START:STOP:N",
        help="fly every case at N values of a dotted scenario key (repeatable: their product)",
    )
    p.add_argument(
        "--gains",
        default="shipped",
        help="shipped (config/controllers/<vehicle>.toml) or DIR of tuned gains (groundstation tune)",
    )
    p.add_argument(
        "--estimator",
        action="append",
        default=None,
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
    p.add_argument("--workers", type=int, default=None, help="parallel runs (default: the machine's cores)")
    p.add_argument(
        "--logs",
        default="first",
        choices=("first", "all", "none"),
        help="per-tick CSV logs for the first seed (default), every seed or none",
    )
    p.add_argument("--rate", type=float, default=100.0)
    p.add_argument("--duration", type=float, default=None, help="shorten the profile to this many seconds")


def _add_experiment(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("experiment", help="reproduce the paper's Table I in SITL; many seeds, cases, sweeps")
    _experiment_options(p, "leonard", "nominal, disturbed", "pd, rpd", None)
    p.add_argument("--report", action="store_true", help="also write the study report (report.md) beside")
    p.add_argument("--out", default="out/experiment")
    p.add_argument("--axes", default="z", help="closed-loop axes (default z: the paper's Table I); e.g. z,yaw")
    p.add_argument(
        "--trajectory",
        default="paper",
        help="reference (default paper); e.g. paper+heading:15=90,45=0 for the multi-axis case",
    )
    p.add_argument(
        "--turn-rate",
        type=float,
        default=10.0,
        metavar="DEG_S",
        help="peak yaw rate of the heading turns, deg/s (default 10)",
    )


def _add_study(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("study", help="the robustness study: vehicles x classes x controllers x seeds, and its report")
    _experiment_options(p, "leonard, bluerov2_heavy", "heave", "pd, rpd, pid, adrc", "1-20")
    p.add_argument(
        "--tune",
        type=int,
        default=None,
        metavar="BUDGET",
        help="first tune every (vehicle, controller) on nominal with this many runs each, fly those gains",
    )
    p.add_argument(
        "--tune-case",
        action="append",
        default=None,
        metavar="CASE",
        help="with --tune: the case(s) tuned on, the same set for every controller (default nominal); "
        "repeat it to tune on the mean cost over a set",
    )
    p.add_argument(
        "--fresh",
        action="store_true",
        help="fly every run again (default: reuse the runs already flown, kept in OUT/cache)",
    )
    p.add_argument("--out", default="out/study")


def _add_study_report(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("study-report", help="write DIR/report.md from the results.json files under DIR")
    p.add_argument("dir")


def _add_tradeoff(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("tradeoff", help="tracking vs thrust activity as the loop's rate estimate is smoothed")
    p.add_argument("--vehicle", action="append", default=None, help="preset (repeatable; default leonard)")
    p.add_argument("--case", action="append", default=None, help="cases (repeatable; default nominal, waves)")
    p.add_argument("--controller", action="append", default=None, help="default pd, rpd, pid, adrc")
    p.add_argument("--seeds", default="1-3")
    p.add_argument("--q", default="0.5,0.15,0.05", help="Kalman white-jerk PSDs to fly, m^2/s^5 (0.5 shipped)")
    p.add_argument(
        "--kd-filter",
        default=None,
        metavar="HZ,...",
        help="fly the PD/RPD D-term low-pass at these cut-offs instead (Hz, 0 = off), e.g. 0,5,2,1",
    )
    p.add_argument("--duration", type=float, default=None, help="shorten the profile (smoke runs)")
    p.add_argument("--gains", default="shipped", help="shipped or DIR of tuned gains")
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--out", default="out/tradeoff")


def _add_tune(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("tune", help="search a controller's gains on a case with CMA-ES -> a gains TOML")
    p.add_argument("--vehicle", default="leonard")
    p.add_argument("--controller", required=True, help="pd | rpd | pid | adrc")
    p.add_argument(
        "--case",
        action="append",
        default=None,
        help="the case tuned on (default nominal, as in the paper); repeat it to tune on the mean cost "
        "over a set of cases",
    )
    p.add_argument("--budget", type=int, default=60, help="runs the search may fly, the same for every controller")
    p.add_argument(
        "--seed",
        type=int,
        action="append",
        default=None,
        help="seed(s) of the runs scored (repeatable; default 1001, outside the study's 1-20)",
    )
    p.add_argument("--search-seed", type=int, default=1, help="the optimiser's own random seed")
    p.add_argument("--sigma0", type=float, default=None, help="initial step, in decades of each gain")
    p.add_argument(
        "--weight",
        action="append",
        default=None,
        metavar="TERM=W",
        help="cost weights: hf=W (per N rms above 2 Hz), tv=W (per 100 N/s of thrust variation)",
    )
    p.add_argument("--duration", type=float, default=None, help="shorten the profile (smoke runs)")
    p.add_argument("--rate", type=float, default=100.0)
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--out", default="out/tune")


def _add_report(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="RMSE and figures from a recorded run (.csv, .mcap or .tlog)")
    p.add_argument("log", help="run log: PATH.csv, PATH.mcap or a MAVLink run's PATH.tlog")
    p.add_argument("--out", default=None, help="directory for the figure (default beside the log)")
    p = sub.add_parser("convert", help="rewrite a run log in another format (.csv, .mcap; from .tlog too)")
    p.add_argument("input", metavar="IN", help="run log: .csv, .mcap or .tlog")
    p.add_argument("output", metavar="OUT", help="the new log: .csv or .mcap (the format follows the suffix)")


def _add_live_view(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("live-view", help="serve the loop's live status to Foxglove (WebSocket, read-only)")
    p.add_argument("--id", default="rov1", help="the loop's vehicle id (default rov1)")
    p.add_argument(
        "--connect",
        action="append",
        default=None,
        help=f"the loop's zenoh endpoint (repeatable; default {DEFAULT_LOOP_ENDPOINT})",
    )
    p.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=8765, help="WebSocket port (default 8765)")


def _add_bench(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="performance figures -> DIR/bench.json")
    p.add_argument("--out", default="out/bench")
    p.add_argument("--quick", action="store_true", help="shorter runs (for a smoke check)")
    p.add_argument("--loop-seconds", type=float, default=None, help="seconds per loop-rate cell (default 10)")
    p.add_argument(
        "--rounds", type=int, default=2, help="anchor/figure pairs interleaved per figure (A B A B ...; default 2)"
    )
    p.add_argument("--no-tui", action="store_true", help="skip the TUI-beside-the-loop cells and memory")


def _add_firmware(sub: argparse._SubParsersAction) -> None:
    from groundstation.firmware.sitl_experiment import add_arguments as add_sitl
    from groundstation.identify.calibrate import add_arguments as add_calibrate

    add_sitl(sub.add_parser("sitl-experiment", help="PD, RPD, PID and ArduSub's ALT_HOLD on the ArduSub SITL firmware"))
    add_calibrate(sub.add_parser("calibrate", help="fit heave force against MANUAL_CONTROL on an ArduSub vehicle"))


def _add_commission(sub: argparse._SubParsersAction) -> None:
    from groundstation.commission.command import add_arguments

    add_arguments(
        sub.add_parser(
            "commission",
            help="check, measure, identify, tune on a twin and verify an ArduSub vehicle -> DIR/<name>.toml",
        )
    )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (also used by the docs and tests)."""
    parser = OneLineParser(
        prog="groundstation",
        description="RPD ground station. With no subcommand: simulated vehicle + control loop + TUI.",
    )
    parser.add_argument("--vehicle", default="leonard", help="embedded default: vehicle preset")
    parser.add_argument("--scenario", default="nominal", help="embedded default: simulator scenario")
    parser.add_argument("--headless", action="store_true", help="embedded default: no TUI, print status lines")
    parser.add_argument("--duration", type=float, default=None, help="embedded default: stop after S seconds")
    sub = parser.add_subparsers(dest="command")
    for add in (
        _add_run,
        _add_tui,
        _add_experiment,
        _add_study,
        _add_study_report,
        _add_tune,
        _add_tradeoff,
        _add_report,
        _add_live_view,
        _add_bench,
        _add_identify,
        _add_firmware,
        _add_commission,
        _add_security,
        _add_fault_relay,
        _add_soak,
    ):
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``groundstation`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        check(parser, args)  # every option up front: one line naming it, exit 2
    except SystemExit as exit_:
        return int(exit_.code or 0)
    if args.command is None:
        from groundstation.launch.embedded import run_embedded

        headless = True if args.headless else None
        return run_embedded(vehicle=args.vehicle, scenario=args.scenario, headless=headless, duration_s=args.duration)
    if args.command == "run":
        from groundstation.runtime.run import run_from_args

        return run_from_args(args)
    if args.command == "tui":
        from groundstation.tui.app import run_tui

        return run_tui(args.id, args.connect or [DEFAULT_LOOP_ENDPOINT], zenoh_config=args.zenoh_config, name=args.name)
    if args.command == "soak":
        from groundstation.launch.soak import run_from_args as run_soak

        return run_soak(args)
    if args.command == "fault-relay":
        from groundstation.launch.fault_relay_command import run_from_args as run_relay

        return run_relay(args)
    if args.command == "security-init":
        from groundstation.launch.security import run_from_args as run_security

        return run_security(args)
    if args.command == "experiment":
        from groundstation.study.experiment import run_from_args as run_experiment

        return run_experiment(args)
    if args.command == "identify":
        from groundstation.identify.command import run_from_args as run_identify
        from groundstation.runtime.run import run_from_args as run_loop

        return run_identify(args, run_loop)
    if args.command == "study":
        from groundstation.study.robustness import run_from_args as run_study

        return run_study(args)
    if args.command == "study-report":
        from groundstation.study.report import run_from_args as run_study_report

        return run_study_report(args)
    if args.command == "tradeoff":
        from groundstation.study.tradeoff import run_from_args as run_tradeoff

        return run_tradeoff(args)
    if args.command == "tune":
        from groundstation.study.tune import run_from_args as run_tune

        return run_tune(args)
    if args.command == "commission":
        from groundstation.commission.command import run_from_args as run_commission

        return run_commission(args)
    if args.command in ("sitl-experiment", "calibrate"):
        from groundstation.firmware import sitl_experiment
        from groundstation.identify import calibrate

        return (sitl_experiment if args.command == "sitl-experiment" else calibrate).run_from_args(args)
    if args.command == "report":
        from groundstation.analysis.log_report import run_from_args as run_report

        return run_report(args)
    if args.command == "live-view":
        from groundstation.foxglove.live_view import run_from_args as run_live_view

        return run_live_view(args)
    if args.command == "convert":
        from groundstation.analysis.log_report import convert_from_args

        return convert_from_args(args)
    from groundstation.bench.suite import run_from_args as run_bench

    return run_bench(args)


if __name__ == "__main__":
    sys.exit(main())
