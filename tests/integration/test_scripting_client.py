"""``groundstation.client`` against a real control loop process and simulator; the example script too."""

from __future__ import annotations

import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from drivers.host.ports import free_endpoint
from groundstation.client import CommandRefused, GroundStation, LoopStatus
from groundstation.launch.sim_process import SimProcess

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def loop_and_sim(tmp_path: Path) -> Iterator[tuple[str, str, SimProcess]]:
    """A lockstep ``sim-vehicle`` and a ``groundstation run`` process; yields (id, loop endpoint, sim)."""
    loop_ep = free_endpoint()
    with SimProcess(vehicle_id="cl", scenario="disturbed", seed=4, lockstep=True) as sim:
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "groundstation.cli",
                "run",
                "--id",
                "cl",
                "--connect",
                sim.endpoint,
                "--listen",
                loop_ep,
                "--lockstep",
                "--trajectory",
                "hold:0.2",
                "--log",
                str(tmp_path / "cl.csv"),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        try:
            yield "cl", loop_ep, sim
        finally:
            proc.terminate()
            out, _ = proc.communicate(timeout=30)
            assert proc.returncode == 0, out


def test_the_client_arms_switches_sets_gains_and_waits_for_conditions(
    loop_and_sim: tuple[str, str, SimProcess],
) -> None:
    vid, loop_ep, sim = loop_and_sim
    with GroundStation.connect(vid, loop_ep, sim_connect=sim.endpoint, timeout_s=60) as gs:
        first = gs.status
        assert isinstance(first, LoopStatus) and first.state == "DISARMED" and "rpd" in first.controllers
        assert gs.sim.status()["status"]["lockstep"] is True  # the simulator, through the same session
        gs.arm()
        # the dive to the hold is shaped: at the hold once the depth is there, the reference with it
        s = gs.wait_until(lambda s: s.armed and abs(s.depth_m - 0.2) < 0.01 and s.ref_depth_m == 0.2, timeout_s=120)
        assert s.controller == "rpd" and s.ref_depth_m == pytest.approx(0.2)
        gs.set_controller("pd")
        gs.set_gains(kp_n_m=80.0)
        s = gs.wait_until(lambda s: s.controller == "pd" and s.gains.get("kp_n_m") == 80.0, timeout_s=30)
        with pytest.raises(CommandRefused, match="kp_n_m"):
            gs.set_gains(kp_n_m=-1.0)
        gs.set_controller("rpd")  # PD keeps a steady offset under the disturbance; RPD's observer removes it
        gs.hold(depth_m=0.25)
        gs.wait_until(lambda s: s.controller == "rpd" and abs(s.depth_m - 0.25) < 0.01, timeout_s=120)
        seqs = [st.seq for _, st in zip(range(5), gs.statuses())]
        assert seqs == sorted(seqs) and len(set(seqs)) == 5  # a stream of new records
        with pytest.raises(TimeoutError, match="ARMED"):
            gs.wait_until(lambda s: s.state == "FAILSAFE", timeout_s=1.0)
        gs.estop()
        s = gs.wait_until(lambda s: s.state == "DISARMED", timeout_s=30)
        assert s.alarm and "E-STOP" in s.alarm["text"]


def test_the_example_script_arms_holds_switches_and_prints_the_rmse(loop_and_sim: tuple[str, str, SimProcess]) -> None:
    vid, loop_ep, _ = loop_and_sim
    done = subprocess.run(
        [
            sys.executable,
            str(ROOT / "examples" / "hold_and_switch.py"),
            "--id",
            vid,
            "--connect",
            loop_ep,
            "--depth",
            "0.2",
            "--seconds",
            "5",
        ],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    print(done.stdout)
    rmse = {m[0]: float(m[1]) for m in re.findall(r"^(\w+): hold 0\.20 m, RMSE ([\d.]+) mm", done.stdout, re.M)}
    assert set(rmse) == {"rpd", "pd"}, done.stdout
    assert 0.0 < rmse["rpd"] < 10.0 and rmse["rpd"] < rmse["pd"], rmse  # disturbed: PD keeps an offset
    assert "disarm: disarmed" in done.stdout
