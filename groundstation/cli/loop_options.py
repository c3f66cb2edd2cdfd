"""Options of the loop's commands: ``run``, ``identify`` (its ``--fly`` takes ``run``'s) and ``tui``.

Each value is parsed once by its ``type=`` (``values``); ``resolve`` then checks what depends on
several options (the controller named in the gains file, its ``--gain`` overrides, the axes it
implements, the trajectory's turns at ``--turn-rate``) and hands the results on typed:
``args.vehicle`` a ``VehiclePreset``, ``args.axes`` an ``AxisSet``, ``args.fusion`` a
``FusionParams``, ``args.gain`` the overrides by the controller's schema,
``args.controller_factory`` the gains file's ``(make, names)``.

On a MAVLink link the preset's ``[control]``, ``[gains]``, ``[estimator]`` and ``[link]`` tables
give the defaults of ``--axes``, ``--gains``, ``--fusion``, ``--actuation-delay``,
``--wrench-mapping`` and ``--realtime`` (``config.flight``); ``resolve`` puts the resolved values
in their options and the whole ``FlightSettings``, with where each setting came from, in
``args.flight``.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

from drivers.zenoh.session import DEFAULT_ENDPOINT as DEFAULT_VEHICLE_ENDPOINT
from drivers.zenoh.session import DEFAULT_LOOP_ENDPOINT
from groundstation.cli import values


def add_run_options(p: argparse.ArgumentParser) -> None:
    """The options of ``run`` (``identify --fly`` takes them too)."""
    p.add_argument(
        "--vehicle", default="leonard", type=values.vehicle_preset, help="preset name or PATH.toml (default leonard)"
    )
    p.add_argument(
        "--id", default="rov1", type=values.vehicle_id, help="vehicle id, zenoh namespace auv/<id>/ (default rov1)"
    )
    p.add_argument(
        "--link", default="zenoh", type=values.link_url, help="zenoh | mavlink:URL (e.g. mavlink:udpin:0.0.0.0:14550)"
    )
    p.add_argument(
        "--connect",
        action="append",
        default=None,
        type=values.endpoint,
        help=f"zenoh endpoint of the vehicle or a router (repeatable; default {DEFAULT_VEHICLE_ENDPOINT})",
    )
    p.add_argument(
        "--listen",
        action="append",
        default=None,
        type=values.endpoint,
        help=f"zenoh endpoint for the TUI and scripts (repeatable; default {DEFAULT_LOOP_ENDPOINT})",
    )
    p.add_argument("--controller", default="rpd", help="pd | rpd | pid | adrc (default rpd)")
    p.add_argument(
        "--gains",
        default=None,
        type=values.existing_file,
        help="controller gains TOML (default: the preset's [control] gains on a MAVLink link, "
        "else config/controllers/<vehicle>.toml)",
    )
    p.add_argument(
        "--gain",
        action="append",
        default=[],
        type=values.gain_item,
        metavar="KEY=VALUE",
        help="override one gain of the chosen controller (repeatable), e.g. --gain kp_n_m=80",
    )
    p.add_argument(
        "--axes",
        default=None,
        type=values.axes,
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
        type=values.positive,
        default=10.0,
        metavar="DEG_S",
        help="peak yaw rate of the trajectory's heading turns, deg/s (default 10)",
    )
    p.add_argument("--rate", type=values.rate_hz, default=100.0, help="control rate, Hz (default 100, up to 1000)")
    p.add_argument("--arm", action="store_true", help="arm at start (waits for telemetry) and run the trajectory")
    p.add_argument("--duration", type=values.positive, default=None, help="stop after this many seconds of loop time")
    p.add_argument("--log", default=None, help="per-tick CSV log path (default runs/<time>-<id>.csv)")
    p.add_argument(
        "--log-format",
        default="both",
        choices=("csv", "mcap", "both"),
        help="run log format: CSV, MCAP (Foxglove, PlotJuggler) or both, side by side (default both)",
    )
    p.add_argument(
        "--log-segment",
        type=values.positive,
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
        type=values.positive,
        default=None,
        metavar="S",
        help="telemetry older than S seconds means FAILSAFE (default max(3 periods, 0.1 s; 0.3 s over MAVLink))",
    )
    p.add_argument(
        "--grace",
        type=values.non_negative,
        default=0.5,
        metavar="S",
        help="a telemetry loss shorter than S s resumes by itself, holding the pose found; "
        "longer latches FAILSAFE until re-arm (0: every loss latches; default 0.5)",
    )
    p.add_argument(
        "--fusion",
        action=values.FusionAction,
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
        type=values.non_negative,
        default=None,
        metavar="S",
        help="how long a command takes to act on the vehicle, s: the observer is told the wrench "
        "delivered this long ago (default: the preset's [link] actuation_delay_s on a MAVLink link, else 0)",
    )
    p.add_argument(
        "--down-correction",
        type=values.non_negative,
        default=None,
        metavar="S",
        help="MAVLink: time constant over which the link pulls the autopilot's attitude towards the "
        "accelerometer's down for the vertical acceleration, s (0: off; default: the preset's [link] "
        "down_correction_s, else 2)",
    )
    p.add_argument(
        "--reference",
        action="append",
        default=None,
        metavar="KEY=VALUE",
        help="a limit of every depth change (groundstation/control/reference/shaper.py) over the "
        "preset's [reference] table: speed_down_m_s, speed_up_m_s, accel_m_s2, jerk_m_s3 (repeatable; "
        "refused when it would saturate the vertical thrusters); off: depth changes are steps",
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
        type=values.non_negative,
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
        "calibrated force map (auto: the preset's [link] wrench_mapping, else force_map if the preset "
        "holds a measured [ardusub.heave_map])",
    )
    p.add_argument(
        "--signing-key",
        default=None,
        type=values.existing_file,
        help="MAVLink only: file holding the 32-byte signing key (or env RPD_MAVLINK_KEY)",
    )
    p.add_argument("--tlog", default=None, help="MAVLink only: .tlog path (default beside the log)")
    p.add_argument(
        "--zenoh-config",
        default=None,
        type=values.existing_file,
        metavar="FILE",
        help="zenoh security settings (TLS/mTLS, user-password, ACL) from groundstation security-init",
    )


def add_identify_options(p: argparse.ArgumentParser) -> None:
    """The options of ``identify``: the fit's, the excitation's and ``run``'s (for ``--fly``)."""
    p.add_argument(
        "log_file",
        nargs="?",
        type=values.existing_file,
        metavar="LOG",
        help="run log to fit: .csv, .mcap, or a MAVLink .tlog (ours or any ArduSub one)",
    )
    p.add_argument("--fly", action="store_true", help="arm and fly the excitation under PD first (run options apply)")
    p.add_argument("--no-fit", action="store_true", help="with --fly: only fly and record")
    p.add_argument("--out", default=None, help="preset overlay to write (default LOG.identified.toml)")
    p.add_argument("--keep-untrusted", action="store_true", help="write estimates with too-wide intervals too")
    p.add_argument(
        "--min-depth", type=values.non_negative, default=0.5, help="excitation: shallowest depth, m (default 0.5)"
    )
    p.add_argument("--max-depth", type=values.positive, default=1.3, help="excitation: deepest depth, m (default 1.3)")
    p.add_argument(
        "--max-speed", type=values.positive, default=0.35, help="excitation: fastest depth rate, m/s (default 0.35)"
    )
    p.add_argument(
        "--fit-min-depth",
        type=values.non_negative,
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
        type=values.finite,
        default=0.0,
        help="yaw excitation: heading the turns swing about, deg (NED, default 0: north)",
    )
    p.add_argument(
        "--max-yaw-rate",
        type=values.finite,
        default=35.0,
        help="yaw excitation: fastest heading rate, deg/s (default 35)",
    )
    p.add_argument(
        "--esc-zone-us",
        type=values.non_negative_int,
        default=0,
        help="fit a .tlog: servo PWM within this of 1500 us gives no thrust (25 on ArduSub's SITL; default 0)",
    )
    add_run_options(p)


