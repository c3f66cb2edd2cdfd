"""The options of ``groundstation commission`` (parsed without the analysis extra: ``--help`` and the
checks need none of the fits)."""

from __future__ import annotations

import argparse

from groundstation.cli import values

RIVALS = ("pd", "pid")
"""The controllers tuned beside RPD on the twin, with the same budget."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``groundstation commission``."""
    p.add_argument(
        "--vehicle", required=True, type=values.vehicle_name, help="the base preset: name or PATH.toml (e.g. bluerov2)"
    )
    p.add_argument(
        "--link",
        required=True,
        type=values.link_url,
        help="mavlink:URL of the vehicle (e.g. mavlink:udpin:0.0.0.0:14550)",
    )
    p.add_argument("--out", required=True, help="DIR for the preset, the report, the logs and the resume state")
    p.add_argument("--name", default=None, help="the written preset's name (default BASE-commissioned)")
    p.add_argument("--min-depth", type=values.non_negative, default=0.6, help="shallowest depth flown, m (default 0.6)")
    p.add_argument("--max-depth", type=values.positive, default=1.6, help="deepest depth flown, m (default 1.6)")
    p.add_argument(
        "--verify-depth",
        type=values.positive,
        default=None,
        help="depth of the verification hold, m (default mid-range)",
    )
    p.add_argument("--rate", type=values.rate_hz, default=100.0, help="control and telemetry rate, Hz (default 100)")
    p.add_argument(
        "--budget",
        type=values.positive_int,
        default=16,
        help="runs each controller's search may fly on the twin (default 16)",
    )
    p.add_argument(
        "--rivals", default=",".join(RIVALS), help="controllers tuned beside RPD, same budget (default pd,pid)"
    )
    p.add_argument(
        "--workers",
        type=values.positive_int,
        default=None,
        help="the twin's parallel runs (default: the machine's cores)",
    )
    p.add_argument(
        "--set-gcs-sysid", action="store_true", help="set MAV_GCS_SYSID to ours for the command (put back at the end)"
    )
    p.add_argument(
        "--signing-key",
        default=None,
        type=values.existing_file,
        help="MAVLink signing key file (or env RPD_MAVLINK_KEY)",
    )
    p.add_argument(
        "--ekf-timeout", type=values.positive, default=45.0, help="how long to wait for the EKF, s (default 45)"
    )
    p.add_argument(
        "--id", default="rov1", type=values.vehicle_id, help="operator id for groundstation tui (default rov1)"
    )
    p.add_argument(
        "--listen",
        action="append",
        default=None,
        type=values.endpoint,
        help="zenoh endpoint for the TUI (default the loop's)",
    )
    p.add_argument(
        "--zenoh-config", default=None, type=values.existing_file, metavar="FILE", help="zenoh security settings"
    )
    p.add_argument(
        "--realtime", action=argparse.BooleanOptionalAction, default=True, help="real-time scheduling (default on)"
    )
    p.add_argument("--short", action="store_true", help="a short variant (fewer, shorter parts: checks in CI)")
    p.add_argument("--fresh", action="store_true", help="fly every stage again (default: reuse DIR/commission.json)")
    p.add_argument("--no-verify", action="store_true", help="skip the verification flights")
    p.add_argument(
        "--axes",
        default="auto",
        help="the written preset's default axes (auto: the axes commissioning identifies, z,yaw; "
        "on vectored_6dof roll and pitch are reachable but not identified)",
    )
