"""The accelerometer-aided disturbance estimate: the SM-ESO's (or ESO's) Xi_hat blended with the
accelerometer's direct measurement by a complementary pair (docs/design.md §15).

The accelerometer gives the earth-frame acceleration a_meas over the last interval; with
the part the model knows (eq. 25's F + G tau, tau the wrench delivered over that interval)
subtracted it is a direct measurement of the lumped disturbance:

    y_a = a_meas - (F + G tau_applied) = Xi + b + n        (b: the accelerometer's bias, n: noise)

The depth-based observer's Xi_hat (eq. 26) is right at low frequency and late or noisy
above its bandwidth; y_a is right above and offset by b at DC. The blend

    Xi_blend = L(s) Xi_hat + H(s) y_a,   L(s) = wc / (s + wc),   H(s) = 1 - L(s) = s / (s + wc)

takes each where it is right: H(0) = 0 rejects a constant b, and above wc the estimate
is the accelerometer's. The accelerometer's path is low-passed first,

    y_f = Q(s) y_a,   Q(s) = wq / (s + wq),   Xi_blend = L Xi_hat + H y_f

because y_a is the disturbance only where the applied wrench the law subtracts is the
one that acted: the thrusters' lag and the link's delay are not in G tau_applied, and
a disturbance observer whose filter passes frequencies where that actuator error is
of order one feeds the law's own output back at unity gain (the Q-filter condition of
the disturbance-observer literature, |Q(jw) Delta(jw)| < 1, e.g. Sariyildiz, Oboe and
Ohnishi, IEEE TIE 67(3), 2020). wq is set below the actuator's bandwidth (thruster lag
~70 ms, delay ~20 ms: ~10 rad/s). Written as Xi_blend = y_f + e with e = L(Xi_hat - y_f),
two states per axis, each low-pass discretised exactly at the step's dt:

    y_f,k = y_f,k-1 + (1 - exp(-wq dt)) (y_a,k - y_f,k-1)
    e_k   = e_{k-1} + (1 - exp(-wc dt)) (Xi_hat_k - y_f,k - e_{k-1})
    Xi_blend_k = y_f,k + e_k

started at y_f = y_a and e = Xi_hat - y_a (the first blend equals Xi_hat). e is the
estimate of -b, the accelerometer's bias (plus the slow part of the observer's error).
For ``accel_warmup_s`` after the start the estimate is the observer's as it is
(e = Xi_hat - y_f: the SM-ESO converges in finite time from its start, and that
transient must not be averaged into the bias); then, a constant being best estimated
by the mean of all that was seen, e is the running mean of Xi_hat - y_f (gain 1/(k+1)
at the k-th step after the warm-up) until 1/(k+1) falls below 1 - exp(-wc dt), after
about 1/(wc dt) steps, and the low-pass L from there: the bias is learnt at the rate
the data allow instead of only at wc. Without a measurement
(no accelerometer, a gap) the estimate is Xi_hat and the filter restarts on the next one.
The observer itself is untouched: its finite-time convergence (eqs. 25-26) holds as
before, and the blend is a stable first-order filter of its bounded output.
The wrench the law subtracts is the one that acted on the vehicle over the interval: the
loop already hands the observer the delivered wrench (after ``actuation_delay_s``), and
the blend passes it through the thrusters' first-order lag (time constant T, the
preset's ``thruster.time_constant_s``: ``accel_lag_s``), taking its mean over the
interval as the accelerometer's sample is a mean (``lag_mean``). Without it the
tick-to-tick changes of the command, which the thrusters smooth, appear in y_a as
disturbance and the law feeds them back.

``blend_step`` and ``lag_mean`` (plain floats, ``@jittable``) are the one implementation, used by RPD's law
(``control.laws.rpd_law``) and ADRC's (``control.laws.adrc``).
"""

from __future__ import annotations

import math

from groundstation.control import schema
from groundstation.control.schema import Gain
from groundstation.core.jit import jittable

BLEND_GAINS: schema.Schema = (
    Gain(
        "accel_blend_rad_s",
        "rad/s",
        "crossover wc of the accelerometer-aided disturbance estimate: L = wc/(s+wc) on the observer's, "
        "H = s/(s+wc) on the accelerometer's (0: the observer alone, the paper)",
        low=0.0,
        high=1000.0,
    ),
    Gain(
        "accel_filter_rad_s",
        "rad/s",
        "wq of the low-pass Q = wq/(s+wq) on the accelerometer's disturbance measurement, below the "
        "thrusters' bandwidth (the disturbance-observer stability condition)",
        low=0.0,
        low_open=True,
        high=1000.0,
    ),
    Gain(
        "accel_lag_s",
        "s",
        "time constant of the thrusters' first-order lag the blend applies to the delivered wrench "
        "(default: the preset's thruster.time_constant_s; 0: none)",
        low=0.0,
        high=2.0,
    ),
    Gain(
        "accel_warmup_s",
        "s",
        "time after the start during which the estimate is the observer's alone (its own convergence), "
        "before the accelerometer's bias is learnt",
        low=0.0,
        high=60.0,
    ),
)
"""The blend's gains (docs/design.md §15)."""


@jittable
def lag_mean(x0: float, u: float, lag_s: float, dt_s: float) -> tuple[float, float]:
    """A first-order lag x' = (u - x) / T from ``x0`` under a constant ``u`` over ``dt_s``: (the mean
    of x over the interval, x at its end); ``lag_s`` <= 0: (u, u)."""
    if lag_s <= 0.0 or dt_s <= 0.0:
        return u, u
    decay = math.exp(-dt_s / lag_s)
    return u + (x0 - u) * lag_s / dt_s * (1.0 - decay), u + (x0 - u) * decay


@jittable
def blend_alpha(wc_rad_s: float, dt_s: float) -> float:
    """1 - exp(-wc dt): the low-pass's step at ``dt_s`` (0 for dt <= 0)."""
    if dt_s <= 0.0:
        return 0.0
    return 1.0 - math.exp(-wc_rad_s * dt_s)


@jittable
def blend_step(
    alpha_c: float,
    alpha_q: float,
    warmup_steps: float,
    e: float,
    y_f: float,
    count: float,
    xi_hat: float,
    y_a: float,
) -> tuple[float, float, float, float]:
    """One step of the blend: (e, y_f, count, Xi_blend) from the observer's ``xi_hat`` and the measured ``y_a``.

    Args:
        alpha_c: ``blend_alpha(wc, dt)`` of this step (the complementary pair's low-pass L).
        alpha_q: ``blend_alpha(wq, dt)`` (the accelerometer path's low-pass Q).
        warmup_steps: steps after the start during which the estimate is the observer's (``accel_warmup_s / dt``).
        e: L(Xi_hat - y_f) at the previous step (ignored when ``count`` is 0).
        y_f: Q y_a at the previous step (ignored when ``count`` is 0).
        count: measurements taken since the blend started (0: start now).
        xi_hat: the observer's estimate now, m/s^2.
        y_a: a_meas - (F + G tau_applied) over the last interval, m/s^2.
    """
    if count > 0.0:
        y_f = y_f + alpha_q * (y_a - y_f)
        learnt = count - warmup_steps
        if learnt < 0.0:  # warming up: the observer's estimate as it is
            e = xi_hat - y_f
        else:
            e = e + max(alpha_c, 1.0 / (learnt + 1.0)) * (xi_hat - y_f - e)
    else:
        y_f = y_a
        e = xi_hat - y_a
    return e, y_f, count + 1.0, y_f + e
