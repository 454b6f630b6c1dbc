"""The criterion and its exact best T, against J evaluated directly from time-domain torques.

The dynamics is a closed-form two-link planar arm (tests/data/arm2r.py), independent of trajplan's.
"""

from __future__ import annotations

import numpy as np
import pytest
from data.arm2r import GOAL, GRAVITY, START, coriolis, gravity, mass_matrix
from scipy.optimize import brentq, minimize_scalar

from trajplan.method.admissible import AdmissibleSet, JointLimits, admissible_durations, limit_usage, torque_band
from trajplan.method.criterion import (
    CriterionCoefficients,
    best_duration,
    criterion_coefficients,
    criterion_value,
    unconstrained_minimiser_eq317,
)
from trajplan.method.profile import Derivatives, profile_derivatives, quadrature_weights, time_scale, xi_grid

INF2 = np.full(2, np.inf)
N_XI = 41


class Case:
    """A population of random profiles on the arm, with its limits, dynamics terms and criterion pieces."""

    def __init__(self, seed: int, n_pop: int, *, g: float, effort, viscous=(0.0, 0.0), coulomb=(0.0, 0.0), **kin):
        rng = np.random.default_rng(seed)
        self.xi, self.weights = xi_grid(N_XI), quadrature_weights(N_XI)
        path = np.linspace(START, GOAL, 5) + rng.normal(0.0, 0.3, (n_pop, 5, 2))
        path[:, 0], path[:, -1] = START, GOAL
        inner = np.sort(np.linspace(0.25, 0.75, 3) + rng.uniform(-0.1, 0.1, (n_pop, 3)), axis=1)
        motion = np.concatenate([np.zeros((n_pop, 1)), inner, np.ones((n_pop, 1))], axis=1)
        self.Q, self.lam = profile_derivatives(path, motion, self.xi, ends="velocity")
        self.g = g
        self.effort, self.viscous, self.coulomb = (np.asarray(x, dtype=float) for x in (effort, viscous, coulomb))
        self.kin = {k: np.asarray(kin.get(k, INF2), dtype=float) for k in ("velocity", "acceleration", "jerk")}
        self.limits = JointLimits(lower=-INF2, upper=INF2, effort=self.effort, **self.kin)
        Q = self.Q
        h = np.einsum("...ij,...j->...i", mass_matrix(Q.value), Q.second) + coriolis(Q.value, Q.first)
        G = gravity(Q.value, g)
        self.admissible: AdmissibleSet = admissible_durations(
            Q.value, Q.first, Q.second, Q.third, self.lam.first, h, G,
            limits=self.limits, coulomb=self.coulomb, viscous=self.viscous,
        )  # fmt: skip
        band = torque_band(Q.first, h, G, effort=self.effort, coulomb=self.coulomb, viscous=self.viscous)
        v = self.kin["velocity"]
        Q1_bar = Q.first / v if np.all(np.isfinite(v)) else None
        self.coefficients = criterion_coefficients(band.h_bar, band.k_bar, band.g_bar, Q1_bar, self.weights)

    def torque(self, p: int, T):
        """τ from the time-domain state q̇ = Q'/T, q̈ = Q''/T²; T may be complex (complex-step derivative)."""
        Q = self.Q
        qd, qdd = Q.first[p] / T, Q.second[p] / T**2
        inertial = np.einsum("...ij,...j->...i", mass_matrix(Q.value[p]), qdd)
        friction = self.viscous * qd + self.coulomb * np.sign(Q.first[p])  # sign(q̇) = sign(Q'), T > 0
        return inertial + coriolis(Q.value[p], qd) + gravity(Q.value[p], self.g) + friction

    def direct_criterion(self, p: int, T, alpha: float, beta: float):
        """J = ∫₀ᵀ [α + (1-α)(β Σ(τ/τmax)² + (1-β) Σ(τq̇/(τmax v))²)] dt with t = ξT, same quadrature."""
        tau_bar = self.torque(p, T) / self.effort
        power = 0.0
        if beta < 1.0:
            power = np.sum((tau_bar * (self.Q.first[p] / T) / self.kin["velocity"]) ** 2, axis=-1)
        integrand = alpha + (1.0 - alpha) * (beta * np.sum(tau_bar**2, axis=-1) + (1.0 - beta) * power)
        return T * (self.weights @ integrand)


