"""The Typer app, its shared options, exit codes and the one place errors become an `error:` line."""

from __future__ import annotations

import sys
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from trajplan import __version__
from trajplan.errors import InfeasibleTaskError, TrajplanError
from trajplan.terms import MAX_DPI, MIN_DPI

if TYPE_CHECKING:
    from rich.console import Console


# Plain click help and usage errors (rich_markup_mode=None): rich's help formatter costs ~0.2 s of start-up.
app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    rich_markup_mode=None,
    help="Optimal point-to-point trajectories for robot arms.",
)


EXIT_INPUT = 1  # bad input (task, robot or result file), or a result that fails verification


EXIT_INFEASIBLE = 3  # no profile satisfies every limit


def progress_columns() -> tuple:
    """The columns of a progress bar: description, bar, done/total, elapsed time."""
    from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn

    return (TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())


def terminal(stderr: bool = False) -> Console:
    """A rich console; tables keep their columns when the output is a file or a pipe (no terminal width)."""
    from rich.console import Console

    stream = sys.stderr if stderr else sys.stdout
    return Console(stderr=stderr, width=None if stream.isatty() else 160, highlight=False)


TaskArgument = Annotated[Path, typer.Argument(help="Task file (TOML).", show_default=False)]


# `solve` and `check` read a task file, MoveIt's files, or both (the options then replace the task's keys)
OptionalTaskArgument = Annotated[
    Path | None,
    typer.Argument(help="Task file (TOML); optional with --request and --robot.", show_default=False),
]


REQUEST_OPTION = typer.Option(
    "--request",
    help="MoveIt motion-plan request (YAML): the start and goal where the task's [motion] gives none "
    "(default: the task's request, none).",
    show_default=False,
)


SCENE_OPTION = typer.Option(
    "--scene",
    help="MoveIt planning scene (YAML): obstacles beside the task's own (default: the task's scene, none).",
    show_default=False,
)


ROBOT_OPTION = typer.Option("--robot", help="The robot's URDF (default: the task's robot).", show_default=False)


SRDF_OPTION = typer.Option(
    "--srdf",
    help="MoveIt SRDF: the robot's bodies keep the margin from each other but for its disable_collisions pairs "
    "(default: the task's srdf, none).",
    show_default=False,
)


MARGIN_OPTION = typer.Option(
    "--margin", min=0.0, help="Clearance kept from every obstacle, m (default: the task's collision.margin, 0.01).",
    show_default=False,
)  # fmt: skip


REFINE_OPTION = typer.Option(
    "--refine/--no-refine",
    help="Refine the search's best locally (default: the task's optimizer.refine, true); "
    "--no-refine is the thesis's method alone.",
    show_default=False,
)


MAX_MEMORY_OPTION = typer.Option(
    "--max-memory",
    help="Refuse, before solving, a task whose estimated memory exceeds this size (2G, 500M, …; "
    "default: half the machine's physical memory).",
    show_default=False,
)


def memory_bound(text: str | None) -> int | None:
    """The --max-memory option in bytes (None: the default bound); a malformed size is a usage error (exit 2)."""
    from trajplan.plan.budget import parse_size

    try:
        return None if text is None else parse_size(text)
    except ValueError as err:
        raise typer.BadParameter(str(err), param_hint="--max-memory") from err


DPI_OPTION = typer.Option(
    "--dpi", min=MIN_DPI, max=MAX_DPI, help=f"Resolution of PNG plots, pixels per inch ({MIN_DPI} to {MAX_DPI})."
)


FORMAT_HELP = "png, svg or pdf"


TASK_DEFAULT = "default: the task's optimizer.{key}, {value}"


POPULATION_HELP = "Individuals per generation ({}).".format(
    TASK_DEFAULT.format(key="population", value="40; 200 with --no-refine")
)


GENERATIONS_HELP = "Largest number of generations ({}).".format(
    TASK_DEFAULT.format(key="generations", value="60; 400 with --no-refine")
)


KNOTS_HELP = "Control points per spline of the search, ends included ({}).".format(
    TASK_DEFAULT.format(key="knots", value=5)
)


@contextmanager
def reported(quiet: bool = False) -> Iterator[None]:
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
