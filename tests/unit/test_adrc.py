"""ADRC (AC_ADRC's structure, heave): observer convergence, law, bumpless engagement, applied-force
feedback, fal, gains through the registry and the shipped gains files."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from groundstation.config.gains import controller_factory, gains_path_for, load_gains
from groundstation.config.load import load_vehicle
from groundstation.control import registry
from groundstation.control.interface import PoseMeasurement, heave_wrench
from groundstation.control.laws.adrc import AdrcController, AdrcGains, adrc_defaults, fal
from groundstation.control.schema import GainsError
from groundstation.core.model import heave_acceleration, heave_params
from groundstation.core.types import DepthReference, PoseReference

PARAMS = load_vehicle("leonard")
HP = heave_params(PARAMS)
DT = 0.01


def _fly(
    ctrl: AdrcController, true_hp, seconds: float, target_m: float = 0.2, external_n: float = 0.0, delivered=lambda f: f
):
    """Close the loop on the exact heave model with the TRUE parameters (RK-free: fine Euler substeps)."""
    z = w = 0.0
    ref = PoseReference.heave(DepthReference(target_m, 0.0, 0.0))
    ctrl.reset(PoseMeasurement.heave(z, w), None)
    out = None
    for _ in range(int(seconds / DT)):
        out = ctrl.step(PoseMeasurement.heave(z, w), ref, DT)
        force = delivered(out.heave.command)
        ctrl.notify_applied(heave_wrench(force, 0.0, 0.0), force != out.heave.command)
        for _ in range(10):
            a = heave_acceleration(true_hp, w, force, external_n)
            z, w = z + DT / 10 * w, w + DT / 10 * a
    return z, w, out


def test_the_observer_finds_an_unmodelled_buoyancy_and_the_loop_removes_its_offset() -> None:
    true_hp = replace(HP, restoring_n=HP.restoring_n + 3.5, linear_damping_n_s_m=1.9 * HP.linear_damping_n_s_m)
    ctrl = registry.make_controller("adrc", PARAMS)
    z, w, out = _fly(ctrl, true_hp, 30.0)
    # f = (the true acceleration) - (what the model knows): here -3.5 N / m_z at rest (floats up)
    assert out.heave.disturbance_est == pytest.approx(-3.5 / HP.mass_kg, rel=0.02)
    assert out.heave.disturbance_term == pytest.approx(3.5, rel=0.02)
    assert abs(z - 0.2) < 1e-4 and abs(w) < 1e-4


def test_without_an_observer_the_same_pd_keeps_the_offset() -> None:
    true_hp = replace(HP, restoring_n=HP.restoring_n + 3.5)
    z_pd, _, _ = _fly_pd(true_hp)
    z_adrc, _, _ = _fly(registry.make_controller("adrc", PARAMS), true_hp, 30.0)
    assert abs(z_pd - 0.2) > 0.04  # 3.5 N / Kp 66.8 N/m = 52 mm
    assert abs(z_adrc - 0.2) < 1e-3


def _fly_pd(true_hp):
    ctrl = registry.make_controller("pd", PARAMS)
    z = w = 0.0
    ref = PoseReference.heave(DepthReference(0.2, 0.0, 0.0))
    for _ in range(3000):
        f = ctrl.step(PoseMeasurement.heave(z, w), ref, DT).heave.command
        for _ in range(10):
            z, w = z + DT / 10 * w, w + DT / 10 * heave_acceleration(true_hp, w, f)
    return z, w, None


def test_classic_total_disturbance_adrc_also_converges_without_the_model_terms() -> None:
    g = replace(adrc_defaults(PARAMS), model_terms=False)
    ctrl = AdrcController(HP, g)
    z, w, out = _fly(ctrl, HP, 30.0)
    # with no model terms the observer carries the whole restoring force and damping
    assert out.heave.feedforward == 0.0
    assert out.heave.disturbance_est == pytest.approx(-HP.restoring_n / HP.mass_kg, rel=0.02)
    assert abs(z - 0.2) < 1e-3


def test_feedback_on_the_estimate_and_on_the_observer_both_track() -> None:
    for feedback in ("eso", "estimator"):
        ctrl = AdrcController(HP, replace(adrc_defaults(PARAMS), feedback=feedback))
        z, _, out = _fly(ctrl, HP, 25.0, external_n=2.0)
        assert abs(z - 0.2) < 1e-3, feedback
        assert out.heave.disturbance_est == pytest.approx(2.0 / HP.mass_kg, rel=0.05), feedback


def test_the_observer_learns_from_the_delivered_force_not_the_commanded_one() -> None:
    """Saturation: the thrusters give at most 8 N; AC_ADRC feeds back its limited output the same way."""
    true_hp = replace(HP, restoring_n=HP.restoring_n + 3.0)
    limit = 8.0
    ctrl = registry.make_controller("adrc", PARAMS)
    z, _, out = _fly(ctrl, true_hp, 40.0, delivered=lambda f: max(-limit, min(limit, f)))
    assert out.heave.disturbance_est == pytest.approx(-3.0 / HP.mass_kg, rel=0.05)  # no wind-up of z3
    assert abs(z - 0.2) < 1e-3


def test_bumpless_engagement_starts_at_the_applied_force() -> None:
    ctrl = registry.make_controller("adrc", PARAMS)
    meas = PoseMeasurement.heave(0.25, 0.01)
    ref = PoseReference.heave(DepthReference(0.2, 0.0, 0.0))
    ctrl.reset(meas, heave_wrench(-7.5, 0.0, 0.0))
    assert ctrl.step(meas, ref, DT).heave.command == pytest.approx(-7.5, abs=1e-9)
    fresh = registry.make_controller("adrc", PARAMS)
    fresh.reset(meas, None)
    assert fresh.step(meas, ref, DT).heave.disturbance_est == 0.0


def test_a_non_finite_measurement_is_rejected_and_the_last_output_repeated() -> None:
    ctrl = registry.make_controller("adrc", PARAMS)
    ref = PoseReference.heave(DepthReference(0.2, 0.0, 0.0))
    good = ctrl.step(PoseMeasurement.heave(0.1, 0.0), ref, DT)
    again = ctrl.step(PoseMeasurement.heave(math.nan, 0.0), ref, DT)
    assert ctrl.rejected == 1 and again is good


def test_fal_is_linear_within_delta_and_a_power_law_beyond() -> None:
    assert fal(0.3, 0.5, 1.0) == pytest.approx(0.3)
    assert fal(-0.3, 0.25, 1.0) == pytest.approx(-0.3)
    assert fal(0.004, 0.5, 0.01) == pytest.approx(0.004 / 0.1)
    assert fal(4.0, 0.5, 1.0) == pytest.approx(2.0)
    assert fal(-16.0, 0.25, 1.0) == pytest.approx(-2.0)
    # continuous at the edge of the linear zone
    assert fal(0.01, 0.5, 0.01) == pytest.approx(fal(0.0100001, 0.5, 0.01), rel=1e-4)


def test_the_registry_declares_adrc_with_its_schema_and_the_tui_cycle_includes_it() -> None:
    assert "adrc" in registry.names()
    spec = registry.spec("adrc")
    assert {"kp_n_m", "kd_n_s_m", "wo_rad_s", "b0_scale", "delta_m", "feedback", "model_terms"} <= {
        g.name for g in spec.gains
    }
    ctrl = spec.make(PARAMS, {"wo_rad_s": 9.0})
    assert ctrl.gains()["wo_rad_s"] == 9.0 and ctrl.name == "adrc"
    with pytest.raises(GainsError, match="wo_rad_s"):
        spec.make(PARAMS, {"wo_rad_s": 0.0})
    with pytest.raises(GainsError, match="feedback"):
        spec.make(PARAMS, {"feedback": "imu"})
    assert "| adrc | `wo_rad_s` |" in registry.gains_table(PARAMS)


@pytest.mark.parametrize("vehicle", ["leonard", "bluerov2", "bluerov2_heavy"])
def test_the_shipped_gains_files_hold_the_adrc_defaults(vehicle: str) -> None:
    params = load_vehicle(vehicle)
    loaded = load_gains(params, gains_path_for(vehicle))["adrc"].as_dict()
    defaults = adrc_defaults(params).as_dict()
    for key, value in defaults.items():
        if isinstance(value, float):
            assert loaded[key] == pytest.approx(value, rel=1e-3), key
        else:
            assert loaded[key] == value, key
    make, names = controller_factory(params, vehicle, None)
    assert "adrc" in names and make("adrc", {"b0_scale": 1.2}).gains()["b0_scale"] == 1.2


def test_gains_records_check_themselves() -> None:
    with pytest.raises(GainsError, match="b0_scale"):
        AdrcGains(adrc_defaults(PARAMS).pd, 6.0, b0_scale=-1.0)
