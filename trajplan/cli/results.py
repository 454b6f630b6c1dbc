"""`trajplan plot`, `verify` and `export`: the commands that read a result."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from trajplan.cli.app import DPI_OPTION, EXIT_INPUT, FORMAT_HELP, app, reported, terminal
from trajplan.terms import DEFAULT_DPI

if TYPE_CHECKING:
    pass


_NO_CHECK_OPTION = typer.Option(
    "--no-check",
    help="Skip the check of the result's stored digests, for forensics on a damaged file (default: checked).",
)
_ROBOT_OPTION = typer.Option(
    "--robot",
    help="Another copy of the robot's URDF to bind the result to (default: the file the solve used, else the copy "
    "the result stores); its SHA-256 is compared with the solve's.",
    show_default=False,
)


@app.command()
def plot(
    result: Annotated[Path, typer.Argument(help="A trajectory.h5 written by `trajplan solve`.", show_default=False)],
    output: Annotated[
        Path | None, typer.Option("--output", "-o", help="Folder for the plots (default: the result's folder).")
    ] = None,
    fmt: Annotated[str, typer.Option("--format", help=f"Format of the plots: {FORMAT_HELP}.")] = "png",
    dpi: Annotated[int, DPI_OPTION] = DEFAULT_DPI,
    robot: Annotated[Path | None, _ROBOT_OPTION] = None,
    no_check: Annotated[bool, _NO_CHECK_OPTION] = False,
) -> None:
    """Redraw the plots of a result."""
    from trajplan.terms import PLOT_FORMATS

    if fmt not in PLOT_FORMATS:
        choices = f"{', '.join(PLOT_FORMATS[:-1])} or {PLOT_FORMATS[-1]}"
        raise typer.BadParameter(f"expected {choices}, got {fmt!r}", param_hint="--format")
    from trajplan.errors import RobotError, TaskError
    from trajplan.io.result import read_solution, write_plots

    with reported():
        try:
            solution = read_solution(result, robot_file=robot)
        except (TaskError, RobotError) as err:  # its robot has gone: the series need none, only the arm view does
            typer.echo(f"warning: no arm view: {err}", err=True)
            solution = read_solution(result, bind=False)
        _checked(result, no_check)  # after reading: a file that is no result is named as such first
        # Into the result's own folder, the folder is re-staged whole with a new manifest (`write_plots`).
        directory = output if output is not None else result.parent
        for path in write_plots(directory, solution, fmt, dpi):
            typer.echo(str(path))


@app.command()
def verify(
    result: Annotated[Path, typer.Argument(help="A trajectory.h5 written by `trajplan solve`.", show_default=False)],
    robot: Annotated[Path | None, _ROBOT_OPTION] = None,
) -> None:
    """Rebuild a result from its profile and task, check every limit, and every stored item and file."""
    from rich.table import Table

    from trajplan.io.result import read_solution, verify_result
    from trajplan.plan.solve import reuse_freed_memory
    from trajplan.terms import LIMIT_KINDS

    reuse_freed_memory()  # this process is the command's own
    with reported():
        joint_names = read_solution(result, robot_file=robot).joint_names
        check = verify_result(result, robot_file=robot)
        table = Table(title=f"verify {result}")
        table.add_column("limit")
        for name in joint_names:
            table.add_column(name, justify="right")
        for kind in LIMIT_KINDS:
            table.add_row(kind, *(f"{u:.6f}" for u in getattr(check.usage, kind)))
        terminal().print(table)
        typer.echo(f"T = {check.T:.6g} s, J = {check.J:.6g} (stored {check.stored_J:.6g})")
        if check.clearance is not None:
            closest = check.clearance
            typer.echo(
                f"closest approach: {closest.distance:.6g} m (margin {check.margin:.4g} m), link '{closest.link}' "
                f"to {closest.obstacle} at t = {check.trajectory.t[closest.sample]:.6g} s"
            )
        if check.self_clearance is not None:
            closest = check.self_clearance
            typer.echo(
                f"closest self approach: {closest.distance:.6g} m (margin {check.margin:.4g} m), link '{closest.link}' "
                f"to link '{closest.obstacle}' at t = {check.trajectory.t[closest.sample]:.6g} s"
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
    align: Annotated[
        bool,
        typer.Option(
            "--align", help="Stretch T to a whole number of periods (torques re-checked): every interval one period."
        ),
    ] = False,
    robot: Annotated[Path | None, _ROBOT_OPTION] = None,
    no_check: Annotated[bool, _NO_CHECK_OPTION] = False,
) -> None:
    """Resample a result at a controller's rate from its profile; write CSV, ROS 2 JointTrajectory JSON or npz."""
    from trajplan.io.export import check_export_path, export_step, export_trajectory
    from trajplan.terms import EXPORT_FORMATS

    if fmt not in EXPORT_FORMATS:
        choices = f"{', '.join(EXPORT_FORMATS[:-1])} or {EXPORT_FORMATS[-1]}"
        raise typer.BadParameter(f"expected {choices}, got {fmt!r}", param_hint="--format")
    if (rate is None) == (dt is None):  # how to sample is the command's own usage, as a missing argument is
        raise typer.BadParameter("expected exactly one of --rate and --dt", param_hint="--rate / --dt")
    with reported():
        export_step(rate, dt)  # a bad rate is reported before the file is read
        path = output if output is not None else result.with_suffix(f".{fmt}")
        check_export_path(path)
        from trajplan.io.result import add_files, read_solution

        solution = read_solution(result, robot_file=robot)
        _checked(result, no_check)  # after reading: a file that is no result is named as such first
        done = export_trajectory(solution, fmt, rate, dt, effort=effort, align=align)
        add_files(path.parent, {path.name: done.content})  # a result folder keeps its manifest whole
        t = done.trajectory.t
        typer.echo(
            f"wrote {len(t)} points, t = 0 to {t[-1]:.6g} s every {done.step:.6g} s ({1 / done.step:.6g} Hz; "
            f"last interval {t[-1] - t[-2]:.6g} s), to {path}"
        )


def _checked(result: Path, no_check: bool) -> None:
    """The result's stored digests checked before it is used (`check_integrity`), unless ``--no-check``."""
    from trajplan.io.result import check_integrity

    if no_check:
        typer.echo(f"warning: {result}: not checked (--no-check): what follows may come from a tampered file", err=True)
        return
    check_integrity(result)
