"""The series, usage and convergence figures: what they draw (data, limits, legends, ticks).

The solutions here are made by hand from a quintic rest-to-rest motion (`data.plots.synthetic_solution`), so each
test sets exactly the limits, names and history it checks. An end-to-end solve and its figures are checked in
tests/feature/test_cli.py.
"""

from __future__ import annotations

import re
from dataclasses import replace

import numpy as np
import pytest
from data.plots import PANDA_NAMES, overlapping, synthetic_solution, text_boxes
from matplotlib.patches import Rectangle

from trajplan.plan.solution import Solution
from trajplan.plots.series import criterion_ticks, figure_convergence, figure_series, figure_usage, shown_limits
from trajplan.problem.spec import Reference
from trajplan.terms import LIMIT_KINDS

# ------------------------------------------------------------------------------------------------------ legends


def test_series_legend_names_the_limits_and_the_reference() -> None:
    reference = Reference(source="Bendali 2012, figure 4.6", T=0.9, J=0.62)
    fig = figure_series(synthetic_solution(reference=reference), "qd")
    (legend,) = fig.legends
    labels = [t.get_text() for t in legend.get_texts()]
    assert labels == ["velocity", "limits", "reference T = 0.9 s (Bendali 2012, figure 4.6)"]
    # the reference T is drawn on every panel, and the time axis reaches it
    for ax in fig.axes:
        assert any(line.get_xdata()[0] == 0.9 and line.get_linestyle() == ":" for line in ax.lines)
        assert ax.get_xlim()[1] == pytest.approx(0.9, rel=0, abs=1e-12)
    # without a reference there is no such entry
    labels = [t.get_text() for t in figure_series(synthetic_solution(), "qd").legends[0].get_texts()]
    assert labels == ["velocity", "limits"]


def test_a_far_reference_time_is_named_off_scale_and_stretches_nothing() -> None:
    fig = figure_series(synthetic_solution(reference=Reference(source="paper", T=4.0)), "q")
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[-1] == "reference T = 4 s (paper, off scale)"
    assert fig.axes[0].get_xlim()[1] == pytest.approx(0.8, rel=0, abs=1e-12)


# ------------------------------------------------------------------------------------------------ axis scaling


def test_far_position_limits_leave_the_axis_on_the_motion() -> None:
    solution = synthetic_solution(position_limit=2 * np.pi)
    fig = figure_series(solution, "q")
    for i, ax in enumerate(fig.axes):
        q = solution.trajectory.q[:, i]
        low, high = ax.get_ylim()
        assert low <= q.min() and q.max() <= high  # the motion is inside the axis
        assert high - low < 1.5 * (q.max() - q.min())  # ... and fills it: matplotlib's 5 % margins only
        assert all(abs(abs(line.get_ydata()[0]) - 2 * np.pi) > 1e-9 for line in ax.lines[1:])  # no limit line
        assert ax.get_legend() is None  # the note is the panel's right title, above the curves
        assert ax.get_title(loc="right") == "limits ±6.28 rad off scale"


def test_near_position_limits_are_drawn_and_inside_the_axis() -> None:
    solution = synthetic_solution(position_limit=2.0)  # within one motion span of joint 0's 0..1.57 rad
    ax = figure_series(solution, "q").axes[0]
    levels = sorted(line.get_ydata()[0] for line in ax.lines[1:])
    assert levels == [-2.0, 2.0]
    low, high = ax.get_ylim()
    assert low <= -2.0 and high >= 2.0 and high - low < 3.5 * 1.57  # the axis is at most ~3x the motion
    assert ax.get_legend() is None and ax.get_title(loc="right") == ""


@pytest.mark.parametrize(
    ("values", "bounds", "drawn", "off"),
    [
        (np.array([0.0, 1.0]), (-2.0, 2.0), [-2.0, 2.0], []),  # both within one span: drawn
        (np.array([0.0, 1.0]), (-6.0, 6.0), [], [-6.0, 6.0]),
        (np.array([0.0, 1.0]), (-0.8, 9.0), [-0.8], [9.0]),  # unequal position limits: each on its own
        (np.array([0.0, 1.0]), (-np.inf, 1.2), [1.2], []),
        (np.array([0.0, 2.0]), (-2.1, 2.1), [-2.1, 2.1], []),  # a ±band: the far side goes with the near one
    ],
)
def test_shown_limits(values: np.ndarray, bounds: tuple[float, float], drawn: list, off: list) -> None:
    assert shown_limits(values, bounds) == (drawn, off)


# -------------------------------------------------------------------------------------------------------- usage


