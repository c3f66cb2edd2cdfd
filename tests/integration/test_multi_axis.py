"""Multi-axis control against the shipped simulator in lockstep over zenoh.

Every flight is the real control loop (``analysis.runs.fly``, the experiment's) against a
``sim-vehicle --lockstep`` process, scored on the simulator's true pose from
its ``truth`` key as recorded in the run log. Lockstep makes each flight a
function of the seed, so the comparisons below (RPD against PD, z,yaw against
heave alone) hold on a loaded machine too: no wall-clock figure is asserted.
"""

from __future__ import annotations

import math
import uuid
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from groundstation.analysis import runs
from groundstation.analysis.transports import open_case
from groundstation.config.gains import controller_factory
from groundstation.config.load import load_vehicle
from groundstation.core.frames import ssa
from groundstation.logs.csv_recorder import read_log

VEHICLE = "leonard"
PARAMS = load_vehicle(VEHICLE)
RATE_HZ = 100.0
TURNS = "paper:45+heading:12=90,27=0"
"""The paper's depth profile, shortened to 45 s, with a turn to 90 deg and back (20 deg/s peak)."""

Flight = tuple[str, str, str, str, float]
"""(label, controller, axes, trajectory, seconds)."""


def fly(
    tmp_path: Path, scenario: str, flights: Sequence[Flight], seed: int = 3, turn_rate_deg_s: float = 20.0
) -> dict[str, dict[str, np.ndarray]]:
    """Each flight on a lockstep simulator of ``scenario`` over zenoh (reset with ``seed`` before each);
    returns, per label, the ARMED rows of its log as float columns (strings for ``axes``)."""
    batches: list[list[Flight]] = [[]]
    for f in flights:  # one simulator process per batch of distinct controllers (the log is per controller)
        if any(f[1] == g[1] for g in batches[-1]):
            batches.append([])
        batches[-1].append(f)
    out = {}
    for batch in batches:
        specs = [
            runs.RunSpec(
                VEHICLE,
                scenario,
                controller,
                seed,
                rate_hz=RATE_HZ,
                duration_s=seconds,
                axes=axes,
                trajectory=trajectory,
                turn_rate_deg_s=turn_rate_deg_s,
            )
            for _, controller, axes, trajectory, seconds in batch
        ]
        logs = {f[1]: tmp_path / f"{f[0]}.csv" for f in batch}
        for f, result in zip(batch, runs.fly(specs, "zenoh", logs)):
            assert "failed" not in result.metrics, (f[0], result.metrics)
            out[f[0]] = armed(logs[f[1]])
    return out


def armed(log: Path) -> dict[str, np.ndarray]:
    cols = read_log(log)
    keep = np.array([s == "ARMED" for s in cols["state"]])
    return {
        k: (
            np.array(v)[keep]
            if k in ("axes", "event", "state", "controller")
            else np.array([float(x) for x in v])[keep]
        )
        for k, v in cols.items()
    }


def rmse(f: dict[str, np.ndarray], axis: str, after_s: float = 0.0) -> float:
    """RMSE of the true pose against the reference on ``axis`` (angles the short way)."""
    t = f["t_s"] - f["t_s"][0]
    if axis == "z":
        err = f["truth_depth_m"] - f["ref_depth_m"]
    else:
        err = f[f"truth_{axis}"] - f[f"ref_{axis}"]
        if axis in ("roll", "pitch", "yaw"):
            err = np.array([ssa(e) for e in err])
    return float(np.sqrt(np.mean(err[t >= after_s] ** 2)))


def test_z_yaw_tracks_the_depth_and_heading_profile_with_each_controller(tmp_path: Path) -> None:
    runs = fly(tmp_path, "nominal", [(c, c, "z,yaw", TURNS, 45.0) for c in ("pd", "rpd", "pid")])
    for name, f in runs.items():
        assert set(f["axes"]) == {"z,yaw"}
        turned = np.max(np.abs([ssa(y) for y in f["truth_yaw"]]))
        assert turned > math.radians(85.0), (name, math.degrees(turned))  # it did turn to 90 deg
        assert rmse(f, "z") < 0.01 and rmse(f, "yaw") < math.radians(3.0), (name, rmse(f, "z"), rmse(f, "yaw"))


