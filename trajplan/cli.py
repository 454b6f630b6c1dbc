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
# Every option's help names its unit and its default. The defaults that come from the task file are those of
# trajplan.task (DEFAULT_*, REFINED_*) and the resolution that of trajplan.plotting (DEFAULT_DPI); they are spelt
# out here because importing those modules would cost the start-up of `--help` (tests/e2e/test_help.py checks them).
DPI = 200  # px per inch of PNG plots: trajplan.plotting.DEFAULT_DPI
_DPI_OPTION = typer.Option("--dpi", min=1, help="Resolution of PNG plots, pixels per inch.")
_FORMAT_HELP = "png, svg or pdf"
_TASK_DEFAULT = "default: the task's optimizer.{key}, {value}"
_POPULATION_HELP = "Individuals per generation ({}).".format(
    _TASK_DEFAULT.format(key="population", value="40; 200 with --no-refine")
)
_GENERATIONS_HELP = "Largest number of generations ({}).".format(
    _TASK_DEFAULT.format(key="generations", value="60; 400 with --no-refine")
)
_KNOTS_HELP = "Control points per spline of the search, ends included ({}).".format(
    _TASK_DEFAULT.format(key="knots", value=5)
)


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
    output: Annotated[
        Path | None,
        typer.Option("--output", "-o", help="Output folder (default: the task's output.directory, outputs/NAME)."),
    ] = None,
    seed: Annotated[
        int | None, typer.Option(help=f"Seed of the genetic algorithm ({_TASK_DEFAULT.format(key='seed', value=0)}).")
    ] = None,
    population: Annotated[int | None, typer.Option(help=_POPULATION_HELP)] = None,
    generations: Annotated[int | None, typer.Option(help=_GENERATIONS_HELP)] = None,
    knots: Annotated[int | None, typer.Option(help=_KNOTS_HELP)] = None,
    crossover: Annotated[
        float | None,
        typer.Option(
            help=f"Crossover probability per mating, 0 to 1 ({_TASK_DEFAULT.format(key='crossover', value=0.65)})."
        ),
    ] = None,
    mutation: Annotated[
        float | None,
        typer.Option(
            help=f"Mutation probability per gene, 0 to 1 ({_TASK_DEFAULT.format(key='mutation', value=0.04)})."
        ),
    ] = None,
    refine: Annotated[bool | None, _REFINE_OPTION] = None,
    dpi: Annotated[int, _DPI_OPTION] = DPI,
    quiet: Annotated[
        bool, typer.Option("--quiet", "-q", help="No progress bar, no summary (default: both shown).")
    ] = False,
) -> None:
    """Plan the optimal motion of one task; write trajectory.h5 and the plots."""
    from trajplan.output import check_result_folder, write_result
    from trajplan.problem import build_problem
    from trajplan.robot import load_robot
    from trajplan.solver import reuse_freed_memory
    from trajplan.task import load_task, with_overrides

    reuse_freed_memory()  # this process is the command's own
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
        solution = _solve_with_progress(build_problem(task, robot), quiet)
        folder = write_result(directory, solution, task.output.format, dpi=dpi)  # only now is there something to write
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
def check(task_path: TaskArgument) -> None:
    """Validate a task and its robot and print them; solve nothing."""
    from rich.table import Table

    from trajplan.problem import build_problem
    from trajplan.robot import load_robot
    from trajplan.task import load_task

    with _reported():
        task = load_task(task_path)
        robot = load_robot(task.robot_path, task.tip_link)
        problem = build_problem(task, robot)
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
        opt = task.optimizer
        typer.echo(
            f"task '{task.name}': alpha = {problem.alpha}, beta = {problem.beta}, "
            f"gravity = {problem.gravity.tolist()} m/s²; "
            f"knots {opt.path_knots}/{opt.motion_knots}, population {opt.population}, generations {opt.generations}, "
            f"samples {opt.samples}, seed {opt.seed}"
            + (f"; payload {task.payload.mass} kg" if task.payload is not None else "")
        )


