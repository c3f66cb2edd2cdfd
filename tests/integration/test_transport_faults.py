"""Transport faults between the vehicle and the loop: the fault relays on the real zenoh
path and on MAVLink's real UDP, the shipped simulator in its own process, the real loop. Lost,
delayed, jittered, duplicated, reordered and corrupted messages: malformed ones rejected and
counted, duplicates and late samples never used, no crash, FAILSAFE only beyond the staleness bound."""

from __future__ import annotations

import math
import socket
from pathlib import Path

import pytest

from drivers.faults.injection import FaultConfig, FaultModel, parse_faults
from drivers.faults.relay import UdpFaultRelay, ZenohFaultRelay
from drivers.host.ports import free_endpoint, free_port
from drivers.mavlink.link import MavlinkLink
from drivers.zenoh.session import open_session
from groundstation.config.load import load_vehicle
from groundstation.control.registry import make_controller
from groundstation.launch.sim_process import SimProcess
from groundstation.logs.csv_recorder import Recorder, read_log
from groundstation.runtime.loop import ControlLoop, LoopConfig
from groundstation.runtime.safety import SafetyConfig
from tests.helpers import wait_for
from tests.integration.loop_helpers import LoopThread, loop_against

pytestmark = pytest.mark.slow

ACCEPTANCE = "delay=50ms,jitter=10ms,loss=10%,reorder=1%,dup=1%"
"""The acceptance levels on the zenoh path (both directions)."""


def test_rpd_tracks_through_a_lossy_delayed_zenoh_path_and_goes_failsafe_when_it_breaks(tmp_path: Path) -> None:
    sim = SimProcess(vehicle_id="fv", seed=5).start()
    relay_endpoint = free_endpoint()
    log = tmp_path / "faults.csv"
    try:
        with open_session(listen=[relay_endpoint], connect=[sim.endpoint]) as relay_session:
            relay = ZenohFaultRelay(
                relay_session, "fv", "fvr", parse_faults(ACCEPTANCE + ",seed=2"), parse_faults(ACCEPTANCE + ",seed=3")
            )
            try:
                # a loaded CI machine starves the simulator and the relay now and then: bounds with margin
                # (the product's defaults are 0.1 s and 0.5 s; test_failsafe_under_load runs those)
                with loop_against(
                    relay_endpoint, "fvr", log, trajectory="paper:45", stale_after_s=0.3, grace_s=1.0
                ) as loop:
                    assert loop.arm_when_ready(15.0)[0]
                    runner = LoopThread(loop).start()
                    wait_for(lambda: loop.t_s > 46.0, 240.0, interval_s=0.1, what="the 45 s profile")
                    assert loop.safety.latches == 0 and loop.safety.state.value == "ARMED", loop.safety.reason
                    stats = loop.link.stats()
                    counters = relay.counters()
                    # the link break: everything lost from now on -> FAILSAFE, latched after the grace
                    relay.up = FaultModel(FaultConfig(loss=1.0))
                    wait_for(lambda: loop.safety.latched, 30.0, what="a latched FAILSAFE on the broken link")
                    runner.stop()
            finally:
                relay.close()
    finally:
        sim.stop()
    up = counters["telemetry"]
    assert up["lost"] > 0 and up["duplicated"] > 0 and up["reordered"] > 0
    assert counters["command"]["lost"] > 0
    assert stats.detail.get("late:duplicate", 0) > 0 and stats.detail.get("late:out_of_order", 0) > 0
    cols = read_log(log)
    seqs = [int(s) for s, st in zip(cols["telemetry_seq"], cols["state"]) if st == "ARMED"]
    assert all(b >= a for a, b in zip(seqs, seqs[1:])), "a sample was used out of order"
    armed = [
        (float(z), float(r))
        for z, r, st in zip(cols["depth_est_m"], cols["ref_depth_m"], cols["state"])
        if st == "ARMED"
    ]
    rmse = math.sqrt(sum((z - r) ** 2 for z, r in armed) / len(armed))
    print(
        f"zenoh faults {ACCEPTANCE}: RPD estimated-depth RMSE {rmse * 1e3:.1f} mm over {len(armed)} ticks, "
        f"relay {counters}, link rejects {dict(stats.detail)}"
    )
    assert rmse < 0.05


