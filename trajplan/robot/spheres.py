"""Spheres fitted to a collision mesh (README §Via points and obstacles): a conservative cover of its whole surface,
a bounded count, and how far it reaches beyond the mesh's convex hull.

The cover is exact, not padded: the mesh's triangles are first split until no edge is longer than a share of its
size, each small triangle is given to one sphere, and each sphere encloses every vertex of its triangles. A ball is
convex, so a triangle whose three vertices it holds lies inside it whole: every point of the surface (and so every
vertex) is inside a sphere. The spheres stand for chunks of the volume (k-means on points inside the convex hull,
seeded by farthest points), then move inward where that reaches less far beyond the hull. Nothing is random, so the
same mesh always gives bit-identical spheres.
"""

from __future__ import annotations

import numpy as np

# Edges of the split triangles, as a share of the mesh's bounding-box diagonal: a triangle that straddles two
# clusters makes its cluster's sphere at most this much larger than the cluster's own points need. 1/40 keeps the
# Panda's collision meshes (200-300 triangles each) at a few thousand small ones, fitted in ~0.3 s per link.
EDGE_SHARE = 1 / 40
LLOYD_ITERATIONS = 30  # k-means rounds: the Panda's links settle within ~15
# points of the grid whose points inside the hull are clustered: ~2 000 inside a link's hull, a few per sphere's chunk
GRID_POINTS = 4000
BALL_ITERATIONS = 64  # Bădoiu-Clarkson steps of each enclosing ball: within ~1/√64 of the least radius, then the best
# m: added to every radius so that a vertex on a sphere stays inside it whatever order its distance is summed in
# (the distances are ~0.1 m, their rounding ~1e-17 m)
ROUNDING = 1e-9


def fit_spheres(vertices: np.ndarray, faces: np.ndarray, most: int) -> np.ndarray:
    """Fit at most ``most`` spheres that together contain the whole surface of a triangle mesh.

    Parameters
    ----------
    vertices : array, shape (n_vertices, 3)
        m, finite.
    faces : array of int, shape (n_faces, 3)
        Indices into ``vertices``; at least one face.
    most : int
        The largest number of spheres, ≥ 1.

    Returns
    -------
    array, shape (k, 4)
        ``[x, y, z, r]`` per sphere, m, in the vertices' frame; 1 ≤ k ≤ ``most`` (clusters left empty are dropped).

    Notes
    -----
    Module docstring: the triangles split to ``EDGE_SHARE`` of the diagonal (`trimesh.remesh.subdivide_to_size`),
    k-means (`cluster`) on a grid of points inside the convex hull so that a sphere stands for a chunk of the volume
    (clusters of the surface alone give spheres centred on it, which reach a radius beyond it), each small triangle
    given to the nearest chunk, and each chunk's ball (`enclosing_ball`) moved inward where that reaches less far
    beyond the hull (`_reach_less`).
    """
    import trimesh.remesh  # with yourdfpy; imported here so that reading a result never pulls it in

    vertices = np.asarray(vertices, dtype=float).reshape(-1, 3)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    assert most >= 1 and faces.shape[0] >= 1, "fit_spheres: checked where the mesh is read"
    used = vertices[np.unique(faces)]
    low, high = used.min(axis=0), used.max(axis=0)
    diagonal = float(np.linalg.norm(high - low))
    if diagonal > 0:
        vertices, faces = trimesh.remesh.subdivide_to_size(vertices, faces, max_edge=EDGE_SHARE * diagonal, max_iter=20)
    triangles = vertices[faces]  # (n_faces, 3, 3)
    centroids = triangles.mean(axis=1)
    equations = _hull(used).equations
    inner = _inner_points(low, high, equations)
    if inner.shape[0] < most:  # a flat or tiny mesh: no volume to cut, so cluster its triangles themselves
        inner = centroids
    label = cluster(inner, most)
    chunks = np.stack([inner[label == j].mean(axis=0) for j in range(int(label.max()) + 1)])
    owner = np.argmin(np.linalg.norm(centroids[:, None, :] - chunks[None, :, :], axis=-1), axis=1)
    spheres = []
    for j in range(chunks.shape[0]):
        points = triangles[owner == j].reshape(-1, 3)
        if points.size:
            center, radius = _reach_less(points, equations, *enclosing_ball(points))
            spheres.append([*center, radius + ROUNDING])
    return np.array(spheres)


