"""Depth-change limits: the defaults from a preset's thrust margin, the ``[reference]`` table and
``--reference`` overrides, each bad value refused naming the file or option and the key."""

from __future__ import annotations

from pathlib import Path

import pytest

from groundstation.config.load import ConfigError, list_vehicles, load_vehicle
from groundstation.config.reference import reference_items, reference_limits
from groundstation.control.reference.limits import (
    THRUST_SHARE,
    default_limits,
    peak_force_n,
    vertical_margins_n,
)
from groundstation.core.model import heave_params


@pytest.mark.parametrize("vehicle", list_vehicles())
def test_every_preset_gives_limits_whose_force_fits_its_thrust_margin(vehicle: str) -> None:
    params = load_vehicle(vehicle)
    for limits in (default_limits(params), reference_limits(vehicle, params)):
        for asked, margin in zip(peak_force_n(params, limits), vertical_margins_n(params)):
            assert 0.0 < asked <= margin  # a depth change never asks more than the vertical thrusters have


def test_the_default_acceleration_is_half_the_shared_margin_over_the_heave_mass_capped_by_ardusub() -> None:
    params = load_vehicle("bluerov2")  # T200s: 2 x 51.5 N down, 2 x 40.2 N up; B - W = 2 N; m_z = 11.5 + 14.57 kg
    down, up = vertical_margins_n(params)
    assert (down, up) == (pytest.approx(103.0 - 2.0), pytest.approx(80.4 + 2.0))
    limits = default_limits(params)
    assert limits.accel_m_s2 == pytest.approx(0.5 * THRUST_SHARE * up / heave_params(params).mass_kg)
    assert default_limits(load_vehicle("ardusub_sitl")).accel_m_s2 == 1.0  # PILOT_ACCEL_Z, 100 cm/s^2
    assert limits.jerk_m_s3 == 5.0  # PSC_JERK_Z


def test_the_table_sets_limits_an_overlay_keeps_the_base_ones_and_no_table_keeps_the_defaults(tmp_path: Path) -> None:
    f = tmp_path / "v.toml"
    f.write_text('extends = "bluerov2"\n[reference]\naccel_m_s2 = 0.2\nsource = "a test"\n')
    params = load_vehicle(f)
    limits = reference_limits(f, params)
    assert limits.accel_m_s2 == 0.2 and limits.speed_down_m_s == reference_limits("bluerov2", params).speed_down_m_s
    assert reference_limits(f, params, {"jerk_m_s3": 1.5}).jerk_m_s3 == 1.5
    leonard = load_vehicle("leonard")  # no [reference] table: the thrust margin's limits
    assert reference_limits("leonard", leonard) == default_limits(leonard)


@pytest.mark.parametrize(
    "table,key,words",
    [
        ("accel = 0.2", "reference.accel", "unknown key"),
        ("accel_m_s2 = -1", "reference.accel_m_s2", "must be > 0"),
        ('jerk_m_s3 = "fast"', "reference.jerk_m_s3", "expected a number"),
        ("accel_m_s2 = 5.0", "reference.accel_m_s2", "would saturate"),
    ],
)
def test_a_bad_table_is_refused_naming_the_file_and_the_key(tmp_path: Path, table: str, key: str, words: str) -> None:
    f = tmp_path / "v.toml"
    f.write_text(f'extends = "bluerov2"\n[reference]\n{table}\n')
    params = load_vehicle(f)
    with pytest.raises(ConfigError, match=words) as err:
        reference_limits(f, params)
    assert err.value.path == str(f) and err.value.key == key


def test_command_line_overrides_are_checked_the_same_way() -> None:
    params = load_vehicle("bluerov2")
    with pytest.raises(ConfigError, match="--reference: speed_up_m_s: .*would saturate"):
        reference_limits("bluerov2", params, reference_items(["speed_up_m_s=5"]))
    for item, words in (("accel", "KEY=VALUE"), ("acc=1", "'acc': unknown limit"), ("accel_m_s2=x", "a number")):
        with pytest.raises(ValueError, match=words):
            reference_items([item])
