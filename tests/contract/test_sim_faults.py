"""Faults: malformed commands, commands that stop, a killed, frozen or terminated simulator.

The in-process cases use the real SimVehicle on real zenoh peers; the process
cases run the real ``sim-vehicle`` CLI (``python -m sim_vehicle.cli``) and watch
it with the ground station's ``ZenohLink``.
"""

from __future__ import annotations

import json
import math
import os
import signal
import struct
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest

from drivers.host.ports import free_endpoint
from drivers.zenoh import wire
from drivers.zenoh.link import ZenohLink
from groundstation.config.load import load_vehicle
from groundstation.core.types import Telemetry, ThrusterCommand
from groundstation.launch.sim_process import SimProcess
from sim_vehicle.scenario import load_scenario
from sim_vehicle.server import SimVehicle
from tests.helpers import wait_for

VERTICALS_DOWN = (0.0, 0.0, 0.0, 0.6, 0.6, 0.6)


class Peer:
    """Client side: command publisher, telemetry/truth collectors, admin."""

    def __init__(self, session: Any, vehicle_id: str = "rov1") -> None:
        self.session, self.vehicle_id = session, vehicle_id
        self.lock = threading.Lock()
        self.telemetry: list[Telemetry] = []
        self.truth: dict[int, wire.GroundTruth] = {}
        k = lambda leaf: wire.key(vehicle_id, leaf)  # noqa: E731
        self._subs = [
            session.declare_subscriber(k(wire.TELEMETRY), self._on_telemetry),
            session.declare_subscriber(k(wire.TRUTH), self._on_truth),
        ]
        self.pub = session.declare_publisher(k(wire.COMMAND))

    def _on_telemetry(self, sample: Any) -> None:
        t = wire.decode_telemetry(sample.payload.to_bytes())
        with self.lock:
            self.telemetry.append(t)

    def _on_truth(self, sample: Any) -> None:
        g = wire.decode_truth(sample.payload.to_bytes())
        with self.lock:
            self.truth[g.seq] = g

    def latest(self) -> Telemetry | None:
        with self.lock:
            return self.telemetry[-1] if self.telemetry else None

    def status(self) -> dict[str, Any] | None:
        replies = list(
            self.session.get(
                wire.key(self.vehicle_id, wire.SIM_ADMIN), payload=wire.encode_request("status"), timeout=5.0
            )
        )
        if not replies or replies[0].ok is None:
            return None
        return json.loads(replies[0].ok.payload.to_bytes())["status"]

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
        self.pub.undeclare()


@pytest.fixture
def served(zenoh_peer: Callable[..., Any]) -> Iterator[tuple[SimVehicle, Peer]]:
    ep = free_endpoint()
    vehicle_session = zenoh_peer(listen=[ep], lease_ms=1000)
    peer = Peer(zenoh_peer(connect=[ep]))
    sim = SimVehicle(
        load_vehicle("leonard"), load_scenario("nominal"), session=vehicle_session, seed=2, esc_timeout_s=0.25
    )
    sim.start()
    try:
        wait_for(peer.status, 10.0, what="admin reply (link up)")
        wait_for(peer.latest, 10.0, what="first telemetry")
        yield sim, peer
    finally:
        peer.close()
        sim.close()


def command(values: tuple[float, ...] = VERTICALS_DOWN, seq: int = 1, armed: bool = True) -> bytes:
    return wire.encode_command(ThrusterCommand(seq, values, -1, armed))


def with_value(value: float) -> bytes:
    """A well-formed header and length around a value that encode_command itself would carry."""
    good = bytearray(command()[: -wire.CRC_SIZE])
    struct.pack_into("<d", good, len(good) - 8, value)
    return wire.with_crc(good)


