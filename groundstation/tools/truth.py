"""The simulator's ground truth over zenoh, for scoring a run (never for control)."""

from __future__ import annotations

import math
import threading
from typing import Any

from drivers import wire


class TruthTracker:
    """The simulator's true depth by sample seq, from its ``truth`` key.

    The simulator publishes the truth of a step just after its telemetry (same
    seq); ``__call__(seq)`` waits briefly for it.
    """

    def __init__(self, session: Any, vehicle_id: str, keep: int = 256, wait_s: float = 0.5) -> None:
        self._depth_by_seq: dict[int, float] = {}
        self._keep, self._wait_s = keep, wait_s
        self._cond = threading.Condition()
        self.rejected = 0
        self._sub = session.declare_subscriber(wire.key(vehicle_id, wire.TRUTH), self._on_truth)

    def _on_truth(self, sample: Any) -> None:
        try:
            truth = wire.decode_truth(sample.payload.to_bytes())
        except wire.WireError:
            self.rejected += 1
            return
        with self._cond:
            self._depth_by_seq[truth.seq] = truth.eta[2]
            if len(self._depth_by_seq) > self._keep:
                del self._depth_by_seq[min(self._depth_by_seq)]
            self._cond.notify_all()

    def __call__(self, seq: int) -> float:
        """True depth of sample ``seq``, m (NaN if it never came)."""
        with self._cond:
            self._cond.wait_for(lambda: seq in self._depth_by_seq, self._wait_s)
            return self._depth_by_seq.get(seq, math.nan)

    def close(self) -> None:
        self._sub.undeclare()
