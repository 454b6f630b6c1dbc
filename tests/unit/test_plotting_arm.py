"""The arm view (`figure_arm`): the poses drawn are the robot's forward kinematics at the stored samples, in the
plane of a planar motion or in 3-D, with the tip's path, and its texts readable.

The planar 3R's poses are checked against its closed-form kinematics (links 0.7, 0.5, 0.5 m along x, axes z:
robots/planar3r.urdf) as well as against `link_poses`; the PUMA's against `link_poses` and `tip_pose`.
"""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.text import Text

# the text-overlap helpers of the other figures' tests (tests/unit is on the path: pytest's default import mode)
from test_plotting import _boxes, _outside, _overlaps, _renderer, _texts

import trajplan
from trajplan.dynamics import link_poses, tip_pose
from trajplan.plotting import ArmLayer, ArmView, arm_view, figure_arm, figures, project, save_figure
from trajplan.robot import InertiaWarning, RobotModel, load_robot
from trajplan.solution import Solution

ROOT = Path(__file__).resolve().parents[2]
TINY = {"population": 8, "generations": 2, "refine": False, "seed": 3}  # a solve of well under a second
LENGTHS = np.array([0.7, 0.5, 0.5])  # m, the planar 3R's links (robots/planar3r.urdf)


@pytest.fixture(scope="module")
def planar() -> Solution:
    return trajplan.solve(ROOT / "tasks" / "thesis" / "ex3-planar3r-alpha0.5.toml", **TINY)


@pytest.fixture(scope="module")
def puma() -> Solution:
    with pytest.warns(InertiaWarning):  # the thesis's PUMA inertias are not realisable: a warning by design
        return trajplan.solve(ROOT / "tasks" / "thesis" / "ex5-puma560.toml", **TINY)


def _line(fig: Figure, gid: str) -> Line2D:
    (line,) = [line for line in fig.axes[0].lines if line.get_gid() == gid]
    return line


def _planar3r_points(q: np.ndarray) -> np.ndarray:
    """Root, the three joints and the tip of the planar 3R at q (3,), closed form: shape (5, 2), m."""
    angles = np.cumsum(q)
    steps = LENGTHS[:, None] * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    return np.vstack([np.zeros((2, 2)), np.cumsum(steps, axis=0)])  # joint 1 sits on the root


