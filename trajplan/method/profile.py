"""The trajectory profile Q(ξ) = P(λ(ξ)): path, motion, chain rule, ξ grid and quadrature (method §2).

A profile is a natural cubic spline path P(λ) per joint composed with one clamped cubic spline motion
λ(ξ) (Bendali 2012, eqs. 3.1-3.3 and §3.3.2). Everything is batched over a population of profiles:
a spline is linear in its ordinates, so each spline family is a cardinal basis evaluated once and
contracted with every individual's ordinates.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np
from scipy.interpolate import CubicSpline

from trajplan.terms import Ends


@dataclass(frozen=True, eq=False)
class Derivatives:
    """A function and its first three derivatives, sampled (e.g. P, P', P'', P''' or Q, Q', Q'', Q''').

    All four arrays have the same shape, e.g. (n_pop, n_xi, n_dof) for a path or profile and
    (n_pop, n_xi) for a motion.
    """

    value: np.ndarray
    first: np.ndarray
    second: np.ndarray
    third: np.ndarray


@dataclass(frozen=True, eq=False)
class CompositeProfile:
    """The thesis's profile Q(ξ) = P(λ(ξ)) (Bendali 2012, eqs. 3.1-3.3): a path and a motion along it."""

    path_ordinates: np.ndarray  # (path_knots, n_dof): natural spline P(λ) control points, ends included
    motion_ordinates: np.ndarray  # (motion_knots,): clamped spline λ(ξ) control points, ends (0, 1) included
    ends: Ends  # the motion's end conditions (`rest_spline`): λ' = 0, and λ'' = 0 for "acceleration"


# The knots of a refinement spline: an int n stands for n uniform knots ξ_k = k/(n - 1); a tuple gives their ξ, 0 and
# 1 included, increasing (the refinement inserts knots where the optimum switches: README §Refinement).
Knots = int | tuple[float, ...]


@dataclass(frozen=True, eq=False)
class SplineProfile:
    """The refinement's profile (README §Refinement): Q(ξ) itself, one clamped cubic spline per joint."""

    ordinates: np.ndarray  # (n_knots, n_dof): control points at the knots, ends included
    ends: Ends  # end conditions (`rest_spline`): Q' = 0, and Q'' = 0 for "acceleration"
    knots: tuple[float, ...] | None = None  # the knots' ξ (`Knots`); None: uniform, ξ_k = k/(n_knots - 1)


Profile = CompositeProfile | SplineProfile


def sample_profile(profile: Profile, xi: np.ndarray) -> Derivatives:
    """Evaluate Q and its three ξ-derivatives of one profile of either kind at ``xi`` (n_xi,); each (n_xi, n_dof)."""
    if isinstance(profile, SplineProfile):
        Q = spline_profile_derivatives(profile.ordinates[None], xi, profile.ends, profile.knots)
    else:
        Q, _ = profile_derivatives(profile.path_ordinates[None], profile.motion_ordinates[None], xi, profile.ends)
    return Derivatives(*(np.ascontiguousarray(d[0]) for d in (Q.value, Q.first, Q.second, Q.third)))


class TimeSamples(NamedTuple):
    """A profile run in a duration T: t = ξT, q = Q, q̇ = Q'/T, q̈ = Q''/T², q⃛ = Q'''/T³ (eq. 3.4)."""

    t: np.ndarray  # s, shape (..., n_xi)
    q: np.ndarray  # rad or m, shape (..., n_xi, n_dof)
    qd: np.ndarray  # rad/s or m/s
    qdd: np.ndarray  # rad/s² or m/s²
    qddd: np.ndarray  # rad/s³ or m/s³


def xi_grid(n_xi: int) -> np.ndarray:
    """Return the uniform normalised-time grid ξ_0 = 0 < … < ξ_{n_xi-1} = 1 (method §4).

    Parameters
    ----------
    n_xi : int
        Number of samples, odd and at least 3 (composite Simpson needs an even number of panels).

    Returns
    -------
    array, shape (n_xi,)

    Raises
    ------
    ValueError
        If ``n_xi`` is not an odd integer ≥ 3.
    """
    _check_n_xi(n_xi)
    return np.linspace(0.0, 1.0, n_xi)


def quadrature_weights(n_xi: int) -> np.ndarray:
    """Return composite Simpson weights on :func:`xi_grid`: ∫₀¹ f dξ ≈ w · f(ξ) (method §4).

    This is the one quadrature rule of trajplan (the integrals of Bendali 2012, eqs. 3.14 and 3.23):
    w = (Δξ/3) [1, 4, 2, 4, …, 2, 4, 1] with Δξ = 1/(n_xi - 1). It is exact for cubics and its
    error is O(Δξ⁴) for smooth integrands.

    Parameters
    ----------
    n_xi : int
        Number of samples, odd and at least 3.

    Returns
    -------
    array, shape (n_xi,)
        Positive weights summing to 1.

    Raises
    ------
    ValueError
        If ``n_xi`` is not an odd integer ≥ 3.
    """
    _check_n_xi(n_xi)
    weights = np.full(n_xi, 2.0)
    weights[1::2] = 4.0
    weights[0] = weights[-1] = 1.0
    return weights / (3.0 * (n_xi - 1))


