"""A task and its robot → the optimal trajectory: population fitness, the GA run, the refinement, the dense re-check.

The pipeline of the README's method section: profile (§2) → admissible set of T (§3) → exact best T (§4)
→ genetic search over profiles (§5) → local refinement of spline profiles (§Refinement); the winner is
re-checked on a grid ten times denser (§4), where its T is computed exactly once more.
"""

from __future__ import annotations

import ctypes
import dataclasses
import hashlib
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trajplan.admissible import (
    LIMIT_KINDS,
    AdmissibleSet,
    LimitUsage,
    TorqueBand,
    admissible_durations,
    limit_usage,
    torque_band,
)
from trajplan.chromosome import ChromosomeLayout, chromosome_layout, decode, seed_individuals
from trajplan.collision import closest_approach, primitive_distances, scene_primitives
from trajplan.criterion import best_duration, criterion_coefficients
from trajplan.dynamics import gravity_torques, inverse_dynamics, torque_terms
from trajplan.errors import InfeasibleTaskError
from trajplan.genetic import Fitness, GeneticSettings, evolve, rank_order
from trajplan.problem import Problem, build_problem
from trajplan.profile import (
    CompositeProfile,
    Derivatives,
    Profile,
    SplineProfile,
    breakpoint_jerk,
    knot_crossing_samples,
    motion_slope_minimum,
    motion_times,
    path_range,
    profile_derivatives,
    quadrature_weights,
    rest_spline,
    spline_breakpoint_jerk,
    spline_profile_derivatives,
    spline_range,
    time_scale,
    xi_grid,
)
from trajplan.refinement import refine_profile, spline_seeds
from trajplan.robot import RobotModel, load_robot
from trajplan.solution import History, RefinementStage, Solution, SolveSettings, Trajectory
from trajplan.task import Task, parse_task

DENSE_FACTOR = 10  # the final re-check grid is this many times denser than the optimizer's (README §4)
# m: the search keeps this much more than the margin. Its bound between samples (`clearance_deficit`) takes a chord
# for the arc a point travels; the GA's best profiles graze that bound, and would break the margin on the dense grid
# by the difference (~κ h³).
SEARCH_PAD = 1e-4
CLEARANCE_BLOCK = 2**16  # (robot primitive, obstacle) pairs × samples per block of `clearance_deficit` (~170 MB)
BINDING_TOLERANCE = 1e-6  # a limit whose normalised use is within this of 1 is reported as binding
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameter numbers
TRIM_THRESHOLD = 128 * 2**20  # bytes of free heap kept before any is returned to the system
MMAP_THRESHOLD = 32 * 2**20  # bytes: arrays below this come from the heap (glibc's largest allowed value)

Progress = Callable[[int, float, float, float], None]


@dataclass(frozen=True, eq=False)
class Evaluation:
    """The profiles of a population on one ξ grid, with their admissible sets and best T."""

    Q: Derivatives  # (n_pop, n_xi, n_dof)
    admissible: AdmissibleSet
    duration: np.ndarray  # (n_pop,) T_Q, s (nan when infeasible)
    value: np.ndarray  # (n_pop,) J(T_Q) (inf when infeasible)


def evaluate_profiles(
    problem: Problem, path_ordinates: np.ndarray, motion_ordinates: np.ndarray, n_xi: int, search: bool = False
) -> Evaluation:
    """Evaluate thesis profiles P(λ(ξ)) on an ``n_xi``-sample grid: admissible set of T, exact best T (README §3, §4).

    path_ordinates: shape (n_pop, path_knots, n_dof); motion_ordinates: shape (n_pop, motion_knots). ``search``: the
    search's coarse grid, where the obstacles' margin is kept between samples too, by a bound, with SEARCH_PAD more
    (`clearance_deficit`); elsewhere (the dense re-check) at the samples.
    """
    ends = problem.ends
    Q, lam = profile_derivatives(path_ordinates, motion_ordinates, xi_grid(n_xi), ends)
    # The limits are checked at the grid and where λ crosses a path knot: Q'' has a kink there, and a
    # torque peak between two samples would otherwise go unseen by the search (README §3).
    X = _with_samples(Q, knot_crossing_samples(path_ordinates, motion_ordinates, ends))
    if ends == "acceleration":  # the motion's extra breakpoints (`rest_spline`) are kinks too, and off the grid
        extra = rest_spline(motion_ordinates.shape[1], ends).breaks
        extra = extra[~np.isin(extra, np.linspace(0.0, 1.0, motion_ordinates.shape[1]))]
        X = _with_samples(X, profile_derivatives(path_ordinates, motion_ordinates, extra, ends)[0])
    jerk_samples = X.third
    if np.any(np.isfinite(problem.limits.jerk)):  # the jerk jumps at the splines' knots: check both sides of each
        jerk_samples = np.concatenate([X.third, breakpoint_jerk(path_ordinates, motion_ordinates, ends)], axis=1)
    # Position and λ' ≥ 0 do not depend on T: checked exactly on the splines, not only at the samples.
    return _evaluate_samples(
        problem,
        Q,
        X,
        jerk_samples,
        lam.first,
        path_range(path_ordinates),
        motion_slope_minimum(motion_ordinates, ends),
        search,
    )


