"""The fixed-rate control loop, the glue of the data's way:

    link -> safety -> estimate -> reference -> control law -> allocation -> link

``tick`` takes the newest telemetry, passes each stage's result to the next
(the stages are the pure parts in ``groundstation.control`` and
``runtime.safety``) and returns an immutable ``TickRecord`` of all of it, which
the recorder and the status consume. The loop owns time: real time on absolute
deadlines (``timing.Ticker``), or lockstep with a simulator (each tick waits
for the telemetry the previous command produced, so a run goes as fast as the
simulator answers). It never waits on the operator: requests are drained once
per tick from the operator port (their handlers are ``runtime.commands``) and
status is handed to it without blocking.
"""

from __future__ import annotations

import copy
import math
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

from drivers.link import VehicleLink
from groundstation.control import allocation
from groundstation.control.allocation import AllocationResult
from groundstation.control.depth_fusion import FusionParams, PoseEstimator
from groundstation.control.estimator import DifferentiatorParams
from groundstation.control.interface import ControlOutput, Controller, PoseMeasurement, delivered_heave_n, heave_wrench
from groundstation.control.reference import ReferencePlayer, parse_trajectory
from groundstation.core.model import heave_params
from groundstation.core.params import VehicleParams
from groundstation.core.types import PoseReference, Telemetry, ThrusterCommand
from groundstation.runtime import commands
from groundstation.runtime.safety import SafetyConfig, SafetyMonitor, SafetyState, Transition, telemetry_problem
from groundstation.runtime.status import LoopView, build_status
from groundstation.runtime.tick import TickRecord, TickSink, before_first_tick
from groundstation.runtime.timing import LatenessStats, Ticker

BUMPLESS_TAU_S = 1.0
"""Time constant of the decaying offset that hides a controller switch, s."""


class PendingRequest(Protocol):
    """An operator request waiting for the loop's answer."""

    cmd: str
    args: dict[str, Any]

    def respond(self, ok: bool, reason: str) -> None: ...


class OperatorPort(Protocol):
    """Where operator requests come from and status goes to (zenoh in production)."""

    def poll(self) -> list[PendingRequest]: ...

    def publish_status(self, status: dict[str, Any]) -> None: ...


ControllerFactory = Callable[[str, Mapping[str, Any] | None], Controller]
"""Builds a controller by name, with optional gain overrides."""


@dataclass
class LoopConfig:
    """Loop settings.

    Attributes:
        rate_hz: control rate, Hz.
        lockstep: wait for the simulator's telemetry each tick instead of the clock.
        lockstep_timeout_s: how long a lockstep tick waits before FAILSAFE.
        spin_us: busy-wait this long before each deadline (0 = sleep only), us.
        status_rate_hz: operator status publication rate, Hz.
        controller: initial controller name.
        controllers: names the operator may select.
        trajectory: trajectory spec ("paper", "hold:DEPTH", CSV path).
        start_trajectory: start the trajectory when armed (else hold).
        safety: limits and failsafe policy.
        estimator: depth-rate estimator parameters.
        fusion: fusing the vehicle's own depth rate when it reports one (``control.depth_fusion``).
        vehicle_id, vehicle_name: shown in the status.
    """

    rate_hz: float = 100.0
    lockstep: bool = False
    lockstep_timeout_s: float = 1.0
    spin_us: float = 0.0
    status_rate_hz: float = 20.0
    controller: str = "rpd"
    controllers: tuple[str, ...] = ("pd", "rpd")
    trajectory: str = "paper"
    start_trajectory: bool = True
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    estimator: DifferentiatorParams = field(default_factory=DifferentiatorParams)
    fusion: FusionParams = field(default_factory=FusionParams)
    vehicle_id: str = "rov1"
    vehicle_name: str = ""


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


