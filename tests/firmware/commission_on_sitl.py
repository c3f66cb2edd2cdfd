"""``groundstation commission`` on ArduSub's SITL: start the firmware (a frame's model), commission it, stop it.

    .venv/bin/python -m tests.firmware.commission_on_sitl --vehicle bluerov2 --out runs/commission-bluerov2
    .venv/bin/python -m tests.firmware.commission_on_sitl --model vectored_6dof --vehicle bluerov2_heavy \
        --out runs/commission-heavy

The firmware gets ``JS_GAIN_DEFAULT 1`` (full authority for the ground station) and, unless
``--stock-sysid``, ``MAV_GCS_SYSID 200``; any other argument goes to ``groundstation commission``
(e.g. ``--set-gcs-sysid`` with ``--stock-sysid``, ``--short``). Prints the command and how long it took.
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

from drivers.ardusub.sitl import MODELS, SitlProcess, free_instance
from drivers.host.ports import free_endpoint, free_port
from tests.firmware.sitl_args import add_param_option, boot_params

ROOT = Path(__file__).resolve().parents[2]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--model", default="vectored", choices=sorted(MODELS))
    p.add_argument("--vehicle", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--stock-sysid", action="store_true", help="leave MAV_GCS_SYSID at ArduSub's 255")
    add_param_option(p)
    args, rest = p.parse_known_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    port = free_port(socket.SOCK_DGRAM)
    params = {"JS_GAIN_DEFAULT": 1.0} | ({} if args.stock_sysid else {"MAV_GCS_SYSID": 200.0})
    params |= boot_params(args.param)
    sitl = SitlProcess(port, free_instance(), params, log_path=out / "sitl.log", model=args.model)
    sitl.start()
    t0, load0 = time.monotonic(), os.getloadavg()
    try:
        cmd = [
            str(ROOT / ".venv/bin/groundstation"), "commission", "--vehicle", args.vehicle,
            "--link", f"mavlink:udpin:127.0.0.1:{port}", "--out", str(out), "--listen", free_endpoint(), *rest,
        ]  # fmt: skip
        print(" ".join(cmd), flush=True)
        code = subprocess.call(cmd)
    finally:
        sitl.close()
    load1 = os.getloadavg()
    print(f"exit {code}, {time.monotonic() - t0:.0f} s, load {load0[0]:.1f} -> {load1[0]:.1f}", flush=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
