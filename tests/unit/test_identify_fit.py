"""Identification: excitation bounds, guard rails, the overlay preset and its loading."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import least_squares

from groundstation.config.load import ConfigError, load_vehicle
from groundstation.control.reference.depth_profiles import waypoints
from groundstation.core.model import HeaveParams, heave_acceleration, heave_params
from groundstation.identify import fit as fit_module
from groundstation.identify.excitation import ExcitationSpec, excitation_waypoints, write_excitation_csv
from groundstation.identify.fit import (
    HEAVE,
    AxisData,
    AxisFit,
    Estimate,
    Excitation,
    IdentifyError,
    check_excitation,
    fit_axis,
)
from groundstation.identify.preset_overlay import overlay_toml, overlay_values, write_overlay


@pytest.mark.parametrize(
    "spec", [ExcitationSpec(), ExcitationSpec(min_depth_m=1.0, max_depth_m=2.5, max_speed_m_s=0.5)]
)
def test_excitation_stays_inside_its_depth_and_speed_bounds(spec: ExcitationSpec) -> None:
    traj = waypoints(excitation_waypoints(spec))
    t = np.arange(0.0, traj.duration_s, 0.01)
    ref = [traj.sample(x) for x in t]
    z = np.array([r.depth_m for r in ref])
    w = np.array([r.depth_rate_m_s for r in ref])
    after_descent = t > spec.descent_s
    assert z[after_descent].min() >= spec.min_depth_m - 1e-9
    assert z.max() <= spec.max_depth_m + 1e-9
    assert np.abs(w).max() <= spec.max_speed_m_s * 1.0001
    # several distinct top speeds (damping), and quick moves (mass)
    assert np.abs(w).max() >= 0.95 * spec.max_speed_m_s
    assert np.abs(np.array([r.depth_accel_m_s2 for r in ref])).max() > 0.5


def test_excitation_csv_is_a_trajectory_the_run_command_reads(tmp_path: Path) -> None:
    from groundstation.control.reference.pose_profiles import parse_pose_trajectory

    path = tmp_path / "exc.csv"
    duration = write_excitation_csv(str(path))
    traj = parse_pose_trajectory(str(path))  # what groundstation run --trajectory reads
    assert math.isclose(traj.duration_s, duration, rel_tol=1e-6)
    assert traj.bind((0.0,) * 6).sample(duration).pose[2] == pytest.approx(0.9, abs=1e-3)


def test_bad_excitation_bounds_are_refused() -> None:
    with pytest.raises(ValueError, match="depth range"):
        ExcitationSpec(min_depth_m=1.0, max_depth_m=0.5).validate()
    with pytest.raises(ValueError, match="max_speed"):
        ExcitationSpec(max_speed_m_s=0.0).validate()


def _hold_data(seconds: float = 60.0) -> AxisData:
    rng = np.random.default_rng(1)
    t = np.arange(0.0, seconds, 0.01)
    depth = 0.5 + rng.normal(0.0, 0.0015, t.size)
    return AxisData(t, depth, np.full(t.size, -3.0), 0.07)


def test_a_steady_hold_is_refused_with_the_axis_and_the_reason() -> None:
    with pytest.raises(IdentifyError, match="heave: the vehicle hardly moved"):
        check_excitation(_hold_data())


def test_a_short_run_is_refused() -> None:
    with pytest.raises(IdentifyError, match="heave: .*need a run"):
        check_excitation(_hold_data(0.5))


def _fit(mass: float, lin: float, quad: float, nb: float, rel: float = 0.01) -> AxisFit:
    def est(name: str, v: float, unit: str) -> Estimate:
        return Estimate(name, v, abs(v) * rel, unit, rel <= 0.1)

    return AxisFit(
        axis=HEAVE,
        estimates={
            "mass_kg": est("mass_kg", mass, "kg"),
            "linear_damping_n_s_m": est("linear_damping_n_s_m", lin, "N s/m"),
            "quadratic_damping_n_s2_m2": est("quadratic_damping_n_s2_m2", quad, "N s^2/m^2"),
            "net_buoyancy_n": est("net_buoyancy_n", nb, "N"),
            "delay_s": est("delay_s", 0.02, "s"),
        },
        excitation=Excitation(90.0, 0.8, 0.1, 0.35, 0.2),
        residual_rms=0.0017,
        predicted_position=np.zeros(3),
        initial={},
        window_s=4.0,
    )


def test_the_overlay_loads_as_a_preset_with_the_identified_heave_model(tmp_path: Path) -> None:
    base = load_vehicle("leonard")
    path = write_overlay(
        tmp_path / "leonard-id.toml", overlay_toml(_fit(75.0, 60.0, 350.0, 5.5), "leonard", base, "run.csv")
    )
    got = load_vehicle(path)
    hp = heave_params(got)
    assert (hp.mass_kg, hp.linear_damping_n_s_m, hp.quadratic_damping_n_s2_m2) == pytest.approx((75.0, 60.0, 350.0))
    assert hp.restoring_n == pytest.approx(5.5)
    # the other axes and the thrusters come from the base
    assert np.allclose(got.added_mass[[0, 1, 3, 4, 5]], base.added_mass[[0, 1, 3, 4, 5]])
    assert np.allclose(got.allocation, base.allocation)
    assert got.name == "leonard-identified"
    text = path.read_text()
    assert 'source = "identified from run.csv on' in text and "95 % [" in text


def test_untrusted_estimates_keep_the_base_value() -> None:
    base = load_vehicle("leonard")
    values = overlay_values(_fit(75.0, 60.0, 350.0, 5.5, rel=0.5), base)
    assert values["mass_kg"] == pytest.approx(heave_params(base).mass_kg)
    assert overlay_values(_fit(75.0, 60.0, 350.0, 5.5, rel=0.5), base, keep_untrusted=True)["mass_kg"] == 75.0


def test_a_physically_impossible_preset_is_never_written() -> None:
    base = load_vehicle("leonard")
    with pytest.raises(IdentifyError, match="quadratic_damping_n_s2_m2 = -350 is negative"):
        overlay_values(_fit(75.0, 60.0, -350.0, 5.5), base)


def test_a_total_below_the_preset_mass_is_written_and_says_the_mass_is_wrong(tmp_path: Path) -> None:
    """The fitted m + m_A below the preset's mass: written as the mass (no added mass), not refused."""
    base = load_vehicle("leonard")
    fit = _fit(base.mass_kg - 3.0, 60.0, 350.0, 5.5)
    path = write_overlay(tmp_path / "light.toml", overlay_toml(fit, "leonard", base, "run.csv"))
    text = path.read_text()
    assert "the preset's mass is wrong" in text and "weigh the vehicle" in text
    got = load_vehicle(path)
    assert got.mass_kg == pytest.approx(base.mass_kg - 3.0) and got.added_mass[2] == 0.0
    assert heave_params(got).mass_kg == pytest.approx(base.mass_kg - 3.0)
    assert heave_params(got).restoring_n == pytest.approx(5.5)


