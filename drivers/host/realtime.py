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
against ``--priority normal`` (docs/guides/soak.md).

``WakeupLatencyRequest`` is the other half of a real-time setup, the one
``cyclictest`` takes by default: a Linux PM QoS request on
``/dev/cpu_dma_latency`` that no CPU sleeps in an idle state slower to leave
than ``max_us`` (0: the idle loop polls). A loop that blocks between its
events otherwise pays the idle state's exit and the cold caches that follow at
every wake-up; on this 2-core VM (cpuidle driver ``haltpoll``, halt-polling
off) a 5 us decode took 47 us after a 1 ms sleep and 9 us with the request
held, and the zenoh sample -> command latency fell from 687 to 244 us p50 in
one bench run (docs/development/benchmarks.md). The request lasts while the file is open and the kernel
drops it when the process ends however it ends (SIGKILL too), so nothing is
left behind. The price: idle CPUs spin (power, heat; on a VM, host time).
``groundstation run --realtime`` holds it; the bench holds it for the whole run
so that anchors and figures are measured alike.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterator
from contextlib import contextmanager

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


CPU_DMA_LATENCY = "/dev/cpu_dma_latency"
"""Linux PM QoS device: write an int32 (us) and keep the file open to hold the request."""


class WakeupLatencyRequest:
    """Hold a Linux PM QoS wake-up latency request of ``max_us`` (0: idle CPUs poll) while open.

    ``status`` says what happened: ``"cpu_dma_latency=0us"`` when held, else why not (no such device,
    no permission); refusal never raises. Use as a context manager or call ``close``.
    """

    def __init__(self, max_us: int = 0, path: str = CPU_DMA_LATENCY) -> None:
        self.max_us, self.path = int(max_us), path
        self._fd: int | None = None
        self.status = "cpu_dma_latency not requested"

    @property
    def held(self) -> bool:
        """The request is in force."""
        return self._fd is not None

    def acquire(self) -> str:
        """Open the device and write the request; returns ``status``."""
        if self._fd is not None:
            return self.status
        try:
            fd = os.open(self.path, os.O_WRONLY | getattr(os, "O_CLOEXEC", 0))
        except OSError as err:
            self.status = f"cpu_dma_latency refused: {err.strerror or err}"
            return self.status
        try:
            os.write(fd, struct.pack("=i", self.max_us))
        except OSError as err:
            os.close(fd)
            self.status = f"cpu_dma_latency refused: {err.strerror or err}"
            return self.status
        self._fd = fd
        self.status = f"cpu_dma_latency={self.max_us}us"
        return self.status

    def close(self) -> None:
        """Release the request (the kernel restores the default)."""
        fd, self._fd = self._fd, None
        if fd is not None:
            os.close(fd)

    @contextmanager
    def released(self) -> Iterator[None]:
        """Release the request for the ``with`` block, then take it again (nothing when not held): a
        measurement without it inside a run that holds it."""
        if self._fd is None:
            yield
            return
        self.close()
        try:
            yield
        finally:
            self.acquire()

    def __enter__(self) -> WakeupLatencyRequest:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