def path_derivatives(ordinates: np.ndarray, lam: np.ndarray) -> Derivatives:
    """Evaluate P, P', P'', P''' at λ for a whole population (natural spline, uniform knots; thesis §3.3.2).

    Parameters
    ----------
    ordinates : array, shape (n_pop, n_knots, n_dof)
        Control ordinates at λ_k = k/(n_knots - 1), ends (q_start, q_goal) included; rad or m.
    lam : array, shape (n_pop, n_xi)
        Where to evaluate, normally in [0, 1]. Values outside (a non-monotone motion can overshoot)
        extrapolate the end cubics; such profiles are rejected later (λ' < 0).

    Returns
    -------
    Derivatives
        P and its λ-derivatives, each of shape (n_pop, n_xi, n_dof): views of joint-major arrays
        (n_dof, n_pop, n_xi), so that every joint's samples are contiguous.
    """
    n_pop, n_knots, n_dof = ordinates.shape
    breaks, coefficients = _natural_basis(n_knots)
    # The spline is linear in its ordinates, so each individual's piecewise-cubic coefficients are
    # the cardinal basis's coefficients contracted with its ordinates: one small matmul for the
    # population, then one gather per sample and Horner's rule (no loop over individuals). This is
    # CubicSpline's own evaluation (same interval choice, end cubics extrapolated).
    # The arrays are built joint-major, (n_dof, n_pop, n_xi) in memory, and returned as (n_pop, n_xi,
    # n_dof) views: λ then broadcasts along whole contiguous rows instead of over a last axis of 2 to 6
    # joints (~5x faster per operation), and the dynamics read each joint's row without a copy.
    n_pieces = n_knots - 1
    # own[m, i, p * n_pieces + piece]: coefficient of power m (s³, s², s, 1) of joint i's piece
    own = np.matmul(coefficients.reshape(n_pieces * 4, n_knots), ordinates)  # (n_pop, n_pieces * 4, n_dof)
    own = np.ascontiguousarray(own.reshape(n_pop, n_pieces, 4, n_dof).transpose(2, 3, 0, 1))
    piece = np.clip(np.searchsorted(breaks, lam, side="right") - 1, 0, n_pieces - 1)
    s = lam - breaks[piece]  # (n_pop, n_xi), broadcast over the leading joint axis below
    rows = piece + n_pieces * np.arange(n_pop)[:, np.newaxis]
    c3, c2, c1, c0 = np.take(own.reshape(4, n_dof, n_pop * n_pieces), rows, axis=2)  # each (n_dof, n_pop, n_xi)
    c3_s = c3 * s
    return Derivatives(
        value=_joint_last(((c3_s + c2) * s + c1) * s + c0),
        first=_joint_last((3.0 * c3_s + 2.0 * c2) * s + c1),
        second=_joint_last(6.0 * c3_s + 2.0 * c2),
        third=_joint_last(6.0 * c3),
    )


def motion_derivatives(ordinates: np.ndarray, xi: np.ndarray, ends: Ends) -> Derivatives:
    """Evaluate λ, λ', λ'', λ''' on the ξ grid for a population (clamped spline; Bendali 2012, eq. 3.3).

    Parameters
    ----------
    ordinates : array, shape (n_pop, n_knots)
        Motion ordinates at ξ_k = k/(n_knots - 1), ends included (λ(0) = 0, λ(1) = 1).
    xi : array, shape (n_xi,)
        Normalised times in [0, 1].
    ends : "velocity" or "acceleration"
        The end conditions of the spline family (`rest_spline`).

    Returns
    -------
    Derivatives
        λ and its ξ-derivatives, each of shape (n_pop, n_xi). λ'(0) = λ'(1) = 0 hold exactly
        (eq. 3.3d), not to rounding, where ξ = 0 or 1 is a sample; so do λ''(0) = λ''(1) = 0 with
        ``ends="acceleration"``.
    """
    basis = _clamped_basis(ordinates.shape[1], ends, np.ascontiguousarray(xi, dtype=float).tobytes())
    return Derivatives(*(ordinates @ basis[nu].T for nu in range(4)))


