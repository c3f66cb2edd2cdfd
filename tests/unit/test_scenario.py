"""Scenario presets and files: the paper's cases, the documented mismatch, and clear errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from groundstation.config.load import ConfigError, load_vehicle
from sim_vehicle.plant import Plant
from sim_vehicle.scenario import SCENARIOS_DIR, load_scenario


def test_nominal_preset_documents_a_modest_mismatch_and_realistic_sensors() -> None:
    s = load_scenario("nominal")
    assert s.name == "nominal" and not s.disturbances
    assert (s.mismatch.mass_scale, s.mismatch.added_mass_scale) == (1.05, 1.05)
    assert s.mismatch.damping_scale == (1.1,) * 6
    assert s.mismatch.net_buoyancy_delta_n == 0.5
    assert s.depth.rate_hz == 50.0 and 0.010 <= s.depth.latency_s <= 0.020
    assert s.depth.noise_m == 0.0015 and s.depth.resolution_pa == 20.0
    assert s.attitude.rate_hz == 100.0 and s.attitude.noise_rad == pytest.approx(math.radians(0.5), rel=0.01)


def test_true_params_apply_the_mismatch_to_the_preset_only() -> None:
    preset = load_vehicle("leonard")
    true = load_scenario("nominal").true_params(preset)
    assert true.mass_kg == pytest.approx(1.05 * preset.mass_kg)
    assert true.weight_n == preset.weight_n
    assert np.allclose(true.inertia_kg_m2, 1.05 * preset.inertia_kg_m2)
    assert np.allclose(true.added_mass, 1.05 * preset.added_mass)
    assert np.allclose(true.linear_damping, 1.1 * preset.linear_damping)
    assert np.allclose(true.quadratic_damping, 1.1 * preset.quadratic_damping)
    assert true.net_buoyancy_n == pytest.approx(preset.net_buoyancy_n + 0.5)
    assert preset.mass_kg == 28.0  # untouched


def test_disturbed_preset_is_nominal_plus_the_paper_disturbance_from_t0() -> None:
    nominal, disturbed = load_scenario("nominal"), load_scenario("disturbed")
    assert disturbed.mismatch == nominal.mismatch and disturbed.depth == nominal.depth
    true = disturbed.true_params(load_vehicle("leonard"))
    plant = Plant(true, disturbed)
    assert plant.params.net_buoyancy_n == pytest.approx(2.0 * true.net_buoyancy_n)
    assert plant.params.linear_damping[2] == pytest.approx(1.9 * true.linear_damping[2])
    scale = plant.params.quadratic_damping / true.quadratic_damping
    assert scale[2] == pytest.approx(1.9) and np.allclose(np.delete(scale, 2), 1.0)


def test_presets_ship_with_the_package() -> None:
    assert {p.stem for p in SCENARIOS_DIR.glob("*.toml")} >= {"nominal", "disturbed"}


def write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_file_with_every_kind_of_disturbance_loads(tmp_path: Path) -> None:
    path = write(tmp_path, """
name = "all"
extends = "nominal"
[surface]
hull_height_m = 0.3
[[disturbance]]
kind = "current"
velocity_m_s = [0.1, 0.0, 0.0]
gm_sigma_m_s = [0.05, 0.05, 0.0]
gm_tau_s = 20.0
[[disturbance]]
kind = "force_step"
start_s = 5.0
end_s = 10.0
wrench = [0, 0, 5, 0, 0, 0]
frame = "body"
[[disturbance]]
kind = "force_sine"
amplitude = [0, 0, 3, 0, 0, 0]
frequency_hz = 0.2
""")
    s = load_scenario(path)
    assert [d.kind for d in s.disturbances] == ["current", "force_step", "force_sine"]
    assert s.disturbances[1].end_s == 10.0 and s.disturbances[1].frame == "body"
    assert s.disturbances[0].end_s == math.inf
    assert s.hull_height_m == 0.3 and s.mismatch.mass_scale == 1.05  # inherited


@pytest.mark.parametrize(
    ("text", "key", "reason"),
    [
        ("colour = 1", "colour", "unknown key"),
        ("[mismatch]\nmass_scale = 'big'", "mismatch.mass_scale", "expected a number"),
        ("[mismatch]\nmass_scale = -1.0", "mismatch.mass_scale", "must be > 0"),
        ("[mismatch]\ndamping_scale = [1, 2]", "mismatch.damping_scale", "expected 1 or 6 numbers"),
        ("[sensors.depth]\nrate_hz = 0", "sensors.depth.rate_hz", "must be > 0"),
        ("[sensors.depth]\nnoise = 1", "sensors.depth.noise", "unknown key"),
        ("[sensors.gps]\nrate_hz = 1", "sensors.gps", "unknown key"),
        ("[[disturbance]]\nkind = 'tsunami'", "disturbance[0].kind", "unknown kind"),
        ("[[disturbance]]\nstart_s = 1.0", "disturbance[0].kind", "missing required key"),
        ("[[disturbance]]\nkind = 'damping'\nwrench = [0,0,0,0,0,0]", "disturbance[0].wrench", "unknown key"),
        ("[[disturbance]]\nkind = 'buoyancy'\nstart_s = 3.0\nend_s = 2.0", "disturbance[0].end_s", "must be >"),
        ("[[disturbance]]\nkind = 'force_step'\nframe = 'moon'", "disturbance[0].frame", "expected 'earth'"),
        ("[[disturbance]]\nkind = 'current'\nvelocity_m_s = [1, nan, 0]", "disturbance[0].velocity_m_s[1]",
         "must be finite"),
        ("surface = 3", "surface", "expected a table"),
        ("extends = 'no-such-scenario'", "(file)", "no such file"),
        ("name = ", "(file)", "not valid TOML"),
    ],
)
def test_bad_files_name_the_file_key_and_reason(tmp_path: Path, text: str, key: str, reason: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    err = info.value
    assert err.key == key and reason in err.reason
    if key != "(file)" or "TOML" in reason:
        assert err.path == str(path)


def test_extends_a_file_relative_to_the_including_file(tmp_path: Path) -> None:
    (tmp_path / "sub").mkdir()
    write(tmp_path, "[mismatch]\nmass_scale = 1.2\n", "base.toml")
    write(tmp_path, "extends = '../base.toml'\n[mismatch]\nthrust_scale = 0.9\n", "sub/case.toml")
    s = load_scenario(tmp_path / "sub" / "case.toml")
    assert (s.mismatch.mass_scale, s.mismatch.thrust_scale) == (1.2, 0.9)


def test_circular_extends_is_refused(tmp_path: Path) -> None:
    write(tmp_path, f"extends = '{tmp_path / 'b.toml'}'", "a.toml")
    write(tmp_path, f"extends = '{tmp_path / 'a.toml'}'", "b.toml")
    with pytest.raises(ConfigError, match="circular"):
        load_scenario(tmp_path / "a.toml")


def test_missing_preset_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="no such file"):
        load_scenario("no-such-scenario")
