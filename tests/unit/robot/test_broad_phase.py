"""The collision broad phase (trajplan/robot/collision.py, `near_distances`) against all pairs' exact distances
(`primitive_distances`) on random scenes: the same minimum, the same values wherever it computes them, and a lower
bound of at least the reach wherever it does not."""

from __future__ import annotations

import numpy as np
import pytest

from trajplan.robot.collision import Boxes, Capsules, Obstacles, Spheres, near_distances, primitive_distances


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
