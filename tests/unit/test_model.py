"""The 6-DOF model (paper eqs. 1-3): oracle data, structural properties, heave fast path."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from groundstation.core import frames, model, model_earth
from groundstation.core.params import ThrusterParams, VehicleParams, with_disturbance

REFERENCE = Path(__file__).resolve().parents[1] / "data" / "model-reference.json"
"""The reference states of docs/design.md §12, kept in the repository."""
RNG_SEED = 7


def _reference() -> dict[str, Any]:
    return json.loads(REFERENCE.read_text())


def params_from_reference(ref: dict[str, Any]) -> VehicleParams:
    """VehicleParams straight from the oracle file's own parameter block."""
    p = ref["parameters"]
    return VehicleParams(
        name="reference",
        mass_kg=p["m_kg"],
        weight_n=p["W_N"],
        buoyancy_n=p["B_N"],
        inertia_kg_m2=np.diag(p["inertia_kg_m2"]),
        cog_m=p["r_g_m"],
        cob_m=p["r_b_m"],
        added_mass=p["added_mass_diag"],
        linear_damping=p["linear_damping_diag"],
        quadratic_damping=p["quadratic_damping_diag"],
        allocation=np.vstack([np.zeros((2, 2)), [[1.0, 1.0]], np.zeros((3, 2))]),
        thruster=ThrusterParams(51.0, 40.0, 0.0625, 0.07),
    )


@pytest.fixture(scope="module")
def ref() -> dict[str, Any]:
    return _reference()


@pytest.fixture(scope="module")
def vehicle(ref: dict[str, Any]) -> VehicleParams:
    return params_from_reference(ref)


@pytest.fixture
def offset_vehicle(vehicle: VehicleParams) -> VehicleParams:
    """A vehicle with an off-centre CG and a full inertia tensor, to exercise every term."""
    inertia = np.array([[0.3, 0.01, -0.02], [0.01, 0.25, 0.015], [-0.02, 0.015, 0.4]])
    from dataclasses import replace

    return replace(vehicle, cog_m=[0.01, -0.02, 0.03], cob_m=[0.005, 0.01, -0.02], inertia_kg_m2=inertia)


