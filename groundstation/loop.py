"""The fixed-rate control loop: telemetry -> safety -> estimate -> reference ->
controller -> allocation -> command -> record -> status.

It owns time: real time on absolute deadlines (``timing.Ticker``), or lockstep
with a simulator (each tick waits for the telemetry the previous command
produced, so a run goes as fast as the simulator answers). It never waits on
the operator: requests are drained once per tick from the operator port and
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
from groundstation.core import allocation
from groundstation.core.controllers import HeaveController, HeaveMeasurement
from groundstation.core.depth_fusion import DepthFusion, FusionParams
from groundstation.core.differentiator import DifferentiatorParams
from groundstation.core.params import VehicleParams
from groundstation.core.reference import Trajectory, TrajectoryError, hold, parse_trajectory
from groundstation.core.types import ControlInfo, DepthReference, Telemetry, ThrusterCommand
from groundstation.recorder import Recorder
from groundstation.status import build_status
from groundstation.safety import SafetyConfig, SafetyMonitor, SafetyState, Transition, telemetry_problem
from groundstation.timing import LatenessStats, Ticker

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


ControllerFactory = Callable[[str, Mapping[str, float] | None], HeaveController]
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
        fusion: fusing the vehicle's own depth rate when it reports one (``depth_fusion``).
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
    """The control loop process's core (no sockets of its own; see ``groundstation.app``).

    Args:
        link: the vehicle link.
        params: nominal vehicle parameters (used by the controller and allocation).
        make_controller: controller factory by name.
        cfg: loop configuration.
        recorder: per-tick log, or None.
        operator: operator port, or None.
        truth_depth: the simulator's true depth at a telemetry seq (scoring only), or None.
        clock / sleep: injected time sources.
    """

    def __init__(self, link: VehicleLink, params: VehicleParams, make_controller: ControllerFactory,
                 cfg: LoopConfig, recorder: Recorder | None = None, operator: OperatorPort | None = None,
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
        self.estimator = DepthFusion(cfg.estimator, cfg.fusion)
        self.trajectory_spec = cfg.trajectory
        self.trajectory: Trajectory = parse_trajectory(cfg.trajectory)
        self.trajectory_running = False
        self._trajectory_started = False
        self.trajectory_t_s = 0.0
        self.hold_ref = DepthReference(0.0)
        self.stats = LatenessStats()
        self.tick_count = 0
        self.t_s = 0.0
        self.last_force_n = 0.0
        self.bumpless_offset_n = 0.0
        self.info = ControlInfo()
        self.ref = DepthReference(0.0)
        self.commands: tuple[float, ...] = (0.0,) * params.n_thrusters
        self.saturated = False
        self.alarm: dict[str, Any] | None = None
        self.failsafe_count = 0
        self._telemetry: Telemetry | None = None
        self._events: list[str] = []
        self._next_status_s = 0.0
        self.stop_requested = threading.Event()
        self.started_s = clock()
        self._lockstep_seq = -1
        self._engaged_s = -math.inf

    # ---- the tick -----------------------------------------------------------------
    def tick(self, telemetry: Telemetry | None, now_s: float, late_us: float = 0.0) -> None:
        """One control period with the given newest telemetry (None = nothing usable)."""
        self._drain_operator(now_s)
        problem = self._problem(telemetry, now_s)
        self._note(self.safety.update(problem))
        if problem is None and telemetry is not None:
            self._estimate(telemetry)
            self._telemetry = telemetry
        force_n = self._heave_force()
        self._allocate_and_send(force_n, telemetry)
        self._record(telemetry, now_s, late_us, force_n)
        self._publish_status(now_s)
        self.tick_count += 1
        self.t_s += self.period_s

    def _problem(self, telemetry: Telemetry | None, now_s: float) -> str | None:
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

    def _estimate(self, t: Telemetry) -> None:
        """Fuse a new depth sample, in the sensor's own time (stamps), once per sample.

        Ticks without a new sample keep the estimate of the last sample: the
        estimator runs in sample time, so irregular or missing samples are exact.
        """
        self.estimator.observe(t)  # depth (and the vehicle's own rate, if any), each reading once

    def measurement(self) -> HeaveMeasurement:
        """The current state estimate as the controller sees it."""
        t = self._telemetry
        roll, pitch = (t.roll_rad, t.pitch_rad) if t is not None else (0.0, 0.0)
        return HeaveMeasurement(self.estimator.depth_m, self.estimator.depth_rate_m_s, roll, pitch)

    def _reference(self) -> DepthReference:
        if self.trajectory_running:
            ref = self.trajectory.sample(self.trajectory_t_s)
            self.trajectory_t_s += self.period_s
            return ref
        return self.hold_ref

    def _heave_force(self) -> float:
        if self.safety.state == SafetyState.ARMED:
            self.ref = self._reference()
            force, self.info = self.controller.step(self.measurement(), self.ref, self.period_s)
            self.bumpless_offset_n *= math.exp(-self.period_s / BUMPLESS_TAU_S)
            return force + self.bumpless_offset_n
        self.info = ControlInfo()
        if self.safety.state == SafetyState.FAILSAFE and self.cfg.safety.failsafe_action == "surface":
            return -self.cfg.safety.surface_force_n
        return 0.0

    def _allocate_and_send(self, force_n: float, telemetry: Telemetry | None) -> None:
        thrust_on = self.safety.state != SafetyState.DISARMED and force_n != 0.0
        if thrust_on:
            t = self._telemetry
            roll, pitch = (t.roll_rad, t.pitch_rad) if t is not None else (0.0, 0.0)
            wrench = allocation.earth_heave_to_body_wrench(force_n, roll, pitch)
            result = allocation.allocate(self.allocator, wrench)
            self.commands, self.saturated = result.commands, result.saturated
            achieved = allocation.body_wrench_to_earth_heave(result.achieved_wrench, roll, pitch)
        else:
            self.commands, self.saturated, achieved = (0.0,) * self.params.n_thrusters, False, 0.0
        if self.safety.state == SafetyState.ARMED:
            self.controller.notify_applied(achieved, self.saturated)
        self.last_force_n = achieved
        seq = telemetry.seq if telemetry is not None else -1
        self.link.send(ThrusterCommand(self.tick_count, self.commands, seq, thrust_on))

    def _record(self, t: Telemetry | None, now_s: float, late_us: float, force_n: float) -> None:
        if self.recorder is None:
            return
        info, ref = self.info, self.ref
        nan = math.nan
        depth = t.depth_m if t is not None else nan
        att = (t.roll_rad, t.pitch_rad, t.yaw_rad) if t is not None else (nan, nan, nan)
        truth = self.truth_depth(t.seq) if self.truth_depth is not None and t is not None else nan
        values = (
            self.tick_count, round(late_us, 1), self.safety.state.value, self.controller_name,
            ref.depth_m, ref.depth_rate_m_s, ref.depth_accel_m_s2,
            depth, self.estimator.depth_m, self.estimator.depth_rate_m_s, *att,
            info.error_m, info.error_rate_m_s, info.feedforward_n, info.p_term_n, info.d_term_n,
            info.disturbance_term_n, info.sign_term_n, info.disturbance_est_m_s2, info.k_hat,
            force_n, self.last_force_n, self.saturated,
            t.seq if t is not None else -1, (now_s - t.received_s) if t is not None else nan, truth,
        )
        self.recorder.write(self.t_s, values, self.commands, "; ".join(self._events))
        self._events.clear()

    # ---- safety and operator ------------------------------------------------------
    def _note(self, tr: Transition | None) -> None:
        if tr is None:
            return
        self._events.append(f"{tr.old.value}->{tr.new.value}: {tr.reason}")
        if tr.new == SafetyState.FAILSAFE:
            self.failsafe_count += 1
            if self.trajectory_running:  # the reference freezes: say so, and hold where it stopped
                self.trajectory_running = False
                self.hold_ref = DepthReference(self.ref.depth_m)
            self.alarm = {"text": f"FAILSAFE: {tr.reason}", "since_s": self.t_s, "acked": False}

    def _drain_operator(self, now_s: float) -> None:
        if self.operator is None:
            return
        for req in self.operator.poll():
            try:
                ok, reason = self.handle(req.cmd, req.args, now_s)
            except (ValueError, KeyError, TypeError) as err:
                ok, reason = False, f"bad request: {err}"
            self._events.append(f"operator {req.cmd}: {'ok' if ok else 'refused'} {reason}")
            req.respond(ok, reason)

    def handle(self, cmd: str, args: dict[str, Any], now_s: float) -> tuple[bool, str]:
        """Apply one operator request; returns (accepted, reason)."""
        handler = getattr(self, f"_cmd_{cmd}", None)
        if handler is None:
            return False, f"unknown command {cmd!r}"
        return handler(args, now_s)

    def _cmd_arm(self, args: dict[str, Any], now_s: float) -> tuple[bool, str]:
        problem = self._problem(self.link.latest(), now_s)
        ok, reason, tr = self.safety.request_arm(problem)
        if tr is not None:
            self._note(tr)
            self._engage(bumpless=False)
        return ok, reason

    def _engage(self, bumpless: bool) -> None:
        meas = self.measurement()
        if not bumpless:
            self._engaged_s = self.clock()
            self.controller.reset(meas, None)
            self.bumpless_offset_n = 0.0
            self.hold_ref = DepthReference(meas.depth_m)
            if self.cfg.start_trajectory and not self._trajectory_started:
                self._start_trajectory()  # first arm only: a re-arm holds the depth it finds
            return
        previous = self.last_force_n
        self.controller.reset(meas, previous)
        # Controllers with state (RPD, PID) start at ``previous`` by themselves; a stateless
        # one (PD) cannot, so whatever step remains is hidden by a decaying offset. The probe
        # steps a copy, so the controller's own state is not advanced twice.
        probe, _ = copy.deepcopy(self.controller).step(meas, self.ref, self.period_s)
        self.bumpless_offset_n = previous - probe

    def _start_trajectory(self) -> None:
        self.trajectory_running, self.trajectory_t_s = True, 0.0
        self._trajectory_started = True

    def _cmd_disarm(self, args: dict[str, Any], now_s: float) -> tuple[bool, str]:
        self._note(self.safety.disarm())
        self.trajectory_running = False
        return True, "disarmed"

    def _cmd_estop(self, args: dict[str, Any], now_s: float) -> tuple[bool, str]:
        self._note(self.safety.disarm("E-STOP"))
        self.trajectory_running = False
        self.alarm = {"text": "E-STOP: thrust zero, disarmed", "since_s": self.t_s, "acked": False}
        return True, "e-stop: thrust zero, disarmed"

    def _cmd_set_controller(self, args: dict[str, Any], now_s: float) -> tuple[bool, str]:
        name = str(args["name"])
        if name not in self.cfg.controllers:
            return False, f"unknown controller {name!r}; choose from {', '.join(self.cfg.controllers)}"
        if name == self.controller_name:
            return True, f"already {name}"
        self.controller = self._make_controller(name, None)
        self.controller_name = name
        if self.safety.state == SafetyState.ARMED:
            self._engage(bumpless=True)
        return True, f"switched to {name}"

    def _cmd_set_gains(self, args: dict[str, Any], now_s: float) -> tuple[bool, str]:
        gains = {str(k): float(v) for k, v in dict(args["gains"]).items()}
        # On top of the active controller's own gains, so earlier edits are kept.
        self.controller = self._make_controller(self.controller_name, {**self.controller.gains_dict(), **gains})
        if self.safety.state == SafetyState.ARMED:
            self._engage(bumpless=True)
        return True, f"gains set: {', '.join(f'{k}={v:g}' for k, v in gains.items())}"

    def _cmd_set_reference(self, args: dict[str, Any], now_s: float) -> tuple[bool, str]:
        spec = str(args["trajectory"])
        try:
            self.trajectory = parse_trajectory(spec)
        except (TrajectoryError, OSError) as err:
            return False, str(err)
        self.trajectory_spec, self.trajectory_running = spec, False
        return True, f"trajectory {spec} loaded (start it to run)"

    def _cmd_start_trajectory(self, args: dict[str, Any], now_s: float) -> tuple[bool, str]:
        if self.safety.state != SafetyState.ARMED:
            return False, f"cannot start the trajectory while {self.safety.state.value}"
        self._start_trajectory()
        return True, f"trajectory {self.trajectory_spec} started"

    def _cmd_stop_trajectory(self, args: dict[str, Any], now_s: float) -> tuple[bool, str]:
        self.trajectory_running = False
        self.hold_ref = DepthReference(self.ref.depth_m)
        return True, f"holding {self.ref.depth_m:.3f} m"

    def _cmd_hold(self, args: dict[str, Any], now_s: float) -> tuple[bool, str]:
        depth = float(args.get("depth_m", self.estimator.depth_m))
        if not math.isfinite(depth):
            return False, "no depth estimate to hold"
        self.trajectory_running = False
        self.hold_ref = DepthReference(depth)
        self.trajectory = hold(depth)
        self.trajectory_spec = f"hold:{depth:.3f}"
        return True, f"holding {depth:.3f} m"

    def _cmd_nudge(self, args: dict[str, Any], now_s: float) -> tuple[bool, str]:
        delta = float(args["delta_m"])
        if not math.isfinite(delta) or abs(delta) > 1.0:
            return False, f"nudge {delta} m refused (|delta| <= 1 m)"
        base = self.ref.depth_m if self.trajectory_running else self.hold_ref.depth_m
        return self._cmd_hold({"depth_m": base + delta}, now_s)

    def _cmd_ack_alarm(self, args: dict[str, Any], now_s: float) -> tuple[bool, str]:
        if self.alarm is None:
            return True, "no alarm"
        self.alarm = None
        return True, "alarm acknowledged"

    def _cmd_shutdown(self, args: dict[str, Any], now_s: float) -> tuple[bool, str]:
        self.stop_requested.set()
        return True, "loop stopping"

    def _cmd_status(self, args: dict[str, Any], now_s: float) -> tuple[bool, str]:
        return True, self.safety.state.value

    # ---- status -------------------------------------------------------------------
    def _publish_status(self, now_s: float) -> None:
        if self.operator is None or self.t_s < self._next_status_s:
            return
        self._next_status_s = self.t_s + 1.0 / self.cfg.status_rate_hz
        self.operator.publish_status(self.status())

    def status(self) -> dict[str, Any]:
        """The status record the TUI shows (fields in ``groundstation.status``)."""
        return build_status(self)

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
                           self.safety.state.value, str(self.recorder.path) if self.recorder else None)
