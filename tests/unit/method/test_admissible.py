"""Admissible durations against brute force: the limits evaluated directly on time-domain trajectories.

The dynamics is a closed-form two-link planar arm (point links with inertia, gravity in the arm's
plane, from Lagrange's equations: tests/data/arm2r.py), independent of trajplan's dynamics.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from data.arm2r import GOAL, GRAVITY, START, coriolis, gravity, mass_matrix

from trajplan.method.admissible import (
    MONOTONE_TOLERANCE,
    POSITION_TOLERANCE,
    AdmissibleSet,
    JointLimits,
    admissible_durations,
    kinematic_bound,
    limit_usage,
    torque_band,
)
from trajplan.method.profile import Derivatives, profile_derivatives, xi_grid

INF2 = np.full(2, np.inf)


def torque(q, qd, qdd, *, g: float, coulomb, viscous) -> np.ndarray:
    """τ = M(q)q̈ + C(q, q̇) + G(q) + Fv q̇ + Fs sign(q̇), straight from the time-domain state."""
    inertial = np.einsum("...ij,...j->...i", mass_matrix(q), qdd)
    return inertial + coriolis(q, qd) + gravity(q, g) + viscous * qd + coulomb * np.sign(qd)


def torque_terms(Q: Derivatives, g: float) -> tuple[np.ndarray, np.ndarray]:
    """h = M(Q)Q'' + C(Q, Q') and G(Q): the torque terms at T = 1 s, split as the method needs them."""
    h = np.einsum("...ij,...j->...i", mass_matrix(Q.value), Q.second) + coriolis(Q.value, Q.first)
    return h, gravity(Q.value, g)


def random_profiles(rng: np.random.Generator, n_pop: int, n_xi: int = 41, wiggle: float = 0.3):
    """Random 5-knot paths from START to GOAL and random monotone 5-knot motions."""
    xi = xi_grid(n_xi)
    path = np.linspace(START, GOAL, 5) + rng.normal(0.0, wiggle, (n_pop, 5, 2))
    path[:, 0], path[:, -1] = START, GOAL
    inner = np.sort(np.linspace(0.25, 0.75, 3) + rng.uniform(-0.1, 0.1, size=(n_pop, 3)), axis=1)
    motion = np.concatenate([np.zeros((n_pop, 1)), inner, np.ones((n_pop, 1))], axis=1)
    Q, lam = profile_derivatives(path, motion, xi, ends="velocity")
    return Q, lam


def direct_feasible(Q: Derivatives, p: int, limits: dict, g: float) -> Callable[[np.ndarray], np.ndarray]:
    """Feasibility of individual p at each duration T, from q̇ = Q'/T, q̈ = Q''/T², q⃛ = Q'''/T³ and τ."""

    def feasible(T: np.ndarray) -> np.ndarray:
        T = np.asarray(T, dtype=float)[:, np.newaxis, np.newaxis]
        qd, qdd, qddd = Q.first[p] / T, Q.second[p] / T**2, Q.third[p] / T**3
        tau = torque(Q.value[p], qd, qdd, g=g, coulomb=limits["coulomb"], viscous=limits["viscous"])
        ok = (np.abs(qd) <= limits["velocity"]) & (np.abs(qdd) <= limits["acceleration"])
        ok &= (np.abs(qddd) <= limits["jerk"]) & (np.abs(tau) <= limits["effort"])
        return np.all(ok, axis=(1, 2))

    return feasible


def brute_force_intervals(feasible: Callable, T_min: float = 1e-3, T_max: float = 1e3, n: int = 6001) -> list:
    """Intervals of T where ``feasible`` holds: a fine log grid, then each transition bisected to rounding."""
    grid = np.geomspace(T_min, T_max, n)
    ok = feasible(grid)
    assert not ok[0], "the grid must start below the admissible set"
    ends = []
    for j in np.flatnonzero(ok[1:] != ok[:-1]):
        lo, hi = grid[j], grid[j + 1]  # ok[j] != ok[j + 1]
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if mid in (lo, hi):
                break
            if feasible(np.array([mid]))[0] == ok[j]:
                lo = mid
            else:
                hi = mid
        ends.append(hi if not ok[j] else lo)  # the feasible side of the transition
    if ok[-1]:
        ends.append(np.inf)
    return list(zip(ends[::2], ends[1::2], strict=True))


def limits_of(**given) -> dict:
    limits = dict(
        lower=-INF2, upper=INF2, velocity=INF2, acceleration=INF2, jerk=INF2, coulomb=np.zeros(2), viscous=np.zeros(2)
    )
    limits.update({k: np.asarray(v, dtype=float) for k, v in given.items()})
    return limits


def joint_limits(limits: dict) -> dict:
    """The keyword arguments of `admissible_durations` for a dict of limits and friction coefficients."""
    names = ("lower", "upper", "velocity", "acceleration", "jerk", "effort")
    return dict(
        limits=JointLimits(**{k: limits[k] for k in names}), coulomb=limits["coulomb"], viscous=limits["viscous"]
    )


def solve(Q: Derivatives, lam: Derivatives, limits: dict, g: float, **kw) -> AdmissibleSet:
    h, G = torque_terms(Q, g)
    return admissible_durations(Q.value, Q.first, Q.second, Q.third, lam.first, h, G, **joint_limits(limits), **kw)


def assert_matches_brute_force(A: AdmissibleSet, Q: Derivatives, lam: Derivatives, limits: dict, g: float) -> int:
    """Compare every individual's intervals with brute force; return how many intervals were compared."""
    compared = 0
    for p in range(Q.value.shape[0]):
        runnable = lam.first[p].min() >= 0.0 and np.all(
            (Q.value[p] >= limits["lower"]) & (Q.value[p] <= limits["upper"])
        )
        expected = brute_force_intervals(direct_feasible(Q, p, limits, g)) if runnable else []
        got = [(lo, hi) for lo, hi in zip(A.lower[p], A.upper[p], strict=True) if not np.isnan(lo)]
        assert len(got) == len(expected), (p, got, expected)
        assert A.feasible[p] == bool(expected)
        for (lo, hi), (lo_bf, hi_bf) in zip(got, expected, strict=True):
            # Both sides are exact up to rounding (stable roots vs bisection to the last bit of a
            # direct evaluation); 1e-9 leaves room for ill-conditioned crossings, and still
            # catches a wrong root or a dropped term, which move an end by far more.
            np.testing.assert_allclose([lo, hi], [lo_bf, hi_bf], rtol=1e-9, atol=0)
            compared += 1
    return compared


def test_kinematic_bound_is_the_largest_of_the_three_bounds() -> None:
    rng = np.random.default_rng(31)
    Q1, Q2, Q3 = rng.normal(size=(3, 4, 21, 3))
    v, a, j = np.array([2.0, np.inf, 3.0]), np.array([5.0, 4.0, np.inf]), np.array([np.inf, 20.0, 30.0])
    expected = np.zeros(4)
    for p in range(4):  # loop version
        for x in range(21):
            for i in range(3):
                expected[p] = max(
                    expected[p],
                    abs(Q1[p, x, i]) / v[i],
                    (abs(Q2[p, x, i]) / a[i]) ** 0.5,
                    (abs(Q3[p, x, i]) / j[i]) ** (1 / 3),
                )
    # Same operations on the same numbers, reordered: rounding only.
    np.testing.assert_allclose(kinematic_bound(Q1, Q2, Q3, v, a, j), expected, rtol=1e-14, atol=0)
    assert np.all(kinematic_bound(Q1, Q2, Q3, INF2[:1].repeat(3), INF2[:1].repeat(3), INF2[:1].repeat(3)) == 0.0)


@pytest.mark.parametrize(
    ("case", "given", "g"),
    [
        ("torque only, vertical plane", dict(effort=[40.0, 12.0]), GRAVITY),
        (
            "all limits",
            dict(effort=[40.0, 12.0], velocity=[6.0, 8.0], acceleration=[40.0, 50.0], jerk=[400.0, 600.0]),
            GRAVITY,
        ),
        ("viscous and Coulomb friction", dict(effort=[40.0, 12.0], viscous=[6.0, 3.0], coulomb=[1.5, 0.8]), GRAVITY),
        ("friction, horizontal plane", dict(effort=[8.0, 3.0], viscous=[4.0, 2.0], coulomb=[0.5, 0.3]), 0.0),
    ],
)
def test_intervals_match_brute_force_on_random_profiles(case: str, given: dict, g: float) -> None:
    rng = np.random.default_rng(2012)
    Q, lam = random_profiles(rng, 12)
    limits = limits_of(**given)
    A = solve(Q, lam, limits, g)
    compared = assert_matches_brute_force(A, Q, lam, limits, g)
    assert compared >= 3, f"{case}: too few feasible profiles to test anything"
    assert np.all(
        A.t_star
        == kinematic_bound(Q.first, Q.second, Q.third, limits["velocity"], limits["acceleration"], limits["jerk"])
    )


def test_viscous_friction_splits_the_set_into_two_intervals() -> None:
    # One decelerating state of joint 1 in a horizontal plane, with strong viscous friction:
    # τ̄₁ = h̄u² + k̄u + ḡ with h̄ < 0 < k̄ rises above 1 and comes back below -1 as u = 1/T grows, so
    # both slow and fast runs are allowed, and a middle band of durations is not (§3.3.1.3.2).
    Q = Derivatives(
        value=np.array([[[0.3, 0.2]]]),
        first=np.array([[[1.0, 0.0]]]),
        second=np.array([[[-1.0, 0.0]]]),
        third=np.zeros((1, 1, 2)),
    )
    lam = Derivatives(*np.ones((4, 1, 1)))
    limits = limits_of(effort=[10.0, 1000.0], viscous=[20.0, 0.0], coulomb=[1.0, 0.0])
    A = solve(Q, lam, limits, 0.0)
    assert A.n_intervals[0] == 2
    assert np.isinf(A.upper[0, 1])  # the slow runs: any T above some bound
    assert assert_matches_brute_force(A, Q, lam, limits, 0.0) == 2


def test_more_intervals_than_slots_keeps_the_fastest() -> None:
    # Synthetic bands (no arm): at sample k, τ̄ = 1 + δ - ε(u - v_k)² pokes above 1 only for
    # |u - v_k| < √(δ/ε) = 1, so three samples with v = 3, 6, 9 cut [0, u_max] into four pieces of u.
    eps, delta, v = 1e-4, 1e-4, np.array([3.0, 6.0, 9.0])
    Q1 = v[np.newaxis, :, np.newaxis]  # with Fv = 2ε and τmax = 1, k̄ = 2εv_k
    h = np.full_like(Q1, -eps)
    G = 1.0 + delta - eps * Q1**2
    zeros, lam1 = np.zeros_like(Q1), np.ones((1, 3))
    limits = limits_of(effort=[1.0], viscous=[2.0 * eps], lower=[-np.inf], upper=[np.inf])
    limits |= {k: np.full(1, np.inf) for k in ("velocity", "acceleration", "jerk")}
    limits["coulomb"] = np.zeros(1)
    full = admissible_durations(zeros, Q1, zeros, zeros, lam1, h, G, **joint_limits(limits), max_intervals=8)
    assert full.n_intervals[0] == 4

    def feasible(T: np.ndarray) -> np.ndarray:
        T = T[:, np.newaxis, np.newaxis]
        tau = h[0] / T**2 + limits["viscous"] * (Q1[0] / T) + G[0]  # time domain: h q̈-part, Fv q̇, G
        return np.all(np.abs(tau) <= 1.0, axis=(1, 2))

    expected = brute_force_intervals(feasible)
    got = list(zip(full.lower[0, :4], full.upper[0, :4], strict=True))
    # Exact ends up to rounding on both sides (see assert_matches_brute_force).
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=0)
    short = admissible_durations(zeros, Q1, zeros, zeros, lam1, h, G, **joint_limits(limits), max_intervals=2)
    np.testing.assert_array_equal(short.lower[0], full.lower[0, :2])
    np.testing.assert_array_equal(short.upper[0], full.upper[0, :2])
    assert short.feasible[0]


