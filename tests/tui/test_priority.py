"""Process priorities of the embedded default (issue 14): the loop above the TUI where the OS allows,
a clean fallback where it does not. Real processes; nothing timed."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from groundstation.launch.embedded import EmbeddedSession
from tests.conftest import wait_for


def test_the_tui_lowers_its_own_priority_and_its_threads_inherit_it() -> None:
    code = ("import os, threading; from groundstation.launch.priority import lower_priority, TUI_NICE; "
            "base = os.nice(0); applied = lower_priority(); seen = []; "
            "t = threading.Thread(target=lambda: seen.append(os.nice(0))); t.start(); t.join(); "
            "print(base, applied, os.nice(0), seen[0], TUI_NICE)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60).stdout.split()
    base, applied, now, thread, step = int(out[0]), out[1], int(out[2]), int(out[3]), int(out[4])
    assert applied == f"nice={min(19, base + step)}" and now == thread == min(19, base + step)


@pytest.mark.slow
def test_the_embedded_loop_asks_for_real_time_and_says_what_it_got(tmp_path: Path) -> None:
    with EmbeddedSession(vehicle_id="prio", run_dir=tmp_path) as session:
        assert session.loop is not None and "--realtime" in session.loop.argv
        line = wait_for(lambda: next((x for x in session.loop.tail(50).splitlines() if "tuning=" in x), None),
                        timeout_s=60.0, what="the loop's start-up line")
        pid = session.loop.pid
        assert pid is not None
        policy = os.sched_getscheduler(pid) & ~getattr(os, "SCHED_RESET_ON_FORK", 0)
        if "SCHED_FIFO=50" in line:  # granted (root, or CAP_SYS_NICE): the loop's thread runs above the TUI
            assert policy == os.SCHED_FIFO
        else:  # refused: the clean fallback, the normal scheduler, and the line says so
            assert policy == os.SCHED_OTHER
