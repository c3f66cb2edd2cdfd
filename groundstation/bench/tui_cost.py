"""The TUI beside the control loop (``bench.json`` ``tui`` and ``memory``).

The control loop runs in this process at 100 Hz against a real-time simulator
process over zenoh, publishing its status to the operator port (and recording
its CSV log) as ``groundstation run`` does; the real TUI (``groundstation tui``)
runs in its own process on a pseudo-terminal of 120 x 40 whose output is read
and dropped, attached to the loop over zenoh like the embedded default's.

Cells, interleaved, ``rounds`` times: ``none_plain`` (no TUI, the loop on the
normal scheduler), ``tui_plain`` (the TUI at nice 0: the embedded default's
earlier setting), ``none_prio`` and ``tui_prio`` (the loop and the TUI at the embedded
default's priorities, ``launch.priority``: loop SCHED_FIFO where permitted, TUI
nice +10). Each ``tui_*`` cell starts a fresh TUI and measures once it has drawn
and settled. The loop keeps ticking through the transitions (their ticks are not
counted). Figures per configuration: the loop's lateness pooled over its cells,
the TUI's CPU share (user + system time over wall time, of one core) and
``ratio`` (loop p99 with the TUI over without, per priority setting).

``memory``: resident set of the loop (this process: it also holds the bench),
the simulator and the TUI, at the start and end of a final ``memory_s`` run with
the TUI attached, and the growth.
"""

from __future__ import annotations

import fcntl
import os
import pty
import struct
import subprocess
import sys
import tempfile
import termios
import threading
import time
from pathlib import Path
from typing import Any

from drivers.host.ports import free_endpoint
from drivers.host.realtime import set_thread_policy, thread_policy
from drivers.zenoh.link import ZenohLink
from drivers.zenoh.session import open_session
from groundstation.bench.anchors import process_sample
from groundstation.bench.loop_lateness import pool, strip_samples
from groundstation.config.gains import controller_factory
from groundstation.config.load import load_vehicle
from groundstation.launch.priority import TUI_NICE
from groundstation.launch.sim_process import SimProcess, stop_process
from groundstation.logs.csv_recorder import Recorder
from groundstation.runtime.loop import ControlLoop, LoopConfig
from groundstation.runtime.operator import ZenohOperatorPort
from groundstation.runtime.timing import LatenessStats, freeze_gc

VEHICLE_ID = "tuibench"
TERMINAL = (40, 120)
"""Rows, columns of the TUI's pseudo-terminal."""
SETTLE_S = 2.0
"""A fresh TUI's start-up (imports, first layout) is not measured: this long after its first bytes."""
START_TIMEOUT_S = 60.0
CONFIGS = ("none_plain", "tui_plain", "none_prio", "tui_prio")


class TuiProcess:
    """``groundstation tui`` on a pseudo-terminal, its output drained (counted) by a thread."""

    def __init__(self, connect: str, nice: int = 0) -> None:
        self.master, slave = pty.openpty()
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", TERMINAL[0], TERMINAL[1], 0, 0))
        env = {**os.environ, "TERM": "xterm-256color", "COLUMNS": str(TERMINAL[1]), "LINES": str(TERMINAL[0])}
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "groundstation.cli", "tui", "--id", VEHICLE_ID, "--connect", connect],
            stdin=slave,
            stdout=slave,
            stderr=slave,
            env=env,
            start_new_session=True,
            preexec_fn=lambda: _child_priority(nice),
        )
        os.close(slave)
        self.bytes = 0
        self.first_output_s: float | None = None
        threading.Thread(target=self._drain, daemon=True).start()

    def _drain(self) -> None:
        while True:
            try:
                chunk = os.read(self.master, 65536)
            except OSError:
                return
            if not chunk:
                return
            if self.first_output_s is None:
                self.first_output_s = time.monotonic()
            self.bytes += len(chunk)

    def settled(self) -> bool:
        """It has drawn and ``SETTLE_S`` has passed since."""
        return self.first_output_s is not None and time.monotonic() - self.first_output_s > SETTLE_S

    def stop(self) -> None:
        stop_process(self.proc, 5.0)
        try:
            os.close(self.master)
        except OSError:
            pass


def _child_priority(nice: int) -> None:
    """In the TUI child before exec: the normal scheduler (not the bench thread's), then ``nice``."""
    if hasattr(os, "sched_setscheduler"):
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass
    if nice:
        os.nice(nice)


def _set_loop_priority(prio: bool) -> None:
    """This thread (the loop's) on SCHED_FIFO 50 (``prio``, where permitted) or the normal scheduler."""
    if not hasattr(os, "sched_setscheduler"):
        return
    try:
        if prio:
            os.sched_setscheduler(0, os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0), os.sched_param(50))
        else:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (PermissionError, OSError):
        pass


