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
reached. A joint whose start and goal coincide may wander wherever J does not care (minimum time: only the slowest
joint sets T): a final check puts it back at rest (`hold_still`) when that keeps every limit and costs at most TIE
of J. Where its motion does lower J (example 2: moving joint 1 makes the arm faster), it keeps it.

The splines are those of `trajplan.profile.rest_spline` for the task's ends: with "acceleration" ends Q'' = 0 at
ξ = 0 and 1 by construction (two more breakpoints, no extra constraint), and every exact row above runs over
the breakpoints, not only the knots.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from trajplan.method.local import LocalResult, Model, ModelValues, constraint_violation, minimize_constrained
from trajplan.method.profile import (
    family_basis,
    fit_spline,
    motion_times,
    profile_derivatives,
    quadrature_weights,
    resample_spline,
    rest_spline,
    spline_basis,
    spline_jerk_basis,
    xi_grid,
)
from trajplan.plan.solution import RefinementStage
from trajplan.problem.bind import STILL, Problem
from trajplan.robot.collision import scene_distance_jacobians
from trajplan.robot.dynamics import torque_terms
from trajplan.terms import Ends

FIRST_KNOTS = 9  # the first stage's knots per joint spline, ends included (8 pieces)
SAMPLES_PER_PIECE = 4  # at least this many grid intervals per spline piece (Q' is quadratic on a piece)
STATE_STEP = 1e-5  # rad or m: the central-difference step in Q (truncation ~δ², rounding ~ε/δ)
SQP_TOLERANCE = 1e-6  # SLSQP's accuracy: on the change of J (relative) and on the constraint rows alike
SCREEN = 0.2  # a stage starts with the peaks of the limits used above 80 % (`trajplan.local`, screening)
END_ZONE = 1e-6  # ξ: an extremum this close to an end is the end's (an overshoot there is below ~1e-12 rad)
POSITION_MARGIN = 2e-6  # of the range: twice SLSQP's accuracy, so that the exact check (1e-12 rad) holds
CARRY = 0.05  # first-stage optima within this of the best (relative J) also go on to the finer stages
TIE = 1e-4  # relative J: a profile this close to the optimum is as good, and the one whose idle joints rest is kept
FEASIBLE = 1e-9  # normalised use above 1 that the final check of resting joints allows (rounding)
DISTINCT = 0.25  # rad or m: seeds whose profiles Q(ξ) differ by less than this are taken for one basin
CLEARANCE_SCALE = 0.25  # m: a distance row is (d - margin)/scale, so screening passes its peaks within 5 cm of it
# Distances are sampled CLEARANCE_REFINE times more densely than the torques (they cost a forward kinematics, no
# RNEA), and kept CLEARANCE_PAD above the margin: a distance dips by ~d''h²/8 between samples h apart (d'' ≈ 70 m
# per unit ξ² for the planar arms' tips: 3.5e-5 m at h = 1/512), which the dense re-check would otherwise catch.
CLEARANCE_REFINE = 4
CLEARANCE_PAD = 1e-4  # m
VIA_GAP = 1e-3  # ξ: the least gap between two via points' times, and between a via point and either end


@dataclass(frozen=True, eq=False)
class Refinement:
    """The refined spline profile and the stages that led to it."""

    ordinates: np.ndarray  # (n_knots, n_dof): Q(ξ) control points, ends included
    T: float  # s, the optimiser's (the caller recomputes the exact best T on its dense grid)
    J: float
    stages: tuple[RefinementStage, ...]
    via_xi: np.ndarray  # (n_via,): ξ at which each via point is passed


