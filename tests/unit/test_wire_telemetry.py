"""Telemetry on the wire: the 92-byte record (88 + CRC-32), the position block behind FLAG_HAS_POSITION,
the accelerometer block behind FLAG_HAS_IMU, rejects."""

from __future__ import annotations

import math
import struct
import zlib
from collections.abc import Callable
from dataclasses import replace

import pytest

from drivers.zenoh import wire
from groundstation.core.types import Telemetry, ThrusterCommand

BASE = Telemetry(
    seq=7,
    depth_m=0.31,
    depth_stamp_s=12.34,
    roll_rad=0.01,
    pitch_rad=-0.02,
    yaw_rad=1.5,
    roll_rate_rad_s=0.003,
    pitch_rate_rad_s=-0.004,
    yaw_rate_rad_s=0.05,
    attitude_stamp_s=12.345,
    vehicle_armed=True,
    thrust_timeout=False,
)
WITH_FIX = replace(BASE, north_m=3.25, east_m=-1.5, position_stamp_s=12.2)


def test_without_a_fix_the_record_is_88_bytes_and_its_crc32() -> None:
    data = wire.encode_telemetry(BASE, 12.36)
    assert len(data) == wire.TELEMETRY_SIZE == 92
    assert data[3] & wire.FLAG_HAS_POSITION == 0
    # the exact record format v3 layout: header + 10 float64, then the CRC-32 of those 88 bytes
    fields = struct.unpack("<BBBBI10dI", data)
    assert fields[:5] == (wire.MAGIC, 3, wire.KIND_TELEMETRY, wire.FLAG_ARMED, 7)
    assert fields[5:15] == (12.36, 0.31, 12.34, 0.01, -0.02, 1.5, 0.003, -0.004, 0.05, 12.345)
    assert fields[15] == zlib.crc32(data[:88])
    t = wire.decode_telemetry(data, received_s=1.0)
    assert not t.has_position() and math.isnan(t.position_stamp_s)
    assert (t.depth_m, t.yaw_rad, t.received_s, t.vehicle_armed) == (0.31, 1.5, 1.0, True)


def test_a_fix_rides_in_a_position_block_and_round_trips() -> None:
    data = wire.encode_telemetry(WITH_FIX, 12.36)
    assert len(data) == wire.TELEMETRY_WITH_POSITION_SIZE == 116
    assert data[3] == wire.FLAG_ARMED | wire.FLAG_HAS_POSITION
    base = wire.encode_telemetry(BASE, 12.36)
    assert data[:3] == base[:3] and data[4:88] == base[4:88]  # the base record, then the block, then the CRC
    t = wire.decode_telemetry(data)
    assert (t.north_m, t.east_m, t.position_stamp_s) == (3.25, -1.5, 12.2)
    assert t.has_position() and t.depth_m == 0.31 and t.attitude_stamp_s == 12.345


def test_a_record_of_format_v3_from_another_sender_decodes() -> None:
    body = struct.pack("<BBBBI10d", 0xA5, 3, 1, 0x02, 99, 1.0, 2.0, 0.9, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.95)
    t = wire.decode_telemetry(body + struct.pack("<I", zlib.crc32(body)))
    assert (t.seq, t.depth_m, t.thrust_timeout, t.vehicle_armed) == (99, 2.0, True, False)
    assert not t.has_position() and not t.has_accelerometer()


def test_a_version_2_record_of_the_layout_before_the_accelerometer_is_refused() -> None:
    body = struct.pack("<BBBBI10d", 0xA5, 2, 1, 0x02, 99, 1.0, 2.0, 0.9, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.95)
    with pytest.raises(wire.WireError, match="unsupported record version 2"):
        wire.decode_telemetry(body + struct.pack("<I", zlib.crc32(body)))


WITH_IMU = replace(
    WITH_FIX,
    accel_x_m_s2=0.1,
    accel_y_m_s2=-0.2,
    accel_z_m_s2=-9.7,
    imu_velocity_north_m_s=0.01,
    imu_velocity_east_m_s=0.02,
    imu_velocity_down_m_s=-0.3,
    imu_stamp_s=12.33,
)


@pytest.mark.parametrize("fix", [True, False])
def test_an_accelerometer_rides_in_its_block_after_the_position_and_round_trips(fix: bool) -> None:
    sample = WITH_IMU if fix else replace(WITH_IMU, north_m=math.nan, east_m=math.nan)
    data = wire.encode_telemetry(sample, 12.36)
    assert len(data) == (wire.TELEMETRY_WITH_POSITION_SIZE if fix else wire.TELEMETRY_SIZE) + 56
    assert data[3] & wire.FLAG_HAS_IMU and bool(data[3] & wire.FLAG_HAS_POSITION) == fix
    t = wire.decode_telemetry(data)
    assert t.has_accelerometer() and t.has_position() == fix
    got = (t.accel_x_m_s2, t.accel_y_m_s2, t.accel_z_m_s2, t.imu_velocity_north_m_s, t.imu_velocity_east_m_s)
    assert got == (0.1, -0.2, -9.7, 0.01, 0.02)
    assert (t.imu_velocity_down_m_s, t.imu_stamp_s) == (-0.3, 12.33)


