"""Many tasks at once: every ``*.toml`` under a folder, on local processes or a Dask cluster, one summary table.

One code path for both: jobs go to a `concurrent.futures.Executor` (a `ProcessPoolExecutor`, or the executor of a
`distributed.Client`), results come back in completion order and are summarised in task order. Each job is
self-contained (the task's text travels with it) and writes its own result folder atomically; a job that fails
(bad input, infeasible) is reported in its row and never stops the others.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import statistics
import time
from collections.abc import Callable, Iterable
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path

from trajplan.errors import InfeasibleTaskError, TrajplanError
from trajplan.output import partial_path, write_solution
from trajplan.plotting import plot_solution
from trajplan.robot import load_robot
from trajplan.solver import solve_task
from trajplan.task import parse_task, with_overrides

RESULT_FILE = "result.json"  # written last, atomically: its presence means the folder is complete


@dataclass(frozen=True)
class Job:
    """One solve of one task with one seed, and where its result goes."""

    task_path: str  # as found under the batch folder (workers resolve the robot against it)
    task_text: str  # the TOML text, read once by the client
    key: str  # the task's path relative to the batch folder, without .toml: its result folder
    run: int  # 0 … runs−1
    seed: int
    output_dir: str  # the result folder of this run

    @property
    def fingerprint(self) -> str:
        """What a result must have been computed from to be reused by ``--resume``."""
        return hashlib.sha256(f"{self.task_text}\0seed={self.seed}".encode()).hexdigest()


@dataclass(frozen=True)
class RunResult:
    """The outcome of one job: a summary row, or the error that stopped it."""

    key: str
    run: int
    seed: int
    status: str  # "ok", "infeasible" or "error"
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
    wall_time: float = 0.0
    reference_source: str = ""
    reference_T: float = float("nan")
    reference_J: float = float("nan")


def discover_tasks(directory: Path) -> list[Path]:
    """Every ``*.toml`` under ``directory``, recursively, in sorted order."""
    return sorted(p for p in Path(directory).rglob("*.toml") if p.is_file())


def plan_jobs(directory: Path, output: Path, runs: int = 1, seed: int | None = None) -> list[Job]:
    """The jobs of a batch: K runs per task with seeds ``seed + k`` (or the task's own seed + k)."""
    jobs = []
    for path in discover_tasks(directory):
        text = path.read_text()
        key = path.relative_to(directory).with_suffix("").as_posix()
        try:
            base = parse_task(text, path).optimizer.seed if seed is None else seed
        except TrajplanError:
            base = 0 if seed is None else seed  # the job itself reports the error
        for k in range(runs):
            folder = output / key if runs == 1 else output / key / f"run-{k:03d}"
            jobs.append(Job(str(path), text, key, k, base + k, str(folder)))
    return jobs


def run_job(job: Job) -> RunResult:
    """Solve one job and write its result folder; return its row. Runs in a worker process."""
    started = time.perf_counter()
    try:
        task = with_overrides(parse_task(job.task_text, Path(job.task_path)), seed=job.seed)
        solution = solve_task(task, load_robot(task.robot_path, task.tip_link))
        folder = Path(job.output_dir)
        folder.mkdir(parents=True, exist_ok=True)
        write_solution(folder / "trajectory.h5", solution)
        plot_solution(folder, solution, task.output.format)
        opt = task.optimizer
        ref = task.reference
        result = RunResult(
            key=job.key,
            run=job.run,
            seed=job.seed,
            status="ok",
            fingerprint=job.fingerprint,
            robot=Path(solution.robot_path).name,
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
            wall_time=time.perf_counter() - started,
            reference_source=ref.source if ref else "",
            reference_T=ref.T if ref and ref.T is not None else float("nan"),
            reference_J=ref.J if ref and ref.J is not None else float("nan"),
        )
        _write_json(folder / RESULT_FILE, asdict(result))
        return result
    except InfeasibleTaskError as err:
        return RunResult(job.key, job.run, job.seed, "infeasible", str(err), wall_time=time.perf_counter() - started)
    except TrajplanError as err:
        return RunResult(job.key, job.run, job.seed, "error", str(err), wall_time=time.perf_counter() - started)


def _write_json(path: Path, data: dict) -> None:
    temporary = partial_path(path)
    temporary.write_text(json.dumps(data, indent=1, allow_nan=True))
    temporary.replace(path)


def completed_result(job: Job) -> RunResult | None:
    """The stored result of ``job`` if its folder is complete and was computed from the same task and seed."""
    marker = Path(job.output_dir) / RESULT_FILE
    if not marker.is_file():
        return None
    try:
        result = RunResult(**json.loads(marker.read_text()))
    except (ValueError, TypeError):
        return None
    return result if result.fingerprint == job.fingerprint else None


@dataclass
class BatchReport:
    """The rows of a batch, in task order, and how many were reused by ``--resume``."""

    results: list[RunResult] = field(default_factory=list)
    reused: int = 0

    @property
    def failed(self) -> list[RunResult]:
        return [r for r in self.results if r.status != "ok"]


def run_batch(
    jobs: list[Job],
    executor: Executor,
    resume: bool = False,
    on_result: Callable[[RunResult], None] | None = None,
) -> BatchReport:
    """Run ``jobs`` on ``executor`` and collect their rows in job order (``--resume`` reuses complete results)."""
    report = BatchReport()
    done: dict[int, RunResult] = {}
    pending: dict[Future, int] = {}
    for index, job in enumerate(jobs):
        stored = completed_result(job) if resume else None
        if stored is not None:
            done[index] = stored
            report.reused += 1
            if on_result:
                on_result(stored)
        else:
            pending[executor.submit(run_job, job)] = index
    for future in as_completed(pending):
        result = future.result()
        done[pending[future]] = result
        if on_result:
            on_result(result)
    report.results = [done[i] for i in range(len(jobs))]
    return report


def local_executor(jobs: int) -> Executor:
    """A pool of ``jobs`` worker processes."""
    return ProcessPoolExecutor(max_workers=jobs)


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
    """One row per task: its best run's figures, the best/median/worst J over its runs, and the reference."""
    by_task: dict[str, list[RunResult]] = {}
    for r in results:
        by_task.setdefault(r.key, []).append(r)
    rows = []
    for key, runs in by_task.items():
        ok = [r for r in runs if r.status == "ok"]
        failed = [r for r in runs if r.status != "ok"]
        status = "ok" if not failed else f"{failed[0].status}: {failed[0].message}"
        if not ok:
            rows.append({"task": key, "runs": len(runs), "status": status})
            continue
        best = min(ok, key=lambda r: (r.J, r.run))
        values = sorted(r.J for r in ok)
        median = statistics.median(values)
        reference_J = best.reference_J if best.reference_J == best.reference_J else None
        if reference_J is None and best.alpha == 1.0 and best.reference_T == best.reference_T:
            reference_J = best.reference_T  # minimum time: J = T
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
    """Write ``summary.csv`` and ``summary.md`` into ``output`` (atomically) and return their paths."""
    rows = summary_rows(results)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=SUMMARY_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if row.get(k) is None else row.get(k, "")) for k in SUMMARY_COLUMNS})
    lines = [
        "| " + " | ".join(SUMMARY_COLUMNS) + " |",
        "|" + "---|" * len(SUMMARY_COLUMNS),
        *("| " + " | ".join(_cell(row.get(k)).replace("|", "\\|") for k in SUMMARY_COLUMNS) + " |" for row in rows),
    ]
    paths = []
    for name, text in (("summary.csv", buffer.getvalue()), ("summary.md", "\n".join(lines) + "\n")):
        path = Path(output) / name
        temporary = partial_path(path)
        temporary.write_text(text)
        temporary.replace(path)
        paths.append(path)
    return paths[0], paths[1]