def evaluate_splines(problem: Problem, ordinates: np.ndarray, n_xi: int) -> Evaluation:
    """Evaluate spline profiles Q(ξ) on an ``n_xi``-sample grid: admissible set of T, exact best T (README §Refinement).

    The same exact machinery as for the thesis's profiles (README §3, §4), with the spline's own extra samples:
    Q'' is piecewise linear, so its extremes are at the breakpoints, which are added to the grid; Q''' is constant on
    each piece, and those constants are every one-sided jerk; the position range is exact per cubic piece. λ(ξ) = ξ:
    the motion is monotone by construction.

    ordinates: shape (n_pop, n_knots, n_dof), ends included.
    """
    n_pop, n_knots, _ = ordinates.shape
    ends = problem.ends
    Q = spline_profile_derivatives(ordinates, xi_grid(n_xi), ends)
    X = _with_samples(Q, spline_profile_derivatives(ordinates, rest_spline(n_knots, ends).breaks, ends))
    ones = np.ones((n_pop, n_xi))
    jerk_samples = spline_breakpoint_jerk(ordinates, ends)
    return _evaluate_samples(problem, Q, X, jerk_samples, ones, spline_range(ordinates, ends), ones[:, 0])


def _evaluate_samples(
    problem: Problem,
    Q: Derivatives,
    X: Derivatives,
    jerk_samples: np.ndarray,
    lam1: np.ndarray,
    position_range: tuple[np.ndarray, np.ndarray],
    lam1_min: np.ndarray,
    search: bool = False,
) -> Evaluation:
    """The admissible set and exact best T of profiles from their samples (README §3, §4).

    Q holds the grid's samples (n_pop, n_xi, n_dof), which J integrates; X the samples at which the limits are
    checked (the grid's first, then extra ones); ``jerk_samples`` every Q''' to check, (n_pop, m, n_dof).
    """
    model, limits = problem.robot, problem.limits
    n_xi = Q.value.shape[1]
    # τ(T) = h/T² + Fv∘Q'/T + G + Fs∘sign(Q'): h is the RNEA without gravity (quadratic in Q', linear
    # in Q''), G the RNEA of gravity alone; one recursion gives both (README §3).
    terms = torque_terms(model, X.value, X.first, X.second, gravity=problem.gravity)
    band = torque_band(X.first, terms.h, terms.G, effort=limits.effort, coulomb=model.coulomb, viscous=model.viscous)
    admissible = admissible_durations(
        X.value,
        X.first,
        X.second,
        jerk_samples,
        lam1,
        terms.h,
        terms.G,
        limits=limits,
        coulomb=model.coulomb,
        viscous=model.viscous,
        band=band,
        path_range=position_range,
        lam1_min=lam1_min,
    )
    if problem.scene is not None:  # the obstacles: a property of the path alone, which no T can mend
        if search:  # the grid with the bound between its samples, and the extra samples (knot crossings) alone
            deficit = np.maximum(
                clearance_deficit(problem, Q.value, SEARCH_PAD, between=True),
                clearance_deficit(problem, X.value[:, n_xi:], SEARCH_PAD),
            )
        else:
            deficit = clearance_deficit(problem, X.value)
        admissible = with_clearance(admissible, deficit)
    band = TorqueBand(*(x[:, :n_xi] for x in (band.h_bar, band.k_bar, band.g_bar)))  # J integrates the grid only
    # Power is normalised by the velocity limits; without them W is undefined (and β < 1 was refused).
    Q1_bar = Q.first / limits.velocity if np.all(np.isfinite(limits.velocity)) else None
    coefficients = criterion_coefficients(band.h_bar, band.k_bar, band.g_bar, Q1_bar, quadrature_weights(n_xi))
    best = best_duration(coefficients, admissible, problem.alpha, problem.beta)
    return Evaluation(Q=Q, admissible=admissible, duration=best.duration, value=best.value)