def test_rpd_cancels_a_constant_yaw_moment_and_heading_control_keeps_depth_as_heave_alone(tmp_path: Path) -> None:
    """disturbed_yaw: the paper's heave disturbance plus a 1 N m yaw moment; PD and RPD with the same gains."""
    runs = fly(
        tmp_path,
        "disturbed_yaw",
        [("pd", "pd", "z,yaw", TURNS, 45.0), ("rpd", "rpd", "z,yaw", TURNS, 45.0), ("rpd_z", "rpd", "z", TURNS, 45.0)],
    )
    pd_yaw, rpd_yaw = rmse(runs["pd"], "yaw"), rmse(runs["rpd"], "yaw")
    assert rpd_yaw * 5.0 < pd_yaw, (pd_yaw, rpd_yaw)
    depth_yaw, depth_alone = rmse(runs["rpd"], "z"), rmse(runs["rpd_z"], "z")
    assert abs(depth_yaw - depth_alone) < 0.1 * depth_alone, (depth_yaw, depth_alone)
    assert rmse(runs["rpd_z"], "yaw") > 10.0 * rpd_yaw  # heave alone lets the moment turn the vehicle


def test_attitude_is_held_under_a_centre_of_gravity_shift_rpd_better_than_pd(tmp_path: Path) -> None:
    """cg_shift: a CG 2 mm forward, 1 mm starboard gives the vehicle a pitch and a roll moment."""
    runs = fly(tmp_path, "cg_shift", [(c, c, "z,roll,pitch,yaw", "paper:45", 40.0) for c in ("pd", "rpd")])
    for axis in ("roll", "pitch"):
        pd_err, rpd_err = rmse(runs["pd"], axis, after_s=15.0), rmse(runs["rpd"], axis, after_s=15.0)
        assert rpd_err < 0.5 * pd_err and rpd_err < math.radians(1.0), (axis, pd_err, rpd_err)


STATION_BOUND_M = 0.15
"""Documented bound (docs/guides/multi-axis.md): with ``--axes all`` and the position fix, RPD keeps the vehicle within
0.15 m of its hold point in a steady 0.18 m/s current, once 15 s have passed."""


def test_all_axes_hold_station_in_a_constant_current_with_the_position_fix(tmp_path: Path) -> None:
    f = fly(tmp_path, "current_station", [("rpd", "rpd", "all", "hold", 40.0)])["rpd"]
    t = f["t_s"] - f["t_s"][0]
    late = t >= 15.0
    dist = np.hypot(f["truth_x"] - f["ref_x"], f["truth_y"] - f["ref_y"])
    assert np.max(dist[late]) < STATION_BOUND_M, np.max(dist[late])
    assert np.all(f["ref_x"] == f["ref_x"][0])  # it held the pose it found: the current did not move it
    assert rmse(f, "z", 15.0) < 0.01 and rmse(f, "yaw", 15.0) < math.radians(3.0)


def test_a_heading_reference_across_180_degrees_never_turns_the_long_way(tmp_path: Path) -> None:
    """Turn to 170 deg, then to -170 deg: the short way is +20 deg through 180, not -340 deg through 0."""
    f = fly(tmp_path, "nominal", [("wrap", "rpd", "z,yaw", "hold+heading:2=170,20=-170", 35.0)])["wrap"]
    t = f["t_s"] - f["t_s"][0]
    yaw = np.unwrap(f["yaw_rad"])  # the AHRS heading as recorded, made continuous
    after = t >= 20.0
    assert np.min(yaw[after]) > math.radians(160.0), math.degrees(np.min(yaw[after]))  # never back through 0
    assert np.max(yaw[after]) < math.radians(200.0), math.degrees(np.max(yaw[after]))
    assert abs(math.degrees(ssa(f["yaw_rad"][-1] - math.radians(-170.0)))) < 2.0  # it got to -170 deg
    assert np.max(f["ref_yaw"]) == pytest.approx(math.radians(190.0))  # the reference went +20 deg, continuous


