"""The operator's commands to the control loop: one handler per command of ``wire.LOOP_COMMANDS``.

Protocol (zenoh request/reply on ``auv/<id>/loop/command``; any client speaks it, the
TUI's ``LoopClient`` is one): the request payload is JSON
``{"v": 1, "cmd": CMD, "args": {...}, "client": ID, "name": NAME}`` (``drivers.zenoh.wire``;
the arguments of each CMD are listed at ``wire.LOOP_COMMANDS``). ``client`` is a random
secret per client, ``name`` the operator shown to others (``user@host``); both are
optional, a request without them counts as the anonymous client "". Exactly one reply,
``{"v": 1, "ok": bool, "reason": str}``, answers every request, malformed ones too
(``ok`` false, with the reason). One client at a time is in control
(``runtime.control_lease``): ``take_control`` (``{"force": true}`` asks the holder to
hand over), ``answer_takeover`` (``{"allow": bool}``, the holder's answer),
``release_control``; ``status`` and ``estop`` are obeyed from anyone. The status on
``auv/<id>/loop/status`` says who is in control and who asks (``control``).

Each handler checks its arguments, changes the loop's modes through the loop's
own operations (``Operable``) and returns ``(accepted, reason)``, which the
operator port sends back as the reply. A handler that raises ValueError,
KeyError or TypeError on bad arguments is answered "bad request: ...".
Handlers run on the loop's thread, between ticks, so they never race a tick; they
must be cheap (bounded work): what is slow, reading and parsing a trajectory file,
runs in ``loading.TrajectoryLoader``'s worker process and is swapped in by ``use_reference``.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Mapping
from typing import Any, Protocol

from groundstation.control import pilot
from groundstation.control.estimation.pose_estimator import PoseEstimator
from groundstation.control.reference.player import ReferencePlayer
from groundstation.core.frames import ssa
from groundstation.core.types import AXES, AxisSet, Telemetry, parse_axes
from groundstation.runtime.control_lease import Client, ControlLease
from groundstation.runtime.loading import LoadedTrajectory, TrajectoryLoader
from groundstation.runtime.safety import SafetyMonitor, SafetyState, Transition

MAX_NUDGE_M = 1.0
"""Largest set-point nudge accepted in one command, m."""

MAX_NUDGE_RAD = math.radians(45.0)
"""Largest angle nudge accepted in one command, rad."""


class Operable(Protocol):
    """What the handlers may touch: the loop's modes and the operations that change them."""

    safety: SafetyMonitor
    reference: ReferencePlayer
    loader: TrajectoryLoader
    lease: ControlLease
    estimator: PoseEstimator
    controller_name: str
    axes: AxisSet
    alarm: dict[str, Any] | None
    stop_requested: threading.Event
    cfg: Any

    @property
    def controllers(self) -> tuple[str, ...]: ...

    def latest_telemetry(self) -> Telemetry | None: ...

    def problem(self, telemetry: Telemetry | None, now_s: float) -> str | None: ...

    def readiness(self, telemetry: Telemetry | None) -> str | None: ...

    def note(self, tr: Transition | None, now_s: float) -> None: ...

    def raise_alarm(self, text: str) -> None: ...

    def engage(self, now_s: float) -> None: ...

    def use_controller(self, name: str, gains: Mapping[str, Any] | None) -> None: ...

    def active_gains(self) -> dict[str, Any]: ...

    def use_axes(self, axes: AxisSet) -> None: ...

    def set_pilot(self, sticks: pilot.Sticks, now_s: float, timeout_s: float | None) -> None: ...


Result = tuple[bool, str]
Handler = Callable[[Operable, dict[str, Any], float], Result]


def handle(loop: Operable, cmd: str, args: dict[str, Any], now_s: float, client: Client | None = None) -> Result:
    """Apply one operator request from ``client`` (None: inside this process, no lease applies);
    returns (accepted, reason). A watcher's command is refused with the holder's name."""
    if cmd in ("take_control", "release_control", "answer_takeover") and client is not None:
        if cmd == "release_control":
            return loop.lease.release(client, now_s)
        if cmd == "answer_takeover":
            return loop.lease.answer(client, args.get("allow") is True, now_s)
        return loop.lease.take(client, args.get("force") is True, now_s)
    handler = HANDLERS.get(cmd)
    if handler is None:
        return False, f"unknown command {cmd!r}"
    if client is not None:
        refusal = loop.lease.check(client, cmd, now_s)
        if refusal is not None:
            return False, refusal
    try:
        return handler(loop, args, now_s)
    except (ValueError, KeyError, TypeError, OverflowError) as err:
        return False, f"bad request: {err}"
    except Exception as err:  # a defect in a handler must not end the loop: refuse, with the reason
        return False, f"internal error ({type(err).__name__}: {err}); the request changed nothing it reached"