def add_tui_options(p: argparse.ArgumentParser) -> None:
    """The options of ``tui``."""
    p.add_argument("--id", default="rov1", type=values.vehicle_id)
    p.add_argument(
        "--connect",
        action="append",
        default=None,
        type=values.endpoint,
        help=f"zenoh endpoint of the control loop (default {DEFAULT_LOOP_ENDPOINT})",
    )
    p.add_argument(
        "--zenoh-config",
        default=None,
        type=values.existing_file,
        metavar="FILE",
        help="zenoh security settings (TLS/mTLS, user-password) from groundstation security-init",
    )
    p.add_argument("--name", default=None, help="operator name shown to the others (default user@host)")


def resolve_run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """``run`` / ``identify``: the checks between options, and their typed results (module docstring)."""
    from groundstation.config.flight import resolve_flight
    from groundstation.config.gains import controller_factory, parse_gain_overrides
    from groundstation.config.reference import reference_items, reference_limits
    from groundstation.control.estimation.depth_fusion import fusion_params
    from groundstation.control.reference.pose_profiles import parse_pose_trajectory
    from groundstation.core.types import parse_axes

    def checked(option: str, fn: Any) -> Any:
        try:
            return values._checked(fn, option)
        except argparse.ArgumentTypeError as err:
            parser.error(f"argument {option}: {err}")

    preset: values.VehiclePreset = args.vehicle
    settings = checked("--vehicle", lambda: resolve_flight(preset.name, args.link, flight_flags(args), args.lockstep))
    make, names = checked(
        "--gains", lambda: controller_factory(preset.params, preset.name, settings.gains_file, settings.inline_gains)
    )
    if args.controller not in names:
        parser.error(f"argument --controller: unknown controller {args.controller!r}; choose from {', '.join(names)}")
    args.gain = checked("--gain", lambda: parse_gain_overrides([f"{k}={v}" for k, v in args.gain], args.controller))
    args.axes = checked("--axes", lambda: parse_axes(settings.axes))
    checked("--axes", lambda: make(args.controller, args.gain, args.axes))
    if args.trajectory is not None:
        checked("--trajectory", lambda: parse_pose_trajectory(args.trajectory, math.radians(args.turn_rate)))
    args.fusion = checked("--fusion", lambda: fusion_params(settings.fusion))
    args.actuation_delay = settings.actuation_delay_s
    args.wrench_mapping = settings.wrench_mapping
    args.realtime = settings.realtime
    args.flight = settings
    items = args.reference or []
    args.shape_depth_changes = "off" not in items
    if args.shape_depth_changes:
        args.reference_overrides = checked("--reference", lambda: reference_items(items))
        args.reference_limits = checked(
            "--reference", lambda: reference_limits(preset.name, preset.params, args.reference_overrides)
        )
    else:
        args.reference_overrides, args.reference_limits = {}, None
    args.controller_factory = (make, names)


