"""Process priorities of the embedded default: the loop above the TUI where the OS allows,
a clean fallback where it does not. Real processes; nothing timed."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from groundstation.launch.embedded import EmbeddedSession
from tests.helpers import wait_for


def test_the_tui_lowers_its_own_priority_and_its_threads_inherit_it() -> None:
    code = (
        "import os, threading; from groundstation.launch.priority import lower_priority, TUI_NICE; "
        "base = os.nice(0); applied = lower_priority(); seen = []; "
        "t = threading.Thread(target=lambda: seen.append(os.nice(0))); t.start(); t.join(); "
        "print(base, applied, os.nice(0), seen[0], TUI_NICE)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60).stdout.split()
    base, applied, now, thread, step = int(out[0]), out[1], int(out[2]), int(out[3]), int(out[4])
    assert applied == f"nice={min(19, base + step)}" and now == thread == min(19, base + step)


@pytest.mark.slow
def test_the_embedded_loop_asks_for_real_time_and_says_what_it_got(tmp_path: Path) -> None:
    with EmbeddedSession(vehicle_id="prio", run_dir=tmp_path) as session:
        assert session.loop is not None and "--realtime" in session.loop.argv
        line = wait_for(
            lambda: next((x for x in session.loop.tail(50).splitlines() if "tuning=" in x), None),
            timeout_s=60.0,
            what="the loop's start-up line",
        )
        pid = session.loop.pid
        assert pid is not None
        policy = os.sched_getscheduler(pid) & ~getattr(os, "SCHED_RESET_ON_FORK", 0)
        if "SCHED_FIFO=50" in line:  # granted (root, or CAP_SYS_NICE): the loop's thread runs above the TUI
            assert policy == os.SCHED_FIFO
        else:  # refused: the clean fallback, the normal scheduler, and the line says so
            assert policy == os.SCHED_OTHER
        from drivers.host.realtime import CPU_DMA_LATENCY

        if os.access(CPU_DMA_LATENCY, os.R_OK | os.W_OK):  # the loop holds idle CPUs to a 0 us wake-up
            assert "cpu_dma_latency=0us" in line
            with open(CPU_DMA_LATENCY, "rb") as f:
                assert int.from_bytes(f.read(4), sys.byteorder, signed=True) == 0
        else:
            assert "cpu_dma_latency" not in line


@pytest.mark.slow
def test_every_thread_on_the_telemetry_path_is_real_time_in_the_embedded_default(tmp_path: Path) -> None:
    """The simulator (every thread SCHED_FIFO 40) and the loop (tick 50, every other thread 45: zenoh's I/O,
    which runs the telemetry callback, and the log writer, so none holds the GIL while the load preempts it)."""
    from drivers.host.realtime import LOOP_THREADS_PRIORITY, SIM_PRIORITY, thread_policies

    with EmbeddedSession(vehicle_id="prio2", run_dir=tmp_path) as session:
        assert session.loop is not None and session.sim is not None and session.sim.proc is not None
        assert "--realtime" in session.sim.argv
        line = wait_for(
            lambda: next((x for x in session.loop.tail(50).splitlines() if "tuning=" in x), None),
            timeout_s=60.0,
            what="the loop's start-up line",
        )
        if "SCHED_FIFO=50" not in line:
            pytest.skip(f"SCHED_FIFO refused on this machine: {line}")
        assert f"threads_SCHED_FIFO={LOOP_THREADS_PRIORITY}" in line
        assert f"scheduling=SCHED_FIFO={SIM_PRIORITY}" in "\n".join(session.sim.output)
        fifo = os.SCHED_FIFO
        reset = getattr(os, "SCHED_RESET_ON_FORK", 0)
        sim = thread_policies(session.sim.proc.pid)
        normal = [n for n, v in sim.items() if v != (fifo, SIM_PRIORITY)]
        assert _main_thread(sim, session.sim.proc.pid) == (fifo, SIM_PRIORITY) and len(sim) >= 8, sim
        assert len(normal) <= 1, sim  # numpy's BLAS pool, started at import: it holds no GIL
        loop_pid = session.loop.pid
        assert loop_pid is not None
        loop = {name: (policy & ~reset, prio) for name, (policy, prio) in thread_policies(loop_pid).items()}
        assert _main_thread(loop, loop_pid) == (fifo, 50)  # the tick
        zenoh = {n: v for n, v in loop.items() if n.split()[1].startswith(("rx-", "tx-", "net-", "acc-", "app-"))}
        assert zenoh and all(v == (fifo, LOOP_THREADS_PRIORITY) for v in zenoh.values()), loop


def _main_thread(policies: dict[str, tuple[int, int]], pid: int) -> tuple[int, int] | None:
    """The policy of a process's main thread (its thread id is the pid; its name the executable's)."""
    return next((v for name, v in policies.items() if name.split()[0] == str(pid)), None)
