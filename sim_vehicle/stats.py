"""Counters the simulator reports in its status: rejects by reason, telemetry-to-command latency.

Both are thread-safe: zenoh callbacks, the MAVLink face and the sim thread
update them concurrently.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict, deque

from drivers.zenoh.wire import MAX_ABS_COMMAND
from groundstation.core.percentiles import percentiles
from groundstation.core.types import ThrusterCommand

_CATEGORIES = (
    ("checksum", ("checksum",)),
    ("truncated", ("truncated",)),
    ("bad_magic", ("magic",)),
    ("wrong_version", ("version",)),
    ("wrong_kind", ("kind",)),
    ("non_finite", ("non-finite",)),
    ("out_of_range", ("out of range",)),
    ("wrong_length", ("bytes",)),
    ("thruster_count", ("thruster",)),
)


def reject_category(reason: str) -> str:
    """A stable short name for a decoder's reason text (``"other"`` if unknown)."""
    text = reason.lower()
    for name, words in _CATEGORIES:
        if any(w in text for w in words):
            return name
    return "other"


def check_command(command: ThrusterCommand, n_thrusters: int) -> str:
    """Why an in-process command is invalid ("" if it is valid); the rules of ``wire.decode_command``."""
    values = command.commands
    if len(values) != n_thrusters:
        return f"{len(values)} thruster commands for a vehicle with {n_thrusters}"
    for v in values:
        if not isinstance(v, int | float) or not math.isfinite(v):
            return f"commands: non-finite value {v!r}"
        if abs(v) > MAX_ABS_COMMAND:
            return f"commands: {v} out of range (|x| <= {MAX_ABS_COMMAND})"
    return ""


class RejectCounter:
    """Rejected messages counted as ``"<source>:<category>"`` plus the last reason text."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._counts: dict[str, int] = {}
        self.last_reason = ""

    def add(self, source: str, reason: str) -> None:
        """Count one rejected message."""
        key = f"{source}:{reject_category(reason)}"
        with self._lock:
            self._counts[key] = self._counts.get(key, 0) + 1
            self.last_reason = f"{source}: {reason}"

    def total(self) -> int:
        """All rejects so far."""
        with self._lock:
            return sum(self._counts.values())

    def snapshot(self) -> dict[str, int]:
        """A copy of the counts by ``source:category``."""
        with self._lock:
            return dict(self._counts)


class LatencyStats:
    """Time from publishing telemetry seq N to receiving a command with ``telemetry_seq == N``.

    Args:
        window: number of latency samples kept for the percentiles.
        remember: number of recent publication times kept for matching.
    """

    def __init__(self, window: int = 2000, remember: int = 512) -> None:
        self._lock = threading.Lock()
        self._published: OrderedDict[int, int] = OrderedDict()
        self._remember = remember
        self._samples: deque[float] = deque(maxlen=window)

    def published(self, seq: int, now_ns: int) -> None:
        """Record the publication time of telemetry ``seq`` (call before sending it)."""
        with self._lock:
            self._published[seq] = now_ns
            while len(self._published) > self._remember:
                self._published.popitem(last=False)

    def command(self, telemetry_seq: int, now_ns: int) -> None:
        """Match a command to its telemetry; the first command per sample counts."""
        with self._lock:
            sent = self._published.pop(telemetry_seq, None)
            if sent is not None:
                self._samples.append((now_ns - sent) / 1000.0)

    def summary(self) -> dict[str, float]:
        """``{"p50", "p99", "max", "n"}`` in microseconds (NaN-free: zeros when empty)."""
        with self._lock:
            data = list(self._samples)
        if not data:
            return {"p50": 0.0, "p99": 0.0, "max": 0.0, "n": 0}
        p50, p99 = percentiles(data, 50, 99)
        return {"p50": p50, "p99": p99, "max": max(data), "n": len(data)}
