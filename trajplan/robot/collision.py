"""Batched closed-form signed distances between the robot's primitives and the obstacles.

Every shape is a convex *core* grown by a radius: a sphere is a point grown by r, a capsule a segment [a, b] grown
by r, a box its own core with radius 0. The signed distance of two shapes is the distance of their cores minus the
radii when the cores are apart; when they overlap, it is minus the penetration depth (the length of the smallest
translation that separates them). All values here are exact in that sense, none is a bound:

- sphere–sphere, sphere–capsule, capsule–capsule: the Minkowski difference of the two cores (a point, a segment or a
  parallelogram) has no interior in 3-D, so the penetration depth is the sum of the radii minus the distance of the
  cores, and ``distance(cores) - r1 - r2`` is the signed distance everywhere.
- sphere–box, capsule–box: apart, the distance of the segment (a point for a sphere) to the box is the minimum of a
  convex piecewise quadratic in the segment parameter, found exactly among its breakpoints and the stationary
  points of its pieces. Overlapping, the penetration depth is the depth of the origin in the zonotope
  box ⊖ segment, whose facet normals are the box axes and the cross products of each axis with the segment.
- sphere–cylinder: closed form, exact inside too. capsule–cylinder: apart, exact (the signed distance of a convex
  set is convex along the segment, minimised by bisection on its slope to |b − a|·2⁻⁴³ m); overlapping, a
  conservative penetration depth, exact in the common cases and with the exact zero crossing (`_segment_cylinder`).

Arrays carry leading batch axes ``...`` that broadcast; points are shape (..., 3), radii (...), in metres, in one
frame (the robot's base frame). A box is its center (..., 3), half edge lengths (..., 3) and the rotation (..., 3, 3)
whose columns are the box's axes; a cylinder is solid and finite, the end points a, b (..., 3) of its axis (its end
discs' centres) and its radius (...). `primitive_distances` evaluates every robot primitive against every obstacle at
every sample, with the gradient of each distance with respect to the robot primitive's position parameters.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from trajplan.robot.dynamics import link_poses

if TYPE_CHECKING:
    from trajplan.robot.model import RobotModel

DEGENERATE = 1e-24  # m², squared segment length under which a segment is treated as its first end point
PARALLEL = 1e-12  # relative, sin² of the angle under which two segments are treated as parallel
BROAD_SLACK = 1e-6  # m: the broad phase's bounds are widened by this, far beyond their rounding (~1e-8 m at 1 m)
MOTION_RUN = 8  # intervals a primitive is bounded over at once in `least_along_motions`' broad phase
EXACT_CHUNK = 2**16  # (sample, primitive, obstacle) triples whose exact distance `near_distances` computes at once
AXIS_ALIGNED = 1e-12  # relative, |axis × direction| / |direction| under which a zonotope facet vanishes
# Bisection steps on the slope of a segment's signed distance to a cylinder: t to 2⁻⁴³ (the midpoint of a bracket of
# 2⁻⁴²), so the distance (|b − a|-Lipschitz in t) to |b − a|·1.1e-13 m: 1e-13 m for a robot's capsule (≤ 1 m).
CYLINDER_STEPS = 42
CYLINDER_TOLERANCE = 1e-13  # m: a bisection stops once |φ'(t)|·(its bracket's width) bounds φ(t) − min φ below this


@dataclass(frozen=True, eq=False)
class Spheres:
    """Spheres: ``center`` shape (..., n, 3) in m, ``radius`` shape (n,) or broadcastable to (..., n), m."""

    center: np.ndarray
    radius: np.ndarray


@dataclass(frozen=True, eq=False)
class Capsules:
    """Capsules: axis end points ``a``, ``b`` shape (..., n, 3) in m, ``radius`` shape (n,) or (..., n), m."""

    a: np.ndarray
    b: np.ndarray
    radius: np.ndarray


@dataclass(frozen=True, eq=False)
class Boxes:
    """Boxes: ``center`` shape (n, 3) m, ``half_size`` (n, 3) m (half edge lengths), ``rotation`` (n, 3, 3).

    The columns of ``rotation`` are the box's axes in the base frame (box frame → base frame).
    """

    center: np.ndarray
    half_size: np.ndarray
    rotation: np.ndarray


@dataclass(frozen=True, eq=False)
class Cylinders:
    """Solid finite cylinders: axis end points ``a``, ``b`` (the centres of the end discs) shape (n, 3) m, ``radius``
    shape (n,) m. The layout of `Capsules`, so that a MoveIt cylinder or a capsule's axis reads the same."""

    a: np.ndarray
    b: np.ndarray
    radius: np.ndarray


@dataclass(frozen=True, eq=False)
class Obstacles:
    """The obstacles, fixed in the base frame; the distance matrix's columns are spheres, then boxes, then capsules,
    then cylinders (the kind added last comes last: the columns of scenes without it do not move)."""

    spheres: Spheres | None = None
    boxes: Boxes | None = None
    capsules: Capsules | None = None
    cylinders: Cylinders | None = None

    @property
    def n_obstacles(self) -> int:
        """The number of obstacles (columns of the distance matrix)."""
        shapes = (self.spheres, self.boxes, self.capsules, self.cylinders)
        return sum(len(s.a if isinstance(s, Capsules | Cylinders) else s.center) for s in shapes if s is not None)


@dataclass(frozen=True, eq=False)
class PrimitiveDistances:
    """Signed distances (m) of every robot primitive to every obstacle, and their gradients (dimensionless).

    sphere: shape (..., n_spheres, n_obstacles); sphere_gradient: (..., n_spheres, n_obstacles, 3), ∂d/∂center.
    capsule: shape (..., n_capsules, n_obstacles); capsule_gradient_a, capsule_gradient_b:
    (..., n_capsules, n_obstacles, 3), ∂d/∂a and ∂d/∂b.
    """

    sphere: np.ndarray
    sphere_gradient: np.ndarray
    capsule: np.ndarray
    capsule_gradient_a: np.ndarray
    capsule_gradient_b: np.ndarray

    @property
    def distance(self) -> np.ndarray:
        """All distances, shape (..., n_spheres + n_capsules, n_obstacles): the robot's spheres, then its capsules."""
        batch = np.broadcast_shapes(self.sphere.shape[:-2], self.capsule.shape[:-2])
        return np.concatenate(
            [
                np.broadcast_to(self.sphere, batch + self.sphere.shape[-2:]),
                np.broadcast_to(self.capsule, batch + self.capsule.shape[-2:]),
            ],
            axis=-2,
        )


def sphere_sphere_distance(
    center: np.ndarray, radius: np.ndarray, other_center: np.ndarray, other_radius: np.ndarray
) -> np.ndarray:
    """Return the signed distance of two spheres: |c₁ − c₂| − r₁ − r₂ (exact, negative = penetration depth).

    center, other_center: shape (..., 3), m. radius, other_radius: shape (...), m. Returns shape (...), m.
    """
    return _point_point(center, other_center)[0] - radius - other_radius


def sphere_box_distance(
    center: np.ndarray, radius: np.ndarray, box_center: np.ndarray, half_size: np.ndarray, rotation: np.ndarray
) -> np.ndarray:
    """Return the signed distance of a sphere and a box (exact, negative = penetration depth).

    center: shape (..., 3), m. radius: shape (...), m. box_center, half_size: shape (..., 3), m (half edge lengths).
    rotation: shape (..., 3, 3), box axes as columns. Returns shape (...), m.
    """
    return _point_box(center, box_center, half_size, rotation)[0] - radius


def sphere_capsule_distance(
    center: np.ndarray, radius: np.ndarray, a: np.ndarray, b: np.ndarray, capsule_radius: np.ndarray
) -> np.ndarray:
    """Return the signed distance of a sphere and a capsule: dist(c, [a, b]) − r − r_c (exact).

    center, a, b: shape (..., 3), m. radius, capsule_radius: shape (...), m. Returns shape (...), m.
    """
    return _point_segment(center, a, b)[0] - radius - capsule_radius


def capsule_capsule_distance(
    a: np.ndarray, b: np.ndarray, radius: np.ndarray, other_a: np.ndarray, other_b: np.ndarray, other_radius: np.ndarray
) -> np.ndarray:
    """Return the signed distance of two capsules: dist([a, b], [a', b']) − r − r' (exact).

    Segments may be parallel or of zero length (Ericson 2005, *Real-Time Collision Detection*, §5.1.9).
    a, b, other_a, other_b: shape (..., 3), m. radius, other_radius: shape (...), m. Returns shape (...), m.
    """
    return _segment_segment(a, b, other_a, other_b)[0] - radius - other_radius


def capsule_box_distance(
    a: np.ndarray,
    b: np.ndarray,
    radius: np.ndarray,
    box_center: np.ndarray,
    half_size: np.ndarray,
    rotation: np.ndarray,
) -> np.ndarray:
    """Return the signed distance of a capsule and a box (exact, not a bound; negative = penetration depth).

    a, b: shape (..., 3), m. radius: shape (...), m. box_center, half_size: shape (..., 3), m. rotation: shape
    (..., 3, 3), box axes as columns. Returns shape (...), m.
    """
    return _segment_box(a, b, box_center, half_size, rotation)[0] - radius


def sphere_cylinder_distance(
    center: np.ndarray, radius: np.ndarray, a: np.ndarray, b: np.ndarray, cylinder_radius: np.ndarray
) -> np.ndarray:
    """Return the signed distance of a sphere and a solid cylinder (exact, negative = penetration depth).

    center: shape (..., 3), m. radius: shape (...), m. a, b: shape (..., 3), m, the cylinder's axis ends (its end
    discs' centres). cylinder_radius: shape (...), m. Returns shape (...), m (`_point_cylinder`).
    """
    return _point_cylinder(center, a, b, cylinder_radius)[0] - radius


def capsule_cylinder_distance(
    a: np.ndarray,
    b: np.ndarray,
    radius: np.ndarray,
    cylinder_a: np.ndarray,
    cylinder_b: np.ndarray,
    cylinder_radius: np.ndarray,
) -> np.ndarray:
    """Return the signed distance of a capsule and a solid cylinder (exact apart; overlapping, at most the exact value).

    Apart it is exact to |b − a|·1.1e-13 m; overlapping it is minus a penetration depth that is never smaller than
    the true one (so the value is never above the exact signed distance), equal to it when the separating direction
    is the cylinder's axis or normal to it, and 0 exactly where the shapes touch (`_segment_cylinder`).
    a, b, cylinder_a, cylinder_b: shape (..., 3), m. radius, cylinder_radius: shape (...), m. Returns shape (...), m.
    """
    return _segment_cylinder(a, b, cylinder_a, cylinder_b, cylinder_radius)[0] - radius


