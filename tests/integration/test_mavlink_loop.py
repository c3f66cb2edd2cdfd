"""The control loop over MAVLink: the paper's depth profile, failsafe on vehicle loss, recovery.

Closed loop = ``ControlLoop`` -> ``MavlinkLink`` -> UDP -> ArduSub-like ``MavlinkFace`` ->
``SimVehicle``. The tracking runs use a lockstep simulator (one control period per
pilot input, so the result does not depend on this machine's speed) and score the
simulator's TRUE depth against the reference over the ARMED part of the run; the
loss/restart run uses a real-time simulator in its own process, killed and
restarted on the same port.

Measured RMSE of true depth over the 70 s profile (leonard, default gains, 100 Hz,
seed 1, JS_GAIN 1), in mm; the paper's Table I is PD 3.6 / RPD 0.95 nominal and
PD 78.9 / RPD 4.7 disturbed:

    path     case       PD     RPD
    wrench   nominal    7.4    0.65
    pwm      nominal    7.4    0.70
    wrench   disturbed  59     3.7

(Both paths deliver the same thruster commands, hence the same figures. The PD's
nominal error is a steady ~7.5 mm offset in the holds with these default gains.)
"""

from __future__ import annotations

import math
import socket
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from drivers.host.ports import free_port
from drivers.mavlink.link import MavlinkLink
from groundstation.analysis.metrics import compute_metrics
from groundstation.config.load import load_vehicle
from groundstation.control.estimation.depth_fusion import FusionParams
from groundstation.control.registry import make_controller
from groundstation.launch.sim_process import SimProcess
from groundstation.logs.csv_recorder import Recorder, read_log
from groundstation.runtime.loop import ControlLoop, LoopConfig
from groundstation.runtime.safety import SafetyConfig
from sim_vehicle.mavlink_face import MavlinkFace
from sim_vehicle.scenario import load_scenario
from sim_vehicle.server import SimVehicle
from tests.helpers import wait_for

pytestmark = pytest.mark.slow
VEHICLE = "leonard"
PARAMS = load_vehicle(VEHICLE)
RATE_HZ = 100.0


def factory(name: str, gains: Any, axes: Any = "z") -> Any:
    """Controllers with the preset's default gains (the same for every case, as in the paper)."""
    return make_controller(name, PARAMS, None, axes)


class TruthTap:
    """The simulator's newest true depth, from its listener API.

    The loop asks by telemetry seq, but MAVLink does not carry the simulator's
    seq; in lockstep the newest truth is the one of the sample being used.
    """

    def __init__(self, sim: SimVehicle) -> None:
        self.depth_m = math.nan
        sim.add_listener(self._on_sample)

    def _on_sample(self, telemetry: Any, truth: Any) -> None:
        self.depth_m = float(truth.eta[2])

    def __call__(self, seq: int = -1) -> float:
        return self.depth_m


LOCKSTEP_TIMEOUT_S = 10.0
"""These tests are about tracking, not the lockstep timeout: the in-process simulator, its face and the loop
share this process, and with a CPU-bound process beside the suite a sample took over the default 1 s to
come (a graced "no telemetry" FAILSAFE, then a hold that stopped the trajectory being scored)."""


@contextmanager
def lockstep_rig(path: str, case: str) -> Iterator[tuple[SimVehicle, MavlinkLink, TruthTap]]:
    port = free_port(socket.SOCK_DGRAM)
    sim = SimVehicle(PARAMS, load_scenario(case), seed=1, lockstep=True, control_period_s=1.0 / RATE_HZ)
    truth = TruthTap(sim)
    link = MavlinkLink(
        f"udpin:127.0.0.1:{port}", params=PARAMS, thrust_path=path, rate_hz=RATE_HZ, pilot_gains=_gains()
    )
    face = MavlinkFace(sim, f"udpout:127.0.0.1:{port}", thrust_path=path, pilot_gains=_gains())
    sim.start()
    try:
        yield sim, link, truth
    finally:
        link.close()
        face.close()
        sim.close()