def malformed_payloads() -> list[bytes]:
    rng = np.random.default_rng(3)
    good = command()
    wrong_version = bytearray(good)
    wrong_version[1] = wire.RECORD_VERSION + 1
    wrong_magic = bytearray(good)
    wrong_magic[0] = 0x00
    telemetry = wire.encode_telemetry(Telemetry(seq=1, depth_m=0.1, depth_stamp_s=0.0), 0.0)
    payloads = [rng.bytes(int(n)) for n in rng.integers(1, 200, 20)]
    payloads += [good[:n] for n in range(1, len(good))]  # every truncation
    payloads += [bytes(wrong_version), bytes(wrong_magic), telemetry, good + b"\x00", b""]
    payloads += [with_value(v) for v in (math.nan, math.inf, -math.inf, 1e300, -1e300, 1.5)]
    payloads += [command((0.1,) * 5), command((0.1,) * 7)]
    flipped = bytearray(good)
    flipped[len(good) // 2] ^= 0x10  # one bit changed on the way: the CRC-32 trailer no longer matches
    payloads.append(bytes(flipped))
    return payloads


def test_malformed_commands_are_counted_and_never_reach_the_plant(served: tuple[SimVehicle, Peer]) -> None:
    sim, peer = served
    payloads = malformed_payloads()
    for p in payloads:
        peer.pub.put(p)
    status = wait_for(
        lambda: (s := peer.status()) and s["rejected"] == len(payloads) and s, 15.0, what=f"{len(payloads)} rejects"
    )
    rejects = status["rejects"]
    for category in (
        "truncated",
        "wrong_version",
        "bad_magic",
        "wrong_kind",
        "non_finite",
        "out_of_range",
        "thruster_count",
        "wrong_length",
        "checksum",
    ):
        assert rejects.get(f"zenoh:{category}", 0) >= 1, (category, rejects)
    assert status["commands_received"] == 0 and status["fault"] == ""
    seq_before = peer.latest().seq
    wait_for(lambda: peer.latest().seq > seq_before + 5, 10.0, what="telemetry still flowing")
    with peer.lock:
        assert all(max(map(abs, g.thrust_n)) == 0.0 for g in peer.truth.values())
    # and a good command still works afterwards
    peer.pub.put(command())
    wait_for(
        lambda: (g := peer.truth.get(peer.latest().seq)) and g.thrust_n[3] > 1.0,
        10.0,
        what="thrust from a valid command",
    )


def test_in_process_commands_are_validated_too(served: tuple[SimVehicle, Peer]) -> None:
    sim, _ = served
    sim.apply_command(ThrusterCommand(1, (0.1,) * 5), "mavlink")
    sim.apply_command(ThrusterCommand(2, (math.nan,) * 6), "mavlink")
    sim.apply_command(ThrusterCommand(3, (2.0,) * 6), "mavlink")
    rejects = sim.stats()["rejects"]
    assert rejects == {"mavlink:thruster_count": 1, "mavlink:non_finite": 1, "mavlink:out_of_range": 1}


def test_thrust_goes_to_zero_when_commands_stop(served: tuple[SimVehicle, Peer]) -> None:
    sim, peer = served
    last = peer.latest()
    sent_for = []
    for k in range(40):  # commands paced by the telemetry, like a control loop
        peer.pub.put(wire.encode_command(ThrusterCommand(k, VERTICALS_DOWN, last.seq, True)))
        sent_for.append(last.seq)
        last = wait_for(lambda s=last.seq: (t := peer.latest()) and t.seq > s and t, 10.0, what="telemetry")
    assert not last.thrust_timeout
    timed_out = wait_for(lambda: (t := peer.latest()) and t.thrust_timeout and t, 10.0, what="thrust_timeout")
    with peer.lock:
        first_out = min(t.seq for t in peer.telemetry if t.thrust_timeout and t.seq > sent_for[-1])
    # simulated time from the sample the last command answered to the first sample reporting the cut
    last_command_s = wait_for(lambda: peer.truth.get(sent_for[-1]), 5.0, what="truth").time_s
    cut_s = wait_for(lambda: peer.truth.get(first_out), 5.0, what="truth").time_s
    assert 0.25 - 0.02 <= cut_s - last_command_s <= 0.25 + 0.2  # the 250 ms ESC timeout
    # the thrust then decays with the thruster lag (70 ms) to zero
    wait_for(
        lambda: (g := peer.truth.get(peer.latest().seq)) and max(map(abs, g.thrust_n)) < 1e-3, 10.0, what="zero thrust"
    )
    assert sim.stats()["thrust_timeout"] and timed_out.vehicle_armed


def test_disarmed_commands_give_zero_thrust(served: tuple[SimVehicle, Peer]) -> None:
    sim, peer = served
    for k in range(30):
        peer.pub.put(command(seq=k, armed=False))
        seq = peer.latest().seq
        wait_for(lambda s=seq: peer.latest().seq > s, 10.0, what="telemetry")
    assert sim.stats()["commands_received"] == 30
    with peer.lock:
        assert all(max(map(abs, g.thrust_n)) == 0.0 for g in peer.truth.values())
    assert not peer.latest().thrust_timeout


# ---------------------------------------------------------------- the real process


@pytest.fixture
def process_and_link() -> Iterator[tuple[SimProcess, ZenohLink]]:
    sim = SimProcess(vehicle_id="proc1").start()
    link = None
    try:
        assert "id=proc1" in sim.ready_line
        link = ZenohLink("proc1", connect=[sim.endpoint])
        wait_for(lambda: link.stats().connected and link.latest() is not None, 15.0, what="link up")
        yield sim, link
    finally:
        sim.stop()
        if link is not None:
            link.close()


def wait_until_lost(link: ZenohLink, timeout_s: float) -> None:
    """The link reports the vehicle lost (its liveliness token gone) within a generous timeout.

    How fast is zenoh's 1 s lease plus the machine's load: a benchmark figure, not asserted here.
    """
    wait_for(lambda: not link.stats().connected, timeout_s, interval_s=0.002, what="vehicle seen as lost")


def test_sigkilled_simulator_is_seen_lost(process_and_link: tuple[SimProcess, ZenohLink]) -> None:
    sim, link = process_and_link
    os.kill(sim.proc.pid, signal.SIGKILL)
    wait_until_lost(link, 15.0)


def test_frozen_simulator_is_seen_lost_after_its_lease(process_and_link: tuple[SimProcess, ZenohLink]) -> None:
    sim, link = process_and_link
    os.kill(sim.proc.pid, signal.SIGSTOP)
    try:
        wait_until_lost(link, 15.0)
    finally:
        os.kill(sim.proc.pid, signal.SIGCONT)


def test_sigterm_exits_cleanly(process_and_link: tuple[SimProcess, ZenohLink]) -> None:
    sim, link = process_and_link
    assert sim.stop(grace_s=15.0) == 0  # SIGTERM
    wait_for(lambda: not link.stats().connected, 5.0, what="liveliness token withdrawn")
    assert "Traceback" not in "\n".join(sim.output)


def test_cli_reports_a_bad_scenario_file_and_exits_2(tmp_path: Any) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[mismatch]\nmass_scale = 'heavy'\n")
    out = subprocess.run(
        [sys.executable, "-m", "sim_vehicle.cli", "--scenario", str(bad), "--listen", free_endpoint()],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2
    assert str(bad) in out.stderr and "mismatch.mass_scale" in out.stderr