def segment_parameters(a: np.ndarray, b: np.ndarray, other_a: np.ndarray, other_b: np.ndarray) -> np.ndarray:
    """Return the parameters (s, t) ∈ [0, 1]² of the closest points a + s(b − a), a' + t(b' − a') of two segments.

    Ericson 2005, §5.1.9 (after Lumelsky 1985): the line–line solution clamped to [0, 1], t recomputed from the
    clamped s, then s re-clamped from the clamped t. Parallel segments take s = 0; a zero-length segment is its point.
    a, b, other_a, other_b: shape (..., 3), m. Returns shape (..., 2).
    """
    d1, d2, r = b - a, other_b - other_a, a - other_a
    aa, ee, bb = _dot(d1, d1), _dot(d2, d2), _dot(d1, d2)
    cc, ff = _dot(d1, r), _dot(d2, r)
    point1, point2 = aa <= DEGENERATE, ee <= DEGENERATE
    aa_safe, ee_safe = np.where(point1, 1.0, aa), np.where(point2, 1.0, ee)
    denom = aa * ee - bb * bb
    parallel = denom <= PARALLEL * aa * ee
    s = np.where(parallel, 0.0, np.clip((bb * ff - cc * ee) / np.where(parallel, 1.0, denom), 0.0, 1.0))
    t = (bb * s + ff) / ee_safe
    s = np.where(
        t < 0.0, np.clip(-cc / aa_safe, 0.0, 1.0), np.where(t > 1.0, np.clip((bb - cc) / aa_safe, 0.0, 1.0), s)
    )
    t = np.clip(t, 0.0, 1.0)
    # Degenerate segments: the closest point of the other segment to the point
    s = np.where(point2, np.clip(-cc / aa_safe, 0.0, 1.0), s)
    t = np.where(point2, 0.0, t)
    s = np.where(point1, 0.0, s)
    t = np.where(point1, np.where(point2, 0.0, np.clip(ff / ee_safe, 0.0, 1.0)), t)
    return np.stack([s, t], axis=-1)


def primitive_distances(spheres: Spheres, capsules: Capsules, obstacles: Obstacles) -> PrimitiveDistances:
    """Return the signed distance of every robot primitive to every obstacle, with gradients, at every sample.

    spheres.center: shape (..., n_spheres, 3); capsules.a, capsules.b: shape (..., n_capsules, 3), posed in the
    base frame (``...`` typically n_samples); radii shape (n_spheres,), (n_capsules,). The obstacles are fixed
    (no batch axes): their n_obstacles columns are spheres, then boxes, then capsules, then cylinders.

    The gradient is that of the distance of the closest points (envelope theorem): ∂d/∂center = n for a sphere,
    ∂d/∂a = (1 − s) n and ∂d/∂b = s n for a capsule, with n the unit vector from the obstacle's closest point to the
    robot's, or the outward normal of the separating direction when they overlap, and s the closest point's
    parameter on the robot's segment. Where the distance is not differentiable (the cores touch, or the closest
    point is not unique) this is one subgradient, and ∂d/∂a + ∂d/∂b is still the derivative under a translation.
    """
    n_o = obstacles.n_obstacles
    center = spheres.center[..., :, None, :]
    a, b = capsules.a[..., :, None, :], capsules.b[..., :, None, :]
    sphere_d, sphere_n, capsule_d, capsule_s, capsule_n = [], [], [], [], []
    if obstacles.spheres is not None:
        other, other_r = obstacles.spheres.center, obstacles.spheres.radius
        d, n = _point_point(center, other)
        sphere_d.append(d - other_r)
        sphere_n.append(n)
        d, s, n = _segment_point(a, b, other)
        capsule_d.append(d - other_r)
        capsule_s.append(s)
        capsule_n.append(n)
    if obstacles.boxes is not None:
        box = obstacles.boxes
        d, n = _point_box(center, box.center, box.half_size, box.rotation)
        sphere_d.append(d)
        sphere_n.append(n)
        d, s, n = _segment_box(a, b, box.center, box.half_size, box.rotation)
        capsule_d.append(d)
        capsule_s.append(s)
        capsule_n.append(n)
    if obstacles.capsules is not None:
        oa, ob, other_r = obstacles.capsules.a, obstacles.capsules.b, obstacles.capsules.radius
        d, n = _point_segment(center, oa, ob)
        sphere_d.append(d - other_r)
        sphere_n.append(n)
        d, s, n = _segment_segment(a, b, oa, ob)
        capsule_d.append(d - other_r)
        capsule_s.append(s)
        capsule_n.append(n)
    if obstacles.cylinders is not None:
        ca, cb, other_r = obstacles.cylinders.a, obstacles.cylinders.b, obstacles.cylinders.radius
        d, n = _point_cylinder(center, ca, cb, other_r)
        sphere_d.append(d)
        sphere_n.append(n)
        d, s, n = _segment_cylinder(a, b, ca, cb, other_r)
        capsule_d.append(d)
        capsule_s.append(s)
        capsule_n.append(n)
    sphere_batch = spheres.center.shape[:-1]
    capsule_batch = np.broadcast_shapes(capsules.a.shape[:-1], capsules.b.shape[:-1])
    if n_o == 0:
        sphere_d, sphere_n = [np.zeros((*sphere_batch, 0))], [np.zeros((*sphere_batch, 0, 3))]
        capsule_d, capsule_s = [np.zeros((*capsule_batch, 0))], [np.zeros((*capsule_batch, 0))]
        capsule_n = [np.zeros((*capsule_batch, 0, 3))]
    s = np.concatenate([np.broadcast_to(x, (*capsule_batch, x.shape[-1])) for x in capsule_s], axis=-1)
    n = np.concatenate([np.broadcast_to(x, (*capsule_batch, x.shape[-2], 3)) for x in capsule_n], axis=-2)
    return PrimitiveDistances(
        sphere=np.concatenate([np.broadcast_to(x, (*sphere_batch, x.shape[-1])) for x in sphere_d], axis=-1)
        - np.asarray(spheres.radius)[..., None],
        sphere_gradient=np.concatenate(
            [np.broadcast_to(x, (*sphere_batch, x.shape[-2], 3)) for x in sphere_n], axis=-2
        ),
        capsule=np.concatenate([np.broadcast_to(x, (*capsule_batch, x.shape[-1])) for x in capsule_d], axis=-1)
        - np.asarray(capsules.radius)[..., None],
        capsule_gradient_a=(1.0 - s)[..., None] * n,
        capsule_gradient_b=s[..., None] * n,
    )


def obstacle_bounds(obstacles: Obstacles) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each obstacle's bounding sphere (centre (n_o, 3), radius (n_o,)) and the radius of a ball about that centre
    inside it (n_o,), m, in the distance matrix's column order: spheres, boxes, capsules, cylinders (the broad phase's
    bounds; a cylinder's ball about its centre reaches its rims, √(h² + r²), and holds the ball of radius min(h, r))."""
    centers, outer, inner = [np.zeros((0, 3))], [np.zeros(0)], [np.zeros(0)]
    if obstacles.spheres is not None:
        r = np.broadcast_to(obstacles.spheres.radius, obstacles.spheres.center.shape[:-1])
        centers.append(obstacles.spheres.center), outer.append(r), inner.append(r)
    if obstacles.boxes is not None:
        half = obstacles.boxes.half_size
        centers.append(obstacles.boxes.center)
        outer.append(np.linalg.norm(half, axis=-1)), inner.append(half.min(axis=-1))
    if obstacles.capsules is not None:
        a, b = obstacles.capsules.a, obstacles.capsules.b
        r = np.broadcast_to(obstacles.capsules.radius, a.shape[:-1])
        centers.append(0.5 * (a + b)), outer.append(0.5 * np.linalg.norm(b - a, axis=-1) + r), inner.append(r)
    if obstacles.cylinders is not None:
        a, b = obstacles.cylinders.a, obstacles.cylinders.b
        r = np.broadcast_to(obstacles.cylinders.radius, a.shape[:-1])
        half = 0.5 * np.linalg.norm(b - a, axis=-1)
        centers.append(0.5 * (a + b)), outer.append(np.hypot(half, r)), inner.append(np.minimum(half, r))
    return np.concatenate(centers), np.concatenate(outer), np.concatenate(inner)


def primitive_bounds(spheres: Spheres, capsules: Capsules) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each robot primitive's bounding sphere (centre (..., n_p, 3), radius (..., n_p)) and the radius of a ball
    about that centre inside it, m: the spheres themselves, then each capsule about its axis' midpoint."""
    batch = np.broadcast_shapes(spheres.center.shape[:-2], capsules.a.shape[:-2], capsules.b.shape[:-2])
    s_r = np.broadcast_to(spheres.radius, (*batch, spheres.center.shape[-2]))
    c_r = np.broadcast_to(capsules.radius, (*batch, capsules.a.shape[-2]))
    centers = np.concatenate(
        [np.broadcast_to(spheres.center, (*batch, *spheres.center.shape[-2:])), 0.5 * (capsules.a + capsules.b)],
        axis=-2,
    )
    half = 0.5 * np.linalg.norm(capsules.b - capsules.a, axis=-1)
    return centers, np.concatenate([s_r, half + c_r], axis=-1), np.concatenate([s_r, c_r], axis=-1)


