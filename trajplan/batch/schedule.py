"""`run_batch`: jobs submitted to workers, retried when a worker is lost, stopped cleanly on a signal."""

from __future__ import annotations

import dataclasses
import logging
from collections import deque
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, CancelledError, Executor, Future, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field

from trajplan.batch.jobs import Job, completed_result, discard_leftovers, run_job
from trajplan.batch.summary import RunResult
from trajplan.batch.workers import Stop, Workers

DEFAULT_RETRIES = 1  # times a job whose worker was lost is submitted again

_LOGGER = logging.getLogger(__name__)


POLL_INTERVAL = 0.1  # s: how soon the client acts on a stop request (Ctrl-C, SIGTERM) while it waits for results


@dataclass
class BatchReport:
    """The rows of a batch in job order, and how it ended.

    ``interrupted``: asked to stop (Ctrl-C, SIGTERM, `Stop`) before every job had run; ``terminated``: the workers
    were stopped at once, so jobs running then are "not run" too; ``write_error``: the first result folder that
    could not be written (read-only or full output), after which no more solves were started.
    """

    results: list[RunResult] = field(default_factory=list)
    reused: int = 0
    retried: int = 0
    interrupted: bool = False
    terminated: bool = False
    write_error: str = ""

    @property
    def failed(self) -> list[RunResult]:
        """Rows that did not solve (bad input, infeasible, lost, or not run)."""
        return [r for r in self.results if r.status != "ok"]


