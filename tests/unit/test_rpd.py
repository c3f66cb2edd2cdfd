"""Robust PD (eqs. 27-28) and the controller interface: oracle against PD, K_hat
law and options, bumpless engagement, applied-force feedback, gains parsing."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from groundstation.config.load import load_vehicle
from groundstation.core import frames, model
from groundstation.control.controllers import (
    GainsError,
    HeaveMeasurement,
    PdHeaveController,
    RpdHeaveController,
    SixDofController,
    default_gains,
    default_gains6,
    gains_from_dict,
    gains_to_dict,
    make_heave_controller,
    make_six_dof_controller,
)
from groundstation.core.frames import SingularAttitudeError, pose_error
from groundstation.core.model_earth import earth_frame_terms
from groundstation.control.reference import paper_profile
from groundstation.control.rpd import RpdGains, RpdGains6, RpdOptions
from groundstation.control.sm_eso import SmEsoGains, SmEsoGains6
from groundstation.core.types import DepthReference, PoseReference, axis_mask, parse_axes

PARAMS = load_vehicle("leonard")
HP = model.heave_params(PARAMS)
RPD = default_gains("rpd", PARAMS)
assert isinstance(RPD, RpdGains)


def _zeroed(g: RpdGains) -> RpdGains:
    eso = SmEsoGains(g.eso.lam, 0.0, 0.0, g.eso.mu1, g.eso.mu2, g.eso.scheme)
    return RpdGains(g.pd, eso, 0.0, RpdOptions(k_hat_initial=0.0))


def _measurements(n: int = 3000, seed: int = 4) -> list[HeaveMeasurement]:
    rng = np.random.default_rng(seed)
    traj = paper_profile()
    out = []
    for k in range(n):
        r = traj.sample(k * 0.01)
        out.append(HeaveMeasurement(r.depth_m + 0.003 * rng.standard_normal(),
                                    r.depth_rate_m_s + 0.02 * rng.standard_normal()))
    return out


def test_rpd_with_zero_observer_gamma_and_k_hat_equals_pd_exactly() -> None:
    pd = PdHeaveController(HP, RPD.pd)
    rpd = RpdHeaveController(HP, _zeroed(RPD))
    traj = paper_profile()
    meas = _measurements()
    pd.reset(meas[0], None)
    rpd.reset(meas[0], None)
    for k, m in enumerate(meas):
        ref = traj.sample(k * 0.01)
        f_pd, i_pd = pd.step(m, ref, 0.01)
        f_rpd, i_rpd = rpd.step(m, ref, 0.01)
        assert f_rpd == f_pd
        assert (i_rpd.p_term_n, i_rpd.d_term_n, i_rpd.feedforward_n) == (i_pd.p_term_n, i_pd.d_term_n, i_pd.feedforward_n)
        rpd.notify_applied(f_rpd * 0.9, False)  # whatever is applied, no observer => no effect


def test_k_hat_integrates_gamma_times_abs_error_rate_and_is_bounded() -> None:
    g = replace(RPD, gamma=2.0, options=RpdOptions(k_hat_max=0.05))
    c = RpdHeaveController(HP, g)
    ref = DepthReference(0.3)
    c.reset(HeaveMeasurement(0.3, 0.0), None)
    c.step(HeaveMeasurement(0.3, 0.0), ref, 0.01)
    _, info = c.step(HeaveMeasurement(0.3, 0.5), ref, 0.01)
    assert info.k_hat == pytest.approx(2.0 * 0.5 * 0.01)
    assert info.sign_term_n == pytest.approx(-info.k_hat)  # -K_hat Sign(e_dot), e_dot > 0
    for _ in range(10):
        _, info = c.step(HeaveMeasurement(0.3, -0.5), ref, 0.01)
    assert info.k_hat == 0.05 and info.sign_term_n == pytest.approx(0.05)


def test_paper_law_k_hat_is_unbounded_by_default() -> None:
    opts = RpdOptions()
    assert opts.k_hat_max == math.inf and opts.boundary_layer_m_s == 0.0


def test_boundary_layer_replaces_sign_by_saturation() -> None:
    g = replace(RPD, gamma=0.0, options=RpdOptions(k_hat_initial=1.0, k_hat_max=1.0, boundary_layer_m_s=0.1))
    c = RpdHeaveController(HP, g)
    c.reset(HeaveMeasurement(0.3, 0.0), None)
    _, info = c.step(HeaveMeasurement(0.3, 0.05), DepthReference(0.3), 0.01)
    assert info.sign_term_n == pytest.approx(-0.5)


def test_reset_restores_k_hat_and_restarts_the_observer() -> None:
    g = replace(RPD, gamma=5.0, options=RpdOptions(k_hat_initial=0.2, k_hat_max=10.0))
    c = RpdHeaveController(HP, g)
    c.reset(HeaveMeasurement(0.0, 0.0), None)
    for m in _measurements(300):
        c.step(m, DepthReference(0.1), 0.01)
    assert c.state.k_hat > 0.2 and c.state.eso.xi_hat != 0.0
    c.reset(HeaveMeasurement(0.1, 0.0), None)
    _, info = c.step(HeaveMeasurement(0.1, 0.0), DepthReference(0.1), 0.01)
    assert info.k_hat == 0.2 and info.disturbance_est_m_s2 == 0.0


@pytest.mark.parametrize("applied", [0.0, 12.5, -30.0])
def test_bumpless_engagement_first_output_equals_the_applied_force(applied: float) -> None:
    c = make_heave_controller("rpd", PARAMS)
    meas = HeaveMeasurement(0.25, 0.01)
    c.reset(meas, applied)
    force, info = c.step(meas, DepthReference(0.3, 0.02, 0.0), 0.01)
    assert force == pytest.approx(applied, abs=1e-9)
    total = info.feedforward_n + info.p_term_n + info.d_term_n + info.disturbance_term_n + info.sign_term_n
    assert total == pytest.approx(force, abs=1e-12)


def test_observer_is_advanced_with_the_notified_applied_force() -> None:
    """Order: d_hat used first, then the observer advances with the applied force."""
    a, b = (make_heave_controller("rpd", PARAMS) for _ in range(2))
    assert isinstance(a, RpdHeaveController) and isinstance(b, RpdHeaveController)
    meas = [HeaveMeasurement(0.2, 0.0), HeaveMeasurement(0.2005, 0.01), HeaveMeasurement(0.201, 0.012)]
    ref = DepthReference(0.2)
    for c in (a, b):
        c.reset(meas[0], None)
    fa, _ = a.step(meas[0], ref, 0.01)
    fb, _ = b.step(meas[0], ref, 0.01)
    a.notify_applied(fa, False)
    b.notify_applied(fb - 5.0, True)  # saturated: 5 N less delivered
    a.step(meas[1], ref, 0.01)
    _, info_b = b.step(meas[1], ref, 0.01)
    # explicit Euler: sigma_hat differs by dt * dF / m_z; Xi_hat not yet (uses the old s)
    assert a.state.eso.sigma_hat - b.state.eso.sigma_hat == pytest.approx(0.01 * 5.0 / HP.mass_kg)
    assert a.state.eso.xi_hat == b.state.eso.xi_hat
    assert info_b.saturated


def test_rpd_removes_a_constant_disturbance_that_pd_cannot() -> None:
    """Nominal heave model + 8 N external force, exact sensing, hold 0.3 m."""
    def run(kind: str) -> float:
        c = make_heave_controller(kind, PARAMS)
        z, w = 0.3, 0.0
        c.reset(HeaveMeasurement(z, w), None)
        for _ in range(3000):
            f, _ = c.step(HeaveMeasurement(z, w), DepthReference(0.3), 0.01)
            c.notify_applied(f, False)
            for _ in range(5):
                w += 0.002 * model.heave_acceleration(HP, w, f, 8.0)
                z += 0.002 * w
        return z - 0.3
    pd_err, rpd_err = run("pd"), run("rpd")
    assert pd_err == pytest.approx(8.0 / RPD.pd.kp_n_m, rel=0.02)
    assert abs(rpd_err) < 1e-4


def test_non_finite_measurements_are_rejected_and_counted() -> None:
    for kind in ("pd", "rpd"):
        c = make_heave_controller(kind, PARAMS)
        c.reset(HeaveMeasurement(0.3, 0.0), None)
        good = c.step(HeaveMeasurement(0.3, 0.0), DepthReference(0.3), 0.01)
        bad = c.step(HeaveMeasurement(math.nan, 0.0), DepthReference(0.3), 0.01)
        assert bad == good and c.rejected == 1


def test_controllers_have_names_and_gains_dicts() -> None:
    pd, rpd = make_heave_controller("pd", PARAMS), make_heave_controller("rpd", PARAMS)
    assert (pd.name, rpd.name) == ("pd", "rpd")
    assert set(pd.gains_dict()) == {"kp_n_m", "kd_n_s_m"}
    assert rpd.gains_dict()["gamma"] == RPD.gamma
    with pytest.raises(ValueError, match="kind"):
        make_heave_controller("pid", PARAMS)


# ---------------------------------------------------------------------------
# gains dicts


def test_gains_dict_round_trip() -> None:
    for kind in ("pd", "rpd"):
        g = default_gains(kind, PARAMS)
        assert gains_from_dict(kind, gains_to_dict(g)) == g


def test_partial_dict_overrides_a_base() -> None:
    g = gains_from_dict("rpd", {"kp_n_m": 99.0, "scheme": "implicit"}, "x.toml", base=RPD)
    assert isinstance(g, RpdGains)
    assert g.pd.kp_n_m == 99.0 and g.eso.scheme == "implicit" and g.eso.k1 == RPD.eso.k1


@pytest.mark.parametrize(
    "values,key,reason",
    [({"kp_n_m": 1.0, "kd": 2.0}, "kd", "unknown gain"),
     ({"kp_n_m": 1.0}, "kd_n_s_m", "missing"),
     ({"kp_n_m": "high", "kd_n_s_m": 1.0}, "kp_n_m", "number"),
     ({"kp_n_m": True, "kd_n_s_m": 1.0}, "kp_n_m", "number"),
     ({"kp_n_m": -4.0, "kd_n_s_m": 1.0}, "kp_n_m", "> 0")],
)
def test_bad_gains_dicts_name_the_key(values: dict[str, object], key: str, reason: str) -> None:
    with pytest.raises(GainsError, match=reason) as exc:
        gains_from_dict("pd", values, "ctrl.toml")
    assert exc.value.key == key and exc.value.path == "ctrl.toml"


def test_bad_rpd_values_name_the_key() -> None:
    with pytest.raises(GainsError) as exc:
        gains_from_dict("rpd", {"scheme": "euler"}, "c.toml", base=RPD)
    assert exc.value.key == "scheme"
    with pytest.raises(GainsError) as exc:
        gains_from_dict("rpd", {"gamma": -1.0}, "c.toml", base=RPD)
    assert exc.value.key == "gamma"
    with pytest.raises(GainsError, match="unknown controller"):
        gains_from_dict("lqr", {}, "c.toml")


# ---------------------------------------------------------------------------
# 6-DOF


def _zeroed6(g: RpdGains6) -> RpdGains6:
    z = np.zeros(6)
    return RpdGains6(g.pd, SmEsoGains6(g.eso.lam, z, z, g.eso.mu1, g.eso.mu2), 0.0,
                     RpdOptions(bumpless=False))


def _states(n: int, seed: int = 5) -> list[tuple[np.ndarray, np.ndarray, PoseReference]]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        eta = np.concatenate([rng.uniform(-1, 1, 3), rng.uniform(-0.5, 0.5, 3)])
        ref = PoseReference(*(tuple(v.tolist()) for v in (
            eta + rng.normal(0, 0.05, 6), rng.normal(0, 0.1, 6), rng.normal(0, 0.1, 6))))
        out.append((eta, rng.normal(0, 0.2, 6), ref))
    return out


def _pd_oracle(gains: RpdGains6, eta: np.ndarray, eta_dot: np.ndarray, ref: PoseReference,
               mask: np.ndarray) -> np.ndarray:
    """Eq. 9 (corrected) with the matrix model: tau = J^T mask (M_eta a_d + (C_eta + D_eta) v_d + g_eta - Kp e - Kd e_dot)."""
    t = earth_frame_terms(PARAMS, eta, frames.jacobian_inverse(eta) @ eta_dot)
    rate = np.array(ref.rate)
    tau_eta = (t.mass @ np.array(ref.accel) + (t.coriolis + t.damping) @ rate + t.restoring
               - gains.pd.kp * np.array(pose_error(eta, ref.pose)) - gains.pd.kd * (eta_dot - rate))
    return t.jacobian.T @ (mask * tau_eta)


@pytest.mark.parametrize("axes", ["z", "z,yaw", "z,roll,pitch,yaw", "all"])
def test_six_dof_rpd_with_zero_gains_equals_pd(axes: str) -> None:
    gains = default_gains6(PARAMS)
    rpd0 = SixDofController(PARAMS, _zeroed6(gains), axes, "rpd")
    pd = make_six_dof_controller(PARAMS, "pd", gains, axes)
    mask = np.array(axis_mask(parse_axes(axes)))
    for eta, eta_dot, ref in _states(30):
        tau_rpd, _ = rpd0.step(eta, eta_dot, ref, 0.01)
        tau_pd, _ = pd.step(eta, eta_dot, ref, 0.01)
        assert np.array_equal(tau_rpd, tau_pd)  # same code path: exactly equal
        # and equal to eq. 9 evaluated with the matrix model (independent path)
        np.testing.assert_allclose(tau_pd, _pd_oracle(gains, eta, eta_dot, ref, mask), atol=1e-10)


def test_six_dof_bumpless_engagement() -> None:
    c = make_six_dof_controller(PARAMS, "rpd", axes="all")
    eta, eta_dot, ref = _states(1)[0]
    applied = np.array([1.0, -2.0, 10.0, 0.1, -0.2, 0.3])
    c.reset(eta, applied)
    tau, info = c.step(eta, eta_dot, ref, 0.01)
    np.testing.assert_allclose(tau, applied, atol=1e-9)
    parts = (np.array(info.feedforward) + np.array(info.p_term) + np.array(info.d_term)
             + np.array(info.disturbance_term) + np.array(info.sign_term))
    np.testing.assert_allclose(parts, info.tau_eta, atol=1e-12)


def test_six_dof_heave_info_matches_the_shared_record() -> None:
    c = make_six_dof_controller(PARAMS, "rpd", axes="z")
    eta, eta_dot, ref = _states(1)[0]
    _, info = c.step(eta, eta_dot, ref, 0.01)
    h = info.heave
    assert h.error_m == info.error[2] and h.feedforward_n == info.feedforward[2]
    assert all(info.tau_eta[i] == 0.0 for i in (0, 1, 3, 4, 5))


def test_six_dof_refuses_singular_pitch() -> None:
    c = make_six_dof_controller(PARAMS)
    with pytest.raises(SingularAttitudeError, match="pi/2"):
        c.step(np.array([0, 0, 0, 0, -math.pi / 2, 0]), np.zeros(6), None, 0.01)


def test_six_dof_none_reference_holds_the_engagement_pose() -> None:
    c = make_six_dof_controller(PARAMS, "pd")
    eta = np.array([0.1, 0.2, 0.3, 0.0, 0.0, 0.5])
    c.reset(eta)
    _, info = c.step(eta, np.zeros(6), None, 0.01)
    assert all(v == 0.0 for v in info.error)
