"""The generic constrained optimiser: KKT points of problems whose solution is known in closed form."""

from __future__ import annotations

import numpy as np

from trajplan.method.local import ADRIFT, ModelValues, minimize_constrained


def _quadratic_over_halfspaces(centre: np.ndarray, normals: np.ndarray, offsets: np.ndarray):
    """min |x - centre|² subject to normals @ x ≤ offsets, as a model (g = offsets - normals @ x ≥ 0)."""

    def model(x: np.ndarray) -> ModelValues:
        return ModelValues(
            value=float(np.sum((x - centre) ** 2)),
            gradient=2.0 * (x - centre),
            inequality=offsets - normals @ x,
            inequality_jacobian=-normals,
            equality=np.zeros(0),
            equality_jacobian=np.zeros((0, x.size)),
        )

    return model


def test_projection_onto_a_halfspace_among_many_far_ones() -> None:
    # The projection of c = (2, 2) onto x + y ≤ 2 is (1, 1); 500 more halfspaces far from the answer are
    # screened out and must not change it.
    rng = np.random.default_rng(7)
    angles = rng.uniform(0, 2 * np.pi, 500)
    normals = np.vstack([[1.0, 1.0], np.column_stack([np.cos(angles), np.sin(angles)])])
    offsets = np.concatenate([[2.0], np.full(500, 10.0)])
    model = _quadratic_over_halfspaces(np.array([2.0, 2.0]), normals, offsets)
    result = minimize_constrained(model, np.zeros(2), np.full(2, -np.inf), np.full(2, np.inf), tolerance=1e-14)
    # SLSQP solves this QP exactly in a few iterations; 1e-9 leaves room for its line search's rounding.
    np.testing.assert_allclose(result.x, [1.0, 1.0], rtol=0, atol=1e-9)
    assert result.status == "converged" and result.violation <= 1e-12


def test_rows_left_out_at_the_start_join_when_they_break() -> None:
    # From x0 = 0 both halfspaces are slack beyond the screen (g = 4 and 3), so the first round has no rows and
    # runs to the centre (5, 0); the second round takes both in. Answer: x = (3, 0) on x ≤ 3 (the other,
    # y ≤ 3, stays slack).
    normals = np.array([[1.0, 0.0], [0.0, 1.0]])
    model = _quadratic_over_halfspaces(np.array([5.0, 0.0]), normals, np.array([3.0, 3.0]))
    result = minimize_constrained(
        model, np.array([-1.0, 0.0]), np.full(2, -np.inf), np.full(2, np.inf), tolerance=1e-14, screen=0.5
    )
    np.testing.assert_allclose(result.x, [3.0, 0.0], rtol=0, atol=1e-9)
    assert result.rounds >= 2


def test_equality_and_bounds() -> None:
    # min x² + y² subject to x + y = 1 and y ≤ 0.2 (a bound): x = 0.8, y = 0.2.
    def model(x: np.ndarray) -> ModelValues:
        return ModelValues(
            value=float(x @ x),
            gradient=2.0 * x,
            inequality=np.zeros(0),
            inequality_jacobian=np.zeros((0, 2)),
            equality=np.array([x[0] + x[1] - 1.0]),
            equality_jacobian=np.array([[1.0, 1.0]]),
        )

    result = minimize_constrained(model, np.zeros(2), np.array([-5.0, -5.0]), np.array([5.0, 0.2]), tolerance=1e-14)
    np.testing.assert_allclose(result.x, [0.8, 0.2], rtol=0, atol=1e-9)


def test_an_infeasible_problem_is_reported_as_such() -> None:
    # x ≤ -1 and x ≥ 1 at once: no point is feasible; the start comes back, with its violation.
    normals = np.array([[1.0], [-1.0]])
    model = _quadratic_over_halfspaces(np.array([0.0]), normals, np.array([-1.0, -1.0]))
    result = minimize_constrained(model, np.zeros(1), np.full(1, -np.inf), np.full(1, np.inf))
    assert result.status == "infeasible"
    assert result.violation >= 1.0 - 1e-9


def _scaled_quadratic(a: np.ndarray, centre: np.ndarray, normal: np.ndarray, offset: float):
    """min Σ aᵢ (xᵢ - cᵢ)² subject to normal @ x ≤ offset, as a model."""

    def model(x: np.ndarray) -> ModelValues:
        return ModelValues(
            value=float(a @ (x - centre) ** 2),
            gradient=2.0 * a * (x - centre),
            inequality=np.array([offset - normal @ x]),
            inequality_jacobian=-normal[None],
            equality=np.zeros(0),
            equality_jacobian=np.zeros((0, x.size)),
        )

    return model


