"""The `trajplan` command line: parse the arguments, call the library, report. No logic of its own.

Each command imports what it uses when it runs: ``trajplan --help`` and ``--version`` must not pay for the robot
loader (yourdfpy, trimesh), the solver (scipy), the plots (matplotlib), HDF5 or Dask, ~2 s together. The commands
own their process, so those that solve set its allocator (`trajplan.solver.reuse_freed_memory`).
"""

from __future__ import annotations

import math
import os
import signal
import sys
import time
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from trajplan import __version__
from trajplan.errors import InfeasibleTaskError, InputError, TrajplanError

if TYPE_CHECKING:
    from rich.console import Console
    from rich.progress import Progress

    from trajplan.batch import Job, Stop
    from trajplan.problem import Problem
    from trajplan.solution import Solution
    from trajplan.summary import RunResult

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
        check_memory(
            task, problem.robot.n_dof, bound, _pairs(problem)
        )  # before any generation: a task too large wastes no time
        if not quiet:
            for note in ends_notes(problem):
                typer.echo(f"warning: {note}", err=True)
        solution = _solve_with_progress(problem, quiet)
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
        ("ends", "q̇ = q̈ = 0" if solution.profile.ends == "acceleration" else "q̇ = 0 (the thesis's; q̈ steps)"),
        ("admissible T [s]", f"[{solution.interval[0]:.6g}, {solution.interval[1]:.6g}]"),
        ("evaluations", f"{history.evaluations} in {history.generations} generations"),
        (
            "search alone",
            f"J = {history.search_J:.6g}, T = {history.search_T:.6g} s ({history.search_time:.2f} s)"
            if math.isfinite(history.search_J)
            else f"no feasible profile ({history.search_time:.2f} s): the refinement started from the least infeasible",
        ),
    ]
    for k, t in enumerate(solution.via_times):
        rows.append((f"via[{k}] passed at [s]", f"{t:.6g}"))
    if solution.clearance is not None:
        closest = solution.clearance
        rows.append(
            (
                "closest approach [m]",
                f"{closest.distance:.4g}: link '{closest.link}' to {closest.obstacle} at "
                f"t = {solution.trajectory.t[closest.sample]:.4g} s",
            )
        )
    if history.stages:
        path = " → ".join(
            f"{stage.knots}: " + ("infeasible" if stage.status == "infeasible" else f"{stage.J:.6g}")
            for stage in history.stages
        )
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
        memory = check_memory(task, problem.robot.n_dof, bound, _pairs(problem))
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


