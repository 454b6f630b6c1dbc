"""The local refinement after the genetic search: spline profiles Q(ξ) and T optimised together (README §Refinement).

The genetic search (README §5) finds the basin; this stage goes to the bottom of it. The profile becomes one
cubic spline per joint through uniform knots in ξ, at rest at both ends (`trajplan.profile.spline_basis`), and
its interior ordinates and T are optimised together by a constrained SQP method (`trajplan.local`) with every limit a
constraint at every sample — never a penalty:

    minimise  J(C, T) = T [α + (1-α)(β Σ_s w_s Σ_i τ̄_si² + (1-β) Σ_s w_s Σ_i τ̄_si² (Q'_si / (T v_i))²)]  (eq. 3.14)
    subject to  |τ̄_si| ≤ 1 at every sample s; |Q'_i| ≤ v_i T and lower_i ≤ Q_i ≤ upper_i at every knot and every
                stationary point inside a piece (exact: Q is cubic, Q' quadratic per piece); |Q''_ik| ≤ a_i T²
                at every knot k (exact: Q'' is piecewise linear); |Q'''_ig| ≤ j_i T³ on every piece g (exact:
                Q''' is piecewise constant, so these are both one-sided values at every knot).

with τ = h(Q, Q', Q'')/T² + Fv∘Q'/T + G(Q) + Fs∘sign(Q') (eq. 3.21; h and G from one RNEA pass). Derivatives
are exact up to rounding: the samples are linear in the ordinates (fixed basis matrices), and the torque's
partial derivatives at each sample come from RNEA on perturbed states, batched in one call: h is linear in
Q'' (one unit step gives M(Q) + A exactly) and quadratic in Q' (a central difference is exact), and only the
dependence on Q needs a true finite difference (central, δ = 1e-5 rad: error ~1e-10 relative).

The knots are then doubled (9 → 17 → 33 → …, each stage started from the previous optimum, which the finer
spline represents exactly) until J improves by less than a tolerance or the largest number of knots is
reached; from there, for minimum time without via points, knots are inserted only in the pieces where the optimum
switches (`switching_knots`: a limit turning active or inactive, a jerk between its bang-bang values), round after
round while J still gains.

A joint whose start and goal coincide may wander wherever J does not care (minimum time: only the slowest
joint sets T): a final check puts it back at rest (`hold_still`) when that keeps every limit and costs at most IDLE_COST
of J. Where its motion does lower J (example 2: moving joint 1 makes the arm faster), it keeps it.

The splines are those of `trajplan.profile.rest_spline` for the task's ends: with "acceleration" ends Q'' = 0 at
ξ = 0 and 1 by construction (two more breakpoints, no extra constraint), and every exact row above runs over
the breakpoints, not only the knots.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from trajplan.method.local import (
    LocalResult,
    Model,
    ModelValues,
    StackedRows,
    constraint_violation,
    minimize_constrained,
    restricted,
)
from trajplan.method.profile import (
    Knots,
    family_basis,
    fit_spline,
    knot_positions,
    motion_times,
    profile_derivatives,
    resample_spline,
    rest_spline,
    xi_grid,
)
from trajplan.plan.limits import CLEARANCE, LIMITS, SELF_CLEARANCE, VIA, VIA_GAP
from trajplan.plan.solution import RefinementStage
from trajplan.plan.stage import StageGrid, StageState, stage_grid, stage_state
from trajplan.problem.bind import STILL, Problem
from trajplan.terms import Ends

FIRST_KNOTS = 9  # the first stage's knots per joint spline, ends included (8 pieces)
SQP_TOLERANCE = 1e-6  # SLSQP's accuracy: on the change of J (relative) and on the constraint rows alike
# of the largest diagonal entry: the least curvature `criterion_metric` gives a direction (no result of the thesis's
# examples or a Panda changes between 1e-9 and 1e-6; at 1e-3 the Panda took 50 % more iterations)
METRIC_FLOOR = 1e-6
# rows × variables² over a stage's SLSQP iterations (`minimize_constrained`'s max_work), at most: 4·10⁹ is 10-15 s
# here. Set when rounds ended at SLSQP's trial points and restarted with every row broken there in (MotionBenchMaker's
# table_pick 3: 8,000 rows × 325 variables at 4 s an iteration, 85 s in one stage for J 10⁻⁷ lower); it stays as a
# bound on what one stage may cost. The Panda's stages against Ruckig took up to 2.7·10⁹ even then.
STAGE_WORK = 4e9
SCREEN = 0.2  # a stage starts with the peaks of the limits used above 80 % (`trajplan.local`, screening)
CARRY = 0.05  # first-stage optima within this of the best (relative J) also go on to the finer stages
TIE = 1e-4  # relative J: first-stage optima this close are one (the first kept)
IDLE_COST = 1e-3  # relative J: joints that need not move are put back at rest when that costs at most this
FEASIBLE = 1e-9  # normalised use above 1 that the final check of resting joints allows (rounding)
DISTINCT = 0.25  # rad or m: seeds whose profiles Q(ξ) differ by less than this are taken for one basin
VIA_PASSES = 4  # corrections at most, each from the residual the last one left
PAIR_ROUNDS = 3  # runs of a stage at most: the first, then again with the clearance pairs its optimum broke
SWITCH_ROUNDS = (
    5  # knot insertions at most after the uniform stages, each halving the pieces where the optimum switches
)
SWITCH_PIECES = 4  # the inserted knots make at most this many times the finest uniform stage's pieces
# A round of insertions gains about half of what the one before it gained (the Panda: 2.3, 0.8, 0.5, 0.2 %; the
# closed-form trapezoid: 60, 40, 45 %): rounds stop once the next one is expected to gain less than the tolerance.
EXPECTED_GAIN = 0.5
# of the pieces where the optimum switches, the share that must fit under SWITCH_PIECES for a last round: on the
# Panda, 20 of 22 took T/T_Ruckig from 1.0060 to 1.0038 in 1.8 s; 7 of 10 made it worse (stalled) in 38 s
FITTING = 0.8
# An insertion round starts from T (1 + RESTART): its spline is the coarse optimum, where every row of a velocity
# plateau is active at once, and SLSQP started there stalled in one iteration (the Panda: 3 of 10 tasks stopped at
# 0.3-0.6 % above Ruckig's T; from a little slack, at 0.03-0.18 %).
RESTART = 1e-3
FREE_USE = 0.9  # normalised use: at α = 1, a joint below this on every limit is held in the knot insertions
ACTIVE = 1e-4  # normalised use: a limit this close to 1 is active (SLSQP meets its rows to SQP_TOLERANCE)
# The screen of the basins (`screen_seeds`): one cheap stage per seed, so that the refinement's full stages go to the
# basins whose bottom is low, not to those whose seed is (example 4: the folded seed that leads to J* ranked 9th of the
# 80 folding all four joints by its own J, 1st after this stage).
SCREEN_KNOTS = 5  # knots per joint spline, ends included (3 knots and 4 ranked J*'s basin 52nd and 54th)
SCREEN_SAMPLES = 17  # the screen's grid, samples at least
SCREEN_ITERATIONS = 40  # SLSQP's iterations at most (10 or 15 stopped too early to rank the basins)


@dataclass(frozen=True, eq=False)
class Refinement:
    """The refined spline profile and the stages that led to it."""

    ordinates: np.ndarray  # (n_knots, n_dof): Q(ξ) control points, ends included
    T: float  # s, the optimiser's (the caller recomputes the exact best T on its dense grid)
    J: float
    stages: tuple[RefinementStage, ...]
    via_xi: np.ndarray  # (n_via,): ξ at which each via point is passed
    knots: tuple[float, ...] | None = None  # the knots' ξ where knots were inserted; None: uniform


def meet_via_points(
    problem: Problem, C: np.ndarray, via_xi: np.ndarray, ends: Ends, knots: Knots | None = None
) -> np.ndarray:
    """Move the interior ordinates by the least amount that puts every via point within its tolerance.

    SLSQP meets its equalities to ~1e-6; the correction, ΔC = Bᵀ(BBᵀ)⁻¹ e per joint with B the basis at the via
    points' ξ and e the excess over the aimed tolerance, is of that size, and makes them hold to rounding.
    """
    if via_xi.size == 0:
        return C
    basis = family_basis(rest_spline(C.shape[0] if knots is None else knots, ends), via_xi)[0]  # (n_via, n_knots)
    inverse = np.linalg.pinv(basis[:, 1:-1])  # the least-norm correction, B⁺ = Bᵀ(BBᵀ)⁻¹
    # Aimed inside the tolerance (`ViaPoints.aimed`), and applied until it holds: with many via points close together
    # B is ill-conditioned and one correction leaves ~1e-8 (64 via points, tolerance 0.01: `verify` refused 4).
    target = VIA.aimed(problem)
    met = np.array(C, dtype=float)
    for _ in range(VIA_PASSES):
        residual = basis @ met - problem.via.q
        excess = residual - np.clip(residual, -target, target)
        if not np.any(excess):
            break
        met[1:-1] -= inverse @ excess
    return met


def stage_criterion(state: StageState) -> tuple[float, np.ndarray]:
    """Return J and dJ/dx at a stage's point (Bendali 2012, eq. 3.14, with the grid's quadrature)."""
    problem = state.problem
    alpha, beta = problem.alpha, problem.beta
    tau = state.tau_bar
    integrand = np.zeros(tau.shape[0])
    d_integrand = np.zeros((tau.shape[0], state.C[1:-1].size + 1))
    if alpha < 1:  # J = αT otherwise: no torque derivative needed
        dtau = state.dtau_bar
    if alpha < 1 and beta > 0:
        integrand += beta * np.sum(tau * tau, axis=1)
        d_integrand += 2.0 * beta * np.einsum("si,siv->sv", tau, dtau)
    if alpha < 1 and beta < 1:  # power (τ̄ q̇/v)²; build_problem made sure that every joint has its v
        r, dr = state.linear(state.grid.basis[1], 1, problem.limits.velocity)
        integrand += (1 - beta) * np.sum((tau * r) ** 2, axis=1)
        d_integrand += (
            2.0 * (1 - beta) * (np.einsum("si,siv->sv", tau * r * r, dtau) + np.einsum("si,siv->sv", tau * tau * r, dr))
        )
    mean = alpha + (1 - alpha) * (state.grid.weights @ integrand)
    gradient = state.T * (1 - alpha) * (state.grid.weights @ d_integrand)
    gradient[-1] += mean
    return state.T * mean, gradient


def criterion_metric(state: StageState, scale: float, n_via: int) -> np.ndarray | None:
    """The Gauss-Newton Hessian of J / scale over x at a stage's point, for SLSQP's start (`minimize_constrained`).

    J's torque part is a sum of squares, T Σ_s w_s Σ_i e_si² with e = √β τ̄ and √(1-β) τ̄ q̇/v: its Gauss-Newton
    Hessian is 2 T Σ_s w_s Σ_i ∇e_si ∇e_siᵀ (J's own scale; the curvature of T itself left out). None at α = 1,
    where J = T is linear. Directions J does not curve in (the via points' ξ) get METRIC_FLOOR of its largest
    diagonal entry.
    """
    problem = state.problem
    alpha, beta = problem.alpha, problem.beta
    if alpha >= 1:
        return None
    tau, dtau = state.tau_bar, state.dtau_bar
    weights = 2.0 * (1 - alpha) * state.T / scale * state.grid.weights
    metric = beta * np.einsum("s,siv,siw->vw", weights, dtau, dtau)
    if beta < 1:
        r, dr = state.linear(state.grid.basis[1], 1, problem.limits.velocity)
        de = dtau * r[..., None] + tau[..., None] * dr
        metric += (1 - beta) * np.einsum("s,siv,siw->vw", weights, de, de)
    metric = np.pad(metric, (0, n_via))
    diagonal = np.diag(metric)
    if not np.max(diagonal) > 0:
        return None
    metric[np.diag_indices_from(metric)] = np.maximum(diagonal, METRIC_FLOOR * np.max(diagonal))
    return metric


def _group_ids(sizes: list[tuple[int, int]]) -> np.ndarray:
    """Number the row blocks of the families in order: (rows, block length) per family → a group id per row."""
    ids, first = [], 0
    for size, block in sizes:
        ids.append(first + np.arange(size) // block)
        first += size // block
    return np.concatenate(ids)


def stage_model(
    problem: Problem, grid: StageGrid, start: np.ndarray, goal: np.ndarray, scale: float, n_via: int = 0
) -> Model:
    """The NLP of one stage as a `trajplan.local.Model`: x = (interior ordinates, knot by knot; T; via ξ), J / scale."""
    n_knots, n_dof = grid.basis.shape[2], start.size
    n_ordinates = (n_knots - 2) * n_dof

    def model(x: np.ndarray) -> ModelValues:
        C = np.concatenate([start[None], x[:n_ordinates].reshape(n_knots - 2, n_dof), goal[None]])
        state = stage_state(problem, grid, C, float(x[n_ordinates]), x[n_ordinates + 1 :])
        J, gradient = stage_criterion(state)
        # every limit's refinement face (`trajplan.plan.limits`); the via points' carry their equalities too
        rows = [limit.rows(state) for limit in LIMITS if not limit.spans_via_times]
        via, (equality, equality_jacobian) = VIA.rows_and_equalities(state)
        rows.append(via)
        # the families' blocks as they are: the via points' ξ, the last columns, are the via rows' alone
        jacobian = StackedRows([dg for _, dg, _ in rows], x.size)
        return ModelValues(
            groups=_group_ids([(g.size, block) for g, _, block in rows]),
            value=J / scale,
            gradient=np.pad(gradient, (0, n_via)) / scale,
            inequality=np.concatenate([g for g, _, _ in rows]),
            inequality_jacobian=jacobian,
            equality=equality.ravel(),
            equality_jacobian=equality_jacobian.reshape(-1, x.size),
        )

    return model


def optimise_stage(
    problem: Problem,
    ordinates: np.ndarray,
    T: float,
    min_samples: int,
    max_iterations: int = 150,
    via_xi: np.ndarray | None = None,
    knots: Knots | None = None,
    free: np.ndarray | None = None,
) -> tuple[np.ndarray, float, float, LocalResult, StageGrid, np.ndarray]:
    """Optimise the interior ordinates (n_knots, n_dof), T and the via points' ξ of one spline profile together.

    ``knots``: the spline's (`trajplan.method.profile.Knots`), by default n_knots uniform ones. ``free``: (n_dof,)
    bool, the joints whose ordinates are optimised (`setting_joints`), the others held; by default all. Returns the
    ordinates, T, J, the optimiser's result, the stage's grid and the via points' ξ (README §Refinement, §Via points and
    obstacles).
    """
    n_knots, n_dof = ordinates.shape
    via_xi = np.zeros(0) if via_xi is None else np.asarray(via_xi, dtype=float)
    n_via, n_ordinates = via_xi.size, (n_knots - 2) * n_dof
    grid = stage_grid(n_knots if knots is None else knots, min_samples, problem.ends)
    start, goal = ordinates[0], ordinates[-1]
    limits = problem.limits
    x0 = np.concatenate([ordinates[1:-1].ravel(), [T], via_xi])
    lower = np.concatenate([np.tile(limits.lower, n_knots - 2), [1e-6 * T], np.full(n_via, VIA_GAP)])
    upper = np.concatenate([np.tile(limits.upper, n_knots - 2), [np.inf], np.full(n_via, 1.0 - VIA_GAP)])
    # the obstacles' pairs and the robot's own that get rows (`StageGrid.pairs`, `.self_pairs`)
    families = [(limit, field) for limit, field in ((CLEARANCE, "pairs"), (SELF_CLEARANCE, "self_pairs"))
                if limit.active(problem)]  # fmt: skip
    chosen = {field: limit.stage_pairs(problem, grid, ordinates) for limit, field in families}
    for _ in range(PAIR_ROUNDS):
        grid = dataclasses.replace(grid, **chosen)
        # J relative to its start value: SLSQP's ftol is then relative; the metric from the same point's torques
        at_start = stage_state(problem, grid, ordinates, T, via_xi)
        scale = max(stage_criterion(at_start)[0], 1e-12)
        model = stage_model(problem, grid, start, goal, scale, n_via)
        restore = bool(families) or n_via > 0
        metric = criterion_metric(at_start, scale, n_via)
        if free is None:
            result = _stage_optimum(model, x0, lower, upper, max_iterations, restore, metric)
        else:
            kept = np.concatenate(
                [
                    (np.arange(n_knots - 2)[:, None] * n_dof + np.flatnonzero(free)).ravel(),
                    n_ordinates + np.arange(1 + n_via),
                ]
            )
            part = _stage_optimum(
                restricted(model, x0, kept),
                x0[kept],
                lower[kept],
                upper[kept],
                max_iterations,
                restore,
                None if metric is None else metric[np.ix_(kept, kept)],
            )
            x = x0.copy()
            x[kept] = part.x
            result = dataclasses.replace(part, x=x)
        # A pair left out because it was far at the start may have broken the margin on the way (a seed that goes
        # round an obstacle, and an optimum that cuts through it): then again from the seed, with the pairs near
        # where it ended in too.
        reached = np.concatenate([start[None], result.x[:n_ordinates].reshape(n_knots - 2, n_dof), goal[None]])
        grown = False
        for limit, field in families:
            pairs = chosen[field]
            broken = limit.stage_pairs(problem, grid, reached, influence=0.0)
            if np.unique(np.concatenate([pairs, broken]), axis=0).shape[0] > pairs.shape[0]:
                chosen[field] = np.unique(np.concatenate([pairs, limit.stage_pairs(problem, grid, reached)]), axis=0)
                grown = True
        if not grown:
            break
    C = np.concatenate([start[None], result.x[:n_ordinates].reshape(n_knots - 2, n_dof), goal[None]])
    via_xi = result.x[n_ordinates + 1 :]
    C = meet_via_points(problem, C, via_xi, problem.ends, grid.knots)
    return C, float(result.x[n_ordinates]), float(result.value * scale), result, grid, via_xi


def _stage_optimum(
    model: Model,
    x0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    max_iterations: int,
    restore: bool,
    metric: np.ndarray | None = None,
) -> LocalResult:
    """SLSQP on J from x0, or from the feasible point nearest to it where x0 breaks a constraint (``restore``); with
    J's ``metric`` as its Hessian's start where given (`criterion_metric`)."""
    restored = nearest_feasible(model, x0, lower, upper, max_iterations) if restore else x0
    if restored is None:  # no feasible point near this seed: SLSQP on J would wander as long and end there too
        values = model(x0)
        return LocalResult(
            x0, values.value, constraint_violation(values), 0, 1, 0, "infeasible", "no feasible point found"
        )
    return minimize_constrained(
        model,
        restored,
        lower,
        upper,
        max_iterations=max_iterations,
        tolerance=SQP_TOLERANCE,
        screen=SCREEN,
        metric=metric,
        max_work=STAGE_WORK,
    )


def nearest_feasible(
    model: Model, x0: np.ndarray, lower: np.ndarray, upper: np.ndarray, max_iterations: int
) -> np.ndarray | None:
    """The feasible point nearest to x0 (least Σ(x - x0)²): x0 itself when it is feasible, None when none is found.

    A seed through an obstacle or off its via points is far outside the constraints' linearisation: SLSQP started
    there on J runs away (on the planar 3R through a sphere: T grew to 10⁵ s, "positive directional derivative").
    Restoring feasibility first, on a convex objective, and minimising J from there, reaches the optimum.
    """
    if constraint_violation(model(x0)) <= FEASIBLE:
        return x0

    def nearest(x: np.ndarray) -> ModelValues:
        values = model(x)
        return dataclasses.replace(values, value=float((x - x0) @ (x - x0)), gradient=2.0 * (x - x0))

    # every peak of every row group: far from feasible, rows left out break by more than a round can mend
    result = minimize_constrained(
        nearest, x0, lower, upper, max_iterations=max_iterations, tolerance=1e-10, screen=np.inf, max_rounds=3
    )
    return None if result.status == "infeasible" else result.x


def refine_profile(
    problem: Problem,
    seeds: list[tuple[np.ndarray, float, np.ndarray]],
    *,
    max_knots: int,
    tolerance: float,
    min_samples: int,
    knots: tuple[float, ...] | None = None,
    switch_rounds: int = SWITCH_ROUNDS,
) -> Refinement | None:
    """Refine spline profiles from the genetic search's best ones over finer and finer knots (README §Refinement).

    Parameters
    ----------
    problem : Problem
    seeds : list of (ordinates (FIRST_KNOTS, n_dof), T, via ξ (n_via,))
        Starting profiles, e.g. the search's best distinct individuals fitted to splines
        (`trajplan.profile.fit_spline`), with their best T and the ξ at which they pass the via points.
    max_knots : int
        The finest uniform spline, in knots per joint, ends included.
    tolerance : float
        Stop doubling the knots, or inserting them, when J improves by less than this, relative.
    min_samples : int
        Each stage's grid has at least this many ξ samples.
    knots : tuple of float, optional
        The seeds' knots (their ξ), by default uniform.
    switch_rounds : int
        Knot insertions at most (`switching_knots`) after the uniform stages, while J still gains ``tolerance``.

    Returns
    -------
    Refinement or None
        The best feasible profile met, with its stages in the order run (the first stage from each seed, then the
        finer ones of each distinct first-stage optimum within CARRY of the best); None when no seed reached a
        feasible profile.
    """
    stages: list[RefinementStage] = []

    def run(
        ordinates: np.ndarray, T: float, via_xi: np.ndarray, knots: Knots | None, free: np.ndarray | None = None
    ) -> tuple[np.ndarray, float, float, np.ndarray, StageGrid] | None:
        started = time.perf_counter()
        C, T_opt, J, result, grid, via_xi = optimise_stage(
            problem, ordinates, T, min_samples, via_xi=via_xi, knots=knots, free=free
        )
        stages.append(
            RefinementStage(
                C.shape[0], grid.xi.size, T_opt, J, result.iterations, result.status, time.perf_counter() - started
            )
        )
        if result.status == "infeasible":
            return None
        return C, T_opt, J, via_xi, grid

    first = sorted((r for r in (run(*seed, knots) for seed in seeds) if r is not None), key=lambda r: r[2])
    if not first:
        return None
    # A basin's ranking can change with the knots (example 4: the straight line's is 1 % worse at 9 knots and 4 %
    # better at 17), so every distinct first-stage optimum within CARRY of the best goes on to the finer stages.
    carried = [r for r in first if r[2] <= (1 + CARRY) * first[0][2]]
    # Once per basin: an optimum goes on only when its profile differs from every one before it by more than DISTINCT
    # and its J does not tie theirs (α = 1: the same T, set by one joint's limit that the other joints' paths do not
    # change; in the Panda's box cell five seeds met T = 1.5131 s, and each was refined at 17 knots).
    carried = [
        r
        for k, r in enumerate(carried)
        if all(np.max(np.abs(r[0] - q[0])) > DISTINCT and r[2] > (1 + TIE) * q[2] for q in carried[:k])
    ]
    finals = []
    for reached in carried:
        C, T, J, via_xi, grid = reached
        converged = knots is not None  # a given set of knots is refined by insertion only
        gain = np.inf
        while not converged and 2 * C.shape[0] - 1 <= max_knots:
            finer = run(resample_spline(C, 2 * C.shape[0] - 1, problem.ends), T, via_xi, None)
            if finer is None or finer[2] >= J:
                converged = True
                break
            gain = (J - finer[2]) / J
            converged = gain < tolerance
            C, T, J, via_xi, grid = finer
        # Past the uniform stages, knots go where the optimum switches (README §Refinement): a minimum-time motion
        # under jerk limits is bang-bang in the jerk, and a uniform spline can switch only at its knots (the Panda's
        # T was 3.5 % above Ruckig's at 17 uniform knots and 0.6 % at 65; inserting knots into the switching pieces
        # alone reaches 65 knots' T with 37 of them).
        # Only for minimum time: with α < 1 the rounds cost more than they gain (the Panda at α = 0.5, with
        # `criterion_metric`: J 1.9 % lower in 10 s instead of 2.6 s, 2.1 % lower in 18 s with 3 kg; 0.2 s an
        # iteration at 65 knots). Not with via points either: with 64 of them the inserted knots' optimum failed the
        # dense re-check, and the search's profile was kept instead (T 22.6 s against 3.8 s).
        inserting = not converged and problem.alpha == 1 and problem.via is None
        gains = [gain]  # the uniform stages' last, then each round's
        for _ in range(switch_rounds if inserting else 0):
            # the next round would gain less than the tolerance; after the first, judged by the larger of its gain
            # and the uniform stages': a first round can gain little where the next ones gain much (the UR5's task 8
            # of `bench_ruckig.py`: 0.03 % then 0.43, 0.10 and 0.03 %, 1.0057 → 1.0004 × Ruckig's T)
            if EXPECTED_GAIN * (max(gains[-2:]) if len(gains) == 2 else gains[-1]) < tolerance:
                break
            state = stage_state(problem, grid, C, T, via_xi)
            inserted = switching_knots(state, SWITCH_PIECES * (max_knots - 1) + 1)
            if inserted is None:
                break
            coarse = None if isinstance(grid.knots, int) else grid.knots
            ordinates = resample_spline(C, inserted, problem.ends, coarse)
            finer = run(ordinates, T * (1 + RESTART), via_xi, inserted, setting_joints(state))
            if finer is None or finer[2] >= J:
                break
            gains.append((J - finer[2]) / J)
            C, T, J, via_xi, grid = finer
        finals.append((C, T, J, via_xi, grid.knots))
    C, T, J, via_xi, final_knots = min(finals, key=lambda r: r[2])
    final_knots = None if isinstance(final_knots, int) else final_knots
    C, T, J = rest_idle_joints(problem, C, T, J, min_samples, via_xi, final_knots)
    return Refinement(ordinates=C, T=T, J=J, stages=tuple(stages), via_xi=via_xi, knots=final_knots)


def setting_joints(state: StageState) -> np.ndarray | None:
    """The joints that can set a minimum-time motion's T, (n_dof,) bool: those with a limit (velocity, acceleration,
    jerk or effort) used above FREE_USE; None (every joint) unless α = 1 without via points, or when all or none are.

    With J = T, a joint whose limits all keep their distance does not set the optimum, and holding it (the finer
    spline represents its profile exactly) leaves the SQP a fraction of the variables: on the Panda, one to three of
    seven without obstacles, five of seven at a table. Its rows stay, so that T cannot shrink past where it would
    reach a limit, and so do the clearance rows: a held joint moves the bodies as before, and the others keep them
    clear (at the table 1.25544 s against 1.25538 s with every joint free, in 1.9 s instead of 9.4 s).
    """
    problem = state.problem
    if problem.alpha < 1 or problem.via is not None:
        return None
    grid, limits, u = state.grid, problem.limits, 1.0 / state.T
    used = np.max(
        [
            np.abs(grid.basis[1] @ state.C).max(axis=0) * u / limits.velocity,
            np.abs(grid.knot_acceleration @ state.C).max(axis=0) * u * u / limits.acceleration,
            np.abs(grid.jerk @ state.C).max(axis=0) * u**3 / limits.jerk,
            np.abs(state.tau_bar).max(axis=tuple(range(state.tau_bar.ndim - 1))),
        ],
        axis=0,
    )
    free = used >= FREE_USE
    return free if np.any(free) and not np.all(free) else None


def switching_knots(state: StageState, most: int) -> tuple[float, ...] | None:
    """The stage's knots with one more in the middle of every piece where the optimum switches, ``most`` knots at the
    most (the widest such pieces first); None when none does, or when fewer than FITTING of them fit.

    A piece switches where a limit of a joint passes from active (use within ACTIVE of 1) to inactive along it: the
    velocity, acceleration, effort and position uses at the grid's samples, or, for a joint whose jerk limit is active
    somewhere, a jerk that is neither at its limit nor zero (the spline's compromise between two bang-bang values that
    the optimum would switch between inside the piece). README §Refinement.
    """
    problem, grid = state.problem, state.grid
    edges = knot_positions(grid.knots)
    limits, u = problem.limits, 1.0 / state.T
    span = limits.upper - limits.lower
    with np.errstate(invalid="ignore"):  # a joint without position limits: -inf + inf
        centre = np.where(np.isfinite(span), limits.lower + 0.5 * span, 0.0)
    used = [
        np.abs(grid.basis[1] @ state.C) * u / limits.velocity,
        np.abs(grid.basis[2] @ state.C) * u * u / limits.acceleration,
        np.abs(state.tau_bar),
        np.abs(grid.basis[0] @ state.C - centre) / np.where(np.isfinite(span), 0.5 * span, np.inf),
    ]
    marked = np.zeros(edges.size - 1, bool)
    middle = 0.5 * (grid.xi[1:] + grid.xi[:-1])
    for use in used:  # (n_xi, n_dof) each
        active = use >= 1.0 - ACTIVE
        change = np.any(active[1:] != active[:-1], axis=1)
        marked[np.searchsorted(edges, middle[change], side="right") - 1] = True
    family = rest_spline(grid.knots, grid.ends)
    jerk = np.abs(grid.jerk @ state.C) * u**3 / limits.jerk  # (n_pieces, n_dof), inf limits give 0
    partial = (jerk > ACTIVE) & (jerk < 1.0 - ACTIVE) & np.any(jerk >= 1.0 - ACTIVE, axis=0)
    pieces = np.flatnonzero(np.any(partial, axis=1))
    marked[np.searchsorted(edges, 0.5 * (family.breaks[pieces] + family.breaks[pieces + 1]), side="right") - 1] = True
    room = most - edges.size
    if not np.any(marked) or room < FITTING * np.count_nonzero(marked):
        return None
    # at most ``most`` knots in all: the widest marked pieces first (a knot there moves the switch furthest)
    widest = np.flatnonzero(marked)[np.argsort(-np.diff(edges)[marked], kind="stable")][: most - edges.size]
    inserted = 0.5 * (edges[:-1][widest] + edges[1:][widest])
    return tuple(float(x) for x in np.sort(np.concatenate([edges, inserted])))


def hold_still(problem: Problem, ordinates: np.ndarray) -> np.ndarray:
    """The ordinates (n_knots, n_dof) with every joint whose goal is its start held there (README §Refinement, ties).

    A joint that a via point moves away from its start is not idle.
    """
    idle = np.abs(problem.goal - problem.start) <= STILL
    if problem.via is not None:
        idle &= np.all(np.abs(problem.via.q - problem.start) <= STILL, axis=0)
    held = np.array(ordinates, dtype=float)
    held[:, idle] = problem.start[idle]
    return held


def rest_idle_joints(
    problem: Problem,
    C: np.ndarray,
    T: float,
    J: float,
    min_samples: int,
    via_xi: np.ndarray | None = None,
    knots: tuple[float, ...] | None = None,
) -> tuple[np.ndarray, float, float]:
    """Put the joints that need not move back at rest when every limit still holds and J grows by at most IDLE_COST.

    With α = 1 the search's profiles let such a joint wander at no cost, and the refinement, which follows J's
    gradient, has no reason to bring it back; a gain in J below 0.1 % is no reason to move either (an engineer
    reads a wrist that swings out and back as a fault). Checked on the stage's own rows (every limit's,
    `trajplan.plan.limits.LIMITS`) at T and at T stretched by up to IDLE_COST (SLSQP meets its rows to SQP_TOLERANCE:
    a row it left at 1 + 3e-7 is met by a stretch of 1e-6); the caller's dense check follows.
    """
    held = hold_still(problem, C)
    if np.array_equal(held, C):
        return C, T, J
    grid = stage_grid(C.shape[0] if knots is None else knots, min_samples, problem.ends)
    for duration in T * (1 + np.array([0.0, 1e-6, 1e-5, 1e-4, IDLE_COST])):
        state = stage_state(problem, grid, held, duration, via_xi)
        rows = np.concatenate([limit.rows(state)[0] for limit in LIMITS])
        J_held = stage_criterion(state)[0]
        if rows.min() >= -FEASIBLE and J_held <= J * (1 + IDLE_COST):
            return held, float(duration), J_held
    return C, T, J


def screen_seeds(
    problem: Problem, seeds: list[tuple[np.ndarray, float, np.ndarray]]
) -> tuple[np.ndarray, list[tuple[np.ndarray, float, np.ndarray]]]:
    """Rank seeds by a cheap first stage: J after one stage of at most SCREEN_ITERATIONS on SCREEN_SAMPLES samples
    (README §Refinement).

    ``seeds``: as `refine_profile` takes them, on SCREEN_KNOTS knots (`spline_seeds`). Returns the J each reached,
    shape (n_seeds,), inf where the stage found nothing feasible, and where each stage ended, as seeds on the same
    knots: a basin's refinement starts there, already part of the way down.
    """
    reached = np.full(len(seeds), np.inf)
    ends = []
    for k, (ordinates, T, via_xi) in enumerate(seeds):
        C, T_reached, J, result, _, via_reached = optimise_stage(
            problem, ordinates, T, SCREEN_SAMPLES, max_iterations=SCREEN_ITERATIONS, via_xi=via_xi
        )
        ends.append((C, T_reached, via_reached))
        if result.status != "infeasible":
            reached[k] = J
    return reached, ends


def spline_seeds(
    path_ordinates: np.ndarray,
    motion_ordinates: np.ndarray,
    T: np.ndarray,
    n_starts: int,
    ends: Ends,
    via_lam: np.ndarray | None = None,
    n_knots: int = FIRST_KNOTS,
    distinct: float = DISTINCT,
) -> list[tuple[np.ndarray, float, np.ndarray]]:
    """Turn the search's best profiles P(λ(ξ)) into spline profiles, one per basin (README §Refinement).

    Parameters
    ----------
    path_ordinates : array, shape (n_pop, path_knots, n_dof)
    motion_ordinates : array, shape (n_pop, motion_knots)
    T : array, shape (n_pop,)
        Their best T, s; the profiles come best first and are all feasible.
    n_starts : int
        At most this many seeds: the best profile, then each next one whose Q(ξ) differs from every seed
        kept by more than ``distinct`` (rad or m) somewhere (a population converges to copies of its best; the
        others are the other basins); ``distinct = 0`` keeps them all.
    ends : "velocity" or "acceleration"
        The end conditions of both the search's profiles and the splines (`trajplan.profile.rest_spline`).
    via_lam : array, shape (n_via,), optional
        The path abscissae λ of the via points (`trajplan.chromosome.ChromosomeLayout.via_lam`).
    n_knots : int
        Knots of the splines, ends included.

    Returns
    -------
    list of (ordinates (n_knots, n_dof), T, via ξ (n_via,))
        The via points' ξ are where each profile's motion reaches their λ (`trajplan.profile.motion_times`).
    """
    xi = xi_grid(8 * (FIRST_KNOTS - 1) + 1)
    Q, _ = profile_derivatives(path_ordinates, motion_ordinates, xi, ends)
    kept: list[int] = []
    for p in range(Q.value.shape[0]):
        if all(np.max(np.abs(Q.value[p] - Q.value[k])) > distinct for k in kept):
            kept.append(p)
            if len(kept) == n_starts:
                break
    via_lam = np.zeros(0) if via_lam is None else via_lam
    return [
        (fit_spline(Q.value[p], xi, n_knots, ends), float(T[p]), motion_times(motion_ordinates[p], via_lam, ends))
        for p in kept
    ]
