"""Zenoh key expressions and payload schema, version 1 — the one place they are defined.

Every key lives under ``auv/<id>/``:

=========================  =========  ==========================  =====================
key                        kind       payload                     direction
=========================  =========  ==========================  =====================
``telemetry``              pub/sub    binary ``Telemetry``        vehicle -> loop
``command``                pub/sub    binary ``ThrusterCommand``  loop -> vehicle
``truth``                  pub/sub    binary ``GroundTruth``      simulator -> scoring
``sim/admin``              queryable  JSON request / JSON reply   anyone -> simulator
``loop/status``            pub/sub    JSON ``status``             loop -> TUI (20-50 Hz)
``loop/command``           queryable  JSON request / JSON reply   TUI, scripts -> loop
``alive/vehicle``          liveliness token                       vehicle
``alive/loop``             liveliness token                       control loop
=========================  =========  ==========================  =====================

Binary payloads (record format version 3) are little-endian ``struct`` records
with a 8-byte header ``magic u8 (0xA5) | version u8 (3) | kind u8 | flags u8 |
seq u32`` and a 4-byte trailer, ``crc32 u32``: the CRC-32 (``zlib.crc32``, the
IEEE 802.3 polynomial) of every byte before it. Telemetry with
``FLAG_HAS_POSITION`` carries a position block after its 88-byte base record,
and with ``FLAG_HAS_IMU`` an accelerometer block after that (the newest
specific force in body axes FRD, the running NED integral of the earth-frame
acceleration and its stamp: 7 doubles); the flags say which blocks follow
(92 bytes with the trailer and neither block, +24 with the position, +56 with
the accelerometer). Version 2 (the same records without the accelerometer
block) and version 1 (without the trailer) are refused and counted: a record
of another layout, or whose bytes were changed on the way, must not be flown.
JSON payloads are objects with ``"v": 1`` (unchanged). Decoders raise
``WireError`` with the reason on anything malformed, truncated, of the wrong
version, failing its checksum (``ChecksumError``), non-finite or out of range;
receivers drop such messages and count them.
"""

from __future__ import annotations

import json
import math
import struct
import zlib
from dataclasses import dataclass
from typing import Any

from groundstation.core.types import Telemetry, ThrusterCommand

VERSION = 1
"""Version of the JSON payloads (``"v"``)."""
RECORD_VERSION = 3
"""Version of the binary records: 3 adds the accelerometer block, 2 the CRC-32 trailer (1 had none)."""
MAGIC = 0xA5
KIND_TELEMETRY = 1
KIND_COMMAND = 2
KIND_TRUTH = 3

FLAG_ARMED = 0x01
FLAG_THRUST_TIMEOUT = 0x02
FLAG_HAS_POSITION = 0x04
"""Telemetry: a position block (north_m, east_m, position_stamp_s) follows the base record."""
FLAG_HAS_IMU = 0x08
"""Telemetry: an accelerometer block follows (after the position block when both are there)."""
MAX_ABS_SPECIFIC_FORCE_M_S2 = 160.0
"""16 g, the accelerometer's widest range."""

MAX_THRUSTERS = 16
MAX_ABS_DEPTH_M = 1000.0
MAX_ABS_ANGLE_RAD = 2.0 * math.pi
MAX_ABS_RATE_RAD_S = 50.0
MAX_ABS_COMMAND = 1.0
MAX_ABS_POSITION_M = 1.0e5
MAX_ABS_VELOCITY = 100.0
MAX_JSON_BYTES = 65536

_HEADER = struct.Struct("<BBBBI")
_CRC = struct.Struct("<I")
CRC_SIZE = _CRC.size
# time_s, depth_m, depth_stamp_s, roll, pitch, yaw, p, q, r, attitude_stamp_s
_TELEMETRY = struct.Struct("<BBBBI10d")
# optional block after the base record when FLAG_HAS_POSITION: north_m, east_m, position_stamp_s
_POSITION = struct.Struct("<3d")
TELEMETRY_SIZE = _TELEMETRY.size + CRC_SIZE
TELEMETRY_WITH_POSITION_SIZE = _TELEMETRY.size + _POSITION.size + CRC_SIZE
# optional block when FLAG_HAS_IMU: specific force x, y, z (body FRD), integrated NED velocity, its stamp
_IMU = struct.Struct("<7d")
# telemetry_seq (i64), n_thrusters (u8), then n doubles
_COMMAND_HEAD = struct.Struct("<BBBBIqB")
# time_s, eta(6), nu(6), heave force applied (N), n_thrusters, then n thrust forces
_TRUTH_HEAD = struct.Struct("<BBBBI14dB")


