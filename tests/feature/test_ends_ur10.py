"""The UR10 with its wrists at rest (start = goal): minimum time leaves them free, and the result keeps them still
(README §Refinement, ties). Slow: a 6-joint solve with the refinement (~40-100 s here)."""

from __future__ import annotations

from importlib.metadata import distribution
from pathlib import Path

import numpy as np
import pytest

from trajplan.io.toml_task import load_task
from trajplan.plan.solution import Solution
from trajplan.plan.solve import solve_problem
from trajplan.plan.verify import verify_solution
from trajplan.problem.bind import Problem, build_problem
from trajplan.robot.urdf import load_robot

ROBOTS = Path(str(distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data/robots")))
UR10 = ROBOTS / "ur_description" / "urdf" / "ur10_robot.urdf"


def _solved(tmp_path: Path, extra: str = "") -> tuple[Problem, Solution]:
    """The UR10 task with its wrists at rest (start = goal), ``extra`` TOML after its limits, bound and solved."""
    (tmp_path / "ur10.toml").write_text(
        f'name = "ur10"\nrobot = "{UR10.as_posix()}"\n[motion]\n'
        "start = [0.0, -1.2, 1.0, 0.0, 1.57, 0.0]\ngoal = [1.5, -1.0, 1.4, 0.0, 1.57, 0.0]\n"
        f"[limits]\nacceleration = 10\njerk = 100\n{extra}"
    )
    task = load_task(tmp_path / "ur10.toml")
    problem = build_problem(task, load_robot(task.robot_path))
    return problem, solve_problem(problem)


@pytest.mark.slow
def test_ur10_wrists_that_need_not_move_stay_within_a_milliradian(tmp_path: Path) -> None:
    problem, solution = _solved(tmp_path)
    q = solution.sample(np.linspace(0.0, solution.T, 4001)).q
    deviation = np.max(np.abs(q - problem.start), axis=0)
    assert np.all(deviation[3:] <= 1e-3), deviation
    assert verify_solution(solution).ok
    ends = solution.sample(np.array([0.0, solution.T]))
    assert np.max(np.abs(ends.qdd)) <= 1e-9


@pytest.mark.slow
def test_at_alpha_one_half_the_idle_wrists_rest_when_that_costs_under_a_thousandth(tmp_path: Path) -> None:
    # issue: at α < 1 the wrists swung out and back (0.07-0.17 rad here), gaining 3e-5 of J; the rule now puts them
    # back whenever that costs at most 0.1 % of J
    problem, solution = _solved(tmp_path, "[objective]\nalpha = 0.5\n")
    q = solution.sample(np.linspace(0.0, solution.T, 4001)).q
    assert np.all(np.max(np.abs(q - problem.start), axis=0)[3:] <= 1e-12)
    assert verify_solution(solution).ok
