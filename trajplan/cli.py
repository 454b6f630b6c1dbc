"""The `trajplan` command line: parse the arguments, call the library, report. No logic of its own."""

from __future__ import annotations

import os
import sys
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from trajplan import __version__
from trajplan.batch import (
    DEFAULT_RETRIES,
    RunResult,
    SchedulerError,
    cluster_workers,
    local_workers,
    plan_jobs,
    reclaim_finished,
    run_batch,
    write_summary,
)
from trajplan.errors import InfeasibleTaskError, TrajplanError
from trajplan.output import read_solution, write_solution
from trajplan.plotting import plot_solution
from trajplan.robot import load_robot
from trajplan.solution import LIMIT_KINDS, Solution
from trajplan.solver import Problem, build_problem, file_sha256, solve_problem, verify_profile
from trajplan.task import load_task, parse_task, with_overrides

app = typer.Typer(
    add_completion=False, no_args_is_help=True, help="Optimal point-to-point trajectories for robot arms."
)

EXIT_INPUT = 1  # bad input (task, robot or result file), or a result that fails verification
EXIT_INFEASIBLE = 3  # no profile satisfies every limit

_BAR = (TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())


def _console(stderr: bool = False) -> Console:
    """A rich console; tables keep their columns when the output is a file or a pipe (no terminal width)."""
    stream = sys.stderr if stderr else sys.stdout
    return Console(stderr=stderr, width=None if stream.isatty() else 160, highlight=False)


TaskArgument = Annotated[Path, typer.Argument(help="Task file (TOML).", show_default=False)]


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
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar, no summary.")] = False,
) -> None:
    """Plan the optimal motion of one task; write trajectory.h5 and the plots."""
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
            ).items()
            if v is not None
        }
        task = with_overrides(load_task(task_path), **overrides)
        robot = load_robot(task.robot_path, task.tip_link)
        solution = _solve_with_progress(build_problem(task, robot), quiet)
        directory = output if output is not None else task.output.directory
        directory.mkdir(parents=True, exist_ok=True)  # only now is there something to write
        h5 = write_solution(directory / "trajectory.h5", solution)
        plot_solution(directory, solution, task.output.format)
        if not quiet:
            _print_summary(solution, h5)


def _solve_with_progress(problem: Problem, quiet: bool) -> Solution:
    if quiet:
        return solve_problem(problem)
    columns = (*_BAR, TextColumn("best J {task.fields[best]}"))
    with Progress(*columns, console=_console(stderr=True), transient=True) as bar:
        job = bar.add_task(problem.task.name, total=problem.task.optimizer.generations, best="-")

        def advance(generation: int, best: float, mean: float, feasible: float) -> None:
            bar.update(job, completed=generation, best=f"{best:.6g}" if np.isfinite(best) else "-")

        return solve_problem(problem, progress=advance)


def _print_summary(solution: Solution, h5: Path) -> None:
    table = Table(title=f"trajplan: {solution.task_name}", show_header=False)
    table.add_row("T [s]", f"{solution.duration:.6g}")
    table.add_row("J", f"{solution.value:.6g}")
    if solution.reference:
        ref = solution.reference
        shown = ", ".join(f"{k} = {ref[k]:.6g}" for k in ("T", "J") if k in ref)
        table.add_row("reference", f"{shown} ({ref.get('source', '')})")
    table.add_row("binding limit", solution.binding)
    table.add_row("admissible T [s]", f"[{solution.interval[0]:.6g}, {solution.interval[1]:.6g}]")
    table.add_row("evaluations", f"{solution.history.evaluations} in {solution.history.generations} generations")
    table.add_row("wall time [s]", f"{solution.history.wall_time:.2f}")
    table.add_row("written", str(h5.parent))
    _console().print(table)


