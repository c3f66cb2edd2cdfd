"""The trajectory loader's worker process (``runtime.loading``): a file is parsed there and comes back
as arrays mapped from shared memory; a worker that dies is replaced; ``close`` ends it."""

from __future__ import annotations

import os
import signal
import threading
from pathlib import Path

import numpy as np
import pytest

from groundstation.control.reference.pose_profiles import load_pose_csv
from groundstation.runtime.loading import LoadedTrajectory, TrajectoryLoader
from tests.conftest import wait_for


def _next(loader: TrajectoryLoader, timeout_s: float = 60.0) -> LoadedTrajectory:
    box: list[LoadedTrajectory] = []

    def got() -> bool:
        box.extend(loader.ready())
        return bool(box)

    wait_for(got, timeout_s, interval_s=0.01, what="a finished load")
    return box[0]


def _csv(path: Path, rows: int) -> Path:
    i = np.arange(rows)
    path.write_text(
        "t_s,z_m,yaw_deg\n"
        + "".join(
            f"{a:.2f},{b:.4f},{c:.1f}\n" for a, b, c in zip(i * 0.01, 0.3 + 0.2 * (i % 2000) / 2000, (i % 720) - 360.0)
        )
    )
    return path


def test_a_file_is_parsed_by_the_worker_and_arrives_as_the_same_arrays_mapped_read_only(tmp_path: Path) -> None:
    f = _csv(tmp_path / "wp.csv", 100_000)
    loader = TrajectoryLoader(10.0)
    try:
        loader.submit("paper-request", "paper")
        done = _next(loader)
        assert done.request == "paper-request" and done.trajectory is not None and done.error == ""
        assert loader.worker_pid is None  # a spec without a file is parsed on the loader's thread
        loader.submit("file-request", f"{f}+heading:5=90")
        done = _next(loader)
        assert str(f) in done.error and "already gives the heading" in done.error  # the worker's reason
        loader.submit("file-request", str(f))
        done = _next(loader)
        assert done.request == "file-request" and done.error == "", done.error
        pid = loader.worker_pid
        assert pid is not None and pid != os.getpid()
        assert os.getpriority(os.PRIO_PROCESS, pid) >= 10 and os.sched_getscheduler(pid) == os.SCHED_OTHER
        here = load_pose_csv(f)
        got = done.trajectory
        for axis in (2, 5):
            table = got.depth if axis == 2 else got.axes[5]
            mine = here.depth if axis == 2 else here.axes[5]
            assert np.array_equal(table.times_s, mine.times_s) and np.array_equal(table.values, mine.values)
            assert not table.values.flags.writeable and not table.values.flags.owndata  # a read-only mapping
        assert got.depth.sample(123.456) == here.depth.sample(123.456)
        maps = Path("/proc/self/maps").read_text().splitlines()
        shared = [m for m in maps if "groundstation-trajectory-" in m]
        assert shared and all(m.endswith("(deleted)") for m in shared)  # mapped, and its file already removed
    finally:
        loader.close()
    wait_for(lambda: not _alive(pid), 10.0, what="the worker ended by close()")


def _alive(pid: int | None) -> bool:
    if pid is None:
        return False
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().split()[2] != "Z"
    except OSError:
        return False


def test_a_worker_that_dies_answers_its_load_with_the_reason_and_the_next_load_gets_a_new_one(
    tmp_path: Path,
) -> None:
    fifo = tmp_path / "never.csv"
    os.mkfifo(fifo)  # nobody writes it: the worker blocks in its read
    good = _csv(tmp_path / "good.csv", 1000)
    loader = TrajectoryLoader(10.0)
    try:
        loader.submit("blocked", str(fifo))
        wait_for(lambda: loader.worker_pid is not None, 30.0, what="the worker started")
        first = loader.worker_pid
        assert first is not None
        os.kill(first, signal.SIGKILL)  # wherever it is (starting, or blocked in the read): the same answer
        done = _next(loader)
        assert done.request == "blocked" and done.trajectory is None and "loader process stopped" in done.error
        loader.submit("next", str(good))
        done = _next(loader)
        assert done.request == "next" and done.trajectory is not None, done.error
        assert loader.worker_pid not in (None, first)
    finally:
        loader.close()


def test_close_ends_a_worker_blocked_on_a_file_at_once(tmp_path: Path) -> None:
    fifo = tmp_path / "never.csv"
    os.mkfifo(fifo)
    loader = TrajectoryLoader(10.0)
    loader.submit(None, str(fifo))
    wait_for(lambda: loader.worker_pid is not None, 30.0, what="the worker started")
    pid = loader.worker_pid
    closer = threading.Thread(target=loader.close)
    closer.start()
    closer.join(10.0)
    assert not closer.is_alive(), "close() waited for the blocked worker"
    wait_for(lambda: not _alive(pid), 10.0, what="the worker gone")
    assert loader.worker_pid is None


@pytest.mark.parametrize("spec", ["paper", "hold:0.5+heading:2=90"])
def test_specs_without_a_file_never_start_a_worker(spec: str) -> None:
    loader = TrajectoryLoader(10.0)
    try:
        loader.submit(None, spec)
        assert _next(loader).trajectory is not None and loader.worker_pid is None
    finally:
        loader.close()
