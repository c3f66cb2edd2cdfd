"""Building a real control loop against a real simulator over zenoh, for the integration tests."""

from __future__ import annotations

import math
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from drivers.zenoh.link import ZenohLink
from drivers.zenoh.session import open_session
from groundstation.config.gains import controller_factory
from groundstation.config.load import load_vehicle
from groundstation.control.estimation.depth_fusion import FusionParams
from groundstation.logs.csv_recorder import Recorder
from groundstation.logs.tick_record import TickRecord
from groundstation.runtime.loop import ControlLoop, LoopConfig
from groundstation.runtime.safety import SafetyConfig
from sim_vehicle.inproc import InProcessLink
from sim_vehicle.scenario import load_scenario
from tests.helpers import wait_for


@contextmanager
def loop_against(
    endpoint: str,
    vehicle_id: str,
    log_path: Path | None = None,
    *,
    vehicle: str = "leonard",
    controller: str = "rpd",
    lockstep: bool = False,
    rate_hz: float = 100.0,
    trajectory: str = "paper",
    operator: Any = None,
    stale_after_s: float | None = None,
    grace_s: float = 0.5,
    session: Any = None,
    fusion: FusionParams | None = None,
) -> Iterator[ControlLoop]:
    """A ControlLoop on its own zenoh session connected to ``endpoint`` (everything closed after).

    ``stale_after_s`` defaults to the product's max(3 periods, 0.1 s). ``session``: an open
    session to use (the caller's to close) instead of one connected to ``endpoint``.
    """
    params = load_vehicle(vehicle)
    make, names = controller_factory(params, vehicle, None)
    own = session is None
    session = session if session is not None else open_session(connect=[endpoint])
    link = ZenohLink(vehicle_id, session=session, reliable=lockstep)
    rec = Recorder(log_path, params.n_thrusters) if log_path is not None else None
    cfg = LoopConfig(
        rate_hz=rate_hz,
        lockstep=lockstep,
        controller=controller,
        controllers=names,
        trajectory=trajectory,
        vehicle_id=vehicle_id,
        safety=SafetyConfig(stale_after_s=stale_after_s or max(3.0 / rate_hz, 0.1), grace_s=grace_s),
        fusion=fusion or FusionParams(),
    )
    try:
        yield ControlLoop(link, params, make, cfg, recorder=rec, operator=operator)
    finally:
        if rec is not None:
            rec.close()
        link.close()
        if own:
            session.close()


class LoopThread:
    """Runs ``loop.run(duration)`` in a thread; ``stop()`` asks it to end and joins."""

    def __init__(self, loop: ControlLoop, duration_s: float | None = None) -> None:
        self.loop = loop
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, args=(duration_s,), daemon=True)

    def _run(self, duration_s: float | None) -> None:
        try:
            self.loop.run(duration_s)
        except BaseException as err:  # surfaced by stop()
            self.error = err

    def start(self) -> LoopThread:
        self.thread.start()
        return self

    def stop(self, timeout_s: float = 10.0) -> None:
        self.loop.stop_requested.set()
        self.thread.join(timeout_s)
        assert not self.thread.is_alive(), "control loop thread did not stop"
        if self.error is not None:
            raise self.error


def operator_rearms(loop: ControlLoop, timeout_s: float = 10.0) -> None:
    """The operator's arm request, asked again until accepted (the loop running on another thread).
    On a loaded machine the newest sample may be past the staleness bound at the moment asked: the
    request is then refused, saying so, as the product should."""
    answers: list[tuple[bool, str]] = []

    def accepted() -> bool:
        answers.append(loop.handle("arm", {}, loop.clock()))
        return answers[-1][0]

    wait_for(
        accepted,
        timeout_s,
        interval_s=0.05,
        what="the operator's arm request accepted",
        detail=lambda: f"{len(answers)} asked, the last answer {answers[-1] if answers else None}",
    )


class Records:
    """Keeps every tick record of a loop in memory (a ``TickSink``)."""

    def __init__(self) -> None:
        self.rows: list[TickRecord] = []

    def write_tick(self, r: TickRecord) -> None:
        self.rows.append(r)

    def armed(self) -> list[TickRecord]:
        return [r for r in self.rows if r.state == "ARMED"]


def inproc_loop(
    vehicle: str = "leonard",
    scenario: str = "nominal",
    controller: str = "rpd",
    seed: int = 1,
    trajectory: str = "paper",
    rate_hz: float = 100.0,
    actuation_delay_s: float = 0.0,
) -> tuple[ControlLoop, InProcessLink, Records]:
    """A ControlLoop on the shipped simulator in this process (lockstep, simulated time), armed."""
    params = load_vehicle(vehicle)
    make, names = controller_factory(params, vehicle, None)
    link = InProcessLink(params, load_scenario(scenario), seed=seed, control_period_s=1.0 / rate_hz)
    records = Records()
    cfg = LoopConfig(
        rate_hz=rate_hz,
        lockstep=True,
        controller=controller,
        controllers=names,
        trajectory=trajectory,
        vehicle_id="inproc",
        actuation_delay_s=actuation_delay_s,
    )
    loop = ControlLoop(link, params, make, cfg, recorder=records, truth_depth=link.truth_depth, clock=link.clock)
    ok, reason = loop.arm_when_ready(10.0)
    assert ok, reason
    return loop, link, records


def truth_rmse_m(rows: list[TickRecord]) -> float:
    """RMSE of the simulator's true depth against the reference over ``rows``, m."""
    return math.sqrt(sum((r.truth_depth_m - r.reference.depth_m) ** 2 for r in rows) / len(rows))


def sigkill_run_when(
    vehicle_id: str, seed: int, extra_args: list[str], ready: Any, what: str, interval_s: float = 0.2
) -> Any:
    """A ``groundstation run --arm`` process against a real simulator, SIGKILLed once ``ready()`` returns a
    true value (polled every ``interval_s``, up to 180 s); returns that value. Asserts the kill ended it."""
    import signal
    import subprocess
    import sys

    from drivers.host.ports import free_endpoint
    from groundstation.launch.sim_process import SimProcess
    from tests.helpers import wait_for

    with SimProcess(vehicle_id=vehicle_id, seed=seed) as sim:
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "groundstation.cli",
                "run",
                "--id",
                vehicle_id,
                "--connect",
                sim.endpoint,
                "--listen",
                free_endpoint(),
                "--arm",
                *extra_args,
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        try:
            seen = wait_for(ready, 180.0, interval_s=interval_s, what=what)
            proc.send_signal(signal.SIGKILL)
            proc.communicate(timeout=15)
        finally:
            if proc.poll() is None:
                proc.kill()
    assert proc.returncode == -signal.SIGKILL
    return seen
