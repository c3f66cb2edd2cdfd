"""Closed loop in one process: the real ControlLoop on the shipped simulator (``InProcessLink``).

The plant is ``sim_vehicle``'s (6-DOF RK4 on the shared model with the true
parameters, T200 curve and lag, sensors with noise, latency and quantisation)
in the shipped scenarios: nominal (modest model mismatch) and disturbed
(+100 % net buoyancy, +90 % heave damping, plant only); the controllers keep
the nominal parameters and the shipped gains. Everything runs in simulated
time, so these are exact, repeatable numbers, the same as the experiment's
over zenoh (docs/research/table-1.md):

    RMSE of the true depth, m    nominal PD / RPD / PID      disturbed PD / RPD / PID
    leonard                      0.0074 / 0.00056 / 0.0032   0.0593 / 0.0034 / 0.0061
    bluerov2                     0.0184 / 0.00087 / 0.0037   0.1100 / 0.0043 / 0.0071
    bluerov2_heavy               0.0150 / 0.00080 / 0.0027   0.0144 / 0.0020 / 0.0049
"""

from __future__ import annotations

import numpy as np
import pytest

from groundstation.config.load import load_vehicle
from groundstation.control import allocation
from groundstation.control.interface import PoseMeasurement
from groundstation.control.laws.law_controllers import make_six_dof_controller
from groundstation.core import frames
from groundstation.core.types import PoseReference
from sim_vehicle.plant import Plant
from sim_vehicle.scenario import Disturbance, Scenario
from tests.integration.loop_helpers import inproc_loop, truth_rmse_m

PRESETS = ("leonard", "bluerov2", "bluerov2_heavy")
PAPER_RPD_DISTURBED_M = 0.0047
"""The paper's Table I: RPD on the real robot in the disturbed case."""


@pytest.fixture(scope="module", params=PRESETS)
def rmse(request: pytest.FixtureRequest) -> dict[tuple[str, str], float]:
    out = {}
    for kind in ("pd", "rpd", "pid"):
        for case in ("nominal", "disturbed"):
            loop, _, records = inproc_loop(request.param, case, kind, seed=1)
            summary = loop.run(70.0)
            assert summary.final_state == "ARMED" and loop.failsafe_count == 0, loop.safety.reason
            out[kind, case] = truth_rmse_m(records.armed())
    return out


def test_every_controller_tracks_the_paper_profile_on_the_nominal_plant(rmse: dict[tuple[str, str], float]) -> None:
    assert rmse["rpd", "nominal"] < 1.0e-3
    assert rmse["pid", "nominal"] < 5.0e-3
    assert rmse["pd", "nominal"] < 0.025  # no integral action: the model mismatch leaves an offset


def test_rpd_is_at_least_5x_better_than_pd_when_disturbed(rmse: dict[tuple[str, str], float]) -> None:
    assert rmse["rpd", "disturbed"] < PAPER_RPD_DISTURBED_M
    assert rmse["pd", "disturbed"] > 5.0 * rmse["rpd", "disturbed"]
    assert rmse["rpd", "disturbed"] < rmse["pid", "disturbed"] < rmse["pd", "disturbed"]


def test_the_same_seed_flies_the_same_run_and_another_seed_another() -> None:
    def run(seed: int) -> list[float]:
        loop, _, records = inproc_loop("leonard", "disturbed", "rpd", seed=seed)
        loop.run(5.0)
        return [r.heave_force_cmd_n for r in records.rows]

    assert run(3) == run(3) != run(4)


def test_six_dof_rpd_holds_pose_against_buoyancy_and_a_current_force() -> None:
    """The shipped plant (all six axes, thruster lag), all axes under the 6-DOF law, leonard."""
    nominal = load_vehicle("leonard")
    push = Disturbance("force_step", wrench=(4.0, -3.0, 0.0, 0.0, 0.0, 0.5), frame="body")
    floaters = Disturbance("buoyancy", net_buoyancy_gain=1.0)
    hold = (0.0, 0.0, 0.3, 0.0, 0.0, 0.2)

    def run(kind: str) -> float:
        plant = Plant(nominal, Scenario(disturbances=(push, floaters)), physics_dt_s=0.001)
        plant.reset(eta=hold)
        ctrl = make_six_dof_controller(nominal, kind, axes="all")  # type: ignore[arg-type]
        alloc = allocation.make_allocator(nominal)
        ref = PoseReference.hold(hold)
        errs = []
        for k in range(1500):
            eta, nu = plant.state_lists()
            meas = PoseMeasurement(tuple(eta), tuple(frames.kinematics(eta, nu)[0]))
            if k == 0:
                ctrl.reset(meas)
            res = allocation.allocate(alloc, ctrl.step(meas, ref, 0.01).wrench_body)
            ctrl.notify_applied(tuple(res.achieved_wrench.tolist()), res.saturated)
            plant.set_commands(res.commands)
            plant.advance(0.01)
            if k * 0.01 > 10.0:
                errs.append(np.linalg.norm(np.array(plant.state_lists()[0][:3]) - hold[:3]))
        return float(np.sqrt(np.mean(np.square(errs))))

    pd_err, rpd_err = run("pd"), run("rpd")
    assert pd_err > 0.05 and rpd_err < 0.1 * pd_err
