"""The pure parts of ``groundstation commission``: checks, measurements, the thruster scale, the twin."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from drivers.ardusub.mixing import ardusub_frame
from groundstation.commission import checks, measure, model
from groundstation.commission.twin import TwinLink, TwinSensors
from groundstation.commission.vehicle import Row
from groundstation.config.load import load_vehicle
from groundstation.core.types import Telemetry, ThrusterCommand
from sim_vehicle.scenario import Scenario


def test_the_frame_check_finds_flipped_thrusters_and_other_frames() -> None:
    sitl, blue, heavy = (load_vehicle(v) for v in ("ardusub_sitl", "bluerov2", "bluerov2_heavy"))
    assert checks.allocation_flips(sitl.allocation, ardusub_frame("vectored").factors) == ((), ())
    assert checks.allocation_flips(blue.allocation, ardusub_frame("vectored").factors) == ((0, 1, 2, 3), ())
    # the Heavy preset's signs are ArduSub's with MOT_1..8_DIRECTION -1,-1,-1,-1,-1,1,1,-1 (its header)
    dirs = (-1, -1, -1, -1, -1, 1, 1, -1)
    assert checks.allocation_flips(heavy.allocation, ardusub_frame("vectored_6dof", dirs).factors) == ((), ())
    facts = checks.LinkFacts(heartbeat=True, frame_config=2.0, motor_functions={n: n for n in range(1, 9)})
    fc, problems = checks.frame_check(facts, blue, "bluerov2")
    assert fc is None and len(problems) == 1
    assert "a preset for another frame" in problems[0] and "start from bluerov2_heavy" in problems[0]
    facts = checks.LinkFacts(heartbeat=True, frame_config=1.0, motor_functions={n: n for n in range(1, 7)})
    fc, problems = checks.frame_check(facts, blue, "bluerov2")
    assert problems == [] and fc is not None and fc.flipped == (0, 1, 2, 3)
    # the Heavy's frame with its eighth motor on no servo (ArduSub's SITL files put the camera mount on SERVO8)
    heavy_facts = checks.LinkFacts(heartbeat=True, frame_config=2.0, motor_functions={n: n for n in range(1, 8)})
    _, problems = checks.frame_check(heavy_facts, heavy, "bluerov2_heavy")
    assert "no servo output carries Motor8 (40)" in problems[0] and "SERVO8_FUNCTION 40" in problems[0]
    _, problems = checks.frame_check(checks.LinkFacts(heartbeat=True, frame_config=5.0), blue, "bluerov2")
    assert "FRAME_CONFIG 5 (simplerov_4)" in problems[0]


def _good_facts() -> checks.LinkFacts:
    return checks.LinkFacts(
        heartbeat=True,
        requested_hz={n: 100.0 for n in checks.CHECKED_STREAMS},
        delivered_hz={n: 99.0 for n in checks.CHECKED_STREAMS},
        imu=True,
        ekf_ready=True,
        gcs_sysid=200.0,
    )


def test_each_link_problem_is_one_line_with_what_to_set() -> None:
    url = "mavlink:udpin:127.0.0.1:1"
    assert checks.link_problems(_good_facts(), url) == []
    assert "no HEARTBEAT" in checks.link_problems(checks.LinkFacts(), url)[0]
    cases = {
        "imu": ("a link without IMU", lambda f: setattr(f, "imu", False)),
        "armed": ("disarm it", lambda f: setattr(f, "armed", True)),
        "ekf": ("wait for the EKF", lambda f: setattr(f, "ekf_ready", False)),
        "sysid": ("set MAV_GCS_SYSID 200", lambda f: setattr(f, "gcs_sysid", 255.0)),
        "signing": ("--signing-key", lambda f: setattr(f, "vehicle_signs", True)),
        "stream": (
            "SCALED_PRESSURE2: asked for 100 Hz, delivered 2.0 Hz",
            lambda f: f.delivered_hz.update(SCALED_PRESSURE2=2.0),
        ),
    }
    for name, (words, spoil) in cases.items():
        facts = _good_facts()
        spoil(facts)
        problems = checks.link_problems(facts, url)
        assert len(problems) == 1 and words in problems[0] and "\n" not in problems[0], name
    facts = _good_facts()
    facts.gcs_sysid = 255.0
    assert checks.link_problems(facts, url, set_gcs_sysid=True) == []


def test_a_depth_range_outside_the_vehicle_is_refused() -> None:
    assert checks.depth_problems(0.6, 1.6, 100.0, {}) == []
    assert "rated 100 m" in checks.depth_problems(0.6, 150.0, 100.0, {})[0]
    assert "hull breaches" in checks.depth_problems(0.1, 1.0, 100.0, {})[0]
    assert "need 0 <= --min-depth < --max-depth" in checks.depth_problems(2.0, 1.0, 100.0, {})[0]
    fence = {"FENCE_ENABLE": 1.0, "FENCE_TYPE": 1.0, "FENCE_ALT_MIN": -1.2}
    assert "depth fence" in checks.depth_problems(0.6, 1.6, 100.0, fence)[0]


def _rows(t: np.ndarray, accel: np.ndarray, depth: np.ndarray | None = None, phase: str = "p") -> list[Row]:
    """Samples whose IMU integral has acceleration ``accel`` (one IMU sample per row)."""
    v = np.concatenate([[0.0], np.cumsum(0.5 * (accel[1:] + accel[:-1]) * np.diff(t))])
    depth = depth if depth is not None else np.zeros_like(t)
    return [
        Row(
            float(ti),
            phase,
            math.nan,
            Telemetry(
                i,
                float(z),
                float(ti),
                imu_velocity_down_m_s=float(vi),
                imu_stamp_s=float(ti),
                vehicle_depth_rate_m_s=0.0,
            ),
            float(z) - 0.01,
            float(z) + 0.06,
        )
        for i, (ti, vi, z) in enumerate(zip(t, v, depth))
    ]


def test_imu_and_depth_noise_are_measured_from_the_samples() -> None:
    rng = np.random.default_rng(1)
    t = np.arange(0.0, 10.0, 0.01)
    rows = _rows(t, 0.02 + 0.05 * rng.standard_normal(t.size))
    imu = measure.imu_noise(rows)
    assert imu.bias_m_s2 == pytest.approx(0.02, abs=0.01)
    assert imu.sd_m_s2 == pytest.approx(0.05, rel=0.15)
    assert imu.psd == pytest.approx(imu.sd_m_s2**2 * 0.01, rel=0.01)
    knocked = 0.02 + 0.05 * rng.standard_normal(t.size)
    knocked[::97] += 3.0  # a few jumps (a late attitude, a knock) are not the sensor's noise
    assert measure.imu_noise(_rows(t, knocked)).sd_m_s2 == pytest.approx(0.05, rel=0.15)
    # 10 Hz readings, each repeated at 100 Hz, 12 mm noise about 1.0 m
    readings = 1.0 + 0.012 * rng.standard_normal(100)
    depth = np.repeat(readings, 10)
    stamp_rows = [
        Row(
            r.t_s,
            "h",
            math.nan,
            Telemetry(r.telemetry.seq, float(z), float(np.floor(r.t_s * 10) / 10)),
            float(z) - 0.01,
            float(z) + 0.06,
        )
        for r, z in zip(rows, depth)
    ]
    d = measure.depth_noise(stamp_rows)
    assert d.readings == 100 and d.rate_hz == pytest.approx(10.0, rel=0.02)
    assert d.sd_m == pytest.approx(0.012, rel=0.2)
    assert d.offset_ekf_m == pytest.approx(0.01) and d.offset_truth_m == pytest.approx(-0.06)


def test_the_actuation_delay_is_the_half_way_response_time() -> None:
    t = np.arange(0.0, 3.0, 0.01)
    edges = [1.0, 2.0]
    accel = np.where((t >= 1.035) & (t < 2.035), 0.3, 0.0)  # acts 35 ms after the command
    delays = measure.actuation_delay(_rows(t, accel), edges, plateau_s=(0.1, 0.3))
    assert delays == pytest.approx([0.035, 0.035], abs=0.011)


def test_the_zero_zone_lies_between_the_still_and_the_moving_inputs() -> None:
    windows = [
        measure.ZoneWindow(s * us / 400.0, (0.05 if us > 25 else 0.0) * s, 0.001)
        for us in (15, 22, 30, 38)
        for s in (1, -1)
    ]
    assert measure.zero_zone(windows) == pytest.approx(26.0)
    assert math.isnan(measure.zero_zone([measure.ZoneWindow(0.05, 0.1, 0.001)]))


def test_step_forces_recover_force_per_mass_and_drag() -> None:
    """Simulated steps of m v' = F - D v|v| come back as F/m and D/m (the thrust map then per direction)."""
    m, drag, k = 10.5, 69.0, 103.0
    steps = []
    for level in (0.0, 0.2, -0.2, 0.3, -0.3):
        force = -k * level * abs(level) - 0.63  # + down; throttle up pushes up; the net buoyancy floats it
        t = np.arange(0.0, 1.2, 0.01)
        v = np.zeros_like(t)
        for i in range(1, t.size):
            v[i] = v[i - 1] + 0.01 * (force - drag * v[i - 1] * abs(v[i - 1])) / m
        accel = np.gradient(v, t)
        steps.append((level, _rows(t, accel)))
    sf = measure.step_forces(steps, skip_s=0.0)
    assert sf.drag_per_mass == pytest.approx(drag / m, rel=0.05)
    tmap = measure.thrust_map(sf, 0.06)
    assert tmap.c_up_per_kg == pytest.approx(k / m, rel=0.03) and tmap.c_down_per_kg == pytest.approx(k / m, rel=0.03)
    fit = model.thruster_model(load_vehicle("bluerov2"), tmap, sf, 25.0)
    assert fit.mass_kg == pytest.approx(2 * 51.5 / (k / m), rel=0.03)  # scaled by the base's forward thrust
    assert fit.max_forward_n == pytest.approx(fit.max_reverse_n, rel=0.05)