def test_a_planar_arm_is_drawn_in_its_plane_from_its_kinematics(planar: Solution) -> None:
    fig = figure_arm(planar, n_frames=12)
    (ax,) = fig.axes
    assert ax.name == "rectilinear" and ax.get_aspect() == 1.0  # one scale on both axes
    assert ax.get_ylabel() == "y [m]" and "x [m]" in [text.get_text() for text in fig.texts]
    robot, q = planar.problem.robot, planar.trajectory.q
    last = np.column_stack(_line(fig, "arm-pose-11").get_data())
    poses = link_poses(robot, q[-1])
    expected = np.vstack([np.zeros(2), poses[:, :2, 3], tip_pose(robot, q[-1])[:2, 3]])
    # the same products of 4×4 matrices, in another order: rounding only (~1e-16 m)
    np.testing.assert_allclose(last, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(last, _planar3r_points(q[-1]), rtol=0, atol=1e-12)
    first = np.column_stack(_line(fig, "arm-pose-0").get_data())
    np.testing.assert_allclose(first, _planar3r_points(planar.problem.start), rtol=0, atol=1e-12)
    # the poses between: the stored samples nearest to evenly spaced times (the stored grid is uniform in time)
    t = planar.trajectory.t
    for n, time in enumerate(np.linspace(0.0, planar.T, 12)):
        k = int(np.argmin(np.abs(t - time)))
        drawn = np.column_stack(_line(fig, f"arm-pose-{n}").get_data())
        np.testing.assert_allclose(drawn, _planar3r_points(q[k]), rtol=0, atol=1e-12)


def test_the_tip_path_runs_through_every_sample_to_the_goal(planar: Solution) -> None:
    fig = figure_arm(planar)
    path = np.column_stack(_line(fig, "tip-path").get_data())
    assert path.shape == (planar.trajectory.t.size, 2)
    goal = tip_pose(planar.problem.robot, planar.problem.goal)[:2, 3]
    # the stored trajectory ends exactly at the goal, to rounding of the spline's sum (~1e-16 rad)
    np.testing.assert_allclose(path[-1], goal, rtol=0, atol=1e-12)
    np.testing.assert_allclose(path[-1], _planar3r_points(planar.problem.goal)[-1], rtol=0, atol=1e-12)


def test_a_six_joint_arm_gets_a_3d_view_at_one_scale(puma: Solution) -> None:
    fig = figure_arm(puma, n_frames=5)
    (ax,) = fig.axes
    assert ax.name == "3d"
    robot = puma.problem.robot
    x, y, z = _line(fig, "arm-pose-4").get_data_3d()
    q = puma.trajectory.q[-1]
    expected = np.vstack([np.zeros(3), link_poses(robot, q)[:, :3, 3], tip_pose(robot, q)[:3, 3]])
    np.testing.assert_allclose(np.column_stack([x, y, z]), expected, rtol=0, atol=1e-12)
    tip = np.column_stack(_line(fig, "tip-path").get_data_3d())
    np.testing.assert_allclose(tip[-1], tip_pose(robot, puma.problem.goal)[:3, 3], rtol=0, atol=1e-12)
    spans = np.array([np.ptp(ax.get_xlim3d()), np.ptp(ax.get_ylim3d()), np.ptp(ax.get_zlim3d())])
    box = np.asarray(ax.get_box_aspect())
    np.testing.assert_allclose(box / box[0], spans / spans[0], rtol=1e-12)  # box as long as the data per axis
    assert (ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel()) == ("x [m]", "y [m]", "z [m]")


def _tilted(robot: RobotModel, angle: float) -> RobotModel:
    """``robot`` with joint 2's axis turned by ``angle`` (rad) about x: the motion leaves the plane by ~angle·m."""
    axes = np.array(robot.axes)
    axes[1] = [0.0, -np.sin(angle), np.cos(angle)]
    return replace(robot, axes=axes)


@pytest.mark.parametrize(("angle", "in_plane"), [(0.0, True), (1e-12, True), (1e-6, False)])
def test_planar_within_the_tolerance_only(planar: Solution, angle: float, in_plane: bool) -> None:
    robot = _tilted(planar.problem.robot, angle)
    # joint 2's axis off z by `angle`: the cross product with joint 1's is `angle`, and the tip leaves the plane
    # by up to ~angle × 1 m; 1e-12 is far below the 1e-9 tolerance, 1e-6 far above
    assert arm_view(robot, planar.trajectory.q).planar == in_plane


def test_a_planar_arm_in_a_vertical_plane_is_drawn_in_x_z(planar: Solution) -> None:
    robot = planar.problem.robot
    origins = np.array(robot.origins)
    # base turned by -90° about x: joint axes along +y, the arm moves in the x-z plane
    origins[0, :3, :3] = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]
    upright = replace(robot, origins=origins)
    view = arm_view(upright, planar.trajectory.q)
    assert view.planar and view.labels == ("x [m]", "z [m]")
    fig = figure_arm(planar, robot=upright, n_frames=3)
    drawn = np.column_stack(_line(fig, "arm-pose-2").get_data())
    q = planar.trajectory.q[-1]
    points = np.vstack([np.zeros(3), link_poses(upright, q)[:, :3, 3], tip_pose(upright, q)[:3, 3]])
    np.testing.assert_allclose(drawn, points[:, [0, 2]], rtol=0, atol=1e-12)
    np.testing.assert_allclose(points[:, 1], 0.0, rtol=0, atol=1e-12)  # nothing was left out of the view


def test_the_robot_is_rebuilt_from_a_stored_result(planar: Solution, tmp_path: Path) -> None:
    planar.save(tmp_path / "result", format=None)
    stored = trajplan.read_solution(tmp_path / "result" / "trajectory.h5")
    assert stored.problem is None
    redrawn = np.column_stack(_line(figure_arm(stored), "arm-pose-11").get_data())
    np.testing.assert_allclose(redrawn, _planar3r_points(planar.trajectory.q[-1]), rtol=0, atol=1e-12)


