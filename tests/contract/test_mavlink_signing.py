"""MAVLink 2 signing between MavlinkLink and the simulator's MavlinkFace, over real loopback UDP."""

from __future__ import annotations

import socket

from drivers.host.ports import free_port
from drivers.mavlink.link import MavlinkLink
from tests.contract.test_mavlink_link import (
    DOWN,
    HEAVY,
    KEY,
    WRONG_KEY,
    A,
    drive,
    face_and_link,
    face_port,
    first_sample,
    raw_sender,
    true_depth_m,
    vehicle,
)
from tests.helpers import wait_for


def test_both_sides_keyed_control_works_and_every_packet_is_signed() -> None:
    with vehicle() as sim, face_and_link(sim, {"signing_key": KEY}, {"signing_key": KEY}) as (face, link):
        first_sample(link)
        assert link.request_arm(True) == (True, "accepted")
        start = true_depth_m(sim)
        drive(link, DOWN, lambda: true_depth_m(sim) > start + 0.05)
        link_stats, face_stats = link.stats().detail, face.stats()
        assert link_stats["signing_good"] > 10 and link_stats["signing_bad"] == 0
        assert face_stats["signing_good"] > 10 and face_stats.get("bad_signature", 0) == 0


def test_rogue_unsigned_and_wrong_key_senders_cannot_arm_or_steer_and_are_counted() -> None:
    with (
        vehicle() as sim,
        face_and_link(sim, {"signing_key": KEY}, {"signing_key": KEY, "auto_arm": False}) as (face, link),
    ):
        first_sample(link)
        for key in (None, WRONG_KEY):
            rogue = raw_sender(face_port(face), sysid=200, key=key)  # even with our GCS system id
            try:
                for _ in range(10):
                    rogue.mav.command_long_send(1, 1, A.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
                    rogue.mav.rc_channels_override_send(1, 1, *([1900] * 8))
                    rogue.mav.manual_control_send(1, 1000, 0, 1000, 0, 0)
            finally:
                rogue.close()
        wait_for(lambda: face.stats().get("bad_signature", 0) >= 60, what="60 rejected packets")
        assert not sim.armed and face.servo_pwm == (1500,) * 8
        assert face.stats().get("arm", 0) == 0 and face.stats().get("pilot_inputs", 0) == 0
        # the real ground station is not locked out by the forgeries (stream timestamps kept)
        assert link.request_arm(True) == (True, "accepted") and sim.armed


def test_a_ground_station_with_the_wrong_key_cannot_arm() -> None:
    with vehicle() as sim, face_and_link(sim, {"signing_key": KEY}, {"signing_key": WRONG_KEY}) as (face, link):
        wait_for(lambda: link.stats().detail.get("reject:bad_signature", 0) >= 2, what="link rejecting the vehicle")
        assert not link.stats().connected and link.latest() is None
        assert link.request_arm(True, 0.5) == (False, "no vehicle heartbeat")
        wait_for(lambda: face.stats().get("bad_signature", 0) >= 1, what="vehicle rejecting the ground station")
        assert not sim.armed


def test_a_keyed_link_rejects_an_unsigned_vehicle() -> None:
    with vehicle() as sim, face_and_link(sim, {}, {"signing_key": KEY}) as (face, link):
        wait_for(lambda: link.stats().detail.get("reject:bad_signature", 0) >= 2, what="unsigned rejected")
        assert link.latest() is None and not link.stats().connected


def test_allowed_unsigned_ids_never_admit_a_bad_signature() -> None:
    port = free_port(socket.SOCK_DGRAM)
    with MavlinkLink(
        f"udpin:127.0.0.1:{port}", params=HEAVY, signing_key=KEY, allow_unsigned_ids=(A.MAVLINK_MSG_ID_HEARTBEAT,)
    ) as link:
        unsigned = raw_sender(port, sysid=1)
        forged = raw_sender(port, sysid=2, key=WRONG_KEY)
        try:

            def beat() -> bool:
                unsigned.mav.heartbeat_send(A.MAV_TYPE_SUBMARINE, A.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 19, 3)
                forged.mav.heartbeat_send(A.MAV_TYPE_SUBMARINE, A.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 19, 3)
                return link.stats().connected and link.stats().detail.get("reject:bad_signature", 0) >= 3

            wait_for(beat, what="unsigned heartbeat accepted, forged one rejected")
            assert link._target is not None and link._target[0] == 1  # the forged system 2 never became the vehicle
        finally:
            unsigned.close()
            forged.close()


def test_a_forged_future_timestamp_on_our_stream_does_not_lock_the_ground_station_out() -> None:
    with (
        vehicle() as sim,
        face_and_link(sim, {"signing_key": KEY}, {"signing_key": KEY, "auto_arm": False}) as (face, link),
    ):
        first_sample(link)
        ours = link._conn.mav.signing
        forger = raw_sender(face_port(face), sysid=200)  # our system, component and link id ...
        forger.setup_signing(
            WRONG_KEY, sign_outgoing=True, link_id=ours.link_id, initial_timestamp=ours.timestamp + 10**9
        )  # ... and a timestamp far ahead
        try:
            for _ in range(5):
                forger.mav.command_long_send(1, 1, A.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
            wait_for(lambda: face.stats().get("bad_signature", 0) >= 5, what="forgeries rejected")
        finally:
            forger.close()
        assert not sim.armed
        assert link.request_arm(True) == (True, "accepted") and sim.armed
