"""MavlinkLink against the ArduSub-like MavlinkFace of the real simulator, over real loopback UDP.

The helpers at the top are shared with the other test_mavlink_* contract files.
"""

from __future__ import annotations

import math
import os
import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import pytest

from drivers.host.ports import free_port
from drivers.mavlink.connection import A, mavlink_connection
from drivers.mavlink.link import MavlinkLink
from groundstation.config.load import load_vehicle
from groundstation.core.params import VehicleParams
from groundstation.core.types import ThrusterCommand
from sim_vehicle.mavlink_face import MavlinkFace
from sim_vehicle.scenario import load_scenario
from sim_vehicle.server import SimVehicle
from tests.helpers import wait_for

HEAVY: VehicleParams = load_vehicle("bluerov2_heavy")
KEY = bytes(range(1, 33))
WRONG_KEY = bytes(range(101, 133))
DOWN = (0.0, 0.0, 0.0, 0.0, -0.4, 0.4, 0.4, -0.4)
"""Heavy's verticals pushing down (heave row is [0 0 0 0 -1 1 1 -1])."""


@contextmanager
def vehicle(params: VehicleParams = HEAVY, **sim_kw: Any) -> Iterator[SimVehicle]:
    """A real-time simulated vehicle (in process), closed at exit."""
    sim = SimVehicle(params, load_scenario("nominal"), seed=1, **sim_kw).start()
    try:
        yield sim
    finally:
        sim.close()


@contextmanager
def face_and_link(
    sim: SimVehicle,
    face_kw: dict[str, Any] | None = None,
    link_kw: dict[str, Any] | None = None,
    port: int | None = None,
) -> Iterator[tuple[MavlinkFace, MavlinkLink]]:
    """The face sending to our link listening on a free loopback UDP port."""
    port = port or free_port(socket.SOCK_DGRAM)
    link = MavlinkLink(f"udpin:127.0.0.1:{port}", params=sim.preset, rate_hz=50.0, **(link_kw or {}))
    face = None
    try:
        face = MavlinkFace(sim, f"udpout:127.0.0.1:{port}", **(face_kw or {}))
        yield face, link
    finally:
        link.close()
        if face is not None:
            face.close()


def first_sample(link: MavlinkLink, timeout_s: float = 10.0) -> Any:
    """Wait for the heartbeat and the first telemetry sample."""
    assert link.wait_connected(timeout_s), "no vehicle heartbeat"
    sample = link.wait_newer(-1, timeout_s)
    assert sample is not None, f"no telemetry: {link.stats()}"
    return sample


def drive(
    link: MavlinkLink,
    commands: tuple[float, ...],
    until: Any,
    timeout_s: float = 10.0,
    what: str = "the vehicle to respond",
) -> None:
    """Send ``commands`` (armed) at the telemetry rate until ``until()`` holds."""
    seq = [0]

    def step() -> bool:
        t = link.wait_newer(link.latest().seq if link.latest() else -1, 0.1)
        seq[0] += 1
        link.send(ThrusterCommand(seq[0], commands, t.seq if t else -1, True))
        return bool(until())

    wait_for(step, timeout_s, interval_s=0.0, what=what)


def raw_sender(to_port: int, sysid: int, key: bytes | None = None) -> Any:
    """A pymavlink connection sending to a UDP port (a rogue or second ground station)."""
    conn = mavlink_connection(f"udpout:127.0.0.1:{to_port}", source_system=sysid, source_component=190)
    if key is not None:
        conn.setup_signing(key, sign_outgoing=True)
    return conn


def face_port(face: MavlinkFace) -> int:
    """The UDP port the face sends from (and receives on)."""
    port = face._conn.local_port
    assert port is not None
    return port


def true_depth_m(sim: SimVehicle) -> float:
    """The simulator's true depth (its ground truth), m."""
    return float(sim._sim.truth(0).eta[2])


