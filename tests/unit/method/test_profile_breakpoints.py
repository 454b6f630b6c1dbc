"""`knot_crossing_samples` against a brute-force root find of λ(ξ) = λ_k (kept apart from test_profile.py,
which is being rewritten in parallel; merge it there)."""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

from trajplan.method.profile import knot_crossing_samples, motion_derivatives, profile_derivatives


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
    assert np.all(motion_derivatives(motion, fine).first[:, 1:-1] > 0)  # monotone: one crossing per knot
    got = knot_crossing_samples(path, motion)
    assert got.value.shape == (n_pop, n_path - 2, 3)
    for p in range(n_pop):

        def lam(xi: float, p: int = p) -> float:
            return float(motion_derivatives(motion[p : p + 1], np.array([xi])).value[0, 0])

        for k in range(1, n_path - 1):
            level = k / (n_path - 1)
            # Brent's method to the last bit of ξ, independent of the solver's own root polishing.
            xi_k = brentq(lambda x, level=level: lam(x) - level, 0.0, 1.0, xtol=1e-15, rtol=4 * np.finfo(float).eps)
            Q, _ = profile_derivatives(path[p : p + 1], motion[p : p + 1], np.array([xi_k]))
            # Q, Q', Q'' are continuous across the knot: equal up to the rounding of ξ_k (|Q'''| ≲ 100, δξ ~ 1e-16).
            for name in ("value", "first", "second"):
                np.testing.assert_allclose(
                    getattr(got, name)[p, k - 1], getattr(Q, name)[0, 0], rtol=0, atol=1e-10, err_msg=name
                )
            # Q''' jumps there; the crossing sample holds its left-hand value: the limit from below the knot.
            below, _ = profile_derivatives(path[p : p + 1], motion[p : p + 1], np.array([xi_k - 1e-7]))
            scale = np.max(np.abs(below.third))
            np.testing.assert_allclose(got.third[p, k - 1], below.third[0, 0], rtol=0, atol=1e-4 * scale)
