"""`Solution` → figures for a report: one panel per joint, SI units, limits dashed, a legend on every figure.

Figures are plain `matplotlib.figure.Figure` objects, never pyplot's: no backend is chosen and no global figure
state is touched, so importing or calling this module changes nothing in a notebook or a GUI application that
uses matplotlib itself. A Figure renders to a file without a backend of its own (``savefig`` uses Agg, or the
vector backends for SVG and PDF). matplotlib is imported on first use: it costs ~0.3 s that commands which draw
nothing should not pay. The files are written by `trajplan.output.write_plots`, atomically.

Every figure is drawn and saved inside ``matplotlib.rc_context(STYLE)``: the one style of all figures lives in
`STYLE`, and the caller's rcParams are restored afterwards (matplotlib reads most parameters when an artist is
created and the SVG/PDF font settings when the file is written, so both steps need the context).
"""

from __future__ import annotations

import functools
import re
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING, Literal, ParamSpec, TypeVar

import numpy as np

from trajplan.dynamics import link_poses
from trajplan.errors import InputError
from trajplan.solution import LIMIT_KINDS, Solution, _rebuild_problem

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from trajplan.dynamics import RobotModel  # the model's own module is not on this module's map

Series = Literal["q", "qd", "qdd", "qddd", "tau"]
PlotFormat = Literal["png", "svg", "pdf"]

DEFAULT_DPI = 200  # px per inch of a PNG: sharp in print at a column's width, ~100 kB per figure
FONT_SIZE = 9.0  # pt, of labels and titles; tick labels and legends one point smaller
# A limit is drawn when it lies within this many spans of the curve's range beyond it, so a panel is at most
# 1 + 2 × LIMIT_MARGIN = 3 times as tall as the motion it shows; a farther limit is named "off scale" instead.
LIMIT_MARGIN = 1.0
REFERENCE_SPAN = 1.5  # the time axis stretches to a reference T up to this many times T, no farther
LOG_RATIO = 10.0  # the convergence plot uses a log axis when its values span more than this factor

# The one style of every figure (see the module docstring). ``svg.fonttype = "none"`` keeps text as <text>
# elements that can be edited and searched; ``pdf.fonttype = 42`` embeds TrueType fonts for the same reason.
STYLE: dict[str, object] = {
    "font.size": FONT_SIZE,
    "axes.titlesize": FONT_SIZE,
    "axes.labelsize": FONT_SIZE,
    "figure.titlesize": FONT_SIZE + 2,
    "figure.labelsize": FONT_SIZE,
    "xtick.labelsize": FONT_SIZE - 1,
    "ytick.labelsize": FONT_SIZE - 1,
    "legend.fontsize": FONT_SIZE - 1,
    "legend.frameon": False,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.titlelocation": "left",
    "lines.linewidth": 1.4,
    "svg.fonttype": "none",
    "pdf.fonttype": 42,
    "savefig.dpi": DEFAULT_DPI,
    "savefig.facecolor": "white",
}
COLORS = {
    "motion": "C0",
    "limit": "C3",
    "reference": "0.35",
    "stage": "C3",
    "mean": "C1",
    "feasible": "C2",
    "start": "0.2",  # the arm at t = 0; at t = T it has the motion's colour
    "tip": "C1",
}
LIMIT_STYLE = {"color": COLORS["limit"], "linestyle": "--", "linewidth": 1.0}
REFERENCE_STYLE = {"color": COLORS["reference"], "linestyle": ":", "linewidth": 1.2}
# A legend inside a panel keeps a white ground, so the curves behind it do not run through its text.
PANEL_LEGEND = {"loc": "best", "frameon": True, "facecolor": "white", "framealpha": 0.85, "edgecolor": "none"}
KIND_COLORS = dict(zip(LIMIT_KINDS, ("C0", "C1", "C2", "C4", "C3")))  # the usage figure's bars, one per kind

_LABELS = {"q": "position", "qd": "velocity", "qdd": "acceleration", "qddd": "jerk", "tau": "torque"}
_SYMBOLS = {"q": "$q$", "qd": r"$\dot{q}$", "qdd": r"$\ddot{q}$", "qddd": r"$\dddot{q}$", "tau": r"$\tau$"}
_LIMITS = {"qd": "velocity", "qdd": "acceleration", "qddd": "jerk", "tau": "effort"}
_ELLIPSIS = "…"

_P = ParamSpec("_P")
_R = TypeVar("_R")


