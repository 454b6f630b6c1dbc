"""Limits become bounds on the transfer time T: T*, torque bands, the admissible set of T (method §3).

For one profile everything but T is fixed, so each limit is a condition on T (Bendali 2012,
§3.3.1.1): position limits do not depend on T, the kinematic limits give T ≥ T* (eqs. 3.5-3.6) and the
torque limits give, at every sample ξ and joint i, a band on u = 1/T,

    -1 ≤ h̄ u² + k̄ u + ḡ ≤ 1,                                   (eqs. 3.10, 3.21)

whose solution on u ≥ 0 is one interval [L, R] minus at most one open hole (table 3.1 without
friction; with viscous friction the band can split into two intervals, §3.3.1.3.2). The admissible
set is their intersection with T ≥ T* (eq. 3.13): it can be empty, one interval or a union.
Everything is batched over a population of profiles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Rounding allowances of the T-independent checks: a path that ends exactly on its position limit (the
# planar 3R's goal is its joint-1 limit, π) evaluates to the limit ± a few ulps; λ' is exactly 0 at both ends.
POSITION_TOLERANCE = 1e-12  # rad or m
MONOTONE_TOLERANCE = 1e-12  # λ' is dimensionless


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Every limit of every joint (method §1), each an array of shape (n_dof,); ±inf where a joint has none.

    ``lower``, ``upper`` in rad or m; ``velocity`` rad/s (m/s), ``acceleration`` rad/s² (m/s²), ``jerk`` rad/s³
    (m/s³); ``effort`` τmax in N·m (N), positive and finite (it normalises the torques of the criterion).
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    effort: np.ndarray


@dataclass(frozen=True, eq=False)
class TorqueBand:
    """Normalised torque of a profile as a polynomial in u = 1/T: τ/τmax = h̄u² + k̄u + ḡ (eq. 3.21).

    Each array has shape (n_pop, n_xi, n_dof) and is dimensionless (k̄ in s, h̄ in s²).
    """

    h_bar: np.ndarray  # (M(Q)Q'' + C(Q, Q') + A∘Q'') / τmax
    k_bar: np.ndarray  # Fv∘Q' / τmax
    g_bar: np.ndarray  # (G(Q) + Fs∘sign(Q')) / τmax


@dataclass(frozen=True, eq=False)
class AdmissibleSet:
    """The admissible durations of a population of profiles, as ascending intervals of T (eq. 3.13).

    Row p holds the disjoint closed intervals [lower[p, m], upper[p, m]] in ascending order,
    padded with nan; ``upper`` may be +inf (T unbounded above). An infeasible profile has an all-nan
    row and ``violation > 0``.
    """

    lower: np.ndarray  # s, shape (n_pop, max_intervals)
    upper: np.ndarray  # s, shape (n_pop, max_intervals)
    t_star: np.ndarray  # s, shape (n_pop,): the kinematic bound T* (0 without kinematic limits)
    violation: np.ndarray  # shape (n_pop,): 0 if feasible, else how far from feasible (dimensionless)

    @property
    def feasible(self) -> np.ndarray:
        """Boolean mask, shape (n_pop,): the profile can be run (some T satisfies every limit)."""
        return self.violation == 0.0

    @property
    def n_intervals(self) -> np.ndarray:
        """Number of intervals of each profile, shape (n_pop,)."""
        return np.count_nonzero(~np.isnan(self.lower), axis=-1)


@dataclass(frozen=True, eq=False)
class LimitUsage:
    """The largest normalised use of each limit along a trajectory, per joint: 1 means "on the limit".

    Each array has shape (..., n_dof); a limit that is absent (+inf) has use 0.
    """

    position: np.ndarray  # max |q - mid| / half-range (see limit_usage)
    velocity: np.ndarray  # max |q̇| / v
    acceleration: np.ndarray  # max |q̈| / a
    jerk: np.ndarray  # max |q⃛| / j
    effort: np.ndarray  # max |τ| / τmax


def rate_bound(X: np.ndarray, limit: np.ndarray, derivative: int) -> np.ndarray:
    """(max over joints and samples of |X|/limit)^(1/d): the least T that one kinematic limit allows (eqs. 3.5-3.6).

    X: the profile's d-th ξ-derivative, shape (..., n_xi, n_dof); limit: (n_dof,), +inf where none. Shape (...).
    """
    largest = np.max(np.abs(X) / limit, axis=(-2, -1))
    if derivative == 1:
        return largest
    return np.sqrt(largest) if derivative == 2 else np.cbrt(largest)


def kinematic_bound(
    Q1: np.ndarray,
    Q2: np.ndarray,
    Q3: np.ndarray,
    velocity: np.ndarray,
    acceleration: np.ndarray,
    jerk: np.ndarray,
) -> np.ndarray:
    """Return T* = max over joints and samples of |Q'|/v, (|Q''|/a)^½, (|Q'''|/j)^⅓ (Bendali 2012, eqs. 3.5-3.6).

    Parameters
    ----------
    Q1, Q2, Q3 : array, shape (..., n_xi, n_dof)
        ξ-derivatives of the profile. Each may have its own number of samples: Q3 usually carries the
        one-sided values at the splines' knots as well (`trajplan.profile.breakpoint_jerk`).
    velocity, acceleration, jerk : array, shape (n_dof,)
        Limits in rad/s, rad/s², rad/s³ (or m/…); +inf means no limit and imposes nothing.

    Returns
    -------
    array, shape (...)
        T* in s; 0 when no limit applies.
    """

    # Scale by the limits, then one maximum over samples and joints together, taken over the axes
    # rather than a reshaped copy (the pipeline's arrays are joint-major views, see profile.py); the
    # roots are monotone, so they are taken after the maximum.
    return np.maximum(np.maximum(rate_bound(Q1, velocity, 1), rate_bound(Q2, acceleration, 2)), rate_bound(Q3, jerk, 3))


def _sample_max(x: np.ndarray) -> np.ndarray:
    """max over the samples (axis 1) of x, shape (n_pop, n_xi, n_dof) → (n_pop, n_dof).

    A joint-major array (samples contiguous, as the pipeline makes them) reduces directly. A
    C-ordered one is reduced by pairwise halving: numpy reduces a middle axis with an inner loop as
    short as the joint axis, ~5x slower.
    """
    if x.strides[1] == x.itemsize:
        return np.max(x, axis=1)
    while x.shape[1] > 1:
        half = x.shape[1] // 2
        folded = np.maximum(x[:, :half], x[:, half : 2 * half])
        if x.shape[1] % 2:
            folded[:, 0] = np.maximum(folded[:, 0], x[:, -1])
        x = folded
    return x[:, 0]


def torque_band(
    Q1: np.ndarray,
    h: np.ndarray,
    G: np.ndarray,
    *,
    effort: np.ndarray,
    coulomb: np.ndarray,
    viscous: np.ndarray,
) -> TorqueBand:
    """Normalise the torque terms of a profile: h̄ = h/τmax, k̄ = Fv∘Q'/τmax, ḡ = (G + Fs∘sign(Q'))/τmax (eq. 3.21).

    Parameters
    ----------
    Q1 : array, shape (..., n_xi, n_dof)
        Q', rad or m.
    h : array, shape (..., n_xi, n_dof)
        M(Q)Q'' + C(Q, Q') (+ armature ∘ Q''): the torque at T = 1 s without gravity, N·m or N.
    G : array, shape (..., n_xi, n_dof)
        Gravity torque G(Q), N·m or N.
    effort : array, shape (n_dof,)
        τmax, positive and finite.
    coulomb, viscous : array, shape (n_dof,)
        Fs in N·m and Fv in N·m·s/rad (or N, N·s/m); zeros when absent. sign(0) = 0: at rest
        (Q' = 0, the two ends) the Coulomb term is taken as 0.

    Returns
    -------
    TorqueBand
    """
    inverse = 1.0 / effort
    g_bar = G * inverse
    if np.any(coulomb):  # sign(Q') costs as much as three products: skip it for frictionless joints
        g_bar += np.sign(Q1) * (coulomb * inverse)
    return TorqueBand(h_bar=h * inverse, k_bar=Q1 * (viscous * inverse), g_bar=g_bar)


def admissible_durations(
    Q: np.ndarray,
    Q1: np.ndarray,
    Q2: np.ndarray,
    Q3: np.ndarray,
    lam1: np.ndarray,
    h: np.ndarray,
    G: np.ndarray,
    *,
    limits: JointLimits,
    coulomb: np.ndarray,
    viscous: np.ndarray,
    max_intervals: int = 4,
    band: TorqueBand | None = None,
    path_range: tuple[np.ndarray, np.ndarray] | None = None,
    lam1_min: np.ndarray | None = None,
    t_star: np.ndarray | None = None,
    position_violation: np.ndarray | None = None,
) -> AdmissibleSet:
    """Return the set of durations T for which each profile satisfies every limit at its samples (eq. 3.13).

    I_ad = [T*, ∞[ ∩ (∩ over joints and samples of the torque bands), for profiles whose path keeps
    within the position limits and whose motion has λ' ≥ 0 (eq. 3.3c); T is finite and positive.
    Without friction each torque band is table 3.1's single interval; with viscous friction it may be
    two (§3.3.1.3.2), so I_ad may be a union of intervals. When a profile has more than
    ``max_intervals`` intervals (it needs an odd profile and strong viscous friction), the
    ``max_intervals`` of lowest T are kept: they hold the fastest motions, and an interval dropped at
    high T only loses slow candidates.

    Parameters
    ----------
    Q, Q1, Q2, Q3 : array, shape (n_pop, n_xi, n_dof)
        The profile and its ξ-derivatives at the samples; Q3 may hold extra samples (the one-sided
        values at the knots, `trajplan.profile.breakpoint_jerk`), since it only enters T*.
    lam1 : array, shape (n_pop, n_xi)
        λ' at the samples.
    h, G : array, shape (n_pop, n_xi, n_dof)
        Velocity-and-acceleration torque at T = 1 s and gravity torque (see :func:`torque_band`).
    limits : JointLimits
        Position limits (rad or m, ∓inf where none), kinematic limits (+inf where none) and τmax
        (positive, finite).
    coulomb, viscous : array, shape (n_dof,)
        Friction coefficients Fs and Fv (zeros when absent): a property of the robot, not a limit.
    max_intervals : int
        Number of interval slots per profile.
    band : TorqueBand, optional
        ``torque_band(Q1, h, G, effort=limits.effort, coulomb=coulomb, viscous=viscous)`` when the caller has
        it already (the criterion needs it too); computed here when omitted.
    path_range : (array, array), each shape (n_pop, n_dof), optional
        The exact smallest and largest value of each joint's path over the whole profile
        (`trajplan.profile.path_range`); by default the samples' extremes of Q. Position limits are
        checked on it.
    lam1_min : array, shape (n_pop,), optional
        The exact smallest λ' (`trajplan.profile.motion_slope_minimum`); by default the samples' minimum.
    t_star : array, shape (n_pop,), optional
        T*, when the caller has it from the kinematic limits one by one (`trajplan.plan.limits`); by default
        `kinematic_bound` of Q1, Q2, Q3. The same numbers either way: a maximum is exact in any order.
    position_violation : array, shape (n_pop,), optional
        The position limits' violation (`position_violation`), when the caller has it; by default computed here.

    Returns
    -------
    AdmissibleSet
        The intervals, T* and a violation measure. The violation of an infeasible profile is the sum
        of (a) the position excess, per joint its largest excess over the samples divided by the joint
        range (by 1 rad or m where the range is unbounded), (b) max(-min λ', 0), and (c) when the set of
        T is empty, the smallest over a few candidate u = 1/T (u → 0, the largest left end and the
        smallest right end of the per-sample bands, 1/T*) of the largest limit excess at that u:
        max(|τ̄| - 1) over joints and samples, and u T* - 1 for the kinematic limits. Each term is
        dimensionless, continuous in the profile, and shrinks to 0 as the profile approaches
        feasibility.
    """
    if t_star is None:
        t_star = kinematic_bound(Q1, Q2, Q3, limits.velocity, limits.acceleration, limits.jerk)
    if band is None:
        band = torque_band(Q1, h, G, effort=limits.effort, coulomb=coulomb, viscous=viscous)
    a, b, c = band.h_bar, band.k_bar, band.g_bar  # (n_pop, n_xi, n_dof), any memory layout

    n_pop = Q.shape[0]
    if np.any(b):
        band_lo, band_hi, hole_lo, hole_hi = _band(a, b, c)
    else:
        # No viscous friction: each band is even in u, its hole sits around u = 0, and on u ≥ 0 it is
        # one interval. Same intersection, a third of the work, no holes to subtract.
        band_lo, band_hi = _even_band(a, c)
        hole_lo = hole_hi = np.empty((n_pop, 0))

    with np.errstate(divide="ignore"):
        u_kinematic = 1.0 / t_star  # T ≥ T*  ⇔  u ≤ 1/T*; inf when T* = 0
    # Reductions over the (sample, joint) axes, not a reshaped copy: the pipeline's arrays are joint-major views.
    u_lo = np.maximum(np.max(band_lo, axis=(1, 2)), 0.0)  # u ≥ 0
    u_hi_band = np.min(band_hi, axis=(1, 2))
    u_hi = np.minimum(u_hi_band, u_kinematic)
    u_start, u_end = _subtract_holes(u_lo, u_hi, hole_lo, hole_hi)
    lower_T, upper_T = _as_durations(u_start, u_end, max_intervals)

    if position_violation is not None:
        position = position_violation
    else:
        if path_range is None:  # the samples' extremes
            path_low, path_high = -_sample_max(-Q), _sample_max(Q)
        else:
            path_low, path_high = path_range
        position = position_violation_of(path_low, path_high, limits.lower, limits.upper)
    slope = np.min(lam1, axis=1) if lam1_min is None else lam1_min
    monotone = np.maximum(-slope - MONOTONE_TOLERANCE, 0.0)
    empty = np.isnan(lower_T[:, 0])
    violation = position + monotone
    if np.any(empty):
        n_bad = np.count_nonzero(empty)
        a_bad, b_bad, c_bad, lo_bad, hi_bad = (x[empty].reshape(n_bad, -1) for x in (a, b, c, band_lo, band_hi))
        if hole_lo.size == 0:  # an even band's left end is its hole's edge: the f = 1 interval starts at ≤ 0
            lo_bad = np.where(np.isfinite(lo_bad), 0.0, lo_bad)
        torque = _empty_set_violation(a_bad, b_bad, c_bad, np.maximum(lo_bad, 0.0), hi_bad, t_star[empty])
        violation[empty] += torque
    # Ranking needs "infeasible" to mean "violation > 0", even where the excess underflows to 0.
    violation = np.where(empty | (violation > 0.0), np.maximum(violation, np.finfo(float).tiny), 0.0)
    infeasible = violation > 0.0
    lower_T[infeasible] = np.nan
    upper_T[infeasible] = np.nan
    return AdmissibleSet(lower=lower_T, upper=upper_T, t_star=t_star, violation=violation)


def limit_usage(
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    qddd: np.ndarray,
    tau: np.ndarray,
    limits: JointLimits,
) -> LimitUsage:
    """Return the largest normalised use of every limit along a time-domain trajectory (method §1).

    Position use is max |q - mid| / half-range for a joint with both limits (1 on a limit, > 1 beyond
    it). A joint with one or no position limit has use 0 while inside, and 1 + its excess (rad or m)
    outside: there is no range to normalise by.

    Parameters
    ----------
    q, qd, qdd, qddd, tau : array, shape (..., n_xi, n_dof)
        Trajectory samples: position, velocity, acceleration, jerk, torque (SI units).
    limits : JointLimits
        ±inf where absent.

    Returns
    -------
    LimitUsage
        Arrays of shape (..., n_dof).
    """
    return LimitUsage(
        position=position_usage(q, limits.lower, limits.upper),
        velocity=rate_usage(qd, limits.velocity),
        acceleration=rate_usage(qdd, limits.acceleration),
        jerk=rate_usage(qddd, limits.jerk),
        effort=rate_usage(tau, limits.effort),
    )


def position_usage(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The position use of each joint along samples q (..., n_xi, n_dof): see `limit_usage`; shape (..., n_dof)."""
    bounded = np.isfinite(lower) & np.isfinite(upper)
    lo, up = np.where(bounded, lower, -1.0), np.where(bounded, upper, 1.0)  # no inf - inf
    mid, half = 0.5 * (lo + up), 0.5 * (up - lo)
    two_sided = np.max(np.abs(q - mid), axis=-2) / half
    excess = np.max(np.maximum(q - upper, lower - q), axis=-2)
    one_sided = np.where(excess > 0.0, 1.0 + excess, 0.0)
    return np.where(bounded, two_sided, one_sided)


def rate_usage(x: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """max |x| / limit over the samples of x (..., n_xi, n_dof), per joint: a velocity, acceleration, jerk or
    torque against its limit (0 where the limit is +inf); shape (..., n_dof)."""
    return np.max(np.abs(x), axis=-2) / limit


def _band(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Solve -1 ≤ a u² + b u + c ≤ 1 over the reals, elementwise (Bendali 2012, table 3.1, §3.3.1.3.2).

    The solution is an interval [lo, hi] minus an open hole (hole_lo, hole_hi). An empty interval is
    (lo, hi) = (+inf, -inf); no hole is (hole_lo, hole_hi) = (+inf, -inf). For a > 0 the interval lies
    between the roots of f = 1 and the hole (where f < -1) between those of f = -1; for a < 0 the
    roles swap; for a = 0 the band is an interval of a line (or all or nothing when b = 0 too).
    """
    # -1 ≤ f ≤ 1 is unchanged when f is multiplied by sign(a), and negation is exact in floating
    # point: so solve the convex case only, with the same roots as the a < 0 case would give, and
    # without selecting between two root sets (a = 0 gives garbage here, patched below).
    flip = np.sign(a)
    a_up, b_up, c_up = np.abs(a), b * flip, c * flip
    lo, hi, disc_in = _roots(a_up, b_up, c_up - 1.0)
    hole_lo, hole_hi, disc_hole = _roots(a_up, b_up, c_up + 1.0)
    outside = disc_in < 0.0  # f never reaches the band
    np.copyto(lo, np.inf, where=outside)  # copyto(where=) is ~3x faster than boolean indexing
    np.copyto(hi, -np.inf, where=outside)
    # A tangent parabola (Δ = 0) has an empty hole: keep the interval whole, do not split it.
    whole = disc_hole <= 0.0
    np.copyto(hole_lo, np.inf, where=whole)
    np.copyto(hole_hi, -np.inf, where=whole)
    flat = a == 0.0
    if np.any(flat):  # h̄ = 0 exactly: a linear (or constant) band, rare enough to patch afterwards
        bf, cf = b[flat], c[flat]
        with np.errstate(divide="ignore", invalid="ignore"):
            r_plus, r_minus = (1.0 - cf) / bf, (-1.0 - cf) / bf  # where f = 1 and f = -1
        constant = bf == 0.0
        inside = np.abs(cf) <= 1.0
        lo[flat] = np.where(constant, np.where(inside, -np.inf, np.inf), np.minimum(r_plus, r_minus))
        hi[flat] = np.where(constant, np.where(inside, np.inf, -np.inf), np.maximum(r_plus, r_minus))
        hole_lo[flat], hole_hi[flat] = np.inf, -np.inf
    return lo, hi, hole_lo, hole_hi


def _even_band(a: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Solve -1 ≤ a u² + c ≤ 1 on u ≥ 0 (no viscous friction: Bendali 2012, table 3.1), elementwise.

    Returns the interval [lo, hi] of u, (+inf, -inf) when empty. With a > 0 (after multiplying by
    sign(a), which changes nothing) the band is |u| ≤ √((1-c)/a) minus the open hole |u| < √(-(1+c)/a)
    where c < -1 (gravity alone beyond the limit, which speed then compensates): on u ≥ 0, lo is the
    hole's edge (or 0) and hi the outer root.
    """
    flip = np.sign(a)
    a_up, c_up = np.abs(a), c * flip
    with np.errstate(divide="ignore", invalid="ignore"):  # nan (no root) and a = 0 are sorted out below
        hi = np.sqrt((1.0 - c_up) / a_up)
        lo = np.sqrt((-1.0 - c_up) / a_up)
    lo = np.fmax(lo, 0.0)  # no hole (c ≥ -1): nan, the band starts at 0
    outside = np.isnan(hi)  # c > 1: f never reaches the band
    np.copyto(lo, np.inf, where=outside)
    np.copyto(hi, -np.inf, where=outside)
    flat = a == 0.0
    if np.any(flat):  # h̄ = 0 exactly: all u or none, as |c| ≤ 1 or not
        inside = np.abs(c[flat]) <= 1.0
        lo[flat] = np.where(inside, 0.0, np.inf)
        hi[flat] = np.where(inside, np.inf, -np.inf)
    return lo, hi


def _roots(a: np.ndarray, b: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Real roots r₋ ≤ r₊ of a u² + b u + d (a ≠ 0) and the discriminant Δ; roots meaningless where Δ < 0.

    Stable quadratic formula: q = -(b + sign(b)√Δ)/2, roots q/a and d/q, so that neither loses digits
    to cancellation.
    """
    disc = b * b - 4.0 * a * d
    q = np.sqrt(np.maximum(disc, 0.0))
    np.copysign(q, b, out=q)
    q += b
    q *= -0.5
    with np.errstate(divide="ignore", invalid="ignore"):
        x1 = q / a
        x2 = d / q
    np.copyto(x2, 0.0, where=q == 0.0)  # q = 0 only with b = 0 and d = 0: a double root at 0
    return np.minimum(x1, x2), np.maximum(x1, x2), disc


def _subtract_holes(
    u_lo: np.ndarray, u_hi: np.ndarray, hole_lo: np.ndarray, hole_hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Return [u_lo, u_hi] minus the union of the open holes, as pieces in ascending u (nan where none).

    u_lo, u_hi have shape (n_pop,), the holes (n_pop, ...), e.g. one per sample and joint. Sorting
    the holes by their left end and taking the running maximum of their right ends gives the gaps
    between merged holes; piece m runs from the running end before hole m to hole m's left end, and
    the last piece to u_hi.
    Returns start and end of shape (n_pop, n_relevant + 1), n_relevant the most holes that meet
    [u_lo, u_hi] in one row.
    """
    # Keep only the holes that meet [u_lo, u_hi], packed to the left (few are relevant, so the sort
    # below is short): a hole starting at or after u_hi would duplicate the last piece.
    n_pop = len(u_lo)
    batch = (slice(None),) + (np.newaxis,) * (hole_lo.ndim - 1)
    relevant = (hole_hi > u_lo[batch]) & (hole_lo < u_hi[batch])
    # Boolean indexing and np.nonzero both run in C order, so the selected holes come grouped by row;
    # a hole's slot is its rank within its row.
    rows = np.nonzero(relevant)[0]
    selected_lo, selected_hi = hole_lo[relevant], hole_hi[relevant]
    counts = np.bincount(rows, minlength=n_pop)
    slot = np.arange(rows.size) - (np.cumsum(counts) - counts)[rows]
    n_holes = int(counts.max()) if rows.size else 0
    packed_lo = np.full((n_pop, n_holes), np.inf)
    packed_hi = np.full((n_pop, n_holes), -np.inf)
    packed_lo[rows, slot] = selected_lo
    packed_hi[rows, slot] = selected_hi
    order = np.argsort(packed_lo, axis=1)
    hole_lo = np.take_along_axis(packed_lo, order, axis=1)
    hole_hi = np.take_along_axis(packed_hi, order, axis=1)
    reached = np.maximum(np.maximum.accumulate(hole_hi, axis=1), u_lo[:, np.newaxis])
    start = np.concatenate([u_lo[:, np.newaxis], reached], axis=1)
    end = np.concatenate([hole_lo, u_hi[:, np.newaxis]], axis=1)
    is_piece = np.concatenate([np.isfinite(hole_lo), np.ones((n_pop, 1), dtype=bool)], axis=1)
    # end > 0: T must be finite, so a piece reduced to u = 0 is no duration at all.
    valid = is_piece & (start <= end) & (end > 0.0)
    return np.where(valid, start, np.nan), np.where(valid, end, np.nan)


def _as_durations(u_start: np.ndarray, u_end: np.ndarray, max_intervals: int) -> tuple[np.ndarray, np.ndarray]:
    """Turn pieces of u (ascending, nan-padded) into at most max_intervals intervals of T = 1/u, ascending.

    The pieces of largest u (lowest T) are kept. u = 0 maps to T = +inf.
    """
    n_pop = u_start.shape[0]
    start, end = u_start[:, ::-1], u_end[:, ::-1]  # descending u = ascending T
    valid = ~np.isnan(start)
    slot = np.cumsum(valid, axis=1) - 1
    keep = valid & (slot < max_intervals)
    rows = np.broadcast_to(np.arange(n_pop)[:, np.newaxis], keep.shape)[keep]
    lower = np.full((n_pop, max_intervals), np.nan)
    upper = np.full((n_pop, max_intervals), np.nan)
    with np.errstate(divide="ignore"):
        lower[rows, slot[keep]] = 1.0 / end[keep]
        upper[rows, slot[keep]] = 1.0 / start[keep]
    return lower, upper


def position_violation_of(low: np.ndarray, high: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Sum over joints of the path's position excess (range [low, high], shape (n_pop, n_dof)) over the
    limits, divided by the joint range; shape (n_pop,). Joints with an unbounded range are divided by 1 (rad or m).
    An excess below POSITION_TOLERANCE is rounding (a path that ends on its limit), not a violation.
    """
    span = upper - lower
    scale = np.where(np.isfinite(span), span, 1.0)
    excess = np.maximum(high - upper, lower - low) - POSITION_TOLERANCE
    return np.sum(np.maximum(excess, 0.0) / scale, axis=-1)


def _empty_set_violation(
    a: np.ndarray, b: np.ndarray, c: np.ndarray, band_lo: np.ndarray, band_hi: np.ndarray, t_star: np.ndarray
) -> np.ndarray:
    """For profiles whose set of T is empty, the smallest over candidate u of the largest limit excess.

    a, b, c, band_lo, band_hi: shape (n_bad, n_xi * n_dof), the band coefficients and each band's
    interval of u; t_star: T*, shape (n_bad,). Candidates: u = 0 (T → ∞, where only gravity and
    Coulomb friction remain), the largest finite left end and the smallest finite right end of the
    bands (where the intersection failed), and 1/T*.
    """
    with np.errstate(divide="ignore"):
        candidates = np.stack(
            [
                np.zeros(len(t_star)),
                np.max(np.where(np.isfinite(band_lo), band_lo, 0.0), axis=1),
                np.min(np.where(np.isfinite(band_hi), band_hi, np.inf), axis=1),
                1.0 / t_star,
            ],
            axis=1,
        )
    candidates = np.where(np.isfinite(candidates) & (candidates >= 0.0), candidates, 0.0)
    u = candidates[:, :, np.newaxis]  # (n_bad, n_candidates, 1)
    tau_bar = (a[:, np.newaxis] * u + b[:, np.newaxis]) * u + c[:, np.newaxis]
    torque_excess = np.max(np.abs(tau_bar), axis=2) - 1.0
    kinematic_excess = candidates * t_star[:, np.newaxis] - 1.0
    excess = np.maximum(np.maximum(torque_excess, kinematic_excess), 0.0)
    return np.min(excess, axis=1)
