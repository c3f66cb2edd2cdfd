"""The record of one control tick: everything that went in, what each stage made of it, what went out.

``ControlLoop.tick`` returns one ``TickRecord``; the recorder writes it as a
CSV row and the status is built from it, so neither reads the loop's insides.
It is immutable: a record says what happened at that tick, never what the
loop's state became later. Units SI, NED (z depth, positive down).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from groundstation.control.allocation import AllocationResult
from groundstation.control.interface import IDLE, ZERO6, AxisTerms, ControlOutput, PoseMeasurement, delivered_heave_n
from groundstation.control.pilot import NONE, PilotSplit
from groundstation.core.types import HEAVE_ONLY, AxisSet, PoseReference, Telemetry, ThrusterCommand


@dataclass(frozen=True, slots=True)
class TickRecord:
    """One control tick, stage by stage (link -> safety -> estimate -> reference -> control ->
    allocation -> link).

    Attributes:
        tick: tick number since the loop started.
        t_s: loop time of the tick, s (tick * period).
        late_us: how late the tick started against its deadline, us (0 in lockstep).
        telemetry: the newest telemetry the tick was given (None: nothing usable arrived).
        telemetry_age_s: local time since that sample arrived, s (NaN without one).
        truth_depth_m: the simulator's true depth of that sample (scoring only), m, or NaN.
        state, reason: the safety state after this tick's checks, and why.
        controller: the active controller's name.
        estimate: the state estimate the controller saw (pose and its rate; NaN without a source).
        reference: the pose reference of this tick (the last one used when not armed).
        control: the controller's output, or None when it did not run (not ARMED).
        wrench_cmd_body: the body wrench [X, Y, Z, K, M, N] sent to the allocation, N / N m: the
            controller's plus the bumpless offset and the pilot's share, or the failsafe action's;
            zeros when thrust was off.
        allocation: the allocation of the commanded wrench, or None when thrust was off.
        heave_force_alloc_n: earth heave force the allocation delivers, N.
        command: the thruster command sent.
        events: safety transitions and operator commands of this tick, in order.
        axes: the axes under closed-loop control.
        pilot: the pilot's share: open-loop body wrench on the free axes, set-point rates on
            the closed-loop ones (zero when no stick is off centre).
        truth_pose: the simulator's true pose of that sample (scoring only), or NaN.
    """

    tick: int
    t_s: float
    late_us: float
    telemetry: Telemetry | None
    telemetry_age_s: float
    truth_depth_m: float
    state: str
    reason: str
    controller: str
    estimate: PoseMeasurement
    reference: PoseReference
    control: ControlOutput | None
    wrench_cmd_body: tuple[float, ...]
    allocation: AllocationResult | None
    heave_force_alloc_n: float
    command: ThrusterCommand
    events: tuple[str, ...]
    axes: AxisSet = HEAVE_ONLY
    pilot: PilotSplit = NONE
    truth_pose: tuple[float, ...] = (math.nan,) * 6

    @property
    def heave_force_cmd_n(self) -> float:
        """Earth heave force of the commanded wrench, e_z^T R f, N (positive down; 0 with thrust off)."""
        if self.allocation is None:
            return 0.0
        eta = self.estimate.eta
        return delivered_heave_n(self.wrench_cmd_body, eta[3], eta[4])

    @property
    def thrust_on(self) -> bool:
        """The thrusters were driven at this tick (ARMED, or a FAILSAFE that surfaces)."""
        return self.allocation is not None

    @property
    def heave(self) -> AxisTerms:
        """The controller's heave terms (``IDLE`` when it did not run)."""
        return self.control.heave if self.control is not None else IDLE

    @property
    def k_hat(self) -> float:
        """K_hat of the controller's step (0 when it did not run)."""
        return self.control.k_hat if self.control is not None else 0.0

    def axis(self, name: str) -> AxisTerms:
        """The controller's terms on axis ``name`` (``IDLE`` when it did not run or does not drive it)."""
        return self.control.axis(name) if self.control is not None else IDLE

    @property
    def shortfall(self) -> tuple[float, ...]:
        """Commanded minus delivered body wrench per axis [X, Y, Z, K, M, N] (zeros without thrust)."""
        return self.allocation.shortfall if self.allocation is not None else (0.0,) * 6

    @property
    def saturated(self) -> bool:
        """The allocation could not deliver the commanded wrench."""
        return self.allocation is not None and self.allocation.saturated


class TickSink(Protocol):
    """Where tick records go (the run log: ``recorder.Recorder``; tests keep them in memory)."""

    def write_tick(self, r: TickRecord) -> None: ...


def before_first_tick(controller: str, n_thrusters: int, reason: str) -> TickRecord:
    """The record the status shows before the loop has ticked."""
    return TickRecord(
        tick=0,
        t_s=0.0,
        late_us=0.0,
        telemetry=None,
        telemetry_age_s=math.nan,
        truth_depth_m=math.nan,
        state="DISARMED",
        reason=reason,
        controller=controller,
        estimate=PoseMeasurement.heave(math.nan, math.nan),
        reference=PoseReference.hold(ZERO6),
        control=None,
        wrench_cmd_body=ZERO6,
        allocation=None,
        heave_force_alloc_n=0.0,
        command=ThrusterCommand(-1, (0.0,) * n_thrusters),
        events=(),
    )