def clearance_deficit(problem: Problem, q: np.ndarray, pad: float = 0.0, between: bool = False) -> np.ndarray:
    """How far each profile comes inside the margin of an obstacle, m: max(0, margin + pad - d) over its samples.

    q: shape (n_pop, n_samples, n_dof). Returns shape (n_pop,); 0 where every primitive keeps the margin (and the
    pad) from every obstacle at every sample (README §Via points and obstacles).

    With ``between``, the samples are in order along the motion and the distance between two of them counts too,
    by a bound: a primitive whose points move by at most δ from one sample to the next (the larger of its ends'
    or its centre's displacements) is, anywhere in between, within δ of both poses, so its distance is at least
    (d₁ + d₂ - δ)/2 (the distance is 1-Lipschitz under a motion of the shape). The search's grid is coarse
    (an arm's tip moves ~0.1 m between two of its 101 samples): without this, its profiles slip through obstacles
    between samples.

    Computed by blocks of individuals of at most CLEARANCE_BLOCK pair-samples: the distances' temporaries take up
    to ~320 float64 per pair and sample (a capsule against a box), 2.1 GB at once for the UR5's dense re-check.
    """
    per_block = max(1, CLEARANCE_BLOCK // max(1, q.shape[-2] * problem.scene.n_pairs))
    blocks = [_clearance_deficit(problem, q[p : p + per_block], pad, between) for p in range(0, q.shape[0], per_block)]
    return np.concatenate(blocks) if blocks else np.zeros(0)


def _clearance_deficit(problem: Problem, q: np.ndarray, pad: float, between: bool) -> np.ndarray:
    scene, model = problem.scene, problem.robot
    spheres, capsules = scene_primitives(model, scene, q)
    distance = primitive_distances(spheres, capsules, scene.obstacles).distance  # (n_pop, n_samples, n_p, n_o)
    low = distance.min(axis=(-3, -2, -1), initial=np.inf)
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
        bound = 0.5 * (distance[..., 1:, :, :] + distance[..., :-1, :, :] - step[..., None])
        low = np.minimum(low, bound.min(axis=(-3, -2, -1), initial=np.inf))
    return np.maximum(scene.margin + pad - low, 0.0)


def with_clearance(admissible: AdmissibleSet, deficit: np.ndarray) -> AdmissibleSet:
    """The admissible set without the profiles that break the margin: none of their T is admissible.

    Their violation grows by the deficit in m (of the order of the normalised limits' for the usual 0.01-0.1 m), so
    the search ranks them like any other infeasible profile (README §5).
    """
    broken = deficit > 0
    if not broken.any():
        return admissible
    return AdmissibleSet(
        lower=np.where(broken[:, None], np.nan, admissible.lower),
        upper=np.where(broken[:, None], np.nan, admissible.upper),
        t_star=admissible.t_star,
        violation=admissible.violation + deficit,
    )


def _with_samples(Q: Derivatives, extra: Derivatives) -> Derivatives:
    """The grid's samples (n_pop, n_xi, n_dof) followed by ``extra`` ones, kept joint-major in memory.

    The dynamics and the bands run along each joint's contiguous row of samples (see profile.py).
    """
    return Derivatives(
        *(
            np.moveaxis(np.concatenate([np.moveaxis(a, -1, 0), np.moveaxis(b, -1, 0)], axis=-1), 0, -1)
            for a, b in zip(
                (Q.value, Q.first, Q.second, Q.third), (extra.value, extra.first, extra.second, extra.third)
            )
        )
    )


def sample_trajectory(problem: Problem, Q: Derivatives, xi: np.ndarray, duration: float) -> Trajectory:
    """Scale one profile (n_xi, n_dof) to ``duration`` and compute its torques by inverse dynamics."""
    t, q, qd, qdd, qddd = time_scale(Q, duration, xi)
    tau = inverse_dynamics(problem.robot, q, qd, qdd, gravity=problem.gravity)
    return Trajectory(t=t, q=q, qd=qd, qdd=qdd, qddd=qddd, tau=tau)


def trajectory_usage(problem: Problem, trajectory: Trajectory) -> LimitUsage:
    """The largest normalised use of every limit, per joint, on the trajectory's samples (1 = on the limit)."""
    return limit_usage(trajectory.q, trajectory.qd, trajectory.qdd, trajectory.qddd, trajectory.tau, problem.limits)


def binding_limit(usage: LimitUsage, joint_names: tuple[str, ...]) -> str:
    """Name the limits used to within BINDING_TOLERANCE of 1, or "none" for an interior optimum of J.

    Parameters
    ----------
    usage : LimitUsage
        Largest normalised use of each limit, shape (n_dof,) each.
    joint_names : tuple of str
        One per joint, in chain order.

    Returns
    -------
    str
        E.g. ``"effort of joint 'j2', velocity of joint 'j1'"``, in the order of LIMIT_KINDS then joints.
    """
    bound = [
        f"{kind} of joint '{name}'"
        for kind in LIMIT_KINDS
        for name, use in zip(joint_names, getattr(usage, kind))
        if use >= 1.0 - BINDING_TOLERANCE
    ]
    return ", ".join(bound) if bound else "none"


def file_sha256(path: Path) -> str:
    """The SHA-256 (hex) of a file: a result names the exact robot file it was computed with."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def diagnose_infeasibility(problem: Problem, violation: float) -> str:
    """Explain why no profile was found: the limit that binds wherever it can be named for certain."""
    # Gravity beyond an effort limit at either end is refused before the search (`problem.check_rest_torques`).
    model, effort, names = problem.robot, problem.limits.effort, problem.robot.joint_names
    friction = model.coulomb / effort
    if np.any(friction >= 1.0):
        i = int(np.argmax(friction))
        return (
            f"Coulomb friction of joint '{names[i]}' ({model.coulomb[i]:.4g}) reaches its effort limit "
            f"({effort[i]:.4g})"
        )
    constrained = problem.via is not None or problem.scene is not None
    if problem.via is not None:  # a via point every profile must pass: name the one the robot cannot hold there
        G = gravity_torques(model, problem.via.q, gravity=problem.gravity)
        over = np.abs(G) > effort
        if over.any():
            k, i = (int(x) for x in np.argwhere(over)[0])
            return (
                f"motion.via[{k}]: no profile found passes it within the limits; the gravity torque of joint "
                f"'{names[i]}' there ({abs(G[k, i]):.4g} N·m) exceeds its effort limit ({effort[i]:.4g})"
            )
    return (
        "no profile satisfies every limit (closest violation "
        f"{violation:.3g} in normalised units); raise the effort limits or the population and generations"
        + ("; the via points and obstacles constrain the path too" if constrained else "")
    )


def solve_task(task: Task, robot: RobotModel, progress: Progress | None = None) -> Solution:
    """Find the optimal trajectory of ``task`` on ``robot`` (README §5) and re-check it densely (§4).

    Raises
    ------
    TaskError
        The task does not fit the robot (joint counts, limits, start or goal out of range).
    InfeasibleTaskError
        No profile satisfies every limit; the message names the binding limit where it can.
    """
    return solve_problem(build_problem(task, robot), progress)


def reuse_freed_memory() -> bool:
    """Let this process reuse the memory of freed arrays (glibc on Linux); return whether the allocator was set.

    It changes the allocator of the whole process, so only entry points that own their process call it: the
    commands of `trajplan.cli` and the batch workers (`trajplan.batch.run_job`). The library (`solve_problem`,
    `trajplan.solve`) never does: a notebook or a ROS node keeps its own allocator settings.

    A generation allocates and frees hundreds of temporaries of 0.1-5 MB. glibc's default (an mmap threshold that
    adapts from 128 KiB) and, worse, Dask's workers, started with ``MALLOC_TRIM_THRESHOLD_=65536`` (which pins
    it), hand many of them back to the kernel and fault them in again on the next use. Fixed large thresholds
    keep them in the heap: one default solve of example 5 takes 10.0 s instead of 13.1 s, a Dask worker's solve
    half the time (README, Performance). The numbers computed do not change. Elsewhere nothing is touched.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL("libc.so.6").mallopt
    except (OSError, AttributeError):  # not glibc (e.g. musl)
        return False
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))


