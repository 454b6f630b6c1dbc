"""A way around the obstacles: a collision-free path in joint space through the via points, found by RRT-Connect
(Kuffner & LaValle 2000) and shortened, that seeds the search and the refinement (README §Via points and obstacles).

The search's profiles start near the straight line through the via points; when an obstacle stands on it, a
population may never find the side it can pass on, and the refinement, which follows the constraints' gradients
from the least infeasible profile, can stay stuck inside (the planar 3R's pick-and-place at some seeds). A path that
goes around, even far from optimal in time, gives both a start on the right side.

Home-made rather than OMPL's: OMPL 2.0's Python bindings draw every planner's samples from one process-wide RNG
whose seed can be set once per process, so the same task and seed would plan another path on its second solve in
a process (a batch worker, a notebook), and they print nanobind's leak report on every exit. This one draws from the
solve's own generator and checks each edge's states in one batched distance call.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trajplan.problem.bind import Problem
from trajplan.robot.collision import Scene, near_distances, scene_primitives, self_distances

ROUTE_PAD = 0.01  # m: the path keeps this beyond the margin, so that a spline fitted to it still clears
COARSE = 0.05  # m: an edge's states are first checked this far apart (bodies' largest displacement)
FINE = 0.001  # m: an interval this short between two free states is taken as free (the pad covers it)
TURN = np.pi  # rad: the search range on either side of the ends for a joint without position limits
MAX_NODES = 2000  # per tree: beyond it the cell is taken to have no way through for this seed
PADDED_NODES = 300  # per tree, while the path keeps the pad too, and for every way after the first
SHORTCUTS = 60  # attempts to replace a stretch of the path by a straight edge
ROUTES = 3  # ways around planned per solve
MIN_STEP = 1e-3  # rad or m: a tree does not grow by a shorter edge (it is stopped there)
GROW = 0.2  # the longest edge a tree grows by, as a share of the joint box's diagonal


@dataclass(frozen=True)
class Route:
    """A collision-free polyline per segment between the start, the via points and the goal."""

    segments: tuple[np.ndarray, ...]  # each (n_waypoints, n_dof), rad or m, from its first end to its last


def routes_around(problem: Problem, rng: np.random.Generator, count: int = ROUTES) -> tuple[Route, ...] | None:
    """Up to ``count`` collision-free ways through the via points, each planned afresh (they often pass the
    obstacles on different sides); None when none is needed (no obstacle, or the straight line already clear), none
    when no way is found within MAX_NODES per tree.

    Each segment is planned on its own (start → via 1 → … → goal), keeping ``margin + ROUTE_PAD`` from every
    obstacle, and between the robot's own bodies that self-collision checks, or the margin alone where the pad
    closes the way.
    """
    scene = _moving(problem)
    if scene is None:
        return None
    passed = [problem.start, *([] if problem.via is None else problem.via.q), problem.goal]
    ends = list(zip(passed[:-1], passed[1:]))
    lower, upper = _joint_box(problem, np.array(passed))
    levers = _levers(problem, lower, upper)
    padded = _Checker(problem, scene.margin + ROUTE_PAD, levers)
    # The pad only where the ends keep it (a goal inside a box, near its walls, does not), and only while it
    # finds ways within PADDED_NODES: a cell whose passages the pad closes would fill the trees to no end.
    checks = [padded] if padded.slack(np.array(passed)).min() >= 0 else []
    checks.append(_Checker(problem, scene.margin, levers))
    if all(checks[0].edge(a, b) for a, b in ends):
        return None
    routes: list[Route] = []
    while len(routes) < count and checks:
        check = checks[0]
        segments = []
        for a, b in ends:
            # MAX_NODES for the first way only: the others are extra seeds, not worth as long a search
            nodes = PADDED_NODES if check is padded or routes else MAX_NODES
            path = _connect(check, a, b, lower, upper, rng, nodes)
            if path is None:
                break
            segments.append(_shortened(check, path, rng))
        else:
            routes.append(Route(tuple(segments)))
            continue
        checks.pop(0)  # no way with this clearance: the next, or none
    return tuple(routes)


def _moving(problem: Problem) -> Scene | None:
    """The robot's primitives that a route keeps clear: the obstacles' scene, else self-collision's; None: neither."""
    if problem.scene is not None and problem.scene.n_pairs > 0:
        return problem.scene
    own = problem.self_collision
    return own.scene if own is not None and own.n_pairs > 0 else None


