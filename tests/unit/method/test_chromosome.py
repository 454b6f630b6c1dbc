"""Genes ↔ control ordinates: layout, bounds, decode/encode, seed individuals, via points fixed in the path."""

from __future__ import annotations

import numpy as np
import pytest

from trajplan.method.chromosome import (
    FOLD,
    MIN_MARGIN,
    TURN,
    chromosome_layout,
    decode,
    encode,
    folded_individuals,
    path_individuals,
    seed_individuals,
)

START = np.array([0.0, -np.pi / 3, -np.pi / 10])
GOAL = np.array([np.pi, 0.0, 0.0])
LIMIT = np.array([np.pi, 3 * np.pi / 4, 3 * np.pi / 4])


def _random_genes(layout, rng, n_pop):
    return layout.gene_lower + rng.random((n_pop, layout.n_genes)) * (layout.gene_upper - layout.gene_lower)


def test_layout_counts_and_limit_bounds() -> None:
    layout = chromosome_layout(START, GOAL, -LIMIT, LIMIT, path_knots=5, motion_knots=6)
    assert layout.n_genes == 3 * 3 + 4
    # Knot-major path genes: gene (k − 1)·n_dof + i is joint i, so the bounds repeat the joint limits.
    np.testing.assert_array_equal(layout.gene_lower, np.concatenate([np.tile(-LIMIT, 3), np.zeros(4)]))
    np.testing.assert_array_equal(layout.gene_upper, np.concatenate([np.tile(LIMIT, 3), np.ones(4)]))


def test_bounds_without_limits_use_the_documented_margin() -> None:
    start, goal = np.array([0.0, 0.78, 1.0]), np.array([0.0, 0.0, 1.02])
    inf = np.full(3, np.inf)
    layout = chromosome_layout(start, goal, -inf, inf, path_knots=3, motion_knots=2)
    # By hand: travels 0, 0.78, 0.02; m = max(travel, 0.39, 0.1) = 0.39, 0.78, 0.39.
    np.testing.assert_allclose(layout.gene_lower, [-0.39, 0.0 - 0.78, 1.0 - 0.39], rtol=0, atol=1e-15)
    np.testing.assert_allclose(layout.gene_upper, [0.39, 0.78 + 0.78, 1.02 + 0.39], rtol=0, atol=1e-15)
    # A joint that does not move still gets room on both sides.
    assert layout.gene_upper[0] - layout.gene_lower[0] > 0.0


def test_before_a_refinement_a_joint_without_limits_is_searched_over_its_whole_turn() -> None:
    start, goal = np.array([0.0, 0.78, 1.0]), np.array([0.0, 0.0, 1.02])
    inf = np.full(3, np.inf)
    lower, upper = np.array([-inf[0], -1.0, -inf[2]]), np.array([inf[0], 1.0, 4.5])
    layout = chromosome_layout(start, goal, lower, upper, path_knots=3, motion_knots=2, whole_turn=True)
    # By hand: joint 0 s ∓ π; joint 1 its limits; joint 2 s − π below (wider than 1.0 − 0.39), its limit above.
    np.testing.assert_allclose(layout.gene_lower, [-TURN, -1.0, 1.0 - TURN], rtol=0, atol=1e-15)
    np.testing.assert_allclose(layout.gene_upper, [TURN, 1.0, 4.5], rtol=0, atol=1e-15)
    # A travel beyond the turn keeps its margin: the goal stays inside the box.
    far = chromosome_layout(np.zeros(1), np.array([5.0]), -inf[:1], inf[:1], 3, 2, whole_turn=True)
    np.testing.assert_allclose([far.gene_lower[0], far.gene_upper[0]], [-5.0, 10.0], rtol=0, atol=1e-15)
    # Without a refinement (the thesis's method), the box is the margin's, as before.
    plain = chromosome_layout(start, goal, lower, upper, path_knots=3, motion_knots=2)
    np.testing.assert_allclose(plain.gene_lower, [-0.39, -1.0, 1.0 - 0.39], rtol=0, atol=1e-15)