def brute_force_best(case: Case, p: int, alpha: float, beta: float, T_cap: float = 50.0) -> tuple[float, float]:
    """Minimise the direct J over each admissible interval: a fine grid, then a bounded Brent search, then,
    for an interior minimum, the root of the complex-step derivative dJ/dT (exact to rounding)."""
    best = (np.inf, np.nan)
    A = case.admissible
    for lo, hi in zip(A.lower[p], A.upper[p], strict=True):
        if np.isnan(lo):
            continue
        hi_c = min(hi, T_cap)
        grid = np.linspace(lo, hi_c, 401)  # a bracket for Brent; J(T) is smooth with few stationary points
        J = np.array([case.direct_criterion(p, T, alpha, beta) for T in grid])
        j = int(np.argmin(J))
        a, b = grid[max(j - 1, 0)], grid[min(j + 1, len(grid) - 1)]
        res = minimize_scalar(
            lambda T: case.direct_criterion(p, T, alpha, beta),
            bounds=(a, b),
            method="bounded",
            options={"xatol": 1e-12},
        )

        def slope(T: float, step: float = 1e-30) -> float:
            return case.direct_criterion(p, T + 1j * step, alpha, beta).imag / step

        # An interior minimum in the bracket: the root of the exact (complex-step) dJ/dT.
        interior = slope(a) < 0.0 < slope(b)
        T_min = brentq(slope, a, b, xtol=1e-15, rtol=4 * np.finfo(float).eps) if interior else res.x
        candidates = [(J[j], grid[j]), (case.direct_criterion(p, T_min, alpha, beta), T_min)]
        value, T = min(candidates)
        if value < best[0]:
            best = (value, T)
    return best[1], best[0]


@pytest.mark.parametrize(
    ("alpha", "beta", "options"),
    [
        (0.5, 1.0, dict(g=GRAVITY, effort=[40.0, 12.0])),
        (0.25, 1.0, dict(g=GRAVITY, effort=[40.0, 12.0], velocity=[3.0, 3.0], acceleration=[20.0, 20.0])),
        (0.3, 0.5, dict(g=GRAVITY, effort=[40.0, 12.0], viscous=[6.0, 3.0], coulomb=[1.5, 0.8], velocity=[6.0, 8.0])),
        (0.1, 0.2, dict(g=0.0, effort=[8.0, 3.0], viscous=[4.0, 2.0], coulomb=[0.5, 0.3], velocity=[4.0, 4.0])),
        (1.0, 1.0, dict(g=GRAVITY, effort=[40.0, 12.0], jerk=[300.0, 400.0])),
    ],
)
def test_best_duration_matches_brute_force(alpha: float, beta: float, options: dict) -> None:
    case = Case(2012, 6, **options)
    best = best_duration(case.coefficients, case.admissible, alpha, beta)
    feasible = case.admissible.feasible
    assert feasible.sum() >= 3
    for p in np.flatnonzero(feasible):
        T_bf, J_bf = brute_force_best(case, p, alpha, beta)
        # Both are exact to rounding: roots polished by Newton vs the root of an exact (complex-step)
        # derivative, or the same interval end. 1e-9 catches any wrong coefficient or missed root.
        assert best.duration[p] == pytest.approx(T_bf, rel=1e-9, abs=0)
        assert best.value[p] == pytest.approx(J_bf, rel=1e-9, abs=0)
    assert np.all(np.isnan(best.duration[~feasible])) and np.all(np.isinf(best.value[~feasible]))


def test_criterion_value_is_the_direct_integral() -> None:
    case = Case(3, 4, g=GRAVITY, effort=[40.0, 12.0], viscous=[6.0, 3.0], coulomb=[1.5, 0.8], velocity=[6.0, 8.0])
    T = np.array([[0.4, 1.3, 7.0]] * 4)
    for alpha, beta in [(0.0, 1.0), (0.3, 0.5), (0.7, 0.0)]:
        got = criterion_value(case.coefficients, T, alpha, beta)
        expected = np.array([[case.direct_criterion(p, t, alpha, beta) for t in T[p]] for p in range(4)])
        # Same quadrature, polynomial vs direct evaluation: rounding of sums of ~1e2 terms.
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=0)


def test_eq_317_is_the_optimum_or_the_nearest_end() -> None:
    # β = 1, no friction: J = (1-α)(cT + E₁/T + E₂/T³) has one stationary point on T > 0 (c T⁴ - E₁T² -
    # 3E₂ = 0 has one positive root in T²), the thesis's closed form T_m; so the best T over one
    # interval is T_m clipped to it (eq. 3.18, cases a, b, c).
    case = Case(17, 8, g=GRAVITY, effort=[400.0, 120.0])
    A = case.admissible
    assert np.all(A.n_intervals == 1)
    n_inside = 0
    for alpha in (0.02, 0.05, 0.5, 0.9):
        best = best_duration(case.coefficients, A, alpha, 1.0)
        T_m = unconstrained_minimiser_eq317(case.coefficients, alpha)
        n_inside += np.count_nonzero((T_m > A.lower[:, 0]) & (T_m < A.upper[:, 0]))
        # Eigenvalues + Newton vs the closed form: both to rounding.
        np.testing.assert_allclose(best.duration, np.clip(T_m, A.lower[:, 0], A.upper[:, 0]), rtol=1e-12, atol=0)
    assert n_inside >= 8


def test_gravity_free_interior_optimum_has_criterion_over_duration_four_thirds_alpha() -> None:
    # Without gravity or friction J = αT + (1-α)E₂/T³, so dJ/dT = 0 gives (1-α)E₂/T⁴ = α/3 and
    # J/T = α + α/3 = 4α/3 at the optimum.
    case = Case(21, 8, g=0.0, effort=[400.0, 120.0])
    for alpha in (0.01, 0.05):
        best = best_duration(case.coefficients, case.admissible, alpha, 1.0)
        interior = best.duration > case.admissible.lower[:, 0] * (1 + 1e-9)
        assert interior.sum() >= 4
        np.testing.assert_allclose(best.value[interior] / best.duration[interior], 4 * alpha / 3, rtol=1e-12, atol=0)


