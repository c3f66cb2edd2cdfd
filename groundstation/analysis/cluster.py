"""Jobs on a Dask cluster (``study --cluster``, ``tune --cluster``): a scheduler's workers fly them.

``connect(address)`` opens a ``distributed.Client`` on a running scheduler
(``dask scheduler``; a Slurm, PBS or Kubernetes cluster through
``dask-jobqueue`` / ``dask-kubernetes``; docs/guides/cluster.md) and checks,
before anything is submitted, that the workers can fly the jobs exactly as this
machine would: every worker must report the same ``provenance.fingerprint``
(the package's version and code digest, Python, numpy, scipy, the kernels'
backend, Dask). Each failure is one ``ClusterError`` line: no scheduler
answered, no worker joined, a worker runs other code, Dask is not installed.

``DaskRunner.map`` is ``pool.WorkerPool.map`` on the cluster: the jobs are
submitted at once, in their order (the scheduler starts them in that order),
each under a key made of the code digest and the job, so resubmitting a job
(a client started again) names the same task; results come back here as they
finish and are returned in the jobs' order, so the outcome does not depend on
which worker flew what. A worker that dies (killed, out of memory, its machine
gone) loses nothing: the scheduler runs its tasks again on another worker, up
to ``distributed.scheduler.allowed-failures`` times (3 by default), after
which the job is reported as failed (``KilledWorker``) and the others go on.
Every result carries the fingerprint of the worker that computed it, so a
worker that joins later with other code stops the run with a ``ClusterError``
instead of mixing its runs in.

Dask comes with the ``cluster`` extra (``pip install 'rpd-groundstation[cluster]'``);
this module imports it only when connecting.
"""

from __future__ import annotations

import hashlib
import logging
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import CancelledError
from typing import Any, TypeVar

from groundstation.analysis.pool import JobError, JobFailure, one_line, timed
from groundstation.analysis.progress import Progress
from groundstation.analysis.provenance import PACKAGE, fingerprint, fingerprint_digest

J = TypeVar("J")
R = TypeVar("R")

EXTRA = f"pip install '{PACKAGE}[cluster]'"
WAIT_FOR_WORKER_S = 60.0
"""How long ``connect`` waits for a first worker on a scheduler that has none."""


class ClusterError(RuntimeError):
    """The cluster cannot fly the jobs: one line saying why."""


def check_address(address: str) -> str:
    """``tcp://HOST:PORT`` (or ``tls://``, or ``HOST:PORT``, taken as tcp) -> the scheduler's address.

    Raises:
        ClusterError: not of that form.
    """
    text = address.strip()
    proto, sep, rest = text.rpartition("://")
    if not sep:
        proto, rest = "tcp", text
    host, colon, port = rest.rpartition(":")
    if proto not in ("tcp", "tls") or not colon or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ClusterError(f"--cluster: expected a Dask scheduler's address tcp://HOST:PORT, got {address!r}")
    return f"{proto}://{host}:{port}"


def on_worker(work: Callable[[J], R], job: J) -> tuple[str, str, float, R]:
    """``work(job)`` on a worker: (this worker's fingerprint digest, its address, CPU s, the result)."""
    try:
        from distributed import get_worker

        address = str(get_worker().address)
    except (ImportError, ValueError):
        address = "(not a worker)"
    cpu_s, out = timed(work, job)
    return fingerprint_digest(), address, cpu_s, out


def _differences(theirs: dict[str, str], mine: dict[str, str]) -> str:
    keys = [k for k in mine if theirs.get(k) != mine[k]] or [k for k in theirs if k not in mine]
    return "; ".join(f"{k} {theirs.get(k, 'absent')} where this machine has {mine.get(k, 'absent')}" for k in keys)


