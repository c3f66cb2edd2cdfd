"""The study and the tuner on a real Dask cluster: a ``dask scheduler`` and two ``dask worker`` processes on
loopback (ephemeral ports), the shipped simulator in the workers.

results.json is the same byte for byte with one local worker, the local pool and the cluster; a worker killed
with SIGKILL mid-study loses no run and counts none twice; a client killed mid-study and started again
finishes from the cache; a job that raises is reported with the rest kept; bad input (no scheduler, a worker
running other code, ``--cluster`` with ``--workers``, Dask missing) is one line, exit 2, nothing written; a lost
scheduler stops the study in one line and a new one finishes it from the cache.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("distributed", reason="Dask is not installed (the cluster extra)")

from distributed import Client  # noqa: E402

from drivers.host.ports import free_port  # noqa: E402

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
WAIT_S = 240.0
"""The longest any event here is waited for (a loaded machine); every wait ends as soon as its event comes."""

# Two vehicles (one results.json each), two cases, two controllers, four seeds: 16 jobs of 2 runs.
STUDY = [
    "study",
    "--vehicle",
    "leonard",
    "--vehicle",
    "bluerov2_heavy",
    "--case",
    "nominal",
    "--case",
    "waves",
    "--controller",
    "pd",
    "--controller",
    "rpd",
    "--seeds",
    "1-4",
    "--duration",
    "5",
]
N_JOBS, N_RUNS = 16, 32


def _wait(what: str, ready: Callable[[], Any], deadline_s: float = WAIT_S, every_s: float = 0.05) -> Any:
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        value = ready()
        if value:
            return value
        time.sleep(every_s)
    raise AssertionError(f"waited {deadline_s:g} s for {what}")


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


class Cluster:
    """A scheduler and its workers, real processes on 127.0.0.1."""

    def __init__(self, tmp: Path, env: dict[str, str] | None = None) -> None:
        tmp.mkdir(parents=True, exist_ok=True)
        self.tmp = tmp
        self.env = {**os.environ, **(env or {})}
        self.workers: list[subprocess.Popen] = []
        sched_file = tmp / "scheduler.json"
        self.scheduler = subprocess.Popen(
            [sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0"]
            + ["--dashboard-address", "127.0.0.1:0", "--scheduler-file", str(sched_file)],
            stdout=subprocess.DEVNULL,
            stderr=open(tmp / "scheduler.log", "w"),  # noqa: SIM115 - the process holds it
            env=self.env,
        )
        self.address = _wait("the scheduler file", lambda: sched_file.exists() and _address(sched_file))
        self.client = Client(self.address, set_as_default=False, timeout=WAIT_S)

    def add_worker(self, cwd: Path | None = None, env: dict[str, str] | None = None) -> tuple[subprocess.Popen, str]:
        """One more worker (one thread, no nanny: SIGKILL kills the worker itself) and its address, once joined."""
        n = len(self.workers)
        before = set(self.client.scheduler_info(n_workers=-1)["workers"])
        proc = subprocess.Popen(
            [sys.executable, "-m", "dask", "worker", self.address, "--host", "127.0.0.1", "--nthreads", "1"]
            + ["--no-nanny", "--dashboard-address", "127.0.0.1:0", "--local-directory", str(self.tmp / f"w{n}")],
            stdout=subprocess.DEVNULL,
            stderr=open(self.tmp / f"worker{n}.log", "w"),  # noqa: SIM115 - the process holds it
            cwd=cwd,
            env={**self.env, **(env or {})},
        )
        self.workers.append(proc)
        joined = _wait("the worker to join", lambda: set(self.client.scheduler_info(n_workers=-1)["workers"]) - before)
        return proc, joined.pop()

    def close(self) -> None:
        self.client.close()
        for proc in self.workers:
            _stop(proc)
        _stop(self.scheduler)


def _address(path: Path) -> str | None:
    try:
        return json.loads(path.read_text())["address"]
    except (ValueError, KeyError):
        return None  # being written


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cluster]:
    c = Cluster(tmp_path_factory.mktemp("cluster"))
    try:
        c.add_worker()
        c.add_worker()
        yield c
    finally:
        c.close()


def _groundstation(*argv: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "groundstation.cli", *argv],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=ROOT,
        env={**os.environ, **(env or {})},
    )


def _start(*argv: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "groundstation.cli", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )


def _results(out: Path) -> dict[str, str]:
    return {v: (out / v / "results.json").read_text() for v in ("leonard", "bluerov2_heavy")}


def _logs(out: Path) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*.csv"))}


@pytest.fixture(scope="module")
def local(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The study on this machine's local pool, the reference every other way must match byte for byte."""
    out = tmp_path_factory.mktemp("local")
    done = _groundstation(*STUDY, "--workers", "2", "--out", str(out))
    assert done.returncode == 0, done.stderr
    return out


