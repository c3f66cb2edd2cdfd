"""The control loop against the real simulated vehicle over real zenoh on loopback."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from drivers.host.ports import free_endpoint
from drivers.zenoh import wire
from drivers.zenoh.session import open_session
from groundstation.analysis.log_report import armed_columns, metrics_of
from groundstation.control.estimation.depth_fusion import FusionParams
from groundstation.core.types import Telemetry
from groundstation.launch.sim_process import SimProcess, sim_admin
from groundstation.logs.csv_recorder import read_log
from groundstation.runtime.safety import SafetyState
from groundstation.runtime.timing import freeze_gc, tune_process
from tests.helpers import wait_for
from tests.integration.loop_helpers import LoopThread, loop_against, operator_rearms

SWITCH_BOUND_N = 2.0
"""Documented bound on the heave-force step at a PD <-> RPD switch (docs/guides/multi-axis.md)."""


def _armed_metrics(log: Path) -> tuple[float, float]:
    m = metrics_of(armed_columns(log)[0], "depth_meas_m", 0.01)
    return m.rmse_z_m, m.max_abs_err_z_m


@pytest.mark.parametrize("controller", ["pd", "rpd"])
def test_lockstep_loop_tracks_the_paper_profile(controller: str, tmp_path: Path) -> None:
    with SimProcess(vehicle_id="ls", lockstep=True, seed=3) as sim:
        log = tmp_path / f"{controller}.csv"
        with loop_against(sim.endpoint, "ls", log, controller=controller, lockstep=True) as loop:
            with open_session(connect=[sim.endpoint]) as admin:
                sim_admin(admin, "ls", "lockstep", enabled=True, period_s=0.01)
            ok, reason = loop.arm_when_ready(10.0)
            assert ok, reason
            summary = loop.run(45.0)  # descent, 30 s hold, ascent to 0.2 m
    assert summary.final_state == "ARMED" and summary.missed == 0
    rmse, max_err = _armed_metrics(log)
    assert rmse < 0.01 and max_err < 0.03, (rmse, max_err)
    cols = read_log(log)
    assert abs(float(cols["depth_meas_m"][-1]) - 0.2) < 0.02


def test_the_model_depth_filter_flies_the_paper_profile_over_zenoh(tmp_path: Path) -> None:
    """Depth fusion mode "model" (opt-in): the heave-model Kalman filter fed the applied force, on the
    simulator's 50 Hz depth alone (no vehicle rate over zenoh): the same tracking bound as the default."""
    with SimProcess(vehicle_id="lsm", lockstep=True, seed=3) as sim:
        log = tmp_path / "rpd-model.csv"
        with loop_against(
            sim.endpoint, "lsm", log, controller="rpd", lockstep=True, fusion=FusionParams(mode="model")
        ) as loop:
            with open_session(connect=[sim.endpoint]) as admin:
                sim_admin(admin, "lsm", "lockstep", enabled=True, period_s=0.01)
            ok, reason = loop.arm_when_ready(10.0)
            assert ok, reason
            assert loop.estimator.depth.kalman is not None
            summary = loop.run(45.0)
            assert loop.estimator.depth.kalman.state is not None
    assert summary.final_state == "ARMED" and summary.missed == 0
    rmse, max_err = _armed_metrics(log)
    assert rmse < 0.01 and max_err < 0.03, (rmse, max_err)


@pytest.mark.slow
@pytest.mark.parametrize("controller,seconds", [("rpd", 30.0), ("pd", 12.0)])
def test_realtime_loop_tracks_the_profile_and_stays_armed(controller: str, seconds: float, tmp_path: Path) -> None:
    """Real time on a possibly loaded machine: behaviour only (tracking, no FAILSAFE); lateness and
    missed ticks are ``groundstation bench`` figures. The staleness bound is widened to 1 s so
    that a CPU-starved simulator (other jobs on the CI machine) is not taken for a lost one."""
    with SimProcess(vehicle_id="rt", seed=4) as sim:
        log = tmp_path / "rt.csv"
        with loop_against(sim.endpoint, "rt", log, controller=controller, stale_after_s=1.0) as loop:
            ok, reason = loop.arm_when_ready(10.0)
            assert ok, reason
            tune_process()
            freeze_gc()
            summary = loop.run(seconds)
            why, failsafes = loop.safety.reason, loop.failsafe_count
    assert summary.final_state == "ARMED" and failsafes == 0, why
    rmse, max_err = _armed_metrics(log)
    # Tracking, bounded for a starved machine: quiet, RPD and PD track within ~5 mm RMSE; at load
    # average 12 on 2 cores (five test suites beside this one) they measured 18 mm / 71 mm max and
    # 14 / 38 mm, with late commands and a starved simulator. A loop that does not control stays
    # near the surface: ~0.2 m RMSE against this profile. The tracking figures belong to the lockstep tests.
    assert rmse < 0.04 and max_err < 0.15, (rmse, max_err)


