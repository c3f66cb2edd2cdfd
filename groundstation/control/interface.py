"""The one controller interface the loop uses, and the records that cross it.

Every controller (PD, RPD, PID, and any later one) is an object with

    name: str                       its registry name
    axes: AxisSet                   the axes it closes the loop on, e.g. ("z",)
    reset(meas, applied_body)       (re)engage; bumpless to ``applied_body`` when given
    step(meas, ref, dt_s)           -> ControlOutput (body wrench + per-axis terms)
    notify_applied(body, saturated) what the allocation delivered this tick
    gains()                         its gains as a flat dict (keys of its schema)

``meas`` is a ``PoseMeasurement`` (the estimate of eta and eta_dot, earth
frame), ``ref`` a ``PoseReference``; the output's ``wrench_body`` is
tau = J^T tau_eta, the body wrench the allocation receives (docs/design.md §1).
A heave-only law computes the earth-frame heave force F_z and maps it with
``heave_wrench`` (tau = F_z R^T e_z, no moments); it reads back what was
delivered with ``delivered_heave_n``. Names: SI units, NED (z is depth,
positive down); per-axis terms are N (x, y, z) or N m (roll, pitch, yaw).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import Any, NamedTuple, Protocol

from groundstation.core.frames import down_row
from groundstation.core.jit import jittable
from groundstation.core.types import AXES, HEAVE_ONLY, AxisSet, PoseReference

Vec = tuple[float, ...]


@functools.lru_cache(maxsize=64)
def _indices(axes: AxisSet) -> tuple[int, ...]:
    """The eta indices of an axis set."""
    return tuple(AXES.index(a) for a in axes)


NAN6: Vec = (math.nan,) * 6
ZERO6: Vec = (0.0,) * 6


class PoseMeasurement(NamedTuple):
    """What a controller sees each tick: the estimated pose and its rate (earth frame).

    Attributes:
        eta: [x, y, z, roll, pitch, yaw], m / rad; NaN where there is no source
            (x, y without a position fix).
        eta_dot: its rate, m/s / rad/s (NaN where unknown).
        accel: the measured earth-frame acceleration of the linear axes over the interval since
            the previous sample, m/s^2 (x, y, z: NED, gravity removed; from the IMU's integral,
            ``core.imu``), NaN where there is no accelerometer; the angular axes are NaN.
    """

    eta: Vec
    eta_dot: Vec
    accel: Vec = NAN6

    @staticmethod
    def heave(depth_m: float, depth_rate_m_s: float, roll_rad: float = 0.0, pitch_rad: float = 0.0) -> PoseMeasurement:
        """Depth and its rate, with the attitude the heave wrench needs (other axes unknown)."""
        return PoseMeasurement(
            (math.nan, math.nan, depth_m, roll_rad, pitch_rad, math.nan),
            (math.nan, math.nan, depth_rate_m_s, math.nan, math.nan, math.nan),
        )

    @property
    def depth_m(self) -> float:
        """z, m, positive down."""
        return self.eta[2]

    @property
    def depth_rate_m_s(self) -> float:
        """z_dot, m/s, positive down."""
        return self.eta_dot[2]

    def finite_on(self, axes: AxisSet) -> bool:
        """True when eta and eta_dot are finite on every axis of ``axes``."""
        eta, eta_dot, isfinite = self.eta, self.eta_dot, math.isfinite
        for i in _indices(axes):
            if not (isfinite(eta[i]) and isfinite(eta_dot[i])):
                return False
        return True


class AxisTerms(NamedTuple):
    """One axis of one controller step, earth frame (N or N m; m or rad).

    A NamedTuple (cheap to build: a six-axis step makes six per tick). ``command``
    is the earth-frame force (moment) asked of this axis, before the
    allocation. For PD and RPD it is ``feedforward + p_term + d_term +
    disturbance_term + sign_term``; PID reports its integrator as the
    disturbance term.

    Attributes:
        command: tau_eta on this axis.
        feedforward: M eta_dd_d + C eta_dot_d + D eta_dot_d + g (eqs. 9, 27).
        p_term: -Kp e.
        d_term: -Kd e_dot.
        disturbance_term: -M d_hat (eq. 27).
        sign_term: -K_hat Sign(e_dot) (eq. 27).
        disturbance_est: the observer's d_hat (Xi_hat), m/s^2 or rad/s^2 (eq. 26).
        error: e = eta - eta_d.
        error_rate: e_dot = eta_dot - eta_dot_d.
    """

    command: float = 0.0
    feedforward: float = 0.0
    p_term: float = 0.0
    d_term: float = 0.0
    disturbance_term: float = 0.0
    sign_term: float = 0.0
    disturbance_est: float = 0.0
    error: float = 0.0
    error_rate: float = 0.0


IDLE = AxisTerms()
"""The terms of an axis no controller is driving."""


class TermsByColumn(Sequence[AxisTerms]):
    """Per-axis terms kept as the law's kernel wrote them: after the six floats of the body wrench,
    one six-float column per field of ``AxisTerms`` (eta order); the ``AxisTerms`` of an axis is
    made when it is read, so a step does not pay for records nobody looks at.

    Args:
        flat: the kernel's output (``rpd_law.TERMS`` floats: a float array, or a list).
        picks: the eta indices of the axes this sequence holds, in order.
    """

    __slots__ = ("_flat", "_picks")

    def __init__(self, flat: Sequence[float], picks: tuple[int, ...]) -> None:
        self._flat, self._picks = flat, picks

    def __len__(self) -> int:
        return len(self._picks)

    def __getitem__(self, k: int) -> AxisTerms:  # type: ignore[override]
        o = 6 + self._picks[k]
        values = self._flat[o : o + 54 : 6]
        return AxisTerms(*(values.tolist() if hasattr(values, "tolist") else values))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Sequence) and tuple(self) == tuple(other)

    def __repr__(self) -> str:
        return f"TermsByColumn({list(self)!r})"


class ControlOutput(NamedTuple):
    """The result of one controller step.

    Attributes:
        wrench_body: tau = J^T tau_eta, six floats [X, Y, Z, K, M, N] (N, N m).
        axes: the axes the controller drove.
        terms: one ``AxisTerms`` per axis of ``axes``, same order (a tuple, or ``TermsByColumn``).
        k_hat: the adaptive sign gain K_hat (eq. 28), N (0 without one).
        saturated: the allocation reported saturation last tick (or the law clamped itself).
    """

    wrench_body: Vec
    axes: AxisSet
    terms: Sequence[AxisTerms]
    k_hat: float = 0.0
    saturated: bool = False

    def axis(self, name: str) -> AxisTerms:
        """The terms of axis ``name`` (``IDLE`` when the controller does not drive it)."""
        return self.terms[self.axes.index(name)] if name in self.axes else AxisTerms()

    @property
    def heave(self) -> AxisTerms:
        """The z axis terms."""
        return self.axis("z")


@jittable
def heave_wrench(force_n: float, roll_rad: float, pitch_rad: float) -> Vec:
    """Body wrench J^T [0, 0, F_z, 0, 0, 0] = F_z R^T e_z (no moments) of an earth heave force."""
    r0, r1, r2 = down_row(roll_rad, pitch_rad)
    return (r0 * force_n, r1 * force_n, r2 * force_n, 0.0, 0.0, 0.0)


@jittable
def delivered_heave_n(wrench_body: Sequence[float], roll_rad: float, pitch_rad: float) -> float:
    """The earth-frame heave force e_z^T R f of a body wrench, N, positive down."""
    r0, r1, r2 = down_row(roll_rad, pitch_rad)
    return r0 * wrench_body[0] + r1 * wrench_body[1] + r2 * wrench_body[2]


def heave_output(terms: AxisTerms, meas: PoseMeasurement, k_hat: float = 0.0, saturated: bool = False) -> ControlOutput:
    """The output of a heave-only law: its terms, and its command as a body wrench (``heave_wrench``)."""
    eta, f = meas.eta, terms.command
    r0, r1, r2 = down_row(eta[3], eta[4])
    return ControlOutput((r0 * f, r1 * f, r2 * f, 0.0, 0.0, 0.0), HEAVE_ONLY, (terms,), k_hat, saturated)


class Controller(Protocol):
    """The interface every controller offers the loop (see the module docstring)."""

    name: str
    axes: AxisSet

    def reset(self, meas: PoseMeasurement, applied_body: Vec | None) -> None:
        """(Re)engage: restart internal state; the first output ~= ``applied_body`` when given."""

    def step(self, meas: PoseMeasurement, ref: PoseReference, dt_s: float) -> ControlOutput:
        """One tick: the body wrench and the per-axis terms."""

    def notify_applied(self, applied_body: Vec, saturated: bool) -> None:
        """The body wrench actually delivered this tick (after allocation/saturation)."""

    def gains(self) -> dict[str, Any]:
        """The controller's gains, the keys of its registry schema."""
