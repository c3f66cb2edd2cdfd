"""Fixtures for the TUI tests: a real simulated vehicle and a real control loop, over zenoh.

The simulator (``sim-vehicle``) and the loop (``groundstation run``) run as
subprocesses on free loopback ports; an independent ``LoopClient`` (the
``observer``) checks what the loop itself reports, never the widgets.
"""

from __future__ import annotations

import asyncio
import sys
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from drivers.host.ports import free_port
from groundstation.client.status import LoopStatus
from groundstation.launch.embedded import ChildProcess
from groundstation.launch.sim_process import SimProcess
from groundstation.tui.client import LoopClient
from tests import helpers

SCREENSHOTS = Path(__file__).resolve().parents[2] / "out" / "tui"  # review these SVGs (gitignored)
STATUS_TIMEOUT_S = 30.0


@dataclass
class Rig:
    """A running simulator + control loop pair."""

    vehicle_id: str
    sim: SimProcess
    loop: ChildProcess
    loop_endpoint: str
    observer: LoopClient

    def status(
        self,
        predicate: Callable[[dict[str, Any]], bool] = lambda s: True,
        timeout_s: float = STATUS_TIMEOUT_S,
        what: str = "loop status",
        after_seq: int | None = None,
    ) -> dict[str, Any]:
        """The loop's own status once ``predicate`` holds; fails the test on timeout."""
        status = self.observer.wait_status(predicate, timeout_s, after_seq=after_seq)
        if status is None:
            last = self.observer.latest()
            pytest.fail(
                f"timed out after {timeout_s} s waiting for {what}; last status: "
                f"{_brief(last)}\nloop output:\n{self.loop.tail()}"
            )
        return status

    def fresh_status(self) -> dict[str, Any]:
        """A status published after this call (not one already received)."""
        latest = self.observer.latest()
        return self.status(after_seq=latest["seq"] if latest else None, what="a fresh status")


def _brief(status: dict[str, Any] | LoopStatus | None) -> str:
    if status is None:
        return "none"
    if isinstance(status, LoopStatus):  # what the app holds
        status = status.raw
    keys = ("t_s", "seq", "state", "reason", "controller", "trajectory", "trajectory_running", "alarm")
    return str({k: status.get(k) for k in keys} | {"link": status.get("link"), "loop": status.get("loop")})


def start_loop(vehicle_id: str, sim_endpoint: str, run_dir: Path, controller: str = "pd") -> tuple[ChildProcess, str]:
    """``groundstation run`` against the simulator, listening on a free endpoint for the TUI.

    It starts on PD so that the first controller switch is the paper's PD -> RPD.
    """
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    argv = [
        sys.executable,
        "-m",
        "groundstation.cli",
        "run",
        "--vehicle",
        "leonard",
        "--id",
        vehicle_id,
        "--connect",
        sim_endpoint,
        "--listen",
        endpoint,
        "--controller",
        controller,
        "--log",
        str(run_dir / f"{vehicle_id}.csv"),
        # These tests are about the TUI, not the stale threshold: give a loaded machine margin.
        # (The simulator being killed is still seen at once, through its liveliness token.)
        "--stale-after",
        "1.0",
    ]
    return ChildProcess(argv, run_dir / f"{vehicle_id}-loop.txt").start(), endpoint


@pytest.fixture
def rig(tmp_path: Path) -> Iterator[Rig]:
    """A real simulator and control loop; the loop's status is up and telemetry flows."""
    vehicle_id = f"tui{uuid.uuid4().hex[:8]}"
    sim = SimProcess("leonard", "nominal", vehicle_id).start()
    loop: ChildProcess | None = None
    observer: LoopClient | None = None
    try:
        loop, endpoint = start_loop(vehicle_id, sim.endpoint, tmp_path)
        observer = LoopClient(vehicle_id, [endpoint]).open(wait_s=STATUS_TIMEOUT_S)
        rig = Rig(vehicle_id, sim, loop, endpoint, observer)
        rig.status(lambda s: bool((s.get("link") or {}).get("connected")), what="telemetry at the loop")
        yield rig
    finally:
        if observer is not None:
            observer.close()
        if loop is not None:
            loop.stop()
        sim.stop()


async def until(pilot: Any, predicate: Callable[[], Any], timeout_s: float = 15.0, what: str = "condition") -> Any:
    """Let the app run until ``predicate()`` is truthy (``tests.helpers.until``); fail the test on timeout.

    The failure message carries the app's command replies, to tell a refusal from a hang.
    """

    def detail() -> str:
        replies = [(r.cmd, r.ok, r.reason) for r in getattr(pilot.app, "results", [])]
        return f"replies {replies}; last status seen by the app: {_brief(getattr(pilot.app, 'status', None))}"

    return await helpers.until(predicate, pilot.pause, timeout_s, what, detail)


async def status_in_thread(
    rig: Rig, predicate: Callable[[dict[str, Any]], bool], what: str, timeout_s: float = STATUS_TIMEOUT_S
) -> dict[str, Any]:
    """``rig.status`` without blocking the app's event loop."""
    return await asyncio.to_thread(rig.status, predicate, timeout_s, what)
