"""ArduSub's own failsafes, a firmware restart and MAVLink 2 signing, on the real firmware (SITL).

The firmware sends to a ``UdpRelay`` (real UDP) in front of the link, so a
test can silence what the ground station sends while still hearing the
vehicle: the pilot-input failsafe (MANUAL_CONTROL dropped) and the GCS
failsafe (everything dropped) must show up as the loop's FAILSAFE, and the
operator's re-arm must recover. Then the firmware is restarted mid-run
(telemetry is asked for again and recovers), and signing is set up with
SETUP_SIGNING and enforced. Tests run in file order on one firmware.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator

import pytest

from drivers.ardusub.sitl import SitlAdmin
from drivers.host.ports import free_port
from drivers.mavlink.connection import A
from drivers.mavlink.link import MavlinkLink
from groundstation.firmware.rig import SitlRig
from groundstation.runtime.loop import ControlLoop
from tests.firmware.conftest import PARAMS, UdpRelay, make_loop, require_sitl, run_on
from tests.helpers import wait_for

pytestmark = [require_sitl, pytest.mark.slow]
KEY = bytes(range(7, 39))
MANUAL_CONTROL = A.MAVLINK_MSG_ID_MANUAL_CONTROL


@pytest.fixture(scope="module")
def relayed(make_rig) -> Iterator[tuple[SitlRig, UdpRelay]]:  # type: ignore[no-untyped-def]
    link_port = free_port(socket.SOCK_DGRAM)
    relay = UdpRelay(link_port)
    try:
        yield make_rig(port=link_port, sitl_port=relay.port), relay
    finally:
        relay.close()


@pytest.fixture(scope="module")
def loop(relayed: tuple[SitlRig, UdpRelay]) -> ControlLoop:
    rig, _ = relayed
    lp = make_loop(rig, "pd", depth_m=0.6)
    ok, reason = lp.arm_when_ready(30.0)
    assert ok, reason
    wait_for(
        lambda: rig.link is not None and rig.link.stats().detail["vehicle_armed"] == 1.0,
        30.0,
        what="the vehicle armed by the link",
        between=run_on(lp),
    )
    return lp


def _fail_then_recover(rig: SitlRig, relay: UdpRelay, loop: ControlLoop, drop: set[int] | str, counter: str) -> None:
    assert rig.link is not None
    loop.run(loop.t_s + 2.0)
    assert loop.safety.state.value == "ARMED", loop.safety.reason
    relay.drop = drop
    try:
        wait_for(
            lambda: loop.safety.state.value == "FAILSAFE",
            30.0,
            what="the loop's FAILSAFE",
            between=run_on(loop),
        )
    finally:
        relay.drop = set()
    detail = rig.link.stats().detail
    print(loop.safety.reason, {k: v for k, v in detail.items() if "failsafe" in k})
    assert "disarmed itself" in loop.safety.reason and detail["vehicle_armed"] == 0.0
    assert detail.get(counter, 0) >= 1
    loop.run(loop.t_s + 1.0)
    assert loop.safety.state.value == "FAILSAFE"  # left only by the operator's re-arm
    ok, reason = loop.handle("arm", {}, loop.clock())
    assert ok, reason
    wait_for(
        lambda: rig.link is not None and rig.link.stats().detail["vehicle_armed"] == 1.0,
        30.0,
        what="the vehicle armed again",
        between=run_on(loop),
    )
    loop.run(loop.t_s + 1.0)
    assert loop.safety.state.value == "ARMED", loop.safety.reason


def test_pilot_input_failsafe_is_the_loops_failsafe(relayed: tuple[SitlRig, UdpRelay], loop: ControlLoop) -> None:
    rig, relay = relayed
    _fail_then_recover(rig, relay, loop, {MANUAL_CONTROL}, "pilot_failsafe")  # "Lost manual control", 3 s


def test_gcs_failsafe_is_the_loops_failsafe(relayed: tuple[SitlRig, UdpRelay], loop: ControlLoop) -> None:
    rig, relay = relayed
    assert rig.admin is not None
    rig.admin.set_param("FS_PILOT_TIMEOUT", 20.0)  # so that the GCS failsafe (5 s) comes first
    try:
        _fail_then_recover(rig, relay, loop, "all", "vehicle_failsafes")
    finally:
        rig.admin.set_param("FS_PILOT_TIMEOUT", 3.0)


def test_a_restarted_firmware_is_asked_again_and_recovered(
    relayed: tuple[SitlRig, UdpRelay], loop: ControlLoop
) -> None:
    rig, _ = relayed
    link = rig.link
    assert link is not None and rig.admin is not None
    before = link.stats().detail
    rig.admin.close()
    rig.admin = None
    rig.sitl.restart()  # a new boot: parameters reloaded, streams and clock reset
    wait_for(
        lambda: loop.safety.state.value == "FAILSAFE",
        30.0,
        what="FAILSAFE while the vehicle is gone",
        between=run_on(loop),
    )
    rig.admin = SitlAdmin(rig.sitl.instance)
    wait_for(
        lambda: link.stats().detail["telemetry_requests"] > before["telemetry_requests"],
        60.0,
        what="telemetry asked for again",
        between=run_on(loop),
    )
    wait_for(
        lambda: link.stats().detail.get("rate_hz:SCALED_PRESSURE2", 0) > 25,
        60.0,
        what="the asked-for depth rate back",
        between=run_on(loop),
    )
    after = link.stats().detail
    # How the link noticed the new boot: a heartbeat gap, the clock going back, sequence numbers from 0,
    # or (a restart quicker than the heartbeat timeout, seen on a loaded machine) depth that stopped coming.
    signs = ("contacts", "reboots", "seq_resets", "stall_requests")
    assert sum(after.get(k, 0) for k in signs) > sum(before.get(k, 0) for k in signs), after
    ok, reason = False, ""
    deadline = time.monotonic() + 60.0
    while not ok and time.monotonic() < deadline:  # pre-arm checks pass about a second after boot
        ok, reason = loop.handle("arm", {}, loop.clock())
        loop.run(loop.t_s + 0.5)
    assert ok, reason
    # granted once the restarted vehicle is ready (its EKF, its speed against the depth sensor)
    wait_for(
        lambda: loop.safety.state.value == "ARMED",
        60.0,
        what="the deferred arm granted",
        between=run_on(loop),
    )
    wait_for(
        lambda: link.stats().detail["vehicle_armed"] == 1.0,
        30.0,
        what="the restarted vehicle armed",
        between=run_on(loop),
    )
    loop.run(loop.t_s + 2.0)
    assert loop.safety.state.value == "ARMED", loop.safety.reason
    loop.handle("disarm", {}, loop.clock())
    loop.run(loop.t_s + 0.5)


def test_setup_signing_is_then_enforced(relayed: tuple[SitlRig, UdpRelay]) -> None:
    rig, _ = relayed
    link = rig.link
    assert link is not None and rig.admin is not None
    if link.stats().detail["vehicle_armed"]:
        assert link.request_arm(False, 5.0)[0]
        wait_for(lambda: link.stats().detail["vehicle_armed"] == 0.0, 10.0, what="disarmed")
    link.setup_vehicle_signing(KEY)
    rig.admin.close()  # frees the firmware's second port (TCP, SERIAL1), where signing is enforced
    rig.admin = None
    url = f"tcp:127.0.0.1:{rig.sitl.admin_port}"
    with MavlinkLink(url, params=PARAMS, auto_arm=False) as unsigned:
        assert unsigned.wait_connected(30.0)  # it still hears the (now signed) vehicle
        assert unsigned.request_arm(True, 3.0)[0] is False  # but the vehicle ignores it
    with MavlinkLink(url, params=PARAMS, auto_arm=False, signing_key=KEY) as signed:
        assert signed.wait_connected(30.0)
        # The firmware's SERIAL1 buffer may still hold the tail of a frame queued for the previous
        # client: the new connection's first bytes can be that partial frame, which fails its check.
        # One such frame at the start is the TCP port's history, not the signing; none may follow.
        at_start = signed.stats().detail.get("reject:bad_signature", 0)
        assert at_start <= 1
        wait_for(lambda: signed.request_arm(True, 3.0) == (True, "accepted"), 30.0, what="a signed arm accepted")
        d = signed.stats().detail
        assert d["signing_good"] > 5 and d.get("reject:bad_signature", 0) == at_start
        assert signed.request_arm(False, 3.0) == (True, "accepted")