class WireError(ValueError):
    """A payload could not be decoded; ``str(err)`` is the reason."""


class ChecksumError(WireError):
    """A binary record's CRC-32 trailer does not match its bytes (changed on the way)."""


def with_crc(body: bytes) -> bytes:
    """``body`` (a record without its trailer) followed by its CRC-32 trailer."""
    return bytes(body) + _CRC.pack(zlib.crc32(body))


def _check_crc(data: bytes) -> None:
    """Raise ``ChecksumError`` unless the last 4 bytes are the CRC-32 of the others (length checked first)."""
    (crc,) = _CRC.unpack_from(data, len(data) - CRC_SIZE)
    computed = zlib.crc32(memoryview(data)[: len(data) - CRC_SIZE])
    if crc != computed:
        raise ChecksumError(f"checksum mismatch: CRC-32 0x{crc:08x}, computed 0x{computed:08x}")


def key(vehicle_id: str, leaf: str) -> str:
    """The key expression ``auv/<vehicle_id>/<leaf>``; rejects ids zenoh cannot carry."""
    if not vehicle_id or any(c in vehicle_id for c in "/*$?#"):
        raise ValueError(f"vehicle id {vehicle_id!r} must be non-empty and free of / * $ ? #")
    return f"auv/{vehicle_id}/{leaf}"


TELEMETRY = "telemetry"
COMMAND = "command"
TRUTH = "truth"
SIM_ADMIN = "sim/admin"
LOOP_STATUS = "loop/status"
LOOP_COMMAND = "loop/command"
ALIVE_VEHICLE = "alive/vehicle"
ALIVE_LOOP = "alive/loop"


@dataclass(frozen=True, slots=True)
class GroundTruth:
    """Simulator state for scoring (never used for control).

    Attributes:
        seq: sample counter.
        time_s: simulated time, s.
        eta: pose [x, y, z, roll, pitch, yaw] (m, rad), NED.
        nu: body velocity [u, v, w, p, q, r] (m/s, rad/s).
        heave_force_n: earth-frame heave force the thrusters delivered, N (positive down).
        thrust_n: per-thruster force actually produced, N.
    """

    seq: int
    time_s: float
    eta: tuple[float, ...]
    nu: tuple[float, ...]
    heave_force_n: float
    thrust_n: tuple[float, ...]


def _check_header(data: bytes, kind: int, min_len: int) -> tuple[int, int]:
    if len(data) < _HEADER.size:
        raise WireError(f"truncated: {len(data)} bytes, header needs {_HEADER.size}")
    magic, version, got_kind, flags, seq = _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise WireError(f"bad magic 0x{magic:02x}")
    if version != RECORD_VERSION:
        raise WireError(f"unsupported record version {version} (this build speaks {RECORD_VERSION})")
    if got_kind != kind:
        raise WireError(f"wrong kind {got_kind}, expected {kind}")
    if len(data) < min_len + CRC_SIZE:
        raise WireError(f"truncated: {len(data)} bytes, need {min_len + CRC_SIZE}")
    return flags, seq


def _check_finite(name: str, values: tuple[float, ...], bound: float) -> None:
    for v in values:
        if not math.isfinite(v):
            raise WireError(f"{name}: non-finite value {v}")
        if abs(v) > bound:
            raise WireError(f"{name}: {v} out of range (|x| <= {bound})")


