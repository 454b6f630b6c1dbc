"""The figures' common style: fonts, colours, the page layout of panels and legends, labels fitted to their width."""

from __future__ import annotations

import functools
import re
from collections.abc import Callable
from typing import TYPE_CHECKING, ParamSpec, TypeVar

import numpy as np

from trajplan.plan.solution import Solution
from trajplan.terms import DEFAULT_DPI, LIMIT_KINDS

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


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
    # tick labels carry their whole values: a "+1.571" above a panel would compete with its titles for the room
    "axes.formatter.useoffset": False,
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
    "obstacle": "0.6",  # fill; the outline is OBSTACLE_EDGE
    "via": "C2",  # the via points' markers and the poses at them
    "clearance": "C3",  # the closest approach to the obstacles
    "self-clearance": "C4",  # the closest approach between the robot's own bodies
}


LIMIT_STYLE = {"color": COLORS["limit"], "linestyle": "--", "linewidth": 1.0}


REFERENCE_STYLE = {"color": COLORS["reference"], "linestyle": ":", "linewidth": 1.2}


KIND_COLORS = dict(zip(LIMIT_KINDS, ("C0", "C1", "C2", "C4", "C3")))  # the usage figure's bars, one per kind


SERIES_LABELS = {"q": "position", "qd": "velocity", "qdd": "acceleration", "qddd": "jerk", "tau": "torque"}


SERIES_SYMBOLS = {"q": "$q$", "qd": r"$\dot{q}$", "qdd": r"$\ddot{q}$", "qddd": r"$\dddot{q}$", "tau": r"$\tau$"}


SERIES_LIMITS = {"qd": "velocity", "qdd": "acceleration", "qddd": "jerk", "tau": "effort"}


_ELLIPSIS = "…"


_P = ParamSpec("_P")


_R = TypeVar("_R")


