"""Cascaded depth-hold PID: the structure of ArduSub's ALT_HOLD (AC_PosControl, z axis).

What a BlueROV2 owner flies today. ArduSub's depth hold (``ModeAlthold::control_depth``
-> ``AC_PosControl::update_z_controller``) is a cascade, run here in NED
(z = depth, positive down; ArduPilot's z is up, so every error below is the
ArduPilot one negated, and the output force is positive DOWN):

    v_t = sqrt_controller(z_d - z, POSZ_P, PILOT_ACCEL_Z) (clamped to +-PILOT_SPEED) + z_dot_d
    a_t = VELZ PID(v_t - z_dot)  (AC_PID_Basic: P, I, D on the FLTE-filtered error) + z_dd_d
    F   = hover + ACCZ PID(a_t - a_meas)  (AC_PID: P, I, D on the FLTE-filtered error)

ArduPilot defaults (``libraries/AC_AttitudeControl/AC_PosControl.cpp``, the
``APM_BUILD_ArduSub`` block; ArduCopter's in brackets): POSZ_P 3.0 (1.0) 1/s;
VELZ_P 8.0 (5.0) 1/s, VELZ_I 0, VELZ_D 0, VELZ_IMAX 1000 cm/s^2, VELZ_FLTE 5 Hz,
VELZ_FLTD 5 Hz; ACCZ_P 0.5 (0.5), ACCZ_I 0.1 (1.0), ACCZ_D 0, ACCZ_IMAX 100
(800) permille of throttle, ACCZ_FLTE 20 Hz, ACCZ_FLTD 0 (off). ArduSub
(``ArduSub/config.h``, ``Parameters.cpp``): PILOT_SPEED_UP = PILOT_VELZ_MAX =
500 cm/s (PILOT_SPEED_DN 0 = same), PILOT_ACCEL_Z 100 cm/s^2, and
``MOT_THST_HOVER`` forced to 0.5 ("ROVs are neutral buoyancy"), i.e. zero
thrust: ArduSub does not learn a hover throttle (HOVER_LEARN is disabled for
Sub); the accel integrator carries the net buoyancy, its IMAX raised to
hover * 1000 = 500 permille (``update_z_controller``: "ensure imax is always
large enough to overpower hover throttle").

Scaling to this vehicle (``default_pid_gains``). POSZ_P and VELZ_P are
unit-free rates (1/s) and carry over unchanged; cm -> m only rescales the
limits (5 m/s, 1 m/s^2). The accel PID outputs permille of throttle per
cm/s^2. ArduSub's throttle t in [0, 1] drives the thrusters bidirectionally,
``2 (t - 0.5)`` in [-1, 1] (``AP_Motors::get_throttle_bidirectional``), so
one permille is ``0.002 F`` newtons, F the symmetric vertical thrust (the
thrust curve taken as linear: the ground station inverts it, ArduSub does
not). The dimensionless gain of the accel loop is ``L = kp_a / m_z`` with
kp_a in N per m/s^2 and m_z = m + |Z_wdot| the heave mass.

* ``scale="mass"`` (default): keep the L that ArduSub's defaults have on the
  vehicle they were tuned for, the BlueROV2 (F = 80.4 N, m_z = 26.07 kg:
  L = 0.5e-3 * 2 * 80.4 / 0.01 / 26.07 = 0.308), so
  ``kp_a = ACCZ_P * 0.2 F_ref * m_z / m_z_ref`` and likewise I and D
  (leonard: 20.6 N/(m/s^2), 4.12 N/(m/s^2 s)). The cascade then behaves on
  this vehicle as ArduSub does on a BlueROV2.
* ``scale="thrust"``: ``kp_a = ACCZ_P * 0.2 F``, F this vehicle's own
  vertical thrust (``heave_thrust_capacity_n``): ArduSub's parameters flashed
  unchanged onto this vehicle (leonard: L = 0.18, bluerov2_heavy: 0.50).

IMAX is this vehicle's F either way (500 permille = full thrust one way).
The hover force is 0 N (ArduSub), or the nominal g_z = B - W when given
(``hover_from_model``).

Acceleration measurement. ArduSub closes the accel loop on the IMU's vertical
acceleration (INS_ACCEL_FILTER 20 Hz, ``AP_InertialSensor``). With
``imu_accel`` = 1 (the default) and a vehicle that reports its accelerometer
(``PoseMeasurement.accel``: the IMU's earth-frame acceleration, the mean over
the tick's interval, which averages as much as a 20 Hz filter at 50 Hz ticks)
``a_meas`` is that; otherwise (no accelerometer, or ``imu_accel`` = 0) it is the
backward difference of the depth rate, filtered at ``accel_diff_filter_hz``
(1 Hz: on the paper profile that is as smooth as a Kalman acceleration
estimate; at 20 Hz the command chatters three times as much, with the same
RMSE), the one stand-in that is not ArduSub's.

Anti-windup as ``AC_PID::update_i``: while the output is saturated (own
clamp, or ``notify_applied(..., saturated=True)`` from the allocation) the
accel integrator may only shrink; the velocity integrator may not grow in the
saturated direction (``AC_PID_Basic``). Filters are reset on engagement
(``reset_filter``: the first error is taken unfiltered, derivative 0), so
there is no derivative kick. Attitude is not used: the force is earth-frame
and the loop maps it to the body (ArduPilot's angle boost does the same job).

Units: m, m/s, m/s^2, N, s, Hz. The filters are ArduPilot's first-order
``alpha = dt / (dt + 1 / (2 pi f))`` (f = 0: no filter).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any, Literal

import numpy as np

from groundstation.control import schema
from groundstation.control.allocation import thrust_capacity
from groundstation.control.interface import (
    AxisTerms,
    ControlOutput,
    PoseMeasurement,
    TermsByColumn,
    Vec,
    delivered_heave_n,
    heave_output,
    heave_wrench,
)
from groundstation.control.laws.ac_pid import (
    PID_STATE,
    AcPidGains,
    ac_pid_reset,
    ac_pid_update,
    clamp,
    filtered,
    lowpass_alpha,
)
from groundstation.control.laws.rpd_law import terms_buffer
from groundstation.control.schema import Gain
from groundstation.core import jit as jit_mode
from groundstation.core.jit import jit, jittable
from groundstation.core.model import HeaveParams, heave_params
from groundstation.core.params import VehicleParams
from groundstation.core.types import HEAVE_ONLY, PoseReference

# ArduSub defaults, in ArduPilot's units (sources in the module docstring).
ARDUSUB_POSZ_P = 3.0  # 1/s
ARDUSUB_VELZ_P = 8.0  # (cm/s^2)/(cm/s) = 1/s
ARDUSUB_VELZ_I = 0.0  # 1/s^2
ARDUSUB_VELZ_D = 0.0  # unit-free
ARDUSUB_VELZ_IMAX_CM_S2 = 1000.0
ARDUSUB_VELZ_FLTE_HZ = 5.0
ARDUSUB_VELZ_FLTD_HZ = 5.0
ARDUSUB_ACCZ_P = 0.5  # permille of throttle per cm/s^2
ARDUSUB_ACCZ_I = 0.1  # permille per (cm/s^2 s)
ARDUSUB_ACCZ_D = 0.0  # permille per cm/s^3
ARDUSUB_ACCZ_IMAX = 100.0  # permille; raised to THST_HOVER * 1000 at run time
ARDUSUB_ACCZ_FLTE_HZ = 20.0
ARDUSUB_ACCZ_FLTD_HZ = 0.0
ARDUSUB_THST_HOVER = 0.5  # throttle 0..1; 0.5 = neutral
ARDUSUB_PILOT_SPEED_CM_S = 500.0
ARDUSUB_PILOT_ACCEL_Z_CM_S2 = 100.0

# The vehicle ArduSub's defaults were tuned on: BlueROV2, vectored frame (docs/design.md §9,
# config/vehicles/bluerov2.toml): m + |Z_wdot| = 11.5 + 14.57 kg (Wu 2018), two vertical
# T200s at 16 V, 40.2 N each in their weaker (reverse) direction (Blue Robotics data).
BLUEROV2_HEAVE_MASS_KG = 26.07
BLUEROV2_VERTICAL_THRUST_N = 80.4

_POS, _NONNEG = {"low": 0.0, "low_open": True}, {"low": 0.0}
PID_GAINS: schema.Schema = (
    Gain("pos_p_1_s", "1/s", "PSC_POSZ_P: velocity correction per depth error", **_POS),
    Gain("vel_p_1_s", "1/s", "PSC_VELZ_P: acceleration per velocity error", **_POS),
    Gain("accel_p_kg", "N/(m/s^2)", "PSC_ACCZ_P scaled to the vehicle: force per acceleration error", **_POS),
    Gain("accel_i_kg_per_s", "N/(m/s^2 s)", "PSC_ACCZ_I scaled: force per integrated acceleration error", **_POS),
    Gain("accel_imax_n", "N", "bound of the acceleration integrator (IMAX)", **_NONNEG),
    Gain("vel_i_1_s2", "1/s^2", "PSC_VELZ_I: velocity integrator gain", **_NONNEG),
    Gain("vel_d", "1", "PSC_VELZ_D: acceleration per velocity-error rate", **_NONNEG),
    Gain("vel_imax_m_s2", "m/s^2", "PSC_VELZ_IMAX: bound of the velocity integrator", **_NONNEG),
    Gain("vel_error_filter_hz", "Hz", "PSC_VELZ_FLTE: low-pass on the velocity error (0 = off)", **_NONNEG),
    Gain("vel_d_filter_hz", "Hz", "PSC_VELZ_FLTD: low-pass on its derivative (0 = off)", **_NONNEG),
    Gain("accel_d_kg_s", "N/(m/s^3)", "PSC_ACCZ_D scaled: force per acceleration-error rate", **_NONNEG),
    Gain("accel_error_filter_hz", "Hz", "PSC_ACCZ_FLTE: low-pass on the acceleration error (0 = off)", **_NONNEG),
    Gain("accel_d_filter_hz", "Hz", "PSC_ACCZ_FLTD: low-pass on its derivative (0 = off)", **_NONNEG),
    Gain(
        "accel_diff_filter_hz",
        "Hz",
        "low-pass on the differentiated depth rate standing in for the IMU (0 = off)",
        **_NONNEG,
    ),
    Gain(
        "imu_accel",
        "1",
        "1: the accel loop on the IMU's acceleration when the vehicle reports one (ArduSub); "
        "0: on the differenced depth rate",
        low=0.0,
        high=1.0,
    ),
    Gain("speed_max_m_s", "m/s", "PILOT_SPEED_UP/DN: bound of the position loop's velocity correction", **_POS),
    Gain("accel_max_m_s2", "m/s^2", "PILOT_ACCEL_Z: limit of the sqrt controller (0 = linear P)", **_NONNEG),
    Gain("hover_force_n", "N", "force added to the output, positive down (ArduSub: 0, neutral throttle)"),
)
"""The depth PID's gains, in ArduPilot's names where it has them (ranges: its pre-arm checks)."""


@dataclass(frozen=True, slots=True)
class PidGains:
    """Gains of the cascade, SI, force output (see the module docstring).

    Attributes:
        pos_p_1_s: PSC_POSZ_P, velocity correction per depth error, 1/s (> 0).
        vel_p_1_s: PSC_VELZ_P, acceleration per velocity error, 1/s (> 0).
        vel_i_1_s2: PSC_VELZ_I, 1/s^2 (>= 0).
        vel_d: PSC_VELZ_D, acceleration per velocity-error rate, unit-free (>= 0).
        vel_imax_m_s2: PSC_VELZ_IMAX, bound of the velocity integrator, m/s^2.
        vel_error_filter_hz: PSC_VELZ_FLTE, low-pass on the velocity error, Hz (0 = off).
        vel_d_filter_hz: PSC_VELZ_FLTD, low-pass on its derivative, Hz (0 = off).
        accel_p_kg: PSC_ACCZ_P scaled, force per acceleration error, N/(m/s^2) (> 0).
        accel_i_kg_per_s: PSC_ACCZ_I scaled, N/(m/s^2 s) (> 0, as ArduPilot's pre-arm check).
        accel_d_kg_s: PSC_ACCZ_D scaled, N/(m/s^3) (>= 0).
        accel_imax_n: bound of the accel integrator, N (>= 0).
        accel_error_filter_hz: PSC_ACCZ_FLTE, Hz (0 = off).
        accel_d_filter_hz: PSC_ACCZ_FLTD, Hz (0 = off).
        accel_diff_filter_hz: low-pass on the differentiated depth rate that
            stands in for the IMU's acceleration, Hz (0 = off).
        imu_accel: 1: the IMU's acceleration when there is one, 0: always the stand-in.
        speed_max_m_s: PILOT_SPEED_UP/DN, bound of the position loop's velocity correction, m/s (> 0).
        accel_max_m_s2: PILOT_ACCEL_Z, the sqrt controller's limit, m/s^2 (0 = linear P).
        hover_force_n: force added to the output, N, positive down (MOT_THST_HOVER).
    """

    pos_p_1_s: float
    vel_p_1_s: float
    accel_p_kg: float
    accel_i_kg_per_s: float
    accel_imax_n: float
    vel_i_1_s2: float = ARDUSUB_VELZ_I
    vel_d: float = ARDUSUB_VELZ_D
    vel_imax_m_s2: float = ARDUSUB_VELZ_IMAX_CM_S2 / 100.0
    vel_error_filter_hz: float = ARDUSUB_VELZ_FLTE_HZ
    vel_d_filter_hz: float = ARDUSUB_VELZ_FLTD_HZ
    accel_d_kg_s: float = 0.0
    accel_error_filter_hz: float = ARDUSUB_ACCZ_FLTE_HZ
    accel_d_filter_hz: float = ARDUSUB_ACCZ_FLTD_HZ
    accel_diff_filter_hz: float = 1.0
    imu_accel: float = 1.0
    speed_max_m_s: float = ARDUSUB_PILOT_SPEED_CM_S / 100.0
    accel_max_m_s2: float = ARDUSUB_PILOT_ACCEL_Z_CM_S2 / 100.0
    hover_force_n: float = 0.0

    def __post_init__(self) -> None:
        schema.check(PID_GAINS, asdict(self))

    def as_dict(self) -> dict[str, Any]:
        """The gains by their ``PID_GAINS`` names, as floats."""
        return {k: float(v) for k, v in asdict(self).items()}

    @staticmethod
    def of(values: Mapping[str, Any]) -> PidGains:
        """From a complete flat mapping (``schema.merge`` output)."""
        return PidGains(**{f.name: float(values[f.name]) for f in fields(PidGains)})


def heave_thrust_capacity_n(params: VehicleParams) -> tuple[float, float]:
    """(down, up) pure-heave force the thrusters can give, N (both > 0; ``allocation.thrust_capacity``)."""
    return thrust_capacity(params, 2)


def default_pid_gains(
    params: VehicleParams, *, scale: Literal["mass", "thrust"] = "mass", hover_from_model: bool = False
) -> PidGains:
    """ArduSub's ALT_HOLD defaults scaled to ``params`` (module docstring).

    Args:
        params: nominal vehicle parameters.
        scale: "mass" (default): keep the accel loop gain ArduSub has on the
            BlueROV2 it was tuned for (permille -> N through the BlueROV2's
            vertical thrust, times m_z / m_z(BlueROV2)); "thrust": ArduSub's
            throttle on this vehicle's own thrusters (what flashing ArduSub
            with default parameters onto it would give).
        hover_from_model: give the hover force as the nominal g_z = B - W
            instead of ArduSub's neutral 0 N (the integrator then only learns
            the model error).

    Raises:
        ValueError: for an unknown ``scale``.
    """
    f_max = min(heave_thrust_capacity_n(params))
    hp = heave_params(params)
    if scale == "mass":
        n_per_permille = 0.002 * BLUEROV2_VERTICAL_THRUST_N * hp.mass_kg / BLUEROV2_HEAVE_MASS_KG
    elif scale == "thrust":
        n_per_permille = 0.002 * f_max
    else:
        raise ValueError(f"scale must be 'mass' or 'thrust', got {scale!r}")
    per_accel = n_per_permille / 0.01  # permille per cm/s^2 -> N per m/s^2
    return PidGains(
        pos_p_1_s=ARDUSUB_POSZ_P,
        vel_p_1_s=ARDUSUB_VELZ_P,
        accel_p_kg=ARDUSUB_ACCZ_P * per_accel,
        accel_i_kg_per_s=ARDUSUB_ACCZ_I * per_accel,
        accel_d_kg_s=ARDUSUB_ACCZ_D * per_accel,
        accel_imax_n=f_max,  # max(ACCZ_IMAX, THST_HOVER * 1000) = 500 permille = full thrust
        hover_force_n=hp.restoring_n if hover_from_model else 0.0,
    )


@jittable
def sqrt_controller(error: float, p: float, second_order_limit: float, dt_s: float) -> float:
    """ArduPilot's ``sqrt_controller`` (AP_Math/control.cpp): P near zero, sqrt beyond.

    Linear ``p * error`` within ``second_order_limit / p^2`` of zero, then the
    velocity that stops at the target with that deceleration; never more than
    ``|error| / dt`` (no overshoot in one step).
    """
    if second_order_limit <= 0.0:
        out = error * p
    else:
        linear_dist = second_order_limit / (p * p)
        if error > linear_dist:
            out = math.sqrt(2.0 * second_order_limit * (error - 0.5 * linear_dist))
        elif error < -linear_dist:
            out = -math.sqrt(2.0 * second_order_limit * (-error - 0.5 * linear_dist))
        else:
            out = error * p
    bound = abs(error) / dt_s
    return min(bound, max(-bound, out))


GAIN_ORDER = tuple(f.name for f in fields(PidGains))
"""The gains in ``pid_constants`` (``PidGains``' fields in order)."""
G_ACCEL_DIFF_FILTER_HZ = GAIN_ORDER.index("accel_diff_filter_hz")
G_ACCEL_MAX_M_S2 = GAIN_ORDER.index("accel_max_m_s2")
G_IMU_ACCEL = GAIN_ORDER.index("imu_accel")
G_HOVER_FORCE_N = GAIN_ORDER.index("hover_force_n")
G_POS_P_1_S = GAIN_ORDER.index("pos_p_1_s")
G_SPEED_MAX_M_S = GAIN_ORDER.index("speed_max_m_s")
G_VEL_D = GAIN_ORDER.index("vel_d")
G_VEL_D_FILTER_HZ = GAIN_ORDER.index("vel_d_filter_hz")
G_VEL_ERROR_FILTER_HZ = GAIN_ORDER.index("vel_error_filter_hz")
G_VEL_I_1_S2 = GAIN_ORDER.index("vel_i_1_s2")
G_VEL_IMAX_M_S2 = GAIN_ORDER.index("vel_imax_m_s2")
G_VEL_P_1_S = GAIN_ORDER.index("vel_p_1_s")
K_MAX_FORCE, K_MASS = len(GAIN_ORDER), len(GAIN_ORDER) + 1
K_ACCEL = len(GAIN_ORDER) + 2
"""Then the output bound, m_z, and the accel AC_PID's gains (``AcPidGains.floats``)."""

D_PREV_RATE, D_RESET, D_BUMPLESS, D_VEL_ERR, D_VEL_DER, D_VEL_I, D_ACC_MEAS, D_LIMITED, D_LIMIT_DIR = range(9)
D_DT, D_ALPHA_DIFF, D_ALPHA_VEL_E, D_ALPHA_VEL_D, D_ROLL, D_PITCH = range(9, 15)
D_ACCEL = 15
"""The kernel's state: the cascade's, then the accel AC_PID's (``ac_pid.PID_STATE`` floats)."""
STATE_SIZE = D_ACCEL + PID_STATE


def pid_constants(gains: PidGains, heave: HeaveParams, max_force_n: float) -> Any:
    """The gains, the bound, m_z and the accel AC_PID as ``pid_kernel`` takes them."""
    accel = AcPidGains(
        gains.accel_p_kg,
        gains.accel_i_kg_per_s,
        gains.accel_d_kg_s,
        gains.accel_imax_n,
        0.0,
        gains.accel_error_filter_hz,
        gains.accel_d_filter_hz,
    )
    flat = [float(getattr(gains, name)) for name in GAIN_ORDER] + [max_force_n, heave.mass_kg, *accel.floats()]
    values = tuple(float(x) for x in flat)
    return np.array(values, dtype=np.float64) if jit_mode.ENABLED else values


@jittable
def _accel_gains(c: Any) -> tuple[float, ...]:
    o = K_ACCEL
    return (c[o], c[o + 1], c[o + 2], c[o + 3], c[o + 4], c[o + 5], c[o + 6])


@jit
def pid_kernel(
    c: Any,
    st: Any,
    z: float,
    w: float,
    accel_imu: float,
    z_d: float,
    rate_d: float,
    accel_d: float,
    roll_rad: float,
    pitch_rad: float,
    dt_s: float,
    out: Any,
) -> None:
    """One control period of the cascade (module docstring): the heave force (N, positive down) as a body
    wrench and its terms into ``out`` (``rpd_law.TERMS`` layout); advances ``st``."""
    if dt_s != st[D_DT]:  # filter coefficients for this period (recomputed only when dt changes)
        st[D_DT] = dt_s
        st[D_ALPHA_DIFF] = lowpass_alpha(dt_s, c[G_ACCEL_DIFF_FILTER_HZ])
        st[D_ALPHA_VEL_E] = lowpass_alpha(dt_s, c[G_VEL_ERROR_FILTER_HZ])
        st[D_ALPHA_VEL_D] = lowpass_alpha(dt_s, c[G_VEL_D_FILTER_HZ])
    reset = st[D_RESET] != 0.0
    v_corr = sqrt_controller(z_d - z, c[G_POS_P_1_S], c[G_ACCEL_MAX_M_S2], dt_s)
    vel_target = clamp(v_corr, c[G_SPEED_MAX_M_S]) + rate_d
    # ArduSub's IMU vertical acceleration, or its stand-in: the depth rate differenced and filtered
    raw = (w - st[D_PREV_RATE]) / dt_s
    st[D_PREV_RATE] = w
    if c[G_IMU_ACCEL] != 0.0 and accel_imu - accel_imu == 0.0:
        st[D_ACC_MEAS] = accel_imu
    elif reset:
        st[D_ACC_MEAS] = raw
    else:
        st[D_ACC_MEAS] += st[D_ALPHA_DIFF] * (raw - st[D_ACC_MEAS])
    accel_meas = st[D_ACC_MEAS]
    # AC_PID_Basic on the velocity error: the acceleration correction, m/s^2
    vel_err, vel_der = filtered(
        reset, st[D_VEL_ERR], st[D_VEL_DER], vel_target - w, st[D_ALPHA_VEL_E], st[D_ALPHA_VEL_D], dt_s
    )
    st[D_VEL_ERR], st[D_VEL_DER] = vel_err, vel_der
    vel_i = c[G_VEL_I_1_S2]
    if vel_i > 0.0:
        if st[D_LIMIT_DIR] * vel_err <= 0.0:  # may not grow toward the saturated side
            st[D_VEL_I] = clamp(st[D_VEL_I] + vel_err * vel_i * dt_s, c[G_VEL_IMAX_M_S2])
    else:
        st[D_VEL_I] = 0.0
    accel_target = c[G_VEL_P_1_S] * vel_err + st[D_VEL_I] + c[G_VEL_D] * vel_der + accel_d
    hover = c[G_HOVER_FORCE_N]
    bumpless = st[D_BUMPLESS]
    st[D_BUMPLESS] = math.nan
    p_n, i_n, d_n = ac_pid_update(
        _accel_gains(c),
        st,
        D_ACCEL,
        accel_target,
        accel_meas,
        dt_s,
        st[D_LIMITED] != 0.0,
        bumpless == bumpless,
        bumpless - hover,
    )
    st[D_RESET] = 0.0
    force = hover + p_n + i_n + d_n
    output = clamp(force, c[K_MAX_FORCE])
    limited = output != force
    st[D_LIMITED] = 1.0 if limited else 0.0
    st[D_LIMIT_DIR] = math.copysign(1.0, force) if limited else 0.0
    i = 2
    out[6 + i], out[12 + i], out[18 + i], out[24 + i], out[30 + i] = output, hover, p_n, d_n, i_n
    out[36 + i], out[42 + i], out[48 + i], out[54 + i] = 0.0, -i_n / c[K_MASS], z - z_d, w - rate_d
    out[0], out[1], out[2], out[3], out[4], out[5] = heave_wrench(output, roll_rad, pitch_rad)
    st[D_ROLL], st[D_PITCH] = roll_rad, pitch_rad


class PidController:
    """ArduSub-style cascaded depth hold behind the controller interface (the step is ``pid_kernel``).

    ``reset`` on every engagement, then ``step`` once per control period and
    ``notify_applied`` with what the allocation delivered. A non-finite
    measurement or reference is rejected (state untouched, counted in
    ``rejected``) and the previous output repeated, as the pd and rpd
    controllers do (AC_PID returns 0 instead).

    Args:
        gains: cascade gains.
        heave: nominal heave model (only m_z is used, for the diagnostic d_hat).
        max_force_n: symmetric output bound, N (> 0).
    """

    name = "pid"
    axes = HEAVE_ONLY

    __slots__ = ("pid_gains", "heave", "max_force_n", "rejected", "_last", "_constants", "_st")

    def __init__(self, gains: PidGains, heave: HeaveParams, max_force_n: float) -> None:
        if not (math.isfinite(max_force_n) and max_force_n > 0.0):
            raise ValueError(f"max_force_n must be finite and > 0, got {max_force_n}")
        self.pid_gains = gains
        self.heave = heave
        self.max_force_n = float(max_force_n)
        self.rejected = 0
        self._last = heave_output(AxisTerms(), PoseMeasurement.heave(0.0, 0.0))
        self._constants = pid_constants(gains, heave, self.max_force_n)
        self._st: Any = np.zeros(STATE_SIZE) if jit_mode.ENABLED else [0.0] * STATE_SIZE
        self._st[D_DT] = math.nan
        self.reset(None, None)

    def reset(self, meas: PoseMeasurement | None, applied_body: Vec | None) -> None:
        """Engage: clear integrators, reset filters (ArduPilot ``init_z_controller``).

        Args:
            meas: the current measurement; its depth rate seeds the acceleration
                estimate. None: assume at rest.
            applied_body: None for a fresh engagement (integrators 0); the body
                wrench applied just before, for a bumpless switch: the accel
                integrator is set on the first step so that step's heave force
                equals that wrench's (bounded by ``accel_imax_n``, as
                ``AC_PID::set_integrator``).
        """
        st = self._st
        rate = meas.depth_rate_m_s if meas is not None else 0.0
        st[D_PREV_RATE] = rate if math.isfinite(rate) else 0.0
        st[D_RESET] = 1.0
        st[D_BUMPLESS] = math.nan
        if applied_body is not None and meas is not None:
            st[D_BUMPLESS] = delivered_heave_n(applied_body, meas.eta[3], meas.eta[4])
        st[D_VEL_ERR] = st[D_VEL_DER] = st[D_VEL_I] = st[D_ACC_MEAS] = 0.0
        ac_pid_reset(st, D_ACCEL)
        st[D_LIMITED] = st[D_LIMIT_DIR] = 0.0

    def step(self, meas: PoseMeasurement, ref: PoseReference, dt_s: float) -> ControlOutput:
        """One control period: the heave force (N, positive down) as a body wrench, and its terms.

        Raises:
            ValueError: if ``dt_s`` is not finite and > 0.
        """
        if not (dt_s > 0.0 and dt_s < math.inf):
            raise ValueError(f"dt_s must be finite and > 0, got {dt_s}")
        eta = meas.eta
        z, w = float(eta[2]), float(meas.eta_dot[2])
        zd, wd, ad = float(ref.pose[2]), float(ref.rate[2]), float(ref.accel[2])
        if not math.isfinite(z + w + zd + wd + ad):
            self.rejected += 1
            return self._last
        out = terms_buffer()
        a_imu = float(meas.accel[2])
        pid_kernel(self._constants, self._st, z, w, a_imu, zd, wd, ad, float(eta[3]), float(eta[4]), float(dt_s), out)
        body = tuple(out[:6].tolist()) if jit_mode.ENABLED else tuple(out[:6])
        limited = self._st[D_LIMITED] != 0.0
        self._last = ControlOutput(body, HEAVE_ONLY, TermsByColumn(out, (2,)), 0.0, bool(limited))
        return self._last

    def notify_applied(self, applied_body: Vec, saturated: bool) -> None:
        """What the allocation delivered and whether it saturated (anti-windup).

        The limit flag for the next step is this OR the controller's own clamp.
        """
        st = self._st
        if saturated and st[D_LIMITED] == 0.0:
            st[D_LIMITED] = 1.0
            st[D_LIMIT_DIR] = math.copysign(1.0, delivered_heave_n(applied_body, st[D_ROLL], st[D_PITCH]))

    def gains(self) -> dict[str, Any]:
        """The gains (``PID_GAINS``) as plain floats; the output bound is the vehicle's, not a gain."""
        return self.pid_gains.as_dict()
