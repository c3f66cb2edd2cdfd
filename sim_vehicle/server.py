"""SimVehicle: the simulated vehicle served over zenoh (docs/design.md §7, §10; keys in ``drivers.zenoh.wire``).

One sim thread owns the ``Simulation`` (plant, sensors, ESC); zenoh callbacks
and the MAVLink face only queue commands and admin changes under one
condition lock. Under ``auv/<id>/`` it

- publishes ``telemetry`` each time a sensor produces a new sample (real time)
  or once per control period (lockstep), and ``truth`` with the same seq;
- subscribes to ``command`` (validated with ``wire.decode_command``; rejects are
  counted by reason; ``armed = false`` means zero thrust);
- answers ``sim/admin`` (``wire.SIM_ADMIN_COMMANDS``);
- holds the liveliness token ``alive/vehicle`` (give its session a 1 s lease).

Clocks. Real time: physics step k runs once the wall clock passes
``t0 + k dt`` (absolute deadlines, no drift; timer slack set to 1 ns on the sim
thread when ``prctl`` is available); a command is applied from the first step
after its arrival; if the machine falls more than 0.5 s behind, the clock is
re-based rather than raced (counted in ``rebased``). Lockstep: each accepted
command advances exactly one control period, then exactly one telemetry
sample (the latest sensor values; their stamps tell what is new) is published;
one more is published after a reset or when lockstep is switched on, so a
client can start. Everything is then a function of the seed and the commands,
and the ESC timeout counts simulated time.
"""

from __future__ import annotations

import ctypes
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from drivers.zenoh import wire
from drivers.zenoh.wire import GroundTruth
from groundstation.core.params import VehicleParams
from groundstation.core.types import Telemetry, ThrusterCommand
from sim_vehicle.scenario import Scenario, load_scenario
from sim_vehicle.simulation import Simulation
from sim_vehicle.stats import LatencyStats, RejectCounter, check_command

Listener = Callable[[Telemetry, GroundTruth], None]
MAX_BEHIND_S = 0.5
_PR_SET_TIMERSLACK = 29


def _set_timer_slack_ns(ns: int = 1) -> bool:
    """Tighten this thread's timer slack (Linux prctl); False where unavailable."""
    try:
        return ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_TIMERSLACK, ns, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


