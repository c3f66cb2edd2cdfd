"""``groundstation commission`` (its short variant) against the simulator's ArduSub-like MAVLink face.

The shipped simulator in real time (``sim-vehicle --mavlink``), the ``ardusub_sitl`` preset as the
base, the nominal scenario's plant (5 % heavier, 10 % more drag, 0.5 N more buoyant than the preset):
commissioning must check, measure, identify that plant (within its intervals' reach), tune on the
twin and write a preset that ``groundstation run`` takes as its defaults. The face flies MANUAL only,
so the verification (which needs ArduSub's ALT_HOLD) is left to the firmware's test.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from drivers.host.ports import free_endpoint, free_port
from groundstation.commission.command import WC_YAW_RAD_S
from groundstation.config.flight import resolve_flight
from groundstation.config.load import load_vehicle
from groundstation.core.model import heave_params, yaw_params
from groundstation.launch.sim_process import SimProcess

BASE = "ardusub_sitl"


def test_commission_on_the_simulators_mavlink_face_writes_a_flyable_preset(tmp_path: Path) -> None:
    port = free_port(socket.SOCK_DGRAM)
    out = tmp_path / "c"
    with SimProcess(vehicle=BASE, vehicle_id="face", seed=3, extra_args=["--mavlink", f"udpout:127.0.0.1:{port}"]):
        done = subprocess.run(
            [
                sys.executable,
                "-m",
                "groundstation.cli",
                "commission",
                "--vehicle",
                BASE,
                "--link",
                f"mavlink:udpin:127.0.0.1:{port}",
                "--out",
                str(out),
                "--short",
                "--no-verify",
                "--budget",
                "3",
                "--rivals",
                "pd",
                "--workers",
                "1",
                "--no-realtime",
                "--listen",
                free_endpoint(),
            ],
            capture_output=True,
            text=True,
            timeout=840,
        )
    assert done.returncode == 0, done.stdout + done.stderr
    preset = out / f"{BASE}-commissioned.toml"
    params = load_vehicle(preset)  # it loads as a preset
    base = load_vehicle(BASE)
    true_mass = heave_params(base).mass_kg * 1.05  # the nominal scenario's plant
    true_net = base.buoyancy_n - base.weight_n + 0.5
    fitted = heave_params(params)
    assert abs(fitted.mass_kg - true_mass) / true_mass < 0.10, fitted
    assert abs(fitted.restoring_n - true_net) < 0.2, fitted
    text = tomllib.loads(preset.read_text())
    lo, hi = text["identification"]["heave"]["mass_kg"]["ci95"]
    assert lo < fitted.mass_kg < hi
    s = resolve_flight(preset, "mavlink:udpin:127.0.0.1:1", {})
    assert s.axes == "z,yaw" and s.fusion["mode"] == "imu" and 0.0 < s.actuation_delay_s < 0.2
    assert "rpd" in s.inline_gains and s.sources["axes"].startswith("preset ")
    iz = yaw_params(params).mass_kg  # the yaw PD stands on the inertia the preset flies with (fitted or base)
    for controller in ("rpd", "pd"):
        gains = s.inline_gains[controller]
        assert gains["kp_yaw_nm_rad"] == pytest.approx(iz * WC_YAW_RAD_S**2, rel=1e-3), gains
        assert gains["kd_yaw_nm_s_rad"] == pytest.approx(2.0 * iz * WC_YAW_RAD_S, rel=1e-3), gains
    # the filter's density is the accelerometer's noise at rest (at least the floor),
    # its bias random walk one of the candidates scored, the tilt correction the one flown
    assert s.fusion["imu_accel_psd"] >= 1e-8 and s.fusion["imu_bias_psd"] in (1e-11, 1e-10, 1e-9), s.fusion
    assert s.down_correction_s == 2.0 and s.sources["down_correction_s"].startswith("preset ")
    report = (out / "report.md").read_text()
    assert "## Measured" in report and "## Tuned on the twin" in report
    assert "no HEARTBEAT" not in done.stderr
