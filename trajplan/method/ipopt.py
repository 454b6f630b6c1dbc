"""The same contract as `trajplan.method.local.minimize_constrained`, solved by IPOPT (casadi's bundled build, MUMPS).

IPOPT is an interior-point method: every constraint row is in the problem from the start (no screening rounds, no
restart when a left-out torque peak moves), and its linear algebra is sparse, so its cost per iteration grows with
the Jacobian's non-zeros rather than with rows × variables². The model stays numpy: casadi only sees a callback
(`_Evaluate`) and its Jacobian callback. IPOPT asks for f, g, ∇f and ∂g/∂x at one x in four calls; the model is
evaluated once per distinct x and the four answers come from its cache. The Hessian of the Lagrangian is not
available (it would need second derivatives of RNEA), so IPOPT runs with its limited-memory quasi-Newton
approximation.

The Jacobian's sparsity pattern is fixed before the solve: the union of the non-zeros of the model's Jacobian at
the start and at a few perturbed points, with the last variable columns (T, the via points' ξ) kept whole. An entry
outside it at a later point is dropped, so the pattern must be structural: a row's entries that are zero only by
accident at the start (a stationary point at a piece's start) are caught by the perturbed points.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.sparse as sp

from trajplan.method.local import LocalResult, Model, ModelValues, constraint_violation

PROBES = 2  # perturbed points whose Jacobian non-zeros join the start's in the pattern
PROBE_STEP = 1e-3  # relative size of their perturbation


def _coo(jacobian) -> sp.coo_matrix:
    return jacobian.tocoo() if sp.issparse(jacobian) else sp.coo_matrix(np.asarray(jacobian))


def _stacked(v: ModelValues) -> sp.csc_matrix | np.ndarray:
    """∂(g, c)/∂x as one matrix, the inequality rows first: sparse when either block is."""
    blocks = (v.inequality_jacobian, v.equality_jacobian)
    if not any(sp.issparse(b) for b in blocks):
        return np.concatenate(blocks)
    return sp.vstack([_coo(b) for b in blocks]).tocsc()


class _Jacobian(ca.Callback):
    """∂f/∂x (dense row) and ∂(g, c)/∂x (sparse, on the fixed pattern) at x, from the model's cache."""

    def __init__(self, name: str, owner: _Evaluate, opts: dict) -> None:
        ca.Callback.__init__(self)
        self.owner = owner
        self.construct(name, opts)

    def get_n_in(self) -> int:
        return 3  # x, and the nominal outputs f and (g, c)

    def get_n_out(self) -> int:
        return 2

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return (
            ca.Sparsity.dense(self.owner.n, 1),
            ca.Sparsity.dense(1, 1),
            ca.Sparsity.dense(self.owner.m, 1),
        )[i]

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(1, self.owner.n) if i == 0 else self.owner.pattern

    def eval(self, arg: list) -> list:
        v = self.owner.values(np.asarray(arg[0]).ravel())
        # the pattern's entries in its own (column-major) order: csc's, once both are sorted the same way
        full = _stacked(v)
        values = np.asarray(full[self.owner.rows, self.owner.cols]).ravel()
        return [ca.DM(v.gradient[None]), ca.DM(self.owner.pattern, values)]


class _Evaluate(ca.Callback):
    """f and (g, c) at x: the model's values, cached by x."""

    def __init__(self, name: str, values, n: int, m: int, pattern: ca.Sparsity) -> None:
        ca.Callback.__init__(self)
        self.values, self.n, self.m, self.pattern = values, n, m, pattern
        self.rows, self.cols = (np.asarray(a, dtype=np.int64) for a in pattern.get_triplet())
        self.construct(name, {"enable_fd": False})

    def get_n_in(self) -> int:
        return 1

    def get_n_out(self) -> int:
        return 2

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self.n, 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(1, 1) if i == 0 else ca.Sparsity.dense(self.m, 1)

    def eval(self, arg: list) -> list:
        v = self.values(np.asarray(arg[0]).ravel())
        return [ca.DM(v.value), ca.DM(np.concatenate([v.inequality, v.equality]))]

    def has_jacobian(self) -> bool:
        return True

    def get_jacobian(self, name: str, inames, onames, opts: dict) -> ca.Function:
        self.jacobian = _Jacobian(name, self, opts)  # casadi keeps no reference to a Python callback
        return self.jacobian


def minimize_ipopt(
    model: Model,
    x0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    max_iterations: int = 500,
    tolerance: float = 1e-8,
    feasibility: float = 1e-6,
    free_columns: int = 1,
    extra: dict | None = None,
) -> LocalResult:
    """Minimise f(x) subject to g(x) ≥ 0, c(x) = 0, lower ≤ x ≤ upper, from x0, by IPOPT.

    Parameters as `trajplan.method.local.minimize_constrained` (without its screening), and:

    tolerance : float
        IPOPT's ``tol`` (its scaled KKT error); its ``acceptable_tol`` is 100 times larger.
    free_columns : int
        The last this many variables' columns are kept whole in the Jacobian's pattern (T: every row depends on it).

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
    n, m_ineq, m = x.size, start.inequality.size, start.inequality.size + start.equality.size
    mask = sp.csc_matrix(_stacked(start) != 0)
    rng = np.random.default_rng(0)
    for _ in range(PROBES):
        probe = np.clip(x * (1 + PROBE_STEP * rng.standard_normal(n)), lower, upper)
        mask = mask + sp.csc_matrix(_stacked(model(probe)) != 0)
    if free_columns:
        whole = np.zeros((m, n), bool)
        whole[:, n - free_columns :] = True
        mask = mask + sp.csc_matrix(whole)
    rows, cols = mask.nonzero()
    pattern = ca.Sparsity.triplet(m, n, rows.tolist(), cols.tolist())
    evaluate = _Evaluate("trajplan_nlp", values, n, m, pattern)
    xs = ca.MX.sym("x", n)
    f, g = evaluate(xs)
    options = {
        "ipopt": {
            "hessian_approximation": "limited-memory",
            "max_iter": max_iterations,
            "tol": tolerance,
            "acceptable_tol": 100 * tolerance,
            "constr_viol_tol": feasibility,
            "print_level": 0,
            "sb": "yes",
            "mu_strategy": "adaptive",
            **(extra or {}),
        },
        "print_time": False,
    }
    solver = ca.nlpsol("trajplan_ipopt", "ipopt", {"x": xs, "f": f, "g": g}, options)
    bound = lambda b: np.where(np.isfinite(b), b, np.inf * np.sign(b))  # noqa: E731
    lbg = np.zeros(m)
    ubg = np.concatenate([np.full(m_ineq, np.inf), np.zeros(m - m_ineq)])
    answer = solver(x0=x, lbx=bound(lower), ubx=bound(upper), lbg=lbg, ubg=ubg)
    stats = solver.stats()
    landed = np.clip(np.asarray(answer["x"]).ravel(), lower, upper)
    message = str(stats.get("return_status", ""))
    status = (
        "converged"
        if message in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
        else "iteration limit"
        if message == "Maximum_Iterations_Exceeded"
        else "stalled"
    )
    iterations = int(stats.get("iter_count", 0))
    if best[0] is None:
        return LocalResult(
            x, start.value, constraint_violation(start), iterations, evaluations[0], 1, "infeasible", message
        )
    at = values(landed)
    chosen = landed if constraint_violation(at) <= feasibility and at.value <= best[1] else best[0]
    v = values(chosen)
    return LocalResult(chosen, v.value, constraint_violation(v), iterations, evaluations[0], 1, status, message)