def _gains() -> Any:
    from drivers.mavlink.codec import PilotGains

    return PilotGains(gain=1.0)  # JS_GAIN_DEFAULT = 1: MANUAL_CONTROL reaches the full axis


def fly(
    path: str, controller: str, case: str, log: Path, trajectory: str = "paper", fusion: FusionParams | None = None
) -> dict[str, float]:
    """One lockstep run of ``trajectory``; RMSE of true and measured depth over the ARMED ticks."""
    with lockstep_rig(path, case) as (sim, link, truth):
        cfg = LoopConfig(
            rate_hz=RATE_HZ,
            lockstep=True,
            controller=controller,
            controllers=("pd", "rpd"),
            trajectory=trajectory,
            vehicle_id="mav",
            vehicle_name=PARAMS.name,
            safety=SafetyConfig(stale_after_s=1.0),  # lockstep: fresh by construction
            lockstep_timeout_s=LOCKSTEP_TIMEOUT_S,
            fusion=fusion or FusionParams(),
        )
        with Recorder(log, PARAMS.n_thrusters) as rec:
            loop = ControlLoop(link, PARAMS, factory, cfg, recorder=rec, truth_depth=truth)
            ok, reason = loop.arm_when_ready(10.0)
            assert ok, reason
            summary = loop.run(loop.t_s + (70.0 if trajectory == "paper" else 10.0))  # from the arming on
        assert summary.final_state == "ARMED", summary
        stats = link.stats()
        assert stats.detail.get("reject:depth stale", 0) == 0 and stats.connected
        # a depth stall over 1 s (a loaded machine) re-requests the streams; the face answers with its newest
        # sample again, which the link drops as a duplicate: at most one per request
        assert stats.detail.get("reject:depth duplicate", 0) <= stats.detail.get("stall_requests", 0)
        imu_used = float(loop.estimator.depth.using_imu)
    cols = read_log(log)
    armed = np.array([s == "ARMED" for s in cols["state"]])
    col = {
        k: np.array([float(v) for v in cols[k]])[armed]
        for k in ("truth_depth_m", "depth_meas_m", "ref_depth_m", "ref_depth_rate_m_s", "heave_force_cmd_n")
    }
    dt = 1.0 / RATE_HZ
    true = compute_metrics(
        col["truth_depth_m"], col["ref_depth_m"], col["ref_depth_rate_m_s"], col["heave_force_cmd_n"], dt
    )
    meas = compute_metrics(
        col["depth_meas_m"], col["ref_depth_m"], col["ref_depth_rate_m_s"], col["heave_force_cmd_n"], dt
    )
    return {
        "rmse_true_m": true.rmse_z_m,
        "rmse_meas_m": meas.rmse_z_m,
        "max_err_m": true.max_abs_err_z_m,
        "ticks": float(armed.sum()),
        "imu_used": imu_used,
    }


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, str, str], dict[str, float]]:
    out: dict[tuple[str, str, str], dict[str, float]] = {}
    d = tmp_path_factory.mktemp("mavlink-loop")
    for path in ("wrench", "pwm"):
        for controller in ("pd", "rpd"):
            out[path, controller, "nominal"] = fly(path, controller, "nominal", d / f"{path}-{controller}.csv")
    for controller in ("pd", "rpd"):
        out["wrench", controller, "disturbed"] = fly("wrench", controller, "disturbed", d / f"dist-{controller}.csv")
    model = FusionParams(mode="model")
    out["wrench", "rpd", "disturbed-model"] = fly("wrench", "rpd", "disturbed", d / "dist-rpd-model.csv", fusion=model)
    out["wrench", "rpd", "disturbed-imu"] = fly(
        "wrench", "rpd", "disturbed", d / "dist-rpd-imu.csv", fusion=FusionParams(mode="imu")
    )
    for key, value in out.items():
        print(key, {k: round(v, 5) for k, v in value.items()})
    return out


