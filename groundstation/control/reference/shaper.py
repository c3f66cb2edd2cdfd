"""Depth changes as a pilot makes them: a speed-, acceleration- and jerk-limited depth reference (pure).

Every new depth (a hold at arming, a nudge, the operator's hold, a step in a
trajectory file) is reached along a reference whose z_d, z_dot_d and z_dd_d
are continuous, as the feed-forward of eqs. 9 and 27 needs (design.md §6):
z_dd_d is piecewise linear (the jerk is +-J or 0), |z_dot_d| stays within the
descending / ascending speed limits and |z_dd_d| within the acceleration
limit. These are the limits an ArduSub pilot knows: ALT_HOLD moves its depth
target at most at PILOT_SPEED_DN / PILOT_SPEED_UP, accelerates it at
PILOT_ACCEL_Z, and AC_PosControl shapes that acceleration with its jerk limit
(PSC_JERK_Z). Their defaults for a vehicle come from its thrust margin
(``reference.limits``), so a depth change never saturates the thrusters.

A ``Plan`` starts from any reference state (z, z_dot, z_dd) -- the one the
loop is following now -- so a new target given in the middle of a move
continues smoothly from where the reference is (re-planning):

- ``plan_stop``: come to rest exactly at a target depth, in the least time the
  limits allow: a change of rate from the start to a peak rate v_c (|v_c| at
  most the speed limit of its direction), a cruise at v_c, and a change of
  rate from v_c to rest. Each change of rate is the time-optimal one with
  the jerk and acceleration limits: jerk +-J to the peak acceleration, a
  constant acceleration while it is at the limit, jerk -+J back to zero.
  v_c is the one whose displacement is the distance to go (bisection: the
  displacement grows with v_c), the cruise takes what is left at full speed.
  A target behind a moving reference is reached by stopping, then coming back.
- ``plan_rate``: change the rate to a given one and keep it (a pilot's stick).

Everything is plain arithmetic with explicit times; ``DepthShaper`` holds a
plan and the time into it and is advanced by the caller's control period.
Units SI, NED: z is depth (positive down), so a positive rate descends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from groundstation.core.types import DepthReference

BISECTION_STEPS = 60
"""Most halvings of the peak-rate interval (it stops at 1e-12 m/s wide: the target is then met to ~1e-12 m)."""


class ShaperError(ValueError):
    """Limits that cannot shape a reference (not finite, or not > 0); the message names the limit."""


@dataclass(frozen=True, slots=True)
class ShaperLimits:
    """The limits of a depth change.

    Attributes:
        speed_down_m_s: largest descending rate (z increasing), m/s (ArduSub PILOT_SPEED_DN).
        speed_up_m_s: largest ascending rate (z decreasing), m/s (ArduSub PILOT_SPEED_UP).
        accel_m_s2: largest |z_dd_d|, m/s^2 (ArduSub PILOT_ACCEL_Z).
        jerk_m_s3: largest |d z_dd_d / dt|, m/s^3 (ArduPilot AC_PosControl PSC_JERK_Z).
    """

    speed_down_m_s: float
    speed_up_m_s: float
    accel_m_s2: float
    jerk_m_s3: float

    def __post_init__(self) -> None:
        for name in ("speed_down_m_s", "speed_up_m_s", "accel_m_s2", "jerk_m_s3"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
                raise ShaperError(f"depth-change limit {name} must be finite and > 0, got {value!r}")

    def speed_toward(self, rate_m_s: float) -> float:
        """The speed limit in the direction of ``rate_m_s`` (down for >= 0)."""
        return self.speed_down_m_s if rate_m_s >= 0.0 else self.speed_up_m_s

    def replace(self, **values: float) -> ShaperLimits:
        """These limits with some of them changed (names as the attributes)."""
        fields = {name: getattr(self, name) for name in self.__dataclass_fields__}
        unknown = sorted(set(values) - set(fields))
        if unknown:
            raise ShaperError(f"unknown depth-change limit {unknown[0]!r}; expected {', '.join(fields)}")
        return ShaperLimits(**{**fields, **values})


class Segment(NamedTuple):
    """A stretch of constant jerk (m/s^3) lasting ``duration_s`` (s)."""

    duration_s: float
    jerk_m_s3: float


def advance(s: DepthReference, jerk_m_s3: float, dt_s: float) -> DepthReference:
    """The state ``dt_s`` later under constant jerk (exact: cubic in time)."""
    a, v = s.depth_accel_m_s2, s.depth_rate_m_s
    return DepthReference(
        s.depth_m + dt_s * (v + dt_s * (0.5 * a + dt_s * jerk_m_s3 / 6.0)),
        v + dt_s * (a + 0.5 * dt_s * jerk_m_s3),
        a + dt_s * jerk_m_s3,
    )


def rate_change(rate_m_s: float, accel_m_s2: float, to_rate_m_s: float, lim: ShaperLimits) -> tuple[Segment, ...]:
    """The time-optimal segments from (rate, accel) to ``to_rate_m_s`` with zero acceleration.

    With d the direction of the change left once the acceleration is brought to
    zero (d = sign(v1 - v_stop), v_stop = v0 + a0 |a0| / 2J) and alpha = d a:
    jerk d J from alpha_0 to the peak alpha_p = min(A, sqrt((2 J dv + alpha_0^2) / 2)),
    hold alpha_p while the change needs it, then jerk -d J down to zero.
    """
    j, amax = lim.jerk_m_s3, lim.accel_m_s2
    v_stop = rate_m_s + accel_m_s2 * abs(accel_m_s2) / (2.0 * j)
    if to_rate_m_s == v_stop:
        return _nonzero((abs(accel_m_s2) / j, -math.copysign(j, accel_m_s2)))
    d = 1.0 if to_rate_m_s > v_stop else -1.0
    a0, dv = d * accel_m_s2, d * (to_rate_m_s - rate_m_s)
    if a0 > amax:  # the limit was lowered under a running change: come down to it first
        peak = amax
        first = (a0 * a0 - peak * peak) / (2.0 * j)
    else:
        peak = min(amax, math.sqrt(max(0.0, (2.0 * j * dv + a0 * a0) / 2.0)))
        first = (peak * peak - a0 * a0) / (2.0 * j)
    hold_s = max(0.0, (dv - first - peak * peak / (2.0 * j)) / peak) if peak > 0.0 else 0.0
    return _nonzero(
        (abs(peak - a0) / j, d * math.copysign(j, peak - a0)),
        (hold_s, 0.0),
        (peak / j, -d * j),
    )


def _nonzero(*segments: tuple[float, float]) -> tuple[Segment, ...]:
    return tuple(Segment(t, jk) for t, jk in segments if t > 0.0)


def _displacement(start: DepthReference, segments: tuple[Segment, ...]) -> tuple[float, DepthReference]:
    """(distance travelled, end state) along ``segments`` from ``start``."""
    s = start
    for seg in segments:
        s = advance(s, seg.jerk_m_s3, seg.duration_s)
    return s.depth_m - start.depth_m, s


@dataclass(frozen=True, slots=True)
class Plan:
    """A shaped reference from ``start``: ``segments`` of constant jerk, then ``end`` kept (its rate included).

    Attributes:
        start: the state the plan starts from.
        segments: the constant-jerk stretches, in order.
        knots: the state at the start of each segment (internal).
        end: the state after the last segment; a stop plan ends exactly at its target, at rest.
        target_m: the depth a stop plan comes to rest at, or None (a rate plan).
    """

    start: DepthReference
    segments: tuple[Segment, ...]
    knots: tuple[DepthReference, ...]
    end: DepthReference
    target_m: float | None = None

    @property
    def duration_s(self) -> float:
        """How long the segments last, s (a rate plan keeps its rate after that)."""
        return sum(seg.duration_s for seg in self.segments)

    def sample(self, t_s: float) -> DepthReference:
        """(z_d, z_dot_d, z_dd_d) ``t_s`` seconds into the plan (before it: the start; after it: ``end``
        moving on at its rate)."""
        if t_s <= 0.0:
            return self.start
        for seg, knot in zip(self.segments, self.knots):
            if t_s < seg.duration_s:
                return advance(knot, seg.jerk_m_s3, t_s)
            t_s -= seg.duration_s
        e = self.end
        return e if e.depth_rate_m_s == 0.0 else DepthReference(e.depth_m + e.depth_rate_m_s * t_s, e.depth_rate_m_s)


def _plan(start: DepthReference, segments: tuple[Segment, ...], target_m: float | None) -> Plan:
    knots, s = [], start
    for seg in segments:
        knots.append(s)
        s = advance(s, seg.jerk_m_s3, seg.duration_s)
    end = DepthReference(target_m) if target_m is not None else DepthReference(s.depth_m, s.depth_rate_m_s)
    return Plan(start, segments, tuple(knots), end, target_m)


def plan_rate(start: DepthReference, rate_m_s: float, lim: ShaperLimits) -> Plan:
    """Change the rate to ``rate_m_s`` (clipped to the speed limit of its direction) and keep it."""
    rate = max(-lim.speed_up_m_s, min(lim.speed_down_m_s, rate_m_s))
    return _plan(start, rate_change(start.depth_rate_m_s, start.depth_accel_m_s2, rate, lim), None)


def _change_time(speed_m_s: float, lim: ShaperLimits) -> float:
    """Duration of a change of rate by ``speed_m_s`` (>= 0) between two zero accelerations, s."""
    j, a = lim.jerk_m_s3, lim.accel_m_s2
    return 2.0 * math.sqrt(speed_m_s / j) if speed_m_s <= a * a / j else speed_m_s / a + a / j


def _change_distance(start: DepthReference, to_rate_m_s: float, lim: ShaperLimits) -> float:
    """Distance travelled by ``rate_change`` from ``start`` (plain floats: the bisection's inner step)."""
    v, a, d = start.depth_rate_m_s, start.depth_accel_m_s2, 0.0
    for t, jk in rate_change(v, a, to_rate_m_s, lim):
        d += t * (v + t * (0.5 * a + t * jk / 6.0))
        v += t * (a + 0.5 * t * jk)
        a += t * jk
    return d


def _distance_via(start: DepthReference, peak_m_s: float, lim: ShaperLimits) -> float:
    """Distance to rest through the peak rate ``peak_m_s``: the change to it, then the (symmetric) one to rest."""
    return _change_distance(start, peak_m_s, lim) + 0.5 * peak_m_s * _change_time(abs(peak_m_s), lim)


def _peak_from_rest(gap_m: float, lim: ShaperLimits) -> float:
    """The peak rate of a rest-to-rest change of ``gap_m`` without cruise (closed form of
    gap = v t(v), t(v) = ``_change_time``)."""
    j, a, dist = lim.jerk_m_s3, lim.accel_m_s2, abs(gap_m)
    v = (0.5 * dist * math.sqrt(j)) ** (2.0 / 3.0)
    if v > a * a / j:
        v = 0.5 * a * (math.sqrt((a / j) ** 2 + 4.0 * dist / a) - a / j)
    return math.copysign(v, gap_m)


def plan_stop(start: DepthReference, target_m: float, lim: ShaperLimits) -> Plan:
    """Come to rest exactly at ``target_m`` from ``start`` (module docstring)."""
    gap = target_m - start.depth_m
    v0, a0 = start.depth_rate_m_s, start.depth_accel_m_s2
    if gap == 0.0 and v0 == 0.0 and a0 == 0.0:
        return _plan(start, (), target_m)
    lo, hi = -lim.speed_up_m_s, lim.speed_down_m_s
    for peak in (hi, lo):
        dist = _distance_via(start, peak, lim)
        cruise_s = (gap - dist) / peak
        if cruise_s >= 0.0:  # beyond what a change without cruise covers: cruise at full speed
            return _plan(start, _through(start, peak, cruise_s, lim), target_m)
    if v0 == 0.0 and a0 == 0.0:
        peak = _peak_from_rest(gap, lim)
    else:
        for _ in range(BISECTION_STEPS):
            mid = 0.5 * (lo + hi)
            if _distance_via(start, mid, lim) < gap:
                lo = mid
            else:
                hi = mid
            if hi - lo <= 1e-12:
                break
        peak = 0.5 * (lo + hi)
    return _plan(start, _through(start, peak, 0.0, lim), target_m)


def _through(start: DepthReference, peak_m_s: float, cruise_s: float, lim: ShaperLimits) -> tuple[Segment, ...]:
    """The segments to ``peak_m_s``, a cruise of ``cruise_s`` and the change to rest."""
    up = rate_change(start.depth_rate_m_s, start.depth_accel_m_s2, peak_m_s, lim)
    return (*up, *_nonzero((cruise_s, 0.0)), *rate_change(peak_m_s, 0.0, 0.0, lim))


class DepthShaper:
    """The depth reference between set-points: a plan and the time into it, advanced by the caller.

    ``sample(dt)`` returns the reference now and moves ``dt`` on, as the loop's reference
    stage does once per control period. ``go_to`` and ``move_at`` re-plan from the
    state the next ``sample`` would have returned, so a change in the middle of a move
    is continuous in z_d, z_dot_d and z_dd_d.

    Args:
        limits: the limits of every change.
        depth_m: the depth to hold at the start, m.
    """

    __slots__ = ("limits", "plan", "time_s")

    def __init__(self, limits: ShaperLimits, depth_m: float = 0.0) -> None:
        self.limits = limits
        self.plan = _plan(DepthReference(depth_m), (), depth_m)
        self.time_s = 0.0

    @property
    def state(self) -> DepthReference:
        """The reference the next ``sample`` returns."""
        return self.plan.sample(self.time_s)

    @property
    def target_m(self) -> float | None:
        """Where the reference comes to rest (None: it moves on at a rate)."""
        return self.plan.target_m

    @property
    def at_rest(self) -> bool:
        """The plan is over and the reference holds its target."""
        return self.plan.target_m is not None and self.time_s >= self.plan.duration_s

    @property
    def stop_depth_m(self) -> float:
        """Where the reference will be at rest: the target, or where braking from now would stop it."""
        if self.plan.target_m is not None:
            return self.plan.target_m
        start = self.state
        return _displacement(start, rate_change(start.depth_rate_m_s, start.depth_accel_m_s2, 0.0, self.limits))[
            1
        ].depth_m

    def reset(self, depth_m: float) -> None:
        """Hold ``depth_m`` from now, at rest (a fresh engagement: no shaping from the old reference)."""
        self.plan, self.time_s = _plan(DepthReference(depth_m), (), depth_m), 0.0

    def go_to(self, target_m: float, start: DepthReference | None = None) -> None:
        """Come to rest at ``target_m`` from the current reference, or from ``start`` (the reference
        the caller was following until now); re-planned now (nothing when it heads there already)."""
        if start is None and self.plan.target_m == target_m:
            return
        self.plan, self.time_s = plan_stop(self.state if start is None else start, target_m, self.limits), 0.0

    def move_at(self, rate_m_s: float, start: DepthReference | None = None) -> None:
        """Change the rate to ``rate_m_s`` and keep it (a pilot's stick), from the current reference or
        ``start``; 0 brakes (``brake``)."""
        if rate_m_s == 0.0:
            self.brake(start)
            return
        if start is None and self.plan.target_m is None and self.plan.end.depth_rate_m_s == rate_m_s:
            return
        self.plan, self.time_s = plan_rate(self.state if start is None else start, rate_m_s, self.limits), 0.0

    def brake(self, start: DepthReference | None = None) -> None:
        """Bring the rate to zero as soon as the limits allow, from the current reference or ``start``,
        and hold where it stops (nothing when the current reference is coming to rest already)."""
        if start is None and self.plan.target_m is not None:
            return
        start = self.state if start is None else start
        segments = rate_change(start.depth_rate_m_s, start.depth_accel_m_s2, 0.0, self.limits)
        self.plan, self.time_s = _plan(start, segments, _displacement(start, segments)[1].depth_m), 0.0

    def use_limits(self, limits: ShaperLimits) -> None:
        """New limits for the changes from now (a running change is re-planned with them)."""
        self.limits = limits
        target, state = self.plan.target_m, self.state
        if target is not None and not self.at_rest:
            self.plan, self.time_s = plan_stop(state, target, limits), 0.0
        elif target is None:
            self.plan, self.time_s = plan_rate(state, self.plan.end.depth_rate_m_s, limits), 0.0

    def sample(self, dt_s: float) -> DepthReference:
        """The reference now; then ``dt_s`` (s) on."""
        out = self.plan.sample(self.time_s)
        self.time_s += dt_s
        return out
