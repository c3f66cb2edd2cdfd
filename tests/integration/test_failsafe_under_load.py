"""The issue's loaded-machine run (issue #15): a headless armed loop beside CPU-bound processes
(at low priority, as the compiler of the report) must not end its mission on a transient: any
stale sample gives neutral thrust at once, and the loop resumes within the grace by itself."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from groundstation.launch.sim_process import SimProcess
from groundstation.runtime.recorder import read_log
from tests.conftest import wait_for
from tests.integration.loop_helpers import LoopThread, loop_against

pytestmark = pytest.mark.slow

BUSY = "import time\nend = time.monotonic() + 120\nwhile time.monotonic() < end: pass\n"


def test_an_armed_loop_beside_cpu_bound_processes_never_latches_failsafe(tmp_path: Path) -> None:
    hogs = [subprocess.Popen(["nice", "-n", "19", sys.executable, "-c", BUSY]) for _ in range(os.cpu_count() or 2)]
    sim = SimProcess(vehicle_id="load", seed=4).start()
    try:
        # the product's defaults: stale after max(3 periods, 0.1 s), grace 0.5 s
        with loop_against(sim.endpoint, "load", tmp_path / "load.csv", trajectory="hold:0.5") as loop:
            assert loop.arm_when_ready(10.0)[0]
            runner = LoopThread(loop).start()
            wait_for(lambda: loop.t_s > 15.0, 120.0, interval_s=0.1, what="15 s of loop time")
            runner.stop()
            assert loop.safety.latches == 0, loop.safety.reason
            assert loop.safety.state.value == "ARMED"
            dropouts = loop.safety.dropouts
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
        sim.stop()
    cols = read_log(tmp_path / "load.csv")
    resumed = sum("resumed" in e for e in cols["event"])
    assert resumed == dropouts  # every transient was recorded, and each one resumed
    armed = [(float(z), float(r)) for s, z, r in zip(cols["state"], cols["depth_est_m"], cols["ref_depth_m"])
             if s == "ARMED"][-200:]
    # still under control at the end: on the mission's reference, or on the depth a resume found
    assert len(armed) == 200 and max(abs(z - r) for z, r in armed) < 0.1
    print(f"dropouts resumed: {dropouts}")
