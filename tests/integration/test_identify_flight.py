"""`groundstation identify` end to end: fly the excitation against the shipped simulator, fit, load the preset.

The simulator runs a plant that differs from the leonard preset (heave damping
+30 %, net buoyancy +3 N, added mass +15 %); the fit must recover the
simulator's true heave model, and the identified preset must fly better than
the base preset on that plant.
"""

from __future__ import annotations

import re
import socket
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from drivers.host.ports import free_endpoint, free_port
from groundstation.config.load import load_vehicle
from groundstation.core.model import heave_params, yaw_params
from groundstation.launch.sim_process import SimProcess
from groundstation.logs.csv_recorder import read_log
from sim_vehicle.scenario import load_scenario

pytestmark = pytest.mark.slow

MISMATCH = """\
name = "identify_mismatch"
description = "identification test: heave damping +30 %, net buoyancy +3 N, added mass +15 % over the preset"
extends = "nominal"
[mismatch]
mass_scale = 1.0
added_mass_scale = 1.15
damping_scale = [1.1, 1.1, 1.3, 1.1, 1.1, 1.1]
net_buoyancy_delta_n = 3.0
thrust_scale = 1.0
"""


def _groundstation(*args: str, timeout_s: float = 300.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "groundstation.cli", *args], capture_output=True, text=True, timeout=timeout_s
    )


