"""Signed distances of robot spheres and capsules to solid cylinders (trajplan/robot/collision.py) against brute-force
sampling of both shapes, analytic cases and Qhull's penetration depth; their gradients against central differences;
the broad phase against all pairs on scenes with cylinders."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull, cKDTree

from trajplan.robot.collision import (
    Boxes,
    Capsules,
    Cylinders,
    Obstacles,
    Spheres,
    capsule_cylinder_distance,
    near_distances,
    primitive_distances,
    sphere_cylinder_distance,
)


def _frame(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing the unit axis u to an orthonormal frame."""
    p1 = np.cross(u, np.eye(3)[int(np.argmin(np.abs(u)))])
    p1 /= np.linalg.norm(p1)
    return p1, np.cross(u, p1)


def _random_cylinders(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    a = rng.uniform(-0.3, 0.3, (n, 3))
    return a, a + rng.normal(size=(n, 3)) * 0.3, rng.uniform(0.05, 0.3, n)


def _solid(a: np.ndarray, b: np.ndarray, radius: float, n_around: int, n_along: int) -> np.ndarray:
    """Points on the cylinder's surface: its side, both end discs and both rims, on a polar grid."""
    length = np.linalg.norm(b - a)
    u = (b - a) / length
    p1, p2 = _frame(u)
    angle = np.linspace(0.0, 2 * np.pi, n_around, endpoint=False)
    ring = np.cos(angle)[:, None] * p1 + np.sin(angle)[:, None] * p2
    along = np.linspace(0.0, length, n_along)
    side = a + along[:, None, None] * u + radius * ring
    radii = np.linspace(0.0, radius, n_along // 2)
    discs = [end + radii[:, None, None] * ring for end in (a, b)]
    return np.concatenate([side.reshape(-1, 3), *(d.reshape(-1, 3) for d in discs)])


def _inside(points: np.ndarray, a: np.ndarray, b: np.ndarray, radius: float) -> np.ndarray:
    u = (b - a) / np.linalg.norm(b - a)
    z = (points - 0.5 * (a + b)) @ u
    rho = np.linalg.norm(points - 0.5 * (a + b) - z[:, None] * u, axis=1)
    return (np.abs(z) <= 0.5 * np.linalg.norm(b - a)) & (rho <= radius)


AROUND, ALONG = 360, 200  # the surface grid of the brute-force references


def _grid_step(a: np.ndarray, b: np.ndarray, radius: float) -> float:
    """The largest spacing of `_solid`'s grid: any surface point is within it of a sample."""
    return max(2 * np.pi * radius / AROUND, np.linalg.norm(b - a) / (ALONG - 1), radius / (ALONG // 2 - 1))


def _qhull_depth(a, b, radius, seg_a, seg_b, n_around: int = 1000) -> float:
    """The depth of the origin in cylinder ⊖ segment: Qhull on the rims' points less the segment's ends."""
    u = (b - a) / np.linalg.norm(b - a)
    p1, p2 = _frame(u)
    angle = np.linspace(0.0, 2 * np.pi, n_around, endpoint=False)
    rims = np.concatenate([end + radius * (np.cos(angle)[:, None] * p1 + np.sin(angle)[:, None] * p2)
                           for end in (a, b)])  # fmt: skip
    hull = ConvexHull((rims[:, None, :] - np.stack([seg_a, seg_b])[None]).reshape(-1, 3))
    return float(-np.max(hull.equations[:, 3]))  # n·x + offset ≤ 0 inside: the depth is −(largest offset)


# The inscribed polygon of n sides is within r (1 − cos(π/n)) of the circle: 1000 sides, ≤ 1.5e-6 m for r ≤ 0.3 m.
QHULL = 1.5e-6  # m


def test_sphere_cylinder_analytic_cases() -> None:
    a, b, r = np.zeros(3), np.array([0.0, 0.0, 2.0]), 0.5  # axis z from 0 to 2, radius 0.5
    cases = [
        ([1.5, 0.0, 1.0], 1.0),  # beside the side
        ([0.0, 0.3, 3.0], 1.0),  # above the top cap, over the disc
        ([0.0, 3.5, 6.0], 5.0),  # beyond the top rim (0, 0.5, 2): (3, 4) from it
        ([0.2, 0.0, 1.0], -0.3),  # inside, nearer the side
        ([0.0, 0.0, 1.8], -0.2),  # inside, nearer the top cap
        ([0.0, 0.0, 1.0], -0.5),  # on the axis: the side, 0.5 away
        ([0.5, 0.0, 2.0], 0.0),  # on the rim
    ]
    for center, expected in cases:
        # the same few operations as the formula by hand: rounding only, ~1e-16 m
        assert sphere_cylinder_distance(np.array(center), 0.1, a, b, r) == pytest.approx(expected - 0.1, abs=1e-14)


def test_sphere_cylinder_matches_brute_force_sampling() -> None:
    rng = np.random.default_rng(31)
    ca, cb, radius = _random_cylinders(rng, 40)
    centers = 0.5 * (ca + cb) + rng.normal(size=(40, 3)) * 0.3
    got = sphere_cylinder_distance(centers, 0.0, ca, cb, radius)
    assert np.sum(got < 0) >= 3 and np.sum(got > 0) >= 20
    for k in range(40):
        surface = _solid(ca[k], cb[k], radius[k], AROUND, ALONG)
        gap = float(cKDTree(surface).query(centers[k])[0])
        # |signed distance| is the distance to the surface, inside too: no sample is nearer (1e-12 m for rounding),
        # and the nearest surface point is within a grid step of one
        assert abs(got[k]) - 1e-12 <= gap <= abs(got[k]) + _grid_step(ca[k], cb[k], radius[k])
        assert (got[k] < 0) == _inside(centers[k][None], ca[k], cb[k], radius[k])[0]


def test_capsule_cylinder_apart_matches_brute_force_sampling() -> None:
    rng = np.random.default_rng(32)
    ca, cb, radius = _random_cylinders(rng, 60)
    a = rng.uniform(-1.0, 1.0, (60, 3))
    b = a + rng.normal(size=(60, 3)) * 0.4
    got = capsule_cylinder_distance(a, b, 0.0, ca, cb, radius)
    apart = np.flatnonzero(got > 0)
    assert apart.size >= 40
    for k in apart[:12]:
        segment = a[k] + np.linspace(0.0, 1.0, 1000)[:, None] * (b[k] - a[k])
        assert not _inside(segment, ca[k], cb[k], radius[k]).any()
        sampled = float(cKDTree(_solid(ca[k], cb[k], radius[k], AROUND, ALONG)).query(segment)[0].min())
        # sampled pairs never come closer than the exact distance (1e-12 for rounding), and come within the
        # sampling's reach: a surface grid step plus a segment step
        reach = _grid_step(ca[k], cb[k], radius[k]) + np.linalg.norm(b[k] - a[k]) / 999
        assert got[k] - 1e-12 <= sampled <= got[k] + reach


def test_capsule_cylinder_agrees_with_an_exact_line_search() -> None:
    # The minimum over t of the exact point distance (itself exact, `test_sphere_cylinder_*`), found by bounded
    # Brent on a fine grid's best bracket, to 1e-12 m: the bisection's bound is |b − a|·1.1e-13 m.
    from scipy.optimize import minimize_scalar

    rng = np.random.default_rng(33)
    ca, cb, radius = _random_cylinders(rng, 200)
    a = rng.uniform(-1.0, 1.0, (200, 3))
    b = a + rng.normal(size=(200, 3)) * 0.4
    got = capsule_cylinder_distance(a, b, 0.02, ca, cb, radius)
    checked = 0
    for k in np.flatnonzero(got > 0)[:60]:

        def phi(t: float, k: int = k) -> float:
            return float(sphere_cylinder_distance(a[k] + t * (b[k] - a[k]), 0.02, ca[k], cb[k], radius[k]))

        grid = np.linspace(0.0, 1.0, 201)
        j = int(np.argmin([phi(t) for t in grid]))
        lo, hi = grid[max(j - 1, 0)], grid[min(j + 1, 200)]
        best = minimize_scalar(phi, bounds=(lo, hi), method="bounded", options={"xatol": 1e-12}).fun
        best = min(best, phi(lo), phi(hi))
        assert got[k] == pytest.approx(best, abs=1e-11)  # Brent's xatol 1e-12 in t, |b − a| < 2 m: ≤ 2e-12 m
        checked += 1
    assert checked == 60


def test_capsule_cylinder_overlap_is_never_below_the_penetration_depth() -> None:
    rng = np.random.default_rng(34)
    ca, cb, radius = _random_cylinders(rng, 400)
    center = 0.5 * (ca + cb)
    a = center + rng.normal(size=(400, 3)) * 0.3
    b = a + rng.normal(size=(400, 3)) * 0.4
    got = capsule_cylinder_distance(a, b, 0.0, ca, cb, radius)
    overlap = np.flatnonzero(got < 0)
    assert overlap.size >= 60
    excess = []
    for k in overlap[:40]:
        # the sign: some point of the segment is inside (by the exact point distance, checked above; an overlap
        # may be too shallow for a grid of the segment to catch)
        segment = a[k] + np.linspace(0.0, 1.0, 20001)[:, None] * (b[k] - a[k])
        assert sphere_cylinder_distance(segment, 0.0, ca[k], cb[k], radius[k]).min() < 0
        depth = _qhull_depth(ca[k], cb[k], radius[k], a[k], b[k])
        # Qhull's depth is at most QHULL below the exact one; ours is never below the exact one
        assert -got[k] >= depth - 1e-12
        excess.append(-got[k] - depth)
    # exact (to Qhull's polygon) in most cases: a cap or the side sets the depth
    assert np.mean(np.array(excess) <= QHULL) > 0.7


def test_capsule_cylinder_overlap_analytic_and_vanishing() -> None:
    a_cyl, b_cyl, r = np.array([0.0, 0.0, -1.0]), np.array([0.0, 0.0, 1.0]), 0.5
    # A segment through the side, normal to the axis, at height z and offset e from the axis: pushed out sideways
    # by r − e or along the axis by 1 − |z|, whichever is less.
    for z, e in [(0.0, 0.1), (0.7, 0.1), (-0.9, 0.4), (0.2, 0.45)]:
        d = capsule_cylinder_distance(np.array([-2.0, e, z]), np.array([2.0, e, z]), 0.0, a_cyl, b_cyl, r)
        assert d == pytest.approx(-min(r - e, 1.0 - abs(z)), abs=1e-14)
    # A segment crossing the rim at 45°, moved out along its normal: the value tends to 0 with the overlap and is
    # positive once apart (the zero crossing is exact).
    rim = np.array([0.5, 0.0, 1.0])
    normal = np.array([1.0, 0.0, 1.0]) / np.sqrt(2)
    along = np.array([0.0, 1.0, 0.0])
    values = []
    for shift in [-1e-3, -1e-6, 0.0, 1e-6, 1e-3]:
        middle = rim + shift * normal
        values.append(capsule_cylinder_distance(middle - 0.3 * along, middle + 0.3 * along, 0.0, a_cyl, b_cyl, r))
    assert values[0] < values[1] < 0.0 <= values[2] < values[3] < values[4]
    assert abs(values[1]) < 1e-5 and values[3] == pytest.approx(1e-6, abs=1e-12)


def _moved_capsules(a, b, radius, obstacles):
    no_spheres = Spheres(np.zeros((*a.shape[:-2], 0, 3)), np.zeros(0))
    return primitive_distances(no_spheres, Capsules(a, b, radius), obstacles)


def test_cylinder_gradients_match_central_differences() -> None:
    rng = np.random.default_rng(35)
    ca, cb, radius = _random_cylinders(rng, 4)
    obstacles = Obstacles(cylinders=Cylinders(ca, cb, radius))
    centers = rng.uniform(-0.8, 0.8, (50, 3, 3))
    sphere_radius = np.array([0.02, 0.05, 0.1])
    a = rng.uniform(-0.9, 0.9, (50, 2, 3))
    b = a + rng.normal(size=(50, 2, 3)) * 0.3
    capsule_radius = np.array([0.03, 0.06])
    result = primitive_distances(Spheres(centers, sphere_radius), Capsules(a, b, capsule_radius), obstacles)
    assert np.sum(result.sphere < 0) > 5  # the inside branch of the spheres is among those checked
    step = 1e-6  # m: truncation ~ step² · curvature (< 1e-9 here away from the rims) and rounding ~1e-16 / step
    for axis in range(3):
        shift = np.zeros(3)
        shift[axis] = step
        numeric = (
            primitive_distances(
                Spheres(centers + shift, sphere_radius), Capsules(a, b, capsule_radius), obstacles
            ).sphere
            - primitive_distances(
                Spheres(centers - shift, sphere_radius), Capsules(a, b, capsule_radius), obstacles
            ).sphere
        ) / (2 * step)
        np.testing.assert_allclose(result.sphere_gradient[..., axis], numeric, rtol=0, atol=1e-6)
        # capsules apart: the envelope theorem at the exact closest points
        apart = result.capsule > 1e-3
        for name, moved in (("capsule_gradient_a", lambda x: (a + x, b)), ("capsule_gradient_b", lambda x: (a, b + x))):
            numeric = (
                _moved_capsules(*moved(shift), capsule_radius, obstacles).capsule
                - _moved_capsules(*moved(-shift), capsule_radius, obstacles).capsule
            ) / (2 * step)
            np.testing.assert_allclose(getattr(result, name)[..., axis][apart], numeric[apart], rtol=0, atol=1e-6)


def test_gradient_through_the_side_matches_central_differences() -> None:
    # Segments across the cylinder, normal to its axis near mid-height: the side sets the depth (exact there).
    rng = np.random.default_rng(36)
    obstacles = Obstacles(
        cylinders=Cylinders(np.array([[0.0, 0.0, -1.0]]), np.array([[0.0, 0.0, 1.0]]), np.array([0.5]))
    )
    offset = rng.uniform(-0.3, 0.3, (100, 1, 3)) * np.array([0.0, 1.0, 1.0])
    a = offset + np.array([-2.0, 0.0, 0.0]) + rng.uniform(-0.1, 0.1, (100, 1, 3))
    b = offset + np.array([2.0, 0.0, 0.0]) + rng.uniform(-0.1, 0.1, (100, 1, 3))
    r = np.array([0.02])
    result = _moved_capsules(a, b, r, obstacles)
    assert np.all(result.capsule < 0)
    step = 1e-6
    for axis in range(3):
        shift = np.zeros(3)
        shift[axis] = step
        total = (
            _moved_capsules(a + shift, b + shift, r, obstacles).capsule
            - _moved_capsules(a - shift, b - shift, r, obstacles).capsule
        ) / (2 * step)
        # a translation of the capsule moves the depth by n: the two gradients' sum
        gradient = result.capsule_gradient_a[..., axis] + result.capsule_gradient_b[..., axis]
        np.testing.assert_allclose(gradient, total, rtol=0, atol=1e-6)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("reach", [0.0, 0.3, None])
def test_the_broad_phase_with_cylinders_keeps_the_same_minimum(seed: int, reach: float | None) -> None:
    rng = np.random.default_rng(100 + seed)
    rotation = np.linalg.qr(rng.normal(size=(2, 3, 3)))[0]
    ca = rng.uniform(-2, 2, (4, 3))
    obstacles = Obstacles(
        spheres=Spheres(rng.uniform(-2, 2, (1, 3)), rng.uniform(0.05, 0.3, 1)),
        boxes=Boxes(rng.uniform(-2, 2, (2, 3)), rng.uniform(0.05, 0.4, (2, 3)), rotation),
        cylinders=Cylinders(ca, ca + rng.normal(size=(4, 3)) * 0.4, rng.uniform(0.02, 0.4, 4)),
    )
    n_s, n_c, batch = int(rng.integers(1, 5)), int(rng.integers(1, 5)), (5, 9)
    spheres = Spheres(rng.uniform(-2, 2, (*batch, n_s, 3)), rng.uniform(0.02, 0.2, n_s))
    capsules = Capsules(
        rng.uniform(-2, 2, (*batch, n_c, 3)), rng.uniform(-2, 2, (*batch, n_c, 3)), rng.uniform(0.02, 0.2, n_c)
    )
    every = primitive_distances(spheres, capsules, obstacles).distance
    assert every.shape == (*batch, n_s + n_c, 7)
    near = near_distances(spheres, capsules, obstacles, reach)
    threshold = every.min() if reach is None else reach
    # the same routines: equal to rounding where computed, a lower bound of at least the reach elsewhere
    exact = np.abs(near - every) <= 1e-12
    assert np.all(exact | (near >= threshold - 1e-12)) and np.all(near <= every + 1e-12)
    if reach is None:
        assert near.min() == pytest.approx(every.min(), abs=1e-12)
    np.testing.assert_array_equal(near_distances(spheres, capsules, obstacles, reach, chunk=5), near)