def near_distances(
    spheres: Spheres,
    capsules: Capsules,
    obstacles: Obstacles,
    reach: float | np.ndarray | None = None,
    chunk: int = EXACT_CHUNK,
    neighbours: bool = False,
) -> np.ndarray:
    """The signed distance of every robot primitive to every obstacle (..., n_p, n_o), computed exactly only where it
    can be below ``reach`` (m); elsewhere the bounding spheres' distance, a lower bound that is ≥ ``reach``.

    The broad phase: a primitive and an obstacle whose bounding spheres are farther apart than ``reach`` need no
    exact distance (the search and the re-checks only ask whether the margin is kept, so ``reach`` is the margin
    and what they keep besides; an array broadcast against (..., n_p, n_o) gives each its own). ``reach`` None:
    whatever the closest pair is, which is then exact — every pair whose lower bound is at most the least upper
    bound (the distance of the balls inside the two shapes). With ``neighbours``, the batch's last axis is a motion's
    samples in order, and a pair exact at one sample is exact at both its neighbours too: a bound between two samples
    then has two exact distances, or two lower bounds of at least the reach. Same values as
    `primitive_distances` where exact, for a fraction of the cost and memory when most pairs are far apart.
    """
    p_center, p_outer, p_inner = primitive_bounds(spheres, capsules)
    o_center, o_outer, o_inner = obstacle_bounds(obstacles)
    # |p - o|² = |p|² + |o|² - 2 p·o by one matrix product (the broad phase's cost is this, over every pair); its
    # rounding (~1e-16 of |p|², under BROAD_SLACK) is covered by the slack, so what is left out stays a lower bound.
    square = np.sum(p_center**2, axis=-1)[..., None] + np.sum(o_center**2, axis=-1) - 2.0 * (p_center @ o_center.T)
    gap = np.sqrt(np.maximum(square, 0.0))  # (..., n_p, n_o)
    lower = gap - p_outer[..., None] - o_outer - BROAD_SLACK
    if reach is None:
        reach = float(np.min(gap - p_inner[..., None] - o_inner + BROAD_SLACK, initial=np.inf))
    if obstacles.boxes is not None:  # a flat box (a table) is far from its bounding sphere: its slabs bound better
        first, count = _obstacle_columns(obstacles)["box"]
        box, boxes = obstacles.boxes, lower[..., first : first + count]
        # only where the spheres' bound is near: elsewhere it already clears the reach, and the slabs of every
        # pair were most of the cost of a cell's search (a Panda's 58 spheres, 8 boxes, 40 profiles of 201 samples)
        candidate = np.nonzero(boxes < np.broadcast_to(reach, lower.shape)[..., first : first + count])
        at, k = candidate[:-1], candidate[-1]
        local = np.einsum("mij,mi->mj", box.rotation[k], p_center[at] - box.center[k])  # in the box's axes
        slab = (np.abs(local) - box.half_size[k]).max(axis=-1) - p_outer[at] - BROAD_SLACK  # beyond its faces
        boxes[candidate] = np.maximum(boxes[candidate], slab)
    near = lower < reach
    if neighbours and near.shape[-3] > 1:
        alone = near.copy()
        near[..., 1:, :, :] |= alone[..., :-1, :, :]
        near[..., :-1, :, :] |= alone[..., 1:, :, :]
    n_near = np.count_nonzero(near)
    if n_near == near.size and near.size <= chunk:  # small and all near: all pairs at once (above it, by chunks)
        return primitive_distances(spheres, capsules, obstacles).distance
    out = np.array(lower)
    if n_near == 0:
        return out
    batch, n_s = lower.shape[:-2], spheres.center.shape[-2]
    index = np.nonzero(near.reshape(-1, *lower.shape[-2:]))  # (flat batch, primitive, obstacle)
    columns = _obstacle_columns(obstacles)
    values = np.empty(n_near)
    # By chunks of triples: the exact routines' temporaries take ~330 float64 per triple (a capsule against a box).
    for start in range(0, n_near, chunk):
        flat, p, o = (x[start : start + chunk] for x in index)
        part = values[start : start + chunk]
        for kind, (first, count) in columns.items():
            for robot_kind in ("sphere", "capsule"):
                pick = (o >= first) & (o < first + count) & ((p < n_s) if robot_kind == "sphere" else (p >= n_s))
                if not pick.any():
                    continue
                part[pick] = _pair_distances(
                    spheres, capsules, obstacles, batch, flat[pick], p[pick], o[pick] - first, robot_kind, kind
                )
    out.reshape(-1, *lower.shape[-2:])[index] = values
    return out


