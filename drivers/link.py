"""The one small interface every vehicle link implements (zenoh, MAVLink).

The control loop sees only this protocol. Implementations receive in the
background (a zenoh callback or a receive thread) and keep the newest valid
sample; nothing here may block the loop except ``wait_newer``, which the loop
uses only in lockstep with a simulator.
"""

from __future__ import annotations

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

    def __enter__(self) -> "VehicleLink": ...

    def __exit__(self, *exc: object) -> None: ...