def dense_samples(samples: int) -> int:
    """The ξ samples of the final re-check: DENSE_FACTOR times denser than the search's grid (README §4)."""
    return DENSE_FACTOR * (samples - 1) + 1


def solve_problem(problem: Problem, progress: Progress | None = None) -> Solution:
    """Search the profiles of a bound task with the GA, refine the best, and re-check the winner on the dense grid.

    ``progress(generation, best J, mean J, feasible fraction)`` is called after every generation of the search.
    With ``optimizer.refine`` (the default), the search's best distinct profiles are refined (README
    §Refinement) and the refined profile replaces the search's only if its J, recomputed exactly on the dense
    grid, is lower: the refinement never makes a result worse.

    Raises
    ------
    InfeasibleTaskError
        No profile satisfies every limit; the message names the binding limit where it can.
    """
    started = time.perf_counter()
    settings = problem.task.optimizer
    layout = chromosome_layout(
        problem.start,
        problem.goal,
        problem.limits.lower,
        problem.limits.upper,
        settings.path_knots,
        settings.motion_knots,
        via=None if problem.via is None else problem.via.q,
    )

    def evaluate(genes: np.ndarray) -> Fitness:
        path, motion = decode(layout, genes)
        evaluation = evaluate_profiles(problem, path, motion, settings.samples, search=True)
        return Fitness(value=evaluation.value, violation=evaluation.admissible.violation)

    result = evolve(
        evaluate,
        layout.gene_lower,
        layout.gene_upper,
        # The task's settings are the GA's fields without a default (its operators' own parameters keep theirs).
        GeneticSettings(
            **{
                f.name: getattr(settings, f.name)
                for f in dataclasses.fields(GeneticSettings)
                if f.default is dataclasses.MISSING
            }
        ),
        np.random.default_rng(settings.seed),
        initial=seed_individuals(layout),
        on_generation=progress,
    )
    n_dense = dense_samples(settings.samples)
    best: tuple[Profile, Evaluation, np.ndarray] | None = None  # (profile, its dense evaluation, via ξ)
    failure = diagnose_infeasibility(problem, result.best_violation)
    if result.best_violation == 0:
        genes = dense_recheck(problem, layout, result.population_genes, result.population_fitness)
        failure = "every feasible profile found breaks a limit between the optimizer's samples; raise optimizer.samples"
        if genes is not None:
            path, motion = decode(layout, genes)
            profile = CompositeProfile(path_ordinates=path[0], motion_ordinates=motion[0], ends=problem.ends)
            via_xi = motion_times(motion[0], layout.via_lam, problem.ends)
            best = (profile, evaluate_profiles(problem, path, motion, n_dense), via_xi)
    search_T = float(best[1].duration[0]) if best is not None else math.nan
    search_J = float(best[1].value[0]) if best is not None else math.nan
    search_time = time.perf_counter() - started
    stages: tuple[RefinementStage, ...] = ()
    # With obstacles or via points the search may end without a feasible profile: the refinement, which follows the
    # constraints' gradients, then starts from its least infeasible ones (`refine_search`).
    if settings.refine and (best is not None or problem.scene is not None or problem.via is not None):
        refined, stages = refine_search(problem, layout, result.population_genes, result.population_fitness)
        if refined is not None and (best is None or refined[1].value[0] < best[1].value[0]):  # never worse
            best = refined
    if best is None:
        raise InfeasibleTaskError(failure)
    profile, evaluation, via_xi = best
    history = History(
        best=result.history_best,
        mean=result.history_mean,
        feasible=result.history_feasible,
        evaluations=result.evaluations,
        generations=result.generations,
        wall_time=time.perf_counter() - started,
        search_T=search_T,
        search_J=search_J,
        search_time=search_time,
        stages=stages,
    )
    return _solution(problem, profile, evaluation, history, via_xi)


