"""Every figure of a solution by name, and how one is written (PNG, SVG or PDF) without pyplot state."""

from __future__ import annotations

from pathlib import Path
from typing import IO, TYPE_CHECKING

from trajplan.plan.solution import Solution
from trajplan.plots.arm import figure_arm
from trajplan.plots.series import figure_convergence, figure_series, figure_summary, figure_usage
from trajplan.plots.style import with_style
from trajplan.terms import DEFAULT_DPI, PlotFormat

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from trajplan.robot.model import RobotModel


def figures(solution: Solution, robot: RobotModel | None = None, arm: bool = True) -> dict[str, Figure]:
    """Every figure of a result, keyed by its file stem: q, qd, qdd, qddd, tau, usage, convergence, summary, arm
    (the arm view with the task's obstacles and via points, `figure_arm`).

    ``robot`` and ``arm``: the arm view's robot (`figure_arm`; by default the solution's), and whether to draw it.
    Drawing and saving the arm view adds 3-7 % to the set's time (examples 3 and 5 of the thesis, PNG and SVG).
    """
    result: dict[str, Figure] = {s: figure_series(solution, s) for s in ("q", "qd", "qdd", "qddd", "tau")}
    result["usage"] = figure_usage(solution)
    result["convergence"] = figure_convergence(solution)
    result["summary"] = figure_summary(solution)
    if arm and (robot is not None or solution.problem is not None):  # a result read unbound has no robot to draw
        result["arm"] = figure_arm(solution, robot)
    return result


# s of CPU per panel of the set, drawn and rendered to PNG at 200 dpi: benchmarks/bench_plots.py measured 2.7 s for
# the Panda's 60 panels (7 joints) on a 2-core machine (4.3 s before only the drawn ticks were built and PNG's
# compression was lowered to level 3); the panels' axes, ticks and texts are most of the time
SECONDS_PER_PANEL = 0.046


def plot_seconds(n_dof: int) -> float:
    """The estimated time (s) to draw and render the figure set of an ``n_dof``-joint solution (`figures`).

    The set has 8 n_dof + 4 panels: one per joint in each of q, q̇, q̈, q⃛, τ, three per joint in the summary, the
    usage's, the convergence's two and the arm view.
    """
    return SECONDS_PER_PANEL * (8 * n_dof + 4)


# zlib's level for PNG (Pillow's default: 6). PNG is lossless, so the level changes the file's size, never a pixel:
# at 3 (zlib's fastest matching) the Panda's set of benchmarks/bench_plots.py encodes in 0.55 s of CPU instead
# of 0.77 s, for files 16 % larger (2.47 MB for the nine figures instead of 2.14 MB); levels 1 and 2 are no faster.
PNG_COMPRESS_LEVEL = 3


@with_style
def save_figure(fig: Figure, target: Path | IO[bytes], fmt: PlotFormat = "png", dpi: int = DEFAULT_DPI) -> None:
    """Render ``fig`` to a file or a binary stream in ``fmt`` (``dpi`` px per inch for PNG; SVG keeps its text as
    text), not atomically: see `write_plots`."""
    options = {"pil_kwargs": {"compress_level": PNG_COMPRESS_LEVEL}} if fmt == "png" else {}
    fig.savefig(target, format=fmt, dpi=dpi, **options)