def _joint_box(problem: Problem, passed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    limits = problem.limits
    lower = np.where(np.isfinite(limits.lower), limits.lower, passed.min(axis=0) - TURN)
    upper = np.where(np.isfinite(limits.upper), limits.upper, passed.max(axis=0) + TURN)
    return lower, upper


def _levers(problem: Problem, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """w (n_dof,): no point of the robot's primitives moves farther than Σ w_i |Δq_i| (m) along a straight edge in
    joint space, in any configuration within [lower, upper].

    A revolute joint's motion moves a point of a body beyond it by at most its distance to the joint's origin, which
    the fixed lengths between the joints' origins (plus a prismatic joint's reach) and the body's own extent bound;
    a prismatic joint moves every point beyond it by its own displacement.
    """
    model, scene = problem.robot, _moving(problem)
    n = model.n_dof
    extent = np.zeros(n + 1)  # body b's primitives lie within this of its origin
    for body, points, radius in (
        (scene.sphere_body, [scene.sphere_center], scene.sphere_radius),
        (scene.capsule_body, [scene.capsule_a, scene.capsule_b], scene.capsule_radius),
    ):
        far = np.max([np.linalg.norm(p, axis=-1) for p in points], axis=0, initial=0.0) + radius
        np.maximum.at(extent, body.astype(int), far)
    prismatic = np.array([kind == "prismatic" for kind in model.joint_types])
    link = np.linalg.norm(model.origins[:, :3, 3], axis=-1)  # joint i's origin from joint i-1's
    link = link + np.where(prismatic, np.maximum(np.abs(lower), np.abs(upper)), 0.0)  # a slide lengthens the chain
    levers = np.empty(n)
    for i in range(n):
        # body b ≥ i (the joint's own body is b = i + 1 in scene numbering, 0 the root)
        reach = np.cumsum(np.concatenate([[0.0], link[i + 1 :]])) + extent[i + 1 :]
        levers[i] = 1.0 if prismatic[i] else float(reach.max())
    return levers


class _Checker:
    """Whether configurations keep ``clearance`` from every obstacle and between the robot's own checked pairs, and
    straight edges between them throughout."""

    def __init__(self, problem: Problem, clearance: float, levers: np.ndarray) -> None:
        self.problem, self.clearance, self.levers = problem, clearance, levers

    def slack(self, q: np.ndarray) -> np.ndarray:
        """q (n, n_dof) → (n,) m: a lower bound of how far beyond the clearance the robot is from every obstacle,
        and half of that of its own closest pair: both of a pair's bodies move, so its distance changes by up to
        twice the largest displacement that `edge` certifies an interval with."""
        problem, slack = self.problem, np.full(len(q), np.inf)
        scene, own = problem.scene, problem.self_collision
        if scene is not None and scene.n_pairs > 0:
            spheres, capsules = scene_primitives(problem.robot, scene, q)
            d = near_distances(spheres, capsules, scene.obstacles, reach=self.clearance + COARSE)
            slack = d.min(axis=(-2, -1), initial=np.inf) - self.clearance
        if own is not None and own.n_pairs > 0:
            spheres, capsules = scene_primitives(problem.robot, own.scene, q)
            d = self_distances(spheres, capsules, own.pairs)
            slack = np.minimum(slack, 0.5 * (d.min(axis=-1, initial=np.inf) - self.clearance))
        return slack

    def reach(self, a: np.ndarray, b: np.ndarray) -> float:
        """How far along the straight edge from a (free) to b the way is certified free: the share s ∈ [0, 1] of the
        edge, 1 when all of it is; else the last coarse state before the first one inside the clearance, where the
        edge up to it is free, or 0."""
        s, slack = self._coarse(a, b)
        blocked = np.flatnonzero(slack < 0)
        if blocked.size == 0:
            return 1.0 if self._free(a, b, s, slack) else 0.0
        last = s[blocked[0] - 1] if blocked[0] > 0 else 0.0
        return float(last) if last > 0 and self.edge(a, a + last * (b - a)) else 0.0

    def edge(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether the straight edge from a to b keeps the clearance at every instant."""
        return self._free(a, b, *self._coarse(a, b))

    def _coarse(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The edge's states COARSE of body motion apart, as shares of it (n + 1,), and their slacks."""
        n = max(int(np.ceil(float(self.levers @ np.abs(b - a)) / COARSE)), 1)
        s = np.linspace(0.0, 1.0, n + 1)
        return s, self.slack(a + s[:, None] * (b - a))

    def _free(self, a: np.ndarray, b: np.ndarray, s: np.ndarray, slack: np.ndarray) -> bool:
        """Whether the edge is free, from its coarse states' slacks.

        Two states whose slacks add up to more than the bodies' largest displacement between them certify the
        interval between; where they do not, its midpoint is checked, down to intervals of FINE.
        """
        length = float(self.levers @ np.abs(b - a))
        lo, hi, at_lo, at_hi, spacing = s[:-1], s[1:], slack[:-1], slack[1:], length / (s.size - 1)
        while slack.min() >= 0:
            open_ = at_lo + at_hi < spacing
            if not open_.any() or spacing < FINE:
                return True
            lo, hi, at_lo, at_hi = lo[open_], hi[open_], at_lo[open_], at_hi[open_]
            middle = 0.5 * (lo + hi)
            slack = self.slack(a + middle[:, None] * (b - a))
            lo, hi = np.concatenate([lo, middle]), np.concatenate([middle, hi])
            at_lo, at_hi = np.concatenate([at_lo, slack]), np.concatenate([slack, at_hi])
            spacing *= 0.5
        return False


class _Tree:
    def __init__(self, root: np.ndarray, max_nodes: int) -> None:
        self.nodes = np.empty((max_nodes, root.size))
        self.parent = np.empty(max_nodes, dtype=int)
        self.nodes[0], self.parent[0], self.size = root, -1, 1

    def nearest(self, q: np.ndarray) -> int:
        return int(np.argmin(np.sum((self.nodes[: self.size] - q) ** 2, axis=-1)))

    def extend(self, check: _Checker, target: np.ndarray, grow: float) -> tuple[int, bool] | None:
        """Grow by one edge from the nearest node towards target, at most ``grow`` long, and as far along it as the
        way is free: the new node and whether it is the whole step (target reached, or ``grow`` gone), or None.

        Stopping at the first blocked state, rather than dropping the step, lets a tree rooted deep in a shelf or a
        cage grow out of it: there nearly every whole step towards a random state is blocked.
        """
        if self.size == len(self.nodes):
            return None
        near = self.nearest(target)
        step = target - self.nodes[near]
        length = float(np.linalg.norm(step))
        new = target if length <= grow else self.nodes[near] + step * (grow / length)
        share = check.reach(self.nodes[near], new)
        if share * min(length, grow) < MIN_STEP:
            return None
        self.nodes[self.size] = new if share == 1.0 else self.nodes[near] + share * (new - self.nodes[near])
        self.parent[self.size] = near
        self.size += 1
        return self.size - 1, share == 1.0

    def branch(self, k: int) -> np.ndarray:
        """The nodes from the root to node k."""
        out = []
        while k >= 0:
            out.append(self.nodes[k])
            k = int(self.parent[k])
        return np.array(out[::-1])


def _connect(
    check: _Checker,
    a: np.ndarray,
    b: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    rng: np.random.Generator,
    max_nodes: int,
) -> np.ndarray | None:
    """RRT-Connect from a to b within [lower, upper]: the path (n, n_dof), or None when a tree has max_nodes."""
    grow = GROW * float(np.linalg.norm(upper - lower))
    trees = [_Tree(a, max_nodes), _Tree(b, max_nodes)]
    while max(tree.size for tree in trees) < max_nodes:
        grown = trees[0].extend(check, rng.uniform(lower, upper), grow)
        if grown is not None:
            new = trees[0].nodes[grown[0]]
            # CONNECT: the other tree heads for it, step by step, until it arrives or is stopped
            while (joined := trees[1].extend(check, new, grow)) is not None:
                j, whole = joined
                if np.array_equal(trees[1].nodes[j], new):
                    path = np.concatenate([trees[0].branch(grown[0]), trees[1].branch(j)[::-1]])
                    return path if np.array_equal(path[0], a) else path[::-1]
                if not whole:
                    break
        trees.reverse()
    return None


def _shortened(check: _Checker, path: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The path with stretches replaced by straight edges where those are free (random shortcuts, then the
    waypoints that a straight edge between their neighbours makes redundant)."""
    for _ in range(SHORTCUTS):
        if len(path) <= 2:
            break
        i, j = sorted(rng.choice(len(path), size=2, replace=False))
        if j - i > 1 and check.edge(path[i], path[j]):
            path = np.concatenate([path[: i + 1], path[j:]])
    k = 1
    while k < len(path) - 1:
        if check.edge(path[k - 1], path[k + 1]):
            path = np.delete(path, k, axis=0)
        else:
            k += 1
    return path
