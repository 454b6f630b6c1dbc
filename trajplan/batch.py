"""Many tasks at once: every ``*.toml`` under a folder, on local processes or a Dask cluster, one summary table.

One code path for both: jobs go to a `concurrent.futures.Executor` (a `ProcessPoolExecutor`, or the executor of a
`distributed.Client`); the client submits them, collects them in completion order, resubmits a job whose worker
was lost, and summarises in task order. Each job is self-contained: the client parses the task once and the parsed
task travels with the job; the worker reads the robot's URDF from the path the task names (a path the workers
share) or, with ``ship=True``, receives the URDF text with the job as well. The worker that solves a job writes its
result folder, atomically: it fills a hidden ``.<name>.<id>.partial`` folder and renames it into place, so a
result folder either is complete (``result.json`` inside, written last) or does not exist. A job that fails (bad
input, infeasible) is reported in its row and never stops the others.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import json
import logging
import os
import secrets
import shutil
import signal
import socket
import statistics
import tempfile
import time
import warnings
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path

from trajplan.errors import InfeasibleTaskError, TrajplanError
from trajplan.output import partial_path, write_solution
from trajplan.plotting import plot_solution
from trajplan.robot import load_robot
from trajplan.solver import solve_task
from trajplan.task import Task, parse_task, with_overrides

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


@dataclass(frozen=True, eq=False)
class RunResult:
    """The outcome of one job: a summary row, or the error that stopped it."""

    key: str
    run: int
    seed: int
    status: str  # "ok", "infeasible", "error" or "not run" (the batch was interrupted first)
    message: str = ""
    fingerprint: str = ""
    robot: str = ""
    n_dof: int = 0
    alpha: float = float("nan")
    beta: float = float("nan")
    knots: str = ""
    population: int = 0
    generations: int = 0
    T: float = float("nan")
    J: float = float("nan")
    binding: str = ""
    evaluations: int = 0
    wall_time: float = 0.0  # s, in the worker, from receiving the job to its folder in place
    reference_source: str = ""
    reference_T: float = float("nan")
    reference_J: float = float("nan")
    warnings: tuple[str, ...] = ()  # warnings raised while solving (e.g. unrealisable inertia), for the client
    attempt: int = 1
    worker: str = ""  # host:pid of the process that solved it


def discover_tasks(directory: Path) -> list[Path]:
    """Every ``*.toml`` under ``directory``, recursively, in sorted order (hidden folders skipped)."""
    directory = Path(directory)
    found = (p for p in directory.rglob("*.toml") if p.is_file())
    return sorted(p for p in found if not any(part.startswith(".") for part in p.relative_to(directory).parts))


def plan_jobs(
    directory: Path, output: Path, runs: int = 1, seed: int | None = None, ship: bool = False, plots: bool = True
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
    """
    directory, output = Path(directory), Path(output)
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
                    run_task = with_overrides(task, seed=run_seed)
                except TrajplanError as err:  # e.g. a seed out of range
                    run_task, run_error = None, str(err)
            made_from = f"{text}\0seed={run_seed}\0robot={robot_sha}\0plots={plots:d}"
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
    next batch removes.
    """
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
        partial = folder.with_name(f".{folder.name}.{os.getpid()}-{secrets.token_hex(4)}.partial")
        try:
            solution = solve_task(task, load_robot(task.robot_path, task.tip_link))
            if rename:
                solution = dataclasses.replace(solution, robot_path=str(job.task.robot_path))
            partial.mkdir(parents=True)
            write_solution(partial / "trajectory.h5", solution)
            if job.plots:
                plot_solution(partial, solution, task.output.format)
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
                T=solution.duration,
                J=solution.value,
                binding=solution.binding,
                evaluations=solution.history.evaluations,
                reference_source=ref.source if ref else "",
                reference_T=ref.T if ref and ref.T is not None else float("nan"),
                reference_J=ref.J if ref and ref.J is not None else float("nan"),
                **common,
            )
            result = dataclasses.replace(result, warnings=_messages(caught, rename))
            _write_json(partial / RESULT_FILE, asdict(result))
            _move_into_place(partial, folder)
            return dataclasses.replace(result, wall_time=time.perf_counter() - started)
        except InfeasibleTaskError as err:
            status, message = "infeasible", _renamed(str(err), rename)
        except TrajplanError as err:
            status, message = "error", _renamed(str(err), rename)
        finally:
            shutil.rmtree(partial, ignore_errors=True)  # only left when something failed before the rename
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


def _move_into_place(partial: Path, folder: Path) -> None:
    """Rename the complete ``partial`` folder to ``folder``, replacing an older result there."""
    old = None
    if folder.exists():
        # A directory cannot be replaced by a rename, so move the old one aside first; a crash between the
        # two renames leaves it under a hidden name, never a half folder under the result's name.
        old = folder.with_name(f".{folder.name}.{secrets.token_hex(4)}.old")
        folder.replace(old)
    partial.replace(folder)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _write_json(path: Path, data: dict) -> None:
    temporary = partial_path(path)
    temporary.write_text(json.dumps(data, indent=1, allow_nan=True))
    temporary.replace(path)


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
    if not (marker.is_file() and (marker.parent / "trajectory.h5").is_file()):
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


SUMMARY_COLUMNS = (
    "task",
    "robot",
    "joints",
    "alpha",
    "beta",
    "knots",
    "population",
    "generations",
    "T",
    "J",
    "binding",
    "runs",
    "J_best",
    "J_median",
    "J_worst",
    "J_spread_pct",
    "evaluations",
    "wall_time",
    "status",
    "reference",
    "T_ref",
    "J_ref",
    "J_ratio",
)


def summary_rows(results: Iterable[RunResult]) -> list[dict[str, object]]:
    """One row per task: its best run's figures, the best/median/worst J over its runs, and the reference.

    ``J_spread_pct`` is (median − best) / best in per cent, the reproducibility figure of the README.
    Without a published J, a minimum-time task (α = 1) compares its T, since then J = T (Bendali 2012, eq. 3.14).
    """
    by_task: dict[str, list[RunResult]] = {}
    for r in results:
        by_task.setdefault(r.key, []).append(r)
    rows = []
    for key, runs in by_task.items():
        ok = [r for r in runs if r.status == "ok"]
        failed = [r for r in runs if r.status != "ok"]
        status = "ok" if not failed else f"{failed[0].status}: {failed[0].message}"
        if len(failed) > 1:
            status += f" (+{len(failed) - 1} more failed runs)"
        if not ok:
            rows.append({"task": key, "runs": len(runs), "status": status})
            continue
        best = min(ok, key=lambda r: (r.J, r.run))
        values = sorted(r.J for r in ok)
        median = statistics.median(values)
        reference_J = best.reference_J if best.reference_J == best.reference_J else None
        if reference_J is None and best.alpha == 1.0 and best.reference_T == best.reference_T:
            reference_J = best.reference_T
        rows.append(
            {
                "task": key,
                "robot": best.robot,
                "joints": best.n_dof,
                "alpha": best.alpha,
                "beta": best.beta,
                "knots": best.knots,
                "population": best.population,
                "generations": best.generations,
                "T": best.T,
                "J": best.J,
                "binding": best.binding,
                "runs": len(runs),
                "J_best": values[0],
                "J_median": median,
                "J_worst": values[-1],
                "J_spread_pct": 100.0 * (median - values[0]) / values[0],
                "evaluations": best.evaluations,
                "wall_time": statistics.median(r.wall_time for r in ok),
                "status": status,
                "reference": best.reference_source,
                "T_ref": best.reference_T,
                "J_ref": reference_J,
                "J_ratio": best.J / reference_J if reference_J else None,
            }
        )
    return rows


def _cell(value: object) -> str:
    if value is None or (isinstance(value, float) and value != value):
        return ""
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def write_summary(output: Path, results: Iterable[RunResult]) -> tuple[Path, Path]:
    """Write ``summary.csv`` (full precision) and ``summary.md`` (4 digits) into ``output`` atomically."""
    rows = summary_rows(results)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=SUMMARY_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if row.get(k) is None else row.get(k, "")) for k in SUMMARY_COLUMNS})
    lines = [
        "| " + " | ".join(SUMMARY_COLUMNS) + " |",
        "|" + "---|" * len(SUMMARY_COLUMNS),
        *(
            "| " + " | ".join(_cell(row.get(k)).replace("|", "\\|").replace("\n", " ") for k in SUMMARY_COLUMNS) + " |"
            for row in rows
        ),
    ]
    paths = []
    Path(output).mkdir(parents=True, exist_ok=True)
    for name, text in (("summary.csv", buffer.getvalue()), ("summary.md", "\n".join(lines) + "\n")):
        path = Path(output) / name
        temporary = partial_path(path)
        temporary.write_text(text)
        temporary.replace(path)
        paths.append(path)
    return paths[0], paths[1]
