"""MoveIt's planning scenes and motion-plan requests (docs, tasks: scene and request), on MotionBenchMaker's files as
published (tests/data/moveit): obstacles against the YAML's numbers computed here by another route, the start and goal
in chain order, and each malformed field named with its file and YAML path."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from data import DATA

from trajplan.errors import TaskError
from trajplan.io.moveit import read_request_file, read_scene_file
from trajplan.io.toml_task import moveit_task
from trajplan.problem.bind import build_problem, load_task_robot

MOVEIT = DATA / "moveit"
BOX_SCENE = MOVEIT / "box-scene0001.yaml"
SHELF_SCENE, SHELF_REQUEST = MOVEIT / "bookshelf-small-scene0001.yaml", MOVEIT / "bookshelf-small-request0001.yaml"
PANDA = MOVEIT / "panda_spherized.urdf"
CAN = "world.collision_objects[0]"  # the box scene's first object, the cylinder Can1
TASK = Path("task.toml")  # the task naming the file (messages about the file itself name the file)


def _scene(file: Path):
    return read_scene_file({"scene": str(file)}, file.parent, TASK)


def _axis_angle_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    """Rodrigues' formula from the quaternion's angle and axis: a route independent of the reader's product form."""
    norm = np.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    angle = 2.0 * np.arctan2(np.sqrt(x * x + y * y + z * z), w)
    if np.sqrt(x * x + y * y + z * z) == 0.0:
        return np.eye(3)
    k = np.array([x, y, z]) / np.sqrt(x * x + y * y + z * z)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def _objects(file: Path) -> dict[str, dict]:
    return {o["id"]: o for o in yaml.safe_load(file.read_text())["world"]["collision_objects"]}


def test_the_box_scene_gives_its_six_boxes_and_the_can() -> None:
    scene = _scene(BOX_SCENE)
    assert [(o.field, o.shape) for o in scene.obstacles] == [
        ("box-scene0001.yaml:Can1", "cylinder"),
        *((f"box-scene0001.yaml:{name}", "box") for name in ("base", "side_back", "side_cap", "side_front")),
        *((f"box-scene0001.yaml:{name}", "box") for name in ("side_left", "side_right")),
    ]
    cap = next(o for o in scene.obstacles if o.field.endswith("side_cap"))
    given = _objects(BOX_SCENE)["side_cap"]
    # The only box tilted about more than z: its quaternion has all four components non-zero.
    np.testing.assert_array_equal(cap.center, given["primitive_poses"][0]["position"])
    np.testing.assert_array_equal(cap.size, given["primitives"][0]["dimensions"])  # MoveIt's full edge lengths
    # Two routes to the same matrix in double precision differ by rounding: ~1e-16; 1e-12 catches any convention slip.
    np.testing.assert_allclose(
        cap.rotation, _axis_angle_matrix(*given["primitive_poses"][0]["orientation"]), rtol=0, atol=1e-12
    )


def test_a_cylinder_is_a_cylinder() -> None:
    scene = _scene(SHELF_SCENE)
    given = _objects(SHELF_SCENE)
    cylinders = [o for o in scene.obstacles if o.shape == "cylinder"]
    assert len(cylinders) == 3 and not any(o.shape == "capsule" for o in scene.obstacles)
    assert all(o.stands_for == "" for o in cylinders)  # itself: `trajplan check` names it "(cylinder)"
    for cylinder in cylinders:
        entry = given[cylinder.field.split(":", 1)[1]]
        height, radius = entry["primitives"][0]["dimensions"]
        pose = entry["primitive_poses"][0]
        R, p = _axis_angle_matrix(*pose["orientation"]), np.array(pose["position"])
        # The axis ends are the end discs' centres, ±height/2 along the primitive's z; the radius is MoveIt's.
        # Two routes to the same point in double precision: ~1e-16 m; 1e-12 catches any convention slip.
        np.testing.assert_allclose(cylinder.a, p - 0.5 * height * R[:, 2], rtol=0, atol=1e-12)
        np.testing.assert_allclose(cylinder.b, p + 0.5 * height * R[:, 2], rtol=0, atol=1e-12)
        assert cylinder.radius == radius


