"""Arm a running control loop, fly a depth hold, switch controller, print each controller's RMSE.

Start a simulated vehicle and a loop first (or `make run`), e.g.

    sim-vehicle --vehicle leonard --scenario disturbed &
    groundstation run --trajectory hold:0.3 &
    python examples/hold_and_switch.py --depth 0.3 --seconds 10

The script is the whole experiment: `groundstation.client.GroundStation` does
the zenoh and JSON underneath.
"""

from __future__ import annotations

import argparse
import math

from groundstation.client import GroundStation


def rmse_over(gs: GroundStation, seconds: float) -> tuple[float, int]:
    """RMSE of the depth error over ``seconds`` of loop time, from the status stream (m, samples)."""
    start = gs.status.t_s
    errors = []
    for s in gs.statuses():
        if not s.armed:
            raise SystemExit(f"the loop left ARMED: {s.state} ({s.reason})")
        errors.append(s.error_m)
        if s.t_s >= start + seconds:
            break
    return math.sqrt(sum(e * e for e in errors) / len(errors)), len(errors)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--id", default="rov1", help="the loop's --id")
    p.add_argument("--connect", default="tcp/127.0.0.1:7448", help="the loop's zenoh endpoint (its --listen)")
    p.add_argument("--depth", type=float, default=0.3, help="depth to hold, m")
    p.add_argument("--seconds", type=float, default=10.0, help="seconds to score each controller")
    p.add_argument("--controllers", default="rpd,pd", help="controllers to fly, in order")
    args = p.parse_args()

    with GroundStation.connect(args.id, args.connect) as gs:
        gs.set_reference(f"hold:{args.depth}")
        print("arm:", gs.arm())
        # the dive is shaped (the vehicle's speed and acceleration limits): wait until it is there
        gs.wait_until(lambda s: s.armed and s.ref_depth_m == args.depth and abs(s.error_m) < 0.01, timeout_s=120)
        for name in args.controllers.split(","):
            print(f"{name}:", gs.set_controller(name))
            rmse, n = rmse_over(gs, args.seconds)
            print(f"{name}: hold {args.depth:.2f} m, RMSE {rmse * 1000:.2f} mm over {n} status samples")
        print("disarm:", gs.disarm())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
