"""One scripted MAVLink session against the real ArduSub firmware and against our simulator's face.

The same script (plain pymavlink, as a ground station) runs against both and
reports what it saw: the heartbeat, the default streams, parameters by their
4.7 names, the interval request and the rate it gets (and how often the depth
reading really changes), HIGHRES_IMU (off until asked, then the specific force at rest),
EKF_STATUS_REPORT (its default and requested
rates, the flags' start-up sequence, which gates the ground station's use of
the vehicle's vertical speed, and the flags once converged), arming, the servo outputs for a set of MANUAL_CONTROL
inputs (input scaling and mixing), a mode change, and the pilot-input
failsafe's timing and action. The reports must agree; rates within a band.
"""

from __future__ import annotations

import socket
import time
from typing import Any

import pytest

from drivers.ardusub.sitl import SitlProcess, free_instance
from drivers.host.ports import free_port
from drivers.mavlink.connection import A, mavlink_connection
from groundstation.launch.sim_process import SimProcess
from tests.firmware.conftest import require_sitl

pytestmark = [require_sitl, pytest.mark.slow]
INPUTS = (
    (("z", 300),),
    (("z", 700),),
    (("x", 400),),
    (("y", -300),),
    (("r", 500),),
    (("t", 150),),
    (("z", 250), ("x", -400)),
)


class Script:
    """A ground station (system 200) scripted step by step; every message it hears is kept."""

    def __init__(self, port: int) -> None:
        self.conn = mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=200, source_component=190)
        self.heard: list[tuple[float, Any]] = []
        self._hb = 0.0
        self.manual: dict[str, int] | None = None
        """Pilot input sent at 50 Hz while pumping (None: none)."""

    def pump(self, seconds: float, manual: dict[str, int] | None = None, until: Any = None) -> list[Any]:
        """Listen for ``seconds`` or until ``until(msg)`` (heartbeat at 1 Hz, pilot input at 50 Hz)."""
        manual = manual if manual is not None else self.manual
        start, out, next_mc = time.monotonic(), [], 0.0
        while (now := time.monotonic()) - start < seconds:
            if now - self._hb > 1.0:
                self.conn.mav.heartbeat_send(A.MAV_TYPE_GCS, A.MAV_AUTOPILOT_INVALID, 0, 0, A.MAV_STATE_ACTIVE)
                self._hb = now
            if manual is not None and now >= next_mc:
                f = {"x": 0, "y": 0, "z": 500, "r": 0, "s": 0, "t": 0, **manual}
                self.conn.mav.manual_control_send(1, f["x"], f["y"], f["z"], f["r"], 0, 0, 0b11, f["s"], f["t"])
                next_mc = now + 0.02
            msg = self.conn.recv_match(blocking=True, timeout=0.01)
            if msg is not None and msg.get_srcSystem() == 1:
                out.append(msg)
                self.heard.append((now, msg))
                if until is not None and until(msg):
                    break
        return out

    def command(self, command: int, *params: float, wait_s: float = 3.0) -> int | None:
        p = list(params) + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(1, 1, command, 0, *p)
        for msg in self.pump(wait_s, until=lambda m: m.get_type() == "COMMAND_ACK" and m.command == command):
            if msg.get_type() == "COMMAND_ACK" and msg.command == command:
                return int(msg.result)
        return None

    def param(self, name: str) -> float | None:
        self.conn.mav.param_request_read_send(1, 1, name.encode(), -1)
        for msg in self.pump(1.5, until=lambda m: m.get_type() == "PARAM_VALUE"):
            if msg.get_type() == "PARAM_VALUE" and str(msg.param_id).rstrip("\x00") == name:
                return float(msg.param_value)
        return None


def _rate(msgs: list[Any], kind: str, seconds: float) -> float:
    return sum(1 for m in msgs if m.get_type() == kind) / seconds


def _last(msgs: list[Any], kind: str) -> Any:
    found = [m for m in msgs if m.get_type() == kind]
    return found[-1] if found else None


