"""The local refinement in whole solves (README §Refinement): a default solve reaches the closed-form minimum time
and is never worse than the search; without it the search alone is the result; a joint that need not move stays
still. The refinement's own steps, against Pinocchio and central differences: tests/unit/plan/test_refine.py."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from data import one_joint_problem

from trajplan.io.toml_task import load_task, with_overrides
from trajplan.method.profile import SplineProfile
from trajplan.plan.solve import folding_joints, solve_problem
from trajplan.plan.verify import verify_solution
from trajplan.problem.bind import build_problem
from trajplan.robot.urdf import load_robot

ROOT = Path(__file__).resolve().parents[2]


# One joint, τ = I q̈ (I = 0.5 kg·m²), Δq = 1.2 rad, the thesis's ends (q̈ free at t = 0, T); each optimum is
# bang-bang, which the spline approaches as its knots double (the bound: 0.5 %; measured 0.20-0.26 % at
# 17 knots, 0.07-0.15 % at 33).
CLOSED_FORMS = [
    ("acceleration = [3.0]\neffort = [1000.0]", 2 * np.sqrt(1.2 / 3.0)),  # T = 2√(Δq/a)
    ("velocity = [1.0]\nacceleration = [3.0]\neffort = [1000.0]", 1.2 / 1.0 + 1.0 / 3.0),  # trapezoid Δq/v + v/a
    ("effort = [4.0]", 2 * np.sqrt(1.2 * 0.5 / 4.0)),  # T = 2√(Δq I/τ)
]


@pytest.mark.parametrize("limits, expected", CLOSED_FORMS)
def test_a_default_solve_reaches_the_closed_form_and_is_never_worse_than_the_search(
    tmp_path: Path, limits: str, expected: float
) -> None:
    problem = one_joint_problem(tmp_path, limits)  # the task's defaults: a small search, then the refinement
    solution = solve_problem(problem)
    assert isinstance(solution.profile, SplineProfile)
    assert expected <= solution.T <= expected * 1.005
    assert solution.history.search_J >= solution.J  # never worse than the search alone
    assert verify_solution(solution).ok
    stages = solution.history.stages
    assert stages and all(s.status == "converged" for s in stages) and stages[-1].knots <= 33


def test_without_refinement_the_search_alone_is_the_result(tmp_path: Path) -> None:
    problem = one_joint_problem(tmp_path, CLOSED_FORMS[0][0])
    problem = build_problem(with_overrides(problem.task, refine=False, population=20, generations=10), problem.robot)
    solution = solve_problem(problem)
    assert not isinstance(solution.profile, SplineProfile) and solution.history.stages == ()
    assert solution.history.search_J == solution.J
    assert CLOSED_FORMS[0][1] * 1.005 < solution.T  # the thesis's profile cannot follow a bang-bang motion


def test_a_joint_that_need_not_move_stays_still(tmp_path: Path) -> None:
    # Minimum time on the planar 3R with kinematic limits only (the efforts are far: folding the arm to lower its
    # inertia would gain nothing): joint 3 starts and ends at 0, and nothing in J holds it there, since only the
    # slowest joint sets T. The result moves it less than 1e-3 rad (README §Refinement, ties).
    robot = ROOT / "robots" / "planar3r.urdf"
    (tmp_path / "task.toml").write_text(
        f'name = "t"\nrobot = "{robot.as_posix()}"\ngravity = [0.0, 0.0, 0.0]\n[motion]\nstart = [0.0, -1.0, 0.0]\n'
        "goal = [2.0, 0.0, 0.0]\n[limits]\nacceleration = 8.0\njerk = [10.0, 15.0, 20.0]\neffort = 1e4\n"
    )
    task = load_task(tmp_path / "task.toml")
    solution = solve_problem(build_problem(task, load_robot(task.robot_path)))
    q = solution.sample(np.linspace(0.0, solution.T, 4001)).q
    assert np.max(np.abs(q[:, 2])) <= 1e-3
    assert verify_solution(solution).ok


@pytest.mark.filterwarnings("ignore::trajplan.robot.chain.InertiaWarning")  # the thesis's PUMA inertias, by design
def test_the_joints_folded_are_those_without_limits_that_gravity_sees() -> None:
    # Example 4: joint 1's axis is vertical (no fold changes a gravity torque), joints 2-4 carry the arm; example 1's
    # IBM 7535 has only vertical axes; example 5's PUMA has position limits on every joint.
    folded = {}
    for name in ("ex4-puma560-4dof", "ex1-ibm7535-alpha0.5", "ex5-puma560"):
        task = load_task(ROOT / "tasks" / "thesis" / f"{name}.toml")
        folded[name] = folding_joints(build_problem(task, load_robot(task.robot_path))).tolist()
    assert folded == {
        "ex4-puma560-4dof": [False, True, True, True],
        "ex1-ibm7535-alpha0.5": [False, False],
        "ex5-puma560": [False] * 6,
    }


def test_the_starts_refined_are_counted_and_the_search_alone_refines_none() -> None:
    task = load_task(ROOT / "tasks" / "thesis" / "ex1-ibm7535-alpha0.5.toml")
    robot = load_robot(task.robot_path)
    refined = solve_problem(build_problem(with_overrides(task, population=20, generations=10), robot))
    assert refined.history.basins >= 1 and refined.history.stages
    alone = solve_problem(build_problem(with_overrides(task, refine=False, population=20, generations=10), robot))
    assert alone.history.basins == 0


@pytest.mark.filterwarnings("ignore::trajplan.robot.chain.InertiaWarning")
def test_example_4_reaches_the_folded_optimum() -> None:
    # J* = 0.1605 folds the arm (joints 2-4 up to 3 rad from the start); the straight line's basins end at 0.1775
    # (README §Refinement, folded basins). Measured 0.16077 on seeds 0-3, about 2 s a solve. Refined from the folded
    # profile itself instead of from where its screen ended, the same basin's bottom was 0.1691.
    task = load_task(ROOT / "tasks" / "thesis" / "ex4-puma560-4dof.toml")
    solution = solve_problem(build_problem(task, load_robot(task.robot_path)))
    assert solution.J <= 0.1610 and solution.history.basins >= 3
    assert verify_solution(solution).ok