def arm(loop: Operable, args: dict[str, Any], now_s: float) -> Result:
    """Arm on fresh, valid telemetry; a fresh engagement of the controller. While what a dive
    needs is not ready (``loop.readiness``: the vehicle's own arming, its EKF, the depth estimate)
    the request is accepted and deferred, its reason saying what it waits for; the loop arms when
    it is ready, or says why it did not (``safety.SafetyMonitor``)."""
    telemetry = loop.latest_telemetry()
    problem = loop.problem(telemetry, now_s)
    not_ready = loop.readiness(telemetry) if problem is None else None
    ok, reason, tr = loop.safety.request_arm(problem, not_ready, now_s)
    if tr is not None:
        loop.note(tr, now_s)
        loop.engage(now_s)
    return ok, reason


def disarm(loop: Operable, args: dict[str, Any], now_s: float) -> Result:
    loop.note(loop.safety.disarm(), now_s)
    loop.reference.halt()
    return True, "disarmed"


def estop(loop: Operable, args: dict[str, Any], now_s: float) -> Result:
    loop.note(loop.safety.disarm("E-STOP"), now_s)
    loop.reference.halt()
    loop.raise_alarm("E-STOP: thrust zero, disarmed")
    return True, "e-stop: thrust zero, disarmed"


def set_controller(loop: Operable, args: dict[str, Any], now_s: float) -> Result:
    name = str(args["name"])
    if name not in loop.controllers:
        return False, f"unknown controller {name!r}; choose from {', '.join(loop.controllers)}"
    if name == loop.controller_name:
        return True, f"already {name}"
    loop.use_controller(name, None)
    return True, f"switched to {name}"


def set_gains(loop: Operable, args: dict[str, Any], now_s: float) -> Result:
    """New gains for the active controller, on top of its current ones (earlier edits are kept)."""
    gains = {str(k): v for k, v in dict(args["gains"]).items()}
    loop.use_controller(loop.controller_name, {**loop.active_gains(), **gains})
    return True, f"gains set: {', '.join(f'{k}={v}' for k, v in gains.items())}"


def set_reference(loop: Operable, args: dict[str, Any], now_s: float) -> Result:
    """Load a trajectory: parsed off the loop thread (``loading.TrajectoryLoader``), swapped in
    by ``use_reference`` at a later tick. A request through the operator port is answered
    then; a direct call is answered now ("loading") and its outcome goes to the tick's events."""
    spec = str(args["trajectory"])
    loop.loader.submit(None, spec)
    return True, f"loading trajectory {spec}"


def use_reference(loop: Operable, done: LoadedTrajectory) -> Result:
    """Swap in a trajectory the loader finished (on the loop thread; cheap).

    Loading never moves the set-point: a running trajectory stops first and its pose is
    held, a hold keeps its pose; ``start_trajectory`` plays the new one.
    """
    if done.trajectory is None:
        return False, done.error
    if loop.reference.running:
        loop.reference.stop()
    loop.reference.load(done.spec, done.trajectory)
    return True, f"trajectory {done.spec} loaded (start it to run); holding {loop.reference.set_point_m:.3f} m"


def start_trajectory(loop: Operable, args: dict[str, Any], now_s: float) -> Result:
    if loop.safety.state != SafetyState.ARMED:
        return False, f"cannot start the trajectory while {loop.safety.state.value}"
    loop.reference.start(loop.estimator.measurement().eta)
    return True, f"trajectory {loop.reference.spec} started"


def stop_trajectory(loop: Operable, args: dict[str, Any], now_s: float) -> Result:
    return True, f"holding {loop.reference.stop():.3f} m"


def hold(loop: Operable, args: dict[str, Any], now_s: float) -> Result:
    """Hold a depth (``depth_m``), or the pose measured now (no arguments): hold-current-pose. A new
    depth is reached along the shaped reference from where it is (``control.reference.player``)."""
    if "depth_m" in args:
        depth = float(args["depth_m"])
        if not math.isfinite(depth):
            return False, "no depth to hold"
        loop.reference.hold(depth)
        return True, f"holding {depth:.3f} m"
    pose = loop.estimator.measurement().eta
    if not math.isfinite(pose[2]):
        return False, "no depth estimate to hold"
    loop.reference.hold_pose(pose, f"hold:{pose[2]:.3f}")
    return True, f"holding {pose[2]:.3f} m, heading {_deg(pose[5])}"


