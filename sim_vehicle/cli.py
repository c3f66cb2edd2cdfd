"""``sim-vehicle``: start the SITL vehicle served over zenoh (docs/design.md §10).

Prints ``sim-vehicle ready id=... listen=... connect=...`` on stdout once it
serves, then runs until Ctrl-C or SIGTERM, closing every zenoh session on the
way out. ``--bench`` instead prints the real-time-factor figures as JSON.
"""

from __future__ import annotations

import argparse
import gc
import json
import signal
import sys
import threading
from collections.abc import Sequence
from typing import Any

from drivers.zenoh.session import DEFAULT_ENDPOINT

LEASE_MS = 1000


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    ap = argparse.ArgumentParser(prog="sim-vehicle", description="Simulated underwater vehicle over zenoh.")
    ap.add_argument("--vehicle", default="leonard", help="preset name or PATH.toml (default leonard)")
    ap.add_argument("--id", default="rov1", dest="vehicle_id", help="vehicle id, keys auv/<id>/... (default rov1)")
    ap.add_argument(
        "--scenario",
        default="nominal",
        help="a preset in config/scenarios/ (nominal, disturbed, waves, payload_drop, ...; "
        "README 'Disturbance classes') or PATH.toml (default nominal)",
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        dest="overrides",
        help="override one scenario value by its dotted key, e.g. mismatch.thrust_scale=0.8 or "
        "'disturbance[0].wrench=[0,0,0,0,0,1.5]' (repeatable; TOML values)",
    )
    ap.add_argument("--lockstep", action="store_true", help="advance one control period per received command")
    ap.add_argument("--period", type=float, default=0.01, help="lockstep control period, s (default 0.01)")
    ap.add_argument("--seed", type=int, default=0, help="sensor / current seed (default 0)")
    ap.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help=f"zenoh endpoint to listen on (repeatable; default {DEFAULT_ENDPOINT} unless --connect is given)",
    )
    ap.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="zenoh endpoint to connect to, e.g. a router (repeatable)",
    )
    ap.add_argument(
        "--mode",
        choices=("auto", "peer", "client"),
        default="auto",
        help="zenoh mode; auto = peer with a --listen endpoint, client when it only connects "
        "(zenoh 1.10 routers do not forward between peers that have gossip off)",
    )
    ap.add_argument("--rate", type=float, default=1000.0, help="physics rate, Hz (default 1000)")
    ap.add_argument("--esc-timeout", type=float, default=0.25, help="thrust to zero after s without commands")
    ap.add_argument("--disarmed", action="store_true", help="start with the ESCs disabled")
    ap.add_argument(
        "--mavlink", metavar="URL", help="also expose the ArduSub-like MAVLink face, e.g. udpout:127.0.0.1:14550"
    )
    ap.add_argument(
        "--realtime",
        action="store_true",
        help="run every thread (physics, publishing, zenoh I/O) at SCHED_FIFO 40 where permitted: "
        "a busy machine does not delay the telemetry (the loop's tick is at 50)",
    )
    ap.add_argument("--bench", action="store_true", help="print rtf.inproc and rtf.lockstep_zenoh as JSON")
    from sim_vehicle.mavlink_face import add_cli_arguments

    add_cli_arguments(ap)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``sim-vehicle`` console script; returns the exit status."""
    args = build_parser().parse_args(argv)
    if args.bench:
        from sim_vehicle.bench import run_bench

        print(json.dumps({"rtf": run_bench(vehicle=args.vehicle)}), flush=True)
        return 0
    try:
        return _serve(args)
    except (ValueError, ImportError) as err:  # ConfigError is a ValueError
        print(f"sim-vehicle: error: {err}", file=sys.stderr, flush=True)
        return 2


def _load(args: argparse.Namespace) -> tuple[Any, Any]:
    from groundstation.config.load import load_vehicle
    from sim_vehicle.scenario import load_scenario, parse_assignment

    if not (args.rate > 0.0 and 1.0 / args.rate <= 0.1):
        raise ValueError(f"--rate must be >= 10 Hz, got {args.rate}")
    preset = load_vehicle(args.vehicle)
    scenario = load_scenario(args.scenario, dict(parse_assignment(text) for text in args.overrides))
    scenario.true_params(preset)  # a thruster the preset lacks is an error before anything starts
    return preset, scenario


def _mavlink_face(sim: Any, url: str, args: argparse.Namespace) -> Any:
    from sim_vehicle.mavlink_face import face_from_args

    return face_from_args(sim, url, args)


def _serve(args: argparse.Namespace) -> int:
    from drivers.zenoh.session import open_session
    from sim_vehicle.server import SimVehicle

    preset, scenario = _load(args)
    listen = args.listen or ([] if args.connect else [DEFAULT_ENDPOINT])
    mode = args.mode if args.mode != "auto" else ("peer" if listen else "client")
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    tuning = "normal"
    if args.realtime:  # before any thread starts: zenoh's, the physics and the publisher inherit it
        from drivers.host.realtime import SIM_PRIORITY, inherited_fifo

        tuning = inherited_fifo(SIM_PRIORITY)
    try:
        session = open_session(listen=listen, connect=args.connect, mode=mode, lease_ms=LEASE_MS)
    except Exception as err:  # zenoh raises its own error type on bad endpoints
        print(f"sim-vehicle: error: cannot open zenoh session: {err}", file=sys.stderr, flush=True)
        return 1
    face = None
    try:
        sim = SimVehicle(
            preset,
            scenario,
            vehicle_id=args.vehicle_id,
            seed=args.seed,
            lockstep=args.lockstep,
            control_period_s=args.period,
            physics_dt_s=1.0 / args.rate,
            esc_timeout_s=args.esc_timeout,
            session=session,
            armed=not args.disarmed,
        )
        try:
            if args.mavlink:
                face = _mavlink_face(sim, args.mavlink, args)
            sim.start()
            gc.collect()
            gc.freeze()
            print(
                f"sim-vehicle ready id={args.vehicle_id} listen={','.join(listen) or '-'} "
                f"connect={','.join(args.connect) or '-'} mode={mode} vehicle={preset.name} "
                f"scenario={scenario.name} "
                f"clock={'lockstep' if args.lockstep else 'realtime'} seed={args.seed} "
                f"scheduling={tuning.replace(' ', '_')}",
                flush=True,
            )
            while not stop.wait(0.2):
                pass
        finally:
            if face is not None:
                face.close()
            sim.close()
    finally:
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
