"""Signed distances of primitive pairs against exact closest-point solutions, brute-force sampling and analytic
cases; the batched distance matrix against its own loop; its gradients against central differences."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear
from scipy.spatial import ConvexHull, cKDTree
from scipy.spatial.transform import Rotation

from trajplan.robot.collision import (
    Boxes,
    Capsules,
    Obstacles,
    Spheres,
    capsule_box_distance,
    capsule_capsule_distance,
    primitive_distances,
    segment_parameters,
    sphere_box_distance,
    sphere_capsule_distance,
    sphere_sphere_distance,
)

# The references below solve the closest-point problem as a bounded least-squares problem with BVLS (an exact active
# set method) or read the penetration depth off Qhull's facets: both are exact up to rounding (~1e-15 m here), so
# 1e-9 m is far inside the 1e-6 m and still catches any wrong branch (errors of a wrong branch are ~1e-2 m).
EXACT = 1e-9  # m


def _closest(A: np.ndarray, y: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    """min ‖A z − y‖ over lower ≤ z ≤ upper (BVLS)."""
    return float(np.linalg.norm(A @ lsq_linear(A, y, bounds=(lower, upper), method="bvls", tol=1e-15).x - y))


def _ref_segment_segment(a, b, c, d) -> float:
    return _closest(np.column_stack([b - a, c - d]), c - a, np.zeros(2), np.ones(2))


def _ref_point_segment(p, a, b) -> float:
    return _closest((b - a)[:, None], p - a, np.zeros(1), np.ones(1))


def _box_vertices(center, half, rotation) -> np.ndarray:
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
    return center + (signs * half) @ rotation.T


def _ref_segment_box(a, b, center, half, rotation) -> float:
    """Signed distance of segment [a, b] to the box: BVLS apart, Qhull depth of the origin in box ⊖ segment inside."""
    # z = (u, t): box point center + R diag(h) u, u ∈ [-1, 1]³; segment point a + t (b − a), t ∈ [0, 1]
    A = np.column_stack([rotation * half, a - b])
    gap = _closest(A, a - center, np.array([-1.0, -1, -1, 0]), np.ones(4))
    if gap > 1e-12:
        return gap
    points = (_box_vertices(center, half, rotation)[:, None, :] - np.stack([a, b])[None]).reshape(-1, 3)
    hull = ConvexHull(points)
    return float(np.max(hull.equations[:, 3]))  # n·x + offset ≤ 0 inside: −depth = max offset


def _random_box(rng):
    return rng.uniform(-0.5, 0.5, 3), rng.uniform(0.05, 0.6, 3), Rotation.random(random_state=rng).as_matrix()


def _sample_segment(a, b, n=400):
    return a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)


def _sample_box_surface(center, half, rotation, n=60):
    g = np.linspace(-1.0, 1.0, n)
    u, v = (x.ravel() for x in np.meshgrid(g, g))
    faces = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            local = np.zeros((u.size, 3))
            local[:, axis] = sign
            local[:, (axis + 1) % 3], local[:, (axis + 2) % 3] = u, v
            faces.append(local)
    return center + (np.concatenate(faces) * half) @ rotation.T


def _sampled(points, others) -> float:
    return float(np.min(cKDTree(others).query(points)[0]))


def test_sphere_sphere_is_centre_distance_minus_radii() -> None:
    rng = np.random.default_rng(1)
    c1, c2 = rng.normal(size=(2, 50, 3))
    r1, r2 = rng.uniform(0.0, 1.0, (2, 50))
    expected = np.linalg.norm(c1 - c2, axis=-1) - r1 - r2
    np.testing.assert_allclose(sphere_sphere_distance(c1, r1, c2, r2), expected, rtol=0, atol=1e-15)
    # touching, penetrating by 0.3 m, concentric
    x = np.array([1.0, 0.0, 0.0])
    assert sphere_sphere_distance(np.zeros(3), 0.4, x, 0.6) == pytest.approx(0.0, abs=1e-15)
    assert sphere_sphere_distance(np.zeros(3), 0.5, x, 0.8) == pytest.approx(-0.3, abs=1e-15)
    assert sphere_sphere_distance(x, 0.5, x, 0.8) == pytest.approx(-1.3, abs=1e-15)


def test_segment_segment_matches_exact_closest_points_and_sampling() -> None:
    rng = np.random.default_rng(2)
    a, b, c, d = rng.normal(size=(4, 300, 3))
    r1, r2 = rng.uniform(0.0, 0.3, (2, 300))
    got = capsule_capsule_distance(a, b, r1, c, d, r2)
    ref = np.array([_ref_segment_segment(*x) for x in zip(a, b, c, d)]) - r1 - r2
    np.testing.assert_allclose(got, ref, rtol=0, atol=EXACT)
    # the closest points it returns realise that distance
    st = segment_parameters(a, b, c, d)
    gap = np.linalg.norm(a + st[:, :1] * (b - a) - c - st[:, 1:] * (d - c), axis=-1)
    np.testing.assert_allclose(gap - r1 - r2, ref, rtol=0, atol=EXACT)
    # brute force: sampled pairs never come closer, and come within the sampling step (|d| / 399 per segment)
    for k in range(5):
        sampled = _sampled(_sample_segment(a[k], b[k]), _sample_segment(c[k], d[k])) - r1[k] - r2[k]
        step = (np.linalg.norm(b[k] - a[k]) + np.linalg.norm(d[k] - c[k])) / 399
        assert got[k] - 1e-12 <= sampled <= got[k] + step


def test_capsule_capsule_parallel_crossing_and_degenerate() -> None:
    ex, ey, ez = np.eye(3)
    o = np.zeros(3)
    # collinear and overlapping: the cores meet; collinear with a 0.5 m gap; parallel 0.3 m apart; anti-parallel
    assert capsule_capsule_distance(o, 2 * ex, 0.1, ex, 3 * ex, 0.1) == pytest.approx(-0.2, abs=1e-15)
    assert capsule_capsule_distance(o, ex, 0.1, 1.5 * ex, 3 * ex, 0.1) == pytest.approx(0.3, abs=1e-15)
    assert capsule_capsule_distance(o, ex, 0.0, 0.3 * ey - ex, 0.3 * ey + 0.5 * ex, 0.0) == pytest.approx(0.3)
    assert capsule_capsule_distance(o, ex, 0.0, 0.3 * ez + 2 * ex, 0.3 * ez + 0.5 * ex, 0.0) == pytest.approx(0.3)
    # nearly parallel (1e-9 rad): still the exact distance
    tilt = np.array([1.0, 1e-9, 0.0])
    assert capsule_capsule_distance(o, ex, 0.0, 0.3 * ey, 0.3 * ey + 2 * tilt, 0.0) == pytest.approx(0.3, abs=EXACT)
    # crossing segments: the whole sum of the radii is the penetration depth
    assert capsule_capsule_distance(-ex, ex, 0.2, -ey, ey, 0.3) == pytest.approx(-0.5, abs=1e-15)
    # touching after offsetting the crossing along the common normal by r1 + r2
    assert capsule_capsule_distance(-ex, ex, 0.2, -ey + 0.5 * ez, ey + 0.5 * ez, 0.3) == pytest.approx(0, abs=1e-15)
    # zero-length segments become spheres, on either side and on both
    rng = np.random.default_rng(3)
    p, q, a, b = rng.normal(size=(4, 40, 3))
    np.testing.assert_allclose(
        capsule_capsule_distance(p, p, 0.1, a, b, 0.2), sphere_capsule_distance(p, 0.1, a, b, 0.2), rtol=0, atol=1e-15
    )
    np.testing.assert_allclose(
        capsule_capsule_distance(a, b, 0.2, p, p, 0.1), sphere_capsule_distance(p, 0.1, a, b, 0.2), rtol=0, atol=1e-15
    )
    np.testing.assert_allclose(
        capsule_capsule_distance(p, p, 0.1, q, q, 0.2), sphere_sphere_distance(p, 0.1, q, 0.2), rtol=0, atol=1e-15
    )


def test_sphere_capsule_matches_exact_closest_point() -> None:
    rng = np.random.default_rng(4)
    p, a, b = rng.normal(size=(3, 200, 3))
    r1, r2 = rng.uniform(0.0, 0.5, (2, 200))
    ref = np.array([_ref_point_segment(*x) for x in zip(p, a, b)]) - r1 - r2
    np.testing.assert_allclose(sphere_capsule_distance(p, r1, a, b, r2), ref, rtol=0, atol=EXACT)
    ex = np.eye(3)[0]
    # centre on the axis (penetration = both radii), beyond an end, touching the side
    assert sphere_capsule_distance(0.5 * ex, 0.1, np.zeros(3), ex, 0.2) == pytest.approx(-0.3, abs=1e-15)
    assert sphere_capsule_distance(2.0 * ex, 0.1, np.zeros(3), ex, 0.2) == pytest.approx(0.7, abs=1e-15)
    assert sphere_capsule_distance(np.array([0.5, 0.3, 0]), 0.1, np.zeros(3), ex, 0.2) == pytest.approx(0, abs=1e-15)


def test_sphere_box_matches_exact_references() -> None:
    rng = np.random.default_rng(5)
    for _ in range(100):
        center, half, rotation = _random_box(rng)
        p, r = rng.uniform(-1.5, 1.5, 3), rng.uniform(0.0, 0.3)
        ref = _ref_segment_box(p, p, center, half, rotation) - r
        assert sphere_box_distance(p, r, center, half, rotation) == pytest.approx(ref, abs=EXACT)
    # axis-aligned closed forms: outside a face, an edge, a corner; inside, nearest face 0.1 m away
    h, eye = np.array([1.0, 2.0, 3.0]), np.eye(3)
    for point, expected in [([1.5, 0, 0], 0.5), ([2, 3, 0], np.sqrt(2)), ([2, 3, 4], np.sqrt(3)), ([0.9, 0, 0], -0.1)]:
        assert sphere_box_distance(np.array(point, float), 0.2, np.zeros(3), h, eye) == pytest.approx(expected - 0.2)
    # touching a rotated box's face from outside
    center, half, rotation = _random_box(rng)
    touching = center + rotation @ np.array([half[0] + 0.25, 0.3 * half[1], -0.2 * half[2]])
    assert sphere_box_distance(touching, 0.25, center, half, rotation) == pytest.approx(0.0, abs=1e-14)


def test_capsule_box_matches_exact_references_and_sampling() -> None:
    rng = np.random.default_rng(6)
    n_inside = 0
    for k in range(150):
        center, half, rotation = _random_box(rng)
        a, b = rng.uniform(-1.2, 1.2, (2, 3))
        r = rng.uniform(0.0, 0.2)
        ref = _ref_segment_box(a, b, center, half, rotation)
        n_inside += ref < 0
        assert capsule_box_distance(a, b, r, center, half, rotation) == pytest.approx(ref - r, abs=EXACT)
        if k < 4 and ref > 0:  # brute force: the sampled pairs never come closer, and come within the grid step
            got = capsule_box_distance(a, b, 0.0, center, half, rotation)
            sampled = _sampled(_sample_segment(a, b), _sample_box_surface(center, half, rotation))
            step = np.linalg.norm(b - a) / 399 + np.linalg.norm(2 * half / 59)
            assert got - 1e-12 <= sampled <= got + step
    assert 20 < n_inside < 130  # both branches were exercised


def test_capsule_box_touching_parallel_degenerate() -> None:
    h, eye, o = np.array([1.0, 2.0, 3.0]), np.eye(3), np.zeros(3)
    ex, ey, ez = eye
    # parallel to a face, 0.1 m above it (touching with r = 0.1); through the box along an axis; along an edge
    assert capsule_box_distance(np.array([1.1, -1, 0]), np.array([1.1, 1, 0]), 0.1, o, h, eye) == pytest.approx(0)
    assert capsule_box_distance(-5 * ez, 5 * ez, 0.1, o, h, eye) == pytest.approx(-1.1, abs=1e-15)
    assert capsule_box_distance(np.array([1, 2, -5.0]), np.array([1, 2, 5.0]), 0.1, o, h, eye) == pytest.approx(-0.1)
    # off a corner, diagonal segment: distance from the corner (1, 2, 3) to the line x + y = 4, z = 3
    a, b = np.array([3.0, 1.0, 3.0]), np.array([1.0, 3.0, 3.0])
    assert capsule_box_distance(a, b, 0.0, o, h, eye) == pytest.approx(np.sqrt(2) / 2, abs=1e-15)
    # a zero-length capsule is a sphere; a segment through the box near an edge (an edge facet of box ⊖ segment)
    rng = np.random.default_rng(7)
    for _ in range(20):
        center, half, rotation = _random_box(rng)
        p = rng.uniform(-1.0, 1.0, 3)
        assert capsule_box_distance(p, p, 0.1, center, half, rotation) == pytest.approx(
            sphere_box_distance(p, 0.1, center, half, rotation), abs=1e-15
        )
    a, b = np.array([0.9, -3.0, 2.0]), np.array([0.7, 3.0, 3.5])
    ref = _ref_segment_box(a, b, o, h, eye)
    assert ref < 0 and capsule_box_distance(a, b, 0.0, o, h, eye) == pytest.approx(ref, abs=EXACT)


def test_batch_axes_broadcast_like_the_scalar_calls() -> None:
    rng = np.random.default_rng(8)
    a, b = rng.normal(size=(2, 4, 5, 3))
    r = rng.uniform(0.0, 0.2, (4, 5))
    center, half = rng.normal(size=(5, 3)), rng.uniform(0.1, 0.5, (5, 3))
    rotation = Rotation.random(5, random_state=rng).as_matrix()
    got = capsule_box_distance(a, b, r, center, half, rotation)
    assert got.shape == (4, 5)
    loop = [
        [capsule_box_distance(a[i, j], b[i, j], r[i, j], center[j], half[j], rotation[j]) for j in range(5)]
        for i in range(4)
    ]
    np.testing.assert_allclose(got, np.array(loop), rtol=0, atol=1e-15)
    c, d = rng.normal(size=(2, 5, 3))
    got = capsule_capsule_distance(a, b, r, c, d, 0.1)
    loop = [[capsule_capsule_distance(a[i, j], b[i, j], r[i, j], c[j], d[j], 0.1) for j in range(5)] for i in range(4)]
    np.testing.assert_allclose(got, np.array(loop), rtol=0, atol=1e-15)
    assert segment_parameters(a, b, c, d).shape == (4, 5, 2)


def _scene(rng):
    n_samples, n_s, n_c = 6, 3, 4
    spheres = Spheres(center=rng.uniform(-1, 1, (n_samples, n_s, 3)), radius=rng.uniform(0.05, 0.2, n_s))
    capsules = Capsules(
        a=rng.uniform(-1, 1, (n_samples, n_c, 3)),
        b=rng.uniform(-1, 1, (n_samples, n_c, 3)),
        radius=rng.uniform(0.05, 0.2, n_c),
    )
    obstacles = Obstacles(
        spheres=Spheres(center=rng.uniform(-1, 1, (2, 3)), radius=rng.uniform(0.1, 0.3, 2)),
        boxes=Boxes(
            center=rng.uniform(-0.5, 0.5, (3, 3)),
            half_size=rng.uniform(0.1, 0.5, (3, 3)),
            rotation=Rotation.random(3, random_state=rng).as_matrix(),
        ),
        capsules=Capsules(a=rng.uniform(-1, 1, (2, 3)), b=rng.uniform(-1, 1, (2, 3)), radius=rng.uniform(0.1, 0.3, 2)),
    )
    return spheres, capsules, obstacles


def _pairwise_loop(spheres, capsules, obstacles) -> np.ndarray:
    """The distance matrix from the pair functions, one pair at a time."""
    o = obstacles

    def row(sample, kind, j):
        if kind == "sphere":
            p, r = spheres.center[sample, j], spheres.radius[j]
            return (
                [sphere_sphere_distance(p, r, c, q) for c, q in zip(o.spheres.center, o.spheres.radius)]
                + [sphere_box_distance(p, r, *x) for x in zip(o.boxes.center, o.boxes.half_size, o.boxes.rotation)]
                + [sphere_capsule_distance(p, r, *x) for x in zip(o.capsules.a, o.capsules.b, o.capsules.radius)]
            )
        a, b, r = capsules.a[sample, j], capsules.b[sample, j], capsules.radius[j]
        return (
            [sphere_capsule_distance(c, q, a, b, r) for c, q in zip(o.spheres.center, o.spheres.radius)]
            + [capsule_box_distance(a, b, r, *x) for x in zip(o.boxes.center, o.boxes.half_size, o.boxes.rotation)]
            + [capsule_capsule_distance(a, b, r, *x) for x in zip(o.capsules.a, o.capsules.b, o.capsules.radius)]
        )

    n_samples = spheres.center.shape[0]
    rows = [("sphere", j) for j in range(spheres.center.shape[1])] + [
        ("capsule", j) for j in range(capsules.a.shape[1])
    ]
    return np.array([[row(sample, kind, j) for kind, j in rows] for sample in range(n_samples)])


def test_distance_matrix_matches_the_pair_functions() -> None:
    spheres, capsules, obstacles = _scene(np.random.default_rng(9))
    result = primitive_distances(spheres, capsules, obstacles)
    assert result.sphere.shape == (6, 3, 7) and result.capsule.shape == (6, 4, 7)
    assert result.sphere_gradient.shape == (6, 3, 7, 3) and result.capsule_gradient_b.shape == (6, 4, 7, 3)
    assert result.distance.shape == (6, 7, 7)
    np.testing.assert_allclose(result.distance, _pairwise_loop(spheres, capsules, obstacles), rtol=0, atol=1e-15)
    # obstacles of one kind only, and none
    only_boxes = primitive_distances(spheres, capsules, Obstacles(boxes=obstacles.boxes))
    np.testing.assert_array_equal(only_boxes.distance, result.distance[..., 2:5])
    assert primitive_distances(spheres, capsules, Obstacles()).distance.shape == (6, 7, 0)


def _moved(spheres, capsules, obstacles, center=None, a=None, b=None):
    """The distances with the robot's sphere centres or capsule end points replaced."""
    center = spheres.center if center is None else center
    a = capsules.a if a is None else a
    b = capsules.b if b is None else b
    return primitive_distances(Spheres(center, spheres.radius), Capsules(a, b, capsules.radius), obstacles)


