"""Many tasks at once: every ``*.toml`` under a folder, on local processes or a Dask cluster, one summary table.

One code path for both: jobs go to a `concurrent.futures.Executor` (one single-process `ProcessPoolExecutor` per
local worker, or the executor of a `distributed.Client`). The client keeps as many jobs submitted as there are
workers, so a submitted job is a running one; it collects them in completion order, resubmits a job whose worker
was lost, and summarises in task order. Each job is self-contained: the client parses the task once and the
parsed task travels with the job; the worker reads the robot's URDF from the path the task names (a path the
workers share) or, with ``ship=True``, receives the URDF text with the job as well. The worker that solves a job
writes its result folder as a whole (`trajplan.output.write_result`: staged under a hidden name and swapped into
place, ``result.json`` inside, written last), so a result folder either is complete or does not exist. A job that
fails (bad input, infeasible) is reported in its row and never stops the others; an output folder that takes no
more results (read-only, full) stops the batch from starting more.

Stopping (`Stop`, `stop_on_signals`): "finish" starts nothing new and lets the running solves end; "now" kills
the local workers at once. Local workers die with their client, even one killed with ``kill -9``.
"""

from __future__ import annotations

import ctypes
import dataclasses
import errno
import hashlib
import json
import logging
import math
import multiprocessing
import multiprocessing.connection
import os
import shutil
import signal
import socket
import sys
import tempfile
import threading
import time
import warnings
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Mapping
from concurrent.futures import FIRST_COMPLETED, CancelledError, Executor, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager, suppress
from dataclasses import asdict, dataclass, field
from pathlib import Path

from trajplan.errors import InfeasibleTaskError, InputError, OutputError, TrajplanError
from trajplan.output import RESULT_H5, write_result, write_text
from trajplan.robot import load_robot
from trajplan.solver import reuse_freed_memory, solve_task
from trajplan.summary import RunResult, summary_csv, summary_markdown, summary_rows
from trajplan.task import Task, parse_task, with_overrides

__all__ = [
    "DEFAULT_RETRIES",
    "BatchReport",
    "Job",
    "RunResult",
    "SchedulerError",
    "Workers",
    "cluster_workers",
    "local_workers",
    "plan_jobs",
    "Stop",
    "prepare_output",
    "stop_on_signals",
    "run_batch",
    "run_job",
    "write_summary",
]

_LOGGER = logging.getLogger(__name__)

RESULT_FILE = "result.json"  # written last, inside the folder before it is renamed into place
CONNECT_TIMEOUT = 5.0  # s: a scheduler that does not answer this fast is reported as unreachable
DEFAULT_RETRIES = 1  # times a job whose worker was lost is submitted again
POLL_INTERVAL = 0.1  # s: how soon the client acts on a stop request (Ctrl-C, SIGTERM) while it waits for results
# A result folder failing with one of these means the output takes no more results: the batch starts no more solves.
WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM})


class SchedulerError(TrajplanError):
    """The Dask scheduler cannot be reached, or the Dask extra is not installed."""


@dataclass(frozen=True, eq=False)
class Job:
    """One solve of one task with one seed, and where its result goes."""

    task_path: str  # as found under the batch folder
    key: str  # the task's path relative to the batch folder, without .toml: its result folder
    run: int  # 0 … runs−1
    seed: int
    output_dir: str  # the result folder of this run
    fingerprint: str  # what the result was computed from (task text, seed, robot file): ``--resume`` compares it
    task: Task | None = None  # parsed by the client, seed applied; None when the task file is bad
    error: str = ""  # why the task file could not be parsed
    robot_text: str | None = None  # the URDF's text, when shipped to workers that do not share the robot's path
    plots: bool = True  # draw the PNG figures too (about 1.7 s per solve; the HDF5 file alone is ~50 ms)
    attempt: int = 1  # 1 for the first submission, 2 for the first retry …


def discover_tasks(directory: Path) -> list[Path]:
    """Every ``*.toml`` under ``directory``, recursively, in sorted order (hidden folders skipped)."""
    directory = Path(directory)
    found = (p for p in directory.rglob("*.toml") if p.is_file())
    return sorted(p for p in found if not any(part.startswith(".") for part in p.relative_to(directory).parts))