def _hull(points: np.ndarray) -> object:
    """scipy's ConvexHull of ``points``; of points on one plane or line, with Qhull's joggle (QJ, within ~1e-11)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        return ConvexHull(points)
    except QhullError:  # flat or degenerate: a plate, a single triangle
        return ConvexHull(points, qhull_options="QJ")


def _inner_points(low: np.ndarray, high: np.ndarray, equations: np.ndarray) -> np.ndarray:
    """The points of a regular grid of ~GRID_POINTS over the box [low, high] that lie inside the hull (n·x + d ≤ 0)."""
    extent = np.maximum(high - low, 1e-12)
    step = float(np.prod(extent) / GRID_POINTS) ** (1 / 3)
    axes = [np.arange(a + 0.5 * step, b, step) for a, b in zip(low, high, strict=True)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return grid[(grid @ equations[:, :3].T + equations[:, 3]).max(axis=1) <= 0]


def _reach_less(
    points: np.ndarray, equations: np.ndarray, center: np.ndarray, radius: float
) -> tuple[np.ndarray, float]:
    """Move a ball that holds ``points`` to where it reaches least beyond the hull: min over c of
    max |p − c| + max (n·c + d), a convex function of c (`overshoot`), by Nelder-Mead from ``center``.

    Returns the centre and the radius max |p − c| that holds every point: the ball stays a cover wherever it moves.
    """
    from scipy.optimize import minimize

    extreme = points[_hull(points).vertices] if points.shape[0] > 4 else points  # the farthest point is a vertex
    normals, offsets = equations[:, :3], equations[:, 3]

    def reach(c: np.ndarray) -> float:
        return float(np.linalg.norm(extreme - c, axis=1).max() + (normals @ c + offsets).max())

    # deterministic (no random start); tolerances of 1e-6 m, far below the overshoots of ~1e-2 m it trades
    found = minimize(reach, center, method="Nelder-Mead", options={"xatol": 1e-6, "fatol": 1e-7, "maxiter": 600})
    if not found.fun < reach(center):
        return center, radius
    return found.x, float(np.linalg.norm(points - found.x, axis=1).max())


def cluster(points: np.ndarray, most: int) -> np.ndarray:
    """Label each point with one of at most ``most`` clusters: Lloyd's k-means from farthest-point seeds.

    Parameters
    ----------
    points : array, shape (n_points, 3)
    most : int

    Returns
    -------
    array of int, shape (n_points,)
        Labels from 0; no randomness (ties go to the lowest index).
    """
    k = min(most, points.shape[0])
    seeds = [int(np.argmax(np.linalg.norm(points - points.mean(axis=0), axis=1)))]
    nearest = np.linalg.norm(points - points[seeds[0]], axis=1)
    for _ in range(k - 1):  # each seed the point farthest from those chosen: spread over the whole mesh
        seeds.append(int(np.argmax(nearest)))
        nearest = np.minimum(nearest, np.linalg.norm(points - points[seeds[-1]], axis=1))
    centers = points[seeds]
    label = np.zeros(points.shape[0], dtype=int)
    for _ in range(LLOYD_ITERATIONS):
        distance = np.linalg.norm(points[:, None, :] - centers[None, :, :], axis=-1)  # (n_points, k)
        new = np.argmin(distance, axis=1)
        if np.array_equal(new, label) and _ > 0:
            break
        label = new
        counts = np.bincount(label, minlength=k)
        sums = np.stack([np.bincount(label, weights=points[:, axis], minlength=k) for axis in range(3)], axis=-1)
        centers = np.where(counts[:, None] > 0, sums / np.maximum(counts, 1)[:, None], centers)
    return label


def enclosing_ball(points: np.ndarray) -> tuple[np.ndarray, float]:
    """A ball that contains ``points``: the least-radius of the centroid, the box centre and Bădoiu-Clarkson's steps.

    Bădoiu & Clarkson 2003 ("Smaller core-sets for balls"): c ← c + (p_far − c)/(i + 1) approaches the least
    enclosing ball's centre; the radius is the exact farthest distance from the centre returned.

    Parameters
    ----------
    points : array, shape (n_points, 3)

    Returns
    -------
    center : array, shape (3,)
    radius : float
        max |p − center| over the points.
    """
    candidates = [points.mean(axis=0), 0.5 * (points.min(axis=0) + points.max(axis=0))]
    best, best_radius = candidates[0], np.inf
    for center in candidates:
        radius = float(np.linalg.norm(points - center, axis=1).max())
        if radius < best_radius:
            best, best_radius = center, radius
    center = best
    for i in range(1, BALL_ITERATIONS + 1):
        distance = np.linalg.norm(points - center, axis=1)
        far = int(np.argmax(distance))
        if distance[far] < best_radius:
            best, best_radius = center, float(distance[far])
        center = center + (points[far] - center) / (i + 1)
    return best, best_radius


def overshoot(spheres: np.ndarray, vertices: np.ndarray) -> float:
    """How far the spheres reach beyond the convex hull of ``vertices`` at most, m (≥ 0).

    The farthest point of a ball B(c, r) from a convex polytope H is r + sd(c, H): for c inside, −sd is c's distance
    to H's boundary, min over facets of d − n·c, so the reach is max over facets of n·c + r − d; for c outside, sd is
    c's Euclidean distance to H (closest points on H's triangles), which the facets' planes only bound from below.

    Parameters
    ----------
    spheres : array, shape (k, 4)
        ``[x, y, z, r]``, m.
    vertices : array, shape (n_vertices, 3)
        m; the hull of points on one plane or line is taken with Qhull's joggle (QJ), within ~1e-11 of it.

    Returns
    -------
    float
        max over spheres of r + sd(c, H), clipped at 0.
    """
    import trimesh.triangles

    hull = _hull(np.asarray(vertices, dtype=float).reshape(-1, 3))
    normals, offsets = hull.equations[:, :3], hull.equations[:, 3]  # n·x + offset ≤ 0 inside, |n| = 1
    centers, radii = spheres[:, :3], spheres[:, 3]
    signed = (centers @ normals.T + offsets).max(axis=1)  # (k,)
    outside = np.flatnonzero(signed > 0)
    if outside.size:
        triangles = hull.points[hull.simplices]  # (n_facets, 3, 3)
        for s in outside:  # rare: the fit's centres are means of surface points, inside the hull
            closest = trimesh.triangles.closest_point(triangles, np.repeat(centers[s][None], len(triangles), axis=0))
            signed[s] = float(np.linalg.norm(closest - centers[s], axis=1).min())
    return max(0.0, float((radii + signed).max()))