def encode_telemetry(t: Telemetry, time_s: float) -> bytes:
    """Pack a telemetry sample (``time_s`` = vehicle clock at publication).

    A sample with a position fix (``t.has_position()``) sets ``FLAG_HAS_POSITION``
    and appends the position block, one with an accelerometer (``t.has_accelerometer()``)
    ``FLAG_HAS_IMU`` and the accelerometer block; the record ends with the CRC-32 trailer.
    """
    position = t.has_position()
    imu = t.has_accelerometer()
    flags = (
        (FLAG_ARMED if t.vehicle_armed else 0)
        | (FLAG_THRUST_TIMEOUT if t.thrust_timeout else 0)
        | (FLAG_HAS_POSITION if position else 0)
        | (FLAG_HAS_IMU if imu else 0)
    )
    base = _TELEMETRY.pack(
        MAGIC,
        RECORD_VERSION,
        KIND_TELEMETRY,
        flags,
        t.seq & 0xFFFFFFFF,
        time_s,
        t.depth_m,
        t.depth_stamp_s,
        t.roll_rad,
        t.pitch_rad,
        t.yaw_rad,
        t.roll_rate_rad_s,
        t.pitch_rate_rad_s,
        t.yaw_rate_rad_s,
        t.attitude_stamp_s,
    )
    if position:
        base += _POSITION.pack(t.north_m, t.east_m, t.position_stamp_s)
    if imu:
        base += _IMU.pack(
            t.accel_x_m_s2,
            t.accel_y_m_s2,
            t.accel_z_m_s2,
            t.imu_velocity_north_m_s,
            t.imu_velocity_east_m_s,
            t.imu_velocity_down_m_s,
            t.imu_stamp_s,
        )
    return with_crc(base)


def telemetry_size(flags: int) -> int:
    """The length of a telemetry record with these flags, trailer included, bytes."""
    return (
        TELEMETRY_SIZE
        + (_POSITION.size if flags & FLAG_HAS_POSITION else 0)
        + (_IMU.size if flags & FLAG_HAS_IMU else 0)
    )


def decode_telemetry(data: bytes, received_s: float = math.nan) -> Telemetry:
    """Unpack and validate a telemetry sample (``telemetry_size`` of its flags); raises ``WireError``."""
    flags, _ = _check_header(data, KIND_TELEMETRY, _TELEMETRY.size)
    size = telemetry_size(flags)
    if len(data) != size:
        with_or_not = "with" if flags & FLAG_HAS_POSITION else "without"
        imu = " and the accelerometer flag" if flags & FLAG_HAS_IMU else ""
        raise WireError(f"telemetry {with_or_not} the position flag{imu} must be {size} bytes, got {len(data)}")
    _check_crc(data)
    (_, _, _, flags, seq, time_s, depth, depth_stamp, roll, pitch, yaw, p, q, r, att_stamp) = _TELEMETRY.unpack_from(
        data
    )
    _check_finite("time_s", (time_s, depth_stamp, att_stamp), 1.0e9)
    _check_finite("depth_m", (depth,), MAX_ABS_DEPTH_M)
    _check_finite("attitude_rad", (roll, pitch, yaw), MAX_ABS_ANGLE_RAD)
    _check_finite("rates_rad_s", (p, q, r), MAX_ABS_RATE_RAD_S)
    north = east = pos_stamp = math.nan
    if flags & FLAG_HAS_POSITION:
        north, east, pos_stamp = _POSITION.unpack_from(data, _TELEMETRY.size)
        _check_finite("position_m", (north, east), MAX_ABS_POSITION_M)
        _check_finite("position_stamp_s", (pos_stamp,), 1.0e9)
    imu: dict[str, float] = {}
    if flags & FLAG_HAS_IMU:
        fx, fy, fz, vn, ve, vd, imu_stamp = _IMU.unpack_from(
            data, _TELEMETRY.size + (_POSITION.size if flags & FLAG_HAS_POSITION else 0)
        )
        _check_finite("accel_m_s2", (fx, fy, fz), MAX_ABS_SPECIFIC_FORCE_M_S2)
        _check_finite("imu_velocity_m_s", (vn, ve, vd), 1.0e6)
        _check_finite("imu_stamp_s", (imu_stamp,), 1.0e9)
        imu = {
            "accel_x_m_s2": fx,
            "accel_y_m_s2": fy,
            "accel_z_m_s2": fz,
            "imu_velocity_north_m_s": vn,
            "imu_velocity_east_m_s": ve,
            "imu_velocity_down_m_s": vd,
            "imu_stamp_s": imu_stamp,
        }
    return Telemetry(
        seq=seq,
        depth_m=depth,
        depth_stamp_s=depth_stamp,
        roll_rad=roll,
        pitch_rad=pitch,
        yaw_rad=yaw,
        roll_rate_rad_s=p,
        pitch_rate_rad_s=q,
        yaw_rate_rad_s=r,
        attitude_stamp_s=att_stamp,
        received_s=received_s,
        vehicle_armed=bool(flags & FLAG_ARMED),
        thrust_timeout=bool(flags & FLAG_THRUST_TIMEOUT),
        north_m=north,
        east_m=east,
        position_stamp_s=pos_stamp,
        **imu,
    )