@app.command()
def check(task_path: TaskArgument) -> None:
    """Validate a task and its robot and print them; solve nothing."""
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
            "mass [kg]",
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
    output: Annotated[Path | None, typer.Option("--output", "-o", help="Folder (default: beside the file).")] = None,
    fmt: Annotated[str, typer.Option("--format", help="png, svg or pdf.")] = "png",
) -> None:
    """Redraw the plots of a result."""
    if fmt not in ("png", "svg", "pdf"):
        raise typer.BadParameter(f"expected png, svg or pdf, got {fmt!r}", param_hint="--format")
    with _reported():
        solution = read_solution(result)
        directory = output if output is not None else result.parent
        directory.mkdir(parents=True, exist_ok=True)
        for path in plot_solution(directory, solution, fmt):
            typer.echo(str(path))


VERIFY_RELATIVE = 1e-9  # stored T and J against their recomputation: the same arithmetic, rounding only


@app.command()
def verify(
    result: Annotated[Path, typer.Argument(help="A trajectory.h5 written by `trajplan solve`.", show_default=False)],
) -> None:
    """Rebuild a result from its profile, recompute its torques with its robot, and check every limit and J."""
    with _reported():
        solution = read_solution(result)
        task = parse_task(solution.task_text, Path(solution.task_path))
        robot = load_robot(task.robot_path, task.tip_link)
        problem = build_problem(task, robot)
        check = verify_profile(
            problem, solution.path_ordinates, solution.motion_ordinates, solution.duration, solution.xi.size
        )
        console = _console()
        table = Table(title=f"verify {result}")
        table.add_column("limit")
        for name in robot.joint_names:
            table.add_column(name, justify="right")
        for kind in LIMIT_KINDS:
            table.add_row(kind, *(f"{u:.6f}" for u in check.usage[kind]))
        console.print(table)
        problems = list(check.broken)
        if robot.path.is_file() and solution.robot_sha256 != file_sha256(robot.path):
            problems.append(f"the robot file {robot.path} changed since the solve (sha256 differs)")
        if abs(check.value - solution.value) > VERIFY_RELATIVE * abs(solution.value):
            problems.append(f"stored J = {solution.value:.12g} but the trajectory gives {check.value:.12g}")
        tau_gap = np.max(np.abs(check.trajectory.tau - solution.trajectory.tau))
        if not tau_gap <= VERIFY_RELATIVE * max(1.0, np.max(np.abs(solution.trajectory.tau))):
            problems.append(f"stored torques differ from the recomputed ones by {tau_gap:.3g}")
        typer.echo(f"T = {solution.duration:.6g} s, J = {check.value:.6g} (stored {solution.value:.6g})")
        if problems:
            for line in problems:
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
    retries: Annotated[
        int, typer.Option(min=0, help="Resubmissions of a job whose worker was lost.")
    ] = DEFAULT_RETRIES,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar, no table.")] = False,
) -> None:
    """Solve every task under DIRECTORY; write one folder per task and summary.csv / summary.md."""
    if not directory.is_dir():
        typer.echo(f"error: {directory}: expected a folder of task files", err=True)
        raise typer.Exit(code=EXIT_INPUT)
    planned = plan_jobs(directory, output, runs=runs, seed=seed, ship=ship, plots=plots)
    if not planned:
        typer.echo(f"error: {directory}: expected *.toml task files, found none", err=True)
        raise typer.Exit(code=EXIT_INPUT)
    console = Console(stderr=True, quiet=quiet)
    try:
        # Connect (or start the pool) before creating anything: an unreachable scheduler writes nothing.
        pool = cluster_workers(scheduler) if scheduler else local_workers(jobs or os.cpu_count() or 1)
        with pool as workers, Progress(*_BAR, console=console, transient=True) as bar:
            output.mkdir(parents=True, exist_ok=True)
            progress = bar.add_task("solves", total=len(planned))

            def advance(result: RunResult) -> None:
                bar.advance(progress)
                for message in result.warnings:
                    console.print(f"warning: {result.key}: {message}", markup=False, highlight=False)
                if result.status != "ok":
                    line = f"{result.status}: {result.key} (seed {result.seed}): {result.message}"
                    console.print(line, style="red", markup=False, highlight=False)

            report = run_batch(planned, workers, resume=resume, on_result=advance, retries=retries)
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
