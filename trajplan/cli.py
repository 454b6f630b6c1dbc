"""The `trajplan` command line: parse the arguments, call the library, report. No logic of its own.

Each command imports what it uses when it runs: ``trajplan --help`` and ``--version`` must not pay for the robot
loader (yourdfpy, trimesh), the solver (scipy), the plots (matplotlib), HDF5 or Dask, ~2 s together. The commands
own their process, so those that solve set its allocator (`trajplan.solver.reuse_freed_memory`).
"""

from __future__ import annotations

import math
import os
import sys
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from trajplan import __version__
from trajplan.errors import InfeasibleTaskError, TrajplanError

if TYPE_CHECKING:
    from rich.console import Console

    from trajplan.problem import Problem
    from trajplan.solution import Solution

# Plain click help and usage errors (rich_markup_mode=None): rich's help formatter costs ~0.2 s of start-up.
app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    rich_markup_mode=None,
    help="Optimal point-to-point trajectories for robot arms.",
)

EXIT_INPUT = 1  # bad input (task, robot or result file), or a result that fails verification
EXIT_INFEASIBLE = 3  # no profile satisfies every limit


def _bar() -> tuple:
    """The columns of a progress bar: description, bar, done/total, elapsed time."""
    from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn

    return (TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())


def _console(stderr: bool = False) -> Console:
    """A rich console; tables keep their columns when the output is a file or a pipe (no terminal width)."""
    from rich.console import Console

    stream = sys.stderr if stderr else sys.stdout
    return Console(stderr=stderr, width=None if stream.isatty() else 160, highlight=False)


TaskArgument = Annotated[Path, typer.Argument(help="Task file (TOML).", show_default=False)]
_REFINE_OPTION = typer.Option(
    "--refine/--no-refine",
    help="Refine the search's best locally (default: the task's optimizer.refine, true); "
    "--no-refine is the thesis's method alone.",
    show_default=False,
)
_MAX_MEMORY_OPTION = typer.Option(
    "--max-memory",
    help="Refuse, before solving, a task whose estimated memory exceeds this size (2G, 500M, …; "
    "default: half the machine's physical memory).",
    show_default=False,
)


def _memory_bound(text: str | None) -> int | None:
    """The --max-memory option in bytes (None: the default bound); a malformed size is a usage error (exit 2)."""
    from trajplan.budget import parse_size

    try:
        return None if text is None else parse_size(text)
    except ValueError as err:
        raise typer.BadParameter(str(err), param_hint="--max-memory") from err