def motion_times(ordinates: np.ndarray, lam: np.ndarray, ends: Ends) -> np.ndarray:
    """Return the first ξ at which one motion λ(ξ) reaches each of the values ``lam`` (a via point's time).

    ordinates: shape (motion_knots,), λ nondecreasing from 0 to 1; lam: shape (m,), in [0, 1]. A via point held at
    path abscissa λ_k is passed at ξ_k = min {ξ : λ(ξ) ≥ λ_k}: located on a 4097-sample grid, then bisected to
    ~1e-16 on the spline itself (λ is piecewise cubic, so this is exact to rounding). Returns shape (m,).
    """
    family = rest_spline(ordinates.shape[0], ends)
    grid = np.linspace(0.0, 1.0, 4097)
    values = family_basis(family, grid)[0] @ ordinates
    lam = np.asarray(lam, dtype=float)
    upper = np.minimum(np.searchsorted(values, lam, side="left"), grid.size - 1)  # first sample with λ ≥ lam
    low, high = grid[np.maximum(upper - 1, 0)], grid[upper]
    for _ in range(60):  # bisection: λ(low) < lam ≤ λ(high), halving an interval of 1/4096
        middle = 0.5 * (low + high)
        above = family_basis(family, middle)[0] @ ordinates >= lam
        low, high = np.where(above, low, middle), np.where(above, middle, high)
    return high


def compose(path: Derivatives, motion: Derivatives) -> Derivatives:
    """Return Q, Q', Q'', Q''' of Q(ξ) = P(λ(ξ)) by the chain rule (Bendali 2012, eq. 3.2; method §2).

    Q' = P'λ',  Q'' = P''λ'² + P'λ'',  Q''' = P'''λ'³ + 3P''λ'λ'' + P'λ'''.

    Parameters
    ----------
    path : Derivatives
        P and its λ-derivatives at λ(ξ), shape (..., n_xi, n_dof).
    motion : Derivatives
        λ and its ξ-derivatives, shape (..., n_xi).

    Returns
    -------
    Derivatives
        Q and its ξ-derivatives, shape (..., n_xi, n_dof), in the memory layout of ``path``'s arrays
        (numpy keeps the operands' layout).
    """
    lam1, lam2, lam3 = (d[..., np.newaxis] for d in (motion.first, motion.second, motion.third))
    P1, P2, P3 = path.first, path.second, path.third
    # Products, not powers: numpy's float ** 3 calls pow() and costs ten multiplications.
    lam1_sq = lam1 * lam1
    return Derivatives(
        value=path.value,
        first=P1 * lam1,
        second=P2 * lam1_sq + P1 * lam2,
        third=P3 * (lam1_sq * lam1) + P2 * (3.0 * lam1 * lam2) + P1 * lam3,
    )


def profile_derivatives(
    path_ordinates: np.ndarray, motion_ordinates: np.ndarray, xi: np.ndarray, ends: Ends
) -> tuple[Derivatives, Derivatives]:
    """Sample a population of profiles: motion λ(ξ), path P at λ, and their composition (method §2).

    Parameters
    ----------
    path_ordinates : array, shape (n_pop, n_knots, n_dof)
        Path control ordinates, ends included; rad or m.
    motion_ordinates : array, shape (n_pop, n_knots_motion)
        Motion control ordinates, ends (0 and 1) included.
    xi : array, shape (n_xi,)
        Normalised times.
    ends : "velocity" or "acceleration"
        The motion's end conditions (`rest_spline`).

    Returns
    -------
    Q : Derivatives
        Q, Q', Q'', Q''', shape (n_pop, n_xi, n_dof), views of joint-major arrays (see
        :func:`path_derivatives`): the downstream stages keep that layout.
    lam : Derivatives
        λ, λ', λ'', λ''', shape (n_pop, n_xi).
    """
    lam = motion_derivatives(motion_ordinates, xi, ends)
    return compose(path_derivatives(path_ordinates, lam.value), lam), lam


def time_scale(Q: Derivatives, duration: float | np.ndarray, xi: np.ndarray | None = None) -> TimeSamples:
    """Run a profile in a duration T: t = ξT, q = Q, q̇ = Q'/T, q̈ = Q''/T², q⃛ = Q'''/T³ (Bendali 2012, eq. 3.4).

    Parameters
    ----------
    Q : Derivatives
        Profile samples, shape (..., n_xi, n_dof).
    duration : float or array, shape (...)
        Transfer time T in s, one per profile.
    xi : array, shape (n_xi,), optional
        The samples' normalised times; default the uniform grid on [0, 1].

    Returns
    -------
    TimeSamples
        t of shape (..., n_xi) and q, qd, qdd, qddd of shape (..., n_xi, n_dof).
    """
    n_xi = Q.value.shape[-2]
    xi = np.linspace(0.0, 1.0, n_xi) if xi is None else xi
    T = np.asarray(duration, dtype=float)[..., np.newaxis]
    u = (1.0 / T)[..., np.newaxis]
    return TimeSamples(t=xi * T, q=Q.value, qd=Q.first * u, qdd=Q.second * (u * u), qddd=Q.third * (u * u * u))


