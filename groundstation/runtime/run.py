"""``groundstation run``: builds the control-loop process from its options and runs it.

The options come parsed and checked (``groundstation.cli.loop_options``): ``args.vehicle`` has
the preset's name and parameters, ``args.axes`` is an axis set, ``args.fusion`` the depth
estimate's parameters, ``args.gain`` the controller's typed overrides and
``args.controller_factory`` the gains file's ``(make, names)``.

Wiring only: the vehicle link (zenoh or MAVLink), the operator port on zenoh,
the recorder, signal handling (Ctrl-C and SIGTERM stop the loop and close the
log), OS timing tuning and the garbage-collector freeze.

On a MAVLink link the settings a preset carries (``config.flight``: axes,
gains, the depth estimate, the actuation delay, the link's wrench mapping and
rates, real-time scheduling) are the defaults and the flags override them; the
start-up output and the log's first event say where each setting came from.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from contextlib import ExitStack
from datetime import datetime
from pathlib import Path
from types import FrameType
from typing import Any

from drivers.host.realtime import LOOP_THREADS_PRIORITY, WakeupLatencyRequest, inherited_fifo
from drivers.link import LinkError, VehicleLink
from drivers.zenoh.session import DEFAULT_ENDPOINT as DEFAULT_VEHICLE_ENDPOINT
from drivers.zenoh.session import DEFAULT_LOOP_ENDPOINT, open_session
from drivers.zenoh.sim_admin import sim_admin
from groundstation.config.flight import FlightSettings
from groundstation.config.load import ConfigError
from groundstation.core.types import HEAVE_ONLY
from groundstation.logs.sinks import RunLog, open_sinks
from groundstation.logs.tlog_recorder import TlogTickWriter
from groundstation.runtime.loop import ControlLoop, LoopConfig
from groundstation.runtime.operator import ZenohOperatorPort
from groundstation.runtime.safety import SafetyConfig
from groundstation.runtime.timing import freeze_gc, tune_process

STALE_AFTER_S = {"zenoh": 0.1, "mavlink": 0.3}
"""The least ``--stale-after`` by link, s: an ArduSub vehicle's telemetry pauses for 90-135 ms now
and then (measured on its SITL at 100 Hz, early after boot and later), which at 0.1 s would be a
FAILSAFE; the simulator over zenoh does not."""


def default_stale_after_s(link: str, period_s: float) -> float:
    """``--stale-after`` when not given: three control periods, at least ``STALE_AFTER_S`` of the link."""
    kind = "mavlink" if link.startswith("mavlink:") else "zenoh"
    return max(3 * period_s, STALE_AFTER_S[kind])


def default_log_path(vehicle_id: str) -> Path:
    """``runs/<UTC time>-<id>.csv`` in the working directory."""
    return Path("runs") / f"{datetime.utcnow():%Y%m%dT%H%M%S}-{vehicle_id}.csv"


def flight_settings(args: argparse.Namespace) -> FlightSettings:
    """The run's settings with their sources (``args.flight``, resolved by the command line), or, for a
    caller that built its options by hand, the options as they are, each said to come from its flag."""
    settings = getattr(args, "flight", None)
    if settings is not None:
        return settings
    mapping = getattr(args, "wrench_mapping", "auto") or "auto"
    return FlightSettings(
        axes=",".join(args.axes),
        actuation_delay_s=float(getattr(args, "actuation_delay", 0.0) or 0.0),
        gains_file=Path(args.gains) if getattr(args, "gains", None) else None,
        wrench_mapping=mapping,
        realtime=bool(getattr(args, "realtime", False)),
        sources={k: "options" for k in ("axes", "fusion", "actuation_delay_s", "gains", "wrench_mapping", "realtime")},
    )


def depth_change_header(args: argparse.Namespace) -> str:
    """The settings header's depth-change limits with their source (``config.reference.reference_header``)."""
    from groundstation.config.reference import reference_header

    if not getattr(args, "shape_depth_changes", True):
        return reference_header(args.vehicle, None)
    limits = getattr(args, "reference_limits", None)
    if limits is None:
        return "reference=the vehicle's thrust margin (default)"
    overrides = getattr(args, "reference_overrides", None)  # parsed once by the command line
    return reference_header(getattr(args.vehicle, "name", args.vehicle), limits, overrides)


