"""T200-class thruster curve, its inverse, limits and lag (docs/design.md §9)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from groundstation.core.params import ThrusterParams
from groundstation.core.thruster import (
    command_from_thrust,
    thrust_from_command,
    thrust_lag_step,
    thrust_limits,
)

T200 = ThrusterParams(max_forward_n=51.5, max_reverse_n=40.2, deadband=0.0625, time_constant_s=0.07)


def test_full_commands_give_the_asymmetric_saturation_limits() -> None:
    assert thrust_from_command(T200, 1.0) == pytest.approx(51.5)
    assert thrust_from_command(T200, -1.0) == pytest.approx(-40.2)
    assert thrust_from_command(T200, 3.0) == pytest.approx(51.5)  # clamped
    assert thrust_from_command(T200, -7.0) == pytest.approx(-40.2)
    assert thrust_limits(T200) == (-40.2, 51.5)


@pytest.mark.parametrize("command", [0.0, 0.03, -0.0625, 0.0625, -0.01])
def test_commands_inside_the_deadband_give_zero_thrust(command: float) -> None:
    assert thrust_from_command(T200, command) == 0.0


def test_curve_is_quadratic_beyond_the_deadband_and_monotonic() -> None:
    half = 0.0625 + 0.5 * (1 - 0.0625)
    assert thrust_from_command(T200, half) == pytest.approx(51.5 * 0.25)
    assert thrust_from_command(T200, -half) == pytest.approx(-40.2 * 0.25)
    cubic = ThrusterParams(10.0, 10.0, 0.0, 0.0, exponent=3.0)
    assert thrust_from_command(cubic, 0.5) == pytest.approx(1.25)
    commands = np.linspace(-1.0, 1.0, 401)
    thrusts = [thrust_from_command(T200, float(u)) for u in commands]
    assert all(b >= a for a, b in zip(thrusts, thrusts[1:]))


def test_inverse_round_trips_every_reachable_thrust() -> None:
    rng = np.random.default_rng(3)
    for force_n in np.concatenate([rng.uniform(-40.2, 51.5, 500), [1e-9, -1e-9, 51.5, -40.2]]):
        command = command_from_thrust(T200, float(force_n))
        assert -1.0 <= command <= 1.0
        assert abs(command) > T200.deadband
        assert thrust_from_command(T200, command) == pytest.approx(force_n, rel=1e-9, abs=1e-9)


def test_inverse_of_commands_outside_the_deadband_returns_the_command() -> None:
    for command in np.linspace(-1.0, 1.0, 81):
        if abs(command) > T200.deadband:
            force_n = thrust_from_command(T200, float(command))
            assert command_from_thrust(T200, force_n) == pytest.approx(command, abs=1e-12)


def test_inverse_clamps_at_saturation_and_maps_zero_to_zero() -> None:
    assert command_from_thrust(T200, 500.0) == 1.0
    assert command_from_thrust(T200, -500.0) == -1.0
    assert command_from_thrust(T200, 0.0) == 0.0


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_inputs_are_rejected(bad: float) -> None:
    with pytest.raises(ValueError):
        thrust_from_command(T200, bad)
    with pytest.raises(ValueError):
        command_from_thrust(T200, bad)


def test_lag_reaches_63_percent_after_one_time_constant_and_never_overshoots() -> None:
    assert thrust_lag_step(T200, 0.0, 10.0, 0.07) == pytest.approx(10.0 * (1 - math.exp(-1.0)))
    thrust_n = 0.0
    for _ in range(1000):
        thrust_n = thrust_lag_step(T200, thrust_n, 10.0, 0.001)
        assert thrust_n <= 10.0
    assert thrust_n == pytest.approx(10.0, abs=1e-5)
    assert thrust_lag_step(ThrusterParams(1.0, 1.0, 0.0, 0.0), 0.0, 5.0, 0.001) == 5.0


def test_invalid_thruster_parameters_are_refused() -> None:
    with pytest.raises(ValueError):
        ThrusterParams(0.0, 40.0, 0.06, 0.07)
    with pytest.raises(ValueError):
        ThrusterParams(50.0, 40.0, 1.0, 0.07)
    with pytest.raises(ValueError):
        ThrusterParams(50.0, 40.0, 0.06, -1.0)
