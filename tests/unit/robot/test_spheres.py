"""Spheres fitted to a mesh (`trajplan.robot.spheres`): a cover of every vertex and of the whole surface, a bounded
count, bit-identical fits, and the overshoot against a box computed by hand and against brute-force sampling.

Meshes: example-robot-data's Panda collision STLs (a test dependency) and trimesh's box and cylinder.
"""

from __future__ import annotations

from importlib.metadata import distribution
from pathlib import Path

import numpy as np
import pytest
import trimesh

from trajplan.robot.spheres import fit_spheres, overshoot

COLLISION = (
    Path(str(distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data/robots")))
    / "panda_description"
    / "meshes"
    / "collision"
)
# float64 distances of ~0.1 m round at ~1e-17 m; fit_spheres pads each radius by 1e-9 m for that, so a containment
# checked here with no tolerance at all still holds
CONTAINED = 0.0


def _gaps(spheres: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Each point's signed distance to the nearest sphere's surface (≤ 0: inside one)."""
    return (np.linalg.norm(points[:, None, :] - spheres[None, :, :3], axis=-1) - spheres[None, :, 3]).min(axis=1)


@pytest.mark.parametrize("name", ["link1", "hand"])
def test_a_mesh_link_s_fitted_spheres_contain_every_vertex(name: str) -> None:
    mesh = trimesh.load(COLLISION / f"{name}.stl", force="mesh")
    spheres = fit_spheres(mesh.vertices, mesh.faces, 12)
    assert 1 <= len(spheres) <= 12
    assert np.all(_gaps(spheres, mesh.vertices) <= CONTAINED)
    # and the whole surface, not only the vertices: 20 000 points spread over its triangles by area
    surface, _ = trimesh.sample.sample_surface(mesh, 20_000, seed=7)
    assert np.all(_gaps(spheres, surface) <= CONTAINED)


def test_the_count_is_bounded_and_the_fit_bit_identical() -> None:
    mesh = trimesh.load(COLLISION / "link3.stl", force="mesh")
    for most in (1, 8):
        first = fit_spheres(mesh.vertices, mesh.faces, most)
        assert 1 <= len(first) <= most
        assert np.array_equal(first, fit_spheres(mesh.vertices, mesh.faces, most))  # no randomness anywhere


def test_one_sphere_over_a_box_is_its_circumscribed_ball_and_overshoots_by_hand() -> None:
    extents = np.array([0.3, 0.2, 0.1])
    box = trimesh.creation.box(extents=extents)
    (sphere,) = fit_spheres(box.vertices, box.faces, 1)
    # the least ball holding a box is centred on it, of radius half its diagonal (the box-centre candidate finds it)
    half_diagonal = 0.5 * float(np.linalg.norm(extents))
    np.testing.assert_allclose(sphere[:3], 0.0, rtol=0, atol=1e-15)
    assert sphere[3] == pytest.approx(half_diagonal + 1e-9, rel=0, abs=1e-12)  # the 1e-9 m rounding pad
    # reaching beyond the box: r minus the half of its thinnest edge, across its largest faces
    assert overshoot(sphere[None], box.vertices) == pytest.approx(sphere[3] - 0.05, rel=0, abs=1e-12)


def test_a_cylinder_is_covered_and_more_spheres_reach_less_far_beyond_it() -> None:
    cylinder = trimesh.creation.cylinder(radius=0.05, height=0.4, sections=32)
    reach = []
    for most in (1, 4, 12):
        spheres = fit_spheres(cylinder.vertices, cylinder.faces, most)
        assert np.all(_gaps(spheres, cylinder.vertices) <= CONTAINED)
        reach.append(overshoot(spheres, cylinder.vertices))
    # one sphere holds the 0.4 m rod: radius √(0.2² + 0.05²) to the rims, reaching that beyond the hull's side facets,
    # which stand at the 32-gon's apothem 0.05 cos(π/32) from the axis
    by_hand = np.hypot(0.2, 0.05) - 0.05 * np.cos(np.pi / 32)
    assert reach[0] == pytest.approx(by_hand, rel=0, abs=1e-6)  # the enclosing ball's iterations: within 1e-6 m
    assert reach[2] < reach[1] < reach[0]


@pytest.mark.parametrize("name", ["hand"])
def test_the_overshoot_is_the_farthest_sampled_sphere_point_from_the_hull(name: str) -> None:
    mesh = trimesh.load(COLLISION / f"{name}.stl", force="mesh")
    spheres = fit_spheres(mesh.vertices, mesh.faces, 8)
    exact = overshoot(spheres, mesh.vertices)
    # brute force: points on every sphere's surface, their distance to the hull (trimesh's closest points, an
    # independent computation: triangles, not the facets' planes)
    hull = mesh.convex_hull
    u = np.random.default_rng(5).normal(size=(4000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    points = (spheres[:, None, :3] + spheres[:, None, 3:] * u[None]).reshape(-1, 3)
    outside = ~hull.contains(points)
    _, distance, _ = trimesh.proximity.closest_point(hull, points[outside])
    brute = float(distance.max())
    # sampled: at most the exact reach, and within ~1 mm of it (4000 directions per sphere: ~3° apart, r ≤ 0.08 m)
    assert brute <= exact + 1e-9 and exact - brute < 1e-3
