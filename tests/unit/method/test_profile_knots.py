"""Refinement splines on knots that are not uniform (README §Refinement, knots where the optimum switches): the same
family as the uniform one where the knots are uniform, exact when knots are inserted, at rest at both ends."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from trajplan.method.profile import (
    family_basis,
    knot_positions,
    resample_spline,
    rest_spline,
    spline_basis,
    spline_profile_derivatives,
    xi_grid,
)

ENDS = ["velocity", "acceleration"]


@pytest.mark.parametrize("ends", ENDS)
def test_uniform_knots_given_by_their_xi_are_the_uniform_family_bit_for_bit(ends: str) -> None:
    # the thesis's results and every stored uniform profile depend on these floats
    for n_knots in (2, 3, 9, 17):
        uniform, given = rest_spline(n_knots, ends), rest_spline(tuple(np.linspace(0.0, 1.0, n_knots)), ends)
        np.testing.assert_array_equal(given.breaks, uniform.breaks)
        np.testing.assert_array_equal(given.coefficients, uniform.coefficients)


def _inserted(rng: np.random.Generator, knots: np.ndarray) -> tuple[float, ...]:
    """Knots with one more in the middle of a random half of the pieces, the end pieces among them."""
    pieces = rng.random(knots.size - 1) < 0.5
    pieces[[0, -1]] = True
    return tuple(np.sort(np.concatenate([knots, 0.5 * (knots[:-1] + knots[1:])[pieces]])))


@pytest.mark.parametrize("ends", ENDS)
def test_inserted_knots_represent_the_coarse_spline_exactly(ends: str) -> None:
    rng = np.random.default_rng(7)
    coarse = np.linspace(0.0, 1.0, 9)
    ordinates = rng.normal(size=(9, 3))
    xi = np.concatenate([xi_grid(1001), rng.random(200)])
    expected = spline_profile_derivatives(ordinates[None], xi, ends)
    knots: tuple[float, ...] | None = None
    for _ in range(3):  # insertions into insertions: a coarse set that is itself not uniform
        finer = _inserted(rng, coarse)
        ordinates = resample_spline(ordinates, finer, ends, knots)
        knots, coarse = finer, np.array(finer)
        got = spline_profile_derivatives(ordinates[None], xi, ends, knots)
        pairs = [(getattr(got, f), getattr(expected, f)) for f in ("value", "first", "second", "third")]
        for d, (a, b) in enumerate(pairs):  # Q, Q', Q'', Q''' (a piecewise constant: not at breaks)
            tolerance = 1e-9 * 10**d
            keep = np.ones(xi.size, bool) if d < 3 else ~np.isin(xi, rest_spline(knots, ends).breaks)
            np.testing.assert_allclose(a[0][keep], b[0][keep], rtol=0, atol=tolerance)


@pytest.mark.parametrize("ends", ENDS)
def test_a_spline_on_uneven_knots_interpolates_its_ordinates_is_c2_and_rests_at_both_ends(ends: str) -> None:
    knots = (0.0, 0.05, 0.1, 0.3, 0.325, 0.35, 0.7, 1.0)
    ordinates = np.random.default_rng(3).normal(size=(len(knots), 2))
    family = rest_spline(knots, ends)
    at_knots = spline_basis(knots, np.array(knots), ends)
    np.testing.assert_allclose(at_knots[0] @ ordinates, ordinates, rtol=0, atol=1e-13)
    np.testing.assert_allclose(at_knots[1][[0, -1]] @ ordinates, 0.0, rtol=0, atol=1e-12)  # at rest
    if ends == "acceleration":
        ends_basis = family_basis(family, np.array([0.0, 1.0]))
        np.testing.assert_allclose(ends_basis[2] @ ordinates, 0.0, rtol=0, atol=1e-9)
    # C²: Q, Q', Q'' agree from both sides of every interior breakpoint (independent: scipy's own PPoly on each side)
    for b in family.breaks[1:-1]:
        left, right = family_basis(family, np.array([b - 1e-9])), family_basis(family, np.array([b]))
        for d in range(3):
            np.testing.assert_allclose(left[d] @ ordinates, right[d] @ ordinates, rtol=0, atol=1e-5 * 10**d)
    # the velocity-end family is scipy's clamped spline through the knots
    if ends == "velocity":
        xi = xi_grid(301)
        reference = CubicSpline(knot_positions(knots), ordinates, bc_type="clamped")(xi)
        np.testing.assert_allclose(spline_basis(knots, xi, ends)[0] @ ordinates, reference, rtol=0, atol=1e-12)
