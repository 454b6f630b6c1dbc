"""Many tasks at once: every ``*.toml`` under a folder, on local processes or a Dask cluster, one summary table.

One code path for both: jobs go to a `concurrent.futures.Executor` (a `ProcessPoolExecutor`, or the executor of a
`distributed.Client`); the client submits them, collects them in completion order, resubmits a job whose worker
was lost, and summarises in task order. Each job is self-contained: the client parses the task once and the parsed
task travels with the job; the worker reads the robot's URDF from the path the task names (a path the workers
share) or, with ``ship=True``, receives the URDF text with the job as well. The worker that solves a job writes its
result folder, atomically (`trajplan.output.write_result`): it fills a hidden ``.<name>.<random>.partial`` folder
and renames it into place, so a result folder either is complete (``result.json`` inside, written last) or does
not exist. A job that fails (bad
input, infeasible) is reported in its row and never stops the others.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import shutil
import signal
import socket
import tempfile
import time
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path

from trajplan.errors import InfeasibleTaskError, TrajplanError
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
    "reclaim_finished",
    "run_batch",
    "run_job",
    "write_summary",
]

_LOGGER = logging.getLogger(__name__)

RESULT_FILE = "result.json"  # written last, inside the folder before it is renamed into place
CONNECT_TIMEOUT = 5.0  # s: a scheduler that does not answer this fast is reported as unreachable
DEFAULT_RETRIES = 1  # times a job whose worker was lost is submitted again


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

    The folder is filled under a hidden temporary name and renamed into place only when complete, so an
    interrupted or killed worker leaves no result folder behind, only a hidden ``.partial`` one that the
    next batch removes. A worker process belongs to the batch, so it sets the allocator for its solves
    (`trajplan.solver.reuse_freed_memory`; Dask's workers need it most, see the README).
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
                reference_source=ref.source if ref else "",
                reference_T=ref.T if ref and ref.T is not None else float("nan"),
                reference_J=ref.J if ref and ref.J is not None else float("nan"),
                **common,
            )
            result = dataclasses.replace(result, warnings=_messages(caught, rename))
            record = json.dumps(asdict(result), indent=1, allow_nan=True)
            write_result(folder, solution, task.output.format if job.plots else None, extra_files={RESULT_FILE: record})
            return dataclasses.replace(result, wall_time=time.perf_counter() - started)
        except InfeasibleTaskError as err:
            status, message = "infeasible", _renamed(str(err), rename)
        except TrajplanError as err:
            status, message = "error", _renamed(str(err), rename)
    return RunResult(
        status=status,
        message=message,
        wall_time=time.perf_counter() - started,
        warnings=_messages(caught, rename),
        **common,
    )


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
    """The rows of a batch in job order, how many were reused by ``--resume``, and whether it was interrupted."""

    results: list[RunResult] = field(default_factory=list)
    reused: int = 0
    retried: int = 0
    interrupted: bool = False

    @property
    def failed(self) -> list[RunResult]:
        """Rows that did not solve (bad input, infeasible, lost, or not run)."""
        return [r for r in self.results if r.status != "ok"]


@dataclass(frozen=True, eq=False)
class Workers:
    """Where jobs run: an executor, and the exceptions by which it reports a lost worker."""

    executor: Executor
    lost: tuple[type[BaseException], ...]  # a job failing with one of these is submitted again
    description: str


def run_batch(
    jobs: list[Job],
    workers: Workers | Executor,
    resume: bool = False,
    on_result: Callable[[RunResult], None] | None = None,
    retries: int = DEFAULT_RETRIES,
) -> BatchReport:
    """Run ``jobs`` and collect their rows in job order.

    Parameters
    ----------
    jobs : list of Job
        From `plan_jobs`.
    workers : Workers or Executor
        From `local_workers` or `cluster_workers`; a bare executor reports lost workers as `BrokenProcessPool`.
    resume : bool
        Reuse a job's stored result when it is complete and its fingerprint matches.
    on_result : callable, optional
        Called with each row as it arrives (reused ones first), e.g. to advance a progress bar.
    retries : int
        Times a job whose worker was lost (killed, crashed) is submitted again before it is reported as an error.

    Returns
    -------
    BatchReport
        With ``interrupted=True`` after Ctrl-C (KeyboardInterrupt): jobs not finished by then are cancelled and
        reported as "not run"; finished results are complete on disk.
    """
    if not isinstance(workers, Workers):
        workers = Workers(workers, (BrokenProcessPool,), type(workers).__name__)
    jobs = list(jobs)  # retries replace their job here, not in the caller's list
    report = BatchReport()
    done: dict[int, RunResult] = {}
    pending: dict[Future, int] = {}

    def submit(index: int, job: Job) -> None:
        try:
            pending[workers.executor.submit(run_job, job)] = index
        except workers.lost as err:  # a broken process pool takes no more jobs
            done[index] = _lost(job, err)

    def record(index: int, result: RunResult) -> None:
        done[index] = result
        if on_result:
            on_result(result)

    try:
        for index, job in enumerate(jobs):
            _discard_leftovers(job)
            stored = completed_result(job) if resume else None
            if stored is not None:
                report.reused += 1
                record(index, stored)
            else:
                submit(index, job)
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in sorted(finished, key=pending.__getitem__):  # deterministic order among simultaneous ones
                index = pending.pop(future)
                job = jobs[index]
                try:
                    result = future.result()
                except workers.lost as err:
                    if job.attempt <= retries:
                        _LOGGER.warning("job %s (seed %d) lost its worker (%s); retrying", job.key, job.seed, err)
                        report.retried += 1
                        jobs[index] = job = dataclasses.replace(job, attempt=job.attempt + 1)
                        submit(index, job)
                        continue
                    result = _lost(job, err)
                record(index, result)
    except KeyboardInterrupt:
        report.interrupted = True
        for future in pending:
            future.cancel()
    report.results = [
        done.get(i) or RunResult(job.key, job.run, job.seed, "not run", "interrupted") for i, job in enumerate(jobs)
    ]
    return report


def reclaim_finished(jobs: list[Job], results: list[RunResult]) -> list[RunResult]:
    """Replace the "not run" rows of an interrupted batch by the results that finished while the workers stopped.

    After Ctrl-C the client stops collecting, but a solve already running completes and puts its folder in place;
    call this once the executor has shut down so that the summary lists every complete folder.
    """
    return [
        (completed_result(job) or result) if result.status == "not run" else result
        for job, result in zip(jobs, results, strict=True)
    ]


def _lost(job: Job, err: BaseException) -> RunResult:
    return RunResult(
        job.key,
        job.run,
        job.seed,
        "error",
        f"worker lost after {job.attempt} attempt(s): {type(err).__name__}: {err}",
        attempt=job.attempt,
    )


def _ignore_interrupts() -> None:
    # Ctrl-C on a terminal reaches the whole process group. Workers ignore it so that no solve is cut in
    # the middle of writing; the client cancels what has not started and waits for what is running.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextmanager
def local_workers(jobs: int) -> Iterator[Workers]:
    """A pool of ``jobs`` worker processes; on leaving, jobs not started are cancelled, running ones finish."""
    executor = ProcessPoolExecutor(max_workers=jobs, initializer=_ignore_interrupts)
    try:
        yield Workers(executor, (BrokenProcessPool,), f"{jobs} local process(es)")
    finally:
        executor.shutdown(wait=True, cancel_futures=True)


@contextmanager
def cluster_workers(address: str, timeout: float = CONNECT_TIMEOUT) -> Iterator[Workers]:
    """The workers of the Dask scheduler at ``address`` (``tcp://host:port``), through ``Client.get_executor``.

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
        n_workers = len(client.scheduler_info().get("workers", {}))
        yield Workers(executor, (KilledWorker,), f"Dask scheduler {address} ({n_workers} workers)")
        executor.shutdown(wait=False)  # cancels what an interrupt left pending; no-op when all are done
    finally:
        client.close()


def write_summary(output: Path, results: Iterable[RunResult]) -> tuple[Path, Path]:
    """Write ``summary.csv`` (full precision) and ``summary.md`` (4 digits) into ``output``, each atomically."""
    rows = summary_rows(results)
    output = Path(output)
    output.mkdir(parents=True, exist_ok=True)
    return (
        write_text(output / "summary.csv", summary_csv(rows)),
        write_text(output / "summary.md", summary_markdown(rows)),
    )
