"""Write the README's and the docs' TUI screenshot from the real app: ``docs/assets/tui.svg``.

    python docs/scripts/screenshot.py [--out PATH] [--seconds S]

Starts the shipped simulator (``sim-vehicle``, leonard, the ``disturbed`` scenario) and a control
loop (``groundstation run``, RPD) on free loopback ports, runs the TUI under Textual's
``App.run_test()`` at 120 x 40 against them, arms with the TUI's own keys (``a``, then ``y``), lets
the paper's trajectory run ``S`` seconds (default 25: the descent and the first hold), waits until
every panel has drawn a status of that moment, and saves Textual's SVG export of the screen.
Everything it started is stopped on the way out.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import sys
import tempfile
import time
import uuid
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_OUT = ROOT / "docs" / "assets" / "tui.svg"
STATUS_TIMEOUT_S = 60.0


async def _until(pilot: object, predicate: object, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():  # type: ignore[operator]
        if time.monotonic() > deadline:
            raise TimeoutError(f"screenshot: timed out after {timeout_s:g} s waiting for {what}")
        await pilot.pause(0.1)  # type: ignore[attr-defined]


async def capture(out: Path, seconds: float = 25.0) -> Path:
    """Fly the real loop for ``seconds`` of trajectory under the real TUI and save its screen as SVG."""
    from drivers.host.ports import free_endpoint
    from groundstation.client import LoopClient
    from groundstation.launch.embedded import ChildProcess
    from groundstation.launch.sim_process import SimProcess
    from groundstation.tui.app import make_app

    vehicle_id = f"shot{uuid.uuid4().hex[:6]}"
    with tempfile.TemporaryDirectory() as tmp, SimProcess("leonard", "disturbed", vehicle_id) as sim:
        endpoint = free_endpoint()
        argv = [sys.executable, "-m", "groundstation.cli", "run", "--vehicle", "leonard", "--id", vehicle_id]
        argv += ["--connect", sim.endpoint, "--listen", endpoint, "--controller", "rpd", "--trajectory", "paper"]
        argv += ["--log", "runs/demo", "--stale-after", "1.0"]
        here = os.getcwd()
        os.chdir(tmp)  # the loop logs to runs/demo.csv there, the path the TUI shows
        try:
            loop = ChildProcess(argv, Path(tmp) / "loop.txt").start()
        finally:
            os.chdir(here)
        try:
            with LoopClient(vehicle_id, [endpoint]).open(wait_s=STATUS_TIMEOUT_S) as observer:

                def newest() -> dict:
                    return observer.latest() or {}

                app = make_app(vehicle_id, [endpoint], name="operator")
                async with app.run_test(size=(120, 40)) as pilot:
                    await _until(pilot, lambda: app.status is not None, STATUS_TIMEOUT_S, "the loop's status")
                    await _until(
                        pilot,
                        lambda: (newest().get("link") or {}).get("connected"),
                        STATUS_TIMEOUT_S,
                        "telemetry at the loop",
                    )
                    await pilot.press("a", "y")
                    await _until(pilot, lambda: newest().get("state") == "ARMED", STATUS_TIMEOUT_S, "the loop to arm")
                    await _until(
                        pilot,
                        lambda: (newest().get("trajectory_time_s") or 0.0) >= seconds,
                        seconds * 4 + STATUS_TIMEOUT_S,
                        f"{seconds:g} s of the trajectory",
                    )
                    seq = newest()["seq"]
                    await _until(
                        pilot,
                        lambda: all(p.drawn is not None and p.drawn.seq >= seq for p in app.panels),
                        STATUS_TIMEOUT_S,
                        "every panel to draw",
                    )
                    await pilot.pause(1.2)  # the plots redraw every other frame, the health panel every fourth
                    out.parent.mkdir(parents=True, exist_ok=True)
                    app.save_screenshot(filename=out.name, path=str(out.parent))
        finally:
            loop.stop()
    return out


def main(argv: list[str]) -> int:
    """Write the screenshot; exit 1 with the reason if the loop or the TUI did not come up."""
    parser = argparse.ArgumentParser(prog="screenshot.py", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"SVG to write (default {DEFAULT_OUT})")
    parser.add_argument("--seconds", type=float, default=25.0, help="trajectory time before the shot (default 25)")
    args = parser.parse_args(argv)
    try:
        path = asyncio.run(capture(args.out, args.seconds))
    except TimeoutError as err:
        print(err, file=sys.stderr)
        return 1
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    raise SystemExit(main(sys.argv[1:]))
