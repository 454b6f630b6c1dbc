"""The figures: what they draw (data, limits, legends, ticks) and that their texts are readable (no overlaps).

The solutions here are made by hand from a quintic rest-to-rest motion, so each test sets exactly the limits,
names and history it checks; the plotting module reads no profile, settings or ξ grid, which are left None.
An end-to-end solve and its figures are checked in tests/e2e/test_cli.py.
"""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET
from dataclasses import replace

import matplotlib
import numpy as np
import pytest
from data.plots import PANDA_NAMES, cut_off, overlapping, synthetic_solution, text_boxes
from matplotlib.patches import Rectangle
from PIL import Image

from trajplan.plan.solution import Solution
from trajplan.plots.figures import figures, save_figure
from trajplan.plots.series import criterion_ticks, figure_convergence, figure_series, figure_usage, shown_limits
from trajplan.plots.style import STYLE, fit_label
from trajplan.problem.spec import Reference
from trajplan.terms import DEFAULT_DPI, LIMIT_KINDS

LONG_NAMES = (  # longer than any panel title or bar slot: they must be wrapped or abbreviated
    "base_rotation_joint_of_the_left_arm_assembly_long_name",
    "shoulder_lift_joint_of_the_left_arm_assembly_long_name",
    "elbow_joint",
    "wrist_1_joint_of_the_left_arm_assembly_with_a_very_long_name",
    "wrist_2_joint",
    "wrist_3_joint_of_the_left_arm_assembly_with_a_very_long_name",
    "tool_flange_joint",
)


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
        (note,) = ax.get_legend().get_texts()
        assert note.get_text() == "limits ±6.28 rad off scale"


def test_near_position_limits_are_drawn_and_inside_the_axis() -> None:
    solution = synthetic_solution(position_limit=2.0)  # within one motion span of joint 0's 0..1.57 rad
    ax = figure_series(solution, "q").axes[0]
    levels = sorted(line.get_ydata()[0] for line in ax.lines[1:])
    assert levels == [-2.0, 2.0]
    low, high = ax.get_ylim()
    assert low <= -2.0 and high >= 2.0 and high - low < 3.5 * 1.57  # the axis is at most ~3x the motion
    assert ax.get_legend() is None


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


# ---------------------------------------------------------------------------------------------------- readable


@pytest.mark.parametrize("names", [PANDA_NAMES, LONG_NAMES, ("j1", "j2")])
def test_no_two_texts_overlap_and_none_is_cut_off(names: tuple[str, ...]) -> None:
    solution = synthetic_solution(names=names, reference=Reference(source="Bendali 2012, figure 4.17", T=0.85, J=0.7))
    for stem, fig in figures(solution, arm=False).items():  # no robot: the arm view is test_plotting_arm.py's
        texts, boxes = text_boxes(fig)
        assert overlapping(texts, boxes) == [], stem
        assert cut_off(fig, texts, boxes) == [], stem
        # every joint's full name is on the figure: as a title or a tick label (wrapped or not), or spelt out
        # in the caption when it had to be abbreviated (the convergence plot names no joint)
        shown = {text.replace("\n", "") for text in texts}
        caption = " ".join(t.get_text().replace("\n", " ") for t in fig.texts)
        for name in names if stem != "convergence" else ():
            assert name in shown or f"= {name}" in caption, (stem, name)


def test_fit_label() -> None:
    assert fit_label("elbow_joint", 200.0, 9.0) == ("elbow_joint", False)
    wrapped, cut = fit_label("shoulder_pan_joint", 60.0, 8.0, max_lines=2)
    assert (wrapped, cut) == ("shoulder_pan_\njoint", False)
    short, cut = fit_label("a" * 80, 60.0, 8.0)
    assert cut and "…" in short and short.startswith("a") and len(short) < 80


# ------------------------------------------------------------------------------------------------ SVG and PNG


def test_svg_keeps_the_joint_names_as_text() -> None:
    before = dict(matplotlib.rcParams)
    fig = figure_series(synthetic_solution(), "q")
    buffer = io.BytesIO()
    save_figure(fig, buffer, "svg")
    texts = ["".join(element.itertext()) for element in ET.fromstring(buffer.getvalue()).iter()
             if element.tag.endswith("}text")]  # fmt: skip
    for name in PANDA_NAMES:
        assert name in texts
    assert dict(matplotlib.rcParams) == before  # the style is applied locally, and undone


def test_png_is_200_dpi_by_default() -> None:
    assert DEFAULT_DPI == 200 == STYLE["savefig.dpi"]
    fig = figure_usage(synthetic_solution())
    width, height = fig.get_size_inches()
    for dpi, buffer in ((DEFAULT_DPI, io.BytesIO()), (72, io.BytesIO())):
        if dpi == DEFAULT_DPI:
            save_figure(fig, buffer)
        else:
            save_figure(fig, buffer, dpi=dpi)
        image = Image.open(io.BytesIO(buffer.getvalue()))
        # matplotlib rounds the size in pixels down or to nearest, depending on the version: within a pixel
        assert np.abs(np.subtract(image.size, (width * dpi, height * dpi))).max() <= 1.0
        assert image.info["dpi"] == pytest.approx((dpi, dpi), abs=0.05)  # pHYs: px per metre, rounded


# ------------------------------------------------------------------------------------------- jerk and usage


def test_the_set_has_the_jerk_and_usage_figures() -> None:
    solution = synthetic_solution()
    drawn = figures(solution, arm=False)  # a hand-built solution has no robot to draw
    assert list(drawn) == ["q", "qd", "qdd", "qddd", "tau", "usage", "convergence", "summary"]
    jerk = drawn["qddd"]
    assert len(jerk.axes) == len(PANDA_NAMES)
    for i, ax in enumerate(jerk.axes):
        x, y = ax.lines[0].get_data()
        np.testing.assert_array_equal(x, solution.trajectory.t)
        np.testing.assert_array_equal(y, solution.trajectory.qddd[:, i])
        levels = sorted(line.get_ydata()[0] for line in ax.lines[1:])
        # ±j on the even joints (1.5 × the peak: near), none on the others
        expected = [-solution.limits.jerk[i], solution.limits.jerk[i]] if i % 2 == 0 else []
        assert levels == pytest.approx(expected, rel=0, abs=1e-12)
        assert ax.get_title(loc="left") == PANDA_NAMES[i]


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
