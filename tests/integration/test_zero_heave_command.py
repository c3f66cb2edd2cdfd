"""An ARMED tick whose heave command is exactly zero still drives the other axes.

A vehicle trimmed neutral (buoyancy = weight) that sits exactly on its depth set-point
asks for no heave force at all: with exact sensors the PD/RPD/PID heave command is
0.0 to the bit. The loop must still allocate the yaw moment of a heading turn; thrust
is off only when the safety state says so, never because one axis asks for nothing.
Shipped simulator in process (lockstep, simulated time).
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from groundstation.config.gains import controller_factory
from groundstation.config.load import load_vehicle
from groundstation.runtime.loop import ControlLoop, LoopConfig
from sim_vehicle.inproc import InProcessLink
from sim_vehicle.scenario import load_scenario
from tests.integration.loop_helpers import Records

EXACT_SENSORS = {
    "mismatch.net_buoyancy_delta_n": 0.0,
    "sensors.depth.noise_m": 0.0,
    "sensors.depth.resolution_pa": 0.0,
    "sensors.attitude.noise_rad": 0.0,
    "sensors.attitude.rate_noise_rad_s": 0.0,
    "sensors.attitude.gyro_bias_rad_s": 0.0,
}
"""The nominal scenario with no net buoyancy error and sensors that read the truth exactly."""


@pytest.mark.parametrize("controller", ["pd", "rpd", "pid"])
def test_a_heading_turn_is_flown_while_the_heave_command_is_exactly_zero(controller: str) -> None:
    leonard = load_vehicle("leonard")
    neutral = dataclasses.replace(leonard, buoyancy_n=leonard.weight_n)
    make, names = controller_factory(neutral, "leonard", None)
    link = InProcessLink(neutral, load_scenario("nominal", EXACT_SENSORS), seed=1)
    link.reset(depth_m=0.3)
    records = Records()
    cfg = LoopConfig(
        lockstep=True, controller=controller, controllers=names, trajectory="hold+heading:0.5=90", axes="z,yaw"
    )
    loop = ControlLoop(link, neutral, make, cfg, recorder=records, truth_pose=link.truth_pose, clock=link.clock)
    ok, reason = loop.arm_when_ready(10.0)
    assert ok, reason
    loop.run(8.0)
    armed = records.armed()
    assert len(armed) > 700
    zero_heave = [r for r in armed if r.heave.command == 0.0 and r.control.axis("yaw").command != 0.0]
    assert zero_heave, "the run must contain ARMED ticks with an exactly zero heave command and a yaw moment"
    assert all(r.allocation is not None and r.command.armed for r in armed)  # thrust on at every ARMED tick
    for r in zero_heave:
        assert r.allocation.achieved_wrench[5] == pytest.approx(r.control.wrench_body[5], rel=1e-9, abs=1e-12)
    last = armed[-1]
    yaw_ref_deg, yaw_deg = math.degrees(last.reference.pose[5]), math.degrees(last.truth_pose[5])
    assert yaw_ref_deg > 30.0 and abs(yaw_deg - yaw_ref_deg) < 2.0  # the vehicle turns with its set-point
    assert abs(last.truth_pose[2] - 0.3) < 0.01  # and kept its depth