# ---- handshake and telemetry ------------------------------------------------------------------
def test_link_is_a_vehicle_link_and_telemetry_flows_after_the_heartbeat() -> None:
    from drivers.link import VehicleLink

    with vehicle() as sim, face_and_link(sim) as (face, link):
        assert isinstance(link, VehicleLink)
        sample = first_sample(link)
        assert link.n_thrusters == 8
        assert abs(sample.depth_m - true_depth_m(sim)) < 0.05
        nxt = link.wait_newer(sample.seq, 5.0)
        assert nxt is not None and nxt.seq > sample.seq and nxt.depth_stamp_s >= sample.depth_stamp_s
        wait_for(lambda: link.latest().depth_stamp_s > sample.depth_stamp_s, what="a newer depth reading")
        wait_for(lambda: link.latest().attitude_stamp_s == link.latest().attitude_stamp_s, what="attitude")
        st = link.stats()
        assert st.connected and st.received >= 2 and st.rejected == 0
        assert st.detail["telemetry_requests"] >= 1 and st.detail["mode"] == 19  # MANUAL
        assert st.detail["surface_source:vehicle BARO2_GND_PRESS"] == 1.0
        wait_for(lambda: len(link.servo_pwm()) == 16, what="SERVO_OUTPUT_RAW")


def test_the_faces_ekf_speed_is_used_only_once_its_ekf_status_says_valid() -> None:
    """The face sends EKF_STATUS_REPORT with the firmware's start-up flags (0x400, 0, then 0xA7; here at
    2 s and 4 s of the face's time): the link withholds the vertical speed until they say valid."""
    from sim_vehicle.mavlink_face_streams import EkfTimeline

    seen: list[tuple[float, float]] = []  # (vehicle time of the depth reading s, vehicle speed m/s)

    def valid_speed() -> bool:
        t = link.latest()
        if t is not None and (not seen or t.depth_stamp_s != seen[-1][0]):
            seen.append((t.depth_stamp_s, t.vehicle_depth_rate_m_s))
        return bool(seen) and math.isfinite(seen[-1][1])

    with vehicle() as sim, face_and_link(sim, face_kw={"ekf": EkfTimeline(started_s=2.0, valid_s=4.0)}) as (_, link):
        first_sample(link)
        wait_for(valid_speed, 20.0, interval_s=0.005, what="the vehicle speed once the face's EKF says valid")
    withheld = [stamp for stamp, rate in seen if math.isnan(rate)]
    used = [stamp for stamp, rate in seen if math.isfinite(rate)]
    assert withheld and max(withheld) < 4.5 and min(used) >= 3.9, seen  # 0.1 s: the report's own 3 Hz


def test_before_the_link_asks_only_ardusubs_default_streams_flow() -> None:
    """As ArduSub 4.7 on its SITL: heartbeats at 1 Hz, ATTITUDE ~10 Hz, SCALED_PRESSURE2 ~2 Hz, no SERVO_OUTPUT_RAW."""
    with vehicle() as sim:
        port = free_port(socket.SOCK_DGRAM)
        listener = mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=201)
        face = MavlinkFace(sim, f"udpout:127.0.0.1:{port}")
        try:
            hb = listener.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
            assert hb is not None and hb.type == A.MAV_TYPE_SUBMARINE and hb.custom_mode == 19
            assert not hb.base_mode & A.MAV_MODE_FLAG_SAFETY_ARMED  # ArduSub boots disarmed
            counts: dict[str, int] = {}
            stop = time.monotonic() + 2.0
            while time.monotonic() < stop:
                msg = listener.recv_match(blocking=True, timeout=0.1)
                if msg is not None:
                    counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
            assert 8 <= counts.get("ATTITUDE", 0) <= 30 and 1 <= counts.get("SCALED_PRESSURE2", 0) <= 8
            assert "SERVO_OUTPUT_RAW" not in counts and "SCALED_IMU2" not in counts
        finally:
            face.close()
            listener.close()


# ---- arming, modes, acks ------------------------------------------------------------------------
def test_arm_and_disarm_with_ack_and_manual_mode_first() -> None:
    with vehicle() as sim, face_and_link(sim, link_kw={"auto_arm": False}) as (face, link):
        first_sample(link)
        assert link.request_mode("STABILIZE") == (True, "accepted") and face.mode == 0
        assert link.request_mode("FLYING") == (False, "unknown ArduSub mode 'FLYING'")
        ok, reason = link.request_arm(True)
        assert (ok, reason) == (True, "accepted") and sim.armed and face.mode == 19
        wait_for(lambda: link.latest().vehicle_armed, what="armed flag in telemetry")
        assert link.request_arm(False) == (True, "accepted") and not sim.armed