def _styled(draw: Callable[_P, _R]) -> Callable[_P, _R]:
    """Run ``draw`` inside ``rc_context(STYLE)``."""

    @functools.wraps(draw)
    def styled(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        from matplotlib import rc_context

        with rc_context(STYLE):
            return draw(*args, **kwargs)

    return styled


# ------------------------------------------------------------------------------------------------------ text fitting


def _text_width(text: str, size: float) -> float:
    """Width of one line of ``text`` in points at font size ``size`` (pt), without a renderer."""
    from matplotlib.font_manager import FontProperties
    from matplotlib.textpath import text_to_path

    return text_to_path.get_text_width_height_descent(text, FontProperties(size=size), ismath=False)[0]


def _truncate(text: str, width: float, size: float) -> str:
    """``text`` cut in its middle with an ellipsis to fit ``width`` pt (the ends of joint names differ most)."""
    for keep in range(len(text) - 1, 1, -1):
        head = (keep + 1) // 2
        short = text[:head] + _ELLIPSIS + text[len(text) - (keep - head) :]
        if _text_width(short, size) <= width:
            return short
    return text[:1] + _ELLIPSIS


def fit_label(text: str, width: float, size: float, max_lines: int = 1) -> tuple[str, bool]:
    """Fit a label into ``width`` pt at font size ``size`` pt: as is, wrapped, or abbreviated.

    A label too wide is wrapped after its separators (``_ - . /`` and spaces) into at most ``max_lines`` lines;
    a line still too wide is cut in its middle with an ellipsis.

    Returns
    -------
    (str, bool)
        The label (lines joined by newlines) and whether it was abbreviated (its full text must then be given
        elsewhere: the figures print it in a caption).
    """
    if _text_width(text, size) <= width:
        return text, False
    words = re.findall(r"[^_\-./ ]*[_\-./ ]?", text)[:-1] if max_lines > 1 else [text]
    lines: list[str] = []
    for word in words:
        if lines and _text_width(lines[-1] + word, size) <= width:
            lines[-1] += word
        else:
            lines.append(word)
    if len(lines) > max_lines:
        lines = [*lines[: max_lines - 1], "".join(lines[max_lines - 1 :])]
    fitted = [line if _text_width(line, size) <= width else _truncate(line, width, size) for line in lines]
    return "\n".join(line.strip() for line in fitted), fitted != lines


def _caption(full_names: dict[str, str]) -> str:
    """A caption that spells out the abbreviated joint names, or nothing."""
    return "" if not full_names else "joints: " + "; ".join(f"{short} = {full}" for short, full in full_names.items())


def _joint_titles(solution: Solution, width: float) -> tuple[list[str], dict[str, str]]:
    """Each joint's panel title fitted to ``width`` pt, and the full names of those abbreviated."""
    titles, full = [], {}
    for name in solution.joint_names:
        title, cut = fit_label(name, width, FONT_SIZE)
        titles.append(title)
        if cut:
            full[title] = name
    return titles, full


# ------------------------------------------------------------------------------------------------------ time series


def _unit(solution: Solution, series: Series, i: int) -> str:
    joint = solution.joint_units[i]
    if series == "tau":
        return "N·m" if joint == "rad" else "N"
    return {"q": joint, "qd": f"{joint}/s", "qdd": f"{joint}/s²", "qddd": f"{joint}/s³"}[series]


def limit_lines(solution: Solution, series: Series, i: int) -> tuple[float, float]:
    """The (lower, upper) limit of joint ``i`` on the panel of ``series`` (±inf: none)."""
    if series == "q":
        return float(solution.limits.lower[i]), float(solution.limits.upper[i])
    bound = float(getattr(solution.limits, _LIMITS[series])[i])
    return -bound, bound


def shown_limits(values: np.ndarray, bounds: tuple[float, float]) -> tuple[list[float], list[float]]:
    """Split a panel's finite limits into those drawn and those off scale (see LIMIT_MARGIN).

    values: shape (n_t,), the curve. bounds: (lower, upper), ±inf where none. Returns (drawn, off scale).
    """
    low, high = float(np.min(values)), float(np.max(values))
    # A joint that barely moves still gets a readable panel: its span is at least 1 % of its magnitude.
    span = max(high - low, 0.01 * max(abs(low), abs(high)), 1e-9)
    finite = [bound for bound in bounds if np.isfinite(bound)]
    near = [low - LIMIT_MARGIN * span <= bound <= high + LIMIT_MARGIN * span for bound in finite]
    if bounds[0] == -bounds[1] and any(near):  # a ±limit band reads as one: both lines or neither
        near = [True] * len(finite)
    return [b for b, n in zip(finite, near) if n], [b for b, n in zip(finite, near) if not n]


def _off_scale_text(off: list[float], unit: str) -> str:
    if len(off) == 2 and off[0] == -off[1]:
        return f"limits ±{off[1]:.3g} {unit} off scale"
    shown = ", ".join(f"{bound:.3g}" for bound in off)
    return f"limit{'s' if len(off) > 1 else ''} {shown} {unit} off scale"


def _draw_series(axes: np.ndarray, solution: Solution, series: Series, titles: list[str]) -> None:
    """Draw ``series`` of every joint on ``axes`` (one per joint), its near limits dashed and the far ones named."""
    from matplotlib.lines import Line2D

    t = solution.trajectory.t
    values = getattr(solution.trajectory, series)
    reference_T = _reference_time(solution)
    for i, ax in enumerate(axes):
        ax.plot(t, values[:, i], color=COLORS["motion"])
        unit = _unit(solution, series, i)
        drawn, off = shown_limits(values[:, i], limit_lines(solution, series, i))
        for bound in drawn:
            ax.axhline(bound, **LIMIT_STYLE)
        if off:  # the axis stays on the motion: say where the limits are
            handle = Line2D([], [], **LIMIT_STYLE)  # not on the axes: a legend's sample only
            ax.legend([handle], [_off_scale_text(off, unit)], handlelength=1.5, **PANEL_LEGEND)
        if reference_T is not None:
            ax.axvline(reference_T, **REFERENCE_STYLE)
        ax.set_title(titles[i])
        ax.set_ylabel(f"{_SYMBOLS[series]} [{unit}]")
        ax.yaxis.set_offset_position("right")  # a "×10⁻⁵" or "+1.57" stays clear of the title on the left
    axes[-1].set_xlim(0.0, max(t[-1], reference_T or 0.0))


def _reference_time(solution: Solution) -> float | None:
    """The reference's T if the time axis shows it: up to REFERENCE_SPAN × T, else None (the legend says so)."""
    ref = solution.reference
    if ref is None or ref.T is None or ref.T > REFERENCE_SPAN * solution.T:
        return None
    return ref.T


def _series_legend(solution: Solution, series: tuple[Series, ...]) -> tuple[list, list[str]]:
    """The legend of a time-series figure: the motion, the limits, the reference's T when the task gives one."""
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=COLORS["motion"])]
    labels = ["trajectory" if len(series) > 1 else _LABELS[series[0]]]
    if any(np.isfinite(limit_lines(solution, s, i)).any() for s in series for i in range(len(solution.joint_names))):
        handles.append(Line2D([], [], **LIMIT_STYLE))
        labels.append("limits")
    ref = solution.reference
    if ref is not None and ref.T is not None:
        handles.append(Line2D([], [], **REFERENCE_STYLE))
        off = "" if _reference_time(solution) is not None else ", off scale"
        labels.append(f"reference T = {ref.T:.4g} s ({ref.source}{off})")
    return handles, labels


