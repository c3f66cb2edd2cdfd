"""The fixed-rate control loop, the glue of the data's way:

    link -> safety -> estimate -> reference -> control law -> allocation -> link

``tick`` takes the newest telemetry, passes each stage's result to the next
(the stages are the pure parts in ``groundstation.control`` and
``runtime.safety``) and returns an immutable ``TickRecord`` of all of it, which
the recorder and the status consume. The loop owns time: real time on absolute
deadlines (``timing.Ticker``), or lockstep with a simulator (each tick waits
for the telemetry the previous command produced, so a run goes as fast as the
simulator answers; on a link with a receive hook the tick runs on the sample,
on the link's receiving thread: ``running.OnSample``). It never waits on the operator: requests are drained once
per tick from the operator port (their handlers are ``runtime.commands``) and
status is handed to it without blocking.
"""

from __future__ import annotations

import functools
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol

from drivers.link import VehicleLink
from groundstation.control import allocation, pilot
from groundstation.control.allocation import AllocationResult
from groundstation.control.estimation import depth_rate
from groundstation.control.estimation.depth_fusion import FusionParams
from groundstation.control.estimation.depth_rate import DifferentiatorParams
from groundstation.control.estimation.pose_estimator import PoseEstimator
from groundstation.control.interface import (
    ZERO6,
    Controller,
    ControlOutput,
    PoseMeasurement,
    Vec,
    delivered_heave_n,
    heave_wrench,
)
from groundstation.control.pilot import PilotConfig, PilotHold, PilotSplit
from groundstation.control.reference.limits import default_limits
from groundstation.control.reference.player import ReferencePlayer
from groundstation.control.reference.pose_profiles import parse_pose_trajectory
from groundstation.control.reference.shaper import ShaperLimits
from groundstation.core import frames, jit
from groundstation.core.model import heave_params
from groundstation.core.params import VehicleParams
from groundstation.core.types import AXES, AxisSet, PoseReference, Telemetry, ThrusterCommand, parse_axes
from groundstation.logs.tick_record import TickRecord, TickSink, before_first_tick
from groundstation.runtime import commands
from groundstation.runtime.control_lease import Client, ControlLease
from groundstation.runtime.loading import TrajectoryLoader
from groundstation.runtime.running import Running, log_path
from groundstation.runtime.safety import SafetyConfig, SafetyMonitor, SafetyState, Transition, telemetry_problem
from groundstation.runtime.status import LoopView, build_status
from groundstation.runtime.timing import LatenessStats

BUMPLESS_TAU_S = 1.0
"""Time constant of the decaying offset that hides a controller or axes switch, s."""

AXIS_SET_NAMES = ("z", "z,yaw", "z,roll,pitch,yaw", "all")
"""The axis sets the operator may choose (``set_axes``)."""

NEEDS_POSITION = ("x", "y")
"""Axes that can only be controlled with a position fix."""

NAN6: Vec = (math.nan,) * 6


@functools.lru_cache(maxsize=16)
def needs_position(axes: AxisSet) -> bool:
    """``axes`` include one that needs a position fix (``NEEDS_POSITION``; cached: checked every tick)."""
    return any(a in axes for a in NEEDS_POSITION)


class PendingRequest(Protocol):
    """An operator request waiting for the loop's answer.

    Attributes:
        cmd, args: the command and its arguments (``drivers.zenoh.wire``).
        client: who sent it (``runtime.control_lease``), or None from inside this process (no lease applies).
    """

    cmd: str
    args: dict[str, Any]
    client: Client | None

    def respond(self, ok: bool, reason: str) -> None: ...


class OperatorPort(Protocol):
    """Where operator requests come from and status goes to (zenoh in production).

    Attributes:
        rejected: malformed requests refused before they reached the loop (shown in the status).
    """

    rejected: int

    def poll(self) -> Sequence[PendingRequest]: ...

    def publish_status(self, status: dict[str, Any]) -> None: ...


