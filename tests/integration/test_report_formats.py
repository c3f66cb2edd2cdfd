"""``report`` and ``convert`` on the CSV, the MCAP and the .tlog of one real MAVLink run."""

from __future__ import annotations

import json
import math
import socket
from pathlib import Path

import pytest

from drivers.host.ports import free_port
from drivers.mavlink.link import MavlinkLink
from groundstation.cli import main
from groundstation.logs import tlog_log
from groundstation.logs.readers import read_run
from groundstation.logs.sinks import RunLog, open_sinks
from groundstation.logs.tlog_recorder import TlogTickWriter
from groundstation.runtime.loop import ControlLoop, LoopConfig
from groundstation.runtime.safety import SafetyConfig
from sim_vehicle.mavlink_face import MavlinkFace
from sim_vehicle.scenario import load_scenario
from sim_vehicle.server import SimVehicle
from tests.integration.test_mavlink_loop import PARAMS, RATE_HZ, TruthTap, _gains, factory


@pytest.fixture(scope="module")
def mavlink_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """20 s of the paper's profile, disturbed, RPD then PD, over real UDP MAVLink; returns the CSV path."""
    d = tmp_path_factory.mktemp("formats")
    port = free_port(socket.SOCK_DGRAM)
    sim = SimVehicle(PARAMS, load_scenario("disturbed"), seed=2, lockstep=True, control_period_s=1.0 / RATE_HZ)
    truth = TruthTap(sim)
    link = MavlinkLink(
        f"udpin:127.0.0.1:{port}", params=PARAMS, rate_hz=RATE_HZ, pilot_gains=_gains(), tlog_path=d / "run.tlog"
    )
    face = MavlinkFace(sim, f"udpout:127.0.0.1:{port}", pilot_gains=_gains())
    sim.start()
    try:
        cfg = LoopConfig(
            rate_hz=RATE_HZ,
            lockstep=True,
            controller="rpd",
            controllers=("pd", "rpd"),
            vehicle_id="fmt",
            vehicle_name=PARAMS.name,
            safety=SafetyConfig(stale_after_s=1.0),
        )
        log = RunLog([*open_sinks(d / "run.csv", "both", PARAMS.n_thrusters), TlogTickWriter(link.tlog)])
        loop = ControlLoop(link, PARAMS, factory, cfg, recorder=log, truth_depth=truth)
        ok, reason = loop.arm_when_ready(10.0)
        assert ok, reason
        loop.run(10.0)
        assert loop.handle("set_controller", {"name": "pd"}, loop.clock())[0]
        loop.run(20.0)
        log.close()
        assert log.errors == []
    finally:
        link.close()
        face.close()
        sim.close()
    return d / "run.csv"


def _report(path: Path, out: Path, capsys: pytest.CaptureFixture[str]) -> dict[str, object]:
    assert main(["report", str(path), "--out", str(out)]) == 0
    return json.loads(capsys.readouterr().out)


def test_report_gives_the_same_metrics_from_the_csv_the_mcap_and_the_tlog(
    mavlink_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    reports = {
        fmt: _report(mavlink_run.with_suffix(f".{fmt}"), tmp_path / fmt, capsys) for fmt in ("csv", "mcap", "tlog")
    }
    print({fmt: {k: r[k] for k in ("rmse_z_m", "controller")} for fmt, r in reports.items()})
    csv = reports["csv"]
    assert csv["controller"] == "pd+rpd" and 0.0 < csv["rmse_z_m"] < 0.05
    assert reports["mcap"]["rmse_z_m"] == csv["rmse_z_m"]  # lossless
    for key, value in csv.items():
        if isinstance(value, float):
            assert math.isclose(reports["tlog"][key], value, rel_tol=1e-5, abs_tol=1e-9), key  # float32
            assert reports["mcap"][key] == value, key
    assert all(Path(r["figure"]).stat().st_size > 0 for r in reports.values())


def test_convert_turns_each_format_into_the_others_and_back(
    mavlink_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    original = read_run(mavlink_run)
    assert main(["convert", str(mavlink_run), str(tmp_path / "a.mcap")]) == 0
    assert main(["convert", str(tmp_path / "a.mcap"), str(tmp_path / "b.csv")]) == 0
    back = read_run(tmp_path / "b.csv")
    assert set(back) == set(original)
    for name, values in original.items():
        assert [str(v) for v in back[name]] == [str(v) for v in values], name
    assert main(["convert", str(mavlink_run.with_suffix(".tlog")), str(tmp_path / "t.csv")]) == 0
    from_tlog = read_run(tmp_path / "t.csv")
    assert from_tlog["state"] == original["state"] and from_tlog["controller"] == original["controller"]
    assert all(
        math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-6) or (a != a and b != b)
        for a, b in zip(from_tlog["depth_meas_m"], original["depth_meas_m"])
    )
    assert main(["convert", str(mavlink_run), str(tmp_path / "x.tlog")]) == 2  # a .tlog is recorded, not made
    assert main(["convert", str(tmp_path / "missing.csv"), str(tmp_path / "y.mcap")]) == 2
    assert "missing.csv" in capsys.readouterr().err


def test_the_tlog_also_gives_the_vehicle_s_own_messages(mavlink_run: Path) -> None:
    series = tlog_log.message_series(
        mavlink_run.with_suffix(".tlog"), ("SCALED_PRESSURE2", "ATTITUDE", "MANUAL_CONTROL")
    )
    assert len(series["SCALED_PRESSURE2"]["press_abs"]) > 1000  # one per control period in lockstep
    assert len(series["ATTITUDE"]["roll"]) > 100 and len(series["MANUAL_CONTROL"]["z"]) > 1000
