"""The arm view (`figure_arm`): the poses drawn are the robot's forward kinematics at the stored samples, in the
plane of a planar motion or in 3-D, with the tip's path, and its texts readable.

The planar 3R's poses are checked against its closed-form kinematics (links 0.7, 0.5, 0.5 m along x, axes z:
robots/planar3r.urdf) as well as against `link_poses`; the PUMA's against `link_poses` and `tip_pose`. Both are
drawn from tiny solves of the thesis tasks (a feature test: the figures of tests/unit/plots/ need no solve).
"""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET
from dataclasses import fields, replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

# the text-overlap helpers of the other figures' tests (tests/unit is on the path: pytest's default import mode)
from data.plots import agg_renderer, cut_off, overlapping, text_boxes, visible_texts
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch
from matplotlib.text import Text
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

import trajplan
from trajplan import save
from trajplan.plan.solution import Solution
from trajplan.plots.arm import (
    _BOX_FACES,
    SECTION_POINTS,
    ArmLayer,
    ArmView,
    arm_view,
    box_corners,
    figure_arm,
    obstacle_layer,
    project,
)
from trajplan.plots.figures import figures, save_figure
from trajplan.robot.chain import InertiaWarning
from trajplan.robot.collision import Boxes, Capsules, Cylinders, Obstacles, Scene, Spheres, scene_distances
from trajplan.robot.dynamics import link_poses, tip_pose
from trajplan.robot.model import RobotModel
from trajplan.robot.urdf import load_robot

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
    save(planar, tmp_path / "result", None)
    stored = trajplan.read_solution(tmp_path / "result" / "trajectory.h5")
    assert stored.problem is not None and stored.problem is not planar.problem  # bound again from the file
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
    texts, boxes = text_boxes(fig)
    assert overlapping(texts, boxes) == []
    assert cut_off(fig, texts, boxes) == []


def test_the_3d_axes_clear_the_title_and_legend_and_stay_on_the_page(puma: Solution) -> None:
    # A 3-D axis places its tick labels only while it draws (in its projection's coordinates), so their extents
    # read afterwards are meaningless; each axis's tight box, which the axis computes itself, stands for them.
    fig = figure_arm(puma)
    renderer = agg_renderer(fig)
    ax = fig.axes[0]
    own = set(ax.findobj(Text))
    page = [text for text in visible_texts(fig) if text not in own]  # the title and the legend's
    names = [text.get_text() for text in page] + ["x axis", "y axis", "z axis"]
    boxes = np.array([text.get_window_extent(renderer).extents for text in page]
                     + [axis.get_tightbbox(renderer).extents for axis in (ax.xaxis, ax.yaxis, ax.zaxis)])  # fmt: skip
    assert cut_off(fig, names, boxes) == []
    # the axes' boxes are rectangles around slanted axes, which meet at the box's corners: only the page's texts
    # against each other and against the axes count
    clashes = [pair for pair in overlapping(names, boxes) if not all(name.endswith(" axis") for name in pair)]
    assert clashes == []


def test_fewer_than_two_poses_is_refused(planar: Solution) -> None:
    with pytest.raises(ValueError, match="n_frames: expected at least 2, got 1"):
        figure_arm(planar, n_frames=1)
    with pytest.warns(InertiaWarning):
        puma = load_robot(ROOT / "robots" / "puma560.urdf")
    with pytest.raises(ValueError, match="expected a robot with 3 joints, got 6"):
        figure_arm(planar, robot=puma)


# ------------------------------------------------------------------------------ obstacles, via points, the bodies
# The planar 3R moves in the plane z = 0 of its root frame (offset 0): a point's distance from the plane is its z.


def _patch(fig: Figure, gid: str) -> Patch:
    (patch,) = [patch for patch in fig.axes[0].patches if patch.get_gid() == gid]
    return patch


