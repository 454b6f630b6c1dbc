"""The kinematic limits' rows have sparse Jacobians (a row touches one joint's ordinates and T): the very numbers
of their dense derivation, so that the refinement's result is unchanged bit for bit."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import scipy.sparse as sp

import trajplan
from trajplan.plan.limits import POSITION, RATE_LIMITS
from trajplan.plan.stage import stage_grid, stage_state

ROOT = Path(__file__).resolve().parents[2]


def test_sparse_kinematic_rows_equal_their_dense_derivation_exactly() -> None:
    task = {
        "name": "sparse",
        "robot": str(ROOT / "tests" / "data" / "planar2r.urdf"),
        "motion": {"start": [0.0, 0.3], "goal": [2.0, 0.3], "ends": "acceleration"},
        "limits": {"velocity": [2.0, 3.0], "acceleration": [6.0, 9.0], "jerk": [40.0, 60.0], "lower": [-1.0, -2.0]},
    }
    problem = trajplan.check(task).problem
    rng = np.random.default_rng(7)
    C = np.linspace(problem.start, problem.goal, 9)
    C[1:-1] += rng.normal(0.0, 0.3, (7, 2))
    state = stage_state(problem, stage_grid(9, 101, "acceleration"), C, 1.3)
    for limit in RATE_LIMITS:
        scale = limit.bound(problem)
        if limit.derivative == 1:
            X, dX = state.extremes(1, scale)
        else:
            K = state.grid.knot_acceleration if limit.derivative == 2 else state.grid.jerk
            X, dX = state.linear(K, limit.derivative, scale)
        dense = np.moveaxis(dX, 0, 1).reshape(-1, dX.shape[-1])  # (joint, sample) order
        g, dg, _ = limit.rows(state)
        assert sp.issparse(dg)
        np.testing.assert_array_equal(g, np.concatenate([1.0 - X.T.ravel(), 1.0 + X.T.ravel()]))
        np.testing.assert_array_equal(dg.toarray(), np.concatenate([-dense, dense]))
    span = problem.limits.upper - problem.limits.lower
    span = np.where(np.isfinite(span), span, 1.0)
    _, dq = state.extremes(0, span)
    finite = np.isfinite(problem.limits.lower)
    dense = np.moveaxis(dq[:, finite], 0, 1).reshape(-1, dq.shape[-1])
    _, dg, _ = POSITION.rows(state)
    np.testing.assert_array_equal(dg.toarray()[: dense.shape[0]], dense)
