"""The local pool (real worker processes): a job that raises is reported with its reason and the rest kept
(``keep_going``), or stops the batch naming it; results keep the jobs' order; ``on_result`` runs here, once
per job; the jobs' CPU time is added up."""

from __future__ import annotations

import os

import pytest

from groundstation.analysis.pool import JobError, JobFailure, WorkerPool, run_parallel


def square_unless_seven(n: int) -> tuple[int, int]:
    """The job's square and the worker's pid; job 7 raises (module level: it crosses to the workers)."""
    if n == 7:
        raise ValueError(f"job {n}: no square today\nsecond line")
    return n * n, os.getpid()


@pytest.mark.parametrize("workers", [1, 2])
def test_a_job_that_raises_is_reported_with_its_reason_and_the_others_kept(workers: int) -> None:
    arrived: list[int] = []

    def keep(job: int, out: tuple[int, int]) -> int:
        arrived.append(job)
        return out[0]

    jobs = list(range(10))
    with WorkerPool(workers) as pool:
        out = pool.map(jobs, square_unless_seven, describe=lambda j: f"job {j}", keep_going=True, on_result=keep)
        assert pool.cpu_s >= 0.0
    assert out[7] == JobFailure("job 7", "job 7: no square today second line")
    assert [x for i, x in enumerate(out) if i != 7] == [n * n for n in jobs if n != 7]
    assert sorted(arrived) == [n for n in jobs if n != 7]  # once each, the failed one never


def test_without_keep_going_the_first_failure_stops_the_batch_naming_the_job() -> None:
    with pytest.raises(JobError, match=r"^job 7: job 7: no square today second line$"):
        run_parallel(list(range(10)), square_unless_seven, workers=2, describe=lambda j: f"job {j}")


def test_the_jobs_run_in_the_worker_processes() -> None:
    out = run_parallel(list(range(6)), square_unless_seven, workers=2)
    assert [sq for sq, _ in out] == [n * n for n in range(6)]
    assert os.getpid() not in {pid for _, pid in out}