def _pairs(problem: Problem) -> int:
    """Robot collision primitives × obstacles: the memory the distances take grows with it."""
    scene = problem.scene
    return 0 if scene is None else scene.n_pairs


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
    if problem.via is not None:
        typer.echo(f"via points: {problem.via.n_via}, passed in order at times the optimiser chooses")
    if problem.scene is not None:
        scene = problem.scene
        typer.echo(f"obstacles: {', '.join(scene.obstacle_names)}; margin {scene.margin:.4g} m")
        for link, geometry in problem.link_geometry:
            typer.echo(f"  link {link}: {geometry}")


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
        # Into the result's own folder, the folder is re-staged whole with a new manifest (`write_plots`).
        directory = output if output is not None else result.parent
        for path in write_plots(directory, solution, fmt, dpi):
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
        if check.clearance is not None:
            closest = check.clearance
            typer.echo(
                f"closest approach: {closest.distance:.6g} m (margin {check.margin:.4g} m), link '{closest.link}' "
                f"to {closest.obstacle} at t = {check.trajectory.t[closest.sample]:.6g} s"
            )
        if check.via_miss.size:
            typer.echo(
                f"via points: {check.via_miss.size}, each within its tolerance"
                if all(float(m) <= 1e-9 for m in check.via_miss)
                else "via points: see the errors below"
            )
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
        from trajplan.output import add_files, read_solution

        done = export_trajectory(read_solution(result), fmt, rate, dt, effort=effort)
        add_files(path.parent, {path.name: done.content})  # a result folder keeps its manifest whole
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
        bool, typer.Option("--quiet", "-q", help="No progress display, no table (default: both shown).")
    ] = False,
) -> None:
    """Solve every task under DIRECTORY; write one folder per task and summary.csv / summary.md.

    Ctrl-C starts no more solves and lets the running ones finish; a second Ctrl-C, or SIGTERM, stops them at
    once. Either way the summary of what finished is written, and the exit code is 130 (SIGINT) or 143 (SIGTERM).
    """
    from trajplan.batch import (
        DEFAULT_RETRIES,
        SchedulerError,
        Stop,
        cluster_workers,
        local_workers,
        plan_jobs,
        prepare_output,
        run_batch,
        stop_on_signals,
        write_summary,
    )
    from trajplan.summary import summary_rows, summary_table

    if not directory.is_dir():
        typer.echo(f"error: {directory}: expected a folder of task files", err=True)
        raise typer.Exit(code=EXIT_INPUT)
    retries = DEFAULT_RETRIES if retries is None else retries
    stop = Stop()
    # From here on, Ctrl-C and SIGTERM only set `stop`: the batch decides what to cut short, and always ends
    # with the summary of what finished and its exit code, never a KeyboardInterrupt traceback.
    with stop_on_signals(stop):
        given = dict(population=population, generations=generations, knots=knots, refine=refine)
        overrides = {k: v for k, v in given.items() if v is not None}
        # The same checks as `solve` (trajplan.task.with_overrides): a bad value is an error row of each task.
        planned = plan_jobs(directory, output, runs=runs, seed=seed, ship=ship, plots=plots, overrides=overrides)
        if not planned:
            typer.echo(f"error: {directory}: expected *.toml task files, found none", err=True)
            raise typer.Exit(code=EXIT_INPUT)
        warm_up = next((job.task.robot_path for job in planned if job.task is not None), None)
        display = _BatchDisplay(len(planned), stop, quiet, retries)
        try:
            # Connect (or start the pool) before creating anything: an unreachable scheduler writes nothing.
            pool = cluster_workers(scheduler) if scheduler else local_workers(jobs or os.cpu_count() or 1, warm_up)
            with pool as workers, warnings.catch_warnings(record=True) as caught, display:
                warnings.simplefilter("always")  # shown after the display, not through it
                prepare_output(output)
                report = run_batch(
                    planned,
                    workers,
                    resume=resume,
                    retries=retries,
                    stop=stop,
                    on_start=display.started,
                    on_result=display.finished,
                    on_retry=display.retrying,
                    on_stop=display.stopping,
                )
        except (SchedulerError, InputError) as err:
            typer.echo(f"error: {err}", err=True)
            raise typer.Exit(code=EXIT_INPUT) from err
        if not quiet:
            for warning in caught:
                typer.echo(f"warning: {warning.message}", err=True)
        not_run = sum(r.status == "not run" for r in report.results)
        summary_error = None
        try:
            csv_path, md_path = write_summary(output, report.results)
        except InputError as err:  # the results written so far stay; only the table is missing
            summary_error = err
        if not quiet:
            typer.echo(summary_table(summary_rows(report.results)), nl=False)
            written = f"{csv_path}, {md_path}" if summary_error is None else "no summary written"
            typer.echo(
                f"{len(report.results)} solves ({report.reused} reused, {report.retried} retried), "
                f"{len(report.failed) - not_run} failed, {not_run} not run; {written}"
            )
    if summary_error is not None:
        typer.echo(f"error: {summary_error}", err=True)
    if report.write_error:
        typer.echo(f"error: {report.write_error}; {not_run} solve(s) not run", err=True)
    if stop.signals:
        signum = signal.SIGTERM if signal.SIGTERM in stop.signals else signal.SIGINT
        finished = sum(r.status != "not run" for r in report.results)
        typer.echo(
            f"error: interrupted ({signal.Signals(signum).name}): {finished} finished, {not_run} not run; "
            f"results in {output} (run again with --resume)",
            err=True,
        )
        raise typer.Exit(code=128 + signum)
    if summary_error is not None or report.write_error:
        raise typer.Exit(code=EXIT_INPUT)
    if report.failed:
        raise typer.Exit(code=EXIT_INPUT if any(r.status == "error" for r in report.failed) else EXIT_INFEASIBLE)