def test_one_worker_the_local_pool_and_the_cluster_give_the_same_results(
    local: Path, cluster: Cluster, tmp_path: Path
) -> None:
    one = _groundstation(*STUDY, "--workers", "1", "--out", str(tmp_path / "one"))
    assert one.returncode == 0, one.stderr
    dask = _groundstation(*STUDY, "--cluster", cluster.address, "--out", str(tmp_path / "dask"))
    assert dask.returncode == 0, dask.stderr
    reference = _results(local)
    assert _results(tmp_path / "one") == reference
    assert _results(tmp_path / "dask") == reference
    assert _logs(tmp_path / "dask") == _logs(local)  # the logs travelled back whole
    assert len(_logs(local)) == 2 * 2 * 2  # the first seed's: vehicles x cases x controllers
    meta = json.loads((tmp_path / "dask" / "study.json").read_text())
    assert meta["cluster"]["workers"] == 2 and meta["runs_flown"] == N_RUNS and meta["cpu_s_flown"] > 0
    assert f"study: {N_RUNS}/{N_RUNS} runs" in dask.stderr
    assert len(list((tmp_path / "dask" / "cache").glob("*.pkl"))) == N_JOBS


def test_a_worker_killed_mid_study_loses_no_run_and_counts_none_twice(
    local: Path, cluster: Cluster, tmp_path: Path
) -> None:
    victim, victim_address = cluster.add_worker()  # a third worker, killed below; the fixture's two go on
    out = tmp_path / "study"
    study = _start(*STUDY, "--cluster", cluster.address, "--out", str(out))
    try:
        held = _wait(
            "a task on the victim", lambda: cluster.client.processing(workers=[victim_address])[victim_address]
        )
        victim.send_signal(signal.SIGKILL)
        victim.wait()
        _wait(
            "the scheduler to drop the victim",
            lambda: victim_address not in cluster.client.scheduler_info(n_workers=-1)["workers"],
        )
        stdout, stderr = study.communicate(timeout=900)
    finally:
        _stop(study)
    assert study.returncode == 0, stderr
    assert held  # the victim was flying a job when it died: the scheduler ran it again elsewhere
    assert _results(out) == _results(local)
    meta = json.loads((out / "study.json").read_text())
    assert (meta["runs_flown"], meta["runs_failed"], meta["runs_from_cache_at_start"]) == (N_RUNS, 0, 0)
    progress = [line for line in stderr.splitlines() if line.startswith("study: ")]
    assert progress[-1].startswith(f"study: {N_RUNS}/{N_RUNS} runs (100%)"), progress
    assert len(list((out / "cache").glob("*.pkl"))) == N_JOBS
    cluster.workers.remove(victim)


