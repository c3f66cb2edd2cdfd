"""Heave data from a MAVLink ``.tlog``: what ``identify LOG.tlog`` fits.

A ``.tlog`` (ours, MAVProxy's or QGroundControl's) holds what the vehicle
said, not what a ground station computed, so the heave samples are rebuilt
from the vehicle's own messages, on the vehicle's clock (``time_boot_ms``):

- depth: the depth message's absolute pressure (SCALED_PRESSURE2 by default,
  as the link reads it) through ``mavlink_codec.depth_from_pressure``, with the
  surface pressure taken as the median of the samples before the first arming
  (the vehicle floats at the surface then, as ``identify --fly`` starts);
- force: the thrust the ESCs were actually given — SERVO_OUTPUT_RAW's PWM per
  motor, through the preset's thruster curve (``thrust_from_pwm``) and, for the
  real firmware, the ESCs' zero-thrust zone — summed through the allocation
  matrix into a body force and turned into the earth-frame heave force with
  the newest ATTITUDE (third row of R(Θ), eq. 1): ``Z_earth = R[2,:]·F_body``;
- armed: the vehicle's HEARTBEAT ``base_mode``.

The samples are put on an even grid at the depth message's period, each
signal held at its newest value (as the loop sees them at its ticks), and
only the longest armed stretch on one boot of the vehicle is kept.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from drivers.mavlink.codec import DepthConfig, depth_from_pressure, thrust_from_pwm
from drivers.mavlink.connection import A
from groundstation.core.frames import down_row
from groundstation.core.params import VehicleParams
from groundstation.identify.fit import HEAVE, YAW, AxisData, IdentifyError
from groundstation.logs import tlog_log

PWM_NEUTRAL_US = 1500
SURFACE_WINDOW_S = 2.0
"""The surface pressure is the median of the depth samples in the first this-many seconds before arming."""
_ARMED_FLAG = A.MAV_MODE_FLAG_SAFETY_ARMED


def servo_thrusts_n(
    params: VehicleParams, pwms: Sequence[int], zone_us: int = 0, directions: Sequence[float] | None = None
) -> list[float]:
    """Per-thruster steady-state thrust, N, at these servo PWMs (preset curve; no thrust within
    ``zone_us`` of neutral or outside 1000..2000 us, as ArduSub's SITL ESCs), in the preset's sense.

    ``directions``: per thruster, -1 where the preset counts it the other way round from the vehicle's
    motor (its positive command is the motor's negative output; ``commission.checks.allocation_flips``)."""
    out = []
    for i in range(params.n_thrusters):
        pwm = int(pwms[i])
        idle = abs(pwm - PWM_NEUTRAL_US) <= zone_us or not 1000 < pwm < 2000
        d = float(directions[i]) if directions is not None else 1.0
        out.append(0.0 if idle else thrust_from_pwm(params.thruster, pwm, d))
    return out


def earth_heave_force_n(params: VehicleParams, thrusts_n: Sequence[float], roll_rad: float, pitch_rad: float) -> float:
    """Earth-frame heave force, N (+ down), of per-thruster thrusts at this attitude (eq. 1: R(Θ)·F_body)."""
    body = params.allocation[:3] @ np.asarray(thrusts_n, dtype=float)
    down = down_row(roll_rad, pitch_rad)
    return float(down[0] * body[0] + down[1] * body[1] + down[2] * body[2])


@dataclass
class _Series:
    """One signal as (vehicle time s, value) pairs in arrival order."""

    t_s: list[float] = field(default_factory=list)
    values: list[object] = field(default_factory=list)

    def add(self, t_s: float, value: object) -> None:
        self.t_s.append(t_s)
        self.values.append(value)


@dataclass
class TlogSignals:
    """What the heave fit needs from a ``.tlog``, on the vehicle's clock (s since boot).

    Attributes:
        pressure: (t, absolute pressure hPa) of the depth message.
        servo: (t, PWM tuple) of SERVO_OUTPUT_RAW.
        attitude: (t, (roll, pitch, yaw) rad) of ATTITUDE.
        armed: (t, bool) of the vehicle's HEARTBEAT.
        boots: how many times the vehicle's clock went back (a reboot starts a new boot).
        boot_minus_unix_s: vehicle time minus the file's UNIX time stamp (the newest message's), s.
    """

    pressure: _Series
    servo: _Series
    attitude: _Series
    armed: _Series
    boots: int
    boot_minus_unix_s: float = math.nan


def _messages(path: str | Path) -> Iterator[Any]:
    """The file's messages (``logs.tlog_log``), an unreadable file as ``IdentifyError``."""
    try:
        yield from tlog_log.messages(path)
    except OSError as err:
        raise IdentifyError("log", f"{path}: {err}") from None


def _submarine_sysid(path: str | Path) -> int | None:
    """The system id of the first submarine HEARTBEAT in the file (None: there is none)."""
    for msg in _messages(path):
        if (
            msg.get_type() == "HEARTBEAT"
            and msg.type == A.MAV_TYPE_SUBMARINE
            and msg.autopilot != A.MAV_AUTOPILOT_INVALID
        ):
            return int(msg.get_srcSystem())
    return None


def read_tlog_signals(
    path: str | Path,
    depth_message: str = "SCALED_PRESSURE2",
    vehicle_sysid: int | None = None,
) -> TlogSignals:
    """The vehicle's depth pressure, servo outputs, attitude and armed state from a ``.tlog``.

    Only the longest stretch on one boot is kept (a reboot resets ``time_boot_ms``). The vehicle is
    ``vehicle_sysid``, or the system of the first submarine HEARTBEAT; messages from other systems
    (the ground station's own, in our tlogs) are skipped.

    Raises:
        IdentifyError: unreadable file, or no vehicle messages in it.
    """
    if vehicle_sysid is None:
        vehicle_sysid = _submarine_sysid(path)
    if vehicle_sysid is None:
        raise IdentifyError("log", f"{path}: no HEARTBEAT of a submarine in it: not a .tlog of an ArduSub vehicle?")
    boots: list[TlogSignals] = []

    def new_boot() -> TlogSignals:
        boots.append(TlogSignals(_Series(), _Series(), _Series(), _Series(), 0))
        return boots[-1]

    cur = new_boot()
    last_t_s = -math.inf
    host_to_boot: float | None = None
    for msg in _messages(path):
        kind = msg.get_type()
        if msg.get_srcSystem() != vehicle_sysid:
            continue  # the ground station's own traffic, or another vehicle's
        if kind == "HEARTBEAT":
            if msg.type == A.MAV_TYPE_SUBMARINE and host_to_boot is not None:
                cur.armed.add(msg._timestamp + host_to_boot, bool(msg.base_mode & _ARMED_FLAG))
            continue
        if kind == depth_message:
            t = msg.time_boot_ms / 1000.0
        elif kind == "ATTITUDE":
            t = msg.time_boot_ms / 1000.0
        elif kind == "SERVO_OUTPUT_RAW":
            t = msg.time_usec / 1e6
        else:
            continue
        if t < last_t_s - 1.0:  # the clock went back: the vehicle rebooted
            cur = new_boot()
            last_t_s = t
        last_t_s = max(last_t_s, t)
        host_to_boot = t - msg._timestamp
        cur.boot_minus_unix_s = host_to_boot
        if kind == depth_message:
            cur.pressure.add(t, float(msg.press_abs))
        elif kind == "ATTITUDE":
            cur.attitude.add(t, (float(msg.roll), float(msg.pitch), float(msg.yaw)))
        else:
            cur.servo.add(t, tuple(int(getattr(msg, f"servo{i}_raw")) for i in range(1, 17)))
    best = max(boots, key=lambda b: len(b.pressure.t_s))
    if not best.pressure.t_s or not best.servo.t_s:
        raise IdentifyError(
            "log", f"{path}: no {depth_message} and SERVO_OUTPUT_RAW from the submarine (system {vehicle_sysid}) in it"
        )
    best.boots = len(boots)
    return best


def _held(t_grid: np.ndarray, t_s: list[float], values: np.ndarray, tolerance_s: float = 1e-6) -> np.ndarray:
    """Each grid time's newest value at or before it (within ``tolerance_s``, so that a sample
    stamped at a grid time counts despite rounding; the first value before the first sample)."""
    idx = np.searchsorted(np.asarray(t_s), t_grid + tolerance_s, side="right") - 1
    return values[np.clip(idx, 0, len(t_s) - 1)]


def _armed_stretch(sig: TlogSignals, window: tuple[float, float] | None = None) -> tuple[float, float]:
    """(start, end) vehicle time of the longest armed stretch (inside ``window``, vehicle time, if given)."""
    stretches, start = [], None
    for t, armed in zip(sig.armed.t_s, sig.armed.values, strict=True):
        if armed and start is None:
            start = t
        elif not armed and start is not None:
            stretches.append((start, t))
            start = None
    if start is not None:
        stretches.append((start, sig.armed.t_s[-1]))
    if window is not None:
        stretches = [(max(a, window[0]), min(b, window[1])) for a, b in stretches]
    return max(stretches, key=lambda s: s[1] - s[0], default=(0.0, 0.0))


def _window(sig: TlogSignals, window_unix_s: tuple[float, float] | None) -> tuple[float, float] | None:
    if window_unix_s is None:
        return None
    return (window_unix_s[0] + sig.boot_minus_unix_s, window_unix_s[1] + sig.boot_minus_unix_s)


def load_tlog_yaw_data(
    path: str | Path,
    params: VehicleParams,
    esc_zone_us: int = 0,
    window_unix_s: tuple[float, float] | None = None,
    grid_period_s: float = 0.02,
    directions: Sequence[float] | None = None,
) -> AxisData:
    """The armed part of a ``.tlog`` as yaw ``AxisData``: the AHRS heading (ATTITUDE yaw, unwrapped, rad)
    and the body yaw moment the ESCs' PWM made (each motor's thrust through the preset curve and the zero
    zone, times the allocation's N row), on an even grid of ``grid_period_s`` in the vehicle's time.

    Raises:
        IdentifyError: no vehicle data or never armed.
    """
    sig = read_tlog_signals(path)
    start, end = _armed_stretch(sig, _window(sig, window_unix_s))
    if end - start <= 0.0 or not sig.attitude.t_s:
        raise IdentifyError("log", f"{path}: the vehicle was never armed in it, or sent no ATTITUDE")
    grid = np.arange(start, end, grid_period_s)
    att = _held(grid, sig.attitude.t_s, np.asarray(sig.attitude.values, dtype=float))
    servo = _held(grid, sig.servo.t_s, np.asarray(sig.servo.values, dtype=int))
    n_row = np.asarray(params.allocation[5], dtype=float)
    moment = np.array(
        [float(np.asarray(servo_thrusts_n(params, pwm, esc_zone_us, directions)) @ n_row) for pwm in servo]
    )
    return AxisData(grid - grid[0], np.unwrap(att[:, 2]), moment, params.thruster.time_constant_s, YAW)


def load_tlog_heave_data(
    path: str | Path,
    params: VehicleParams,
    depth: DepthConfig = DepthConfig(),
    depth_message: str = "SCALED_PRESSURE2",
    esc_zone_us: int = 0,
    window_unix_s: tuple[float, float] | None = None,
    grid_period_s: float | None = None,
    directions: Sequence[float] | None = None,
) -> AxisData:
    """The armed part of a ``.tlog`` as heave ``AxisData`` for ``params``' thrusters.

    Args:
        path: the ``.tlog``.
        params: the vehicle preset (thruster curve, allocation, thruster time constant).
        depth: water density and gravity for pressure -> depth.
        depth_message: the message carrying the depth sensor's pressure.
        esc_zone_us: PWM half-width around neutral that gives no thrust (25 on ArduSub's SITL, 0 in ours).
        window_unix_s: only this stretch of the file's UNIX time (one flight of a longer session).
        grid_period_s: the grid's period (default the depth message's: a 100 Hz stream of 10 Hz
            readings is ten samples per reading; 0.05 s keeps the readings and fits much faster).
        directions: per thruster, -1 where the preset counts the motor the other way round.

    Raises:
        IdentifyError: no vehicle data, never armed, or no surface samples before arming.
    """
    sig = read_tlog_signals(path, depth_message)
    start, end = _armed_stretch(sig, _window(sig, window_unix_s))
    if end - start <= 0.0:
        raise IdentifyError("log", f"{path}: the vehicle was never armed in it")
    t_p = np.asarray(sig.pressure.t_s)
    press = np.asarray(sig.pressure.values, dtype=float)
    first_armed = next((t for t, a in zip(sig.armed.t_s, sig.armed.values, strict=True) if a), start)
    surface = press[(t_p < first_armed) & (t_p >= t_p[0]) & (t_p <= min(first_armed, t_p[0] + SURFACE_WINDOW_S))]
    if surface.size == 0:
        raise IdentifyError("log", f"{path}: no {depth_message} before the vehicle armed, so no surface pressure")
    surface_hpa = float(np.median(surface))
    inside = t_p[(t_p >= start) & (t_p <= end)]
    if inside.size < 2:
        raise IdentifyError("log", f"{path}: no depth samples while armed")
    dt = grid_period_s or float(np.median(np.diff(inside)))
    grid = np.arange(inside[0], inside[-1], dt)
    depth_m = np.array([depth_from_pressure(p, surface_hpa, depth) for p in _held(grid, sig.pressure.t_s, press)])
    if not sig.attitude.t_s:
        att = np.zeros((grid.size, 3))
    else:
        att = _held(grid, sig.attitude.t_s, np.asarray(sig.attitude.values, dtype=float))
    servo = _held(grid, sig.servo.t_s, np.asarray(sig.servo.values, dtype=int))
    force = np.array(
        [
            earth_heave_force_n(params, servo_thrusts_n(params, pwm, esc_zone_us, directions), a[0], a[1])
            for pwm, a in zip(servo, att, strict=True)
        ]
    )
    return AxisData(grid - grid[0], depth_m, force, params.thruster.time_constant_s, HEAVE)