def test_the_twin_link_delays_commands_and_reports_an_imu() -> None:
    params = load_vehicle("ardusub_sitl")
    link = TwinLink(params, Scenario(), seed=1, control_period_s=0.01, sensors=TwinSensors(delay_ticks=3), rng_seed=1)
    link.reset(depth_m=1.0, seed=1)
    push = ThrusterCommand(0, (0.0, 0.0, 0.0, 0.0, 0.8, 0.8), -1, True)  # both verticals down hard
    first = link.latest()
    assert first is not None and math.isfinite(first.imu_velocity_down_m_s)
    v0 = first.imu_velocity_down_m_s
    for k in range(3):
        link.send(push)
        t = link.latest()
        assert t is not None and t.imu_velocity_down_m_s - v0 < 0.002, k  # not acting yet (buoyancy only)
    for _ in range(5):
        link.send(push)
    t = link.latest()
    assert t is not None and t.imu_velocity_down_m_s - v0 > 0.05


def _heave_fit(mass: float, quad: float, net: float) -> Any:
    from groundstation.identify.fit import HEAVE, AxisFit, Estimate, Excitation

    def est(name: str, v: float, unit: str, trusted: bool = True) -> Estimate:
        return Estimate(name, v, abs(v) * 0.02 + 1e-3, unit, trusted)

    return AxisFit(
        HEAVE,
        {
            "mass_kg": est("mass_kg", mass, "kg"),
            "linear_damping_n_s_m": est("linear_damping_n_s_m", 0.0, "N s/m", False),
            "quadratic_damping_n_s2_m2": est("quadratic_damping_n_s2_m2", quad, "N s^2/m^2"),
            "net_buoyancy_n": est("net_buoyancy_n", net, "N"),
            "delay_s": est("delay_s", 0.01, "s"),
        },
        Excitation(70.0, 0.9, 0.1, 0.3, 0.3),
        0.012,
        np.zeros(3),
        {},
        4.0,
    )