def test_a_client_killed_mid_study_finishes_from_the_cache_when_started_again(
    local: Path, cluster: Cluster, tmp_path: Path
) -> None:
    out = tmp_path / "study"
    cache = out / "cache"
    study = _start(*STUDY, "--cluster", cluster.address, "--out", str(out))
    try:
        _wait("a first job kept", lambda: any(cache.glob("*.pkl")))
        study.send_signal(signal.SIGKILL)
        study.wait()
    finally:
        _stop(study)
    kept = len(list(cache.glob("*.pkl")))
    assert 0 < kept < N_JOBS and not (out / "leonard" / "results.json").exists()
    assert not list(cache.glob("*.tmp"))  # every entry there is whole
    again = _groundstation(*STUDY, "--cluster", cluster.address, "--out", str(out))
    assert again.returncode == 0, again.stderr
    meta = json.loads((out / "study.json").read_text())
    assert (
        meta["runs_from_cache_at_start"] >= 2 * kept and meta["runs_flown"] == N_RUNS - meta["runs_from_cache_at_start"]
    )
    assert "runs kept from an earlier run" in again.stderr
    assert _results(out) == _results(local)
    assert _logs(out) == _logs(local)


def test_a_job_that_raises_is_reported_and_the_others_kept(cluster: Cluster, tmp_path: Path) -> None:
    # thrust x 1e308: the simulated vehicle's state turns to NaN and the run raises; thrust x 1 flies
    argv = ["study", "--vehicle", "leonard", "--case", "nominal", "--controller", "rpd", "--seeds", "1-2"]
    argv += ["--duration", "3", "--sweep", "mismatch.thrust_scale=1:1e308:2", "--out", str(tmp_path)]
    done = _groundstation(*argv, "--cluster", cluster.address)
    assert done.returncode == 1, done.stderr
    failed = [line for line in done.stderr.splitlines() if line.startswith("FAILED: ")]
    assert len(failed) == 2 and all("thrust_scale=1e+308/rpd/seed" in f and "could not fly: " in f for f in failed)
    cases = json.loads((tmp_path / "results.json").read_text())["cases"]
    flown, broken = (
        cases["nominal@mismatch.thrust_scale=1"]["rpd"],
        cases["nominal@mismatch.thrust_scale=1e+308"]["rpd"],
    )
    assert flown["stats"]["rmse_z_m"]["n"] == 2 and "failed" not in flown
    assert set(broken["failed"]) == {"1", "2"} and broken["stats"]["rmse_z_m"]["mean"] is None
    assert len(list((tmp_path / "cache").glob("*.pkl"))) == 2  # the failed jobs are not kept: flown again next time
    assert (tmp_path / "report.md").exists()


def test_tune_on_the_cluster_finds_the_same_gains_as_on_the_local_pool(cluster: Cluster, tmp_path: Path) -> None:
    argv = ["tune", "--controller", "pd", "--budget", "5", "--duration", "4"]
    a = _groundstation(*argv, "--workers", "2", "--out", str(tmp_path / "local"))
    b = _groundstation(*argv, "--cluster", cluster.address, "--out", str(tmp_path / "dask"))
    assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr

    def search(path: Path) -> list[str]:
        return [line for line in path.read_text().splitlines() if not line.startswith("wall_s")]

    assert search(tmp_path / "dask" / "leonard-pd.toml") == search(tmp_path / "local" / "leonard-pd.toml")


def test_a_lost_scheduler_stops_the_study_in_one_line_and_a_new_one_finishes_it(local: Path, tmp_path: Path) -> None:
    out = tmp_path / "study"
    first = Cluster(tmp_path / "first")
    try:
        first.add_worker()
        study = _start(*STUDY, "--cluster", first.address, "--out", str(out))
        try:
            _wait("a first job kept", lambda: any((out / "cache").glob("*.pkl")))
            first.scheduler.send_signal(signal.SIGKILL)
            _, stderr = study.communicate(timeout=300)
        finally:
            _stop(study)
    finally:
        first.close()
    lines = stderr.strip().splitlines()
    assert study.returncode == 2 and lines[-1].startswith("groundstation study: lost the Dask scheduler at "), stderr
    assert not [line for line in lines if "Traceback" in line or " - ERROR - " in line], stderr
    second = Cluster(tmp_path / "second")
    try:
        second.add_worker()
        again = _groundstation(*STUDY, "--cluster", second.address, "--out", str(out))
    finally:
        second.close()
    assert again.returncode == 0, again.stderr
    assert json.loads((out / "study.json").read_text())["runs_from_cache_at_start"] > 0
    assert _results(out) == _results(local)