@pytest.mark.parametrize("path", ["wrench", "pwm"])
@pytest.mark.parametrize("controller", ["pd", "rpd"])
def test_paper_profile_over_mavlink(
    results: dict[tuple[str, str, str], dict[str, float]], path: str, controller: str
) -> None:
    r = results[path, controller, "nominal"]
    assert r["ticks"] > 0.95 * 70.0 * RATE_HZ
    assert r["rmse_true_m"] < 0.01 and r["max_err_m"] < 0.05


def test_rpd_beats_pd_when_disturbed_over_mavlink(results: dict[tuple[str, str, str], dict[str, float]]) -> None:
    pd_, rpd = results["wrench", "pd", "disturbed"], results["wrench", "rpd", "disturbed"]
    assert rpd["rmse_true_m"] < 0.5 * pd_["rmse_true_m"]


def test_the_model_depth_filter_over_mavlink_uses_the_faces_ekf_speed_and_tracks(
    results: dict[tuple[str, str, str], dict[str, float]],
) -> None:
    """Depth fusion mode "model" over the face (10 Hz depth, the EKF speed once EKF_STATUS_REPORT says
    valid, after 6 s), through the disturbed case: RPD still halves PD's error. Measured: 5.2 mm RMSE
    against the default (complementary) filter's 3.6 mm, all of the difference in the first 20 s
    (the descent, and 6 s on depth readings alone, where the model must first learn the disturbance)."""
    rpd, model, pd_ = (
        results["wrench", c, k] for c, k in (("rpd", "disturbed"), ("rpd", "disturbed-model"), ("pd", "disturbed"))
    )
    assert model["ticks"] > 0.95 * 70.0 * RATE_HZ
    assert model["rmse_true_m"] < 0.5 * pd_["rmse_true_m"] and model["rmse_true_m"] < 2.5 * rpd["rmse_true_m"]


def test_the_imu_depth_filter_over_mavlink_takes_the_faces_highres_imu_and_tracks(
    results: dict[tuple[str, str, str], dict[str, float]],
) -> None:
    """Depth fusion mode "imu" over the face: HIGHRES_IMU (asked at the control rate, the simulator's
    true acceleration) integrated by the link, 10 Hz depth readings; through the disturbed case RPD
    tracks at least as well as with the default complementary filter (which rests on the face's
    perfect EKF speed here) and halves PD's error."""
    rpd, imu, pd_ = (
        results["wrench", c, k] for c, k in (("rpd", "disturbed"), ("rpd", "disturbed-imu"), ("pd", "disturbed"))
    )
    assert imu["imu_used"] == 1.0
    assert imu["ticks"] > 0.95 * 70.0 * RATE_HZ
    assert imu["rmse_true_m"] < 0.5 * pd_["rmse_true_m"] and imu["rmse_true_m"] < 1.5 * rpd["rmse_true_m"]


# ---- a real-time simulator process: killed, then restarted -------------------------------------
def test_a_stalled_lockstep_sample_re_requested_is_dropped_as_a_duplicate_not_ticked_twice() -> None:
    """A lockstep simulator waits for a command; with none for over 1 s the link takes the depth stream for
    stalled and asks again, and the face answers with its newest sample again (as the firmware sends its
    newest message on a request). The link drops it as a duplicate: no second sample, nothing stale."""
    with lockstep_rig("wrench", "nominal") as (sim, link, truth):
        first = wait_for(link.latest, 10.0, what="the first lockstep sample")

        def answered() -> bool:
            d = link.stats().detail
            return d.get("stall_requests", 0) >= 1 and d.get("reject:depth duplicate", 0) >= 1

        wait_for(answered, 10.0, what="a stall request answered with the same sample")
        stats = link.stats()
        assert link.latest() == first and stats.received == 1
        assert stats.detail.get("reject:depth stale", 0) == 0