def test_the_written_preset_loads_and_run_takes_it_as_its_defaults(tmp_path: Path) -> None:
    """The commissioned preset: the fitted heave model (a wrong base mass written as the fitted total),
    the measured thrusters, the estimator, the link, the axes and the gains, each with a source."""
    from groundstation.commission.write import preset_text, report_text
    from groundstation.config.flight import resolve_flight
    from groundstation.core.model import heave_params

    base = load_vehicle("bluerov2")
    text = preset_text(
        name="mine",
        base_ref="bluerov2",
        base=base,
        heave=_heave_fit(10.4, 60.0, 0.62),
        yaw=None,
        thrusters={"description": "measured", "max_forward_n": 51.2, "max_reverse_n": 50.1},
        ardusub={"heave_map": {"quadratic_n": 102.0, "zone": 0.0625, "method": "steps"}},
        estimator={"mode": "imu", "imu_accel_psd": 3e-7, "imu_depth_sd_m": 0.011},
        link={"actuation_delay_s": 0.036, "esc_zone_us": 25, "realtime": True},
        axes="z,yaw",
        gains={"rpd": {"kp_n_m": 380.0, "kd_n_s_m": 125.0, "k1": 40.0, "k2": 400.0}},
        gains_source="tuned on the twin",
        commission={"base": "bluerov2", "k_up_n": 103.0},
        sources={"thrusters": "steps", "axes": "frame"},
    )
    path = tmp_path / "mine.toml"
    path.write_text(text)
    params = load_vehicle(path)
    hp = heave_params(params)
    assert (hp.mass_kg, hp.quadratic_damping_n_s2_m2, hp.restoring_n) == pytest.approx((10.4, 60.0, 0.62))
    assert params.mass_kg == pytest.approx(10.4) and params.added_mass[2] == 0.0
    assert "the preset's mass is wrong" in text
    assert params.thruster.max_forward_n == pytest.approx(51.2) and params.thruster.deadband == 0.0
    s = resolve_flight(path, "mavlink:udpin:127.0.0.1:1", {})
    assert (s.axes, s.actuation_delay_s, s.esc_zone_us, s.realtime) == ("z,yaw", 0.036, 25, True)
    assert s.fusion == {"mode": "imu", "imu_accel_psd": 3e-7, "imu_depth_sd_m": 0.011}
    assert s.inline_gains["rpd"]["kp_n_m"] == 380.0
    state = {"name": "mine", "base": "bluerov2", "measure": {"zone_us": 25.0, "actuation_delay_s": 0.036}}
    assert "ESC zero zone | 25 us" in report_text(state, path)


