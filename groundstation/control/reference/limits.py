"""Default depth-change limits of a vehicle, from its thrust margin (pure).

A depth change must not ask more of the vertical thrusters than they have
left over the weight/buoyancy offset, or it saturates them (on a BlueROV2 a
saturated vertical command leaves nothing for attitude). Along a shaped
reference (``shaper``) the heave force the feed-forward of eqs. 9 and 27 asks
is, with the heave reduction of design.md §6,

    tau_z = m_z z_dd_d + d(z_dot_d) z_dot_d + g_z,   m_z = m + |Z_wdot|,   g_z = B - W,

so the margins of the vertical thrusters (``allocation.thrust_capacity`` on Z)
are, descending and ascending,

    down = F_down - (B - W),   up = F_up + (B - W).

``default_limits`` gives a depth change ``THRUST_SHARE`` of the smaller
margin (the rest is for the feedback, disturbances and the other axes),
half of it for acceleration and half for drag at full speed:

    accel = min(PILOT_ACCEL_Z, share margin / 2 m_z),
    speed: d(v) v = share margin_dir / 2 (largest v),
    jerk  = PSC_JERK_Z,

capped by ArduSub's own defaults (PILOT_ACCEL_Z 100 cm/s^2, AC_PosControl's
PSC_JERK_Z 5 m/s^3). A preset's ``[reference]`` table may set each limit
(``config.reference``); ``peak_force_n`` is what a set of limits asks at most.
Units SI.
"""

from __future__ import annotations

import math

from groundstation.control.allocation import thrust_capacity
from groundstation.control.reference.shaper import ShaperLimits
from groundstation.core.model import HeaveParams, heave_params
from groundstation.core.params import VehicleParams

THRUST_SHARE = 0.5
"""Share of the smaller vertical thrust margin a depth change may use by default."""

ARDUSUB_PILOT_ACCEL_Z_M_S2 = 1.0
"""ArduSub's PILOT_ACCEL_Z default, 100 cm/s^2 (ArduSub/config.h PILOT_ACCEL_Z_DEFAULT)."""

ARDUSUB_JERK_Z_M_S3 = 5.0
"""AC_PosControl's PSC_JERK_Z default, 5 m/s^3 (POSCONTROL_JERK_Z), the jerk ALT_HOLD's target moves with."""

Z = 2
"""The heave axis in the body wrench (Z, + down)."""


def vertical_margins_n(params: VehicleParams) -> tuple[float, float]:
    """(descending, ascending) force the vertical thrusters have left over the hold force B - W, N."""
    down, up = thrust_capacity(params, Z)
    restoring = params.buoyancy_n - params.weight_n
    return down - restoring, up + restoring


def _drag_speed(heave: HeaveParams, force_n: float) -> float:
    """The speed at which the heave drag d(v) v = |Z_w| v + |Z_|w|w|| v^2 equals ``force_n``, m/s."""
    lin, quad = heave.linear_damping_n_s_m, heave.quadratic_damping_n_s2_m2
    if quad > 0.0:
        return (math.sqrt(lin * lin + 4.0 * quad * force_n) - lin) / (2.0 * quad)
    return force_n / lin if lin > 0.0 else math.inf


def default_limits(params: VehicleParams, share: float = THRUST_SHARE, cap_speed_m_s: float = 1.0) -> ShaperLimits:
    """The limits of the module docstring for ``params`` (speeds also at most ``cap_speed_m_s``).

    Raises:
        ValueError: the vertical thrusters cannot even hold the vehicle (no margin).
    """
    down, up = vertical_margins_n(params)
    if not (down > 0.0 and up > 0.0):
        raise ValueError(
            f"vehicle {params.name!r}: the vertical thrusters have no margin over the buoyancy offset "
            f"(descending {down:.1f} N, ascending {up:.1f} N)"
        )
    heave = heave_params(params)
    budget = share * min(down, up)
    return ShaperLimits(
        speed_down_m_s=min(cap_speed_m_s, _drag_speed(heave, 0.5 * share * down)),
        speed_up_m_s=min(cap_speed_m_s, _drag_speed(heave, 0.5 * share * up)),
        accel_m_s2=min(ARDUSUB_PILOT_ACCEL_Z_M_S2, 0.5 * budget / heave.mass_kg),
        jerk_m_s3=ARDUSUB_JERK_Z_M_S3,
    )


def peak_force_n(params: VehicleParams, limits: ShaperLimits) -> tuple[float, float]:
    """(descending, ascending) largest feed-forward force over the hold force a change within ``limits``
    asks: m_z accel plus the drag at full speed in that direction, N (a bound: both at once)."""
    heave = heave_params(params)

    def drag(v: float) -> float:
        return heave.linear_damping_n_s_m * v + heave.quadratic_damping_n_s2_m2 * v * v

    inertia = heave.mass_kg * limits.accel_m_s2
    return inertia + drag(limits.speed_down_m_s), inertia + drag(limits.speed_up_m_s)