def encode_command(c: ThrusterCommand) -> bytes:
    """Pack normalised thruster commands."""
    n = len(c.commands)
    if not 0 < n <= MAX_THRUSTERS:
        raise WireError(f"thruster count {n} not in 1..{MAX_THRUSTERS}")
    head = _COMMAND_HEAD.pack(
        MAGIC, RECORD_VERSION, KIND_COMMAND, FLAG_ARMED if c.armed else 0, c.seq & 0xFFFFFFFF, c.telemetry_seq, n
    )
    return with_crc(head + struct.pack(f"<{n}d", *c.commands))


def decode_command(data: bytes, expected_thrusters: int | None = None) -> ThrusterCommand:
    """Unpack and validate thruster commands (each in [-1, 1]); raises ``WireError``."""
    flags, seq = _check_header(data, KIND_COMMAND, _COMMAND_HEAD.size)
    *_, telemetry_seq, n = _COMMAND_HEAD.unpack_from(data)
    if not 0 < n <= MAX_THRUSTERS:
        raise WireError(f"thruster count {n} not in 1..{MAX_THRUSTERS}")
    if expected_thrusters is not None and n != expected_thrusters:
        raise WireError(f"{n} thruster commands for a vehicle with {expected_thrusters}")
    if len(data) != _COMMAND_HEAD.size + 8 * n + CRC_SIZE:
        raise WireError(
            f"command with {n} thrusters must be {_COMMAND_HEAD.size + 8 * n + CRC_SIZE} bytes, got {len(data)}"
        )
    _check_crc(data)
    commands = struct.unpack_from(f"<{n}d", data, _COMMAND_HEAD.size)
    _check_finite("commands", commands, MAX_ABS_COMMAND)
    return ThrusterCommand(seq=seq, commands=commands, telemetry_seq=telemetry_seq, armed=bool(flags & FLAG_ARMED))


def encode_truth(g: GroundTruth) -> bytes:
    """Pack a ground-truth sample."""
    n = len(g.thrust_n)
    head = _TRUTH_HEAD.pack(
        MAGIC, RECORD_VERSION, KIND_TRUTH, 0, g.seq & 0xFFFFFFFF, g.time_s, *g.eta, *g.nu, g.heave_force_n, n
    )
    return with_crc(head + struct.pack(f"<{n}d", *g.thrust_n))


def decode_truth(data: bytes) -> GroundTruth:
    """Unpack and validate a ground-truth sample; raises ``WireError``."""
    _, seq = _check_header(data, KIND_TRUTH, _TRUTH_HEAD.size)
    fields = _TRUTH_HEAD.unpack_from(data)
    time_s, eta, nu, heave, n = fields[5], fields[6:12], fields[12:18], fields[18], fields[19]
    if n > MAX_THRUSTERS or len(data) != _TRUTH_HEAD.size + 8 * n + CRC_SIZE:
        raise WireError(f"truth with {n} thrusters has wrong length {len(data)}")
    _check_crc(data)
    thrust = struct.unpack_from(f"<{n}d", data, _TRUTH_HEAD.size)
    _check_finite("time_s", (time_s,), 1.0e9)
    _check_finite("eta", eta, MAX_ABS_POSITION_M)
    _check_finite("nu", nu, MAX_ABS_VELOCITY)
    _check_finite("thrust_n", (heave, *thrust), 1.0e4)
    return GroundTruth(seq=seq, time_s=time_s, eta=eta, nu=nu, heave_force_n=heave, thrust_n=thrust)


# ---- JSON payloads: simulator admin, loop status, operator commands ----------

SIM_ADMIN_COMMANDS = ("status", "reset", "scenario", "pause", "resume", "seed", "lockstep")
"""Simulator admin requests: ``{"v":1, "cmd": <one of these>, "args": {...}}``.

- ``status``: reply ``{"ok": true, "status": {...}}`` (time, paused, lockstep, rejects, latency, ...).
- ``reset``: ``args`` may hold ``depth_m`` (initial depth, default 0) — state, time and sensors reset.
- ``scenario``: ``args = {"name": "nominal"|"disturbed"|PATH, "set": {DOTTED_KEY: value}}``
  (``set`` optional: scenario values overridden as ``sim-vehicle --set`` does).
- ``pause`` / ``resume``: real-time clock only.
- ``seed``: ``args = {"seed": int}``; takes effect at the next reset.
- ``lockstep``: ``args = {"enabled": bool, "period_s": float}``.
"""

