"""The compiled RK4 (sim_vehicle.compiled_rk4) against the interpreted plant path: same physics to rounding."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from groundstation.config.load import load_vehicle
from groundstation.core import frames
from groundstation.tools.classes import shipped_scenarios
from sim_vehicle import compiled_rk4
from sim_vehicle.plant import Plant
from sim_vehicle.scenario import Disturbance, Scenario, load_scenario

pytestmark = pytest.mark.skipif(not compiled_rk4.ENABLED, reason="numba not importable (or RPD_SIM_KERNEL=python)")


def _fly(plant: Plant, seconds: float, commands: list[list[float]]) -> list[list[float]]:
    """Change the commands every 50 ms (cycling ``commands``) and record the state each time."""
    states = []
    steps = int(round(0.05 / plant.dt_s))
    for k in range(int(round(seconds / 0.05))):
        plant.set_commands(commands[k % len(commands)])
        plant.run(steps)
        eta, nu = plant.state_lists()
        states.append(eta + nu + list(plant.external_wrench_body))
    return states


def _both(make: object, seconds: float, commands: list[list[float]]) -> tuple[np.ndarray, np.ndarray]:
    out = []
    for compiled in (True, False):
        plant = make()  # type: ignore[operator]
        plant.use_compiled = compiled
        out.append(np.array(_fly(plant, seconds, commands)))
    return out[0], out[1]


def _commands(n: int, seed: int) -> list[list[float]]:
    rng = np.random.default_rng(seed)
    return rng.uniform(-0.6, 0.6, (40, n)).tolist()


@pytest.mark.parametrize("case", shipped_scenarios())
def test_every_shipped_scenario_steps_the_same_compiled_and_interpreted(case: str) -> None:
    params = load_vehicle("leonard")
    scenario = load_scenario(case)
    true = scenario.true_params(params)
    # from just above the surface (the lost-buoyancy term), through the scenario's first 12 s
    fast, slow = _both(lambda: Plant(true, scenario, seed=3, initial_depth_m=-0.01), 12.0,
                       _commands(params.n_thrusters, 7))
    assert np.max(np.abs(fast - slow)) < 1e-9
    assert np.max(np.ptp(fast[:, :12], axis=0)) > 0.01  # it really moved


def test_an_off_centre_cg_with_a_current_and_a_gauss_markov_wrench_match() -> None:
    params = load_vehicle("bluerov2_heavy")
    scenario = Scenario(disturbances=(
        Disturbance(kind="current", velocity_m_s=(0.2, -0.1, 0.05), gm_sigma_m_s=(0.05, 0.05, 0.02), gm_tau_s=5.0),
        Disturbance(kind="force_gm", wrench=(0.0, 0.0, 2.0, 0.0, 0.0, 0.3), gm_sigma=(1.0, 1.0, 1.0, 0.1, 0.1, 0.1),
                    gm_tau_s=2.0, frame="earth"),
        Disturbance(kind="force_sines", start_s=1.0, frame="body"),
    ))
    true = scenario.true_params(params)
    true = dataclasses.replace(true, cog_m=np.array([0.01, -0.005, 0.02]))  # M no longer diagonal
    fast, slow = _both(lambda: Plant(true, scenario, seed=11, initial_depth_m=1.0), 8.0,
                       _commands(params.n_thrusters, 5))
    assert np.max(np.abs(fast - slow)) < 1e-9
    assert np.max(np.abs(fast[:, 3:6])) > 1e-3  # the attitude moved: rotations matter


def test_the_singular_pitch_is_refused_in_the_compiled_path_too() -> None:
    params = load_vehicle("leonard")
    plant = Plant(params, initial_depth_m=2.0)
    plant.use_compiled = True
    plant.reset(eta=[0.0, 0.0, 2.0, 0.0, math.pi / 2 - 2e-7, 0.0], nu=[0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    with pytest.raises(frames.SingularAttitudeError):
        plant.run(5)
