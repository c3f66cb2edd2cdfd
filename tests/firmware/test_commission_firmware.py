"""``groundstation commission`` on the real ArduSub firmware: the short variant end to end, and bad input.

The short variant from the stock ``bluerov2`` preset on SITL's ``vectored`` frame, started with
ArduSub's own ``MAV_GCS_SYSID`` (255), so commissioning must set ours and put it back: it checks,
measures, identifies, tunes (a small budget), writes, and verifies against ALT_HOLD flown as a
pilot. Then the vehicle must have its parameters and stream rates back. Bad input (no vehicle, a
preset for another frame, a link without IMU, a depth range outside the vehicle's limits) is one
line each, and nothing flies. Bounds are loose (the SITL on a busy machine); nothing is timed.
"""

from __future__ import annotations

import select
import socket
import subprocess
import sys
import threading
import time
import tomllib
from collections.abc import Iterator
from pathlib import Path

import pytest

from drivers.ardusub.sitl import SitlAdmin, SitlProcess, free_instance
from drivers.host.ports import free_endpoint, free_port
from drivers.mavlink.connection import A, mavlink_connection
from groundstation.config.load import load_vehicle
from groundstation.core.model import heave_params
from tests.firmware.conftest import require_sitl
from tests.helpers import wait_for

pytestmark = require_sitl
SIM_MASS_KG = 10.5
"""SIM_Submarine's frame_property.weight: what thrust and drag act on."""
SIM_NET_BUOYANCY_N = 1.0 * 10.5 / 16.755
"""SIM_BUOYANCY 1 N acts on its 16.755 kg "mass": 0.627 N in a 10.5 kg model."""
HIGHRES_IMU_ID = 105


def commission(*args: str, timeout_s: float = 1500.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "groundstation.cli", "commission", "--listen", free_endpoint(), *args],
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )


@pytest.fixture
def sitl(tmp_path: Path) -> Iterator[tuple[SitlProcess, int]]:
    port = free_port(socket.SOCK_DGRAM)
    proc = SitlProcess(port, free_instance(), {"JS_GAIN_DEFAULT": 1.0}, log_path=tmp_path / "sitl.log")
    proc.start()
    wait_for(
        lambda: f"SERIAL1 on TCP port {proc.admin_port}" in proc.log_path.read_text(errors="replace"),
        60.0,
        0.02,
        "SITL",
    )
    try:
        yield proc, port
    finally:
        proc.close()


def _default_stream_rate(port: int, seconds: float = 4.0) -> float:
    """SCALED_PRESSURE2 per second on the UDP port with nobody asking (ArduSub's default: 2 Hz)."""
    conn = mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=251)
    t0, n = time.monotonic(), 0
    try:
        while time.monotonic() - t0 < seconds:
            msg = conn.recv_match(type="SCALED_PRESSURE2", blocking=True, timeout=0.5)
            n += msg is not None
    finally:
        conn.close()
    return n / seconds


def test_the_short_commission_measures_tunes_verifies_and_puts_everything_back(
    sitl: tuple[SitlProcess, int], tmp_path: Path
) -> None:
    proc, port = sitl
    out = tmp_path / "c"
    done = commission(
        "--vehicle", "bluerov2", "--link", f"mavlink:udpin:127.0.0.1:{port}", "--out", str(out),
        "--short", "--set-gcs-sysid", "--budget", "3", "--rivals", "pd", "--workers", "1",
    )  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr[-4000:]
    preset = out / "bluerov2-commissioned.toml"
    fitted = heave_params(load_vehicle(preset))
    assert abs(fitted.mass_kg - SIM_MASS_KG) / SIM_MASS_KG < 0.15, fitted
    assert abs(fitted.restoring_n - SIM_NET_BUOYANCY_N) < 0.2, fitted
    text = preset.read_text()
    assert "the preset's mass is wrong" in text  # bluerov2 says 11.5 kg
    doc = tomllib.loads(text)
    assert doc["control"]["axes"] == "z,yaw" and doc["estimator"]["mode"] == "imu" and "rpd" in doc["gains"]
    report = (out / "report.md").read_text()
    assert "## Verified on the vehicle" in report and "true depth (SIM_STATE)" in report
    assert "| step |" in report and "| sway |" in report
    # everything changed is back: the GCS id (through SITL's TCP port), the stream rates (on the UDP port)
    with SitlAdmin(proc.instance, truth_rate_hz=0.0) as admin:
        assert admin.get_param("MAV_GCS_SYSID") == 255.0
        assert admin.get_param("SIM_BUOYANCY") == pytest.approx(1.0)
    assert _default_stream_rate(port) < 5.0
    assert not (out / "restore.json").exists()


