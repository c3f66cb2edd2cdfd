"""Safety state machine of the control loop (docs/design.md §11). Pure: no clocks, no I/O.

States:
- ``DISARMED``: zero thrust, always. Left only by an explicit arm request with
  fresh, valid telemetry. An arm request while what a dive needs is not ready
  yet (the vehicle's own arming and its motors' spool-up, its navigation
  filter, the loop's depth estimate: ``loop.ControlLoop.readiness``) is
  *deferred*: the monitor stays DISARMED, ``arming`` says so and its reason
  says what it waits for, in one line; it arms at the first tick everything is
  ready ("operator armed"), or gives up after ``arm_wait_s`` saying what was
  not ready. A disarm, or a telemetry problem other than a loss, cancels it.
- ``ARMED``: the controller drives the thrusters.
- ``FAILSAFE``: entered from ARMED at once when telemetry is stale, invalid or the
  link is lost, or the vehicle leaves the envelope. Thrust goes to the configured
  failsafe action (neutral by default) from that tick on.

Recovery policy (docs/ardusub/failsafes.md, beside ArduSub's):

- a telemetry *loss* (no telemetry, a stale sample, the link's liveliness gone) is
  graced: if good telemetry returns within ``grace_s`` of the FAILSAFE entry, the
  monitor goes back to ARMED by itself ("resumed"; the loop then holds the pose it
  finds, see ``loop.ControlLoop.note``). A loss that lasts longer *latches*;
- everything else latches at once: non-finite telemetry, the depth or attitude
  envelope, the vehicle disarming itself;
- a latched FAILSAFE is left only by a re-arm once telemetry is fresh again
  (``auto_rearm`` leaves it by itself — off by default, as the operator should
  decide), or by a disarm.

This mirrors ArduSub, whose GCS and pilot-input failsafes act only after a timeout
(FS_GCS_TIMEOUT, FS_PILOT_TIMEOUT; seconds) and whose failsafe actions hold until
the pilot acts again: one late sample must not end a mission, a real loss must.

Every transition is returned as a ``Transition`` so the loop can record it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from groundstation.core.types import Telemetry


class SafetyState(str, Enum):  # noqa: UP042 (str() and format() of the members stay as they are)
    """Loop safety state (the string value is what status and logs show)."""

    DISARMED = "DISARMED"
    ARMED = "ARMED"
    FAILSAFE = "FAILSAFE"


@dataclass(frozen=True, slots=True)
class SafetyConfig:
    """Limits and policy.

    Attributes:
        stale_after_s: telemetry older than this (local receive time) is stale.
        min_depth_m / max_depth_m: depth envelope; outside it while ARMED -> FAILSAFE.
        max_abs_pitch_rad / max_abs_roll_rad: attitude envelope (Assumption 1 guard: < pi/2).
        failsafe_action: ``"neutral"`` (zero thrust) or ``"surface"`` (a gentle upward force).
        surface_force_n: upward force used by the surface action, N (> 0 means up).
        auto_rearm: leave even a latched FAILSAFE automatically when telemetry is fresh again.
        grace_s: a telemetry loss shorter than this resumes by itself, s (0: every loss latches).
        arm_wait_s: how long a deferred arm request waits for what is not ready, s.
        spool_s: after the vehicle reports itself armed, how long its motors take to give thrust, s
            (ArduPilot's MOT_SPOOL_TIME default, 0.5 s; measured on ArduSub 4.7 SITL: the servo
            outputs follow the command 0.4-0.6 s after its arming).
    """

    stale_after_s: float = 0.1
    min_depth_m: float = -0.5
    max_depth_m: float = 50.0
    max_abs_pitch_rad: float = 1.2
    max_abs_roll_rad: float = 1.2
    failsafe_action: str = "neutral"
    surface_force_n: float = 5.0
    auto_rearm: bool = False
    grace_s: float = 0.5
    arm_wait_s: float = 30.0
    spool_s: float = 0.5


@dataclass(frozen=True, slots=True)
class Transition:
    """A state change and why it happened."""

    old: SafetyState
    new: SafetyState
    reason: str


LOSS_PROBLEMS = ("no telemetry", "telemetry stale", "vehicle link lost")
"""How the problems a grace applies to begin (``telemetry_problem``, ``loop.telemetry_problem``)."""


def is_loss(problem: str) -> bool:
    """A loss of telemetry (graced), as opposed to bad telemetry or an envelope (latched at once)."""
    return problem.startswith(LOSS_PROBLEMS)


def telemetry_problem(t: Telemetry | None, now_s: float, cfg: SafetyConfig) -> str | None:
    """Why this telemetry must not be used for control, or None if it is fine."""
    if t is None:
        return "no telemetry"
    if not t.is_finite():
        return "non-finite telemetry"
    age = now_s - t.received_s
    if not math.isfinite(age) or age > cfg.stale_after_s:
        return f"telemetry stale ({age * 1e3:.0f} ms old)"
    if not cfg.min_depth_m <= t.depth_m <= cfg.max_depth_m:
        return f"depth {t.depth_m:.2f} m outside envelope [{cfg.min_depth_m}, {cfg.max_depth_m}] m"
    if abs(t.pitch_rad) >= cfg.max_abs_pitch_rad or abs(t.roll_rad) >= cfg.max_abs_roll_rad:
        return f"attitude outside envelope (roll {t.roll_rad:.2f}, pitch {t.pitch_rad:.2f} rad)"
    return None


class SafetyMonitor:
    """Holds the safety state; every method returns the transition it caused, if any."""

    def __init__(self, cfg: SafetyConfig) -> None:
        self.cfg = cfg
        self.state = SafetyState.DISARMED
        self.reason = "start-up"
        self.latched = False
        """In FAILSAFE: True once only a re-arm (or ``auto_rearm``) leaves it."""
        self.failsafe_since_s = math.nan
        self.dropouts = 0
        """Graced losses that resumed by themselves."""
        self.latches = 0
        """FAILSAFEs that latched (a loss beyond the grace, or a problem that latches at once)."""
        self.arming = False
        """An arm request waits for what is not ready (the state is DISARMED meanwhile)."""
        self.arming_since_s = math.nan

    def _go(self, new: SafetyState, reason: str) -> Transition | None:
        if new == self.state:
            return None
        tr = Transition(self.state, new, reason)
        self.state, self.reason = new, reason
        return tr

    def update(self, problem: str | None, now_s: float = math.nan, not_ready: str | None = None) -> Transition | None:
        """Feed this tick's telemetry verdict (``telemetry_problem``) at time ``now_s``, s, and, while
        an arm request waits, what is not ready yet (``not_ready``, None: all ready).

        Returns the transition: ARMED -> FAILSAFE (a new problem), FAILSAFE -> ARMED
        (a graced loss over, or ``auto_rearm``), or FAILSAFE -> FAILSAFE when a graced
        FAILSAFE latches (its reason says why); DISARMED -> ARMED when a deferred arm
        request finds everything ready, DISARMED -> DISARMED when it is cancelled or gives up.
        """
        if self.arming:
            return self._arming(problem, now_s, not_ready)
        if problem is not None and self.state == SafetyState.ARMED:
            graced = is_loss(problem) and self.cfg.grace_s > 0.0
            self.latched, self.failsafe_since_s = not graced, now_s
            if not graced:
                self.latches += 1
                return self._go(SafetyState.FAILSAFE, problem)
            return self._go(SafetyState.FAILSAFE, f"{problem}; resumes if it returns within {self.cfg.grace_s:g} s")
        if self.state != SafetyState.FAILSAFE:
            return None
        if not self.latched:
            lost_s = now_s - self.failsafe_since_s
            if problem is None:
                self.dropouts += 1
                return self._go(SafetyState.ARMED, f"telemetry back after {lost_s * 1e3:.0f} ms: resumed")
            if not is_loss(problem) or not lost_s <= self.cfg.grace_s:
                self.latched = True
                self.latches += 1
                tr = Transition(
                    SafetyState.FAILSAFE,
                    SafetyState.FAILSAFE,
                    f"latched: {problem}" + (f" for more than {self.cfg.grace_s:g} s" if is_loss(problem) else ""),
                )
                self.reason = tr.reason
                return tr
            return None
        if problem is None and self.cfg.auto_rearm:
            return self._go(SafetyState.ARMED, "telemetry fresh again (auto re-arm)")
        return None

    @property
    def resumable(self) -> bool:
        """In a graced FAILSAFE, which good telemetry ends by itself."""
        return self.state == SafetyState.FAILSAFE and not self.latched

    def request_arm(
        self, problem: str | None, not_ready: str | None = None, now_s: float = math.nan
    ) -> tuple[bool, str, Transition | None]:
        """Operator arm request; refused while telemetry is not usable, deferred while ``not_ready``
        names what a dive still waits for (``update`` arms when it is ready)."""
        if problem is not None:
            return False, f"cannot arm: {problem}", None
        if self.state == SafetyState.ARMED:
            return True, "already armed", None
        if not_ready is not None:
            if not self.arming:
                self.arming, self.arming_since_s = True, now_s
            self.reason = f"arming: waiting for {not_ready}"
            return True, self.reason, None
        self.latched = False
        self.arming = False
        return True, "armed", self._go(SafetyState.ARMED, "operator armed")

    def _arming(self, problem: str | None, now_s: float, not_ready: str | None) -> Transition | None:
        """A deferred arm request this tick: armed when all is ready, cancelled by a problem that is not a
        loss (a loss keeps it waiting) or by the wait."""
        if problem is not None and is_loss(problem) and not now_s - self.arming_since_s > self.cfg.arm_wait_s:
            self.reason = f"arming: waiting for telemetry ({problem})"
            return None
        if problem is not None or now_s - self.arming_since_s > self.cfg.arm_wait_s:
            why = problem if problem is not None else f"{not_ready} after {self.cfg.arm_wait_s:g} s"
            self.arming = False
            tr = Transition(self.state, self.state, f"not armed: {why}")
            self.reason = tr.reason
            return tr
        if not_ready is not None:
            self.reason = f"arming: waiting for {not_ready}"
            return None
        self.arming, self.latched = False, False
        return self._go(SafetyState.ARMED, "operator armed")

    def disarm(self, reason: str = "operator disarmed") -> Transition | None:
        """Disarm (always accepted); a waiting arm request is cancelled."""
        if self.arming:
            self.arming = False
            if self.state == SafetyState.DISARMED:
                self.reason = reason
                return Transition(self.state, self.state, f"{reason}: arming cancelled")
        self.latched = False
        return self._go(SafetyState.DISARMED, reason)

    @property
    def thrust_allowed(self) -> bool:
        """True only when the controller may drive the thrusters."""
        return self.state == SafetyState.ARMED
