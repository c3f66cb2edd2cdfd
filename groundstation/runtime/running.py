"""Running the control loop: real time on absolute deadlines, or lockstep with a simulator.

``Running`` is the part of ``loop.ControlLoop`` that owns time (its ``tick`` is
the glue of one period): ``run`` in real time (``timing.Ticker``) or in
lockstep (each tick waits for the telemetry the previous command produced),
arming once telemetry is usable, and the run's summary.
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from drivers.host.realtime import set_thread_policy, thread_policy
from drivers.link import SampleHookLink
from groundstation.core.types import ThrusterCommand
from groundstation.runtime.timing import Ticker


@dataclass
class LoopSummary:
    """What a finished run reports."""

    ticks: int
    missed: int
    p50_late_us: float
    p99_late_us: float
    max_late_us: float
    final_state: str
    log_path: str | None


class Running:
    """The loop's running and arming (mixed into ``loop.ControlLoop``; uses its ``tick``, link and config)."""

    cfg: Any
    link: Any
    stats: Any
    safety: Any
    params: Any
    recorder: Any
    tick_count: int
    t_s: float
    period_s: float
    started_s: float
    _lockstep_seq: int
    loader: Any
    clock: Callable[[], float]
    sleep: Callable[[float], None]
    stop_requested: threading.Event
    tick: Callable[..., Any]
    handle: Callable[..., tuple[bool, str]]
    arm_wait_s: float = 0.0
    """Loop time ``arm_when_ready`` spent on a deferred arm request (what the vehicle was not ready with), s."""

    def run(self, duration_s: float | None = None) -> LoopSummary:
        """Run until ``duration_s`` of loop time, a shutdown request or ``stop_requested``.

        May be called again to continue (durations count from the first tick). Call
        ``finish()`` when done, to leave the vehicle with zero thrust.
        """
        n_ticks = math.inf if duration_s is None else round(duration_s * self.cfg.rate_hz)
        self.started_s = self.clock()
        if self.cfg.lockstep:
            self._run_lockstep(n_ticks)
        else:
            self._run_realtime(n_ticks)
        return self.summary()

    def _run_realtime(self, n_ticks: float) -> None:
        ticker = Ticker(self.period_s, self.clock, self.sleep, self.cfg.spin_us * 1e-6)
        while self.tick_count < n_ticks and not self.stop_requested.is_set():
            _, late_us, missed = ticker.wait()
            self.stats.add(late_us, missed)
            self.tick(self.link.latest(), self.clock(), late_us)

    def _run_lockstep(self, n_ticks: float) -> None:
        """Each tick uses the sample the previous command produced (run() may be called in chunks).

        On a link that offers a sample hook (``drivers.link.SampleHookLink``: zenoh, MAVLink) the
        tick runs on the link's receiving thread as the sample arrives (``OnSample``); otherwise
        this thread waits for each sample.
        Either way a tick with no sample (None: FAILSAFE) follows ``lockstep_timeout_s`` without one.
        """
        if isinstance(self.link, SampleHookLink):
            OnSample(self, n_ticks).run()
            return
        while self.tick_count < n_ticks and not self.stop_requested.is_set():
            telemetry = self.link.wait_newer(self._lockstep_seq, self.cfg.lockstep_timeout_s)
            self.lockstep_tick(telemetry)

    def lockstep_tick(self, telemetry: Any) -> None:
        """One lockstep tick on ``telemetry`` (None: none came in time)."""
        self.stats.add(0.0, 0)
        self.tick(telemetry, self.clock())
        if telemetry is not None:
            self._lockstep_seq = telemetry.seq

    def expect_lockstep_sample(self, seq: int, timeout_s: float = 5.0) -> bool:
        """Lockstep: make sample ``seq`` (announced by a simulator reset) the next one used.

        Older samples still in flight are skipped, so a run starts from exactly the
        same state every time (deterministic experiments). Returns False on timeout.
        """
        deadline = self.clock() + timeout_s
        latest = self.link.latest()
        while latest is None or latest.seq < seq:
            remaining = deadline - self.clock()
            if remaining <= 0:
                return False
            latest = self.link.wait_newer(latest.seq if latest is not None else -1, remaining)
        self._lockstep_seq = seq - 1
        return latest.seq == seq

    def arm_when_ready(self, timeout_s: float = 10.0) -> tuple[bool, str]:
        """Wait for usable telemetry, run one disarmed tick to prime the estimator, then arm.

        Used by ``--arm`` and the experiment. Returns the arm request's (accepted, reason); a
        request the loop defers (what a dive needs is not ready yet: ``loop.readiness``) is
        followed, ticking, until it is granted or given up (``SafetyConfig.arm_wait_s``).
        """
        deadline = self.clock() + timeout_s
        reason = "no telemetry"
        while self.clock() < deadline and not self.stop_requested.is_set():
            if self.safety.arming:  # deferred: tick until it is granted or given up
                self._tick_waiting()
                self.arm_wait_s += self.period_s
                if self.safety.state.value == "ARMED":
                    return True, "armed"
                if not self.safety.arming:
                    return False, self.safety.reason
                deadline = max(deadline, self.clock() + 1.0)  # the request's own wait bounds it
                continue
            if self.cfg.lockstep:
                t = self.link.wait_newer(self._lockstep_seq, min(0.5, self.cfg.lockstep_timeout_s))
                if t is None:
                    self._send_zero()  # a lockstep simulator publishes once per command it gets
                else:
                    self._lockstep_seq = t.seq
            else:
                t = self.link.latest()
            if t is not None:
                self.tick(t, self.clock())
                ok, reason = self.handle("arm", {}, self.clock())
                if ok and not self.safety.arming:
                    return ok, reason
            if not self.cfg.lockstep:
                self.sleep(self.period_s)
        return False, reason

    def _tick_waiting(self) -> None:
        """One tick while an arm request waits (on the next sample in lockstep, else on the clock)."""
        if self.cfg.lockstep:
            t = self.link.wait_newer(self._lockstep_seq, self.cfg.lockstep_timeout_s)
            if t is not None:
                self._lockstep_seq = t.seq
        else:
            self.sleep(self.period_s)
            t = self.link.latest()
        self.tick(t, self.clock())

    def finish(self) -> None:
        """Send zero thrust, disarmed (the last command of a session); stop the trajectory loader."""
        self._send_zero()
        self.loader.close()

    def _send_zero(self) -> None:
        try:
            self.link.send(ThrusterCommand(self.tick_count, (0.0,) * self.params.n_thrusters, -1, False))
        except Exception:  # the link may already be gone at shutdown
            pass

    def summary(self) -> LoopSummary:
        """Timing and outcome of the run so far."""
        s = self.stats
        return LoopSummary(
            s.ticks,
            s.missed,
            s.percentile(50),
            s.percentile(99),
            s.max_late_us,
            self.safety.state.value,
            log_path(self.recorder),
        )