def _vertices(patch: Patch) -> np.ndarray:
    """A polygon patch's vertices in data coordinates, without the closing repeat: shape (k, 2)."""
    xy = patch.get_xy()
    return xy[:-1] if np.array_equal(xy[0], xy[-1]) else xy


def _rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF's rpy: R = Rz(yaw) Ry(pitch) Rx(roll), written out (not scipy's), shape (3, 3)."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def _segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of 2-D points (m, 2) from the segment a–b, brute force over 20001 points of it: shape (m,)."""
    s = np.linspace(0.0, 1.0, 20001)[:, None]
    segment = a + s * (b - a)
    return np.linalg.norm(points[:, None, :] - segment[None], axis=-1).min(axis=1)


def _area(polygon: np.ndarray) -> float:
    x, y = polygon.T
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def test_a_sphere_is_drawn_as_its_section_with_the_plane_or_dashed_beside_it(planar: Solution) -> None:
    spheres = Spheres(center=np.array([[0.6, 0.9, 0.05], [1.2, -0.6, 0.3]]), radius=np.array([0.2, 0.15]))
    fig = figure_arm(planar, layers=[obstacle_layer(Obstacles(spheres=spheres), names=("ball", "far"))])
    cut, beside = _patch(fig, "obstacle-0"), _patch(fig, "obstacle-1")
    assert isinstance(cut, Circle) and isinstance(beside, Circle)
    # 0.05 m from the plane: a circle of radius √(0.2² − 0.05²) about the centre's projection
    np.testing.assert_allclose(cut.center, [0.6, 0.9], rtol=0, atol=1e-15)
    np.testing.assert_allclose(cut.radius, np.sqrt(0.2**2 - 0.05**2), rtol=1e-15)
    assert cut.get_linestyle() == "-" and cut.get_label() == "ball"
    # 0.3 m from the plane with r = 0.15: the plane misses it, so its outline (radius r), dashed
    np.testing.assert_allclose(beside.center, [1.2, -0.6], rtol=0, atol=1e-15)
    assert beside.radius == 0.15 and beside.get_linestyle() == "--" and beside.get_label() == "far"
    legend = [text.get_text() for text in fig.legends[0].get_texts()]
    assert legend.count("obstacles") == 1
    (handle,) = [h for h, t in zip(fig.legends[0].legend_handles, legend) if t == "obstacles"]
    assert isinstance(handle, Patch)  # a grey patch, not a line


def test_a_box_is_drawn_as_its_section_polygon(planar: Solution) -> None:
    turned = _rpy(0.0, 0.0, 0.5)  # about z only: the section with z = 0 is the rectangle of the corners' x, y
    tilted = _rpy(0.4, 0.3, 0.5)
    boxes = Boxes(
        center=np.array([[-0.6, 0.6, 0.05], [0.8, 0.9, -0.02], [1.0, -1.0, 0.5]]),
        half_size=np.array([[0.15, 0.1, 0.2], [0.2, 0.12, 0.15], [0.1, 0.1, 0.1]]),
        rotation=np.stack([turned, tilted, np.eye(3)]),
    )
    fig = figure_arm(planar, layers=[obstacle_layer(Obstacles(boxes=boxes))])
    rectangle = _vertices(_patch(fig, "obstacle-0"))
    corners = np.array([[x, y] for x in (-0.15, 0.15) for y in (-0.1, 0.1)]) @ turned[:2, :2].T + [-0.6, 0.6]
    assert rectangle.shape == (4, 2)
    # each drawn vertex is one of the rectangle's corners (as sets: the drawing order is the hull's)
    distance = np.linalg.norm(rectangle[:, None] - corners[None], axis=-1)
    np.testing.assert_allclose(distance.min(axis=1), 0.0, rtol=0, atol=1e-12)
    assert len(set(distance.argmin(axis=1))) == 4
    # the tilted box: every vertex on the box's surface, and the polygon holds exactly the plane's points inside the
    # box (a 401 × 401 grid over it, away from the outline by more than its cell)
    section = _patch(fig, "obstacle-1")
    local = (np.column_stack([_vertices(section), np.zeros(len(_vertices(section)))]) - boxes.center[1]) @ tilted
    ratio = np.abs(local) / boxes.half_size[1]
    np.testing.assert_allclose(ratio.max(axis=1), 1.0, rtol=0, atol=1e-12)
    grid = np.stack(np.meshgrid(np.linspace(0.4, 1.2, 401), np.linspace(0.5, 1.3, 401)), axis=-1).reshape(-1, 2)
    inside_box = np.all(np.abs((np.column_stack([grid, np.zeros(len(grid))]) - boxes.center[1]) @ tilted)
                        <= boxes.half_size[1], axis=1)  # fmt: skip
    path = section.get_path().transformed(section.get_patch_transform())
    inside_polygon = path.contains_points(grid)
    near = np.abs(_segment_distance_polygon(grid, _vertices(section))) < 0.8 / 400 * 2
    assert inside_box.sum() > 1000 and np.array_equal(inside_box[~near], inside_polygon[~near])
    # beside the plane (0.4 m to 0.6 m above it): the projected outline, dashed, a 0.2 m square
    beside = _patch(fig, "obstacle-2")
    assert beside.get_linestyle() == "--"
    np.testing.assert_allclose(np.sort(_vertices(beside), axis=0)[[0, -1]], [[0.9, -1.1], [1.1, -0.9]], atol=1e-12)