def run_script(port: int) -> dict[str, Any]:
    """The scripted session; returns the report."""
    s, r = Script(port), {}
    try:
        hb = next(
            (m for m in s.pump(30.0, until=lambda m: m.get_type() == "HEARTBEAT") if m.get_type() == "HEARTBEAT"), None
        )
        assert hb is not None, "no heartbeat"
        r["heartbeat"] = (hb.type, hb.autopilot, hb.custom_mode, bool(hb.base_mode & A.MAV_MODE_FLAG_SAFETY_ARMED))
        s.pump(3.0)  # past the firmware's start-up pause
        passive = s.pump(2.0)
        r["default_attitude_hz"] = _rate(passive, "ATTITUDE", 2.0)
        r["default_depth_hz"] = _rate(passive, "SCALED_PRESSURE2", 2.0)
        r["default_ekf_hz"] = _rate(passive, "EKF_STATUS_REPORT", 2.0)
        r["default_highres_imu_hz"] = _rate(passive, "HIGHRES_IMU", 2.0)
        r["params"] = {n: s.param(n) for n in ("MAV_GCS_SYSID", "SYSID_MYGCS", "JS_GAIN_DEFAULT")}
        r["interval_ack"] = s.command(A.MAV_CMD_SET_MESSAGE_INTERVAL, A.MAVLINK_MSG_ID_SCALED_PRESSURE2, 20_000)
        s.command(A.MAV_CMD_SET_MESSAGE_INTERVAL, A.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 100_000)
        r["ekf_interval_ack"] = s.command(A.MAV_CMD_SET_MESSAGE_INTERVAL, A.MAVLINK_MSG_ID_EKF_STATUS_REPORT, 100_000)
        r["imu_interval_ack"] = s.command(A.MAV_CMD_SET_MESSAGE_INTERVAL, A.MAVLINK_MSG_ID_HIGHRES_IMU, 20_000)
        fast = s.pump(3.0)
        r["ekf_hz"] = _rate(fast, "EKF_STATUS_REPORT", 3.0)
        r["highres_imu_hz"] = _rate(fast, "HIGHRES_IMU", 3.0)
        imu = [m for m in fast if m.get_type() == "HIGHRES_IMU"]
        r["imu_at_rest"] = tuple(sum(getattr(m, k) for m in imu) / max(1, len(imu)) for k in ("xacc", "yacc", "zacc"))
        depth = [m.press_abs for m in fast if m.get_type() == "SCALED_PRESSURE2"]
        r["depth_hz"] = len(depth) / 3.0
        r["readings_hz"] = sum(1 for a, b in zip(depth, depth[1:]) if a != b) / 3.0
        deadline, r["arm_ack"] = time.monotonic() + 20.0, None
        s.manual = {}  # neutral pilot input from now on
        while r["arm_ack"] != A.MAV_RESULT_ACCEPTED and time.monotonic() < deadline:
            r["arm_ack"] = s.command(A.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        s.pump(1.5)  # after arming ArduSub ramps its outputs up (MOT_SPOOL_TIME) before passing input through
        servo = {}
        for fields in INPUTS:
            last = _last(s.pump(0.6, dict(fields)), "SERVO_OUTPUT_RAW")
            servo[fields] = tuple(getattr(last, f"servo{i}_raw") for i in range(1, 7)) if last else None
        r["servo"] = servo
        r["mode_ack"] = s.command(A.MAV_CMD_DO_SET_MODE, A.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 2)
        r["mode_seen"] = _last(s.pump(1.5), "HEARTBEAT").custom_mode
        s.command(A.MAV_CMD_DO_SET_MODE, A.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 19)
        s.pump(0.5)
        r["armed_before_quiet"] = bool(_last(s.pump(1.2), "HEARTBEAT").base_mode & A.MAV_MODE_FLAG_SAFETY_ARMED)
        s.manual = None
        quiet_from = time.monotonic()  # pilot input stops, heartbeats go on
        texts, disarmed_at = None, None
        s.pump(6.0)
        for t, msg in s.heard:
            if t < quiet_from:
                continue
            if texts is None and msg.get_type() == "STATUSTEXT" and "manual control" in str(msg.text).lower():
                texts = (round(t - quiet_from, 1), str(msg.text))
            if (
                disarmed_at is None
                and msg.get_type() == "HEARTBEAT"
                and not msg.base_mode & A.MAV_MODE_FLAG_SAFETY_ARMED
            ):
                disarmed_at = round(t - quiet_from, 1)
        r["pilot_failsafe"] = texts
        r["disarmed_after_s"] = disarmed_at
        ekf = [m for _, m in s.heard if m.get_type() == "EKF_STATUS_REPORT"]
        r["ekf_flags_seen"] = [f for i, f in enumerate(m.flags for m in ekf) if i == 0 or f != ekf[i - 1].flags]
        last = ekf[-1] if ekf else None
        r["ekf_converged"] = (
            (last.flags, last.velocity_variance == 0.0, 0.0 < last.pos_vert_variance < 0.1)
            if last is not None
            else None
        )
    finally:
        s.conn.close()
    return r


@pytest.fixture(scope="module")
def reports() -> dict[str, dict[str, Any]]:
    out = {}
    port = free_port(socket.SOCK_DGRAM)
    with SitlProcess(port, free_instance(), {"MAV_GCS_SYSID": 200}):
        out["firmware"] = run_script(port)
    port = free_port(socket.SOCK_DGRAM)  # `sim-vehicle --mavlink`, as a user runs it, in its own process
    with SimProcess(
        vehicle="ardusub_sitl", vehicle_id="facecmp", seed=1, extra_args=["--mavlink", f"udpout:127.0.0.1:{port}"]
    ):
        out["face"] = run_script(port)
    for name, rep in out.items():
        print(name, rep)
    return out


def test_the_face_reports_what_the_firmware_reports(reports: dict[str, dict[str, Any]]) -> None:
    fw, face = reports["firmware"], reports["face"]
    for key in (
        "heartbeat",
        "params",
        "interval_ack",
        "ekf_interval_ack",
        "imu_interval_ack",
        "arm_ack",
        "servo",
        "mode_ack",
        "mode_seen",
        "armed_before_quiet",
        "ekf_converged",
    ):
        assert face[key] == fw[key], key
    assert fw["heartbeat"] == (A.MAV_TYPE_SUBMARINE, A.MAV_AUTOPILOT_ARDUPILOTMEGA, 19, False)
    assert fw["params"]["MAV_GCS_SYSID"] == 200.0 and fw["params"]["SYSID_MYGCS"] is None


def test_rates_and_failsafe_timing_agree(reports: dict[str, dict[str, Any]]) -> None:
    fw, face = reports["firmware"], reports["face"]
    for key, low, high in (
        ("default_attitude_hz", 5, 15),
        ("default_depth_hz", 1, 4),
        ("depth_hz", 35, 60),
        ("readings_hz", 0, 12),
        ("default_ekf_hz", 1.5, 4.5),
        ("ekf_hz", 7, 12),
        ("default_highres_imu_hz", 0, 0),
        ("highres_imu_hz", 35, 60),
    ):
        assert low <= fw[key] <= high and low <= face[key] <= high, (key, fw[key], face[key])
    assert fw["readings_hz"] >= 6  # the firmware's noisy readings change at about 10 Hz
    for rep in (fw, face):
        assert rep["pilot_failsafe"] is not None and 2.0 <= rep["pilot_failsafe"][0] <= 6.0
        assert rep["disarmed_after_s"] is not None and 2.0 <= rep["disarmed_after_s"] <= 7.0


def test_highres_imu_at_rest_reads_gravity_on_both(reports: dict[str, dict[str, Any]]) -> None:
    """Not sent until asked; floating still and level, the specific force is -g on the body z axis."""
    for rep in (reports["firmware"], reports["face"]):
        fx, fy, fz = rep["imu_at_rest"]
        assert abs(fz + 9.80665) < 0.3 and abs(fx) < 0.3 and abs(fy) < 0.3, rep["imu_at_rest"]


def test_ekf_status_flags_start_up_as_the_firmwares(reports: dict[str, dict[str, Any]]) -> None:
    """Uninitialised (0x400), then nothing valid (0), then converged (0xA7) and never back, on both;
    the script may join after the first of them."""
    fw, face = reports["firmware"], reports["face"]
    assert fw["ekf_converged"] == (0xA7, True, True)
    for rep in (fw, face):
        seen = rep["ekf_flags_seen"]
        assert seen and seen[-1] == 0xA7, seen
        assert seen == [f for f in (0x400, 0, 0xA7) if f in seen], seen  # in that order, each once
