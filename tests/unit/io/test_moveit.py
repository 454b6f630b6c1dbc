"""Limits from where users keep them (README, limits): a MoveIt joint_limits.yaml, one value for all joints, Drake's
URDF attributes, and where each limit came from; tasks refused before any search (start = goal, gravity)."""

from __future__ import annotations

from importlib.metadata import distribution
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from trajplan.cli.app import app
from trajplan.errors import InfeasibleTaskError, TaskError
from trajplan.io.toml_task import load_task
from trajplan.problem.bind import build_problem
from trajplan.robot.urdf import load_robot

ROOT = Path(__file__).resolve().parents[3]
DATA = ROOT / "tests" / "data"
PANDA = Path(str(distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data/robots")))
PANDA = PANDA / "panda_description" / "urdf" / "panda.urdf"
START = "[0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.5]"
GOAL = "[1.0, 0.3, 0.4, -1.2, 0.5, 2.2, -0.5]"
# Franka's published limits, as tests/data/panda_joint_limits.yaml gives them
VELOCITY = [2.175] * 4 + [2.61] * 3
ACCELERATION = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]
JERK = [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0]
EFFORT = [87.0] * 4 + [12.0] * 3


def _task(tmp_path: Path, body: str, name: str = "task.toml") -> Path:
    path = tmp_path / name
    path.write_text(f'name = "t"\nrobot = "{PANDA.as_posix()}"\n[motion]\nstart = {START}\ngoal = {GOAL}\n{body}')
    return path


def _problem(path: Path):
    task = load_task(path)
    return build_problem(task, load_robot(task.robot_path, task.tip_link))


def test_a_moveit_limits_file_gives_the_same_limits_as_typing_them(tmp_path: Path) -> None:
    path = _task(tmp_path, "", "file.toml")
    path.write_text(f'limits_file = "{(DATA / "panda_joint_limits.yaml").as_posix()}"\n' + path.read_text())
    from_file = _problem(path)
    typed = _problem(
        _task(
            tmp_path,
            f"[limits]\nvelocity = {VELOCITY}\nacceleration = {ACCELERATION}\njerk = {JERK}\neffort = {EFFORT}\n",
        )
    )
    for kind in ("lower", "upper", "velocity", "acceleration", "jerk", "effort"):
        np.testing.assert_array_equal(getattr(from_file.limits, kind), getattr(typed.limits, kind), err_msg=kind)
    np.testing.assert_array_equal(from_file.limits.jerk, JERK)
    assert from_file.limit_sources["acceleration"] == ("panda_joint_limits.yaml",) * 7
    assert typed.limit_sources["acceleration"] == ("task",) * 7
    assert from_file.limit_sources["lower"] == ("URDF",) * 7
    assert from_file.ignored_limit_joints == ("panda_finger_joint1",)


def test_the_tasks_limits_override_the_file(tmp_path: Path) -> None:
    path = _task(tmp_path, "[limits]\nacceleration = { panda_joint2 = 3.0 }\n")
    path.write_text(f'limits_file = "{(DATA / "panda_joint_limits.yaml").as_posix()}"\n' + path.read_text())
    problem = _problem(path)
    assert problem.limits.acceleration[1] == 3.0 and problem.limits.acceleration[0] == 15.0
    assert problem.limit_sources["acceleration"][:2] == ("panda_joint_limits.yaml", "task")


def test_one_value_applies_to_every_joint(tmp_path: Path) -> None:
    problem = _problem(_task(tmp_path, '[limits]\nacceleration = 10\njerk = "2*pi*100"\n'))
    np.testing.assert_array_equal(problem.limits.acceleration, np.full(7, 10.0))
    np.testing.assert_allclose(problem.limits.jerk, np.full(7, 200 * np.pi), rtol=1e-15)
    assert problem.limit_sources["jerk"] == ("task",) * 7 and problem.limit_sources["velocity"] == ("URDF",) * 7
    with pytest.raises(TaskError, match=r"limits\.acceleration: expected a positive number"):
        load_task(_task(tmp_path, "[limits]\nacceleration = -1\n"))


def test_drake_acceleration_attributes_are_limits(tmp_path: Path) -> None:
    urdf = (DATA / "one_joint.urdf").read_text()
    assert "<limit " in urdf
    urdf = urdf.replace("<robot ", '<robot xmlns:drake="http://drake.mit.edu" ', 1)
    urdf = urdf.replace("<limit ", '<limit drake:acceleration="4.5" ', 1)
    (tmp_path / "drake.urdf").write_text(urdf)
    (tmp_path / "t.toml").write_text('name = "t"\nrobot = "drake.urdf"\n[motion]\nstart = [0.0]\ngoal = [1.0]\n')
    problem = _problem(tmp_path / "t.toml")
    assert problem.limits.acceleration[0] == 4.5
    assert problem.limit_sources["acceleration"] == ("URDF drake:acceleration",)
    assert problem.limit_sources["jerk"] == ("none",)


@pytest.mark.parametrize(
    "yaml_text, field",
    [
        ("joint_limits: [1, 2]\n", "joint_limits"),
        ("joint_limits:\n  panda_joint1:\n    has_velocity_limits: true\n", "joint_limits.panda_joint1.max_velocity"),
        ("joint_limits:\n  panda_joint1:\n    max_speed: 3\n", "joint_limits.panda_joint1.max_speed"),
        (
            "joint_limits:\n  panda_joint1:\n    has_jerk_limits: yes please\n",
            "joint_limits.panda_joint1.has_jerk_limits",
        ),
        (
            "joint_limits:\n  panda_joint1:\n    has_effort_limits: true\n    max_effort: -3\n",
            "joint_limits.panda_joint1.max_effort",
        ),
        ("joint_limits: {panda_joint1: {has_velocity_limits: true, max_velocity: [1}\n", "line 1"),
        ("planner: rrt\njoint_limits: {}\n", "planner"),
    ],
)
def test_a_bad_limits_file_names_the_file_and_the_field(tmp_path: Path, yaml_text: str, field: str) -> None:
    (tmp_path / "limits.yaml").write_text(yaml_text)
    path = _task(tmp_path, "")
    path.write_text('limits_file = "limits.yaml"\n' + path.read_text())
    with pytest.raises(TaskError) as caught:
        load_task(path)
    assert str(caught.value).startswith(f"{tmp_path / 'limits.yaml'}: {field}")


def test_a_missing_limits_file_is_the_tasks_error(tmp_path: Path) -> None:
    path = _task(tmp_path, "")
    path.write_text('limits_file = "nowhere.yaml"\n' + path.read_text())
    with pytest.raises(TaskError, match=r"task\.toml: limits_file: expected an existing MoveIt joint_limits\.yaml"):
        load_task(path)


def test_start_equal_to_goal_is_nothing_to_plan(tmp_path: Path) -> None:
    path = tmp_path / "t.toml"
    path.write_text(f'name = "t"\nrobot = "{PANDA.as_posix()}"\n[motion]\nstart = {START}\ngoal = {START}\n')
    with pytest.raises(TaskError, match=r"motion\.goal: expected a goal different from the start \(nothing to plan\)"):
        _problem(path)
    for command in (["check", str(path)], ["solve", str(path), "-o", str(tmp_path / "out"), "-q"]):
        result = CliRunner().invoke(app, command)
        assert result.exit_code == 1 and "nothing to plan" in result.output
    assert not (tmp_path / "out").exists()  # refused before any generation: nothing written


def test_gravity_beyond_an_effort_limit_is_refused_before_the_search(tmp_path: Path) -> None:
    # The Panda's shoulder (joint 2) holds the arm against gravity: |G_2| = 12.27 N·m at the start (Pinocchio gives
    # the same torques: tests/reference), above an effort limit of 10 N·m.
    path = _task(tmp_path, "[limits]\neffort = { panda_joint2 = 10.0 }\n")
    with pytest.raises(InfeasibleTaskError, match=r"gravity torque of joint 'panda_joint2' exceeds its effort limit"):
        _problem(path)
    for command in (["check", str(path)], ["solve", str(path), "-o", str(tmp_path / "out"), "-q"]):
        result = CliRunner().invoke(app, command)
        assert result.exit_code == 3, result.output
        assert "at the start configuration" in result.output
    assert not (tmp_path / "out").exists()


def test_coulomb_friction_counts_when_the_motion_must_leave_with_zero_acceleration(tmp_path: Path) -> None:
    # one joint without gravity torque: leaving the start needs |±Fs| ≤ τmax with "acceleration" ends only
    for ends, refused in (("acceleration", True), ("velocity", False)):
        (tmp_path / "t.toml").write_text(
            f'name = "t"\nrobot = "{(DATA / "one_joint.urdf").as_posix()}"\n[motion]\nstart = [0.0]\ngoal = [1.0]\n'
            f'ends = "{ends}"\n[limits]\neffort = [2.0]\n[dynamics]\ncoulomb = [2.5]\n'
        )
        if refused:
            with pytest.raises(InfeasibleTaskError, match="gravity torque with Coulomb friction"):
                _problem(tmp_path / "t.toml")
        else:
            _problem(tmp_path / "t.toml")
