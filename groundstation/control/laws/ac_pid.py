"""ArduPilot's AC_PID on one axis: the inner loop of ArduSub's depth and attitude controllers.

``AC_PID::update_all(target, measurement, dt, limit)`` (libraries/AC_PID/AC_PID.cpp):

    target_f += a_T (target - target_f)                 (FLTT; off: target_f = target)
    error    += a_E ((target_f - measurement) - error)   (FLTE)
    deriv    += a_D ((error - error_last) / dt - deriv)  (FLTD)
    P = kp error,  D = kd deriv,
    I += ki error dt, bounded by +-IMAX; while ``limit`` (the output saturated) I may only shrink
    output = P + I + D

with ArduPilot's first-order ``alpha = dt / (dt + 1 / (2 pi f))`` (f = 0: no filter,
alpha = 1). After ``reset`` the first update takes the error unfiltered with a zero
derivative (``reset_filter``: no derivative kick). ``update(..., set_output=y)``
sets the integrator so that this update's output is ``y`` (``set_integrator``,
bounded by IMAX): a bumpless start. Units are the caller's (SI here).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from groundstation.core.jit import jittable

_TWO_PI = 2.0 * math.pi


@jittable
def lowpass_alpha(dt_s: float, hz: float) -> float:
    """ArduPilot's ``calc_lowpass_alpha_dt``; 1 (no filter) for hz <= 0."""
    return dt_s / (dt_s + 1.0 / (_TWO_PI * hz)) if hz > 0.0 else 1.0


@jittable
def filtered(
    reset: bool, err: float, der: float, error: float, alpha_err: float, alpha_der: float, dt_s: float
) -> tuple[float, float]:
    """AC_PID's input stage: (error low-passed (FLTE), its derivative low-passed (FLTD)).

    On a reset (``reset_filter``) the first error is taken unfiltered and the
    derivative is 0, so there is no derivative kick.
    """
    if reset:
        return error, 0.0
    low = err + alpha_err * (error - err)
    return low, der + alpha_der * ((low - err) / dt_s - der)


@jittable
def clamp(x: float, bound: float) -> float:
    """x bounded to [-bound, bound]."""
    return min(bound, max(-bound, x))


@dataclass(frozen=True, slots=True)
class AcPidGains:
    """One AC_PID: gains, integrator bound and filters (units: output per error unit).

    Attributes:
        p, i, d: gains (per error, per error second, per error rate).
        imax: bound of the integrator (output units, >= 0).
        target_hz, error_hz, d_hz: FLTT, FLTE, FLTD low-pass cut-offs, Hz (0 = off).
    """

    p: float
    i: float
    d: float
    imax: float
    target_hz: float = 0.0
    error_hz: float = 0.0
    d_hz: float = 0.0

    def floats(self) -> tuple[float, ...]:
        """(p, i, d, imax, target_hz, error_hz, d_hz): what ``ac_pid_update`` takes."""
        return (self.p, self.i, self.d, self.imax, self.target_hz, self.error_hz, self.d_hz)


P_TARGET, P_ERROR, P_DERIVATIVE, P_INTEGRATOR, P_FRESH, P_DT, P_ALPHA_T, P_ALPHA_E, P_ALPHA_D = range(9)
PID_STATE = 9
"""One AC_PID's state in a float sequence: the filtered target, error and derivative, the integrator,
fresh (1 after a reset), the period the alphas are for, the three alphas."""


@jittable
def ac_pid_reset(st: Any, o: int) -> None:
    """Integrator 0, filters restarted at the next update (ArduPilot ``reset_I`` + ``reset_filter``)."""
    st[o + P_TARGET] = st[o + P_ERROR] = st[o + P_DERIVATIVE] = st[o + P_INTEGRATOR] = 0.0
    st[o + P_FRESH] = 1.0
    st[o + P_DT] = math.nan


@jittable
def ac_pid_update(
    g: tuple[float, ...],
    st: Any,
    o: int,
    target: float,
    measurement: float,
    dt_s: float,
    limit: bool,
    has_set: bool,
    set_output: float,
) -> tuple[float, float, float]:
    """One period of the AC_PID whose state is ``st[o:o + PID_STATE]``: (P, I, D); their sum is the output.

    Args:
        g: ``AcPidGains.floats()``.
        target, measurement: the set-point and the measured value.
        dt_s: period, s (> 0).
        limit: the output saturated last period (the integrator may only shrink).
        has_set, set_output: make this update's output ``set_output`` (bumpless start).
    """
    p_gain, i_gain, d_gain, imax, target_hz, error_hz, d_hz = g
    if dt_s != st[o + P_DT]:
        st[o + P_DT] = dt_s
        st[o + P_ALPHA_T] = lowpass_alpha(dt_s, target_hz)
        st[o + P_ALPHA_E] = lowpass_alpha(dt_s, error_hz)
        st[o + P_ALPHA_D] = lowpass_alpha(dt_s, d_hz)
    fresh = st[o + P_FRESH] != 0.0
    if fresh or target_hz <= 0.0:
        st[o + P_TARGET] = target
    else:
        st[o + P_TARGET] += st[o + P_ALPHA_T] * (target - st[o + P_TARGET])
    error, derivative = filtered(
        fresh,
        st[o + P_ERROR],
        st[o + P_DERIVATIVE],
        st[o + P_TARGET] - measurement,
        st[o + P_ALPHA_E],
        st[o + P_ALPHA_D],
        dt_s,
    )
    st[o + P_ERROR], st[o + P_DERIVATIVE], st[o + P_FRESH] = error, derivative, 0.0
    p, d = p_gain * error, d_gain * derivative
    if has_set:
        st[o + P_INTEGRATOR] = clamp(set_output - p - d, imax)
    elif not limit or st[o + P_INTEGRATOR] * error < 0.0:  # shrink-only while limited
        st[o + P_INTEGRATOR] = clamp(st[o + P_INTEGRATOR] + error * i_gain * dt_s, imax)
    return p, st[o + P_INTEGRATOR], d


class AcPid:
    """One AC_PID (``update`` once per control period; the equations are ``ac_pid_update``)."""

    __slots__ = ("g", "st", "_g")

    def __init__(self, g: AcPidGains) -> None:
        self.g = g
        self._g = g.floats()
        self.st = [0.0] * PID_STATE
        self.reset()

    def reset(self) -> None:
        """Integrator 0, filters restarted at the next update (ArduPilot ``reset_I`` + ``reset_filter``)."""
        ac_pid_reset(self.st, 0)

    @property
    def integrator(self) -> float:
        """I, output units."""
        return self.st[P_INTEGRATOR]

    def update(
        self, target: float, measurement: float, dt_s: float, limit: bool, set_output: float | None = None
    ) -> tuple[float, float, float]:
        """One period: (P, I, D); their sum is the output.

        Args:
            target, measurement: the set-point and the measured value.
            dt_s: period, s (> 0).
            limit: the output saturated last period (the integrator may only shrink).
            set_output: make this update's output this value (bumpless start), or None.
        """
        return ac_pid_update(
            self._g, self.st, 0, target, measurement, dt_s, limit, set_output is not None, set_output or 0.0
        )
