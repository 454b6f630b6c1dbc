"""A MoveIt joint_limits.yaml (README, limits): the same limits as typing them into the task, and a bad or missing
file named with its field. How its limits combine with the URDF's and the task's: tests/unit/problem/test_bind.py."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from data import DATA, bound_problem, panda_task

from trajplan.errors import TaskError
from trajplan.io.toml_task import load_task

# Franka's published limits, as tests/data/panda_joint_limits.yaml gives them
VELOCITY = [2.175] * 4 + [2.61] * 3
ACCELERATION = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]
JERK = [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0]
EFFORT = [87.0] * 4 + [12.0] * 3


def test_a_moveit_limits_file_gives_the_same_limits_as_typing_them(tmp_path: Path) -> None:
    path = panda_task(tmp_path, "", "file.toml")
    path.write_text(f'limits_file = "{(DATA / "panda_joint_limits.yaml").as_posix()}"\n' + path.read_text())
    from_file = bound_problem(path)
    typed = bound_problem(
        panda_task(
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
    path = panda_task(tmp_path, "")
    path.write_text('limits_file = "limits.yaml"\n' + path.read_text())
    with pytest.raises(TaskError) as caught:
        load_task(path)
    assert str(caught.value).startswith(f"{tmp_path / 'limits.yaml'}: {field}")


def test_a_missing_limits_file_is_the_tasks_error(tmp_path: Path) -> None:
    path = panda_task(tmp_path, "")
    path.write_text('limits_file = "nowhere.yaml"\n' + path.read_text())
    with pytest.raises(TaskError, match=r"task\.toml: limits_file: expected an existing MoveIt joint_limits\.yaml"):
        load_task(path)
