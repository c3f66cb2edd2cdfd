"""Presets carry what the vehicle flies with (config/flight.py): defaults, overrides, sources, errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from groundstation.config.flight import resolve_flight
from groundstation.config.gains import controller_factory
from groundstation.config.load import ConfigError, depth_rating_m, load_vehicle
from groundstation.control.estimation.depth_fusion import fusion_params

MAV = "mavlink:udpin:127.0.0.1:14550"


def test_ardusub_sitl_with_no_flags_flies_the_best_known_configuration() -> None:
    s = resolve_flight("ardusub_sitl", MAV, {})
    assert s.axes == "z,yaw"
    assert fusion_params(s.fusion).mode == "imu"
    assert s.actuation_delay_s == pytest.approx(0.03)
    assert s.gains_file is not None and s.gains_file.name == "ardusub_sitl_imu.toml"
    assert s.realtime is True
    assert s.esc_zone_us == 25
    assert s.down_correction_s == pytest.approx(2.0) and "ardusub_sitl.toml" in s.sources["down_correction_s"]
    for key in ("axes", "fusion", "actuation_delay_s", "gains", "realtime"):
        assert s.sources[key].startswith("preset ") and "ardusub_sitl.toml" in s.sources[key], key
    header = s.header()
    assert "axes=z,yaw (preset" in header and "realtime=on (preset" in header


def test_flags_override_the_preset_and_say_so() -> None:
    s = resolve_flight(
        "ardusub_sitl",
        MAV,
        {"axes": "z", "fusion": ["mode=auto"], "actuation_delay_s": 0.0, "realtime": False, "gains": None},
    )
    assert (s.axes, s.actuation_delay_s, s.realtime) == ("z", 0.0, False)
    assert fusion_params(s.fusion).mode == "auto"
    assert s.sources["axes"] == "flag --axes"
    assert s.sources["realtime"] == "flag --realtime"
    assert "flag --fusion" in s.sources["fusion"]
    off = resolve_flight("ardusub_sitl", MAV, {"down_correction_s": 0.0})
    assert off.down_correction_s == 0.0 and off.sources["down_correction_s"] == "flag --down-correction"
    assert "down_correction_s=0 (flag --down-correction)" in off.header()


def test_the_simulator_path_ignores_the_flight_tables() -> None:
    """Over zenoh the preset's [control]/[estimator]/[link] do not apply (Table I and the simulator unchanged)."""
    for vehicle in ("ardusub_sitl", "leonard", "bluerov2_heavy"):
        s = resolve_flight(vehicle, "zenoh", {})
        assert (s.axes, s.fusion, s.actuation_delay_s, s.realtime) == ("z", {}, 0.0, False), vehicle
        assert s.sources["axes"] == "default"
    leonard = resolve_flight("leonard", "zenoh", {})
    assert leonard.gains_file is not None and leonard.gains_file.name == "leonard.toml"


def test_a_real_link_is_real_time_by_default() -> None:
    s = resolve_flight("leonard", MAV, {})
    assert s.realtime is True and s.sources["realtime"] == "default for a real link"


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_an_overlay_inherits_and_overrides_along_its_extends_chain(tmp_path: Path) -> None:
    gains = _write(tmp_path / "mine.toml", "[rpd]\nkp_n_m = 200.0\nkd_n_s_m = 90.0\n")
    overlay = _write(
        tmp_path / "x.toml",
        'extends = "ardusub_sitl"\n[vehicle]\nname = "x"\n'
        '[control]\ngains = "mine.toml"\n[gains.rpd]\nk1 = 30.0\nk2 = 225.0\n'
        "[link]\nactuation_delay_s = 0.05\n",
    )
    s = resolve_flight(str(overlay), MAV, {})
    assert s.actuation_delay_s == pytest.approx(0.05) and str(overlay) in s.sources["actuation_delay_s"]
    assert s.axes == "z,yaw" and "ardusub_sitl.toml" in s.sources["axes"]  # from the base
    assert s.gains_file == gains
    assert s.inline_gains == {"rpd": {"k1": 30.0, "k2": 225.0}}
    params = load_vehicle(overlay)
    make, _ = controller_factory(params, str(overlay), s.gains_file, s.inline_gains)
    got = make("rpd", None).gains()
    assert (got["kp_n_m"], got["kd_n_s_m"], got["k1"], got["k2"]) == (200.0, 90.0, 30.0, 225.0)


@pytest.mark.parametrize(
    ("body", "key"),
    [
        ('[control]\naxes = "z,sideways"\n', "control.axes"),
        ("[control]\nspeed = 3\n", "control.speed"),
        ('[control]\ngains = "no_such_gains_file"\n', "control.gains"),
        ("[link]\nactuation_delay_s = 5.0\n", "link.actuation_delay_s"),
        ('[link]\nrealtime = "yes"\n', "link.realtime"),
        ('[link]\nwrench_mapping = "magic"\n', "link.wrench_mapping"),
        ("[link]\ndown_correction_s = -2.0\n", "link.down_correction_s"),
        ("[estimator]\nimu_accel_psd = -1.0\n", "estimator"),
        ("[estimator]\nwhatever = 1.0\n", "estimator"),
        ("[gains.nonsense]\nkp_n_m = 1.0\n", "gains.nonsense"),
    ],
)
def test_a_bad_flight_table_is_one_line_naming_file_and_key(tmp_path: Path, body: str, key: str) -> None:
    bad = _write(tmp_path / "bad.toml", f'extends = "ardusub_sitl"\n{body}')
    with pytest.raises(ConfigError) as err:
        resolve_flight(str(bad), MAV, {})
    assert err.value.key == key, str(err.value)
    assert "\n" not in str(err.value)


def test_the_loader_accepts_the_flight_tables_and_the_depth_rating(tmp_path: Path) -> None:
    assert depth_rating_m("bluerov2") == 100.0
    assert depth_rating_m("leonard") == float("inf")
    bad = _write(tmp_path / "bad.toml", 'extends = "bluerov2"\n[vehicle]\nmax_depth_m = -3.0\n')
    with pytest.raises(ConfigError, match="max_depth_m"):
        load_vehicle(bad)


def test_a_lockstep_run_is_not_real_time_unless_asked() -> None:
    assert resolve_flight("ardusub_sitl", MAV, {}, lockstep=True).realtime is False
    assert resolve_flight("ardusub_sitl", MAV, {"realtime": True}, lockstep=True).realtime is True


@pytest.mark.parametrize(
    ("extra", "says"),
    [
        ([], "reference=speed_down_m_s=0.3,speed_up_m_s=0.3,accel_m_s2=0.5,jerk_m_s3=1 (preset "),
        (["--reference", "jerk_m_s3=2"], "jerk_m_s3=2 (flag --reference, preset "),
        (["--reference", "off"], "reference=off (flag --reference)"),
    ],
)
def test_the_run_header_says_the_depth_change_limits_and_their_source(extra: list[str], says: str) -> None:
    from groundstation.cli.parser import parse
    from groundstation.runtime.run import depth_change_header

    args, _ = parse(["run", "--vehicle", "ardusub_sitl", "--link", MAV, *extra])
    assert says in depth_change_header(args)


def test_a_preset_without_limits_says_they_come_from_the_thrust_margin() -> None:
    from groundstation.cli.parser import parse
    from groundstation.runtime.run import depth_change_header

    args, _ = parse(["run", "--vehicle", "leonard"])
    assert "(default (the vehicle's thrust margin))" in depth_change_header(args)