def test_folded_seeds_hold_each_free_joint_off_the_straight_line_either_way() -> None:
    start, goal = np.zeros(3), np.array([1.0, 0.5, 0.0])
    inf = np.full(3, np.inf)
    layout = chromosome_layout(start, goal, -inf, inf, path_knots=5, motion_knots=4, whole_turn=True)
    free = np.array([True, False, True])
    folds = folded_individuals(layout, free)
    assert folds.shape == (8, layout.n_genes)  # 3² sign patterns of joints 0 and 2 but all zeros
    path, motion = decode(layout, folds)
    line, line_motion = decode(layout, seed_individuals(layout)[:1])
    departure = path - line
    np.testing.assert_allclose(departure[:, 1:-1, 1], 0.0, atol=1e-15)  # the limited joint stays on the line
    patterns = np.sign(departure[:, 2, [0, 2]])
    assert len({tuple(p) for p in patterns}) == 8 and not np.any(np.all(patterns == 0, axis=1))
    np.testing.assert_allclose(
        np.abs(departure[:, 1:-1, [0, 2]]), np.broadcast_to(FOLD * np.abs(patterns)[:, None], (8, 3, 2)), atol=1e-12
    )
    np.testing.assert_array_equal(motion, np.broadcast_to(line_motion, motion.shape))
    assert folded_individuals(layout, np.zeros(3, dtype=bool)).shape == (0, layout.n_genes)


def test_bounds_one_sided_limits_and_no_motion_at_all() -> None:
    start = goal = np.array([0.2, -0.3])
    layout = chromosome_layout(start, goal, np.array([-1.0, -np.inf]), np.array([np.inf, 0.5]), 4, 4)
    # Nothing moves: the margin falls back to MIN_MARGIN on the sides without a limit.
    np.testing.assert_allclose(layout.gene_lower[:2], [-1.0, -0.3 - MIN_MARGIN], rtol=0, atol=1e-15)
    np.testing.assert_allclose(layout.gene_upper[:2], [0.2 + MIN_MARGIN, 0.5], rtol=0, atol=1e-15)
    assert np.all(np.isfinite(layout.gene_lower)) and np.all(np.isfinite(layout.gene_upper))


def test_decode_fixes_ends_sorts_motion_and_matches_a_loop() -> None:
    rng = np.random.default_rng(2012)
    layout = chromosome_layout(START, GOAL, -LIMIT, LIMIT, path_knots=6, motion_knots=5)
    genes = _random_genes(layout, rng, 7)
    path, motion = decode(layout, genes)
    assert path.shape == (7, 6, 3) and motion.shape == (7, 5)
    # Loop version of the documented gene order.
    for p in range(7):
        for k in range(1, 5):
            for i in range(3):
                assert path[p, k, i] == genes[p, (k - 1) * 3 + i]
        assert sorted(genes[p, 12:]) == list(motion[p, 1:-1])
    np.testing.assert_array_equal(path[:, 0], np.broadcast_to(START, (7, 3)))
    np.testing.assert_array_equal(path[:, -1], np.broadcast_to(GOAL, (7, 3)))
    np.testing.assert_array_equal(motion[:, 0], 0.0)
    np.testing.assert_array_equal(motion[:, -1], 1.0)
    assert np.all(np.diff(motion, axis=1) >= 0.0)


def test_encode_inverts_decode() -> None:
    rng = np.random.default_rng(7)
    layout = chromosome_layout(START, GOAL, -LIMIT, LIMIT, path_knots=5, motion_knots=5)
    genes = _random_genes(layout, rng, 11)
    genes[:, layout.n_path_genes :] = np.sort(genes[:, layout.n_path_genes :], axis=1)
    # Only copies and a sort are involved: the round trip is exact.
    np.testing.assert_array_equal(encode(layout, *decode(layout, genes)), genes)
    path, motion = decode(layout, genes)
    again = decode(layout, encode(layout, path, motion))
    np.testing.assert_array_equal(again[0], path)
    np.testing.assert_array_equal(again[1], motion)


def test_decode_accepts_leading_batch_axes() -> None:
    rng = np.random.default_rng(3)
    layout = chromosome_layout(START, GOAL, -LIMIT, LIMIT, path_knots=4, motion_knots=4)
    genes = _random_genes(layout, rng, 6).reshape(2, 3, layout.n_genes)
    path, motion = decode(layout, genes)
    flat_path, flat_motion = decode(layout, genes.reshape(6, -1))
    np.testing.assert_array_equal(path.reshape(6, 4, 3), flat_path)
    np.testing.assert_array_equal(motion.reshape(6, 4), flat_motion)


