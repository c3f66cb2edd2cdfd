"""Before anything flies: the link and the frame, each problem refused with the reason and what to set.

``gather_facts`` reads what the vehicle says (heartbeat, the streams asked for
against those delivered, the IMU, the EKF's status, the GCS system id, whether
its packets are signed, and its frame: ``FRAME_CONFIG``, ``SERVOn_FUNCTION``,
``MOT_n_DIRECTION``); ``link_problems`` and ``frame_check`` judge them (pure).
Every problem is one line: what is wrong, why it matters, what to set.

The frame check compares the preset's allocation with ArduSub's factor table
of the vehicle's frame (``drivers.ardusub.mixing.ardusub_frame``, its motor
directions applied): each thruster's column must point the way its motor's
factors do, or exactly the other way (the preset counts that propeller's
positive command the other way round: harmless, the link's mixer is derived
from the allocation, and it is reported). Anything else is a preset for
another frame.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from drivers.ardusub.mixing import AXIS_WRENCH_ROW, AXIS_WRENCH_SIGN, ardusub_frame
from drivers.mavlink.link import GCS_SYSTEM_ID, MavlinkLink
from drivers.mavlink.streams import GCS_SYSID_PARAMS
from groundstation.core.params import VehicleParams

FRAMES = {1: "vectored", 2: "vectored_6dof"}
"""ArduSub FRAME_CONFIG values this ground station mixes for (BlueROV2, BlueROV2 Heavy)."""
FRAME_NAMES = {
    0: "BlueROV1",
    3: "vectored_6dof_90deg",
    4: "simplerov_3",
    5: "simplerov_4",
    6: "simplerov_5",
    7: "custom",
}
MOTOR_FUNCTIONS = range(33, 41)
"""SERVOn_FUNCTION values Motor1..Motor8."""
MIN_DELIVERED = 0.5
"""A stream delivered at less than this fraction of the rate asked is a problem."""
CHECKED_STREAMS = ("SCALED_PRESSURE2", "ATTITUDE", "HIGHRES_IMU", "GLOBAL_POSITION_INT")
SITL_PARAM = "SIM_BUOYANCY"
"""A parameter only ArduSub's simulator has: the vehicle is SITL when it answers it."""


@dataclass
class LinkFacts:
    """What the vehicle said in the first seconds (``gather_facts``)."""

    heartbeat: bool = False
    requested_hz: dict[str, float] = field(default_factory=dict)
    delivered_hz: dict[str, float] = field(default_factory=dict)
    imu: bool = False
    ekf_ready: bool = False
    gcs_sysid: float | None = None
    gcs_param: str = "MAV_GCS_SYSID"
    vehicle_signs: bool | None = None
    have_key: bool = False
    rejected_signatures: float = 0.0
    frame_config: float | None = None
    motor_functions: dict[int, int] = field(default_factory=dict)
    motor_directions: dict[int, float] = field(default_factory=dict)
    sitl: bool = False
    fence: dict[str, float] = field(default_factory=dict)
    armed: bool = False


def gather_facts(
    link: MavlinkLink, have_key: bool = False, heartbeat_s: float = 10.0, ekf_s: float = 45.0, settle_s: float = 3.0
) -> LinkFacts:
    """Listen to the vehicle: heartbeat, stream rates (after ``settle_s``), IMU, EKF (up to ``ekf_s``),
    its parameters and its frame."""
    facts = LinkFacts(have_key=have_key)
    signed: list[bool] = []
    link.add_listener("HEARTBEAT", lambda msg: signed.append(_is_signed(msg)))
    facts.heartbeat = link.wait_connected(heartbeat_s)
    detail = link.stats().detail
    facts.rejected_signatures = detail.get("reject:bad_signature", 0.0) + detail.get("signing_reject_count", 0.0)
    if not facts.heartbeat:
        return facts
    time.sleep(settle_s)
    deadline = time.monotonic() + ekf_s
    while time.monotonic() < deadline and link.stats().detail.get("ekf_vz_valid") != 1.0:
        time.sleep(0.2)
    detail = link.stats().detail
    facts.ekf_ready = detail.get("ekf_vz_valid") == 1.0
    facts.armed = bool(detail.get("vehicle_armed"))
    facts.requested_hz = {k.split(":", 1)[1]: v for k, v in detail.items() if k.startswith("requested_hz:")}
    facts.delivered_hz = {k.split(":", 1)[1]: v for k, v in detail.items() if k.startswith("rate_hz:")}
    latest = link.latest()
    facts.imu = (
        facts.delivered_hz.get("HIGHRES_IMU", 0.0) > 0.0
        and latest is not None
        and math.isfinite(latest.imu_velocity_down_m_s)
    )
    facts.vehicle_signs = any(signed) if signed else None
    for name in GCS_SYSID_PARAMS:
        value = link.read_param(name, 2.0)
        if value is not None:
            facts.gcs_sysid, facts.gcs_param = value, name
            break
    servos = [f"SERVO{n}_FUNCTION" for n in range(1, 17)]
    motors = [f"MOT_{m}_DIRECTION" for m in range(1, 9)]
    fence = ["FENCE_ENABLE", "FENCE_TYPE", "FENCE_ALT_MIN"]
    values = link.read_params(["FRAME_CONFIG", *servos, *motors, *fence, SITL_PARAM], 3.0)
    facts.frame_config = values.get("FRAME_CONFIG")
    for n, name in enumerate(servos, start=1):
        if name in values and int(values[name]) in MOTOR_FUNCTIONS:
            facts.motor_functions[n] = int(values[name]) - 32
    for motor in sorted(facts.motor_functions.values()):
        if f"MOT_{motor}_DIRECTION" in values:
            facts.motor_directions[motor] = values[f"MOT_{motor}_DIRECTION"]
    facts.sitl = SITL_PARAM in values
    facts.fence = {k: values[k] for k in fence if k in values}
    return facts


