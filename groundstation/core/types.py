"""Plain data records shared by the control loop, the links and the simulator.

Conventions (docs/design.md §1): SI units, NED earth frame, z is depth (positive
down), angles in radians, times in seconds. Fossen's symbols map to names as
eta = pose [x, y, z, roll, pitch, yaw] (earth frame), nu = body velocity
[u, v, w, p, q, r], tau = body wrench [X, Y, Z, K, M, N] (N, N*m).

This module imports nothing but the standard library, so every layer can use it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

NAN = math.nan

AXES: tuple[str, ...] = ("x", "y", "z", "roll", "pitch", "yaw")
"""The six pose axes in eta order: NED position x (north), y (east), z (depth, down), m;
ZYX Euler roll, pitch, yaw, rad."""

AxisSet = tuple[str, ...]
"""Axes under closed-loop control, a subset of ``AXES`` in eta order, e.g. ``("z",)``."""

HEAVE_ONLY: AxisSet = ("z",)
"""Depth alone: the paper's experiment and the loop's default."""


def parse_axes(spec: str | Iterable[str]) -> AxisSet:
    """``"z"``, ``"z,yaw"``, ``"z,roll,pitch,yaw"`` or ``"all"`` (or names) -> an ``AxisSet`` in eta order.

    Raises:
        ValueError: for an unknown axis name or an empty set.
    """
    names = AXES if spec == "all" else tuple(spec.split(",")) if isinstance(spec, str) else tuple(spec)
    names = tuple(n.strip() for n in names)
    unknown = [n for n in names if n not in AXES]
    if unknown or not names:
        raise ValueError(f"axes {spec!r}: expected 'all' or names from {', '.join(AXES)}")
    return tuple(a for a in AXES if a in names)


def axis_mask(axes: AxisSet) -> tuple[float, ...]:
    """Six floats, 1.0 on the axes of ``axes`` and 0.0 elsewhere (eta order)."""
    return tuple(1.0 if a in axes else 0.0 for a in AXES)


@dataclass(frozen=True, slots=True)
class Telemetry:
    """The latest vehicle measurements, as a link delivers them to the loop.

    Each sensor carries its own vehicle-clock stamp, because depth and attitude
    arrive at different rates. A field the vehicle has not reported yet is NaN.

    Attributes:
        seq: sample sequence number from the vehicle (monotonic per session).
        depth_m: depth below the surface, m, positive down.
        depth_stamp_s: vehicle time of the depth sample, s.
        roll_rad, pitch_rad, yaw_rad: attitude (ZYX Euler), rad.
        roll_rate_rad_s, pitch_rate_rad_s, yaw_rate_rad_s: body rates p, q, r, rad/s.
        attitude_stamp_s: vehicle time of the attitude sample, s.
        received_s: local monotonic time at which the link received it, s.
        vehicle_armed: the vehicle's own armed flag (ESC enabled).
        thrust_timeout: the vehicle zeroed its thrusters because commands stopped.
        north_m, east_m: horizontal position x, y in the NED earth frame, m, from
            a position source (DVL/USBL-like fix, MAVLink LOCAL_POSITION_NED);
            NaN when the vehicle has none.
        position_stamp_s: vehicle time of the position fix, s (NaN if none).
        vehicle_depth_rate_m_s: the vehicle's own estimate of z_dot, m/s,
            positive down (e.g. ArduSub's EKF vz); NaN when not reported.
        vehicle_depth_rate_stamp_s: vehicle time of that estimate, s.
        imu_velocity_down_m_s: the vehicle's IMU acceleration, rotated to the earth
            frame with gravity removed (down component, NED), integrated in the
            vehicle's time from an arbitrary origin, m/s: a running delta-velocity
            (its differences between two samples are what the IMU measured, however
            many IMU messages fell between two ticks); NaN when not reported.
        imu_stamp_s: vehicle time of the newest IMU sample in that integral, s.
        imu_velocity_north_m_s, imu_velocity_east_m_s: the same integral's north and
            east components, m/s (the earth-frame rotation uses the vehicle's yaw).
        accel_x_m_s2, accel_y_m_s2, accel_z_m_s2: the newest accelerometer sample,
            specific force in body axes (FRD), m/s^2 (at rest and level: 0, 0, -g);
            NaN without an accelerometer.
    """

    seq: int
    depth_m: float
    depth_stamp_s: float
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    roll_rate_rad_s: float = 0.0
    pitch_rate_rad_s: float = 0.0
    yaw_rate_rad_s: float = 0.0
    attitude_stamp_s: float = NAN
    received_s: float = NAN
    vehicle_armed: bool = True
    thrust_timeout: bool = False
    north_m: float = NAN
    east_m: float = NAN
    position_stamp_s: float = NAN
    vehicle_depth_rate_m_s: float = NAN
    vehicle_depth_rate_stamp_s: float = NAN
    imu_velocity_down_m_s: float = NAN
    imu_stamp_s: float = NAN
    imu_velocity_north_m_s: float = NAN
    imu_velocity_east_m_s: float = NAN
    accel_x_m_s2: float = NAN
    accel_y_m_s2: float = NAN
    accel_z_m_s2: float = NAN

    def has_accelerometer(self) -> bool:
        """True when the sample carries a finite accelerometer reading and IMU integral."""
        total = (
            self.accel_x_m_s2
            + self.accel_y_m_s2
            + self.accel_z_m_s2
            + self.imu_velocity_north_m_s
            + self.imu_velocity_east_m_s
            + self.imu_velocity_down_m_s
            + self.imu_stamp_s
        )
        return total - total == 0.0

    def has_position(self) -> bool:
        """True when the sample carries a finite horizontal position fix."""
        return math.isfinite(self.north_m) and math.isfinite(self.east_m)

    def is_finite(self) -> bool:
        """True when every measurement the loop uses is a finite number (checked every tick: one sum,
        which is finite only when each term is; inf - inf and NaN are not 0)."""
        total = (
            self.depth_m
            + self.depth_stamp_s
            + self.roll_rad
            + self.pitch_rad
            + self.yaw_rad
            + self.roll_rate_rad_s
            + self.pitch_rate_rad_s
            + self.yaw_rate_rad_s
        )
        return total - total == 0.0


@dataclass(frozen=True, slots=True)
class ThrusterCommand:
    """Normalised thruster commands, one per thruster, each in [-1, 1].

    1 is full forward thrust of that thruster (docs/design.md §1). ``telemetry_seq``
    echoes the seq of the telemetry sample the command was computed from, so
    the vehicle side can measure sample-to-command latency.
    """

    seq: int
    commands: tuple[float, ...]
    telemetry_seq: int = -1
    armed: bool = False


@dataclass(frozen=True, slots=True)
class DepthReference:
    """Desired heave trajectory sample: z_d, z_dot_d, z_ddot_d (m, m/s, m/s^2)."""

    depth_m: float
    depth_rate_m_s: float = 0.0
    depth_accel_m_s2: float = 0.0


class DepthSample(Protocol):
    """A depth reference sample: ``DepthReference``, or the z entries of a ``PoseReference``."""

    @property
    def depth_m(self) -> float: ...

    @property
    def depth_rate_m_s(self) -> float: ...

    @property
    def depth_accel_m_s2(self) -> float: ...


class PoseReference(NamedTuple):
    """Desired 6-DOF trajectory sample (earth frame), six floats each (a NamedTuple: cheap per tick).

    Attributes:
        pose: eta_d = [x, y, z, roll, pitch, yaw], m / rad.
        rate: eta_dot_d, m/s / rad/s.
        accel: eta_dd_d, m/s^2 / rad/s^2.
    """

    pose: tuple[float, ...]
    rate: tuple[float, ...] = (0.0,) * 6
    accel: tuple[float, ...] = (0.0,) * 6

    @staticmethod
    def hold(pose: Sequence[float]) -> PoseReference:
        """A constant pose (zero rate and acceleration)."""
        return PoseReference(tuple(float(x) for x in pose))

    @staticmethod
    def heave(ref: DepthReference) -> PoseReference:
        """A depth sample on z, zero on the other axes (which a heave-only controller does not read)."""
        return PoseReference(
            (0.0, 0.0, ref.depth_m, 0.0, 0.0, 0.0),
            (0.0, 0.0, ref.depth_rate_m_s, 0.0, 0.0, 0.0),
            (0.0, 0.0, ref.depth_accel_m_s2, 0.0, 0.0, 0.0),
        )

    def depth(self) -> DepthReference:
        """The z entries as a depth reference sample (z_d, z_dot_d, z_dd_d)."""
        return DepthReference(self.pose[2], self.rate[2], self.accel[2])

    @property
    def depth_m(self) -> float:
        """z_d, m (a ``DepthSample``)."""
        return self.pose[2]

    @property
    def depth_rate_m_s(self) -> float:
        """z_dot_d, m/s."""
        return self.rate[2]

    @property
    def depth_accel_m_s2(self) -> float:
        """z_dd_d, m/s^2."""
        return self.accel[2]


@dataclass(frozen=True, slots=True)
class LinkStats:
    """Health of a vehicle link, as every ``VehicleLink`` reports it.

    Attributes:
        connected: the vehicle is seen alive (liveliness / heartbeat).
        rate_hz: telemetry samples received per second (recent average).
        sample_age_s: local time since the newest accepted sample, s (inf if none).
        received: telemetry samples accepted.
        rejected: messages dropped as malformed, wrong version, non-finite or out of range.
        dropped: samples lost, from sequence gaps.
        sent: commands sent.
        detail: link-specific counters (e.g. signing rejects).
    """

    connected: bool = False
    rate_hz: float = 0.0
    sample_age_s: float = math.inf
    received: int = 0
    rejected: int = 0
    dropped: int = 0
    sent: int = 0
    detail: dict[str, float] = field(default_factory=dict)
