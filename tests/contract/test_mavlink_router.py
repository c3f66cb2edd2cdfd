"""MavlinkLink <-> MAVProxy (headless router) <-> the simulator's MavlinkFace, over real loopback UDP.

Skipped with the reason when MAVProxy is not installed; CI installs it without
its GUI dependencies (``pip install pyserial defusedxml pynmeagps && pip install
--no-deps mavproxy``).
"""

from __future__ import annotations

import socket

import pytest

from drivers.host.ports import free_port
from drivers.mavlink.link import MavlinkLink
from groundstation.bench.mavlink_latency import MavproxyRouter, mavproxy_available
from sim_vehicle.mavlink_face import MavlinkFace
from tests.contract.test_mavlink_link import DOWN, KEY, drive, first_sample, true_depth_m, vehicle
from tests.helpers import wait_for

pytestmark = pytest.mark.mavproxy
AVAILABLE, WHY = mavproxy_available()


@pytest.fixture
def router_ports() -> tuple[int, int]:
    if not AVAILABLE:
        pytest.skip(WHY)
    return free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_DGRAM)


@pytest.mark.parametrize("key", [None, KEY], ids=["unsigned", "signed"])
def test_control_through_a_mavproxy_router(router_ports: tuple[int, int], key: bytes | None) -> None:
    master, out = router_ports
    with (
        vehicle() as sim,
        MavproxyRouter(master, out) as router,
        MavlinkLink(f"udpin:127.0.0.1:{out}", params=sim.preset, rate_hz=50.0, signing_key=key, auto_arm=False) as link,
        MavlinkFace(sim, f"udpout:127.0.0.1:{master}", signing_key=key) as face,
    ):
        assert link.wait_connected(20.0), f"nothing through MAVProxy:\n{router.output()}"
        first_sample(link)
        assert link.request_arm(True, 5.0) == (True, "accepted"), router.output()
        start = true_depth_m(sim)
        drive(link, DOWN, lambda: true_depth_m(sim) > start + 0.1, what="a dive through MAVProxy")
        assert link._target is not None and link._target[0] == 1
        if key is not None:
            # MAVProxy's own unsigned traffic (its 1 Hz heartbeat), refused: it may come after the dive
            wait_for(
                lambda: face.stats().get("bad_signature", 0) >= 1,
                15.0,
                what="MAVProxy's unsigned traffic refused by the signing vehicle",
            )
            assert face.stats()["signing_good"] > 10
        assert link.request_arm(False, 5.0) == (True, "accepted") and not sim.armed