LOOP_COMMANDS = (
    "arm",
    "disarm",
    "estop",
    "set_controller",
    "set_gains",
    "set_reference",
    "start_trajectory",
    "stop_trajectory",
    "hold",
    "nudge",
    "ack_alarm",
    "shutdown",
    "status",
    "set_axes",
    "pilot",
    "take_control",
    "release_control",
    "answer_takeover",
)
"""Operator requests to the loop: ``{"v":1, "cmd": <one of these>, "args": {...}}``.

- ``arm`` / ``disarm`` / ``estop`` (zero thrust and disarm) / ``ack_alarm`` / ``shutdown``: no args.
- ``set_controller``: ``{"name": "pd"|"rpd"|"pid"}`` (bumpless switch).
- ``set_gains``: ``{"gains": {key: number}}`` for the active controller.
- ``set_reference``: ``{"trajectory": "paper"|"hold:DEPTH"|"hold"|PATH[+heading:T=DEG,...]}``.
- ``start_trajectory`` / ``stop_trajectory``: start the loaded trajectory at t = 0 / hold where it is.
- ``hold``: hold the current measured pose (``{"depth_m": float}``: that depth).
  ``nudge``: ``{"delta_m": float}`` moves the depth set-point, ``{"axis": "yaw", "delta_deg": float}``
  (or ``"delta"`` in m / rad) another axis.
- ``set_axes``: ``{"axes": "z"|"z,yaw"|"z,roll,pitch,yaw"|"all"}`` (bumpless; "all" needs a position fix).
- ``pilot``: ``{"surge"|"sway"|"heave"|"yaw": float in [-1, 1], "timeout_s": float}``: open-loop input
  on the free axes, set-point moves on the closed-loop ones, back to zero after the dead-man timeout.
- ``take_control`` (``{"force": true}``: ask the holder to hand over) / ``answer_takeover``
  (``{"allow": bool}``: the holder's answer) / ``release_control``: the
  single operator in control (``groundstation.runtime.control_lease``); the request's top-level
  ``client`` (secret id) and ``name`` say who asks.
Reply: ``{"v":1, "ok": bool, "reason": str}`` (reason says why a request was refused).
"""


def encode_json(obj: dict[str, Any]) -> bytes:
    """Serialise a JSON payload, stamping the schema version."""
    return json.dumps({"v": VERSION, **obj}, separators=(",", ":"), allow_nan=False).encode()


def decode_json(data: bytes) -> dict[str, Any]:
    """Parse and version-check a JSON payload; raises ``WireError``."""
    if len(data) > MAX_JSON_BYTES:
        raise WireError(f"JSON payload of {len(data)} bytes exceeds {MAX_JSON_BYTES}")
    try:
        obj = json.loads(data, parse_constant=_reject_constant, parse_float=_finite_float)
    except WireError:
        raise
    except (UnicodeDecodeError, ValueError) as err:  # also ints beyond Python's 4300-digit limit
        raise WireError(f"not JSON: {err}") from None
    except RecursionError:
        raise WireError("JSON nested too deeply") from None
    if not isinstance(obj, dict):
        raise WireError("JSON payload must be an object")
    if obj.get("v") != VERSION:
        raise WireError(f"unsupported version {obj.get('v')!r} (this build speaks {VERSION})")
    return obj


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise WireError(f"non-finite JSON number {text[:20]}")
    return value


def _reject_constant(name: str) -> float:
    raise WireError(f"non-finite JSON constant {name}")


def decode_request(data: bytes, allowed: tuple[str, ...]) -> tuple[str, dict[str, Any]]:
    """Parse a ``{"v":1,"cmd":..,"args":{..}}`` request; returns (cmd, args)."""
    obj = decode_json(data)
    cmd = obj.get("cmd")
    if cmd not in allowed:
        raise WireError(f"unknown command {cmd!r}; expected one of {', '.join(allowed)}")
    args = obj.get("args", {})
    if not isinstance(args, dict):
        raise WireError("args must be an object")
    return cmd, args


def encode_request(cmd: str, **args: Any) -> bytes:
    """Build a request payload."""
    return encode_json({"cmd": cmd, "args": args})


def encode_reply(ok: bool, reason: str = "", **extra: Any) -> bytes:
    """Build a reply payload ``{"v":1,"ok":..,"reason":..}``."""
    return encode_json({"ok": ok, "reason": reason, **extra})
