"""Trajectories of the shipped simulator for comparing its compiled and pure-Python stepping.

``python -m tests.integration.backend_runs SECONDS`` prints them as JSON (the
test runs it in a subprocess with numba hidden); ``trajectories`` returns them
in this process.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import replace
from pathlib import Path

from groundstation.config.load import load_vehicle
from sim_vehicle.scenario import Scenario, load_scenario
from sim_vehicle.simulation import Simulation

SCENARIOS = sorted(p.stem for p in (Path(__file__).resolve().parents[2] / "config" / "scenarios").glob("*.toml"))
"""Every shipped scenario."""


def early(scenario: Scenario, start_s: float = 2.0, longest_s: float = 3.0) -> Scenario:
    """``scenario`` with its timed disturbances moved to start by ``start_s`` and last at most ``longest_s``."""
    moved = []
    for d in scenario.disturbances:
        if d.start_s > start_s:
            end = d.end_s if not math.isfinite(d.end_s) else start_s + min(longest_s, d.end_s - d.start_s)
            d = replace(d, start_s=start_s, end_s=end)
        moved.append(d)
    return replace(scenario, disturbances=tuple(moved))


def trajectory(vehicle: str, scenario: str, seconds: float, seed: int = 1) -> list[list[float]]:
    """The true 12-state every 50 ms under a fixed open-loop command pattern, from 0.3 m deep.

    The commands are small (|u| <= 0.25) so the vehicle wanders, rolls and pitches a
    little, and the positively buoyant presets reach the surface (the lost-buoyancy path).
    The scenario's timed disturbances act from 2 s (``early``).
    """
    sim = Simulation(load_vehicle(vehicle), early(load_scenario(scenario)), seed)
    sim.reset(depth_m=0.3)
    n = sim.n_thrusters
    out = []
    for k in range(int(round(seconds / 0.01))):
        sim.command(
            [0.15 * math.sin(0.03 * k + 0.9 * i) + 0.1 * math.sin(0.011 * k * (i + 1)) for i in range(n)], armed=True
        )
        sim.run(10)
        if k % 5 == 4:
            eta, nu = sim.plant.state_lists()
            out.append(eta + nu)
    return out


def trajectories(seconds: float) -> dict[str, list[list[float]]]:
    """``trajectory`` of leonard in every shipped scenario, by scenario name."""
    return {name: trajectory("leonard", name, seconds) for name in SCENARIOS}


LOOP_CASES = (
    ("leonard", "disturbed", "rpd", "z", "paper"),
    ("leonard", "nominal", "pd", "z", "paper"),
    ("leonard", "nominal", "pid", "z", "paper"),
    ("leonard", "nominal", "adrc", "z", "paper"),
    ("leonard", "current_station", "rpd", "all", "hold"),
    ("leonard", "disturbed_yaw", "rpd", "z,yaw", "paper+heading:3=90"),
    ("leonard", "disturbed_yaw", "pid", "z,yaw", "paper+heading:3=90"),
    ("bluerov2_heavy", "waves", "rpd", "z,roll,pitch,yaw", "paper"),
    ("leonard", "waves+imu", "rpd_accel", "z", "paper"),
    ("leonard", "waves+imu", "adrc_accel", "z", "paper"),
    ("leonard", "waves+imu", "pid", "z", "paper"),
    ("leonard", "current_station+imu", "rpd_accel", "all", "hold"),
)
"""(vehicle, scenario, controller, axes, trajectory) of the closed-loop runs: every law, both model views
(``+imu``: the scenario with its accelerometer on, the accelerometer-aided observers)."""


def loop_run(
    vehicle: str, scenario: str, controller: str, axes: str, trajectory: str, seconds: float
) -> list[list[float]]:
    """Every ARMED tick of the control loop on the shipped simulator in this process (lockstep, seed 2):
    the thruster commands, the commanded body wrench, the estimate and the true pose."""
    from groundstation.config.gains import controller_factory
    from groundstation.runtime.loop import ControlLoop, LoopConfig
    from sim_vehicle.inproc import InProcessLink

    params = load_vehicle(vehicle)
    make, names = controller_factory(params, vehicle, None)
    name, imu = scenario.removesuffix("+imu"), scenario.endswith("+imu")
    overrides = {"sensors.accelerometer.enabled": True} if imu else None
    link = InProcessLink(params, early(load_scenario(name, overrides)), seed=2)
    rows: list[list[float]] = []

    class Rows:
        def write_tick(self, r) -> None:  # type: ignore[no-untyped-def]
            if r.state == "ARMED":
                rows.append([*r.command.commands, *r.wrench_cmd_body, *r.estimate.eta[2:], *r.truth_pose])

    cfg = LoopConfig(lockstep=True, controller=controller, controllers=names, trajectory=trajectory, axes=axes)
    loop = ControlLoop(link, params, make, cfg, recorder=Rows(), truth_pose=link.truth_pose, clock=link.clock)
    ok, reason = loop.arm_when_ready(10.0)
    if not ok:
        raise RuntimeError(f"{vehicle}/{scenario}/{controller}/{axes}: {reason}")
    loop.run(seconds)
    return rows


def loop_runs(seconds: float) -> dict[str, list[list[float]]]:
    """``loop_run`` of every ``LOOP_CASES`` entry, by "vehicle/scenario/controller/axes"."""
    return {"/".join(case[:4]): loop_run(*case, seconds) for case in LOOP_CASES}


if __name__ == "__main__":
    from groundstation.core import jit

    seconds = float(sys.argv[1])
    out = {"backend": jit.BACKEND, "runs": trajectories(seconds)} if sys.argv[2:] != ["loop"] else {}
    if sys.argv[2:] == ["loop"]:
        out = {"backend": jit.BACKEND, "loops": loop_runs(seconds)}
    print(json.dumps(out))
