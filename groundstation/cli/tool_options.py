"""Options of the other commands: ``report``, ``convert``, ``live-view``, ``bench``, ``security-init``."""

from __future__ import annotations

import argparse

from drivers.zenoh.session import DEFAULT_LOOP_ENDPOINT
from groundstation.cli import values


def add_report_options(p: argparse.ArgumentParser) -> None:
    """The options of ``report``."""
    p.add_argument("log", type=values.existing_path, help="run log: PATH.csv, PATH.mcap or a MAVLink run's PATH.tlog")
    p.add_argument("--out", default=None, help="directory for the figure (default beside the log)")


def add_convert_options(p: argparse.ArgumentParser) -> None:
    """The options of ``convert``."""
    p.add_argument("input", metavar="IN", help="run log: .csv, .mcap or .tlog")
    p.add_argument("output", metavar="OUT", help="the new log: .csv or .mcap (the format follows the suffix)")


def add_live_view_options(p: argparse.ArgumentParser) -> None:
    """The options of ``live-view``."""
    p.add_argument("--id", default="rov1", type=values.vehicle_id, help="the loop's vehicle id (default rov1)")
    p.add_argument(
        "--connect",
        action="append",
        default=None,
        type=values.endpoint,
        help=f"the loop's zenoh endpoint (repeatable; default {DEFAULT_LOOP_ENDPOINT})",
    )
    p.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=values.port, default=8765, help="WebSocket port (default 8765)")


def add_bench_options(p: argparse.ArgumentParser) -> None:
    """The options of ``bench``."""
    p.add_argument("--out", default="out/bench")
    p.add_argument("--quick", action="store_true", help="shorter runs (for a smoke check)")
    p.add_argument("--loop-seconds", type=values.positive, default=None, help="seconds per loop-rate cell (default 10)")
    p.add_argument(
        "--rounds",
        type=values.positive_int,
        default=2,
        help="anchor/figure pairs interleaved per figure (A B A B ...; default 2)",
    )
    p.add_argument("--no-tui", action="store_true", help="skip the TUI-beside-the-loop cells and memory")


def add_security_options(p: argparse.ArgumentParser) -> None:
    """The options of ``security-init``."""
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
    p.add_argument("--days", type=values.positive_int, default=365, help="validity, days (default 365)")
    p.add_argument(
        "--passwords",
        action="store_true",
        help="also user-password authentication (then on every link: the vehicle needs vehicle.json5)",
    )
