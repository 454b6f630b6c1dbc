"""The contract of `trajplan.method.local.minimize_constrained`, solved by Uno (`unopy`): its filterSQP preset, a
trust-region SQP method whose QPs BQPD solves, with an L-BFGS Hessian (the model has no second derivatives).

Every constraint row is in the problem (no screening): BQPD's active set is what picks the binding ones. The model
stays numpy; Uno's callbacks are answered from one evaluation per distinct x. The Jacobian's coordinate pattern is
fixed before the solve (`jacobian_pattern`).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import unopy

from trajplan.method.local import LocalResult, Model, ModelValues, constraint_violation

PROBES = 2  # perturbed points whose Jacobian non-zeros join the start's in the pattern
PROBE_STEP = 1e-3  # relative size of their perturbation


def _stacked(v: ModelValues) -> sp.csr_matrix | np.ndarray:
    """∂(g, c)/∂x as one matrix, the inequality rows first: sparse when either block is."""
    blocks = (v.inequality_jacobian, v.equality_jacobian)
    if not any(sp.issparse(b) for b in blocks):
        return np.concatenate(blocks)
    return sp.vstack([sp.csr_matrix(b) for b in blocks]).tocsr()


def jacobian_pattern(model: Model, x: np.ndarray, lower: np.ndarray, upper: np.ndarray, free_columns: int):
    """The coordinates (rows, cols) of every entry that may be non-zero: the union over x and PROBES points near it
    (an entry zero by accident at x, e.g. a stationary point exactly at a piece's start, is non-zero there), with the
    last ``free_columns`` columns whole (T: every row depends on it)."""
    mask = sp.csr_matrix(_stacked(model(x)) != 0)
    rng = np.random.default_rng(0)
    for _ in range(PROBES):
        probe = np.clip(x * (1 + PROBE_STEP * rng.standard_normal(x.size)), lower, upper)
        mask = mask + sp.csr_matrix(_stacked(model(probe)) != 0)
    if free_columns:
        whole = np.zeros(mask.shape, bool)
        whole[:, -free_columns:] = True
        mask = mask + sp.csr_matrix(whole)
    return mask.nonzero()


def minimize_uno(
    model: Model,
    x0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    max_iterations: int = 500,
    tolerance: float = 1e-8,
    feasibility: float = 1e-6,
    free_columns: int = 1,
    options: dict | None = None,
) -> LocalResult:
    """Minimise f(x) subject to g(x) ≥ 0, c(x) = 0, lower ≤ x ≤ upper, from x0, by Uno's filterSQP.

    Parameters as `trajplan.method.local.minimize_constrained` (without its screening); ``tolerance`` is Uno's
    ``primal_tolerance`` and ``dual_tolerance``; ``options`` are passed to Uno as they are.

    Returns
    -------
    LocalResult
        The best feasible point met (least f among the points evaluated within ``feasibility``); the start when
        none was feasible, with status "infeasible". ``rounds`` is 1.
    """
    cache: dict[bytes, ModelValues] = {}
    best: list = [None, np.inf]
    evaluations = [0]

    def values(x: np.ndarray) -> ModelValues:
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            v = model(x)
            cache[key] = v
            if constraint_violation(v) <= feasibility and v.value < best[1]:
                best[0], best[1] = x.copy(), v.value
            evaluations[0] += 1
        return cache[key]

    x = np.clip(np.asarray(x0, dtype=float), lower, upper)
    start = values(x)
    n, m_ineq = x.size, start.inequality.size
    m = m_ineq + start.equality.size
    rows, cols = jacobian_pattern(model, x, lower, upper, free_columns)

    def gradient(z: np.ndarray, out: np.ndarray) -> None:
        out[:] = values(np.array(z)).gradient

    def constraints(z: np.ndarray, out: np.ndarray) -> None:
        v = values(np.array(z))
        out[:] = np.concatenate([v.inequality, v.equality])

    def jacobian(z: np.ndarray, out: np.ndarray) -> None:
        out[:] = np.asarray(_stacked(values(np.array(z)))[rows, cols]).ravel()

    problem = unopy.Model(unopy.PROBLEM_NONLINEAR, n, list(lower), list(upper), unopy.ZERO_BASED_INDEXING)
    problem.set_objective(unopy.MINIMIZE, lambda z: float(values(np.array(z)).value), gradient)
    problem.set_constraints(
        m,
        constraints,
        [0.0] * m,
        [np.inf] * m_ineq + [0.0] * (m - m_ineq),
        rows.size,
        rows.tolist(),
        cols.tolist(),
        jacobian,
    )
    problem.set_initial_primal_iterate(list(x))
    solver = unopy.UnoSolver()
    solver.set_preset("filtersqp")
    settings = {
        "hessian_model": "LBFGS",
        "max_iterations": max_iterations,
        "primal_tolerance": tolerance,
        "dual_tolerance": tolerance,
        "logger": "SILENT",
        **(options or {}),
    }
    for key, value in settings.items():
        solver.set_option(key, value)
    answer = solver.optimize(problem)
    message = f"{answer.optimization_status.name}, {answer.solution_status.name}"
    landed = np.clip(np.array(answer.primal_solution), lower, upper)
    status = (
        "converged"
        if answer.optimization_status == unopy.OptimizationStatus.SUCCESS
        else "iteration limit"
        if answer.optimization_status == unopy.OptimizationStatus.ITERATION_LIMIT
        else "stalled"
    )
    iterations = int(answer.number_iterations)
    if best[0] is None:
        return LocalResult(
            x, start.value, constraint_violation(start), iterations, evaluations[0], 1, "infeasible", message
        )
    at = values(landed)
    chosen = landed if constraint_violation(at) <= feasibility and at.value <= best[1] else best[0]
    v = values(chosen)
    return LocalResult(chosen, v.value, constraint_violation(v), iterations, evaluations[0], 1, status, message)
