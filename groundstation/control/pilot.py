"""Pilot input: open-loop commands on the free axes, set-point moves on the closed-loop ones.

An operator (TUI keys, the ``pilot`` operator command, a gamepad bridge)
sends stick values in [-1, 1] for surge, sway, heave and yaw. Each value
holds until the dead-man timeout, then falls back to zero (``PilotHold``).
``split`` turns them into, per axis:

* an axis under closed-loop control: a set-point rate (earth frame) that the
  reference stage integrates (``ReferencePlayer.drift``): surge and sway move
  the x, y set-point forward and sideways in the heading frame, heave the
  depth, yaw the heading. The controller itself never sees the stick.
* a free axis (not controlled): an open-loop body force or moment, a fraction
  of the thrusters' authority on that axis (surge X, sway Y, yaw N), as
  ArduSub's MANUAL mode gives the pilot.

Units: sticks 1; rates m/s, rad/s; forces N, moments N m. Pure: times are passed in.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from groundstation.core.types import AxisSet

STICKS = ("surge", "sway", "heave", "yaw")
"""The pilot's inputs, each in [-1, 1] (surge forward, sway starboard, heave down, yaw clockwise)."""


@dataclass(frozen=True, slots=True)
class PilotConfig:
    """How far a full stick moves the vehicle or its set-point.

    Attributes:
        timeout_s: dead-man: a stick value older than this is zero, s.
        speed_xy_m_s: set-point speed of a full surge/sway stick on closed-loop x, y.
        speed_z_m_s: set-point speed of a full heave stick (depth is always closed-loop).
        yaw_rate_rad_s: set-point turn rate of a full yaw stick on closed-loop yaw.
        authority: fraction of the thrusters' authority a full stick commands on a free axis.
    """

    timeout_s: float = 0.5
    speed_xy_m_s: float = 0.25
    speed_z_m_s: float = 0.2
    yaw_rate_rad_s: float = math.radians(20.0)
    authority: float = 0.5


@dataclass(frozen=True, slots=True)
class Sticks:
    """One set of stick values (each in [-1, 1])."""

    surge: float = 0.0
    sway: float = 0.0
    heave: float = 0.0
    yaw: float = 0.0

    def any(self) -> bool:
        """True when a stick is off centre."""
        return bool(self.surge or self.sway or self.heave or self.yaw)


ZERO = Sticks()


def parse_sticks(args: Mapping[str, object]) -> Sticks:
    """Sticks from an operator request's arguments (missing ones 0).

    Raises:
        ValueError: an unknown name, or a value that is not a finite number in [-1, 1].
    """
    unknown = [k for k in args if k not in STICKS and k != "timeout_s"]
    if unknown:
        raise ValueError(f"unknown pilot input {unknown[0]!r}; expected {', '.join(STICKS)}")
    values = {}
    for k in STICKS:
        v = args.get(k, 0.0)
        if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and -1.0 <= v <= 1.0):
            raise ValueError(f"pilot {k} must be a number in [-1, 1], got {v!r}")
        values[k] = float(v)
    return Sticks(**values)


class PilotHold:
    """The newest sticks and when they arrived; ``at(now)`` applies the dead-man timeout."""

    __slots__ = ("sticks", "since_s", "timeout_s")

    def __init__(self, timeout_s: float) -> None:
        self.sticks, self.since_s, self.timeout_s = ZERO, -math.inf, timeout_s

    def set(self, sticks: Sticks, now_s: float, timeout_s: float | None = None) -> None:
        """New stick values, held until ``timeout_s`` (default: the configured one) after ``now_s``."""
        self.sticks, self.since_s = sticks, now_s
        self.timeout_s = self.timeout_s if timeout_s is None else timeout_s

    def at(self, now_s: float) -> Sticks:
        """The sticks in force at ``now_s`` (zero once the dead-man timeout has passed)."""
        if now_s - self.since_s > self.timeout_s:
            self.sticks = ZERO
        return self.sticks


@dataclass(frozen=True, slots=True)
class PilotSplit:
    """The sticks split by axis kind.

    Attributes:
        body_wrench: open-loop body wrench on the free axes, six floats (N, N m).
        rates: set-point rates on the closed-loop axes, earth frame, six floats (m/s, rad/s).
    """

    body_wrench: tuple[float, ...]
    rates: tuple[float, ...]


NONE = PilotSplit((0.0,) * 6, (0.0,) * 6)


def split(s: Sticks, axes: AxisSet, yaw_rad: float, authority: Mapping[str, float], cfg: PilotConfig) -> PilotSplit:
    """Open-loop wrench for the free axes and set-point rates for the controlled ones (module docstring).

    Args:
        s: stick values.
        axes: the axes under closed-loop control.
        yaw_rad: the heading, rad (turns surge/sway into north/east set-point rates).
        authority: the thrusters' force or moment about "x", "y", "yaw" (N, N m).
        cfg: scales.
    """
    if not s.any():
        return NONE
    wrench, rates = [0.0] * 6, [0.0] * 6
    if "x" in axes:  # x and y come together ("all")
        c, si = math.cos(yaw_rad), math.sin(yaw_rad)
        rates[0] = cfg.speed_xy_m_s * (c * s.surge - si * s.sway)
        rates[1] = cfg.speed_xy_m_s * (si * s.surge + c * s.sway)
    else:
        wrench[0] = cfg.authority * authority.get("x", 0.0) * s.surge
        wrench[1] = cfg.authority * authority.get("y", 0.0) * s.sway
    rates[2] = cfg.speed_z_m_s * s.heave
    if "yaw" in axes:
        rates[5] = cfg.yaw_rate_rad_s * s.yaw
    else:
        wrench[5] = cfg.authority * authority.get("yaw", 0.0) * s.yaw
    return PilotSplit(tuple(wrench), tuple(rates))
