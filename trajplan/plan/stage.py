"""One stage of the refinement as data: the spline basis on its grid (`StageGrid`) and a point of its NLP with the
torques and their exact derivatives (`StageState`; README §Refinement). The limits' rows are computed from it
(`trajplan.plan.limits`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from trajplan.method.profile import (
    Knots,
    knot_positions,
    quadrature_weights,
    rest_spline,
    spline_basis,
    spline_jerk_basis,
    xi_grid,
)
from trajplan.problem.bind import Problem
from trajplan.robot.dynamics import torque_terms
from trajplan.terms import Ends

SAMPLES_PER_PIECE = 4  # at least this many grid intervals per spline piece (Q' is quadratic on a piece)
STATE_STEP = 1e-5  # rad or m: the central-difference step in Q (truncation ~δ², rounding ~ε/δ)
END_ZONE = 1e-6  # ξ: an extremum this close to an end is the end's (an overshoot there is below ~1e-12 rad)
# Distances are sampled CLEARANCE_REFINE times more densely than the torques (they cost a forward kinematics, no
# RNEA), and kept CLEARANCE_PAD above the margin: a distance dips by ~d''h²/8 between samples h apart (d'' ≈ 70 m
# per unit ξ² for the planar arms' tips: 3.5e-5 m at h = 1/512), which the dense re-check would otherwise catch.
CLEARANCE_REFINE = 4


@dataclass(frozen=True, eq=False)
class StageGrid:
    """The fixed matrices of one stage: the spline basis on its ξ grid, at its breakpoints and per piece."""

    ends: Ends
    knots: Knots  # the spline's knots (`trajplan.method.profile.Knots`): their number when uniform, else their ξ
    xi: np.ndarray  # (n_xi,)
    basis: np.ndarray  # (3, n_xi, n_knots): Q, Q', Q'' on the grid
    knot_acceleration: np.ndarray  # (n_breaks, n_knots): Q'' at the breakpoints (its extremes: it is piecewise linear)
    jerk: np.ndarray  # (n_pieces, n_knots): Q''' of each piece (it is piecewise constant)
    weights: np.ndarray  # (n_xi,) quadrature
    clearance: np.ndarray  # (n_c, n_knots): Q on the CLEARANCE_REFINE times denser grid of the distances
    # (m, 2) int: the (robot primitive, obstacle) pairs that get distance rows in this stage, those that come near at
    # its start (`trajplan.plan.limits.Clearance.stage_pairs`); None: every pair
    pairs: np.ndarray | None = None
    # (m, 2) int: the robot's own primitive pairs that get rows (`trajplan.plan.limits.SelfClearance.stage_pairs`);
    # None: every pair self-collision checks
    self_pairs: np.ndarray | None = None


def stage_grid(knots: Knots, min_samples: int, ends: Ends) -> StageGrid:
    """The grid of a stage: the knots on it and at least ``min_samples`` samples; uniform for uniform knots."""
    if not isinstance(knots, int | np.integer):
        return _nonuniform_grid(knots, min_samples, ends)
    n_knots = int(knots)
    pieces = n_knots - 1
    per_piece = max(SAMPLES_PER_PIECE, math.ceil((min_samples - 1) / pieces))
    # An even number of intervals, for Simpson's rule; with "acceleration" ends, an even number per piece, so that
    # the extra breakpoints mid-way into the end intervals are samples too: Q'' has a kink there, and so may the
    # torque's peak (on the planar 3R, a 5 % overshoot between two samples before this rule).
    per_piece += (pieces * per_piece) % 2 if ends == "velocity" else per_piece % 2
    xi = xi_grid(pieces * per_piece + 1)
    return _grid(n_knots, ends, xi, quadrature_weights(xi.size), xi_grid(CLEARANCE_REFINE * (xi.size - 1) + 1))


def _nonuniform_grid(knots: tuple[float, ...], min_samples: int, ends: Ends) -> StageGrid:
    """Knots inserted where the optimum switches (README §Refinement): each piece is sampled uniformly, at least
    SAMPLES_PER_PIECE times and as densely as ``min_samples`` over [0, 1] would be, an even number (Simpson's rule
    piece by piece, and the extra breakpoints mid-way into the end pieces on the grid)."""
    edges = knot_positions(knots)
    widths = np.diff(edges)
    counts = np.maximum(SAMPLES_PER_PIECE, np.ceil((min_samples - 1) * widths - 1e-9).astype(int))
    counts += counts % 2

    def pieces(counts: np.ndarray) -> np.ndarray:
        inner = [np.linspace(a, b, n + 1)[:-1] for a, b, n in zip(edges[:-1], edges[1:], counts)]
        return np.concatenate([*inner, [1.0]])

    xi = pieces(counts)
    weights = np.zeros(xi.size)
    first = 0
    for width, n in zip(widths, counts):  # composite Simpson on each piece, its ends shared with its neighbours
        simpson = np.full(n + 1, 2.0)
        simpson[1::2] = 4.0
        simpson[0] = simpson[-1] = 1.0
        weights[first : first + n + 1] += simpson * width / (3.0 * n)
        first += n
    # The distances dip between samples by their curvature times the squared step in ξ, whatever the pieces: their
    # grid keeps the density of the uniform stages' (CLEARANCE_REFINE times `min_samples`) and the knots, not four
    # samples more per inserted piece (the Panda at a table: 520 distance samples at 59 knots instead of 1000).
    dense = np.maximum(1, np.ceil(CLEARANCE_REFINE * (min_samples - 1) * widths - 1e-9).astype(int))
    return _grid(knots, ends, xi, weights, pieces(dense))


def _grid(knots: Knots, ends: Ends, xi: np.ndarray, weights: np.ndarray, clearance_xi: np.ndarray) -> StageGrid:
    return StageGrid(
        ends=ends,
        knots=knots,
        xi=xi,
        basis=spline_basis(knots, xi, ends)[:3],
        knot_acceleration=spline_basis(knots, rest_spline(knots, ends).breaks, ends)[2],
        jerk=spline_jerk_basis(knots, ends),
        weights=weights,
        clearance=spline_basis(knots, clearance_xi, ends)[0],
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
    du = 2.0 * u * h[0] + model.viscous * Q1
    return _torque(problem, h[0], G[0], Q1, u), dQ, dQ1, dQ2, du


def _torque(problem: Problem, h: np.ndarray, G: np.ndarray, Q1: np.ndarray, u: float) -> np.ndarray:
    """τ = h u² + Fv∘Q' u + G + Fs∘sign(Q') (eq. 3.21), shape (n_xi, n_dof)."""
    model = problem.robot
    return h * (u * u) + model.viscous * Q1 * u + G + model.coulomb * np.sign(Q1)


@dataclass(frozen=True, eq=False)
class JointJacobian:
    """dX/dx of a quantity X (m, n_dof) whose row (s, i) depends on joint i's interior ordinates and T alone.

    The kinematic limits' rows are such: stored whole (m × n_var), their Jacobian is n_dof - 1 zeros for every
    non-zero, and building, negating and stacking those zeros took half of an evaluation at 65 knots on the Panda
    (with `StackedRows`: 57 → 25 ms). Kept as its non-zeros and expanded to rows in compressed sparse form.
    """

    ordinates: np.ndarray  # (m, n_dof, n_knots - 2): ∂X_si/∂C_ki over the interior knots k
    duration: np.ndarray  # (m, n_dof): ∂X_si/∂T

    def rows(self, joints: np.ndarray) -> sp.csr_matrix:
        """The Jacobian of the selected joints' rows of X in (joint, sample) order, shape (n_selected m, n_var)."""
        m, n_dof, n_interior = self.ordinates.shape
        selected = np.flatnonzero(joints)
        shape = (selected.size, m, n_interior)
        data = np.concatenate(
            [self.ordinates[:, selected].transpose(1, 0, 2), self.duration[:, selected].T[..., None]], axis=-1
        )
        columns = np.concatenate(
            [
                np.broadcast_to(np.arange(n_interior) * n_dof + selected[:, None, None], shape),
                np.full((*shape[:2], 1), n_interior * n_dof),  # T, after the ordinates (knot by knot)
            ],
            axis=-1,
        )
        starts = np.arange(0, data.size + 1, n_interior + 1)
        return sp.csr_matrix((data.ravel(), columns.ravel(), starts), shape=(selected.size * m, n_interior * n_dof + 1))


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
    via_xi: np.ndarray  # (n_via,): the via points' ξ, variables after T

    @cached_property
    def dtau_bar(self) -> np.ndarray:
        """d(τ/τmax)/dx, shape (n_xi, n_dof, n_var), computed when first asked for.

        It costs 5 n_dof more RNEA passes than τ itself, and a minimum-time motion under kinematic limits never
        asks for it: J = T, and no torque row comes near its limit (the Panda: 1.7 of a solve's 4.8 s before).
        """
        B0, B1, B2 = self.grid.basis
        u = 1.0 / self.T
        _, dQ, dQ1, dQ2, du = torque_jacobians(self.problem, B0 @ self.C, B1 @ self.C, B2 @ self.C, u)
        effort = self.problem.limits.effort
        # ∂τ_si/∂C_kj = Σ_d ∂τ_si/∂Q⁽ᵈ⁾_sj B_d[s, k] over the interior knots; ∂τ/∂T = -u² ∂τ/∂u.
        # (broadcast products, summed in place: a third faster than einsum's, the same numbers)
        dC = dQ[:, :, None, :] * B0[:, None, 1:-1, None]
        for D, B in ((dQ1, B1), (dQ2, B2)):
            dC += D[:, :, None, :] * B[:, None, 1:-1, None]
        dC = dC.reshape(*self.tau_bar.shape, -1) / effort[:, None]
        dT = -(u * u) * du / effort
        return np.concatenate([dC, dT[..., None]], axis=-1)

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

    def linear_rows(self, K: np.ndarray, power: int, scale: np.ndarray) -> tuple[np.ndarray, JointJacobian]:
        """`linear`'s X with its derivative as a `JointJacobian` (the same numbers, without the zeros)."""
        u = 1.0 / self.T
        factor = u**power / scale
        X = (K @ self.C) * factor
        return X, JointJacobian(K[:, None, 1:-1] * factor[None, :, None], -power * u * X)

    def _extreme_basis(self, derivative: int) -> np.ndarray:
        """The basis K (m, n_dof, n_knots) of Q⁽ᵈ⁾ at `extremes`' candidates: X_mi = K_mi · C_i u^d / scale."""
        n_knots, n_dof = self.C.shape
        family = rest_spline(self.grid.knots, self.grid.ends)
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
        return K.reshape(-1, n_dof, n_knots)

    def extremes(self, derivative: int, scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return Q⁽ᵈ⁾ u^d / scale at every interior knot and stationary point inside a piece, and its derivative.

        For d = 0 (position) and d = 1 (Q', a quadratic per piece) these are all the candidates for the spline's
        extremes, so bounds on them hold on the whole of [0, 1]. A stationary point moves with x, but Q⁽ᵈ⁾ is
        stationary there: its derivative is the basis at that point (the envelope theorem). Rows run along ξ,
        joint by joint: shape (m, n_dof).
        """
        K = self._extreme_basis(derivative)
        n_dof = self.C.shape[1]
        u = 1.0 / self.T
        factor = u**derivative / scale
        X = np.einsum("mik,ki->mi", K, self.C) * factor
        dC = np.einsum("mik,ij->mikj", K[:, :, 1:-1], np.eye(n_dof) * factor[:, None]).reshape(K.shape[0], n_dof, -1)
        return X, np.concatenate([dC, (-derivative * u * X)[..., None]], axis=-1)

    def extreme_rows(self, derivative: int, scale: np.ndarray) -> tuple[np.ndarray, JointJacobian]:
        """`extremes`' X with its derivative as a `JointJacobian` (the same numbers, without the zeros)."""
        K = self._extreme_basis(derivative)
        u = 1.0 / self.T
        factor = u**derivative / scale
        X = np.einsum("mik,ki->mi", K, self.C) * factor
        return X, JointJacobian(K[:, :, 1:-1] * factor[None, :, None], -derivative * u * X)


def stage_state(
    problem: Problem, grid: StageGrid, C: np.ndarray, T: float, via_xi: np.ndarray | None = None
) -> StageState:
    """Evaluate the profile of ordinates C (n_knots, n_dof) run in T on a stage's grid: its torques (one RNEA pass;
    their derivatives when asked for, `StageState.dtau_bar`)."""
    B0, B1, B2 = grid.basis
    Q, Q1, Q2 = B0 @ C, B1 @ C, B2 @ C
    terms = torque_terms(problem.robot, Q, Q1, Q2, gravity=problem.gravity)
    return StageState(
        problem=problem,
        grid=grid,
        C=C,
        T=T,
        tau_bar=_torque(problem, terms.h, terms.G, Q1, 1.0 / T) / problem.limits.effort,
        via_xi=np.zeros(0) if via_xi is None else np.asarray(via_xi, dtype=float),
    )
