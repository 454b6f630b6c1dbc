"""The collision broad phases (trajplan/robot/collision.py, `near_distances`, `least_along_motions`) against all
pairs' exact distances (`primitive_distances`) on random scenes: the same minimum, the same values wherever they
compute them, and a lower bound of at least the reach wherever they do not."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from trajplan.robot.collision import (
    Boxes,
    Capsules,
    Cylinders,
    Obstacles,
    Spheres,
    least_along_motions,
    near_distances,
    primitive_distances,
)


def _scene(rng: np.random.Generator) -> tuple[Spheres, Capsules, Obstacles]:
    n_s, n_c, batch = int(rng.integers(0, 6)), int(rng.integers(0, 6)), (7, 11)
    rotation = np.linalg.qr(rng.normal(size=(3, 3, 3)))[0]
    obstacles = Obstacles(
        spheres=Spheres(rng.uniform(-2, 2, (2, 3)), rng.uniform(0.05, 0.3, 2)),
        boxes=Boxes(rng.uniform(-2, 2, (3, 3)), rng.uniform(0.05, 0.4, (3, 3)), rotation),
        capsules=Capsules(rng.uniform(-2, 2, (2, 3)), rng.uniform(-2, 2, (2, 3)), rng.uniform(0.02, 0.2, 2)),
    )
    spheres = Spheres(rng.uniform(-2, 2, (*batch, n_s, 3)), rng.uniform(0.02, 0.2, n_s))
    capsules = Capsules(
        rng.uniform(-2, 2, (*batch, n_c, 3)), rng.uniform(-2, 2, (*batch, n_c, 3)), rng.uniform(0.02, 0.2, n_c)
    )
    return spheres, capsules, obstacles


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("reach", [0.0, 0.3, 1.0, None])
def test_the_broad_phase_keeps_every_distance_that_matters(seed: int, reach: float | None) -> None:
    spheres, capsules, obstacles = _scene(np.random.default_rng(seed))
    every = primitive_distances(spheres, capsules, obstacles).distance
    near = near_distances(spheres, capsules, obstacles, reach)
    assert near.shape == every.shape
    # Same routines on the same numbers: equal to rounding where computed (1e-12 m), never above the exact distance
    # (a bound from below elsewhere), and where not computed at least the reach asked.
    threshold = every.min(initial=np.inf) if reach is None else reach
    exact = np.abs(near - every) <= 1e-12
    assert np.all(exact | (near >= threshold - 1e-12)) and np.all(near <= every + 1e-12)
    if every.size:
        assert near.min() == pytest.approx(every.min(), abs=1e-12) or every.min() >= threshold
    if reach is None and every.size:
        assert near.min() == pytest.approx(every.min(), abs=1e-12)  # the closest pair is always exact
    # by chunks of a few triples: the same values
    np.testing.assert_array_equal(near_distances(spheres, capsules, obstacles, reach, chunk=7), near)


def _motions(rng: np.random.Generator) -> tuple[Spheres, Capsules, Obstacles, np.ndarray]:
    """Random walks of the primitives of `_scene` (5 motions of 37 samples, steps of up to ~0.15 m) and each
    primitive's displacement between two samples (5, 36, n_p), as `clearance_deficit` computes it."""
    _, _, obstacles = _scene(rng)
    obstacles = dataclasses.replace(
        obstacles,
        cylinders=Cylinders(rng.uniform(-2, 2, (2, 3)), rng.uniform(-2, 2, (2, 3)), rng.uniform(0.05, 0.3, 2)),
    )
    n_s, n_c, shape = int(rng.integers(0, 6)), int(rng.integers(1, 6)), (5, 37)

    def walk(n: int) -> np.ndarray:
        return rng.uniform(-2, 2, (5, 1, n, 3)) + np.cumsum(rng.normal(0.0, 0.05, (*shape, n, 3)), axis=1)

    spheres = Spheres(walk(n_s), rng.uniform(0.02, 0.2, n_s))
    a = walk(n_c)
    capsules = Capsules(a, a + rng.uniform(-0.5, 0.5, (1, 1, n_c, 3)), rng.uniform(0.02, 0.2, n_c))
    step = np.concatenate(
        [
            np.linalg.norm(np.diff(spheres.center, axis=1), axis=-1),
            np.linalg.norm(np.diff(capsules.a, axis=1), axis=-1),  # a rigid translation: both ends move alike
        ],
        axis=-1,
    )
    return spheres, capsules, obstacles, step


@pytest.mark.parametrize("seed", range(10))
@pytest.mark.parametrize("reach", [0.0, 0.2, 0.6])
def test_the_least_distance_along_motions_is_the_brute_force_one(seed: int, reach: float) -> None:
    # Against every pair at every sample (`primitive_distances`) and the bound (d₁ + d₂ − δ)/2 between every two
    # samples: the same least value to rounding (1e-12 m) wherever it is below the reach, and at least the reach where
    # it is not. Runs of 1, 4 and 8 intervals (36 is no multiple of 8: the last run is padded).
    spheres, capsules, obstacles, step = _motions(np.random.default_rng(100 + seed))
    d = primitive_distances(spheres, capsules, obstacles).distance  # (5, 37, n_p, n_o)
    bound = 0.5 * (d[:, 1:] + d[:, :-1] - step[..., None])
    brute = np.minimum(d.min(axis=(1, 2, 3)), bound.min(axis=(1, 2, 3)))
    assert np.any(brute < reach) or reach == 0.0
    for run in (1, 4, 8):
        least = least_along_motions(spheres, capsules, obstacles, reach, step, run=run)
        below = brute < reach
        np.testing.assert_allclose(least[below], brute[below], rtol=0, atol=1e-12)
        assert np.all(least[~below] >= reach - 1e-12)
