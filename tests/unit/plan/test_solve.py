"""The solver's steps without a solve: the dense re-check against a loop over the candidates, and the allocator
setting, which only glibc takes. Whole solves (J from the torques, the allocator left alone by the library):
tests/feature/test_solver.py."""

from __future__ import annotations

import dataclasses
import platform
import sys
from pathlib import Path

import numpy as np

from trajplan.io.toml_task import load_task, with_overrides
from trajplan.method.chromosome import chromosome_layout, decode
from trajplan.method.genetic import Fitness, rank_order
from trajplan.plan import evaluate, solve
from trajplan.problem.bind import build_problem
from trajplan.robot.urdf import load_robot

ROOT = Path(__file__).resolve().parents[3]
TASK = ROOT / "tasks" / "thesis" / "ex1-ibm7535-alpha0.5.toml"


def _tiny(path: Path, **overrides: int):
    # refine_knots = 9: one refinement stage, so that a spline profile is solved and written, cheaply
    settings = {"population": 12, "generations": 4, "samples": 21, "refine_knots": 9} | overrides
    task = with_overrides(load_task(path), **settings)
    return task, load_robot(task.robot_path, task.tip_link)


def test_allocator_is_set_exactly_on_glibc() -> None:
    on_glibc = sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc"
    assert solve.reuse_freed_memory() is on_glibc


def _population(problem, n_pop: int, seed: int):
    opt = problem.task.optimizer
    layout = chromosome_layout(
        problem.start, problem.goal, problem.limits.lower, problem.limits.upper, opt.path_knots, opt.motion_knots
    )
    rng = np.random.default_rng(seed)
    genes = rng.uniform(layout.gene_lower, layout.gene_upper, size=(n_pop, layout.gene_lower.size))
    return layout, genes


def test_dense_recheck_keeps_the_best_on_the_dense_grid_among_the_best_feasible() -> None:
    task, robot = _tiny(TASK)
    problem = build_problem(task, robot)
    layout, genes = _population(problem, 160, seed=31)
    coarse = evaluate.evaluate_profiles(problem, *decode(layout, genes), task.optimizer.samples)
    fitness = Fitness(value=coarse.value, violation=coarse.admissible.violation)
    chosen = solve.dense_recheck(problem, layout, genes, fitness)
    # Loop version: each of the RECHECK_CANDIDATES best feasible individuals alone on the dense grid.
    n_dense = evaluate.DENSE_FACTOR * (task.optimizer.samples - 1) + 1
    order = [p for p in rank_order(fitness) if fitness.violation[p] == 0][: solve.RECHECK_CANDIDATES]
    dense_J = []
    for p in order:
        one = evaluate.evaluate_profiles(problem, *decode(layout, genes[p : p + 1]), n_dense)
        dense_J.append(one.value[0] if one.admissible.violation[0] == 0 else np.inf)
    expected = order[int(np.argmin(dense_J))]
    np.testing.assert_array_equal(chosen, genes[expected : expected + 1])
    # Both filters were exercised: infeasible individuals skipped, and the cut at RECHECK_CANDIDATES.
    assert np.count_nonzero(fitness.violation > 0) > 0 and len(order) == solve.RECHECK_CANDIDATES


def test_dense_recheck_refuses_profiles_that_break_a_limit_between_samples() -> None:
    task, robot = _tiny(TASK)
    problem = build_problem(task, robot)
    layout, genes = _population(problem, 8, seed=5)
    # Position limits that every random path crosses: no candidate is feasible on the dense grid, whatever the
    # fitness it was given (here: all "feasible").
    tight = dataclasses.replace(
        problem, limits=dataclasses.replace(problem.limits, lower=np.array([-0.01, -0.7]), upper=np.array([0.44, 0.7]))
    )
    claimed = Fitness(value=np.arange(8.0), violation=np.zeros(8))
    assert solve.dense_recheck(tight, layout, genes, claimed) is None