# ------------------------------------------------------------------------------------------------------ page layout
# Margins in inches, from the text they hold: matplotlib's tight and constrained layouts measure every text by
# rendering it, which doubles the time to save a figure. The y-axis margin holds tick labels of up to 8
# characters and the axis label; longer texts (titles, captions, legends, names) are wrapped or abbreviated to fit.

_LINE = 1.3 / 72  # in per pt of font size: the height of a line of text
_PAD = 0.08  # in, at the figure's edges
_LEFT = 0.95  # in: y tick labels and the y label
_RIGHT = 0.2  # in
_COLUMN_GAP = 0.95  # in between columns: the next column's y tick labels and label


def _wrap(text: str, width: float, size: float) -> list[str]:
    """``text`` wrapped into lines of at most ``width`` in at font size ``size`` pt (DejaVu's widest average)."""
    import textwrap

    chars = max(20, int(72.0 * width / (0.62 * size)))
    return [line for paragraph in text.split("\n") for line in textwrap.wrap(paragraph, chars)]


def _legend_columns(labels: list[str], width: float) -> int:
    """The most columns in which a legend of ``labels`` fits into ``width`` in.

    matplotlib's defaults, in font sizes: a handle of 2 and a gap of 0.8 before each text, 2 between columns,
    0.4 of padding on each side; entries fill the columns in order, the first columns taking one more.
    """
    size = FONT_SIZE - 1
    entries = np.array([_text_width(label, size) + 2.8 * size for label in labels])
    for n_columns in range(len(labels), 1, -1):
        columns = np.array_split(entries, n_columns)
        if sum(column.max() for column in columns) + (2.0 * (n_columns - 1) + 0.8) * size <= 72.0 * width:
            return n_columns
    return 1


def _panel_width(width: float, n_columns: int) -> float:
    """Width (in) of one panel of a page ``width`` in wide with ``n_columns`` columns."""
    return (width - _LEFT - _RIGHT - (n_columns - 1) * _COLUMN_GAP) / n_columns