def test_gradients_match_central_differences() -> None:
    rng = np.random.default_rng(10)
    step = 1e-6  # m: truncation error ~ step² · curvature (< 1e-10 here) and rounding ~ 1e-16 / step = 1e-10
    for _ in range(3):
        spheres, capsules, obstacles = _scene(rng)
        result = primitive_distances(spheres, capsules, obstacles)
        # penetrating pairs, of the box branch too, are among those checked
        assert np.sum(result.distance < 0) > 5 and np.sum(result.distance[..., 2:5] < 0) > 2
        for axis in range(3):
            shift = np.zeros(3)
            shift[axis] = step

            numeric = (
                _moved(spheres, capsules, obstacles, center=spheres.center + shift).sphere
                - _moved(spheres, capsules, obstacles, center=spheres.center - shift).sphere
            ) / (2 * step)
            np.testing.assert_allclose(result.sphere_gradient[..., axis], numeric, rtol=0, atol=1e-6)
            for name, key in (("capsule_gradient_a", "a"), ("capsule_gradient_b", "b")):
                base = getattr(capsules, key)
                numeric = (
                    _moved(spheres, capsules, obstacles, **{key: base + shift}).capsule
                    - _moved(spheres, capsules, obstacles, **{key: base - shift}).capsule
                ) / (2 * step)
                np.testing.assert_allclose(getattr(result, name)[..., axis], numeric, rtol=0, atol=1e-6)


