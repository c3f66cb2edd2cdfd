"""The simulated position fix over real zenoh to the ground station's ZenohLink; scenario overrides.

Real peers on loopback (scouting off, OS-assigned ports): the real ``SimVehicle``
in-process, the real ``sim-vehicle`` process, and ``drivers.zenoh.link.ZenohLink``
as the control loop uses it.
"""

from __future__ import annotations

import math
import queue
import subprocess
import sys
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from drivers.host.ports import free_endpoint
from drivers.zenoh import wire
from drivers.zenoh.link import ZenohLink
from groundstation.config.load import load_vehicle
from groundstation.core.types import Telemetry
from groundstation.launch.sim_process import SimProcess
from sim_vehicle.scenario import load_scenario
from sim_vehicle.server import SimVehicle
from tests.helpers import wait_for


@pytest.fixture
def served(zenoh_peer: Callable[..., Any]) -> Iterator[Callable[[str], tuple[SimVehicle, ZenohLink, str]]]:
    """``serve(scenario)``: a real-time SimVehicle on a peer session and a ZenohLink connected to it."""
    made: list[tuple[SimVehicle, ZenohLink]] = []

    def serve(scenario: str) -> tuple[SimVehicle, ZenohLink, str]:
        ep = free_endpoint()
        sim = SimVehicle(
            load_vehicle("leonard"), load_scenario(scenario), seed=3, session=zenoh_peer(listen=[ep], lease_ms=1000)
        )
        link = ZenohLink("rov1", connect=[ep])
        made.append((sim, link))
        sim.start()
        wait_for(lambda: link.connected and link.latest() is not None, 15.0, what="telemetry over the link")
        return sim, link, ep

    yield serve
    for sim, link in made:
        link.close()
        sim.close()


def position_stamps(link: ZenohLink, count: int, timeout_s: float = 30.0) -> list[Telemetry]:
    """Samples until ``count`` distinct position stamps have been seen (polling the link's latest)."""
    seen: dict[float, Telemetry] = {}

    def enough() -> bool:
        t = link.latest()
        if t is not None and t.has_position():
            seen.setdefault(t.position_stamp_s, t)
        return len(seen) >= count

    wait_for(enough, timeout_s, interval_s=0.005, what=f"{count} position fixes")
    return [seen[k] for k in sorted(seen)]


def test_position_fix_reaches_the_link_at_5_hz(served: Callable[[str], tuple[SimVehicle, ZenohLink, str]]) -> None:
    sim, link, _ = served("current_station")
    fixes = position_stamps(link, 6)
    steps = {round(b.position_stamp_s - a.position_stamp_s, 6) for a, b in zip(fixes, fixes[1:])}
    assert steps <= {0.2, 0.4, 0.6}  # 5 Hz; a fix can be overwritten before the poll sees it
    assert 0.2 in steps
    last = fixes[-1]
    truth = sim.truth()
    # 2 cm noise, plus the drift at 0.18 m/s between the fix's stamp and now
    drift = 0.2 * (truth.time_s - last.position_stamp_s)
    assert abs(last.north_m - truth.eta[0]) < 0.1 + drift and abs(last.east_m - truth.eta[1]) < 0.1 + drift
    assert link.stats().rejected == 0


def test_no_position_sensor_means_nan_and_the_88_byte_record(
    served: Callable[[str], tuple[SimVehicle, ZenohLink, str]], zenoh_peer: Callable[..., Any]
) -> None:
    _, link, ep = served("nominal")
    t = link.latest()
    assert t is not None and not t.has_position() and math.isnan(t.position_stamp_s)
    sizes: queue.Queue[int] = queue.Queue()
    sub = zenoh_peer(connect=[ep]).declare_subscriber(
        wire.key("rov1", wire.TELEMETRY), lambda sample: sizes.put(len(sample.payload.to_bytes()))
    )
    try:
        assert {sizes.get(timeout=15.0) for _ in range(20)} == {wire.TELEMETRY_SIZE}  # the 92-byte record (no fix)
    finally:
        sub.undeclare()