class SimVehicle:
    """The SITL vehicle: a ``Simulation`` on its own thread, optionally served over zenoh.

    Args:
        preset: vehicle preset (the controller's nominal parameters).
        scenario: true-plant mismatch, sensors and disturbances.
        vehicle_id: namespace ``auv/<vehicle_id>/``.
        seed: sensor and current seed.
        lockstep: start in lockstep (True) or real time (False).
        control_period_s: simulated time advanced per command in lockstep, s.
        physics_dt_s: RK4 step, s.
        esc_timeout_s: thrust goes to zero when commands stop this long, s.
        session: an open zenoh session to serve on (not closed here), or None
            for in-process use (MAVLink face, benchmarks, tests).
        armed: initial state of the vehicle's own arming (ESC enable).
        clock: monotonic wall clock, s (injected for tests).
    """

    def __init__(
        self,
        preset: VehicleParams,
        scenario: Scenario,
        *,
        vehicle_id: str = "rov1",
        seed: int = 0,
        lockstep: bool = False,
        control_period_s: float = 0.01,
        physics_dt_s: float = 0.001,
        esc_timeout_s: float = 0.25,
        session: Any = None,
        armed: bool = True,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        wire.key(vehicle_id, wire.TELEMETRY)  # validates the id
        self.vehicle_id = vehicle_id
        self._clock = clock
        self._sim = Simulation(preset, scenario, seed, physics_dt_s, esc_timeout_s)
        self._sim.set_armed(armed)
        self._cond = threading.Condition()
        self._queue: deque[tuple[ThrusterCommand, str]] = deque()
        self._listeners: list[Listener] = []
        self._lockstep = bool(lockstep)
        self._period_steps = self._steps_for(control_period_s)
        self._paused = False
        self._publish_now = True
        self._stop = False
        self._fault = ""
        self._seq = 0
        self._wall0 = clock()
        self._counters = {"commands": 0, "published": 0, "rebased": 0, "listener_errors": 0}
        self._rejects = RejectCounter()
        self._latency = LatencyStats()
        self._pending_seed = seed
        self._thread = threading.Thread(target=self._run, name=f"sim-{vehicle_id}", daemon=True)
        self._zenoh = None
        if session is not None:
            from sim_vehicle.zenoh_face import ZenohFace  # in-process use needs no zenoh

            self._zenoh = ZenohFace(self, session, vehicle_id)

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> SimVehicle:
        """Start the sim thread (idempotent)."""
        if not self._thread.is_alive():
            with self._cond:
                self._wall0 = self._clock() - self._sim.time_s
            self._thread.start()
        return self

    def close(self) -> None:
        """Stop the sim thread and undeclare the zenoh entities (the session stays open)."""
        with self._cond:
            self._stop = True
            self._cond.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        if self._zenoh is not None:
            self._zenoh.close()

    def __enter__(self) -> SimVehicle:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ thread-safe API
    @property
    def n_thrusters(self) -> int:
        """Number of thrusters of the simulated vehicle."""
        return self._sim.n_thrusters

    @property
    def time_s(self) -> float:
        """Simulated time since the last reset, s."""
        return self._sim.time_s

    @property
    def armed(self) -> bool:
        """The vehicle's own arming state (ESC enable)."""
        return self._sim.armed

    @property
    def preset(self) -> VehicleParams:
        """The vehicle preset (the controller's nominal parameters)."""
        return self._sim.preset

    @property
    def lockstep(self) -> bool:
        """True in lockstep, False in real time."""
        return self._lockstep

    def truth(self) -> GroundTruth:
        """The true state now (thread-safe snapshot; seq is the next telemetry seq)."""
        with self._cond:
            return self._sim.truth(self._seq)

    def set_armed(self, armed: bool) -> None:
        """Arm or disarm the ESCs; disarmed means zero thrust whatever the commands say."""
        with self._cond:
            self._sim.set_armed(armed)

    def add_listener(self, callback: Listener) -> None:
        """Call ``callback(telemetry, truth)`` on the sim thread for every published sample.

        The callback must not block; exceptions are counted and ignored.
        """
        with self._cond:
            self._listeners.append(callback)

    def remove_listener(self, callback: Listener) -> None:
        """Stop calling ``callback``; raises ValueError if it was not added."""
        with self._cond:
            self._listeners.remove(callback)

    def apply_command(self, command: ThrusterCommand, source: str = "inproc") -> None:
        """Queue a command from any face; invalid ones are counted under ``source`` and dropped."""
        reason = check_command(command, self.n_thrusters)
        if reason:
            self._rejects.add(source, reason)
            return
        self.accept(command, source, time.perf_counter_ns())

    def accept(self, command: ThrusterCommand, source: str, received_ns: int) -> None:
        """Queue a decoded, valid command (faces call this; ``received_ns`` is perf_counter_ns)."""
        self._latency.command(command.telemetry_seq, received_ns)
        with self._cond:
            self._counters["commands"] += 1
            self._queue.append((command, source))
            self._cond.notify_all()

    def reject(self, source: str, reason: str) -> None:
        """Count a message a face could not decode."""
        self._rejects.add(source, reason)

    def stats(self) -> dict[str, Any]:
        """Status snapshot (the ``status`` admin reply); see docs/reference/zenoh.md for the fields."""
        with self._cond:
            sim = self._sim
            return {
                "id": self.vehicle_id,
                "vehicle": sim.preset.name,
                "scenario": sim.scenario.name,
                "time_s": sim.time_s,
                "step": sim.step_index,
                "physics_dt_s": sim.dt_s,
                "lockstep": self._lockstep,
                "control_period_s": self._period_steps * sim.dt_s,
                "paused": self._paused,
                "seed": sim.seed,
                "next_seed": self._pending_seed,
                "armed": sim.armed,
                "thrust_timeout": sim.thrust_timeout,
                "esc_timeout_s": sim.esc_timeout_s,
                "n_thrusters": sim.n_thrusters,
                "commands_received": self._counters["commands"],
                "telemetry_published": self._counters["published"],
                "next_seq": self._seq,
                "rebased": self._counters["rebased"],
                "listener_errors": self._counters["listener_errors"],
                "rejected": self._rejects.total(),
                "rejects": self._rejects.snapshot(),
                "latency_us": self._latency.summary(),
                "fault": self._fault,
            }

    # ------------------------------------------------------------------ admin (thread-safe)
    def admin(self, cmd: str, args: dict[str, Any]) -> dict[str, Any]:
        """Run one admin request (``wire.SIM_ADMIN_COMMANDS``); returns ``{"ok", "reason", ...}``."""
        handler = getattr(self, f"_admin_{cmd}", None)
        if handler is None:
            return {"ok": False, "reason": f"unknown command {cmd!r}"}
        try:
            reason = handler(args)
        except (TypeError, ValueError) as err:  # ConfigError is a ValueError
            return {"ok": False, "reason": str(err)}
        if reason:
            return {"ok": False, "reason": reason}
        return {"ok": True, "reason": "", "status": self.stats()}

    def reset(self, depth_m: float = 0.0, seed: int | None = None) -> None:
        """Restart at t = 0 (state, sensors, commands); one telemetry sample follows."""
        with self._cond:
            if seed is not None:
                self._pending_seed = int(seed)
            self._sim.reset(self._pending_seed, float(depth_m))
            self._restart_clock()

    def _restart_clock(self) -> None:
        self._queue.clear()
        self._fault = ""
        self._publish_now = True
        self._wall0 = self._clock() - self._sim.time_s
        self._cond.notify_all()

    def _admin_status(self, args: dict[str, Any]) -> str:
        return ""

    def _admin_reset(self, args: dict[str, Any]) -> str:
        depth = _number(args.get("depth_m", 0.0), "depth_m", -1.0, wire.MAX_ABS_DEPTH_M)
        seed = args.get("seed")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
            return f"seed must be a non-negative integer, got {seed!r}"
        self.reset(depth, seed)
        return ""

    def _admin_scenario(self, args: dict[str, Any]) -> str:
        name, overrides = args.get("name"), args.get("set", {})
        if not isinstance(name, str) or not name:
            return "args.name must be a scenario name or path"
        if not isinstance(overrides, dict):
            return "args.set must be an object of dotted scenario keys to values"
        scenario = load_scenario(name, overrides)
        with self._cond:
            old = self._sim
            sim = Simulation(old.preset, scenario, self._pending_seed, old.dt_s, old.esc_timeout_s)
            sim.set_armed(old.armed)
            self._sim = sim
            self._restart_clock()
        return ""

    def _admin_pause(self, args: dict[str, Any]) -> str:
        return self._set_paused(True)

    def _admin_resume(self, args: dict[str, Any]) -> str:
        return self._set_paused(False)

    def _set_paused(self, paused: bool) -> str:
        with self._cond:
            if self._lockstep:
                return "pause and resume apply to the real-time clock only (lockstep waits for commands)"
            self._paused = paused
            self._wall0 = self._clock() - self._sim.time_s
            self._cond.notify_all()
        return ""

    def _admin_seed(self, args: dict[str, Any]) -> str:
        seed = args.get("seed")
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            return f"args.seed must be a non-negative integer, got {seed!r}"
        with self._cond:
            self._pending_seed = seed
        return ""

    def _admin_lockstep(self, args: dict[str, Any]) -> str:
        enabled = args.get("enabled")
        if not isinstance(enabled, bool):
            return f"args.enabled must be true or false, got {enabled!r}"
        self.set_lockstep(enabled, args.get("period_s"))
        return ""

    def set_lockstep(self, enabled: bool, period_s: float | None = None) -> None:
        """Switch clocks; entering lockstep publishes one sample and waits for commands."""
        steps = self._steps_for(period_s) if period_s is not None else None
        with self._cond:
            if steps is not None:
                self._period_steps = steps
            self._lockstep = bool(enabled)
            self._paused = False
            self._restart_clock()

    def _steps_for(self, period_s: Any) -> int:
        dt = self._sim.dt_s
        period = _number(period_s, "period_s", dt, 10.0)
        return max(1, int(round(period / dt)))

    # ------------------------------------------------------------------ sim thread
    def _run(self) -> None:
        _set_timer_slack_ns(1)
        while True:
            with self._cond:
                if self._stop:
                    return
                try:
                    out = self._lockstep_cycle() if self._lockstep else self._realtime_cycle()
                except Exception as err:  # a numerical fault must not kill the process
                    self._fault = f"{type(err).__name__}: {err}"
                    out = []
            self._publish(out)
            if not self._lockstep:
                self._wait_realtime()

    def _sample(self) -> tuple[Telemetry, GroundTruth]:
        seq = self._seq
        self._seq += 1
        return self._sim.telemetry(seq), self._sim.truth(seq)

    def _drain_commands(self) -> None:
        while self._queue:
            cmd, _source = self._queue.popleft()
            self._sim.command(cmd.commands, cmd.armed)

    def _lockstep_cycle(self) -> list[tuple[Telemetry, GroundTruth]]:
        if self._publish_now:
            self._publish_now = False
            return [self._sample()]
        if self._fault or not self._queue:
            self._cond.wait(0.1)
            return []
        cmd, _source = self._queue.popleft()
        self._sim.command(cmd.commands, cmd.armed)
        self._sim.run(self._period_steps)
        return [self._sample()]

    def _realtime_cycle(self) -> list[tuple[Telemetry, GroundTruth]]:
        out = []
        if self._publish_now:
            self._publish_now = False
            out.append(self._sample())
        if self._paused or self._fault:
            self._queue.clear()
            return out
        sim = self._sim
        due = int((self._clock() - self._wall0) / sim.dt_s)
        if due - sim.step_index > MAX_BEHIND_S / sim.dt_s:
            self._counters["rebased"] += 1
            self._wall0 = self._clock() - sim.time_s
            due = sim.step_index
        while sim.step_index < due:
            if sim.step():
                out.append(self._sample())
        self._drain_commands()
        return out

    def _wait_realtime(self) -> None:
        with self._cond:
            if self._stop or self._queue or self._publish_now:
                return
            if self._paused or self._fault:
                self._cond.wait(0.1)
                return
            deadline = self._wall0 + self._sim.next_output_step() * self._sim.dt_s
            remaining = deadline - self._clock()
            if remaining > 0.0:
                self._cond.wait(remaining)

    def _publish(self, out: list[tuple[Telemetry, GroundTruth]]) -> None:
        for telemetry, truth in out:
            self._latency.published(telemetry.seq, time.perf_counter_ns())
            if self._zenoh is not None:
                self._zenoh.publish(telemetry, truth)
            for callback in list(self._listeners):
                try:
                    callback(telemetry, truth)
                except Exception:
                    self._counters["listener_errors"] += 1
            self._counters["published"] += 1


def _number(value: Any, name: str, lo: float, hi: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not lo <= value <= hi:
        raise ValueError(f"{name} must be a number in [{lo}, {hi}], got {value!r}")
    return float(value)