def open_link(
    args: argparse.Namespace, session: Any, params: Any, log_path: Path | None, settings: FlightSettings | None = None
) -> VehicleLink:
    """The vehicle link named by ``--link``."""
    if args.link == "zenoh":
        from drivers.zenoh.link import ZenohLink

        return ZenohLink(args.id, session=session, reliable=args.lockstep)
    if args.link.startswith("mavlink:"):
        from drivers.mavlink.link import open_mavlink_link
        from groundstation.runtime.ardusub_setup import mavlink_link_options

        tlog = Path(args.tlog) if args.tlog else (log_path.with_suffix(".tlog") if log_path else None)
        settings = settings or flight_settings(args)
        try:
            options = mavlink_link_options(args.vehicle.name, params, settings.wrench_mapping)
        except (ConfigError, ValueError) as err:
            raise LinkError(f"mavlink link: {err}") from None
        return open_mavlink_link(
            args.link[len("mavlink:") :],
            params=params,
            thrust_path=args.thrust_path,
            signing_key_file=args.signing_key,
            tlog_path=tlog,
            rate_hz=settings.telemetry_rate_hz or args.rate,
            down_correction_s=settings.down_correction_s,
            **options,
        )
    raise LinkError(f"--link {args.link!r}: expected 'zenoh' or 'mavlink:URL'")


def match_simulator_period(session: Any, vehicle_id: str, period_s: float) -> str:
    """Tell a lockstep simulator the loop's control period; returns "" or the problem.

    In lockstep each command advances the simulator by *its* period (``sim-vehicle --period``,
    0.01 s by default) while the loop's clock advances by 1 / ``--rate``: at any rate but 100 Hz
    the simulated vehicle ran slower or faster than the loop's time (a 50 Hz run at half speed:
    measured as a fourfold inertia by ``identify --axis yaw``). The loop sets it instead.
    """
    try:
        sim_admin(session, vehicle_id, "lockstep", enabled=True, period_s=period_s)
    except RuntimeError as err:
        return (
            f"could not set the simulator's control period to {period_s:g} s ({err}); lockstep needs the "
            f"shipped simulator (sim-vehicle --lockstep) for vehicle id {vehicle_id!r}"
        )
    return ""


def _install_signal_handlers(loop: ControlLoop) -> None:
    def stop(signum: int, frame: FrameType | None) -> None:
        loop.stop_requested.set()

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, stop)
        signal.signal(signal.SIGTERM, stop)


def _headless_printer(loop: ControlLoop, stop: threading.Event, realtime: bool = False) -> threading.Thread:
    def show() -> None:
        if realtime:  # like the loop's other threads: preempted while holding the GIL, it would stop the tick
            inherited_fifo(LOOP_THREADS_PRIORITY)
        while not stop.wait(1.0):
            st = loop.status()
            print(
                f"t={st['t_s']:7.2f}s {st['state']:<9} {st['controller']:<3} ref={st['ref_depth_m']:.3f} "
                f"z={st['depth_m'] if st['depth_m'] is not None else float('nan'):.3f} "
                f"F={st['heave_force_n']:+6.2f}N link={st['link']['rate_hz']:.0f}Hz "
                f"missed={st['loop']['missed']}",
                flush=True,
            )

    th = threading.Thread(target=show, name="headless-status", daemon=True)
    th.start()
    return th


