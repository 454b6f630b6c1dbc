"""The time-series figures (q, q̇, q̈, q⃛, τ per joint against their limits), the summary, the limit usage and the
search's convergence."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from trajplan.plan.solution import Solution
from trajplan.plots.style import (
    COLORS,
    FONT_SIZE,
    KIND_COLORS,
    LIMIT_MARGIN,
    LIMIT_STYLE,
    LOG_RATIO,
    REFERENCE_SPAN,
    REFERENCE_STYLE,
    SERIES_LABELS,
    SERIES_LIMITS,
    SERIES_SYMBOLS,
    figure_title,
    fit_label,
    page_figure,
    panel_width,
    text_width,
    with_style,
)
from trajplan.terms import LIMIT_KINDS, Series

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


def _caption(full_names: dict[str, str]) -> str:
    """A caption that spells out the abbreviated joint names, or nothing."""
    return "" if not full_names else "joints: " + "; ".join(f"{short} = {full}" for short, full in full_names.items())


def _joint_titles(solution: Solution, width: float, notes: list[str]) -> tuple[list[str], dict[str, str]]:
    """Each joint's panel title fitted to ``width`` pt beside its note (`_off_scale_notes`), and the full names of
    those abbreviated."""
    titles, full = [], {}
    for name, note in zip(solution.joint_names, notes):
        room = width - (text_width(note, NOTE_SIZE) + NOTE_GAP if note else 0.0)
        title, cut = fit_label(name, room, FONT_SIZE)
        titles.append(title)
        if cut:
            full[title] = name
    return titles, full


NOTE_SIZE = FONT_SIZE - 1  # pt, of a panel's note on the limits off scale


NOTE_GAP = 8.0  # pt between a panel's title (left) and its note (right)


def _unit(solution: Solution, series: Series, i: int) -> str:
    joint = solution.joint_units[i]
    if series == "tau":
        return "N·m" if joint == "rad" else "N"
    return {"q": joint, "qd": f"{joint}/s", "qdd": f"{joint}/s²", "qddd": f"{joint}/s³"}[series]


def limit_lines(solution: Solution, series: Series, i: int) -> tuple[float, float]:
    """The (lower, upper) limit of joint ``i`` on the panel of ``series`` (±inf: none)."""
    if series == "q":
        return float(solution.limits.lower[i]), float(solution.limits.upper[i])
    bound = float(getattr(solution.limits, SERIES_LIMITS[series])[i])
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


def _off_scale_notes(solution: Solution, series: Series) -> list[str]:
    """Each joint's note naming the limits of its ``series`` panel that are off scale (`shown_limits`), or ""."""
    values = getattr(solution.trajectory, series)
    notes = []
    for i in range(len(solution.joint_names)):
        off = shown_limits(values[:, i], limit_lines(solution, series, i))[1]
        notes.append(_off_scale_text(off, _unit(solution, series, i)) if off else "")
    return notes


def _draw_series(axes: np.ndarray, solution: Solution, series: Series, titles: list[str], notes: list[str]) -> None:
    """Draw ``series`` of every joint on ``axes`` (one per joint), its near limits dashed and the far ones named.

    A panel's note on its far limits is a title on its right, above the axes: no box on the curves. Both titles
    are placed at a fixed height (``y=1``): matplotlib would otherwise measure each axis's tick labels at every
    draw to lift them clear of an x axis on top, which these panels never have (a fifth of the figures' time).
    """
    t = solution.trajectory.t
    values = getattr(solution.trajectory, series)
    reference_T = _reference_time(solution)
    for i, ax in enumerate(axes):
        ax.plot(t, values[:, i], color=COLORS["motion"])
        unit = _unit(solution, series, i)
        drawn = shown_limits(values[:, i], limit_lines(solution, series, i))[0]
        for bound in drawn:
            ax.axhline(bound, **LIMIT_STYLE)
        if notes[i]:  # the axis stays on the motion: say where the limits are
            ax.set_title(notes[i], loc="right", y=1.0, fontsize=NOTE_SIZE, color=COLORS["limit"])
        if reference_T is not None:
            ax.axvline(reference_T, **REFERENCE_STYLE)
        ax.set_title(titles[i], y=1.0)
        ax.set_ylabel(f"{SERIES_SYMBOLS[series]} [{_scaled_unit(ax, unit)}]")
    axes[-1].set_xlim(0.0, max(t[-1], reference_T or 0.0))


def _scaled_unit(ax: Axes, unit: str) -> str:
    """``unit`` with the y axis's power of ten (×10⁻⁵ of a motion of ~10 µm), which then leaves the top of the axes.

    Above the panel the power would sit where the note on the far limits does; in the label it is read with the
    unit. The power is the one the axis's formatter chooses for its ticks, here as at the draw: the layout is
    fixed, so the ticks are the same.
    """
    formatter = ax.yaxis.get_major_formatter()
    formatter.set_locs(ax.yaxis.get_majorticklocs())
    power = formatter.get_offset()  # "1e−7" (the power alone: the style sets no offset); mathtext's tick labels
    if not power:  # would cost a parse each, so the power is spelt here, once
        return unit
    ax.yaxis.get_offset_text().set_visible(False)
    return rf"$\times10^{{{int(power.replace('−', '-').split('e')[1])}}}$ {unit}"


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
    labels = ["trajectory" if len(series) > 1 else SERIES_LABELS[series[0]]]
    if any(np.isfinite(limit_lines(solution, s, i)).any() for s in series for i in range(len(solution.joint_names))):
        handles.append(Line2D([], [], **LIMIT_STYLE))
        labels.append("limits")
    ref = solution.reference
    if ref is not None and ref.T is not None:
        handles.append(Line2D([], [], **REFERENCE_STYLE))
        off = "" if _reference_time(solution) is not None else ", off scale"
        labels.append(f"reference T = {ref.T:.4g} s ({ref.source}{off})")
    return handles, labels