class ControlStep(NamedTuple):
    """The control stage's result: what the allocation gets and what the tick's record keeps.

    Attributes:
        output: the controller's step, or None when it did not run (not ARMED).
        wrench_body: the body wrench to allocate [X, Y, Z, K, M, N], N / N m: the controller's plus
            the bumpless offset and the pilot's open-loop share, or the failsafe action's.
        thrust_on: drive the thrusters with ``wrench_body`` (ARMED, or a FAILSAFE that surfaces);
            False: thrust off (DISARMED, or a FAILSAFE whose action is neutral). Never inferred
            from the wrench: an ARMED step that asks for nothing on one axis still drives the others.
        pilot: the pilot's share: open-loop wrench on the free axes, set-point rates on the others.
    """

    output: ControlOutput | None
    wrench_body: Vec
    thrust_on: bool
    pilot: PilotSplit


THRUST_OFF = ControlStep(None, ZERO6, False, pilot.NONE)
"""The control stage's result when the thrusters must not run."""


ControllerFactory = Callable[[str, Mapping[str, Any] | None, AxisSet], Controller]
"""Builds a controller by name, with optional gain overrides, on an axis set."""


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
        trajectory: trajectory spec (``pose_reference.parse_pose_trajectory``: "paper",
            "hold:DEPTH", "hold", a CSV path, each optionally "+heading:T=DEG,...").
        start_trajectory: start the trajectory when armed (else hold).
        axes: the axes under closed-loop control ("z", "z,yaw", "z,roll,pitch,yaw", "all").
        turn_rate_deg_s: peak yaw rate of the trajectory's heading turns, deg/s.
        pilot: scales and dead-man timeout of pilot input.
        safety: limits and failsafe policy.
        estimator: depth-rate estimator parameters.
        fusion: fusing the vehicle's own depth rate when it reports one (``control.estimation.depth_fusion``).
        reference_limits: the speed, acceleration and jerk limits every depth change is shaped
            with (``control.reference.shaper``; a preset's ``[reference]`` table: ``config.reference``);
            None: the vehicle's defaults from its thrust margin (``control.reference.limits``).
        shape_depth_changes: False: depth changes are steps and trajectories are flown exactly as
            given (an identification's excitation, designed for the vehicle by its own tool).
        actuation_delay_s: how long a command takes to act on the vehicle (link, autopilot,
            thrusters), s: the controller's observer is told the wrench delivered this long ago
            as the one applied over each interval (eqs. 25-26's G tau), rounded to whole ticks;
            0 (default): the one just delivered.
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
    axes: str = "z"
    turn_rate_deg_s: float = 10.0
    pilot: PilotConfig = field(default_factory=PilotConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    estimator: DifferentiatorParams = field(default_factory=DifferentiatorParams)
    fusion: FusionParams = field(default_factory=FusionParams)
    reference_limits: ShaperLimits | None = None
    shape_depth_changes: bool = True
    actuation_delay_s: float = 0.0
    vehicle_id: str = "rov1"
    vehicle_name: str = ""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.actuation_delay_s) and 0.0 <= self.actuation_delay_s <= 1.0):
            raise ValueError(f"actuation_delay_s must be in [0, 1] s, got {self.actuation_delay_s}")


class ControlLoop(Running):
    """The control loop process's core (no sockets of its own; see ``groundstation.runtime.run``).

    Args:
        link: the vehicle link.
        params: nominal vehicle parameters (used by the controller and allocation).
        make_controller: controller factory by name.
        cfg: loop configuration.
        recorder: where each tick's record goes (the run log, ``recorder.Recorder``), or None.
        operator: operator port, or None.
        truth_depth: the simulator's true depth at a telemetry seq (scoring only), or None.
        truth_pose: the simulator's true pose eta at a telemetry seq (scoring only), or None;
            when given, the true depth is its z.
        clock / sleep: injected time sources.
    """

    def __init__(
        self,
        link: VehicleLink,
        params: VehicleParams,
        make_controller: ControllerFactory,
        cfg: LoopConfig,
        recorder: TickSink | None = None,
        operator: OperatorPort | None = None,
        truth_depth: Callable[[int], float] | None = None,
        truth_pose: Callable[[int], tuple[float, ...]] | None = None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.link, self.params, self.cfg = link, params, cfg
        self.recorder, self.operator, self.truth_depth = recorder, operator, truth_depth
        self.truth_pose = truth_pose
        self.clock, self.sleep = clock, sleep
        self.period_s = 1.0 / cfg.rate_hz
        self._applied_line: deque[tuple[float, ...]] = deque(
            maxlen=1 + int(round(cfg.actuation_delay_s / self.period_s))
        )
        """The wrenches delivered over the last ticks (newest last): the observer gets the oldest."""
        self._make_controller = make_controller
        self.controller_name = cfg.controller
        self.axes = parse_axes(cfg.axes)
        self.controller = make_controller(cfg.controller, None, self.axes)
        self.safety = SafetyMonitor(cfg.safety)
        self.allocator = allocation.make_allocator(params)
        self.heave_mass_kg = heave_params(params).mass_kg
        self.estimator = PoseEstimator(cfg.estimator, cfg.fusion, heave=heave_params(params))
        self.reference = ReferencePlayer(
            cfg.trajectory,
            parse_pose_trajectory(cfg.trajectory, math.radians(cfg.turn_rate_deg_s)),
            (cfg.reference_limits or default_limits(params)) if cfg.shape_depth_changes else None,
        )
        self.pilot = PilotHold(cfg.pilot.timeout_s)
        self.loader = TrajectoryLoader(cfg.turn_rate_deg_s)
        self.lease = ControlLease()
        self.authority = {a: min(allocation.thrust_capacity(params, AXES.index(a))) for a in ("x", "y", "yaw")}
        self.stats = LatenessStats()
        self.tick_count = 0
        self.t_s = 0.0
        self.offset_eta: Vec = ZERO6
        self._zero_commands: tuple[float, ...] = (0.0,) * params.n_thrusters
        self._bumpless_target: tuple[float, ...] | None = None
        self.alarm: dict[str, Any] | None = None
        self.failsafe_count = 0
        self.last = before_first_tick(cfg.controller, params.n_thrusters, self.safety.reason)
        self._events: list[str] = []
        self._next_status_s = 0.0
        self.stop_requested = threading.Event()
        self.started_s = clock()
        self._engaged_s = -math.inf
        self._vehicle_armed_s = -math.inf
        """Local time the vehicle was first seen armed (-inf: armed all along; NaN: seen disarmed)."""
        self._lockstep_seq = -1
        self._warm_up()

    def _warm_up(self) -> None:
        """Run each stage's compiled kernels once on throwaway state (``core.jit``: compiled, or loaded
        from the disk cache, here rather than at the first tick); nothing of the loop's own changes."""
        if not jit.ENABLED:
            return
        meas = PoseMeasurement((0.0,) * 6, (0.0,) * 6)
        hold = PoseReference.hold((0.0,) * 6)
        for name in self.cfg.controllers:
            try:
                controller = self._make_controller(name, None, self.axes)
            except ValueError:  # a controller without these axes: it cannot be selected on them
                continue
            controller.reset(meas, ZERO6)
            controller.step(meas, hold, self.period_s)
            controller.notify_applied(ZERO6, False)
        allocation.allocate(self.allocator, ZERO6)
        est = self.cfg.estimator
        depth_rate.update(est, depth_rate.initial_state(est, 0.0), 0.0, self.period_s)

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
        problem = self.telemetry_problem(telemetry, now_s)
        if problem is None and telemetry is not None:
            self.estimator.update(telemetry, self.last.heave_force_alloc_n)  # the force of the previous tick
            problem = self.axes_problem(self.axes)
        not_ready = self.readiness(telemetry) if self.safety.arming else None
        self.note_arming(self.safety.update(problem, now_s, not_ready), now_s)
        estimate = self.estimator.measurement()
        step = self._control(estimate, now_s)
        alloc = allocation.allocate(self.allocator, step.wrench_body) if step.thrust_on else None
        command = ThrusterCommand(
            self.tick_count,
            alloc.commands if alloc is not None else self._zero_commands,
            telemetry.seq if telemetry is not None else -1,
            alloc is not None or self.safety.arming,  # a deferred arm: neutral, but the vehicle arms
        )
        self.link.send(command)  # the sample -> command path ends here: what follows is bookkeeping
        delivered_n = self._applied(alloc, estimate)
        truth_pose, truth_depth_m = self._truth(telemetry)
        self.last = record = TickRecord(
            tick=self.tick_count,
            t_s=self.t_s,
            late_us=round(late_us, 1) if late_us else late_us,  # round() costs ~0.4 us, and 0 is 0
            telemetry=telemetry,
            telemetry_age_s=(now_s - telemetry.received_s) if telemetry is not None else math.nan,
            truth_depth_m=truth_depth_m,
            state=self.safety.state.value,
            reason=self.safety.reason,
            controller=self.controller_name,
            estimate=estimate,
            reference=self.reference.last,
            control=step.output,
            wrench_cmd_body=step.wrench_body,
            allocation=alloc,
            heave_force_alloc_n=delivered_n,
            command=command,
            events=tuple(self._events) if self._events else (),
            axes=self.axes,
            pilot=step.pilot,
            truth_pose=truth_pose,
        )
        self._events.clear()
        if self.recorder is not None:
            self.recorder.write_tick(record)
        self._publish_status()
        self.tick_count += 1
        self.t_s += self.period_s
        return record

    def _truth(self, telemetry: Telemetry | None) -> tuple[tuple[float, ...], float]:
        """The simulator's true pose and depth of ``telemetry`` (scoring only): (NaN6, NaN) without them."""
        if telemetry is None:
            return NAN6, math.nan
        if self.truth_pose is not None:
            pose = self.truth_pose(telemetry.seq)
            return pose, pose[2]
        if self.truth_depth is not None:
            return NAN6, self.truth_depth(telemetry.seq)
        return NAN6, math.nan

    def problem(self, telemetry: Telemetry | None, now_s: float) -> str | None:
        """Why the loop must not control now with ``telemetry``, or None: a telemetry problem
        (``safety.telemetry_problem``) or the axes' (x, y without a position fix)."""
        return self.telemetry_problem(telemetry, now_s) or (
            self.axes_problem(self.axes) if telemetry is not None else None
        )

    def telemetry_problem(self, telemetry: Telemetry | None, now_s: float) -> str | None:
        """Why ``telemetry`` must not be used now, or None (``safety.telemetry_problem``)."""
        cfg = self.cfg
        if telemetry is not None:
            if not self.link.connected:
                return "vehicle link lost"
            if (
                telemetry.thrust_timeout
                and not telemetry.vehicle_armed
                and self.safety.state == SafetyState.ARMED
                and telemetry.received_s > self._engaged_s + 0.2
            ):
                return "the vehicle disarmed itself (its own failsafe)"  # e.g. ArduSub's GCS / pilot-input failsafe
            if cfg.lockstep:
                # Lockstep time is the simulator's: each tick waits for the sample its previous
                # command produced (lockstep_timeout_s is the staleness bound), so the wall-clock
                # age of a sample says nothing and must not make a run non-deterministic.
                now_s = telemetry.received_s
        return telemetry_problem(telemetry, now_s, cfg.safety)

    def readiness(self, telemetry: Telemetry | None) -> str | None:
        """What a dive still waits for (an arm request is deferred until none: ``safety``), or None.

        In order: the vehicle arming itself (it is asked to by the loop's commands while the
        request waits) and its motors spooling up (``SafetyConfig.spool_s`` after it first says
        armed; a vehicle that was armed all along, as the simulator, does not wait); what the
        link says the vehicle is not ready with (``vehicle_not_ready``: ArduSub's EKF); the
        depth estimate (``PoseEstimator.readiness``: a fused estimate agreeing with the depth sensor).
        """
        if telemetry is None:
            return None  # no telemetry is a problem of its own (``telemetry_problem``)
        if not telemetry.vehicle_armed:
            self._vehicle_armed_s = math.nan
            return "the vehicle to arm"
        if math.isnan(self._vehicle_armed_s):
            self._vehicle_armed_s = telemetry.received_s
        spool_s = self.cfg.safety.spool_s
        if telemetry.received_s - self._vehicle_armed_s < spool_s:
            return f"the vehicle's motors (spool-up, {spool_s:g} s)"
        return getattr(self.link, "vehicle_not_ready", None) or self.estimator.readiness()

    def note_arming(self, tr: Transition | None, now_s: float) -> None:
        """``note`` a safety transition; a deferred arm request that is granted engages the controller."""
        self.note(tr, now_s)
        if tr is not None and tr.new == SafetyState.ARMED and tr.reason == "operator armed":
            self.engage(now_s)

    def axes_problem(self, axes: AxisSet) -> str | None:
        """Why ``axes`` cannot be controlled now (x, y without a position fix), or None."""
        if needs_position(axes) and not self.estimator.has_position:
            return (
                "no position fix: x, y (axes all) need a position source in the telemetry "
                "(a DVL/USBL fix, MAVLink LOCAL_POSITION_NED)"
            )
        return None

    def _control(self, estimate: PoseMeasurement, now_s: float) -> ControlStep:
        """The control stage: the controller's step when ARMED (with the bumpless offset and the
        pilot's share), the failsafe action in FAILSAFE, thrust off otherwise."""
        state = self.safety.state
        if state == SafetyState.ARMED:
            period_s, reference = self.period_s, self.reference
            piloted = pilot.split(self.pilot.at(now_s), self.axes, estimate.eta[5], self.authority, self.cfg.pilot)
            reference.drift(piloted.rates, period_s)
            out = self.controller.step(estimate, reference.sample(period_s), period_s)
            wrench = out.wrench_body
            offset = self.offset_eta
            if self._bumpless_target is not None:  # the first step after a switch: start from the wrench before
                self.offset_eta = offset = _earth_of(
                    tuple(t - w for t, w in zip(self._bumpless_target, wrench)), estimate
                )
                self._bumpless_target = None
            elif offset is not ZERO6 and any(offset):
                decay = math.exp(-period_s / BUMPLESS_TAU_S)
                self.offset_eta = offset = tuple(x * decay for x in offset)
            if offset is not ZERO6 and any(offset):
                wrench = tuple(a + b for a, b in zip(wrench, _body_of(offset, estimate)))
            if piloted is not pilot.NONE:
                wrench = tuple(a + b for a, b in zip(wrench, piloted.body_wrench))
            return ControlStep(out, wrench, True, piloted)
        if state == SafetyState.FAILSAFE and self.cfg.safety.failsafe_action == "surface":
            roll, pitch = self.estimator.attitude
            return ControlStep(None, heave_wrench(-self.cfg.safety.surface_force_n, roll, pitch), True, pilot.NONE)
        return THRUST_OFF

    def _applied(self, alloc: AllocationResult | None, estimate: PoseMeasurement) -> float:
        """After the send: tell the controller what was applied (the SM-ESO's input u, eq. 26, through the
        actuation delay) and return the earth heave force the thrusters deliver, N."""
        if alloc is None:
            if self.safety.state == SafetyState.ARMED:
                self.controller.notify_applied(self._delayed((0.0,) * 6), False)
            return 0.0
        applied = alloc.achieved
        if self.safety.state == SafetyState.ARMED:
            self.controller.notify_applied(self._delayed(applied), alloc.saturated)
        return delivered_heave_n(applied, estimate.eta[3], estimate.eta[4])

    def _delayed(self, applied: tuple[float, ...]) -> tuple[float, ...]:
        """The wrench that acts over this interval: the one delivered ``actuation_delay_s`` ago
        (before that many ticks have passed since engagement, the oldest one kept)."""
        line = self._applied_line
        line.append(applied)
        return line[0]

    # ---- modes the operator commands change (handlers: runtime.commands) -----------
    def note(self, tr: Transition | None, now_s: float) -> None:
        """Record a safety transition and act on it (policy: ``runtime.safety``).

        Entering FAILSAFE stops the trajectory (it holds where it stopped) and raises the
        alarm; a graced loss that ends (FAILSAFE -> ARMED without an operator) re-engages
        the controller afresh, holding the pose it finds, and says so in the alarm; a
        FAILSAFE that latches says that. ``now_s``: the time of the tick or request that caused it.
        """
        if tr is None:
            return
        self._events.append(f"{tr.old.value}->{tr.new.value}: {tr.reason}")
        if tr.new == SafetyState.FAILSAFE:
            if tr.old != SafetyState.FAILSAFE:
                self.failsafe_count += 1
            if self.reference.running:  # the reference freezes: say so, and hold where it stopped
                self.reference.stop()
            self.raise_alarm(f"FAILSAFE: {tr.reason}")
        elif tr.old == SafetyState.FAILSAFE and tr.new == SafetyState.ARMED and tr.reason != "operator armed":
            self.engage(now_s)
            z = self.estimator.measurement().eta[2]
            self.raise_alarm(f"{tr.reason}, holding {z:.3f} m")

    def log_event(self, text: str) -> None:
        """Record ``text`` in the next tick's events (the run log's ``event`` column), e.g. the run's settings."""
        self._events.append(text)

    def raise_alarm(self, text: str) -> None:
        """Show ``text`` in the operator's alarm banner until acknowledged."""
        self.alarm = {"text": text, "since_s": self.t_s, "acked": False}

    def engage(self, now_s: float) -> None:
        """Engage the active controller afresh (arm, or a graced loss that ended) at ``now_s``.

        It restarts, holds the pose it finds and, on the first arm only, starts the trajectory.
        """
        meas = self.estimator.measurement()
        self._applied_line.clear()
        self._engaged_s = now_s
        self.controller.reset(meas, None)
        self.offset_eta, self._bumpless_target = ZERO6, None
        self.reference.engage_at(meas.eta)
        if self.cfg.start_trajectory and not self.reference.started:
            self.reference.start(meas.eta)  # first arm only: a re-arm holds the pose it finds

    def _engage_bumpless(self) -> None:
        """Re-engage the active controller while ARMED (a switch, new gains, new axes), starting at
        the wrench being applied."""
        meas = self.estimator.measurement()
        self._applied_line.clear()
        last = self.last
        applied = tuple(last.allocation.achieved_wrench.tolist()) if last.allocation is not None else ZERO6
        target = tuple(a - p for a, p in zip(applied, last.pilot.body_wrench))  # the pilot's share goes on
        self.controller.reset(meas, target)
        # Controllers with state (RPD, PID) start at ``target`` by themselves; a stateless one
        # (PD), or an axis that leaves closed-loop control, cannot, so whatever its first step
        # leaves is hidden by a decaying offset (earth frame, per axis), set at that step.
        self._bumpless_target = target

    def use_controller(self, name: str, gains: Mapping[str, Any] | None) -> None:
        """Make controller ``name`` (with ``gains`` over its configured ones) the active one,
        bumpless when ARMED.

        Raises:
            ValueError: the factory refused the name or the gains (ConfigError says which).
        """
        self.controller = self._make_controller(name, gains, self.axes)
        self.controller_name = name
        if self.safety.state == SafetyState.ARMED:
            self._engage_bumpless()

    def use_axes(self, axes: AxisSet) -> None:
        """Close the loop on ``axes`` with the active controller (its current gains), bumpless when
        ARMED; the axes that join hold the pose measured now.

        Raises:
            ValueError: the controller does not implement them, or they need a position fix there is not.
        """
        problem = self.axes_problem(axes)
        if problem is not None:
            raise ValueError(problem)
        controller = self._make_controller(self.controller_name, self.controller.gains(), axes)
        joining = [AXES.index(a) for a in axes if a not in self.axes]
        self.controller, self.axes = controller, axes
        self.reference.rehold(joining, self.estimator.measurement().eta)
        if self.safety.state == SafetyState.ARMED:
            self._engage_bumpless()

    def set_pilot(self, sticks: pilot.Sticks, now_s: float, timeout_s: float | None) -> None:
        """New pilot input, held until its dead-man timeout."""
        self.pilot.set(sticks, now_s, timeout_s)

    def _drain_operator(self, now_s: float) -> None:
        """Answer the operator's requests (bounded work); trajectory loads go to the loader and
        are answered when it has finished, at a later tick."""
        for done in self.loader.ready():
            ok, reason = commands.use_reference(self, done)
            self._events.append(f"operator set_reference: {'ok' if ok else 'refused'} {reason}")
            if done.request is not None:
                done.request.respond(ok, reason)
        if self.operator is None:
            return
        for req in self.operator.poll():
            client = req.client
            if req.cmd == "set_reference" and isinstance(req.args.get("trajectory"), str):
                refusal = self.lease.check(client, req.cmd, now_s) if client is not None else None
                if refusal is None:
                    self.loader.submit(req, req.args["trajectory"])
                    continue
                req.respond(False, refusal)
                continue
            ok, reason = self.handle(req.cmd, req.args, now_s, client)
            self._events.append(f"operator {req.cmd}: {'ok' if ok else 'refused'} {reason}")
            req.respond(ok, reason)

    def handle(self, cmd: str, args: dict[str, Any], now_s: float, client: Client | None = None) -> tuple[bool, str]:
        """Apply one operator request (``runtime.commands``) from ``client`` (None: this process);
        returns (accepted, reason)."""
        return commands.handle(self, cmd, args, now_s, client)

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
        p50_late_us, p99_late_us = s.percentiles(50, 99)
        return LoopView(
            vehicle_id=self.cfg.vehicle_id,
            vehicle_name=self.cfg.vehicle_name or self.params.name,
            rate_hz=self.cfg.rate_hz,
            controllers=self.cfg.controllers,
            trajectory=ref.spec,
            trajectory_running=ref.running,
            trajectory_time_s=ref.time_s,
            gains=self.controller.gains(),
            link=self.link.stats(),
            ticks=s.ticks,
            missed=s.missed,
            achieved_hz=s.ticks / elapsed if elapsed > 0 else 0.0,
            p50_late_us=p50_late_us,
            p99_late_us=p99_late_us,
            max_late_us=s.max_late_us,
            alarm=self.alarm,
            log_path=log_path(self.recorder),
            heave_mass_kg=self.heave_mass_kg,
            has_position=self.estimator.has_position,
            axis_sets=AXIS_SET_NAMES,
            control=self.lease.view(self.clock()),
            safety={
                "latched": self.safety.latched,
                "grace_s": self.cfg.safety.grace_s,
                "failsafes": self.failsafe_count,
                "dropouts": self.safety.dropouts,
                "latches": self.safety.latches,
                "arming": self.safety.arming,
            },
            operator={"rejected": self.operator.rejected if self.operator is not None else 0},
        )


def _body_of(wrench_eta: tuple[float, ...], meas: PoseMeasurement) -> tuple[float, ...]:
    """tau = J^T tau_eta at the measured attitude (heave alone: F_z R^T e_z)."""
    roll, pitch, yaw = meas.eta[3], meas.eta[4], meas.eta[5]
    if not any(wrench_eta[i] for i in (0, 1, 3, 4, 5)):
        return heave_wrench(wrench_eta[2], roll, pitch)
    return frames.jt_times(frames.attitude(roll, pitch, yaw if math.isfinite(yaw) else 0.0), wrench_eta)


def _earth_of(body: tuple[float, ...], meas: PoseMeasurement) -> tuple[float, ...]:
    """tau_eta = J^-T tau at the measured attitude."""
    roll, pitch, yaw = meas.eta[3], meas.eta[4], meas.eta[5]
    return frames.j_inv_t_times(frames.attitude(roll, pitch, yaw if math.isfinite(yaw) else 0.0), body)
