"""`Solution` → figures for a report: one panel per joint, SI units, limits dashed (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import matplotlib

matplotlib.use("Agg")  # files only, never a window: the tool runs in batch scripts and on servers

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from trajplan.solution import Solution  # noqa: E402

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


def _draw_series(axes: np.ndarray, solution: Solution, series: Series) -> None:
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
    fig, axes = plt.subplots(n_dof, 1, sharex=True, figsize=(7.0, 1.6 + 1.5 * n_dof), squeeze=False)
    _draw_series(axes[:, 0], solution, series)
    fig.suptitle(
        f"{solution.task_name}: joint {_LABELS[series]} (T = {solution.duration:.4g} s, J = {solution.value:.4g})"
    )
    _layout(fig)
    return fig


def figure_convergence(solution: Solution) -> Figure:
    """Best and mean J per generation, and the feasible fraction of the population."""
    history = solution.history
    generation = np.arange(history.best.size)
    fig, (ax_j, ax_f) = plt.subplots(2, 1, sharex=True, figsize=(7.0, 5.0))
    ax_j.plot(generation, history.best, label="best J")
    ax_j.plot(generation, history.mean, label="mean J (feasible)")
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
    fig, axes = plt.subplots(n_dof, 3, sharex=True, figsize=(11.0, 1.6 + 1.6 * n_dof), squeeze=False)
    for column, series in enumerate(("q", "qd", "tau")):
        _draw_series(axes[:, column], solution, series)
        axes[0, column].set_title(_LABELS[series])
    fig.suptitle(
        f"{solution.task_name}: T = {solution.duration:.4g} s, J = {solution.value:.4g}, binding: {solution.binding}"
    )
    _layout(fig, top=0.8, wspace=0.45)
    return fig


def figures(solution: Solution) -> dict[str, Figure]:
    """Every figure of a result, keyed by its file stem."""
    result: dict[str, Figure] = {series: figure_series(solution, series) for series in ("q", "qd", "qdd", "tau")}
    result["convergence"] = figure_convergence(solution)
    result["summary"] = figure_summary(solution)
    return result


def plot_solution(directory: Path, solution: Solution, fmt: PlotFormat = "png") -> list[Path]:
    """Write every figure into ``directory`` as ``<stem>.<fmt>``, each atomically; return the paths."""
    written = []
    for stem, fig in figures(solution).items():
        path = Path(directory) / f"{stem}.{fmt}"
        temporary = path.with_name(f".{path.name}.partial")
        try:
            fig.savefig(temporary, format=fmt, dpi=120)
            temporary.replace(path)
        finally:
            plt.close(fig)
            temporary.unlink(missing_ok=True)
        written.append(path)
    return written