def _segment_distance_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Distance of 2-D points (m, 2) from a closed polygon's outline (k, 2), shape (m,)."""
    ends = np.roll(polygon, -1, axis=0)
    d = [
        np.linalg.norm(points - (a + np.clip(((points - a) @ (b - a)) / ((b - a) @ (b - a)), 0, 1)[:, None] * (b - a)),
                       axis=1)
        for a, b in zip(polygon, ends)
    ]  # fmt: skip
    return np.min(d, axis=0)


def test_a_capsule_is_drawn_as_its_stadium_or_its_circle(planar: Solution) -> None:
    capsules = Capsules(
        a=np.array([[0.2, -0.9, 0.04], [-1.0, -0.8, -0.3]]),  # the first parallel to the plane, 0.04 m off it
        b=np.array([[0.7, -1.1, 0.04], [-1.0, -0.8, 0.3]]),  # the second across it, along z
        radius=np.array([0.08, 0.1]),
    )
    fig = figure_arm(planar, layers=[obstacle_layer(Obstacles(capsules=capsules))])
    stadium = _vertices(_patch(fig, "obstacle-0"))
    rho = np.sqrt(0.08**2 - 0.04**2)  # the section: every point within √(r² − d²) of the projected axis
    distance = _segment_distance(stadium, np.array([0.2, -0.9]), np.array([0.7, -1.1]))
    # vertices of inscribed 48-gons: between ρ cos(π/48) and ρ from the axis (the brute-force segment: ~1e-9 m)
    assert np.all(distance <= rho + 1e-8) and np.all(distance >= rho * np.cos(np.pi / SECTION_POINTS) - 1e-8)
    length = np.hypot(0.5, 0.2)
    np.testing.assert_allclose(_area(stadium), 2 * rho * length + np.pi * rho**2, rtol=5e-3)  # the 48-gons: -0.3 %
    across = _vertices(_patch(fig, "obstacle-1"))
    radius = np.linalg.norm(across - [-1.0, -0.8], axis=1)  # an upright capsule cut at its middle: its circle
    assert np.all(radius <= 0.1 + 1e-12) and np.all(radius >= 0.1 * np.cos(np.pi / SECTION_POINTS) - 1e-12)