@app.command()
def plot(
    result: Annotated[Path, typer.Argument(help="A trajectory.h5 written by `trajplan solve`.", show_default=False)],
    output: Annotated[
        Path | None, typer.Option("--output", "-o", help="Folder for the plots (default: the result's folder).")
    ] = None,
    fmt: Annotated[str, typer.Option("--format", help=f"Format of the plots: {_FORMAT_HELP}.")] = "png",
    dpi: Annotated[int, _DPI_OPTION] = DPI,
) -> None:
    """Redraw the plots of a result."""
    from trajplan.task import PLOT_FORMATS

    if fmt not in PLOT_FORMATS:
        choices = f"{', '.join(PLOT_FORMATS[:-1])} or {PLOT_FORMATS[-1]}"
        raise typer.BadParameter(f"expected {choices}, got {fmt!r}", param_hint="--format")
    from trajplan.output import read_solution, write_plots

    with _reported():
        solution = read_solution(result)
        directory = output if output is not None else result.parent
        directory.mkdir(parents=True, exist_ok=True)
        for path in write_plots(directory, solution, fmt, dpi):
            typer.echo(str(path))


@app.command()
def verify(
    result: Annotated[Path, typer.Argument(help="A trajectory.h5 written by `trajplan solve`.", show_default=False)],
) -> None:
    """Rebuild a result from its profile, recompute its torques with its robot, and check every limit and J."""
    from rich.table import Table

    from trajplan.admissible import LIMIT_KINDS
    from trajplan.output import read_solution
    from trajplan.solver import reuse_freed_memory, verify_solution

    reuse_freed_memory()  # this process is the command's own
    with _reported():
        solution = read_solution(result)
        check = verify_solution(solution)
        table = Table(title=f"verify {result}")
        table.add_column("limit")
        for name in solution.joint_names:
            table.add_column(name, justify="right")
        for kind in LIMIT_KINDS:
            table.add_row(kind, *(f"{u:.6f}" for u in getattr(check.usage, kind)))
        _console().print(table)
        typer.echo(f"T = {check.T:.6g} s, J = {check.J:.6g} (stored {check.stored_J:.6g})")
        if not check.ok:
            for line in check.problems:
                typer.echo(f"error: {result}: {line}", err=True)
            raise typer.Exit(code=EXIT_INPUT)
        typer.echo("ok: every limit holds on the dense grid and the stored figures agree")


@app.command()
def batch(
    directory: Annotated[Path, typer.Argument(help="Folder of task files (searched recursively).", show_default=False)],
    output: Annotated[Path, typer.Option("--output", "-o", help="Folder for the results and the summary.")] = Path(
        "outputs"
    ),
    jobs: Annotated[
        int | None,
        typer.Option("--jobs", "-j", min=1, help="Local worker processes (default: the number of cores)."),
    ] = None,
    runs: Annotated[int, typer.Option(min=1, help="Solves per task, with seeds seed, seed+1, …")] = 1,
    seed: Annotated[
        int | None, typer.Option(min=0, help="First seed (default: each task's optimizer.seed, 0 if it has none).")
    ] = None,
    resume: Annotated[
        bool,
        typer.Option("--resume", help="Skip tasks whose complete result matches the task (default: solve all)."),
    ] = False,
    scheduler: Annotated[
        str | None,
        typer.Option(help="Run on the Dask cluster of this scheduler, tcp://HOST:PORT (default: local processes)."),
    ] = None,
    ship: Annotated[
        bool,
        typer.Option(
            "--ship",
            help="Send each robot's URDF text with its jobs, for workers without the files (default: send paths).",
        ),
    ] = False,
    plots: Annotated[bool, typer.Option("--plots/--no-plots", help="Draw each result's figures.")] = True,
    population: Annotated[int | None, typer.Option(help=_POPULATION_HELP.replace(" (", ", for every task ("))] = None,
    generations: Annotated[int | None, typer.Option(help=_GENERATIONS_HELP.replace(" (", ", for every task ("))] = None,
    knots: Annotated[int | None, typer.Option(help=_KNOTS_HELP.replace(" (", ", for every task (", 1))] = None,
    refine: Annotated[bool | None, _REFINE_OPTION] = None,
    retries: Annotated[
        int | None,
        typer.Option(min=0, help="Resubmissions of a job whose worker was lost (default: 1).", show_default=False),
    ] = None,
    quiet: Annotated[
        bool, typer.Option("--quiet", "-q", help="No progress bar, no table (default: both shown).")
    ] = False,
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
