"""`trajplan solve` and `trajplan check`."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from trajplan.cli.app import (
    DPI_OPTION,
    GENERATIONS_HELP,
    KNOTS_HELP,
    MARGIN_OPTION,
    MAX_MEMORY_OPTION,
    POPULATION_HELP,
    REFINE_OPTION,
    REQUEST_OPTION,
    ROBOT_OPTION,
    SCENE_OPTION,
    SRDF_OPTION,
    TASK_DEFAULT,
    OptionalTaskArgument,
    app,
    memory_bound,
    progress_columns,
    reported,
    terminal,
)
from trajplan.terms import DEFAULT_DPI

if TYPE_CHECKING:
    from trajplan.plan.solution import Solution
    from trajplan.problem.bind import Problem
    from trajplan.problem.spec import OptimizerSettings, Task


@app.command()
def solve(
    task_path: OptionalTaskArgument = None,
    request: Annotated[Path | None, REQUEST_OPTION] = None,
    scene: Annotated[Path | None, SCENE_OPTION] = None,
    robot: Annotated[Path | None, ROBOT_OPTION] = None,
    srdf: Annotated[Path | None, SRDF_OPTION] = None,
    margin: Annotated[float | None, MARGIN_OPTION] = None,
    output: Annotated[
        Path | None,
        typer.Option("--output", "-o", help="Output folder (default: the task's output.directory, outputs/NAME)."),
    ] = None,
    seed: Annotated[
        int | None, typer.Option(help=f"Seed of the genetic algorithm ({TASK_DEFAULT.format(key='seed', value=0)}).")
    ] = None,
    population: Annotated[int | None, typer.Option(help=POPULATION_HELP)] = None,
    generations: Annotated[int | None, typer.Option(help=GENERATIONS_HELP)] = None,
    knots: Annotated[int | None, typer.Option(help=KNOTS_HELP)] = None,
    crossover: Annotated[
        float | None,
        typer.Option(
            help=f"Crossover probability per mating, 0 to 1 ({TASK_DEFAULT.format(key='crossover', value=0.65)})."
        ),
    ] = None,
    mutation: Annotated[
        float | None,
        typer.Option(
            help=f"Mutation probability per gene, 0 to 1 ({TASK_DEFAULT.format(key='mutation', value=0.04)})."
        ),
    ] = None,
    refine: Annotated[bool | None, REFINE_OPTION] = None,
    dpi: Annotated[int, DPI_OPTION] = DEFAULT_DPI,
    plots: Annotated[
        bool, typer.Option("--plots/--no-plots", help="Draw the figures (--no-plots: trajectory.h5 alone, faster).")
    ] = True,
    quiet: Annotated[
        bool, typer.Option("--quiet", "-q", help="No progress bar, no summary (default: both shown).")
    ] = False,
    max_memory: Annotated[str | None, MAX_MEMORY_OPTION] = None,
) -> None:
    """Plan the optimal motion of one task; write trajectory.h5 and the plots."""
    import trajplan
    from trajplan.io.result import check_result_folder, write_result
    from trajplan.io.toml_task import with_overrides
    from trajplan.plan.solve import reuse_freed_memory

    reuse_freed_memory()  # this process is the command's own
    bound = memory_bound(max_memory)
    with reported(quiet):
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
        task = with_overrides(_load(task_path, request, scene, robot, margin, srdf), **overrides)
        directory = output if output is not None else task.output.directory
        check_result_folder(directory)  # before the solve: a folder that cannot take the result wastes none
        checked = trajplan.check(task, max_memory=bound)  # before any generation: a task too large wastes no time
        problem = checked.problem
        if not quiet:
            for note in checked.notes:
                typer.echo(f"warning: {note}", err=True)
        solution = _solve_with_progress(problem, task.optimizer, quiet)
        # only now is there something to write
        folder = write_result(directory, solution, task.output.format if plots else None, dpi=dpi)
        if not quiet:
            _print_summary(solution, folder)


def _load(
    task_path: Path | None,
    request: Path | None,
    scene: Path | None,
    robot: Path | None,
    margin: float | None,
    srdf: Path | None = None,
) -> Task:
    """The task file with the MoveIt options replacing its keys, or, with no task file, MoveIt's files alone."""
    from trajplan.io.toml_task import load_task, moveit_task, with_task_overrides

    if task_path is None:
        if request is None or robot is None:
            raise typer.BadParameter("give a task file, or --request and --robot", param_hint="TASK_PATH")
        task = moveit_task(request, robot, scene, srdf)
        files = {}
    else:
        task = load_task(task_path)
        given = (("request", request), ("scene", scene), ("robot", robot), ("srdf", srdf))
        files = {key: str(file.resolve()) for key, file in given if file is not None}
    if margin is not None:
        files["collision"] = {"margin": margin}
    return with_task_overrides(task, **files) if files else task