def test_the_axes_take_in_the_obstacles_at_one_scale(planar: Solution, puma: Solution) -> None:
    far = Obstacles(spheres=Spheres(center=np.array([[3.0, -2.5, 0.0]]), radius=np.array([0.5])))
    fig = figure_arm(planar, layers=[obstacle_layer(far)])
    ax = fig.axes[0]
    agg_renderer(fig)  # the equal aspect on "datalim" sets the limits when it draws
    (x_low, x_high), (y_low, _) = ax.get_xlim(), ax.get_ylim()
    assert x_high >= 3.5 and y_low <= -3.0 and x_low <= -1.7  # the obstacle and the arm (it reaches x = -1.7 m)
    assert ax.get_aspect() == 1.0
    box = Obstacles(
        boxes=Boxes(center=np.array([[1.5, 1.5, 1.5]]), half_size=np.array([[0.3, 0.2, 0.4]]), rotation=np.eye(3)[None])
    )
    fig = figure_arm(puma, n_frames=3, layers=[obstacle_layer(box)])
    ax = fig.axes[0]
    limits = np.array([ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d()])
    assert np.all(limits[:, 1] >= [1.8, 1.7, 1.9])  # the box's far corner
    spans = np.ptp(limits, axis=1)
    aspect = np.asarray(ax.get_box_aspect())
    np.testing.assert_allclose(aspect / aspect[0], spans / spans[0], rtol=1e-12)


def test_the_3d_view_draws_the_obstacles_as_surfaces(puma: Solution) -> None:
    obstacles = Obstacles(
        spheres=Spheres(center=np.array([[0.6, 0.6, 0.2]]), radius=np.array([0.15])),
        boxes=Boxes(
            center=np.array([[-0.5, 0.5, 0.0]]),
            half_size=np.array([[0.1, 0.2, 0.3]]),
            rotation=_rpy(0.3, 0.2, 0.5)[None],
        ),  # fmt: skip
        capsules=Capsules(a=np.array([[0.2, -0.9, 0.0]]), b=np.array([[0.7, -1.1, 0.1]]), radius=np.array([0.08])),
    )
    fig = figure_arm(puma, n_frames=3, layers=[obstacle_layer(obstacles)])
    drawn = {c.get_gid(): c for c in fig.axes[0].collections if str(c.get_gid()).startswith("obstacle-")}
    assert set(drawn) == {"obstacle-0", "obstacle-1", "obstacle-2"}
    assert all(isinstance(c, Poly3DCollection) for c in drawn.values())
    agg_renderer(fig)  # a 3-D collection has its 2-D paths once projected, as it draws
    assert len(drawn["obstacle-1"].get_paths()) == 6  # the box's faces
    # which are four of its corners each, all on one side of one of its axes, each side once
    corners = box_corners(obstacles.boxes.center, obstacles.boxes.half_size, obstacles.boxes.rotation)[0]
    local = (corners[_BOX_FACES] - obstacles.boxes.center[0]) @ obstacles.boxes.rotation[0]  # (6, 4, 3)
    np.testing.assert_allclose(np.abs(local), np.broadcast_to([0.1, 0.2, 0.3], (6, 4, 3)), rtol=0, atol=1e-12)
    fixed = [
        (axis, float(np.sign(face[0, axis]))) for face in local for axis in range(3) if np.ptp(face[:, axis]) < 1e-12
    ]
    assert sorted(fixed) == [(0, -1.0), (0, 1.0), (1, -1.0), (1, 1.0), (2, -1.0), (2, 1.0)]
    # in turn around the face: consecutive corners one edge apart (2 of the 3 box coordinates shared)
    steps = np.abs(np.diff(np.concatenate([local, local[:, :1]], axis=1), axis=1)) > 1e-12
    assert np.all(steps.sum(axis=-1) == 1)
    stream = io.BytesIO()
    save_figure(fig, stream, "pdf")
    assert stream.getvalue()[:4] == b"%PDF"