def _is_signed(msg: Any) -> bool:
    buf = getattr(msg, "_msgbuf", b"")
    return len(buf) > 2 and buf[0] == 0xFD and bool(buf[2] & 0x01)


def link_problems(facts: LinkFacts, url: str, sysid: int = GCS_SYSTEM_ID, set_gcs_sysid: bool = False) -> list[str]:
    """What stops commissioning on this link, one line each (empty: go)."""
    if not facts.heartbeat:
        why = (
            f"; {facts.rejected_signatures:.0f} packets had a bad signature (the vehicle signs with another key)"
            if facts.rejected_signatures
            else ""
        )
        return [
            f"no HEARTBEAT from a submarine on {url}{why}: check the vehicle is powered, the endpoint "
            f"(BlueOS: a UDP endpoint sending to this machine's port) and --link"
        ]
    problems = []
    if facts.armed:
        problems.append("the vehicle is armed: disarm it (and leave it at the surface) before commissioning")
    if facts.vehicle_signs and not facts.have_key:
        problems.append(
            "the vehicle signs its MAVLink packets: give the key with --signing-key FILE (or RPD_MAVLINK_KEY)"
        )
    for name in CHECKED_STREAMS:
        asked, got = facts.requested_hz.get(name, 0.0), facts.delivered_hz.get(name, 0.0)
        if name == "HIGHRES_IMU":
            continue
        if asked and got < MIN_DELIVERED * asked:
            problems.append(
                f"{name}: asked for {asked:.0f} Hz, delivered {got:.1f} Hz: the vehicle does not follow "
                f"MAV_CMD_SET_MESSAGE_INTERVAL or the link is saturated (use a lower --rate, check the tether)"
            )
    if not facts.imu:
        problems.append(
            "no HIGHRES_IMU from the vehicle (a link without IMU): the actuation delay and the IMU-aided depth "
            "estimate need it; check the firmware streams it (ArduSub 4.x does when asked) and the link's bandwidth"
        )
    if not facts.ekf_ready:
        problems.append(
            "EKF_STATUS_REPORT does not say the vertical velocity is valid: wait for the EKF (about 10 s after "
            "boot), check the depth sensor and the IMU"
        )
    if facts.gcs_sysid is None:
        problems.append("the vehicle did not answer for MAV_GCS_SYSID (SYSID_MYGCS before ArduSub 4.7)")
    elif int(facts.gcs_sysid) != sysid and not set_gcs_sysid:
        problems.append(
            f"{facts.gcs_param} is {facts.gcs_sysid:.0f}: the vehicle takes pilot input only from that system id; "
            f"set {facts.gcs_param} {sysid}, or pass --set-gcs-sysid (commission sets it and puts "
            f"{facts.gcs_sysid:.0f} back at the end)"
        )
    return problems


@dataclass(frozen=True)
class FrameCheck:
    """The frame as the vehicle says it is, against the preset.

    Attributes:
        frame: ArduSub frame name (``vectored``, ``vectored_6dof``).
        directions: MOT_n_DIRECTION per motor.
        flipped: thrusters whose positive command the preset counts the other way round (0-based).
    """

    frame: str
    directions: tuple[float, ...]
    flipped: tuple[int, ...]