def test_link_rejects_and_counts_bad_position_blocks_and_accepts_old_records(zenoh_peer: Callable[..., Any]) -> None:
    ep = free_endpoint()
    vehicle = zenoh_peer(listen=[ep])
    pub = vehicle.declare_publisher(wire.key("rov9", wire.TELEMETRY))
    with ZenohLink("rov9", connect=[ep]) as link:
        good = Telemetry(
            seq=1, depth_m=0.2, depth_stamp_s=1.0, attitude_stamp_s=1.0, north_m=1.0, east_m=2.0, position_stamp_s=0.9
        )
        with_fix = wire.encode_telemetry(good, 1.0)
        truncated = with_fix[:100]
        flag_without_block = bytearray(wire.encode_telemetry(Telemetry(seq=2, depth_m=0.2, depth_stamp_s=1.0), 1.0))
        flag_without_block[3] |= wire.FLAG_HAS_POSITION
        nan_north = bytearray(with_fix)
        nan_north[88:96] = b"\x00\x00\x00\x00\x00\x00\xf8\x7f"  # NaN
        flag_without_block = bytearray(wire.with_crc(flag_without_block[: -wire.CRC_SIZE]))
        nan_north = bytearray(wire.with_crc(nan_north[: -wire.CRC_SIZE]))  # well-formed, carrying a NaN
        flipped = bytearray(with_fix)
        flipped[40] ^= 0x04  # one bit changed on the way
        bad = [truncated, bytes(flag_without_block), bytes(nan_north), bytes(flipped)]

        def put_until(predicate: Callable[[], bool], payload: bytes, what: str) -> None:
            def attempt() -> bool:
                pub.put(payload)
                return predicate()

            wait_for(attempt, 15.0, interval_s=0.05, what=what)

        put_until(lambda: link.latest() is not None, with_fix, "a fix over the link")
        latest = link.latest()
        assert latest is not None and (latest.north_m, latest.east_m, latest.position_stamp_s) == (1.0, 2.0, 0.9)
        for payload in bad:
            before = link.stats().rejected
            put_until(lambda before=before: link.stats().rejected > before, payload, "a reject")
        assert link.latest().seq == 1  # nothing malformed replaced the good sample
        old = wire.encode_telemetry(Telemetry(seq=5, depth_m=0.25, depth_stamp_s=2.0, attitude_stamp_s=2.0), 2.0)
        assert len(old) == wire.TELEMETRY_SIZE == 92
        put_until(lambda: link.latest().seq == 5, old, "a record without a fix")
        assert not link.latest().has_position()
        reasons = {k for k in link.stats().detail if k.startswith("reject:")}
        assert reasons == {
            "reject:telemetry with the position flag must be 116 bytes, got 100",
            "reject:telemetry with the position flag must be 116 bytes, got 92",
            "reject:position_m",
            "reject:checksum mismatch",
        }


def test_admin_scenario_takes_overrides_and_names_a_bad_key(zenoh_peer: Callable[..., Any]) -> None:
    ep = free_endpoint()
    sim = SimVehicle(
        load_vehicle("leonard"), load_scenario("nominal"), seed=1, session=zenoh_peer(listen=[ep], lease_ms=1000)
    ).start()
    client = zenoh_peer(connect=[ep])
    try:

        def admin(**args: Any) -> dict[str, Any] | None:
            replies = list(
                client.get(
                    wire.key("rov1", wire.SIM_ADMIN), payload=wire.encode_request("scenario", **args), timeout=5.0
                )
            )
            return wire.decode_json(replies[0].ok.payload.to_bytes()) if replies and replies[0].ok else None

        with ZenohLink("rov1", connect=[ep]) as link:
            wait_for(lambda: link.latest() is not None, 15.0, what="telemetry")
            assert not link.latest().has_position()
            reply = wait_for(
                lambda: admin(name="nominal", set={"sensors.position.enabled": True, "sensors.position.rate_hz": 10.0}),
                15.0,
                what="admin reply",
            )
            assert reply["ok"], reply
            fixes = position_stamps(link, 5)
            steps = {round(b.position_stamp_s - a.position_stamp_s, 6) for a, b in zip(fixes, fixes[1:])}
            assert 0.1 in steps and steps <= {0.1, 0.2, 0.3}
        bad = admin(name="nominal", set={"sensors.position.rate_hz": -1.0})
        assert bad is not None and not bad["ok"]
        assert "sensors.position.rate_hz: must be > 0" in bad["reason"]
        bad = admin(name="weak_thruster", set={"mismatch.thrust_scale_by_thruster.T7": 0.5})
        assert bad is not None and not bad["ok"] and "no thruster 'T7' on leonard" in bad["reason"]
        not_object = admin(name="nominal", set=[1, 2])
        assert not_object is not None and not not_object["ok"] and "args.set" in not_object["reason"]
    finally:
        sim.close()


def test_the_process_serves_a_shipped_class_with_a_set_override() -> None:
    sim = SimProcess(scenario="current_station", extra_args=["--set", "sensors.position.rate_hz=10"]).start()
    link = None
    try:
        assert "scenario=current_station" in sim.ready_line
        link = ZenohLink("rov1", connect=[sim.endpoint])
        fixes = position_stamps(link, 5)
        steps = {round(b.position_stamp_s - a.position_stamp_s, 6) for a, b in zip(fixes, fixes[1:])}
        assert 0.1 in steps and steps <= {0.1, 0.2, 0.3}
    finally:
        if link is not None:
            link.close()
        sim.stop()


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (
            ("--scenario", "weak_thruster", "--set", "mismatch.thrust_scale_by_thruster.T5=-1"),
            "mismatch.thrust_scale_by_thruster.T5: must be >= 0",
        ),
        (
            ("--scenario", "weak_thruster", "--set", "mismatch.thrust_scale_by_thruster.T9=0.5"),
            "mismatch.thrust_scale_by_thruster.T9: no thruster 'T9'",
        ),
        (("--scenario", "nominal", "--set", "mismatch.thrust_scale=fast"), "--set: mismatch.thrust_scale: value"),
    ],
)
def test_the_process_refuses_a_bad_override_naming_the_key(args: tuple[str, ...], named: str) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "sim_vehicle.cli", "--listen", free_endpoint(), *args],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2, out.stderr
    assert named in out.stderr