def _smooth_flight(truth: bool, seed: int = 5, white_psd: float = 1e-5, accel_m_s2: float = 0.2) -> list[Row]:
    """A vehicle moving smoothly for 60 s at a hold, its IMU with white noise of density ``white_psd``,
    10 Hz readings with 12 mm of noise; the true depth recorded when ``truth``."""
    rng = np.random.default_rng(seed)
    dt = 0.01
    t = np.arange(0.0, 60.0, dt)
    accel = accel_m_s2 * np.sin(0.5 * t) + 0.5 * accel_m_s2 * np.sin(1.3 * t)
    w = np.concatenate([[0.0], np.cumsum(0.5 * (accel[1:] + accel[:-1]) * dt)])
    z = 1.0 + np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * dt)])
    v_imu = w + np.cumsum(rng.standard_normal(t.size) * math.sqrt(white_psd * dt))
    rows = []
    reading, stamp = z[0], 0.0
    for i, ti in enumerate(t):
        if i % 10 == 0:
            reading, stamp = float(z[i] + 0.012 * rng.standard_normal()), float(ti)
        tel = Telemetry(i, reading, stamp, imu_velocity_down_m_s=float(v_imu[i]), imu_stamp_s=float(ti))
        rows.append(Row(float(ti), "hold", math.nan, tel, math.nan, float(z[i]) if truth else math.nan))
    return rows


def test_without_truth_the_estimator_chosen_predicts_the_readings_best() -> None:
    """No true depth (a vehicle, not a simulator): the density chosen by predicting the readings is the
    right one within a decade, and a far too trusting one predicts worse."""
    choice = measure.choose_estimator(
        _smooth_flight(truth=False), 0.012, accel_candidates=(1e-9, 1e-7, 1e-5, 1e-3), bias_candidates=(1e-9,)
    )
    scores = {a: v for (a, _), v in choice.scores_m.items()}
    assert choice.scored_on == measure.PREDICTION_SCORED
    assert choice.accel_psd in (1e-5, 1e-3) or scores[1e-5] <= 1.05 * scores[choice.accel_psd], scores
    assert scores[1e-9] > scores[1e-5], scores


def test_with_truth_the_estimator_chosen_holds_closest_to_the_true_depth() -> None:
    """A simulator's true depth at the holds: candidates are scored on the estimate's error against it;
    the IMU's true density wins within a decade, a far too trusting and a far too doubting one are worse,
    and the error of the one chosen is well below the readings' 12 mm noise."""
    rows = _smooth_flight(truth=True, accel_m_s2=0.02)
    choice = measure.choose_estimator(
        rows, 0.012, accel_candidates=(1e-9, 1e-7, 1e-5, 1e-3), bias_candidates=(1e-11, 1e-9)
    )
    scores = {a: min(v for (a2, _), v in choice.scores_m.items() if a2 == a) for a in (1e-9, 1e-7, 1e-5, 1e-3)}
    assert choice.scored_on == measure.TRUTH_SCORED
    assert choice.accel_psd in (1e-7, 1e-5), scores
    assert scores[1e-9] > scores[choice.accel_psd] and scores[1e-3] > scores[choice.accel_psd], scores
    assert choice.scores_m[(choice.accel_psd, choice.bias_psd)] < 0.006, scores