class DaskRunner:
    """The workers of a Dask scheduler as a ``pool.Runner`` (module docstring).

    Args:
        client: a connected ``distributed.Client`` (``connect`` makes one and checks its workers).
        address: the scheduler's address, for messages.
    """

    def __init__(self, client: Any, address: str) -> None:
        self._client = client
        self.address = address
        self.digest = fingerprint_digest()
        self.cpu_s = 0.0
        self.slots = max(1, sum(w.get("nthreads", 1) for w in client.scheduler_info(n_workers=-1)["workers"].values()))
        self.workers = len(client.scheduler_info(n_workers=-1)["workers"])

    def __enter__(self) -> DaskRunner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def key(self, work: Callable[..., Any], job: Any) -> str:
        """The task's name on the scheduler: the function, the code and the job."""
        text = f"{self.digest}|{work.__module__}.{work.__qualname__}|{job!r}"
        return f"{work.__name__}-{hashlib.sha256(text.encode()).hexdigest()[:32]}"

    def map(
        self,
        jobs: Sequence[J],
        work: Callable[[J], R],
        progress: Progress | None = None,
        weight: Callable[[J], int] = lambda job: 1,
        describe: Callable[[J], str] = str,
        keep_going: bool = False,
        on_result: Callable[[J, R], Any] | None = None,
    ) -> list[Any]:
        """``[work(job) for job in jobs]`` on the cluster, in the jobs' order (``pool.WorkerPool.map``).

        Raises:
            JobError: a job failed, without ``keep_going`` (the others are cancelled).
            ClusterError: the scheduler was lost, or a worker runs other code.
        """
        from distributed import as_completed

        results: list[Any] = [None] * len(jobs)
        futures: list[Any] = [
            self._client.submit(on_worker, work, job, key=self.key(work, job), pure=False) for job in jobs
        ]
        index = {id(f): i for i, f in enumerate(futures)}
        try:
            for fut in as_completed(list(futures), loop=self._client.loop):
                i = index[id(fut)]
                futures[i] = None
                try:
                    digest, worker, cpu_s, out = fut.result()  # a lost result is computed again first
                except CancelledError:
                    raise ClusterError(
                        f"lost the Dask scheduler at {self.address} ({describe(jobs[i])} cancelled); "
                        "the same command again goes on from what was kept"
                    ) from None
                except Exception as err:  # the job raised, or its workers kept dying (KilledWorker)
                    if not keep_going:
                        raise JobError(f"{describe(jobs[i])}: {one_line(err)}") from err
                    results[i] = JobFailure(describe(jobs[i]), one_line(err))
                else:
                    if digest != self.digest:
                        raise ClusterError(
                            f"worker {worker} on {self.address} runs other code than this machine "
                            f"({PACKAGE} {fingerprint()[PACKAGE]} here): stop it or install the same version"
                        )
                    self.cpu_s += cpu_s
                    results[i] = on_result(jobs[i], out) if on_result is not None else out
                if progress is not None:
                    progress.advance(weight(jobs[i]))
        except BaseException:
            left = [f for f in futures if f is not None]
            if left:
                try:
                    self._client.cancel(left)
                except Exception:  # the scheduler may be gone already
                    pass
            raise
        return results

    def close(self, terminate: bool = False) -> None:
        """Close the client (the cluster goes on; what this client submitted and no one else holds is dropped)."""
        if self._client is not None:
            _quiet(logging.CRITICAL)  # a lost scheduler was said already: no traceback of its reconnection
            try:
                self._client.close(timeout=10)
            except Exception:
                pass
            self._client = None


def _quiet(level: int) -> None:
    """Dask's loggers (each of which Dask's configuration may have set) at ``level`` or above only."""
    names = ["distributed", *(n for n in logging.root.manager.loggerDict if n.startswith("distributed."))]
    for name in names:
        logging.getLogger(name).setLevel(level)


def open_cluster(address: str | None, workers: int | None) -> DaskRunner | None:
    """The command line's ``--cluster ADDRESS`` (None: no cluster, the local pool), checked before
    anything is written.

    Raises:
        ClusterError: ``--workers`` given too (the cluster's workers decide), or ``connect``'s reasons.
    """
    if address is None:
        return None
    if workers is not None:
        raise ClusterError(
            "--cluster and --workers: the cluster's workers decide how many runs fly at once; give one or the other"
        )
    return connect(address)


def connect(address: str) -> DaskRunner:
    """A ``DaskRunner`` on the scheduler at ``address``, its workers checked (module docstring).

    The connection waits as long as Dask's ``distributed.comm.timeouts.connect`` (30 s unless
    set, e.g. ``DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT=5s``); a scheduler without workers is
    given ``WAIT_FOR_WORKER_S`` for a first one to join.

    Raises:
        ClusterError: Dask not installed, a bad address, no scheduler, no worker, a worker that runs
            other code or cannot run this package at all.
    """
    address = check_address(address)
    try:
        from distributed import Client
    except ImportError:
        raise ClusterError(f"--cluster needs Dask's distributed scheduler: {EXTRA}") from None
    _quiet(logging.ERROR)  # Dask's INFO/WARNING lines are not ours to print
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Dask's own version table: the check below says it in one line
            client = Client(address, set_as_default=False)
    except (OSError, TimeoutError) as err:
        raise ClusterError(f"--cluster {address}: no Dask scheduler answered ({one_line(err)})") from None
    try:
        try:
            client.wait_for_workers(1, timeout=WAIT_FOR_WORKER_S)
        except TimeoutError:
            raise ClusterError(
                f"--cluster {address}: no worker joined the scheduler in {WAIT_FOR_WORKER_S:g} s "
                f"(start some: dask worker {address} --nthreads 1)"
            ) from None
        _check_workers(client, address)
        return DaskRunner(client, address)
    except BaseException:
        client.close()
        raise


def _check_workers(client: Any, address: str) -> None:
    """Every worker reports this machine's fingerprint, else a ``ClusterError`` naming the first that differs."""
    mine = fingerprint()
    try:
        reports = client.run(fingerprint, on_error="return")
    except Exception as err:
        raise ClusterError(
            f"--cluster {address}: a worker cannot run {PACKAGE} ({one_line(err)}); install it on every worker"
        ) from None
    for worker, theirs in sorted(reports.items()):
        if isinstance(theirs, BaseException):
            raise ClusterError(
                f"worker {worker} on {address} cannot run {PACKAGE} ({one_line(theirs)}): "
                f"install this version there ({mine[PACKAGE]})"
            )
        if theirs != mine:
            raise ClusterError(
                f"worker {worker} on {address} would not fly the runs as this machine does: "
                f"{_differences(theirs, mine)}; install the same versions on every worker"
            )
