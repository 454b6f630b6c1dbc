"""Genes ↔ control ordinates of the path P(λ) and the motion λ(ξ): gene bounds and seed individuals.

A chromosome holds the free control ordinates of one profile (Bendali 2012, §3.3.3; README §5): the
interior ordinates of the path spline of every joint, then the interior ordinates of the motion
spline. The ends of both splines are fixed by the task (``q_start``, ``q_goal``; λ = 0 and 1) and are
not genes.

Gene order, for ``n_path = n_dof·(path_knots − 2)`` path genes then ``motion_knots − 2`` motion genes::

    genes[..., (k − 1)·n_dof + i]   path ordinate of interior knot k (1 … path_knots − 2), joint i
    genes[..., n_path + k − 1]      motion ordinate of interior knot k (1 … motion_knots − 2), before sorting

Path genes are knot-major (all joints of knot 1, then of knot 2…), so that a reshape to
``(path_knots − 2, n_dof)`` gives the ordinates in the shape the path spline takes them.

Via points are path knots held fixed, with λ free: the thesis's representation (README §Via points and
obstacles). With m via points each of the m + 1 segments between start, via points and goal gets the task's
``path_knots − 2`` free knots, so the path has ``(m + 1)(path_knots − 1) + 1`` knots, the via points at knots
``(k + 1)(path_knots − 1)``; the fixed knots are not genes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# With no position limit, a path gene may leave the start..goal range by a margin: at least the joint's
# own travel, at least half the largest travel of any joint (so that a joint whose start equals its goal
# can still move out of the way), and at least MIN_MARGIN (so that a task where nothing moves still has
# a non-empty gene range).
MIN_MARGIN = 0.1  # rad or m
# Before a refinement (README §Refinement), a joint with no position limit is searched over its whole turn: within
# TURN of its start on a side with no limit (and never less than the margin above), since an optimum may fold the arm
# far from the straight line (example 4: joints 2-4 travel up to 3 rad so that gravity's moment stays small).
TURN = np.pi  # rad
# Folded seeds: each joint without limits held on the plateau of its path this far off the straight line, either way.
FOLD = 0.5 * np.pi  # rad
MAX_FOLDS = 80  # folded seeds at most: every sign pattern of up to 4 free joints, else those folding at most 2 of them


@dataclass(frozen=True, eq=False)
class ChromosomeLayout:
    """How genes map to the control ordinates of one task's profiles (see the module docstring).

    Path ordinates are in rad (revolute) or m (prismatic); motion ordinates are λ values, in [0, 1].
    """

    n_dof: int
    path_knots: int  # control points of each joint's path spline, ends included
    motion_knots: int  # control points of the motion spline, ends included
    start: np.ndarray  # (n_dof,) q_start, the first path ordinate
    goal: np.ndarray  # (n_dof,) q_goal, the last path ordinate
    gene_lower: np.ndarray  # (n_genes,) finite
    gene_upper: np.ndarray  # (n_genes,) finite, > gene_lower
    fixed_knots: np.ndarray  # (n_via,) int: the interior knots held at the via points
    fixed_ordinates: np.ndarray  # (n_via, n_dof) rad or m

    @property
    def n_path_genes(self) -> int:
        return self.n_dof * (self.path_knots - 2 - self.fixed_knots.size)

    @property
    def free_knots(self) -> np.ndarray:
        """The interior path knots that are genes, ascending (1 … path_knots − 2 but the fixed ones)."""
        return np.setdiff1d(np.arange(1, self.path_knots - 1), self.fixed_knots)

    @property
    def via_lam(self) -> np.ndarray:
        """λ of each via point on the path: its knot's abscissa, shape (n_via,)."""
        return self.fixed_knots / (self.path_knots - 1)

    @property
    def n_motion_genes(self) -> int:
        return self.motion_knots - 2

    @property
    def n_genes(self) -> int:
        return self.n_path_genes + self.n_motion_genes