def run_from_args(args: argparse.Namespace) -> int:
    """Run the control loop until --duration, shutdown, Ctrl-C or SIGTERM. Returns an exit code."""
    params = args.vehicle.params
    make_controller, controllers = args.controller_factory
    overrides, axes = args.gain, args.axes
    settings = flight_settings(args)
    try:
        make_controller(args.controller, overrides, axes)  # identify --fly flies PD: build it once now
    except (ConfigError, ValueError) as err:
        print(f"groundstation run: {err}", file=sys.stderr)
        return 2
    realtime = settings.realtime
    log_path = None if args.no_log else Path(args.log) if args.log else default_log_path(args.id)
    period_s = 1.0 / args.rate
    cfg = LoopConfig(
        rate_hz=args.rate,
        lockstep=args.lockstep,
        spin_us=args.spin_us,
        controller=args.controller,
        controllers=controllers,
        trajectory=args.trajectory,
        vehicle_id=args.id,
        vehicle_name=params.name,
        axes=",".join(axes),
        turn_rate_deg_s=args.turn_rate,
        fusion=args.fusion,
        actuation_delay_s=settings.actuation_delay_s,
        reference_limits=args.reference_limits,
        shape_depth_changes=args.shape_depth_changes,
        safety=SafetyConfig(
            stale_after_s=args.stale_after or default_stale_after_s(args.link, period_s), grace_s=args.grace
        ),
    )
    with ExitStack() as stack:
        # --realtime: every thread started from here on (zenoh's I/O, which runs the telemetry callback, the log
        # writer, the status publisher) at SCHED_FIFO 45: none holds the GIL while the machine's load preempts it
        threads_tuning = inherited_fifo(LOOP_THREADS_PRIORITY) if realtime else ""
        # --realtime: idle CPUs wake at once (PM QoS, as cyclictest asks); released when the process ends
        wakeup = stack.enter_context(WakeupLatencyRequest(0)) if realtime else None
        try:
            session = open_session(
                listen=args.listen or [DEFAULT_LOOP_ENDPOINT],
                connect=args.connect or [DEFAULT_VEHICLE_ENDPOINT],
                lease_ms=1000,
                config_file=args.zenoh_config,
            )
        except Exception as err:
            print(f"groundstation run: cannot open zenoh session: {err}", file=sys.stderr)
            return 2
        stack.callback(session.close)
        try:
            link = open_link(args, session, params, log_path, settings)
        except LinkError as err:
            print(f"groundstation run: {err}", file=sys.stderr)
            return 2
        stack.callback(link.close)
        if args.lockstep:
            problem = match_simulator_period(session, args.id, period_s)
            if problem:
                print(f"groundstation run: --lockstep: {problem}", file=sys.stderr)
                return 2
        operator = ZenohOperatorPort(session, args.id)
        stack.callback(operator.close)
        try:
            sinks = (
                open_sinks(log_path, args.log_format, params.n_thrusters, getattr(args, "log_segment", None))
                if log_path
                else []
            )
            tlog = getattr(link, "tlog", None)
            if sinks and tlog is not None:  # MAVLink: the loop's ticks in its .tlog too
                sinks.append(TlogTickWriter(tlog))
            recorder = RunLog(sinks) if sinks else None
        except (OSError, ValueError) as err:
            print(f"groundstation run: cannot open the log: {err}", file=sys.stderr)
            return 2
        if recorder is not None:
            stack.callback(recorder.close)

        def factory(name: str, gains: Any, axes: Any = HEAVE_ONLY) -> Any:
            return make_controller(name, {**overrides, **(gains or {})} if name == args.controller else gains, axes)

        loop = ControlLoop(link, params, factory, cfg, recorder=recorder, operator=operator)
        _install_signal_handlers(loop)
        tuned = tune_process(realtime)
        if threads_tuning.startswith("SCHED_FIFO="):
            tuned.append(f"threads_{threads_tuning}")
        if wakeup is not None and wakeup.held:
            tuned.append(wakeup.status)
        if realtime and not any(t.startswith("SCHED_FIFO") for t in tuned):
            print(
                "groundstation run: real-time scheduling refused by the OS (needs CAP_SYS_NICE or an rtprio "
                "limit); the loop runs on the normal scheduler",
                file=sys.stderr,
                flush=True,
            )
        print(
            f"groundstation run: id={args.id} vehicle={params.name} controller={args.controller} "
            f"axes={','.join(axes)} "
            f"rate={args.rate:g}Hz link={args.link} lockstep={args.lockstep} tuning={','.join(tuned) or 'none'} "
            f"log={','.join(map(str, recorder.paths)) if recorder else None}",
            flush=True,
        )
        header = f"{settings.header()}; {depth_change_header(args)}"
        print(f"groundstation run: settings: {header}", flush=True)
        loop.log_event(f"settings: {header}")
        if args.arm:
            ok, reason = loop.arm_when_ready()
            if not ok:
                print(f"groundstation run: could not arm: {reason}", file=sys.stderr)
        printer_stop = threading.Event()
        if args.headless:
            _headless_printer(loop, printer_stop, realtime)
        freeze_gc()
        try:
            # the time an arm request waited for the vehicle does not count against the duration
            summary = loop.run(args.duration + loop.arm_wait_s if args.duration is not None else None)
        finally:
            loop.finish()
        printer_stop.set()
        print(
            f"groundstation run: done ticks={summary.ticks} missed={summary.missed} "
            f"p99_late_us={summary.p99_late_us:.0f} state={summary.final_state} log={summary.log_path}",
            flush=True,
        )
    return 0
