"""`build_problem`: the task bound to its robot, and each of its error branches naming the file and the field."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from data import task_text

from trajplan.errors import TaskError
from trajplan.io.toml_task import parse_task
from trajplan.problem.bind import build_problem
from trajplan.robot.model import replace_joint_data
from trajplan.robot.urdf import load_robot

ROOT = Path(__file__).resolve().parents[3]
IBM = ROOT / "robots" / "ibm7535.urdf"
TEXT = task_text("ibm-small.toml")


def _task(tmp_path: Path, old: str = "", new: str = ""):
    assert old in TEXT
    return parse_task(TEXT.replace(old, new, 1), tmp_path / "task.toml")


def test_a_valid_task_is_resolved_in_chain_order(tmp_path: Path) -> None:
    task = _task(
        tmp_path, "[objective]", "[limits]\njerk = { j2 = 40 }\n\n[dynamics]\nviscous = [0.5, 0.25]\n\n[objective]"
    )
    robot = load_robot(IBM)
    problem = build_problem(task, robot)
    np.testing.assert_array_equal(problem.start, [0.0, 0.689])
    np.testing.assert_array_equal(problem.goal, [0.433, -0.689])
    limits = problem.limits
    np.testing.assert_array_equal(limits.effort, robot.effort)  # the URDF's 25 and 9 N·m
    np.testing.assert_array_equal(limits.jerk, [np.inf, 40.0])  # a partial table overrides only j2
    np.testing.assert_array_equal(limits.acceleration, [np.inf, np.inf])  # none unless the task gives one
    np.testing.assert_array_equal(problem.robot.viscous, [0.5, 0.25])
    # The 6 kg payload is attached to the tip body; the robot it was built from is unchanged.
    assert problem.robot.masses[-1] == pytest.approx(robot.masses[-1] + 6.0, rel=1e-15)
    assert problem.alpha == 0.5 and problem.beta == 1.0
    np.testing.assert_array_equal(problem.gravity, [0.0, 0.0, -9.81])


ERRORS = [
    # (replace this, with that, the field the message names, a part of what it expects)
    ("start = [0.0, 0.689]", "start = { j1 = 0.0, j2 = 0.689, j3 = 0.0 }", "motion.start", "joints of the robot"),
    ("goal = [0.433, -0.689]", "goal = { j1 = 0.4 }", "motion.goal", ""),
    ("[objective]", "[limits]\nvelocity = { j9 = 1.0 }\n\n[objective]", "limits.velocity", "joints of the robot"),
    ("[objective]", "[limits]\nlower = [0.5, -3.0]\n\n[objective]", "motion.start[0]", "within the position limits"),
    ("[objective]", "[limits]\nupper = [0.3, 3.0]\n\n[objective]", "motion.goal[0]", "of joint 'j1'"),
    (
        "[objective]",
        "[limits]\nlower = { j2 = 2.0 }\nupper = [1.0, 1.0]\n\n[objective]",
        "limits.lower",
        "lower < upper",
    ),
    ("alpha = 0.5", "alpha = 0.5\nbeta = 0.5", "objective.beta", "velocity limit"),
]


@pytest.mark.parametrize(("old", "new", "field", "expected"), ERRORS)
def test_errors_name_the_file_and_the_field(tmp_path: Path, old: str, new: str, field: str, expected: str) -> None:
    task = _task(tmp_path, old, new)
    with pytest.raises(TaskError) as info:
        build_problem(task, load_robot(IBM))
    assert info.value.path == tmp_path / "task.toml" and info.value.field == field
    assert str(info.value).startswith(f"{tmp_path / 'task.toml'}: {field}: expected ")
    assert expected in str(info.value)


def test_every_joint_needs_an_effort_limit(tmp_path: Path) -> None:
    robot = load_robot(IBM)
    unlimited = replace_joint_data(robot, effort=np.array([25.0, np.inf]))  # as a URDF placeholder effort="0" reads
    with pytest.raises(TaskError, match=r"limits\.effort: expected an effort limit for every joint.*'j2'"):
        build_problem(_task(tmp_path), unlimited)
    # ... which the task may give
    fixed = _task(tmp_path, "[objective]", "[limits]\neffort = { j2 = 9.0 }\n\n[objective]")
    np.testing.assert_array_equal(build_problem(fixed, unlimited).limits.effort, [25.0, 9.0])