def with_style(draw: Callable[_P, _R]) -> Callable[_P, _R]:
    """Run ``draw`` inside ``rc_context(STYLE)``."""

    @functools.wraps(draw)
    def styled(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        from matplotlib import rc_context

        with rc_context(STYLE):
            return draw(*args, **kwargs)

    return styled


def text_width(text: str, size: float) -> float:
    """Width of one line of ``text`` in points at font size ``size`` (pt), without a renderer."""
    from matplotlib.font_manager import FontProperties

    # The font is resolved from the rcParams in force (the family a user's style sets) and is part of the key, so
    # that a cached width is always the width in the font the figure will draw with.
    return _font_text_width(text, FontProperties(size=size))


@functools.lru_cache(maxsize=4096)
def _font_text_width(text: str, font: object) -> float:
    """Width (pt) of ``text`` in ``font`` (a FontProperties, hashed by its family, style, weight and size).

    fit_label, _truncate and the legend's columns measure the same joint names and notes again and again, in
    every figure of a set; each measurement lays the glyphs out anew.
    """
    from matplotlib.textpath import text_to_path

    return text_to_path.get_text_width_height_descent(text, font, ismath=False)[0]


def _truncate(text: str, width: float, size: float) -> str:
    """``text`` cut in its middle with an ellipsis to fit ``width`` pt (the ends of joint names differ most)."""
    for keep in range(len(text) - 1, 1, -1):
        head = (keep + 1) // 2
        short = text[:head] + _ELLIPSIS + text[len(text) - (keep - head) :]
        if text_width(short, size) <= width:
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
    if text_width(text, size) <= width:
        return text, False
    words = re.findall(r"[^_\-./ ]*[_\-./ ]?", text)[:-1] if max_lines > 1 else [text]
    lines: list[str] = []
    for word in words:
        if lines and text_width(lines[-1] + word, size) <= width:
            lines[-1] += word
        else:
            lines.append(word)
    if len(lines) > max_lines:
        lines = [*lines[: max_lines - 1], "".join(lines[max_lines - 1 :])]
    fitted = [line if text_width(line, size) <= width else _truncate(line, width, size) for line in lines]
    return "\n".join(line.strip() for line in fitted), fitted != lines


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
    entries = np.array([text_width(label, size) + 2.8 * size for label in labels])
    for n_columns in range(len(labels), 1, -1):
        columns = np.array_split(entries, n_columns)
        if sum(column.max() for column in columns) + (2.0 * (n_columns - 1) + 0.8) * size <= 72.0 * width:
            return n_columns
    return 1


def panel_width(width: float, n_columns: int) -> float:
    """Width (in) of one panel of a page ``width`` in wide with ``n_columns`` columns."""
    return (width - _LEFT - _RIGHT - (n_columns - 1) * _COLUMN_GAP) / n_columns


@functools.cache
def _in_view_locator() -> type:
    """The class of `_draw_in_view_ticks_only`'s locator (defined on first use: matplotlib is imported lazily)."""
    from matplotlib.ticker import Locator

    class InViewLocator(Locator):
        """The ticks of ``locator`` that lie within the axis's view interval, or all of them when fewer than two do.

        matplotlib draws only the ticks in the view, but it builds a Tick (two lines, a grid line and two texts) for
        every location its locator returns, and a linear locator returns one beyond each end: a third of the set's
        ticks, never drawn. The ticks drawn are the same: matplotlib keeps those within 1e-10 of the view, these
        are kept within 1e-6. Their labels are the same too: ScalarFormatter takes its offset and power from the
        ticks in the view only, and the decimals it needs for a grid of round steps do not depend on how many steps
        it is given, as long as there are two (below two it reads the view's ends instead: then all are kept).
        """

        def __init__(self, locator: Locator) -> None:
            self.locator = locator

        def set_axis(self, axis: object) -> None:
            super().set_axis(axis)
            self.locator.set_axis(axis)

        def set_params(self, **kwargs: object) -> None:
            self.locator.set_params(**kwargs)

        def __call__(self) -> np.ndarray:
            return self._in_view(self.locator(), *self.axis.get_view_interval())

        def tick_values(self, vmin: float, vmax: float) -> np.ndarray:
            return self._in_view(self.locator.tick_values(vmin, vmax), vmin, vmax)

        def nonsingular(self, v0: float, v1: float) -> tuple[float, float]:
            return self.locator.nonsingular(v0, v1)

        def view_limits(self, vmin: float, vmax: float) -> tuple[float, float]:
            return self.locator.view_limits(vmin, vmax)

        @staticmethod
        def _in_view(locs: object, vmin: float, vmax: float) -> np.ndarray:
            locs = np.asarray(locs)
            low, high = min(vmin, vmax), max(vmin, vmax)
            slack = 1e-6 * (high - low)
            inside = locs[(locs >= low - slack) & (locs <= high + slack)]
            return inside if inside.size >= 2 else locs

    return InViewLocator


def _draw_in_view_ticks_only(ax: Axes) -> None:
    """Make ``ax`` (2-D, linear) build only the ticks it draws, and skip placing its x label (see below).

    Both change no pixel; both save work that each draw repeats on every panel. A panel of these pages has no x
    label of its own (the page has one, `page_figure`'s ``xlabel``): fixed coordinates for the empty label spare
    matplotlib measuring the panel's x tick labels once more to place it. A scale set later (log) brings its
    own locator, and `set_xticks` a fixed one.
    """
    for axis in (ax.xaxis, ax.yaxis):
        locator = axis.get_major_locator()
        if not isinstance(locator, _in_view_locator()):  # shared axes share one locator: wrap it once
            axis.set_major_locator(_in_view_locator()(locator))
    ax.xaxis.set_label_coords(0.5, 0.0)


def page_figure(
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
            wspace=_COLUMN_GAP / panel_width(width, n_columns),
        ),
    )
    if projection is None:
        for ax in axes.flat:
            _draw_in_view_ticks_only(ax)
    fig.suptitle("\n".join(title_lines), y=1.0 - _PAD / height, va="top")
    if labels:
        anchor = (0.5, 1.0 - (_PAD + title_height) / height)
        fig.legend(handles, labels, loc="upper center", bbox_to_anchor=anchor, ncols=n_legend, borderaxespad=0.0)
    if xlabel:
        fig.text(0.5, (_PAD + caption_height) / height, xlabel, ha="center", va="bottom", fontsize=FONT_SIZE)
    if caption_lines:
        fig.text(0.5, _PAD / height, "\n".join(caption_lines), ha="center", va="bottom", fontsize=FONT_SIZE - 1)
    return fig, axes


def figure_title(solution: Solution, what: str) -> str:
    return f"{solution.task_name}: {what} (T = {solution.T:.4g} s, J = {solution.J:.4g})"
