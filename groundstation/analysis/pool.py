"""Run independent jobs over the machine's cores, with a progress bar and an ETA.

``run_parallel(jobs, work, workers)`` calls the module-level function ``work``
on every job in worker processes (forked while the parent has no other thread, native ones included;
otherwise from a ``forkserver``, so nothing of its threads or zenoh sessions is
inherited) and
returns the results in the jobs' order, so the outcome does not depend on
which worker finished first. ``workers = 1`` runs them one after another in
this process (no pool). A job that raises stops the rest and is re-raised as
``JobError`` naming it; with ``keep_going`` its place in the results holds a
``JobFailure`` (the job and the reason, one line) and the other jobs go on.

``WorkerPool`` is one ``Runner``: what the study and the tuner hand their jobs
to. ``cluster.DaskRunner`` is the other: the same ``map`` over the workers of a
Dask scheduler. Both call ``on_result`` in this process as each job's result
arrives (the study keeps it in its cache there) and add up the jobs' CPU time
(``cpu_s``: the thread CPU seconds of ``work``, wherever it ran).

Progress goes to standard error (``progress.Progress``): a ``rich`` bar with
done/total, elapsed time and ETA on a terminal; otherwise a plain line every
15 s (and at the end), e.g. ``experiment: 40/160 runs (25%), 1m12s elapsed, ETA 3m36s``.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

from groundstation.analysis.progress import Progress

J = TypeVar("J")
R = TypeVar("R")


class JobError(RuntimeError):
    """A job failed; the message names it and says why."""


@dataclass(frozen=True)
class JobFailure:
    """A job that raised (``map`` with ``keep_going``): its name and why, one line."""

    job: str
    reason: str


def one_line(err: BaseException) -> str:
    """An exception as one line: its message (or its type when it has none), newlines folded."""
    text = " ".join(str(err).split())
    return text or type(err).__name__


def timed(work: Callable[[J], R], job: J) -> tuple[float, R]:
    """``work(job)`` and the CPU seconds of this thread it took (module level: it runs in the workers)."""
    c0 = time.thread_time()
    out = work(job)
    return time.thread_time() - c0, out


class Runner(Protocol):
    """What the study and the tuner hand their jobs to: ``WorkerPool`` here, ``cluster.DaskRunner`` on a cluster."""

    slots: int
    """Jobs run at once."""
    cpu_s: float
    """CPU seconds of the jobs run so far (their ``work``, wherever it ran)."""

    def map(
        self,
        jobs: Sequence[Any],
        work: Callable[[Any], Any],
        progress: Progress | None = None,
        weight: Callable[[Any], int] = ...,
        describe: Callable[[Any], str] = ...,
        keep_going: bool = False,
        on_result: Callable[[Any, Any], Any] | None = None,
    ) -> list[Any]:
        """``[work(job) for job in jobs]`` in the jobs' order (``WorkerPool.map``)."""
        ...

    def close(self, terminate: bool = False) -> None:
        """Let go of the workers (``terminate``: at once)."""
        ...


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def _os_threads() -> int:
    """Threads of this process, native ones included (zenoh's runtime threads outlive the sessions that
    started them and are invisible to ``threading``; a child forked beside them hangs in ``zenoh.open``)."""
    try:
        return len(os.listdir("/proc/self/task"))
    except OSError:
        return threading.active_count()


def _context() -> Any:
    """``fork`` while this process has no other thread, native ones included (fast, and the workers
    carry this process's command line), else ``forkserver`` (a clean interpreter, nothing of those
    threads inherited). Forked beside zenoh's native threads, a worker hung in ``zenoh.open`` and a
    pytest process died of SIGSEGV (both seen on CI-like runs)."""
    methods = multiprocessing.get_all_start_methods()
    if "fork" in methods and _os_threads() == 1:
        return multiprocessing.get_context("fork")
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