REFINE_STARTS = (
    2  # distinct profiles refined: the search's best and the straight line, or another basin (README §Refinement)
)


def refine_search(
    problem: Problem, layout: ChromosomeLayout, genes: np.ndarray, fitness: Fitness
) -> tuple[tuple[SplineProfile, Evaluation, np.ndarray] | None, tuple[RefinementStage, ...]]:
    """Refine the final population's best distinct profiles and the straight line (README §Refinement).

    Returns the refined profile with its evaluation on the dense grid, where it is feasible (README §4), and the ξ
    of its via points, and the stages. A refined profile that breaks a limit between the stage's samples where T
    cannot help (a position overshoot, a clearance) is re-optimised once on the dense grid itself; the profile is
    None when that fails too, and the search's stands.
    """
    settings = problem.task.optimizer
    order = rank_order(fitness)
    constrained = problem.scene is not None or problem.via is not None
    if not constrained:
        order = order[fitness.violation[order] == 0]
    # The search's best, then the thesis's seed (the straight line, rest-to-rest cubic: a population converges to
    # one basin, and on example 4 the straight line's is the better one), then the rest of the population.
    candidates = np.concatenate([genes[order[:1]], seed_individuals(layout)[:1], genes[order[1:]]])
    path, motion = decode(layout, candidates)
    T = evaluate_profiles(problem, path, motion, settings.samples).duration
    if constrained and not np.isfinite(T).any():
        # No feasible profile: the least infeasible ones go on, with the best T they would have without the
        # obstacles (SLSQP starts from an infeasible point as well as from a feasible one).
        T = evaluate_profiles(dataclasses.replace(problem, scene=None), path, motion, settings.samples).duration
    feasible = np.isfinite(T)
    seeds = spline_seeds(path[feasible], motion[feasible], T[feasible], REFINE_STARTS, problem.ends, layout.via_lam)
    refinement = refine_profile(
        problem,
        seeds,
        max_knots=settings.refine_knots,
        tolerance=settings.refine_tolerance,
        min_samples=settings.samples,
    )
    if refinement is None:
        return None, ()
    n_dense = dense_samples(settings.samples)
    stages, ordinates, via_xi = refinement.stages, refinement.ordinates, refinement.via_xi
    dense = evaluate_splines(problem, ordinates[None], n_dense)
    if dense.admissible.violation[0] > 0:
        tightened = refine_profile(
            problem,
            [(ordinates, refinement.T, via_xi)],
            max_knots=ordinates.shape[0],
            tolerance=0.0,
            min_samples=n_dense,
        )
        if tightened is None:
            return None, stages
        stages, ordinates, via_xi = stages + tightened.stages, tightened.ordinates, tightened.via_xi
        dense = evaluate_splines(problem, ordinates[None], n_dense)
        if dense.admissible.violation[0] > 0:
            return None, stages
    return (SplineProfile(ordinates=ordinates, ends=problem.ends), dense, via_xi), stages


