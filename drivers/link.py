"""The one small interface every vehicle link implements (zenoh, MAVLink).

The control loop sees only this protocol. Implementations receive in the
background (a zenoh callback or a receive thread) and keep the newest valid
sample; nothing here may block the loop except ``wait_newer``, which the loop
uses only in lockstep with a simulator.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from typing import Protocol, runtime_checkable

from groundstation.core.types import LinkStats, Telemetry, ThrusterCommand


class LinkError(RuntimeError):
    """A link could not be opened or used (bad URL, socket error, no vehicle)."""


@runtime_checkable
class VehicleLink(Protocol):
    """Ground-station side of a vehicle link."""

    @property
    def n_thrusters(self) -> int | None:
        """Thruster count the vehicle reported, or None if unknown yet."""
        ...

    @property
    def connected(self) -> bool:
        """The vehicle is seen alive now (cheap: the loop asks every tick)."""
        ...

    def latest(self) -> Telemetry | None:
        """Newest accepted telemetry sample, or None if none yet. Never blocks."""
        ...

    def wait_newer(self, seq: int, timeout_s: float) -> Telemetry | None:
        """Block until a sample whose seq differs from ``seq`` arrives (lockstep use).

        Returns the sample, or None on timeout.
        """
        ...

    def send(self, command: ThrusterCommand) -> None:
        """Send normalised thruster commands. Never blocks on the network."""
        ...

    def request_arm(self, armed: bool, timeout_s: float = 2.0) -> tuple[bool, str]:
        """Ask the vehicle to arm or disarm its thrusters; returns (accepted, reason)."""
        ...

    def stats(self) -> LinkStats:
        """Current link health counters."""
        ...

    def close(self) -> None:
        """Release sockets, sessions and threads. Idempotent."""
        ...

    def __enter__(self) -> VehicleLink: ...

    def __exit__(self, *exc: object) -> None: ...


SampleHook = Callable[[Telemetry], None]
"""Called with each accepted sample, on the link's receiving thread."""


@runtime_checkable
class SampleHookLink(Protocol):
    """A link that can run a hook on each sample as it is received (zenoh, MAVLink; the in-process
    simulator has no receiving thread and does not): a lockstep loop then ticks where the sample
    is decoded (``groundstation.runtime.running.OnSample``)."""

    def set_sample_hook(self, hook: SampleHook | None) -> None:
        """Call ``hook(sample)`` on the receiving thread after each accepted sample (None: stop).

        The hook runs once the sample is the newest one (``latest``), outside the link's lock; it
        must not block for long (it holds up the next sample) and must not raise.
        """
        ...


def wait_for_other_sample(
    cond: threading.Condition,
    latest: Callable[[], Telemetry | None],
    seq: int,
    timeout_s: float,
    clock: Callable[[], float],
    closed: Callable[[], bool],
) -> Telemetry | None:
    """``wait_newer`` for links that keep their newest sample under ``cond``.

    Waits until ``latest()`` holds a sample whose seq differs from ``seq`` ("differs",
    not "greater": a restarted vehicle counts from 0 again). The link notifies
    ``cond`` on every new sample and on close. Returns None on timeout or close.
    """
    deadline = clock() + timeout_s
    with cond:
        while True:
            sample = latest()
            if sample is not None and sample.seq != seq:
                return sample
            remaining = deadline - clock()
            if remaining <= 0 or closed():
                return None
            cond.wait(remaining)


def arrival_rate_hz(arrivals: Sequence[float], now_s: float, max_gap_s: float = 1.0) -> float:
    """Mean sample rate over a window of arrival times (0 if the newest is older than ``max_gap_s``)."""
    if len(arrivals) < 2 or now_s - arrivals[-1] >= max_gap_s:
        return 0.0
    return (len(arrivals) - 1) / max(arrivals[-1] - arrivals[0], 1e-9)