def test_gravity_beyond_the_limit_leaves_no_duration() -> None:
    rng = np.random.default_rng(7)
    Q, lam = random_profiles(rng, 6)
    h, G = torque_terms(Q, GRAVITY)
    worst = np.max(np.abs(G[..., 0]), axis=1)  # |G₁| somewhere along each path, N·m
    violations = []
    for scale in (0.5, 0.7, 0.9):  # τmax₁ below the gravity torque: |Ḡ| > 1, empty set (eq. 3.13)
        limits = limits_of(effort=[scale * worst.min(), 100.0])
        A = admissible_durations(Q.value, Q.first, Q.second, Q.third, lam.first, h, G, **joint_limits(limits))
        assert not np.any(A.feasible)
        assert np.all(np.isnan(A.lower)) and np.all(np.isnan(A.upper))
        if scale == 0.9:  # the closest to feasible is enough for brute force
            for p in range(6):
                assert brute_force_intervals(direct_feasible(Q, p, limits, GRAVITY)) == []
        violations.append(A.violation)
    # Closer to feasible, smaller violation: the GA's way back.
    assert np.all(np.diff(violations, axis=0) < 0.0)


def test_violation_is_zero_exactly_when_feasible_and_ranks_position_and_motion() -> None:
    rng = np.random.default_rng(99)
    Q, lam = random_profiles(rng, 8)
    limits = limits_of(effort=[60.0, 20.0])
    base = solve(Q, lam, limits, GRAVITY)
    assert np.all(base.feasible) and np.all(base.violation == 0.0)
    # Position limits that most paths cross: the violation is Σ_i (largest excess) / range (loop version).
    lower, upper = np.array([-4.0, -4.0]), Q.value.max(axis=(0, 1)) - np.array([0.1, 0.2])
    A = solve(Q, lam, limits | dict(lower=lower, upper=upper), GRAVITY)
    expected = np.zeros(8)
    for p in range(8):
        for i in range(2):
            excess = max(
                max(Q.value[p, :, i].max() - upper[i], lower[i] - Q.value[p, :, i].min()) - POSITION_TOLERANCE, 0
            )
            expected[p] += excess / (upper[i] - lower[i])
    assert np.count_nonzero(expected) >= 4
    # One subtraction and one division per term, summed in another order: rounding only.
    np.testing.assert_allclose(A.violation, expected, rtol=1e-12, atol=0)
    np.testing.assert_array_equal(A.feasible, expected == 0.0)
    assert np.all(np.isnan(A.lower[expected > 0.0]))
    # λ' < 0 somewhere: the violation is its depth.
    lam_bad = Derivatives(lam.value, lam.first - 0.25, lam.second, lam.third)
    B = solve(Q, lam_bad, limits, GRAVITY)
    np.testing.assert_allclose(B.violation, 0.25 - lam.first.min(axis=1) - MONOTONE_TOLERANCE, rtol=1e-12)
    assert not np.any(B.feasible)


