"""``groundstation fault-relay``: a faulty link between the vehicle and the loop, from the command line.

zenoh: ``--id rov1 --relayed-id rov1f --connect VEHICLE_ENDPOINT --listen RELAY_ENDPOINT`` re-publishes
the vehicle as ``rov1f`` (run the loop with ``--id rov1f --connect RELAY_ENDPOINT``). MAVLink UDP:
``--link udp --listen-port P --loop-port L``: point the vehicle's ``udpout`` at P, the loop's
``udpin`` at L. ``--up`` (vehicle -> loop) and ``--down`` take fault specs (``drivers.faults.injection``).
"""

from __future__ import annotations

import argparse
import json
import signal
import threading
from typing import Any

from drivers.faults.relay import UdpFaultRelay, ZenohFaultRelay
from groundstation.cli import values


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--link", choices=("zenoh", "udp"), default="zenoh")
    p.add_argument(
        "--up",
        default="",
        type=values.faults("--up"),
        help="vehicle -> loop faults, e.g. delay=50ms,jitter=10ms,loss=10%%,reorder=1%%",
    )
    p.add_argument("--down", default="", type=values.faults("--down"), help="loop -> vehicle faults (same form)")
    p.add_argument("--id", default="rov1", type=values.vehicle_id, help="zenoh: the vehicle's id")
    p.add_argument(
        "--relayed-id", default=None, type=values.vehicle_id, help="zenoh: the id the loop uses (default <id>-relayed)"
    )
    p.add_argument(
        "--connect", action="append", default=None, type=values.endpoint, help="zenoh: the vehicle's endpoint"
    )
    p.add_argument(
        "--listen", action="append", default=None, type=values.endpoint, help="zenoh: the endpoint the loop connects to"
    )
    p.add_argument("--listen-port", type=values.port, default=14551, help="udp: the port the vehicle sends to")
    p.add_argument("--loop-port", type=values.port, default=14550, help="udp: the loop's udpin port")
    p.add_argument("--report-every", type=values.positive, default=5.0, help="print the counters every S seconds")


def run_from_args(args: argparse.Namespace) -> int:
    up, down = args.up, args.down  # parsed by the option's type
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    relay: Any
    session = None
    if args.link == "udp":
        relay = UdpFaultRelay(args.listen_port, args.loop_port, up, down)
    else:
        from drivers.zenoh.session import DEFAULT_ENDPOINT, open_session

        session = open_session(listen=args.listen or ["tcp/127.0.0.1:7449"], connect=args.connect or [DEFAULT_ENDPOINT])
        relay = ZenohFaultRelay(session, args.id, args.relayed_id or f"{args.id}-relayed", up, down)
    print(f"groundstation fault-relay: {args.link} up={up} down={down}", flush=True)
    try:
        while not stop.wait(args.report_every):
            print(json.dumps(relay.counters()), flush=True)
    finally:
        relay.close()
        if session is not None:
            session.close()
    return 0
