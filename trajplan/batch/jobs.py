"""A batch's jobs: the tasks found under a folder, and one solve run in a worker into its own result folder."""

from __future__ import annotations

import dataclasses
import errno
import hashlib
import json
import logging
import os
import shutil
import socket
import tempfile
import time
import warnings
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path

from trajplan.batch.summary import RunResult
from trajplan.errors import InfeasibleTaskError, RobotError, TaskError, TrajplanError, Verbatim
from trajplan.files import read_bounded
from trajplan.io.result import RESULT_H5, write_result
from trajplan.io.toml_task import parse_task, read_task_text, with_overrides
from trajplan.plan.budget import check_task
from trajplan.plan.solve import reuse_freed_memory, solve_problem
from trajplan.problem.bind import load_task_robot
from trajplan.problem.spec import Task
from trajplan.robot.urdf import MAX_URDF_BYTES

_LOGGER = logging.getLogger(__name__)


RESULT_FILE = "result.json"  # written last, inside the folder before it is renamed into place


# A result folder failing with one of these means the output takes no more results: the batch starts no more solves.
WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM})


@dataclass(frozen=True, eq=False)
class Job:
    """One solve of one task with one seed, and where its result goes."""

    task_path: str  # as found under the batch folder
    key: str  # the task's path relative to the batch folder, without .toml: its result folder
    run: int  # 0 … runs−1
    seed: int
    output_dir: str  # the result folder of this run
    # what the result was computed from (task text, seed, robot and limits files): ``--resume`` compares it
    fingerprint: str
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
        key = path.relative_to(directory).with_suffix("").as_posix()
        task: Task | None = None
        text, error, robot_bytes = "", "", b""
        try:  # a task that cannot be read (EACCES, 6 GB, a FIFO) is a failed job: the batch goes on
            text = read_task_text(path)
            task = parse_task(text, path)
            robot_bytes = read_bounded(task.robot_path, "URDF file", RobotError, MAX_URDF_BYTES)
        except TrajplanError as err:
            task, error = None, str(err)
        base = seed if seed is not None else (task.optimizer.seed if task is not None else 0)
        robot_sha = hashlib.sha256(robot_bytes).hexdigest()
        # the limits file is an input too: a result solved with other limits is no result of this task
        limits_sha = ""
        if task is not None and task.limits_file is not None:
            limits_sha = hashlib.sha256(task.limits_file.data).hexdigest()  # the bytes the task was parsed from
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
            made_from = f"{text}\0seed={run_seed}\0robot={robot_sha}\0limits={limits_sha}\0plots={plots:d}{settings}"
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
    _check_apart(jobs)
    return jobs


def _check_apart(jobs: list[Job]) -> None:
    """Refuse a batch in which one result folder would hold another: ``a.toml`` and ``a/b.toml`` (``out/a`` and
    ``out/a/b``), or ``a.toml`` run twice beside ``a/run-000.toml``. A result folder is replaced as a whole, so the
    inner one could never be written (README, batches); the batch is refused before anything is solved.

    Raises
    ------
    TaskError
        Naming both task files and the two folders.
    """
    # Sorted by their parts, a folder that holds others comes right before the first of them.
    ordered = sorted(jobs, key=lambda job: Path(job.output_dir).parts)
    for outer_job, inner_job in zip(ordered, ordered[1:]):
        outer, inner = Path(outer_job.output_dir).parts, Path(inner_job.output_dir).parts
        if inner[: len(outer)] == outer:
            raise TaskError(
                inner_job.task_path,
                "result folder",
                "a result folder apart from every other task's (results go to <output>/<task path without .toml>)",
                Verbatim(f"{inner_job.output_dir} inside {outer_job.output_dir}, the result of {outer_job.task_path}"),
            )


def run_job(job: Job) -> RunResult:
    """Solve one job and put its result folder in place; return its row. Runs in a worker.

    The folder is staged and swapped into place as a whole (`trajplan.io.result.write_result`), ``result.json``
    last, so an interrupted or killed worker leaves no result folder behind, only a hidden staging folder that
    the next batch removes. ``wall_time`` counts from receiving the job to its solution (robot read, search,
    refinement, dense re-check): ``result.json`` is part of the folder, so the writing itself cannot be in it.
    A folder that cannot be written (read-only, full: `WRITE_ERRNOS`) gives an "error" row with
    ``write_failed``, on which `run_batch` stops starting solves. A worker process belongs to the batch, so it
    sets the allocator for its solves (`trajplan.plan.solve.reuse_freed_memory`; Dask's workers need it most).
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
            # the same checks as `trajplan solve` and `trajplan.solve`, the memory bound included
            checked = check_task(task, load_task_robot(task))
            solution = solve_problem(checked.problem, task.optimizer)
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
                clearance=_distance(solution.clearance),
                self_clearance=_distance(solution.self_clearance),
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


def discard_leftovers(job: Job) -> None:
    """Remove hidden ``.partial`` / ``.old`` folders that a killed earlier batch left beside this job's folder."""
    folder = Path(job.output_dir)
    if folder.parent.is_dir():
        for pattern in (f".{folder.name}.*.partial", f".{folder.name}.*.old"):
            for leftover in folder.parent.glob(pattern):
                shutil.rmtree(leftover, ignore_errors=True)


def _distance(closest: object) -> float:
    """A closest approach's signed distance in m (`trajplan.robot.collision.ClosestApproach`), nan where none."""
    return float("nan") if closest is None else float(closest.distance)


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