class WorkerPool:
    """Worker processes kept for several batches (``map``), e.g. the generations of a search.

    ``workers = 1``: no processes, jobs run in this one.
    """

    def __init__(self, workers: int | None = None) -> None:
        self.workers = workers or default_workers()
        self.slots = self.workers
        self.cpu_s = 0.0
        self._pool: ProcessPoolExecutor | None = None
        if self.workers > 1:
            self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=_context())

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        self.close(terminate=exc_type is not None)

    def close(self, terminate: bool = False) -> None:
        """Stop the workers: after their jobs, or at once (``terminate``: an error or a signal)."""
        if self._pool is not None:
            if terminate:
                for proc in list(getattr(self._pool, "_processes", {}).values()):
                    proc.terminate()
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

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
        """``[work(job) for job in jobs]`` in the jobs' order (module docstring).

        Args:
            keep_going: a job that raises leaves a ``JobFailure`` in its place; the others go on.
            on_result: called here with each job and its result as it arrives; its return value is
                what the results hold for that job.

        Raises:
            JobError: the first job that raised (without ``keep_going``; the others of the batch are
                cancelled), or a worker process died (the pool cannot go on).
        """
        results: list[Any] = [None] * len(jobs)

        def arrived(i: int, cpu_s: float, out: Any) -> None:
            self.cpu_s += cpu_s
            results[i] = on_result(jobs[i], out) if on_result is not None else out
            if progress is not None:
                progress.advance(weight(jobs[i]))

        def failed(i: int, err: BaseException) -> None:
            if not keep_going:
                raise JobError(f"{describe(jobs[i])}: {one_line(err)}") from err
            results[i] = JobFailure(describe(jobs[i]), one_line(err))
            if progress is not None:
                progress.advance(weight(jobs[i]))

        if self._pool is None or len(jobs) == 1:
            for i, job in enumerate(jobs):
                try:
                    cpu_s, out = timed(work, job)
                except Exception as err:
                    failed(i, err)
                    continue
                arrived(i, cpu_s, out)
            return results
        pending: dict[Future[tuple[float, R]], int] = {
            self._pool.submit(timed, work, job): i for i, job in enumerate(jobs)
        }
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    i = pending.pop(fut)
                    err = fut.exception()
                    if isinstance(err, BrokenProcessPool):
                        raise JobError(f"{describe(jobs[i])}: a worker process died ({one_line(err)})") from err
                    if err is not None:
                        failed(i, err)
                        continue
                    arrived(i, *fut.result())
        except BaseException:
            for fut in pending:
                fut.cancel()
            raise
        return results


def run_parallel(
    jobs: Sequence[J],
    work: Callable[[J], R],
    workers: int | None = None,
    label: str = "jobs",
    weight: Callable[[J], int] = lambda job: 1,
    unit: str = "runs",
    describe: Callable[[J], str] = str,
    runner: Runner | None = None,
    keep_going: bool = False,
    on_result: Callable[[J, R], Any] | None = None,
) -> list[Any]:
    """``[work(job) for job in jobs]`` over ``workers`` processes (or ``runner``'s), in the jobs' order.

    Args:
        jobs: picklable job descriptions.
        work: a module-level function (it crosses to the workers by name).
        workers: processes (default: the cores this process may use; 1: in this process).
        label: the progress line's label.
        weight: how many progress units a job counts for (e.g. its number of runs).
        unit: the name of a progress unit.
        describe: a job's name in an error.
        runner: run the jobs there instead (e.g. a ``cluster.DaskRunner``; kept open).
        keep_going: a job that raises leaves a ``JobFailure`` in its place (``WorkerPool.map``).
        on_result: called here with each job and its result as it arrives (``WorkerPool.map``).

    Raises:
        JobError: the first job that raised, without ``keep_going`` (the others are cancelled).
    """
    progress = Progress(label, sum(weight(j) for j in jobs), unit)
    try:
        if runner is not None:
            with stop_on_sigterm():
                return runner.map(jobs, work, progress, weight, describe, keep_going, on_result)
        workers = min(workers or default_workers(), max(1, len(jobs)))
        with stop_on_sigterm(), WorkerPool(workers) as pool:
            return pool.map(jobs, work, progress, weight, describe, keep_going, on_result)
    finally:
        progress.close()


@contextmanager
def stop_on_sigterm() -> Iterator[None]:
    """SIGTERM raises ``SystemExit`` in the main thread while inside, so the workers are stopped
    (``WorkerPool``'s exit) instead of being left orphaned; elsewhere a no-op."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGTERM)

    def _raise(signum: int, frame: Any) -> None:
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, _raise)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