def flight_flags(args: argparse.Namespace) -> dict[str, Any]:
    """The options a preset may default, as given on the command line (None: not given)."""
    mapping = getattr(args, "wrench_mapping", "auto")
    axes = getattr(args, "axes", None)
    return {
        "axes": ",".join(axes) if axes is not None else None,
        "fusion": getattr(args, "fusion_items", None),
        "actuation_delay_s": getattr(args, "actuation_delay", None),
        "gains": getattr(args, "gains", None),
        "wrench_mapping": None if mapping in (None, "auto") else mapping,
        "realtime": getattr(args, "realtime", None),
        "down_correction_s": getattr(args, "down_correction", None),
    }


def run_loop(args: argparse.Namespace) -> int:
    """``groundstation run``."""
    from groundstation.runtime.run import run_from_args

    return run_from_args(args)


def run_identify(args: argparse.Namespace) -> int:
    """``groundstation identify`` (its ``--fly`` runs the loop as ``run`` does)."""
    from groundstation.identify.command import run_from_args
    from groundstation.runtime.run import run_from_args as run_loop_from_args

    return run_from_args(args, run_loop_from_args)


def run_tui(args: argparse.Namespace) -> int:
    """``groundstation tui``."""
    from groundstation.tui.app import run_tui as run

    return run(args.id, args.connect or [DEFAULT_LOOP_ENDPOINT], zenoh_config=args.zenoh_config, name=args.name)
