"""The set of figures and their files: which figures a solution gets, that their texts are readable (no overlaps,
none cut off, every joint named), SVG keeping its texts, PNG at 200 dpi. On a hand-built solution (`data.plots`);
the arm view: tests/feature/test_arm_figure.py."""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET

import matplotlib
import numpy as np
import pytest
from data.plots import PANDA_NAMES, agg_renderer, cut_off, overlapping, synthetic_solution, text_boxes
from matplotlib.text import Text
from PIL import Image

from trajplan.plots.figures import figures, save_figure
from trajplan.plots.series import figure_series, figure_usage
from trajplan.plots.style import STYLE
from trajplan.problem.spec import Reference
from trajplan.terms import DEFAULT_DPI

LONG_NAMES = (  # longer than any panel title or bar slot: they must be wrapped or abbreviated
    "base_rotation_joint_of_the_left_arm_assembly_long_name",
    "shoulder_lift_joint_of_the_left_arm_assembly_long_name",
    "elbow_joint",
    "wrist_1_joint_of_the_left_arm_assembly_with_a_very_long_name",
    "wrist_2_joint",
    "wrist_3_joint_of_the_left_arm_assembly_with_a_very_long_name",
    "tool_flange_joint",
)


@pytest.mark.parametrize(
    "names",
    [  # seven joints: eight figures drawn and measured, ~3 s each; the two-joint set stays in the default suite
        pytest.param(PANDA_NAMES, marks=pytest.mark.slow),
        pytest.param(LONG_NAMES, marks=pytest.mark.slow),
        ("j1", "j2"),
    ],
)
def test_no_two_texts_overlap_and_none_is_cut_off(names: tuple[str, ...]) -> None:
    solution = synthetic_solution(names=names, reference=Reference(source="Bendali 2012, figure 4.17", T=0.85, J=0.7))
    for stem, fig in figures(solution, arm=False).items():  # no robot: the arm view is feature/test_arm_figure.py's
        texts, boxes = text_boxes(fig)
        assert overlapping(texts, boxes) == [], stem
        assert cut_off(fig, texts, boxes) == [], stem
        # every joint's full name is on the figure: as a title or a tick label (wrapped or not), or spelt out
        # in the caption when it had to be abbreviated (the convergence plot names no joint)
        shown = {text.replace("\n", "") for text in texts}
        caption = " ".join(t.get_text().replace("\n", " ") for t in fig.texts)
        for name in names if stem != "convergence" else ():
            assert name in shown or f"= {name}" in caption, (stem, name)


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


def _boxes_over_lines(fig) -> list[str]:  # noqa: ANN001 (a Figure)
    """The legends and notes of a drawn figure under which a plotted line passes: each box's text and the line's.

    A box is every legend (the figure's and any axes') and every panel title on the right (the notes on limits off
    scale); the lines are every Line2D of every axes, their vertices in display coordinates with 20 points between
    neighbours, so a dashed limit across a box counts too.
    """
    renderer = agg_renderer(fig)
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None] + list(fig.legends)
    boxes = [(legend.get_window_extent(renderer), "legend") for legend in legends]
    notes = [t for ax in fig.axes for t in ax.findobj(Text) if t.get_text() and t.get_text() == ax.get_title("right")]
    boxes += [(note.get_window_extent(renderer), note.get_text()) for note in notes]
    hidden = []
    for ax in fig.axes:
        for line in ax.lines:
            xy = line.get_transform().transform(line.get_xydata())
            xy = xy[np.isfinite(xy).all(axis=1)]  # the search's first best J may be inf: not drawn
            fine = np.concatenate([np.linspace(a, b, 20, endpoint=False) for a, b in zip(xy[:-1], xy[1:])] + [xy[-1:]])
            for box, text in boxes:
                inside = (fine[:, 0] > box.x0) & (fine[:, 0] < box.x1) & (fine[:, 1] > box.y0) & (fine[:, 1] < box.y1)
                if inside.any():
                    hidden.append(f"{text!r} over {ax.get_title()!r}")
    return hidden


def test_no_legend_or_note_lies_over_a_curve() -> None:
    # far position limits (notes on every q and summary panel), a reference (a longer legend), a convergence legend
    solution = synthetic_solution(names=("j1", "j2"), reference=Reference(source="thesis", T=0.85, J=0.7))
    for stem, fig in figures(solution, arm=False).items():
        assert _boxes_over_lines(fig) == [], stem