def plan_jobs(
    directory: Path,
    output: Path,
    runs: int = 1,
    seed: int | None = None,
    ship: bool = False,
    plots: bool = True,
    overrides: Mapping[str, int | float | bool] | None = None,
) -> list[Job]:
    """The jobs of a batch: ``runs`` solves per task with seeds ``seed + k`` (or the task's own seed + k).

    Parameters
    ----------
    directory : Path
        Searched recursively for ``*.toml`` task files.
    output : Path
        Result folders go to ``output / <task path relative to directory>`` (``/run-<k>`` when ``runs > 1``).
    runs : int
        Solves per task.
    seed : int or None
        First seed; None: each task's own ``optimizer.seed``.
    ship : bool
        Put the robot's URDF text into the job, for workers that cannot read the robot's path.
    plots : bool
        Draw the figures of each result (a result without them is not reused by a batch that wants them).
    overrides : mapping, optional
        ``[optimizer]`` settings applied to every task, as `trajplan.task.with_overrides` takes them (the
        command line's ``--population``, ``--no-refine`` …).
    """
    directory, output = Path(directory), Path(output)
    overrides = dict(overrides or {})
    jobs = []
    for path in discover_tasks(directory):
        text = path.read_text(encoding="utf-8", errors="replace")
        key = path.relative_to(directory).with_suffix("").as_posix()
        task: Task | None = None
        error, robot_bytes = "", b""
        try:
            task = parse_task(text, path)
            robot_bytes = task.robot_path.read_bytes()
        except TrajplanError as err:
            error = str(err)
        except OSError as err:  # the robot file vanished or is unreadable between parsing and reading
            error = f"{path}: robot: expected a readable URDF file, got {err}"
        base = seed if seed is not None else (task.optimizer.seed if task is not None else 0)
        robot_sha = hashlib.sha256(robot_bytes).hexdigest()
        for k in range(runs):
            folder = output / key if runs == 1 else output / key / f"run-{k:03d}"
            run_seed = base + k
            run_task, run_error = task, error
            if task is not None:
                try:
                    run_task = with_overrides(task, **overrides, seed=run_seed)
                except TrajplanError as err:  # e.g. a seed out of range
                    run_task, run_error = None, str(err)
            settings = "".join(f"\0{k}={v!r}" for k, v in sorted(overrides.items()))
            made_from = f"{text}\0seed={run_seed}\0robot={robot_sha}\0plots={plots:d}{settings}"
            fingerprint = hashlib.sha256(made_from.encode()).hexdigest()
            jobs.append(
                Job(
                    task_path=str(path),
                    key=key,
                    run=k,
                    seed=run_seed,
                    output_dir=str(folder),
                    fingerprint=fingerprint,
                    task=run_task,
                    error=run_error,
                    robot_text=robot_bytes.decode("utf-8", errors="replace") if ship and run_task else None,
                    plots=plots,
                )
            )
    return jobs