def _fly(sim: SimProcess, vid: str, *args: str) -> subprocess.CompletedProcess[str]:
    return _groundstation(*args, "--id", vid, "--connect", sim.endpoint, "--listen", free_endpoint(), "--lockstep")


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One excitation flight and its fit, shared by the tests of this module."""
    tmp = tmp_path_factory.mktemp("identify")
    scenario = tmp / "mismatch.toml"
    scenario.write_text(MISMATCH)
    log = tmp / "fly.csv"
    with SimProcess(vehicle="leonard", scenario=str(scenario), vehicle_id="idt", seed=1, lockstep=True) as sim:
        done = _fly(sim, "idt", "identify", "--fly", "--vehicle", "leonard", "--log", str(log))
        hold_log = tmp / "hold.csv"
        hold = _fly(
            sim,
            "idt",
            "run",
            "--vehicle",
            "leonard",
            "--controller",
            "pd",
            "--trajectory",
            "hold:0.6",
            "--reference",
            "off",  # the dive to the hold as a step: the log is the hold (a shaped dive is some excitation)
            "--arm",
            "--duration",
            "40",
            "--log",
            str(hold_log),
        )
    assert done.returncode == 0, done.stdout + done.stderr
    flown_s = [(int(a), int(b)) for a, b in re.findall(r"^identify flight: (\d+)/(\d+) s flown", done.stderr, re.M)]
    assert flown_s and flown_s[-1][0] >= flown_s[-1][1] - 1, done.stderr  # progress, to the end of the flight
    assert hold.returncode == 0, hold.stdout + hold.stderr
    print(done.stdout)
    return {"scenario": scenario, "log": log, "overlay": tmp / "fly.identified.toml", "hold": hold_log, "tmp": tmp}


def test_fly_then_fit_recovers_the_true_heave_model_with_intervals_that_hold_it(flown: dict[str, Path]) -> None:
    truth = heave_params(load_scenario(flown["scenario"]).true_params(load_vehicle("leonard")))
    fitted = load_vehicle(flown["overlay"])
    got = heave_params(fitted)
    assert got.mass_kg == pytest.approx(truth.mass_kg, rel=0.10)
    assert got.linear_damping_n_s_m == pytest.approx(truth.linear_damping_n_s_m, rel=0.10)
    assert got.quadratic_damping_n_s2_m2 == pytest.approx(truth.quadratic_damping_n_s2_m2, rel=0.10)
    assert got.restoring_n == pytest.approx(truth.restoring_n, abs=0.3)
    import tomllib

    ident = tomllib.loads(flown["overlay"].read_text())["identification"]
    expected = {
        "mass_kg": truth.mass_kg,
        "linear_damping_n_s_m": truth.linear_damping_n_s_m,
        "quadratic_damping_n_s2_m2": truth.quadratic_damping_n_s2_m2,
        "net_buoyancy_n": truth.restoring_n,
    }
    for name, value in expected.items():
        lo, hi = ident[name]["ci95"]
        assert lo <= value <= hi, (name, value, ident[name])
    assert ident["source"].startswith("identified from ")
    assert flown["overlay"].with_suffix(".png").stat().st_size > 10_000


def test_a_steady_hold_is_refused_with_the_reason(flown: dict[str, Path]) -> None:
    res = _groundstation("identify", str(flown["hold"]), "--vehicle", "leonard", "--out", str(flown["tmp"] / "h.toml"))
    assert res.returncode == 2
    assert "heave: the vehicle hardly moved" in res.stderr
    assert not (flown["tmp"] / "h.toml").exists()


def test_a_log_of_another_vehicle_or_a_corrupt_file_gets_a_clear_error(flown: dict[str, Path]) -> None:
    res = _groundstation("identify", str(flown["log"]), "--vehicle", "bluerov2_heavy")
    assert res.returncode == 2 and "recorded with 6 thrusters, but bluerov2_heavy has 8" in res.stderr
    corrupt = flown["tmp"] / "corrupt.csv"
    corrupt.write_bytes(b"\x00\xffnot a log\n1,2,3\n")
    res = _groundstation("identify", str(corrupt), "--vehicle", "leonard")
    assert res.returncode == 2 and str(corrupt) in res.stderr and "Traceback" not in res.stderr


def _rmse_paper(sim: SimProcess, vid: str, vehicle: str, controller: str, log: Path) -> float:
    res = _fly(
        sim,
        vid,
        "run",
        "--vehicle",
        vehicle,
        "--controller",
        controller,
        "--trajectory",
        "paper",
        "--arm",
        "--duration",
        "70",
        "--log",
        str(log),
    )
    assert res.returncode == 0, res.stdout + res.stderr
    cols = read_log(log)
    armed = np.array([s == "ARMED" for s in cols["state"]])
    z = np.array([float(v) for v in cols["depth_meas_m"]])[armed]
    ref = np.array([float(v) for v in cols["ref_depth_m"]])[armed]
    return float(np.sqrt(np.mean((z - ref) ** 2)))


@pytest.mark.parametrize("controller", ["pd", "rpd"])
def test_the_identified_preset_tracks_the_paper_profile_better_than_the_base(
    flown: dict[str, Path], controller: str
) -> None:
    tmp = flown["tmp"]
    with SimProcess(
        vehicle="leonard", scenario=str(flown["scenario"]), vehicle_id=f"cmp{controller}", seed=2, lockstep=True
    ) as sim:
        base = _rmse_paper(sim, f"cmp{controller}", "leonard", controller, tmp / f"base-{controller}.csv")
    with SimProcess(
        vehicle="leonard", scenario=str(flown["scenario"]), vehicle_id=f"cmi{controller}", seed=2, lockstep=True
    ) as sim:
        ident = _rmse_paper(sim, f"cmi{controller}", str(flown["overlay"]), controller, tmp / f"id-{controller}.csv")
    print(f"{controller}: paper profile RMSE (measured depth) base {base:.5f} m, identified {ident:.5f} m")
    assert ident < base


# ---- the same flight over MAVLink, fitted from the .tlog ------------------------------------------
@pytest.fixture(scope="module")
def flown_mavlink(flown: dict[str, Path]) -> dict[str, Path]:
    """The excitation flown over MAVLink through the simulator's ArduSub face (lockstep), fitted from
    its .tlog: the thrust the face's ESCs were given (SERVO_OUTPUT_RAW, 10 Hz), not our commanded force."""
    tmp = flown["tmp"] / "mavlink"
    tmp.mkdir()
    port = free_port(socket.SOCK_DGRAM)
    log = tmp / "fly.csv"
    with SimProcess(
        vehicle="leonard",
        scenario=str(flown["scenario"]),
        vehicle_id="idm",
        seed=1,
        lockstep=True,
        extra_args=["--mavlink", f"udpout:127.0.0.1:{port}"],
    ) as sim:
        done = _fly(
            sim,
            "idm",
            "identify",
            "--fly",
            "--vehicle",
            "leonard",
            "--log",
            str(log),
            "--link",
            f"mavlink:udpin:127.0.0.1:{port}",
        )
    assert done.returncode == 0, done.stdout + done.stderr
    print(done.stdout)
    return {"tlog": log.with_suffix(".tlog"), "overlay": log.with_suffix(".identified.toml")}