def test_acks_meant_for_another_ground_station_are_ignored() -> None:
    with vehicle() as sim, face_and_link(sim, link_kw={"auto_arm": False}) as (face, link):
        first_sample(link)
        other = raw_sender(face_port(face), sysid=255)  # e.g. MAVProxy polling the home position
        try:
            other.mav.command_long_send(1, 1, A.MAV_CMD_GET_HOME_POSITION, 0, 0, 0, 0, 0, 0, 0, 0)
            wait_for(lambda: link.stats().detail.get("ack_for_others", 0) >= 1, what="the foreign ack")
        finally:
            other.close()


def test_no_heartbeat_means_no_arm() -> None:
    port = free_port(socket.SOCK_DGRAM)
    with MavlinkLink(f"udpin:127.0.0.1:{port}", params=HEAVY) as link:
        assert link.request_arm(True, 0.2) == (False, "no vehicle heartbeat")
        assert not link.stats().connected and link.latest() is None


# ---- thrust paths -----------------------------------------------------------------------------
@pytest.mark.parametrize("path", ["wrench", "pwm"])
def test_commands_move_the_simulated_vehicle_on_both_thrust_paths(path: str) -> None:
    with vehicle() as sim, face_and_link(sim, {"thrust_path": path}, {"thrust_path": path}) as (face, link):
        first_sample(link)
        start = true_depth_m(sim)
        drive(link, DOWN, lambda: true_depth_m(sim) > start + 0.15, what="a 15 cm dive")
        assert sim.armed  # armed by the commands' flag (auto arm)
        assert face.servo_pwm == (1500, 1500, 1500, 1500, 1340, 1660, 1660, 1340)
        assert link.latest().depth_m > start + 0.1
        assert link.stats().detail["auto_arm_requests"] >= 1


def test_pwm_path_drives_each_thruster_on_its_own_channel_with_its_direction() -> None:
    face_kw = {"thrust_path": "pwm", "passthrough_channels": (1, 2, 3, 4, 5, 6, 7, 8)}
    link_kw = {"thrust_path": "pwm", "thruster_directions": (1, 1, 1, 1, -1, 1, 1, 1)}
    with vehicle() as sim, face_and_link(sim, face_kw, link_kw) as (face, link):
        first_sample(link)
        cmd = (0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 0.7, -0.8)
        drive(
            link,
            cmd,
            lambda: face.servo_pwm == (1540, 1420, 1620, 1340, 1300, 1260, 1780, 1180),
            what="per-thruster PWM",
        )


def test_commands_not_armed_are_neutral_and_a_low_flag_disarms_the_vehicle() -> None:
    with vehicle() as sim, face_and_link(sim, link_kw={"auto_disarm_after_s": 0.3}) as (face, link):
        first_sample(link)
        start = true_depth_m(sim)
        drive(link, DOWN, lambda: true_depth_m(sim) > start + 0.05)
        wait_for(lambda: sim.armed, what="armed")
        seq = [0]

        def idle() -> bool:
            seq[0] += 1
            link.send(ThrusterCommand(seq[0], DOWN, -1, False))
            return not sim.armed and face.servo_pwm == (1500,) * 8

        wait_for(idle, 5.0, interval_s=0.02, what="neutral and disarmed")
        assert link.stats().detail["auto_disarm_requests"] >= 1


@pytest.mark.parametrize("disarms", [True, False])
def test_pilot_input_failsafe_zeroes_thrust_when_commands_stop(disarms: bool) -> None:
    """FS_PILOT_INPUT 2 (ArduSub's default, disarm) and 1 (neutral only)."""
    face_kw = {"pilot_timeout_s": 0.3, "pilot_failsafe_disarms": disarms}
    with vehicle() as sim, face_and_link(sim, face_kw=face_kw) as (face, link):
        first_sample(link)
        start = true_depth_m(sim)
        drive(link, DOWN, lambda: true_depth_m(sim) > start + 0.05)
        assert face.servo_pwm != (1500,) * 8
        wait_for(lambda: face.stats().get("pilot_failsafes", 0) >= 1, what="the pilot-input failsafe")
        wait_for(lambda: face.servo_pwm == (1500,) * 8, what="neutral outputs")
        assert sim.armed is not disarms
        wait_for(lambda: link.latest().thrust_timeout, what="'Lost manual control' latched in telemetry")
        if disarms:
            wait_for(lambda: not link.latest().vehicle_armed, what="the vehicle's own disarm in telemetry")
        assert link.stats().detail["vehicle_failsafe:pilot failsafe"] == 1.0


