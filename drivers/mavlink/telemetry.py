"""Telemetry samples from ArduSub's messages (pure: the receive time is passed in).

``TelemetryAssembler`` turns the depth message (SCALED_PRESSURE2 by default)
and ATTITUDE into ``Telemetry`` samples for the loop: one sample per accepted
depth message, carrying the newest attitude. It

- converts pressure to depth with the water density of the caller's
  ``DepthConfig``, or as the vehicle itself does once its BARO_SPEC_GRAV is
  known (``set_specific_gravity``: sea water is 2.4 % denser than fresh, so a
  depth from the wrong water is that much off; the SITL simulates sea water);
- takes the surface pressure from the caller (a fixed value, or the vehicle's
  own ``BAROn_GND_PRESS`` the link reads at connection); if none has come
  ``await_surface_s`` after the first depth message, calibrates it from the
  first readings (the vehicle must then be at the surface);
- rejects stale, out-of-range, non-finite and implausibly fast depth samples
  and invalid attitude, with a reason; a depth message that repeats the last
  one exactly (same ``time_boot_ms``, same pressure) is a ``duplicate`` and
  gives no sample (a vehicle answering a repeated stream request sends its
  newest message again; a lockstep loop must not tick it twice), one whose
  boot time is older than the last one's is ``stale`` (out of order);
- knows that ArduSub reads its pressure sensor at 10 Hz but sends
  SCALED_PRESSURE2 at the requested rate, repeating the last reading: a
  message carrying exactly the pressure of the previous one (within
  ``repeat_hold_s``) is the *same* sample, so it keeps that sample's stamp
  (the loop's estimator then sees one sample per reading, in the reading's
  own time, while the telemetry stays fresh for the safety monitor);
- adds the vehicle's own navigation estimate when the link feeds it, best
  first: LOCAL_POSITION_NED (EKF x, y, z, vz as floats; only once the EKF
  has an origin), VFR_HUD ``climb`` (the EKF's vertical speed as a float,
  up; it has no time stamp, so it gets the vehicle time of the newest
  stamped message plus the local time since), GLOBAL_POSITION_INT (EKF vz in
  cm/s, truncated to whole cm/s by ArduPilot's int16 cast: integrated, that
  truncation is a slow depth drift) -> ``vehicle_depth_rate_m_s``,
  ``north_m``, ``east_m`` with their stamps;
- withholds that estimate while the vehicle's EKF_STATUS_REPORT says its
  vertical velocity is not valid (``EKF_VELOCITY_VERT`` clear, or the filter
  uninitialised). Measured on ArduSub 4.7 SITL: for ~2 s after boot the
  speeds are the DCM's (0 while the vehicle moved at 0.4 m/s); the EKF
  starts at ~3.7 s and its vertical speed is 0.1-0.4 m/s off for another
  ~5 s, the flag clear, until it converges (flag set at ~9 s). A vehicle that
  sends no EKF_STATUS_REPORT is trusted;
- integrates the IMU's acceleration (HIGHRES_IMU, floats, body frame FRD),
  rotated to the earth frame with the newest ATTITUDE (its down direction
  pulled towards the accelerometer's over ``down_correction_s``:
  ``core.imu.DownCorrection``) and gravity removed,
  into ``imu_velocity_north/east/down_m_s`` (``core.imu.ImuIntegral``: trapezoid
  in the IMU's own ``time_usec``; an interval longer than ``IMU_GAP_S`` is not
  integrated), so the loop sees what the IMU measured however many messages
  fell between two ticks, and carries the newest reading as ``accel_*_m_s2``;
- detects a vehicle reboot when the boot time (``time_boot_ms``) goes back by
  more than a second (by any amount after ``expect_new_boot``, which the link
  calls when the vehicle comes back after a heartbeat gap), and keeps the
  stamps it hands out monotonic by adding the lost time, so the loop's
  estimator never sees time run backwards.

Sample numbers (``Telemetry.seq``) are local and strictly increasing.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

from drivers.mavlink import codec
from groundstation.core import frames
from groundstation.core.imu import DOWN_CORRECTION_S, GRAVITY_M_S2, DownCorrection, ImuIntegral, earth_acceleration
from groundstation.core.types import Telemetry

REBOOT_BACKSTEP_MS = 1000
ARDUSUB_PA_PER_M = 9800.0
"""Pressure per metre of depth in ArduSub's own depth (AP_Baro, water sensors), times BARO_SPEC_GRAV."""
REPEAT_HOLD_S = 0.35
"""A pressure equal to the last one is a repeat of that reading if it came less than this
after it (ArduSub reads at 10 Hz); later, a real sensor that read the same value again."""
LOCAL_POSITION_PREFERRED_S = 1.0
"""GLOBAL_POSITION_INT's vz is used only if no LOCAL_POSITION_NED came for this long."""
MAX_VEHICLE_RATE_M_S = 20.0
EKF_VELOCITY_VERT = 0x04
EKF_UNINITIALIZED = 0x400
"""EKF_STATUS_REPORT flags (MAVLink ESTIMATOR_STATUS_FLAGS): vertical velocity valid; filter not started."""
IMU_GAP_S = 0.25
"""Two IMU samples further apart than this are not integrated across (the filter sees the gap too)."""
MAX_SPECIFIC_FORCE_M_S2 = 160.0
"""An IMU sample with a larger specific force (about 16 g, an accelerometer's range) is rejected."""
HUD_CHECK_S = 0.2
HUD_TOLERANCE_M_S = 0.02
"""VFR_HUD's climb is used only within this of GLOBAL_POSITION_INT's vz (cm/s, truncated) of the last
``HUD_CHECK_S``: ArduPilot's climb falls back to the barometer's rate when the EKF's is missing (measured
spikes of 4-8 m/s on the SITL)."""


