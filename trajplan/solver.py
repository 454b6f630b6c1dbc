"""A task and its robot → the optimal trajectory: population fitness, the GA run, the dense re-check.

The pipeline of the README's method section: profile (§2) → admissible set of T (§3) → exact best T (§4)
→ genetic search over profiles (§5); the winner is re-checked on a grid ten times denser (§4).
"""

from __future__ import annotations

import ctypes
import hashlib
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trajplan.admissible import AdmissibleSet, TorqueBand, admissible_durations, limit_usage, torque_band
from trajplan.chromosome import ChromosomeLayout, chromosome_layout, decode, seed_individuals
from trajplan.criterion import best_duration, criterion_coefficients
from trajplan.dynamics import gravity_torques, inverse_dynamics, torque_terms
from trajplan.errors import InfeasibleTaskError, TaskError
from trajplan.genetic import Fitness, GeneticSettings, evolve, rank_order
from trajplan.profile import (
    Derivatives,
    breakpoint_jerk,
    knot_crossing_samples,
    motion_slope_minimum,
    path_range,
    profile_derivatives,
    quadrature_weights,
    time_scale,
    xi_grid,
)
from trajplan.robot import RobotModel, attach_payload, replace_joint_data
from trajplan.solution import LIMIT_KINDS, History, Limits, Solution, Trajectory
from trajplan.task import Task

DENSE_FACTOR = 10  # the final re-check grid is this many times denser than the optimizer's (README §4)
BINDING_TOLERANCE = 1e-6  # a limit whose normalised use is within this of 1 is reported as binding
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameter numbers
TRIM_THRESHOLD = 128 * 2**20  # bytes of free heap kept before any is returned to the system
MMAP_THRESHOLD = 32 * 2**20  # bytes: arrays below this come from the heap (glibc's largest allowed value)

Progress = Callable[[int, float, float, float], None]


@dataclass(frozen=True, eq=False)
class Problem:
    """A task bound to its robot: every per-joint quantity resolved to arrays in chain order."""

    task: Task
    robot: RobotModel  # with the task's dynamics overrides and payload applied
    start: np.ndarray  # (n_dof,)
    goal: np.ndarray  # (n_dof,)
    limits: Limits
    gravity: np.ndarray  # (3,) m/s² in the root frame
    alpha: float
    beta: float


@dataclass(frozen=True, eq=False)
class Evaluation:
    """The profiles of a population on one ξ grid, with their admissible sets and best T."""

    Q: Derivatives  # (n_pop, n_xi, n_dof)
    admissible: AdmissibleSet
    duration: np.ndarray  # (n_pop,) T_Q, s (nan when infeasible)
    value: np.ndarray  # (n_pop,) J(T_Q) (inf when infeasible)


def build_problem(task: Task, robot: RobotModel) -> Problem:
    """Resolve the task's per-joint values against the robot's joints and check them once."""
    names, path = robot.joint_names, task.path
    overrides = {}
    for key in ("armature", "coulomb", "viscous"):
        values = getattr(task.dynamics, key)
        if values is not None:
            overrides[key] = values.resolve(names, path, default=getattr(robot, key), partial=True)
    lower, upper = task.limits.resolve_position(names, path, robot.lower, robot.upper)
    limit_values = {"lower": lower, "upper": upper}
    unlimited = np.full(robot.n_dof, np.inf)
    for key, default in (
        ("velocity", robot.velocity),
        ("effort", robot.effort),
        ("acceleration", unlimited),
        ("jerk", unlimited),
    ):
        values = getattr(task.limits, key)
        limit_values[key] = default if values is None else values.resolve(names, path, default=default, partial=True)
    unlimited_effort = [n for n, e in zip(names, limit_values["effort"]) if not np.isfinite(e)]
    if unlimited_effort:
        raise TaskError(
            path, "limits.effort", f"an effort limit for every joint (the robot gives none for {unlimited_effort})"
        )
    beta = task.objective.beta
    no_velocity = [n for n, v in zip(names, limit_values["velocity"]) if not np.isfinite(v)]
    if beta < 1 and no_velocity:
        raise TaskError(
            path,
            "objective.beta",
            f"beta = 1 when joints lack a velocity limit (power is normalised by it): {no_velocity}",
            beta,
        )
    start = task.start.resolve(names, path)
    goal = task.goal.resolve(names, path)
    for field, q in (("motion.start", start), ("motion.goal", goal)):
        outside = (q < limit_values["lower"]) | (q > limit_values["upper"])
        if np.any(outside):
            i = int(np.argmax(outside))
            raise TaskError(
                path,
                f"{field}[{i}]",
                f"a value within the position limits [{limit_values['lower'][i]:.6g}, {limit_values['upper'][i]:.6g}] "
                f"of joint '{names[i]}'",
                float(q[i]),
            )
    model = replace_joint_data(
        robot,
        **overrides,
        lower=limit_values["lower"],
        upper=limit_values["upper"],
        velocity=limit_values["velocity"],
        effort=limit_values["effort"],
    )
    if task.payload is not None:
        model = attach_payload(model, task.payload.mass, task.payload.com, task.payload.inertia)
    limits = Limits(
        **{
            k: np.asarray(limit_values[k], dtype=float)
            for k in ("lower", "upper", "velocity", "acceleration", "jerk", "effort")
        }
    )
    return Problem(
        task=task,
        robot=model,
        start=start,
        goal=goal,
        limits=limits,
        gravity=np.asarray(task.gravity, float),
        alpha=task.objective.alpha,
        beta=beta,
    )


