"""The loaded-machine run: a headless armed loop beside CPU-bound processes
(at low priority, as the compiler of the report), with the product's bounds (stale after 0.1 s,
grace 0.5 s). What the machine does to the samples is not the subject (a CI machine may be far
busier); the policy is: every stale transient gives neutral thrust at once and resumes by itself
when it is shorter than the grace, holding the depth it finds; only a longer loss latches."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from groundstation.launch.sim_process import SimProcess
from groundstation.logs.csv_recorder import read_log
from tests.helpers import wait_for
from tests.integration.loop_helpers import LoopThread, loop_against

pytestmark = pytest.mark.slow

BUSY = "import time\nend = time.monotonic() + 120\nwhile time.monotonic() < end: pass\n"
GRACE_S = 0.5


def test_beside_cpu_bound_processes_transients_resume_within_the_grace_and_only_longer_losses_latch(
    tmp_path: Path,
) -> None:
    hogs = [subprocess.Popen(["nice", "-n", "19", sys.executable, "-c", BUSY]) for _ in range(os.cpu_count() or 2)]
    sim = SimProcess(vehicle_id="load", seed=4).start()
    try:
        with loop_against(sim.endpoint, "load", tmp_path / "load.csv", trajectory="hold:0.5", grace_s=GRACE_S) as loop:
            assert loop.arm_when_ready(10.0)[0]
            runner = LoopThread(loop).start()
            wait_for(lambda: loop.t_s > 15.0, 120.0, interval_s=0.1, what="15 s of loop time")
            runner.stop()
            dropouts, latches = loop.safety.dropouts, loop.safety.latches
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
        sim.stop()
    cols = read_log(tmp_path / "load.csv")
    events = [e for e in cols["event"] if e]
    resumed = [int(m.group(1)) for e in events for m in [re.search(r"telemetry back after (\d+) ms", e)] if m]
    latched = [e for e in events if "FAILSAFE->FAILSAFE: latched" in e]
    at_once = [e for e in events if "ARMED->FAILSAFE" in e and "resumes if it returns" not in e]
    assert len(resumed) == dropouts and len(latched) + len(at_once) == latches  # every transition recorded
    assert all(ms <= GRACE_S * 1e3 for ms in resumed), resumed  # resumed only within the grace
    assert all("for more than 0.5 s" in e for e in latched), latched  # a loss latched only beyond the grace
    assert not at_once, at_once  # nothing but losses here (no bad telemetry, no envelope)
    for i, state in enumerate(cols["state"]):
        if state == "FAILSAFE":
            assert all(float(cols[f"cmd_{k}"][i]) == 0.0 for k in range(6)), f"thrust in FAILSAFE at row {i}"
    if latches == 0:  # the machine let it: the mission went on under control to the end
        assert cols["state"][-1] == "ARMED"
    print(f"under load: {dropouts} transients resumed (gaps {sorted(resumed)[-5:]} ms), {latches} latched")
