"""End conditions of the profiles (README, ends): the spline families at rest, and solves that start and stop with
zero acceleration, against brute force and Ruckig's time-optimal jerk-limited motion."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from ruckig import InputParameter, Ruckig, Trajectory
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq

from trajplan.io.toml_task import load_task
from trajplan.method.profile import (
    CompositeProfile,
    SplineProfile,
    breakpoint_jerk,
    family_basis,
    knot_crossing_samples,
    motion_slope_minimum,
    profile_derivatives,
    resample_spline,
    rest_spline,
    spline_profile_derivatives,
    spline_range,
)
from trajplan.plan.solve import solve_problem
from trajplan.plan.verify import verify_solution
from trajplan.problem.bind import build_problem
from trajplan.robot.urdf import load_robot
from trajplan.terms import ENDS

ROOT = Path(__file__).resolve().parents[2]
ONE_JOINT = ROOT / "tests" / "data" / "one_joint.urdf"  # τ = 0.5 q̈, no gravity torque
FINE = np.linspace(0.0, 1.0, 200_001)  # brute-force grid: Δξ = 5e-6


@pytest.mark.parametrize("n_knots", [2, 3, 5, 9, 17])
def test_acceleration_family_interpolates_and_rests_with_zero_acceleration(n_knots: int) -> None:
    family = rest_spline(n_knots, "acceleration")
    knots = np.linspace(0.0, 1.0, n_knots)
    basis = family_basis(family, knots)
    np.testing.assert_allclose(basis[0], np.eye(n_knots), rtol=0, atol=1e-13)  # cardinal: through the knots
    ends = family_basis(family, np.array([0.0, 1.0]))
    assert np.max(np.abs(ends[1])) <= 1e-12 and np.max(np.abs(ends[2])) <= 1e-11  # S' = S'' = 0 at both ends
    # C²: value, slope and curvature of the piece on the left equal those of the piece on the right at every break
    c, widths = family.coefficients, family.widths
    for g in range(widths.size - 1):
        s = widths[g]
        left = [((c[0, g] * s + c[1, g]) * s + c[2, g]) * s + c[3, g], (3 * c[0, g] * s + 2 * c[1, g]) * s + c[2, g]]
        left.append(6 * c[0, g] * s + 2 * c[1, g])
        right = [c[3, g + 1], c[2, g + 1], 2 * c[1, g + 1]]
        np.testing.assert_allclose(left, right, rtol=0, atol=1e-9 * max(1.0, np.abs(c).max()))


def test_velocity_family_is_scipys_clamped_spline() -> None:
    y = np.random.default_rng(0).normal(size=(7, 2))
    reference = CubicSpline(np.linspace(0.0, 1.0, 7), y, bc_type="clamped")
    xi = np.linspace(0.0, 1.0, 1001)
    Q = spline_profile_derivatives(y[None], xi, "velocity")
    for d, value in enumerate((Q.value, Q.first, Q.second, Q.third)):
        np.testing.assert_allclose(value[0], reference(xi, d), rtol=0, atol=1e-9)


@pytest.mark.parametrize("ends", ENDS)
def test_a_spline_doubled_is_the_same_spline(ends: str) -> None:
    C = np.random.default_rng(1).normal(size=(9, 3))
    finer = resample_spline(C, 17, ends)
    a = spline_profile_derivatives(C[None], FINE[::40], ends)
    b = spline_profile_derivatives(finer[None], FINE[::40], ends)
    for x, y in zip((a.value, a.first, a.second), (b.value, b.first, b.second), strict=True):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-10 * max(1.0, np.abs(x).max()))


@pytest.mark.parametrize("ends", ENDS)
def test_exact_ranges_and_slopes_match_brute_force(ends: str) -> None:
    rng = np.random.default_rng(2)
    C = rng.normal(size=(4, 9, 2))
    low, high = spline_range(C, ends)
    Q = spline_profile_derivatives(C, FINE, ends).value
    # exact extremes ≤ / ≥ the sampled ones, and within the grid's resolution (Δξ² |Q''| / 8) of them
    assert np.all(low <= Q.min(axis=1) + 1e-12) and np.all(high >= Q.max(axis=1) - 1e-12)
    np.testing.assert_allclose(low, Q.min(axis=1), rtol=0, atol=1e-7)
    np.testing.assert_allclose(high, Q.max(axis=1), rtol=0, atol=1e-7)
    motion = np.sort(rng.uniform(0.0, 1.0, size=(4, 5)), axis=1)
    motion[:, 0], motion[:, -1] = 0.0, 1.0
    lam1 = profile_derivatives(rng.normal(size=(4, 5, 1)), motion, FINE, ends)[1].first
    np.testing.assert_allclose(motion_slope_minimum(motion, ends), lam1.min(axis=1), rtol=0, atol=1e-7)


def test_knot_crossings_and_breakpoint_jerk_with_acceleration_ends() -> None:
    rng = np.random.default_rng(3)
    path = rng.normal(size=(1, 5, 2))
    motion = np.array([[0.0, 0.15, 0.45, 0.8, 1.0]])
    ends = "acceleration"
    Q, lam = profile_derivatives(path, motion, FINE, ends)
    lam_of = CubicSpline(FINE, lam.value[0])
    at = knot_crossing_samples(path, motion, ends)
    for k, level in enumerate((0.25, 0.5, 0.75)):
        xi = brentq(lambda x, level=level: lam_of(x) - level, 0.0, 1.0, xtol=1e-14)
        i = int(np.searchsorted(FINE, xi))
        np.testing.assert_allclose(at.value[0, k], Q.value[0, i], rtol=0, atol=1e-4)  # grid's Δξ times |Q'|
    # the one-sided jerks at the breakpoints: the sampled jerk just left and right of each lies among them
    jerk = breakpoint_jerk(path, motion, ends)[0]
    for xi in rest_spline(5, ends).breaks[1:-1]:
        for side in (-1, 1):
            i = int(np.searchsorted(FINE, xi)) + side * 2
            assert np.min(np.max(np.abs(jerk - Q.third[0, i]), axis=1)) <= 1e-3 * np.abs(Q.third).max()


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