def test_a_metric_starts_slsqp_at_the_hessian_and_keeps_the_bounds() -> None:
    # Curvatures 1 to 10⁶ over 12 variables, the halfspace Σx ≤ 1 and the bound x₀ ≥ 0.5, which binds. KKT, with
    # x₀ = 0.5 and λ the halfspace's multiplier: xᵢ = cᵢ - λ / (2 aᵢ) for i ≥ 1, Σx = 1, so
    # λ = (Σ_{i≥1} cᵢ + 0.5 - 1) / Σ_{i≥1} 1/(2 aᵢ).
    n = 12
    a, centre, normal = np.logspace(0, 6, n), np.full(n, 0.3), np.ones(n)
    lam = (np.sum(centre[1:]) + 0.5 - 1.0) / np.sum(0.5 / a[1:])
    expected = np.concatenate([[0.5], centre[1:] - lam / (2 * a[1:])])
    assert centre[0] - lam / (2 * a[0]) < 0.5  # the bound binds
    lower, upper = np.concatenate([[0.5], np.full(n - 1, -np.inf)]), np.full(n, np.inf)
    model = _scaled_quadratic(a, centre, normal, 1.0)
    x0 = np.ones(n)
    plain = minimize_constrained(model, x0, lower, upper, tolerance=1e-14, screen=np.inf)
    scaled = minimize_constrained(model, x0, lower, upper, tolerance=1e-14, screen=np.inf, metric=np.diag(2 * a))
    np.testing.assert_allclose(scaled.x, expected, rtol=0, atol=1e-9)
    assert scaled.x[0] >= 0.5 - 1e-12 and scaled.violation <= 1e-12
    np.testing.assert_allclose(plain.x, expected, rtol=0, atol=1e-6)
    # with the exact Hessian SLSQP's first QP is the problem itself; the iterations after it are its stop test
    # (8 here against 25 from the identity)
    assert 2 * scaled.iterations < plain.iterations


def test_a_metric_that_is_not_positive_definite_is_ignored() -> None:
    a, centre = np.array([1.0, 4.0]), np.array([2.0, 2.0])
    model = _scaled_quadratic(a, centre, np.array([1.0, 1.0]), 2.0)
    bounds = np.full(2, -np.inf), np.full(2, np.inf)
    plain = minimize_constrained(model, np.zeros(2), *bounds, tolerance=1e-14)
    odd = minimize_constrained(model, np.zeros(2), *bounds, tolerance=1e-14, metric=np.diag([1.0, -1.0]))
    np.testing.assert_array_equal(odd.x, plain.x)


def test_the_work_bound_stops_the_iterations_and_keeps_the_best_feasible_point() -> None:
    # The 12-variable problem above, without its metric (25 iterations to the optimum, one row in every round):
    # a bound of k · rows · n² lets SLSQP take k iterations in all; one that buys no iteration runs no round.
    n = 12
    a, centre, normal = np.logspace(0, 6, n), np.full(n, 0.3), np.ones(n)
    lower, upper = np.concatenate([[0.5], np.full(n - 1, -np.inf)]), np.full(n, np.inf)
    model = _scaled_quadratic(a, centre, normal, 1.0)
    x0 = np.full(n, 0.04) + np.eye(n)[0] * 0.46  # feasible: Σx = 0.94, x₀ = 0.5
    free = minimize_constrained(model, x0, lower, upper, tolerance=1e-14, screen=np.inf)
    assert free.iterations > 10
    for k in (3, 7):
        bounded = minimize_constrained(model, x0, lower, upper, tolerance=1e-14, screen=np.inf, max_work=k * n**2)
        assert bounded.iterations == k and bounded.status == "iteration limit"
        assert bounded.violation <= 1e-6 and free.value < bounded.value < model(x0).value
    none = minimize_constrained(model, x0, lower, upper, tolerance=1e-14, screen=np.inf, max_work=n**2 - 1)
    assert none.iterations == 0 and none.status == "iteration limit"
    np.testing.assert_array_equal(none.x, x0)


def test_a_round_is_judged_at_the_iterates_slsqp_accepts_not_at_its_trial_steps() -> None:
    # min 100 (x - 1)² with x ≤ 5 left out of the first round (g = 5 - x is slack beyond the screen at x = 0). SLSQP's
    # first step from B = I is the full gradient step, x = 200, which breaks the left-out row by 195, far beyond
    # ADRIFT; its line search rejects it and moves to x near 1. scipy's callback reports that trial before the line
    # search judges it: a round ended there restarted from x = 0 with the row in (two rounds). Judged at the accepted
    # iterates, the one round ends at the optimum, where no left-out row is broken.
    def model(x: np.ndarray) -> ModelValues:
        return ModelValues(
            value=float(100.0 * (x[0] - 1.0) ** 2),
            gradient=np.array([200.0 * (x[0] - 1.0)]),
            inequality=np.array([5.0 - x[0]]),
            inequality_jacobian=np.array([[-1.0]]),
            equality=np.zeros(0),
            equality_jacobian=np.zeros((0, 1)),
        )

    evaluated: list[float] = []

    def recording(x: np.ndarray) -> ModelValues:
        evaluated.append(float(x[0]))
        return model(x)

    result = minimize_constrained(recording, np.zeros(1), np.full(1, -1e3), np.full(1, 1e3), tolerance=1e-12)
    assert max(evaluated) > 5.0 + ADRIFT  # the trial step was taken: the case this test is about
    assert result.rounds == 1 and result.status == "converged"
    np.testing.assert_allclose(result.x, [1.0], rtol=0, atol=1e-6)
