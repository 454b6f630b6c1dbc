"""End conditions of the profiles (README, ends): solves that start and stop with zero acceleration, against
Ruckig's time-optimal jerk-limited motion, and what `check` says of each. The spline families themselves, against
brute force: tests/unit/method/test_profile.py."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from ruckig import InputParameter, Ruckig, Trajectory

from trajplan.io.toml_task import load_task
from trajplan.method.profile import CompositeProfile, SplineProfile
from trajplan.plan.solve import solve_problem
from trajplan.plan.verify import verify_solution
from trajplan.problem.bind import build_problem
from trajplan.robot.urdf import load_robot

ROOT = Path(__file__).resolve().parents[2]
ONE_JOINT = ROOT / "tests" / "data" / "one_joint.urdf"  # τ = 0.5 q̈, no gravity torque


def _problem(tmp_path: Path, limits: str, ends: str):
    (tmp_path / "task.toml").write_text(
        f'name = "t"\nrobot = "{ONE_JOINT.as_posix()}"\n[motion]\nstart = [0.0]\ngoal = [1.2]\nends = "{ends}"\n'
        f"[limits]\n{limits}\n"
    )
    task = load_task(tmp_path / "task.toml")
    return build_problem(task, load_robot(task.robot_path))


def _ruckig(distance: float, v: float, a: float, j: float) -> float:
    inp = InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [distance]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
    trajectory = Trajectory(1)
    Ruckig(1).calculate(inp, trajectory)
    return trajectory.duration


# One joint, Δq = 1.2 rad. Ruckig's jerk-limited rest-to-rest motion (q̇ = q̈ = 0 at both ends) is the minimum T.
# Measured at the default 17 knots: T / T_Ruckig = 1.0116 and 1.0000.
KINEMATIC = [(1.0, 3.0, 20.0), (2.0, 3.0, 10.0)]


@pytest.mark.parametrize("v, a, j", KINEMATIC)
def test_acceleration_ends_start_and_stop_smoothly_near_ruckigs_minimum(
    tmp_path: Path, v: float, a: float, j: float
) -> None:
    problem = _problem(
        tmp_path, f"velocity = [{v}]\nacceleration = [{a}]\njerk = [{j}]\neffort = [1000.0]", "acceleration"
    )
    solution = solve_problem(problem)
    assert isinstance(solution.profile, SplineProfile) and solution.profile.ends == "acceleration"
    reference = _ruckig(1.2, v, a, j)
    assert reference * (1 - 1e-6) <= solution.T <= reference * 1.015
    ends = solution.sample(np.array([0.0, solution.T]))
    assert np.max(np.abs(ends.qd)) <= 1e-12 and np.max(np.abs(ends.qdd)) <= 1e-9
    # the jerk on a dense grid that includes the end intervals, and both one-sided values at every breakpoint
    t = np.linspace(0.0, solution.T, 100_001)
    assert np.max(np.abs(solution.sample(t).qddd)) <= j * (1 + 1e-6)
    assert solution.usage.jerk[0] <= 1 + 1e-9
    assert verify_solution(solution).ok


def test_the_search_alone_keeps_the_end_conditions_too(tmp_path: Path) -> None:
    problem = _problem(
        tmp_path, "velocity = [1.0]\nacceleration = [3.0]\njerk = [20.0]\neffort = [1000.0]", "acceleration"
    )
    from trajplan.io.toml_task import with_overrides

    problem = build_problem(with_overrides(problem.task, refine=False), problem.robot)
    solution = solve_problem(problem)
    assert isinstance(solution.profile, CompositeProfile) and solution.profile.ends == "acceleration"
    ends = solution.sample(np.array([0.0, solution.T]))
    assert np.max(np.abs(ends.qdd)) <= 1e-9
    assert np.max(np.abs(solution.sample(np.linspace(0.0, solution.T, 100_001)).qddd)) <= 20.0 * (1 + 1e-6)
    assert _ruckig(1.2, 1.0, 3.0, 20.0) * (1 - 1e-6) <= solution.T


def test_velocity_ends_keep_the_thesis_acceleration_step(tmp_path: Path) -> None:
    problem = _problem(tmp_path, "acceleration = [3.0]\neffort = [1000.0]", "velocity")
    solution = solve_problem(problem)
    # bang-bang: the acceleration jumps to its limit at t = 0 (T = 2√(Δq/a) within 0.5 %)
    assert 2 * np.sqrt(1.2 / 3.0) * 1.005 >= solution.T
    assert abs(solution.sample(np.array([0.0])).qdd[0, 0]) >= 0.9 * 3.0


def test_check_warns_of_the_unbounded_jerk_of_velocity_ends(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from trajplan.cli.app import app

    limits = "velocity = [1.0]\nacceleration = [3.0]\njerk = [20.0]\neffort = [1000.0]"
    for ends, warned in (("velocity", True), ("acceleration", False)):
        _problem(tmp_path, limits, ends)  # writes task.toml
        result = CliRunner().invoke(app, ["check", str(tmp_path / "task.toml")])
        assert result.exit_code == 0, result.output
        assert ("the jerk there is unbounded" in result.output) == warned
        assert f"ends: {ends}" in result.output
