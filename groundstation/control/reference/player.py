"""The loop's reference stage: plays a pose trajectory in control periods, or holds a pose.

Pure state and arithmetic (no clock): ``sample(dt_s)`` is called once per
armed tick and advances the trajectory's time by ``dt_s``. A trajectory is
bound to the pose found when it starts (``pose_reference.PoseTrajectory.bind``):
axes it does not profile hold that pose. When no trajectory runs, the hold pose
is the reference (eta_dot_d = eta_dd_d = 0, or the rate a pilot moves it at).

Set-point changes: ``nudge`` moves one axis of the hold by a step (a running
trajectory stops first, holding where it was), ``drift`` moves the hold at
given rates (pilot input on a closed-loop axis), ``hold_pose`` replaces it.
Angles are continuous (unwrapped); the controllers wrap the error.

Depth changes as a pilot makes them (given ``limits``: ``shaper.ShaperLimits``):
the depth reference is the trajectory's or the hold's as it is while that is
within the limits ("following"); every new depth that is not -- a hold or a
nudge to another depth, a pilot's heave stick, the first depth of a trajectory
started away from it (``START_TOLERANCE_M``), a move of a trajectory faster
than the limits (a step in a file) -- is reached along a ``shaper.DepthShaper``
plan from the reference in use, so z_d, z_dot_d and z_dd_d stay continuous
(eqs. 9, 27). Once the shaped reference comes to rest where the trajectory or
the hold is, at rest too, it follows again, exactly. A trajectory started away
from its first depth waits there (its clock does not run) until the reference
arrives. Without limits every change is a step, as the set-point is given.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from groundstation.control.reference.depth_profiles import Move
from groundstation.control.reference.pose_profiles import BoundPose, PoseTrajectory, hold_pose
from groundstation.control.reference.shaper import DepthShaper, ShaperLimits, advance
from groundstation.core.types import DepthReference, PoseReference

ZERO6 = (0.0,) * 6

START_TOLERANCE_M = 0.01
"""A trajectory started within this of its first depth (the vehicle at rest there: a sensor's
noise) starts at once, stepping to it; farther away the reference goes there first, shaped, m."""


def _finite(pose: Sequence[float], fallback: Sequence[float]) -> tuple[float, ...]:
    """``pose`` with its NaN entries (axes without a source) taken from ``fallback``."""
    return tuple(float(p) if math.isfinite(p) else float(f) for p, f in zip(pose, fallback))


def within(move: Move, limits: ShaperLimits) -> bool:
    """The move's blend stays within the limits (its rate, acceleration and jerk; ``Move.peaks``)."""
    speed, accel, jerk = move.peaks()
    return (
        speed <= limits.speed_toward(move.to_m - move.from_m)
        and accel <= limits.accel_m_s2
        and jerk <= limits.jerk_m_s3
    )


def _with_depth(ref: PoseReference, z: DepthReference) -> PoseReference:
    """``ref`` with its z entries from ``z``."""
    return PoseReference(
        (*ref.pose[:2], z.depth_m, *ref.pose[3:]),
        (*ref.rate[:2], z.depth_rate_m_s, *ref.rate[3:]),
        (*ref.accel[:2], z.depth_accel_m_s2, *ref.accel[3:]),
    )


