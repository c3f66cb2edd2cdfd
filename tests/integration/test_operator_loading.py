"""Operator commands never block the tick or move the set-point by themselves,
and a telemetry loss shorter than the grace resumes by itself; on the shipped simulator."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import pytest

from drivers.host.ports import free_endpoint
from drivers.zenoh.session import open_session
from groundstation.launch.sim_process import SimProcess, sim_admin
from groundstation.logs.csv_recorder import read_log
from groundstation.runtime.operator import ZenohOperatorPort
from groundstation.runtime.safety import SafetyState
from groundstation.tui.client import LoopClient
from tests.helpers import wait_for
from tests.integration.loop_helpers import LoopThread, inproc_loop, loop_against, operator_rearms

CSV = "t_s,z_m\n0,0.3\n5,0.8\n10,0.8\n"


def _events(records) -> list[str]:
    return [e for r in records.rows for e in r.events]


def _run_until(loop, predicate, what: str, max_s: float = 30.0) -> None:
    end = loop.t_s + max_s
    while not predicate():
        assert loop.t_s < end, f"no {what} within {max_s} s of loop time"
        loop.run(loop.t_s + 0.05)


def test_a_trajectory_file_is_parsed_off_the_tick_and_swapped_in_without_moving_the_set_point(tmp_path: Path) -> None:
    """The file is a FIFO nobody writes yet: a tick that read it would never return."""
    loop, _, records = inproc_loop(trajectory="hold:0.3")
    loop.run(5.0)
    held = records.rows[-1].reference.pose[2]
    assert abs(held - 0.3) < 1e-9
    fifo = tmp_path / "waypoints.csv"
    os.mkfifo(fifo)
    written = threading.Event()

    def write_later() -> None:
        go.wait(60.0)  # the test releases it; the timeout only keeps a broken loop from hanging the suite
        with open(fifo, "w") as f:
            f.write(CSV)
        written.set()

    go = threading.Event()
    writer = threading.Thread(target=write_later, daemon=True)
    writer.start()
    ok, reason = loop.handle("set_reference", {"trajectory": str(fifo)}, loop.clock())
    assert ok and "loading" in reason
    n0 = len(records.rows)
    loop.run(loop.t_s + 2.0)  # 200 ticks while the loader waits on the unwritten file
    assert not written.is_set() and len(records.rows) - n0 >= 199
    assert all(r.reference.pose[2] == held for r in records.rows[n0:])
    go.set()
    _run_until(loop, lambda: any("loaded" in e for e in _events(records)), "load")
    assert loop.reference.spec == str(fifo) and not loop.reference.running
    loop.run(loop.t_s + 1.0)
    assert all(r.reference.pose[2] == held for r in records.rows[n0:]), "loading moved the set-point"
    assert loop.handle("start_trajectory", {}, loop.clock())[0]
    loop.run(loop.t_s + 6.0)
    assert abs(records.rows[-1].reference.pose[2] - 0.8) < 0.02  # now it plays the file


def test_loading_while_a_trajectory_runs_holds_where_it_was_instead_of_the_arming_depth() -> None:
    """The defect this guards against: "loaded (start it to run)" made the vehicle rise 0.3 m unasked."""
    loop, _, records = inproc_loop(trajectory="hold:0.3")
    loop.run(5.0)
    assert loop.reference.running and loop.reference.hold_ref.pose[2] < 0.1  # armed at the surface
    loop.handle("set_reference", {"trajectory": "paper"}, loop.clock())
    _run_until(loop, lambda: any("loaded" in e for e in _events(records)), "load")
    loop.run(loop.t_s + 1.0)
    assert abs(records.rows[-1].reference.pose[2] - 0.3) < 1e-9


def test_through_the_operator_port_a_load_is_answered_when_parsed_and_a_bad_file_with_its_reason(
    tmp_path: Path,
) -> None:
    endpoint = free_endpoint()
    big = tmp_path / "big.csv"
    big.write_text(
        "t_s,z_m\n" + "".join(f"{i * 0.01:.2f},{0.3 + 0.2 * (i % 2000) / 2000:.4f}\n" for i in range(200_000))
    )
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,z_m\n0,0.3\n1,abc\n")
    with open_session(listen=[endpoint]) as session:
        loop, _, records = inproc_loop(trajectory="hold:0.3")
        loop.operator = ZenohOperatorPort(session, "inproc")
        runner = LoopThread(loop).start()
        try:
            with LoopClient("inproc", [endpoint], request_timeout_s=30.0).open(wait_s=10.0) as client:
                ok, reason = client.request("set_reference", trajectory=str(bad))
                assert not ok and "bad.csv:3" in reason and "not a number" in reason, reason
                ok, reason = client.request("set_reference", trajectory=str(big))
                assert ok and "loaded" in reason and "holding 0.300 m" in reason, reason
                ok, reason = client.request("set_reference", trajectory=str(tmp_path / "missing.csv"))
                assert not ok and "missing.csv" in reason
        finally:
            runner.stop()
            loop.operator.close()
    armed = [r for r in records.rows if r.state == "ARMED"]
    assert all(abs(r.reference.pose[2] - 0.3) < 1e-9 for r in armed[300:])


@pytest.mark.slow
def test_a_telemetry_gap_shorter_than_the_grace_resumes_by_itself_and_a_longer_one_latches(tmp_path: Path) -> None:
    """The real-time simulator paused 0.3 s (grace 1 s: a loaded machine adds its own delays),
    then 3 s: neutral thrust during each gap; the first resumes holding the depth it finds,
    the second latches until the operator re-arms."""
    sim = SimProcess(vehicle_id="gap", seed=3).start()
    try:
        with (
            open_session(connect=[sim.endpoint]) as admin,
            loop_against(sim.endpoint, "gap", tmp_path / "gap.csv", trajectory="hold:0.4", grace_s=1.0) as loop,
        ):
            assert loop.arm_when_ready(10.0)[0]
            runner = LoopThread(loop).start()
            wait_for(lambda: loop.t_s > 3.0, 30.0, what="3 s of loop time")
            sim_admin(admin, "gap", "pause")
            wait_for(lambda: loop.safety.state == SafetyState.FAILSAFE, 10.0, what="FAILSAFE on the gap")
            time.sleep(0.3)
            sim_admin(admin, "gap", "resume")
            wait_for(lambda: loop.safety.state == SafetyState.ARMED, 10.0, what="resumed by itself")
            assert loop.safety.dropouts >= 1 and loop.safety.latches == 0
            assert "resumed" in loop.alarm["text"] and "holding" in loop.alarm["text"]
            t_resumed = loop.t_s
            wait_for(lambda: loop.t_s > t_resumed + 1.0, 10.0, what="1 s armed again")
            sim_admin(admin, "gap", "pause")
            wait_for(lambda: loop.safety.latched, 20.0, what="latched FAILSAFE on the long gap")
            sim_admin(admin, "gap", "resume")
            wait_for(lambda: loop.link.stats().sample_age_s < 0.05, 10.0, what="telemetry back")
            time.sleep(0.5)
            assert loop.safety.state == SafetyState.FAILSAFE, "a long loss must wait for the operator"
            operator_rearms(loop)
            runner.stop()
    finally:
        sim.stop()
    cols = read_log(tmp_path / "gap.csv")
    fs = [i for i, s in enumerate(cols["state"]) if s == "FAILSAFE"]
    assert fs and all(float(cols[f"cmd_{k}"][i]) == 0.0 for i in fs for k in range(6)), "thrust in FAILSAFE"
    assert any("resumed" in e for e in cols["event"]) and any("latched" in e for e in cols["event"])
