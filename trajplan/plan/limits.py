"""Every limit a trajectory keeps: one object per family, with the three faces the method needs (README §3, §4,
§Refinement, Output).

- The search face: what the limit does to a profile's admissible set of T in the exact evaluation that the genetic
  search, the dense re-check and `verify` share (`trajplan.plan.evaluate`): a least T (the kinematic limits, Bendali
  2012, eqs. 3.5-3.6), the torque band of every sample (eq. 3.10, table 3.1), or a violation that no T mends (the
  position limits, the obstacles).
- The refinement face: its rows g(x) ≥ 0 and their Jacobian in a stage's NLP (`rows`).
- The verification face: its largest use along a trajectory (`usage`; 1 = on the limit), which `verify` checks.

`LIMITS` is the registry that the search, the refinement and `verify` iterate over: a new constraint (a Cartesian
speed limit) is one class here and one entry there. The margin has one policy, `Clearance`'s, which `SelfClearance`
(the robot's own pairs) inherits: the search keeps SEARCH_PAD more than the margin (with a bound between its coarse
samples), the refinement CLEARANCE_PAD more (on a grid CLEARANCE_REFINE times denser), and `verify` allows
VERIFY_TOLERANCE less (rounding).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np
import scipy.sparse as sp

from trajplan.method.admissible import (
    AdmissibleSet,
    TorqueBand,
    position_usage,
    position_violation_of,
    rate_bound,
    rate_usage,
    torque_band,
)
from trajplan.method.local import Deferred, RowsOnDemand
from trajplan.method.profile import Profile, family_basis, rest_spline, sample_profile
from trajplan.plan.stage import JointJacobian, StageGrid, StageState
from trajplan.robot.collision import (
    Capsules,
    ClosestApproach,
    Scene,
    Spheres,
    closest_approach,
    closest_self_approach,
    least_along_motions,
    listed_distance_jacobians,
    near_distances,
    pair_distances_at,
    scene_distance_jacobians,
    scene_frames,
    scene_primitives,
    self_distance_jacobians,
    self_distances,
)

if TYPE_CHECKING:
    from trajplan.plan.solution import Trajectory
    from trajplan.problem.bind import Problem
    from trajplan.robot.dynamics import TorqueTerms

VIA_SPARE = 2e-6  # rad or m: twice SLSQP's accuracy on a row (`trajplan.plan.refine.SQP_TOLERANCE`)
VERIFY_TOLERANCE = 1e-9  # normalised use (or m) allowed beyond a limit by `verify`: rounding, nothing more
POSITION_MARGIN = 2e-6  # of the range: twice SLSQP's accuracy, so that the exact check (1e-12 rad) holds
# m: the search keeps this much more than the margin. Its bound between samples (`clearance_deficit`) takes a chord
# for the arc a point travels; the GA's best profiles graze that bound, and would break the margin on the dense grid
# by the difference (~κ h³).
SEARCH_PAD = 1e-4
# (robot primitive, obstacle) pairs × samples per block of `clearance_deficit`: its broad phase holds ~12 float64 per
# pair-sample (~100 MB), and the exact distances of the near pairs go by chunks of EXACT_CHUNK (~170 MB at most).
CLEARANCE_BLOCK = 2**20
CLEARANCE_SCALE = 0.25  # m: a distance row is (d - margin)/scale, so screening passes its peaks within 5 cm of it
# The refinement keeps the distances CLEARANCE_PAD above the margin on its grid (CLEARANCE_REFINE times the torques'):
# a distance dips by ~d''h²/8 between samples h apart (d'' ≈ 70 m per unit ξ² for the planar arms' tips: 3.5e-5 m
# at h = 1/512), which the dense re-check would otherwise catch.
CLEARANCE_PAD = 1e-4  # m
# m: a refinement stage keeps rows for the pairs that come within this of the margin at its start (`stage_pairs`):
# the rows of the others would cost memory and time (a Panda in a cell has ~700 pairs, most far apart at every sample).
STAGE_INFLUENCE = 0.1
VIA_GAP = 1e-3  # ξ: the least gap between two via points' times, and between a via point and either end
# `Clearance.between`: bodies moving less than this between two samples need no sample in between (the chord and the
# arc then differ by ~κδ² ≈ 1e-12 m), and at most this many halvings of an interval (2⁻⁴⁰ of the dense grid's step).
BETWEEN_STEP = 1e-6  # m
BETWEEN_LEVELS = 40

# A family's rows in a stage: ``(g, dg/dx, block)``: rows (m,) feasible where ≥ 0, their Jacobian (m, n_var): an
# array, or compressed sparse rows for the kinematic families (a row there touches one joint's ordinates and T), and
# the length of the row blocks that sample one function in order (a limit of one joint along the grid, its knots or
# its pieces), which the optimiser's screening reads.
Rows = tuple[np.ndarray, np.ndarray | sp.csr_matrix | Deferred | RowsOnDemand, int]


@dataclass(frozen=True, eq=False)
class SearchSamples:
    """What the exact evaluation samples of a population of profiles, for the limits' search faces.

    Arrays have a leading population axis; ξ-derivatives are (n_pop, n_samples, n_dof).
    """

    Q1: np.ndarray  # Q' at the check samples
    Q2: np.ndarray  # Q'' at the check samples
    Q3: np.ndarray  # Q''' at the check samples, and both one-sided values at every knot when a jerk limit applies
    path_range: tuple[np.ndarray, np.ndarray]  # (n_pop, n_dof) each: the exact extremes of the path
    q: np.ndarray  # Q at the check samples: the grid's n_grid first, in order along the motion, then the extra ones
    n_grid: int
    search: bool  # the search's coarse grid: obstacles kept between samples too, by a bound, with SEARCH_PAD more


@dataclass(frozen=True)
class Between:
    """The least distance any body comes to any obstacle anywhere on a profile (`Clearance.between`), m, and where."""

    distance: float  # m: a lower bound that is also attained to BETWEEN_STEP (the samples' own distance or less)
    xi: float  # ξ of the interval where it is reached


class Limit:
    """A limit family: subclasses implement the faces that apply to them."""

    kind: str  # the family's name: a `LimitUsage` field for a joint limit
    spans_via_times: ClassVar[bool] = False  # its rows depend on the via points' ξ (the stage's last variables)

    def active(self, problem: Problem) -> bool:
        """Whether the problem has this limit at all."""
        return True

    def rows(self, state: StageState) -> Rows:
        """Refinement face: rows g ≥ 0 at a stage's point, their Jacobian and their block length."""
        raise NotImplementedError