def _stand_in(solution: Solution, scene: Scene | None, via_xi: np.ndarray | None) -> SimpleNamespace:
    """A solution whose problem has the given scene and via points."""
    values = {f.name: getattr(solution, f.name) for f in fields(solution)}
    n_dof = solution.trajectory.q.shape[-1]
    via = None if via_xi is None else SimpleNamespace(q=np.zeros((len(via_xi), n_dof)))
    values["problem"] = SimpleNamespace(robot=solution.problem.robot, gravity=solution.problem.gravity,
                                        scene=scene, via=via)  # fmt: skip
    values["via_xi"] = np.zeros(0) if via_xi is None else via_xi
    return SimpleNamespace(**values)


def _planar_scene(obstacles: Obstacles) -> Scene:
    """The planar 3R's links as capsules of radius 0.04 m along them, a sphere of 0.06 m at the tip."""
    return Scene(
        sphere_body=np.array([3]), sphere_center=np.array([[0.5, 0.0, 0.0]]), sphere_radius=np.array([0.06]),
        capsule_body=np.array([1, 2, 3]), capsule_a=np.zeros((3, 3)),
        capsule_b=np.column_stack([LENGTHS, np.zeros(3), np.zeros(3)]), capsule_radius=np.full(3, 0.04),
        primitive_links=("link3", "link1", "link2", "link3"), obstacles=obstacles,
        obstacle_names=tuple(f"obstacle[{k}]" for k in range(obstacles.n_obstacles)), margin=0.01,
    )  # fmt: skip


def test_a_task_with_obstacles_and_via_points_draws_them_by_itself(planar: Solution) -> None:
    obstacles = Obstacles(spheres=Spheres(center=np.array([[0.6, 0.9, 0.0]]), radius=np.array([0.2])))
    via_xi = np.array([0.3, 0.7])
    extra = ArmLayer(draw=lambda ax, view: None, label="a caller's layer", legend={"color": "k"})
    fig = figure_arm(_stand_in(planar, _planar_scene(obstacles), via_xi), layers=[extra])
    legend = [text.get_text() for text in fig.legends[0].get_texts()]
    assert legend[-5:-3] == ["obstacles", "collision bodies at start and goal"]
    assert legend[-3].startswith("closest approach") and legend[-2:] == ["via points", "a caller's layer"]
    np.testing.assert_allclose(_patch(fig, "obstacle-0").radius, 0.2, rtol=1e-15)
    assert _patch(fig, "obstacle-0").get_label() == "obstacle[0]"
    # the via points: the tip at t_k = ξ_k T, from the joint positions interpolated on the stored grid
    t, q = planar.trajectory.t, planar.trajectory.q
    times = via_xi * planar.T
    at = np.column_stack([np.interp(times, t, q[:, i]) for i in range(3)])
    tips = np.array([_planar3r_points(row)[-1] for row in at])  # closed form
    np.testing.assert_allclose(np.column_stack(_line(fig, "via-points").get_data()), tips, rtol=0, atol=1e-12)
    # within the linear interpolation's error (h²/8 · max|q̈|, ≤ 4.9e-6 m at this grid's tip) of the spline's tip
    exact = np.array([_planar3r_points(row)[-1] for row in planar.sample(times).q])
    np.testing.assert_allclose(tips, exact, rtol=0, atol=2e-5)
    for k in range(2):
        np.testing.assert_allclose(np.column_stack(_line(fig, f"via-pose-{k}").get_data()), _planar3r_points(at[k]),
                                   rtol=0, atol=1e-12)  # fmt: skip
        (label,) = [text for text in fig.axes[0].texts if text.get_gid() == f"via-label-{k}"]
        assert label.get_text() == f"via[{k}] (t = {times[k]:.3g} s)"
    # the robot's bodies at the start: link 1's capsule is the stadium of radius 0.04 about its segment
    start = _patch(fig, "body-0-1")  # the sphere is shape 0, the capsules follow
    link1 = _planar3r_points(q[0])[1:3]
    distance = _segment_distance(_vertices(start), *link1)
    assert np.all(distance <= 0.04 + 1e-8) and np.all(distance >= 0.04 * np.cos(np.pi / SECTION_POINTS) - 1e-8)
    assert start.get_facecolor()[3] == 0.0  # an outline only
    texts, boxes = text_boxes(fig)
    assert overlapping(texts, boxes) == [] and cut_off(fig, texts, boxes) == []