def run_job(job: Job) -> RunResult:
    """Solve one job and put its result folder in place; return its row. Runs in a worker.

    The folder is staged and swapped into place as a whole (`trajplan.output.write_result`), ``result.json``
    last, so an interrupted or killed worker leaves no result folder behind, only a hidden staging folder that
    the next batch removes. ``wall_time`` counts from receiving the job to its solution (robot read, search,
    refinement, dense re-check): ``result.json`` is part of the folder, so the writing itself cannot be in it.
    A folder that cannot be written (read-only, full: `WRITE_ERRNOS`) gives an "error" row with
    ``write_failed``, on which `run_batch` stops starting solves. A worker process belongs to the batch, so it
    sets the allocator for its solves (`trajplan.solver.reuse_freed_memory`; Dask's workers need it most).
    """
    reuse_freed_memory()
    started = time.perf_counter()
    worker = f"{socket.gethostname()}:{os.getpid()}"
    common = dict(key=job.key, run=job.run, seed=job.seed, attempt=job.attempt, worker=worker)
    if job.task is None:
        return RunResult(status="error", message=job.error, **common)
    folder = Path(job.output_dir)
    with warnings.catch_warnings(record=True) as caught, tempfile.TemporaryDirectory(prefix="trajplan-") as scratch:
        warnings.simplefilter("always")
        task, rename = job.task, {}
        if job.robot_text is not None:
            # Shipped: the worker cannot read the client's robot path, so the URDF goes to a scratch file of
            # the same name (meshes are never loaded: the URDF alone defines the model). Messages and the
            # result name the client's path, so that `trajplan verify` works where the batch was started.
            local = Path(scratch) / task.robot_path.name
            local.write_text(job.robot_text, encoding="utf-8")
            rename = {str(local): str(task.robot_path)}
            task = dataclasses.replace(task, robot_path=local)
        try:
            solution = solve_task(task, load_robot(task.robot_path, task.tip_link))
        except InfeasibleTaskError as err:
            status, message = "infeasible", _renamed(str(err), rename)
        except TrajplanError as err:
            status, message = "error", _renamed(str(err), rename)
        else:
            wall_time = time.perf_counter() - started
            if rename:
                solution = dataclasses.replace(solution, robot_path=str(job.task.robot_path))
            opt, ref = task.optimizer, task.reference
            result = RunResult(
                status="ok",
                fingerprint=job.fingerprint,
                robot=job.task.robot_path.name,
                n_dof=len(solution.joint_names),
                alpha=solution.alpha,
                beta=solution.beta,
                knots=f"{opt.path_knots}/{opt.motion_knots}",
                population=opt.population,
                generations=solution.history.generations,
                T=solution.T,
                J=solution.J,
                binding=solution.binding,
                evaluations=solution.history.evaluations,
                wall_time=wall_time,
                reference_source=ref.source if ref else "",
                reference_T=ref.T if ref and ref.T is not None else float("nan"),
                reference_J=ref.J if ref and ref.J is not None else float("nan"),
                warnings=_messages(caught, rename),
                **common,
            )
            record = json.dumps(asdict(result), indent=1, allow_nan=True)
            try:
                write_result(
                    folder, solution, task.output.format if job.plots else None, extra_files={RESULT_FILE: record}
                )
            except (OSError, TrajplanError) as err:
                cause = err if isinstance(err, OSError) else err.__cause__
                if not isinstance(cause, OSError):  # e.g. the folder holds other files: this job's own problem
                    return dataclasses.replace(result, status="error", message=str(err), fingerprint="")
                return dataclasses.replace(
                    result,
                    status="error",
                    message=_write_error(folder, cause),
                    fingerprint="",
                    write_failed=cause.errno in WRITE_ERRNOS,
                )
            return result
    return RunResult(
        status=status,
        message=message,
        wall_time=time.perf_counter() - started,
        warnings=_messages(caught, rename),
        **common,
    )


def _write_error(folder: Path, err: OSError) -> str:
    """The error line of a result folder that could not be written."""
    # The errno's text: an HDF5 error's own message runs over several lines of internals.
    got = os.strerror(err.errno) if err.errno else str(err)
    return f"{folder}: output: expected a writable folder with free space, got {got}"


def _renamed(text: str, rename: dict[str, str]) -> str:
    for old, new in rename.items():
        text = text.replace(old, new)
    return text


def _messages(caught: list[warnings.WarningMessage], rename: dict[str, str]) -> tuple[str, ...]:
    return tuple(dict.fromkeys(_renamed(str(w.message), rename) for w in caught))


def _discard_leftovers(job: Job) -> None:
    """Remove hidden ``.partial`` / ``.old`` folders that a killed earlier batch left beside this job's folder."""
    folder = Path(job.output_dir)
    if folder.parent.is_dir():
        for pattern in (f".{folder.name}.*.partial", f".{folder.name}.*.old"):
            for leftover in folder.parent.glob(pattern):
                shutil.rmtree(leftover, ignore_errors=True)


def completed_result(job: Job) -> RunResult | None:
    """The stored result of ``job`` if its folder is complete and was computed from the same task and seed."""
    marker = Path(job.output_dir) / RESULT_FILE
    if not (marker.is_file() and (marker.parent / RESULT_H5).is_file()):
        return None
    try:
        stored = json.loads(marker.read_text())
        stored["warnings"] = tuple(stored.get("warnings", ()))
        result = RunResult(**stored)
    except (ValueError, TypeError):
        return None
    return result if result.fingerprint == job.fingerprint else None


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