class JointLimit(Limit):
    """A limit per joint, reported in `LimitUsage` under its ``kind``."""

    def usage(self, problem: Problem, trajectory: Trajectory) -> np.ndarray:
        """Verification face: the largest normalised use of each joint's limit along a trajectory, shape (n_dof,)."""
        raise NotImplementedError


class RateLimit(JointLimit):
    """|q⁽ᵈ⁾| ≤ limit: velocity (d = 1), acceleration (d = 2) or jerk (d = 3) (eqs. 3.5-3.6)."""

    def __init__(self, kind: str, derivative: int) -> None:
        self.kind, self.derivative = kind, derivative  # one class serves the three families

    def bound(self, problem: Problem) -> np.ndarray:
        return getattr(problem.limits, self.kind)

    def least_duration(self, problem: Problem, samples: SearchSamples) -> np.ndarray:
        """Search face: T ≥ (max |Q⁽ᵈ⁾|/limit)^(1/d), per profile, shape (n_pop,); 0 without a limit."""
        X = (samples.Q1, samples.Q2, samples.Q3)[self.derivative - 1]
        return rate_bound(X, self.bound(problem), self.derivative)

    def rows(self, state: StageState) -> Rows:
        """|q̇| ≤ v at every knot and every extremum of Q' inside a piece (Q' is quadratic there); |q̈| ≤ a at every
        breakpoint (Q'' is linear on a piece); |q⃛| ≤ j on every piece (Q''' is constant): all exact."""
        limit = self.bound(state.problem)
        if self.derivative == 1:
            X, dX = state.extreme_rows(1, limit)
        else:
            K = state.grid.knot_acceleration if self.derivative == 2 else state.grid.jerk
            X, dX = state.linear_rows(K, self.derivative, limit)
        return _both_sides_sparse(X, dX, np.isfinite(limit))

    def usage(self, problem: Problem, trajectory: Trajectory) -> np.ndarray:
        series = (trajectory.qd, trajectory.qdd, trajectory.qddd)[self.derivative - 1]
        return rate_usage(series, self.bound(problem))


class PositionLimit(JointLimit):
    """lower ≤ q ≤ upper: a property of the path alone, which no T mends."""

    kind = "position"

    def violation(self, problem: Problem, samples: SearchSamples) -> np.ndarray:
        """Search face: the path's excess over the limits, over each joint's range, summed; shape (n_pop,)."""
        low, high = samples.path_range
        return position_violation_of(low, high, problem.limits.lower, problem.limits.upper)

    def rows(self, state: StageState) -> Rows:
        """At every knot and at every extremum of Q inside a piece, over the joint's range: exact."""
        limits = state.problem.limits
        span = np.where(np.isfinite(limits.upper - limits.lower), limits.upper - limits.lower, 1.0)
        q, dq = state.extreme_rows(0, span)
        at_end = ~np.any(dq.ordinates, axis=-1)  # the ends' rows (zeroed): data, not constraints
        rows, jacobians = [], []
        for side, bound in ((1.0, limits.lower), (-1.0, limits.upper)):
            finite = np.isfinite(bound)
            inside = side * (q[:, finite] - bound[finite] / span[finite]) - POSITION_MARGIN
            rows.append(np.where(at_end[:, finite], 1.0, inside).T.ravel())  # (joint, sample) order
            jacobians.append(side * dq.rows(finite))
        return np.concatenate(rows), sp.vstack(jacobians, format="csr"), q.shape[0]

    def usage(self, problem: Problem, trajectory: Trajectory) -> np.ndarray:
        return position_usage(trajectory.q, problem.limits.lower, problem.limits.upper)


