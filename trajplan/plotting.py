"""`Solution` → figures for a report: one panel per joint, SI units, limits dashed.

Figures are plain `matplotlib.figure.Figure` objects, never pyplot's: no backend is chosen and no global figure
state is touched, so importing or calling this module changes nothing in a notebook or a GUI application that
uses matplotlib itself. A Figure renders to a file without a backend of its own (``savefig`` uses Agg, or the
vector backends for SVG and PDF). matplotlib is imported on first use: it costs ~0.3 s that commands which draw
nothing should not pay. The files are written by `trajplan.output.write_plots`, atomically.
"""

from __future__ import annotations

from pathlib import Path
from typing import IO, TYPE_CHECKING, Literal

import numpy as np

from trajplan.solution import Solution

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

Series = Literal["q", "qd", "qdd", "tau"]
PlotFormat = Literal["png", "svg", "pdf"]

_LABELS = {"q": "position", "qd": "velocity", "qdd": "acceleration", "tau": "torque"}
_LIMITS = {"qd": "velocity", "qdd": "acceleration", "tau": "effort"}


def _unit(solution: Solution, series: Series, i: int) -> str:
    joint = solution.joint_units[i]
    if series == "tau":
        return "N·m" if joint == "rad" else "N"
    return {"q": joint, "qd": f"{joint}/s", "qdd": f"{joint}/s²"}[series]


def _limit_lines(solution: Solution, series: Series, i: int) -> tuple[float, float]:
    """The (lower, upper) limit drawn dashed on joint ``i``'s panel of ``series`` (±inf: none)."""
    if series == "q":
        return float(solution.limits.lower[i]), float(solution.limits.upper[i])
    bound = float(getattr(solution.limits, _LIMITS[series])[i])
    return -bound, bound


def _new_figure(n_rows: int, n_columns: int, size: tuple[float, float]) -> tuple[Figure, np.ndarray]:
    """A detached Figure (no pyplot) with a grid of shared-x axes, shape (n_rows, n_columns)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=size)
    return fig, fig.subplots(n_rows, n_columns, sharex=True, squeeze=False)


def _draw_series(axes: list[Axes] | np.ndarray, solution: Solution, series: Series) -> None:
    t = solution.trajectory.t
    values = getattr(solution.trajectory, series)
    for i, ax in enumerate(axes):
        ax.plot(t, values[:, i], color="C0", label=solution.joint_names[i])
        for bound in _limit_lines(solution, series, i):
            if np.isfinite(bound):
                ax.axhline(bound, color="C3", linestyle="--", linewidth=1.0)
        ax.set_ylabel(f"{solution.joint_names[i]} [{_unit(solution, series, i)}]")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")


def _layout(fig: Figure, top: float = 0.55, wspace: float = 0.35) -> None:
    """Fixed margins in inches (``top`` for the titles, the time axis below): tight_layout costs ~30 % of the
    plotting time."""
    width, height = fig.get_size_inches()
    fig.subplots_adjust(
        left=1.0 / width, right=1 - 0.2 / width, top=1 - top / height, bottom=0.5 / height, hspace=0.3, wspace=wspace
    )


def figure_series(solution: Solution, series: Series) -> Figure:
    """One panel per joint of q, q̇, q̈ or τ against time, the ± limits dashed."""
    n_dof = len(solution.joint_names)
    fig, axes = _new_figure(n_dof, 1, (7.0, 1.6 + 1.5 * n_dof))
    _draw_series(axes[:, 0], solution, series)
    fig.suptitle(f"{solution.task_name}: joint {_LABELS[series]} (T = {solution.T:.4g} s, J = {solution.J:.4g})")
    _layout(fig)
    return fig


def figure_convergence(solution: Solution) -> Figure:
    """Best and mean J per generation, the refinement's stages after them, and the feasible fraction."""
    history = solution.history
    generation = np.arange(history.best.size)
    fig, axes = _new_figure(2, 1, (7.0, 5.0))
    ax_j, ax_f = axes[:, 0]
    ax_j.plot(generation, history.best, label="best J")
    ax_j.plot(generation, history.mean, label="mean J (feasible)")
    if history.stages:  # after the search, one point per refinement stage, labelled with its knots
        step = max(1, generation[-1] // 20)
        x = generation[-1] + step * np.arange(1, len(history.stages) + 1)
        J = [stage.J for stage in history.stages]
        ax_j.plot(x, J, "o-", color="C3", markersize=3, label="refinement stages (knots)")
        for x_k, J_k, stage in zip(x, J, history.stages):
            ax_j.annotate(str(stage.knots), (x_k, J_k), textcoords="offset points", xytext=(0, 5), ha="center",
                          fontsize=7)  # fmt: skip
    ax_j.set_ylabel("J [s]")
    if np.all(history.best[np.isfinite(history.best)] > 0):
        ax_j.set_yscale("log")  # the mean starts orders of magnitude above the best
    ax_j.legend()
    ax_j.grid(True, alpha=0.3)
    ax_f.plot(generation, history.feasible, color="C2")
    ax_f.set_ylabel("feasible fraction")
    ax_f.set_ylim(0.0, 1.05)
    ax_f.set_xlabel("generation")
    ax_f.grid(True, alpha=0.3)
    fig.suptitle(f"{solution.task_name}: convergence ({history.evaluations} evaluations)")
    _layout(fig)
    return fig


def figure_summary(solution: Solution) -> Figure:
    """q, q̇ and τ of every joint on one page, for a report."""
    n_dof = len(solution.joint_names)
    fig, axes = _new_figure(n_dof, 3, (11.0, 1.6 + 1.6 * n_dof))
    for column, series in enumerate(("q", "qd", "tau")):
        _draw_series(axes[:, column], solution, series)
        axes[0, column].set_title(_LABELS[series])
    fig.suptitle(f"{solution.task_name}: T = {solution.T:.4g} s, J = {solution.J:.4g}, binding: {solution.binding}")
    _layout(fig, top=0.8, wspace=0.45)
    return fig


def figures(solution: Solution) -> dict[str, Figure]:
    """Every figure of a result, keyed by its file stem."""
    result: dict[str, Figure] = {series: figure_series(solution, series) for series in ("q", "qd", "qdd", "tau")}
    result["convergence"] = figure_convergence(solution)
    result["summary"] = figure_summary(solution)
    return result


def save_figure(fig: Figure, target: Path | IO[bytes], fmt: PlotFormat = "png") -> None:
    """Render ``fig`` to a file or a binary stream in ``fmt`` (120 dpi for PNG), not atomically: see `write_plots`."""
    fig.savefig(target, format=fmt, dpi=120)