def _random_state(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    eta = rng.uniform(-3.0, 3.0, 6)
    eta[3:] = rng.uniform(-1.3, 1.3, 3)
    return eta, rng.uniform(-1.0, 1.0, 6)


ORACLE_KEYS = ("eta_dot_equals_J_times_nu", "C_RB_times_nu", "C_A_times_nu", "D_times_nu", "g_body_frame")


def _model_products(p: VehicleParams, eta: np.ndarray, nu: np.ndarray) -> dict[str, np.ndarray]:
    return {
        "eta_dot_equals_J_times_nu": frames.jacobian(eta) @ nu,
        "C_RB_times_nu": model.coriolis_rigid_body(p, nu) @ nu,
        "C_A_times_nu": model.coriolis_added_mass(p, nu) @ nu,
        "D_times_nu": model.damping(p, nu) @ nu,
        "g_body_frame": model.restoring(p, eta),
    }


def test_reproduces_the_independent_oracle_on_all_forty_states(ref: dict[str, Any], vehicle: VehicleParams) -> None:
    assert len(ref["cases"]) == 40
    for case in ref["cases"]:
        got = _model_products(vehicle, np.array(case["eta"]), np.array(case["nu"]))
        for key in ORACLE_KEYS:
            np.testing.assert_allclose(got[key], case[key], rtol=0, atol=1e-9, err_msg=key)


def test_mass_matrix_is_symmetric_positive_definite(vehicle: VehicleParams, offset_vehicle: VehicleParams) -> None:
    for p in (vehicle, offset_vehicle):
        mass = model.mass_matrix(p)
        np.testing.assert_allclose(mass, mass.T, atol=1e-15)
        assert np.all(np.linalg.eigvalsh(mass) > 0.0)
    assert model.mass_matrix(vehicle)[2, 2] == pytest.approx(13.5 + 18.6863)


def test_coriolis_does_no_work(vehicle: VehicleParams, offset_vehicle: VehicleParams) -> None:
    rng = np.random.default_rng(RNG_SEED)
    for p in (vehicle, offset_vehicle):
        for _ in range(50):
            nu = rng.uniform(-2.0, 2.0, 6)
            for c in (model.coriolis_rigid_body(p, nu), model.coriolis_added_mass(p, nu)):
                assert nu @ c @ nu == pytest.approx(0.0, abs=1e-12)
                np.testing.assert_allclose(c, -c.T, atol=1e-15)
            np.testing.assert_allclose(
                model.coriolis(p, nu), model.coriolis_rigid_body(p, nu) + model.coriolis_added_mass(p, nu)
            )


def test_damping_is_positive_and_dissipative(vehicle: VehicleParams) -> None:
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(50):
        nu = rng.uniform(-2.0, 2.0, 6)
        assert nu @ model.damping(vehicle, nu) @ nu >= 0.0


def test_restoring_heave_entry_is_buoyancy_minus_weight_when_level(vehicle: VehicleParams) -> None:
    g = model.restoring(vehicle, [0.0, 0.0, 1.0, 0.0, 0.0, 0.3])
    assert g[2] == pytest.approx(vehicle.buoyancy_n - vehicle.weight_n)
    assert g[2] < 0.0  # this vehicle is heavy: g on the LHS, so weight pushes +z (down)
    np.testing.assert_allclose(g[[0, 1, 3, 4, 5]], 0.0, atol=1e-15)


def test_body_acceleration_solves_the_equation_of_motion(vehicle: VehicleParams, offset_vehicle: VehicleParams) -> None:
    rng = np.random.default_rng(RNG_SEED)
    for p in (vehicle, offset_vehicle):
        for _ in range(40):
            eta, nu = _random_state(rng)
            tau, ext = rng.uniform(-50.0, 50.0, 6), rng.uniform(-5.0, 5.0, 6)
            nu_dot = model.body_acceleration(p, eta, nu, tau, ext)
            lhs = (
                model.mass_matrix(p) @ nu_dot
                + model.coriolis(p, nu) @ nu
                + model.damping(p, nu) @ nu
                + model.restoring(p, eta)
            )
            np.testing.assert_allclose(lhs, tau + ext, atol=1e-9)
            no_ext = model.body_acceleration(p, eta, nu, tau)
            np.testing.assert_allclose(no_ext, model.body_acceleration(p, eta, nu, tau, np.zeros(6)))


def test_disturbed_parameters_change_only_the_true_plant(vehicle: VehicleParams) -> None:
    true_p = with_disturbance(vehicle, vehicle.net_buoyancy_n, [1, 1, 1.9, 1, 1, 1])
    assert true_p.net_buoyancy_n == pytest.approx(2 * vehicle.net_buoyancy_n)
    assert true_p.linear_damping[2] == pytest.approx(1.9 * vehicle.linear_damping[2])
    assert true_p.quadratic_damping[2] == pytest.approx(1.9 * vehicle.quadratic_damping[2])
    assert vehicle.quadratic_damping[2] == 190.0  # the nominal record is untouched
    nu = np.array([0.0, 0.0, 0.4, 0.0, 0.0, 0.0])
    eta = np.zeros(6)
    a_nom = model.body_acceleration(vehicle, eta, nu, np.zeros(6))
    a_true = model.body_acceleration(true_p, eta, nu, np.zeros(6))
    assert a_true[2] < a_nom[2]  # more drag and more lift


def test_earth_frame_terms_match_the_definitions_of_eq_2(vehicle: VehicleParams) -> None:
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(20):
        eta, nu = _random_state(rng)
        t = model_earth.earth_frame_terms(vehicle, eta, nu)
        j_inv = np.linalg.inv(frames.jacobian(eta))
        np.testing.assert_allclose(t.jacobian_inverse, j_inv, atol=1e-9)
        np.testing.assert_allclose(t.mass, j_inv.T @ model.mass_matrix(vehicle) @ j_inv, atol=1e-9)
        np.testing.assert_allclose(t.restoring, j_inv.T @ model.restoring(vehicle, eta), atol=1e-9)
        np.testing.assert_allclose(t.damping, j_inv.T @ model.damping(vehicle, nu) @ j_inv, atol=1e-9)


def test_earth_frame_equation_is_the_body_equation_transformed(vehicle: VehicleParams) -> None:
    """M_eta eta_dd + (C_eta + D_eta) eta_dot + g_eta == J^-T tau, with eta_dd = J nu_dot + J_dot nu."""
    rng = np.random.default_rng(RNG_SEED + 1)
    for _ in range(20):
        eta, nu = _random_state(rng)
        tau = rng.uniform(-30.0, 30.0, 6)
        t = model_earth.earth_frame_terms(vehicle, eta, nu)
        nu_dot = model.body_acceleration(vehicle, eta, nu, tau)
        eta_dot = t.jacobian @ nu
        eta_dd = t.jacobian @ nu_dot + frames.jacobian_derivative(eta, nu) @ nu
        lhs = t.mass @ eta_dd + (t.coriolis + t.damping) @ eta_dot + t.restoring
        np.testing.assert_allclose(lhs, t.jacobian_inverse.T @ tau, atol=1e-8)


def test_earth_frame_mass_derivative_minus_twice_coriolis_is_skew(
    vehicle: VehicleParams, offset_vehicle: VehicleParams
) -> None:
    rng = np.random.default_rng(RNG_SEED + 2)
    h = 1e-6
    for p in (vehicle, offset_vehicle):
        for _ in range(20):
            eta, nu = _random_state(rng)
            eta_dot = frames.jacobian(eta) @ nu
            m_plus = model_earth.earth_frame_terms(p, eta + h * eta_dot, nu).mass
            m_minus = model_earth.earth_frame_terms(p, eta - h * eta_dot, nu).mass
            n_mat = (m_plus - m_minus) / (2 * h) - 2.0 * model_earth.earth_frame_terms(p, eta, nu).coriolis
            scale = max(1.0, float(np.max(np.abs(n_mat))))
            np.testing.assert_allclose(n_mat + n_mat.T, 0.0, atol=1e-5 * scale)


def test_earth_frame_terms_refuse_the_singular_attitude(vehicle: VehicleParams) -> None:
    with pytest.raises(frames.SingularAttitudeError):
        model_earth.earth_frame_terms(vehicle, [0, 0, 1, 0, math.pi / 2, 0], np.zeros(6))


def test_heave_parameters_reduce_the_six_dof_model(vehicle: VehicleParams) -> None:
    hp = model.heave_params(vehicle)
    assert hp.mass_kg == pytest.approx(13.5 + 18.6863)
    assert hp.linear_damping_n_s_m == 33.0
    assert hp.quadratic_damping_n_s2_m2 == 190.0
    assert hp.restoring_n == pytest.approx(131.454 - 132.435)  # B - W: heavy vehicle, g_z < 0


@pytest.mark.parametrize("name", ["nominal", "disturbed"])
def test_heave_path_equals_six_dof_path_on_heave_only_states(vehicle: VehicleParams, name: str) -> None:
    p = vehicle if name == "nominal" else with_disturbance(vehicle, 5.0, [1, 1, 1.9, 1, 1, 1])
    hp = model.heave_params(p)
    rng = np.random.default_rng(RNG_SEED + 3)
    for _ in range(100):
        depth_m, w_m_s = rng.uniform(0.0, 5.0), rng.uniform(-1.5, 1.5)
        force_n, ext_n = rng.uniform(-80.0, 80.0), rng.uniform(-10.0, 10.0)
        eta = np.array([0.0, 0.0, depth_m, 0.0, 0.0, 0.0])
        nu = np.array([0.0, 0.0, w_m_s, 0.0, 0.0, 0.0])
        full = model.body_acceleration(p, eta, nu, [0, 0, force_n, 0, 0, 0], [0, 0, ext_n, 0, 0, 0])
        fast = model.heave_acceleration(hp, w_m_s, force_n, ext_n)
        assert fast == pytest.approx(full[2], rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(full[[0, 1, 3, 4, 5]], 0.0, atol=1e-12)
        drag = model.heave_damping_force_n(hp, w_m_s)
        assert drag == pytest.approx((model.damping(p, nu) @ nu)[2])


def test_neutral_heavy_vehicle_sinks_and_buoyant_vehicle_rises(vehicle: VehicleParams) -> None:
    hp = model.heave_params(vehicle)
    assert model.heave_acceleration(hp, 0.0, 0.0) > 0.0  # heavy: accelerates down (+z)
    floaty = model.heave_params(with_disturbance(vehicle, buoyancy_delta_n=10.0))
    assert model.heave_acceleration(floaty, 0.0, 0.0) < 0.0
    assert model.heave_damping_force_n(hp, 0.5) > 0.0 > model.heave_damping_force_n(hp, -0.5)


def test_parameter_arrays_are_read_only(vehicle: VehicleParams) -> None:
    for arr in (vehicle.added_mass, vehicle.allocation, vehicle.inertia_kg_m2, model.mass_matrix(vehicle)):
        with pytest.raises(ValueError):
            arr[0] = 1.0


# ---------------------------------------------------------------- diagonal-M fast path


def _matrix_acceleration(p: VehicleParams, eta: np.ndarray, nu: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """M^-1 (tau - C nu - D nu - g) from the matrix functions (the readable reference)."""
    rhs = tau - model.coriolis(p, nu) @ nu - model.damping(p, nu) @ nu - model.restoring(p, eta)
    return np.linalg.solve(model.mass_matrix(p), rhs)


@pytest.fixture
def off_axis_cb_vehicle(vehicle: VehicleParams) -> VehicleParams:
    """CG at the origin (M stays diagonal) but the CB off the body z axis: every gvect term."""
    from dataclasses import replace

    return replace(vehicle, cob_m=[0.01, -0.015, -0.02])


def test_diagonal_kernel_is_used_only_for_a_diagonal_mass_matrix(
    vehicle: VehicleParams, offset_vehicle: VehicleParams, off_axis_cb_vehicle: VehicleParams
) -> None:
    assert model.diagonal_kernel(vehicle) is not None
    assert model.diagonal_kernel(off_axis_cb_vehicle) is not None
    assert model.diagonal_kernel(offset_vehicle) is None  # off-centre CG couples M


def test_diagonal_kernel_agrees_with_the_general_path_and_the_matrices(
    vehicle: VehicleParams, offset_vehicle: VehicleParams, off_axis_cb_vehicle: VehicleParams
) -> None:
    rng = np.random.default_rng(RNG_SEED + 4)
    disturbed = with_disturbance(vehicle, 5.0, [1.2, 0.8, 1.9, 1.1, 1.0, 0.7])
    for p in (vehicle, disturbed, off_axis_cb_vehicle, offset_vehicle):
        kernel = model.diagonal_kernel(p)
        for _ in range(200):
            eta, nu = _random_state(rng)
            nu *= 2.0
            tau = rng.uniform(-60.0, 60.0, 6)
            reference = _matrix_acceleration(p, eta, nu, tau)
            scale = max(1.0, float(np.max(np.abs(reference))))
            d = model.prepare(p)
            general = model.general_acceleration(
                d.mass_rows,
                d.mass_inv_rows,
                d.damping_lin,
                d.damping_quad,
                d.moments_wb,
                float(eta[3]),
                float(eta[4]),
                tuple(nu.tolist()),
                tuple(tau.tolist()),
            )
            np.testing.assert_allclose(general, reference, rtol=0, atol=1e-12 * scale)
            np.testing.assert_allclose(model.body_acceleration(p, eta, nu, tau), reference, rtol=0, atol=1e-12 * scale)
            if kernel is None:
                continue
            acc = (tau * np.array(kernel.inverse_mass)).tolist()
            out = kernel.derivative(*eta[3:].tolist(), *nu.tolist(), *acc)
            np.testing.assert_allclose(out[6:], general, rtol=0, atol=1e-12 * scale)
            np.testing.assert_allclose(out[:6], frames.jacobian(eta) @ nu, rtol=0, atol=1e-12)


def test_body_acceleration_accepts_lists_tuples_and_arrays(vehicle: VehicleParams) -> None:
    eta, nu, tau = [0.0, 0.0, 1.0, 0.1, -0.2, 0.3], (0.1, 0, -0.2, 0.0, 0.05, 0.1), np.arange(6.0)
    a = model.body_acceleration(vehicle, eta, nu, tau)
    np.testing.assert_array_equal(a, model.body_acceleration(vehicle, np.array(eta), list(nu), tuple(tau)))
    with pytest.raises(ValueError, match="six numbers"):
        model.body_acceleration(vehicle, eta[:5], nu, tau)


def test_gvect_from_trig_is_the_restoring_vector(offset_vehicle: VehicleParams) -> None:
    rng = np.random.default_rng(RNG_SEED + 5)
    for _ in range(20):
        eta, _ = _random_state(rng)
        phi, theta = float(eta[3]), float(eta[4])
        g = model.gvect(
            model.hydrostatic_moments(offset_vehicle), math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
        )
        np.testing.assert_allclose(g, model.restoring(offset_vehicle, eta), rtol=0, atol=1e-14)