def test_corrupted_zenoh_records_are_rejected_and_counted_and_never_crash_the_loop(tmp_path: Path) -> None:
    """Corruption between the vehicle and the loop (a faulty sender or bridge: zenoh's TCP and TLS links
    protect integrity themselves): every binary record carries a CRC-32 (record format v2), so every
    flipped bit is rejected and counted, none is used, even one that would decode to plausible values."""
    sim = SimProcess(vehicle_id="fc", seed=6).start()
    relay_endpoint = free_endpoint()
    try:
        with open_session(listen=[relay_endpoint], connect=[sim.endpoint]) as relay_session:
            relay = ZenohFaultRelay(
                relay_session, "fc", "fcr", parse_faults("corrupt=30%,seed=7"), parse_faults("corrupt=30%,seed=8")
            )
            try:
                with loop_against(relay_endpoint, "fcr", None, trajectory="hold:0.3", stale_after_s=1.0) as loop:
                    assert loop.arm_when_ready(15.0)[0]
                    runner = LoopThread(loop).start()
                    wait_for(lambda: loop.t_s > 8.0, 120.0, interval_s=0.1, what="8 s of loop time")
                    runner.stop()
                    # the relay still forwards: the records it corrupted before this count reach the link after it
                    before = relay.counters()["telemetry"]["corrupted"]
                    stats = wait_for(
                        lambda: (s := loop.link.stats()).rejected >= before - 5 and s, 30.0, what="records in flight"
                    )
                    counters = relay.counters()
            finally:
                relay.close()
        assert sim.proc is not None and sim.proc.poll() is None, "the simulator crashed on corrupted commands"
    finally:
        sim.stop()
    corrupted = counters["telemetry"]["corrupted"]
    print(
        f"zenoh corruption 30%: {corrupted} corrupted records, {stats.rejected} rejected by the decoder "
        f"({dict(stats.detail)})"
    )
    assert corrupted > 100 and stats.detail.get("reject:checksum mismatch", 0) > 0
    # every corrupted record is refused (a few may be dropped on the way under load), and nothing else is
    assert before - 5 <= stats.rejected <= corrupted


def test_the_loop_survives_a_faulty_mavlink_udp_link_and_counts_the_corrupted_datagrams(tmp_path: Path) -> None:
    params = load_vehicle("leonard")
    relay_port, loop_port = free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_DGRAM)
    faults = "delay=20ms,jitter=5ms,loss=5%,dup=2%,reorder=1%,corrupt=3%"
    relay = UdpFaultRelay(relay_port, loop_port, parse_faults(faults + ",seed=4"), parse_faults(faults + ",seed=5"))
    sim = SimProcess(
        vehicle="leonard", vehicle_id="fm", seed=1, extra_args=["--mavlink", f"udpout:127.0.0.1:{relay_port}"]
    ).start()
    # A lossy link on a real-time simulator, possibly on a loaded machine: the vehicle's 1 Hz heartbeat
    # may miss two beats in a row (5 % loss, plus a CPU-starved simulator: seen in CI as "link lost for
    # more than 0.5 s"), so the bounds are ArduSub's own: the GCS failsafe's 5 s heartbeat timeout and a
    # 1 s grace. The subject is the faults: rejected, counted, never a crash or a latch.
    cfg = LoopConfig(
        rate_hz=50.0,
        controller="rpd",
        controllers=("pd", "rpd"),
        trajectory="hold:0.3",
        vehicle_id="fm",
        safety=SafetyConfig(stale_after_s=1.0, grace_s=1.0),
    )
    try:
        with MavlinkLink(f"udpin:127.0.0.1:{loop_port}", params=params, rate_hz=50.0, heartbeat_timeout_s=5.0) as link:
            rec = Recorder(tmp_path / "mav.csv", params.n_thrusters)
            loop = ControlLoop(link, params, lambda n, g, a="z": make_controller(n, params, g, a), cfg, recorder=rec)
            try:
                ok, reason = loop.arm_when_ready(20.0)
                assert ok, reason
                loop.run(loop.t_s + 10.0)
                stats = link.stats()
                assert loop.safety.latches == 0 and loop.safety.state.value == "ARMED", loop.safety.reason
            finally:
                loop.finish()
                rec.close()
    finally:
        sim.stop()
        counters = relay.counters()
        relay.close()
    assert counters["up"]["corrupted"] > 0 and counters["up"]["lost"] > 0 and counters["up"]["duplicated"] > 0
    assert stats.detail.get("reject:malformed", 0) > 0  # MAVLink CRC: corrupted datagrams rejected, counted
    cols = read_log(tmp_path / "mav.csv")
    tail = [float(z) for z, st in zip(cols["depth_est_m"], cols["state"]) if st == "ARMED"][-100:]
    assert abs(sum(tail) / len(tail) - 0.3) < 0.05