def _excitation_rows(reading_scale: float, seed: int = 3) -> list[Row]:
    """75 s of heave excitation (0.4-1.4 m, up to 0.3 m/s), the IMU with a 0.011 m/s^2 bias and white
    noise, 10 Hz readings of ``reading_scale`` x the true depth with 12 mm of noise."""
    rng = np.random.default_rng(seed)
    dt = 0.01
    t = np.arange(0.0, 75.0, dt)
    z = 0.9 + 0.35 * np.sin(0.4 * t) + 0.15 * np.sin(1.1 * t + 1.0)
    w = np.gradient(z, dt)
    v_imu = w - w[0] + 0.011 * t + np.cumsum(rng.standard_normal(t.size) * math.sqrt(1e-8 * dt))
    rows, reading, stamp = [], 0.0, 0.0
    for i, ti in enumerate(t):
        if i % 10 == 0:
            reading, stamp = float(reading_scale * z[i] + 0.012 * rng.standard_normal()), float(ti)
        tel = Telemetry(i, reading, stamp, imu_velocity_down_m_s=float(v_imu[i]), imu_stamp_s=float(ti))
        rows.append(Row(float(ti), "heave", math.nan, tel, math.nan, math.nan))
    return rows


@pytest.mark.parametrize("scale", [1.0, 10042.0 / 9800.0])  # the right water; sea water read as fresh
def test_the_depth_scale_against_the_imu_tells_the_water_the_depth_is_computed_for(scale: float) -> None:
    got = measure.depth_scale(_excitation_rows(scale))
    assert got.ratio == pytest.approx(scale, abs=3.0 * got.stderr) and got.stderr < 0.005, got
    assert got.water_differs() is (scale != 1.0)


def test_a_hold_is_too_little_motion_for_the_depth_scale() -> None:
    rows = _smooth_flight(truth=False, accel_m_s2=0.0005)
    with pytest.raises(ValueError, match="too little vertical motion|too few"):
        measure.depth_scale(rows)


def test_the_report_says_which_water_to_set_when_the_depth_is_computed_for_another(tmp_path: Path) -> None:
    from groundstation.commission.write import report_text

    measured = {"depth_scale": 1.0251, "depth_scale_stderr": 0.004, "depth_specific_gravity": 1.0}
    state = {"name": "mine", "base": "bluerov2", "measure": {**measured, "water_specific_gravity": 1.0251}}
    assert "depth readings' motion / the IMU's | 1.025 |" in report_text(state, tmp_path / "mine.toml")
    assert "Set BARO_SPEC_GRAV" not in report_text(state, tmp_path / "mine.toml")
    state["measure"]["water_differs"] = True
    assert "readings move +2.5 % against the IMU's motion: the vehicle's water is about 1.025" in report_text(
        state, tmp_path / "mine.toml"
    )


def test_the_actuation_delay_shows_through_noise_as_large_as_the_pulse() -> None:
    """ArduSub's SITL Heavy, armed: 0.18 m/s^2 of noise per IMU sample, a pulse of 0.3 m/s^2 that
    ramps in over 20 ms from 30 ms after the command (half-way at 40 ms). Each pulse is found, within
    25 ms, and their median (what commissioning writes) within 10 ms."""
    rng = np.random.default_rng(11)
    t = np.arange(0.0, 8.0, 0.01)
    edges = [1.0, 3.0, 5.0, 7.0]
    accel = np.zeros_like(t)
    for k, e in enumerate(edges):
        ramp = np.clip((t - e - 0.03) / 0.02, 0.0, 1.0) * ((t - e) < 0.35)
        accel += (0.3 if k % 2 == 0 else -0.3) * ramp
    delays = measure.actuation_delay(_rows(t, accel + rng.normal(0.0, 0.18, t.size)), edges)
    assert delays == pytest.approx([0.04] * 4, abs=0.025), delays
    assert float(np.median(delays)) == pytest.approx(0.04, abs=0.01), delays
