"""Scenario presets and files: the paper's cases, the documented mismatch, and clear errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from groundstation.config.load import ConfigError, load_vehicle
from sim_vehicle.plant import Plant
from sim_vehicle.scenario import (
    SCENARIOS_DIR,
    load_scenario,
    parse_assignment,
    read_scenario_table,
    scenario_with,
)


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
    path = write(
        tmp_path,
        """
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
""",
    )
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
        (
            "[[disturbance]]\nkind = 'current'\nvelocity_m_s = [1, nan, 0]",
            "disturbance[0].velocity_m_s[1]",
            "must be finite",
        ),
        ("surface = 3", "surface", "expected a table"),
        ("[mismatch]\ncog_shift_m = [0.0, 0.0]", "mismatch.cog_shift_m", "expected 3 numbers"),
        ("[mismatch]\ncog_shift_m = [0.9, 0, 0]", "mismatch.cog_shift_m[0]", "within +-0.5 m"),
        ("[mismatch]\nthrust_scale_by_thruster = 0.5", "mismatch.thrust_scale_by_thruster", "expected a table"),
        ("[mismatch.thrust_scale_by_thruster]\nT5 = -0.5", "mismatch.thrust_scale_by_thruster.T5", "must be >= 0"),
        (
            "[mismatch.thrust_scale_by_thruster]\nT5 = 'half'",
            "mismatch.thrust_scale_by_thruster.T5",
            "expected a number",
        ),
        ("[sensors.position]\nenabled = 1", "sensors.position.enabled", "expected true or false"),
        ("[sensors.position]\nrate_hz = 0", "sensors.position.rate_hz", "must be > 0"),
        ("[sensors.position]\nrate_hz = 500", "sensors.position.rate_hz", "must be <= 100 Hz"),
        ("[sensors.position]\nlatency_s = -0.1", "sensors.position.latency_s", "must be >= 0"),
        ("[sensors.position]\nnoise = 0.1", "sensors.position.noise", "unknown key"),
        (
            "[[disturbance]]\nkind = 'force_pulse'\nwrench = [0,0,1,0,0,0]",
            "disturbance[0].duration_s",
            "missing required key",
        ),
        (
            "[[disturbance]]\nkind = 'force_pulse'\nduration_s = 1\nend_s = 3",
            "disturbance[0].end_s",
            "give that instead",
        ),
        ("[[disturbance]]\nkind = 'force_pulse'\nduration_s = 0", "disturbance[0].duration_s", "must be > 0"),
        ("[[disturbance]]\nkind = 'force_sine'\nduration_s = 1", "disturbance[0].duration_s", "unknown key"),
        ("[[disturbance]]\nkind = 'force_sines'", "disturbance[0].component", "missing required key"),
        ("[[disturbance]]\nkind = 'force_sines'\ncomponent = []", "disturbance[0].component", "non-empty array"),
        (
            "[[disturbance]]\nkind = 'force_sines'\n[[disturbance.component]]\namplitude = [0,0,1,0,0,0]",
            "disturbance[0].component[0].frequency_hz",
            "missing required key",
        ),
        (
            "[[disturbance]]\nkind = 'force_sines'\n[[disturbance.component]]\namplitude = [0,0,1]\nfrequency_hz = 0.1",
            "disturbance[0].component[0].amplitude",
            "expected 6 numbers",
        ),
        (
            "[[disturbance]]\nkind = 'force_sines'\n[[disturbance.component]]\namplitude = [0,0,1,0,0,0]\n"
            "frequency_hz = -0.1",
            "disturbance[0].component[0].frequency_hz",
            "must be > 0",
        ),
        (
            "[[disturbance]]\nkind = 'force_sines'\n[[disturbance.component]]\namplitude = [0,0,1,0,0,0]\n"
            "frequency_hz = 0.1\nperiod_s = 3",
            "disturbance[0].component[0].period_s",
            "unknown key",
        ),
        ("[[disturbance]]\nkind = 'force_gm'\ngm_sigma = [0,0,-1,0,0,0]", "disturbance[0].gm_sigma[2]", "must be >= 0"),
        ("[[disturbance]]\nkind = 'force_gm'\ngm_tau_s = 0", "disturbance[0].gm_tau_s", "must be > 0"),
        (
            "[[disturbance]]\nkind = 'force_gm'\ngm_sigma_m_s = [0.1, 0, 0]",
            "disturbance[0].gm_sigma_m_s",
            "unknown key",
        ),
        ("disturbance = 3", "disturbance", "expected an array of tables"),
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


# ---------------------------------------------------------------- new kinds, thruster names, overrides


def test_file_with_the_new_kinds_loads(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        """
[mismatch]
cog_shift_m = [0.002, 0.0, 0.0]
[mismatch.thrust_scale_by_thruster]
T5 = 0.5
[sensors.position]
enabled = true
rate_hz = 10.0
[[disturbance]]
kind = "force_pulse"
start_s = 3.0
duration_s = 1.5
wrench = [0, 0, -5, 0, 0, 0]
[[disturbance]]
kind = "force_sines"
frame = "body"
[[disturbance.component]]
amplitude = [0, 0, 0, 0, 0, 1]
frequency_hz = 0.1
[[disturbance.component]]
amplitude = [0, 0, 2, 0, 0, 0]
frequency_hz = 0.3
phase_rad = 1.0
[[disturbance]]
kind = "force_gm"
wrench = [0, 0, 0, 0, 0, 0.5]
gm_sigma = [0, 0, 0, 0, 0, 0.5]
gm_tau_s = 5.0
""",
    )
    s = load_scenario(path)
    pulse, sines, gm = s.disturbances
    assert (pulse.start_s, pulse.end_s) == (3.0, 4.5)
    assert [c.frequency_hz for c in sines.components] == [0.1, 0.3] and sines.components[1].phase_rad == 1.0
    assert sines.frame == "body" and gm.gm_sigma[5] == 0.5 and gm.gm_tau_s == 5.0
    assert s.position.enabled and s.position.rate_hz == 10.0
    preset = load_vehicle("leonard")
    true = s.true_params(preset)
    assert true.cog_m.tolist() == [0.002, 0.0, 0.0] and preset.cog_m.tolist() == [0.0, 0.0, 0.0]
    assert s.thruster_gains(preset) == (1.0, 1.0, 1.0, 1.0, 0.5, 1.0)


def test_position_sensor_is_off_unless_a_scenario_enables_it() -> None:
    assert not load_scenario("nominal").position.enabled
    assert not load_scenario("disturbed").position.enabled
    assert load_scenario("current_station").position.enabled


def test_a_thruster_the_vehicle_lacks_is_named_with_the_file(tmp_path: Path) -> None:
    path = write(tmp_path, "[mismatch.thrust_scale_by_thruster]\nT9 = 0.5\n")
    with pytest.raises(ConfigError) as info:
        load_scenario(path).true_params(load_vehicle("leonard"))
    err = info.value
    assert (err.path, err.key) == (str(path), "mismatch.thrust_scale_by_thruster.T9")
    assert "no thruster 'T9' on leonard" in err.reason


SHIPPED_HEADER_WORDS = ("Story", "Parameter range", "ESTIMATE")


@pytest.mark.parametrize("path", sorted(SCENARIOS_DIR.glob("*.toml")), ids=lambda p: p.stem)
def test_every_shipped_scenario_documents_its_story_ranges_and_sources(path: Path) -> None:
    text = path.read_text()
    assert text.startswith(f'# Scenario "{path.stem}"')
    s = load_scenario(path.stem)
    assert s.name == path.stem and s.description
    if path.stem not in ("nominal", "disturbed"):  # the paper's cases cite docs/design.md instead
        header = text.split("\nname =")[0]
        for word in SHIPPED_HEADER_WORDS:
            assert word in header, f"{path.name}: header lacks {word!r}"


def test_override_sets_one_key_and_leaves_the_table_unchanged() -> None:
    raw, path = read_scenario_table("yaw_moment")
    before = repr(raw)
    s = scenario_with(raw, path, "disturbance[0].wrench[5]", 1.5)
    assert s.disturbances[0].wrench == (0.0, 0.0, 0.0, 0.0, 0.0, 1.5)
    assert repr(raw) == before
    assert load_scenario("yaw_moment").disturbances[0].wrench[5] == 1.0
    assert scenario_with(raw, path, "mismatch.thrust_scale", 0.8).mismatch.thrust_scale == 0.8
    assert scenario_with(raw, path, "mismatch.thrust_scale", 0.8).mismatch.mass_scale == 1.05  # from nominal


@pytest.mark.parametrize(
    ("scenario", "key", "value", "check"),
    [
        ("nominal", "sensors.position.rate_hz", 8.0, lambda s: s.position.rate_hz == 8.0),
        (
            "nominal",
            "mismatch.thrust_scale_by_thruster.T5",
            0.7,
            lambda s: s.mismatch.thrust_scale_by_thruster == (("T5", 0.7),),
        ),
        (
            "weak_thruster",
            "mismatch.thrust_scale_by_thruster.T5",
            0.3,
            lambda s: s.mismatch.thrust_scale_by_thruster == (("T5", 0.3),),
        ),
        (
            "waves",
            "disturbance[0].component[1].frequency_hz",
            0.25,
            lambda s: s.disturbances[0].components[1].frequency_hz == 0.25,
        ),
        ("payload_drop", "disturbance[0].delta_n", 5.0, lambda s: s.disturbances[0].delta_n == 5.0),
        ("disturbed", "disturbance[1].scale", 2.5, lambda s: s.disturbances[1].scale[2] == 2.5),
        ("slow_depth_sensor", "sensors.depth.latency_s", 0.08, lambda s: s.depth.latency_s == 0.08),
    ],
)
def test_override_reaches_any_value_by_its_dotted_key(scenario: str, key: str, value: float, check: object) -> None:
    raw, path = read_scenario_table(scenario)
    s = scenario_with(raw, path, key, value)
    assert check(s)  # type: ignore[operator]
    assert load_scenario(scenario, {key: value}) == s


@pytest.mark.parametrize(
    ("key", "value", "bad_key", "reason"),
    [
        ("mismatch.thrust_scale", -1.0, "mismatch.thrust_scale", "must be > 0"),
        ("mismatch.thrust_scale", "big", "mismatch.thrust_scale", "expected a number"),
        ("mismatch.colour", 1.0, "mismatch.colour", "unknown key"),
        ("disturbance[0].wrench[5]", math.nan, "disturbance[0].wrench[5]", "must be finite"),
        ("disturbance[3].wrench", [0.0] * 6, "disturbance[3].wrench", "no element 3"),
        ("disturbance[0].wrench[9]", 1.0, "disturbance[0].wrench[9]", "no element 9"),
        ("mismatch.mass_scale.x", 1.0, "mismatch.mass_scale.x", "is not a table"),
        ("sensors.gps[0]", 1.0, "sensors.gps[0]", "no array 'gps'"),
        ("bad key!", 1.0, "bad key!", "not a dotted key"),
        ("", 1.0, "", "not a dotted key"),
    ],
)
def test_bad_override_names_the_file_and_the_key(key: str, value: object, bad_key: str, reason: str) -> None:
    raw, path = read_scenario_table("yaw_moment")
    with pytest.raises(ConfigError) as info:
        scenario_with(raw, path, key, value)
    err = info.value
    assert (err.path, err.key) == (str(path), bad_key) and reason in err.reason


def test_a_sweep_is_a_list_of_pure_overrides() -> None:
    raw, path = read_scenario_table("payload_drop")
    values = np.linspace(1.0, 5.0, 5)
    sweep = [scenario_with(raw, path, "disturbance[0].delta_n", float(v)) for v in values]
    assert [s.disturbances[0].delta_n for s in sweep] == values.tolist()
    assert load_scenario("payload_drop").disturbances[0].delta_n == 3.0


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("mismatch.thrust_scale=0.8", ("mismatch.thrust_scale", 0.8)),
        (" disturbance[0].wrench = [0, 0, 0, 0, 0, 1.5] ", ("disturbance[0].wrench", [0, 0, 0, 0, 0, 1.5])),
        ("sensors.position.enabled=true", ("sensors.position.enabled", True)),
        ("disturbance[0].frame='body'", ("disturbance[0].frame", "body")),
    ],
)
def test_assignments_parse_toml_values(text: str, expected: tuple[str, object]) -> None:
    assert parse_assignment(text) == expected


@pytest.mark.parametrize(("text", "key"), [("novalue", "novalue"), ("=1", "=1"), ("a.b=", "a.b"), ("a.b=body", "a.b")])
def test_bad_assignments_are_config_errors(text: str, key: str) -> None:
    with pytest.raises(ConfigError) as info:
        parse_assignment(text)
    assert info.value.path == "--set" and info.value.key == key
