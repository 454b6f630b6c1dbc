"""The local refinement (README §Refinement): its derivatives against independent ones, its closed-form optima,
its seeds. In whole solves: tests/feature/test_refinement.py."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest
from data import one_joint_problem

from trajplan.method.profile import fit_spline, xi_grid
from trajplan.plan.refine import refine_profile, spline_seeds, stage_model
from trajplan.plan.stage import stage_grid, torque_jacobians
from trajplan.robot.urdf import load_robot

ROOT = Path(__file__).resolve().parents[3]

NO_VIA = np.zeros(0)  # seeds of a task without via points pass none


def test_torque_jacobians_match_pinocchio_rnea_derivatives() -> None:
    # τ = RNEA(Q, Q' u, Q'' u²): ∂τ/∂Q = ∂RNEA/∂q, ∂τ/∂Q' = u ∂RNEA/∂v, ∂τ/∂Q'' = u² ∂RNEA/∂a, and
    # ∂τ/∂u = ∂RNEA/∂v Q' + 2u ∂RNEA/∂a Q'' (Pinocchio's analytic computeRNEADerivatives, an independent source).
    urdf = ROOT / "robots" / "puma560.urdf"
    with pytest.warns(UserWarning):  # the thesis's PUMA inertias are not realisable (robot tests check it)
        robot = load_robot(urdf)
    rng = np.random.default_rng(2012)
    Q, Q1, Q2 = rng.uniform(-2.0, 2.0, size=(3, 7, robot.n_dof))
    u = 0.8
    gravity = np.array([0.0, 0.0, -9.81])
    problem = SimpleNamespace(robot=robot, gravity=gravity)
    tau, dQ, dQ1, dQ2, du = torque_jacobians(problem, Q, Q1, Q2, u)
    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    for s in range(Q.shape[0]):
        v, a = Q1[s] * u, Q2[s] * u * u
        pin.computeRNEADerivatives(model, data, Q[s], v, a)
        dq, dv, da = data.dtau_dq.copy(), data.dtau_dv.copy(), np.triu(data.M) + np.triu(data.M, 1).T
        np.testing.assert_allclose(tau[s], pin.rnea(model, data, Q[s], v, a), rtol=0, atol=1e-10)
        # ∂/∂Q is a central difference (δ = 1e-5 rad): truncation ~δ² |τ'''| ≈ 1e-9 N·m on these torques;
        # the others are exact up to rounding (h is linear in Q'', quadratic in Q').
        np.testing.assert_allclose(dQ[s], dq, rtol=0, atol=1e-7)
        np.testing.assert_allclose(dQ1[s], u * dv, rtol=0, atol=1e-10)
        np.testing.assert_allclose(dQ2[s], u * u * da, rtol=0, atol=1e-10)
        np.testing.assert_allclose(du[s], dv @ Q1[s] + 2 * u * da @ Q2[s], rtol=0, atol=1e-10)


def _smooth_seed(problem, n_knots: int = 9) -> np.ndarray:
    xi = xi_grid(65)
    q = problem.start + (problem.goal - problem.start) * (3 * xi**2 - 2 * xi**3)[:, None]
    return fit_spline(q, xi, n_knots, problem.ends)


@pytest.mark.parametrize("alpha, beta", [(1.0, 1.0), (0.4, 1.0), (0.3, 0.5)])
def test_model_derivatives_match_central_differences(tmp_path: Path, alpha: float, beta: float) -> None:
    problem = one_joint_problem(
        tmp_path, "velocity = [2.0]\nacceleration = [5.0]\njerk = [40.0]\neffort = [3.0]", alpha, beta
    )
    seed = _smooth_seed(problem)
    seed[1:-1] += np.random.default_rng(3).normal(0.0, 0.05, (7, 1))
    model = stage_model(problem, stage_grid(9, 41, ends="velocity"), seed[0], seed[-1], 1.0)
    x = np.concatenate([seed[1:-1].ravel(), [1.7]])
    at = model(x)
    step = 1e-6
    fd_value = np.array([(model(x + step * e).value - model(x - step * e).value) / (2 * step) for e in np.eye(x.size)])
    fd_rows = np.array(
        [(model(x + step * e).inequality - model(x - step * e).inequality) / (2 * step) for e in np.eye(x.size)]
    ).T
    # Central differences of smooth functions: truncation ~step² and rounding ~1e-16/step ≈ 1e-10, relative.
    np.testing.assert_allclose(at.gradient, fd_value, rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(at.inequality_jacobian.toarray(), fd_rows, rtol=1e-6, atol=1e-6)


# One joint, τ = I q̈ (I = 0.5 kg·m²), Δq = 1.2 rad, the thesis's ends (q̈ free at t = 0, T); each optimum is
# bang-bang, which the spline approaches as its knots double (0.20-0.26 % above at 17 uniform knots, 0.07-0.15 % at
# 33), and then as knots go into the pieces where it switches: 1.0e-5 to 1.5e-5 above with 25 to 33 knots.
CLOSED_FORMS = [
    ("acceleration = [3.0]\neffort = [1000.0]", 2 * np.sqrt(1.2 / 3.0)),  # T = 2√(Δq/a)
    ("velocity = [1.0]\nacceleration = [3.0]\neffort = [1000.0]", 1.2 / 1.0 + 1.0 / 3.0),  # trapezoid Δq/v + v/a
    ("effort = [4.0]", 2 * np.sqrt(1.2 * 0.5 / 4.0)),  # T = 2√(Δq I/τ)
]


@pytest.mark.parametrize("limits, expected", CLOSED_FORMS)
def test_refinement_reaches_the_closed_form_minimum_time(tmp_path: Path, limits: str, expected: float) -> None:
    problem = one_joint_problem(tmp_path, limits)
    result = refine_profile(
        problem, [(_smooth_seed(problem), 2.0, NO_VIA)], max_knots=17, tolerance=1e-4, min_samples=41
    )
    assert expected <= result.T * (1 + 1e-6)  # nothing beats the closed form (up to the SQP's feasibility)
    assert expected * (1 + 5e-5) >= result.T
    knots = [s.knots for s in result.stages]
    assert knots[:2] == [9, 17] and len(knots) > 2 and knots == sorted(knots)  # the uniform stages, then insertions
    assert result.knots is not None and len(result.knots) == knots[-1] == result.ordinates.shape[0]
    assert np.all(np.diff([s.J for s in result.stages]) < 0)


def test_seeds_are_distinct_basins() -> None:
    # Three copies of one profile and one other: two seeds, the best first.
    path = np.repeat(np.linspace(0.0, 1.0, 5)[None, :, None], 4, axis=0)
    path[3, 1:-1, 0] += 0.3
    motion = np.repeat(np.linspace(0.0, 1.0, 5)[None], 4, axis=0)
    seeds = spline_seeds(path, motion, np.array([1.0, 1.1, 1.2, 1.3]), n_starts=3, ends="velocity")
    assert [T for _, T, _ in seeds] == [1.0, 1.3]
    assert all(C.shape == (9, 1) and xi.shape == (0,) for C, _, xi in seeds)


def test_seeds_that_reach_one_optimum_are_refined_once(tmp_path: Path) -> None:
    # Two seeds of one convex-like problem (one joint, an acceleration limit) end the first stage at the same
    # optimum: the finer stage runs once, not once per seed.
    problem = one_joint_problem(tmp_path, CLOSED_FORMS[0][0])
    smooth = _smooth_seed(problem)
    bent = smooth.copy()
    bent[1:-1] += 0.3 * np.sin(np.linspace(0.0, np.pi, 9))[1:-1, None]
    result = refine_profile(
        problem,
        [(smooth, 2.0, NO_VIA), (bent, 1.5, NO_VIA)],
        max_knots=17,
        tolerance=1e-4,
        min_samples=41,
        switch_rounds=0,
    )
    assert [s.knots for s in result.stages] == [9, 9, 17]
    assert abs(result.stages[0].J - result.stages[1].J) <= 1e-6 * result.stages[0].J


def test_64_via_points_are_met_inside_their_tolerance_as_verify_checks(tmp_path: Path) -> None:
    # 64 via points close together on a wavy line (issue: `solve` wrote a result its own `verify` refused, four via
    # points passed 1.2e-8 beyond the tolerance 0.01 after one ill-conditioned correction)
    from data import bound_problem

    from trajplan.method.profile import SplineProfile
    from trajplan.plan.limits import VIA, VIA_SPARE
    from trajplan.plan.refine import meet_via_points
    from trajplan.plan.verify import END_TOLERANCE

    start, goal = np.array([0.0, -np.pi / 3, -np.pi / 10]), np.array([np.pi, 0.0, 0.0])
    f = np.arange(1, 65)[:, None] / 65
    via = start + f * (goal - start) + np.array([0.05, -0.05, 0.05]) * np.sin(6 * np.pi * f)
    robot = Path(__file__).resolve().parents[3] / "robots" / "planar3r.urdf"
    lines = [
        f'name = "via64"\nrobot = "{robot.as_posix()}"\n[motion]\nstart = {start.tolist()}\ngoal = {goal.tolist()}'
    ]
    lines += [f"[[motion.via]]\nq = {q.tolist()}\ntolerance = 0.01" for q in via]
    (tmp_path / "via64.toml").write_text("\n".join(lines) + "\n[limits]\nacceleration = 8\njerk = [10, 15, 20]\n")
    problem = bound_problem(tmp_path / "via64.toml")
    rng = np.random.default_rng(0)
    xi = np.arange(1, 65) / 65 + rng.uniform(-0.003, 0.003, 64)  # about where a solve passes them
    for n_knots in (129, 257):
        line = start + np.linspace(0, 1, n_knots)[:, None] * (goal - start)
        C = line + rng.normal(scale=0.02, size=line.shape)
        C[0], C[-1] = start, goal
        met = meet_via_points(problem, C, xi, "velocity")
        excess = VIA.usage(problem, SplineProfile(ordinates=met, ends="velocity"), xi)
        assert excess.max() <= -0.5 * VIA_SPARE < END_TOLERANCE  # inside, by the spare (less rounding)


@pytest.mark.parametrize("ends", ["velocity", "acceleration"])
def test_a_stage_grid_on_uneven_knots_samples_every_breakpoint_and_integrates_cubics_exactly(ends: str) -> None:
    from trajplan.method.profile import rest_spline

    knots = (0.0, 0.0625, 0.125, 0.25, 0.5, 0.53125, 0.5625, 1.0)
    grid = stage_grid(knots, 41, ends)
    assert np.all(np.isin(rest_spline(knots, ends).breaks, grid.xi))  # Q'' kinks there: the torque may peak there
    assert np.all(np.diff(grid.xi) > 0) and grid.xi[0] == 0.0 and grid.xi[-1] == 1.0
    assert np.all(np.diff(grid.xi) <= 1 / 40 + 1e-12)  # at least as dense as 41 uniform samples
    for power in range(4):  # Simpson piece by piece: exact for cubics
        assert grid.weights @ grid.xi**power == pytest.approx(1.0 / (power + 1), rel=1e-13)
    # and the uniform grid is the one of before
    uniform = stage_grid(9, 41, ends)
    np.testing.assert_array_equal(uniform.xi, xi_grid(uniform.xi.size))


def test_knots_go_only_where_a_limit_switches(tmp_path: Path) -> None:
    from trajplan.method.profile import knot_positions
    from trajplan.plan.refine import switching_knots
    from trajplan.plan.stage import stage_state

    # The trapezoid of CLOSED_FORMS[1] at its 17-knot optimum: acceleration at its limit, then the velocity, then the
    # deceleration. Knots go into the pieces where one gives way to the next; far slower, no limit is active: none.
    problem = one_joint_problem(tmp_path, CLOSED_FORMS[1][0])
    result = refine_profile(
        problem, [(_smooth_seed(problem), 2.0, NO_VIA)], max_knots=17, tolerance=1e-4, min_samples=41, switch_rounds=0
    )
    grid = stage_grid(17, 41, problem.ends)
    state = stage_state(problem, grid, result.ordinates, result.T)
    inserted = np.setdiff1d(switching_knots(state, 65), knot_positions(17))
    assert 2 <= inserted.size <= 8  # two or three switches each side, a piece or two each: not all 16 pieces
    # at most so many knots: the widest of the marked pieces first while FITTING of them fit, else none
    from trajplan.plan.refine import FITTING

    fit = int(np.ceil(FITTING * inserted.size))
    fewer = np.setdiff1d(switching_knots(state, 17 + fit), knot_positions(17))
    assert fewer.size == fit and np.all(np.isin(fewer, inserted))
    if fit < inserted.size:
        widths = np.diff(knot_positions(17))
        pieces = np.searchsorted(knot_positions(17), inserted) - 1
        assert widths[pieces[np.isin(inserted, fewer)]].min() >= widths[pieces[~np.isin(inserted, fewer)]].max()
    assert switching_knots(state, 17 + fit - 1) is None
    B1, B2 = grid.basis[1], grid.basis[2]
    velocity = np.abs(B1 @ result.ordinates)[:, 0] / result.T / 1.0
    acceleration = np.abs(B2 @ result.ordinates)[:, 0] / result.T**2 / 3.0
    for x in inserted:  # each in a piece along which the velocity or the acceleration leaves or reaches its limit
        piece = (grid.xi >= x - 1 / 32 - 1e-12) & (grid.xi <= x + 1 / 32 + 1e-12)
        active = [use[piece] >= 1 - 1e-4 for use in (velocity, acceleration)]
        assert any(np.any(a) and not np.all(a) for a in active), x
    assert switching_knots(stage_state(problem, grid, result.ordinates, 3 * result.T), 65) is None


def test_a_minimum_time_stage_computes_no_torque_derivative(tmp_path: Path) -> None:
    from trajplan.plan.refine import stage_criterion
    from trajplan.plan.stage import stage_state

    # α = 1 and torques far from their limits: J = T, and screening passes no effort row (`StageState.dtau_bar`)
    problem = one_joint_problem(tmp_path, CLOSED_FORMS[0][0])
    grid = stage_grid(9, 41, problem.ends)
    seed = _smooth_seed(problem)
    model = stage_model(problem, grid, seed[0], seed[-1], 1.0)
    x = np.concatenate([seed[1:-1].ravel(), [2.0]])
    values = model(x)
    state = stage_state(problem, grid, seed, 2.0)
    assert stage_criterion(state)[0] == 2.0 and "dtau_bar" not in vars(state)
    effort = values.inequality_jacobian.blocks[-4]  # position, velocity, acceleration, jerk, effort, 2 clearances, via
    assert effort._value is None  # not computed until a row of it is asked for
    rows = np.arange(values.inequality.size)
    np.testing.assert_array_equal(
        values.inequality_jacobian.rows(rows)[:, : x.size], values.inequality_jacobian.toarray()
    )


def test_a_model_restricted_to_some_variables_is_the_model_with_the_others_held(tmp_path: Path) -> None:
    from trajplan.method.local import restricted

    problem = one_joint_problem(tmp_path, "velocity = [2.0]\nacceleration = [5.0]\neffort = [3.0]", 0.4)
    seed = _smooth_seed(problem)
    model = stage_model(problem, stage_grid(9, 41, problem.ends), seed[0], seed[-1], 1.0)
    x = np.concatenate([seed[1:-1].ravel(), [1.7]])
    free = np.array([1, 4, 7])  # two ordinates and T
    reduced = restricted(model, x, free)
    z = x[free] + 0.01
    full = x.copy()
    full[free] = z
    a, b = reduced(z), model(full)
    assert a.value == b.value
    np.testing.assert_array_equal(a.inequality, b.inequality)
    np.testing.assert_array_equal(a.gradient, b.gradient[free])
    np.testing.assert_array_equal(a.inequality_jacobian.toarray(), b.inequality_jacobian.toarray()[:, free])


@pytest.mark.parametrize("task", ["ex3-planar3r-alpha0.3-beta0.5", "ex1-ibm7535-alpha0.5"])
def test_the_criterion_metric_is_gauss_newton_of_the_torque_residuals(task: str) -> None:
    from data import bound_problem

    from trajplan.plan.refine import criterion_metric
    from trajplan.plan.stage import stage_state

    # J = T (α + (1-α) Σ_s w_s Σ_i e_si²), e = (√β τ̄, √(1-β) τ̄ q̇/v): its Gauss-Newton Hessian over x with T's own
    # factor held is 2 (1-α) T Σ_s w_s J_sᵀ J_s, J_s the residuals' Jacobian, here by central differences of the
    # residuals themselves (not of `StageState.dtau_bar`, which the metric is made of).
    problem = bound_problem(ROOT / "tasks" / "thesis" / f"{task}.toml")
    grid = stage_grid(9, 41, problem.ends)
    seed = _smooth_seed(problem)
    seed[1:-1] += np.random.default_rng(5).normal(0.0, 0.05, seed[1:-1].shape)
    T, scale, n_dof = 1.9, 2.5, seed.shape[1]
    x = np.concatenate([seed[1:-1].ravel(), [T]])

    def residuals(x: np.ndarray) -> np.ndarray:
        C = np.concatenate([seed[:1], x[:-1].reshape(-1, n_dof), seed[-1:]])
        state = stage_state(problem, grid, C, float(x[-1]))
        power = state.tau_bar * (grid.basis[1] @ C) / (x[-1] * problem.limits.velocity)
        return np.concatenate([np.sqrt(problem.beta) * state.tau_bar, np.sqrt(1 - problem.beta) * power], axis=1)

    step = 1e-6
    jacobian = np.stack(
        [(residuals(x + step * e) - residuals(x - step * e)) / (2 * step) for e in np.eye(x.size)], axis=-1
    )
    expected = 2 * (1 - problem.alpha) * T / scale * np.einsum("s,siv,siw->vw", grid.weights, jacobian, jacobian)
    metric = criterion_metric(stage_state(problem, grid, seed, T), scale, n_via=0)
    # central differences: truncation ~step² and rounding ~1e-16/step, relative to the largest entry; no entry of
    # these problems is below the floor (1e-6 of the largest diagonal)
    np.testing.assert_allclose(metric, expected, rtol=0, atol=1e-6 * np.max(np.abs(expected)))
    assert np.min(np.diag(expected)) > 1e-6 * np.max(np.diag(expected))
    with_via = criterion_metric(stage_state(problem, grid, seed, T), scale, n_via=2)
    np.testing.assert_array_equal(with_via[:-2, :-2], metric)
    np.testing.assert_array_equal(with_via[-2:, -2:], 1e-6 * np.max(np.diag(metric)) * np.eye(2))


def test_at_alpha_one_there_is_no_criterion_metric(tmp_path: Path) -> None:
    from trajplan.plan.refine import criterion_metric
    from trajplan.plan.stage import stage_state

    problem = one_joint_problem(tmp_path, CLOSED_FORMS[0][0])
    state = stage_state(problem, stage_grid(9, 41, problem.ends), _smooth_seed(problem), 2.0)
    assert criterion_metric(state, 1.0, n_via=0) is None and "dtau_bar" not in vars(state)