def test_extends_errors_name_the_file_and_key(tmp_path: Path) -> None:
    loop_a, loop_b = tmp_path / "a.toml", tmp_path / "b.toml"
    loop_a.write_text('extends = "b.toml"\n')
    loop_b.write_text('extends = "a.toml"\n')
    with pytest.raises(ConfigError, match=r"extends: circular"):
        load_vehicle(loop_a)
    bad = tmp_path / "bad.toml"
    bad.write_text("extends = 3\n")
    with pytest.raises(ConfigError, match=r"bad.toml: extends: expected a preset name"):
        load_vehicle(bad)
    missing = tmp_path / "missing.toml"
    missing.write_text('extends = "no-such-base.toml"\n')
    with pytest.raises(ConfigError, match="no such file"):
        load_vehicle(missing)


def test_an_overlay_buoyancy_replaces_the_base_hydrostatics(tmp_path: Path) -> None:
    # bluerov2_heavy gives displaced_volume_m3; an overlay's net_buoyancy_n must win, not conflict
    over = tmp_path / "o.toml"
    over.write_text('extends = "bluerov2_heavy"\n[vehicle]\nnet_buoyancy_n = 2.0\n')
    got = load_vehicle(over)
    assert got.buoyancy_n - got.weight_n == pytest.approx(2.0)
    assert replace(got, buoyancy_n=0.0).mass_kg == load_vehicle("bluerov2_heavy").mass_kg


def test_the_yaw_excitation_holds_depth_and_stays_inside_its_rate_bound() -> None:
    from groundstation.control.reference.pose_profiles import load_pose_csv
    from groundstation.identify.excitation import YawExcitationSpec, write_yaw_excitation_csv

    spec = YawExcitationSpec(depth_m=0.9, center_deg=30.0)
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "yaw.csv"
        duration = write_yaw_excitation_csv(str(path), spec)
        traj = load_pose_csv(path).bind((0.0,) * 6)
    t = np.arange(spec.descent_s, duration, 0.02)
    samples = [traj.sample(x) for x in t]
    yaw = np.degrees([s.pose[5] for s in samples])
    rate = np.degrees([s.rate[5] for s in samples])
    assert np.allclose([s.pose[2] for s in samples], 0.9)
    assert yaw.min() == pytest.approx(30.0 - 45.0, abs=1e-6) and yaw.max() == pytest.approx(30.0 + 45.0, abs=1e-6)
    assert np.abs(rate).max() <= spec.max_rate_deg_s * 1.0001 and np.abs(rate).max() >= 0.95 * spec.max_rate_deg_s
    with pytest.raises(ValueError, match="max_rate_deg_s"):
        YawExcitationSpec(max_rate_deg_s=10.0).validate()


