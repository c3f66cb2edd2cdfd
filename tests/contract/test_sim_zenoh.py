"""The simulated vehicle over a real zenoh session on loopback: rates, commands, admin, lockstep.

Vehicle and client are two peer sessions in this process (scouting off, an
OS-assigned port); the simulator is the real ``SimVehicle`` on its own thread.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from drivers.host.ports import free_endpoint
from drivers.zenoh import wire
from groundstation.config.load import load_vehicle
from groundstation.core.types import Telemetry, ThrusterCommand
from sim_vehicle.scenario import load_scenario
from sim_vehicle.server import SimVehicle
from tests.helpers import wait_for

VERTICALS_DOWN = (0.0, 0.0, 0.0, 0.6, 0.6, 0.6)  # leonard: T4-T6 push down on a positive command


class Client:
    """A bare zenoh client of the simulator: telemetry, truth, commands and admin."""

    def __init__(self, session: Any, vehicle_id: str = "rov1") -> None:
        self.session, self.vehicle_id = session, vehicle_id
        self.cond = threading.Condition()
        self.raw: list[bytes] = []
        self.telemetry: list[Telemetry] = []
        self.truth: dict[int, wire.GroundTruth] = {}
        self.wall: list[float] = []
        k = lambda leaf: wire.key(vehicle_id, leaf)  # noqa: E731
        self._subs = [
            session.declare_subscriber(k(wire.TELEMETRY), self._on_telemetry),
            session.declare_subscriber(k(wire.TRUTH), self._on_truth),
        ]
        self._pub = session.declare_publisher(k(wire.COMMAND))
        self._seq = 0

    def _on_telemetry(self, sample: Any) -> None:
        data = sample.payload.to_bytes()
        with self.cond:
            self.raw.append(data)
            self.telemetry.append(wire.decode_telemetry(data, time.monotonic()))
            self.wall.append(time.monotonic())
            self.cond.notify_all()

    def _on_truth(self, sample: Any) -> None:
        t = wire.decode_truth(sample.payload.to_bytes())
        with self.cond:
            self.truth[t.seq] = t

    def try_admin(self, cmd: str, **args: Any) -> dict[str, Any] | None:
        """The reply to an admin request, or None if no simulator answered (link not up yet)."""
        replies = list(
            self.session.get(
                wire.key(self.vehicle_id, wire.SIM_ADMIN), payload=wire.encode_request(cmd, **args), timeout=5.0
            )
        )
        if not replies or replies[0].ok is None:
            return None
        return json.loads(replies[0].ok.payload.to_bytes())

    def admin(self, cmd: str, **args: Any) -> dict[str, Any]:
        reply = self.try_admin(cmd, **args)
        assert reply is not None, f"no reply to {cmd}"
        return reply

    def send(self, commands: tuple[float, ...], telemetry_seq: int = -1, armed: bool = True) -> None:
        self._seq += 1
        self._pub.put(wire.encode_command(ThrusterCommand(self._seq, commands, telemetry_seq, armed)))

    def put_raw(self, payload: bytes) -> None:
        self._pub.put(payload)

    def wait_newer(self, seq: int, timeout_s: float = 10.0) -> Telemetry:
        with self.cond:
            ok = self.cond.wait_for(lambda: self.telemetry and self.telemetry[-1].seq != seq, timeout_s)
            assert ok, f"no telemetry newer than {seq} within {timeout_s} s"
            return self.telemetry[-1]

    def count(self) -> int:
        with self.cond:
            return len(self.telemetry)

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
        self._pub.undeclare()


Rig = tuple[SimVehicle, Client]


@pytest.fixture
def rig_factory(zenoh_peer: Callable[..., Any]) -> Iterator[Callable[..., Rig]]:
    """Build (SimVehicle, Client) pairs on fresh peer sessions; ``start=False`` leaves the sim stopped."""
    made: list[Rig] = []

    def make(vehicle_id: str = "rov1", start: bool = True, **kwargs: Any) -> Rig:
        ep = free_endpoint()
        vehicle_session = zenoh_peer(listen=[ep], lease_ms=1000)
        client = Client(zenoh_peer(connect=[ep]), vehicle_id)
        kwargs.setdefault("seed", 1)
        sim = SimVehicle(
            load_vehicle("leonard"),
            load_scenario(kwargs.pop("scenario", "nominal")),
            vehicle_id=vehicle_id,
            session=vehicle_session,
            **kwargs,
        )
        made.append((sim, client))
        wait_for(lambda: client.try_admin("status"), 10.0, what="admin reply (link up)")
        if start:
            sim.start()
        return sim, client

    yield make
    for sim, client in made:
        client.close()
        sim.close()


def stamp_steps(values: list[float]) -> list[float]:
    distinct = sorted(set(values))
    return [round(b - a, 9) for a, b in zip(distinct, distinct[1:])]


def test_realtime_telemetry_comes_at_the_sensor_rates(rig_factory: Callable[..., Rig]) -> None:
    sim, client = rig_factory()
    t0 = time.monotonic()
    wait_for(lambda: client.count() >= 120, 15.0, what="120 telemetry samples")
    elapsed_wall = time.monotonic() - t0
    with client.cond:
        samples = list(client.telemetry)
    depth_steps = stamp_steps([t.depth_stamp_s for t in samples])
    att_steps = stamp_steps([t.attitude_stamp_s for t in samples])
    # sample spacing in simulated time: depth 50 Hz, attitude 100 Hz; a message dropped under load
    # (the real-time policy) leaves a gap of whole sensor periods, never an off-grid stamp
    assert depth_steps.count(0.02) >= 0.9 * len(depth_steps)
    assert all(s > 0 and abs(s / 0.02 - round(s / 0.02)) < 1e-6 for s in depth_steps), sorted(set(depth_steps))
    assert att_steps.count(0.01) >= 0.9 * len(att_steps)
    # in order and never repeated; in real time the publisher drops rather than queues under
    # congestion (docs/reference/zenoh.md), so on a loaded machine a seq may be missing: that is the design, not a fault
    assert all(b.seq > a.seq for a, b in zip(samples, samples[1:]))
    # real time never runs ahead of the wall clock
    assert samples[-1].attitude_stamp_s <= elapsed_wall + 0.05
    # the simulator counts a sample once it is out: the subscriber may hold it a moment before the count
    wait_for(lambda: sim.stats()["telemetry_published"] >= len(samples), 10.0, what="every sample counted")


def test_truth_pairs_with_telemetry_by_seq(rig_factory: Callable[..., Rig]) -> None:
    _, client = rig_factory()
    wait_for(lambda: len(client.truth) >= 20, 15.0, what="truth samples")
    with client.cond:
        pairs = [(t, client.truth.get(t.seq)) for t in client.telemetry]
    paired = [(t, g) for t, g in pairs if g is not None]
    assert len(paired) >= 10
    for t, g in paired:
        assert g.time_s >= t.depth_stamp_s and g.time_s >= t.attitude_stamp_s
        assert len(g.thrust_n) == 6 and abs(g.eta[2] - t.depth_m) < 0.02


def test_commands_move_the_vehicle_and_latency_is_measured(rig_factory: Callable[..., Rig]) -> None:
    sim, client = rig_factory()
    last = client.wait_newer(-1)
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline:
        client.send(VERTICALS_DOWN, telemetry_seq=last.seq)
        last = client.wait_newer(last.seq)
        if last.depth_m > 0.1:
            break
    assert last.depth_m > 0.1 and not last.thrust_timeout
    truth = wait_for(lambda: client.truth.get(last.seq), 5.0, what="truth of the last sample")
    assert truth.eta[2] > 0.08 and truth.heave_force_n > 10.0
    status = sim.stats()
    assert status["commands_received"] > 10 and status["rejected"] == 0
    assert status["latency_us"]["n"] > 10 and 0.0 < status["latency_us"]["p50"] < 1e6


def test_admin_status_reset_seed_scenario_and_errors(rig_factory: Callable[..., Rig]) -> None:
    sim, client = rig_factory()
    wait_for(lambda: client.admin("status")["status"]["time_s"] > 0.2, 10.0, what="time to advance")
    status = client.admin("status")["status"]
    for key in (
        "id",
        "time_s",
        "lockstep",
        "paused",
        "seed",
        "armed",
        "thrust_timeout",
        "esc_timeout_s",
        "commands_received",
        "rejected",
        "rejects",
        "latency_us",
        "telemetry_published",
        "fault",
    ):
        assert key in status
    assert status["scenario"] == "nominal" and status["vehicle"] == "leonard"

    assert client.admin("seed", seed=42)["ok"]
    reply = client.admin("reset", depth_m=0.5)
    assert reply["ok"] and reply["status"]["seed"] == 42 and reply["status"]["time_s"] < 0.2
    wait_for(
        lambda: any(abs(t.depth_m - 0.5) < 0.01 for t in client.telemetry[-5:]),
        10.0,
        what="telemetry after reset at 0.5 m",
    )

    reply = client.admin("scenario", name="disturbed")
    assert reply["ok"] and reply["status"]["scenario"] == "disturbed"
    bad = client.admin("scenario", name="/no/such/file.toml")
    assert not bad["ok"] and "/no/such/file.toml" in bad["reason"]
    assert not client.admin("seed", seed="x")["ok"]
    assert not client.admin("reset", depth_m="deep")["ok"]
    assert not client.admin("lockstep", enabled="yes")["ok"]
    replies = list(client.session.get(wire.key("rov1", wire.SIM_ADMIN), payload=b"{not json", timeout=5.0))
    assert json.loads(replies[0].ok.payload.to_bytes())["ok"] is False
    assert client.admin("status")["status"]["rejects"].get("admin:other", 0) >= 1


def test_pause_stops_time_and_resume_continues(rig_factory: Callable[..., Rig]) -> None:
    _, client = rig_factory()
    wait_for(lambda: client.count() > 5, 10.0, what="telemetry")
    frozen = client.admin("pause")["status"]["time_s"]
    for _ in range(5):
        status = client.admin("status")["status"]
        assert status["paused"] and status["time_s"] == frozen
    assert client.admin("resume")["ok"]
    wait_for(lambda: client.admin("status")["status"]["time_s"] > frozen + 0.05, 10.0, what="time to resume")


def run_lockstep(rig: Rig, periods: int) -> list[bytes]:
    """A deterministic P controller on depth (target 0.3 m), one command per sample."""
    sim, client = rig
    sim.start()
    last = client.wait_newer(-1)
    for _ in range(periods):
        u = max(-1.0, min(1.0, 0.2 + 3.0 * (0.3 - last.depth_m)))
        client.send((0.0, 0.0, 0.0, u, u, u), telemetry_seq=last.seq)
        last = client.wait_newer(last.seq)
    with client.cond:
        return list(client.raw)


def test_lockstep_runs_with_the_same_seed_give_identical_telemetry_bytes(rig_factory: Callable[..., Rig]) -> None:
    first = run_lockstep(rig_factory("a", start=False, lockstep=True, seed=5), 150)
    second = run_lockstep(rig_factory("b", start=False, lockstep=True, seed=5), 150)
    other = run_lockstep(rig_factory("c", start=False, lockstep=True, seed=6), 150)
    assert len(first) == 151  # the starting sample, then exactly one per command
    assert first == second
    assert first != other


def test_lockstep_advances_one_period_per_command(rig_factory: Callable[..., Rig]) -> None:
    sim, client = rig_factory(start=False, lockstep=True, control_period_s=0.02)
    run_lockstep((sim, client), 25)
    status = client.admin("status")["status"]
    assert status["lockstep"] and status["time_s"] == pytest.approx(25 * 0.02)
    assert status["control_period_s"] == pytest.approx(0.02)
    assert status["latency_us"]["n"] == 25
    wait_for(lambda: len(client.truth) >= 26, 5.0, what="truth of every sample")
    with client.cond:
        times = {seq: g.time_s for seq, g in client.truth.items()}
    assert times == {seq: pytest.approx(0.02 * seq) for seq in range(26)}  # sample k at t = k period


def test_switching_clocks_over_admin(rig_factory: Callable[..., Rig]) -> None:
    sim, client = rig_factory()
    wait_for(lambda: client.count() > 3, 10.0, what="real-time telemetry")
    reply = client.admin("lockstep", enabled=True, period_s=0.01)
    assert reply["ok"] and reply["status"]["lockstep"]
    assert not client.admin("pause")["ok"]  # lockstep has no pause
    before = client.admin("status")["status"]["time_s"]
    last = client.wait_newer(-1)
    client.send(VERTICALS_DOWN, telemetry_seq=last.seq)
    wait_for(
        lambda: client.admin("status")["status"]["time_s"] == pytest.approx(before + 0.01),
        10.0,
        what="one lockstep period",
    )
    assert client.admin("lockstep", enabled=False)["ok"]
    wait_for(lambda: client.admin("status")["status"]["time_s"] > before + 0.1, 10.0, what="real time again")
