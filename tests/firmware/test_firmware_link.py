"""The MAVLink link on the real ArduSub 4.7 firmware (SITL): handshake, rates, arming, modes, GCS id, holds.

One firmware for the module (``make_rig``); the tests run in file order on it.
Closed-loop holds use the ``ardusub_sitl`` preset and its shipped gains, the
depth fused with the firmware's EKF vertical speed.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest

from drivers.ardusub.mixing import mix
from drivers.mavlink.connection import mavlink_connection
from groundstation.control.estimation.depth_fusion import FusionParams
from groundstation.core.types import ThrusterCommand
from groundstation.firmware.rig import COLUMNS, Sampler, SitlRig
from tests.firmware.conftest import make_loop, require_sitl
from tests.helpers import wait_for

REPO = Path(__file__).resolve().parents[2]

pytestmark = [require_sitl, pytest.mark.slow]


@pytest.fixture(scope="module")
def rig(make_rig) -> SitlRig:  # type: ignore[no-untyped-def]
    return make_rig()


def test_submarine_heartbeat_boots_disarmed_in_manual_with_our_gcs_id(rig: SitlRig) -> None:
    link = rig.link
    assert link is not None and link.connected
    d = link.stats().detail
    assert d["mode"] == 19 and d["vehicle_armed"] == 0.0  # MANUAL, disarmed
    wait_for(lambda: "param:MAV_GCS_SYSID" in link.stats().detail, 10.0, what="MAV_GCS_SYSID read back")
    d = link.stats().detail
    assert d["param:MAV_GCS_SYSID"] == 200.0  # from the EXTRA.parm the rig wrote
    assert "param:SYSID_MYGCS" not in d  # the 4.1-4.5 name does not exist in 4.7
    assert d["surface_source:vehicle BARO2_GND_PRESS"] == 1.0 and 900 < d["surface_pressure_hpa"] < 1100
    assert d["pilot_gain"] == pytest.approx(0.5)  # JS_GAIN_DEFAULT read from the vehicle


def test_requested_message_rates_are_delivered_and_reported(rig: SitlRig) -> None:
    link = rig.link
    assert link is not None
    wait_for(lambda: link.stats().detail.get("rate_hz:SCALED_PRESSURE2", 0) > 50, 20.0, what="the asked-for depth rate")
    before, t0 = link.stats().detail["depth_readings"], time.monotonic()
    time.sleep(3.0)
    d = link.stats().detail
    readings_hz = (d["depth_readings"] - before) / (time.monotonic() - t0)
    print(
        {k: round(v, 1) for k, v in d.items() if k.startswith(("rate_hz:", "requested_hz:"))},
        f"depth readings {readings_hz:.1f} Hz",
    )
    assert d["requested_hz:SCALED_PRESSURE2"] == 100.0 and d["requested_hz:ATTITUDE"] == 100.0
    assert d["rate_hz:SCALED_PRESSURE2"] > 50 and d["rate_hz:ATTITUDE"] > 50 and d["rate_hz:VFR_HUD"] > 50
    assert d["rate_hz:GLOBAL_POSITION_INT"] > 50 and d["rate_hz:EKF_STATUS_REPORT"] > 5
    assert 3.0 < readings_hz < 15.0  # ArduSub reads the sensor at 10 Hz, whatever rate it sends at
    assert d["rate_hz:LOCAL_POSITION_NED"] == 0.0  # no EKF origin (no GPS): not sent
    t = link.latest()
    assert t is not None and math.isfinite(t.vehicle_depth_rate_m_s) and d["nav_source:VFR_HUD"] == 1.0
    assert d["ekf_vz_valid"] == 1.0  # the rig waited for the EKF's vertical velocity to converge


def test_arm_disarm_and_mode_changes_are_acknowledged(rig: SitlRig) -> None:
    link = rig.link
    assert link is not None
    wait_for(
        lambda: link.request_arm(True, 3.0) == (True, "accepted"),
        30.0,
        what="an accepted arm (pre-arm checks pass ~1 s after boot)",
    )
    wait_for(lambda: link.stats().detail["vehicle_armed"] == 1.0, 10.0, what="armed in the heartbeat")
    assert link.request_mode("ALT_HOLD", 5.0) == (True, "accepted")
    wait_for(lambda: link.stats().detail["mode"] == 2.0, 10.0, what="ALT_HOLD in the heartbeat")
    assert link.request_mode("MANUAL", 5.0) == (True, "accepted")
    wait_for(lambda: link.stats().detail["mode"] == 19.0, 10.0, what="MANUAL in the heartbeat")
    assert link.request_mode("NO_SUCH_MODE")[0] is False
    assert link.request_arm(False, 5.0) == (True, "accepted")
    wait_for(lambda: link.stats().detail["vehicle_armed"] == 0.0, 10.0, what="disarmed in the heartbeat")


def test_pilot_input_is_obeyed_from_our_gcs_id_only(rig: SitlRig) -> None:
    link, admin = rig.link, rig.admin
    assert link is not None and admin is not None
    wait_for(lambda: link.request_arm(True, 3.0)[0], 30.0, what="armed")

    def push(sysid: int) -> tuple[int, ...]:
        if link.stats().detail["vehicle_armed"] != 1.0:  # e.g. disarmed by its pilot-input failsafe meanwhile
            link.request_arm(True, 3.0)
        for _ in range(25):  # full down on the firmware's second port (TCP), as ``sysid``
            admin.send("manual_control", 1, 0, 0, 0, 0, 0, source_system=sysid)
            time.sleep(0.02)
        return link.servo_pwm()

    assert push(250)[4:6] == (1500, 1500)  # not MAV_GCS_SYSID: ignored ...
    assert link.stats().detail["vehicle_armed"] == 1.0  # ... by an armed vehicle
    wait_for(lambda: push(200)[4] > 1600, 30.0, what="the same input obeyed from MAV_GCS_SYSID 200")
    wait_for(
        lambda: admin.send("manual_control", 1, 0, 0, 500, 0, 0, source_system=200) or link.servo_pwm()[4] == 1500,
        10.0,
        what="neutral again",
    )
    down = mix(link.encoder.mixer, (0.0, 0.0, 0.0, -0.3, 0.0, 0.0))  # throttle axis -0.3 from our link

    def pushed() -> bool:
        link.send(ThrusterCommand(1, down, -1, True))
        s = link.servo_pwm()
        return len(s) > 5 and s[4] > 1600 and s[5] > 1600

    wait_for(pushed, 10.0, what="our MANUAL_CONTROL reaching the vertical thrusters")
    link.send(ThrusterCommand(2, (0.0,) * 6, -1, True))


@pytest.mark.parametrize("controller", ["pd", "rpd", "pid"])
def test_each_controller_reaches_and_holds_the_depth(rig: SitlRig, controller: str) -> None:
    loop = make_loop(rig, controller, depth_m=1.0)
    sampler = Sampler(rig)
    try:
        ok, reason = loop.arm_when_ready(15.0)
        assert ok, reason
        sampler.label, sampler.loop = controller, loop
        loop.run(loop.t_s + 15.0)
    finally:
        sampler.stop()
    assert loop.safety.state.value == "ARMED", loop.safety.reason
    col = {c: i for i, c in enumerate(COLUMNS)}
    rows = np.array(
        [
            [r[col["t_s"]], r[col["depth_meas_m"]], r[col["truth_depth_m"]], r[col["force_servo_n"]]]
            for r in sampler.rows
            if r[col["label"]] == controller
        ],
        dtype=float,
    )
    last = rows[rows[:, 0] > rows[-1, 0] - 6.0]  # the last 6 s
    mean_err, sd, force_sd = np.mean(last[:, 1]) - 1.0, np.std(last[:, 2]), np.nanstd(last[:, 3])
    print(f"{controller}: mean err {1e3 * mean_err:.1f} mm, true-depth sd {1e3 * sd:.1f} mm, force sd {force_sd:.2f} N")
    assert abs(mean_err) < 0.06 and sd < 0.03  # reached 1 m and holds it
    assert force_sd < 6.0  # no limit cycle (24 N sd before the fused depth rate)


@pytest.mark.parametrize("fusion", ["auto", "model", "imu"])
def test_rpd_holds_through_a_15_newton_buoyancy_step(rig: SitlRig, fusion: str) -> None:
    """With the complementary filter (default), the heave-model Kalman filter fed the applied
    force (``--fusion mode=model``) and the IMU-aided filter on the firmware's HIGHRES_IMU
    (``--fusion mode=imu``, flown as shipped for it: ``ardusub_sitl_imu.toml`` and
    ``--actuation-delay 0.03``): back at the depth, no limit cycle."""
    assert rig.admin is not None
    # grace 3 s: on a loaded machine the SITL's heartbeat has gone missing for ~3 s (the link then
    # reports it lost); that is not this test's subject (the failsafe tests are), so it resumes
    imu = fusion == "imu"  # the configuration shipped for it: its gains file and the firmware's 30 ms
    loop = make_loop(
        rig,
        "rpd",
        depth_m=1.0,
        fusion=FusionParams(mode=fusion),
        grace_s=3.0,  # type: ignore[arg-type]
        gains=str(REPO / "config" / "controllers" / "ardusub_sitl_imu.toml") if imu else None,
        actuation_delay_s=0.03 if imu else 0.0,
    )
    if fusion == "model":
        assert loop.estimator.depth.kalman is not None
    ok, reason = loop.arm_when_ready(15.0)
    assert ok, reason
    loop.run(loop.t_s + 8.0)
    depths: list[float] = []
    forces: list[float] = []
    estimates: list[float] = []
    imu_used: list[bool] = []
    try:
        rig.admin.set_param("SIM_BUOYANCY", 16.0)
        end = loop.t_s + 10.0
        while loop.t_s < end:
            loop.run(loop.t_s + 0.1)
            depths.append(rig.truth_depth())
            forces.append(loop.last_force_n)
            estimates.append(loop.estimator.measurement().eta[2])
            if fusion == "imu":
                imu_used.append(loop.estimator.depth.using_imu)
    finally:
        rig.admin.set_param("SIM_BUOYANCY", 1.0)
    assert loop.safety.state.value == "ARMED", loop.safety.reason
    if fusion == "imu":  # the firmware streams HIGHRES_IMU at the control rate and the filter took it
        assert rig.link is not None and rig.link.stats().detail.get("rate_hz:HIGHRES_IMU", 0.0) > 20.0
        assert np.mean(imu_used) > 0.9
    dev = np.array(depths) - np.mean(depths[-20:])
    force = np.array(forces[-50:])
    print(
        f"rpd ({fusion}) through +15 N: largest deviation {1e3 * np.max(np.abs(dev)):.1f} mm, "
        f"force sd over the last 5 s {np.std(force):.2f} N"
    )
    assert np.max(np.abs(dev)) < 0.08
    assert abs(np.mean(estimates[-20:]) - 1.0) < 0.02 and np.std(force) < 3.0  # back, and no limit cycle


def test_z_yaw_holds_depth_and_turns_the_heading_in_manual(rig: SitlRig) -> None:
    """MANUAL mode carries the loop's heading control: the yaw axis (r) of MANUAL_CONTROL, mixed by ArduSub."""
    assert rig.admin is not None and rig.link is not None
    wait_for(lambda: math.isfinite(rig.admin.truth_yaw_rad) and rig.link.latest() is not None, 10.0, what="a heading")
    yaw0 = math.degrees(rig.link.latest().yaw_rad)
    target = (yaw0 + 60.0 + 180.0) % 360.0 - 180.0
    loop = make_loop(rig, "rpd", depth_m=1.0, axes="z,yaw", heading=f"+heading:6={target:.1f}")
    ok, reason = loop.arm_when_ready(15.0)
    assert ok, reason
    armed_s = loop.t_s  # the trajectory's clock starts at the arming
    rows = []
    while loop.t_s < armed_s + 22.0:
        loop.run(loop.t_s + 0.1)
        rows.append((loop.t_s - armed_s, rig.truth_depth(), rig.admin.truth_yaw_rad, loop.last.telemetry.yaw_rad))
    assert loop.safety.state.value == "ARMED", loop.safety.reason
    t, depth, yaw_true, yaw_vehicle = (np.array(c) for c in zip(*rows))
    turned = t > 16.0  # the 60 deg turn (3 s at 20 deg/s) is over by 9 s; the last 6 s
    yaw_err = np.degrees(np.angle(np.exp(1j * (yaw_vehicle[turned] - math.radians(target)))))
    true_turn = np.degrees(np.angle(np.exp(1j * (yaw_true[turned] - yaw_true[0]))))
    print(
        f"z,yaw: heading error {np.mean(yaw_err):+.1f} deg (sd {np.std(yaw_err):.1f}), true turn "
        f"{np.mean(true_turn):.1f} deg, true-depth sd {1e3 * np.std(depth[turned]):.1f} mm"
    )
    assert np.max(np.abs(yaw_err)) < 5.0 and abs(np.mean(true_turn) - 60.0) < 8.0  # turned and holds it
    assert np.std(depth[turned]) < 0.03  # and the depth through it


def test_the_tlog_holds_both_directions(rig: SitlRig) -> None:
    link = rig.link
    assert link is not None
    path = link._conn.tlog.path if link._conn.tlog is not None else None
    assert path is not None
    link._conn.flush_tlog()
    log = mavlink_connection(str(path))
    seen: set[tuple[str, int]] = set()
    last_stamp = 0.0
    while (msg := log.recv_match(type=["HEARTBEAT", "MANUAL_CONTROL", "COMMAND_ACK", "SCALED_PRESSURE2"])) is not None:
        seen.add((msg.get_type(), msg.get_srcSystem()))
        assert msg._timestamp >= last_stamp - 1.0
        last_stamp = msg._timestamp
    log.close()
    assert {
        ("HEARTBEAT", 1),
        ("HEARTBEAT", 200),
        ("MANUAL_CONTROL", 200),
        ("COMMAND_ACK", 1),
        ("SCALED_PRESSURE2", 1),
    } <= seen
