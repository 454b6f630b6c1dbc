"""The robot in its cell (README §Via points and obstacles): the scene built from a task, its distances and their
joint Jacobians, and what the task's [[obstacle]] and [collision] keys refuse. (Their parsing, and [[motion.via]]'s:
tests/unit/io/test_toml_task.py; via points in the chromosome: tests/unit/method/test_chromosome.py.)

Independent references: the scene's primitives against `dynamics.collision_poses` (itself checked against
Pinocchio's geometry placements in tests/unit/robot/test_dynamics.py), the Jacobians against central differences, a
box's containing capsule against its corners, the distances against brute-force point sampling.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from trajplan.errors import InfeasibleTaskError, RobotError, TaskError
from trajplan.io.toml_task import load_task
from trajplan.problem.bind import build_problem
from trajplan.robot.collision import scene_distance_jacobians, scene_distances, scene_primitives
from trajplan.robot.dynamics import collision_poses
from trajplan.robot.urdf import load_robot

DATA = Path(__file__).resolve().parents[2] / "data"
ARM = DATA / "collision_arm.urdf"  # revolute, revolute, prismatic; boxes, spheres, cylinders, a mesh-only link
L3_SPHERES = '[[collision.link]]\nname = "l3"\nspheres = [[0.05, 0, 0, 0.03], [0.1, 0.01, 0, 0.02]]\n'
OBSTACLES = """
[[obstacle]]
shape = "sphere"
center = [0.3, 0.2, 0.4]
radius = 0.1
[[obstacle]]
shape = "box"
center = [-0.2, 0.3, 0.5]
size = [0.2, 0.1, 0.3]
rpy = [0.3, -0.2, 0.5]
[[obstacle]]
shape = "capsule"
a = [0.2, -0.3, 0.2]
b = [0.1, -0.2, 0.7]
radius = 0.05
"""


def _problem(tmp_path: Path, body: str, start: str = "[0.1, 0.2, 0.0]", goal: str = "[1.0, -0.5, 0.05]"):
    path = tmp_path / "task.toml"
    path.write_text(f'robot = "{ARM}"\n[motion]\nstart = {start}\ngoal = {goal}\n{body}')
    task = load_task(path)
    return build_problem(task, load_robot(task.robot_path))


def test_the_scene_poses_the_urdf_primitives_as_collision_poses_does(tmp_path: Path) -> None:
    problem = _problem(tmp_path, OBSTACLES + L3_SPHERES)
    model, scene = problem.robot, problem.scene
    q = np.random.default_rng(3).uniform(-1, 1, (7, model.n_dof))
    spheres, capsules = scene_primitives(model, scene, q)
    poses = collision_poses(model, q)  # (7, n_primitives, 4, 4)
    geometry = model.collision
    moving = [k for k in range(geometry.n_primitives) if geometry.body[k] > 0 and geometry.link[k] != "l3"]
    urdf_spheres = [k for k in moving if geometry.kind[k] == "sphere"]
    np.testing.assert_allclose(
        spheres.center[:, : len(urdf_spheres)], poses[:, urdf_spheres][..., :3, 3], rtol=0, atol=1e-12
    )
    carried = [k for k in moving if geometry.kind[k] in ("box", "capsule")]  # the scene's capsules, in order
    for n, k in enumerate(carried):
        if geometry.kind[k] == "box":
            continue  # its containing capsule: next test
        # a cylinder's capsule: its axis is ±length/2 along the primitive's z
        half = 0.5 * geometry.size[k, 1] * poses[:, k, :3, 2]
        centre = 0.5 * (capsules.a[:, n] + capsules.b[:, n])
        np.testing.assert_allclose(centre, poses[:, k, :3, 3], rtol=0, atol=1e-12)
        np.testing.assert_allclose(capsules.b[:, n] - centre, half, rtol=0, atol=1e-12)
    # the task's spheres for l3, in l3's frame, replace its (mesh) geometry
    assert scene.primitive_links.count("l3") == 2
    assert dict(problem.link_geometry)["l3"] == "task: 2 sphere(s)"


def test_a_robot_box_is_carried_by_a_capsule_that_contains_it(tmp_path: Path) -> None:
    problem = _problem(tmp_path, OBSTACLES + L3_SPHERES)
    model, scene, geometry = problem.robot, problem.scene, problem.robot.collision
    q = np.zeros(model.n_dof)
    poses = collision_poses(model, q)
    spheres, capsules = scene_primitives(model, scene, q)
    boxes = [k for k in range(geometry.n_primitives) if geometry.kind[k] == "box" and geometry.body[k] > 0]
    assert boxes  # l2 and finger_a carry boxes
    corners = np.array(np.meshgrid([-0.5, 0.5], [-0.5, 0.5], [-0.5, 0.5])).reshape(3, -1).T
    for k in boxes:
        points = (poses[k, :3, :3] @ (corners * geometry.size[k]).T).T + poses[k, :3, 3]
        n = [i for i, link in enumerate(scene.primitive_links) if link == geometry.link[k]][-1] - spheres.center.shape[
            0
        ]
        a, b, r = capsules.a[n], capsules.b[n], capsules.radius[n]
        t = np.clip((points - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
        gap = np.linalg.norm(points - (a + t[:, None] * (b - a)), axis=1)
        assert np.all(gap <= r + 1e-12)  # every corner inside: the box is inside (both are convex)
        assert np.isclose(gap.max(), r)  # and the capsule is the tightest about its axis


def test_distance_jacobians_equal_central_differences(tmp_path: Path) -> None:
    problem = _problem(tmp_path, OBSTACLES + L3_SPHERES)
    model, scene = problem.robot, problem.scene
    q = np.random.default_rng(7).uniform(-1.5, 1.5, (9, model.n_dof))
    d, dd = scene_distance_jacobians(model, scene, q)
    np.testing.assert_array_equal(d, scene_distances(model, scene, q))
    step = 1e-6
    numeric = np.stack(
        [(scene_distances(model, scene, q + step * e) - scene_distances(model, scene, q - step * e)) / (2 * step)
         for e in np.eye(model.n_dof)], axis=-1,
    )  # fmt: skip
    # central differences of a smooth function: truncation ~δ² ≈ 1e-12, rounding ~ε/δ ≈ 1e-10
    np.testing.assert_allclose(dd, numeric, rtol=0, atol=1e-8)


def test_scene_distances_match_brute_force_sampling_of_the_shapes(tmp_path: Path) -> None:
    problem = _problem(tmp_path, OBSTACLES + L3_SPHERES)
    model, scene = problem.robot, problem.scene
    q = np.array([0.4, -0.3, 0.02])
    d = scene_distances(model, scene, q)
    spheres, capsules = scene_primitives(model, scene, q)
    rng = np.random.default_rng(11)
    # The robot sphere 0 against the sphere obstacle: sample both surfaces densely.
    c, r = spheres.center[0], spheres.radius[0]
    u = rng.normal(size=(200_000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    o = scene.obstacles.spheres
    gap = np.linalg.norm(c - o.center[0]) - r - o.radius[0]
    assert d[0, 0] == pytest.approx(gap, abs=1e-12)
    surface = o.center[0] + o.radius[0] * u
    brute = np.min(np.linalg.norm(surface - c, axis=1)) - r
    assert brute >= d[0, 0] - 1e-12 and brute - d[0, 0] < 1e-3  # sampled: at least, and close to, the exact one


def test_an_unknown_link_in_collision_link_is_refused(tmp_path: Path) -> None:
    with pytest.raises(TaskError, match=r"collision\.link\[0\]\.name: expected a link of collision_arm\.urdf"):
        _problem(tmp_path, OBSTACLES + '[[collision.link]]\nname = "nope"\nspheres = [[0, 0, 0, 0.1]]\n')


def test_a_mesh_only_link_s_mesh_is_read_when_there_are_obstacles(tmp_path: Path) -> None:
    # l3's mesh is named package://example-robot-data/… relative to no folder above tests/data: it is not found
    with pytest.raises(RobotError, match=r"collision_arm\.urdf: link 'l3' <collision> <mesh filename=.*wrist3\.stl"):
        _problem(tmp_path, OBSTACLES)
    assert _problem(tmp_path, "").scene is None  # without obstacles no mesh is read


def test_a_goal_inside_an_obstacle_is_infeasible_naming_link_and_obstacle(tmp_path: Path) -> None:
    problem = _problem(tmp_path, OBSTACLES + L3_SPHERES)
    # a small sphere obstacle right on the centre of one of l3's spheres at the goal (not at the start)
    spheres, _ = scene_primitives(problem.robot, problem.scene, problem.goal)
    centre = ", ".join(f"{x:.6f}" for x in spheres.center[-1])
    body = f'[[obstacle]]\nshape = "sphere"\ncenter = [{centre}]\nradius = 0.01\n' + L3_SPHERES
    # the message names the task file first, as every refusal does
    with pytest.raises(
        InfeasibleTaskError,
        match=r"\.toml: motion\.goal: link '\w+' is inside obstacle\[0\] \(sphere\)",  # noqa: E501
    ):
        _problem(tmp_path, body)