def test_the_object_pose_is_composed_with_the_primitive_pose(tmp_path: Path) -> None:
    file = tmp_path / "scene.yaml"
    q_object = [0.0, 0.0, float(np.sin(0.4)), float(np.cos(0.4))]
    q_primitive = [float(np.sin(0.3)), 0.0, 0.0, float(np.cos(0.3))]
    file.write_text(
        "world:\n  collision_objects:\n    - id: shelf\n"
        f"      pose: {{position: {{x: 1.0, y: 2.0, z: 3.0}}, orientation: {q_object}}}\n"
        "      primitives: [{type: 1, dimensions: [0.1, 0.2, 0.3]}, {type: SPHERE, dimensions: [0.05]},"
        " {type: 4, dimensions: [0.4, 0.1]}]\n"
        f"      primitive_poses: [{{position: [0.5, 0.0, 0.0], orientation: {q_primitive}}},"
        " {position: [0.0, 0.5, 0.0]}, {position: [0, 0, 0], orientation: [0, 0, 0, 2]}]\n"
    )
    box, sphere, cone = _scene(file).obstacles
    R_object, R_primitive = _axis_angle_matrix(*q_object), _axis_angle_matrix(*q_primitive)
    # Rotation about z by 0.8 rad: (0.5, 0, 0) goes to 0.5 (cos 0.8, sin 0.8, 0); tolerance as above.
    np.testing.assert_allclose(box.center, [1 + 0.5 * np.cos(0.8), 2 + 0.5 * np.sin(0.8), 3], rtol=0, atol=1e-12)
    np.testing.assert_allclose(box.rotation, R_object @ R_primitive, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sphere.center, [1 - 0.5 * np.sin(0.8), 2 + 0.5 * np.cos(0.8), 3], rtol=0, atol=1e-12)
    assert (box.field, sphere.shape, sphere.radius) == ("scene.yaml:shelf[0]", "sphere", 0.05)
    # A cone [height, radius] lies in the cylinder of its size: the same capsule (its quaternion normalised).
    assert (cone.shape, cone.stands_for, cone.radius) == ("capsule", "cone", 0.1)
    np.testing.assert_allclose([cone.a, cone.b], [[1, 2, 2.8], [1, 2, 3.2]], rtol=0, atol=1e-12)


def test_the_request_gives_start_and_goal_in_chain_order(tmp_path: Path) -> None:
    request = yaml.safe_load(SHELF_REQUEST.read_text())
    start_state = request["start_state"]["joint_state"]
    constraints = request["goal_constraints"][0]["joint_constraints"]
    # Written in reverse: the problem's vectors still follow the chain (panda_joint1 … 7), the fingers dropped.
    start_state["name"].reverse()
    start_state["position"].reverse()
    constraints.reverse()
    reversed_file = tmp_path / "request.yaml"
    reversed_file.write_text(yaml.safe_dump(request))
    problem = build_problem(task := moveit_task(reversed_file, PANDA, SHELF_SCENE), load_task_robot(task))
    chain = [f"panda_joint{i}" for i in range(1, 8)]
    given_start = dict(zip(start_state["name"], start_state["position"], strict=True))
    given_goal = {c["joint_name"]: c["position"] for c in constraints}
    np.testing.assert_array_equal(problem.start, [given_start[name] for name in chain])
    np.testing.assert_array_equal(problem.goal, [given_goal[name] for name in chain])
    assert problem.ignored_request_joints == ("panda_finger_joint2", "panda_finger_joint1")
    assert task.name == "request" and len(problem.scene.obstacle_names) == len(_scene(SHELF_SCENE).obstacles)


def test_the_task_s_own_motion_wins_over_the_request(tmp_path: Path) -> None:
    task_file = tmp_path / "task.toml"
    goal = [0.1, 0.2, 0.0, -1.0, 0.0, 1.5, 0.0]
    task_file.write_text(
        f'robot = "{PANDA.as_posix()}"\nrequest = "{SHELF_REQUEST.as_posix()}"\n[motion]\ngoal = {goal}\n'
    )
    problem = build_problem(task := moveit_task(SHELF_REQUEST, PANDA), load_task_robot(task))
    from trajplan.io.toml_task import load_task

    own = load_task(task_file)
    mixed = build_problem(own, load_task_robot(own))
    np.testing.assert_array_equal(mixed.start, problem.start)
    np.testing.assert_array_equal(mixed.goal, goal)