class ControlLoop:
    """The control loop process's core (no sockets of its own; see ``groundstation.runtime.run``).

    Args:
        link: the vehicle link.
        params: nominal vehicle parameters (used by the controller and allocation).
        make_controller: controller factory by name.
        cfg: loop configuration.
        recorder: where each tick's record goes (the run log, ``recorder.Recorder``), or None.
        operator: operator port, or None.
        truth_depth: the simulator's true depth at a telemetry seq (scoring only), or None.
        clock / sleep: injected time sources.
    """

    def __init__(self, link: VehicleLink, params: VehicleParams, make_controller: ControllerFactory,
                 cfg: LoopConfig, recorder: TickSink | None = None, operator: OperatorPort | None = None,
                 truth_depth: Callable[[int], float] | None = None,
                 clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep) -> None:
        self.link, self.params, self.cfg = link, params, cfg
        self.recorder, self.operator, self.truth_depth = recorder, operator, truth_depth
        self.clock, self.sleep = clock, sleep
        self.period_s = 1.0 / cfg.rate_hz
        self._make_controller = make_controller
        self.controller_name = cfg.controller
        self.controller = make_controller(cfg.controller, None)
        self.safety = SafetyMonitor(cfg.safety)
        self.allocator = allocation.make_allocator(params)
        self.heave_mass_kg = heave_params(params).mass_kg
        self.estimator = PoseEstimator(cfg.estimator, cfg.fusion)
        self.reference = ReferencePlayer(cfg.trajectory, parse_trajectory(cfg.trajectory))
        self.stats = LatenessStats()
        self.tick_count = 0
        self.t_s = 0.0
        self.bumpless_offset_n = 0.0
        self.alarm: dict[str, Any] | None = None
        self.failsafe_count = 0
        self.last = before_first_tick(cfg.controller, params.n_thrusters, self.safety.reason)
        self._events: list[str] = []
        self._next_status_s = 0.0
        self.stop_requested = threading.Event()
        self.started_s = clock()
        self._engaged_s = -math.inf
        self._lockstep_seq = -1

    @property
    def controllers(self) -> tuple[str, ...]:
        """The controllers the operator may select."""
        return self.cfg.controllers

    def latest_telemetry(self) -> Telemetry | None:
        """The link's newest sample (an arm request checks it)."""
        return self.link.latest()

    def active_gains(self) -> dict[str, Any]:
        """The active controller's gains (its registry schema's keys)."""
        return self.controller.gains()

    @property
    def last_force_n(self) -> float:
        """Earth heave force the allocation delivered at the last tick, N."""
        return self.last.heave_force_alloc_n

    # ---- the tick -----------------------------------------------------------------
    def tick(self, telemetry: Telemetry | None, now_s: float, late_us: float = 0.0) -> TickRecord:
        """One control period with the given newest telemetry (None = nothing usable); returns its record."""
        self._drain_operator(now_s)
        problem = self.problem(telemetry, now_s)
        self.note(self.safety.update(problem))
        if problem is None and telemetry is not None:
            self.estimator.update(telemetry)
        estimate = self.estimator.measurement()
        out, force_n, wrench = self._control(estimate)
        alloc, delivered_n = self._allocate(force_n, wrench, estimate)
        command = ThrusterCommand(self.tick_count, alloc.commands if alloc is not None else
                                  (0.0,) * self.params.n_thrusters, telemetry.seq if telemetry is not None else -1,
                                  alloc is not None)
        self.link.send(command)
        self.last = record = TickRecord(
            self.tick_count, self.t_s, round(late_us, 1), telemetry,
            (now_s - telemetry.received_s) if telemetry is not None else math.nan,
            self.truth_depth(telemetry.seq) if self.truth_depth is not None and telemetry is not None else math.nan,
            self.safety.state.value, self.safety.reason, self.controller_name, estimate, self.reference.last, out,
            force_n, alloc, delivered_n, command, tuple(self._events))
        self._events.clear()
        if self.recorder is not None:
            self.recorder.write_tick(record)
        self._publish_status()
        self.tick_count += 1
        self.t_s += self.period_s
        return record

    def problem(self, telemetry: Telemetry | None, now_s: float) -> str | None:
        """Why ``telemetry`` must not be used for control now, or None (``safety.telemetry_problem``)."""
        if telemetry is not None and not self.link.connected:
            return "vehicle link lost"
        if (telemetry is not None and self.safety.state == SafetyState.ARMED and telemetry.thrust_timeout
                and not telemetry.vehicle_armed and telemetry.received_s > self._engaged_s + 0.2):
            return "the vehicle disarmed itself (its own failsafe)"  # e.g. ArduSub's GCS / pilot-input failsafe
        if self.cfg.lockstep and telemetry is not None:
            # Lockstep time is the simulator's: each tick waits for the sample its previous
            # command produced (lockstep_timeout_s is the staleness bound), so the wall-clock
            # age of a sample says nothing and must not make a run non-deterministic.
            now_s = telemetry.received_s
        return telemetry_problem(telemetry, now_s, self.cfg.safety)

    def _control(self, estimate: PoseMeasurement) -> tuple[ControlOutput | None, float, tuple[float, ...]]:
        """The controller's step when ARMED (else the failsafe action or nothing): (its output,
        the earth heave force commanded with the bumpless offset, N; the body wrench to allocate)."""
        roll, pitch = self.estimator.attitude
        if self.safety.state == SafetyState.ARMED:
            ref = PoseReference.heave(self.reference.sample(self.period_s))
            out = self.controller.step(estimate, ref, self.period_s)
            self.bumpless_offset_n *= math.exp(-self.period_s / BUMPLESS_TAU_S)
            offset = heave_wrench(self.bumpless_offset_n, roll, pitch)
            wrench = tuple(a + b for a, b in zip(out.wrench_body, offset))
            return out, out.heave.command + self.bumpless_offset_n, wrench
        force = 0.0
        if self.safety.state == SafetyState.FAILSAFE and self.cfg.safety.failsafe_action == "surface":
            force = -self.cfg.safety.surface_force_n
        return None, force, heave_wrench(force, roll, pitch)

    def _allocate(self, force_n: float, wrench: tuple[float, ...],
                  estimate: PoseMeasurement) -> tuple[AllocationResult | None, float]:
        """Thruster forces for the wrench (None: thrust off), and the earth heave force they deliver."""
        if self.safety.state == SafetyState.DISARMED or force_n == 0.0:
            if self.safety.state == SafetyState.ARMED:
                self.controller.notify_applied((0.0,) * 6, False)
            return None, 0.0
        result = allocation.allocate(self.allocator, wrench)
        applied = tuple(result.achieved_wrench.tolist())
        if self.safety.state == SafetyState.ARMED:
            self.controller.notify_applied(applied, result.saturated)
        return result, delivered_heave_n(applied, estimate.eta[3], estimate.eta[4])

    # ---- modes the operator commands change (handlers: runtime.commands) -----------
    def note(self, tr: Transition | None) -> None:
        """Record a safety transition; entering FAILSAFE stops the trajectory and raises the alarm."""
        if tr is None:
            return
        self._events.append(f"{tr.old.value}->{tr.new.value}: {tr.reason}")
        if tr.new == SafetyState.FAILSAFE:
            self.failsafe_count += 1
            if self.reference.running:  # the reference freezes: say so, and hold where it stopped
                self.reference.stop()
            self.raise_alarm(f"FAILSAFE: {tr.reason}")

    def raise_alarm(self, text: str) -> None:
        """Show ``text`` in the operator's alarm banner until acknowledged."""
        self.alarm = {"text": text, "since_s": self.t_s, "acked": False}

    def engage(self, bumpless: bool) -> None:
        """(Re)engage the active controller.

        A fresh engagement (arm) restarts it, holds the depth it finds and, on the first
        arm only, starts the trajectory. A bumpless one (a switch or new gains while
        ARMED) starts it at the wrench being applied.
        """
        meas = self.estimator.measurement()
        if not bumpless:
            self._engaged_s = self.clock()
            self.controller.reset(meas, None)
            self.bumpless_offset_n = 0.0
            self.reference.set_hold(meas.depth_m)
            if self.cfg.start_trajectory and not self.reference.started:
                self.reference.start()  # first arm only: a re-arm holds the depth it finds
            return
        previous = self.last.heave_force_alloc_n
        applied = tuple(self.last.allocation.achieved_wrench.tolist()) if self.last.allocation else (0.0,) * 6
        self.controller.reset(meas, applied)
        # Controllers with state (RPD, PID) start at ``previous`` by themselves; a stateless
        # one (PD) cannot, so whatever step remains is hidden by a decaying offset. The probe
        # steps a copy, so the controller's own state is not advanced twice.
        probe = copy.deepcopy(self.controller).step(meas, PoseReference.heave(self.reference.last), self.period_s)
        self.bumpless_offset_n = previous - probe.heave.command

    def use_controller(self, name: str, gains: Mapping[str, Any] | None) -> None:
        """Make controller ``name`` (with ``gains`` over its configured ones) the active one,
        bumpless when ARMED.

        Raises:
            ValueError: the factory refused the name or the gains (ConfigError says which).
        """
        self.controller = self._make_controller(name, gains)
        self.controller_name = name
        if self.safety.state == SafetyState.ARMED:
            self.engage(bumpless=True)

    def _drain_operator(self, now_s: float) -> None:
        if self.operator is None:
            return
        for req in self.operator.poll():
            ok, reason = self.handle(req.cmd, req.args, now_s)
            self._events.append(f"operator {req.cmd}: {'ok' if ok else 'refused'} {reason}")
            req.respond(ok, reason)

    def handle(self, cmd: str, args: dict[str, Any], now_s: float) -> tuple[bool, str]:
        """Apply one operator request (``runtime.commands``); returns (accepted, reason)."""
        return commands.handle(self, cmd, args, now_s)

    # ---- status -------------------------------------------------------------------
    def _publish_status(self) -> None:
        if self.operator is None or self.t_s < self._next_status_s:
            return
        self._next_status_s = self.t_s + 1.0 / self.cfg.status_rate_hz
        self.operator.publish_status(self.status())

    def status(self) -> dict[str, Any]:
        """The status record the TUI shows (fields in ``groundstation.runtime.status``)."""
        return build_status(self.last, self.view())

    def view(self) -> LoopView:
        """What the status shows besides the last tick: settings, modes, counters."""
        s, elapsed, ref = self.stats, self.clock() - self.started_s, self.reference
        return LoopView(
            vehicle_id=self.cfg.vehicle_id, vehicle_name=self.cfg.vehicle_name or self.params.name,
            rate_hz=self.cfg.rate_hz, controllers=self.cfg.controllers, trajectory=ref.spec,
            trajectory_running=ref.running, trajectory_time_s=ref.time_s, gains=self.controller.gains(),
            link=self.link.stats(), ticks=s.ticks, missed=s.missed,
            achieved_hz=s.ticks / elapsed if elapsed > 0 else 0.0, p50_late_us=s.percentile(50),
            p99_late_us=s.percentile(99), max_late_us=s.max_late_us, alarm=self.alarm,
            log_path=_log_path(self.recorder),
            heave_mass_kg=self.heave_mass_kg)

    # ---- running ------------------------------------------------------------------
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
        """Each tick uses the sample the previous command produced (run() may be called in chunks)."""
        while self.tick_count < n_ticks and not self.stop_requested.is_set():
            telemetry = self.link.wait_newer(self._lockstep_seq, self.cfg.lockstep_timeout_s)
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

        Used by ``--arm`` and the experiment. Returns the arm request's (accepted, reason).
        """
        deadline = self.clock() + timeout_s
        reason = "no telemetry"
        while self.clock() < deadline and not self.stop_requested.is_set():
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
                if ok:
                    return ok, reason
            if not self.cfg.lockstep:
                self.sleep(self.period_s)
        return False, reason

    def finish(self) -> None:
        """Send zero thrust, disarmed (the last command of a session)."""
        self._send_zero()

    def _send_zero(self) -> None:
        try:
            self.link.send(ThrusterCommand(self.tick_count, (0.0,) * self.params.n_thrusters, -1, False))
        except Exception:  # the link may already be gone at shutdown
            pass

    def summary(self) -> LoopSummary:
        """Timing and outcome of the run so far."""
        s = self.stats
        return LoopSummary(s.ticks, s.missed, s.percentile(50), s.percentile(99), s.max_late_us,
                           self.safety.state.value, _log_path(self.recorder))


def _log_path(sink: TickSink | None) -> str | None:
    path = getattr(sink, "path", None)
    return str(path) if path is not None else None