def test_gradients_inside_a_box_match_central_differences() -> None:
    # Long capsules through the box: the depth is set by an edge facet of box ⊖ segment, where the gradient
    # follows the segment's point on the box edge's common normal (s strictly inside (0, 1)).
    rng = np.random.default_rng(11)
    rotation = Rotation.random(random_state=rng).as_matrix()
    boxes = Boxes(center=np.zeros((1, 3)), half_size=np.array([[0.3, 0.4, 0.5]]), rotation=rotation[None])
    a = rng.uniform(-0.25, 0.25, (200, 1, 3)) + np.array([0.0, -2.0, 0.0]) @ rotation.T
    b = rng.uniform(-0.25, 0.25, (200, 1, 3)) + np.array([0.0, 2.0, 0.0]) @ rotation.T
    no_spheres = Spheres(center=np.zeros((200, 0, 3)), radius=np.zeros(0))
    obstacles = Obstacles(boxes=boxes)
    result = primitive_distances(no_spheres, Capsules(a, b, np.array([0.05])), obstacles)
    assert np.all(result.capsule < 0)
    step = 1e-6
    for axis in range(3):
        shift = np.zeros(3)
        shift[axis] = step
        for name, moved in (
            ("capsule_gradient_a", lambda x: Capsules(a + x, b, np.array([0.05]))),
            ("capsule_gradient_b", lambda x: Capsules(a, b + x, np.array([0.05]))),
        ):
            numeric = (
                primitive_distances(no_spheres, moved(shift), obstacles).capsule
                - primitive_distances(no_spheres, moved(-shift), obstacles).capsule
            ) / (2 * step)
            np.testing.assert_allclose(getattr(result, name)[..., axis], numeric, rtol=0, atol=1e-6)