PANEL_HEIGHT = 1.15  # in, of one joint's panel


@with_style
def figure_series(solution: Solution, series: Series) -> Figure:
    """One panel per joint of q, q̇, q̈, q⃛ or τ against time, with a legend; the near limits dashed."""
    n_dof = len(solution.joint_names)
    width = 7.0
    notes = _off_scale_notes(solution, series)
    titles, full = _joint_titles(solution, 72.0 * panel_width(width, 1), notes)
    fig, axes = page_figure(
        width,
        [PANEL_HEIGHT] * n_dof,
        1,
        figure_title(solution, f"joint {SERIES_LABELS[series]}"),
        _series_legend(solution, (series,)),
        xlabel="time [s]",
        caption=_caption(full),
    )
    _draw_series(axes[:, 0], solution, series, titles, notes)
    return fig


@with_style
def figure_summary(solution: Solution) -> Figure:
    """q, q̇ and τ of every joint on one page, for a report."""
    n_dof = len(solution.joint_names)
    width = 11.0
    columns: tuple[Series, ...] = ("q", "qd", "tau")
    notes = {series: _off_scale_notes(solution, series) for series in columns}
    titles, full = {}, {}
    for series in columns:  # a joint's title may be cut shorter in a column where a note takes room beside it
        titles[series], cut = _joint_titles(solution, 72.0 * panel_width(width, 3), notes[series])
        full.update(cut)
    fig, axes = page_figure(
        width,
        [PANEL_HEIGHT] * n_dof,
        3,
        figure_title(solution, "position, velocity, torque") + f"\nbinding: {solution.binding}",
        _series_legend(solution, columns),
        xlabel="time [s]",
        caption=_caption(full),
    )
    for column, series in enumerate(columns):
        _draw_series(axes[:, column], solution, series, titles[series], notes[series])
    return fig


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


@with_style
def figure_usage(solution: Solution) -> Figure:
    """One bar per joint and limit kind: the largest normalised use of the limit (1 = on it), binding ones hatched.

    A joint without a limit of some kind has no bar of that kind.
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    n_dof = len(solution.joint_names)
    kinds = [kind for kind in LIMIT_KINDS if _present(solution, kind).any()]
    width = max(6.0, 0.9 * n_dof + 2.0)
    slot = 72.0 * panel_width(width, 1) / n_dof - 6.0  # pt per joint, less a gap between neighbouring names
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
    fig, axes = page_figure(
        width, [2.6], 1, figure_title(solution, "limit usage"), (handles, labels), caption=_caption(full),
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


@with_style
def figure_convergence(solution: Solution) -> Figure:
    """Best and mean J per generation, the refinement's stages after them, the reference J, the feasible fraction.

    The J axis is logarithmic when its values span more than LOG_RATIO, linear otherwise; either way the final J
    has a labelled tick.
    """
    from matplotlib.lines import Line2D
    from matplotlib.ticker import LogLocator, MaxNLocator

    history = solution.history
    generation = np.arange(history.best.size)
    title = f"{solution.task_name}: convergence ({history.evaluations} evaluations), final J = {solution.J:.4g}"
    best_style, mean_style = {"color": COLORS["motion"]}, {"color": COLORS["mean"]}
    stage_style = {"color": COLORS["stage"], "marker": "o", "markersize": 3}
    # the legend above the panels, as on every page: inside, it would sit on the curves
    handles = [Line2D([], [], **best_style), Line2D([], [], **mean_style)]
    labels = ["best J", "mean J (feasible)"]
    if history.stages:
        handles.append(Line2D([], [], **stage_style))
        labels.append("refinement stages (knots)")
    ref = solution.reference
    if ref is not None and ref.J is not None:
        handles.append(Line2D([], [], **REFERENCE_STYLE))
        labels.append(f"reference J = {ref.J:.4g} ({ref.source})")
    fig, axes = page_figure(7.0, [2.9, 1.2], 1, title, (handles, labels), xlabel="generation", panel_titles=False)
    ax_j, ax_f = axes[:, 0]
    ax_j.plot(generation, history.best, **best_style, label=labels[0])  # the lines keep their legend labels
    ax_j.plot(generation, history.mean, **mean_style, label=labels[1])
    shown = [history.best, history.mean, [solution.J]]
    if history.stages:  # after the search, one point per refinement stage, labelled with its knots
        step = max(1, generation[-1] // 20)
        x = generation[-1] + step * np.arange(1, len(history.stages) + 1)
        J = [stage.J for stage in history.stages]
        ax_j.plot(x, J, **stage_style, label=labels[2])
        for x_k, J_k, stage in zip(x, J, history.stages):
            ax_j.annotate(str(stage.knots), (x_k, J_k), textcoords="offset points", xytext=(0, 5), ha="center",
                          fontsize=FONT_SIZE - 2)  # fmt: skip
        shown.append(J)
    if ref is not None and ref.J is not None:
        ax_j.axhline(ref.J, **REFERENCE_STYLE, label=labels[-1])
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
    ax_f.plot(generation, history.feasible, color=COLORS["feasible"])
    ax_f.set_ylabel("feasible fraction")
    ax_f.set_ylim(0.0, 1.05)
    return fig
