"""The accelerometer-aided observers on the shipped simulator, in process (docs/design.md §15).

Same seed, same simulator: with the accelerometer off the aided options fly exactly as the
observers alone (to 1e-9); with it on (its datasheet noise, its bias) the aided RPD tracks the waves
better than the paper's SM-ESO, and ArduSub's PID closes its acceleration loop on it.
"""

from __future__ import annotations

import pytest

from groundstation.analysis.runs import RunSpec, fly_inproc

ON = (("sensors.accelerometer.enabled", True),)


def rmse(controller: str, case: str, overrides: tuple = (), gains: dict | None = None) -> float:
    spec = RunSpec("leonard", case, controller, 1, gains=gains or {}, overrides=overrides, duration_s=40.0)
    return float(fly_inproc(spec).metrics["rmse_z_m"])


@pytest.mark.parametrize(("plain", "aided"), [("rpd", "rpd_accel"), ("adrc", "adrc_accel")])
def test_without_an_accelerometer_the_aided_observer_flies_as_the_observer_alone(plain: str, aided: str) -> None:
    assert rmse(aided, "waves") == pytest.approx(rmse(plain, "waves"), rel=1e-9, abs=0.0)


def test_with_the_accelerometer_the_aided_rpd_rejects_the_waves_better() -> None:
    paper, aided = rmse("rpd", "waves", ON), rmse("rpd_accel", "waves", ON)
    assert aided < 0.9 * paper


def test_the_pid_closes_its_acceleration_loop_on_the_accelerometer_when_there_is_one() -> None:
    stand_in = {"imu_accel": 0.0}
    assert rmse("pid", "waves", ON) != rmse("pid", "waves", ON, stand_in)
    assert rmse("pid", "waves") == pytest.approx(rmse("pid", "waves", (), stand_in), rel=1e-9, abs=0.0)
