"""Static thruster curve (Blue Robotics T200 class) and its inverse (docs/design.md §9).

A normalised command ``u`` in [-1, 1] (1 = full forward; on ArduSub
``u = (pwm_us - 1500) / 400``) maps to thrust as

    s = (|u| - deadband) / (1 - deadband)     for |u| > deadband, else thrust = 0
    thrust_n = +max_forward_n * s**exponent   for u > 0
    thrust_n = -max_reverse_n * s**exponent   for u < 0

so the curve is continuous, zero inside the deadband, asymmetric and saturates
at |u| = 1. ``command_from_thrust`` is its exact inverse outside the deadband
(any non-zero thrust maps to a command just beyond it) and clamps at the
saturation limits. ``thrust_lag_step`` is the first-order lag the simulator
applies to the thrust. Pure float functions.
"""

from __future__ import annotations

import math

from groundstation.core.jit import jittable
from groundstation.core.params import ThrusterParams


def _finite(value: float, what: str) -> float:
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{what} must be finite, got {value!r}")
    return x


def thrust_limits(tp: ThrusterParams) -> tuple[float, float]:
    """(min_n, max_n): full reverse thrust (negative) and full forward thrust, N."""
    return (-tp.max_reverse_n, tp.max_forward_n)


def thrust_from_command(tp: ThrusterParams, command: float) -> float:
    """Steady-state thrust for a normalised command (clamped to [-1, 1]), N.

    Raises:
        ValueError: if ``command`` is not finite.
    """
    u = min(1.0, max(-1.0, _finite(command, "thruster command")))
    magnitude = abs(u)
    if magnitude <= tp.deadband:
        return 0.0
    s = (magnitude - tp.deadband) / (1.0 - tp.deadband)
    if u > 0.0:
        return tp.max_forward_n * s**tp.exponent
    return -tp.max_reverse_n * s**tp.exponent


def command_from_thrust(tp: ThrusterParams, force_n: float) -> float:
    """The command in [-1, 1] that produces ``force_n`` (inverse of the curve).

    Thrust beyond the limits of ``thrust_limits`` gives +-1; zero gives 0.

    Raises:
        ValueError: if ``force_n`` is not finite.
    """
    f = _finite(force_n, "thrust")
    return curve_command(tp.max_forward_n, tp.max_reverse_n, tp.deadband, tp.exponent, f)


@jittable
def curve_command(max_forward_n: float, max_reverse_n: float, deadband: float, exponent: float, f: float) -> float:
    """``command_from_thrust`` on the curve's floats (a finite ``f``, N): what the allocation kernel calls."""
    if f == 0.0:
        return 0.0
    limit = max_forward_n if f > 0.0 else max_reverse_n
    fraction = min(1.0, abs(f) / limit)
    magnitude = deadband + (1.0 - deadband) * fraction ** (1.0 / exponent)
    return math.copysign(min(1.0, magnitude), f)


def thrust_lag_step(tp: ThrusterParams, thrust_n: float, target_n: float, dt_s: float) -> float:
    """Advance the first-order thrust lag by ``dt_s`` (exact for constant target).

    thrust' = (target - thrust) / time_constant_s; a zero time constant is no lag.

    Args:
        tp: thruster parameters (time_constant_s).
        thrust_n: current thrust, N.
        target_n: steady-state thrust for the current command, N.
        dt_s: step, s (>= 0).
    """
    if dt_s < 0.0:
        raise ValueError(f"dt_s must be >= 0, got {dt_s!r}")
    if tp.time_constant_s <= 0.0:
        return float(target_n)
    alpha = -math.expm1(-dt_s / tp.time_constant_s)
    return thrust_n + (target_n - thrust_n) * alpha
