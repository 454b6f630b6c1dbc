"""The pipeline (README §5, §Refinement): the genetic search over thesis profiles, the refinement of the best, the
dense re-check, and the `Solution` or `Failure`."""

from __future__ import annotations

import ctypes
import dataclasses
import functools
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from threadpoolctl import ThreadpoolController

from trajplan.errors import InfeasibleTaskError
from trajplan.method.chromosome import (
    FOLD,
    ChromosomeLayout,
    chromosome_layout,
    decode,
    folded_individuals,
    path_individuals,
    seed_individuals,
)
from trajplan.method.genetic import Fitness, GeneticSettings, evolve, rank_order
from trajplan.method.profile import (
    CompositeProfile,
    Derivatives,
    Profile,
    SplineProfile,
    motion_times,
    resample_spline,
    xi_grid,
)
from trajplan.plan.evaluate import (
    Evaluation,
    admissible_interval,
    binding_limit,
    dense_samples,
    evaluate_profile,
    evaluate_profiles,
    evaluate_splines,
    sample_trajectory,
    trajectory_usage,
)
from trajplan.plan.limits import CLEARANCE, CLEARANCES, SELF_CLEARANCE, VIA
from trajplan.plan.refine import FIRST_KNOTS, SCREEN_KNOTS, refine_profile, screen_seeds, spline_seeds
from trajplan.plan.route import routes_around
from trajplan.plan.solution import History, RefinementStage, Solution, SolveSettings
from trajplan.problem.bind import Problem, build_problem
from trajplan.problem.spec import OptimizerSettings, Task
from trajplan.robot.collision import closest_approach
from trajplan.robot.dynamics import gravity_torques
from trajplan.robot.model import RobotModel
from trajplan.terms import LIMIT_KINDS

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameter numbers
TRIM_THRESHOLD = 128 * 2**20  # bytes of free heap kept before any is returned to the system
MMAP_THRESHOLD = 32 * 2**20  # bytes: arrays below this come from the heap (glibc's largest allowed value)

Progress = Callable[[int, float, float, float], None]


def free_of_collision(problem: Problem) -> Problem:
    """The problem without its obstacles and self-collision: what T a profile would have if they were not there."""
    return dataclasses.replace(problem, scene=None, self_collision=None)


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
    constrained = problem.via is not None or any(limit.active(problem) for limit in CLEARANCES)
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


EXPLAIN_STRETCH = (1.0, 1.25, 1.5, 2.0, 3.0, 5.0, 10.0, 30.0)  # multiples of T* at which the least infeasible is timed
EXPLAIN_LIMITS = 3  # broken joint limits named, the worst first


