"""Telemetry on the wire: the 88-byte record, the position block behind FLAG_HAS_POSITION, rejects."""

from __future__ import annotations

import math
import struct
from dataclasses import replace

import pytest

from drivers import wire
from groundstation.core.types import Telemetry

BASE = Telemetry(seq=7, depth_m=0.31, depth_stamp_s=12.34, roll_rad=0.01, pitch_rad=-0.02, yaw_rad=1.5,
                 roll_rate_rad_s=0.003, pitch_rate_rad_s=-0.004, yaw_rate_rad_s=0.05, attitude_stamp_s=12.345,
                 vehicle_armed=True, thrust_timeout=False)
WITH_FIX = replace(BASE, north_m=3.25, east_m=-1.5, position_stamp_s=12.2)


def test_without_a_fix_the_record_is_the_88_bytes_of_schema_v1() -> None:
    data = wire.encode_telemetry(BASE, 12.36)
    assert len(data) == wire.TELEMETRY_SIZE == 88
    assert data[3] & wire.FLAG_HAS_POSITION == 0
    # the exact v1 layout: header + 10 float64, as a receiver built before the position block reads it
    fields = struct.unpack("<BBBBI10d", data)
    assert fields[:5] == (wire.MAGIC, 1, wire.KIND_TELEMETRY, wire.FLAG_ARMED, 7)
    assert fields[5:] == (12.36, 0.31, 12.34, 0.01, -0.02, 1.5, 0.003, -0.004, 0.05, 12.345)
    t = wire.decode_telemetry(data, received_s=1.0)
    assert not t.has_position() and math.isnan(t.position_stamp_s)
    assert (t.depth_m, t.yaw_rad, t.received_s, t.vehicle_armed) == (0.31, 1.5, 1.0, True)


def test_a_fix_rides_in_a_position_block_and_round_trips() -> None:
    data = wire.encode_telemetry(WITH_FIX, 12.36)
    assert len(data) == wire.TELEMETRY_WITH_POSITION_SIZE == 112
    assert data[3] == wire.FLAG_ARMED | wire.FLAG_HAS_POSITION
    base = wire.encode_telemetry(BASE, 12.36)
    assert data[:3] == base[:3] and data[4:88] == base[4:]  # the v1 record, then the block
    t = wire.decode_telemetry(data)
    assert (t.north_m, t.east_m, t.position_stamp_s) == (3.25, -1.5, 12.2)
    assert t.has_position() and t.depth_m == 0.31 and t.attitude_stamp_s == 12.345


def test_old_88_byte_telemetry_from_another_sender_still_decodes() -> None:
    old = struct.pack("<BBBBI10d", 0xA5, 1, 1, 0x02, 99, 1.0, 2.0, 0.9, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.95)
    t = wire.decode_telemetry(old)
    assert (t.seq, t.depth_m, t.thrust_timeout, t.vehicle_armed) == (99, 2.0, True, False)
    assert not t.has_position()


def with_flags(data: bytes, flags: int) -> bytes:
    out = bytearray(data)
    out[3] = flags
    return bytes(out)


def with_position_value(index: int, value: float) -> bytes:
    out = bytearray(wire.encode_telemetry(WITH_FIX, 12.36))
    struct.pack_into("<d", out, 88 + 8 * index, value)
    return bytes(out)


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (with_flags(wire.encode_telemetry(BASE, 1.0), wire.FLAG_HAS_POSITION), "with the position flag must be 112"),
        (with_flags(wire.encode_telemetry(WITH_FIX, 1.0), 0), "without the position flag must be 88"),
        (wire.encode_telemetry(WITH_FIX, 1.0)[:100], "must be 112 bytes, got 100"),
        (wire.encode_telemetry(WITH_FIX, 1.0) + b"\x00", "must be 112 bytes, got 113"),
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
    assert len(wire.encode_telemetry(half, 0.0)) == 88