class EffortLimit(JointLimit):
    """|τ| ≤ τmax, with τ = h/T² + Fv∘Q'/T + G + Fs∘sign(Q') (eq. 3.10)."""

    kind = "effort"

    def band(self, problem: Problem, Q1: np.ndarray, terms: TorqueTerms) -> TorqueBand:
        """Search face: the band -1 ≤ h̄ u² + K̄ u + Ḡ ≤ 1 of every sample and joint (table 3.1)."""
        model, effort = problem.robot, problem.limits.effort
        return torque_band(Q1, terms.h, terms.G, effort=effort, coulomb=model.coulomb, viscous=model.viscous)

    def rows(self, state: StageState) -> Rows:
        """|τ̄| ≤ 1 at every sample of the stage's grid; the Jacobian is computed when screening first needs a row."""
        joints = np.ones(state.C.shape[1], bool)
        X = state.tau_bar.T  # (joint, sample) order
        n_var = (state.C.shape[0] - 2) * state.C.shape[1] + 1
        jacobian = Deferred((2 * X.size, n_var), lambda: _both_sides(state.tau_bar, state.dtau_bar, joints)[1])
        return np.concatenate([(1.0 - X).ravel(), (1.0 + X).ravel()]), jacobian, X.shape[1]

    def usage(self, problem: Problem, trajectory: Trajectory) -> np.ndarray:
        return rate_usage(trajectory.tau, problem.limits.effort)