class _BatchDisplay:
    """What a batch shows on stderr: a live display on a terminal, one line per event otherwise (pipes, logs).

    Live: done/total, failed so far, elapsed time, ETA, and the tasks running now; failures, retries and a
    task's warnings are printed above it when the task ends, once per task, so they never cut into it. Without a
    terminal: a ``start`` line when a solve starts and a ``[k/n]`` line when it ends. ``quiet`` shows only what
    answers the user (Ctrl-C): the notice that the batch is stopping.
    """

    def __init__(self, total: int, stop: Stop, quiet: bool, retries: int) -> None:
        from rich.console import Console

        self.console = Console(stderr=True, quiet=quiet, highlight=False, soft_wrap=True)
        self.live = self.console.is_terminal and not quiet
        self.total, self.stop, self.quiet, self.attempts = total, stop, quiet, retries + 1
        self.done = self.failed = self.solved = 0
        self.running: dict[tuple[str, int], str] = {}
        self.warned: set[tuple[str, str]] = set()
        self.first_start: float | None = None
        self.end: float | None = None  # projected, from the rate of the solves finished so far
        self.progress: Progress | None = None

    def __enter__(self) -> _BatchDisplay:
        if self.live:
            self.progress = _live_progress(self)
            self.progress.start()
            self.bar = self.progress.add_task("solves", total=self.total, failed=0)
        return self

    def __exit__(self, *exc: object) -> None:
        if self.progress is not None:
            self.progress.stop()

    def _print(self, text: str, style: str | None = None) -> None:
        self.console.print(text, style=style, markup=False, highlight=False)

    def _refresh(self) -> None:
        if self.progress is not None:
            self.progress.update(self.bar, completed=self.done, failed=self.failed)

    def eta(self) -> str:
        """The time left, at the rate of the solves finished so far ("-" before the first)."""
        if self.end is None:
            return "-"
        left = max(0, round(self.end - time.monotonic()))
        return f"{left // 3600}:{left // 60 % 60:02d}:{left % 60:02d}"

    def running_line(self) -> str:
        return f"running: {', '.join(self.running.values())}" if self.running else ""

    def started(self, job: Job) -> None:
        now = time.monotonic()
        self.first_start = now if self.first_start is None else self.first_start
        self.running[(job.key, job.run)] = label = f"{job.key} (seed {job.seed})"
        if not self.live:
            self._print(f"start {label}")
        self._refresh()

    def finished(self, result: RunResult) -> None:
        label = self.running.pop((result.key, result.run), f"{result.key} (seed {result.seed})")
        self.done += 1
        self.failed += result.status != "ok"
        if self.first_start is not None and result.status != "not run":  # solved here, not reused
            now = time.monotonic()
            self.solved += 1
            self.end = now + (self.total - self.done) * (now - self.first_start) / self.solved
        if result.status == "ok":
            ratio = result.J / result.reference_J if result.reference_J == result.reference_J else None
            shown = f"T = {result.T:.4g} s, J = {result.J:.4g}" + (f" ({ratio:.4g} of J_ref)" if ratio else "")
            line, style = f"ok {label}: {shown}, {result.wall_time:.1f} s", None
        else:
            line, style = f"{result.status}: {label}: {result.message}", "red"
        if not self.live:
            self._print(f"[{self.done}/{self.total}] {line}; {self.failed} failed, ETA {self.eta()}", style)
        elif result.status != "ok":
            self._print(line, style)
        for message in result.warnings:
            if (result.key, message) not in self.warned:
                self.warned.add((result.key, message))
                self._print(f"warning: {result.key}: {message}", "yellow")
        self._refresh()

    def retrying(self, job: Job, err: BaseException) -> None:
        label = self.running.pop((job.key, job.run), f"{job.key} (seed {job.seed})")
        self._print(f"retry: {label} lost its worker ({type(err).__name__}); attempt {job.attempt} of {self.attempts}")
        self._refresh()

    def stopping(self, now: bool, running: list[Job]) -> None:
        names = ", ".join(f"{job.key} (seed {job.seed})" for job in running)
        if now:
            text = f"stopping now: terminating {len(running)} running solve(s)" + (f": {names}" if names else "")
        else:
            why = "interrupted" if self.stop.signals else "stopped: the output takes no more results"
            text = f"{why}: starting no more solves"
            if running:
                text += f", waiting for the {len(running)} running to finish (Ctrl-C again stops them at once): {names}"
        if self.quiet:
            typer.echo(text, err=True)
        else:
            self._print(text, "bold")


def _live_progress(display: _BatchDisplay) -> Progress:
    """A rich Progress on the display's console: done/total, failed, elapsed, ETA, and the tasks running now."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, ProgressColumn, TextColumn, TimeElapsedColumn
    from rich.text import Text

    class _Eta(ProgressColumn):
        def render(self, task: object) -> Text:  # each refresh: the ETA counts down between results
            return Text(f"ETA {display.eta()}", style="progress.remaining")

    class _Progress(Progress):
        def get_renderables(self):  # noqa: ANN202 - rich's extension point for what the display shows
            yield self.make_tasks_table(self.tasks)
            line = display.running_line()
            if line:
                yield Text(line, no_wrap=True, overflow="ellipsis")

    columns = (
        TextColumn("[bold]solves"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[failed]} failed"),
        TimeElapsedColumn(),
        _Eta(),
    )
    return _Progress(*columns, console=display.console, transient=True)
