"""PD with model feed-forward (eq. 9 as corrected in docs/design.md §3): heave and 6-DOF."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from groundstation.config.load import load_vehicle
from groundstation.control.interface import PoseMeasurement
from groundstation.control.laws.default_gains import rpd_defaults
from groundstation.control.laws.law_controllers import make_law_controller, pd_only
from groundstation.control.laws.pd_gains import PD_AXIS_GAINS, PD_GAINS, PdGains, gain_names
from groundstation.control.reference.depth_profiles import paper_profile
from groundstation.core import frames, model
from groundstation.core.frames import SingularAttitudeError, pose_error
from groundstation.core.model_earth import (
    earth_acceleration,
    earth_fast,
    earth_frame_terms,
    earth_mass_times,
    earth_terms,
)
from groundstation.core.params import VehicleParams
from groundstation.core.types import AXES, DepthReference, PoseReference, axis_mask, parse_axes

PARAMS = load_vehicle("bluerov2_heavy")
HP = model.heave_params(PARAMS)


def _heave_pd(kp: float, kd: float):  # the registry's PD on "z": the law on the heave view
    full = rpd_defaults(PARAMS)
    return make_law_controller("pd", PARAMS, pd_only(replace(full, pd=PdGains((kp,) * 6, (kd,) * 6))), "z")


def _heave_terms(c, depth_m: float, rate_m_s: float, ref: DepthReference):
    z = c.step(PoseMeasurement.heave(depth_m, rate_m_s), PoseReference.heave(ref), 0.01).heave
    return z.feedforward, z.p_term, z.d_term, z.error, z.error_rate


def test_heave_terms_signs_and_sum() -> None:
    c = _heave_pd(40.0, 80.0)
    ref = DepthReference(0.3, 0.02, 0.01)
    ff, p, d, e, e_dot = _heave_terms(c, 0.32, 0.05, ref)
    assert e == pytest.approx(0.02) and e_dot == pytest.approx(0.03)
    assert p == pytest.approx(-0.8) and d == pytest.approx(-2.4)  # too deep, sinking: push up
    d_w = HP.linear_damping_n_s_m + HP.quadratic_damping_n_s2_m2 * 0.05
    assert ff == pytest.approx(HP.mass_kg * 0.01 + d_w * 0.02 + HP.restoring_n)


def test_hover_feedforward_cancels_net_buoyancy() -> None:
    ff, *_ = _heave_terms(_heave_pd(1.0, 1.0), 0.5, 0.0, DepthReference(0.5))
    assert ff == HP.restoring_n


def _heave_closed_loop(g: PdGains, use_ff: bool, dt: float = 0.01) -> float:
    traj = paper_profile()
    c = _heave_pd(g.kp_n_m, g.kd_n_s_m)
    z, w, errs = 0.0, 0.0, []
    for k in range(int(traj.duration_s / dt)):
        ref = traj.sample(k * dt)
        ff, p, d, _, _ = _heave_terms(c, z, w, ref)
        force = (ff if use_ff else HP.restoring_n) + p + d
        for _ in range(10):  # semi-implicit Euler substeps of the nominal model
            w += dt / 10 * model.heave_acceleration(HP, w, force)
            z += dt / 10 * w
        errs.append(z - traj.sample((k + 1) * dt).depth_m)
    return float(np.sqrt(np.mean(np.square(errs))))


def test_feedforward_makes_the_nominal_heave_loop_track_the_paper_profile() -> None:
    g = PdGains.uniform(HP.mass_kg, 2.0 * HP.mass_kg)
    with_ff, without_ff = _heave_closed_loop(g, True), _heave_closed_loop(g, False)
    assert with_ff < 2e-4 and without_ff > 10.0 * with_ff


@pytest.mark.parametrize("kp,kd", [(0.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (math.nan, 1.0)])
def test_bad_heave_gains_are_rejected(kp: float, kd: float) -> None:
    with pytest.raises(ValueError):
        PdGains.uniform(kp, kd)


def test_every_axis_has_its_gain_pair_and_depth_keeps_its_names() -> None:
    assert gain_names("z") == ("kp_n_m", "kd_n_s_m") and gain_names("yaw") == ("kp_yaw_nm_rad", "kd_yaw_nm_s_rad")
    assert [g.axis for g in PD_GAINS[:2]] == ["z", "z"] and {g.axis for g in PD_AXIS_GAINS} == set(AXES)
    assert [g.name for g in PD_GAINS if not g.axis] == ["kd_filter_hz"]  # shared by every axis
    g = PdGains(tuple(range(1, 7)), tuple(range(7, 13)))
    assert PdGains.of(g.as_dict()) == g and g.as_dict()["kp_pitch_nm_rad"] == 5.0


# ---------------------------------------------------------------------------
# 6-DOF


def _random_case(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, PoseReference, np.ndarray]:
    eta = np.concatenate([rng.uniform(-1, 1, 3), rng.uniform(-0.6, 0.6, 3)])
    nu = rng.uniform(-0.5, 0.5, 6)
    ref = PoseReference(*(tuple(rng.uniform(-a, a, 6).tolist()) for a in (1.0, 0.5, 0.5)))
    return eta, nu, ref, rng.uniform(-1, 1, 6)


def _off_centre(preset: str) -> VehicleParams:
    """The preset with its CG off the origin and a full inertia tensor (M not diagonal)."""
    p = load_vehicle(preset)
    inertia = np.asarray(p.inertia_kg_m2) + np.array([[0.0, 0.01, -0.02], [0.01, 0.0, 0.015], [-0.02, 0.015, 0.0]])
    return replace(p, cog_m=[0.01, -0.02, 0.03], inertia_kg_m2=inertia)


@pytest.mark.parametrize("preset", ["leonard", "bluerov2", "bluerov2_heavy", "off-centre leonard"])
def test_fast_earth_evaluation_matches_the_matrix_model(preset: str) -> None:
    """earth_terms against earth_frame_terms (the reference, eq. 2)."""
    p = _off_centre("leonard") if preset.startswith("off-centre") else load_vehicle(preset)
    nm = model.prepare(p)
    assert (nm.mass_diag is None) == preset.startswith("off-centre")
    rng = np.random.default_rng(7)
    minv = np.linalg.inv(model.mass_matrix(p))
    for _ in range(20):
        eta, nu, ref, d_hat = _random_case(rng)
        t = earth_frame_terms(p, eta, nu)
        eta_dot = t.jacobian @ nu
        ev = earth_terms(nm, eta, eta_dot, ref.rate, ref.accel, d_hat)
        ff = t.mass @ ref.accel + (t.coriolis + t.damping) @ ref.rate + t.restoring
        np.testing.assert_allclose(ev.feedforward, ff, atol=1e-10)
        np.testing.assert_allclose(ev.disturbance, t.mass @ d_hat, atol=1e-10)
        np.testing.assert_allclose(ev.jacobian, t.jacobian, atol=1e-13)
        np.testing.assert_allclose(ev.nu, nu, atol=1e-12)
        # F(x) of eq. 18 two ways: -M_eta^-1 (C_eta + D_eta) eta_dot - M_eta^-1 g_eta.
        f_matrix = -np.linalg.solve(t.mass, (t.coriolis + t.damping) @ eta_dot + t.restoring)
        f_fast = ev.jacobian @ (minv @ np.array(ev.drift_body)) + np.array(ev.jdot_nu)
        np.testing.assert_allclose(f_fast, f_matrix, atol=1e-10)
        np.testing.assert_allclose(nm.solve_mass(ev.drift_body), minv @ np.array(ev.drift_body), atol=1e-12)
        np.testing.assert_allclose(nm.times_mass(ev.nu), model.mass_matrix(p) @ ev.nu, atol=1e-12)
        x = rng.normal(size=6)
        np.testing.assert_allclose(frames.j_times(ev.attitude, x), t.jacobian @ x, atol=1e-12)
        np.testing.assert_allclose(frames.jt_times(ev.attitude, x), t.jacobian.T @ x, atol=1e-12)
        np.testing.assert_allclose(frames.j_inv_times(ev.attitude, x), t.jacobian_inverse @ x, atol=1e-12)
        np.testing.assert_allclose(frames.j_inv_t_times(ev.attitude, x), t.jacobian_inverse.T @ x, atol=1e-12)
        # the written-out forms a control step uses (diagonal M) or their composed fallback
        fast = earth_fast(nm, eta, eta_dot, ref.rate, ref.accel)
        np.testing.assert_allclose(fast.feedforward, ff, atol=1e-10)
        np.testing.assert_allclose(fast.drift_body, ev.drift_body, atol=1e-12)
        np.testing.assert_allclose(fast.jdot_nu, ev.jdot_nu, atol=1e-12)
        np.testing.assert_allclose(earth_mass_times(nm, fast.attitude, x), t.mass @ x, atol=1e-10)
        tau = rng.normal(size=6)
        eta_dd = np.linalg.solve(t.mass, t.jacobian_inverse.T @ tau) + f_matrix
        np.testing.assert_allclose(earth_acceleration(nm, fast, tau), eta_dd, atol=1e-10)


def test_pose_error_wraps_angles() -> None:
    e = pose_error([0, 0, 0, 0, 0, 3.1], [0, 0, 0, 0, 0, -3.1])
    assert e[5] == pytest.approx(6.2 - 2 * math.pi)


def test_axis_sets_parse_in_eta_order_and_give_their_mask() -> None:
    assert parse_axes("yaw,z") == ("z", "yaw") and parse_axes("all") == AXES
    assert axis_mask(parse_axes("z,yaw")) == (0.0, 0.0, 1.0, 0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="axes"):
        parse_axes("surge")


def test_singular_pitch_is_refused_with_a_clear_message() -> None:
    eta = np.array([0, 0, 0, 0.0, math.pi / 2, 0.0])
    with pytest.raises(SingularAttitudeError, match="Assumption 1"):
        earth_terms(model.prepare(PARAMS), eta, np.zeros(6), np.zeros(6), np.zeros(6), np.zeros(6))


def _six_dof_run(g: PdGains, use_ff: bool, t_end: float = 10.0, dt: float = 0.01) -> float:
    """Nominal plant (RK4 on body_acceleration) tracking a smooth 6-DOF reference."""
    amp = np.array([0.3, 0.2, 0.25, 0.15, 0.1, 0.4])
    om = np.array([0.5, 0.7, 0.6, 0.9, 0.8, 0.4])

    def ref_at(t: float) -> PoseReference:
        return PoseReference(
            *(
                tuple(v.tolist())
                for v in (amp * np.sin(om * t), amp * om * np.cos(om * t), -amp * om**2 * np.sin(om * t))
            )
        )

    r0 = ref_at(0.0)
    eta, nu = np.array(r0.pose), frames.jacobian_inverse(r0.pose) @ np.array(r0.rate)
    errs, nm = [], model.prepare(PARAMS)
    for k in range(int(t_end / dt)):
        ref = ref_at(k * dt)
        eta_dot = frames.jacobian(eta) @ nu
        ev = earth_terms(nm, eta, eta_dot, ref.rate, ref.accel, np.zeros(6))
        e = np.array(pose_error(eta, ref.pose))
        ff = np.array(ev.feedforward) if use_ff else np.zeros(6)
        tau = ev.jacobian.T @ (ff - np.array(g.kp) * e - np.array(g.kd) * (eta_dot - np.array(ref.rate)))

        def f(x: np.ndarray, tau: np.ndarray = tau) -> np.ndarray:
            return np.concatenate([frames.jacobian(x[:6]) @ x[6:], model.body_acceleration(PARAMS, x[:6], x[6:], tau)])

        x = np.concatenate([eta, nu])
        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        k4 = f(x + dt * k3)  # noqa: E702
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        eta, nu = x[:6], x[6:]
        errs.append(np.linalg.norm(np.array(pose_error(eta, ref_at((k + 1) * dt).pose))))
    return float(np.sqrt(np.mean(np.square(errs))))


def test_six_dof_feedforward_tracks_a_moving_reference_on_the_nominal_model() -> None:
    m = np.diag(model.mass_matrix(PARAMS))
    g = PdGains(tuple((m * 1.0).tolist()), tuple((m * 2.0).tolist()))
    with_ff, without_ff = _six_dof_run(g, True), _six_dof_run(g, False)
    assert with_ff < 5e-3 and without_ff > 10.0 * with_ff


# --------------------------------------------------------------------------- the filtered derivative


def _filtered_pd(kd_filter_hz: float):
    full = rpd_defaults(PARAMS)
    gains = PdGains((50.0,) * 6, (100.0,) * 6, kd_filter_hz)
    return make_law_controller("pd", PARAMS, pd_only(replace(full, pd=gains)), "z")


def test_the_d_filter_off_is_the_unfiltered_law_and_on_is_a_first_order_low_pass() -> None:
    ref = PoseReference.heave(DepthReference(0.3, 0.0, 0.0))
    off, plain, on = _filtered_pd(0.0), _heave_pd(50.0, 100.0), _filtered_pd(2.0)
    dt = 0.01
    alpha = 1.0 - math.exp(-2.0 * math.pi * 2.0 * dt)
    d_on = []
    for k in range(60):  # a rate-error step at k = 1: the filtered D term follows 1 - (1 - alpha)^n
        rate = 0.0 if k == 0 else 0.1
        meas = PoseMeasurement.heave(0.3, rate)
        a, b, c = (ctl.step(meas, ref, dt).heave for ctl in (off, plain, on))
        assert (a.d_term, a.command) == (b.d_term, b.command)
        assert c.error_rate == a.error_rate == rate  # the raw rate error is still reported
        d_on.append(c.d_term)
    expected = [-100.0 * 0.1 * (1.0 - (1.0 - alpha) ** n) for n in range(60)]
    assert d_on == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_the_d_filter_cuts_rate_noise_in_the_d_term() -> None:
    rng = np.random.default_rng(3)
    ref = PoseReference.heave(DepthReference(0.3, 0.0, 0.0))
    spread = {}
    for fc in (0.0, 2.0):
        ctl = _filtered_pd(fc)
        terms = [
            ctl.step(PoseMeasurement.heave(0.3, float(v)), ref, 0.01).heave.d_term for v in rng.normal(0.0, 0.013, 2000)
        ]
        spread[fc] = float(np.std(terms[100:]))
    # white rate noise through a 2 Hz first-order filter at 100 Hz: power x alpha / (2 - alpha) ~ 0.12
    assert spread[2.0] < 0.4 * spread[0.0]


def test_a_negative_d_filter_is_refused() -> None:
    with pytest.raises(ValueError, match="kd_filter_hz"):
        PdGains((1.0,) * 6, (1.0,) * 6, -1.0)