@dataclass(frozen=True, slots=True)
class VehicleFlags:
    """Vehicle state copied into each sample."""

    armed: bool = False
    thrust_timeout: bool = False


class TelemetryAssembler:
    """Depth + attitude messages -> ``Telemetry`` (one instance per link).

    Args:
        depth: pressure-to-depth settings and limits.
        surface_pressure_hpa: fixed surface pressure, or None to calibrate.
        surface_samples: readings averaged by the calibration.
        await_surface_s: how long to wait for ``set_surface`` before calibrating.
        down_correction_s: time constant over which the ATTITUDE's down direction is pulled
            towards the accelerometer's for the vertical acceleration (``core.imu.DownCorrection``);
            0 rotates by ATTITUDE alone.
    """

    def __init__(
        self,
        depth: codec.DepthConfig = codec.DepthConfig(),
        surface_pressure_hpa: float | None = None,
        surface_samples: int = 10,
        await_surface_s: float = 0.0,
        down_correction_s: float = DOWN_CORRECTION_S,
    ) -> None:
        self.cfg = depth
        self.surface_hpa = surface_pressure_hpa
        self.surface_source = "given" if surface_pressure_hpa is not None else ""
        self.surface_assumed = False
        self._await_s = await_surface_s
        self._first_rx_s: float | None = None
        self._calib = codec.SurfaceCalibration(needed=max(1, int(surface_samples)))
        self.seq = 0
        self.reboots = 0
        self._attitude = (0.0,) * 6
        self._attitude_stamp_s = math.nan
        self._prev: tuple[float, float] | None = None  # (stamp_s, depth_m) of the last accepted sample
        self._last_boot_ms: int | None = None
        self._offset_s = 0.0
        self._last_rx_s: float | None = None
        self._new_boot_possible = False
        self._reading: tuple[float, int, float] | None = None  # (press_abs, time_boot_ms, stamp_s) of the reading
        self._last_depth_msg: tuple[int, float] | None = None  # (time_boot_ms, press_abs) of the last one used
        self.depth_readings = 0
        self._nav = (math.nan, math.nan, math.nan, math.nan, math.nan)  # north, east, stamp, vz, vz stamp
        self._local_rx_s = -math.inf
        self._hud_rx_s = -math.inf
        self._global_vz = (math.nan, -math.inf)  # (vz m/s, local rx s) of the newest GLOBAL_POSITION_INT
        self._boot_rx: tuple[float, float] | None = None  # (vehicle time s, local rx s) of the newest stamp
        self.nav_source = ""
        self.ekf_vz_valid: bool | None = None  # None: the vehicle sent no EKF_STATUS_REPORT yet
        self._imu = ImuIntegral(IMU_GAP_S)
        self._down = DownCorrection(down_correction_s, IMU_GAP_S)
        self._accel = (math.nan, math.nan, math.nan)  # the newest HIGHRES_IMU specific force, body FRD

    def on_depth(
        self, time_boot_ms: int, press_abs_hpa: float, now_s: float, flags: VehicleFlags = VehicleFlags()
    ) -> Telemetry | str:
        """A new sample, or the reason the message gave none ('calibrating', 'depth stale', ...).

        Args:
            time_boot_ms: the message's vehicle boot time, ms.
            press_abs_hpa: absolute pressure, hPa.
            now_s: local monotonic receive time, s.
            flags: vehicle state to copy into the sample.
        """
        self.note_boot_time(time_boot_ms, now_s)
        surface = self._surface_for(press_abs_hpa, now_s)
        if surface is None:
            return "calibrating"
        stamp_s = time_boot_ms / 1000.0 + self._offset_s
        last = self._last_depth_msg
        if last is not None and time_boot_ms <= last[0]:
            return "depth duplicate" if time_boot_ms == last[0] and press_abs_hpa == last[1] else "depth stale"
        prev = self._prev
        reading = self._reading
        if (
            prev is not None
            and reading is not None
            and press_abs_hpa == reading[0]
            and reading[1] < time_boot_ms
            and stamp_s - reading[2] < REPEAT_HOLD_S
        ):
            self._last_rx_s = now_s  # the same reading again: same stamp, fresh telemetry
            self._last_depth_msg = (int(time_boot_ms), press_abs_hpa)
            return self._sample(prev[1], prev[0], now_s, flags)
        depth_m = codec.depth_from_pressure(press_abs_hpa, surface, self.cfg)
        problem = codec.depth_problem(depth_m, stamp_s, prev[1] if prev else None, prev[0] if prev else None, self.cfg)
        if problem is not None:
            return f"depth {problem}"
        self._prev, self._last_rx_s = (stamp_s, depth_m), now_s
        self._reading = (press_abs_hpa, int(time_boot_ms), stamp_s)
        self._last_depth_msg = (int(time_boot_ms), press_abs_hpa)
        self.depth_readings += 1
        return self._sample(depth_m, stamp_s, now_s, flags)

    def _sample(self, depth_m: float, stamp_s: float, now_s: float, flags: VehicleFlags) -> Telemetry:
        self.seq += 1
        roll, pitch, yaw, p, q, r = self._attitude
        north, east, pos_stamp, vz, vz_stamp = self._nav
        if self.ekf_vz_valid is False:
            vz = vz_stamp = math.nan
        return Telemetry(
            seq=self.seq,
            depth_m=depth_m,
            depth_stamp_s=stamp_s,
            roll_rad=roll,
            pitch_rad=pitch,
            yaw_rad=yaw,
            roll_rate_rad_s=p,
            pitch_rate_rad_s=q,
            yaw_rate_rad_s=r,
            attitude_stamp_s=self._attitude_stamp_s,
            received_s=now_s,
            vehicle_armed=flags.armed,
            thrust_timeout=flags.thrust_timeout,
            north_m=north,
            east_m=east,
            position_stamp_s=pos_stamp,
            vehicle_depth_rate_m_s=vz,
            vehicle_depth_rate_stamp_s=vz_stamp,
            imu_velocity_north_m_s=self._imu.velocity[0],
            imu_velocity_east_m_s=self._imu.velocity[1],
            imu_velocity_down_m_s=self._imu.velocity[2],
            imu_stamp_s=self._imu.stamp_s,
            accel_x_m_s2=self._accel[0],
            accel_y_m_s2=self._accel[1],
            accel_z_m_s2=self._accel[2],
        )

    def on_imu(self, time_usec: int, accel_body_m_s2: Sequence[float], now_s: float) -> str | None:
        """HIGHRES_IMU's specific force (body FRD, m/s^2): integrate its earth-frame acceleration.

        a = R(roll, pitch, yaw) f + g e_z (``core.imu.earth_acceleration``), integrated; the
        down component with ATTITUDE's down direction corrected towards gravity's as the
        accelerometer sees it (``core.imu.DownCorrection``, time constant ``down_correction_s``).
        Returns a reject reason or None.
        """
        fx, fy, fz = (float(v) for v in accel_body_m_s2)
        if not all(math.isfinite(v) and abs(v) <= MAX_SPECIFIC_FORCE_M_S2 for v in (fx, fy, fz)):
            return "imu out of range"
        self.note_boot_time(int(time_usec) // 1000, now_s)
        stamp_s = time_usec / 1e6 + self._offset_s
        roll, pitch, yaw = self._attitude[0], self._attitude[1], self._attitude[2]
        north, east, _ = earth_acceleration(roll, pitch, yaw, (fx, fy, fz))
        d = self._down.down(stamp_s, frames.down_row(roll, pitch), (fx, fy, fz))
        down = d[0] * fx + d[1] * fy + d[2] * fz + GRAVITY_M_S2
        if not self._imu.add(stamp_s, (north, east, down)):
            return "imu stale"
        self._accel = (fx, fy, fz)
        return None

    def on_local_position(
        self, time_boot_ms: int, north_m: float, east_m: float, down_m: float, vz_m_s: float, now_s: float
    ) -> str | None:
        """Store LOCAL_POSITION_NED (EKF position and vertical speed, NED); a reject reason or None.

        ``down_m`` (the EKF's depth relative to its origin) is checked but not
        used as depth: depth comes from pressure, in the vehicle's own surface calibration.
        """
        values = (north_m, east_m, down_m, vz_m_s)
        if not all(math.isfinite(v) for v in values):
            return "local position non-finite"
        if abs(vz_m_s) > MAX_VEHICLE_RATE_M_S:
            return "local position out of range"
        self.note_boot_time(time_boot_ms, now_s)
        stamp_s = time_boot_ms / 1000.0 + self._offset_s
        self._nav = (float(north_m), float(east_m), stamp_s, float(vz_m_s), stamp_s)
        self._local_rx_s, self.nav_source = now_s, "LOCAL_POSITION_NED"
        return None

    def on_vfr_hud(self, climb_m_s: float, now_s: float) -> str | None:
        """Use VFR_HUD's climb (EKF vertical speed, up, float) unless LOCAL_POSITION_NED is coming."""
        if now_s - self._local_rx_s < LOCAL_POSITION_PREFERRED_S or self._boot_rx is None:
            return None
        if not math.isfinite(climb_m_s) or abs(climb_m_s) > MAX_VEHICLE_RATE_M_S:
            return "vfr_hud climb out of range"
        gvz, g_rx = self._global_vz
        if now_s - g_rx > HUD_CHECK_S:
            return None  # nothing to check it against (yet): not used
        if abs(-climb_m_s - gvz) > HUD_TOLERANCE_M_S:
            return "vfr_hud climb disagrees with GLOBAL_POSITION_INT"  # (ArduPilot falls back to the baro's)
        stamp_s = self._boot_rx[0] + self._offset_s + max(0.0, now_s - self._boot_rx[1])
        north, east, pos_stamp, _, _ = self._nav
        self._nav = (north, east, pos_stamp, -float(climb_m_s), stamp_s)
        self._hud_rx_s, self.nav_source = now_s, "VFR_HUD"
        return None

    def on_global_position(self, time_boot_ms: int, vz_cm_s: int, now_s: float) -> str | None:
        """Use GLOBAL_POSITION_INT's vz (EKF, cm/s, down) unless a better source is coming."""
        self._global_vz = (float(vz_cm_s) / 100.0, now_s)
        if min(now_s - self._local_rx_s, now_s - self._hud_rx_s) < LOCAL_POSITION_PREFERRED_S:
            return None
        vz = float(vz_cm_s) / 100.0
        if abs(vz) > MAX_VEHICLE_RATE_M_S:
            return "global position out of range"
        self.note_boot_time(time_boot_ms, now_s)
        stamp_s = time_boot_ms / 1000.0 + self._offset_s
        self._nav = (math.nan, math.nan, math.nan, vz, stamp_s)
        self.nav_source = "GLOBAL_POSITION_INT"
        return None

    def on_ekf_status(self, flags: int) -> None:
        """EKF_STATUS_REPORT: the vehicle's speeds are used only while it says its vertical velocity is valid."""
        self.ekf_vz_valid = bool(flags & EKF_VELOCITY_VERT) and not flags & EKF_UNINITIALIZED

    def on_attitude(self, time_boot_ms: int, values: Sequence[float], now_s: float) -> str | None:
        """Store ATTITUDE (roll, pitch, yaw, p, q, r); returns a reject reason or None."""
        problem = codec.attitude_problem(values)
        if problem is not None:
            return f"attitude {problem}"
        self.note_boot_time(time_boot_ms, now_s)
        self._attitude = tuple(float(v) for v in values)
        self._attitude_stamp_s = time_boot_ms / 1000.0 + self._offset_s
        return None

    def expect_new_boot(self) -> None:
        """The vehicle was silent for a while: the next backward clock step of any size is a reboot."""
        self._new_boot_possible = True

    def note_boot_time(self, time_boot_ms: int, now_s: float) -> bool:
        """Track the vehicle clock; True if it just went back (the vehicle rebooted).

        A step back of more than ``REBOOT_BACKSTEP_MS`` is a reboot; after
        ``expect_new_boot`` any step back is.
        """
        last = self._last_boot_ms
        self._last_boot_ms = int(time_boot_ms)
        self._boot_rx = (time_boot_ms / 1000.0, now_s)
        tolerance = 0 if self._new_boot_possible else REBOOT_BACKSTEP_MS
        self._new_boot_possible = False
        if last is None or time_boot_ms + tolerance >= last:
            return False
        self.reboots += 1
        gap_s = max(0.0, now_s - self._last_rx_s) if self._last_rx_s is not None else 0.0
        self._offset_s += (last - time_boot_ms) / 1000.0 + gap_s  # _boot_rx is the new boot's time
        self._prev = self._reading = self._last_depth_msg = None
        self._nav = (math.nan,) * 5
        return True

    def set_specific_gravity(self, specific_gravity: float) -> bool:
        """Convert pressure to depth as the vehicle does (ArduSub's BARO_SPEC_GRAV: 9800 Pa per metre
        times it), so that our depth and the vehicle's agree; False (nothing changed) outside 0.9..1.1."""
        if not (math.isfinite(specific_gravity) and 0.9 <= specific_gravity <= 1.1):
            return False
        density = ARDUSUB_PA_PER_M * specific_gravity / self.cfg.gravity_m_s2
        self.cfg = dataclasses.replace(self.cfg, water_density_kg_m3=density)
        return True

    def set_surface(self, press_hpa: float, source: str) -> bool:
        """Use this surface pressure (e.g. the vehicle's calibration) unless one is set already.

        Returns False (and changes nothing) for a value that cannot be air pressure.
        """
        lo, hi = codec.ATMOSPHERIC_BAND_HPA
        if self.surface_hpa is not None or not (math.isfinite(press_hpa) and lo <= press_hpa <= hi):
            return False
        self.surface_hpa, self.surface_source = float(press_hpa), source
        return True

    def _surface_for(self, press_hpa: float, now_s: float) -> float | None:
        if self.surface_hpa is not None:
            return self.surface_hpa
        if self._first_rx_s is None:
            self._first_rx_s = now_s
        if now_s - self._first_rx_s < self._await_s:
            return None
        self._calib = self._calib.add(press_hpa)
        if self._calib.value is not None:
            self.surface_hpa, self.surface_source = self._calib.value, "first readings"
        elif self._calib.refused:
            self.surface_hpa, self.surface_assumed = codec.STANDARD_ATMOSPHERE_HPA, True
            self.surface_source = "standard atmosphere"
        return self.surface_hpa
