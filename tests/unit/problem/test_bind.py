"""`build_problem`: the task bound to its robot, and each of its error branches naming the file and the field; the
limits from the URDF, a limits file and the task, and where each came from; rest torques beyond the efforts refused."""

from __future__ import annotations

from importlib.metadata import distribution
from pathlib import Path

import numpy as np
import pytest
from data import DATA, task_text

from trajplan.errors import InfeasibleTaskError, TaskError
from trajplan.io.toml_task import load_task, parse_task
from trajplan.problem.bind import build_problem
from trajplan.robot.model import replace_joint_data
from trajplan.robot.urdf import load_robot

ROOT = Path(__file__).resolve().parents[3]
IBM = ROOT / "robots" / "ibm7535.urdf"
TEXT = task_text("ibm-small.toml")
PANDA = Path(str(distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data/robots")))
PANDA = PANDA / "panda_description" / "urdf" / "panda.urdf"
PANDA_START = "[0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.5]"
PANDA_GOAL = "[1.0, 0.3, 0.4, -1.2, 0.5, 2.2, -0.5]"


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


# -------------------------------------------------------------------- limits from the URDF, a limits file and the task


def _panda_task(tmp_path: Path, body: str, name: str = "task.toml") -> Path:
    path = tmp_path / name
    path.write_text(
        f'name = "t"\nrobot = "{PANDA.as_posix()}"\n[motion]\nstart = {PANDA_START}\ngoal = {PANDA_GOAL}\n{body}'
    )
    return path


def _load_problem(path: Path):
    task = load_task(path)
    return build_problem(task, load_robot(task.robot_path, task.tip_link))


def test_the_tasks_limits_override_the_file(tmp_path: Path) -> None:
    path = _panda_task(tmp_path, "[limits]\nacceleration = { panda_joint2 = 3.0 }\n")
    path.write_text(f'limits_file = "{(DATA / "panda_joint_limits.yaml").as_posix()}"\n' + path.read_text())
    problem = _load_problem(path)
    assert problem.limits.acceleration[1] == 3.0 and problem.limits.acceleration[0] == 15.0
    assert problem.limit_sources["acceleration"][:2] == ("panda_joint_limits.yaml", "task")


def test_one_value_applies_to_every_joint(tmp_path: Path) -> None:
    problem = _load_problem(_panda_task(tmp_path, '[limits]\nacceleration = 10\njerk = "2*pi*100"\n'))
    np.testing.assert_array_equal(problem.limits.acceleration, np.full(7, 10.0))
    np.testing.assert_allclose(problem.limits.jerk, np.full(7, 200 * np.pi), rtol=1e-15)
    assert problem.limit_sources["jerk"] == ("task",) * 7 and problem.limit_sources["velocity"] == ("URDF",) * 7
    with pytest.raises(TaskError, match=r"limits\.acceleration: expected a positive number"):
        load_task(_panda_task(tmp_path, "[limits]\nacceleration = -1\n"))


def test_drake_acceleration_attributes_are_limits(tmp_path: Path) -> None:
    urdf = (DATA / "one_joint.urdf").read_text()
    assert "<limit " in urdf
    urdf = urdf.replace("<robot ", '<robot xmlns:drake="http://drake.mit.edu" ', 1)
    urdf = urdf.replace("<limit ", '<limit drake:acceleration="4.5" ', 1)
    (tmp_path / "drake.urdf").write_text(urdf)
    (tmp_path / "t.toml").write_text('name = "t"\nrobot = "drake.urdf"\n[motion]\nstart = [0.0]\ngoal = [1.0]\n')
    problem = _load_problem(tmp_path / "t.toml")
    assert problem.limits.acceleration[0] == 4.5
    assert problem.limit_sources["acceleration"] == ("URDF drake:acceleration",)
    assert problem.limit_sources["jerk"] == ("none",)


def test_coulomb_friction_counts_when_the_motion_must_leave_with_zero_acceleration(tmp_path: Path) -> None:
    # one joint without gravity torque: leaving the start needs |±Fs| ≤ τmax with "acceleration" ends only
    for ends, refused in (("acceleration", True), ("velocity", False)):
        (tmp_path / "t.toml").write_text(
            f'name = "t"\nrobot = "{(DATA / "one_joint.urdf").as_posix()}"\n[motion]\nstart = [0.0]\ngoal = [1.0]\n'
            f'ends = "{ends}"\n[limits]\neffort = [2.0]\n[dynamics]\ncoulomb = [2.5]\n'
        )
        if refused:
            with pytest.raises(InfeasibleTaskError, match="gravity torque with Coulomb friction"):
                _load_problem(tmp_path / "t.toml")
        else:
            _load_problem(tmp_path / "t.toml")