_TASK_SETTINGS = tuple(f.name for f in dataclasses.fields(SolveSettings) if f.name != "dense_samples")


def evaluate_profile(problem: Problem, profile: Profile, n_xi: int) -> Evaluation:
    """Evaluate one profile of either kind on an ``n_xi``-sample grid (`evaluate_profiles`, `evaluate_splines`)."""
    if isinstance(profile, SplineProfile):
        return evaluate_splines(problem, profile.ordinates[None], n_xi)
    return evaluate_profiles(problem, profile.path_ordinates[None], profile.motion_ordinates[None], n_xi)


def admissible_interval(evaluation: Evaluation) -> tuple[float, float]:
    """The interval of the admissible set (s; its upper end may be inf) that holds row 0's best T (README §3, §4)."""
    duration = float(evaluation.duration[0])
    lower, upper = evaluation.admissible.lower[0], evaluation.admissible.upper[0]
    k = int(np.nanargmax(np.where(lower <= duration * (1 + 1e-12), lower, np.nan)))
    return float(lower[k]), float(upper[k])


def _solution(
    problem: Problem, profile: Profile, evaluation: Evaluation, history: History, via_xi: np.ndarray
) -> Solution:
    """The Solution of the profile evaluated (row 0 of ``evaluation``) on the dense grid."""
    task, robot, settings = problem.task, problem.robot, problem.task.optimizer
    n_dense = dense_samples(settings.samples)
    xi = xi_grid(n_dense)
    duration = float(evaluation.duration[0])
    Q = Derivatives(*(d[0] for d in (evaluation.Q.value, evaluation.Q.first, evaluation.Q.second, evaluation.Q.third)))
    trajectory = sample_trajectory(problem, Q, xi, duration)
    usage = trajectory_usage(problem, trajectory)
    # The dense T_Q lies in the dense admissible set, so the limits hold there up to rounding.
    assert all(np.all(getattr(usage, kind) <= 1.0 + 1e-9) for kind in LIMIT_KINDS), usage
    return Solution(
        task_name=task.name,
        task_text=task.text,
        task_path=str(Path(task.path).resolve()),  # absolute: verify and sample rebuild it from anywhere
        robot_path=str(robot.path),
        robot_sha256=file_sha256(robot.path),
        joint_names=robot.joint_names,
        joint_units=tuple("m" if kind == "prismatic" else "rad" for kind in robot.joint_types),
        trajectory=trajectory,
        limits=problem.limits,
        profile=profile,
        xi=xi,
        T=duration,
        J=float(evaluation.value[0]),
        alpha=problem.alpha,
        beta=problem.beta,
        interval=admissible_interval(evaluation),
        binding=binding_limit(usage, robot.joint_names),
        usage=usage,
        history=history,
        settings=SolveSettings(
            dense_samples=n_dense,
            **{
                f.name: getattr(settings, f.name)
                for f in dataclasses.fields(SolveSettings)
                if f.name != "dense_samples"
            },
        ),
        reference=task.reference,
        problem=problem,
        via_xi=np.asarray(via_xi, dtype=float),
        clearance=None if problem.scene is None else closest_approach(robot, problem.scene, trajectory.q),
    )