def _loop(run, controller: str, axes: str, trajectory: str, records: list) -> ControlLoop:  # noqa: F821
    from groundstation.runtime.loop import ControlLoop, LoopConfig

    class Sink:
        def write_tick(self, r: object) -> None:
            records.append(r)

    make, names = controller_factory(PARAMS, VEHICLE, None)
    cfg = LoopConfig(
        rate_hz=RATE_HZ, lockstep=True, controller=controller, controllers=names, trajectory=trajectory, axes=axes
    )
    loop = ControlLoop(
        run.link, PARAMS, make, cfg, recorder=Sink(), truth_depth=run.truth_depth, truth_pose=run.truth_pose
    )
    assert loop.expect_lockstep_sample(run.first_seq)
    return loop


def test_all_axes_are_refused_with_the_reason_when_the_telemetry_has_no_position() -> None:
    with open_case("zenoh", VEHICLE, "nominal", f"np{uuid.uuid4().hex[:6]}", 3) as case, case.run(RATE_HZ, 3) as run:
        records: list = []
        loop = _loop(run, "rpd", "all", "hold", records)
        ok, reason = loop.arm_when_ready(2.0)
        assert not ok and "no position fix" in reason and "position source" in reason
        loop.cfg.axes = "z"
        loop.use_axes(("z",))
        ok, reason = loop.arm_when_ready(5.0)
        assert ok, reason
        ok, reason = loop.handle("set_axes", {"axes": "all"}, loop.clock())
        assert not ok and "no position fix" in reason and loop.axes == ("z",)
        loop.run(loop.t_s + 1.0)
        assert loop.safety.state.value == "ARMED"  # the refusal changed nothing


SWITCH_FORCE_BOUND_N = 2.0
SWITCH_MOMENT_BOUND_NM = 0.5
"""Documented bound (docs/guides/multi-axis.md): at an axes or controller switch the delivered earth-frame wrench
steps by less than 2 N on a force axis and 0.5 N m on a moment axis."""


def _earth(r: object) -> np.ndarray:
    from groundstation.core import frames

    eta = r.estimate.eta  # type: ignore[attr-defined]
    att = frames.attitude(eta[3], eta[4], eta[5])
    return np.array(frames.j_inv_t_times(att, r.allocation.achieved_wrench.tolist()))  # type: ignore[attr-defined]


def test_axes_and_controller_switches_mid_run_are_bumpless_on_every_axis() -> None:
    """disturbed_yaw, holding 0.3 m: the observer carries the buoyancy and the yaw moment when the switches come."""
    steps = [
        "set_axes:z,roll,pitch,yaw",
        "set_controller:pd",
        "set_controller:pid",
        "set_axes:z,yaw",
        "set_controller:rpd",
        "set_axes:z",
        "set_axes:z,yaw",
        "set_controller:pd",
        "set_axes:z,roll,pitch,yaw",
        "set_controller:rpd",
    ]
    with (
        open_case("zenoh", VEHICLE, "disturbed_yaw", f"sw{uuid.uuid4().hex[:6]}", 5) as case,
        case.run(RATE_HZ, 5) as run,
    ):
        records: list = []
        loop = _loop(run, "rpd", "z,yaw", "hold:0.3", records)
        assert loop.arm_when_ready(5.0)[0]
        loop.run(loop.t_s + 15.0)
        jumps = []
        for step in steps:
            cmd, _, value = step.partition(":")
            before = _earth(records[-1])
            ok, reason = loop.handle(cmd, {"axes": value} if cmd == "set_axes" else {"name": value}, loop.clock())
            assert ok, (step, reason)
            loop.run(loop.t_s + 0.01)
            jumps.append((step, np.abs(_earth(records[-1]) - before)))
            loop.run(loop.t_s + 4.0)
            assert loop.safety.state.value == "ARMED"
    worst_force = max(j[:3].max() for _, j in jumps)
    worst_moment = max(j[3:].max() for _, j in jumps)
    report = "; ".join(f"{s}: {[round(float(x), 3) for x in j]}" for s, j in jumps)
    assert worst_force < SWITCH_FORCE_BOUND_N and worst_moment < SWITCH_MOMENT_BOUND_NM, report