def test_gcs_failsafe_disarms_when_the_ground_station_falls_silent() -> None:
    with (
        vehicle() as sim,
        face_and_link(sim, face_kw={"gcs_timeout_s": 0.5, "pilot_timeout_s": 60.0}, link_kw={"source_system": 201}) as (
            face,
            link,
        ),
    ):
        first_sample(link)  # our link is not the GCS here: a raw one with the GCS id arms, then falls silent
        gcs = raw_sender(face_port(face), sysid=200)
        try:
            gcs.mav.heartbeat_send(A.MAV_TYPE_GCS, A.MAV_AUTOPILOT_INVALID, 0, 0, A.MAV_STATE_ACTIVE)
            gcs.mav.command_long_send(1, 1, A.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
            wait_for(lambda: sim.armed, what="armed by the GCS")
            wait_for(lambda: face.stats().get("gcs_failsafes", 0) >= 1, 5.0, what="the GCS failsafe")
            wait_for(lambda: not sim.armed and face.servo_pwm == (1500,) * 8, what="disarmed and neutral")
        finally:
            gcs.close()


def test_rc_override_from_another_system_id_is_ignored() -> None:
    with vehicle() as sim, face_and_link(sim, link_kw={"auto_arm": False}) as (face, link):
        first_sample(link)
        assert link.request_arm(True)[0]
        pilot = raw_sender(face_port(face), sysid=255)  # QGroundControl's id, not SYSID_MYGCS
        try:
            for _ in range(20):
                pilot.mav.rc_channels_override_send(1, 1, 1900, 1900, 1900, 1900, 1900, 1900, 1900, 1900)
                pilot.mav.manual_control_send(1, 1000, 0, 1000, 0, 0)
            wait_for(lambda: face.stats().get("ignored_not_gcs", 0) >= 40, what="ignored pilot input")
            assert face.servo_pwm == (1500,) * 8
        finally:
            pilot.close()


# ---- link loss, vehicle restart, malformed input ---------------------------------------------------
def test_link_loss_marks_disconnected_and_the_sample_ages() -> None:
    with vehicle() as sim, face_and_link(sim, link_kw={"heartbeat_timeout_s": 0.5}) as (face, link):
        first_sample(link)
        face.close()
        wait_for(lambda: not link.stats().connected, 5.0, what="disconnected")
        age = link.stats().sample_age_s
        assert age > 0.4
        wait_for(lambda: link.stats().sample_age_s > age + 0.1, what="the sample ageing")


@pytest.mark.parametrize("gap_s", [0.0, 3.0])
def test_a_restarted_vehicle_is_asked_again_and_telemetry_recovers(gap_s: float) -> None:
    port = free_port(socket.SOCK_DGRAM)
    with vehicle() as sim, face_and_link(sim, port=port, link_kw={"heartbeat_timeout_s": 2.5}) as (face, link):
        before = first_sample(link)
        face.close()
        if gap_s:
            wait_for(lambda: not link.stats().connected, 5.0, what="disconnected")
        requests = link.stats().detail["telemetry_requests"]
        with MavlinkFace(sim, f"udpout:127.0.0.1:{port}"):  # a new boot: fresh socket, clock and streams
            after = link.wait_newer(link.latest().seq, 10.0)
            assert after is not None and after.depth_stamp_s > before.depth_stamp_s
            wait_for(lambda: link.stats().detail["telemetry_requests"] > requests, what="telemetry asked again")
            wait_for(lambda: link.stats().detail["rate_hz:SCALED_PRESSURE2"] > 20, what="the asked-for rate back")
            assert link.stats().connected


def test_malformed_bytes_are_counted_and_do_not_stop_either_side() -> None:
    with vehicle() as sim, face_and_link(sim) as (face, link):
        first = first_sample(link)
        link_port = link._conn.local_port
        frame = bytearray(raw_frame())
        frame[-1] ^= 0xFF  # bad CRC
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as junk:
            for payload in (b"\x00garbage\xff" * 5, bytes(frame), b"\xfd\x09", os.urandom(300)):
                junk.sendto(payload, ("127.0.0.1", link_port))
                junk.sendto(payload, ("127.0.0.1", face_port(face)))
        wait_for(lambda: link.stats().detail.get("reject:malformed", 0) >= 2, what="link counting junk")
        wait_for(lambda: face.stats().get("malformed", 0) >= 2, what="face counting junk")
        assert link.stats().rejected >= 2
        assert link.wait_newer(link.latest().seq, 5.0) is not None and link.latest().seq > first.seq
        assert link.request_arm(True) == (True, "accepted")


def raw_frame() -> bytes:
    """One valid MAVLink 2 HEARTBEAT frame from system 1."""
    mav = A.MAVLink(None, srcSystem=1, srcComponent=1)
    return bytes(mav.heartbeat_encode(A.MAV_TYPE_SUBMARINE, A.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 19, 3).pack(mav))


# ---- tlog ---------------------------------------------------------------------------------------
def test_tlog_holds_both_directions_and_opens_with_pymavlink(tmp_path: Any) -> None:
    path = tmp_path / "run.tlog"
    with vehicle() as sim, face_and_link(sim, link_kw={"tlog_path": path}) as (face, link):
        first_sample(link)
        start = true_depth_m(sim)
        drive(link, DOWN, lambda: true_depth_m(sim) > start + 0.02)
    log = mavlink_connection(str(path))
    seen: dict[tuple[str, int], int] = {}
    stamps = []
    while (m := log.recv_match()) is not None:
        key = (m.get_type(), m.get_srcSystem())
        seen[key] = seen.get(key, 0) + 1
        stamps.append(m._timestamp)
    assert seen.get(("HEARTBEAT", 1), 0) >= 1 and seen.get(("SCALED_PRESSURE2", 1), 0) >= 2  # received
    assert seen.get(("HEARTBEAT", 200), 0) >= 1 and seen.get(("MANUAL_CONTROL", 200), 0) >= 2  # sent
    assert seen.get(("COMMAND_LONG", 200), 0) >= 5 and seen.get(("COMMAND_ACK", 1), 0) >= 5
    assert stamps == sorted(stamps) and abs(stamps[-1] - time.time()) < 60


def test_a_truncated_frame_at_a_datagrams_end_never_swallows_the_next_datagram() -> None:
    """Over UDP a frame never spans datagrams. A datagram that ends in a truncated frame (even one
    followed by bytes that look like a short frame's header) must not eat the next datagram's message."""
    from drivers.mavlink.connection import MavConnection

    port = free_port(socket.SOCK_DGRAM)
    rx = MavConnection(f"udpin:127.0.0.1:{port}", 255, 190)
    try:
        frame = raw_frame()
        truncated = (
            b"\xfd\x09",  # a header and nothing more
            bytes([0xFD, 200, 0, 0xFD, 1, 0]) + bytes(20),  # 200 bytes declared, a 13-byte "frame" behind it
            frame[:-1],  # a real frame short of its last byte
            b"\x00junk" + frame + bytes([0xFE, 40, 1]),  # junk, a whole frame, then a v1 header cut short
        )
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            for junk in truncated:
                tx.sendto(junk, ("127.0.0.1", port))
                tx.sendto(frame, ("127.0.0.1", port))
            got: list[str] = []
            deadline = time.monotonic() + 10.0
            while got.count("HEARTBEAT") < 5 and time.monotonic() < deadline:
                msg = rx.recv()
                if msg is None:
                    time.sleep(0.01)
                else:
                    got.append(msg.get_type())
        assert got.count("HEARTBEAT") == 5, got  # the four after each junk datagram and the one inside the last
        assert rx.partial_frames_dropped == 4
    finally:
        rx.close()