@dataclass(frozen=True, eq=False)
class StageGrid:
    """The fixed matrices of one stage: the spline basis on its ξ grid, at its breakpoints and per piece."""

    ends: Ends
    xi: np.ndarray  # (n_xi,)
    basis: np.ndarray  # (3, n_xi, n_knots): Q, Q', Q'' on the grid
    knot_acceleration: np.ndarray  # (n_breaks, n_knots): Q'' at the breakpoints (its extremes: it is piecewise linear)
    jerk: np.ndarray  # (n_pieces, n_knots): Q''' of each piece (it is piecewise constant)
    weights: np.ndarray  # (n_xi,) quadrature
    clearance: np.ndarray  # (n_c, n_knots): Q on the CLEARANCE_REFINE times denser grid of the distances


def stage_grid(n_knots: int, min_samples: int, ends: Ends = "velocity") -> StageGrid:
    """The grid of a stage: uniform, with the knots on it and at least ``min_samples`` samples."""
    pieces = n_knots - 1
    per_piece = max(SAMPLES_PER_PIECE, math.ceil((min_samples - 1) / pieces))
    # An even number of intervals, for Simpson's rule; with "acceleration" ends, an even number per piece, so that
    # the extra breakpoints mid-way into the end intervals are samples too: Q'' has a kink there, and so may the
    # torque's peak (on the planar 3R, a 5 % overshoot between two samples before this rule).
    per_piece += (pieces * per_piece) % 2 if ends == "velocity" else per_piece % 2
    xi = xi_grid(pieces * per_piece + 1)
    return StageGrid(
        ends=ends,
        xi=xi,
        basis=spline_basis(n_knots, xi, ends)[:3],
        knot_acceleration=spline_basis(n_knots, rest_spline(n_knots, ends).breaks, ends)[2],
        jerk=spline_jerk_basis(n_knots, ends),
        weights=quadrature_weights(xi.size),
        clearance=spline_basis(n_knots, xi_grid(CLEARANCE_REFINE * (xi.size - 1) + 1), ends)[0],
    )