class Clearance(Limit):
    """Every robot body keeps the margin from every obstacle (README §Via points and obstacles), m."""

    kind = "clearance"

    def active(self, problem: Problem) -> bool:
        return problem.scene is not None and problem.scene.n_pairs > 0

    def violation(self, problem: Problem, samples: SearchSamples) -> np.ndarray:
        """Search face: how far each profile comes inside the margin, m (0 where it keeps it); shape (n_pop,)."""
        if samples.search:  # the grid with the bound between its samples, and the extra samples alone
            grid, extra = samples.q[:, : samples.n_grid], samples.q[:, samples.n_grid :]
            return np.maximum(
                clearance_deficit(problem, grid, SEARCH_PAD, between=True, limit=self),
                clearance_deficit(problem, extra, SEARCH_PAD, limit=self),
            )
        return clearance_deficit(problem, samples.q, limit=self)

    # What the faces share with `SelfClearance`: the primitives posed, the margin, the distances and how far a pair's
    # distance can change when its primitives move.

    def scene(self, problem: Problem) -> Scene:
        """The robot's primitives that this family poses."""
        return problem.scene

    def margin(self, problem: Problem) -> float:
        """The clearance kept, m."""
        return problem.scene.margin

    def n_pairs(self, problem: Problem) -> int:
        """The distances at one sample: primitives × obstacles."""
        return problem.scene.n_pairs

    def distances(
        self,
        problem: Problem,
        spheres: Spheres,
        capsules: Capsules,
        reach: float | np.ndarray | None = None,
        neighbours: bool = False,
    ) -> np.ndarray:
        """The signed distances (..., n_p, n_o), m: exact where they may be below ``reach`` (`near_distances`)."""
        return near_distances(spheres, capsules, problem.scene.obstacles, reach, neighbours=neighbours)

    def pair_steps(self, problem: Problem, step: np.ndarray) -> np.ndarray:
        """How far each distance can change when each primitive moves by ``step`` (..., n_p), m, broadcast against
        `distances`: a primitive's own displacement, the obstacles being fixed."""
        return step[..., None]

    def least_along(
        self, problem: Problem, spheres: Spheres, capsules: Capsules, reach: float, step: np.ndarray
    ) -> np.ndarray:
        """The least distance along each motion (n_pop,), m, at its samples and between them by the bound
        (d₁ + d₂ − δ)/2, ``step`` δ (n_pop, n_samples − 1, n_p) each primitive's displacement between two samples:
        exact where below ``reach``, ≥ ``reach`` elsewhere. The obstacles stand still, so the broad phase bounds runs
        of samples at once (`least_along_motions`)."""
        return least_along_motions(spheres, capsules, self.scene(problem).obstacles, reach, step)

    def rows(self, state: StageState) -> Rows:
        """Signed distance ≥ margin + CLEARANCE_PAD at every sample of a grid CLEARANCE_REFINE times denser than
        the torques'. The distances and their derivatives are exact (`scene_distance_jacobians`); between samples
        the dense re-check decides. One block per (primitive, obstacle) pair."""
        scene = state.problem.scene
        n_ordinates = state.C[1:-1].size
        if scene is None or scene.n_pairs == 0:
            return np.zeros(0), np.zeros((0, n_ordinates + 1)), 1
        B0, robot, pairs = state.grid.clearance, state.problem.robot, state.grid.pairs
        if pairs is None:
            d, dd = scene_distance_jacobians(robot, scene, B0 @ state.C)  # (s, p, o), (s, p, o, j)
            d, dd = d.reshape(d.shape[0], -1), dd.reshape(dd.shape[0], -1, dd.shape[-1])
            return _distance_rows(d, lambda pair, sample: dd[sample, pair], B0, scene.margin, robot.n_dof)
        # the pairs that came near at the stage's start (the others cannot reach the margin within it), their
        # derivatives only where screening asks for a row: a few hundred of tens of thousands
        frames = scene_frames(robot, B0 @ state.C)
        d = pair_distances_at(robot, scene, frames, pairs)  # (s, m)
        return _distance_rows(
            d,
            lambda pair, sample: listed_distance_jacobians(robot, scene, frames, sample, pairs[pair]),
            B0,
            scene.margin,
            robot.n_dof,
        )

    def stage_pairs(
        self, problem: Problem, grid: StageGrid, C: np.ndarray, influence: float = STAGE_INFLUENCE
    ) -> np.ndarray:
        """The pairs that get rows in a stage started from ordinates C: those whose distance comes within
        ``influence`` of the margin somewhere on the stage's distance grid, shape (m, 2) (primitive, obstacle).

        A pair farther than that at the start would have to move STAGE_INFLUENCE within one stage to break the
        margin; if one does, the dense re-check after the refinement catches it and refines again, from there.
        """
        spheres, capsules = scene_primitives(problem.robot, self.scene(problem), grid.clearance @ C)
        reach = self.margin(problem) + CLEARANCE_PAD + influence
        return self.listed(problem, self.distances(problem, spheres, capsules, reach).min(axis=0) < reach)

    def listed(self, problem: Problem, near: np.ndarray) -> np.ndarray:
        """The pairs (m, 2) where ``near`` (one entry per distance at a sample: (n_p, n_o)) is true."""
        return np.argwhere(near)

    def likely_pairs(self, problem: Problem) -> np.ndarray:
        """The pairs a refinement stage is likely to keep rows for (`stage_pairs`), for the memory estimate made
        before the solve, (m, 2) (primitive row: spheres first; obstacle column): those within 3 STAGE_INFLUENCE of
        the margin along the straight joint path through the via points (the search's first seed), 101 samples a
        segment."""
        via = np.zeros((0, problem.start.size)) if problem.via is None else problem.via.q
        passed = np.concatenate([problem.start[None], via, problem.goal[None]])
        lam = np.linspace(0.0, 1.0, 101)[:, None, None]
        q = (passed[:-1] + lam * (passed[1:] - passed[:-1])).reshape(-1, problem.start.size)
        spheres, capsules = scene_primitives(problem.robot, self.scene(problem), q)
        reach = self.margin(problem) + CLEARANCE_PAD + 3 * STAGE_INFLUENCE
        return self.listed(problem, self.distances(problem, spheres, capsules, reach).min(axis=0) < reach)

    def usage(self, problem: Problem, trajectory: Trajectory) -> ClosestApproach:
        """Verification face: the closest approach of any body to any obstacle on the trajectory's samples."""
        return closest_approach(problem.robot, problem.scene, trajectory.q)

    def holds_between(self, problem: Problem, profile: Profile, xi: np.ndarray) -> bool:
        """Whether every body keeps the margin from every obstacle at every instant of the profile, not only at the
        samples ξ (`between`): what `verify` checks, so that a result that passes is collision-free throughout."""
        if not self.active(problem):
            return True
        return self.between(problem, profile, xi).distance >= self.margin(problem) - VERIFY_TOLERANCE

    def between(self, problem: Problem, profile: Profile, xi: np.ndarray) -> Between:
        """Verification face between samples: the least distance any body can come to any obstacle anywhere on the
        profile, not only at the samples ξ (README §Via points and obstacles).

        Between two neighbouring samples a primitive whose points move by at most δ stays within δ of both poses,
        so its distance is at least (d₁ + d₂ − δ)/2 there (the distance is 1-Lipschitz), and that bound is never
        above the samples' own distances. Wherever it falls below the margin (less VERIFY_TOLERANCE) the interval is
        halved at a new sample of the profile, until the bound clears the margin or the bodies move less than
        BETWEEN_STEP across it (the chord is then the arc to ~1e-12 m, and the bound is the distance). Only the
        intervals that come close are refined: a few dozen more profile samples in all.
        """
        margin = self.margin(problem) - VERIFY_TOLERANCE
        xi = np.asarray(xi, float)
        lo, hi = xi[:-1], xi[1:]
        # Every sample posed once; its distances need the broad phase's reach first: a pair farther apart than the
        # margin plus the widest interval's δ at both ends of an interval clears it there, and halving only narrows δ.
        q = sample_profile(profile, xi).value
        spheres, capsules = scene_primitives(problem.robot, self.scene(problem), q)
        poses = (spheres.center, np.stack([capsules.a, capsules.b], axis=-2), q)
        steps = _interval_steps(*(x[:-1] for x in poses), *(x[1:] for x in poses))
        reach = margin + float(self.pair_steps(problem, steps).max(initial=0.0))
        ends = (self.distances(problem, spheres, capsules, reach), *poses)
        ends_lo, ends_hi = tuple(x[:-1] for x in ends), tuple(x[1:] for x in ends)
        lowest, at = math.inf, math.nan
        for level in range(BETWEEN_LEVELS + 1):
            bound, step = self._interval_bound(problem, ends_lo, ends_hi)
            refine = (bound < margin) & (step > BETWEEN_STEP) & (level < BETWEEN_LEVELS)
            done = np.flatnonzero(~refine)
            if done.size:
                k = done[np.argmin(bound[done])]
                if bound[k] < lowest:
                    lowest, at = float(bound[k]), float(0.5 * (lo[k] + hi[k]))
            if not refine.any():
                break
            lo, hi = lo[refine], hi[refine]
            ends_lo, ends_hi = (tuple(x[refine] for x in ends) for ends in (ends_lo, ends_hi))
            mid = 0.5 * (lo + hi)
            at_mid = self._poses(problem, profile, mid, reach)
            lo, hi = np.concatenate([lo, mid]), np.concatenate([mid, hi])
            ends_lo = tuple(np.concatenate(pair) for pair in zip(ends_lo, at_mid))
            ends_hi = tuple(np.concatenate(pair) for pair in zip(at_mid, ends_hi))
        return Between(distance=lowest, xi=at)

    def _poses(self, problem: Problem, profile: Profile, xi: np.ndarray, reach: float) -> tuple[np.ndarray, ...]:
        """At ξ (n,): the distances (`distances`: (n, n_p, n_o) to the obstacles, spheres first); the spheres'
        centres (n, n_s, 3); the capsules' axis ends (n, n_c, 2, 3); q (n, n_dof)."""
        q = sample_profile(profile, xi).value
        spheres, capsules = scene_primitives(problem.robot, self.scene(problem), q)
        d = self.distances(problem, spheres, capsules, reach)
        return d, spheres.center, np.stack([capsules.a, capsules.b], axis=-2), q

    def _interval_bound(
        self, problem: Problem, ends_lo: tuple[np.ndarray, ...], ends_hi: tuple[np.ndarray, ...]
    ) -> tuple[np.ndarray, np.ndarray]:
        """(d₁ + d₂ − δ)/2 per interval, least over the pairs, and the largest displacement δ of a pair, m
        (`_interval_steps`, `pair_steps`)."""
        (d_lo, *pose_lo), (d_hi, *pose_hi) = ends_lo, ends_hi
        step = self.pair_steps(problem, _interval_steps(*pose_lo, *pose_hi))
        bound = 0.5 * (d_lo + d_hi - step)
        axes = tuple(range(1, bound.ndim))
        return bound.min(axis=axes, initial=np.inf), step.max(axis=axes, initial=0.0)

    def broken(self, problem: Problem, closest: ClosestApproach, trajectory: Trajectory) -> list[str]:
        """What `verify` reports: the margin broken by more than VERIFY_TOLERANCE m, or nothing."""
        margin = problem.scene.margin
        if closest.distance >= margin - VERIFY_TOLERANCE:
            return []
        return [
            f"obstacles: link '{closest.link}' comes within {closest.distance:.6g} m of {closest.obstacle} at "
            f"t = {trajectory.t[closest.sample]:.6g} s (margin {margin:.6g} m)"
        ]