def test_malformed_accelerometer_blocks_are_rejected_with_the_reason() -> None:
    good = wire.encode_telemetry(WITH_IMU, 12.36)
    with pytest.raises(wire.WireError, match="accelerometer flag must be 172 bytes, got 171"):
        wire.decode_telemetry(good[:-5] + good[-4:])
    flagged = bytearray(wire.encode_telemetry(WITH_FIX, 12.36))
    flagged[3] |= wire.FLAG_HAS_IMU
    with pytest.raises(wire.WireError, match="must be 172 bytes, got 116"):
        wire.decode_telemetry(wire.with_crc(bytes(flagged[:-4])))
    huge = wire.encode_telemetry(replace(WITH_IMU, accel_z_m_s2=-400.0), 12.36)
    with pytest.raises(wire.WireError, match="accel_m_s2"):
        wire.decode_telemetry(huge)


def test_a_version_1_record_without_a_checksum_is_refused() -> None:
    old = struct.pack("<BBBBI10d", 0xA5, 1, 1, 0x02, 99, 1.0, 2.0, 0.9, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.95)
    with pytest.raises(wire.WireError, match="unsupported record version 1"):
        wire.decode_telemetry(old)


@pytest.mark.parametrize(
    "encode",
    [
        lambda: wire.encode_telemetry(BASE, 12.36),
        lambda: wire.encode_telemetry(WITH_FIX, 12.36),
        lambda: wire.encode_command(ThrusterCommand(5, (0.1, -0.2, 0.3, 0.0, 0.0, 1.0), 4, True)),
        lambda: wire.encode_truth(wire.GroundTruth(3, 1.0, (0.0,) * 6, (0.0,) * 6, 1.5, (0.5,) * 6)),
    ],
)
def test_every_flipped_bit_of_a_binary_record_is_refused(encode: Callable[[], bytes]) -> None:
    data = encode()
    decode = {
        wire.KIND_TELEMETRY: wire.decode_telemetry,
        wire.KIND_COMMAND: wire.decode_command,
        wire.KIND_TRUTH: wire.decode_truth,
    }[data[2]]
    decode(data)  # the record as sent decodes
    checksum_refusals = 0
    for bit in range(8 * len(data)):
        bad = bytearray(data)
        bad[bit // 8] ^= 1 << (bit % 8)
        with pytest.raises(wire.WireError) as err:
            decode(bytes(bad))
        checksum_refusals += isinstance(err.value, wire.ChecksumError)
    # bits of the header (magic, version, kind, flags: a position flag changes the length) and of a
    # command's thruster count fail their own checks first; every other bit fails the checksum
    assert checksum_refusals >= 8 * (len(data) - 8) - 8


def with_flags(data: bytes, flags: int) -> bytes:
    out = bytearray(data)
    out[3] = flags
    return bytes(out)


def with_position_value(index: int, value: float) -> bytes:
    out = bytearray(wire.encode_telemetry(WITH_FIX, 12.36))
    struct.pack_into("<d", out, 88 + 8 * index, value)
    return wire.with_crc(out[: -wire.CRC_SIZE])  # a well-formed record carrying a bad value


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (with_flags(wire.encode_telemetry(BASE, 1.0), wire.FLAG_HAS_POSITION), "with the position flag must be 116"),
        (with_flags(wire.encode_telemetry(WITH_FIX, 1.0), 0), "without the position flag must be 92"),
        (wire.encode_telemetry(WITH_FIX, 1.0)[:100], "must be 116 bytes, got 100"),
        (wire.encode_telemetry(WITH_FIX, 1.0) + b"\x00", "must be 116 bytes, got 117"),
        (with_position_value(0, math.nan), "position_m: non-finite"),
        (with_position_value(1, math.inf), "position_m: non-finite"),
        (with_position_value(1, 2.0e5), "position_m: 200000.0 out of range"),
        (with_position_value(2, math.nan), "position_stamp_s: non-finite"),
    ],
)
def test_malformed_position_blocks_are_rejected_with_the_reason(payload: bytes, reason: str) -> None:
    with pytest.raises(wire.WireError, match=reason):
        wire.decode_telemetry(payload)


def test_a_fix_without_finite_coordinates_is_not_sent() -> None:
    half = replace(BASE, north_m=1.0, position_stamp_s=3.0)
    assert len(wire.encode_telemetry(half, 0.0)) == wire.TELEMETRY_SIZE