class OnSample:
    """Lockstep ticks run on the link's receiving thread, each as its sample arrives.

    The hand-off of a sample from the receiving thread to the loop thread (a condition variable's
    wake-up, then the GIL) was measured by the bench at about a quarter of the sample-to-command
    latency over zenoh; ticking where the sample is decoded removes it. The loop thread only
    waits: it ticks a sample that was already there when the run started, a tick with no sample
    when none comes in ``lockstep_timeout_s``, and re-raises what a tick on the other thread raised.
    One lock keeps ticks one at a time; a sample whose seq was already used is not used again.
    The receiving thread gets the loop thread's scheduling policy (SCHED_FIFO where it was granted).
    """

    def __init__(self, loop: Any, n_ticks: float) -> None:
        self.loop, self.n_ticks = loop, n_ticks
        self.cond = threading.Condition()
        self.error: BaseException | None = None
        self.policy = thread_policy()
        self._tuned: set[int] = set()
        self.closed = False
        self.last_tick_s = 0.0

    def done(self) -> bool:
        return self.loop.tick_count >= self.n_ticks or self.loop.stop_requested.is_set() or self.error is not None

    def on_sample(self, telemetry: Any) -> None:
        """The link's hook (its receiving thread): tick on this sample unless it was used or the run is over."""
        ident = threading.get_ident()
        if ident not in self._tuned:
            self._tuned.add(ident)
            if self.policy is not None and self.policy[0] != getattr(os, "SCHED_OTHER", 0):
                set_thread_policy(self.policy)  # raise the receiving thread to the loop's; never lower it
        with self.cond:
            if self.closed or self.done() or telemetry.seq == self.loop._lockstep_seq:
                return
            try:
                self.loop.lockstep_tick(telemetry)
                self.last_tick_s = self.loop.clock()
            except BaseException as err:  # re-raised on the loop thread
                self.error = err
            if self.done():  # the loop thread is woken only at the end, not at every tick
                self.cond.notify_all()

    def run(self) -> None:
        loop, timeout_s = self.loop, self.loop.cfg.lockstep_timeout_s
        self.last_tick_s = loop.clock()
        loop.link.set_sample_hook(self.on_sample)
        try:
            with self.cond:
                while not self.done():
                    latest = loop.link.latest()
                    if latest is not None and latest.seq != loop._lockstep_seq:
                        loop.lockstep_tick(latest)  # there before the hook, or between two checks
                        self.last_tick_s = loop.clock()
                        continue
                    remaining = self.last_tick_s + timeout_s - loop.clock()
                    if remaining > 0:
                        self.cond.wait(remaining)
                    elif not self.done():
                        loop.lockstep_tick(None)  # nothing came in time
                        self.last_tick_s = loop.clock()
        finally:
            loop.link.set_sample_hook(None)
            with self.cond:  # waits for a tick in progress; a hook call still on its way ticks no more
                self.closed = True
        if self.error is not None:
            raise self.error


def log_path(sink: Any) -> str | None:
    """The path a tick sink writes to, if it has one."""
    path = getattr(sink, "path", None)
    return str(path) if path is not None else None