class SelfClearance(Clearance):
    """Every pair of the robot's own bodies that self-collision checks keeps the margin (README §Self-collision), m.

    The obstacles' policy throughout (SEARCH_PAD and the bound between the search's samples, CLEARANCE_PAD on the
    refinement's denser grid with rows for the pairs near at a stage's start, `verify`'s halving between the dense
    samples): only the pairs and their distances differ. Both primitives of a pair move, so a pair's distance
    changes at most by the sum of their displacements (`pair_steps`).
    """

    kind = "self_clearance"

    def active(self, problem: Problem) -> bool:
        return problem.self_collision is not None and problem.self_collision.n_pairs > 0

    def scene(self, problem: Problem) -> Scene:
        return problem.self_collision.scene

    def margin(self, problem: Problem) -> float:
        return problem.self_collision.margin

    def n_pairs(self, problem: Problem) -> int:
        return problem.self_collision.n_pairs

    def distances(
        self,
        problem: Problem,
        spheres: Spheres,
        capsules: Capsules,
        reach: float | np.ndarray | None = None,
        neighbours: bool = False,
    ) -> np.ndarray:
        """The signed distances of the listed pairs (..., m), m, all exact: a pair list is short (a Panda with its
        SRDF: 690 sphere pairs), and a sphere pair's exact distance costs what a broad phase's bound would."""
        return self_distances(spheres, capsules, problem.self_collision.pairs)

    def pair_steps(self, problem: Problem, step: np.ndarray) -> np.ndarray:
        """δ₁ + δ₂ per pair (..., m): by the triangle inequality, the distance of two moving shapes changes by at
        most the sum of their displacements (the sum of both levers)."""
        pairs = problem.self_collision.pairs
        return step[..., pairs[:, 0]] + step[..., pairs[:, 1]]

    def least_along(
        self, problem: Problem, spheres: Spheres, capsules: Capsules, reach: float, step: np.ndarray
    ) -> np.ndarray:
        """`Clearance.least_along` for the robot's own pairs: both bodies move, so every pair at every sample, exact
        where it may come within reach + δ/2 (a pair farther than that at both ends of an interval keeps the margin
        across it too; each sample's reach takes the larger δ of its two intervals)."""
        widest = np.maximum(np.pad(step, ((0, 0), (1, 0), (0, 0))), np.pad(step, ((0, 0), (0, 1), (0, 0))))
        widest, step = self.pair_steps(problem, widest), self.pair_steps(problem, step)  # per pair now
        distance = self.distances(problem, spheres, capsules, reach + 0.5 * widest, neighbours=True)
        bound = 0.5 * (distance[:, 1:] + distance[:, :-1] - step)
        axes = tuple(range(1, distance.ndim))
        return np.minimum(distance.min(axis=axes, initial=np.inf), bound.min(axis=axes, initial=np.inf))

    def listed(self, problem: Problem, near: np.ndarray) -> np.ndarray:
        return problem.self_collision.pairs[near]

    def rows(self, state: StageState) -> Rows:
        """Signed distance ≥ margin + CLEARANCE_PAD for each pair at every sample of the distances' grid, exact
        with their derivatives (`self_distance_jacobians`); one block per pair, as `Clearance.rows`."""
        problem = state.problem
        if not self.active(problem):
            return np.zeros(0), np.zeros((0, state.C[1:-1].size + 1)), 1
        B0 = state.grid.clearance
        d, dd = self_distance_jacobians(problem.robot, problem.self_collision, B0 @ state.C, state.grid.self_pairs)
        return _distance_rows(d, lambda pair, sample: dd[sample, pair], B0, self.margin(problem), problem.robot.n_dof)

    def usage(self, problem: Problem, trajectory: Trajectory) -> ClosestApproach:
        """Verification face: the closest approach of two of the robot's bodies on the trajectory's samples (the
        other link in ``obstacle``)."""
        return closest_self_approach(problem.robot, problem.self_collision, trajectory.q)

    def broken(self, problem: Problem, closest: ClosestApproach, trajectory: Trajectory) -> list[str]:
        margin = self.margin(problem)
        if closest.distance >= margin - VERIFY_TOLERANCE:
            return []
        return [
            f"self-collision: link '{closest.link}' comes within {closest.distance:.6g} m of link '{closest.obstacle}'"
            f" at t = {trajectory.t[closest.sample]:.6g} s (margin {margin:.6g} m)"
        ]