def test_a_binding_limit_is_met_with_equality_and_none_exceeded() -> None:
    case = Case(
        8, 6, g=GRAVITY, effort=[40.0, 12.0], velocity=[5.0, 6.0], acceleration=[30.0, 30.0], jerk=[300.0, 400.0]
    )
    n_at_bound = n_interior = 0
    for alpha in (1.0, 0.2, 0.002):
        best = best_duration(case.coefficients, case.admissible, alpha, 1.0)
        for p in np.flatnonzero(case.admissible.feasible):
            T = best.duration[p]
            run = time_scale(Derivatives(*(d[p] for d in (case.Q.value, case.Q.first, case.Q.second, case.Q.third))), T)
            usage = limit_usage(
                run.q, run.qd, run.qdd, run.qddd, case.torque(p, T), case.limits
            )  # fmt: skip
            worst = max(np.max(getattr(usage, kind)) for kind in ("velocity", "acceleration", "jerk", "effort"))
            at_bound = (
                np.isclose(T, case.admissible.lower[p], rtol=1e-14).any()
                or np.isclose(T, case.admissible.upper[p], rtol=1e-14).any()
            )
            if alpha == 1.0:
                assert case.admissible.lower[p, 0] == T  # minimum time: the smallest admissible T, exactly
            if at_bound:
                # The binding limit is met with equality (to the rounding of the roots), none exceeded.
                assert worst == pytest.approx(1.0, rel=0, abs=1e-9)
                n_at_bound += 1
            else:
                assert worst < 1.0
                n_interior += 1
            assert worst <= 1.0 + 1e-9
    assert n_at_bound >= 3 and n_interior >= 1


def test_unbounded_decreasing_criterion_goes_to_infinite_duration() -> None:
    # α = 0, no gravity, no Coulomb: J = T·S(1/T) = s₂/T + s₃/T² + s₄/T³ decreases to 0 as T → ∞.
    case = Case(5, 4, g=0.0, effort=[40.0, 12.0], viscous=[2.0, 1.0])
    assert np.all(np.isinf(case.admissible.upper[:, 0]) | np.isinf(np.nanmax(case.admissible.upper, axis=1)))
    best = best_duration(case.coefficients, case.admissible, 0.0, 1.0)
    assert np.all(np.isinf(best.duration)) and np.all(best.value == 0.0)


def test_infeasible_profiles_get_nan_duration_and_infinite_value() -> None:
    case = Case(7, 5, g=GRAVITY, effort=[5.0, 2.0])  # gravity alone exceeds τmax
    assert not np.any(case.admissible.feasible)
    best = best_duration(case.coefficients, case.admissible, 0.5, 1.0)
    assert np.all(np.isnan(best.duration)) and np.all(np.isinf(best.value))


def test_power_term_needs_every_velocity_limit() -> None:
    case = Case(9, 3, g=GRAVITY, effort=[40.0, 12.0])  # no velocity limits: W undefined
    assert np.all(np.isnan(case.coefficients.w))
    best_duration(case.coefficients, case.admissible, 0.5, 1.0)  # β = 1 does not need W
    with pytest.raises(ValueError, match="beta"):
        best_duration(case.coefficients, case.admissible, 0.5, 0.5)
    with pytest.raises(ValueError, match="beta"):
        criterion_value(case.coefficients, np.ones(3), 0.5, 0.5)


def test_population_result_equals_one_profile_at_a_time() -> None:
    # Grouping by polynomial degree must not mix individuals: compare with a loop over single rows.
    case = Case(13, 10, g=GRAVITY, effort=[40.0, 12.0], viscous=[6.0, 3.0], velocity=[6.0, 8.0])
    s, w = case.coefficients.s.copy(), case.coefficients.w.copy()
    s[::3, 1:4:2] = 0.0  # some rows without the odd (friction) terms: lower degree for β = 1
    mixed = CriterionCoefficients(s=s, w=w)
    A = case.admissible
    for alpha, beta in [(0.4, 1.0), (0.4, 0.6)]:
        batch = best_duration(mixed, A, alpha, beta)
        for p in range(10):
            one = best_duration(
                CriterionCoefficients(s=s[p : p + 1], w=w[p : p + 1]),
                AdmissibleSet(lower=A.lower[p : p + 1], upper=A.upper[p : p + 1], t_star=A.t_star[p : p + 1],
                              violation=A.violation[p : p + 1]),
                alpha,
                beta,
            )  # fmt: skip
            # Same arithmetic on the same row: bit-identical except LAPACK's batched vs single path.
            np.testing.assert_allclose(batch.duration[p], one.duration[0], rtol=1e-14, atol=0)
            np.testing.assert_allclose(batch.value[p], one.value[0], rtol=1e-14, atol=0)