def _lam_at(m: np.ndarray, breaks: np.ndarray, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """λ and its three derivatives (the right-hand λ⁽³⁾ at a breakpoint) at xi, shape (n_pop, k).

    m: the motion splines' coefficients, shape (4 powers, n_pieces, n_pop); breaks: their pieces' ends.
    """
    piece = np.clip(np.searchsorted(breaks, xi, side="right") - 1, 0, breaks.size - 2)
    s = xi - breaks[piece]
    m3, m2, m1, m0 = (np.take_along_axis(m[f].T, piece, axis=1) for f in range(4))
    return ((m3 * s + m2) * s + m1) * s + m0, (3 * m3 * s + 2 * m2) * s + m1, 6 * m3 * s + 2 * m2, 6 * m3


def _knot_crossings(m: np.ndarray, breaks: np.ndarray, levels: np.ndarray) -> np.ndarray:
    """The ξ where λ(ξ) reaches each of ``levels`` (the interior path knots), shape (n_pop, n_levels).

    m: the motion splines' coefficients, shape (4 powers, n_pieces, n_pop); breaks: their pieces' ends. For a
    monotone motion (the only feasible one) the piece whose end values bracket a level holds its single
    crossing, found by Newton steps kept inside that piece.
    """
    n_pop = m.shape[2]
    level = np.broadcast_to(levels, (n_pop, levels.size))
    values = np.concatenate([m[3].T, np.ones((n_pop, 1))], axis=1)  # λ at the breakpoints (λ(1) = 1)
    n_pieces = breaks.size - 1
    first = np.clip(np.sum(values[:, None, 1:-1] <= level[..., None], axis=-1), 0, n_pieces - 1)
    h = np.diff(breaks)[first]
    m3, m2, m1, m0 = (np.take_along_axis(m[f].T, first, axis=1) for f in range(4))  # that piece's cubic
    target = level - m0
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.clip(h * target / (np.take_along_axis(values, first + 1, axis=1) - m0), 0.0, h)  # chord
    s = np.where(np.isfinite(s), s, 0.5 * h)
    lo, hi = np.zeros_like(s), h.copy()
    for _ in range(12):  # Newton inside the bracket, bisection when a step would leave it
        excess = ((m3 * s + m2) * s + m1) * s - target
        slope = (3 * m3 * s + 2 * m2) * s + m1
        above = excess > 0
        hi, lo = np.where(above, s, hi), np.where(above, lo, s)
        with np.errstate(divide="ignore", invalid="ignore"):
            newton = s - excess / slope
        s = np.where((newton >= lo) & (newton <= hi), newton, 0.5 * (lo + hi))  # a converged step stays
    return breaks[first] + s


def knot_crossing_samples(path_ordinates: np.ndarray, motion_ordinates: np.ndarray, ends: Ends) -> Derivatives:
    """Return Q, Q', Q'' where λ(ξ) crosses each interior path knot (and Q⁽³⁾ there, the left-hand value).

    Q'' has a kink there (P⁽³⁾ jumps), so a torque or acceleration peak can sit between two samples of the
    uniform grid: these extra samples make the limits hold at the kinks too (README §3).

    Returns
    -------
    Derivatives
        Each of shape (n_pop, n_knots − 2, n_dof).
    """
    n_knots = path_ordinates.shape[1]
    motion = rest_spline(motion_ordinates.shape[1], ends)
    m = np.einsum("fgk,pk->fgp", motion.coefficients, motion_ordinates)
    breaks, coefficients = _natural_basis(n_knots)
    c = np.einsum("gfk,pkd->fgpd", coefficients, path_ordinates)  # (4 powers, pieces, n_pop, n_dof)
    _, l1, l2, l3 = _lam_at(m, motion.breaks, _knot_crossings(m, motion.breaks, breaks[1:-1]))
    k = np.arange(1, n_knots - 1)
    P0, P1, P2 = (np.moveaxis(c[f, k], 0, 1) for f in (3, 2, 1))  # (n_pop, n_knots − 2, n_dof) at s = 0
    P2, P3 = 2 * P2, 6 * np.moveaxis(c[0, k - 1], 0, 1)
    l1, l2, l3 = l1[..., None], l2[..., None], l3[..., None]
    return Derivatives(
        value=P0,
        first=P1 * l1,
        second=P2 * l1 * l1 + P1 * l2,
        third=P3 * l1**3 + 3 * P2 * l1 * l2 + P1 * l3,
    )


def breakpoint_jerk(path_ordinates: np.ndarray, motion_ordinates: np.ndarray, ends: Ends) -> np.ndarray:
    """Return Q⁽³⁾ on both sides of every breakpoint of the profile: the one-sided values a grid misses.

    Q⁽³⁾ = P⁽³⁾λ'³ + 3P''λ'λ'' + P'λ⁽³⁾ (README §2) jumps where λ⁽³⁾ does (at the motion's knots, which lie
    on the uniform ξ grid, so a sample there sees one side only) and where P⁽³⁾ does (where λ(ξ) crosses a
    path knot, anywhere between two samples). Between breakpoints it is smooth, so these values and the
    grid's bound the jerk; without them a search learns to hide a jerk peak in the sliver between a path
    knot's crossing and a motion knot.

    Parameters
    ----------
    path_ordinates : array, shape (n_pop, n_knots, n_dof)
    motion_ordinates : array, shape (n_pop, n_knots_motion)
    ends : "velocity" or "acceleration"
        The motion's end conditions (`rest_spline`).

    Returns
    -------
    array, shape (n_pop, 2 (n_knots − 2) + 2 (n_motion_breaks − 2), n_dof)
        ξ-jerk Q⁽³⁾ (rad or m), left then right value at each interior knot of the path and each interior
        breakpoint of the motion.
    """
    n_pop, n_knots, n_dof = path_ordinates.shape
    motion = rest_spline(motion_ordinates.shape[1], ends)
    m = np.einsum("fgk,pk->fgp", motion.coefficients, motion_ordinates)  # (4 powers, pieces, n_pop)
    breaks, coefficients = _natural_basis(n_knots)
    c = np.einsum("gfk,pkd->fgpd", coefficients, path_ordinates)  # (4 powers, pieces, n_pop, n_dof)

    def jerk(P1: np.ndarray, P2: np.ndarray, P3: np.ndarray, l1: np.ndarray, l2: np.ndarray, l3: np.ndarray):
        l1, l2, l3 = l1[..., None], l2[..., None], l3[..., None]
        return P3 * l1**3 + 3 * P2 * l1 * l2 + P1 * l3

    sides = []
    if motion.breaks.size > 2:  # motion breakpoints: λ⁽³⁾ of the piece on the left and of the one on the right
        xi_k = np.broadcast_to(motion.breaks[1:-1], (n_pop, motion.breaks.size - 2))
        lam, l1, l2, l3_right = _lam_at(m, motion.breaks, xi_k)
        P = path_derivatives(path_ordinates, lam)
        for l3 in (6 * m[0, :-1].T, l3_right):
            sides.append(jerk(P.first, P.second, P.third, l1, l2, l3))
    if n_knots > 2:  # path knots: where λ(ξ) = λ_k
        _, l1, l2, l3 = _lam_at(m, motion.breaks, _knot_crossings(m, motion.breaks, breaks[1:-1]))
        k = np.arange(1, n_knots - 1)
        P1 = np.moveaxis(c[2, k], 0, 1)  # (n_pop, n_knots − 2, n_dof); P' and P'' are continuous at a knot
        P2 = 2 * np.moveaxis(c[1, k], 0, 1)
        for piece in (k - 1, k):  # P⁽³⁾ of the piece on the left and of the one on the right
            sides.append(jerk(P1, P2, 6 * np.moveaxis(c[0, piece], 0, 1), l1, l2, l3))
    return np.concatenate(sides, axis=1) if sides else np.zeros((n_pop, 0, n_dof))


def _cubic_extrema(c: np.ndarray, width: float | np.ndarray, derivative: bool) -> tuple[np.ndarray, np.ndarray]:
    """Exact min and max over s ∈ [0, width] of c0 s³ + c1 s² + c2 s + c3, or of its derivative.

    c: shape (4, ...) (powers s³, s², s, 1); width: a float or an array broadcasting against (...). Returns two
    arrays of shape (...). The candidates are the piece's two ends and the real roots inside it of the next
    derivative.
    """
    c0, c1, c2, c3 = c
    width = np.broadcast_to(width, c0.shape)
    if derivative:  # p' = 3c0 s² + 2c1 s + c2, stationary where 6c0 s + 2c1 = 0
        value = lambda s: (3 * c0 * s + 2 * c1) * s + c2  # noqa: E731 - a one-line polynomial
        with np.errstate(divide="ignore", invalid="ignore"):
            roots = np.stack([-c1 / (3 * c0)])
    else:  # p' = 3c0 s² + 2c1 s + c2 = 0
        value = lambda s: ((c0 * s + c1) * s + c2) * s + c3  # noqa: E731
        disc = c1 * c1 - 3 * c0 * c2
        with np.errstate(divide="ignore", invalid="ignore"):
            root = np.sqrt(np.maximum(disc, 0.0))
            # stable quadratic roots; a (near) linear p' has its single root -c2 / (2 c1)
            q = -(c1 + np.copysign(root, c1))
            roots = np.stack([q / (3 * c0), c2 / q])
            roots = np.where(disc >= 0, roots, np.nan)
    inside = (roots > 0) & (roots < width)
    candidates = np.concatenate([np.zeros((1, *c0.shape)), width[None], roots])
    with np.errstate(invalid="ignore", over="ignore"):  # roots at ±inf (c0 = 0) are masked out just below
        values = value(candidates)
    low = np.where(np.concatenate([np.ones((2, *c0.shape), bool), inside]), values, np.inf)
    high = np.where(np.concatenate([np.ones((2, *c0.shape), bool), inside]), values, -np.inf)
    return low.min(axis=0), high.max(axis=0)


def path_range(ordinates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the exact smallest and largest value of each joint's path P(λ) over λ ∈ [0, 1] (README §3).

    Position limits do not depend on T, and a sampled check can miss a spline's overshoot between two
    samples; per piece, a cubic's extremes are at its ends or at the roots of its derivative.

    Parameters
    ----------
    ordinates : array, shape (n_pop, n_knots, n_dof)
        Path control ordinates, ends included, rad or m.

    Returns
    -------
    (lower, upper) : arrays, shape (n_pop, n_dof)
    """
    breaks, coefficients = _natural_basis(ordinates.shape[1])
    c = np.einsum("gfk,pkd->fgpd", coefficients, ordinates)  # (4 powers, n_pieces, n_pop, n_dof)
    low, high = _cubic_extrema(c, float(breaks[1] - breaks[0]), derivative=False)
    return low.min(axis=0), high.max(axis=0)


def motion_slope_minimum(ordinates: np.ndarray, ends: Ends) -> np.ndarray:
    """Return the exact smallest λ'(ξ) over ξ ∈ [0, 1] of each motion spline (eq. 3.3c asks λ' ≥ 0).

    Parameters
    ----------
    ordinates : array, shape (n_pop, n_knots_motion)
        Motion control ordinates, ends (0 and 1) included.
    ends : "velocity" or "acceleration"
        The motion's end conditions (`rest_spline`).

    Returns
    -------
    array, shape (n_pop,)
    """
    spline = rest_spline(ordinates.shape[1], ends)
    c = np.einsum("fgk,pk->fgp", spline.coefficients, ordinates)  # (4 powers, n_pieces, n_pop)
    low, _ = _cubic_extrema(c, spline.widths[:, None], derivative=True)
    return low.min(axis=0)


@dataclass(frozen=True, eq=False)
class SplineFamily:
    """A cardinal basis of C² cubic splines on [0, 1] through given knots, at rest at both ends (README §2).

    A spline of the family is ``coefficients @ ordinates`` piece by piece: on piece g, with s = ξ - breaks[g],
    S(ξ) = Σ_f (coefficients[f, g] @ ordinates) s^(3-f). Arrays are read-only.
    """

    breaks: np.ndarray  # (n_pieces + 1,) ξ of the pieces' ends; the knots, and for "acceleration" two more
    coefficients: np.ndarray  # (4 powers s³ s² s 1, n_pieces, n_knots)

    @property
    def widths(self) -> np.ndarray:
        """The pieces' lengths in ξ, shape (n_pieces,)."""
        return np.diff(self.breaks)


def knot_positions(knots: Knots) -> np.ndarray:
    """The knots' ξ, shape (n_knots,): uniform for an int (`Knots`)."""
    return np.linspace(0.0, 1.0, knots) if isinstance(knots, int | np.integer) else np.array(knots, dtype=float)


@lru_cache(maxsize=64)
def rest_spline(knots: Knots, ends: Ends) -> SplineFamily:
    """The splines through the knots (n uniform ones ξ_k = k/(n - 1), or their ξ), at rest at ξ = 0 and 1 (README §2).

    ``"velocity"``: the clamped spline, S'(0) = S'(1) = 0 (Bendali 2012, eq. 3.3d); its breakpoints are the
    knots. ``"acceleration"``: S'' = 0 at both ends as well, so that a motion starts and stops with zero
    acceleration and a finite jerk. A cubic spline through n knots has only two end conditions to spare, so
    this family has two more breakpoints, in the middle of the first and last intervals (at 1/3 and 2/3 when
    there is a single interval), whose values follow linearly from the ordinates to make S''(0) = S''(1) = 0:
    still C² and cubic per piece, still linear in its ordinates (the "virtual points" of Biagiotti and
    Melchiorri, Trajectory Planning for Automatic Machines and Robots, 2008, §4.4).
    """
    uniform = isinstance(knots, int | np.integer)
    knots = knot_positions(knots)
    n_knots = knots.size
    if ends == "velocity":
        spline = CubicSpline(knots, np.eye(n_knots), bc_type="clamped")
        breaks, coefficients = np.array(spline.x), np.array(spline.c)
    else:
        first = knots[1]
        last = first if uniform else 1.0 - knots[-2]  # uniform: the very floats of before (the thesis's results)
        extra = (first / 3, 1 - first / 3) if n_knots == 2 else (first / 2, 1 - last / 2)
        breaks = np.sort(np.concatenate([knots, extra]))
        real = np.flatnonzero(np.isin(breaks, knots))
        virtual = np.flatnonzero(~np.isin(breaks, knots))
        spline = CubicSpline(breaks, np.eye(breaks.size), bc_type="clamped")
        second = spline(np.array([0.0, 1.0]), 2)  # (2 ends, n_breaks): S'' at the ends of each cardinal spline
        # the virtual values v = -B⁻¹ A y make S''(0) = S''(1) = 0 for the knot values y
        mapping = np.zeros((breaks.size, n_knots))
        mapping[real, np.arange(n_knots)] = 1.0
        mapping[virtual] = -np.linalg.solve(second[:, virtual], second[:, real])
        coefficients = np.einsum("fgb,bk->fgk", spline.c, mapping)
    breaks.setflags(write=False)
    coefficients.setflags(write=False)
    return SplineFamily(breaks=breaks, coefficients=coefficients)


def family_basis(family: SplineFamily, xi: np.ndarray) -> np.ndarray:
    """The family's cardinal basis and its three ξ-derivatives at ``xi`` (n_xi,), shape (4, n_xi, n_knots).

    As scipy's PPoly: each ξ in the piece whose start is the last breakpoint ≤ ξ (the end pieces extrapolate).
    """
    piece = np.clip(np.searchsorted(family.breaks, xi, side="right") - 1, 0, family.breaks.size - 2)
    s = (xi - family.breaks[piece])[:, None]
    c3, c2, c1, c0 = family.coefficients[:, piece]  # each (n_xi, n_knots)
    return np.stack(
        [((c3 * s + c2) * s + c1) * s + c0, (3.0 * c3 * s + 2.0 * c2) * s + c1, 6.0 * c3 * s + 2.0 * c2, 6.0 * c3]
    )


def _joint_last(x: np.ndarray) -> np.ndarray:
    """View a joint-major array (n_dof, ..., n_xi) as (..., n_xi, n_dof), without copying."""
    return np.moveaxis(x, 0, -1)


def _check_n_xi(n_xi: int) -> None:
    if not (isinstance(n_xi, int | np.integer) and n_xi >= 3 and n_xi % 2 == 1):
        raise ValueError(f"n_xi: expected an odd integer >= 3, got {n_xi!r}")


@lru_cache(maxsize=16)
def _natural_basis(n_knots: int) -> tuple[np.ndarray, np.ndarray]:
    """The cardinal natural-spline basis on n_knots uniform knots, as (breaks, coefficients), read-only.

    coefficients has shape (n_knots - 1, 4, n_knots): piece, power (s³, s², s, 1 with s = λ - break)
    and basis function, from scipy's CubicSpline. Cached: the GA reuses the sizes every generation.
    """
    spline = CubicSpline(np.linspace(0.0, 1.0, n_knots), np.eye(n_knots), bc_type="natural")
    breaks = np.array(spline.x)
    coefficients = np.ascontiguousarray(np.moveaxis(spline.c, 0, 1))
    breaks.setflags(write=False)
    coefficients.setflags(write=False)
    return breaks, coefficients


@lru_cache(maxsize=16)
def _clamped_basis(knots: Knots, ends: Ends, xi_bytes: bytes) -> np.ndarray:
    """The cardinal basis of `rest_spline` and its derivatives on a ξ grid, shape (4, n_xi, n_knots), read-only.

    Keyed on the grid's bytes so that the same grid, every generation, reuses one evaluation.
    """
    xi = np.frombuffer(xi_bytes, dtype=float)
    basis = family_basis(rest_spline(knots, ends), xi)
    # The end slopes (and accelerations) are zero by construction; evaluating the last cubic at ξ = 1 leaves
    # ~1e-16 of rounding, which would give sign(Q') (Coulomb friction at rest) a random sign there.
    at_end = (xi == 0.0) | (xi == 1.0)
    basis[1, at_end] = 0.0
    if ends == "acceleration":
        basis[2, at_end] = 0.0
    basis.setflags(write=False)
    return basis


# The refinement's representation (README §Refinement): Q(ξ) itself, one spline of `rest_spline` per joint
# through its knots (uniform, or with knots inserted where the optimum switches), ends included (Q(0) = q_start, Q(1) =
# q_goal, Q'(0) = Q'(1) = 0, and Q''(0) = Q''(1) = 0 for "acceleration" ends). It is linear in its ordinates, so every
# sampled quantity is a fixed matrix times them; Q'' is piecewise linear (its extremes are at the breakpoints) and Q'''
# piecewise constant (its values are the pieces' constants).


def spline_basis(knots: Knots, xi: np.ndarray, ends: Ends) -> np.ndarray:
    """Return the cardinal basis of Q(ξ) and its three ξ-derivatives on a grid (README §Refinement).

    Parameters
    ----------
    knots : int or tuple of float
        The knots of each joint's spline, ends included (`Knots`): n uniform ones ξ_k = k/(n - 1), or their ξ.
    xi : array, shape (n_xi,)
        Normalised times in [0, 1].
    ends : "velocity" or "acceleration"
        The end conditions (`rest_spline`).

    Returns
    -------
    array, shape (4, n_xi, n_knots), read-only
        ``basis[d] @ ordinates`` is the d-th ξ-derivative at ``xi`` of the spline through ``ordinates``.
    """
    return _clamped_basis(knots, ends, np.ascontiguousarray(xi, dtype=float).tobytes())


def spline_jerk_basis(knots: Knots, ends: Ends) -> np.ndarray:
    """Return the matrix, shape (n_pieces, n_knots), of each piece's constant Q''' from the ordinates.

    Q''' of a cubic piece is 6 c₃: its left and right values at a breakpoint are the two neighbouring
    pieces' constants, so these are all the one-sided jerks of the profile.
    """
    return 6.0 * rest_spline(knots, ends).coefficients[0]


def spline_profile_derivatives(
    ordinates: np.ndarray, xi: np.ndarray, ends: Ends, knots: tuple[float, ...] | None = None
) -> Derivatives:
    """Sample Q, Q', Q'', Q''' of a population of spline profiles (README §Refinement).

    Parameters
    ----------
    ordinates : array, shape (n_pop, n_knots, n_dof)
        Control ordinates at the knots, ends (q_start, q_goal) included; rad or m.
    xi : array, shape (n_xi,)
    ends : "velocity" or "acceleration"
    knots : tuple of float, optional
        The knots' ξ; by default uniform, ξ_k = k/(n_knots - 1).

    Returns
    -------
    Derivatives
        Each of shape (n_pop, n_xi, n_dof).
    """
    basis = spline_basis(ordinates.shape[1] if knots is None else knots, xi, ends)
    return Derivatives(*(np.matmul(basis[d], ordinates) for d in range(4)))


def spline_breakpoint_jerk(ordinates: np.ndarray, ends: Ends, knots: tuple[float, ...] | None = None) -> np.ndarray:
    """Return Q''' of every piece of a population of spline profiles, shape (n_pop, n_pieces, n_dof)."""
    return np.matmul(spline_jerk_basis(ordinates.shape[1] if knots is None else knots, ends), ordinates)


def spline_range(
    ordinates: np.ndarray, ends: Ends, knots: tuple[float, ...] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Return the exact smallest and largest value of each joint's spline Q(ξ) over [0, 1], each (n_pop, n_dof).

    As :func:`path_range`, for the spline of the refinement: per piece, a cubic's extremes are at its ends or
    at the roots of its derivative.
    """
    family = rest_spline(ordinates.shape[1] if knots is None else knots, ends)
    c = np.einsum("fgk,pkd->fgpd", family.coefficients, ordinates)  # (4 powers, n_pieces, n_pop, n_dof)
    low, high = _cubic_extrema(c, family.widths[:, None, None], derivative=False)
    return low.min(axis=0), high.max(axis=0)


def fit_spline(values: np.ndarray, xi: np.ndarray, n_knots: int, ends: Ends) -> np.ndarray:
    """Return the spline ordinates (n_knots, n_dof) closest in least squares to ``values`` at ``xi``, ends kept.

    This is how a profile of another form (the genetic search's P(λ(ξ))) becomes a spline profile: the end
    ordinates are the first and last samples (q_start and q_goal), the interior ones minimise
    Σ_ξ |Q(ξ) - values(ξ)|².

    Parameters
    ----------
    values : array, shape (n_xi, n_dof)
        Q at ``xi``, with ξ = 0 and ξ = 1 as the first and last samples.
    xi : array, shape (n_xi,)
    n_knots : int
    ends : "velocity" or "acceleration"
    """
    B = spline_basis(n_knots, xi, ends)[0]
    end_values = values[[0, -1]]
    rhs = values - B[:, [0, -1]] @ end_values
    interior, *_ = np.linalg.lstsq(B[:, 1:-1], rhs, rcond=None)
    return np.concatenate([end_values[:1], interior, end_values[1:]])


def resample_spline(
    ordinates: np.ndarray, knots: Knots, ends: Ends, coarse: tuple[float, ...] | None = None
) -> np.ndarray:
    """Return the ordinates (n_knots, n_dof) of the same profile on more knots (exact when nested).

    When every breakpoint of the coarse spline (knots ``coarse``, uniform by default) is a knot or a breakpoint of
    the finer one, the coarse spline belongs to the finer family: interpolating its values at the finer knots gives
    it back exactly. So it is for doubled uniform knots (for "acceleration" ends too: the coarse spline's extra
    breakpoints, mid-way into its end intervals, are knots of the doubled spline) and for knots inserted into the
    coarse ones (an end interval halved makes its old extra breakpoint a knot; one left whole keeps it).
    """
    return spline_basis(ordinates.shape[0] if coarse is None else coarse, knot_positions(knots), ends)[0] @ ordinates