def test_the_closest_approach_is_the_segment_between_the_closest_points(planar: Solution) -> None:
    obstacles = Obstacles(spheres=Spheres(center=np.array([[0.6, 0.9, 0.0]]), radius=np.array([0.2])))
    scene = _planar_scene(obstacles)
    fig = figure_arm(_stand_in(planar, scene, None))
    # independently: the smallest signed distance over every stored sample, primitive and obstacle
    distances = scene_distances(planar.problem.robot, scene, planar.trajectory.q)  # (n_t, n_primitives, 1)
    sample, row, _ = np.unravel_index(int(np.argmin(distances)), distances.shape)
    closest = float(distances[sample, row, 0])
    ends = np.column_stack(_line(fig, "clearance").get_data())  # (2, 2): the robot's point, the obstacle's
    # both ends lie in the motion's plane (z = 0) here, so the drawn length is the distance itself (this sphere is
    # one the arm passes through: the distance is a penetration depth)
    assert closest < 0
    np.testing.assert_allclose(np.linalg.norm(ends[0] - ends[1]), -closest, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(ends[1] - [0.6, 0.9]), 0.2, rtol=0, atol=1e-12)  # on the sphere
    # the robot's end on the surface of the primitive that comes closest, posed at that sample
    poses = link_poses(planar.problem.robot, planar.trajectory.q[sample])
    if row == 0:  # the tip sphere: 0.5 m along link 3, radius 0.06
        gap = np.linalg.norm(ends[0] - (poses[2] @ [0.5, 0.0, 0.0, 1.0])[:2]) - 0.06
    else:  # a link's capsule along x of its body, radius 0.04
        a, b = poses[row - 1] @ [0.0, 0.0, 0.0, 1.0], poses[row - 1] @ [LENGTHS[row - 1], 0.0, 0.0, 1.0]
        s_ = np.clip((ends[0] - a[:2]) @ (b - a)[:2] / ((b - a)[:2] @ (b - a)[:2]), 0.0, 1.0)  # exact, closed form
        gap = np.linalg.norm(ends[0] - (a[:2] + s_ * (b - a)[:2])) - 0.04
    np.testing.assert_allclose(gap, 0.0, rtol=0, atol=1e-12)
    (label,) = [text for text in fig.axes[0].texts if text.get_gid() == "clearance-label"]
    assert label.get_text() == f"{1e3 * closest:.1f} mm"
    legend = [text.get_text() for text in fig.legends[0].get_texts()]
    t = planar.trajectory.t[sample]
    link = scene.primitive_links[row]
    assert legend[-1] == f"closest approach, {1e3 * closest:.1f} mm at t = {t:.3g} s: link '{link}' to obstacle[0]"


def test_without_a_scene_or_via_times_nothing_more_is_drawn(planar: Solution) -> None:
    for stand_in in (_stand_in(planar, None, None), _stand_in(planar, None, np.array([])),
                     _stand_in(planar, _planar_scene(Obstacles()), None)):  # fmt: skip
        fig = figure_arm(stand_in)
        assert not fig.axes[0].patches and not [line for line in fig.axes[0].lines if "via" in str(line.get_gid())]
        assert [text.get_text() for text in fig.legends[0].get_texts()][-1] == "tip path"
    # a solve with neither attribute (before the task keys land): the same figure as ever
    assert [text.get_text() for text in figure_arm(planar).legends[0].get_texts()][-1] == "tip path"