@contextmanager
def _reported(quiet: bool = False) -> Iterator[None]:
    """Turn trajplan's errors into `error: …` on stderr and an exit code; show warnings as `warning: …`."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            yield
        except InfeasibleTaskError as err:
            typer.echo(f"error: infeasible: {err}", err=True)
            raise typer.Exit(code=EXIT_INFEASIBLE) from err
        except TrajplanError as err:
            typer.echo(f"error: {err}", err=True)
            raise typer.Exit(code=EXIT_INPUT) from err
        finally:
            if not quiet:
                for warning in caught:
                    typer.echo(f"warning: {warning.message}", err=True)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"trajplan {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[
        bool | None, typer.Option("--version", callback=_version, is_eager=True, help="Show the version and exit.")
    ] = None,
) -> None:
    """Plan minimum-time / minimum-effort / minimum-power motions of robot arms (Bendali 2012)."""


@app.command()
def solve(
    task_path: TaskArgument,
    output: Annotated[Path | None, typer.Option("--output", "-o", help="Output folder (default: the task's).")] = None,
    seed: Annotated[int | None, typer.Option(help="Random seed of the genetic algorithm.")] = None,
    population: Annotated[int | None, typer.Option(help="Individuals per generation.")] = None,
    generations: Annotated[int | None, typer.Option(help="Largest number of generations.")] = None,
    knots: Annotated[int | None, typer.Option(help="Control points per spline, ends included.")] = None,
    crossover: Annotated[float | None, typer.Option(help="Crossover probability per mating.")] = None,
    mutation: Annotated[float | None, typer.Option(help="Mutation probability per gene.")] = None,
    refine: Annotated[bool | None, _REFINE_OPTION] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar, no summary.")] = False,
    max_memory: Annotated[str | None, _MAX_MEMORY_OPTION] = None,
) -> None:
    """Plan the optimal motion of one task; write trajectory.h5 and the plots."""
    from trajplan.budget import check_memory
    from trajplan.output import check_result_folder, write_result
    from trajplan.problem import build_problem, ends_notes
    from trajplan.robot import load_robot
    from trajplan.solver import reuse_freed_memory
    from trajplan.task import load_task, with_overrides

    reuse_freed_memory()  # this process is the command's own
    bound = _memory_bound(max_memory)
    with _reported(quiet):
        overrides = {
            k: v
            for k, v in dict(
                seed=seed,
                population=population,
                generations=generations,
                knots=knots,
                crossover=crossover,
                mutation=mutation,
                refine=refine,
            ).items()
            if v is not None
        }
        task = with_overrides(load_task(task_path), **overrides)
        directory = output if output is not None else task.output.directory
        check_result_folder(directory)  # before the solve: a folder that cannot take the result wastes none
        robot = load_robot(task.robot_path, task.tip_link)
        problem = build_problem(task, robot)
        check_memory(task, problem.robot.n_dof, bound)  # before any generation: a task too large wastes no time
        if not quiet:
            for note in ends_notes(problem):
                typer.echo(f"warning: {note}", err=True)
        solution = _solve_with_progress(problem, quiet)
        folder = write_result(directory, solution, task.output.format)  # only now is there something to write
        if not quiet:
            _print_summary(solution, folder)


def _solve_with_progress(problem: Problem, quiet: bool) -> Solution:
    from rich.progress import Progress, TextColumn

    from trajplan.solver import solve_problem

    if quiet:
        return solve_problem(problem)
    columns = (*_bar(), TextColumn("best J {task.fields[best]}"))
    with Progress(*columns, console=_console(stderr=True), transient=True) as bar:
        job = bar.add_task(problem.task.name, total=problem.task.optimizer.generations, best="-")

        def advance(generation: int, best: float, mean: float, feasible: float) -> None:
            bar.update(job, completed=generation, best=f"{best:.6g}" if math.isfinite(best) else "-")

        return solve_problem(problem, progress=advance)


def _print_summary(solution: Solution, folder: Path) -> None:
    from rich.markup import escape
    from rich.table import Table

    history = solution.history
    rows = [("T [s]", f"{solution.T:.6g}"), ("J", f"{solution.J:.6g}")]
    ref = solution.reference
    if ref is not None:
        shown = ", ".join(f"{k} = {v:.6g}" for k, v in (("T", ref.T), ("J", ref.J)) if v is not None)
        rows.append(("reference", f"{shown} ({ref.source})"))
    rows += [
        ("binding limit", solution.binding),
        ("ends", "q̇ = q̈ = 0" if solution.profile.ends == "acceleration" else "q̇ = 0 (the thesis's; q̈ steps)"),
        ("admissible T [s]", f"[{solution.interval[0]:.6g}, {solution.interval[1]:.6g}]"),
        ("evaluations", f"{history.evaluations} in {history.generations} generations"),
        ("search alone", f"J = {history.search_J:.6g}, T = {history.search_T:.6g} s ({history.search_time:.2f} s)"),
    ]
    if history.stages:
        path = " → ".join(f"{stage.knots}: {stage.J:.6g}" for stage in history.stages)
        rows.append(("refinement (knots: J)", f"{path} ({sum(s.seconds for s in history.stages):.2f} s)"))
    rows += [("wall time [s]", f"{history.wall_time:.2f}"), ("written", str(folder))]
    table = Table(title=f"trajplan: {escape(solution.task_name)}", show_header=False)
    for label, value in rows:  # "[s]" would otherwise be read as rich markup (strike-through) and vanish
        table.add_row(escape(label), escape(value))
    _console().print(table)


@app.command()
def check(task_path: TaskArgument, max_memory: Annotated[str | None, _MAX_MEMORY_OPTION] = None) -> None:
    """Validate a task and its robot and print them; solve nothing."""
    from rich.table import Table

    from trajplan.budget import check_memory, format_size
    from trajplan.problem import build_problem, ends_notes
    from trajplan.robot import load_robot
    from trajplan.task import load_task

    bound = _memory_bound(max_memory)
    with _reported():
        task = load_task(task_path)
        robot = load_robot(task.robot_path, task.tip_link)
        problem = build_problem(task, robot)
        memory = check_memory(task, problem.robot.n_dof, bound)
        model, limits = problem.robot, problem.limits
        console = _console()
        table = Table(title=f"robot {model.name} ({model.path}), root '{model.root_link}', tip '{model.tip_link}'")
        for column in (
            "joint",
            "type",
            "start",
            "goal",
            "lower",
            "upper",
            "velocity",
            "accel.",
            "jerk",
            "effort",
            r"mass \[kg]",  # escaped: rich reads "[kg]" as markup
        ):
            table.add_column(column, justify="right")
        for i, name in enumerate(model.joint_names):
            table.add_row(
                name,
                model.joint_types[i],
                *(
                    f"{x:.6g}"
                    for x in (
                        problem.start[i],
                        problem.goal[i],
                        limits.lower[i],
                        limits.upper[i],
                        limits.velocity[i],
                        limits.acceleration[i],
                        limits.jerk[i],
                        limits.effort[i],
                        model.masses[i],
                    )
                ),
            )
        console.print(table)
        if model.massless_links:
            typer.echo(f"massless links (no <inertial>): {', '.join(model.massless_links)}")
        if model.unset_limits:
            typer.echo(f"placeholder limits read as 'no limit': {', '.join(model.unset_limits)}")
        _print_limit_sources(problem)
        for note in ends_notes(problem):
            typer.echo(f"warning: {note}", err=True)
        opt = task.optimizer
        typer.echo(
            f"task '{task.name}': alpha = {problem.alpha}, beta = {problem.beta}, "
            f"gravity = {problem.gravity.tolist()} m/s²; "
            f"knots {opt.path_knots}/{opt.motion_knots}, population {opt.population}, generations {opt.generations}, "
            f"samples {opt.samples}, seed {opt.seed}"
            + (f"; payload {task.payload.mass} kg" if task.payload is not None else "")
        )
        typer.echo(f"memory: an estimated {format_size(memory.needed)} for the solve")


def _print_limit_sources(problem: Problem) -> None:
    """Where each limit came from: one line per source, naming the limits it gave (and the joints, if not all)."""
    names = problem.robot.joint_names
    by_source: dict[str, list[str]] = {}
    for kind, sources in problem.limit_sources.items():
        for source in dict.fromkeys(sources):
            joints = [n for n, s in zip(names, sources, strict=True) if s == source]
            by_source.setdefault(source, []).append(
                kind if len(joints) == len(names) else f"{kind} ({', '.join(joints)})"
            )
    for source, kinds in by_source.items():
        label = "no limit" if source == "none" else f"limits from {source}"
        typer.echo(f"{label}: {', '.join(kinds)}")
    if problem.ignored_limit_joints:
        typer.echo(f"limits file: joints not in the chain, ignored: {', '.join(problem.ignored_limit_joints)}")
    rest = "q̇ = q̈ = 0" if problem.ends == "acceleration" else "q̇ = 0"
    typer.echo(f"ends: {problem.ends} ({rest} at t = 0 and t = T)")


@app.command()
def plot(
    result: Annotated[Path, typer.Argument(help="A trajectory.h5 written by `trajplan solve`.", show_default=False)],
    output: Annotated[Path | None, typer.Option("--output", "-o", help="Folder (default: beside the file).")] = None,
    fmt: Annotated[str, typer.Option("--format", help="png, svg or pdf.")] = "png",
) -> None:
    """Redraw the plots of a result."""
    from trajplan.task import PLOT_FORMATS

    if fmt not in PLOT_FORMATS:
        choices = f"{', '.join(PLOT_FORMATS[:-1])} or {PLOT_FORMATS[-1]}"
        raise typer.BadParameter(f"expected {choices}, got {fmt!r}", param_hint="--format")
    from trajplan.output import read_solution, write_plots

    with _reported():
        solution = read_solution(result)
        # Into the result's own folder, the folder is re-staged whole with a new manifest (`write_plots`).
        directory = output if output is not None else result.parent
        for path in write_plots(directory, solution, fmt):
            typer.echo(str(path))


@app.command()
def verify(
    result: Annotated[Path, typer.Argument(help="A trajectory.h5 written by `trajplan solve`.", show_default=False)],
) -> None:
    """Rebuild a result from its profile and task, check every limit, and every stored item and file."""
    from rich.table import Table

    from trajplan.admissible import LIMIT_KINDS
    from trajplan.output import read_solution
    from trajplan.solver import reuse_freed_memory
    from trajplan.verification import verify_result

    reuse_freed_memory()  # this process is the command's own
    with _reported():
        joint_names = read_solution(result).joint_names
        check = verify_result(result)
        table = Table(title=f"verify {result}")
        table.add_column("limit")
        for name in joint_names:
            table.add_column(name, justify="right")
        for kind in LIMIT_KINDS:
            table.add_row(kind, *(f"{u:.6f}" for u in getattr(check.usage, kind)))
        _console().print(table)
        typer.echo(f"T = {check.T:.6g} s, J = {check.J:.6g} (stored {check.stored_J:.6g})")
        if not check.manifest:
            typer.echo(f"note: no manifest.json beside {result.name}: the folder's other files were not checked")
        if not check.ok:
            for line in check.problems:
                typer.echo(f"error: {result}: {line}", err=True)
            raise typer.Exit(code=EXIT_INPUT)
        typer.echo(
            "ok: every limit holds on the dense grid; every stored item agrees with its recomputation or its "
            "SHA-256" + ("; every file matches manifest.json" if check.manifest else "")
        )


@app.command()
def export(
    result: Annotated[Path, typer.Argument(help="A trajectory.h5 written by `trajplan solve`.", show_default=False)],
    fmt: Annotated[str, typer.Option("--format", help="csv, json (ROS 2 JointTrajectory) or npz.", show_default=False)],
    rate: Annotated[float | None, typer.Option(help="Sampling rate, Hz (or --dt).", show_default=False)] = None,
    dt: Annotated[float | None, typer.Option(help="Sampling step, s (or --rate).", show_default=False)] = None,
    output: Annotated[
        Path | None, typer.Option("--output", "-o", help="File (default: beside the .h5, named for the format).")
    ] = None,
    effort: Annotated[
        bool, typer.Option("--effort/--no-effort", help="json: fill each point's effort with the torques.")
    ] = True,
) -> None:
    """Resample a result at a controller's rate from its profile; write CSV, ROS 2 JointTrajectory JSON or npz."""
    from trajplan.export import EXPORT_FORMATS, check_export_path, export_step, export_trajectory

    if fmt not in EXPORT_FORMATS:
        choices = f"{', '.join(EXPORT_FORMATS[:-1])} or {EXPORT_FORMATS[-1]}"
        raise typer.BadParameter(f"expected {choices}, got {fmt!r}", param_hint="--format")
    with _reported():
        export_step(rate, dt)  # a bad rate is reported before the file is read
        path = output if output is not None else result.with_suffix(f".{fmt}")
        check_export_path(path)
        from trajplan.output import read_solution, write_bytes

        done = export_trajectory(read_solution(result), fmt, rate, dt, effort=effort)
        path.parent.mkdir(parents=True, exist_ok=True)  # only now is there something to write
        write_bytes(path, done.content)
        t = done.trajectory.t
        typer.echo(
            f"wrote {len(t)} points, t = 0 to {t[-1]:.6g} s every {done.step:.6g} s ({1 / done.step:.6g} Hz; "
            f"last interval {t[-1] - t[-2]:.6g} s), to {path}"
        )


