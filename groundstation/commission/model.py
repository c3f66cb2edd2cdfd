"""From the measurements to the commissioned model: thrusters, heave and yaw fits, and the twin's sensors.

The thrusters. The throttle steps give the heave thrust map *per unit mass*
(``measure.thrust_map``): flying cannot tell a heavier vehicle from weaker
thrusters. The scale comes from the base preset's thrusters: at full throttle
the stronger direction pushes ``sum |B_z,i| x max_forward_n`` (the datasheet's
forward thrust of each vertical thruster; a mix that runs some verticals
forward and some in reverse for the same direction, as the BlueROV2 Heavy's,
is taken as symmetric). The curve is ``u|u|`` beyond the measured zero zone,
its two directions as measured (``thruster_model``): the identification then
reads the ESCs' PWM through thrusters as they are, not as the preset guessed.

The fits are ``groundstation.identify``'s (output error, multiple shooting,
intervals, guard rails): heave from the commissioning flight's ``.tlog`` (the PWM the ESCs
were given), yaw from the yaw flight's run log.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from groundstation.commission.measure import StepForces, ThrustMap
from groundstation.config.load import load_vehicle
from groundstation.core.params import VehicleParams
from groundstation.identify.fit import AxisFit, fit_axis
from groundstation.identify.tlog_heave import load_tlog_heave_data, load_tlog_yaw_data

MIN_FIT_DEPTH_M = 0.3
"""Samples shallower than this are left out of the heave fit (the hull breaches)."""


@dataclass(frozen=True)
class ThrusterFit:
    """The thrusters as measured (``thruster_model``).

    Attributes:
        max_forward_n / max_reverse_n: each thruster's thrust at full command, N (curve u|u|).
        k_up_n / k_down_n: the heave force at full throttle up / down, N (all vertical thrusters).
        mass_kg: the heave mass the steps imply with that scale, kg (a cross-check of the fit's).
        drag_n_s2_m2: the quadratic heave drag the steps imply, N s^2/m^2.
        zone_us: the ESCs' zero zone, us.
        anchor: how the scale was set, in words.
    """

    max_forward_n: float
    max_reverse_n: float
    k_up_n: float
    k_down_n: float
    mass_kg: float
    drag_n_s2_m2: float
    zone_us: float
    anchor: str


def thruster_model(base: VehicleParams, tmap: ThrustMap, steps: StepForces, zone_us: float) -> ThrusterFit:
    """The measured thrusters, scaled by the base's forward thrust (module docstring).

    Raises:
        ValueError: the allocation has no vertical thruster, or a direction measured no thrust.
    """
    z_row = np.asarray(base.allocation[2], dtype=float)
    vertical = np.abs(z_row) > 1e-6
    if not vertical.any():
        raise ValueError("the preset has no vertical thruster (allocation row Z all zero)")
    if tmap.c_up_per_kg <= 0.0 or tmap.c_down_per_kg <= 0.0:
        raise ValueError(
            f"the throttle steps measured no thrust one way (up {tmap.c_up_per_kg:.3g}, down "
            f"{tmap.c_down_per_kg:.3g} N/kg at full throttle): check the thrusters and MOT_n_DIRECTION"
        )
    full_n = float(np.sum(np.abs(z_row[vertical]))) * base.thruster.max_forward_n
    stronger = max(tmap.c_up_per_kg, tmap.c_down_per_kg)
    mass = full_n / stronger
    k_up, k_down = tmap.c_up_per_kg * mass, tmap.c_down_per_kg * mass
    n_vertical = float(np.sum(np.abs(z_row[vertical])))
    signs = np.sign(z_row[vertical])
    if np.all(signs > 0):  # a positive command pushes down: forward thrust is the down force
        forward, reverse = k_down / n_vertical, k_up / n_vertical
    elif np.all(signs < 0):
        forward, reverse = k_up / n_vertical, k_down / n_vertical
    else:  # each direction uses forward and reverse thrust alike: not separable, taken as symmetric
        forward = reverse = 0.5 * (k_up + k_down) / n_vertical
    anchor = (
        f"the stronger direction at full throttle = {n_vertical:g} vertical thrusters x the base's "
        f"max_forward_n {base.thruster.max_forward_n:g} N = {full_n:.2f} N"
    )
    return ThrusterFit(forward, reverse, k_up, k_down, mass, steps.drag_per_mass * mass, zone_us, anchor)


def thruster_overlay(base_ref: str, base: VehicleParams, fit: ThrusterFit, time_constant_s: float) -> str:
    """A preset overlay (TOML) of the base with the measured thrusters: what the fits read the PWM through."""
    return (
        f'extends = "{base_ref}"\n'
        "[thruster_model]\n"
        f'description = "measured by groundstation commission: u|u| beyond a {fit.zone_us:.0f} us zero zone"\n'
        f"max_forward_n = {fit.max_forward_n:.6g}\n"
        f"max_reverse_n = {fit.max_reverse_n:.6g}\n"
        "deadband = 0.0\n"
        f"time_constant_s = {time_constant_s:.6g}\n"
        "exponent = 2.0\n"
    )


GRID_S = 0.05
"""The heave fit's grid, s: 20 Hz keeps every 10 Hz depth reading (and fits much faster than 100 Hz)."""
YAW_GRID_S = 0.03
"""The yaw fit's grid, s: a light, strongly damped yaw (time constants under 0.1 s) needs a finer step than
heave (the fit integrates explicitly)."""
YAW_TOL = 1e-6
"""The yaw fit's solver tolerance (identify's 1e-8 ran out of evaluations on ArduSub's SITL; the estimates
agree within their intervals)."""


def fit_heave(
    tlog: Path,
    params_path: Path,
    window_unix_s: tuple[float, float],
    zone_us: float,
    min_depth_m: float,
    directions: tuple[float, ...] | None = None,
) -> AxisFit:
    """The heave fit of the excitation's stretch of the commissioning flight's ``.tlog``, thrusters as measured.

    Raises:
        IdentifyError: the run fails a guard (too little excitation, no convergence...).
    """
    params = load_vehicle(params_path)
    data = load_tlog_heave_data(
        tlog,
        params,
        esc_zone_us=int(round(zone_us)),
        window_unix_s=window_unix_s,
        grid_period_s=GRID_S,
        directions=directions,
    )
    return fit_axis(data, min_depth_m=max(MIN_FIT_DEPTH_M, min_depth_m - 0.15))


def fit_heave_imu(
    tlog: Path,
    params_path: Path,
    window_unix_s: tuple[float, float],
    zone_us: float,
    directions: tuple[float, ...] | None = None,
) -> AxisFit:
    """The heave fit from the IMU (``imu_fit``): the model commissioning writes.

    Raises:
        IdentifyError: the run fails a guard.
    """
    from groundstation.commission.imu_fit import imu_heave_fit

    return imu_heave_fit(tlog, load_vehicle(params_path), window_unix_s, int(round(zone_us)), directions)


def fit_yaw(
    tlog: Path,
    params_path: Path,
    window_unix_s: tuple[float, float],
    zone_us: float,
    directions: tuple[float, ...] | None = None,
) -> AxisFit:
    """The yaw fit of the yaw flight's stretch of the ``.tlog``: the moment the ESCs' PWM made (zero zone
    included: small yaw moments fall in it), through the measured thrusters.

    Raises:
        IdentifyError: the run fails a guard.
    """
    params = load_vehicle(params_path)
    data = load_tlog_yaw_data(tlog, params, int(round(zone_us)), window_unix_s, YAW_GRID_S, directions)
    return fit_axis(replace(data, axis=replace(data.axis, solver_tol=YAW_TOL)))


def flip_directions(n: int, flipped: list[int] | tuple[int, ...]) -> tuple[float, ...]:
    """Per thruster, -1 where the preset counts the vehicle's motor the other way round, else +1."""
    return tuple(-1.0 if i in flipped else 1.0 for i in range(n))


def fit_summary(fit: AxisFit) -> dict[str, dict[str, float | bool | str]]:
    """The estimates as plain numbers (for ``commission.json`` and the report)."""
    out: dict[str, dict[str, float | bool | str]] = {}
    for name, e in fit.estimates.items():
        lo, hi = e.interval
        out[name] = {"value": e.value, "stderr": e.stderr, "lo": lo, "hi": hi, "unit": e.unit, "trusted": e.trusted}
    out["_fit"] = {"residual_rms": fit.residual_rms, "duration_s": fit.excitation.duration_s, "window_s": fit.window_s}
    return out


def relative_gap(a: float, b: float) -> float:
    """|a - b| / b (NaN if b is 0 or either is not finite)."""
    return abs(a - b) / abs(b) if math.isfinite(a) and math.isfinite(b) and b else math.nan