def least_along_motions(
    spheres: Spheres, capsules: Capsules, obstacles: Obstacles, reach: float, step: np.ndarray, run: int = MOTION_RUN
) -> np.ndarray:
    """The least distance of any robot primitive to any obstacle along each motion (n_pop,), m: at its samples, and
    between two samples by the bound (d₁ + d₂ − δ)/2 of a primitive that moves by at most δ (``step``: (n_pop,
    n_samples − 1, n_p)); exact wherever it is below ``reach``, some value ≥ ``reach`` elsewhere.

    The primitives are posed along each motion (n_pop, n_samples, n_p, ...), samples in order. What `near_distances`
    with ``neighbours`` gives, then reduced, for a fraction of its cost: the broad phase first bounds each
    primitive over a run of ``run`` intervals (run + 1 samples, neighbouring runs sharing their end sample) by one
    sphere, and a run whose sphere keeps reach + ½ max δ from an obstacle has every sample at least that far and every
    interval's bound at least ``reach``; only the other runs get exact distances, at every sample. A robot sphere
    moves ~7 mm between two of the search's 101 samples, so a run of 8 is bounded within a few cm: about one pair
    in eight is left for the exact distances, and the broad phase itself handles 1/run of the pair-samples.
    """
    n_pop, n_samples, n_s = spheres.center.shape[0], spheres.center.shape[1], spheres.center.shape[-2]
    n_runs = max(1, -(-(n_samples - 1) // run))
    at = np.minimum(np.arange(n_runs)[:, None] * run + np.arange(run + 1), n_samples - 1)  # (n_runs, run + 1)
    p_center, p_outer, _ = primitive_bounds(spheres, capsules)  # (n_pop, n_samples, n_p, 3), (..., n_p)
    p_outer = p_outer.reshape(-1, p_outer.shape[-1]).max(axis=0)  # a rigid primitive's: the same at every pose
    o_center, o_outer, _ = obstacle_bounds(obstacles)
    swept = p_center[:, at]  # (n_pop, n_runs, run + 1, n_p, 3)
    centre = swept[:, :, run // 2]  # each run's middle pose, and the sphere about it that holds the others
    apart = swept - centre[:, :, None]
    # (sums and maxima over an axis of 3 written out: numpy's reductions over so short an axis cost several times more)
    radius = np.sqrt((apart[..., 0] ** 2 + apart[..., 1] ** 2 + apart[..., 2] ** 2).max(axis=2)) + p_outer
    square = np.sum(centre**2, axis=-1)[..., None] + np.sum(o_center**2, axis=-1) - 2.0 * (centre @ o_center.T)
    lower = np.sqrt(np.maximum(square, 0.0)) - radius[..., None] - o_outer - BROAD_SLACK  # (n_pop, n_runs, n_p, n_o)
    if obstacles.boxes is not None:  # a flat box is far from its bounding sphere: its slabs bound better
        first, count = _obstacle_columns(obstacles)["box"]
        box = obstacles.boxes
        # in the boxes' axes, Rᵀ(p − c) for every box by one matrix product: columns (box, axis)
        rotations = np.moveaxis(box.rotation, 0, 1).reshape(3, -1)
        local = (centre @ rotations - np.einsum("ki,kij->kj", box.center, box.rotation).ravel()).reshape(
            *centre.shape[:-1], count, 3
        )
        excess = np.abs(local) - box.half_size
        slab = np.maximum(np.maximum(excess[..., 0], excess[..., 1]), excess[..., 2]) - radius[..., None] - BROAD_SLACK
        lower[..., first : first + count] = np.maximum(lower[..., first : first + count], slab)
    padded = np.concatenate([step, np.zeros((n_pop, 1, step.shape[-1]))], axis=1)  # the repeated last sample's
    moves = padded[:, at[:, :-1]]  # (n_pop, n_runs, run, n_p): δ of each interval
    near = np.nonzero(lower < reach + 0.5 * moves.max(axis=2)[..., None])
    least = np.full(n_pop, np.inf)
    if near[0].size == 0:
        return least
    pop, where, p, o = near
    samples = at[where]  # (k, run + 1)
    d = np.empty((run + 1, pop.size))
    for kind, robot_kind, pick, row, k in _pair_kinds(n_s, obstacles, np.stack([p, o], axis=-1)):
        pp = pop[pick]
        if robot_kind == "sphere":
            center = np.moveaxis(spheres.center[pp[:, None], samples[pick], row[:, None]], 1, 0)
            value = _sphere_pair(center, obstacles, kind, k)[0]
            own = np.broadcast_to(spheres.radius, spheres.center.shape[:-1])[pp[:, None], samples[pick], row[:, None]]
        else:
            a = np.moveaxis(capsules.a[pp[:, None], samples[pick], row[:, None]], 1, 0)
            b = np.moveaxis(capsules.b[pp[:, None], samples[pick], row[:, None]], 1, 0)
            value = _capsule_pair(a, b, obstacles, kind, k)[0]
            own = np.broadcast_to(capsules.radius, capsules.a.shape[:-1])[pp[:, None], samples[pick], row[:, None]]
        d[:, pick] = value - own.T
    between = 0.5 * (d[1:] + d[:-1] - moves[pop, where, :, p].T)
    np.minimum.at(least, pop, np.minimum(d.min(axis=0), between.min(axis=0)))
    return least


def obstacle_kinds(obstacles: Obstacles) -> tuple[str, ...]:
    """The kind of each column of the distance matrix: "sphere", "box", "capsule" or "cylinder"."""
    return tuple(kind for kind, (_, count) in _obstacle_columns(obstacles).items() for _ in range(count))


def _obstacle_columns(obstacles: Obstacles) -> dict[str, tuple[int, int]]:
    """(first column, count) of each kind of obstacle in the distance matrix."""
    columns, first = {}, 0
    kinds = (
        ("sphere", obstacles.spheres),
        ("box", obstacles.boxes),
        ("capsule", obstacles.capsules),
        ("cylinder", obstacles.cylinders),
    )
    for kind, shapes in kinds:
        if shapes is not None:
            count = len(shapes.a if isinstance(shapes, Capsules | Cylinders) else shapes.center)
            columns[kind], first = (first, count), first + count
    return columns


def _pair_distances(
    spheres: Spheres,
    capsules: Capsules,
    obstacles: Obstacles,
    batch: tuple[int, ...],
    flat: np.ndarray,
    p: np.ndarray,
    o: np.ndarray,
    robot_kind: str,
    kind: str,
) -> np.ndarray:
    """The exact signed distances of the listed (sample, primitive, obstacle) triples of one pair of kinds, by the
    same routines as `primitive_distances`."""
    n_s = spheres.center.shape[-2]

    def gathered(x: np.ndarray, n: int, k: np.ndarray) -> np.ndarray:  # rows of a posed (..., n, 3) array
        return np.broadcast_to(x, (*batch, n, x.shape[-1])).reshape(-1, n, x.shape[-1])[flat, k]

    def radius(r: np.ndarray, n: int, k: np.ndarray) -> np.ndarray:
        return np.broadcast_to(r, (*batch, n)).reshape(-1, n)[flat, k]

    if robot_kind == "sphere":
        center = gathered(spheres.center, n_s, p)
        own = radius(spheres.radius, n_s, p)
        if kind == "sphere":
            d = (
                _point_point(center, obstacles.spheres.center[o])[0]
                - np.broadcast_to(obstacles.spheres.radius, (len(obstacles.spheres.center),))[o]
            )
        elif kind == "box":
            box = obstacles.boxes
            d = _point_box(center, box.center[o], box.half_size[o], box.rotation[o])[0]
        elif kind == "cylinder":
            cyl = obstacles.cylinders
            d = _point_cylinder(center, cyl.a[o], cyl.b[o], np.broadcast_to(cyl.radius, (len(cyl.a),))[o])[0]
        else:
            caps = obstacles.capsules
            d = _point_segment(center, caps.a[o], caps.b[o])[0] - np.broadcast_to(caps.radius, (len(caps.a),))[o]
        return d - own
    k = p - n_s
    n_c = capsules.a.shape[-2]
    a, b = gathered(capsules.a, n_c, k), gathered(capsules.b, n_c, k)
    own = radius(capsules.radius, n_c, k)
    if kind == "sphere":
        d = (
            _segment_point(a, b, obstacles.spheres.center[o])[0]
            - np.broadcast_to(obstacles.spheres.radius, (len(obstacles.spheres.center),))[o]
        )
    elif kind == "box":
        box = obstacles.boxes
        d = _segment_box(a, b, box.center[o], box.half_size[o], box.rotation[o])[0]
    elif kind == "cylinder":
        cyl = obstacles.cylinders
        d = _segment_cylinder(a, b, cyl.a[o], cyl.b[o], np.broadcast_to(cyl.radius, (len(cyl.a),))[o])[0]
    else:
        caps = obstacles.capsules
        d = _segment_segment(a, b, caps.a[o], caps.b[o])[0] - np.broadcast_to(caps.radius, (len(caps.a),))[o]
    return d - own


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", u, v)


def _perpendicular(direction: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to ``direction`` (..., 3); e_z where the direction is zero."""
    # Cross with the base axis least aligned with the direction, so the product is never near zero.
    least = np.argmin(np.abs(direction), axis=-1)
    axis = np.eye(3)[least]
    return _unit(np.cross(direction, axis), np.broadcast_to(np.array([0.0, 0.0, 1.0]), direction.shape))


def _unit(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """``v / |v|`` (..., 3), or ``fallback`` where v is zero (the distance has a kink there)."""
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(norm > 0.0, v / np.where(norm > 0.0, norm, 1.0), fallback)


def _point_point(p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance |p − q| and the unit vector from q to p (e_z where they coincide)."""
    diff = p - q
    fallback = np.broadcast_to(np.array([0.0, 0.0, 1.0]), diff.shape)
    return np.linalg.norm(diff, axis=-1), _unit(diff, fallback)


def _closest_on_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Parameter t ∈ [0, 1] of the point of [a, b] closest to p (0 for a zero-length segment)."""
    d = b - a
    dd = _dot(d, d)
    degenerate = dd <= DEGENERATE
    return np.where(degenerate, 0.0, np.clip(_dot(p - a, d) / np.where(degenerate, 1.0, dd), 0.0, 1.0))


def _point_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance of point p to segment [a, b] and the unit vector from the segment's closest point to p."""
    t = _closest_on_segment(p, a, b)
    diff = p - (a + t[..., None] * (b - a))
    return np.linalg.norm(diff, axis=-1), _unit(diff, _perpendicular(np.broadcast_to(b - a, diff.shape)))


def _segment_point(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance of segment [a, b] to point p, the parameter of its closest point, the unit vector from p to it."""
    t = _closest_on_segment(p, a, b)
    diff = a + t[..., None] * (b - a) - p
    return np.linalg.norm(diff, axis=-1), t, _unit(diff, _perpendicular(np.broadcast_to(b - a, diff.shape)))


def _segment_segment(
    a: np.ndarray, b: np.ndarray, other_a: np.ndarray, other_b: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance of two segments, the parameter s on the first, the unit vector from the second's closest point."""
    st = segment_parameters(a, b, other_a, other_b)
    d1, d2 = b - a, other_b - other_a
    diff = a + st[..., :1] * d1 - (other_a + st[..., 1:] * d2)
    # Crossing segments: separate them along the normal of their common plane (or any normal if parallel).
    shape = diff.shape
    fallback = _unit(
        np.cross(np.broadcast_to(d1, shape), np.broadcast_to(d2, shape)), _perpendicular(np.broadcast_to(d1, shape))
    )
    return np.linalg.norm(diff, axis=-1), st[..., 0], _unit(diff, fallback)


def _point_box(
    p: np.ndarray, center: np.ndarray, half_size: np.ndarray, rotation: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance of point p to a box and the unit vector n (base frame) along which it grows when p moves.

    In the box frame x = Rᵀ(p − c), the excess over the faces is e = |x| − h: outside (some eᵢ > 0) the distance
    is |max(e, 0)| towards the nearest point of the box; inside it is max(e) ≤ 0, minus the depth below the nearest
    face, whose normal is n. The segment routine gives the same for a = b, at ~20 times the cost (the search
    evaluates every robot sphere against every box at every sample).
    """
    x = np.einsum("...ji,...j->...i", rotation, p - center)
    sign = np.where(x < 0.0, -1.0, 1.0)
    excess = np.abs(x) - np.asarray(half_size, dtype=float)
    out = np.maximum(excess, 0.0)
    outside = np.linalg.norm(out, axis=-1)
    deepest = np.argmax(excess, axis=-1)
    face = np.take_along_axis(excess, deepest[..., None], axis=-1)[..., 0]
    is_out = outside > 0.0
    with np.errstate(invalid="ignore", divide="ignore"):
        n_out = sign * out / outside[..., None]
    n_in = sign * (np.arange(3) == deepest[..., None])
    n_box = np.where(is_out[..., None], n_out, n_in)
    return np.where(is_out, outside, face), np.einsum("...ij,...j->...i", rotation, n_box)


def _segment_box(
    a: np.ndarray, b: np.ndarray, center: np.ndarray, half_size: np.ndarray, rotation: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Signed distance of segment [a, b] to a box, the parameter s of the segment's closest (deepest) point, and the
    unit vector n (base frame) along which d grows when that point moves.

    Apart: d²(t) = Σᵢ max(|xᵢ(t)| − hᵢ, 0)² in the box frame is convex and quadratic between the ≤ 6 values of t
    where a coordinate crosses a face plane, so its minimum over [0, 1] is at a breakpoint, an end, or a clamped
    stationary point of one piece: all 15 candidates are evaluated. Overlapping: −d is the depth of the origin in
    the zonotope Z = box ⊖ segment, the least support value h_Z(n) = Σᵢ hᵢ|nᵢ| − min(n·a, n·b) over its facet
    normals ±eᵢ and ±eᵢ × (b − a); any other direction gives a larger value, so extra candidates are harmless.
    """
    h = np.asarray(half_size, dtype=float)
    # Box frame: x(t) = p0 + t d
    p0 = np.einsum("...ji,...j->...i", rotation, a - center)
    d = np.einsum("...ji,...j->...i", rotation, b - a)
    p0, d = np.broadcast_arrays(p0, d)
    h = np.broadcast_to(h, p0.shape)

    # --- apart: exact minimum of the piecewise quadratic
    moving = d != 0.0
    d_safe = np.where(moving, d, 1.0)
    crossings = np.where(
        moving[..., None, :], (np.stack([h, -h], axis=-2) - p0[..., None, :]) / d_safe[..., None, :], 0.0
    )
    knots = np.sort(
        np.concatenate(
            [
                np.zeros((*p0.shape[:-1], 1)),
                np.ones((*p0.shape[:-1], 1)),
                np.clip(crossings.reshape(*p0.shape[:-1], 6), 0.0, 1.0),
            ],
            axis=-1,
        ),
        axis=-1,
    )
    lo, hi = knots[..., :-1], knots[..., 1:]
    mid = 0.5 * (lo + hi)
    x_mid = p0[..., None, :] + mid[..., None] * d[..., None, :]
    side = np.sign(x_mid) * (np.abs(x_mid) > h[..., None, :])  # −1, 0, +1: the face plane outside which x lies
    num = np.sum(side * side * d[..., None, :] * (p0[..., None, :] - side * h[..., None, :]), axis=-1)
    den = np.sum(side * side * d[..., None, :] ** 2, axis=-1)
    stationary = np.where(den > 0.0, -num / np.where(den > 0.0, den, 1.0), mid)
    candidates = np.concatenate([knots, np.clip(stationary, lo, hi)], axis=-1)
    x = p0[..., None, :] + candidates[..., None] * d[..., None, :]
    f = np.sum(np.maximum(np.abs(x) - h[..., None, :], 0.0) ** 2, axis=-1)
    best = np.argmin(f, axis=-1)
    t_out = np.take_along_axis(candidates, best[..., None], axis=-1)[..., 0]
    x_out = np.take_along_axis(x, best[..., None, None], axis=-2)[..., 0, :]
    gap = x_out - np.clip(x_out, -h, h)
    distance = np.linalg.norm(gap, axis=-1)

    # --- overlapping: depth of the origin in box ⊖ segment over the facet normals
    cross = np.cross(np.eye(3), d[..., None, :])  # eᵢ × d, shape (..., 3, 3)
    cross_norm = np.linalg.norm(cross, axis=-1)
    valid_cross = cross_norm > AXIS_ALIGNED * np.linalg.norm(d, axis=-1, keepdims=True)
    unit_cross = cross / np.where(valid_cross, cross_norm, 1.0)[..., None]
    axes = np.broadcast_to(np.eye(3), unit_cross.shape)
    normals = np.concatenate([axes, -axes, unit_cross, -unit_cross], axis=-2)  # (..., 12, 3)
    valid = np.concatenate([np.ones(valid_cross.shape[:-1] + (6,), bool), valid_cross, valid_cross], axis=-1)
    n_a = np.sum(normals * p0[..., None, :], axis=-1)
    n_d = np.sum(normals * d[..., None, :], axis=-1)
    support = np.sum(h[..., None, :] * np.abs(normals), axis=-1) - np.minimum(n_a, n_a + n_d)
    support = np.where(valid, support, np.inf)
    k = np.argmin(support, axis=-1)
    depth = np.take_along_axis(support, k[..., None], axis=-1)[..., 0]
    n_in = np.take_along_axis(normals, k[..., None, None], axis=-2)[..., 0, :]
    nd_in = np.take_along_axis(n_d, k[..., None], axis=-1)[..., 0]
    # Box-face facet: the deepest end point is the one that matters (both, half each, on a tie).
    s_face = np.where(nd_in > 0.0, 0.0, np.where(nd_in < 0.0, 1.0, 0.5))
    # Edge facet eᵢ × d: the nearest boundary point depth·n = x − y, x on the box edge along eᵢ, y = p0 + s d
    # on the segment; s from the components other than i (the facet's depth is the edge–line distance).
    i = k % 3
    off_axis = 1.0 - np.eye(3)[i]
    edge = h * np.sign(n_in) * off_axis
    w = depth[..., None] * n_in - edge + p0
    dd_off = np.sum(off_axis * d * d, axis=-1)
    s_edge = np.clip(-np.sum(off_axis * d * w, axis=-1) / np.where(dd_off > 0.0, dd_off, 1.0), 0.0, 1.0)
    s_in = np.where(k < 6, s_face, s_edge)

    apart = distance > 0.0
    n_out = gap / np.where(apart, distance, 1.0)[..., None]
    n_local = np.where(apart[..., None], n_out, n_in)
    n_world = np.einsum("...ij,...j->...i", rotation, n_local)
    return np.where(apart, distance, -depth), np.where(apart, t_out, s_in), n_world


def _cylinder_frame(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A cylinder's centre (..., 3), unit axis u (..., 3) from a to b (e_z if a = b) and half-height (...), m."""
    axis = b - a
    length = np.linalg.norm(axis, axis=-1)
    u = _unit(axis, np.broadcast_to(np.array([0.0, 0.0, 1.0]), axis.shape))
    return 0.5 * (a + b), u, 0.5 * length


def _point_cylinder(p: np.ndarray, a: np.ndarray, b: np.ndarray, radius: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance of point p to a solid cylinder (axis a–b, radius) and the unit vector n along which it grows.

    With x = p − c, z = x·u its axial and w = x − z u its radial part, ρ = |w|, the excesses over the caps and the
    side are e_z = |z| − h and e_r = ρ − r. Outside (either > 0) the nearest point is on a cap, the side or a rim and
    the distance is |(max(e_z, 0), max(e_r, 0))|; inside it is max(e_z, e_r) ≤ 0, minus the depth below the nearer of
    the caps and the side, whose normal is n (exact, like `_point_box`).
    """
    c, u, h = _cylinder_frame(a, b)
    x = p - c
    z = _dot(x, u)
    w = x - z[..., None] * u
    rho = np.linalg.norm(w, axis=-1)
    radial = _unit(w, _perpendicular(np.broadcast_to(u, w.shape)))  # on the axis any radial direction will do
    sign = np.where(z < 0.0, -1.0, 1.0)[..., None]
    e_z, e_r = np.abs(z) - h, rho - radius
    out_z, out_r = np.maximum(e_z, 0.0), np.maximum(e_r, 0.0)
    outside = np.hypot(out_z, out_r)
    is_out = outside > 0.0
    safe = np.where(is_out, outside, 1.0)[..., None]
    n_out = (out_z[..., None] * sign * u + out_r[..., None] * radial) / safe
    n_in = np.where((e_z >= e_r)[..., None], sign * u, radial)
    return np.where(is_out, outside, np.maximum(e_z, e_r)), np.where(is_out[..., None], n_out, n_in)


def _segment_cylinder(
    a: np.ndarray, b: np.ndarray, ca: np.ndarray, cb: np.ndarray, radius: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Signed distance of segment [a, b] to a solid cylinder (axis ca–cb, radius), the parameter s of the segment's
    point that sets it, and the unit vector n along which d grows when that point moves.

    The signed distance φ(t) of x(t) = a + t (b − a) to the cylinder is convex in t (that of any convex set is a
    convex function of the point), so its minimum over [0, 1] is where its slope φ'(t) = n(x(t))·(b − a) (a
    subgradient at a kink) changes sign: CYLINDER_STEPS bisections on that sign, from the scalar invariants of the
    segment in the cylinder's frame (no closed form: a line's distance to a circle, the rims, is a quartic's root),
    then the exact point distance at the end points and at the bracket's midpoint. Apart (min φ > 0) that is the
    distance, within |b − a|·2⁻⁴³ m, with its closest point's parameter and normal.

    Overlapping, −d is the depth of the origin in M = cylinder ⊖ segment, taken as the least support value
    h_M(n) = n·c + h|n·u| + r√(1 − (n·u)²) − min(n·a, n·b) over 9 unit normals n: ±u (M's caps); the radial
    directions of a and b and the two n ⊥ u, b − a, which are the minimisers of h_M on the great circle n ⊥ u, M's
    side (its least value there is the least of those four, exactly); the deepest point's radial direction and the
    normals ±(b − a) × τ, τ the rim's tangent at the deepest point's azimuth (the swept rims' faces, n ⊥ b − a).
    Every h_M(n) is the length of a translation along n that separates the shapes, so the value is never below the
    penetration depth (d never above the exact signed distance): it is exact when the separating direction is u or
    normal to it (a segment across a cap or through the side), larger by at most what the rim normal misses
    otherwise, and it tends to 0 as the overlap vanishes, since the rim normal at the deepest point tends to the
    contact's; the sign is exact (overlap ⇔ min φ < 0). The parameter is the minimising end (n·a < n·b: a), the
    deepest point's where n ⊥ b − a.
    """
    c, u, h = _cylinder_frame(ca, cb)
    d = b - a
    x0 = a - c
    z0, dz = _dot(x0, u), _dot(d, u)
    w0, dw = x0 - z0[..., None] * u, d - dz[..., None] * u
    w00, w0d, wdd = _dot(w0, w0), _dot(w0, dw), _dot(dw, dw)
    z0, dz, w00, w0d, wdd, h_, r_ = np.broadcast_arrays(z0, dz, w00, w0d, wdd, h, radius)

    t = _cylinder_minimiser(z0, dz, w00, w0d, wdd, h_, r_)
    distance, n_out = _point_cylinder(a + t[..., None] * d, ca, cb, radius)

    # --- overlapping (few pairs): the least support value of cylinder ⊖ segment over the candidate normals
    t = np.broadcast_to(t, distance.shape)
    inside = np.flatnonzero(distance.reshape(-1) < 0.0)
    if inside.size == 0:
        return distance, t, n_out
    shape = (*distance.shape, 3)
    u_in, x0_in, d_in = (np.broadcast_to(x, shape).reshape(-1, 3)[inside] for x in (u, x0, d))
    h_in, r_in, t_in = (np.broadcast_to(x, distance.shape).reshape(-1)[inside] for x in (h, radius, t))
    depth, s_in, n_in = _overlap_depth(u_in, x0_in, d_in, h_in, r_in, t_in)
    distance, t, n_out = distance.copy(), t.copy(), n_out.copy()
    distance.reshape(-1)[inside], t.reshape(-1)[inside], n_out.reshape(-1, 3)[inside] = -depth, s_in, n_in
    return distance, t, n_out


def _overlap_depth(
    u: np.ndarray, x0: np.ndarray, d: np.ndarray, h: np.ndarray, radius: np.ndarray, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The penetration depth (m, ≥ the exact one) of an overlapping segment x0 + t d, t ∈ [0, 1] (cylinder frame,
    centre at the origin, axis u (m, 3), half-height h, radius) with its deepest point at t (m,), its parameter and
    normal (`_segment_cylinder`'s 9 candidate normals)."""
    fallback = _perpendicular(u)

    def radial_of(x: np.ndarray) -> np.ndarray:  # the radial direction of a point, any normal to u on the axis
        return _unit(x - _dot(x, u)[..., None] * u, fallback)

    across = _unit(np.cross(u, d), fallback)
    rim = _unit(np.cross(d, np.cross(u, radial_of(x0 + t[..., None] * d))), u)
    normals = np.stack(
        [u, -u, radial_of(x0), radial_of(x0 + d), across, -across, radial_of(x0 + t[..., None] * d), rim, -rim], axis=-2
    )
    nu = np.sum(normals * u[..., None, :], axis=-1)
    n_a, n_d = np.sum(normals * x0[..., None, :], axis=-1), np.sum(normals * d[..., None, :], axis=-1)
    support = h[..., None] * np.abs(nu) + radius[..., None] * np.sqrt(np.maximum(1.0 - nu * nu, 0.0))
    support = support - np.minimum(n_a, n_a + n_d)
    k = np.argmin(support, axis=-1)
    depth = np.take_along_axis(support, k[..., None], axis=-1)[..., 0]
    n_in = np.take_along_axis(normals, k[..., None, None], axis=-2)[..., 0, :]
    nd_in = np.take_along_axis(n_d, k[..., None], axis=-1)[..., 0]
    # n ⊥ b − a to rounding: both ends are on the support plane, and the deepest point stands for the segment
    level = AXIS_ALIGNED * np.linalg.norm(d, axis=-1)
    return depth, np.where(nd_in > level, 0.0, np.where(nd_in < -level, 1.0, t)), n_in


def _cylinder_slope(
    t: np.ndarray,
    z0: np.ndarray,
    dz: np.ndarray,
    w00: np.ndarray,
    w0d: np.ndarray,
    wdd: np.ndarray,
    h: np.ndarray,
    radius: np.ndarray,
) -> np.ndarray:
    """φ'(t) of a segment's signed distance to a cylinder from its invariants in the cylinder's frame (all (...)):
    z(t) = z0 + t dz, ρ² = w00 + 2 t w0d + t² wdd, ρ' = (w0d + t wdd)/ρ; a subgradient at a kink (0 on the axis)."""
    z = z0 + t * dz
    rho = np.sqrt(np.maximum(w00 + t * (2.0 * w0d + t * wdd), 0.0))
    axial = np.where(z < 0.0, -dz, dz)
    radial = (w0d + t * wdd) / np.where(rho > 0.0, rho, np.inf)
    e_z, e_r = np.abs(z) - h, rho - radius
    out_z, out_r = np.maximum(e_z, 0.0), np.maximum(e_r, 0.0)
    outside = np.hypot(out_z, out_r)
    inside = np.where(e_z >= e_r, axial, radial)
    return np.where(outside > 0.0, (out_z * axial + out_r * radial) / np.where(outside > 0.0, outside, 1.0), inside)


def _cylinder_minimiser(
    z0: np.ndarray,
    dz: np.ndarray,
    w00: np.ndarray,
    w0d: np.ndarray,
    wdd: np.ndarray,
    h: np.ndarray,
    radius: np.ndarray,
) -> np.ndarray:
    """The minimiser t ∈ [0, 1], shape (...), of φ(t), a segment's convex signed distance to a cylinder.

    Closed forms first: an end whose slope points into [0, 1] is the minimum; so is the minimiser of the lower bound
    e_r(t) = ρ(t) − r (φ ≥ max(e_z, e_r) everywhere) where φ equals it there, the closest approach of the line to the
    axis when it lies beside the side, and likewise that of e_z(t) = |z(t)| − h above a cap. The others (a rim is the
    nearest, or the overlap is not set by the side or a cap alone) are bisected on the slope's sign, each until
    |φ'(t)|·(width of its bracket) ≤ 1e-13 m, a bound of φ(t) − min φ by convexity, or CYLINDER_STEPS steps, when the
    bracket is 2⁻⁴² wide (φ is |b − a|-Lipschitz).
    """
    invariants = (z0, dz, w00, w0d, wdd, h, radius)
    t = np.full(z0.shape, np.nan)
    for candidate, bound, other in (
        (np.clip(-w0d / np.where(wdd > 0.0, wdd, 1.0), 0.0, 1.0), "radial", "axial"),  # closest to the axis
        (np.clip(-z0 / np.where(dz != 0.0, dz, 1.0), 0.0, 1.0), "axial", "radial"),  # closest to the mid-plane
    ):
        rho = np.sqrt(np.maximum(w00 + candidate * (2.0 * w0d + candidate * wdd), 0.0))
        excess = {"radial": rho - radius, "axial": np.abs(z0 + candidate * dz) - h}
        # φ(candidate) equals the bound there, so no t does better: φ = e_bound iff e_other ≤ min(0, e_bound)
        attained = excess[other] <= np.minimum(0.0, excess[bound])
        t = np.where(np.isnan(t) & attained, candidate, t)
    t = np.where(np.isnan(t) & (_cylinder_slope(np.zeros(t.shape), *invariants) >= 0.0), 0.0, t)
    t = np.where(np.isnan(t) & (_cylinder_slope(np.ones(t.shape), *invariants) <= 0.0), 1.0, t)
    t = t.reshape(-1)
    active = np.flatnonzero(np.isnan(t))  # by index into t, dropped as each converges
    left = [x.reshape(-1)[active] for x in invariants]
    lo, hi = np.zeros(active.size), np.ones(active.size)
    for _ in range(CYLINDER_STEPS):
        if active.size == 0:
            break
        mid = 0.5 * (lo + hi)
        g = _cylinder_slope(mid, *left)
        converged = np.abs(g) * (hi - lo) <= CYLINDER_TOLERANCE
        t[active[converged]] = mid[converged]
        keep = ~converged
        rising = g[keep] > 0.0
        lo, hi = np.where(rising, lo[keep], mid[keep]), np.where(rising, mid[keep], hi[keep])
        active, left = active[keep], [x[keep] for x in left]
    t[active] = 0.5 * (lo + hi)
    return t.reshape(z0.shape)


# ------------------------------------------------------------------------------------------ the robot in its cell


@dataclass(frozen=True, eq=False)
class Scene:
    """The robot's collision primitives, each fixed on one of its bodies, and the obstacles of the cell.

    The robot is spheres and capsules (a URDF box is carried as the capsule that contains it, see
    `robot_primitives`); body 0 is the root link, body ``i`` ≥ 1 the child of actuated joint ``i``. Positions are in
    the body's frame, m. The distance matrix of `scene_distances` has the spheres' rows, then the capsules', and
    the obstacles' columns in `Obstacles` order (spheres, boxes, capsules, cylinders).
    """

    sphere_body: np.ndarray  # (n_spheres,) int
    sphere_center: np.ndarray  # (n_spheres, 3) m, in the body's frame
    sphere_radius: np.ndarray  # (n_spheres,) m
    capsule_body: np.ndarray  # (n_capsules,) int
    capsule_a: np.ndarray  # (n_capsules, 3) m, in the body's frame
    capsule_b: np.ndarray  # (n_capsules, 3) m
    capsule_radius: np.ndarray  # (n_capsules,) m
    primitive_links: tuple[str, ...]  # (n_spheres + n_capsules,): the link each row belongs to
    obstacles: Obstacles
    obstacle_names: tuple[str, ...]  # (n_obstacles,): columns, e.g. "obstacle[2] (box)"
    margin: float  # m: the clearance every primitive keeps from every obstacle

    @property
    def n_primitives(self) -> int:
        return self.sphere_body.size + self.capsule_body.size

    @property
    def n_pairs(self) -> int:
        """Robot primitives × obstacles: the entries of the distance matrix at one sample."""
        return self.n_primitives * self.obstacles.n_obstacles


def _body_frames(poses: np.ndarray) -> np.ndarray:
    """Body poses (..., n_dof + 1, 4, 4) with the root's identity first, from `link_poses`' (..., n_dof, 4, 4)."""
    root = np.broadcast_to(np.eye(4), (*poses.shape[:-3], 1, 4, 4))
    return np.concatenate([root, poses], axis=-3)


def _placed(frames: np.ndarray, body: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (n, 3) fixed on bodies (n,), in the base frame at every sample: shape (..., n, 3)."""
    out = np.empty((*frames.shape[:-3], len(body), 3))
    # body by body, each body's points by one stacked product with its pose: half the time of gathering a pose for
    # every point (a spherized Panda: 58 spheres on 8 bodies)
    for b in np.unique(body):
        mine = np.flatnonzero(body == b)
        pose = frames[..., b, :, :]
        out[..., mine, :] = np.swapaxes(pose[..., :3, :3] @ points[mine].T, -1, -2) + pose[..., None, :3, 3]
    return out


def scene_primitives(model: RobotModel, scene: Scene, q: np.ndarray) -> tuple[Spheres, Capsules]:
    """Pose the robot's primitives at joint positions q (..., n_dof): spheres and capsules in the base frame."""
    return _posed(scene, _body_frames(link_poses(model, q)))


def _posed(scene: Scene, frames: np.ndarray) -> tuple[Spheres, Capsules]:
    """The scene's primitives on body poses ``frames`` (..., n_dof + 1, 4, 4) (`_body_frames`)."""
    spheres = Spheres(_placed(frames, scene.sphere_body, scene.sphere_center), scene.sphere_radius)
    capsules = Capsules(
        _placed(frames, scene.capsule_body, scene.capsule_a),
        _placed(frames, scene.capsule_body, scene.capsule_b),
        scene.capsule_radius,
    )
    return spheres, capsules


def scene_distances(model: RobotModel, scene: Scene, q: np.ndarray) -> np.ndarray:
    """Return the signed distance of every robot primitive to every obstacle at joint positions q.

    q: shape (..., n_dof), rad or m. Returns shape (..., n_primitives, n_obstacles), m (exact, `primitive_distances`).
    """
    return primitive_distances(*scene_primitives(model, scene, q), scene.obstacles).distance


def point_jacobians(model: RobotModel, frames: np.ndarray, body: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Return ∂p/∂q of points fixed on bodies, in the base frame: shape (..., n, 3, n_dof) (exact, geometric Jacobian).

    A point p on body b moves with every joint j ≤ b of the chain: ω_j × (p − o_j) for a revolute joint of unit
    axis ω_j through o_j (both in the base frame), ω_j for a prismatic one (Lynch & Park, Modern Robotics, §5.1).
    ``frames``: body poses (..., n_dof + 1, 4, 4) (`link_poses` with the root first); ``points``: the points in
    the base frame (..., n, 3).
    """
    n_dof = model.n_dof
    joints = frames[..., 1:, :, :]  # joint j's axis is fixed in body j's frame, through its origin
    omega = np.einsum("...jab,jb->...ja", joints[..., :3, :3], model.axes)  # (..., n_dof, 3)
    origin = joints[..., :3, 3]
    prismatic = np.array([kind == "prismatic" for kind in model.joint_types])
    lever = points[..., :, None, :] - origin[..., None, :, :]  # (..., n, n_dof, 3)
    velocity = np.where(prismatic[:, None], omega[..., None, :, :], np.cross(omega[..., None, :, :], lever))
    upstream = np.arange(1, n_dof + 1) <= body[..., None]  # (..., n, n_dof): joint j moves body b iff j ≤ b
    return np.moveaxis(velocity * upstream[..., None], -1, -2)


def scene_distance_jacobians(model: RobotModel, scene: Scene, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the signed distances (..., n_primitives, n_obstacles), m, and their derivatives with respect to q.

    The derivative is the closest points' (the envelope theorem, `primitive_distances`): ∂d/∂q = n · ∂p/∂q for a
    sphere's centre p, (1 − s) n · ∂a/∂q + s n · ∂b/∂q for a capsule. Shape (..., n_primitives, n_obstacles, n_dof).
    """
    frames = _body_frames(link_poses(model, q))
    spheres = Spheres(_placed(frames, scene.sphere_body, scene.sphere_center), scene.sphere_radius)
    a = _placed(frames, scene.capsule_body, scene.capsule_a)
    b = _placed(frames, scene.capsule_body, scene.capsule_b)
    d = primitive_distances(spheres, Capsules(a, b, scene.capsule_radius), scene.obstacles)
    J_sphere = point_jacobians(model, frames, scene.sphere_body, spheres.center)  # (..., n_s, 3, n_dof)
    J_a = point_jacobians(model, frames, scene.capsule_body, a)
    J_b = point_jacobians(model, frames, scene.capsule_body, b)
    sphere = np.einsum("...poa,...paj->...poj", d.sphere_gradient, J_sphere)
    capsule = np.einsum("...poa,...paj->...poj", d.capsule_gradient_a, J_a) + np.einsum(
        "...poa,...paj->...poj", d.capsule_gradient_b, J_b
    )
    return d.distance, np.concatenate([sphere, capsule], axis=-3)


def scene_frames(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """The bodies' poses (..., n_dof + 1, 4, 4) at joint positions q (..., n_dof), the root's identity first: what
    `pair_distances_at` and `listed_distance_jacobians` take, so that one posing serves both."""
    return _body_frames(link_poses(model, q))


def pair_distances_at(model: RobotModel, scene: Scene, frames: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """The signed distances (..., m), m, of the listed pairs (m, 2) on body poses ``frames`` (`scene_frames`), without
    their derivatives (`listed_distance_jacobians` gives those where they are needed)."""
    d = np.empty((*frames.shape[:-3], len(pairs)))
    for kind, robot_kind, pick, row, k in _pair_kinds(scene.sphere_body.size, scene.obstacles, pairs):
        d[..., pick] = _pair_values(model, scene, frames, kind, robot_kind, row, k, jacobians=False)[0]
    return d


def listed_distance_jacobians(
    model: RobotModel, scene: Scene, frames: np.ndarray, samples: np.ndarray, pairs: np.ndarray
) -> np.ndarray:
    """∂d/∂q (k, n_dof) of one pair at one sample each: pair ``pairs[i]`` (k, 2) on the poses ``frames[samples[i]]``
    (``frames``: (s, n_dof + 1, 4, 4), `scene_frames`). The same values as `scene_distance_jacobians`' entries, for the
    k entries asked for rather than every pair at every sample."""
    dd = np.empty((len(pairs), model.n_dof))
    for kind, robot_kind, pick, row, k in _pair_kinds(scene.sphere_body.size, scene.obstacles, pairs):
        dd[pick] = _pair_values(model, scene, frames[samples[pick]], kind, robot_kind, row, k, True, paired=True)[1]
    return dd


def _pair_kinds(
    n_s: int, obstacles: Obstacles, pairs: np.ndarray
) -> Iterator[tuple[str, str, np.ndarray, np.ndarray, np.ndarray]]:
    """The listed (primitive, obstacle) pairs (m, 2), of a robot with ``n_s`` spheres first, by kinds: (obstacle
    kind, "sphere" or "capsule", their indices into ``pairs``, the primitives' indices among the robot's spheres or
    capsules, the obstacles' among their kind)."""
    p, o = pairs[:, 0], pairs[:, 1]
    for kind, (first, count) in _obstacle_columns(obstacles).items():
        for robot_kind in ("sphere", "capsule"):
            sphere = p < n_s if robot_kind == "sphere" else p >= n_s
            pick = np.flatnonzero((o >= first) & (o < first + count) & sphere)
            if pick.size:
                yield kind, robot_kind, pick, p[pick] - (0 if robot_kind == "sphere" else n_s), o[pick] - first


def _pair_values(
    model: RobotModel,
    scene: Scene,
    frames: np.ndarray,
    kind: str,
    robot_kind: str,
    row: np.ndarray,
    k: np.ndarray,
    jacobians: bool,
    paired: bool = False,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Distances (..., m) of primitives ``row`` of one kind to obstacles ``k`` of one kind, and with ``jacobians``
    their derivatives (..., m, n_dof). ``paired``: frames (m, n_dof + 1, 4, 4), pair i posed by frames[i]; else every
    pair on every pose of frames (..., n_dof + 1, 4, 4)."""
    place = _placed_each if paired else _placed

    def moved(body: np.ndarray, points: np.ndarray) -> np.ndarray:  # ∂p/∂q (..., m, 3, n_dof)
        if paired:
            return point_jacobians(model, frames, body[:, None], points[:, None, :])[:, 0]
        return point_jacobians(model, frames, body, points)

    if robot_kind == "sphere":
        body = scene.sphere_body[row]
        center = place(frames, body, scene.sphere_center[row])
        d, n = _sphere_pair(center, scene.obstacles, kind, k)
        d = d - scene.sphere_radius[row]
        return d, np.einsum("...ma,...maj->...mj", n, moved(body, center)) if jacobians else None
    body = scene.capsule_body[row]
    a, b = place(frames, body, scene.capsule_a[row]), place(frames, body, scene.capsule_b[row])
    d, s, n = _capsule_pair(a, b, scene.obstacles, kind, k)
    d = d - scene.capsule_radius[row]
    if not jacobians:
        return d, None
    return d, np.einsum("...ma,...maj->...mj", (1.0 - s)[..., None] * n, moved(body, a)) + np.einsum(
        "...ma,...maj->...mj", s[..., None] * n, moved(body, b)
    )


def _placed_each(frames: np.ndarray, body: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Point i (m, 3) fixed on body ``body[i]`` (m,), placed by its own poses ``frames[i]`` (m, n_b, 4, 4): (m, 3)."""
    placed = frames[np.arange(len(body)), body]
    return (placed[:, :3, :3] @ points[:, :, None])[..., 0] + placed[:, :3, 3]


def _sphere_pair(center: np.ndarray, obstacles: Obstacles, kind: str, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance of points (..., m, 3) to obstacles ``k`` (m,) of one kind (radius of the obstacle subtracted) and the
    unit vector along which it grows, as in `primitive_distances`."""
    if kind == "sphere":
        d, n = _point_point(center, obstacles.spheres.center[k])
        return d - np.broadcast_to(obstacles.spheres.radius, (len(obstacles.spheres.center),))[k], n
    if kind == "box":
        box = obstacles.boxes
        return _point_box(center, box.center[k], box.half_size[k], box.rotation[k])
    if kind == "cylinder":
        cyl = obstacles.cylinders
        return _point_cylinder(center, cyl.a[k], cyl.b[k], np.broadcast_to(cyl.radius, (len(cyl.a),))[k])
    caps = obstacles.capsules
    d, n = _point_segment(center, caps.a[k], caps.b[k])
    return d - np.broadcast_to(caps.radius, (len(caps.a),))[k], n


def _capsule_pair(
    a: np.ndarray, b: np.ndarray, obstacles: Obstacles, kind: str, k: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance of segments [a, b] (..., m, 3) to obstacles ``k`` (m,) of one kind (its radius subtracted), the
    parameter of the segment's closest point and the unit vector, as in `primitive_distances`."""
    if kind == "sphere":
        d, s, n = _segment_point(a, b, obstacles.spheres.center[k])
        return d - np.broadcast_to(obstacles.spheres.radius, (len(obstacles.spheres.center),))[k], s, n
    if kind == "box":
        box = obstacles.boxes
        return _segment_box(a, b, box.center[k], box.half_size[k], box.rotation[k])
    if kind == "cylinder":
        cyl = obstacles.cylinders
        return _segment_cylinder(a, b, cyl.a[k], cyl.b[k], np.broadcast_to(cyl.radius, (len(cyl.a),))[k])
    caps = obstacles.capsules
    d, s, n = _segment_segment(a, b, caps.a[k], caps.b[k])
    return d - np.broadcast_to(caps.radius, (len(caps.a),))[k], s, n


@dataclass(frozen=True, eq=False)
class ClosestApproach:
    """Where a motion comes closest to the obstacles: the smallest signed distance of any primitive to any obstacle."""

    distance: float  # m, signed (negative: penetration depth)
    link: str
    obstacle: str
    sample: int  # index into the samples given


def closest_approach(model: RobotModel, scene: Scene, q: np.ndarray) -> ClosestApproach:
    """The smallest signed distance over samples q (n_t, n_dof), with the link, the obstacle and the sample."""
    spheres, capsules = scene_primitives(model, scene, np.atleast_2d(q))
    d = near_distances(spheres, capsules, scene.obstacles)  # (n_t, n_p, n_o): exact for the closest pair
    t, p, o = np.unravel_index(int(np.argmin(d)), d.shape)
    return ClosestApproach(float(d[t, p, o]), scene.primitive_links[p], scene.obstacle_names[o], int(t))


@dataclass(frozen=True, eq=False)
class ClosestPoints:
    """The two surface points where the robot comes closest to an obstacle at one configuration."""

    distance: float  # m, signed, the same as `scene_distances`' smallest entry
    robot: np.ndarray  # (3,), m, base frame: on the surface of the robot's primitive
    obstacle: np.ndarray  # (3,), m, base frame: on the obstacle's surface
    link: str
    obstacle_name: str  # e.g. "obstacle[0] (box)"


def closest_points(model: RobotModel, scene: Scene, q: np.ndarray) -> ClosestPoints:
    """Return the closest pair of points of the robot and the obstacles at joint positions q (n_dof,), rad or m.

    The pair's routines (`primitive_distances`') give the core's distance d to the obstacle, the closest point p of
    the core (a sphere's centre, a + s (b − a) on a capsule's axis) and the unit vector n along which d grows: the
    obstacle's point is p − d n and the robot's p − r n, r the primitive's radius: their distance is |d − r|, the
    signed distance's magnitude (overlapping, the robot's point lies inside the obstacle, a penetration depth apart).
    """
    distances = scene_distances(model, scene, q)  # (n_primitives, n_obstacles)
    row, column = np.unravel_index(int(np.argmin(distances)), distances.shape)
    spheres, capsules = scene_primitives(model, scene, q)
    kind, (first, _) = next((kind, span) for kind, span in _obstacle_columns(scene.obstacles).items()
                            if span[0] <= column < span[0] + span[1])  # fmt: skip
    k = np.array([column - first])
    n_s = scene.sphere_body.size
    if row < n_s:
        p = spheres.center[row][None]
        d, n = _sphere_pair(p, scene.obstacles, kind, k)
        r = float(scene.sphere_radius[row])
    else:
        c = row - n_s
        a, b = capsules.a[c][None], capsules.b[c][None]
        d, s, n = _capsule_pair(a, b, scene.obstacles, kind, k)
        p = a + s[..., None] * (b - a)
        r = float(scene.capsule_radius[c])
    return ClosestPoints(
        distance=float(distances[row, column]),
        robot=(p - r * n)[0],
        obstacle=(p - d[..., None] * n)[0],
        link=scene.primitive_links[row],
        obstacle_name=scene.obstacle_names[column],
    )


# ------------------------------------------------------------------------------------------ the robot against itself


@dataclass(frozen=True, eq=False)
class SelfCollision:
    """The pairs of the robot's own primitives that keep the margin from each other (README §Self-collision).

    ``scene`` holds the primitives of every body, the root's too (a wrist can hit the base), and no obstacle; a pair
    is two rows of its distance order (spheres first, then capsules), the first row below the second.
    """

    scene: Scene  # its obstacles are empty: the robot's primitives alone
    pairs: np.ndarray  # (m, 2) int, rows of the scene's primitives, first < second
    margin: float  # m: what every pair keeps (the task's collision.margin)
    # (link, link) pairs left out because they are within the margin at the start, the goal and every sample of
    # random configurations (`trajplan.problem.scene.bind_self_collision`): one rigid whole in the model
    always_in_contact: tuple[tuple[str, str], ...] = ()

    @property
    def n_pairs(self) -> int:
        return len(self.pairs)

    @property
    def pair_links(self) -> tuple[tuple[str, str], ...]:
        """The two links of each pair, (m,)."""
        links = self.scene.primitive_links
        return tuple((links[i], links[j]) for i, j in self.pairs)


def self_distances(spheres: Spheres, capsules: Capsules, pairs: np.ndarray) -> np.ndarray:
    """Return the signed distance of each listed pair of the robot's own primitives, exact, m.

    spheres.center: shape (..., n_spheres, 3); capsules.a, capsules.b: shape (..., n_capsules, 3), posed (as
    `scene_primitives` gives them). ``pairs``: shape (m, 2), rows of the primitives (spheres first), first < second,
    so that a pair is sphere–sphere, sphere–capsule or capsule–capsule. Returns shape (..., m): the same
    values as `sphere_sphere_distance`, `sphere_capsule_distance` and `capsule_capsule_distance` of each pair.
    """
    n_s = spheres.center.shape[-2]
    first, second = pairs[:, 0], pairs[:, 1]
    both = np.flatnonzero(second < n_s)
    if both.size == len(pairs):  # every pair sphere–sphere (a spherized robot): no normal needed, the search's case
        diff = spheres.center[..., first, :] - spheres.center[..., second, :]
        radius = np.broadcast_to(spheres.radius, spheres.center.shape[:-1])
        return np.sqrt(_dot(diff, diff)) - radius[..., first] - radius[..., second]
    return _self_pairs(spheres, capsules, pairs)[0]


def _self_pairs(
    spheres: Spheres, capsules: Capsules, pairs: np.ndarray
) -> tuple[np.ndarray, dict[str, tuple[np.ndarray, ...]]]:
    """The signed distances (..., m) of the listed pairs, and per kind ("sphere", "mixed", "capsule") the pairs'
    positions in ``pairs``, the unit vector n along which d grows when the first primitive moves (..., k, 3) and the
    closest points' parameters s on the first and t on the second (..., k) (0 for a sphere's centre)."""
    n_s = spheres.center.shape[-2]
    batch = np.broadcast_shapes(spheres.center.shape[:-2], capsules.a.shape[:-2])
    first, second = pairs[:, 0], pairs[:, 1]
    d = np.empty((*batch, len(pairs)))
    parts: dict[str, tuple[np.ndarray, ...]] = {}
    s_radius = np.broadcast_to(spheres.radius, spheres.center.shape[:-1])
    c_radius = np.broadcast_to(capsules.radius, capsules.a.shape[:-1])
    both = np.flatnonzero(second < n_s)
    if both.size:
        i, j = first[both], second[both]
        gap, n = _point_point(spheres.center[..., i, :], spheres.center[..., j, :])
        d[..., both] = gap - s_radius[..., i] - s_radius[..., j]
        zero = np.zeros(gap.shape)
        parts["sphere"] = (both, n, zero, zero)
    mixed = np.flatnonzero((first < n_s) & (second >= n_s))
    if mixed.size:
        i, k = first[mixed], second[mixed] - n_s
        p, a, b = spheres.center[..., i, :], capsules.a[..., k, :], capsules.b[..., k, :]
        gap, n = _point_segment(p, a, b)
        d[..., mixed] = gap - s_radius[..., i] - c_radius[..., k]
        parts["mixed"] = (mixed, n, np.zeros(gap.shape), _closest_on_segment(p, a, b))
    caps = np.flatnonzero(first >= n_s)
    if caps.size:
        i, k = first[caps] - n_s, second[caps] - n_s
        a, b = capsules.a[..., i, :], capsules.b[..., i, :]
        other_a, other_b = capsules.a[..., k, :], capsules.b[..., k, :]
        gap, s, n = _segment_segment(a, b, other_a, other_b)
        d[..., caps] = gap - c_radius[..., i] - c_radius[..., k]
        # the second's closest point is the one nearest to the first's: t of its projection (any minimiser's t
        # where the closest points are not unique gives the same distance, and one subgradient)
        t = _closest_on_segment(a + s[..., None] * (b - a), other_a, other_b)
        parts["capsule"] = (caps, n, s, t)
    return d, parts


def self_distance_jacobians(
    model: RobotModel, self_collision: SelfCollision, q: np.ndarray, pairs: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Return the signed distances (..., m), m, of the robot's own primitive pairs and their derivatives with
    respect to q (..., m, n_dof), at joint positions q (..., n_dof).

    Both primitives move: by the envelope theorem (`primitive_distances`), ∂d/∂q = n · (∂p₁/∂q − ∂p₂/∂q) with p₁, p₂
    the closest points of the two cores (a sphere's centre; (1 − s) a + s b on a capsule's axis, whose Jacobian is
    (1 − s) ∂a/∂q + s ∂b/∂q) and n the unit vector from p₂ to p₁ (`point_jacobians`, Lynch & Park §5.1).
    ``pairs``: a subset of ``self_collision.pairs`` (m, 2); by default all of them.
    """
    scene = self_collision.scene
    pairs = self_collision.pairs if pairs is None else pairs
    frames = _body_frames(link_poses(model, q))
    spheres, capsules = _posed(scene, frames)
    d, parts = _self_pairs(spheres, capsules, pairs)
    dd = np.empty((*d.shape, model.n_dof))
    n_s = scene.sphere_body.size

    def moved(row: np.ndarray, weight: np.ndarray) -> np.ndarray:
        """∂p/∂q (..., k, 3, n_dof) of the point at parameter ``weight`` on primitives ``row`` (a sphere's centre)."""
        sphere = row < n_s
        J = np.empty((*weight.shape, 3, model.n_dof))
        if sphere.any():
            r = row[sphere]
            J[..., sphere, :, :] = point_jacobians(model, frames, scene.sphere_body[r], spheres.center[..., r, :])
        if (~sphere).any():
            c = row[~sphere] - n_s
            body = scene.capsule_body[c]
            J_a = point_jacobians(model, frames, body, capsules.a[..., c, :])
            J_b = point_jacobians(model, frames, body, capsules.b[..., c, :])
            w = weight[..., ~sphere, None, None]
            J[..., ~sphere, :, :] = (1.0 - w) * J_a + w * J_b
        return J

    for at, n, s, t in parts.values():
        relative = moved(pairs[at, 0], s) - moved(pairs[at, 1], t)
        dd[..., at, :] = np.einsum("...ma,...maj->...mj", n, relative)
    return d, dd


def self_closest_points(model: RobotModel, self_collision: SelfCollision, q: np.ndarray) -> ClosestPoints:
    """Return the closest pair of points of two of the robot's own bodies (a listed pair) at joint positions q (n_dof,).

    As `closest_points`: p₁, p₂ the closest points of the two cores (`_self_pairs`) and n the unit vector from p₂ to
    p₁, the first body's point is p₁ − r₁ n and the second's p₂ + r₂ n. ``robot`` is on the first link's body,
    ``obstacle`` on the second's, whose name is ``obstacle_name`` (``"link 'panda_link7'"``).
    """
    spheres, capsules = scene_primitives(model, self_collision.scene, np.asarray(q, dtype=float))
    pairs = self_collision.pairs
    d, parts = _self_pairs(spheres, capsules, pairs)
    m = int(np.argmin(d))
    kind, at = next((kind, np.flatnonzero(part[0] == m)) for kind, part in parts.items() if np.any(part[0] == m))
    _, n, s, t = parts[kind]
    n, s, t = n[at[0]], float(s[at[0]]), float(t[at[0]])
    n_s = spheres.center.shape[-2]

    def core(row: int, share: float) -> tuple[np.ndarray, float]:  # the closest point of a core and its radius
        if row < n_s:
            return spheres.center[row], float(self_collision.scene.sphere_radius[row])
        c = row - n_s
        a, b = capsules.a[c], capsules.b[c]
        return a + share * (b - a), float(self_collision.scene.capsule_radius[c])

    (p1, r1), (p2, r2) = core(int(pairs[m, 0]), s), core(int(pairs[m, 1]), t)
    first, second = self_collision.pair_links[m]
    return ClosestPoints(
        distance=float(d[m]), robot=p1 - r1 * n, obstacle=p2 + r2 * n, link=first, obstacle_name=f"link '{second}'"
    )


def closest_self_approach(model: RobotModel, self_collision: SelfCollision, q: np.ndarray) -> ClosestApproach:
    """The smallest signed distance between the robot's own listed primitive pairs over samples q (n_t, n_dof): the
    link, the other link (in ``obstacle``) and the sample."""
    spheres, capsules = scene_primitives(model, self_collision.scene, np.atleast_2d(q))
    d = self_distances(spheres, capsules, self_collision.pairs)  # (n_t, m)
    t, m = np.unravel_index(int(np.argmin(d)), d.shape)
    first, second = self_collision.pair_links[m]
    return ClosestApproach(float(d[t, m]), first, second, int(t))
