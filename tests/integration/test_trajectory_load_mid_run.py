"""A 23 MB trajectory file loaded mid-run into the loop as ``groundstation run`` starts it, beside
CPU-bound processes, with and without ``--realtime``: the parse (in the loader's worker process)
takes nothing from the tick that the vehicle would notice: no FAILSAFE, the set-point held, the
load answered. Missed ticks are the benchmark's figure (``groundstation bench``,
``trajectory_load``), not asserted here."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from groundstation.bench.trajectory_load import HOLD_M, load_mid_run, write_waypoints

pytestmark = pytest.mark.slow

BUSY = "import time\nend = time.monotonic() + 300\nwhile time.monotonic() < end: pass\n"


@pytest.fixture(scope="module")
def waypoints_23mb(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = write_waypoints(tmp_path_factory.mktemp("trajectory") / "waypoints.csv")
    assert 22e6 < path.stat().st_size < 24e6
    return path


@pytest.fixture
def cpu_bound() -> Iterator[None]:
    hogs = [subprocess.Popen(["nice", "-n", "19", sys.executable, "-c", BUSY]) for _ in range(os.cpu_count() or 2)]
    try:
        yield
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()


@pytest.mark.parametrize("realtime", [False, True], ids=["normal", "realtime"])
def test_a_23_mb_file_loaded_mid_run_keeps_the_vehicle_armed_on_its_set_point(
    waypoints_23mb: Path, cpu_bound: None, realtime: bool
) -> None:
    run = load_mid_run(waypoints_23mb, realtime)
    assert run["answer"]["ok"] and "loaded" in run["answer"]["reason"], run["answer"]
    assert f"holding {HOLD_M:.3f} m" in run["answer"]["reason"], run["answer"]
    assert run["failsafes"] == 0 and run["states"] == ["ARMED"], run
    assert run["set_point_kept"], run
    print(f"trajectory load ({'realtime' if realtime else 'normal'}): {run}")