def test_controller_switches_mid_run_are_bumpless(tmp_path: Path) -> None:
    with SimProcess(vehicle_id="sw", lockstep=True, seed=5, scenario="disturbed") as sim:
        with loop_against(
            sim.endpoint, "sw", tmp_path / "sw.csv", controller="rpd", lockstep=True, trajectory="hold:0.3"
        ) as loop:
            with open_session(connect=[sim.endpoint]) as admin:
                sim_admin(admin, "sw", "lockstep", enabled=True, period_s=0.01)
            assert loop.arm_when_ready(10.0)[0]
            loop.run(loop.t_s + 15.0)  # let the observer take up the extra buoyancy
            steps = []
            for name in ("pd", "rpd", "pid", "rpd", "pd"):
                before = loop.last_force_n
                ok, _ = loop.handle("set_controller", {"name": name}, loop.clock())
                assert ok
                loop.run(loop.t_s + 0.01)
                steps.append(abs(loop.last_force_n - before))
                loop.run(loop.t_s + 5.0)
    assert max(steps) < SWITCH_BOUND_N, steps


def _wait_state(loop, state: SafetyState, timeout_s: float) -> float:
    t0 = time.monotonic()
    wait_for(lambda: loop.safety.state == state, timeout_s, 0.0005, f"loop state {state.value}")
    return time.monotonic() - t0


@pytest.mark.slow
def test_simulator_killed_gives_failsafe_then_recovers_and_waits_for_rearm(tmp_path: Path) -> None:
    endpoint = free_endpoint()
    log = tmp_path / "kill.csv"
    sim = SimProcess(vehicle_id="k", seed=6, endpoint=endpoint).start()
    stale_after_s = 1.0  # the loss here is the liveliness token's; a loaded machine may starve the simulator
    try:
        with loop_against(endpoint, "k", log, trajectory="hold:0.2", stale_after_s=stale_after_s) as loop:
            assert loop.arm_when_ready(10.0)[0]
            runner = LoopThread(loop).start()
            time.sleep(1.0)
            sim.kill()
            _wait_state(loop, SafetyState.FAILSAFE, 15.0)
            assert "lost" in loop.safety.reason or "stale" in loop.safety.reason
            sim = SimProcess(vehicle_id="k", seed=6, endpoint=endpoint).start()
            wait_for(
                lambda: loop.link.stats().connected and loop.link.stats().sample_age_s < 0.05,
                15.0,
                what="link recovery",
            )
            time.sleep(0.3)
            assert loop.safety.state == SafetyState.FAILSAFE, "must wait for the operator to re-arm"
            operator_rearms(loop)
            _wait_state(loop, SafetyState.ARMED, 15.0)
            runner.stop()
    finally:
        sim.stop()
    cols = read_log(log)
    failsafe = [i for i, s in enumerate(cols["state"]) if s == "FAILSAFE"]
    assert failsafe, "no FAILSAFE ticks recorded"
    armed_ages = [float(a) for s, a in zip(cols["state"], cols["telemetry_age_s"]) if s == "ARMED"]
    assert max(armed_ages) <= stale_after_s, "a tick ran ARMED on telemetry older than the staleness bound"
    for i in failsafe:
        assert all(float(cols[f"cmd_{k}"][i]) == 0.0 for k in range(6)), f"thrust in FAILSAFE at row {i}"
    assert any("FAILSAFE" in e for e in cols["event"])