def frame_check(facts: LinkFacts, params: VehicleParams, preset: str) -> tuple[FrameCheck | None, list[str]]:
    """The vehicle's frame against the preset: (the check, problems one line each)."""
    cfg = facts.frame_config
    if cfg is None:
        return None, ["the vehicle did not answer for FRAME_CONFIG: not an ArduSub vehicle?"]
    if int(cfg) not in FRAMES:
        name = FRAME_NAMES.get(int(cfg), "unknown")
        return None, [
            f"FRAME_CONFIG {cfg:.0f} ({name}): this ground station mixes for FRAME_CONFIG 1 (vectored, BlueROV2) "
            f"and 2 (vectored_6dof, BlueROV2 Heavy) only"
        ]
    frame = FRAMES[int(cfg)]
    mixer_rows = ardusub_frame(frame).factors.shape[0]
    if mixer_rows != params.n_thrusters:
        other = {6: "bluerov2", 8: "bluerov2_heavy"}.get(mixer_rows, "a preset with as many thrusters")
        return None, [
            f"a preset for another frame: {preset} has {params.n_thrusters} thrusters, the vehicle's FRAME_CONFIG "
            f"{cfg:.0f} ({frame}) drives {mixer_rows} (SERVOn_FUNCTION Motor1..{mixer_rows}): start from {other}"
        ]
    if facts.motor_functions:
        missing = [m for m in range(1, mixer_rows + 1) if m not in facts.motor_functions.values()]
        if missing:
            names = ", ".join(f"Motor{m} ({32 + m})" for m in missing)
            return None, [
                f"FRAME_CONFIG {cfg:.0f} ({frame}) mixes {mixer_rows} motors but no servo output carries {names}: "
                f"set a SERVOn_FUNCTION to it (SERVO{missing[0]}_FUNCTION {32 + missing[0]} on a BlueROV2 frame)"
            ]
    directions = tuple(facts.motor_directions.get(m, 1.0) for m in range(1, params.n_thrusters + 1))
    flips, bad = allocation_flips(params.allocation, ardusub_frame(frame, directions).factors)
    if bad:
        names = ", ".join(params.thruster_names[i] for i in bad)
        return None, [
            f"a preset for another frame: thrusters {names} of {preset} do not push the way the vehicle's "
            f"motors do (FRAME_CONFIG {cfg:.0f} {frame}, MOT_n_DIRECTION {list(directions)})"
        ]
    return FrameCheck(frame, directions, flips), []


def allocation_flips(allocation: Any, factors: Any, tol: float = 1e-6) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """Per thruster, whether its allocation column agrees in sign with its motor's factors (pure).

    A motor's factors (roll, pitch, yaw, throttle, forward, lateral) push the wrench
    components ``AXIS_WRENCH_ROW`` with ``AXIS_WRENCH_SIGN``; on every component where the
    factor is not zero the column must have the same sign (agrees) or the opposite sign on
    all of them (flipped). Returns (flipped indices, mismatched indices).
    """
    b = np.asarray(allocation, dtype=float)
    f = np.asarray(factors, dtype=float)
    flipped, bad = [], []
    for i in range(b.shape[1]):
        signs = []
        for axis, factor in enumerate(f[i]):
            if abs(factor) < tol:
                continue
            entry = b[AXIS_WRENCH_ROW[axis], i] * AXIS_WRENCH_SIGN[axis]
            signs.append(0 if abs(entry) < tol else int(math.copysign(1, entry * factor)))
        if signs and all(s == 1 for s in signs):
            continue
        if signs and all(s == -1 for s in signs):
            flipped.append(i)
        else:
            bad.append(i)
    return tuple(flipped), tuple(bad)


def depth_problems(
    min_depth_m: float, max_depth_m: float, rating_m: float, fence: Mapping[str, float], hull_m: float = 0.3
) -> list[str]:
    """The depth range asked for against the vehicle's limits (pure)."""
    problems = []
    if not 0.0 <= min_depth_m < max_depth_m:
        problems.append(f"depth range {min_depth_m:g}..{max_depth_m:g} m: need 0 <= --min-depth < --max-depth")
        return problems
    if min_depth_m < hull_m:
        problems.append(
            f"--min-depth {min_depth_m:g} m: the hull breaches above {hull_m:g} m (the heave model does not hold "
            f"there); use at least {hull_m:g} m"
        )
    if max_depth_m > rating_m:
        problems.append(f"--max-depth {max_depth_m:g} m is deeper than the vehicle's rated {rating_m:g} m (its preset)")
    if fence.get("FENCE_ENABLE", 0.0) >= 1.0 and int(fence.get("FENCE_TYPE", 0.0)) & 1:
        limit = -fence.get("FENCE_ALT_MIN", -math.inf)
        if math.isfinite(limit) and max_depth_m > limit:
            problems.append(
                f"--max-depth {max_depth_m:g} m is below the vehicle's depth fence (FENCE_ALT_MIN "
                f"{fence['FENCE_ALT_MIN']:g} m): it would act first"
            )
    return problems


def sysid_fix_needed(facts: LinkFacts, sysid: int = GCS_SYSTEM_ID) -> bool:
    """The GCS id must be changed for this ground station to pilot."""
    return facts.gcs_sysid is not None and int(facts.gcs_sysid) != sysid


def motor_list(facts: LinkFacts) -> Sequence[int]:
    """The motors the vehicle drives (SERVOn_FUNCTION Motor k), in order."""
    return sorted(facts.motor_functions.values())