def chromosome_layout(
    start: np.ndarray,
    goal: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    path_knots: int,
    motion_knots: int,
    via: np.ndarray | None = None,
    whole_turn: bool = False,
) -> ChromosomeLayout:
    """Lay out the genes of a task's profiles and bound them (Bendali 2012, §3.3.3; README §5).

    Parameters
    ----------
    start, goal : array, shape (n_dof,)
        Joint positions at both ends, rad or m, within ``[lower, upper]``.
    lower, upper : array, shape (n_dof,)
        Position limits, rad or m; ``-inf`` / ``+inf`` where a joint has none.
    path_knots, motion_knots : int
        Control points of the path and motion splines, ends included (≥ 2); with via points, ``path_knots`` per
        segment between them (module docstring).
    via : array, shape (n_via, n_dof), optional
        Via points, rad or m, in the order passed: held fixed at knots of the path.
    whole_turn : bool
        Also let a side with no limit reach ``s_i ∓ TURN`` (the joint's whole turn about its start): the box of a
        search that a refinement follows (README §5).

    Returns
    -------
    ChromosomeLayout
        Path genes of joint ``i`` lie in ``[lower_i, upper_i]`` where that limit is finite and, on a
        side with no limit, within ``m_i = max(|g_i − s_i|, ½·max_j |g_j − s_j|, MIN_MARGIN)`` of the
        start..goal range: ``min(s_i, g_i) − m_i`` below, ``max(s_i, g_i) + m_i`` above (with ``whole_turn``, at
        least ``s_i − TURN`` below and ``s_i + TURN`` above). Motion genes lie in ``[0, 1]``.
    """
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    if path_knots < 2 or motion_knots < 2:
        raise ValueError(f"expected at least 2 knots per spline, got path {path_knots}, motion {motion_knots}")
    fixed = np.zeros((0, start.size)) if via is None else np.asarray(via, dtype=float).reshape(-1, start.size)
    fixed_knots = (np.arange(fixed.shape[0]) + 1) * (path_knots - 1)
    path_knots = (fixed.shape[0] + 1) * (path_knots - 1) + 1
    passed = np.concatenate([start[None], fixed, goal[None]])  # the configurations every path goes through
    low, high = passed.min(axis=0), passed.max(axis=0)
    travel = high - low
    margin = np.maximum(np.maximum(travel, 0.5 * travel.max(initial=0.0)), MIN_MARGIN)
    turn = TURN if whole_turn else 0.0
    joint_lower = np.where(np.isfinite(lower), lower, np.minimum(low - margin, start - turn))
    joint_upper = np.where(np.isfinite(upper), upper, np.maximum(high + margin, start + turn))
    n_interior = path_knots - 2 - fixed.shape[0]
    n_motion = motion_knots - 2
    # Knot-major gene order: tiling the per-joint bounds repeats them once per interior knot.
    gene_lower = np.concatenate([np.tile(joint_lower, n_interior), np.zeros(n_motion)])
    gene_upper = np.concatenate([np.tile(joint_upper, n_interior), np.ones(n_motion)])
    for array in (start, goal, gene_lower, gene_upper, fixed, fixed_knots):
        array.setflags(write=False)
    return ChromosomeLayout(
        n_dof=start.shape[0],
        path_knots=path_knots,
        motion_knots=motion_knots,
        start=start,
        goal=goal,
        gene_lower=gene_lower,
        gene_upper=gene_upper,
        fixed_knots=fixed_knots,
        fixed_ordinates=fixed,
    )