def evaluate_profiles(
    problem: Problem, path_ordinates: np.ndarray, motion_ordinates: np.ndarray, n_xi: int
) -> Evaluation:
    """Evaluate profiles on an ``n_xi``-sample grid: admissible set of T and exact best T (README §3, §4).

    path_ordinates: shape (n_pop, path_knots, n_dof); motion_ordinates: shape (n_pop, motion_knots).
    """
    model, limits = problem.robot, problem.limits
    xi = xi_grid(n_xi)
    Q, lam = profile_derivatives(path_ordinates, motion_ordinates, xi)
    # The limits are checked at the grid and where λ crosses a path knot: Q'' has a kink there, and a
    # torque peak between two samples would otherwise go unseen by the search (README §3).
    X = _with_samples(Q, knot_crossing_samples(path_ordinates, motion_ordinates))
    # τ(T) = h/T² + Fv∘Q'/T + G + Fs∘sign(Q'): h is the RNEA without gravity (quadratic in Q', linear
    # in Q''), G the RNEA of gravity alone; one recursion gives both (README §3).
    terms = torque_terms(model, X.value, X.first, X.second, gravity=problem.gravity)
    band = torque_band(X.first, terms.h, terms.G, effort=limits.effort, coulomb=model.coulomb, viscous=model.viscous)
    jerk_samples = X.third
    if np.any(np.isfinite(limits.jerk)):  # the jerk jumps at the splines' knots: check both sides of each
        jerk_samples = np.concatenate([X.third, breakpoint_jerk(path_ordinates, motion_ordinates)], axis=1)
    admissible = admissible_durations(
        X.value,
        X.first,
        X.second,
        jerk_samples,
        lam.first,
        terms.h,
        terms.G,
        lower=limits.lower,
        upper=limits.upper,
        velocity=limits.velocity,
        acceleration=limits.acceleration,
        jerk=limits.jerk,
        effort=limits.effort,
        coulomb=model.coulomb,
        viscous=model.viscous,
        band=band,
        # Position and λ' ≥ 0 do not depend on T: checked exactly on the splines, not only at the samples.
        path_range=path_range(path_ordinates),
        lam1_min=motion_slope_minimum(motion_ordinates),
    )
    band = TorqueBand(*(x[:, :n_xi] for x in (band.h_bar, band.k_bar, band.g_bar)))  # J integrates the grid only
    # Power is normalised by the velocity limits; without them W is undefined (and β < 1 was refused).
    Q1_bar = Q.first / limits.velocity if np.all(np.isfinite(limits.velocity)) else None
    coefficients = criterion_coefficients(band.h_bar, band.k_bar, band.g_bar, Q1_bar, quadrature_weights(n_xi))
    best = best_duration(coefficients, admissible, problem.alpha, problem.beta)
    return Evaluation(Q=Q, admissible=admissible, duration=best.duration, value=best.value)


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


