"""Through a router: simulator and client each connect only to a Python zenoh router session.

Measured with zenoh 1.10.2: a router does not forward between two *peers*
that have gossip scouting off (its failover brokering needs gossip), so a
session that only connects to a router must be a zenoh *client*. The
``sim-vehicle`` CLI picks that itself (``--mode auto``: client when it has no
``--listen`` endpoint); the ground-station side here passes a client session
to ``ZenohLink``.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from collections.abc import Callable
from typing import Any

from drivers.host.ports import free_endpoint
from drivers.zenoh import wire
from drivers.zenoh.link import ZenohLink
from groundstation.config.load import load_vehicle
from groundstation.core.types import ThrusterCommand
from sim_vehicle.scenario import load_scenario
from sim_vehicle.server import SimVehicle
from tests.helpers import wait_for

DOWN = (0.0, 0.0, 0.0, 0.6, 0.6, 0.6)


def drive_down(link: ZenohLink, depth_m: float = 0.08) -> float:
    """Send heave-down commands paced by telemetry until the measured depth passes ``depth_m``."""
    last = wait_for(link.latest, 20.0, what="telemetry through the router")
    for k in range(500):
        link.send(ThrusterCommand(k, DOWN, last.seq, True))
        newer = link.wait_newer(last.seq, 10.0)
        assert newer is not None, "telemetry stopped"
        last = newer
        if last.depth_m > depth_m:
            break
    assert not last.thrust_timeout
    return last.depth_m


def admin_status(session: Any, vehicle_id: str) -> dict[str, Any]:
    replies = list(
        session.get(wire.key(vehicle_id, wire.SIM_ADMIN), payload=wire.encode_request("status"), timeout=5.0)
    )
    assert replies and replies[0].ok is not None
    return json.loads(replies[0].ok.payload.to_bytes())["status"]


def test_in_process_simulator_and_client_through_a_router(zenoh_peer: Callable[..., Any]) -> None:
    router_ep = free_endpoint()
    zenoh_peer(mode="router", listen=[router_ep])
    vehicle_session = zenoh_peer(connect=[router_ep], mode="client", lease_ms=1000)  # no listen endpoint
    sim = SimVehicle(load_vehicle("leonard"), load_scenario("nominal"), vehicle_id="via", session=vehicle_session)
    sim.start()
    client_session = zenoh_peer(connect=[router_ep], mode="client")
    link = ZenohLink("via", session=client_session)
    truth: list[wire.GroundTruth] = []
    lock = threading.Lock()

    def on_truth(sample: Any) -> None:
        with lock:
            truth.append(wire.decode_truth(sample.payload.to_bytes()))

    sub = client_session.declare_subscriber(wire.key("via", wire.TRUTH), on_truth)
    try:
        wait_for(lambda: link.stats().connected, 15.0, what="liveliness through the router")
        assert drive_down(link) > 0.08
        with lock:
            assert max(g.eta[2] for g in truth) > 0.05
        status = admin_status(client_session, "via")
        assert status["commands_received"] >= 1 and status["rejected"] == 0
    finally:
        sub.undeclare()
        link.close()
        sim.close()


def test_cli_simulator_connecting_only_to_a_router(zenoh_peer: Callable[..., Any]) -> None:
    router_ep = free_endpoint()
    zenoh_peer(mode="router", listen=[router_ep])
    proc = subprocess.Popen(
        [sys.executable, "-m", "sim_vehicle.cli", "--connect", router_ep, "--id", "viacli"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    link = ZenohLink("viacli", session=zenoh_peer(connect=[router_ep], mode="client"))
    try:
        wait_for(lambda: link.stats().connected, 30.0, what="CLI vehicle alive through the router")
        assert drive_down(link) > 0.08
        proc.terminate()
        assert proc.wait(timeout=15) == 0
        wait_for(lambda: not link.stats().connected, 5.0, what="vehicle gone")
        assert "mode=client" in proc.stdout.read()  # type: ignore[union-attr]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        link.close()