def decode(layout: ChromosomeLayout, genes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Turn genes into the control ordinates of the path and the motion (Bendali 2012, §3.3.3).

    The motion genes are sorted ascending, so the motion control points are monotone: the thesis's
    coding, which discards at once most profiles with λ' < 0 and so shrinks the search space.

    Parameters
    ----------
    layout : ChromosomeLayout
    genes : array, shape (..., n_genes)

    Returns
    -------
    path_ordinates : array, shape (..., path_knots, n_dof)
        ``q_start``, the interior ordinates, ``q_goal``; rad or m.
    motion_ordinates : array, shape (..., motion_knots)
        0, the sorted interior ordinates, 1.
    """
    genes = np.asarray(genes, dtype=float)
    batch = genes.shape[:-1]
    n_path = layout.n_path_genes
    path_ordinates = np.empty((*batch, layout.path_knots, layout.n_dof))
    path_ordinates[..., 0, :] = layout.start
    path_ordinates[..., -1, :] = layout.goal
    path_ordinates[..., layout.fixed_knots, :] = layout.fixed_ordinates
    path_ordinates[..., layout.free_knots, :] = genes[..., :n_path].reshape(*batch, -1, layout.n_dof)
    motion = np.sort(genes[..., n_path:], axis=-1)
    motion_ordinates = np.concatenate([np.zeros((*batch, 1)), motion, np.ones((*batch, 1))], axis=-1)
    return path_ordinates, motion_ordinates


def encode(layout: ChromosomeLayout, path_ordinates: np.ndarray, motion_ordinates: np.ndarray) -> np.ndarray:
    """Turn control ordinates into genes: the inverse of `decode` for ascending motion ordinates.

    Parameters
    ----------
    layout : ChromosomeLayout
    path_ordinates : array, shape (..., path_knots, n_dof)
        Ends included (they are dropped: the layout fixes them), rad or m.
    motion_ordinates : array, shape (..., motion_knots)
        Ends included (dropped), ascending.

    Returns
    -------
    array, shape (..., n_genes)
    """
    path_ordinates = np.asarray(path_ordinates, dtype=float)
    motion_ordinates = np.asarray(motion_ordinates, dtype=float)
    batch = path_ordinates.shape[:-2]
    path_genes = path_ordinates[..., layout.free_knots, :].reshape(*batch, layout.n_path_genes)
    return np.concatenate([path_genes, motion_ordinates[..., 1:-1]], axis=-1)


def seed_individuals(layout: ChromosomeLayout) -> np.ndarray:
    """Return the seed chromosomes: the straight-line path with two symmetric motions (README §5).

    The path's interior ordinates lie on the segment from ``q_start`` to ``q_goal`` at
    ``λ_k = k/(path_knots − 1)`` (with via points, on the polyline through them). The first seed's motion is
    ``λ = 3ξ² − 2ξ³`` at ``ξ_k = k/(motion_knots − 1)``: a cubic with λ'(0) = λ'(1) = 0, which the clamped motion spline
    reproduces exactly, so that profile is the classic rest-to-rest cubic. The second seed's motion
    ordinates are ``λ_k = ξ_k`` (as uniform as the clamped ends allow). Genes are clipped to their bounds.

    Returns
    -------
    array, shape (n_seeds, n_genes)
        Two rows, or one when both seeds are the same (at most one motion gene).
    """
    # through the via points: linear on each segment between the fixed knots
    passed = np.concatenate([layout.start[None], layout.fixed_ordinates.reshape(-1, layout.n_dof), layout.goal[None]])
    return path_individuals(layout, tuple(passed[k : k + 2] for k in range(len(passed) - 1)))


def path_individuals(layout: ChromosomeLayout, segments: tuple[np.ndarray, ...]) -> np.ndarray:
    """The chromosomes whose paths follow given polylines, with the two seed motions of `seed_individuals`.

    ``segments``: one polyline (n_waypoints, n_dof) per stretch between the start, the via points and the goal, from
    its first end to its last. The interior knots of each stretch are placed on its polyline at equal arc lengths
    (a path from a motion planner, e.g. `trajplan.plan.route`, becomes a profile the search can evaluate).

    Returns
    -------
    array, shape (n_seeds, n_genes)
        Two rows, or one when both are the same (at most one motion gene).
    """
    anchors = np.concatenate([[0], layout.fixed_knots, [layout.path_knots - 1]])
    path = np.empty((layout.path_knots, layout.n_dof))
    for k, polyline in enumerate(segments):
        first, last = anchors[k], anchors[k + 1]
        length = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(polyline, axis=0), axis=-1))])
        share = length / length[-1] if length[-1] > 0 else np.linspace(0.0, 1.0, len(polyline))
        # in knot units, so that a straight stretch gives its knots by the very arithmetic of a linear interpolation
        where = first + (last - first) * share
        knots = np.arange(first, last + 1)
        path[first : last + 1] = np.stack([np.interp(knots, where, polyline[:, i]) for i in range(layout.n_dof)], -1)
    xi = np.linspace(0.0, 1.0, layout.motion_knots)
    motions = np.stack([3.0 * xi**2 - 2.0 * xi**3, xi])
    genes = np.clip(
        encode(layout, np.broadcast_to(path, (2, *path.shape)), motions), layout.gene_lower, layout.gene_upper
    )
    # With at most one motion gene (at ξ = ½, where both motions give ½) the two seeds coincide.
    _, first = np.unique(genes, axis=0, return_index=True)
    return genes[np.sort(first)]


def folded_individuals(layout: ChromosomeLayout, free: np.ndarray) -> np.ndarray:
    """Seeds that fold the arm: the straight-line path with the joints ``free`` (n_dof,) bool (those without position
    limits) held FOLD off it at every free interior knot, each either way or not at all, with the rest-to-rest cubic
    motion (README §5). Every sign pattern of the free joints but all zeros, or, past MAX_FOLDS of them, the patterns
    folding at most two joints; clipped to the gene bounds.

    Returns
    -------
    array, shape (n_folds, n_genes)
        Row order: the patterns in lexicographic order of their signs (−1, 0, +1), joint by joint.
    """
    joints = np.flatnonzero(free)
    if joints.size == 0 or layout.n_path_genes == 0:
        return np.zeros((0, layout.n_genes))
    patterns = np.array(np.meshgrid(*([[-1.0, 0.0, 1.0]] * joints.size), indexing="ij")).reshape(joints.size, -1).T
    patterns = patterns[np.any(patterns != 0, axis=1)]
    if len(patterns) > MAX_FOLDS:
        patterns = patterns[np.sum(patterns != 0, axis=1) <= 2][:MAX_FOLDS]
    line = seed_individuals(layout)[:1]
    offsets = np.zeros((len(patterns), layout.n_dof))
    offsets[:, joints] = FOLD * patterns
    n_interior = layout.n_path_genes // layout.n_dof
    genes = np.repeat(line, len(patterns), axis=0)
    genes[:, : layout.n_path_genes] += np.tile(offsets, n_interior)  # knot-major: the same offset at every knot
    return np.clip(genes, layout.gene_lower, layout.gene_upper)
