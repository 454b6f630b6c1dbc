"""Generic constrained local optimisation: an objective and constraint arrays with their Jacobians → a KKT point.

`minimize_constrained` minimises f(x) subject to g(x) ≥ 0, c(x) = 0 and box bounds, given one callable that
returns f, ∇f, g, ∂g/∂x, c, ∂c/∂x together (they share their expensive part: the trajectory's torques). It
knows nothing of robots. The solver is scipy's SLSQP (sequential quadratic programming, Kraft 1988): a
quasi-Newton SQP method that ends at a KKT point or says why it stopped.

Why SLSQP. Measured on the refinement of the thesis's examples (README §Refinement): trust-constr reached
the same optima 5-20x slower, and an IPOPT binding does not install from PyPI alone. SLSQP's cost per
iteration grows with the number of constraint rows times the square of the number of variables, and a
trajectory has thousands of rows (every limit at every sample) of which a few dozen can bind: so the
constraints are *screened*: SLSQP gets only the rows that can bind soon, the peaks of each sampled limit whose
value is below ``screen`` (for constraints normalised as 1 - use, a use above 1 - screen), their neighbours
and every row near its bound; at its answer every row is checked, the ones that came near or broke are added,
and it runs again from there until no excluded row is broken.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg
import scipy.sparse as sp
from scipy.optimize import minimize

Status = Literal["converged", "iteration limit", "stalled", "infeasible"]
RUNAWAY = 0.05  # a round whose left-out rows are broken by more than this is restarted from its start
# iterations: a round ends when f has moved by less than its tolerance over this many at a point that keeps the
# round's rows. SLSQP's own test also wants its multipliers settled: on a Panda in a cell it went on for 10-25
# iterations at the same J (to 7 digits), 0.3 s each.
SETTLED = 3
# normalised: a round is ended at once where an iterate breaks a row the round left out by this much (a use of 11 times
# the limit): it has left the region the round's rows describe, and the round's end restarts from its start anyway.
# Smaller breaks are often passing (the rounds' ends take them in).
ADRIFT = 10.0


class StackedRows:
    """A Jacobian (m, n) kept as the row blocks that make it up, in order: arrays or sparse matrices, each as wide as
    the variables it depends on (the first ones; the rest of its columns are zero).

    Stacking them into one matrix at every evaluation cost about as much as an SLSQP iteration at 65 knots on the
    Panda (~15 ms: every block copied, the narrow ones widened), and SLSQP needs only the rows that screening passes:
    those are picked from their blocks (`dense_rows`).
    """

    def __init__(self, blocks: list, width: int, columns: np.ndarray | None = None) -> None:
        self.blocks, self.width, self.columns = blocks, width, columns
        self.starts = np.cumsum([0] + [b.shape[0] for b in blocks])
        self.shape = (int(self.starts[-1]), width if columns is None else columns.size)

    def rows(self, selected: np.ndarray) -> np.ndarray:
        """The selected rows (sorted indices) as an array, shape (selected.size, n): of the kept columns only."""
        out = np.zeros((selected.size, self.width))
        cuts = np.searchsorted(selected, self.starts)
        for block, start, first, last in zip(self.blocks, self.starts, cuts[:-1], cuts[1:]):
            if last > first:
                picked = block[selected[first:last] - start]
                out[first:last, : block.shape[1]] = picked.toarray() if sp.issparse(picked) else picked
        return out if self.columns is None else out[:, self.columns]

    def toarray(self) -> np.ndarray:
        return self.rows(np.arange(self.shape[0]))


class Deferred:
    """A block of `StackedRows` computed the first time one of its rows is asked for: an array or a sparse matrix.

    A family whose rows screening leaves out (torques far below their limits) then costs its values alone.
    """

    def __init__(self, shape: tuple[int, int], compute: Callable[[], np.ndarray | sp.spmatrix]) -> None:
        self.shape, self._compute, self._value = shape, compute, None

    @property
    def value(self) -> np.ndarray | sp.spmatrix:
        if self._value is None:
            self._value = self._compute()
        return self._value

    def __getitem__(self, index: object) -> np.ndarray | sp.spmatrix:
        return self.value[index]

    def toarray(self) -> np.ndarray:
        return self.value.toarray() if sp.issparse(self.value) else np.asarray(self.value)


class RowsOnDemand:
    """A block of `StackedRows` that computes only the rows asked for, by ``rows(indices) -> (k, width)``.

    The distances of every pair at every sample are tens of thousands of rows (a Panda in a cell: 32,000 of 421
    columns, 100 MB), of which screening passes about a thousand: built whole at every evaluation they cost more
    than SLSQP itself.
    """

    def __init__(self, shape: tuple[int, int], rows: Callable[[np.ndarray], np.ndarray]) -> None:
        self.shape, self._rows = shape, rows

    def __getitem__(self, index: np.ndarray) -> np.ndarray:
        return self._rows(np.arange(self.shape[0])[index])

    def toarray(self) -> np.ndarray:
        return self._rows(np.arange(self.shape[0]))


@dataclass(frozen=True, eq=False)
class ModelValues:
    """The objective, constraints and their derivatives at one point x of n variables."""

    value: float
    gradient: np.ndarray  # (n,)
    inequality: np.ndarray  # (m,): feasible where ≥ 0
    # (m, n): an array, a sparse matrix or `StackedRows` (only the rows that screening passes are made an array;
    # its blocks may be `Deferred` or `RowsOnDemand`)
    inequality_jacobian: np.ndarray | sp.spmatrix | sp.sparray | StackedRows
    equality: np.ndarray  # (p,): feasible where = 0
    equality_jacobian: np.ndarray  # (p, n)
    # (m,) int: rows of one group are consecutive samples of one constraint function (e.g. the torque of one
    # joint along the trajectory), which screening uses; by default every row is its own group.
    groups: np.ndarray | None = None


Model = Callable[[np.ndarray], ModelValues]


@dataclass(frozen=True, eq=False)
class LocalResult:
    """Where `minimize_constrained` stopped, and why."""

    x: np.ndarray  # (n,) the best feasible point met (the start when none was)
    value: float  # f(x)
    violation: float  # largest constraint violation at x: max(-g, |c|), 0 when feasible
    iterations: int  # SLSQP iterations, all rounds
    evaluations: int  # calls of the model
    rounds: int  # screening rounds
    status: Status
    message: str  # SLSQP's own last message


def restricted(model: Model, x: np.ndarray, free: np.ndarray) -> Model:
    """The model over the variables ``free`` (indices into x) alone, the others held at their values in ``x``.

    The values are the full model's; the derivatives keep the free variables' columns.
    """
    held = np.array(x, dtype=float)

    def reduced(z: np.ndarray) -> ModelValues:
        full = held.copy()
        full[free] = z
        values = model(full)
        jacobian = values.inequality_jacobian
        if isinstance(jacobian, StackedRows):
            jacobian = StackedRows(jacobian.blocks, jacobian.width, free)
        else:
            jacobian = jacobian[:, free]
        return dataclasses.replace(
            values,
            gradient=values.gradient[free],
            inequality_jacobian=jacobian,
            equality_jacobian=values.equality_jacobian[:, free],
        )

    return reduced


def minimize_constrained(
    model: Model,
    x0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    max_iterations: int = 200,
    tolerance: float = 1e-10,
    feasibility: float = 1e-6,
    screen: float = 0.5,
    max_rounds: int = 6,
    metric: np.ndarray | None = None,
    max_work: float = np.inf,
) -> LocalResult:
    """Minimise f(x) subject to g(x) ≥ 0, c(x) = 0, lower ≤ x ≤ upper, from x0, by SLSQP with screened rows.

    Parameters
    ----------
    model : callable
        ``model(x) -> ModelValues``; called once per distinct x (its values are cached for the gradient and
        the constraints SLSQP asks for next).
    x0 : array, shape (n,)
        Starting point; it need not be feasible.
    lower, upper : array, shape (n,)
        Bounds, ±inf where none.
    max_iterations : int
        SLSQP iterations per screening round.
    tolerance : float
        SLSQP's ``ftol``: the stop test on the change of f (relative to f's scale here, since the callers
        normalise it).
    feasibility : float
        A point is feasible when every g ≥ -feasibility and every |c| ≤ feasibility. SLSQP meets its
        constraints to about this; the callers restore them exactly afterwards (the exact best T).
    screen : float
        A round gets the local minima of g along each group (`ModelValues.groups`) that are below ``screen``,
        with their neighbours, and every row below TIGHT; the rows that break join the next round.
    max_rounds : int
        Screening rounds at most.
    metric : array, shape (n, n), optional
        A positive definite estimate of f's Hessian (e.g. Gauss-Newton's), given to SLSQP as the start of its
        quasi-Newton Hessian in every round (`_Frame`): the bounds are then rows. Ignored where not positive
        definite. On a 7-joint arm at α = 0.5 it cut the refinement's iterations from 300 to 80.
    max_work : float
        Rows × variables², summed over the iterations of every round, at most: SLSQP's dense subproblem costs about
        that many operations an iteration, so the run's cost is bounded whatever rows its rounds gather. A round is
        not run when what is left cannot pay for one of its iterations ("iteration limit").

    Returns
    -------
    LocalResult
        The best feasible point met during the whole run (the least f among points within
        ``feasibility``); the start when none was feasible, with status "infeasible".
    """
    cache: dict[bytes, ModelValues] = {}
    best: list = [None, np.inf]  # (x, f) of the best feasible point evaluated
    evaluations = [0]

    def values(x: np.ndarray) -> ModelValues:
        key = x.tobytes()
        if key not in cache:
            cache.clear()  # SLSQP asks for f, ∇f, g and ∂g at the same x, then moves on
            v = model(x)
            cache[key] = v
            if constraint_violation(v) <= feasibility and v.value < best[1]:
                best[0], best[1] = x.copy(), v.value
            evaluations[0] += 1
        return cache[key]

    x = np.clip(np.asarray(x0, dtype=float), lower, upper)
    scaling = None if metric is None else _scaling(metric)
    finite = np.isfinite(lower), np.isfinite(upper)
    bounds = list(zip(np.where(finite[0], lower, None), np.where(finite[1], upper, None)))
    if scaling is not None:
        low, high = np.flatnonzero(finite[0]), np.flatnonzero(finite[1])
        box_rows = np.concatenate([scaling[low], -scaling[high]])

        def box(x: np.ndarray) -> np.ndarray:
            return np.concatenate([x[low] - lower[low], upper[high] - x[high]])

    rows = _screened(values(x), screen)
    iterations, message, status, rounds, work = 0, "", "stalled", 0, 0.0
    for rounds in range(1, max_rounds + 1):  # noqa: B007 - the count is reported
        selected = np.flatnonzero(rows)
        n_rows = selected.size + values(x).equality.size + (0 if scaling is None else box_rows.shape[0])
        affordable = np.inf if np.isinf(max_work) else (max_work - work) // max(n_rows * x.size**2, 1)
        if affordable < 1:
            rounds -= 1
            status, message = "iteration limit", "the work bound (rows × variables²) is spent"
            break
        frame = _Frame(x, scaling)
        settled = _Settled(selected, tolerance, feasibility)
        constraints = [
            {
                "type": "ineq",
                "fun": lambda z, s=selected, f=frame: values(f.x(z)).inequality[s],
                "jac": lambda z, s=selected, f=frame: f.chain(dense_rows(values(f.x(z)).inequality_jacobian, s)),
            }
        ]
        if values(x).equality.size:
            constraints.append(
                {
                    "type": "eq",
                    "fun": lambda z, f=frame: values(f.x(z)).equality,
                    "jac": lambda z, f=frame: f.chain(values(f.x(z)).equality_jacobian),
                }
            )
        if scaling is not None:  # the bounds on x are rows in z
            constraints.append({"type": "ineq", "fun": lambda z, f=frame: box(f.x(z)), "jac": lambda z: box_rows})

        def gradient(z: np.ndarray, f: _Frame = frame, watch: _Settled = settled) -> np.ndarray:
            v = values(f.x(z))
            watch(z, v)  # SLSQP asks for ∇f at its start and at every iterate its line search accepts
            return f.chain(v.gradient)

        try:
            result = minimize(
                lambda z, f=frame: values(f.x(z)).value,
                frame.start,
                jac=gradient,
                method="SLSQP",
                bounds=bounds if scaling is None else None,
                constraints=constraints if selected.size else constraints[1:],
                options={"maxiter": int(min(max_iterations, affordable)), "ftol": tolerance},
            )
            ended, nit, code, message = result.x, int(result.nit), int(result.status), str(result.message)
        except _RoundEnd as end:
            ended, nit, code, message = settled.z, settled.accepted - 1, -1, str(end)
        iterations += nit
        work += nit * n_rows * x.size**2
        landed = np.clip(frame.x(ended), lower, upper)
        at = values(landed)
        missed = (at.inequality < 0.0) & ~rows  # any broken row left out: SLSQP never saw it
        status = "converged" if code == 0 or settled.stopped else "iteration limit" if code == 9 else "stalled"
        rows |= _screened(at, screen)  # the rows that came near or broke join the next round
        if not np.any(missed):
            x = landed
            break
        # A round that broke its left-out rows badly has gone through the gaps between the rows it had (a torque
        # peak moved between samples, a body into an obstacle): the next one starts again where this one did.
        if -np.min(at.inequality[missed]) < RUNAWAY:
            x = landed
    if best[0] is None:
        v = values(x)
        return LocalResult(
            x, v.value, constraint_violation(v), iterations, evaluations[0], rounds, "infeasible", message
        )
    if best[1] < values(x).value or constraint_violation(values(x)) > feasibility:
        x = best[0]
    v = values(x)
    return LocalResult(x, v.value, constraint_violation(v), iterations, evaluations[0], rounds, status, message)


def _scaling(metric: np.ndarray) -> np.ndarray | None:
    """S = R⁻¹ with Rᵀ R = metric (Cholesky), or None where the metric is not positive definite."""
    try:
        R = np.linalg.cholesky(metric).T
    except np.linalg.LinAlgError:
        return None
    return scipy.linalg.solve_triangular(R, np.eye(R.shape[0]))


@dataclass(frozen=True, eq=False)
class _Frame:
    """The variables z a round's SLSQP moves in: x = origin + S z, or x = z without a scaling S.

    SLSQP starts every round with the identity as its quasi-Newton Hessian: in z, that identity is the metric Rᵀ R
    in x, so the first step is a Newton step of the metric instead of a steepest-descent one.
    """

    origin: np.ndarray
    scaling: np.ndarray | None

    @property
    def start(self) -> np.ndarray:
        return self.origin if self.scaling is None else np.zeros(self.origin.size)

    def x(self, z: np.ndarray) -> np.ndarray:
        return z if self.scaling is None else self.origin + self.scaling @ z

    def chain(self, derivative: np.ndarray) -> np.ndarray:
        """A derivative with respect to x (…, n) as one with respect to z."""
        return derivative if self.scaling is None else derivative @ self.scaling


class _RoundEnd(Exception):  # noqa: N818 - a signal that ends a round, not an error
    """`_Settled` ends a round from inside SLSQP: the round ends at the accepted iterate it judged."""


class _Settled:
    """Watches a round's accepted iterates and ends the round (`_RoundEnd`) once f has moved by less than
    ``tolerance`` (relative, at least absolute) over SETTLED iterations at a point that keeps the round's rows
    (``selected``) and the equalities to ``feasibility`` ("converged"), or as soon as a row the round left out is
    broken by more than ADRIFT.

    It is called where SLSQP asks for ∇f, which it does at its start and at every iterate its line search accepts.
    scipy's callback would not do: it reports each iteration's first trial point, the full step, before the line
    search judges it (scipy issue 17648). A trial ran T to its bound and broke rows by 10¹⁶ where the line search went a
    short way; a round ended there took every row broken there in, thousands.
    """

    def __init__(self, selected: np.ndarray, tolerance: float, feasibility: float) -> None:
        self.selected, self.tolerance, self.feasibility = selected, tolerance, feasibility
        self.f: list[float] = []
        self.z: np.ndarray | None = None  # the last accepted iterate, in the round's variables
        self.accepted = 0
        self.stopped = False

    def __call__(self, z: np.ndarray, v: ModelValues) -> None:
        self.z, self.accepted = np.array(z, dtype=float), self.accepted + 1
        if np.min(np.delete(v.inequality, self.selected), initial=np.inf) < -ADRIFT:
            raise _RoundEnd("a row the round left out is broken beyond ADRIFT")
        self.f.append(v.value)
        if len(self.f) <= SETTLED:
            return
        recent = np.array(self.f[-SETTLED - 1 :])
        if np.ptp(recent) > self.tolerance * max(1.0, abs(v.value)):
            return
        if np.min(v.inequality[self.selected], initial=np.inf) < -self.feasibility:
            return
        if v.equality.size and np.max(np.abs(v.equality)) > self.feasibility:
            return
        self.stopped = True
        raise _RoundEnd("f settled at a point that keeps the round's rows")


def dense_rows(jacobian: np.ndarray | sp.spmatrix | sp.sparray | StackedRows, rows: np.ndarray) -> np.ndarray:
    """The given rows (sorted indices) of a Jacobian, as an array."""
    if isinstance(jacobian, StackedRows):
        return jacobian.rows(rows)
    return jacobian[rows].toarray() if sp.issparse(jacobian) else jacobian[rows]


TIGHT = 0.01  # rows this close to their bound are always kept


def _screened(v: ModelValues, screen: float) -> np.ndarray:
    """The rows given to SLSQP: peaks of each group below ``screen``, with their neighbours, and every tight row.

    Along a group (a limit sampled along the trajectory) only a local minimum of g can become the binding
    sample; its neighbours let the peak move by a sample within a round. A KKT point has at most as many active
    rows as variables, so a few rows per peak suffice where thousands of samples are checked.
    """
    g = v.inequality
    groups = np.arange(g.size) if v.groups is None else v.groups
    same = groups[1:] == groups[:-1]  # row r + 1 follows row r in its group
    peak = np.ones(g.size, bool)
    peak[1:] &= ~same | (g[1:] <= g[:-1])
    peak[:-1] &= ~same | (g[:-1] <= g[1:])
    kept = (peak & (g < screen)) | (g < TIGHT)  # broken rows are below TIGHT too
    kept[1:] |= kept[:-1] & same
    kept[:-1] |= kept[1:] & same
    return kept


def constraint_violation(v: ModelValues) -> float:
    """The largest violation of any constraint, 0 when all hold."""
    worst = 0.0
    if v.inequality.size:
        worst = max(worst, float(-np.min(v.inequality)))
    if v.equality.size:
        worst = max(worst, float(np.max(np.abs(v.equality))))
    return max(worst, 0.0)
