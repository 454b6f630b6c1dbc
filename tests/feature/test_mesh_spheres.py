"""Meshes become spheres, end to end: example-robot-data's Panda (a test dependency; it collides by meshes, its
fingers by boxes) solves past a sphere obstacle near its straight path with no hand-written spheres, keeps the margin
under `verify`, and its result stores the fitted spheres, so that re-reading it rebuilds the same scene without the
cache and without refitting.

The obstacle: 0.25 m above the hand's position halfway along the straight joint path, which passes it 5 mm close
(within the 10 mm margin) while both ends keep 0.19 m and more.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
from data import panda_task

import trajplan
from trajplan.io.result import read_solution, verify_result
from trajplan.robot.meshes import fits_from_json

BODY = """[optimizer]
seed = 1
population = 20
generations = 10
refine_knots = 9
[[obstacle]]
shape = "sphere"
center = [0.402, 0.383, 0.924]
radius = 0.05
"""


@pytest.mark.slow
def test_a_panda_solves_past_an_obstacle_with_fitted_spheres_and_verifies(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("TRAJPLAN_CACHE", str(tmp_path / "cache"))
    solution = trajplan.solve(panda_task(tmp_path, BODY))
    problem = solution.problem
    assert [fit.link for fit in problem.fits] == [f"panda_link{i}" for i in range(1, 8)] + ["panda_hand"]
    assert solution.clearance.distance >= problem.scene.margin - 1e-9
    folder = trajplan.save(solution, tmp_path / "out", format=None)
    with h5py.File(folder / "trajectory.h5") as f:
        stored = fits_from_json(bytes(f["files/mesh_spheres"][()]))
    assert set(stored) == {fit.link for fit in problem.fits}
    # re-read with the cache gone: the stored spheres are bound, not refitted
    for entry in (tmp_path / "cache" / "mesh-spheres").iterdir():
        entry.unlink()
    again = read_solution(folder / "trajectory.h5")
    np.testing.assert_array_equal(again.problem.scene.sphere_center, problem.scene.sphere_center)
    np.testing.assert_array_equal(again.problem.scene.sphere_radius, problem.scene.sphere_radius)
    assert not any((tmp_path / "cache" / "mesh-spheres").iterdir())
    check = verify_result(folder / "trajectory.h5")
    assert check.ok, check.problems