def _read_request(file: Path):
    return read_request_file({"request": str(file)}, file.parent, TASK)


@pytest.mark.parametrize(
    "old, new, field",
    [
        ("          dimensions: [0.7, 0.7, 0.04]\n    - primitive_poses", "    - primitive_poses",
         "world.collision_objects[1].primitives[0].dimensions"),
        ("dimensions: [0.14, 0.03]", "dimensions: [0.14, 0.03, 0.2]", f"{CAN}.primitives[0].dimensions"),
        ("dimensions: [0.14, 0.03]", "dimensions: [0.14, wide]", f"{CAN}.primitives[0].dimensions[1]"),
        ("type: cylinder", "type: torus", "world.collision_objects[0].primitives[0].type"),
        ("type: cylinder", "type: 7", "world.collision_objects[0].primitives[0].type"),
        ("orientation: [0, 0, 0.07406844364750122, 0.9972531602635496]", "orientation: [0, 0, 0, 0]",
         "world.collision_objects[0].primitive_poses[0].orientation"),
        ("    - id: Can1\n", "    - id: Can1\n      meshes: [{vertices: [[0, 0, 0]], triangles: [[0, 0, 0]]}]\n",
         "world.collision_objects[0].meshes"),
        ("id: Can1", "id: Can1\n      id: Can2", "line 34, column 7"),
    ],
)  # fmt: skip
def test_a_malformed_scene_names_the_file_and_the_yaml_path(tmp_path: Path, old: str, new: str, field: str) -> None:
    text = BOX_SCENE.read_text()
    assert old in text
    (file := tmp_path / "scene.yaml").write_text(text.replace(old, new, 1))
    with pytest.raises(TaskError) as caught:
        _scene(file)
    assert (caught.value.path, caught.value.field) == (file, field)
    assert str(caught.value).startswith(f"{file}: {field}: expected ") and "\n" not in str(caught.value)


def test_a_mesh_object_is_refused_naming_it(tmp_path: Path) -> None:
    text = BOX_SCENE.read_text().replace("    - id: Can1\n", "    - id: Can1\n      meshes: [{vertices: []}]\n")
    (file := tmp_path / "scene.yaml").write_text(text)
    with pytest.raises(TaskError, match="object 'Can1' has meshes"):
        _scene(file)


def test_a_request_joint_that_is_no_joint_of_the_robot_is_named_with_a_suggestion(tmp_path: Path) -> None:
    text = SHELF_REQUEST.read_text().replace("panda_finger_joint2]", "panda_fnger_joint2]")
    (file := tmp_path / "request.yaml").write_text(text)
    task = moveit_task(file, PANDA)
    with pytest.raises(TaskError) as caught:
        build_problem(task, load_task_robot(task))
    assert caught.value.path == file and caught.value.field == "start_state.joint_state.name[8]"
    assert "did you mean 'panda_finger_joint2'?" in str(caught.value)


@pytest.mark.parametrize(
    "old, new, field",
    [
        ("position: 1.", "position: one.", "goal_constraints[0].joint_constraints[0].position"),
        ("joint_constraints:", "position_constraints: []\n    joint_:", "goal_constraints[0].joint_constraints"),
        ("position: [", "position: [1, ", "start_state.joint_state.position"),
    ],
)  # fmt: skip
def test_a_malformed_request_names_the_file_and_the_yaml_path(tmp_path: Path, old: str, new: str, field: str) -> None:
    text = SHELF_REQUEST.read_text()
    assert old in text
    (file := tmp_path / "request.yaml").write_text(text.replace(old, new, 1))
    with pytest.raises(TaskError) as caught:
        _read_request(file)
    assert (caught.value.path, caught.value.field) == (file, field)
