"""Pose reference trajectories: eta_d, eta_dot_d, eta_dd_d on every axis (the loop's reference stage).

A ``PoseTrajectory`` is a depth trajectory (``reference.Trajectory``: the
paper's profile, a hold, waypoints) plus optional profiles on the other axes:
a heading profile of smooth turns at a configurable rate, or waypoints of a
CSV. An axis without a profile holds the pose found when the trajectory
starts (``bind``): hold-current-pose. Every profile is a chain of
minimum-jerk moves, so eta_d, eta_dot_d and eta_dd_d are continuous (eqs. 9
and 27 use all three).

Angles take the shortest way (``frames.ssa``) everywhere: a turn from 350 deg
to 10 deg is +20 deg, a waypoint list 170, -170 deg goes through 180 deg. The
reference angle is therefore continuous (it may leave [-pi, pi)); the control
error wraps it again.

Specs (``parse_pose_trajectory``): a depth spec ("paper", "paper:SECONDS",
"hold:DEPTH[:SECONDS]"), or "hold" (hold the pose found), or a CSV path, each
optionally followed by "+heading:T=DEG,T=DEG,..." (at time T s start a turn
to heading DEG, NED: 0 north, 90 east). CSV columns (``load_pose_csv``):
``t_s, z_m[, yaw_rad|yaw_deg][, x_m, y_m][, roll_*, pitch_*]`` named in a
header row; without a header, two columns are (t, depth) and three are
(t, depth, yaw in rad). Units SI (angles rad unless a column says deg).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from groundstation.control.reference.depth_profiles import (
    Move,
    Trajectory,
    TrajectoryError,
    parse_trajectory,
)
from groundstation.control.reference.waypoint_table import WaypointTable, read_waypoint_csv
from groundstation.core.frames import ssa
from groundstation.core.types import AXES, PoseReference

DEFAULT_TURN_RATE_RAD_S = math.radians(10.0)
"""Peak yaw rate of a heading turn, rad/s (10 deg/s)."""

MIN_TURN_S = 1.0
"""Shortest heading turn, s."""

AxisProfile = Trajectory | WaypointTable
"""One axis of a pose trajectory: moves (a depth spec, a heading profile) or a waypoint file's rows."""

_PEAK = 1.875
"""Peak rate of the quintic blend over its mean rate (30 tau^2 (1 - tau)^2 at tau = 1/2)."""


def turn_moves(start_rad: float, turns: Sequence[tuple[float, float]], rate_rad_s: float) -> tuple[Move, ...]:
    """Minimum-jerk heading moves from ``start_rad``: at each (t_s, target_rad) turn the short way.

    Each turn lasts 1.875 |delta| / rate (its peak yaw rate is ``rate_rad_s``), at least
    ``MIN_TURN_S``. The headings are continuous (unwrapped).

    Raises:
        TrajectoryError: a non-positive rate, or a turn starting before the previous one ends.
    """
    if not (math.isfinite(rate_rad_s) and rate_rad_s > 0.0):
        raise TrajectoryError(f"turn rate must be > 0, got {math.degrees(rate_rad_s):g} deg/s")
    moves, heading, free_at = [], start_rad, -math.inf
    for t_s, target in turns:
        delta = ssa(target - heading)
        duration = max(_PEAK * abs(delta) / rate_rad_s, MIN_TURN_S)
        if t_s < free_at:
            raise TrajectoryError(
                f"heading turn at {t_s:g} s starts before the previous one ends "
                f"({free_at:g} s at {math.degrees(rate_rad_s):g} deg/s)"
            )
        if delta != 0.0:
            moves.append(Move(t_s, duration, heading, heading + delta))
            free_at = t_s + duration
        heading += delta
    return tuple(moves)


@dataclass(frozen=True)
class HeadingProfile:
    """Turns at given times to absolute headings, from the heading found at the start.

    Attributes:
        turns: (start time s, heading rad) pairs, times increasing.
        rate_rad_s: peak yaw rate of each turn, rad/s.
    """

    turns: tuple[tuple[float, float], ...]
    rate_rad_s: float = DEFAULT_TURN_RATE_RAD_S

    def __post_init__(self) -> None:
        turn_moves(0.0, self.turns, self.rate_rad_s)  # check the spacing once (it does not depend on the start)

    def bind(self, start_rad: float, duration_s: float) -> Trajectory:
        """The heading trajectory from ``start_rad``."""
        return Trajectory(start_rad, turn_moves(start_rad, self.turns, self.rate_rad_s), duration_s)


@dataclass(frozen=True)
class PoseTrajectory:
    """A reference for the six axes, before it is bound to the pose found at its start.

    Attributes:
        depth: the depth trajectory, or None to hold the depth found.
        axes: eta index -> trajectory (absolute values) for the other axes.
        heading: a heading profile (relative to the heading found), or None.
        duration_s: nominal length, s.
    """

    depth: AxisProfile | None
    axes: Mapping[int, AxisProfile] = field(default_factory=dict)
    heading: HeadingProfile | None = None
    duration_s: float = 60.0

    def bind(self, start: Sequence[float]) -> BoundPose:
        """The trajectory with every unprofiled axis holding ``start`` (NaN: 0)."""
        profiles: list[AxisProfile | None] = [None] * 6
        profiles[2] = self.depth
        for i, t in self.axes.items():
            profiles[i] = t
        if self.heading is not None:
            yaw0 = start[5] if math.isfinite(start[5]) else 0.0
            profiles[5] = self.heading.bind(yaw0, self.duration_s)
        hold = tuple(float(x) if math.isfinite(x) else 0.0 for x in start)
        return BoundPose(tuple(profiles), hold)