RECHECK_CANDIDATES = 32  # best individuals of the final population re-checked on the dense grid


def dense_recheck(problem: Problem, layout: ChromosomeLayout, genes: np.ndarray, fitness: Fitness) -> np.ndarray | None:
    """Re-evaluate the best feasible individuals on the dense grid and return the genes (1, n_genes) of the best there.

    Parameters
    ----------
    problem : Problem
    layout : ChromosomeLayout
    genes : array, shape (n_pop, n_genes)
        The final population.
    fitness : Fitness
        Its fitness on the optimizer's grid: the RECHECK_CANDIDATES best feasible individuals are re-checked.

    Returns None when none of them is feasible between the optimizer's samples (README §4).
    """
    order = rank_order(fitness)
    order = order[fitness.violation[order] == 0][:RECHECK_CANDIDATES]
    path, motion = decode(layout, genes[order])
    n_dense = dense_samples(problem.task.optimizer.samples)
    evaluation = evaluate_profiles(problem, path, motion, n_dense)
    value = np.where(evaluation.admissible.violation == 0, evaluation.value, np.inf)
    if not np.isfinite(value).any():
        return None
    p = order[int(np.argmin(value))]  # first minimum: the GA's order breaks ties
    return genes[p : p + 1]


def trajectory_criterion(problem: Problem, trajectory: Trajectory) -> float:
    """J of a time-domain trajectory, straight from its torques and velocities (Bendali 2012, eq. 2.5 / 3.14).

    Independent of the polynomial coefficients of S and W: the quadrature is applied to the integrand itself,
    with the same rule as the optimizer's (composite Simpson on the uniform grid), scaled by T.
    """
    alpha, beta, limits = problem.alpha, problem.beta, problem.limits
    tau_bar = trajectory.tau / limits.effort
    integrand = np.full(trajectory.t.shape, alpha)
    if alpha < 1:
        effort_term = np.sum(tau_bar**2, axis=-1) if beta > 0 else 0.0
        power_term = np.sum((tau_bar * trajectory.qd / limits.velocity) ** 2, axis=-1) if beta < 1 else 0.0
        integrand = integrand + (1 - alpha) * (beta * effort_term + (1 - beta) * power_term)
    duration = float(trajectory.t[-1])
    return float(duration * quadrature_weights(trajectory.t.size) @ integrand)


def solution_problem(solution: Solution, robot: RobotModel | None = None) -> Problem:
    """Bind a stored solution's task (its TOML text) to its robot again, as the solve did.

    ``robot`` is the model read from the URDF (`trajplan.robot.load_robot` with the task's tip link); by default
    it is loaded from the path the solution names.

    Raises
    ------
    TaskError, RobotError
        The stored task or the robot file no longer reads (e.g. the URDF was moved).
    """
    task = parse_task(solution.task_text, Path(solution.task_path))
    if robot is None:
        robot = load_robot(task.robot_path, task.tip_link)
    return build_problem(task, robot)
