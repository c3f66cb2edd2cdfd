"""Multi-axis control over MAVLink against the simulator's ArduSub-like face.

``ControlLoop`` -> ``MavlinkLink`` -> UDP -> ``MavlinkFace`` (ArduSub's MANUAL-mode mixer, or RC
pass-through per thruster) -> the lockstep ``SimVehicle``. On the wrench path the loop's per-thruster
commands travel as the six pilot axes of MANUAL_CONTROL (x forward, y lateral, z throttle, r yaw, s
pitch, t roll) and the face mixes them back; on the pwm path each thruster gets its own channel.
Scored on the simulator's true pose.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from groundstation.core.frames import ssa
from groundstation.logs.csv_recorder import Recorder, read_log
from groundstation.runtime.loop import ControlLoop, LoopConfig
from groundstation.runtime.safety import SafetyConfig
from tests.integration.test_mavlink_loop import LOCKSTEP_TIMEOUT_S, PARAMS, RATE_HZ, factory, lockstep_rig

pytestmark = pytest.mark.slow
TURNS = "paper:45+heading:12=90,27=0"


class PoseTap:
    """The simulator's newest true pose (in lockstep: the pose of the sample being used)."""

    def __init__(self, sim: Any) -> None:
        self.eta: tuple[float, ...] = (math.nan,) * 6
        sim.add_listener(self._on_sample)

    def _on_sample(self, telemetry: Any, truth: Any) -> None:
        self.eta = tuple(float(x) for x in truth.eta)

    def __call__(self, seq: int = -1) -> tuple[float, ...]:
        return self.eta


def _loop(link: Any, tap: PoseTap, rec: Recorder, axes: str, trajectory: str) -> ControlLoop:
    cfg = LoopConfig(
        rate_hz=RATE_HZ,
        lockstep=True,
        controller="rpd",
        controllers=("pd", "rpd"),
        trajectory=trajectory,
        vehicle_id="mav",
        vehicle_name=PARAMS.name,
        axes=axes,
        turn_rate_deg_s=20.0,
        safety=SafetyConfig(stale_after_s=1.0),
        lockstep_timeout_s=LOCKSTEP_TIMEOUT_S,
    )
    loop = ControlLoop(link, PARAMS, factory, cfg, recorder=rec, truth_pose=tap)
    ok, reason = loop.arm_when_ready(10.0)
    assert ok, reason
    return loop


@pytest.mark.parametrize("path", ["wrench", "pwm"])
def test_z_yaw_tracks_the_depth_and_heading_profile_over_mavlink(path: str, tmp_path: Path) -> None:
    log = tmp_path / f"{path}.csv"
    with lockstep_rig(path, "yaw_moment") as (sim, link, _), Recorder(log, PARAMS.n_thrusters) as rec:
        loop = _loop(link, PoseTap(sim), rec, "z,yaw", TURNS)
        summary = loop.run(loop.t_s + 45.0)  # from the arming on
    assert summary.final_state == "ARMED"
    cols = read_log(log)
    armed = np.array([s == "ARMED" for s in cols["state"]])
    f = {
        k: np.array([float(v) for v in cols[k]])[armed]
        for k in ("truth_depth_m", "ref_depth_m", "truth_yaw", "ref_yaw")
    }
    seen = np.isfinite(f["truth_yaw"])  # the tap sees the simulator's samples from its first one on
    assert seen.mean() > 0.99, seen.mean()
    f = {k: v[seen] for k, v in f.items()}
    depth_rmse = float(np.sqrt(np.mean((f["truth_depth_m"] - f["ref_depth_m"]) ** 2)))
    yaw_err = np.array([ssa(e) for e in f["truth_yaw"] - f["ref_yaw"]])
    assert np.max(np.abs(f["ref_yaw"])) == pytest.approx(math.radians(90.0))
    assert depth_rmse < 0.01 and float(np.sqrt(np.mean(yaw_err**2))) < math.radians(3.0), (
        depth_rmse,
        math.degrees(float(np.sqrt(np.mean(yaw_err**2)))),
    )


def test_pilot_input_reaches_the_faces_mixer_on_every_axis(tmp_path: Path) -> None:
    """Depth alone under control; surge, sway and yaw sticks in turn drive the vehicle through
    MANUAL_CONTROL x, y and r and ArduSub's mixer."""
    with (
        lockstep_rig("wrench", "nominal") as (sim, link, _),
        Recorder(tmp_path / "pilot.csv", PARAMS.n_thrusters) as rec,
    ):
        tap = PoseTap(sim)
        loop = _loop(link, tap, rec, "z", "hold:0.3")
        loop.run(loop.t_s + 8.0)
        moved = {}
        for stick in ("surge", "sway", "yaw"):
            before = tap()
            for _ in range(200):  # 2 s of half stick, refreshed inside the dead-man timeout
                ok, reason = loop.handle("pilot", {stick: 0.5}, loop.clock())
                assert ok, reason
                loop.run(loop.t_s + 0.01)
            after = tap()
            rot = -before[5]  # the motion in the body frame the vehicle had when the stick went in
            dx, dy = after[0] - before[0], after[1] - before[1]
            body = (
                math.cos(rot) * dx - math.sin(rot) * dy,
                math.sin(rot) * dx + math.cos(rot) * dy,
                0.0,
                0.0,
                0.0,
                ssa(after[5] - before[5]),
            )
            moved[stick] = body
            loop.run(loop.t_s + 10.0)  # sticks released: the dead-man timeout centres them, drag stops it
        assert loop.safety.state.value == "ARMED"
    assert moved["surge"][0] > 0.1 and abs(moved["surge"][1]) < 0.5 * moved["surge"][0], moved
    assert moved["sway"][1] > 0.05 and abs(moved["sway"][0]) < 0.5 * moved["sway"][1], moved
    assert moved["yaw"][5] > math.radians(10.0), moved
