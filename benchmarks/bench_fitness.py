"""Time one population evaluation, stage by stage, with the real dynamics of the thesis's arms.

Run: ``python benchmarks/bench_fitness.py [--repeat 100] [--number 1]``. For each thesis task below
(loaded with ``load_task``, its robot with ``load_robot``, bound with ``build_problem``), a population
of the task's size (200 at the defaults: the seed chromosomes plus genes drawn near them, as the GA's
population is once it has started to converge; about a third of it feasible) is evaluated on the task's
101 samples. Printed: the time of every stage of ``trajplan.solver.evaluate_profiles`` (profile splines,
the RNEA without gravity, the gravity RNEA, both in one pass as the solver runs them, the admissible set
of T, the torque band, the criterion's coefficients, the exact best T, the extra samples where λ crosses
a path knot and the one-sided jerks at the knots) and of the whole call. Each time is the minimum over
``repeat`` runs of the mean of ``number`` calls: the machine is shared, and the minimum of many short runs
is the least disturbed measurement. No assertions: tests check the numbers, this measures speed.
"""

from __future__ import annotations

import argparse
import timeit
import warnings
from pathlib import Path

import numpy as np

from trajplan.io.toml_task import load_task
from trajplan.method.admissible import admissible_durations, torque_band
from trajplan.method.chromosome import chromosome_layout, decode, seed_individuals
from trajplan.method.criterion import best_duration, criterion_coefficients
from trajplan.method.profile import (
    breakpoint_jerk,
    knot_crossing_samples,
    profile_derivatives,
    quadrature_weights,
    xi_grid,
)
from trajplan.plan.evaluate import evaluate_profiles
from trajplan.plan.solve import reuse_freed_memory
from trajplan.problem.bind import build_problem
from trajplan.robot.chain import InertiaWarning
from trajplan.robot.dynamics import gravity_torques, rigid_body_torques, torque_terms
from trajplan.robot.urdf import load_robot

ROOT = Path(__file__).resolve().parent.parent
TASKS = ("ex1-ibm7535-alpha0.5", "ex5-puma560")
GENE_SPREAD = 0.15  # fraction of each gene's range: the spread of the benchmark population around the seeds


def population(problem, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Path and motion ordinates of a GA-like population: the seeds plus genes drawn around them."""
    settings = problem.task.optimizer
    layout = chromosome_layout(
        problem.start,
        problem.goal,
        problem.limits.lower,
        problem.limits.upper,
        settings.path_knots,
        settings.motion_knots,
    )
    seeds = seed_individuals(layout)
    span = layout.gene_upper - layout.gene_lower
    centre = seeds[rng.integers(0, len(seeds), settings.population)]
    genes = np.clip(centre + rng.normal(0.0, GENE_SPREAD, centre.shape) * span, layout.gene_lower, layout.gene_upper)
    genes[: len(seeds)] = seeds
    return decode(layout, genes)


def stage_times(problem, path: np.ndarray, motion: np.ndarray, repeat: int, number: int) -> dict[str, float]:
    """Minimum time (ms) of each stage of ``evaluate_profiles``, run as the solver runs it."""
    model, limits, n_xi = problem.robot, problem.limits, problem.task.optimizer.samples
    xi, weights = xi_grid(n_xi), quadrature_weights(n_xi)
    Q, lam = profile_derivatives(path, motion, xi, ends="velocity")
    h = rigid_body_torques(model, Q.value, Q.first, Q.second, gravity=(0.0, 0.0, 0.0))
    G = gravity_torques(model, Q.value, gravity=problem.gravity)
    friction = dict(coulomb=model.coulomb, viscous=model.viscous)
    band = torque_band(Q.first, h, G, effort=limits.effort, **friction)
    admissible = admissible_durations(Q.value, Q.first, Q.second, Q.third, lam.first, h, G, limits=limits, **friction)
    Q1_bar = Q.first / limits.velocity if np.all(np.isfinite(limits.velocity)) else None
    coefficients = criterion_coefficients(band.h_bar, band.k_bar, band.g_bar, Q1_bar, weights)
    stages = {
        "profile (splines, chain rule)": lambda: profile_derivatives(path, motion, xi, ends="velocity"),
        "dynamics h (RNEA, gravity 0)": lambda: rigid_body_torques(
            model, Q.value, Q.first, Q.second, gravity=(0.0, 0.0, 0.0)
        ),
        "dynamics G (gravity RNEA)": lambda: gravity_torques(model, Q.value, gravity=problem.gravity),
        "dynamics h and G (torque_terms)": lambda: torque_terms(
            model, Q.value, Q.first, Q.second, gravity=problem.gravity
        ),
        "admissible set of T": lambda: admissible_durations(
            Q.value, Q.first, Q.second, Q.third, lam.first, h, G, limits=limits, **friction
        ),
        "torque band": lambda: torque_band(Q.first, h, G, effort=limits.effort, **friction),
        "criterion coefficients": lambda: criterion_coefficients(band.h_bar, band.k_bar, band.g_bar, Q1_bar, weights),
        "exact best T": lambda: best_duration(coefficients, admissible, problem.alpha, problem.beta),
        "knot-crossing samples": lambda: knot_crossing_samples(path, motion, ends="velocity"),
        "breakpoint jerk": lambda: breakpoint_jerk(path, motion, ends="velocity"),
        "evaluate_profiles (all)": lambda: evaluate_profiles(problem, path, motion, n_xi),
    }
    return {
        name: min(timeit.repeat(call, number=number, repeat=repeat)) / number * 1e3 for name, call in stages.items()
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=100)
    parser.add_argument("--number", type=int, default=1)
    args = parser.parse_args()
    reuse_freed_memory()  # the allocator setting every solve runs with
    for name in TASKS:
        task = load_task(ROOT / "tasks" / "thesis" / f"{name}.toml")
        with warnings.catch_warnings():
            # The thesis's PUMA data break the triangle inequality for link 3: expected, and not timed here.
            warnings.simplefilter("ignore", InertiaWarning)
            robot = load_robot(task.robot_path)
        problem = build_problem(task, robot)
        path, motion = population(problem, np.random.default_rng(2012))
        n_xi = task.optimizer.samples
        evaluation = evaluate_profiles(problem, path, motion, n_xi)
        feasible = np.count_nonzero(evaluation.admissible.feasible)
        print(f"{name}: {path.shape[0]} individuals x {n_xi} samples x {robot.n_dof} joints, feasible {feasible}")
        for stage, ms in stage_times(problem, path, motion, args.repeat, args.number).items():
            print(f"  {stage:32s} {ms:7.2f} ms")


if __name__ == "__main__":
    main()