def test_usage_has_one_bar_per_joint_and_present_limit_and_hatches_the_binding_one() -> None:
    solution = synthetic_solution()
    ax = figure_usage(solution).axes[0]
    bars = [p for p in ax.patches if isinstance(p, Rectangle)]
    limits = solution.limits
    present = {  # the (kind, joint) pairs with a finite limit; acceleration has none here
        "position": np.isfinite(limits.lower),
        "velocity": np.isfinite(limits.velocity),
        "acceleration": np.isfinite(limits.acceleration),
        "jerk": np.isfinite(limits.jerk),
        "effort": np.isfinite(limits.effort),
    }
    assert len(bars) == sum(int(np.sum(mask)) for mask in present.values()) == 7 + 7 + 0 + 4 + 7
    heights = sorted(round(bar.get_height(), 12) for bar in bars)
    expected = sorted(round(float(getattr(solution.usage, k)[i]), 12) for k in LIMIT_KINDS
                      for i in np.flatnonzero(present[k]))  # fmt: skip
    assert heights == expected
    hatched = [bar for bar in bars if bar.get_hatch()]
    assert len(hatched) == 1 and hatched[0].get_height() == pytest.approx(1.0, rel=0, abs=1e-12)
    assert [t.get_text() for t in ax.get_xticklabels()] == list(PANDA_NAMES)
    labels = [t.get_text() for t in ax.figure.legends[0].get_texts()]
    assert labels == ["position", "velocity", "jerk", "effort", "binding", "limit (use = 1)"]


# ------------------------------------------------------------------------------------------------ convergence


def _criterion_axis(solution: Solution):  # noqa: ANN202 (an Axes)
    return figure_convergence(solution).axes[0]


@pytest.mark.parametrize("scale", ["linear", "log"])
def test_convergence_labels_the_final_criterion(scale: str) -> None:
    mean = np.array([np.nan, 3.1, 1.5, 0.9, 0.7, 0.65]) if scale == "log" else np.array([np.nan, 0.95] + [0.7] * 4)
    base = synthetic_solution()
    history = replace(base.history, mean=mean * (30 if scale == "log" else 1))
    solution = replace(base, history=history, reference=Reference(source="thesis", J=0.65))
    ax = _criterion_axis(solution)
    assert ax.get_yscale() == scale
    labelled = {t.get_text(): y for y, t in zip(ax.get_yticks(), ax.get_yticklabels())}
    assert labelled[f"{solution.J:.4g}"] == pytest.approx(solution.J, rel=1e-12)  # "0.6033" at J
    assert len(labelled) >= 3  # and enough others to read the axis
    (ref,) = [line for line in ax.lines if line.get_label().startswith("reference J")]
    assert ref.get_ydata()[0] == 0.65 and ref.get_label() == "reference J = 0.65 (thesis)"
    # the refinement's stages after the search, one point each
    (stages,) = [line for line in ax.lines if line.get_label() == "refinement stages (knots)"]
    np.testing.assert_array_equal(stages.get_ydata(), [0.6051, 0.60327])
    assert overlapping(*text_boxes(ax.figure)) == []


def test_criterion_ticks_drop_the_neighbours_of_the_final_value() -> None:
    ticks, labels = criterion_ticks(np.array([0.2, 0.3, 0.4, 0.5]), 0.3353, 0.2, 0.5, log=False, clearance=0.15)
    assert ticks == [0.2, 0.3353, 0.4, 0.5] and labels == ["0.2", "0.3353", "0.4", "0.5"]  # 0.3 is 0.12 away
    ticks, _ = criterion_ticks(np.array([0.1, 0.2, 0.5, 1.0, 2.0]), 0.21, 0.15, 2.5, log=True, clearance=0.06)
    assert ticks == [0.21, 0.5, 1.0, 2.0]  # 0.1 is off the axis; 0.2 is 0.02 decades from 0.21


def test_a_tiny_motion_puts_its_power_of_ten_in_the_label_and_leaves_the_top_to_the_note() -> None:
    base = synthetic_solution(names=("j1", "j2"))
    solution = replace(base, trajectory=replace(base.trajectory, qd=1e-7 * base.trajectory.qd))  # ~0.1 µrad/s
    fig = figure_series(solution, "qd")
    for ax in fig.axes:
        assert ax.get_title(loc="right").endswith("rad/s off scale")  # the limits are 10⁷ times the motion
        assert not ax.yaxis.get_offset_text().get_visible()
        # peaks of ~4e-7 and ~5e-8 rad/s: ×10⁻⁷ and ×10⁻⁸, with the unit
        assert re.fullmatch(r"\$\\dot\{q\}\$ \[\$\\times10\^\{-[78]\}\$ rad/s\]", ax.get_ylabel()), ax.get_ylabel()
    assert overlapping(*text_boxes(fig)) == []