def trajectory_usage(problem: Problem, trajectory: Trajectory) -> dict[str, np.ndarray]:
    """The largest normalised use of every limit (LIMIT_KINDS), per joint, on the trajectory's samples."""
    limits = problem.limits
    usage = limit_usage(
        trajectory.q,
        trajectory.qd,
        trajectory.qdd,
        trajectory.qddd,
        trajectory.tau,
        lower=limits.lower,
        upper=limits.upper,
        velocity=limits.velocity,
        acceleration=limits.acceleration,
        jerk=limits.jerk,
        effort=limits.effort,
    )
    return {
        "position": usage.position,
        "velocity": usage.velocity,
        "acceleration": usage.acceleration,
        "jerk": usage.jerk,
        "effort": usage.torque,
    }


def binding_limit(usage: dict[str, np.ndarray], joint_names: tuple[str, ...]) -> str:
    """Name the limits used to within BINDING_TOLERANCE of 1, or "none" for an interior optimum of J."""
    bound = [
        f"{kind} of joint '{name}'"
        for kind in LIMIT_KINDS
        for name, use in zip(joint_names, usage[kind])
        if use >= 1.0 - BINDING_TOLERANCE
    ]
    return ", ".join(bound) if bound else "none"


def file_sha256(path: Path) -> str:
    """The SHA-256 (hex) of a file: a result names the exact robot file it was computed with."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def diagnose_infeasibility(problem: Problem, violation: float) -> str:
    """Explain why no profile was found: the limit that binds wherever it can be named for certain."""
    model, effort, names = problem.robot, problem.limits.effort, problem.robot.joint_names
    for where, q in (("start", problem.start), ("goal", problem.goal)):
        load = np.abs(gravity_torques(model, q, gravity=problem.gravity)) / effort
        if np.any(load > 1.0):
            i = int(np.argmax(load))
            return (
                f"gravity torque of joint '{names[i]}' exceeds its effort limit at the {where} configuration "
                f"({load[i] * effort[i]:.4g} > {effort[i]:.4g} N·m)"
            )
    friction = model.coulomb / effort
    if np.any(friction >= 1.0):
        i = int(np.argmax(friction))
        return (
            f"Coulomb friction of joint '{names[i]}' ({model.coulomb[i]:.4g}) reaches its effort limit "
            f"({effort[i]:.4g})"
        )
    return (
        "no profile satisfies every limit (closest violation "
        f"{violation:.3g} in normalised units); raise the effort limits or the population and generations"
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


def solve_problem(problem: Problem, progress: Progress | None = None) -> Solution:
    """Search the profiles of a bound task with the GA, then re-check the winner on the dense grid.

    ``progress(generation, best J, mean J, feasible fraction)`` is called after every generation.

    Raises
    ------
    InfeasibleTaskError
        No profile satisfies every limit; the message names the binding limit where it can.
    """
    reuse_freed_memory()
    started = time.perf_counter()
    task, robot = problem.task, problem.robot
    settings = task.optimizer
    layout = chromosome_layout(
        problem.start,
        problem.goal,
        problem.limits.lower,
        problem.limits.upper,
        settings.path_knots,
        settings.motion_knots,
    )

    def evaluate(genes: np.ndarray) -> Fitness:
        path, motion = decode(layout, genes)
        evaluation = evaluate_profiles(problem, path, motion, settings.samples)
        return Fitness(value=evaluation.value, violation=evaluation.admissible.violation)

    result = evolve(
        evaluate,
        layout.gene_lower,
        layout.gene_upper,
        GeneticSettings(
            population=settings.population,
            generations=settings.generations,
            stall_generations=settings.stall_generations,
            crossover=settings.crossover,
            mutation=settings.mutation,
            elitism=settings.elitism,
            survival=settings.survival,
        ),
        np.random.default_rng(settings.seed),
        initial=seed_individuals(layout),
        on_generation=progress,
    )
    if result.best_violation > 0:
        raise InfeasibleTaskError(diagnose_infeasibility(problem, result.best_violation))
    n_dense = DENSE_FACTOR * (settings.samples - 1) + 1
    path, motion = decode(layout, _dense_recheck(problem, layout, result.population_genes, result.population_fitness))
    evaluation = evaluate_profiles(problem, path, motion, n_dense)
    xi = xi_grid(n_dense)
    duration = float(evaluation.duration[0])
    Q = Derivatives(*(d[0] for d in (evaluation.Q.value, evaluation.Q.first, evaluation.Q.second, evaluation.Q.third)))
    trajectory = sample_trajectory(problem, Q, xi, duration)
    usage = trajectory_usage(problem, trajectory)
    # The dense T_Q lies in the dense admissible set, so the limits hold there up to rounding.
    assert all(np.all(u <= 1.0 + 1e-9) for u in usage.values()), usage
    lower, upper = evaluation.admissible.lower[0], evaluation.admissible.upper[0]
    k = int(np.nanargmax(np.where(lower <= duration * (1 + 1e-12), lower, np.nan)))
    return Solution(
        task_name=task.name,
        task_text=task.text,
        task_path=str(task.path),
        robot_path=str(robot.path),
        robot_sha256=file_sha256(robot.path),
        joint_names=robot.joint_names,
        joint_units=tuple("m" if kind == "prismatic" else "rad" for kind in robot.joint_types),
        trajectory=trajectory,
        limits=problem.limits,
        path_ordinates=path[0],
        motion_ordinates=motion[0],
        xi=xi,
        duration=duration,
        value=float(evaluation.value[0]),
        alpha=problem.alpha,
        beta=problem.beta,
        interval=(float(lower[k]), float(upper[k])),
        binding=binding_limit(usage, robot.joint_names),
        usage=usage,
        history=History(
            best=result.history_best,
            mean=result.history_mean,
            feasible=result.history_feasible,
            evaluations=result.evaluations,
            generations=result.generations,
            wall_time=time.perf_counter() - started,
        ),
        settings={
            "path_knots": settings.path_knots,
            "motion_knots": settings.motion_knots,
            "population": settings.population,
            "generations": settings.generations,
            "stall_generations": settings.stall_generations,
            "crossover": settings.crossover,
            "mutation": settings.mutation,
            "elitism": settings.elitism,
            "survival": settings.survival,
            "samples": settings.samples,
            "dense_samples": n_dense,
            "seed": settings.seed,
        },
        reference={}
        if task.reference is None
        else {
            k: v
            for k, v in (("source", task.reference.source), ("T", task.reference.T), ("J", task.reference.J))
            if v is not None
        },
    )


RECHECK_CANDIDATES = 32  # best individuals of the final population re-checked on the dense grid


def _dense_recheck(problem: Problem, layout: ChromosomeLayout, genes: np.ndarray, fitness: Fitness) -> np.ndarray:
    """Re-evaluate the best feasible individuals on the dense grid and return the genes (1, n_genes) of the best there.

    Raises InfeasibleTaskError when none of them is feasible between the optimizer's samples (README §4).
    """
    order = rank_order(fitness)
    order = order[fitness.violation[order] == 0][:RECHECK_CANDIDATES]
    path, motion = decode(layout, genes[order])
    n_dense = DENSE_FACTOR * (problem.task.optimizer.samples - 1) + 1
    evaluation = evaluate_profiles(problem, path, motion, n_dense)
    value = np.where(evaluation.admissible.violation == 0, evaluation.value, np.inf)
    if not np.isfinite(value).any():
        raise InfeasibleTaskError(
            "every feasible profile found breaks a limit between the optimizer's samples; raise optimizer.samples"
        )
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


@dataclass(frozen=True, eq=False)
class Verification:
    """A stored result re-checked from its profile alone."""

    trajectory: Trajectory
    usage: dict[str, np.ndarray]  # LIMIT_KINDS → (n_dof,) largest normalised use
    value: float  # J recomputed from the trajectory
    broken: tuple[str, ...]  # limits exceeded, e.g. "effort of joint 'j2' (1.02)"


VERIFY_TOLERANCE = 1e-9  # normalised use allowed above 1: rounding of the torque sums, nothing more


def verify_profile(
    problem: Problem, path_ordinates: np.ndarray, motion_ordinates: np.ndarray, duration: float, n_xi: int
) -> Verification:
    """Rebuild a trajectory from its control points and T, recompute its torques and check every limit on it."""
    xi = xi_grid(n_xi)
    Q, _ = profile_derivatives(path_ordinates[None], motion_ordinates[None], xi)
    Q = Derivatives(*(d[0] for d in (Q.value, Q.first, Q.second, Q.third)))
    trajectory = sample_trajectory(problem, Q, xi, duration)
    usage = trajectory_usage(problem, trajectory)
    broken = tuple(
        f"{kind} of joint '{name}' ({use:.6g})"
        for kind in LIMIT_KINDS
        for name, use in zip(problem.robot.joint_names, usage[kind])
        if use > 1.0 + VERIFY_TOLERANCE
    )
    return Verification(
        trajectory=trajectory, usage=usage, value=trajectory_criterion(problem, trajectory), broken=broken
    )