def _solve_with_progress(problem: Problem, settings: OptimizerSettings, quiet: bool) -> Solution:
    from rich.progress import Progress, TextColumn

    from trajplan.plan.solve import solve_problem

    if quiet:
        return solve_problem(problem, settings)
    columns = (*progress_columns(), TextColumn("best J {task.fields[best]}"))
    with Progress(*columns, console=terminal(stderr=True), transient=True) as bar:
        job = bar.add_task(problem.task.name, total=settings.generations, best="-")

        def advance(generation: int, best: float, mean: float, feasible: float) -> None:
            bar.update(job, completed=generation, best=f"{best:.6g}" if math.isfinite(best) else "-")

        return solve_problem(problem, settings, progress=advance)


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
    if history.basins:
        rows.append(("basins refined", f"{history.basins} distinct starts"))
    if history.routes:
        rows.append(
            (
                "ways around",
                f"{history.routes} planned in {history.route_time:.2f} s (RRT-Connect), seeds of the search",
            )
        )
    for k, t in enumerate(solution.via_times):
        rows.append((f"via[{k}] passed at [s]", f"{t:.6g}"))
    for label, closest, other in (
        ("closest approach [m]", solution.clearance, "{}"),
        ("closest self approach [m]", solution.self_clearance, "link '{}'"),  # the other link in ``obstacle``
    ):
        if closest is not None:
            rows.append(
                (
                    label,
                    f"{closest.distance:.4g}: link '{closest.link}' to {other.format(closest.obstacle)} at "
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
    terminal().print(table)


@app.command()
def check(
    task_path: OptionalTaskArgument = None,
    request: Annotated[Path | None, REQUEST_OPTION] = None,
    scene: Annotated[Path | None, SCENE_OPTION] = None,
    robot: Annotated[Path | None, ROBOT_OPTION] = None,
    srdf: Annotated[Path | None, SRDF_OPTION] = None,
    margin: Annotated[float | None, MARGIN_OPTION] = None,
    max_memory: Annotated[str | None, MAX_MEMORY_OPTION] = None,
) -> None:
    """Validate a task and its robot and print them; solve nothing."""
    from rich.table import Table

    import trajplan
    from trajplan.plan.budget import format_size

    bound = memory_bound(max_memory)
    with reported():
        task = _load(task_path, request, scene, robot, margin, srdf)
        checked = trajplan.check(task, max_memory=bound)
        problem, memory = checked.problem, checked.memory
        model, limits = problem.robot, problem.limits
        console = terminal()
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
        for note in checked.notes:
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
        # the figures can cost more than a small solve: say so before the user waits for them
        from trajplan.plots.figures import plot_seconds

        seconds = plot_seconds(problem.robot.n_dof)
        typer.echo(f"plots: about {seconds:.0f} s of CPU to draw the figures (solve --no-plots skips them)")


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
    if problem.ignored_request_joints:
        typer.echo(f"request: joints not in the chain, ignored: {', '.join(problem.ignored_request_joints)}")
    rest = "q̇ = q̈ = 0" if problem.ends == "acceleration" else "q̇ = 0"
    typer.echo(f"ends: {problem.ends} ({rest} at t = 0 and t = T)")
    if problem.via is not None:
        typer.echo(f"via points: {problem.via.n_via}, passed in order at times the optimiser chooses")
    if problem.scene is not None:
        scene = problem.scene
        typer.echo(f"obstacles: {', '.join(scene.obstacle_names)}; margin {scene.margin:.4g} m")
        for link, geometry in problem.link_geometry:
            typer.echo(f"  link {link}: {geometry}")
    _print_self_collision(problem)
    _print_fits(problem)


def _print_fits(problem: Problem) -> None:
    """The spheres fitted to mesh-only links, as ``[[collision.link]]`` tables a task can take (to edit them)."""
    from trajplan.problem.scene import fit_summary

    if not problem.fits:
        return
    if problem.scene is None:  # self-collision alone: the obstacles' listing above did not name them
        for fit in problem.fits:
            typer.echo(f"  link {fit.link}: {fit_summary(fit)}")
    typer.echo("fitted spheres, as [[collision.link]] tables a task may take (x, y, z, r in the link's frame, m):")
    for fit in problem.fits:
        # centres to the µm and radii rounded up past the centres' rounding (√3 · 0.5 µm): still a cover
        rows = ", ".join(
            f"[{x:.6f}, {y:.6f}, {z:.6f}, {math.ceil((r + 1e-6) * 1e6) / 1e6:.6f}]" for x, y, z, r in fit.spheres
        )
        typer.echo(f'[[collision.link]]\nname = "{fit.link}"\nspheres = [{rows}]')


def _print_self_collision(problem: Problem) -> None:
    """What self-collision checks: the pairs, where they come from, and the closest pair at the start and goal."""
    from trajplan.robot.collision import closest_self_approach

    own, task = problem.self_collision, problem.task
    if own is None:
        off = task.collision.self_collision is False
        why = "[collision] self = false" if off else "no srdf, [collision] self unset"
        typer.echo(f"self-collision: not checked ({why})")
        return
    sources = [f"SRDF {task.srdf.path.name} ({len(task.srdf.disabled)} disabled pairs)"] if task.srdf else []
    if task.scene is not None and task.scene.allowed:
        sources.append(f"the scene's allowed collision matrix ({len(task.scene.allowed)} allowed pairs)")
    links = len({frozenset(pair) for pair in own.pair_links})
    typer.echo(
        f"self-collision: {own.n_pairs} primitive pairs of {links} link pairs checked, margin {own.margin:.4g} m "
        f"(adjacent bodies left out{''.join(', ' + s for s in sources) or ', no SRDF: every other pair'})"
    )
    if own.always_in_contact:
        typer.echo(f"  always in contact, left out: {', '.join(f'{a}–{b}' for a, b in own.always_in_contact)}")
    if own.n_pairs:
        for field, q in (("start", problem.start), ("goal", problem.goal)):
            closest = closest_self_approach(problem.robot, own, q[None])
            typer.echo(
                f"  closest pair at the {field}: link '{closest.link}' to link '{closest.obstacle}', "
                f"{closest.distance:.4g} m"
            )