class ViaPoints(Limit):
    """The path passes each via point, in order, within its tolerance (README §Via points). The search holds them as
    fixed path knots, so its representation meets them: this family has no search face."""

    kind = "via"
    spans_via_times = True

    def active(self, problem: Problem) -> bool:
        return problem.via is not None

    def residuals(self, state: StageState) -> tuple[np.ndarray, np.ndarray]:
        """Q(ξ_k) - q_k of every via point (n_via, n_dof), rad or m, and its derivative (n_via, n_dof, n_var)."""
        n_knots, n_dof = state.C.shape
        n_via = state.via_xi.size
        basis = family_basis(rest_spline(state.grid.knots, state.grid.ends), state.via_xi)  # (4, n_via, n_knots)
        residual = basis[0] @ state.C - state.problem.via.q
        dC = np.einsum("vk,ij->vikj", basis[0][:, 1:-1], np.eye(n_dof)).reshape(n_via, n_dof, -1)
        dxi = np.einsum("vi,vw->viw", basis[1] @ state.C, np.eye(n_via))  # ∂/∂ξ_k: Q'(ξ_k), on its own row only
        return residual, np.concatenate([dC, np.zeros((n_via, n_dof, 1)), dxi], axis=-1)

    def rows_and_equalities(self, state: StageState) -> tuple[Rows, tuple[np.ndarray, np.ndarray]]:
        """Inequality rows and equality rows, each with its Jacobian. A joint with a tolerance gives
        |Q_i(ξ_k) - q_ki| ≤ tol_ki (two rows); an exact one (tol = 0) Q_i(ξ_k) = q_ki. The times keep their order:
        ξ_k+1 - ξ_k ≥ VIA_GAP."""
        n_var = state.C[1:-1].size + 1 + state.via_xi.size
        if state.via_xi.size == 0:
            return (np.zeros(0), np.zeros((0, n_var)), 1), (np.zeros(0), np.zeros((0, n_var)))
        residual, jacobian = self.residuals(state)
        loose = state.problem.via.tolerance > 0
        tolerance = self.aimed(state.problem)
        g = np.concatenate([(tolerance - residual)[loose], (tolerance + residual)[loose]])
        dg = np.concatenate([-jacobian[loose], jacobian[loose]])
        n_via = state.via_xi.size
        order = np.zeros((n_via - 1, n_var))
        order[:, -n_via:] = np.eye(n_via)[1:] - np.eye(n_via)[:-1]
        g = np.concatenate([g, np.diff(state.via_xi) - VIA_GAP])
        dg = np.concatenate([dg, order])
        return (g, dg, 1), (residual[~loose], jacobian[~loose])

    def rows(self, state: StageState) -> Rows:
        return self.rows_and_equalities(state)[0]

    def aimed(self, problem: Problem) -> np.ndarray:
        """The tolerance the refinement aims at (n_via, n_dof): VIA_SPARE inside the task's (half of it when
        narrower), beyond SLSQP's accuracy on its rows, so that `verify`'s check of the result passes."""
        tolerance = problem.via.tolerance
        return tolerance - np.minimum(VIA_SPARE, 0.5 * tolerance)

    def usage(self, problem: Problem, profile: Profile, via_xi: np.ndarray) -> np.ndarray:
        """Verification face: how far each joint passes beyond each via point's tolerance at its ξ, rad or m, shape
        (n_via, n_dof) (≤ 0: kept)."""
        at = sample_profile(profile, via_xi).value
        return np.abs(at - problem.via.q) - problem.via.tolerance