class _Bench:
    def __init__(self, loop: ControlLoop, endpoint: str, rate_hz: float) -> None:
        self.loop, self.endpoint, self.rate_hz = loop, endpoint, rate_hz

    def run_until(self, done: Any, timeout_s: float) -> None:
        """Keep the loop ticking (uncounted) until ``done()`` or ``timeout_s``."""
        end = time.monotonic() + timeout_s
        while not done():
            if time.monotonic() > end:
                raise RuntimeError("bench tui: the TUI did not draw on its terminal")
            self.loop.run(self.loop.t_s + 0.25)

    def cell(self, seconds: float, tui: TuiProcess | None) -> dict[str, Any]:
        """The loop for ``seconds`` (counted), with the TUI's CPU share over the same wall time."""
        self.loop.stats = LatenessStats(window=int(self.rate_hz * seconds) + 16)
        before = process_sample(tui.proc.pid) if tui is not None else None
        wall0 = time.monotonic()
        s = self.loop.run(self.loop.t_s + seconds)
        wall = time.monotonic() - wall0
        out: dict[str, Any] = {
            "p50_late_us": s.p50_late_us,
            "p99_late_us": s.p99_late_us,
            "max_late_us": s.max_late_us,
            "missed": s.missed,
            "ticks": s.ticks,
            "samples": self.loop.stats.samples(),
        }
        if tui is not None and before is not None:
            after = process_sample(tui.proc.pid)
            out["tui_cpu_share"] = (after["cpu_s"] - before["cpu_s"]) / wall
            out["tui_rss_mb"] = after["rss_mb"]
            out["tui_bytes"] = tui.bytes
        return out

    def config_cell(self, config: str, seconds: float) -> dict[str, Any]:
        prio = config.endswith("prio")
        _set_loop_priority(prio)
        if config.startswith("none"):
            return self.cell(seconds, None)
        tui = TuiProcess(self.endpoint, TUI_NICE if prio else 0)
        try:
            self.run_until(tui.settled, START_TIMEOUT_S)
            return self.cell(seconds, tui)
        finally:
            tui.stop()


def _summary(cells: list[dict[str, Any]]) -> dict[str, Any]:
    out = pool(cells)
    shares = [c["tui_cpu_share"] for c in cells if "tui_cpu_share" in c]
    if shares:
        out["tui_cpu_share"] = sum(shares) / len(shares)
    return out


def _memory(bench: _Bench, sim_pid: int, seconds: float) -> dict[str, Any]:
    tui = TuiProcess(bench.endpoint, TUI_NICE)
    try:
        bench.run_until(tui.settled, START_TIMEOUT_S)
        pids = {"loop": os.getpid(), "sim": sim_pid, "tui": tui.proc.pid}
        start = {k: process_sample(p)["rss_mb"] for k, p in pids.items()}
        bench.loop.run(bench.loop.t_s + seconds)
        end = {k: process_sample(p)["rss_mb"] for k, p in pids.items()}
    finally:
        tui.stop()
    return {
        "seconds": seconds,
        **{k: {"start_mb": start[k], "end_mb": end[k], "growth_mb": end[k] - start[k]} for k in pids},
    }


def bench_tui(
    cell_s: float = 10.0, rounds: int = 2, rate_hz: float = 100.0, memory_s: float | None = None
) -> dict[str, Any]:
    """``{"none_plain"|"tui_plain"|"none_prio"|"tui_prio": figure, "ratio": {...}, "rounds": [...],
    "memory": {...}}`` (see the module docstring). ``memory_s`` defaults to 60 s (6 × ``cell_s``
    when shorter cells are asked for)."""
    memory_s = memory_s if memory_s is not None else min(60.0, 6.0 * cell_s)
    params = load_vehicle("leonard")
    make, names = controller_factory(params, "leonard", None)
    endpoint = free_endpoint()
    cells: dict[str, list[dict[str, Any]]] = {c: [] for c in CONFIGS}
    policy = thread_policy()
    _set_loop_priority(False)  # the simulator and zenoh's threads start on the normal scheduler, as embedded
    with (
        tempfile.TemporaryDirectory(prefix="bench-tui-") as tmp,
        SimProcess(vehicle_id=VEHICLE_ID, seed=1) as sim,
        open_session(listen=[endpoint], connect=[sim.endpoint], lease_ms=1000) as session,
    ):
        link = ZenohLink(VEHICLE_ID, session=session)
        operator = ZenohOperatorPort(session, VEHICLE_ID)
        recorder = Recorder(Path(tmp) / "tui-bench.csv", params.n_thrusters)
        try:
            cfg = LoopConfig(
                rate_hz=rate_hz, controller="rpd", controllers=names, trajectory="paper", vehicle_id=VEHICLE_ID
            )
            loop = ControlLoop(link, params, make, cfg, recorder=recorder, operator=operator)
            ok, reason = loop.arm_when_ready(10.0)
            if not ok:
                raise RuntimeError(f"bench tui: could not arm: {reason}")
            freeze_gc()
            bench = _Bench(loop, endpoint, rate_hz)
            for _ in range(max(1, rounds)):
                for config in CONFIGS:
                    cells[config].append(bench.config_cell(config, cell_s))
            assert sim.proc is not None
            memory = _memory(bench, sim.proc.pid, memory_s)
            loop.finish()
        finally:
            set_thread_policy(policy)
            recorder.close()
            operator.close()
            link.close()
    out: dict[str, Any] = {c: _summary(v) for c, v in cells.items()}
    out["ratio"] = {
        "loop_p99_with_vs_without_tui_plain": _div(out["tui_plain"]["p99_late_us"], out["none_plain"]["p99_late_us"]),
        "loop_p99_with_vs_without_tui_prio": _div(out["tui_prio"]["p99_late_us"], out["none_prio"]["p99_late_us"]),
        "loop_p99_with_tui_prio_vs_plain": _div(out["tui_prio"]["p99_late_us"], out["tui_plain"]["p99_late_us"]),
    }
    out["rounds"] = [{c: strip_samples(cells[c][i]) for c in CONFIGS} for i in range(max(1, rounds))]
    out["memory"] = memory
    return out


def _div(a: float, b: float) -> float | None:
    return a / b if b > 0 else None
