"""Depth reference trajectories: smooth, pure functions of time.

A trajectory is an initial depth and a sorted list of non-overlapping
``Move`` s. Each move is a minimum-jerk (quintic) transition, so the sampled
z_d, z_dot_d and z_ddot_d are continuous everywhere, as the feed-forward of
eqs. 9 and 27 needs (docs/design.md §6). Between moves the depth is held.

The pose-level reference (heading turns, CSVs of poses, hold-current-pose) is
``pose_reference``; the loop's reference stage is ``reference_player``.

Constructors: ``paper_profile`` (the paper's experiment: surface -> 0.3 m,
hold 30 s, -> 0.2 m, hold to the end), ``hold``, ``steps`` and ``waypoints``;
``parse_trajectory`` maps a depth spec ("paper", "hold:0.5", "hold:0.5:120")
to a trajectory. A ``Trajectory`` is one axis: its values are m, or rad when
``pose_reference`` uses it for an angle.

NED: depth positive down, m; times in s, measured from the trajectory start.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from groundstation.core.types import DepthReference


class TrajectoryError(ValueError):
    """A trajectory spec or file is malformed; the message names it and why."""


@dataclass(frozen=True, slots=True)
class Move:
    """One minimum-jerk transition from ``from_m`` to ``to_m``.

    Attributes:
        start_s: time the transition begins, s.
        duration_s: length of the transition, s (> 0).
        from_m: depth at the start, m.
        to_m: depth at the end, m.
    """

    start_s: float
    duration_s: float
    from_m: float
    to_m: float

    @property
    def end_s(self) -> float:
        """Time the transition ends, s."""
        return self.start_s + self.duration_s

    def sample(self, t_s: float) -> DepthReference:
        """Quintic 10 s^3 - 15 s^4 + 6 s^5 blend; zero rate and accel at both ends."""
        tau = min(max((t_s - self.start_s) / self.duration_s, 0.0), 1.0)
        delta = self.to_m - self.from_m
        t2 = tau * tau
        t3 = t2 * tau
        shape = t3 * (10.0 - 15.0 * tau + 6.0 * t2)
        slope = 30.0 * t2 * (1.0 - 2.0 * tau + t2)
        curve = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2)
        dur = self.duration_s
        return DepthReference(self.from_m + delta * shape, delta * slope / dur, delta * curve / (dur * dur))

    def peaks(self) -> tuple[float, float, float]:
        """Largest |rate|, |acceleration| and |jerk| of the blend: 1.875, 10 / sqrt(3) and 60 times
        |delta| / T, / T^2, / T^3 (m/s, m/s^2, m/s^3)."""
        delta, dur = abs(self.to_m - self.from_m), self.duration_s
        return 1.875 * delta / dur, 10.0 / math.sqrt(3.0) * delta / (dur * dur), 60.0 * delta / dur**3


@dataclass(frozen=True, slots=True)
class Trajectory:
    """A depth trajectory: hold ``initial_m``, then each move in turn.

    Attributes:
        initial_m: depth before the first move, m.
        moves: sorted, non-overlapping transitions.
        duration_s: nominal length of the run, s (sampling past it holds).
    """

    initial_m: float
    moves: tuple[Move, ...]
    duration_s: float

    def __post_init__(self) -> None:
        _check_finite("initial depth", self.initial_m)
        if not (self.duration_s > 0.0 and math.isfinite(self.duration_s)):
            raise TrajectoryError(f"duration must be finite and > 0 s, got {self.duration_s}")
        prev_end = -math.inf
        for i, mv in enumerate(self.moves):
            for name in ("start_s", "duration_s", "from_m", "to_m"):
                _check_finite(f"move {i} {name}", getattr(mv, name))
            if mv.duration_s <= 0.0:
                raise TrajectoryError(f"move {i}: duration must be > 0 s, got {mv.duration_s}")
            if mv.start_s < prev_end - 1e-12:
                raise TrajectoryError(f"move {i} starts at {mv.start_s} s, before the previous ends")
            prev_end = mv.end_s
        object.__setattr__(self, "_starts", tuple(m.start_s for m in self.moves))

    _starts: tuple[float, ...] = field(default=(), init=False, repr=False, compare=False)

    def move_index(self, t_s: float) -> int:
        """Index of the last move started at ``t_s`` (-1 before the first); it may have ended."""
        return bisect.bisect_right(self._starts, t_s) - 1

    def move(self, i: int) -> Move:
        """The move of index ``i`` (``move_index``)."""
        return self.moves[i]

    def sample(self, t_s: float) -> DepthReference:
        """Reference (z_d, z_dot_d, z_ddot_d) at time ``t_s`` (s)."""
        i = bisect.bisect_right(self._starts, t_s) - 1
        if i < 0:
            return DepthReference(self.initial_m)
        mv = self.moves[i]
        if t_s >= mv.end_s:
            return DepthReference(mv.to_m)
        return mv.sample(t_s)


def _check_finite(what: str, value: float) -> None:
    if not math.isfinite(value):
        raise TrajectoryError(f"{what} must be finite, got {value}")


def paper_profile(
    first_depth_m: float = 0.3,
    second_depth_m: float = 0.2,
    start_s: float = 2.0,
    descent_s: float = 8.0,
    hold_s: float = 30.0,
    ascent_s: float = 5.0,
    duration_s: float = 70.0,
) -> Trajectory:
    """The paper's experiment (Sec. IV-A): surface -> 0.3 m, hold, -> 0.2 m.

    The vehicle starts at z = 0, holds until ``start_s``, descends to
    ``first_depth_m`` over ``descent_s``, holds ``hold_s`` there, rises to
    ``second_depth_m`` over ``ascent_s`` and holds to ``duration_s``.
    Timings are our reading of the paper's figure (it does not print them).
    """
    t_up = start_s + descent_s + hold_s
    moves = (
        Move(start_s, descent_s, 0.0, first_depth_m),
        Move(t_up, ascent_s, first_depth_m, second_depth_m),
    )
    if t_up + ascent_s > duration_s:
        raise TrajectoryError(f"paper profile needs {t_up + ascent_s} s, duration is {duration_s} s")
    return Trajectory(0.0, moves, duration_s)


def hold(depth_m: float, duration_s: float = 60.0) -> Trajectory:
    """Hold one depth (m) for ``duration_s``: z_dot_d = z_ddot_d = 0."""
    return Trajectory(depth_m, (), duration_s)


def steps(
    initial_m: float,
    targets: Sequence[tuple[float, float]],
    transition_s: float = 5.0,
    duration_s: float | None = None,
) -> Trajectory:
    """Smoothed steps: at each ``(t_s, depth_m)`` start a move to that depth.

    Args:
        initial_m: depth before the first step, m.
        targets: ``(start time s, new depth m)`` pairs, times increasing and at
            least ``transition_s`` apart.
        transition_s: duration of each minimum-jerk transition, s.
        duration_s: run length, s; default: last step end + ``transition_s``.
    """
    moves, depth = [], initial_m
    for t_s, z_m in targets:
        moves.append(Move(t_s, transition_s, depth, z_m))
        depth = z_m
    if duration_s is None:
        duration_s = (moves[-1].end_s if moves else 0.0) + transition_s
    return Trajectory(initial_m, tuple(moves), duration_s)


def waypoints(
    points: Sequence[tuple[float, float]],
    transition_s: float | None = None,
    duration_s: float | None = None,
) -> Trajectory:
    """Be at depth z_i at time t_i, blending smoothly between waypoints.

    The move to waypoint i+1 ends at t_{i+1}; it lasts the whole interval
    (``transition_s`` None) or ``min(transition_s, t_{i+1} - t_i)`` (hold at
    z_i first). The depth is z_0 before t_0 and the last z after the last t.

    Args:
        points: ``(t_s, depth_m)`` pairs with strictly increasing times.
        transition_s: maximum blend duration, s.
        duration_s: run length, s; default: the last waypoint time.
    """
    if not points:
        raise TrajectoryError("waypoints: need at least one (t, depth) point")
    moves = []
    for i, ((t0, z0), (t1, z1)) in enumerate(zip(points, points[1:])):
        if not t1 > t0:
            raise TrajectoryError(f"waypoint {i + 1}: time {t1} s is not after {t0} s")
        blend = t1 - t0 if transition_s is None else min(transition_s, t1 - t0)
        if z1 != z0:
            moves.append(Move(t1 - blend, blend, z0, z1))
    end_s = points[-1][0] if duration_s is None else duration_s
    return Trajectory(points[0][1], tuple(moves), end_s)


def parse_trajectory(spec: str, duration_s: float | None = None) -> Trajectory:
    """Build a trajectory from a command-line spec.

    Specs: ``"paper"`` or ``"paper:SECONDS"``; ``"hold:DEPTH"`` or ``"hold:DEPTH:SECONDS"``.
    ``duration_s`` overrides the run length of "paper" and "hold". (A waypoint CSV
    and the pose specs are ``pose_reference.parse_pose_trajectory``'s.)

    Raises:
        TrajectoryError: naming the spec and what is wrong with it.
    """
    spec = spec.strip()
    if spec.startswith("paper:"):
        try:
            duration_s = float(spec.split(":", 1)[1])
        except ValueError:
            raise TrajectoryError(f"trajectory {spec!r}: expected 'paper:SECONDS'") from None
        spec = "paper"
    if spec == "paper":
        return paper_profile() if duration_s is None else paper_profile(duration_s=duration_s)
    if spec.startswith("hold:"):
        return _parse_hold(spec, duration_s)
    raise TrajectoryError(f"trajectory {spec!r}: expected 'paper', 'hold:DEPTH[:SECONDS]', 'hold' or a .csv path")


def _parse_hold(spec: str, duration_s: float | None) -> Trajectory:
    fields = spec.split(":")[1:]
    try:
        values = [float(f) for f in fields]
    except ValueError:
        raise TrajectoryError(f"trajectory {spec!r}: depth/seconds must be numbers") from None
    if len(values) not in (1, 2) or not all(math.isfinite(v) for v in values):
        raise TrajectoryError(f"trajectory {spec!r}: expected hold:DEPTH or hold:DEPTH:SECONDS")
    if duration_s is None:
        duration_s = values[1] if len(values) == 2 else 60.0
    return hold(values[0], duration_s)