POSITION = PositionLimit()
VELOCITY = RateLimit("velocity", 1)
ACCELERATION = RateLimit("acceleration", 2)
JERK = RateLimit("jerk", 3)
EFFORT = EffortLimit()
CLEARANCE = Clearance()
SELF_CLEARANCE = SelfClearance()
CLEARANCES: tuple[Clearance, ...] = (CLEARANCE, SELF_CLEARANCE)  # the distance families: obstacles, the robot itself
VIA = ViaPoints()
RATE_LIMITS: tuple[RateLimit, ...] = (VELOCITY, ACCELERATION, JERK)
JOINT_LIMITS: tuple[JointLimit, ...] = (POSITION, VELOCITY, ACCELERATION, JERK, EFFORT)  # `LimitUsage`'s order
LIMITS: tuple[Limit, ...] = (*JOINT_LIMITS, *CLEARANCES, VIA)  # the registry: every constraint of a trajectory


def _both_sides(X: np.ndarray, dX: np.ndarray, joints: np.ndarray) -> Rows:
    """Rows 1 - X ≥ 0 and 1 + X ≥ 0 (that is |X| ≤ 1) of the selected joints, joint by joint along the samples."""
    X, dX = X[:, joints].T, np.moveaxis(dX[:, joints], 0, 1).reshape(-1, dX.shape[-1])  # (joint, sample) order
    return np.concatenate([(1.0 - X).ravel(), (1.0 + X).ravel()]), np.concatenate([-dX, dX]), X.shape[1]


def _both_sides_sparse(X: np.ndarray, dX: JointJacobian, joints: np.ndarray) -> Rows:
    """`_both_sides` of a quantity whose rows touch one joint each: the same rows, their Jacobian sparse."""
    one_side = dX.rows(joints)
    X = X[:, joints].T
    return np.concatenate([(1.0 - X).ravel(), (1.0 + X).ravel()]), sp.vstack([-one_side, one_side], "csr"), X.shape[1]


def _interval_steps(
    s_lo: np.ndarray, c_lo: np.ndarray, q_lo: np.ndarray, s_hi: np.ndarray, c_hi: np.ndarray, q_hi: np.ndarray
) -> np.ndarray:
    """How far each primitive may move between two poses, per interval (n, n_p), m.

    A primitive's displacement between the two poses (a rigid motion moves the points of a segment by an affine
    field: its ends move most), widened by the arc's bulge over that chord: a point turned by θ about an axis leaves
    its chord c by c·θ/4 at most, and the joints turn by Θ = Σ|Δq| at most, so δ(1 + Θ) bounds it.
    """
    chord = np.concatenate(
        [np.linalg.norm(s_hi - s_lo, axis=-1), np.linalg.norm(c_hi - c_lo, axis=-1).max(axis=-1, initial=0.0)],
        axis=-1,
    )  # a sphere's centre, a capsule's farther-moving end
    return chord * (1.0 + np.abs(q_hi - q_lo).sum(axis=-1))[:, None]