@dataclass(frozen=True)
class BoundPose:
    """A pose trajectory bound to its start: ``sample(t)`` is a pure function of time."""

    profiles: tuple[AxisProfile | None, ...]
    hold: tuple[float, ...]
    _profiled: tuple[tuple[int, AxisProfile], ...] = field(default=(), init=False, repr=False, compare=False)
    """(eta index, profile) of the profiled axes (sampled every tick: the others are not visited)."""
    _held: PoseReference = field(default=PoseReference(()), init=False, repr=False, compare=False)
    """The sample when no axis is profiled (the hold, at rest)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "_profiled", tuple((i, p) for i, p in enumerate(self.profiles) if p is not None))
        object.__setattr__(self, "_held", PoseReference(tuple(self.hold), (0.0,) * 6, (0.0,) * 6))

    def sample(self, t_s: float) -> PoseReference:
        """eta_d, eta_dot_d, eta_dd_d at ``t_s`` (s from the start)."""
        profiled = self._profiled
        if not profiled:
            return self._held
        pose, rate, accel = list(self.hold), [0.0] * 6, [0.0] * 6
        for i, p in profiled:
            s = p.sample(t_s)
            pose[i], rate[i], accel[i] = s.depth_m, s.depth_rate_m_s, s.depth_accel_m_s2
        return PoseReference(tuple(pose), tuple(rate), tuple(accel))


def depth_only(trajectory: Trajectory) -> PoseTrajectory:
    """A depth trajectory with every other axis holding the pose found (the paper's experiment)."""
    return PoseTrajectory(trajectory, {}, None, trajectory.duration_s)


def hold_pose(duration_s: float = 60.0) -> PoseTrajectory:
    """Hold the pose found at the start, every axis."""
    return PoseTrajectory(None, {}, None, duration_s)


def parse_heading(text: str, rate_rad_s: float) -> HeadingProfile:
    """``"20=90,45=0"`` -> turns at 20 s to 90 deg and at 45 s to 0 deg.

    Raises:
        TrajectoryError: naming the bad item.
    """
    turns = []
    for item in (x.strip() for x in text.split(",") if x.strip()):
        t, sep, deg = item.partition("=")
        try:
            if not sep:
                raise ValueError
            turns.append((float(t), math.radians(float(deg))))
        except ValueError:
            raise TrajectoryError(f"heading {item!r}: expected T=DEG (s, degrees)") from None
    if not turns or any(not (math.isfinite(t) and math.isfinite(h)) for t, h in turns):
        raise TrajectoryError(f"heading {text!r}: expected T=DEG,T=DEG,... with finite numbers")
    if any(b[0] <= a[0] for a, b in zip(turns, turns[1:])):
        raise TrajectoryError(f"heading {text!r}: turn times must increase")
    return HeadingProfile(tuple(turns), rate_rad_s)


def parse_pose_trajectory(
    spec: str, turn_rate_rad_s: float = DEFAULT_TURN_RATE_RAD_S, duration_s: float | None = None
) -> PoseTrajectory:
    """A pose trajectory from a spec (module docstring).

    Raises:
        TrajectoryError: naming the spec (or file, line) and what is wrong with it.
    """
    base, _, extra = spec.strip().partition("+")
    base = base.strip()
    heading = None
    if extra:
        key, sep, turns = extra.partition(":")
        if key.strip() != "heading" or not sep:
            raise TrajectoryError(f"trajectory {spec!r}: after '+' expected heading:T=DEG,...")
        heading = parse_heading(turns, turn_rate_rad_s)
    if base == "hold":
        out = hold_pose(duration_s or 60.0)
    elif csv_path_of(base) is not None:
        out = load_pose_csv(base)
    else:
        out = depth_only(parse_trajectory(base, duration_s))
    if heading is None:
        return out
    if 5 in out.axes:
        raise TrajectoryError(f"trajectory {spec!r}: the CSV already gives the heading")
    return PoseTrajectory(out.depth, out.axes, heading, out.duration_s)


def csv_path_of(spec: str) -> str | None:
    """The waypoint file a trajectory spec names (its part before "+" ends with .csv), or None."""
    base = spec.strip().partition("+")[0].strip()
    return base if base.lower().endswith(".csv") else None


def load_pose_csv(path: str | Path) -> PoseTrajectory:
    """Waypoints (t, z, yaw[, x, y, roll, pitch]) from a CSV: be at each pose at its time.

    Between waypoints each axis blends by minimum jerk over the whole interval
    (``reference.waypoints``); angles go the short way between consecutive rows. The rows
    are kept as arrays (``waypoint_table``: a file of millions of rows is a few arrays).

    Raises:
        TrajectoryError: naming the file, the line and the reason.
    """
    axes, duration_s = read_waypoint_csv(path)
    depth = axes.pop(2, None)
    return PoseTrajectory(depth, axes, None, duration_s)


def axis_index(name: str) -> int:
    """eta index of a pose axis name."""
    return AXES.index(name)