class ReferencePlayer:
    """The loaded trajectory, whether it runs and since when, and the hold pose when it does not.

    Args:
        spec: the trajectory spec it was loaded from (shown in the status).
        trajectory: the pose trajectory.
        limits: the limits of a depth change (module docstring), or None: depth changes are steps.
    """

    __slots__ = (
        "spec",
        "trajectory",
        "bound",
        "running",
        "started",
        "time_s",
        "hold_ref",
        "last",
        "shaper",
        "following",
        "leading_in",
        "_move",
        "_drift_z",
    )

    def __init__(self, spec: str, trajectory: PoseTrajectory, limits: ShaperLimits | None = None) -> None:
        self.spec, self.trajectory = spec, trajectory
        self.bound: BoundPose | None = None
        self.running = False
        self.started = False
        self.time_s = 0.0
        self.hold_ref = PoseReference.hold(ZERO6)
        self.last = self.hold_ref
        self.shaper = DepthShaper(limits) if limits is not None else None
        self.following = True
        """The depth reference is the trajectory's or the hold's as it is (not a shaped change)."""
        self.leading_in = False
        """A started trajectory waits at its start for the shaped reference to reach its first depth."""
        self._move = -1  # the running trajectory's depth move checked last
        self._drift_z = 0.0  # the pilot's heave rate the shaper moves at, m/s

    @property
    def limits(self) -> ShaperLimits | None:
        """The limits of a depth change (None: changes are steps)."""
        return self.shaper.limits if self.shaper is not None else None

    def sample(self, dt_s: float) -> PoseReference:
        """This tick's reference: the trajectory at its time (then advanced by ``dt_s``), or the hold."""
        if self.running and self.bound is not None:
            raw = self.bound.sample(self.time_s)
            self.last = raw if self.shaper is None else self._shaped_run(raw, dt_s)
            if not self.leading_in:
                self.time_s += dt_s
        elif self.shaper is None or self.following:
            self.last = self.hold_ref
        else:
            z = self.shaper.sample(dt_s)
            self.last = _with_depth(self.hold_ref, z)
            if self.shaper.at_rest and z == self.hold_ref.depth():
                self.following = True
        return self.last

    def _shaped_run(self, raw: PoseReference, dt_s: float) -> PoseReference:
        """The running trajectory's sample with its depth shaped where it leaves the limits."""
        shaper, depth = self.shaper, self.bound.profiles[2] if self.bound is not None else None
        assert shaper is not None
        move = None
        if depth is not None and not self.leading_in:
            i = depth.move_index(self.time_s)
            if i >= 0 and self.time_s < depth.move(i).end_s:
                move = depth.move(i)
            if i != self._move:
                self._move = i
                if self.following and move is not None and not within(move, shaper.limits):
                    self.following = False  # a step in the trajectory: reach its end shaped, from here
                    shaper.go_to(move.to_m, advance(self.last.depth(), 0.0, dt_s))
        if self.following:
            return raw
        shaper.go_to(move.to_m if move is not None else raw.pose[2])
        z = shaper.sample(dt_s)
        if shaper.at_rest and z == raw.depth():
            self.following, self.leading_in = True, False
        return _with_depth(raw, z)

    def _next_depth(self) -> DepthReference:
        """The depth reference the next ``sample`` would give (what a shaped change starts from)."""
        if self.shaper is not None and not self.following:
            return self.shaper.state
        if self.running and self.bound is not None:
            return self.bound.sample(self.time_s).depth()
        return self.hold_ref.depth()

    def _shape_to(self, depth_m: float, start: DepthReference) -> None:
        """A new depth to hold, reached shaped from ``start``, the reference in use (nothing without limits)."""
        if self.shaper is None:
            return
        if self.following and start == DepthReference(depth_m):
            return
        self.shaper.go_to(depth_m, start)
        self.following, self._drift_z = False, 0.0

    def start(self, pose: Sequence[float] | None = None) -> None:
        """Play the trajectory from its beginning, its free axes holding ``pose`` (default: the hold pose).

        With limits, from a reference farther than ``START_TOLERANCE_M`` from its first depth (or
        moving) the trajectory waits at its start while the reference goes there, shaped.
        """
        start_z = self._next_depth()
        base = _finite(pose, self.hold_ref.pose) if pose is not None else self.hold_ref.pose
        self.bound = self.trajectory.bind(base)
        self.running, self.time_s, self.started, self._move, self.leading_in = True, 0.0, True, -1, False
        if self.shaper is None:
            return
        first = self.bound.sample(0.0).depth()
        at_rest = start_z.depth_rate_m_s == 0.0 and start_z.depth_accel_m_s2 == 0.0
        if at_rest and abs(first.depth_m - start_z.depth_m) <= START_TOLERANCE_M:
            self.following = True
            return
        self.shaper.go_to(first.depth_m, start_z)
        self.following, self.leading_in, self._drift_z = False, True, 0.0

    def stop(self) -> float:
        """Stop the trajectory and hold the pose it had reached; returns that depth, m.

        With limits a moving depth reference brakes (shaped) and holds where it comes to rest.
        """
        start = self._next_depth() if self.shaper is not None else None
        self.running = self.leading_in = False
        depth = self.last.pose[2]
        if self.shaper is not None and start is not None:
            if start.depth_rate_m_s != 0.0 or start.depth_accel_m_s2 != 0.0:
                self.shaper.brake(start)
                self.following, self._drift_z, depth = False, 0.0, self.shaper.stop_depth_m
            elif not self.following:
                depth = start.depth_m
        pose = list(self.last.pose)
        pose[2] = depth
        self.hold_ref = PoseReference.hold(pose)
        return depth

    def halt(self) -> None:
        """Stop the trajectory where it is, keeping the hold set-point (disarm, e-stop)."""
        self.running = self.leading_in = False

    def engage_at(self, pose: Sequence[float]) -> None:
        """Hold ``pose`` from now, at rest, as found (a fresh engagement: no change is shaped from
        the reference before it; NaN entries keep the previous hold)."""
        self.hold_ref = PoseReference.hold(_finite(pose, self.hold_ref.pose))
        if self.shaper is not None:
            self.shaper.reset(self.hold_ref.pose[2])
            self.following, self.leading_in, self._drift_z = True, False, 0.0
        if not self.running:
            self.last = self.hold_ref

    def set_hold(self, pose: Sequence[float], start: DepthReference | None = None) -> None:
        """The pose to hold when no trajectory runs (NaN entries keep the previous hold); a new depth
        is reached shaped (with limits) from ``start`` (default: the reference in use)."""
        start = self._next_depth() if start is None else start
        self.hold_ref = PoseReference.hold(_finite(pose, self.hold_ref.pose))
        self._shape_to(self.hold_ref.pose[2], start)
        if not self.running and (self.shaper is None or self.following):
            self.last = self.hold_ref

    def hold_pose(self, pose: Sequence[float], spec: str) -> None:
        """Hold ``pose`` (the trajectory stops; a hold trajectory named ``spec`` replaces it)."""
        start = self._next_depth()
        self.running = self.leading_in = False
        self.set_hold(pose, start)
        self.trajectory, self.spec = hold_pose(), spec

    def hold(self, depth_m: float) -> None:
        """Hold ``depth_m``, the other axes at the current set-point (the trajectory stops)."""
        pose = list(self.set_point)
        pose[2] = depth_m
        self.hold_pose(pose, f"hold:{depth_m:.3f}")

    def nudge(self, axis: int, delta: float) -> float:
        """Move one axis of the set-point by ``delta`` (m or rad) and hold there; returns the new value."""
        pose = list(self.set_point)
        pose[axis] += delta
        self.hold_pose(pose, f"hold:{pose[2]:.3f}")
        return pose[axis]

    def drift(self, rates: Sequence[float], dt_s: float) -> None:
        """Move the hold at ``rates`` (earth frame, m/s or rad/s) for ``dt_s``; rates 0 stop it.

        A running trajectory stops first (holding where it was), as for a nudge. With limits the
        depth moves at the heave rate through the shaper (its changes of rate and the stop shaped).
        """
        if not any(rates) and (self.shaper is None or self._drift_z == 0.0):  # no pilot input, none before
            if any(self.hold_ref.rate):
                self.hold_ref = PoseReference.hold(self.hold_ref.pose)
            return
        if self.shaper is not None:
            self._drift_depth(rates[2])
            rates = (*rates[:2], 0.0, *rates[3:])
        if not any(rates):
            if any(self.hold_ref.rate):
                self.hold_ref = PoseReference.hold(self.hold_ref.pose)
            return
        if self.running:
            self.stop()
            self.trajectory, self.spec = hold_pose(), f"hold:{self.hold_ref.pose[2]:.3f}"
        pose = tuple(p + r * dt_s for p, r in zip(self.hold_ref.pose, rates))
        self.hold_ref = PoseReference(pose, tuple(float(r) for r in rates))

    def _drift_depth(self, rate_m_s: float) -> None:
        """The pilot's heave rate on the shaper: a new rate is planned, zero brakes and holds there."""
        shaper = self.shaper
        assert shaper is not None
        if rate_m_s == self._drift_z:
            return
        if rate_m_s != 0.0 and self.running:
            self.stop()
            self.trajectory, self.spec = hold_pose(), f"hold:{self.hold_ref.pose[2]:.3f}"
        start = self._next_depth()
        self._drift_z = rate_m_s
        shaper.move_at(rate_m_s, start)
        self.following = False
        if rate_m_s == 0.0:
            pose = list(self.hold_ref.pose)
            pose[2] = shaper.stop_depth_m
            self.hold_ref = PoseReference(tuple(pose), self.hold_ref.rate)
            self.spec = f"hold:{pose[2]:.3f}"

    def rehold(self, indices: Sequence[int], pose: Sequence[float]) -> None:
        """The axes ``indices`` hold ``pose`` from now on (axes that join closed-loop control),
        in the hold and in a running trajectory's free axes (its profiles are kept)."""
        if not indices:
            return
        hold = list(self.hold_ref.pose)
        for i in indices:
            if math.isfinite(pose[i]):
                hold[i] = float(pose[i])
        self.hold_ref = PoseReference.hold(hold)
        if self.bound is not None:
            start = list(self.bound.hold)
            for i in indices:
                start[i] = hold[i]
            self.bound = BoundPose(self.bound.profiles, tuple(start))
        if not self.running and (self.shaper is None or self.following):
            self.last = self.hold_ref

    def load(self, spec: str, trajectory: PoseTrajectory) -> None:
        """Load another trajectory (stopped; ``start`` plays it)."""
        self.spec, self.trajectory, self.running = spec, trajectory, False

    @property
    def set_point(self) -> tuple[float, ...]:
        """The pose a nudge moves: the trajectory's current one when it runs, else the hold (its depth:
        where a shaped change comes to rest)."""
        pose = self.last.pose if self.running else self.hold_ref.pose
        if self.shaper is not None and not self.following:
            return (*pose[:2], self.shaper.stop_depth_m, *pose[3:])
        return pose

    @property
    def set_point_m(self) -> float:
        """The depth of the set-point, m."""
        return self.set_point[2]
