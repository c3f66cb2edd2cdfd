"""The operator's commands to the control loop: one handler per command of ``wire.LOOP_COMMANDS``.

Each handler checks its arguments, changes the loop's modes through the loop's
own operations (``Operable``) and returns ``(accepted, reason)``, which the
operator port sends back as the reply. A handler that raises ValueError,
KeyError or TypeError on bad arguments is answered "bad request: ...".
Handlers run on the loop's thread, between ticks, so they never race a tick.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Mapping
from typing import Any, Protocol

from groundstation.control.depth_fusion import PoseEstimator
from groundstation.control.reference import ReferencePlayer, TrajectoryError, parse_trajectory
from groundstation.core.types import Telemetry
from groundstation.runtime.safety import SafetyMonitor, SafetyState, Transition

MAX_NUDGE_M = 1.0
"""Largest set-point nudge accepted in one command, m."""


class Operable(Protocol):
    """What the handlers may touch: the loop's modes and the operations that change them."""

    safety: SafetyMonitor
    reference: ReferencePlayer
    estimator: PoseEstimator
    controller_name: str
    alarm: dict[str, Any] | None
    stop_requested: threading.Event

    @property
    def controllers(self) -> tuple[str, ...]: ...

    def latest_telemetry(self) -> Telemetry | None: ...

    def problem(self, telemetry: Telemetry | None, now_s: float) -> str | None: ...

    def note(self, tr: Transition | None) -> None: ...

    def raise_alarm(self, text: str) -> None: ...

    def engage(self, bumpless: bool) -> None: ...

    def use_controller(self, name: str, gains: Mapping[str, Any] | None) -> None: ...

    def active_gains(self) -> dict[str, Any]: ...


Result = tuple[bool, str]
Handler = Callable[[Operable, dict[str, Any], float], Result]


def handle(loop: Operable, cmd: str, args: dict[str, Any], now_s: float) -> Result:
    """Apply one operator request; returns (accepted, reason)."""
    handler = HANDLERS.get(cmd)
    if handler is None:
        return False, f"unknown command {cmd!r}"
    try:
        return handler(loop, args, now_s)
    except (ValueError, KeyError, TypeError) as err:
        return False, f"bad request: {err}"


def arm(loop: Operable, args: dict[str, Any], now_s: float) -> Result:
    """Arm on fresh, valid telemetry; a fresh engagement of the controller."""
    ok, reason, tr = loop.safety.request_arm(loop.problem(loop.latest_telemetry(), now_s))
    if tr is not None:
        loop.note(tr)
        loop.engage(bumpless=False)
    return ok, reason


def disarm(loop: Operable, args: dict[str, Any], now_s: float) -> Result:
    loop.note(loop.safety.disarm())
    loop.reference.halt()
    return True, "disarmed"


def estop(loop: Operable, args: dict[str, Any], now_s: float) -> Result:
    loop.note(loop.safety.disarm("E-STOP"))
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
    spec = str(args["trajectory"])
    try:
        trajectory = parse_trajectory(spec)
    except (TrajectoryError, OSError) as err:
        return False, str(err)
    loop.reference.load(spec, trajectory)
    return True, f"trajectory {spec} loaded (start it to run)"


def start_trajectory(loop: Operable, args: dict[str, Any], now_s: float) -> Result:
    if loop.safety.state != SafetyState.ARMED:
        return False, f"cannot start the trajectory while {loop.safety.state.value}"
    loop.reference.start()
    return True, f"trajectory {loop.reference.spec} started"


def stop_trajectory(loop: Operable, args: dict[str, Any], now_s: float) -> Result:
    return True, f"holding {loop.reference.stop():.3f} m"


def hold(loop: Operable, args: dict[str, Any], now_s: float) -> Result:
    depth = float(args.get("depth_m", loop.estimator.depth.depth_m))
    if not math.isfinite(depth):
        return False, "no depth estimate to hold"
    loop.reference.hold(depth)
    return True, f"holding {depth:.3f} m"


def nudge(loop: Operable, args: dict[str, Any], now_s: float) -> Result:
    delta = float(args["delta_m"])
    if not math.isfinite(delta) or abs(delta) > MAX_NUDGE_M:
        return False, f"nudge {delta} m refused (|delta| <= {MAX_NUDGE_M:g} m)"
    return hold(loop, {"depth_m": loop.reference.set_point_m + delta}, now_s)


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


HANDLERS: dict[str, Handler] = {
    "arm": arm, "disarm": disarm, "estop": estop, "set_controller": set_controller, "set_gains": set_gains,
    "set_reference": set_reference, "start_trajectory": start_trajectory, "stop_trajectory": stop_trajectory,
    "hold": hold, "nudge": nudge, "ack_alarm": ack_alarm, "shutdown": shutdown, "status": status,
}
"""Every command the loop answers, by its wire name."""