def test_torque_band_reproduces_the_direct_torque() -> None:
    rng = np.random.default_rng(5)
    Q, _ = random_profiles(rng, 4)
    effort, coulomb, viscous = np.array([30.0, 10.0]), np.array([1.0, 0.5]), np.array([3.0, 1.0])
    h, G = torque_terms(Q, GRAVITY)
    band = torque_band(Q.first, h, G, effort=effort, coulomb=coulomb, viscous=viscous)
    for T in (0.3, 1.7):
        u = 1.0 / T
        tau = torque(Q.value, Q.first * u, Q.second * u**2, g=GRAVITY, coulomb=coulomb, viscous=viscous)
        # Two evaluation orders of the same torque (~30 N·m): a few ulps.
        np.testing.assert_allclose((band.h_bar * u + band.k_bar) * u + band.g_bar, tau / effort, rtol=0, atol=1e-13)


def test_limit_usage_of_a_known_trajectory() -> None:
    rng = np.random.default_rng(11)
    q, qd, qdd, qddd, tau = rng.uniform(-1.0, 1.0, size=(5, 30, 2))
    q[4] = [0.9, 2.5]
    usage = limit_usage(
        q,
        qd,
        qdd,
        qddd,
        tau,
        JointLimits(
            lower=np.array([-1.0, -np.inf]),
            upper=np.array([1.0, 2.0]),
            velocity=np.array([0.5, np.inf]),
            acceleration=np.array([2.0, 4.0]),
            jerk=np.array([1.0, 1.0]),
            effort=np.array([0.25, 10.0]),
        ),
    )
    # Each is one max and one division: exact up to the last bit.
    np.testing.assert_allclose(usage.position, [np.abs(q[:, 0]).max(), 1.5], rtol=1e-15)
    np.testing.assert_allclose(usage.velocity, [np.abs(qd[:, 0]).max() / 0.5, 0.0], rtol=1e-15)
    np.testing.assert_allclose(usage.acceleration, np.abs(qdd).max(axis=0) / [2.0, 4.0], rtol=1e-15)
    np.testing.assert_allclose(usage.jerk, np.abs(qddd).max(axis=0), rtol=1e-15)
    np.testing.assert_allclose(usage.effort, np.abs(tau).max(axis=0) / [0.25, 10.0], rtol=1e-15)
