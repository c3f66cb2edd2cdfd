"""``GroundStation``: script a running control loop (and its simulator) in a few lines.

Typed, blocking calls on top of ``LoopClient``: every operator command is a
method that returns the loop's answer or raises ``CommandRefused`` with its
reason; the status is a ``LoopStatus``; ``wait_until`` blocks until a condition
holds on the status stream. One zenoh session (client side, loopback by
default) reaches the loop and, when ``sim_connect`` is given or the loop's
session routes to it, the simulator's admin requests (``sim``).

    from groundstation.client import GroundStation

    with GroundStation.connect("rov1", "tcp/127.0.0.1:7448") as gs:
        gs.hold(depth_m=0.3)
        gs.arm()
        s = gs.wait_until(lambda s: s.armed and abs(s.error_m) < 0.01, timeout_s=30)
        gs.set_controller("pd")
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from drivers.zenoh.session import DEFAULT_LOOP_ENDPOINT
from groundstation.client.loop import LoopClient
from groundstation.client.sim import SimulatorClient
from groundstation.client.status import LoopStatus


class CommandRefused(RuntimeError):
    """The loop refused an operator command (or did not answer); ``reason`` says why."""

    def __init__(self, cmd: str, reason: str) -> None:
        super().__init__(f"{cmd}: {reason}")
        self.cmd, self.reason = cmd, reason


class GroundStation:
    """A scripting client of one control loop.

    Args:
        vehicle_id: the loop's ``--id``.
        connect: the loop's zenoh endpoint(s) (its ``--listen``; default ``tcp/127.0.0.1:7448``).
        sim_connect: the simulator's endpoint(s), for ``sim`` (default: none, reached through ``connect``).
        request_timeout_s: how long a command waits for the loop's answer, s.
    """

    def __init__(
        self,
        vehicle_id: str = "rov1",
        connect: str | Sequence[str] = DEFAULT_LOOP_ENDPOINT,
        sim_connect: str | Sequence[str] = (),
        request_timeout_s: float = 5.0,
    ) -> None:
        loop = [connect] if isinstance(connect, str) else list(connect)
        sim = [sim_connect] if isinstance(sim_connect, str) else list(sim_connect)
        self.client = LoopClient(vehicle_id, loop + sim, request_timeout_s=request_timeout_s)
        self.vehicle_id = vehicle_id
        self._sim: SimulatorClient | None = None

    @classmethod
    def connect(
        cls,
        vehicle_id: str = "rov1",
        connect: str | Sequence[str] = DEFAULT_LOOP_ENDPOINT,
        sim_connect: str | Sequence[str] = (),
        timeout_s: float = 30.0,
        request_timeout_s: float = 5.0,
    ) -> GroundStation:
        """Open and wait for the loop's first status (``TimeoutError`` after ``timeout_s``)."""
        gs = cls(vehicle_id, connect, sim_connect, request_timeout_s)
        try:
            gs.open(timeout_s)
        except BaseException:
            gs.close()
            raise
        return gs

    def open(self, timeout_s: float = 30.0) -> GroundStation:
        """Open the session (retrying while the loop is not up) and wait for a first status."""
        deadline = time.monotonic() + timeout_s
        self.client.open(wait_s=timeout_s)
        if self.client.wait_status(timeout_s=max(0.0, deadline - time.monotonic())) is None:
            raise TimeoutError(
                f"no status from loop {self.vehicle_id!r} at {', '.join(self.client.connect)} within {timeout_s:g} s"
            )
        return self

    def close(self) -> None:
        """Close the session (idempotent)."""
        self.client.close()

    def __enter__(self) -> GroundStation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- status ------------------------------------------------------------------
    @property
    def status(self) -> LoopStatus:
        """The newest status (``TimeoutError`` if none has come yet: call ``open`` first)."""
        s = self.client.latest()
        if s is None:
            raise TimeoutError(f"no status from loop {self.vehicle_id!r} yet")
        return LoopStatus.of(s)

    def statuses(self, timeout_s: float = 10.0) -> Iterator[LoopStatus]:
        """Each new status as it comes (20 Hz; a slow reader skips to the newest); ends after ``timeout_s``
        without one."""
        latest = self.client.latest()
        seq = latest.get("seq", -1) if latest else -1
        while True:
            s = self.client.wait_status(timeout_s=timeout_s, after_seq=seq)
            if s is None:
                return
            seq = s.get("seq", seq)
            yield LoopStatus.of(s)

    def wait_until(self, condition: Callable[[LoopStatus], bool], timeout_s: float = 10.0) -> LoopStatus:
        """Block until ``condition(status)`` holds on a new status; returns it.

        Raises:
            TimeoutError: not within ``timeout_s`` (the message shows the last state and reason).
        """
        found = self.client.wait_status(lambda s: bool(condition(LoopStatus.of(s))), timeout_s)
        if found is None:
            last = self.client.latest()
            seen = f"last: {last.get('state')} ({last.get('reason')}) at t={last.get('t_s')}" if last else "no status"
            raise TimeoutError(f"condition not met within {timeout_s:g} s; {seen}")
        return LoopStatus.of(found)

    def wait_for(self, seconds: float) -> LoopStatus:
        """Let ``seconds`` of loop time pass (the loop's clock: lockstep runs faster than the wall's)."""
        start = self.status.t_s
        return self.wait_until(lambda s: s.t_s >= start + seconds, timeout_s=max(30.0, 10.0 * seconds))

    # ---- commands ----------------------------------------------------------------
    def command(self, cmd: str, **args: Any) -> str:
        """Any operator command (``drivers.zenoh.wire.LOOP_COMMANDS``); returns the loop's reason.

        Raises:
            CommandRefused: refused or unanswered.
        """
        ok, reason = self.client.request(cmd, **args)
        if not ok:
            raise CommandRefused(cmd, reason)
        return reason

    def arm(self) -> str:
        """Arm (refused without fresh telemetry); arming starts the loaded trajectory. While what a
        dive needs is not ready (the vehicle's own arming, its EKF, the depth estimate) the loop accepts
        and defers it, its answer saying "arming: waiting for ...": ``wait_until(lambda s: s.armed)``."""
        return self.command("arm")

    def disarm(self) -> str:
        """Disarm: zero thrust."""
        return self.command("disarm")

    def estop(self) -> str:
        """E-stop: zero thrust and disarm (always accepted)."""
        return self.command("estop")

    def set_controller(self, name: str) -> str:
        """Switch controller (bumpless): ``pd``, ``rpd``, ``pid``, ``adrc``."""
        return self.command("set_controller", name=name)

    def set_gains(self, gains: dict[str, Any] | None = None, **more: Any) -> str:
        """Set gains of the active controller: ``set_gains(kp_n_m=80)`` (others are kept)."""
        return self.command("set_gains", gains={**(gains or {}), **more})

    def set_reference(self, trajectory: str) -> str:
        """Load a reference (``paper``, ``hold:0.3``, ``PATH.csv``, ``+heading:T=DEG,...``); ``start_trajectory``
        runs it."""
        return self.command("set_reference", trajectory=trajectory)

    def start_trajectory(self) -> str:
        """Run the loaded reference from t = 0 (armed only)."""
        return self.command("start_trajectory")

    def stop_trajectory(self) -> str:
        """Stop the reference where it is and hold."""
        return self.command("stop_trajectory")

    def hold(self, depth_m: float | None = None) -> str:
        """Hold ``depth_m``, or the pose measured now. The loop reaches a new depth along its shaped
        reference (the vehicle's speed, acceleration and jerk limits: ``docs/depth-changes.md``), from
        where its reference is, so the answer comes at once and the vehicle arrives seconds later:
        ``wait_until(lambda s: abs(s.error_m) < 0.01)`` waits for it."""
        return self.command("hold", depth_m=depth_m) if depth_m is not None else self.command("hold")

    def nudge(self, axis: str = "z", delta: float = 0.0) -> str:
        """Move one axis's set-point by ``delta`` (m or rad)."""
        return self.command("nudge", axis=axis, delta=delta)

    def set_axes(self, axes: str) -> str:
        """Close the loop on ``z``, ``z,yaw``, ``z,roll,pitch,yaw`` or ``all`` (bumpless)."""
        return self.command("set_axes", axes=axes)

    def pilot(self, timeout_s: float = 0.5, **sticks: float) -> str:
        """Pilot sticks in [-1, 1] (``surge``, ``sway``, ``heave``, ``yaw``), zero after ``timeout_s``."""
        return self.command("pilot", timeout_s=timeout_s, **sticks)

    def ack_alarm(self) -> str:
        """Acknowledge the alarm banner."""
        return self.command("ack_alarm")

    def shutdown(self) -> str:
        """Stop the control loop process."""
        return self.command("shutdown")

    # ---- the simulator ------------------------------------------------------------
    @property
    def sim(self) -> SimulatorClient:
        """The simulated vehicle's admin requests (reset, scenario, seed, pause, resume, status)."""
        session = self.client.session
        if session is None:
            raise RuntimeError("not connected: open() first")
        if self._sim is None or self._sim.session is not session:
            self._sim = SimulatorClient(session, self.vehicle_id)
        return self._sim
