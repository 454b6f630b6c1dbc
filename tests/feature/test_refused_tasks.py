"""Tasks refused before any search, through `check` and `solve`: a start equal to the goal (nothing to plan, exit 1),
and gravity beyond an effort limit at the start (infeasible, exit 3); neither writes anything."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from data import bound_problem, panda_task
from typer.testing import CliRunner

from trajplan.cli.app import app
from trajplan.errors import InfeasibleTaskError, TaskError


def test_start_equal_to_goal_is_nothing_to_plan(tmp_path: Path) -> None:
    path = panda_task(tmp_path, "", "t.toml")
    start = re.search(r"^start = (.*)$", path.read_text(), re.M).group(1)
    path.write_text(re.sub(r"^goal = .*$", f"goal = {start}", path.read_text(), flags=re.M))
    with pytest.raises(TaskError, match=r"motion\.goal: expected a goal different from the start \(nothing to plan\)"):
        bound_problem(path)
    for command in (["check", str(path)], ["solve", str(path), "-o", str(tmp_path / "out"), "-q"]):
        result = CliRunner().invoke(app, command)
        assert result.exit_code == 1 and "nothing to plan" in result.output
    assert not (tmp_path / "out").exists()  # refused before any generation: nothing written


def test_gravity_beyond_an_effort_limit_is_refused_before_the_search(tmp_path: Path) -> None:
    # The Panda's shoulder (joint 2) holds the arm against gravity: |G_2| = 12.27 N·m at the start (Pinocchio gives
    # the same torques: tests/reference), above an effort limit of 10 N·m.
    path = panda_task(tmp_path, "[limits]\neffort = { panda_joint2 = 10.0 }\n")
    with pytest.raises(InfeasibleTaskError, match=r"gravity torque of joint 'panda_joint2' exceeds its effort limit"):
        bound_problem(path)
    for command in (["check", str(path)], ["solve", str(path), "-o", str(tmp_path / "out"), "-q"]):
        result = CliRunner().invoke(app, command)
        assert result.exit_code == 3, result.output
        assert "at the start configuration" in result.output
    assert not (tmp_path / "out").exists()
