"""Splines, chain rule, grid and quadrature of the profile, against scipy per individual and finite differences;
the spline families at rest (README, ends), the knot crossings and the motion times, against brute force."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq

from trajplan.method.profile import (
    Derivatives,
    breakpoint_jerk,
    compose,
    family_basis,
    knot_crossing_samples,
    motion_derivatives,
    motion_slope_minimum,
    motion_times,
    path_derivatives,
    path_range,
    profile_derivatives,
    quadrature_weights,
    resample_spline,
    rest_spline,
    spline_profile_derivatives,
    spline_range,
    time_scale,
    xi_grid,
)
from trajplan.terms import ENDS


def random_population(rng: np.random.Generator, n_pop: int = 7, n_knots: int = 6, n_motion: int = 5, n_dof: int = 3):
    path = rng.uniform(-2.0, 2.0, size=(n_pop, n_knots, n_dof))
    inner = np.sort(rng.uniform(size=(n_pop, n_motion - 2)), axis=1)
    motion = np.concatenate([np.zeros((n_pop, 1)), inner, np.ones((n_pop, 1))], axis=1)
    return path, motion


def as_list(d: Derivatives) -> list[np.ndarray]:
    return [d.value, d.first, d.second, d.third]


@pytest.mark.parametrize("n_xi", [0, 1, 2, 4, 100, 3.0])
def test_grid_rejects_sizes_simpson_cannot_use(n_xi) -> None:
    with pytest.raises(ValueError, match="n_xi: expected an odd integer >= 3"):
        xi_grid(n_xi)
    with pytest.raises(ValueError, match="n_xi"):
        quadrature_weights(n_xi)


def test_simpson_weights_integrate_cubics_exactly() -> None:
    xi = xi_grid(11)
    w = quadrature_weights(11)
    np.testing.assert_array_equal(xi, np.linspace(0.0, 1.0, 11))
    # Simpson is exact for cubics: ∫₀¹ ξᵏ dξ = 1/(k+1); only rounding remains.
    for k in range(4):
        assert w @ xi**k == pytest.approx(1.0 / (k + 1), rel=1e-14, abs=0)
    # And O(Δξ⁴) for smooth functions: ∫₀¹ cos(3ξ) dξ = sin(3)/3, error bound Δξ⁴ max|f⁗|/180 = 81e-4/180.
    assert abs(w @ np.cos(3 * xi) - np.sin(3.0) / 3.0) < 81e-4 / 180


def test_path_matches_scipy_per_individual_including_extrapolation() -> None:
    rng = np.random.default_rng(1)
    path, _ = random_population(rng)
    lam = rng.uniform(-0.2, 1.2, size=(7, 33))  # a non-monotone motion overshoots [0, 1]
    lam[:, :3] = [0.0, 1.0, 0.4]  # ends and an interior knot (λ_k = k/5) exactly
    got = as_list(path_derivatives(path, lam))
    knots = np.linspace(0.0, 1.0, 6)
    for p in range(7):  # loop version: one scipy spline per individual
        spline = CubicSpline(knots, path[p], bc_type="natural")
        for nu in range(4):
            # Same piecewise polynomial, evaluated through a different contraction order: rounding
            # of values up to ~|P'''| ≈ 1e3, so 1e-11 absolute.
            np.testing.assert_allclose(got[nu][p], spline(lam[p], nu), rtol=0, atol=1e-11)


def test_path_interpolates_and_is_natural_and_c2() -> None:
    rng = np.random.default_rng(2)
    path, _ = random_population(rng)
    knots = np.linspace(0.0, 1.0, 6)
    at_knots = path_derivatives(path, np.broadcast_to(knots, (7, 6)).copy())
    np.testing.assert_allclose(at_knots.value, path, rtol=0, atol=1e-13)  # interpolation, to rounding
    np.testing.assert_allclose(at_knots.second[:, [0, -1]], 0.0, rtol=0, atol=1e-11)  # natural ends
    eps = 1e-9  # either side of the interior knots: P, P', P'' continuous, jumps O(eps · |P'''|)
    left = path_derivatives(path, np.broadcast_to(knots[1:-1] - eps, (7, 4)).copy())
    right = path_derivatives(path, np.broadcast_to(knots[1:-1] + eps, (7, 4)).copy())
    for a, b in zip(as_list(left)[:3], as_list(right)[:3], strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-5)
    # The third derivative does jump (it is piecewise constant): a C² spline, not C³.
    assert np.max(np.abs(left.third - right.third)) > 1.0


def test_motion_matches_scipy_and_is_clamped() -> None:
    rng = np.random.default_rng(3)
    _, motion = random_population(rng)
    xi = xi_grid(41)
    got = as_list(motion_derivatives(motion, xi, ends="velocity"))
    knots = np.linspace(0.0, 1.0, 5)
    for p in range(7):
        spline = CubicSpline(knots, motion[p], bc_type="clamped")
        for nu in range(4):
            np.testing.assert_allclose(got[nu][p], spline(xi, nu), rtol=0, atol=1e-11)  # rounding
    # λ(0) = 0, λ(1) = 1 and λ'(0) = λ'(1) = 0 hold exactly (so sign(Q') = 0 at rest).
    assert np.all(got[0][:, 0] == 0.0) and np.all(np.abs(got[0][:, -1] - 1.0) <= 1e-15)
    assert np.all(got[1][:, [0, -1]] == 0.0)
    # Interpolation at the knots ξ_k = k/4 (samples 0, 10, 20, 30, 40 of the grid).
    np.testing.assert_allclose(got[0][:, ::10], motion, rtol=0, atol=1e-14)


def test_derivatives_match_finite_differences() -> None:
    rng = np.random.default_rng(4)
    path, motion = random_population(rng)
    xi = rng.uniform(0.01, 0.99, size=40)
    step = 1e-6
    Q, lam = profile_derivatives(path, motion, xi, ends="velocity")
    plus, lam_plus = profile_derivatives(path, motion, xi + step, ends="velocity")
    minus, lam_minus = profile_derivatives(path, motion, xi - step, ends="velocity")
    scale = [max(1.0, np.abs(d).max()) for d in as_list(Q)]
    # Central differences: truncation ~ step²·|Q^(k+3)| and rounding ~ eps·|Q^(k)|/step, both far
    # below 1e-7 of the scale. Q, Q' and Q'' are continuous (C²), so these hold at every sample.
    np.testing.assert_allclose((plus.value - minus.value) / (2 * step), Q.first, rtol=0, atol=1e-7 * scale[1])
    np.testing.assert_allclose((plus.first - minus.first) / (2 * step), Q.second, rtol=0, atol=1e-7 * scale[2])
    # Q''' jumps where ξ crosses a motion knot or λ(ξ) a path knot: compare elsewhere.
    path_knots, motion_knots = np.linspace(0.0, 1.0, 6), np.linspace(0.0, 1.0, 5)
    lo, hi = np.minimum(lam_minus.value, lam_plus.value), np.maximum(lam_minus.value, lam_plus.value)
    crosses = np.any((lo[..., None] <= path_knots) & (path_knots <= hi[..., None]), axis=-1)
    crosses |= np.any(np.abs(xi[:, None] - motion_knots) <= step, axis=-1)
    smooth = ~crosses
    assert smooth.sum() > 200
    fd3 = (plus.second - minus.second) / (2 * step)
    np.testing.assert_allclose(fd3[smooth], Q.third[smooth], rtol=0, atol=1e-7 * scale[3])


def test_chain_rule_against_finite_differences_of_a_smooth_composition() -> None:
    # A smooth (C^∞) path and motion so that third derivatives can be checked everywhere.
    xi = np.linspace(0.0, 1.0, 21)
    step = 1e-4

    def lam_of(x):
        return Derivatives(x**2 * (3 - 2 * x), 6 * x - 6 * x**2, 6 - 12 * x, np.full_like(x, -12.0))

    def path_of(lam):
        lam = lam[..., np.newaxis]
        w = np.array([1.0, 2.5])
        return Derivatives(np.sin(w * lam), w * np.cos(w * lam), -(w**2) * np.sin(w * lam), -(w**3) * np.cos(w * lam))

    Q = compose(path_of(lam_of(xi).value), lam_of(xi))
    values = [path_of(lam_of(xi + j * step).value).value for j in (-2, -1, 1, 2)]
    m2, m1, p1, p2 = values
    fd1 = (p1 - m1) / (2 * step)
    fd2 = (p1 - 2 * Q.value + m1) / step**2
    fd3 = (p2 - 2 * p1 + 2 * m1 - m2) / (2 * step**3)
    # Truncation O(step²) times the next derivatives (|·| < 100): 1e-6; rounding eps/step² ≈ 2e-8 and
    # eps/step³ ≈ 2e-4 for the third difference.
    np.testing.assert_allclose(fd1, Q.first, rtol=0, atol=1e-6)
    np.testing.assert_allclose(fd2, Q.second, rtol=0, atol=1e-5)
    np.testing.assert_allclose(fd3, Q.third, rtol=0, atol=2e-3)


def test_time_scale_divides_by_powers_of_the_duration() -> None:
    rng = np.random.default_rng(6)
    path, motion = random_population(rng, n_pop=3)
    xi = xi_grid(9)
    Q, _ = profile_derivatives(path, motion, xi, ends="velocity")
    T = np.array([0.5, 2.0, 4.0])
    run = time_scale(Q, T)
    np.testing.assert_array_equal(run.t, xi * T[:, np.newaxis])
    np.testing.assert_array_equal(run.q, Q.value)
    # Multiplication by exact powers of two: bit-exact.
    np.testing.assert_array_equal(run.qd, Q.first / T[:, None, None])
    np.testing.assert_array_equal(run.qdd, Q.second / T[:, None, None] ** 2)
    np.testing.assert_array_equal(run.qddd, Q.third / T[:, None, None] ** 3)
    t, *_ = time_scale(Derivatives(*(a[0] for a in as_list(Q))), 2.0)  # one profile, scalar T
    np.testing.assert_array_equal(t, 2.0 * xi)


def test_path_range_is_the_exact_extreme_of_each_joints_spline() -> None:
    rng = np.random.default_rng(31)
    ordinates = rng.uniform(-2.0, 2.0, size=(6, 7, 3))
    low, high = path_range(ordinates)
    lam = np.linspace(0.0, 1.0, 600_001)  # brute force: spacing h = 1.7e-6
    for p in range(6):
        values = CubicSpline(np.linspace(0, 1, 7), ordinates[p], bc_type="natural")(lam)
        # A grid misses an interior extreme by at most |P''|·h²/8 (< 1e-9 for |P''| < 2000, and these
        # ordinates give a few hundred); the exact one is never inside the grid's range.
        np.testing.assert_allclose(low[p], values.min(axis=0), rtol=0, atol=1e-9)
        np.testing.assert_allclose(high[p], values.max(axis=0), rtol=0, atol=1e-9)
        assert np.all(low[p] <= values.min(axis=0) + 1e-14) and np.all(high[p] >= values.max(axis=0) - 1e-14)  # ulps
    # a straight line's range is its ends, exactly
    line = np.linspace([0.0, 1.0], [2.0, -1.0], 5)[None]
    np.testing.assert_array_equal(np.concatenate(path_range(line)), [[0.0, -1.0], [2.0, 1.0]])


def test_motion_slope_minimum_is_the_exact_smallest_slope() -> None:
    rng = np.random.default_rng(32)
    ordinates = np.sort(rng.uniform(-0.2, 1.2, size=(8, 6)), axis=1)
    ordinates[:, 0], ordinates[:, -1] = 0.0, 1.0
    minimum = motion_slope_minimum(ordinates, ends="velocity")
    xi = np.linspace(0.0, 1.0, 600_001)
    for p in range(8):
        slope = CubicSpline(np.linspace(0, 1, 6), ordinates[p], bc_type="clamped")(xi, 1)
        np.testing.assert_allclose(minimum[p], slope.min(), rtol=0, atol=1e-9)
        assert minimum[p] <= slope.min() + 1e-14  # ulps
    assert np.any(minimum < -1e-3)  # overshooting profiles are in the sample


def test_breakpoint_jerk_gives_both_one_sided_values_at_every_knot() -> None:
    from scipy.optimize import brentq

    rng = np.random.default_rng(33)
    n_pop, n_knots, n_motion = 4, 6, 5
    path = rng.uniform(-1.0, 1.0, size=(n_pop, n_knots, 2))
    motion = np.linspace(0.0, 1.0, n_motion) + rng.uniform(-0.05, 0.05, size=(n_pop, n_motion))
    motion[:, 0], motion[:, -1] = 0.0, 1.0
    assert np.all(
        motion_slope_minimum(motion, ends="velocity") >= -1e-12
    )  # monotone (to rounding): one crossing per level
    jerk = breakpoint_jerk(path, motion, ends="velocity")
    assert jerk.shape == (n_pop, 2 * (n_motion - 2) + 2 * (n_knots - 2), 2)
    eps = 1e-9  # one-sided values by evaluation just beside the breakpoint: Q⁽⁴⁾·eps ≪ the tolerance
    for p in range(n_pop):
        lam = CubicSpline(np.linspace(0, 1, n_motion), motion[p], bc_type="clamped")
        at = [k / (n_motion - 1) for k in range(1, n_motion - 1)]
        at += [brentq(lambda x, lv=k / (n_knots - 1), f=lam: f(x) - lv, 0, 1) for k in range(1, n_knots - 1)]
        left = np.array(at) - eps
        right = np.array(at) + eps
        Q, _ = profile_derivatives(path[p : p + 1], motion[p : p + 1], np.concatenate([left, right]), ends="velocity")
        expected_left, expected_right = Q.third[0, : len(at)], Q.third[0, len(at) :]
        n_m = n_motion - 2
        got = jerk[p]
        scale = np.abs(Q.third).max()
        np.testing.assert_allclose(got[:n_m], expected_left[:n_m], rtol=0, atol=1e-5 * scale)
        np.testing.assert_allclose(got[n_m : 2 * n_m], expected_right[:n_m], rtol=0, atol=1e-5 * scale)
        np.testing.assert_allclose(got[2 * n_m : 2 * n_m + n_knots - 2], expected_left[n_m:], rtol=0, atol=1e-5 * scale)
        np.testing.assert_allclose(got[2 * n_m + n_knots - 2 :], expected_right[n_m:], rtol=0, atol=1e-5 * scale)
        # and the two sides differ: these are real jumps a single sample cannot see both of
        assert np.all(np.abs(got[:n_m] - got[n_m : 2 * n_m]) > 1e-3 * scale)


# --------------------------------------------------------------------------- knot crossings, against a root find


def _profiles(rng: np.random.Generator, n_pop: int, n_path: int, n_motion: int) -> tuple[np.ndarray, np.ndarray]:
    """Random paths, and motions near the rest-to-rest cubic λ = 3ξ² − 2ξ³ (monotone, checked below)."""
    start, goal = np.array([0.0, 0.5, -1.0]), np.array([1.2, -0.6, 0.4])
    path = np.linspace(start, goal, n_path) + rng.normal(0.0, 0.3, (n_pop, n_path, 3))
    path[:, 0], path[:, -1] = start, goal
    xi_k = np.linspace(0.0, 1.0, n_motion)
    motion = 3 * xi_k**2 - 2 * xi_k**3 + rng.uniform(-0.03, 0.03, (n_pop, n_motion))
    motion[:, 0], motion[:, -1] = 0.0, 1.0
    return path, motion


def test_knot_crossings_match_a_brute_force_root_find() -> None:
    rng = np.random.default_rng(2012)
    n_pop, n_path, n_motion = 6, 6, 5
    path, motion = _profiles(rng, n_pop, n_path, n_motion)
    fine = np.linspace(0.0, 1.0, 4001)
    assert np.all(
        motion_derivatives(motion, fine, ends="velocity").first[:, 1:-1] > 0
    )  # monotone: one crossing per knot
    got = knot_crossing_samples(path, motion, ends="velocity")
    assert got.value.shape == (n_pop, n_path - 2, 3)
    for p in range(n_pop):

        def lam(xi: float, p: int = p) -> float:
            return float(motion_derivatives(motion[p : p + 1], np.array([xi]), ends="velocity").value[0, 0])

        for k in range(1, n_path - 1):
            level = k / (n_path - 1)
            # Brent's method to the last bit of ξ, independent of the solver's own root polishing.
            xi_k = brentq(lambda x, level=level: lam(x) - level, 0.0, 1.0, xtol=1e-15, rtol=4 * np.finfo(float).eps)
            Q, _ = profile_derivatives(path[p : p + 1], motion[p : p + 1], np.array([xi_k]), ends="velocity")
            # Q, Q', Q'' are continuous across the knot: equal up to the rounding of ξ_k (|Q'''| ≲ 100, δξ ~ 1e-16).
            for name in ("value", "first", "second"):
                np.testing.assert_allclose(
                    getattr(got, name)[p, k - 1], getattr(Q, name)[0, 0], rtol=0, atol=1e-10, err_msg=name
                )
            # Q''' jumps there; the crossing sample holds its left-hand value: the limit from below the knot.
            below, _ = profile_derivatives(path[p : p + 1], motion[p : p + 1], np.array([xi_k - 1e-7]), ends="velocity")
            scale = np.max(np.abs(below.third))
            np.testing.assert_allclose(got.third[p, k - 1], below.third[0, 0], rtol=0, atol=1e-4 * scale)


# -------------------------------------------------------------------- the spline families at rest (README, ends)


FINE = np.linspace(0.0, 1.0, 200_001)  # brute-force grid: Δξ = 5e-6


@pytest.mark.parametrize("n_knots", [2, 3, 5, 9, 17])
def test_acceleration_family_interpolates_and_rests_with_zero_acceleration(n_knots: int) -> None:
    family = rest_spline(n_knots, "acceleration")
    knots = np.linspace(0.0, 1.0, n_knots)
    basis = family_basis(family, knots)
    np.testing.assert_allclose(basis[0], np.eye(n_knots), rtol=0, atol=1e-13)  # cardinal: through the knots
    ends = family_basis(family, np.array([0.0, 1.0]))
    assert np.max(np.abs(ends[1])) <= 1e-12 and np.max(np.abs(ends[2])) <= 1e-11  # S' = S'' = 0 at both ends
    # C²: value, slope and curvature of the piece on the left equal those of the piece on the right at every break
    c, widths = family.coefficients, family.widths
    for g in range(widths.size - 1):
        s = widths[g]
        left = [((c[0, g] * s + c[1, g]) * s + c[2, g]) * s + c[3, g], (3 * c[0, g] * s + 2 * c[1, g]) * s + c[2, g]]
        left.append(6 * c[0, g] * s + 2 * c[1, g])
        right = [c[3, g + 1], c[2, g + 1], 2 * c[1, g + 1]]
        np.testing.assert_allclose(left, right, rtol=0, atol=1e-9 * max(1.0, np.abs(c).max()))


def test_velocity_family_is_scipys_clamped_spline() -> None:
    y = np.random.default_rng(0).normal(size=(7, 2))
    reference = CubicSpline(np.linspace(0.0, 1.0, 7), y, bc_type="clamped")
    xi = np.linspace(0.0, 1.0, 1001)
    Q = spline_profile_derivatives(y[None], xi, "velocity")
    for d, value in enumerate((Q.value, Q.first, Q.second, Q.third)):
        np.testing.assert_allclose(value[0], reference(xi, d), rtol=0, atol=1e-9)


@pytest.mark.parametrize("ends", ENDS)
def test_a_spline_doubled_is_the_same_spline(ends: str) -> None:
    C = np.random.default_rng(1).normal(size=(9, 3))
    finer = resample_spline(C, 17, ends)
    a = spline_profile_derivatives(C[None], FINE[::40], ends)
    b = spline_profile_derivatives(finer[None], FINE[::40], ends)
    for x, y in zip((a.value, a.first, a.second), (b.value, b.first, b.second), strict=True):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-10 * max(1.0, np.abs(x).max()))


@pytest.mark.parametrize("ends", ENDS)
def test_exact_ranges_and_slopes_match_brute_force(ends: str) -> None:
    rng = np.random.default_rng(2)
    C = rng.normal(size=(4, 9, 2))
    low, high = spline_range(C, ends)
    Q = spline_profile_derivatives(C, FINE, ends).value
    # exact extremes ≤ / ≥ the sampled ones, and within the grid's resolution (Δξ² |Q''| / 8) of them
    assert np.all(low <= Q.min(axis=1) + 1e-12) and np.all(high >= Q.max(axis=1) - 1e-12)
    np.testing.assert_allclose(low, Q.min(axis=1), rtol=0, atol=1e-7)
    np.testing.assert_allclose(high, Q.max(axis=1), rtol=0, atol=1e-7)
    motion = np.sort(rng.uniform(0.0, 1.0, size=(4, 5)), axis=1)
    motion[:, 0], motion[:, -1] = 0.0, 1.0
    lam1 = profile_derivatives(rng.normal(size=(4, 5, 1)), motion, FINE, ends)[1].first
    np.testing.assert_allclose(motion_slope_minimum(motion, ends), lam1.min(axis=1), rtol=0, atol=1e-7)


def test_knot_crossings_and_breakpoint_jerk_with_acceleration_ends() -> None:
    rng = np.random.default_rng(3)
    path = rng.normal(size=(1, 5, 2))
    motion = np.array([[0.0, 0.15, 0.45, 0.8, 1.0]])
    ends = "acceleration"
    Q, lam = profile_derivatives(path, motion, FINE, ends)
    lam_of = CubicSpline(FINE, lam.value[0])
    at = knot_crossing_samples(path, motion, ends)
    for k, level in enumerate((0.25, 0.5, 0.75)):
        xi = brentq(lambda x, level=level: lam_of(x) - level, 0.0, 1.0, xtol=1e-14)
        i = int(np.searchsorted(FINE, xi))
        np.testing.assert_allclose(at.value[0, k], Q.value[0, i], rtol=0, atol=1e-4)  # grid's Δξ times |Q'|
    # the one-sided jerks at the breakpoints: the sampled jerk just left and right of each lies among them
    jerk = breakpoint_jerk(path, motion, ends)[0]
    for xi in rest_spline(5, ends).breaks[1:-1]:
        for side in (-1, 1):
            i = int(np.searchsorted(FINE, xi)) + side * 2
            assert np.min(np.max(np.abs(jerk - Q.third[0, i]), axis=1)) <= 1e-3 * np.abs(Q.third).max()


# -------------------------------------------------------------------------------------------------- motion times


def test_motion_times_invert_the_motion_spline() -> None:
    ordinates = np.array([0.0, 0.05, 0.3, 0.8, 1.0])
    lam = np.array([0.0, 0.2, 1 / 3, 0.9, 1.0])
    xi = motion_times(ordinates, lam, "acceleration")
    back = motion_derivatives(ordinates[None], xi, "acceleration").value[0]
    np.testing.assert_allclose(back, lam, rtol=0, atol=1e-14)
    assert np.all(np.diff(xi) > 0)