@dataclass(frozen=True, eq=False)
class Workers:
    """Where jobs run: an executor, the exceptions by which it reports a lost worker, and how to stop it.

    ``capacity()`` is how many jobs the workers run at once (None: no limit known, every job is submitted at
    once and a stop cancels those not started); `run_batch` keeps at most that many submitted, so a job
    submitted is a job running and a stop never has queued jobs to take back. ``terminate()`` stops the
    running jobs at once and returns whether they have ended (None, or False: they may still run and finish on
    their own).
    """

    executor: Executor
    lost: tuple[type[BaseException], ...]  # a job failing with one of these is submitted again
    description: str
    capacity: Callable[[], int | None] = lambda: None
    terminate: Callable[[], bool] | None = None


@dataclass(frozen=True, eq=False)
class Stop:
    """A request to stop a batch, set by a signal handler or another thread and polled by `run_batch`.

    ``finish``: start no more solves, let the running ones finish. ``now``: stop the running ones as well, at
    once. ``signals`` lists the signals received (`stop_on_signals`), for the exit code.
    """

    finish: threading.Event = field(default_factory=threading.Event)
    now: threading.Event = field(default_factory=threading.Event)
    signals: list[int] = field(default_factory=list)


@contextmanager
def stop_on_signals(stop: Stop) -> Iterator[Stop]:
    """Turn SIGINT and SIGTERM into ``stop`` while the block runs, then restore the handlers (main thread only).

    The first SIGINT (Ctrl-C) sets ``finish``; a second one, or SIGTERM at any time, sets ``now`` too. The
    handlers only set events: whatever the main thread was doing goes on, and `run_batch` acts on them within
    `POLL_INTERVAL`. Outside `run_batch` (planning the jobs, writing the summary) nothing is cut short.
    """

    def handle(signum: int, frame: object) -> None:
        stop.signals.append(signum)
        if signum != signal.SIGINT or stop.finish.is_set():
            stop.now.set()
        stop.finish.set()

    if threading.current_thread() is not threading.main_thread():  # Python runs signal handlers there only
        yield stop
        return
    previous = {signum: signal.signal(signum, handle) for signum in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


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
        _discard_leftovers(job)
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
                _discard_leftovers(jobs[index])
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


# ------------------------------------------------------------------------------------------------ local workers


def _start_worker(client: int, warm_up: str | None) -> None:
    """Prepare a local worker process: ignore Ctrl-C, die with the client, set the allocator, load a robot once.

    Ctrl-C on a terminal reaches the whole process group: workers ignore it, and the client decides (finish the
    running solves, or terminate the workers). A worker must not outlive its client (killed with ``kill -9``, it
    cannot terminate them): on Linux the kernel sends SIGKILL when the worker's parent ends (``PR_SET_PDEATHSIG``;
    the parent is the client, or its forkserver, which exits with the client); everywhere, a watchdog thread ends
    the process when its parent changes or the client is gone. Loading the batch's first robot here imports the
    URDF reader (~0.7 s) before any job, so that a job's ``wall_time`` is its own.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = os.getppid()
    if sys.platform.startswith("linux"):
        with suppress(OSError, AttributeError):  # no prctl in this libc: the watchdog alone
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    if not _alive(client):  # the client ended before the death signal was armed
        os._exit(1)
    threading.Thread(target=_watch_client, args=(client, parent), name="trajplan-watchdog", daemon=True).start()
    reuse_freed_memory()
    if warm_up is not None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the job that solves with this robot reports its warnings
            with suppress(TrajplanError, OSError):  # the job that needs this robot reports the error
                load_robot(Path(warm_up))


_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
TERMINATE_WAIT = 10.0  # s: a guard on waiting for killed workers to end (SIGKILL takes effect at once)
WATCHDOG_PERIOD = 0.5  # s: how soon a worker whose client was killed notices it, where PR_SET_PDEATHSIG is missing


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # the pid now belongs to another user's process
        return False
    return True


def _watch_client(client: int, parent: int) -> None:
    while os.getppid() == parent and _alive(client):
        time.sleep(WATCHDOG_PERIOD)
    os._exit(1)  # orphaned: nobody will collect this worker's results


class _ProcessSlots(Executor):
    """``n`` worker processes, each the single process of its own `ProcessPoolExecutor`, one job at a time.

    A pool of n processes shares its fate: one process killed breaks the pool, and every job in it fails with
    `BrokenProcessPool`, those running on healthy processes too. A pool per process confines a loss to the job
    that process ran: its slot gets a fresh process for the next job, and the others go on.
    """

    def __init__(self, n: int, warm_up: str | None) -> None:
        methods = multiprocessing.get_all_start_methods()
        # A forkserver forks each worker from a clean single-threaded process that has imported trajplan once:
        # forking the client itself (which runs threads: the pools', the progress display's) can deadlock the
        # child, and spawning would import trajplan again for every worker.
        self._context = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
        if self._context.get_start_method() == "forkserver":
            self._context.set_forkserver_preload([__name__])
        self._initargs = (os.getpid(), warm_up)
        self._pools: list[ProcessPoolExecutor | None] = [None] * n
        self._jobs: list[Future | None] = [None] * n

    @property
    def n_slots(self) -> int:
        return len(self._pools)

    def submit(self, fn: Callable, /, *args: object, **kwargs: object) -> Future:
        """Run ``fn(*args, **kwargs)`` on an idle process; raise RuntimeError when every process is busy."""
        slot = next((i for i, job in enumerate(self._jobs) if job is None or job.done()), None)
        if slot is None:
            raise RuntimeError("every worker process is busy")
        pool, last = self._pools[slot], self._jobs[slot]
        broken = last is not None and not last.cancelled() and isinstance(last.exception(), BrokenProcessPool)
        for _ in range(2):  # a process that died while idle shows only when it is given a job
            if pool is None or broken:
                if pool is not None:
                    pool.shutdown(wait=False)
                pool = ProcessPoolExecutor(
                    max_workers=1, mp_context=self._context, initializer=_start_worker, initargs=self._initargs
                )
                self._pools[slot] = pool
            try:
                future = pool.submit(fn, *args, **kwargs)
                break
            except BrokenProcessPool:
                broken = True
        else:  # pragma: no cover - a fresh pool refusing its first job
            raise BrokenProcessPool("a fresh worker process could not be started")
        self._jobs[slot] = future
        return future

    def terminate(self) -> bool:
        """Kill every worker process now (SIGKILL: a stopped process ends too); return whether all have ended."""
        sentinels = []
        for pool in self._pools:
            if pool is None:
                continue
            # Python 3.14 has this as ProcessPoolExecutor.kill_workers(); it does the same.
            processes = list((pool._processes or {}).values())
            for process in processes:
                process.kill()
            sentinels += [process.sentinel for process in processes]
            pool.shutdown(wait=False, cancel_futures=True)
        # Ended, not only signalled: a folder not in place now will never be (what run_batch checks next).
        deadline = time.monotonic() + TERMINATE_WAIT
        while sentinels and time.monotonic() < deadline:
            ready = multiprocessing.connection.wait(sentinels, timeout=deadline - time.monotonic())
            sentinels = [s for s in sentinels if s not in ready]
        return not sentinels

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        for pool in self._pools:
            if pool is not None:
                pool.shutdown(wait=wait, cancel_futures=cancel_futures)


@contextmanager
def local_workers(jobs: int, warm_up: Path | None = None) -> Iterator[Workers]:
    """``jobs`` worker processes, each running one job at a time; on leaving, the processes are stopped.

    A process killed or crashed costs only the job it ran (see `run_batch`'s ``retries``); the next job on its
    slot starts a fresh process. ``warm_up``: a robot file each process loads once when it starts (the batch's
    first), so that no job's time includes importing the URDF reader. Processes start when the first jobs
    are submitted, not here.
    """
    slots = _ProcessSlots(jobs, None if warm_up is None else str(warm_up))
    try:
        yield Workers(slots, (BrokenProcessPool,), f"{jobs} local process(es)", lambda: slots.n_slots, slots.terminate)
    finally:
        slots.shutdown(wait=True, cancel_futures=True)


# ----------------------------------------------------------------------------------------------- a Dask cluster


@contextmanager
def cluster_workers(address: str, timeout: float = CONNECT_TIMEOUT) -> Iterator[Workers]:
    """The workers of the Dask scheduler at ``address`` (``tcp://host:port``), through ``Client.get_executor``.

    The batch keeps as many jobs submitted as the cluster has worker threads (asked at most every
    `CAPACITY_REFRESH` seconds), so that stopping the batch leaves no job queued on a worker. A job running on a
    worker cannot be stopped from the client (Dask does not interrupt a task's thread): on "now", the client
    cancels its jobs and leaves; a solve already running finishes and puts its folder in place on its own.

    Raises
    ------
    SchedulerError
        The scheduler does not answer within ``timeout`` seconds, or dask.distributed is not installed.
    """
    try:
        # Imported here, not at the top: the Dask extra is optional and the rest of trajplan works without it.
        from distributed import Client, KilledWorker
    except ImportError as err:
        raise SchedulerError(
            f"{address}: running on a Dask cluster needs the Dask extra: pip install 'trajplan[dask]' ({err})"
        ) from err
    try:
        client = Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as err:
        raise SchedulerError(f"cannot reach the Dask scheduler at {address} within {timeout:g} s: {err}") from err
    try:
        # pure=False: a resubmitted job gets a new key, instead of the erred result of its first attempt.
        executor = client.get_executor(pure=False)
        threads = _ClusterThreads(client)
        n_workers = len(client.nthreads())
        yield Workers(
            executor,
            (KilledWorker,),
            f"Dask scheduler {address} ({n_workers} workers)",
            threads,
            lambda: executor.shutdown(wait=False) or False,  # cancels; a task running on a worker goes on
        )
        executor.shutdown(wait=False)  # cancels what an interrupt left pending; no-op when all are done
    finally:
        client.close()


CAPACITY_REFRESH = 1.0  # s: how often the batch asks a Dask scheduler how many worker threads it has


class _ClusterThreads:
    """The number of worker threads of a Dask cluster, asked again after `CAPACITY_REFRESH` seconds."""

    def __init__(self, client: object) -> None:
        self._client, self._asked, self._threads = client, -math.inf, 1

    def __call__(self) -> int:
        if time.monotonic() - self._asked >= CAPACITY_REFRESH:
            # At least one: jobs then wait on the scheduler for a worker to join.
            self._threads = max(1, sum(self._client.nthreads().values()))
            self._asked = time.monotonic()
        return self._threads


# ------------------------------------------------------------------------------------------------------ output


def prepare_output(output: Path) -> Path:
    """Create the batch's output folder and check that it takes files, before any solve; return it.

    Raises
    ------
    InputError
        The folder cannot be created or written (a file of that name, read-only, no permission).
    """
    output = Path(output)
    try:
        output.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".trajplan-probe.", dir=output)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise InputError(output, "output", "a writable folder", err.strerror or str(err)) from err
    return output


def write_summary(output: Path, results: Iterable[RunResult]) -> tuple[Path, Path]:
    """Write ``summary.csv`` (full precision) and ``summary.md`` (4 digits) into ``output``, each atomically.

    Raises
    ------
    InputError
        A file could not be written (read-only or full output folder); an earlier summary is left as it was.
    """
    rows = summary_rows(results)
    output = Path(output)
    written = []
    for name, text in (("summary.csv", summary_csv(rows)), ("summary.md", summary_markdown(rows))):
        try:
            output.mkdir(parents=True, exist_ok=True)
            written.append(write_text(output / name, text))
        except (OSError, OutputError) as err:  # write_text reports the disk's error as OutputError
            cause = err if isinstance(err, OSError) else err.__cause__
            reason = cause.strerror if isinstance(cause, OSError) and cause.strerror else str(err)
            raise InputError(output / name, "summary", "a writable folder with free space", reason) from err
    return written[0], written[1]