def test_layers_are_drawn_in_the_view_and_named_in_the_legend(planar: Solution) -> None:
    seen: list[ArmView] = []
    marked = np.array([[0.3, 0.4, 0.0]])  # m, a point in the root frame

    def mark(ax: Axes, view: ArmView) -> None:
        seen.append(view)
        ax.plot(*project(view, marked).T, "x", gid="marked")

    fig = figure_arm(planar, layers=[ArmLayer(draw=mark, label="a via point", legend={"marker": "x"})])
    assert len(seen) == 1 and seen[0].planar
    np.testing.assert_array_equal(np.column_stack(_line(fig, "marked").get_data()), [[0.3, 0.4]])
    assert "a via point" in [text.get_text() for text in fig.legends[0].get_texts()]


def test_the_set_has_the_arm_and_it_saves_as_png_and_svg(planar: Solution) -> None:
    drawn = figures(planar)
    assert list(drawn)[-1] == "arm"
    png, svg = io.BytesIO(), io.BytesIO()
    save_figure(drawn["arm"], png, "png")
    save_figure(drawn["arm"], svg, "svg")
    assert png.getvalue()[:8] == b"\x89PNG\r\n\x1a\n"
    texts = ["".join(element.itertext()) for element in ET.fromstring(svg.getvalue()).iter()
             if element.tag.endswith("}text")]  # fmt: skip
    assert any(text.startswith(f"{planar.task_name}: arm motion") for text in texts)  # text kept as text


@pytest.mark.parametrize("fmt", ["png", "svg", "pdf"])
def test_the_3d_view_saves_in_every_format(puma: Solution, fmt: str) -> None:
    stream = io.BytesIO()
    save_figure(figure_arm(puma), stream, fmt)  # type: ignore[arg-type]
    magic = {"png": b"\x89PNG", "svg": b"<?xml", "pdf": b"%PDF"}[fmt]
    assert stream.getvalue().lstrip()[: len(magic)] == magic


def test_no_two_texts_overlap_and_none_is_cut_off(planar: Solution) -> None:
    fig = figure_arm(planar)
    texts, boxes = _boxes(fig)
    assert _overlaps(texts, boxes) == []
    assert _outside(fig, texts, boxes) == []


def test_the_3d_axes_clear_the_title_and_legend_and_stay_on_the_page(puma: Solution) -> None:
    # A 3-D axis places its tick labels only while it draws (in its projection's coordinates), so their extents
    # read afterwards are meaningless; each axis's tight box, which the axis computes itself, stands for them.
    fig = figure_arm(puma)
    renderer = _renderer(fig)
    ax = fig.axes[0]
    own = set(ax.findobj(Text))
    page = [text for text in _texts(fig) if text not in own]  # the title and the legend's
    names = [text.get_text() for text in page] + ["x axis", "y axis", "z axis"]
    boxes = np.array([text.get_window_extent(renderer).extents for text in page]
                     + [axis.get_tightbbox(renderer).extents for axis in (ax.xaxis, ax.yaxis, ax.zaxis)])  # fmt: skip
    assert _outside(fig, names, boxes) == []
    # the axes' boxes are rectangles around slanted axes, which meet at the box's corners: only the page's texts
    # against each other and against the axes count
    clashes = [pair for pair in _overlaps(names, boxes) if not all(name.endswith(" axis") for name in pair)]
    assert clashes == []


def test_fewer_than_two_poses_is_refused(planar: Solution) -> None:
    with pytest.raises(ValueError, match="n_frames: expected at least 2, got 1"):
        figure_arm(planar, n_frames=1)
    with pytest.warns(InertiaWarning):
        puma = load_robot(ROOT / "robots" / "puma560.urdf")
    with pytest.raises(ValueError, match="expected a robot with 3 joints, got 6"):
        figure_arm(planar, robot=puma)
