"""Real-time scheduling for the processes that carry telemetry (Linux SCHED_FIFO, where permitted).

A telemetry sample crosses several threads before the control tick uses it: the
simulator's physics and publisher threads and its zenoh I/O threads, then zenoh's
I/O threads in the loop's process, which run the subscriber callback. Before,
``groundstation run --realtime`` gave SCHED_FIFO to the tick thread only, and
every other thread ran on the normal scheduler; on a busy machine (load 7-19 on
2 cores) that gave telemetry gaps past the staleness bound (FAILSAFE with nothing
wrong with the vehicle) and, through CPython's GIL, missed ticks: a normal thread
(the log writer, a zenoh callback) preempted by the machine's load *while it
holds the GIL* stops the real-time tick too (priority inversion). So every thread
of both processes gets a real-time priority, highest first:

=========================  ===========  ===========================================
thread                     SCHED_FIFO   set by
=========================  ===========  ===========================================
loop tick                  50           ``runtime.timing.tune_process``
the loop's other threads   45           ``inherited_fifo`` before the session opens
simulator (every thread)   40           ``sim-vehicle --realtime``
everything else            normal       (the TUI at nice +10, the machine's load)
=========================  ===========  ===========================================

``inherited_fifo`` gives the calling thread SCHED_FIFO *without*
``SCHED_RESET_ON_FORK``, so the threads it starts (and zenoh's runtimes, which
start their own workers later) inherit it; the tick's ``tune_process`` then sets
50 *with* it, so what the tick thread starts afterwards runs normal. None of them
spins: each blocks between its events. (Threads started at import, before, stay
normal: numpy's BLAS worker pool, which spins when woken and holds no GIL.) The kernel's real-time throttling
(``sched_rt_runtime_us``, 95 % by default) still bounds what they can take from
the rest of the machine. Refused (no privilege, not Linux): nothing changes and
the reason is returned. Measured: ``groundstation soak --priority embedded``
against ``--priority normal`` (README, Soak).
"""

from __future__ import annotations

import os

LOOP_THREADS_PRIORITY = 45
"""SCHED_FIFO priority of the loop process's threads besides the tick (below the tick's 50)."""
SIM_PRIORITY = 40
"""SCHED_FIFO priority of every thread of a ``sim-vehicle --realtime`` (the vehicle's stand-in)."""


def inherited_fifo(priority: int) -> str:
    """Put the calling thread on SCHED_FIFO ``priority``, inherited by the threads it starts from now on.

    Returns ``"SCHED_FIFO=N"`` or why it was refused (never raises).
    """
    if not hasattr(os, "sched_setscheduler"):
        return "SCHED_FIFO unavailable"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as err:
        return f"SCHED_FIFO refused: {err}"
    return f"SCHED_FIFO={priority}"


def thread_policies(pid: int | None = None) -> dict[str, tuple[int, int]]:
    """``{"tid name": (policy, priority)}`` of every thread of process ``pid`` (default this one), Linux."""
    pid = os.getpid() if pid is None else pid
    out: dict[str, tuple[int, int]] = {}
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return out
    for tid in tids:
        try:
            with open(f"/proc/{pid}/task/{tid}/comm", encoding="utf-8") as f:
                name = f.read().strip()
            out[f"{tid} {name}"] = (os.sched_getscheduler(int(tid)), os.sched_getparam(int(tid)).sched_priority)
        except OSError:
            continue
    return out


def thread_policy() -> tuple[int, int] | None:
    """The calling thread's scheduling policy and priority, or None where unavailable."""
    try:
        return os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    except (AttributeError, OSError):
        return None


def set_thread_policy(policy: tuple[int, int] | None) -> None:
    """Give the calling thread ``policy`` from :func:`thread_policy` (best effort: None, refused or
    unavailable leaves it as it is)."""
    if policy is None:
        return
    try:
        os.sched_setscheduler(0, policy[0], os.sched_param(policy[1]))
    except (AttributeError, OSError):
        pass