@app.command()
def batch(
    directory: Annotated[Path, typer.Argument(help="Folder of task files (searched recursively).", show_default=False)],
    output: Annotated[Path, typer.Option("--output", "-o", help="Folder for the results and the summary.")] = Path(
        "outputs"
    ),
    jobs: Annotated[
        int | None, typer.Option("--jobs", "-j", min=1, help="Local worker processes (default: cores).")
    ] = None,
    runs: Annotated[int, typer.Option(min=1, help="Solves per task, with seeds seed, seed+1, …")] = 1,
    seed: Annotated[int | None, typer.Option(min=0, help="First seed (default: each task's own).")] = None,
    resume: Annotated[
        bool, typer.Option("--resume", help="Skip tasks whose complete result matches the task.")
    ] = False,
    scheduler: Annotated[
        str | None, typer.Option(help="Run on the Dask cluster of this scheduler (tcp://HOST:PORT).")
    ] = None,
    ship: Annotated[
        bool, typer.Option("--ship", help="Send each robot's URDF text with its jobs (workers without the files).")
    ] = False,
    plots: Annotated[bool, typer.Option("--plots/--no-plots", help="Draw each result's figures.")] = True,
    population: Annotated[int | None, typer.Option(help="Individuals per generation, for every task.")] = None,
    generations: Annotated[int | None, typer.Option(help="Largest number of generations, for every task.")] = None,
    knots: Annotated[int | None, typer.Option(help="Control points per spline, for every task.")] = None,
    refine: Annotated[bool | None, _REFINE_OPTION] = None,
    retries: Annotated[
        int | None,
        typer.Option(
            min=0, help="Resubmissions of a job whose worker was lost (default: the batch's, 1).", show_default=False
        ),
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar, no table.")] = False,
) -> None:
    """Solve every task under DIRECTORY; write one folder per task and summary.csv / summary.md."""
    from rich.console import Console
    from rich.progress import Progress

    from trajplan.batch import (
        DEFAULT_RETRIES,
        SchedulerError,
        cluster_workers,
        local_workers,
        plan_jobs,
        reclaim_finished,
        run_batch,
        write_summary,
    )
    from trajplan.summary import RunResult

    if not directory.is_dir():
        typer.echo(f"error: {directory}: expected a folder of task files", err=True)
        raise typer.Exit(code=EXIT_INPUT)
    given = dict(population=population, generations=generations, knots=knots, refine=refine)
    overrides = {k: v for k, v in given.items() if v is not None}
    planned = plan_jobs(directory, output, runs=runs, seed=seed, ship=ship, plots=plots, overrides=overrides)
    if not planned:
        typer.echo(f"error: {directory}: expected *.toml task files, found none", err=True)
        raise typer.Exit(code=EXIT_INPUT)
    console = Console(stderr=True, quiet=quiet)
    try:
        # Connect (or start the pool) before creating anything: an unreachable scheduler writes nothing.
        pool = cluster_workers(scheduler) if scheduler else local_workers(jobs or os.cpu_count() or 1)
        with pool as workers, Progress(*_bar(), console=console, transient=True) as bar:
            output.mkdir(parents=True, exist_ok=True)
            progress = bar.add_task("solves", total=len(planned))

            def advance(result: RunResult) -> None:
                bar.advance(progress)
                for message in result.warnings:
                    console.print(f"warning: {result.key}: {message}", markup=False, highlight=False)
                if result.status != "ok":
                    line = f"{result.status}: {result.key} (seed {result.seed}): {result.message}"
                    console.print(line, style="red", markup=False, highlight=False)

            report = run_batch(
                planned,
                workers,
                resume=resume,
                on_result=advance,
                retries=DEFAULT_RETRIES if retries is None else retries,
            )
            if report.interrupted:
                console.print("interrupted: waiting for the running solves to finish", markup=False)
    except SchedulerError as err:
        typer.echo(f"error: {err}", err=True)
        raise typer.Exit(code=EXIT_INPUT) from err
    if report.interrupted:  # the pool has stopped: solves that were running have finished
        report.results = reclaim_finished(planned, report.results)
    csv_path, md_path = write_summary(output, report.results)
    if not quiet:
        typer.echo(md_path.read_text())  # as written: a terminal-wide wrap would break the Markdown table
        typer.echo(
            f"{len(report.results)} solves ({report.reused} reused, {report.retried} retried), "
            f"{len(report.failed)} failed; {csv_path}"
        )
    if report.interrupted:
        typer.echo(f"error: interrupted; finished results are in {output} (run again with --resume)", err=True)
        raise typer.Exit(code=EXIT_INTERRUPTED)
    if report.failed:
        raise typer.Exit(code=EXIT_INPUT if any(r.status == "error" for r in report.failed) else EXIT_INFEASIBLE)


EXIT_INTERRUPTED = 130  # 128 + SIGINT, as shells report a Ctrl-C