def test_the_3d_view_marks_via_points_and_wires_the_bodies(puma: Solution) -> None:
    n_dof = 6
    obstacles = Obstacles(spheres=Spheres(center=np.array([[0.6, 0.6, 0.2]]), radius=np.array([0.15])))
    scene = Scene(
        sphere_body=np.array([n_dof]), sphere_center=np.zeros((1, 3)), sphere_radius=np.array([0.05]),
        capsule_body=np.array([2]), capsule_a=np.zeros((1, 3)), capsule_b=np.array([[0.4, 0.0, 0.0]]),
        capsule_radius=np.array([0.04]), primitive_links=("link6", "link2"), obstacles=obstacles,
        obstacle_names=("obstacle[0]",), margin=0.01,
    )  # fmt: skip
    fig = figure_arm(_stand_in(puma, scene, np.array([0.5])), n_frames=3)
    ax = fig.axes[0]
    x, y, z = _line(fig, "via-points").get_data_3d()
    t, q = puma.trajectory.t, puma.trajectory.q
    at = np.array([np.interp(0.5 * puma.T, t, q[:, i]) for i in range(n_dof)])
    robot = puma.problem.robot
    np.testing.assert_allclose(np.column_stack([x, y, z])[0], tip_pose(robot, at)[:3, 3], rtol=0, atol=1e-12)
    gids = {c.get_gid() for c in ax.collections}
    assert {"obstacle-0", "body-0-0", "body-0-1", "body-1-0", "body-1-1"} <= gids
    (label,) = [text for text in ax.texts if text.get_gid() == "via-label-0"]
    assert label.get_text().strip() == f"via[0] (t = {0.5 * puma.T:.3g} s)"


def test_a_cylinder_is_drawn_as_its_rectangle_or_its_disc(planar: Solution) -> None:
    cylinders = Cylinders(
        a=np.array([[0.2, -0.9, 0.04], [-1.0, -0.8, -0.3]]),  # the first parallel to the plane, 0.04 m off it
        b=np.array([[0.7, -1.1, 0.04], [-1.0, -0.8, 0.3]]),  # the second across it, along z
        radius=np.array([0.08, 0.1]),
    )
    fig = figure_arm(planar, layers=[obstacle_layer(Obstacles(cylinders=cylinders))])
    rectangle = _vertices(_patch(fig, "obstacle-0"))
    # the section: the rectangle of the axis' length and 2 √(r² − d²) wide (the prism's inscribed 48-gons: -0.3 %)
    half_width = np.sqrt(0.08**2 - 0.04**2)
    distance = _segment_distance(rectangle, np.array([0.2, -0.9]), np.array([0.7, -1.1]))
    assert np.all(distance <= half_width + 1e-8)
    np.testing.assert_allclose(_area(rectangle), 2 * half_width * np.hypot(0.5, 0.2), rtol=5e-3)
    disc = _vertices(_patch(fig, "obstacle-1"))
    radius = np.linalg.norm(disc - [-1.0, -0.8], axis=1)  # an upright cylinder cut at its middle: its disc
    assert np.all(radius <= 0.1 + 1e-12) and np.all(radius >= 0.1 * np.cos(np.pi / SECTION_POINTS) - 1e-12)


def test_a_cylinder_in_3d_is_a_surface_inside_the_axes(puma: Solution) -> None:
    cylinders = Cylinders(a=np.array([[1.5, 1.5, 1.2]]), b=np.array([[1.5, 1.5, 1.8]]), radius=np.array([0.3]))
    fig = figure_arm(puma, n_frames=3, layers=[obstacle_layer(Obstacles(cylinders=cylinders))])
    ax = fig.axes[0]
    (drawn,) = [c for c in ax.collections if c.get_gid() == "obstacle-0"]
    assert isinstance(drawn, Poly3DCollection)
    limits = np.array([ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d()])
    assert np.all(limits[:, 1] >= [1.8, 1.8, 1.8])  # the rims' far points and the top disc
