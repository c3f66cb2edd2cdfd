"""The command-line option the firmware tools share: firmware parameters set at the SITL's boot."""

from __future__ import annotations

import argparse
from collections.abc import Sequence


def add_param_option(parser: argparse.ArgumentParser) -> None:
    """``--param NAME=VALUE`` (repeatable): a firmware parameter the SITL boots with."""
    parser.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a firmware parameter set at boot (e.g. BARO_SPEC_GRAV=1.024, the SITL's sea water)",
    )


def boot_params(items: Sequence[str]) -> dict[str, float]:
    """``["NAME=VALUE", ...]`` as the SITL's parameters.

    Raises:
        SystemExit: an item that is not NAME=NUMBER (argparse's way of refusing an option).
    """
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep or not name.strip():
            raise SystemExit(f"--param {item!r}: expected NAME=NUMBER, e.g. BARO_SPEC_GRAV=1.024")
    return out