def test_garbage_and_nan_telemetry_are_rejected_counted_and_failsafe(tmp_path: Path) -> None:
    endpoint = free_endpoint()
    with open_session(listen=[endpoint]) as vehicle:
        key = wire.key("g", wire.TELEMETRY)
        token = vehicle.liveliness().declare_token(wire.key("g", wire.ALIVE_VEHICLE))
        with loop_against(endpoint, "g", tmp_path / "g.csv", trajectory="hold:0.1") as loop:
            wait_for(lambda: loop.link.stats().connected, 10.0, what="vehicle liveliness")
            seq = 0

            def good() -> None:
                nonlocal seq
                seq += 1
                vehicle.put(
                    key, wire.encode_telemetry(Telemetry(seq, 0.1, seq * 0.01, attitude_stamp_s=seq * 0.01), seq * 0.01)
                )

            for _ in range(20):
                good()
                time.sleep(0.005)
            wait_for(lambda: loop.link.latest() is not None, 5.0, what="first telemetry")
            loop.tick(loop.link.latest(), loop.clock())
            assert loop.handle("arm", {}, loop.clock())[0]
            runner = LoopThread(loop).start()
            bad = [
                os.urandom(88),
                b"",
                b"\xa5",
                wire.encode_telemetry(Telemetry(999, math.nan, 1.0), 1.0),
                wire.encode_telemetry(Telemetry(1000, math.inf, 1.0), 1.0),
                wire.encode_telemetry(Telemetry(1001, 1e9, 1.0), 1.0),
            ]
            bad.append(bytes([0xA5, 9]) + bad[3][2:])  # wrong version
            flipped = bytearray(wire.encode_telemetry(Telemetry(1002, 0.5, 1.0), 1.0))
            flipped[20] ^= 0x01  # a valid sample with one bit changed: refused by its CRC-32
            bad.append(bytes(flipped))
            t_end = time.monotonic() + 0.6
            while time.monotonic() < t_end:
                for payload in bad:
                    vehicle.put(key, payload)
                time.sleep(0.01)
            wait_for(lambda: loop.link.stats().rejected >= 8, 5.0, what="rejects counted")
            assert loop.safety.state == SafetyState.FAILSAFE and "stale" in loop.safety.reason
            assert loop.link.latest().depth_m == 0.1  # nothing bad was accepted
            runner.stop()
        token.undeclare()


def test_sigterm_leaves_a_complete_parseable_log(tmp_path: Path) -> None:
    log = tmp_path / "term.csv"
    with SimProcess(vehicle_id="st", seed=7) as sim:
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "groundstation.cli",
                "run",
                "--id",
                "st",
                "--connect",
                sim.endpoint,
                "--listen",
                free_endpoint(),
                "--arm",
                "--log",
                str(log),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        try:
            wait_for(lambda: log.exists() and len(read_log(log)["tick"]) > 150, 30.0, what="150 logged ticks")
            proc.send_signal(signal.SIGTERM)
            out, _ = proc.communicate(timeout=15)
        finally:
            if proc.poll() is None:
                proc.kill()
    assert proc.returncode == 0, out
    text = log.read_text()
    assert text.endswith("\n")
    cols = read_log(log)
    ticks = [int(t) for t in cols["tick"]]
    assert ticks == list(range(ticks[0], ticks[0] + len(ticks)))
    assert len(text.splitlines()) == 3 + len(ticks)  # magic, units, header + every row complete
    assert "done ticks=" in out


def test_a_lockstep_run_at_50_hz_sets_the_simulators_period_to_its_own(tmp_path: Path) -> None:
    """`groundstation run --lockstep --rate 50` against `sim-vehicle --lockstep` (0.01 s per command by
    default): the loop sets the simulator's period to 0.02 s, so simulated time and the loop's time
    advance together (before, the vehicle ran at half speed in the log's time)."""
    log = tmp_path / "run50.csv"
    with SimProcess(vehicle_id="ls50", lockstep=True, seed=1) as sim:
        out = subprocess.run(
            [
                sys.executable,
                "-m",
                "groundstation.cli",
                "run",
                "--id",
                "ls50",
                "--connect",
                sim.endpoint,
                "--listen",
                free_endpoint(),
                "--lockstep",
                "--rate",
                "50",
                "--arm",
                "--duration",
                "6",
                "--trajectory",
                "hold:0.3",
                "--headless",
                "--log",
                str(log),
            ],
            capture_output=True,
            text=True,
            timeout=180,
        )
        assert out.returncode == 0, out.stdout + out.stderr
        with open_session(connect=[sim.endpoint]) as admin:
            status = sim_admin(admin, "ls50", "status")["status"]
    assert status["control_period_s"] == pytest.approx(0.02)
    cols = read_log(log)
    ticks = len(cols["t_s"])
    # simulated time (the simulator's clock) advanced as much as the loop's: 0.02 s per command
    assert status["time_s"] == pytest.approx(float(cols["t_s"][-1]) - float(cols["t_s"][0]), abs=0.5), (status, ticks)


def test_lockstep_without_a_simulator_is_refused_with_the_reason(tmp_path: Path) -> None:
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "groundstation.cli",
            "run",
            "--id",
            "nosim",
            "--connect",
            free_endpoint(),
            "--listen",
            free_endpoint(),
            "--lockstep",
            "--duration",
            "1",
            "--no-log",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 2, out.stdout + out.stderr
    assert "--lockstep: could not set the simulator's control period" in out.stderr