class ImuDropRelay:
    """UDP between the firmware and the ground station, forwarding every datagram but HIGHRES_IMU's
    when ``drop_imu`` (a vehicle link without IMU). MAVLink 2: the message id is bytes 7-9."""

    def __init__(self, gcs_port: int) -> None:
        self.vehicle_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vehicle_side.bind(("127.0.0.1", 0))
        self.port = self.vehicle_side.getsockname()[1]
        self.gcs_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.gcs = ("127.0.0.1", gcs_port)
        self.vehicle: tuple[str, int] | None = None
        self.drop_imu = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self.vehicle_side, self.gcs_side], [], [], 0.1)
            for sock in ready:
                data, addr = sock.recvfrom(65536)
                if sock is self.vehicle_side:
                    self.vehicle = addr
                    msg_id = int.from_bytes(data[7:10], "little") if data[:1] == b"\xfd" and len(data) > 10 else -1
                    if not (self.drop_imu and msg_id == HIGHRES_IMU_ID):
                        self.gcs_side.sendto(data, self.gcs)
                elif self.vehicle is not None:
                    self.vehicle_side.sendto(data, self.vehicle)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.vehicle_side.close()
        self.gcs_side.close()


def _armed_ever(tlog: Path) -> bool:
    conn = mavlink_connection(str(tlog))
    while (msg := conn.recv_match(type="HEARTBEAT")) is not None:
        if msg.get_srcSystem() == 1 and msg.base_mode & A.MAV_MODE_FLAG_SAFETY_ARMED:
            return True
    return False


def test_bad_input_is_one_line_each_and_nothing_flies(tmp_path: Path) -> None:
    # a depth range outside the vehicle's limits: refused before any link is opened
    done = commission("--vehicle", "bluerov2", "--link", "mavlink:udpin:127.0.0.1:1", "--out", str(tmp_path / "d"),
                      "--max-depth", "150")  # fmt: skip
    assert done.returncode == 2 and done.stderr.strip().count("\n") == 0 and "rated 100 m" in done.stderr
    # a vehicle that does not answer
    done = commission("--vehicle", "bluerov2", "--link", f"mavlink:udpin:127.0.0.1:{free_port(socket.SOCK_DGRAM)}",
                      "--out", str(tmp_path / "n"))  # fmt: skip
    assert done.returncode == 2 and "no HEARTBEAT from a submarine" in done.stderr
    assert [ln for ln in done.stderr.splitlines() if "groundstation commission:" in ln] == [done.stderr.strip()]
    gcs_port = free_port(socket.SOCK_DGRAM)
    relay = ImuDropRelay(gcs_port)
    proc = SitlProcess(relay.port, free_instance(), {"MAV_GCS_SYSID": 200.0}, log_path=tmp_path / "sitl.log")
    proc.start()
    try:
        link = f"mavlink:udpin:127.0.0.1:{gcs_port}"
        # a preset for another frame: the Heavy's 8 thrusters on the 6-thruster vectored frame
        done = commission("--vehicle", "bluerov2_heavy", "--link", link, "--out", str(tmp_path / "h"))
        assert done.returncode == 2 and "a preset for another frame" in done.stderr, done.stderr
        assert "start from bluerov2" in done.stderr
        assert not any(_armed_ever(t) for t in (tmp_path / "h" / "flights").glob("*.tlog"))
        # a link without IMU
        relay.drop_imu = True
        done = commission("--vehicle", "bluerov2", "--link", link, "--out", str(tmp_path / "i"))
        assert done.returncode == 2 and "a link without IMU" in done.stderr, done.stderr
        assert not any(_armed_ever(t) for t in (tmp_path / "i" / "flights").glob("*.tlog"))
    finally:
        proc.close()
        relay.close()