def run_batch(
    jobs: list[Job],
    workers: Workers | Executor,
    resume: bool = False,
    on_result: Callable[[RunResult], None] | None = None,
    retries: int = DEFAULT_RETRIES,
    *,
    stop: Stop | None = None,
    on_start: Callable[[Job], None] | None = None,
    on_retry: Callable[[Job, BaseException], None] | None = None,
    on_stop: Callable[[bool, list[Job]], None] | None = None,
) -> BatchReport:
    """Run ``jobs`` and collect their rows in job order.

    Parameters
    ----------
    jobs : list of Job
        From `plan_jobs`; they start in this order.
    workers : Workers or Executor
        From `local_workers` or `cluster_workers`; a bare executor reports lost workers as `BrokenProcessPool`.
    resume : bool
        Reuse a job's stored result when it is complete and its fingerprint matches.
    on_result : callable, optional
        Called with each row as it arrives (reused ones first), e.g. to advance a progress bar.
    retries : int
        Times a job whose worker was lost (killed, crashed) is submitted again before it is reported as an error.
    stop : Stop, optional
        Polled every `POLL_INTERVAL` seconds (`stop_on_signals` sets it from Ctrl-C and SIGTERM). A
        KeyboardInterrupt raised in here (Ctrl-C without `stop_on_signals`, or from a callback) counts as a
        signal: the first sets ``finish``, the next ``now``.
    on_start, on_retry : callable, optional
        Called with a job when it is submitted (for workers with a capacity: when it starts), and with a job
        and the error when it is submitted again after losing its worker.
    on_stop : callable, optional
        Called once with ``(False, running jobs)`` when the batch stops starting solves, and with ``(True,
        running jobs)`` before those are terminated.

    Returns
    -------
    BatchReport
        Jobs not started are "not run: interrupted"; jobs running when the workers were terminated are "not run:
        stopped while solving" unless their complete folder is on disk. Finished results are complete on disk.
    """
    if not isinstance(workers, Workers):
        workers = Workers(workers, (BrokenProcessPool,), type(workers).__name__)
    stop = stop if stop is not None else Stop()
    jobs = list(jobs)  # retries replace their job here, not in the caller's list
    report = BatchReport()
    done: dict[int, RunResult] = {}
    queued: deque[int] = deque()
    running: dict[Future, int] = {}
    announced = False

    def record(index: int, result: RunResult) -> None:
        done[index] = result
        if result.write_failed and not report.write_error:
            report.write_error = result.message
        if on_result:
            on_result(result)

    def accepting() -> bool:
        return not stop.finish.is_set() and not report.write_error

    def start_what_fits() -> None:
        capacity = workers.capacity()
        while queued and accepting() and (capacity is None or len(running) < capacity):
            index = queued.popleft()
            try:
                future = workers.executor.submit(run_job, jobs[index])
            except workers.lost as err:  # a broken pool takes no more jobs
                record(index, _lost(jobs[index], err))
                continue
            running[future] = index
            if on_start:
                on_start(jobs[index])

    def collect(future: Future) -> None:
        index = running.pop(future)
        job = jobs[index]
        try:
            result = future.result()
        except CancelledError:
            return
        except workers.lost as err:
            if job.attempt <= retries and accepting():
                _LOGGER.info("job %s (seed %d) lost its worker (%s); retrying", job.key, job.seed, err)
                report.retried += 1
                jobs[index] = dataclasses.replace(job, attempt=job.attempt + 1)
                queued.appendleft(index)  # first in line: it was running already
                if on_retry:
                    on_retry(jobs[index], err)
                return
            # Lost while the batch stops (e.g. a SIGTERM to the whole process group): not an error of the job.
            result = _lost(job, err) if accepting() else _not_run(job, STOPPED)
        except Exception as err:  # a bug met by one job (e.g. a library's RuntimeError): its row, not the batch's end
            _LOGGER.info("job %s (seed %d) raised", job.key, job.seed, exc_info=err)
            message = f"unexpected {type(err).__name__} (a bug: please report it): {err}"
            result = RunResult(job.key, job.run, job.seed, "error", message, attempt=job.attempt)
        record(index, result)

    def announce() -> None:
        nonlocal announced
        if not accepting() and not announced and (running or queued):
            announced = True
            if workers.capacity() is None:  # everything was submitted: take back what has not started
                for future in list(running):
                    if future.cancel():
                        running.pop(future)
            if on_stop:
                on_stop(False, [jobs[i] for i in running.values()])

    def step() -> None:
        announce()
        start_what_fits()
        finished, _ = wait(list(running), timeout=POLL_INTERVAL, return_when=FIRST_COMPLETED)
        for future in sorted(finished, key=running.__getitem__):  # deterministic order among simultaneous ones
            collect(future)

    for index, job in enumerate(jobs):
        discard_leftovers(job)
        stored = completed_result(job) if resume else None
        if stored is not None:
            report.reused += 1
            record(index, stored)
        else:
            queued.append(index)
    while (running or (queued and accepting())) and not stop.now.is_set():
        try:
            step()
        except KeyboardInterrupt:
            (stop.now if stop.finish.is_set() else stop.finish).set()
    announce()  # a stop that came with the last running job's result still says that the queued ones won't run
    stopped = {}
    if running and stop.now.is_set():
        report.terminated = True
        if on_stop:
            on_stop(True, [jobs[i] for i in running.values()])
        ended = workers.terminate() if workers.terminate is not None else False
        for future, index in running.items():
            future.cancel()
            if ended:  # its worker is gone: what it was staging will never be complete
                discard_leftovers(jobs[index])
            # A solve may have put its folder in place just before its worker was stopped.
            stopped[index] = completed_result(jobs[index]) or _not_run(jobs[index], STOPPED)
    report.interrupted = stop.finish.is_set()
    report.results = [done.get(i) or stopped.get(i) or _not_run(job, INTERRUPTED) for i, job in enumerate(jobs)]
    return report


INTERRUPTED = "interrupted"  # the message of a job never started


STOPPED = "stopped while solving"  # the message of a job whose worker was terminated


def _not_run(job: Job, why: str) -> RunResult:
    return RunResult(job.key, job.run, job.seed, "not run", why, attempt=job.attempt)


def _lost(job: Job, err: BaseException) -> RunResult:
    return RunResult(
        job.key,
        job.run,
        job.seed,
        "error",
        f"worker lost after {job.attempt} attempt(s): {type(err).__name__}: {err}",
        attempt=job.attempt,
    )