def test_a_yaw_fit_writes_the_yaw_entries_and_refuses_an_inertia_below_the_rigid_body() -> None:
    from groundstation.core.model import rigid_body_diagonal, yaw_params
    from groundstation.identify.fit import YAW

    base = load_vehicle("leonard")

    def yaw_fit(inertia: float) -> AxisFit:
        names = YAW.parameters
        values = (inertia, 0.5, 6.0, 0.01)
        est = {n: Estimate(n, v, abs(v) * 0.01, YAW.units[n], True) for n, v in zip(names, values)}
        return AxisFit(
            axis=YAW,
            estimates=est,
            excitation=Excitation(80.0, 1.5, 0.2, 0.6, 0.3),
            residual_rms=0.009,
            predicted_position=np.zeros(3),
            initial={},
            window_s=4.0,
        )

    import tempfile

    with tempfile.TemporaryDirectory() as d:
        path = write_overlay(Path(d) / "y.toml", overlay_toml(yaw_fit(2.5), "leonard", base, "yaw.csv"))
        got = load_vehicle(path)
    yp = yaw_params(got)
    assert (yp.mass_kg, yp.linear_damping_n_s_m, yp.quadratic_damping_n_s2_m2) == pytest.approx((2.5, 0.5, 6.0))
    assert heave_params(got) == heave_params(base) and got.buoyancy_n - got.weight_n == base.buoyancy_n - base.weight_n
    light = 0.9 * rigid_body_diagonal(base, 5)
    with tempfile.TemporaryDirectory() as d:
        path = write_overlay(Path(d) / "y.toml", overlay_toml(yaw_fit(light), "leonard", base, "yaw.csv"))
        assert "the preset's inertia is wrong" in path.read_text()
        assert yaw_params(load_vehicle(path)).mass_kg == pytest.approx(light)


def _closed_loop_heave_run(truth: HeaveParams, seed: int = 3) -> AxisData:
    """The excitation flown by a PD on the shipped heave model: 10 Hz depth readings (2 mm noise) and
    a force logged as 10 Hz servo outputs, each held until the next, as in a .tlog."""
    ref = waypoints(excitation_waypoints(ExcitationSpec()))
    dt, tau_s = 0.01, 0.07
    rng = np.random.default_rng(seed)
    z = w = thrust = reading = logged = 0.0
    depth, force = [], []
    for k in range(int(ref.duration_s / dt)):
        r = ref.sample(k * dt)
        if k % 10 == 0:
            reading = z + rng.normal(0.0, 0.002)
        cmd = truth.restoring_n + 400.0 * (r.depth_m - reading) + 150.0 * (r.depth_rate_m_s - w)
        cmd += truth.mass_kg * r.depth_accel_m_s2
        if k % 10 == 5 or k == 0:
            logged = cmd
        depth.append(reading)
        force.append(logged)
        thrust += dt / tau_s * (cmd - thrust)
        w += dt * heave_acceleration(truth, w, thrust)
        z += dt * w
    return AxisData(np.arange(len(depth)) * dt, np.array(depth), np.array(force), tau_s)


def test_the_fit_stops_in_tens_of_evaluations_where_a_tighter_tolerance_finds_the_same_model(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    truth = HeaveParams(72.0, 65.0, 400.0, 6.0)
    data = _closed_loop_heave_run(truth)
    evaluations: list[int] = []

    def counted(*args: object, **kwargs: object) -> object:
        sol = least_squares(*args, **kwargs)
        evaluations.append(int(sol.nfev))
        return sol

    monkeypatch.setattr(fit_module, "least_squares", counted)
    shipped = fit_axis(data)
    assert len(evaluations) == 6 and max(evaluations) < 50, evaluations  # the fit and its 5 jackknife refits
    tight = fit_axis(replace(data, axis=replace(HEAVE, solver_tol=HEAVE.solver_tol / 100)))
    for name, est in shipped.estimates.items():
        assert abs(est.value - tight.estimates[name].value) < 0.05 * est.stderr, name
    assert shipped.estimates["mass_kg"].value == pytest.approx(truth.mass_kg, rel=0.05)
    assert shipped.estimates["net_buoyancy_n"].value == pytest.approx(truth.restoring_n, abs=0.1)