def _distance_rows(
    d: np.ndarray,
    derivative: Callable[[np.ndarray, np.ndarray], np.ndarray],
    B0: np.ndarray,
    margin: float,
    n_dof: int,
) -> Rows:
    """Rows (d − margin − CLEARANCE_PAD)/CLEARANCE_SCALE ≥ 0 of distances d (s, m) at the samples Q = B0 C of the
    distances' grid (B0: (s, n_knots)), one block of s rows per pair; ∂/∂T = 0. ``derivative(pair, sample)``: ∂d/∂q
    (k, n_dof) of pairs ``pair`` at samples ``sample`` (k,), asked for only for the rows that screening passes
    (`RowsOnDemand`)."""
    n_samples = d.shape[0]
    g = (d.T - margin - CLEARANCE_PAD) / CLEARANCE_SCALE  # (m, s): one block per pair

    def rows(r: np.ndarray) -> np.ndarray:  # row r: pair r // s at sample r % s; ∂Q_s/∂C = B0[s]
        pair, sample = np.divmod(r, n_samples)
        dC = derivative(pair, sample)[:, None, :] * B0[sample, 1:-1][:, :, None]
        return dC.reshape(r.size, -1) / CLEARANCE_SCALE

    return g.ravel(), RowsOnDemand((g.size, (B0.shape[1] - 2) * n_dof), rows), n_samples


def clearance_deficit(
    problem: Problem, q: np.ndarray, pad: float = 0.0, between: bool = False, limit: Clearance | None = None
) -> np.ndarray:
    """How far each profile comes inside the margin of an obstacle, m: max(0, margin + pad - d) over its samples.

    q: shape (n_pop, n_samples, n_dof). Returns shape (n_pop,); 0 where every primitive keeps the margin (and the
    pad) from every obstacle at every sample (README §Via points and obstacles).

    With ``between``, the samples are in order along the motion and the distance between two of them counts too,
    by a bound: a primitive whose points move by at most δ from one sample to the next (the larger of its ends'
    or its centre's displacements) is, anywhere in between, within δ of both poses, so its distance is at least
    (d₁ + d₂ - δ)/2 (the distance is 1-Lipschitz under a motion of the shape). The search's grid is coarse
    (an arm's tip moves ~0.1 m between two of its 101 samples): without this, its profiles slip through obstacles
    between samples.

    Computed by blocks of individuals of at most CLEARANCE_BLOCK pair-samples, and only for the pairs whose bounding
    spheres come near (`near_distances`): the exact distances' temporaries take up to ~320 float64 per pair and sample
    (a capsule against a box), 2.1 GB at once for the UR5's dense re-check before the broad phase.
    """
    limit = CLEARANCE if limit is None else limit  # `SelfClearance` for the robot's own pairs
    per_block = max(1, CLEARANCE_BLOCK // max(1, q.shape[-2] * limit.n_pairs(problem)))
    blocks = [
        _clearance_deficit(problem, q[p : p + per_block], pad, between, limit) for p in range(0, q.shape[0], per_block)
    ]
    return np.concatenate(blocks) if blocks else np.zeros(0)


def _clearance_deficit(problem: Problem, q: np.ndarray, pad: float, between: bool, limit: Clearance) -> np.ndarray:
    margin = limit.margin(problem)
    spheres, capsules = scene_primitives(problem.robot, limit.scene(problem), q)
    reach = margin + pad  # what the deficit asks: only pairs that may come within it need exact distances
    if between and q.shape[-2] > 1:
        step = np.concatenate(
            [
                np.linalg.norm(np.diff(spheres.center, axis=-3), axis=-1),
                np.maximum(
                    np.linalg.norm(np.diff(capsules.a, axis=-3), axis=-1),
                    np.linalg.norm(np.diff(capsules.b, axis=-3), axis=-1),
                ),
            ],
            axis=-1,
        )  # (n_pop, n_samples - 1, n_p)
        low = limit.least_along(problem, spheres, capsules, reach, step)
    else:
        distance = limit.distances(problem, spheres, capsules, reach)  # (n_pop, n_samples, n_p, n_o) or (…, m)
        low = distance.min(axis=tuple(range(1, distance.ndim)), initial=np.inf)
    return np.maximum(margin + pad - low, 0.0)


def with_violation(admissible: AdmissibleSet, violation: np.ndarray) -> AdmissibleSet:
    """The admissible set without the profiles that break a limit no T mends (``violation`` > 0): none of their T
    is admissible, and their violation grows by it (an obstacle's deficit in m is of the order of the normalised
    limits' for the usual 0.01-0.1 m), so the search ranks them like any other infeasible profile (README §5)."""
    broken = violation > 0
    if not broken.any():
        return admissible
    return AdmissibleSet(
        lower=np.where(broken[:, None], np.nan, admissible.lower),
        upper=np.where(broken[:, None], np.nan, admissible.upper),
        t_star=admissible.t_star,
        violation=admissible.violation + violation,
    )