def test_a_tlog_fit_recovers_the_true_model_and_agrees_with_the_csv_fit(
    flown: dict[str, Path], flown_mavlink: dict[str, Path]
) -> None:
    truth = heave_params(load_scenario(flown["scenario"]).true_params(load_vehicle("leonard")))
    tlog_fit = tomllib.loads(flown_mavlink["overlay"].read_text())["identification"]
    csv_fit = tomllib.loads(flown["overlay"].read_text())["identification"]
    assert tlog_fit["source"].startswith("identified from ") and ".tlog" in tlog_fit["source"]
    expected = {
        "mass_kg": (truth.mass_kg, 0.10),
        "linear_damping_n_s_m": (truth.linear_damping_n_s_m, 0.10),
        "quadratic_damping_n_s2_m2": (truth.quadratic_damping_n_s2_m2, 0.10),
        "net_buoyancy_n": (truth.restoring_n, None),
    }
    for name, (value, rel) in expected.items():
        got, other = tlog_fit[name], csv_fit[name]
        if rel is None:
            assert got["value"] == pytest.approx(value, abs=0.3), name
        else:
            assert got["value"] == pytest.approx(value, rel=rel), name
        lo, hi = got["ci95"]
        assert lo <= value <= hi, (name, value, got)
        # the two paths (zenoh CSV, MAVLink .tlog) agree within their combined 95 % intervals
        half = ((hi - lo) ** 2 + (other["ci95"][1] - other["ci95"][0]) ** 2) ** 0.5 / 2.0
        assert abs(got["value"] - other["value"]) <= half, (name, got, other)


# ---- yaw: heading turns with depth held (--axes z,yaw), fitted from the CSV ------------------------
def test_yaw_fly_then_fit_recovers_the_true_yaw_model(flown: dict[str, Path]) -> None:
    """The mismatch plant's yaw: inertia I_z - N_rdot x 1.15 on the added part, quadratic damping x 1.3,
    no linear damping (leonard has none): the fit recovers inertia and quadratic damping within 10 %,
    their intervals hold the truth, the linear term's interval holds 0 and the base's 0 is kept."""
    tmp = flown["tmp"] / "yaw"
    tmp.mkdir()
    log = tmp / "yaw.csv"
    with SimProcess(vehicle="leonard", scenario=str(flown["scenario"]), vehicle_id="idy", seed=1, lockstep=True) as sim:
        done = _fly(
            sim, "idy", "identify", "--fly", "--axis", "yaw", "--vehicle", "leonard", "--rate", "50", "--log", str(log)
        )  # 50 Hz: the rate ArduSub streams ATTITUDE at
    assert done.returncode == 0, done.stdout + done.stderr
    print(done.stdout)
    truth = yaw_params(load_scenario(flown["scenario"]).true_params(load_vehicle("leonard")))
    overlay = log.with_suffix(".identified.toml")
    ident = tomllib.loads(overlay.read_text())["identification"]
    assert ident["axis"] == "yaw"
    for name, value in (
        ("inertia_kg_m2", truth.mass_kg),
        ("quadratic_damping_n_m_s2_rad2", truth.quadratic_damping_n_s2_m2),
    ):
        assert ident[name]["value"] == pytest.approx(value, rel=0.10), name
        lo, hi = ident[name]["ci95"]
        assert lo <= value <= hi, (name, value, ident[name])
    lo, hi = ident["linear_damping_n_m_s_rad"]["ci95"]
    assert lo <= truth.linear_damping_n_s_m <= hi
    got = yaw_params(load_vehicle(overlay))
    assert got.mass_kg == pytest.approx(ident["inertia_kg_m2"]["value"], rel=1e-5)
    assert got.quadratic_damping_n_s2_m2 == pytest.approx(ident["quadratic_damping_n_m_s2_rad2"]["value"], rel=1e-5)
    assert heave_params(load_vehicle(overlay)) == heave_params(load_vehicle("leonard"))  # heave untouched


def test_the_mcap_of_the_same_flight_gives_the_same_fit(flown: dict[str, Path]) -> None:
    mcap = flown["log"].with_suffix(".mcap")
    out = flown["tmp"] / "from-mcap.toml"
    done = _groundstation("identify", str(mcap), "--vehicle", "leonard", "--out", str(out))
    assert done.returncode == 0, done.stdout + done.stderr
    assert heave_params(load_vehicle(out)) == heave_params(load_vehicle(flown["overlay"]))
