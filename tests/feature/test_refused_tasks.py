"""Tasks refused before any search, through `check` and `solve`: a start equal to the goal (nothing to plan, exit 1),
and gravity beyond an effort limit at the start (infeasible, exit 3); neither writes anything."""

from __future__ import annotations

from importlib.metadata import distribution
from pathlib import Path

import pytest
from typer.testing import CliRunner

from trajplan.cli.app import app
from trajplan.errors import InfeasibleTaskError, TaskError
from trajplan.io.toml_task import load_task
from trajplan.problem.bind import build_problem
from trajplan.robot.urdf import load_robot

PANDA = Path(str(distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data/robots")))
PANDA = PANDA / "panda_description" / "urdf" / "panda.urdf"
START = "[0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.5]"
GOAL = "[1.0, 0.3, 0.4, -1.2, 0.5, 2.2, -0.5]"


def _task(tmp_path: Path, body: str, name: str = "task.toml") -> Path:
    path = tmp_path / name
    path.write_text(f'name = "t"\nrobot = "{PANDA.as_posix()}"\n[motion]\nstart = {START}\ngoal = {GOAL}\n{body}')
    return path


def _problem(path: Path):
    task = load_task(path)
    return build_problem(task, load_robot(task.robot_path, task.tip_link))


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