def test_vehicle_killed_means_failsafe_and_a_restarted_one_is_recovered() -> None:
    port = free_port(socket.SOCK_DGRAM)
    args = ["--mavlink", f"udpout:127.0.0.1:{port}"]
    # Real time on a possibly loaded machine: a 1 s staleness bound, so that a CPU-starved simulator
    # is not taken for a lost one; the loss here is the vehicle's heartbeat (2.5 s), the test's subject.
    safety = SafetyConfig(stale_after_s=1.0)
    cfg = LoopConfig(
        rate_hz=50.0,
        controller="pd",
        controllers=("pd", "rpd"),
        trajectory="hold:0.2",
        vehicle_id="mavrt",
        safety=safety,
    )
    sim = SimProcess(vehicle=VEHICLE, vehicle_id="mavrt", seed=1, extra_args=args).start()
    with MavlinkLink(f"udpin:127.0.0.1:{port}", params=PARAMS, rate_hz=50.0, heartbeat_timeout_s=2.5) as link:
        loop = ControlLoop(link, PARAMS, factory, cfg)
        try:
            ok, reason = loop.arm_when_ready(15.0)
            assert ok, reason
            loop.run(loop.t_s + 1.0)
            assert loop.safety.state.value == "ARMED", loop.safety.reason
            sim.kill()
            loop.run(loop.t_s + 3.0)
            assert loop.safety.state.value == "FAILSAFE" and not link.stats().connected
            assert link.stats().sample_age_s > 2.5
            before = link.latest()
            sim = SimProcess(vehicle=VEHICLE, vehicle_id="mavrt", seed=1, extra_args=args).start()
            fresh = wait_for(
                lambda: (t := link.latest()) is not None and t.seq > before.seq and t,
                15.0,
                what="telemetry from the restarted vehicle",
            )
            assert fresh.depth_stamp_s > before.depth_stamp_s
            wait_for(lambda: link.stats().connected, 10.0, what="the restarted vehicle's heartbeat")
            loop.run(loop.t_s + 0.5)
            assert loop.safety.state.value == "FAILSAFE"  # left only by the operator's re-arm
            ok, reason = loop.handle("arm", {}, loop.clock())
            assert ok, reason
            # the restarted vehicle's EKF and the depth estimate settle first: the request waits for them
            while loop.safety.arming:
                loop.run(loop.t_s + 0.2)
            loop.run(loop.t_s + 1.0)
            assert loop.safety.state.value == "ARMED", loop.safety.reason
            wait_for(lambda: link.stats().detail.get("vehicle_armed") == 1.0, 5.0, what="vehicle re-armed")
        finally:
            sim.stop()


# ---- the command-line tools, as a user runs them -------------------------------------------------
def test_groundstation_run_over_mavlink_against_sim_vehicle(tmp_path: Path) -> None:
    import subprocess
    import sys

    from drivers.host.ports import free_endpoint

    port = free_port(socket.SOCK_DGRAM)
    log = tmp_path / "run.csv"
    with SimProcess(
        vehicle=VEHICLE,
        vehicle_id="mavcli",
        seed=1,
        lockstep=True,
        extra_args=["--mavlink", f"udpout:127.0.0.1:{port}"],
    ) as sim:
        out = subprocess.run(
            [
                sys.executable,
                "-m",
                "groundstation.cli",
                "run",
                "--vehicle",
                VEHICLE,
                "--id",
                "mavcli",
                "--link",
                f"mavlink:udpin:127.0.0.1:{port}",
                "--lockstep",
                "--arm",
                "--duration",
                "70",
                "--controller",
                "rpd",
                "--headless",
                "--log",
                str(log),
                "--connect",
                sim.endpoint,
                "--listen",
                free_endpoint(),
            ],
            capture_output=True,
            text=True,
            timeout=300,
        )
    assert out.returncode == 0, out.stdout + out.stderr
    assert "state=ARMED" in out.stdout, out.stdout
    cols = read_log(log)
    armed = np.array([s == "ARMED" for s in cols["state"]])
    err = np.array([float(a) - float(b) for a, b in zip(cols["depth_meas_m"], cols["ref_depth_m"])])[armed]
    assert armed.sum() > 0.95 * 70 * RATE_HZ and float(np.sqrt(np.mean(err**2))) < 0.005
    tlog = log.with_suffix(".tlog")
    assert tlog.stat().st_size > 10_000  # the raw traffic, both directions (read back in the contract tests)