def test_seed_is_the_straight_line_with_symmetric_motions() -> None:
    layout = chromosome_layout(START, GOAL, -LIMIT, LIMIT, path_knots=5, motion_knots=6)
    seeds = seed_individuals(layout)
    assert seeds.shape == (2, layout.n_genes)
    path, motion = decode(layout, seeds)
    lam = np.arange(5) / 4
    expected_path = START + lam[:, None] * (GOAL - START)
    # Interpolation on a segment: a few ulps of π.
    np.testing.assert_allclose(path, np.broadcast_to(expected_path, (2, 5, 3)), rtol=0, atol=1e-15)
    xi = np.arange(6) / 5
    np.testing.assert_allclose(motion[0], 3 * xi**2 - 2 * xi**3, rtol=0, atol=1e-15)
    np.testing.assert_allclose(motion[1], xi, rtol=0, atol=1e-15)
    # Symmetric: λ(1 − ξ) = 1 − λ(ξ).
    np.testing.assert_allclose(motion[:, ::-1], 1.0 - motion, rtol=0, atol=1e-15)
    assert np.all(seeds >= layout.gene_lower) and np.all(seeds <= layout.gene_upper)


@pytest.mark.parametrize("motion_knots", [2, 3])
def test_seed_without_or_with_one_motion_gene(motion_knots: int) -> None:
    layout = chromosome_layout(START, GOAL, -LIMIT, LIMIT, path_knots=3, motion_knots=motion_knots)
    seeds = seed_individuals(layout)
    # Both motions give λ(½) = ½, so the two seeds coincide and only one is returned.
    assert seeds.shape == (1, layout.n_genes)
    np.testing.assert_allclose(seeds[0, :3], 0.5 * (START + GOAL), rtol=0, atol=1e-15)


# ---------------------------------------------------------------------------------------------------- via points


def test_via_knots_are_fixed_in_the_path_and_the_seed_runs_through_them() -> None:
    start, goal = np.array([0.0, 1.0]), np.array([2.0, -1.0])
    via = np.array([[0.5, 2.0], [1.5, 0.0]])
    layout = chromosome_layout(start, goal, np.full(2, -np.inf), np.full(2, np.inf), 5, 5, via=via)
    assert layout.path_knots == 13 and list(layout.fixed_knots) == [4, 8]  # 3 segments of 4 intervals
    np.testing.assert_allclose(layout.via_lam, [1 / 3, 2 / 3], rtol=0, atol=1e-15)
    genes = np.random.default_rng(2).uniform(layout.gene_lower, layout.gene_upper, (6, layout.n_genes))
    path, motion = decode(layout, genes)
    np.testing.assert_array_equal(path[:, [0, 4, 8, 12]], np.broadcast_to([start, *via, goal], (6, 4, 2)))
    np.testing.assert_array_equal(
        encode(layout, path, motion), np.concatenate([genes[:, :18], np.sort(genes[:, 18:], axis=-1)], axis=-1)
    )
    seed_path, _ = decode(layout, seed_individuals(layout)[:1])
    np.testing.assert_allclose(seed_path[0, 2], 0.5 * (start + via[0]), rtol=0, atol=1e-15)  # linear per segment
    # gene bounds span the via points too (joint 1 reaches 2.0 at via 0, above both ends)
    assert layout.gene_upper[1] >= 2.0


def test_a_polyline_path_puts_the_knots_on_it_at_equal_arc_lengths() -> None:
    # an L-shaped detour of length 2 between start and via point, then straight to the goal
    start, via, goal = np.zeros(2), np.array([1.0, 1.0]), np.array([2.0, 1.0])
    layout = chromosome_layout(start, goal, np.full(2, -10.0), np.full(2, 10.0), 5, 4, via=via[None])
    detour = np.array([start, [0.0, 1.0], via])  # up, then right
    genes = path_individuals(layout, (detour, np.array([via, goal])))
    path, motion = decode(layout, genes)
    # knots 0..4 on the detour at arc lengths 0, 0.5, 1, 1.5, 2; knots 4..8 on the straight stretch
    expected = np.array([[0, 0], [0, 0.5], [0, 1], [0.5, 1], [1, 1], [1.25, 1], [1.5, 1], [1.75, 1], [2, 1]])
    np.testing.assert_allclose(path[0], expected, atol=1e-15)
    np.testing.assert_array_equal(motion, decode(layout, seed_individuals(layout))[1])  # the seeds' motions


def test_straight_polylines_give_the_seed_individuals_bit_for_bit() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        n = int(rng.integers(1, 7))
        start, goal, via = rng.normal(size=n), rng.normal(size=n), rng.normal(size=(int(rng.integers(0, 3)), n))
        layout = chromosome_layout(
            start,
            goal,
            np.full(n, -np.inf),
            np.full(n, np.inf),
            int(rng.integers(2, 7)),
            5,
            via=via if via.size else None,
        )
        passed = np.concatenate([start[None], via, goal[None]])
        straight = tuple(passed[k : k + 2] for k in range(len(passed) - 1))
        np.testing.assert_array_equal(path_individuals(layout, straight), seed_individuals(layout))