# ---------------------------------------------------------------------------- bad input


def _one_line_exit_2(done: subprocess.CompletedProcess, *words: str) -> str:
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, done.stderr
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


def test_no_scheduler_at_the_address_is_one_line_and_nothing_written(tmp_path: Path) -> None:
    address = f"tcp://127.0.0.1:{free_port()}"
    done = _groundstation(
        *STUDY,
        "--cluster",
        address,
        "--out",
        str(tmp_path / "out"),
        env={"DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "2s"},
    )
    _one_line_exit_2(done, "groundstation study:", address, "no Dask scheduler answered")
    assert not (tmp_path / "out").exists()


def test_cluster_with_workers_is_refused(cluster: Cluster, tmp_path: Path) -> None:
    for command in (STUDY, ["tune", "--controller", "pd"]):
        done = _groundstation(*command, "--cluster", cluster.address, "--workers", "2", "--out", str(tmp_path / "o"))
        _one_line_exit_2(done, "--cluster and --workers")
    assert not (tmp_path / "o").exists()


def test_without_dask_cluster_names_the_extra_to_install(tmp_path: Path) -> None:
    argv = ["tune", "--controller", "pd", "--cluster", "tcp://127.0.0.1:8786", "--out", str(tmp_path / "o")]
    code = (
        f"import sys; sys.modules['distributed'] = None; from groundstation.cli import main; sys.exit(main({argv!r}))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    _one_line_exit_2(done, "pip install 'rpd-groundstation[cluster]'")
    assert not (tmp_path / "o").exists()


def _other_version(tmp_path: Path) -> Path:
    """A copy of the package with one source file changed: another version of it."""
    other = tmp_path / "other"
    for name in ("groundstation", "drivers", "sim_vehicle", "config"):
        shutil.copytree(ROOT / name, other / name, ignore=shutil.ignore_patterns("__pycache__"))
    with open(other / "groundstation" / "core" / "types.py", "a") as f:
        f.write("\n# another version\n")
    return other


def test_a_worker_running_other_code_is_refused_before_anything_is_sent(tmp_path: Path) -> None:
    other = _other_version(tmp_path)
    c = Cluster(tmp_path)
    try:
        c.add_worker(cwd=other, env={"PYTHONPATH": str(other)})
        done = _groundstation(*STUDY, "--cluster", c.address, "--out", str(tmp_path / "out"))
        line = _one_line_exit_2(done, "groundstation study: worker tcp://127.0.0.1:", "rpd-groundstation")
        assert "install the same versions on every worker" in line
        assert not (tmp_path / "out").exists()
        assert not c.client.who_has()  # nothing was submitted
    finally:
        c.close()


def test_a_worker_running_other_code_that_joins_mid_study_stops_it_before_its_runs_are_kept(tmp_path: Path) -> None:
    other = _other_version(tmp_path)
    out = tmp_path / "out"
    c = Cluster(tmp_path)
    try:
        c.add_worker()
        # 16 jobs of two 10 s runs: the good worker is still busy long after the other one joined
        study = _start(*STUDY[:-1], "10", "--cluster", c.address, "--out", str(out))
        try:
            _wait("a first job kept", lambda: any((out / "cache").glob("*.pkl")))
            c.add_worker(cwd=other, env={"PYTHONPATH": str(other)})
            _, stderr = study.communicate(timeout=900)
        finally:
            _stop(study)
    finally:
        c.close()
    lines = stderr.strip().splitlines()
    assert study.returncode == 2, stderr
    assert lines[-1].startswith("groundstation study: worker tcp://127.0.0.1:") and "runs other code" in lines[-1]
    assert len(list((out / "cache").glob("*.pkl"))) < N_JOBS and not (out / "leonard" / "results.json").exists()