def torque_jacobians(
    problem: Problem, Q: np.ndarray, Q1: np.ndarray, Q2: np.ndarray, u: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return τ and its partial derivatives with respect to Q, Q', Q'' at every sample, and ∂τ/∂u (eq. 3.21).

    τ = h(Q, Q', Q'') u² + Fv∘Q' u + G(Q) + Fs∘sign(Q'), with h and G from one batched RNEA pass over the
    profile and 5 n_dof perturbed copies of it (README §Refinement). Coulomb friction's sign is taken as
    locally constant.

    Parameters
    ----------
    problem : Problem
    Q, Q1, Q2 : array, shape (n_xi, n_dof)
        The profile and its ξ-derivatives at the samples.
    u : float
        1/T in 1/s.

    Returns
    -------
    tau : array, shape (n_xi, n_dof), N·m or N
    dQ, dQ1, dQ2 : array, shape (n_xi, n_dof (torque i), n_dof (state j))
    du : array, shape (n_xi, n_dof)
    """
    model, n = problem.robot, Q.shape[1]
    eye = np.eye(n)[:, None]  # (j, 1, n_dof): a unit step of state j at every sample

    def same(x: np.ndarray, k: int) -> np.ndarray:  # k unperturbed copies
        return np.broadcast_to(x, (k, *x.shape))

    # Stacked states (1 + 5n): the profile; Q'' = e_j with Q' = 0 (h is then column j of M + A); Q' ± e_j;
    # Q ± δ e_j.
    q = np.concatenate([Q[None], same(Q, 3 * n), Q + STATE_STEP * eye, Q - STATE_STEP * eye])
    q1 = np.concatenate([Q1[None], np.zeros((n, *Q.shape)), Q1 + eye, Q1 - eye, same(Q1, 2 * n)])
    q2 = np.concatenate([Q2[None], np.broadcast_to(eye, (n, *Q.shape)), same(Q2, 4 * n)])
    terms = torque_terms(model, q, q1, q2, gravity=problem.gravity)
    h, G = terms.h, terms.G
    mass, plus1, minus1, plusq, minusq = (slice(1 + m * n, 1 + (m + 1) * n) for m in range(5))

    def joint_last(x: np.ndarray) -> np.ndarray:  # (state j, sample, torque i) → (sample, i, j)
        return np.moveaxis(x, 0, -1)

    u2 = u * u
    dQ = joint_last(u2 * (h[plusq] - h[minusq]) + (G[plusq] - G[minusq])) / (2 * STATE_STEP)
    dQ1 = joint_last(u2 * 0.5 * (h[plus1] - h[minus1])) + u * np.diag(model.viscous)
    dQ2 = joint_last(u2 * h[mass])
    tau = h[0] * u2 + model.viscous * Q1 * u + G[0] + model.coulomb * np.sign(Q1)
    du = 2.0 * u * h[0] + model.viscous * Q1
    return tau, dQ, dQ1, dQ2, du


@dataclass(frozen=True, eq=False)
class StageState:
    """One point x = (interior ordinates, T, via ξ) of a stage's NLP: the profile, its torques and derivatives.

    Derivatives with respect to x are on a last axis of n_var = (n_knots - 2) n_dof + 1: the via points' ξ, which
    only the via rows depend on, are left out there (`stage_model` pads the other families with zero columns).
    """

    problem: Problem
    grid: StageGrid
    C: np.ndarray  # (n_knots, n_dof) all ordinates, ends included
    T: float  # s
    tau_bar: np.ndarray  # (n_xi, n_dof) τ/τmax
    dtau_bar: np.ndarray  # (n_xi, n_dof, n_var)
    via_xi: np.ndarray  # (n_via,): the via points' ξ, variables after T

    def linear(self, K: np.ndarray, power: int, scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return X = (K @ C) u^power / scale, shape (m, n_dof), and dX/dx, for a matrix K (m, n_knots).

        With K a basis of Q⁽ᵈ⁾ and power d, X is the time derivative q⁽ᵈ⁾ over ``scale``, e.g. q̇/v.
        """
        u = 1.0 / self.T
        factor = u**power / scale
        X = (K @ self.C) * factor
        n_dof = self.C.shape[1]
        dC = np.einsum("sk,ij->sikj", K[:, 1:-1], np.eye(n_dof) * factor[:, None]).reshape(K.shape[0], n_dof, -1)
        return X, np.concatenate([dC, (-power * u * X)[..., None]], axis=-1)

    def extremes(self, derivative: int, scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return Q⁽ᵈ⁾ u^d / scale at every interior knot and stationary point inside a piece, and its derivative.

        For d = 0 (position) and d = 1 (Q', a quadratic per piece) these are all the candidates for the spline's
        extremes, so bounds on them hold on the whole of [0, 1]. A stationary point moves with x, but Q⁽ᵈ⁾ is
        stationary there: its derivative is the basis at that point (the envelope theorem). Rows run along ξ,
        joint by joint: shape (m, n_dof).
        """
        n_knots, n_dof = self.C.shape
        family = rest_spline(n_knots, self.grid.ends)
        coefficients = family.coefficients  # (4, g, k)
        c = np.einsum("fgk,kd->fgd", coefficients, self.C)
        width = family.widths[:, None, None]  # (g, 1, 1)
        if derivative == 0:  # roots of Q' = 3c₀s² + 2c₁s + c₂ (stable form), as in profile._cubic_extrema
            c0, c1, c2 = c[0], c[1], c[2]
            disc = c1 * c1 - 3 * c0 * c2
            with np.errstate(divide="ignore", invalid="ignore"):
                q = -(c1 + np.copysign(np.sqrt(np.maximum(disc, 0.0)), c1))
                roots = np.stack([q / (3 * c0), c2 / q], axis=1)  # (g, 2, n_dof)
            roots = np.where(disc[:, None] >= 0, roots, np.nan)  # a monotone piece: its ends are its extremes
        else:  # the root of Q'' = 6c₀s + 2c₁
            with np.errstate(divide="ignore", invalid="ignore"):
                roots = (-c[1] / (3 * c[0]))[:, None]
        # Clamped to the piece, so that a row follows its point continuously as it enters or leaves the piece; a
        # piece without a stationary point gives its start.
        s = np.clip(np.nan_to_num(roots, nan=0.0, posinf=np.inf, neginf=0.0), 0.0, width)
        s = np.concatenate([np.zeros((c.shape[1], 1, n_dof)), s], axis=1)  # (g, r, d): the piece's start first
        f = np.arange(4)[:, None, None, None]
        powers = s[None] ** (3 - f) if derivative == 0 else (3 - f) * s[None] ** np.maximum(2 - f, 0)
        # K[g, r, i, k]: the basis of Q⁽ᵈ⁾ at candidate r of piece g for joint i. The ends ξ = 0 and 1 are data
        # (q_start, q_goal, at rest, where Q' = 0 always has a root): a row there has no derivative, so it is zeroed
        # (X = 0), never a constraint.
        K = np.einsum("fgk,fgri->grik", coefficients, powers)
        xi = family.breaks[:-1, None, None] + s
        K[(xi <= END_ZONE) | (xi >= 1.0 - END_ZONE)] = 0.0
        K = K.reshape(-1, n_dof, n_knots)
        u = 1.0 / self.T
        factor = u**derivative / scale
        X = np.einsum("mik,ki->mi", K, self.C) * factor
        dC = np.einsum("mik,ij->mikj", K[:, :, 1:-1], np.eye(n_dof) * factor[:, None]).reshape(K.shape[0], n_dof, -1)
        return X, np.concatenate([dC, (-derivative * u * X)[..., None]], axis=-1)


# A constraint family: ``family(state) -> (g, dg/dx, block)``: rows (m,) feasible where ≥ 0, their Jacobian
# (m, n_var), and the length of the row blocks that sample one function in order (a limit of one joint along the
# grid, its knots or its pieces), which the optimiser's screening reads.
# A stage's NLP takes every family of CONSTRAINTS: a new kind of constraint (end conditions, via points,
# obstacles) is one more function there, and the optimiser is not touched.
Rows = tuple[np.ndarray, np.ndarray, int]
Constraint = Callable[[StageState], Rows]


def _both_sides(X: np.ndarray, dX: np.ndarray, joints: np.ndarray) -> Rows:
    """Rows 1 - X ≥ 0 and 1 + X ≥ 0 (that is |X| ≤ 1) of the selected joints, joint by joint along the samples."""
    X, dX = X[:, joints].T, np.moveaxis(dX[:, joints], 0, 1).reshape(-1, dX.shape[-1])  # (joint, sample) order
    return np.concatenate([(1.0 - X).ravel(), (1.0 + X).ravel()]), np.concatenate([-dX, dX]), X.shape[1]


def torque_rows(state: StageState) -> Rows:
    """|τ̄| ≤ 1 at every sample (eq. 3.10)."""
    return _both_sides(state.tau_bar, state.dtau_bar, np.ones(state.C.shape[1], bool))


def velocity_rows(state: StageState) -> Rows:
    """|q̇| ≤ v at every knot and at every extremum of Q' inside a piece: exact (eq. 3.5)."""
    limit = state.problem.limits.velocity
    return _both_sides(*state.extremes(1, limit), np.isfinite(limit))


def acceleration_rows(state: StageState) -> Rows:
    """|q̈| ≤ a at every knot: exact, since Q'' is linear on every piece (eq. 3.5)."""
    limit = state.problem.limits.acceleration
    return _both_sides(*state.linear(state.grid.knot_acceleration, 2, limit), np.isfinite(limit))


def jerk_rows(state: StageState) -> Rows:
    """|q⃛| ≤ j on every piece: exact, both one-sided values at every knot (eq. 3.6)."""
    limit = state.problem.limits.jerk
    return _both_sides(*state.linear(state.grid.jerk, 3, limit), np.isfinite(limit))


def position_rows(state: StageState) -> Rows:
    """lower ≤ q ≤ upper at every knot and at every extremum of Q inside a piece, over the joint's range: exact."""
    limits = state.problem.limits
    span = np.where(np.isfinite(limits.upper - limits.lower), limits.upper - limits.lower, 1.0)
    q, dq = state.extremes(0, span)
    at_end = ~np.any(dq[..., :-1], axis=-1)  # the ends' rows (zeroed): data, not constraints
    rows, jacobians = [], []
    for side, bound in ((1.0, limits.lower), (-1.0, limits.upper)):
        finite = np.isfinite(bound)
        g = np.where(at_end[:, finite], 1.0, side * (q[:, finite] - bound[finite] / span[finite]) - POSITION_MARGIN)
        rows.append(g.T.ravel())  # (joint, sample) order
        jacobians.append(side * np.moveaxis(dq[:, finite], 0, 1).reshape(-1, dq.shape[-1]))
    return np.concatenate(rows), np.concatenate(jacobians), q.shape[0]


def clearance_rows(state: StageState) -> Rows:
    """Signed distance ≥ margin between every robot primitive and every obstacle at every sample (README §Via points).

    On a grid CLEARANCE_REFINE times denser than the torques', with CLEARANCE_PAD to spare. The distances and their
    derivatives are exact (`trajplan.collision.scene_distance_jacobians`); between samples the dense re-check
    decides (`trajplan.solver.refine_search`). One block per (primitive, obstacle) pair.
    """
    scene = state.problem.scene
    n_ordinates = state.C[1:-1].size
    if scene is None or scene.n_pairs == 0:
        return np.zeros(0), np.zeros((0, n_ordinates + 1)), 1
    B0 = state.grid.clearance
    d, dd = scene_distance_jacobians(state.problem.robot, scene, B0 @ state.C)  # (s, p, o), (s, p, o, j)
    g = (np.moveaxis(d, 0, -1) - scene.margin - CLEARANCE_PAD) / CLEARANCE_SCALE  # (p, o, s)
    dC = np.einsum("spoj,sk->poskj", dd, B0[:, 1:-1]).reshape(g.size, n_ordinates) / CLEARANCE_SCALE
    return g.ravel(), np.concatenate([dC, np.zeros((g.size, 1))], axis=1), d.shape[0]


CONSTRAINTS: tuple[Constraint, ...] = (
    position_rows,
    velocity_rows,
    acceleration_rows,
    jerk_rows,
    torque_rows,
    clearance_rows,
)


def via_residuals(state: StageState) -> tuple[np.ndarray, np.ndarray]:
    """Q(ξ_k) - q_k of every via point (n_via, n_dof), rad or m, and its derivative (n_via, n_dof, n_var)."""
    n_knots, n_dof = state.C.shape
    n_via = state.via_xi.size
    basis = family_basis(rest_spline(n_knots, state.grid.ends), state.via_xi)  # (4, n_via, n_knots)
    residual = basis[0] @ state.C - state.problem.via.q
    dC = np.einsum("vk,ij->vikj", basis[0][:, 1:-1], np.eye(n_dof)).reshape(n_via, n_dof, -1)
    dxi = np.einsum("vi,vw->viw", basis[1] @ state.C, np.eye(n_via))  # ∂/∂ξ_k: Q'(ξ_k), on its own row only
    return residual, np.concatenate([dC, np.zeros((n_via, n_dof, 1)), dxi], axis=-1)


def via_rows(state: StageState) -> tuple[Rows, tuple[np.ndarray, np.ndarray]]:
    """The via points' constraints (README §Via points): inequality rows and equality rows, each with its Jacobian.

    A joint with a tolerance gives |Q_i(ξ_k) - q_ki| ≤ tol_ki (two rows); an exact one (tol = 0) Q_i(ξ_k) = q_ki.
    The times keep their order: ξ_k+1 - ξ_k ≥ VIA_GAP.
    """
    n_var = state.C[1:-1].size + 1 + state.via_xi.size
    if state.via_xi.size == 0:
        return (np.zeros(0), np.zeros((0, n_var)), 1), (np.zeros(0), np.zeros((0, n_var)))
    residual, jacobian = via_residuals(state)
    tolerance = state.problem.via.tolerance
    loose = tolerance > 0
    g = np.concatenate([(tolerance - residual)[loose], (tolerance + residual)[loose]])
    dg = np.concatenate([-jacobian[loose], jacobian[loose]])
    n_via = state.via_xi.size
    order = np.zeros((n_via - 1, n_var))
    order[:, -n_via:] = np.eye(n_via)[1:] - np.eye(n_via)[:-1]
    g = np.concatenate([g, np.diff(state.via_xi) - VIA_GAP])
    dg = np.concatenate([dg, order])
    return (g, dg, 1), (residual[~loose], jacobian[~loose])


def meet_via_points(problem: Problem, C: np.ndarray, via_xi: np.ndarray, ends: Ends) -> np.ndarray:
    """Move the interior ordinates by the least amount that puts every via point within its tolerance exactly.

    SLSQP meets its equalities to ~1e-6; the correction, ΔC = Bᵀ(BBᵀ)⁻¹ e per joint with B the basis at the via
    points' ξ and e the excess over the tolerance, is of that size, and makes them hold to rounding.
    """
    if via_xi.size == 0:
        return C
    basis = family_basis(rest_spline(C.shape[0], ends), via_xi)[0]  # (n_via, n_knots)
    residual = basis @ C - problem.via.q
    excess = residual - np.clip(residual, -problem.via.tolerance, problem.via.tolerance)
    met = np.array(C, dtype=float)
    met[1:-1] -= np.linalg.pinv(basis[:, 1:-1]) @ excess  # the least-norm correction, B⁺ = Bᵀ(BBᵀ)⁻¹
    return met


def stage_state(
    problem: Problem, grid: StageGrid, C: np.ndarray, T: float, via_xi: np.ndarray | None = None
) -> StageState:
    """Evaluate the profile of ordinates C (n_knots, n_dof) run in T on a stage's grid, with its derivatives."""
    B0, B1, B2 = grid.basis
    u = 1.0 / T
    tau, dQ, dQ1, dQ2, du = torque_jacobians(problem, B0 @ C, B1 @ C, B2 @ C, u)
    effort = problem.limits.effort
    # ∂τ_si/∂C_kj = Σ_d ∂τ_si/∂Q⁽ᵈ⁾_sj B_d[s, k] over the interior knots; ∂τ/∂T = -u² ∂τ/∂u.
    dC = sum(np.einsum("sij,sk->sikj", D, B[:, 1:-1]) for D, B in ((dQ, B0), (dQ1, B1), (dQ2, B2)))
    dC = dC.reshape(*tau.shape, -1) / effort[:, None]
    dT = -(u * u) * du / effort
    return StageState(
        problem=problem,
        grid=grid,
        C=C,
        T=T,
        tau_bar=tau / effort,
        dtau_bar=np.concatenate([dC, dT[..., None]], axis=-1),
        via_xi=np.zeros(0) if via_xi is None else np.asarray(via_xi, dtype=float),
    )


def stage_criterion(state: StageState) -> tuple[float, np.ndarray]:
    """Return J and dJ/dx at a stage's point (Bendali 2012, eq. 3.14, with the grid's quadrature)."""
    problem = state.problem
    alpha, beta = problem.alpha, problem.beta
    tau, dtau = state.tau_bar, state.dtau_bar
    integrand = np.zeros(tau.shape[0])
    d_integrand = np.zeros((tau.shape[0], dtau.shape[-1]))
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
        rows = [family(state) for family in CONSTRAINTS]
        rows = [(g, np.pad(dg, ((0, 0), (0, n_via))), block) for g, dg, block in rows]
        via, (equality, equality_jacobian) = via_rows(state)
        rows.append(via)
        return ModelValues(
            groups=_group_ids([(g.size, block) for g, _, block in rows]),
            value=J / scale,
            gradient=np.pad(gradient, (0, n_via)) / scale,
            inequality=np.concatenate([g for g, _, _ in rows]),
            inequality_jacobian=np.concatenate([dg for _, dg, _ in rows]),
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
) -> tuple[np.ndarray, float, float, LocalResult, int, np.ndarray]:
    """Optimise the interior ordinates (n_knots, n_dof), T and the via points' ξ of one spline profile together.

    Returns the ordinates, T, J, the optimiser's result, the grid's number of samples and the via points' ξ
    (README §Refinement, §Via points and obstacles).
    """
    n_knots, n_dof = ordinates.shape
    via_xi = np.zeros(0) if via_xi is None else np.asarray(via_xi, dtype=float)
    n_via, n_ordinates = via_xi.size, (n_knots - 2) * n_dof
    grid = stage_grid(n_knots, min_samples, problem.ends)
    start, goal = ordinates[0], ordinates[-1]
    limits = problem.limits
    x0 = np.concatenate([ordinates[1:-1].ravel(), [T], via_xi])
    # J relative to its start value: SLSQP's ftol is then relative.
    scale = max(stage_criterion(stage_state(problem, grid, ordinates, T))[0], 1e-12)
    model = stage_model(problem, grid, start, goal, scale, n_via)
    lower = np.concatenate([np.tile(limits.lower, n_knots - 2), [1e-6 * T], np.full(n_via, VIA_GAP)])
    upper = np.concatenate([np.tile(limits.upper, n_knots - 2), [np.inf], np.full(n_via, 1.0 - VIA_GAP)])
    restored = nearest_feasible(model, x0, lower, upper, max_iterations) if problem.scene is not None or n_via else x0
    if restored is None:  # no feasible point near this seed: SLSQP on J would wander as long and end there too
        values = model(x0)
        result = LocalResult(
            x0, values.value, constraint_violation(values), 0, 1, 0, "infeasible", "no feasible point found"
        )
    else:
        result = minimize_constrained(
            model, restored, lower, upper, max_iterations=max_iterations, tolerance=SQP_TOLERANCE, screen=SCREEN
        )
    C = np.concatenate([start[None], result.x[:n_ordinates].reshape(n_knots - 2, n_dof), goal[None]])
    via_xi = result.x[n_ordinates + 1 :]
    C = meet_via_points(problem, C, via_xi, problem.ends)
    return C, float(result.x[n_ordinates]), float(result.value * scale), result, grid.xi.size, via_xi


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
) -> Refinement | None:
    """Refine spline profiles from the genetic search's best ones over finer and finer knots (README §Refinement).

    Parameters
    ----------
    problem : Problem
    seeds : list of (ordinates (FIRST_KNOTS, n_dof), T, via ξ (n_via,))
        Starting profiles, e.g. the search's best distinct individuals fitted to splines
        (`trajplan.profile.fit_spline`), with their best T and the ξ at which they pass the via points.
    max_knots : int
        The finest spline, in knots per joint, ends included.
    tolerance : float
        Stop doubling the knots when J improves by less than this, relative.
    min_samples : int
        Each stage's grid has at least this many ξ samples.

    Returns
    -------
    Refinement or None
        The best feasible profile met, with its stages in the order run (the first stage from each seed, then the
        finer ones of each distinct first-stage optimum within CARRY of the best); None when no seed reached a
        feasible profile.
    """
    stages: list[RefinementStage] = []

    def run(ordinates: np.ndarray, T: float, via_xi: np.ndarray) -> tuple[np.ndarray, float, float, np.ndarray] | None:
        started = time.perf_counter()
        C, T_opt, J, result, n_xi, via_xi = optimise_stage(problem, ordinates, T, min_samples, via_xi=via_xi)
        stages.append(
            RefinementStage(C.shape[0], n_xi, T_opt, J, result.iterations, result.status, time.perf_counter() - started)
        )
        return None if result.status == "infeasible" else (C, T_opt, J, via_xi)

    first = sorted((r for r in (run(*seed) for seed in seeds) if r is not None), key=lambda r: r[2])
    if not first:
        return None
    # A basin's ranking can change with the knots (example 4: the straight line's is 1 % worse at 9 knots and 4 %
    # better at 17), so every distinct first-stage optimum within CARRY of the best goes on to the finer stages.
    carried = [r for r in first if r[2] <= (1 + CARRY) * first[0][2]]
    carried = [r for k, r in enumerate(carried) if all(np.max(np.abs(r[0] - q[0])) > DISTINCT for q in carried[:k])]
    finals = []
    for C, T, J, via_xi in carried:
        while 2 * C.shape[0] - 1 <= max_knots:
            finer = run(resample_spline(C, 2 * C.shape[0] - 1, problem.ends), T, via_xi)
            if finer is None or finer[2] >= J:
                break
            gain = (J - finer[2]) / J
            C, T, J, via_xi = finer
            if gain < tolerance:
                break
        finals.append((C, T, J, via_xi))
    C, T, J, via_xi = min(finals, key=lambda r: r[2])
    C, T, J = rest_idle_joints(problem, C, T, J, min_samples, via_xi)
    return Refinement(ordinates=C, T=T, J=J, stages=tuple(stages), via_xi=via_xi)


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
    problem: Problem, C: np.ndarray, T: float, J: float, min_samples: int, via_xi: np.ndarray | None = None
) -> tuple[np.ndarray, float, float]:
    """Put the joints that need not move back at rest when every limit still holds and J grows by at most TIE.

    With α = 1 the search's profiles let such a joint wander at no cost, and the refinement, which follows J's
    gradient, has no reason to bring it back; a gain in J below TIE is no reason to move either. Checked on the
    stage's own rows (`CONSTRAINTS`) at T and at T (1 + TIE); the caller's dense check follows.
    """
    held = hold_still(problem, C)
    if np.array_equal(held, C):
        return C, T, J
    grid = stage_grid(C.shape[0], min_samples, problem.ends)
    for duration in (T, T * (1 + TIE)):
        state = stage_state(problem, grid, held, duration, via_xi)
        rows = np.concatenate([family(state)[0] for family in CONSTRAINTS] + [via_rows(state)[0][0]])
        J_held = stage_criterion(state)[0]
        if rows.min() >= -FEASIBLE and J_held <= J * (1 + TIE):
            return held, duration, J_held
    return C, T, J


def spline_seeds(
    path_ordinates: np.ndarray,
    motion_ordinates: np.ndarray,
    T: np.ndarray,
    n_starts: int,
    ends: Ends = "velocity",
    via_lam: np.ndarray | None = None,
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
        kept by more than DISTINCT somewhere (a population converges to copies of its best; the others
        are the other basins).
    ends : "velocity" or "acceleration"
        The end conditions of both the search's profiles and the splines (`trajplan.profile.rest_spline`).
    via_lam : array, shape (n_via,), optional
        The path abscissae λ of the via points (`trajplan.chromosome.ChromosomeLayout.via_lam`).

    Returns
    -------
    list of (ordinates (FIRST_KNOTS, n_dof), T, via ξ (n_via,))
        The via points' ξ are where each profile's motion reaches their λ (`trajplan.profile.motion_times`).
    """
    xi = xi_grid(8 * (FIRST_KNOTS - 1) + 1)
    Q, _ = profile_derivatives(path_ordinates, motion_ordinates, xi, ends)
    kept: list[int] = []
    for p in range(Q.value.shape[0]):
        if all(np.max(np.abs(Q.value[p] - Q.value[k])) > DISTINCT for k in kept):
            kept.append(p)
            if len(kept) == n_starts:
                break
    via_lam = np.zeros(0) if via_lam is None else via_lam
    return [
        (fit_spline(Q.value[p], xi, FIRST_KNOTS, ends), float(T[p]), motion_times(motion_ordinates[p], via_lam, ends))
        for p in kept
    ]