def _page(
    width: float,
    heights: list[float],
    n_columns: int,
    title: str,
    legend: tuple[list, list[str]],
    xlabel: str = "",
    caption: str = "",
    panel_titles: bool = True,
    tick_lines: int = 1,
    sharex: bool = True,
    projection: str | None = None,
) -> tuple[Figure, np.ndarray]:
    """A detached Figure (no pyplot) laid out from its texts, and its axes, shape (len(heights), n_columns).

    Parameters
    ----------
    width : float
        in. The height follows from the rest.
    heights : list of float
        in, of each row of panels.
    title, legend, xlabel, caption
        The figure's title (wrapped), its legend (handles, labels) below the title, the x label below the
        bottom row and a caption below that (wrapped; e.g. the full joint names).
    panel_titles : bool
        Leave room above each panel for a one-line title.
    tick_lines : int
        Lines of the bottom row's x tick labels.
    projection : str, optional
        matplotlib's projection of every panel (``"3d"`` for `figure_arm`'s view of a spatial arm).
    """
    from matplotlib.figure import Figure

    title_lines = _wrap(title, width - 2 * _PAD, FONT_SIZE + 2)
    caption_lines = _wrap(caption, width - 2 * _PAD, FONT_SIZE - 1) if caption else []
    handles, labels = legend
    n_legend = _legend_columns(labels, width - 2 * _PAD) if labels else 1
    title_height = len(title_lines) * (FONT_SIZE + 2) * _LINE
    legend_height = -(-len(labels) // n_legend) * (FONT_SIZE - 1) * 1.55 / 72 + 0.05
    row_title = FONT_SIZE * _LINE + 0.06 if panel_titles else 0.08
    top = _PAD + title_height + legend_height + row_title
    caption_height = len(caption_lines) * (FONT_SIZE - 1) * _LINE
    bottom = _PAD + tick_lines * (FONT_SIZE - 1) * _LINE + 0.1 + (FONT_SIZE * _LINE if xlabel else 0.0) + caption_height
    gap = row_title + 0.06 if panel_titles else 0.12
    n_rows = len(heights)
    height = top + bottom + sum(heights) + (n_rows - 1) * gap
    fig = Figure(figsize=(width, height))
    axes = fig.subplots(
        n_rows,
        n_columns,
        sharex=sharex,
        squeeze=False,
        subplot_kw=dict(projection=projection),
        gridspec_kw=dict(
            height_ratios=heights,
            left=_LEFT / width,
            right=1.0 - _RIGHT / width,
            top=1.0 - top / height,
            bottom=bottom / height,
            hspace=gap / (sum(heights) / n_rows),
            wspace=_COLUMN_GAP / _panel_width(width, n_columns),
        ),
    )
    fig.suptitle("\n".join(title_lines), y=1.0 - _PAD / height, va="top")
    if labels:
        anchor = (0.5, 1.0 - (_PAD + title_height) / height)
        fig.legend(handles, labels, loc="upper center", bbox_to_anchor=anchor, ncols=n_legend, borderaxespad=0.0)
    if xlabel:
        fig.text(0.5, (_PAD + caption_height) / height, xlabel, ha="center", va="bottom", fontsize=FONT_SIZE)
    if caption_lines:
        fig.text(0.5, _PAD / height, "\n".join(caption_lines), ha="center", va="bottom", fontsize=FONT_SIZE - 1)
    return fig, axes


def _title(solution: Solution, what: str) -> str:
    return f"{solution.task_name}: {what} (T = {solution.T:.4g} s, J = {solution.J:.4g})"


PANEL_HEIGHT = 1.15  # in, of one joint's panel


@_styled
def figure_series(solution: Solution, series: Series) -> Figure:
    """One panel per joint of q, q̇, q̈, q⃛ or τ against time, with a legend; the near limits dashed."""
    n_dof = len(solution.joint_names)
    width = 7.0
    titles, full = _joint_titles(solution, 72.0 * _panel_width(width, 1))
    fig, axes = _page(
        width,
        [PANEL_HEIGHT] * n_dof,
        1,
        _title(solution, f"joint {_LABELS[series]}"),
        _series_legend(solution, (series,)),
        xlabel="time [s]",
        caption=_caption(full),
    )
    _draw_series(axes[:, 0], solution, series, titles)
    return fig


@_styled
def figure_summary(solution: Solution) -> Figure:
    """q, q̇ and τ of every joint on one page, for a report."""
    n_dof = len(solution.joint_names)
    width = 11.0
    columns: tuple[Series, ...] = ("q", "qd", "tau")
    titles, full = _joint_titles(solution, 72.0 * _panel_width(width, 3))
    fig, axes = _page(
        width,
        [PANEL_HEIGHT] * n_dof,
        3,
        _title(solution, "position, velocity, torque") + f"\nbinding: {solution.binding}",
        _series_legend(solution, columns),
        xlabel="time [s]",
        caption=_caption(full),
    )
    for column, series in enumerate(columns):
        _draw_series(axes[:, column], solution, series, titles)
    return fig


# ------------------------------------------------------------------------------------------------------ limit usage


def binding_pairs(solution: Solution) -> set[tuple[str, str]]:
    """The (kind, joint name) pairs that ``solution.binding`` names (`trajplan.solver.binding_limit`'s format)."""
    named = set(solution.binding.split(", "))
    return {
        (kind, name) for kind in LIMIT_KINDS for name in solution.joint_names if f"{kind} of joint '{name}'" in named
    }


def _present(solution: Solution, kind: str) -> np.ndarray:
    """Which joints have a limit of ``kind``, shape (n_dof,)."""
    limits = solution.limits
    if kind == "position":
        return np.isfinite(limits.lower) | np.isfinite(limits.upper)
    return np.isfinite(getattr(limits, kind))


@_styled
def figure_usage(solution: Solution) -> Figure:
    """One bar per joint and limit kind: the largest normalised use of the limit (1 = on it), binding ones hatched.

    A joint without a limit of some kind has no bar of that kind.
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    n_dof = len(solution.joint_names)
    kinds = [kind for kind in LIMIT_KINDS if _present(solution, kind).any()]
    width = max(6.0, 0.9 * n_dof + 2.0)
    slot = 72.0 * _panel_width(width, 1) / n_dof - 6.0  # pt per joint, less a gap between neighbouring names
    names, full = [], {}
    for name in solution.joint_names:
        label, cut = fit_label(name, slot, FONT_SIZE - 1, max_lines=2)
        names.append(label)
        if cut:
            full[label] = name
    handles = [Patch(color=KIND_COLORS[kind]) for kind in kinds]
    handles += [Patch(facecolor="white", edgecolor="black", hatch="////"), Line2D([], [], **LIMIT_STYLE)]
    labels = [*kinds, "binding", "limit (use = 1)"]
    tick_lines = max(label.count("\n") + 1 for label in names)
    fig, axes = _page(
        width, [2.6], 1, _title(solution, "limit usage"), (handles, labels), caption=_caption(full),
        panel_titles=False, tick_lines=tick_lines, sharex=False,
    )  # fmt: skip
    ax = axes[0, 0]
    bound = binding_pairs(solution)
    bar = 0.8 / max(len(kinds), 1)
    for k, kind in enumerate(kinds):
        joints = np.flatnonzero(_present(solution, kind))
        use = getattr(solution.usage, kind)[joints]
        x = joints - 0.4 + bar * (k + 0.5)
        binding = np.array([(kind, solution.joint_names[i]) in bound for i in joints], dtype=bool)
        ax.bar(x[~binding], use[~binding], bar, color=KIND_COLORS[kind], label=kind)
        if binding.any():  # on the limit: hatched and outlined, so that it reads in grey print as well
            ax.bar(x[binding], use[binding], bar, color=KIND_COLORS[kind], edgecolor="black", hatch="////")
    ax.axhline(1.0, **LIMIT_STYLE)
    highest = max((float(np.max(getattr(solution.usage, kind))) for kind in kinds), default=0.0)
    ax.set_ylim(0.0, max(1.1, 1.05 * highest))
    ax.set_ylabel("use of the limit")
    ax.set_xticks(np.arange(n_dof), names)
    ax.set_xlim(-0.6, n_dof - 0.4)
    ax.grid(False, axis="x")
    return fig


# ------------------------------------------------------------------------------------------------------ convergence


def criterion_ticks(
    locations: np.ndarray, final: float, low: float, high: float, log: bool, clearance: float
) -> tuple[list[float], list[str]]:
    """The J axis's ticks: ``locations`` within [low, high] but those within ``clearance`` of ``final``, then
    ``final`` itself, labelled with 4 significant digits (as in the titles).

    ``clearance`` is a fraction of the axis length, measured on the log scale when ``log``.
    """
    scale = np.log10 if log else (lambda v: v)
    length = scale(high) - scale(low)
    ticks = [
        float(v)
        for v in locations
        if low <= v <= high and abs(scale(v) - scale(final)) > clearance * length and (v > 0 or not log)
    ]
    ticks = sorted([*ticks, final])
    return ticks, [f"{v:.4g}" for v in ticks]


@_styled
def figure_convergence(solution: Solution) -> Figure:
    """Best and mean J per generation, the refinement's stages after them, the reference J, the feasible fraction.

    The J axis is logarithmic when its values span more than LOG_RATIO, linear otherwise; either way the final J
    has a labelled tick.
    """
    from matplotlib.ticker import LogLocator, MaxNLocator

    history = solution.history
    generation = np.arange(history.best.size)
    title = f"{solution.task_name}: convergence ({history.evaluations} evaluations), final J = {solution.J:.4g}"
    fig, axes = _page(7.0, [2.9, 1.2], 1, title, ([], []), xlabel="generation", panel_titles=False)
    ax_j, ax_f = axes[:, 0]
    ax_j.plot(generation, history.best, color=COLORS["motion"], label="best J")
    ax_j.plot(generation, history.mean, color=COLORS["mean"], label="mean J (feasible)")
    shown = [history.best, history.mean, [solution.J]]
    if history.stages:  # after the search, one point per refinement stage, labelled with its knots
        step = max(1, generation[-1] // 20)
        x = generation[-1] + step * np.arange(1, len(history.stages) + 1)
        J = [stage.J for stage in history.stages]
        ax_j.plot(x, J, "o-", color=COLORS["stage"], markersize=3, label="refinement stages (knots)")
        for x_k, J_k, stage in zip(x, J, history.stages):
            ax_j.annotate(str(stage.knots), (x_k, J_k), textcoords="offset points", xytext=(0, 5), ha="center",
                          fontsize=FONT_SIZE - 2)  # fmt: skip
        shown.append(J)
    ref = solution.reference
    if ref is not None and ref.J is not None:
        ax_j.axhline(ref.J, **REFERENCE_STYLE, label=f"reference J = {ref.J:.4g} ({ref.source})")
        shown.append([ref.J])
    values = np.concatenate([np.ravel(v) for v in shown])
    values = values[np.isfinite(values)]
    low, high = float(values.min()), float(values.max())
    log = low > 0 and high / low > LOG_RATIO
    if log:  # ticks at 1, 2, 5 × 10^k: a decade's ticks alone leave one or two on a short axis
        ax_j.set_yscale("log")
        low, high = low / 1.15, high * 1.15
        locations = LogLocator(subs=(1.0, 2.0, 5.0)).tick_values(low, high)
    else:
        pad = 0.08 * (high - low) or 0.05 * abs(high) or 1.0
        low, high = low - pad, high + pad
        locations = MaxNLocator(nbins=6).tick_values(low, high)
    ax_j.set_ylim(low, high)
    # The J axis is ~2.9 in tall: 0.06 of it (~12 pt) keeps neighbouring tick labels (8 pt) apart.
    ticks, labels = criterion_ticks(locations, solution.J, low, high, log, clearance=0.06)
    ax_j.set_yticks(ticks, labels)
    ax_j.minorticks_off()
    ax_j.set_ylabel("J [s]")
    ax_j.legend(**PANEL_LEGEND)
    ax_f.plot(generation, history.feasible, color=COLORS["feasible"])
    ax_f.set_ylabel("feasible fraction")
    ax_f.set_ylim(0.0, 1.05)
    return fig


# ------------------------------------------------------------------------------------------------------ arm view

PLANAR_TOLERANCE = 1e-9  # m (and rad, for the axes' directions): a motion this close to one plane is drawn in it
ARM_WIDTH = 6.0  # in, of the arm figure
ARM_HEIGHTS = (2.4, 5.0)  # in, the smallest and largest height of a planar arm's panel
SPATIAL_HEIGHT = 4.6  # in, of a 3-D panel
SPATIAL_ZOOM = 0.9  # of the 3-D box within its panel (matplotlib's default: 1)
_AXIS_NAMES = ("x", "y", "z")


@dataclass(frozen=True, eq=False)
class ArmView:
    """How `figure_arm` maps points of the root link's frame onto its axes.

    ``basis`` has shape (2, 3) for a planar motion (orthonormal rows spanning the plane of the motion, whose normal
    is ``normal``) or (3, 3) (the identity: a 3-D axes). Axes coordinates are ``points @ basis.T`` (`project`).
    """

    basis: np.ndarray
    normal: np.ndarray | None  # (3,), unit; None for a spatial motion
    labels: tuple[str, ...]  # one per axis, e.g. "x [m]"

    @property
    def planar(self) -> bool:
        return self.normal is not None


def project(view: ArmView, points: np.ndarray) -> np.ndarray:
    """Map points of the root link's frame, shape (..., 3) in m, to the view's axes coordinates, (..., 2 or 3)."""
    return np.asarray(points, dtype=float) @ view.basis.T


@dataclass(frozen=True, eq=False)
class ArmLayer:
    """Something more to draw on `figure_arm`'s axes after the arm (obstacles, via points, a workpiece).

    ``draw(ax, view)`` draws in the view's coordinates (`project` maps root-frame points there); ``label`` and
    ``legend`` (`Line2D` keywords of the legend's sample) give its legend entry; an empty label gives none.
    """

    draw: Callable[[Axes, ArmView], None]
    label: str = ""
    legend: dict[str, object] = field(default_factory=dict)


def arm_points(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """The arm as a polyline: the root, every joint frame's origin, the tip, in the root link's frame.

    q: shape (..., n_dof), rad or m. Returns shape (..., n_dof + 2, 3), m (`trajplan.dynamics.link_poses`, with the
    tip link's frame at ``robot.tip_offset`` from the last body's).
    """
    poses = link_poses(robot, q)
    tip = poses[..., -1, :, :] @ robot.tip_offset
    root = np.zeros((*poses.shape[:-3], 1, 3))
    return np.concatenate([root, poses[..., :3, 3], tip[..., None, :3, 3]], axis=-2)


def _axis_label(direction: np.ndarray) -> str:
    """``x``, ``-z``, … when ``direction`` (unit, (3,)) is one of the root frame's axes, else its components."""
    k = int(np.argmax(np.abs(direction)))
    if abs(abs(direction[k]) - 1.0) <= PLANAR_TOLERANCE:
        return ("-" if direction[k] < 0 else "") + _AXIS_NAMES[k]
    return "(" + ", ".join(f"{c:.2f}" for c in direction) + ")"


def arm_view(robot: RobotModel, q: np.ndarray) -> ArmView:
    """The view of a motion: the plane of the motion when there is one, else 3-D.

    The motion is planar when, at every sample, every revolute joint's axis is parallel to one direction n, every
    prismatic joint's axis is perpendicular to it, and every joint frame's origin and the tip lie in one plane
    normal to n, all within PLANAR_TOLERANCE. The plane's 2-D coordinates are two of the root frame's axes when n
    is the third (x–y for n = ±z, x–z for n = ±y, y–z for n = ±x), else the root's z (or y) projected on the plane
    and its perpendicular.

    q: shape (n_t, n_dof), rad or m, the samples checked.
    """
    poses = link_poses(robot, q)  # (n_t, n_dof, 4, 4)
    axes = np.einsum("tiab,ib->tia", poses[..., :3, :3], robot.axes)  # each joint's axis in the root frame
    revolute = np.array([kind != "prismatic" for kind in robot.joint_types])
    points = arm_points(robot, q)[:, 1:].reshape(-1, 3)  # the root need not lie in the plane: it does not move
    if revolute.any():
        normal = axes[0, int(np.argmax(revolute))]
    else:  # the plane through the points: the direction in which they spread least
        normal = np.linalg.svd(points - points.mean(axis=0), full_matrices=False)[2][-1]
    parallel = np.linalg.norm(np.cross(axes[:, revolute], normal), axis=-1)
    across = np.abs(axes[:, ~revolute] @ normal)
    off = (parallel.max(initial=0.0), across.max(initial=0.0), np.ptp(points @ normal))
    if max(off) > PLANAR_TOLERANCE:
        return ArmView(basis=np.eye(3), normal=None, labels=tuple(f"{a} [m]" for a in _AXIS_NAMES))
    k = int(np.argmax(np.abs(normal)))
    if abs(abs(normal[k]) - 1.0) <= PLANAR_TOLERANCE:  # the plane of two of the root's axes, in their order
        basis = np.delete(np.eye(3), k, axis=0)
    else:
        up = np.eye(3)[2] if abs(normal[2]) < 1.0 - 1e-6 else np.eye(3)[1]
        second = up - (up @ normal) * normal
        second /= np.linalg.norm(second)
        first = np.cross(second, normal)
        basis = np.array([first, second])
    return ArmView(basis=basis, normal=normal, labels=tuple(f"{_axis_label(row)} [m]" for row in basis))


def _frame_samples(t: np.ndarray, n_frames: int) -> np.ndarray:
    """Indices of the stored samples nearest to ``n_frames`` evenly spaced times from t[0] to t[-1], both ends in."""
    times = np.linspace(t[0], t[-1], n_frames)
    return np.abs(t[:, None] - times[None, :]).argmin(axis=0)


def _arm_robot(solution: Solution) -> RobotModel:
    """The robot the solve used, or the one the stored task names (as `Solution.sample` rebuilds it)."""
    problem = solution.problem if solution.problem is not None else _rebuild_problem(solution)
    return problem.robot


@_styled
def figure_arm(
    solution: Solution,
    robot: RobotModel | None = None,
    n_frames: int = 12,
    layers: Sequence[ArmLayer] = (),
) -> Figure:
    """A stroboscopic view of the arm along its motion (as Bendali 2012, figures 4.11, 4.22 and 4.26).

    The arm is drawn as a polyline, root → joint frames → tip (`arm_points`), at ``n_frames`` stored samples
    evenly spaced in time, earlier ones lighter, the first and last emphasised; the tip's path is drawn through
    every stored sample. A planar motion is drawn in its plane, otherwise in a 3-D projection (`arm_view`); the
    scale is the same on every axis.

    Parameters
    ----------
    solution : Solution
    robot : RobotModel, optional
        The arm; by default the solve's (``solution.problem``), else loaded again from the stored task.
    n_frames : int
        Poses drawn, at least 2 (the start and the goal).
    layers : sequence of ArmLayer
        Drawn after the arm, e.g. obstacles and via points.

    Raises
    ------
    ValueError
        ``n_frames`` below 2, or a robot with another number of joints than the solution.
    TaskError, RobotError
        The robot had to be rebuilt and its task or URDF no longer reads.
    """
    from matplotlib.lines import Line2D

    if n_frames < 2:
        raise ValueError(f"figure_arm: n_frames: expected at least 2, got {n_frames}")
    robot = _arm_robot(solution) if robot is None else robot
    q = solution.trajectory.q
    if robot.n_dof != q.shape[-1]:
        raise ValueError(f"figure_arm: expected a robot with {q.shape[-1]} joints, got {robot.n_dof}")
    view = arm_view(robot, q)
    shown = project(view, arm_points(robot, q))  # (n_t, n_dof + 2, 2 or 3)
    frames = _frame_samples(solution.trajectory.t, n_frames)
    step = solution.T / (n_frames - 1)
    start_style = {"color": COLORS["start"], "linewidth": 2.0, "marker": "o", "markersize": 3.5}
    goal_style = {"color": COLORS["motion"], "linewidth": 2.2, "marker": "o", "markersize": 3.5}
    middle_style = {"color": COLORS["motion"], "linewidth": 1.0, "marker": "o", "markersize": 2.0}
    tip_style = {"color": COLORS["tip"], "linewidth": 1.2}
    handles = [Line2D([], [], **start_style), Line2D([], [], **goal_style)]
    labels = ["start (t = 0)", f"goal (t = T = {solution.T:.4g} s)"]
    if n_frames > 2:
        handles.append(Line2D([], [], **middle_style, alpha=0.5))
        labels.append(f"every {step:.3g} s (later: darker)")
    handles.append(Line2D([], [], **tip_style))
    labels.append("tip path")
    for layer in layers:
        if layer.label:
            handles.append(Line2D([], [], **layer.legend))
            labels.append(layer.label)
    span = shown.reshape(-1, shown.shape[-1])
    low, high = span.min(axis=0), span.max(axis=0)
    pad = 0.05 * max(float(np.max(high - low)), 1e-3)  # m: the arm clear of the frame
    low, high = low - pad, high + pad
    if view.planar:
        panel = _panel_width(ARM_WIDTH, 1)
        height = float(np.clip(panel * (high[1] - low[1]) / (high[0] - low[0]), *ARM_HEIGHTS))
    else:
        height = SPATIAL_HEIGHT
    fig, axes = _page(
        ARM_WIDTH, [height], 1, _title(solution, "arm motion"), (handles, labels),
        xlabel=view.labels[0] if view.planar else "", panel_titles=False, sharex=False,
        projection=None if view.planar else "3d",
    )  # fmt: skip
    ax = axes[0, 0]
    for n, k in enumerate(frames):
        style = start_style if n == 0 else goal_style if n == n_frames - 1 else middle_style
        # later poses darker: from 0.15 to 0.6 of the colour between the two emphasised ends
        alpha = 1.0 if n in (0, n_frames - 1) else 0.15 + 0.45 * n / (n_frames - 1)
        ax.plot(*shown[k].T, **style, alpha=alpha, gid=f"arm-pose-{n}", zorder=2 + n / n_frames)
    ax.plot(*shown[:, -1].T, **tip_style, gid="tip-path", zorder=4)
    ax.plot(*shown[0, :1].T, "s", color="black", markersize=5, gid="root", zorder=5)
    if view.planar:
        # The padded extent as data limits, autoscaled: fixed limits with an equal aspect on "datalim" make
        # matplotlib log "Ignoring fixed y limits…" to stderr, in the middle of a command's output.
        ax.update_datalim(np.array([low[:2], high[:2]]))
        ax.margins(0.0)
        ax.autoscale_view()
        ax.set_aspect("equal", adjustable="datalim")  # the panel keeps its box; the longer axis takes the slack
        ax.set_ylabel(view.labels[1])  # the x label is the page's, below the panel
    else:
        ax.set_xlim(low[0], high[0])
        ax.set_ylim(low[1], high[1])
        ax.set_zlim(low[2], high[2])
        # equal scale: the box is as long as the data on each axis; zoomed out so that the z label, drawn beyond
        # the box's right, stays on the page
        ax.set_box_aspect(tuple(high - low), zoom=SPATIAL_ZOOM)
        for name, label in zip("xyz", view.labels):
            getattr(ax, f"set_{name}label")(label)
    for layer in layers:
        layer.draw(ax, view)
    return fig


# ------------------------------------------------------------------------------------------------------ the set


def figures(solution: Solution, robot: RobotModel | None = None, arm: bool = True) -> dict[str, Figure]:
    """Every figure of a result, keyed by its file stem: q, qd, qdd, qddd, tau, usage, convergence, summary, arm.

    ``robot`` and ``arm``: the arm view's robot (`figure_arm`), and whether to draw it (a solution made by hand,
    with no task or robot to rebuild, has none). Drawing and saving the arm view adds 3-7 % to the
    set's time (examples 3 and 5 of the thesis, PNG and SVG).

    A result whose robot cannot be rebuilt any more (its task or URDF moved or changed) still gets every other
    figure: the arm view is left out with a `UserWarning` naming the reason, which the commands print.
    """
    result: dict[str, Figure] = {s: figure_series(solution, s) for s in ("q", "qd", "qdd", "qddd", "tau")}
    result["usage"] = figure_usage(solution)
    result["convergence"] = figure_convergence(solution)
    result["summary"] = figure_summary(solution)
    if arm:
        try:
            result["arm"] = figure_arm(solution, robot)
        except InputError as err:  # the time series need no robot; only the arm view does
            warnings.warn(f"no arm view: {err}", UserWarning, stacklevel=2)
    return result


@_styled
def save_figure(fig: Figure, target: Path | IO[bytes], fmt: PlotFormat = "png", dpi: int = DEFAULT_DPI) -> None:
    """Render ``fig`` to a file or a binary stream in ``fmt`` (``dpi`` px per inch for PNG; SVG keeps its text as
    text), not atomically: see `write_plots`."""
    fig.savefig(target, format=fmt, dpi=dpi)