def explain_least_infeasible(problem: Problem, profile: Profile, n_xi: int, no_way_around: float | None) -> str:
    """What the search's least infeasible profile still breaks, and by how much, at the T where it breaks least
    (README §5): the joint limits over 100 %, the obstacle it enters, with the advice that follows from them
    (``no_way_around``: the seconds `trajplan.plan.route` spent finding no way around a blocked straight path)."""
    xi = xi_grid(n_xi)
    evaluation = evaluate_profile(problem, profile, n_xi)
    Q = Derivatives(*(d[0] for d in (evaluation.Q.value, evaluation.Q.first, evaluation.Q.second, evaluation.Q.third)))
    t_star = float(evaluation.admissible.t_star[0])
    t_star = t_star if math.isfinite(t_star) and t_star > 0 else 1.0
    timed = []
    for stretch in EXPLAIN_STRETCH:
        trajectory = sample_trajectory(problem, Q, xi, stretch * t_star)
        usage = trajectory_usage(problem, trajectory)
        timed.append((max(float(np.max(getattr(usage, kind), initial=0.0)) for kind in LIMIT_KINDS), trajectory, usage))
    _, trajectory, usage = min(timed, key=lambda entry: entry[0])
    names = problem.robot.joint_names
    broken = sorted(
        ((float(use), kind, names[i]) for kind in LIMIT_KINDS for i, use in enumerate(getattr(usage, kind)) if use > 1),
        reverse=True,
    )
    parts = [
        f"the {kind} of joint '{name}' at {100 * use:.0f} % of its limit" for use, kind, name in broken[:EXPLAIN_LIMITS]
    ]
    if len(broken) > EXPLAIN_LIMITS:
        parts.append(f"{len(broken) - EXPLAIN_LIMITS} more")
    advice = []
    if any(kind == "effort" for _, kind, _ in broken):
        advice.append("raise the effort limits or lighten the payload: slower does not help the torques any further")
    if any(kind == "position" for _, kind, _ in broken):
        advice.append("the path leaves the position limits: widen them or move the via points")
    if CLEARANCE.active(problem):
        closest = closest_approach(problem.robot, problem.scene, trajectory.q)
        if closest.distance < problem.scene.margin:
            parts.append(
                f"link '{closest.link}' {1000 * (problem.scene.margin - closest.distance):.3g} mm inside the margin "
                f"of {closest.obstacle}"
            )
            advice.append(
                f"no collision-free way around the obstacles was found in {no_way_around:.1f} s (RRT-Connect through "
                "the via points)"
                if no_way_around is not None
                else "raise the population and generations"
            )
    if SELF_CLEARANCE.active(problem):
        closest = SELF_CLEARANCE.usage(problem, trajectory)
        if closest.distance < SELF_CLEARANCE.margin(problem):
            parts.append(
                f"link '{closest.link}' {1000 * (SELF_CLEARANCE.margin(problem) - closest.distance):.3g} mm inside the "
                f"margin of link '{closest.obstacle}' (self-collision)"
            )
    if not parts:
        return ""
    return (
        f"the least infeasible profile found, timed at T = {trajectory.t[-1]:.4g} s where it breaks least: "
        + "; ".join(parts)
        + ("; " + "; ".join(advice) if advice else "")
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
    return solve_problem(build_problem(task, robot), task.optimizer, progress)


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


@dataclass(frozen=True, eq=False)
class Failure:
    """An infeasible task as a result (``trajplan.solve(..., raise_on_failure=False)``): why no profile satisfies
    every limit, the least infeasible profile the search found, and the search's history."""

    reason: str  # the limit (and advice) that could not be met, as `InfeasibleTaskError` says it
    violation: float  # the least infeasible profile's violation (the search's own measure, > 0)
    profile: Profile  # that profile, the thesis's P(λ(ξ))
    history: History
    problem: Problem

    @property
    def success(self) -> bool:
        return False


def solve_problem(
    problem: Problem,
    settings: OptimizerSettings | None = None,
    progress: Progress | None = None,
    raise_on_failure: bool = True,
) -> Solution | Failure:
    """Search the profiles of a bound task with the GA, refine the best, and re-check the winner on the dense grid.

    ``settings``: the optimizer's (default: the task's ``[optimizer]``). ``progress(generation, best J, mean J,
    feasible fraction)`` is called after every generation of the search. ``raise_on_failure``: raise
    `InfeasibleTaskError` when no profile satisfies every limit (default), or return a `Failure`.
    With ``optimizer.refine`` (the default), the search's best distinct profiles are refined (README
    §Refinement) and the refined profile replaces the search's only if its J, recomputed exactly on the dense
    grid, is lower: the refinement never makes a result worse.

    Raises
    ------
    InfeasibleTaskError
        No profile satisfies every limit; the message names the binding limit where it can.
    """
    # One BLAS thread, whatever the machine or the caller set: the refinement's linear algebra then sums in one
    # fixed order, so the same task and seed give the same result bit for bit on a laptop, a one-CPU container or a
    # Dask worker (README, Performance). It is also faster: the matrices are small, and with two threads OpenBLAS
    # spends more on waking the second than it saves (examples 3 and 5: 3x faster with one).
    with _thread_pools().limit(limits=1, user_api="blas"):
        return _solve_problem(problem, settings, progress, raise_on_failure)


@functools.cache
def _thread_pools() -> ThreadpoolController:
    # Scanning the loaded libraries takes ~2 ms (tens of ms the first time in a process): once per process is enough,
    # since the BLAS a process has loaded does not change once numpy is in.
    return ThreadpoolController()


def _solve_problem(
    problem: Problem, settings: OptimizerSettings | None, progress: Progress | None, raise_on_failure: bool
) -> Solution | Failure:
    started = time.perf_counter()
    settings = problem.task.optimizer if settings is None else settings
    layout = chromosome_layout(
        problem.start,
        problem.goal,
        problem.limits.lower,
        problem.limits.upper,
        settings.path_knots,
        settings.motion_knots,
        via=None if problem.via is None else problem.via.q,
        whole_turn=settings.refine,
    )
    # Before a refinement, the joints without position limits are searched over their whole turn, and with α < 1 from
    # folded seeds too (README §5); the thesis's method alone keeps its box and its seeds.
    folds = np.zeros((0, layout.n_genes))
    if settings.refine and problem.alpha < 1:
        folds = folded_individuals(layout, folding_joints(problem))

    # With an obstacle on the straight line, ways around it join the seeds, each with the rest-to-rest cubic motion
    # (their own stream: the GA's draws stay those of the seed alone).
    routes = routes_around(problem, np.random.default_rng([settings.seed, ROUTE_STREAM]))
    route_time = time.perf_counter() - started
    around = np.concatenate(
        [np.zeros((0, layout.n_genes))] + [path_individuals(layout, r.segments)[:1] for r in routes or ()]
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
        initial=np.concatenate([seed_individuals(layout), around, folds]),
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
            if all(limit.holds_between(problem, profile, xi_grid(n_dense)) for limit in CLEARANCES):
                best = (profile, evaluate_profiles(problem, path, motion, n_dense), via_xi)
            else:
                failure = (
                    "every feasible profile found comes inside the margin (an obstacle's or the robot's own) between "
                    "the dense samples"
                )
    search_T = float(best[1].duration[0]) if best is not None else math.nan
    search_J = float(best[1].value[0]) if best is not None else math.nan
    search_time = time.perf_counter() - started
    stages: tuple[RefinementStage, ...] = ()
    basins = 0
    # With obstacles or via points the search may end without a feasible profile: the refinement, which follows the
    # constraints' gradients, then starts from its least infeasible ones (`refine_search`).
    constrained = problem.via is not None or any(limit.active(problem) for limit in CLEARANCES)
    if settings.refine and (best is not None or constrained):
        # The ways around are in the search's population; the first is a start of its own too (another basin, maybe:
        # the pick-and-place at seed 5), and all are when the search found nothing feasible.
        refined, stages, basins = refine_search(
            problem,
            layout,
            result.population_genes,
            result.population_fitness,
            around if best is None else around[:1],
            np.concatenate([folds, result.population_genes]) if folds.size else folds,
        )
        if refined is not None and (best is None or refined[1].value[0] < best[1].value[0]):  # never worse
            best = refined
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
        routes=len(routes or ()),
        route_time=route_time,
        basins=basins,
    )
    if best is None:
        p = int(rank_order(result.population_fitness)[0])
        path, motion = decode(layout, result.population_genes[p : p + 1])
        least = CompositeProfile(path_ordinates=path[0], motion_ordinates=motion[0], ends=problem.ends)
        if failure.startswith("no profile satisfies"):  # the generic reason: say what the closest profile breaks
            no_way = route_time if routes == () else None
            explained = explain_least_infeasible(problem, least, settings.samples, no_way_around=no_way)
            failure = failure if not explained else f"no profile satisfies every limit: {explained}"
        if raise_on_failure:
            raise InfeasibleTaskError(failure)
        violation = float(result.population_fitness.violation[p])
        return Failure(reason=failure, violation=violation, profile=least, history=history, problem=problem)
    profile, evaluation, via_xi = best
    return _solution(problem, profile, evaluation, history, settings, via_xi)


REFINE_STARTS = (
    2  # distinct profiles refined: the search's best and the straight line, or another basin (README §Refinement)
)
SCREENED = 12  # folded basins at most screened (`fold_basins`): the best of each by its own J
BASINS = 2  # of these, the basins refined beside the other starts: those lowest after the screen (README §Refinement)
ROUTE_STREAM = 1  # the random stream of the way around the obstacles (`trajplan.plan.route`), beside the GA's


def refine_search(
    problem: Problem,
    layout: ChromosomeLayout,
    genes: np.ndarray,
    fitness: Fitness,
    around: np.ndarray,
    folded: np.ndarray | None = None,
) -> tuple[tuple[SplineProfile, Evaluation, np.ndarray] | None, tuple[RefinementStage, ...], int]:
    """Refine the final population's best distinct profiles, the straight line and the ways around the obstacles
    (``around``, genes; README §Refinement), and, given ``folded`` profiles (genes, e.g. the folded seeds and the
    final population), the best of up to BASINS of their basins that none of those starts is in (`fold_basins`).

    Returns the refined profile with its evaluation on the dense grid, where it is feasible (README §4), and the ξ
    of its via points, the stages and the number of distinct starts refined (the basins). A refined profile that
    breaks a limit between the stage's samples where T cannot help (a position overshoot, a clearance) is
    re-optimised once on the dense grid itself; the profile is None when that fails too, and the search's stands.
    """
    settings = problem.task.optimizer
    order = rank_order(fitness)
    constrained = problem.via is not None or any(limit.active(problem) for limit in CLEARANCES)
    if not constrained:
        order = order[fitness.violation[order] == 0]
    # The search's best, then the thesis's seed (the straight line, rest-to-rest cubic: a population converges to
    # one basin, and on example 4 the straight line's is the better one), then the rest of the population.
    candidates = np.concatenate([genes[order[:1]], seed_individuals(layout)[:1], around, genes[order[1:]]])
    path, motion = decode(layout, candidates)
    T = evaluate_profiles(problem, path, motion, settings.samples).duration
    basins: list[tuple[np.ndarray, float, np.ndarray]] = []
    if folded is not None and folded.size and np.isfinite(T).any():
        head = min(order.size, 1) + 1  # the search's best (if any) and the straight line
        basins = fold_basins(problem, layout, folded, candidates[:head])
    if constrained and not np.isfinite(T).any():
        # No feasible profile: the least infeasible ones go on, with the best T they would have without the
        # obstacles (SLSQP starts from an infeasible point as well as from a feasible one).
        T = evaluate_profiles(free_of_collision(problem), path, motion, settings.samples).duration
    feasible = np.isfinite(T)
    seeds = spline_seeds(
        path[feasible], motion[feasible], T[feasible], REFINE_STARTS + len(around), problem.ends, layout.via_lam
    )
    seeds += basins
    refinement = refine_profile(
        problem,
        seeds,
        max_knots=settings.refine_knots,
        tolerance=settings.refine_tolerance,
        min_samples=settings.samples,
    )
    if refinement is None:
        return None, (), len(seeds)
    n_dense = dense_samples(settings.samples)
    stages, ordinates, via_xi, knots = refinement.stages, refinement.ordinates, refinement.via_xi, refinement.knots
    dense = evaluate_splines(problem, ordinates[None], n_dense, knots)
    profile = SplineProfile(ordinates=ordinates, ends=problem.ends, knots=knots)
    if not _holds(problem, dense, profile, via_xi, n_dense):
        tightened = refine_profile(
            problem,
            [(ordinates, refinement.T, via_xi)],
            max_knots=ordinates.shape[0],
            tolerance=0.0,
            min_samples=n_dense,
            knots=knots,
            switch_rounds=0,
        )
        if tightened is None:
            return None, stages, len(seeds)
        stages, ordinates, via_xi = stages + tightened.stages, tightened.ordinates, tightened.via_xi
        dense = evaluate_splines(problem, ordinates[None], n_dense, knots)
        profile = SplineProfile(ordinates=ordinates, ends=problem.ends, knots=knots)
        if not _holds(problem, dense, profile, via_xi, n_dense):
            return None, stages, len(seeds)
    return (profile, dense, via_xi), stages, len(seeds)


FOLD_GRAVITY = 1e-6  # normalised torque: a fold that changes no gravity torque by more than this leaves a joint as is
FOLD_SAMPLES = 5  # points of the straight line at which a fold's change of the gravity torques is measured


def folding_joints(problem: Problem) -> np.ndarray:
    """The joints the folded seeds fold, (n_dof,) bool: those without position limits whose fold (FOLD either way, at
    FOLD_SAMPLES points of the straight line) changes some gravity torque by more than FOLD_GRAVITY of its limit.

    A fold pays for its longer path only by the torques it saves, and the torques it can save are gravity's: the
    optimum of example 4 folds joints 2-4 so that gravity's moment stays small. A joint that gravity does not see
    (a vertical axis, every joint of the IBM 7535) is not folded: its folds would cost a screen each for nothing
    (example 1 at α = 0.5: 0.7 → 2.3 s, the same J).
    """
    free = ~np.isfinite(problem.limits.lower) & ~np.isfinite(problem.limits.upper)
    lam = np.linspace(0.0, 1.0, FOLD_SAMPLES)[:, None]
    line = problem.start + lam * (problem.goal - problem.start)  # (FOLD_SAMPLES, n_dof)
    n_dof = problem.robot.n_dof
    offsets = FOLD * np.concatenate([-np.eye(n_dof), np.eye(n_dof)])  # (2 n_dof, n_dof): each joint either way
    q = np.concatenate([line[None], line[None] + offsets[:, None]])  # (1 + 2 n_dof, FOLD_SAMPLES, n_dof)
    G = gravity_torques(problem.robot, q, gravity=problem.gravity) / problem.limits.effort
    change = np.abs(G[1:] - G[0]).reshape(2, n_dof, -1).max(axis=(0, 2))  # (n_dof,): the largest, per folded joint
    moved = change > FOLD_GRAVITY
    return free & moved


def fold_basins(
    problem: Problem, layout: ChromosomeLayout, genes: np.ndarray, starts: np.ndarray
) -> list[tuple[np.ndarray, float, np.ndarray]]:
    """Up to BASINS basins among ``genes`` that no profile of ``starts`` is in, best first, each as the spline seed
    (ordinates on FIRST_KNOTS knots, T, via ξ) where its screen ended (README §Refinement).

    A profile's basin is the way it folds each joint: the sign of its path's largest departure from the straight line,
    or 0 where that stays below FOLD/2 (`trajplan.method.chromosome.FOLD`). The feasible profile of lowest J of each
    basin is its best; the SCREENED best of those are screened (`trajplan.plan.refine.screen_seeds`: one cheap stage
    each) and the BASINS lowest after it kept. Their refinement starts where the screen ended, not from the profile
    again: SLSQP's first step from a folded profile is long (its torques are far from their optimum), and where it
    lands decided the basin's bottom (example 4: J 0.1691 or 0.1608 from the same profile, by the rows SLSQP had).
    """
    path, motion = decode(layout, genes)
    evaluation = evaluate_profiles(problem, path, motion, problem.task.optimizer.samples)
    value = np.where(evaluation.admissible.violation == 0, evaluation.value, np.inf)
    keys = _fold_keys(layout, genes)
    taken = {tuple(k) for k in _fold_keys(layout, starts)}
    chosen: list[int] = []
    for p in np.argsort(value, kind="stable"):
        if not np.isfinite(value[p]) or len(chosen) == SCREENED:
            break
        if tuple(keys[p]) not in taken:
            taken.add(tuple(keys[p]))
            chosen.append(int(p))
    if not chosen:
        return []
    T = evaluation.duration[chosen]
    seeds = spline_seeds(
        path[chosen], motion[chosen], T, len(chosen), problem.ends, layout.via_lam, n_knots=SCREEN_KNOTS, distinct=0.0
    )
    reached, ends = screen_seeds(problem, seeds)
    best = np.argsort(reached, kind="stable")[:BASINS]
    return [
        (resample_spline(ends[b][0], FIRST_KNOTS, problem.ends), ends[b][1], ends[b][2])
        for b in best
        if np.isfinite(reached[b])
    ]


def _fold_keys(layout: ChromosomeLayout, genes: np.ndarray) -> np.ndarray:
    """(n, n_dof) int in {−1, 0, 1}: per joint, the sign of the path's largest departure from the straight line
    beyond FOLD/2 (`fold_basins`)."""
    path, _ = decode(layout, genes)
    line, _ = decode(layout, seed_individuals(layout)[:1])
    departure = path - line
    largest = np.take_along_axis(departure, np.argmax(np.abs(departure), axis=-2)[..., None, :], axis=-2)[..., 0, :]
    return np.where(np.abs(largest) > 0.5 * FOLD, np.sign(largest), 0).astype(int)


def _holds(problem: Problem, dense: Evaluation, profile: Profile, via_xi: np.ndarray, n_dense: int) -> bool:
    """Whether a refined profile passes what `verify` will check: every limit on the dense grid, the clearance at
    every instant, and every via point within its tolerance."""
    if dense.admissible.violation[0] > 0:
        return False
    if not all(limit.holds_between(problem, profile, xi_grid(n_dense)) for limit in CLEARANCES):
        return False
    return not VIA.active(problem) or float(VIA.usage(problem, profile, via_xi).max()) <= 0.0


_TASK_SETTINGS = tuple(f.name for f in dataclasses.fields(SolveSettings) if f.name != "dense_samples")


def _solution(
    problem: Problem,
    profile: Profile,
    evaluation: Evaluation,
    history: History,
    settings: OptimizerSettings,
    via_xi: np.ndarray,
) -> Solution:
    """The Solution of the profile evaluated (row 0 of ``evaluation``) on the dense grid."""
    task, robot = problem.task, problem.robot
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
        robot_sha256=robot.sha256,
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
        self_clearance=SELF_CLEARANCE.usage(problem, trajectory) if SELF_CLEARANCE.active(problem) else None,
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
