"""Fixed-rate scheduling: absolute deadlines, lateness statistics, OS tuning.

The only module besides ``loop`` that reads a clock. Measured on this kind of
machine (ecosystem notes §6): absolute deadlines remove drift, a 1 ns timer
slack cuts median lateness from ~60 us to ~10 us, SCHED_FIFO helps under load,
and ``gc.freeze()`` after start-up removes the 60 ms gen-2 pauses.
"""

from __future__ import annotations

import ctypes
import gc
import os
import time
from collections.abc import Callable
from dataclasses import dataclass

from groundstation.core.percentiles import percentile, percentiles

__all__ = ["LatenessStats", "Ticker", "freeze_gc", "percentile", "percentiles", "tune_process"]

PR_SET_TIMERSLACK = 29


def tune_process(realtime: bool = False) -> list[str]:
    """Best-effort OS tuning for a control process; returns what was applied.

    Sets the timer slack to 1 ns (Linux prctl) and, if ``realtime``, SCHED_FIFO
    priority 50 for the calling thread, with ``SCHED_RESET_ON_FORK``: the
    processes it starts (a simulator, an echo, the TUI) and the threads it
    creates later run on the normal scheduler rather than inherit the real-time
    priority and compete with the loop at its own level. Anything the OS
    refuses is skipped (clean fallback).
    """
    applied: list[str] = []
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_TIMERSLACK, 1, 0, 0, 0) == 0:
            applied.append("timerslack=1ns")
    except (OSError, AttributeError):
        pass
    if realtime and hasattr(os, "sched_setscheduler"):
        try:
            policy = os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0)
            os.sched_setscheduler(0, policy, os.sched_param(50))
            applied.append("SCHED_FIFO=50")
        except (PermissionError, OSError):
            pass
    return applied


def freeze_gc() -> None:
    """Collect once and move every live object to the permanent generation."""
    gc.collect()
    gc.freeze()


class LatenessStats:
    """Running lateness statistics over a bounded window (microseconds)."""

    def __init__(self, window: int = 4096) -> None:
        self._window = window
        self._samples: list[float] = []
        self._next = 0
        self.ticks = 0
        self.missed = 0
        self.max_late_us = 0.0

    def add(self, late_us: float, missed: int) -> None:
        """Record one tick's lateness and the whole periods it skipped."""
        self.ticks += 1
        self.missed += missed
        self.max_late_us = max(self.max_late_us, late_us)
        if len(self._samples) < self._window:
            self._samples.append(late_us)
        else:
            self._samples[self._next] = late_us
            self._next = (self._next + 1) % self._window

    def samples(self) -> list[float]:
        """The recent lateness samples (the window), us, in no particular order."""
        return list(self._samples)

    def percentile(self, q: float) -> float:
        """The q-th percentile (0-100) of recent lateness, us, nearest rank (0 with no samples)."""
        return percentile(self._samples, q)

    def percentiles(self, *qs: float) -> tuple[float, ...]:
        """Several percentiles of recent lateness from one sort (the status asks for p50 and p99)."""
        return percentiles(self._samples, *qs)


@dataclass
class Ticker:
    """Absolute-deadline ticker: ``wait()`` sleeps to the next deadline.

    Deadlines are ``start + k * period``; when a tick runs so late that whole
    periods passed, those are counted as missed and skipped (no burst catch-up).
    """

    period_s: float
    clock: Callable[[], float] = time.monotonic
    sleep: Callable[[float], None] = time.sleep
    spin_s: float = 0.0
    """Sleep only to ``deadline - spin_s``, then busy-wait: sub-10 us lateness for CPU
    (ecosystem notes §6: 200 us of spin costs ~15 % of a core at 1 kHz). 0 = pure sleep."""

    def __post_init__(self) -> None:
        self.start_s = self.clock()
        self.next_s = self.start_s

    def wait(self) -> tuple[float, float, int]:
        """Sleep to the next deadline; returns (deadline_s, late_us, missed_periods)."""
        remaining = self.next_s - self.clock() - self.spin_s
        if remaining > 0:
            self.sleep(remaining)
        while self.spin_s > 0 and self.clock() < self.next_s:
            pass
        now = self.clock()
        late = now - self.next_s
        missed = int(late // self.period_s) if late >= self.period_s else 0
        deadline = self.next_s + missed * self.period_s
        self.next_s = deadline + self.period_s
        return deadline, (now - deadline) * 1e6, missed
