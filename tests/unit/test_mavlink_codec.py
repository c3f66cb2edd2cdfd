"""Pure MAVLink codec and ArduSub mixing: exact round trips, mixing inverse, depth calibration."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.ardusub.mixing import (
    AXES,
    AxisForceMap,
    Mixer,
    ardusub_frame,
    axis_wrench,
    calibrate_axis_maps,
    mix,
    mixer_from_allocation,
    wrench_to_axes,
)
from drivers.mavlink import codec
from drivers.mavlink.signing import SigningKeyError, key_fingerprint, key_from_text, load_signing_key
from groundstation.config.load import load_vehicle

HEAVY = load_vehicle("bluerov2_heavy")
CFG = codec.DepthConfig()


# ---- depth ------------------------------------------------------------------------------------
def test_depth_and_pressure_are_exact_inverses_and_use_rho_g() -> None:
    for depth_m in (0.0, 0.3, 1.0, 12.5, 299.0):
        press = codec.pressure_from_depth(depth_m, 1013.25, CFG)
        assert codec.depth_from_pressure(press, 1013.25, CFG) == pytest.approx(depth_m, abs=1e-12)
    # 1 m of fresh water is rho g / 100 hPa
    assert codec.pressure_from_depth(1.0, 1000.0, CFG) - 1000.0 == pytest.approx(997.0 * 9.80665 / 100.0)
    sea = codec.DepthConfig(water_density_kg_m3=codec.SEA_WATER_KG_M3)
    assert codec.depth_from_pressure(1100.0, 1000.0, sea) < codec.depth_from_pressure(1100.0, 1000.0, CFG)


def test_bad_water_density_is_refused() -> None:
    with pytest.raises(ValueError, match="water_density"):
        codec.DepthConfig(water_density_kg_m3=10.0)


def test_surface_calibration_averages_the_first_readings_then_holds() -> None:
    cal = codec.SurfaceCalibration(needed=3)
    for p in (1010.0, 1012.0):
        cal = cal.add(p)
        assert cal.value is None
    cal = cal.add(1014.0)
    assert cal.value == pytest.approx(1012.0)
    assert cal.add(1100.0).value == pytest.approx(1012.0)  # calibrated: later readings ignored


def test_surface_calibration_refuses_a_reading_that_cannot_be_air() -> None:
    cal = codec.SurfaceCalibration(needed=2).add(1013.0).add(1200.0)  # 1200 hPa = ~2 m under water
    assert cal.refused and cal.value is None and cal.count == 1
    assert codec.SurfaceCalibration().add(math.nan).refused


@pytest.mark.parametrize(
    ("depth_m", "stamp_s", "prev", "reason"),
    [
        (math.nan, 1.0, None, "non-finite"),
        (0.5, math.inf, None, "non-finite"),
        (-5.0, 1.0, None, "out of range"),
        (400.0, 1.0, None, "out of range"),
        (0.5, 1.0, (1.0, 0.5), "stale"),
        (0.5, 0.9, (1.0, 0.5), "stale"),
        (1.5, 1.01, (1.0, 0.5), "implausible rate"),
        (0.51, 1.01, (1.0, 0.5), None),
        (20.0, 3.0, (1.0, 0.5), None),  # long gap: no rate check
    ],
)
def test_depth_problems(depth_m: float, stamp_s: float, prev: tuple[float, float] | None, reason: str | None) -> None:
    got = codec.depth_problem(depth_m, stamp_s, prev[1] if prev else None, prev[0] if prev else None, CFG)
    assert got == reason


def test_attitude_problems() -> None:
    assert codec.attitude_problem((0.1, -0.2, 3.0, 0.0, 0.1, -0.1)) is None
    assert codec.attitude_problem((math.nan, 0, 0, 0, 0, 0)) == "non-finite"
    assert codec.attitude_problem((0, 0, 7.0, 0, 0, 0)) == "out of range"
    assert codec.attitude_problem((0, 0, 0, 0, 99.0, 0)) == "out of range"


def test_imu_fields_hold_gravity_in_body_axes_and_the_rates() -> None:
    assert codec.imu_fields(0.0, 0.0, (0.0, 0.0, 0.0)) == (0, 0, -1000, 0, 0, 0, 0, 0, 0, 2000)
    xacc, yacc, zacc, p, q, r, *_ = codec.imu_fields(0.0, math.pi / 6, (0.1, -0.2, 50.0))
    assert (xacc, yacc, zacc) == (500, 0, -866) and (p, q, r) == (100, -200, 32767)


# ---- ArduSub MANUAL_CONTROL / RC --------------------------------------------------------------
def test_manual_control_neutral_and_full_scale_match_ardusub() -> None:
    full = codec.PilotGains(gain=1.0)
    assert codec.manual_control_to_rc(0, 0, 500, 0, 0, 0, full) == {
        1: 1500,
        2: 1500,
        3: 1500,
        4: 1500,
        5: 1500,
        6: 1500,
    }
    rc = codec.manual_control_to_rc(1000, -1000, 1000, 1000, 0, 0, full)
    assert (rc[5], rc[6], rc[3], rc[4]) == (1900, 1100, 1900, 1900)
    half = codec.manual_control_to_rc(1000, 0, 0, 0, 0, 0, codec.PilotGains())  # ArduSub default gain 0.5
    assert (half[5], half[3]) == (1700, 1300)
    rc = codec.manual_control_to_rc(0, 0, 500, 0, 400, -400, full)
    assert (rc[1], rc[2]) == (1900, 1100)  # s -> pitch, t -> roll, raw PWM offsets


@pytest.mark.parametrize(
    "gains", [codec.PilotGains(), codec.PilotGains(gain=1.0), codec.PilotGains(gain=0.8, throttle_gain=0.9)]
)
def test_every_reachable_pwm_round_trips_through_manual_control(gains: codec.PilotGains) -> None:
    for x in range(-1000, 1001, 7):
        pwm = codec.manual_control_to_rc(x, 0, 500, 0, 0, 0, gains)[codec.RC_FORWARD]
        axes = [0.0] * 6
        axes[AXES.index("forward")] = codec.norm_input(pwm)
        x2, _, z2, _, _, _ = codec.axes_to_manual_control(axes, gains)
        assert codec.manual_control_to_rc(x2, 0, z2, 0, 0, 0, gains)[codec.RC_FORWARD] == pwm
        assert z2 == 500 or codec.manual_control_to_rc(0, 0, z2, 0, 0, 0, gains)[3] == 1500
    for z in range(0, 1001, 3):
        pwm = codec.manual_control_to_rc(0, 0, z, 0, 0, 0, gains)[codec.RC_THROTTLE]
        axes = [0.0] * 6
        axes[AXES.index("throttle")] = codec.norm_input(pwm)
        z2 = codec.axes_to_manual_control(axes, gains)[2]
        assert codec.manual_control_to_rc(0, 0, z2, 0, 0, 0, gains)[codec.RC_THROTTLE] == pwm


def test_axes_beyond_the_gain_are_clamped_to_full_stick() -> None:
    gains = codec.PilotGains()  # gain 0.5: full stick is +-200 us
    x, y, z, r, s, t = codec.axes_to_manual_control([0.0, 0.0, -1.0, 1.0, 1.0, -1.0], gains)
    rc = codec.manual_control_to_rc(x, y, z, r, s, t, gains)
    full = codec.manual_control_to_rc(1000, -1000, 1000, -1000, 0, 0, gains)
    assert (rc[5], rc[6], rc[3], rc[4]) == (full[5], full[6], full[3], full[4]) == (1700, 1300, 1700, 1300)


def test_rc_to_axes_maps_rcmap_channels() -> None:
    axes = codec.rc_to_axes({1: 1600, 2: 1400, 3: 1900, 4: 1100, 5: 1700, 6: 1500})
    assert axes == (-0.25, 0.25, -1.0, 1.0, 0.5, 0.0)  # roll=ch2, pitch=ch1, yaw=ch4, thr=ch3, fwd=ch5, lat=ch6
    assert codec.rc_to_axes({}) == (0.0,) * 6
    assert codec.rc_to_axes(codec.axes_to_rc_override((0.1, -0.2, 0.3, -0.4, 0.5, -0.6))) == pytest.approx(
        (0.1, -0.2, 0.3, -0.4, 0.5, -0.6)
    )


def test_rc_override_fields_and_updates_follow_the_ignore_and_release_codes() -> None:
    fields = codec.rc_override_fields({1: 1600, 9: 1400})
    assert len(fields) == 18 and fields[0] == 1600 and fields[1] == 0xFFFF and fields[8] == 1400 and fields[9] == 0
    assert codec.rc_override_updates(fields) == {1: 1600, 9: 1400}
    raw = [0xFFFF] * 8 + [0] * 10
    raw[2], raw[10], raw[11] = 0, 0xFFFE, 0xFFFF
    assert codec.rc_override_updates(raw) == {3: None, 11: None}


# ---- per-thruster PWM -------------------------------------------------------------------------
def test_pwm_and_command_round_trip_exactly_on_the_us_grid() -> None:
    for pwm in range(1100, 1901):
        assert codec.pwm_from_command(codec.command_from_pwm(pwm)) == pwm
        assert codec.pwm_from_command(codec.command_from_pwm(pwm, -1.0), -1.0) == pwm
    assert codec.pwm_from_command(1.5) == 1900 and codec.pwm_from_command(-3.0) == 1100
    assert codec.pwm_from_command(0.25, -1.0) == 1400
    with pytest.raises(ValueError):
        codec.pwm_from_command(math.nan)


def test_thrust_through_the_t200_curve_round_trips_within_one_us() -> None:
    tp = HEAVY.thruster
    for force_n in np.linspace(-tp.max_reverse_n, tp.max_forward_n, 97):
        pwm = codec.pwm_from_thrust(tp, float(force_n))
        assert 1100 <= pwm <= 1900
        lo, hi = codec.thrust_from_pwm(tp, pwm - 1), codec.thrust_from_pwm(tp, pwm + 1)
        assert lo <= force_n + 1e-9 and force_n - 1e-9 <= hi
    assert codec.pwm_from_thrust(tp, 0.0) == 1500


def test_motor_pwm_truncates_like_ardusub() -> None:
    assert codec.motor_pwm(0.0) == 1500 and codec.motor_pwm(1.0) == 1900 and codec.motor_pwm(-1.0) == 1100
    assert codec.motor_pwm(0.0012) == 1500 and codec.motor_pwm(-0.0012) == 1499


# ---- mixing -----------------------------------------------------------------------------------
def test_allocation_mixer_of_the_heavy_has_ardusub_signs_and_unit_peaks() -> None:
    m = mixer_from_allocation(HEAVY.allocation)
    assert m.factors.shape == (8, 6)
    assert np.allclose(np.max(np.abs(m.factors), axis=0), 1.0)
    ardu = ardusub_frame("vectored_6dof", directions=(-1, -1, -1, -1, -1, 1, 1, -1))
    dominant = np.abs(ardu.factors) > 0.0  # wherever ArduSub drives a motor, ours drives it the same way
    assert np.array_equal(np.sign(m.factors[dominant]), np.sign(ardu.factors[dominant]))


def test_mix_is_linear_inside_the_limits_and_clamps_outside() -> None:
    m = mixer_from_allocation(HEAVY.allocation)
    axes = np.array([0.0, 0.0, 0.1, 0.3, 0.2, 0.0])
    assert mix(m, axes) == pytest.approx(tuple(np.clip(m.factors @ axes, -1, 1)))
    assert max(abs(o) for o in mix(m, [0, 0, 1, 1, 1, 1])) == 1.0


def test_vectored_6dof_normalisation_scales_each_group() -> None:
    m = ardusub_frame("vectored_6dof")
    out = mix(m, [0.0, 0.0, 1.0, 0.0, 1.0, 0.0])  # yaw + forward saturate the horizontals: scaled by 1/2
    assert max(abs(o) for o in out[:4]) == pytest.approx(1.0)
    assert out[0] == pytest.approx(0.0) and out[1] == pytest.approx(-1.0)


def test_bad_mixers_are_refused() -> None:
    with pytest.raises(ValueError, match="unknown ArduSub frame"):
        ardusub_frame("octo")
    with pytest.raises(ValueError, match="directions"):
        ardusub_frame("vectored", directions=(1, 1))
    with pytest.raises(ValueError, match=r"\(n, 6\)"):
        Mixer(np.ones((4, 5)))


@pytest.mark.parametrize("vehicle", ["bluerov2_heavy", "bluerov2", "leonard"])
def test_axis_maps_invert_exactly_for_one_axis_at_a_time(vehicle: str) -> None:
    params = load_vehicle(vehicle)
    mixer = mixer_from_allocation(params.allocation)
    maps = calibrate_axis_maps(mixer, params.allocation, params.thruster)
    for a, m in enumerate(maps):
        if not np.any(m.forces):
            continue
        lo, hi = m.limits
        for force in np.linspace(lo, hi, 41):
            u = m.input_from_force(float(force))
            assert m.force_from_input(u) == pytest.approx(force, abs=1e-9 * max(1.0, abs(force)))
            axes = np.zeros(6)
            axes[a] = u
            tau = axis_wrench(mixer, params.allocation, params.thruster, axes)
            on_axis = (-1.0 if AXES[a] == "throttle" else 1.0) * tau[(3, 4, 5, 2, 0, 1)[a]]
            assert on_axis == pytest.approx(force, rel=2e-3, abs=2e-3)  # model vs its interpolated map


def test_heave_wrench_maps_to_throttle_only_and_up_is_negative_z() -> None:
    maps = calibrate_axis_maps(mixer_from_allocation(HEAVY.allocation), HEAVY.allocation, HEAVY.thruster)
    axes = wrench_to_axes(maps, [0, 0, -60.0, 0, 0, 0])  # 60 N up
    assert axes[AXES.index("throttle")] > 0.0
    assert all(axes[i] == 0.0 for i in range(6) if AXES[i] != "throttle")
    assert wrench_to_axes(maps, [0, 0, 1e4, 0, 0, 0])[AXES.index("throttle")] == -1.0  # clamped
    assert wrench_to_axes(maps, [0.0] * 6) == (0.0,) * 6


def test_axis_map_inside_the_deadband_is_zero_and_small_forces_jump_past_it() -> None:
    maps = calibrate_axis_maps(mixer_from_allocation(HEAVY.allocation), HEAVY.allocation, HEAVY.thruster)
    thr = maps[AXES.index("throttle")]
    assert thr.force_from_input(0.05) == 0.0
    assert thr.input_from_force(1e-6) == pytest.approx(HEAVY.thruster.deadband, abs=1e-4)
    assert thr.input_from_force(-1e-6) == pytest.approx(-HEAVY.thruster.deadband, abs=1e-4)
    assert abs(thr.input_from_force(1e-6)) > HEAVY.thruster.deadband


def test_a_non_invertible_axis_map_is_refused() -> None:
    u = np.array([-1.0, 0.0, 0.5, 1.0])
    with pytest.raises(ValueError, match="not invertible"):
        AxisForceMap("forward", u, np.array([-1.0, 0.0, 2.0, 1.0]))
    with pytest.raises(ValueError, match="include 0"):
        AxisForceMap("forward", np.array([-1.0, -0.5, 0.5, 1.0]), np.array([-1.0, -0.5, 0.5, 1.0]))


# ---- link statistics --------------------------------------------------------------------------
def test_seq_tracker_counts_gaps_with_wraparound_and_ignores_backward_jumps() -> None:
    t = codec.SeqTracker()
    for seq in (250, 251, 253, 254, 255, 0, 3):  # lost 252, 1, 2
        t = t.update(seq)
    assert (t.received, t.lost) == (7, 3)
    t = t.update(3).update(200)  # duplicate, then a restarted sender far behind
    assert t.lost == 3
    assert t.loss_fraction == pytest.approx(3 / 12)
    assert t.restarted_by(0) and not t.update(255).restarted_by(0) and not codec.SeqTracker().restarted_by(0)


# ---- signing keys -----------------------------------------------------------------------------
def test_signing_key_sources(tmp_path: object) -> None:
    from pathlib import Path

    d = Path(str(tmp_path))
    raw = bytes(range(200, 232))
    (d / "raw.key").write_bytes(raw)
    (d / "hex.key").write_text(raw.hex() + "\n")
    (d / "pass.key").write_text("correct horse battery staple\n")
    assert load_signing_key(d / "raw.key") == raw
    assert load_signing_key(d / "hex.key") == raw
    assert load_signing_key(d / "pass.key") == key_from_text("correct horse battery staple", "x")
    assert len(load_signing_key(d / "pass.key") or b"") == 32
    assert load_signing_key(None, environ={"RPD_MAVLINK_KEY": raw.hex()}) == raw
    assert load_signing_key(None, environ={}) is None
    (d / "empty.key").write_text("  \n")
    with pytest.raises(SigningKeyError, match="empty"):
        load_signing_key(d / "empty.key")
    with pytest.raises(SigningKeyError, match="cannot read") as err:
        load_signing_key(d / "missing.key")
    assert "missing.key" in str(err.value)
    assert raw.hex() not in key_fingerprint(raw) and len(key_fingerprint(raw)) == 8


def test_link_urls() -> None:
    from drivers.link import LinkError
    from drivers.mavlink.connection import parse_url

    assert parse_url("udpin:0.0.0.0:14550") == ("udpin:0.0.0.0:14550", None)
    assert parse_url("tcp:192.168.2.2:5760") == ("tcp:192.168.2.2:5760", None)
    assert parse_url("serial:/dev/ttyACM0:57600") == ("/dev/ttyACM0", 57600)
    assert parse_url("/dev/ttyUSB0,921600") == ("/dev/ttyUSB0", 921600)
    assert parse_url("/dev/ttyACM0") == ("/dev/ttyACM0", 115200)
    with pytest.raises(LinkError, match="expected"):
        parse_url("http://vehicle")


def test_only_the_next_frame_decides_whether_the_buffer_holds_a_whole_one() -> None:
    from drivers.mavlink.connection import A, _next_frame_is_whole

    mav = A.MAVLink(None, srcSystem=1, srcComponent=1)
    frame = bytes(mav.heartbeat_encode(12, 3, 0, 19, 3).pack(mav))
    assert _next_frame_is_whole(frame) and _next_frame_is_whole(frame + frame[:5])
    assert _next_frame_is_whole(b"\x00junk" + frame[:-1])  # the junk is parsed first, without a read
    assert not _next_frame_is_whole(b"\xfd\x09") and not _next_frame_is_whole(frame[:-1])
    # a start marker declaring 200 bytes, then a short frame's header: pymavlink waits on the first one
    assert not _next_frame_is_whole(bytes([0xFD, 200, 0, 0xFD, 1, 0]) + bytes(20))
    assert not _next_frame_is_whole(bytes([0xFE, 9]))
    # from an offset into the buffer, as the receiver reads it (no copy of the rest)
    buffered = bytearray(frame + frame[:-1])
    assert _next_frame_is_whole(buffered, 0) and not _next_frame_is_whole(buffered, len(frame))
    assert _next_frame_is_whole(buffered, len(buffered))