def _deg(angle_rad: float) -> str:
    return f"{math.degrees(ssa(angle_rad)):.0f} deg" if math.isfinite(angle_rad) else "-"


def nudge(loop: Operable, args: dict[str, Any], now_s: float) -> Result:
    """Move one axis of the set-point: ``delta_m`` (depth), or ``axis`` with ``delta_deg`` / ``delta`` (SI)."""
    axis = str(args.get("axis", "z"))
    if axis not in AXES:
        return False, f"unknown axis {axis!r}; expected one of {', '.join(AXES)}"
    i = AXES.index(axis)
    if "delta_deg" in args and i >= 3:
        delta = math.radians(float(args["delta_deg"]))
    else:
        delta = float(args["delta_m"] if "delta_m" in args else args["delta"])
    bound = MAX_NUDGE_M if i < 3 else MAX_NUDGE_RAD
    if not math.isfinite(delta) or abs(delta) > bound:
        unit = "m" if i < 3 else "rad"
        return False, f"nudge {delta:g} {unit} refused (|delta| <= {bound:g} {unit})"
    if axis not in loop.axes and axis != "z":
        return False, f"{axis} is not under closed-loop control (axes {','.join(loop.axes)}); use pilot input"
    value = loop.reference.nudge(i, delta)
    if i < 3:
        return True, f"holding {value:.3f} m" if axis == "z" else f"holding {axis} {value:.3f} m"
    return True, f"holding {axis} {_deg(value)}"


def set_axes(loop: Operable, args: dict[str, Any], now_s: float) -> Result:
    """Close the loop on another axis set (bumpless); "all" needs a position fix."""
    axes = parse_axes(str(args["axes"]))
    if axes == loop.axes:
        return True, f"already {','.join(axes)}"
    try:
        loop.use_axes(axes)
    except ValueError as err:
        return False, f"axes {','.join(axes)} refused: {err}"
    return True, f"axes {','.join(axes)}"


def pilot_input(loop: Operable, args: dict[str, Any], now_s: float) -> Result:
    """Pilot sticks (surge, sway, heave, yaw in [-1, 1]) until the dead-man timeout."""
    sticks = pilot.parse_sticks(args)
    timeout = args.get("timeout_s")
    if timeout is not None and not (isinstance(timeout, int | float) and 0.0 < float(timeout) <= 5.0):
        return False, f"pilot timeout_s must be in (0, 5] s, got {timeout!r}"
    loop.set_pilot(sticks, now_s, None if timeout is None else float(timeout))
    closed = [k for k, a in (("surge", "x"), ("sway", "y"), ("yaw", "yaw")) if a in loop.axes] + ["heave"]
    return (
        True,
        f"pilot {sticks.surge:+.2f} {sticks.sway:+.2f} {sticks.heave:+.2f} {sticks.yaw:+.2f} "
        f"(set-point moves on {', '.join(closed)})",
    )


def ack_alarm(loop: Operable, args: dict[str, Any], now_s: float) -> Result:
    if loop.alarm is None:
        return True, "no alarm"
    loop.alarm = None
    return True, "alarm acknowledged"


def shutdown(loop: Operable, args: dict[str, Any], now_s: float) -> Result:
    loop.stop_requested.set()
    return True, "loop stopping"


def status(loop: Operable, args: dict[str, Any], now_s: float) -> Result:
    return True, loop.safety.state.value


def _lease_command(loop: Operable, args: dict[str, Any], now_s: float) -> Result:
    """``take_control`` / ``answer_takeover`` / ``release_control`` without a client (``handle`` answers
    them with one)."""
    return False, "control commands need a client id (LoopClient sends one)"


HANDLERS: dict[str, Handler] = {
    "arm": arm,
    "disarm": disarm,
    "estop": estop,
    "set_controller": set_controller,
    "set_gains": set_gains,
    "set_reference": set_reference,
    "start_trajectory": start_trajectory,
    "stop_trajectory": stop_trajectory,
    "hold": hold,
    "nudge": nudge,
    "ack_alarm": ack_alarm,
    "shutdown": shutdown,
    "status": status,
    "set_axes": set_axes,
    "pilot": pilot_input,
    "take_control": _lease_command,
    "answer_takeover": _lease_command,
    "release_control": _lease_command,
}
"""Every command the loop answers, by its wire name."""
