"""The solver's steps against independent versions: binding limits, the dense re-check, J from the torques,
and the process-level allocator setting, which only entry points that own their process make."""

from __future__ import annotations

import dataclasses
import platform
import sys
from pathlib import Path

import numpy as np
import pytest
from data import task_text
from typer.testing import CliRunner

from trajplan.batch import jobs as batch_jobs
from trajplan.batch.jobs import plan_jobs, run_job
from trajplan.cli.app import app
from trajplan.io.hdf5 import write_solution
from trajplan.io.result import read_solution
from trajplan.io.toml_task import load_task, parse_task, with_overrides
from trajplan.method.admissible import LimitUsage
from trajplan.method.chromosome import chromosome_layout, decode
from trajplan.method.genetic import Fitness, rank_order
from trajplan.plan import evaluate, solve
from trajplan.plan.verify import verify_solution
from trajplan.problem.bind import build_problem
from trajplan.robot.urdf import load_robot

ROOT = Path(__file__).resolve().parents[2]
TASK = ROOT / "tasks" / "thesis" / "ex1-ibm7535-alpha0.5.toml"
MIXED_TASK = ROOT / "tasks" / "thesis" / "ex3-planar3r-alpha0.3-beta0.5.toml"  # α = 0.3, β = 0.5: the power term


def _tiny(path: Path, **overrides: int):
    # refine_knots = 9: one refinement stage, so that a spline profile is solved and written, cheaply
    settings = {"population": 12, "generations": 4, "samples": 21, "refine_knots": 9} | overrides
    task = with_overrides(load_task(path), **settings)
    return task, load_robot(task.robot_path, task.tip_link)


# ------------------------------------------------------------------------------------------------ the allocator


def test_allocator_is_set_exactly_on_glibc() -> None:
    on_glibc = sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc"
    assert solve.reuse_freed_memory() is on_glibc


def test_the_library_leaves_the_allocator_alone(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []
    monkeypatch.setattr(solve, "reuse_freed_memory", lambda: calls.append(1) or True)
    solve.solve_task(*_tiny(TASK))
    assert calls == []  # a notebook's or a ROS node's process keeps its own settings


def test_entry_points_that_own_their_process_set_it(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    calls = []
    monkeypatch.setattr(solve, "reuse_freed_memory", lambda: calls.append("cli") or True)
    monkeypatch.setattr(batch_jobs, "reuse_freed_memory", lambda: calls.append("worker") or True)
    task = tmp_path / "task.toml"
    task.write_text(task_text("ibm-small.toml"))
    result = CliRunner().invoke(app, ["solve", str(task), "-o", str(tmp_path / "out"), "-q"])
    assert result.exit_code == 0, result.output
    assert calls == ["cli"]
    (job,) = plan_jobs(tmp_path, tmp_path / "batch", plots=False)
    assert run_job(job).status == "ok"  # a batch worker: in a real batch, its own process
    assert calls == ["cli", "worker"]


# --------------------------------------------------------------------------------------------- binding limits


def _usage(**given: list[float]) -> LimitUsage:
    kinds = ("position", "velocity", "acceleration", "jerk", "effort")
    return LimitUsage(**{k: np.asarray(given.get(k, [0.0, 0.0])) for k in kinds})


def test_binding_limit_names_every_limit_met_with_equality() -> None:
    names = ("shoulder", "elbow")
    assert evaluate.binding_limit(_usage(velocity=[0.3, 0.99]), names) == "none"
    assert evaluate.binding_limit(_usage(effort=[0.2, 1.0]), names) == "effort of joint 'elbow'"
    tolerance = evaluate.BINDING_TOLERANCE
    usage = _usage(velocity=[1.0 - tolerance, 1.0 - 2 * tolerance], jerk=[0.5, 1.0 + 1e-12], effort=[1.0, 0.0])
    # In the order of LIMIT_KINDS, then joints; within the tolerance of 1 counts, twice the tolerance does not.
    assert evaluate.binding_limit(usage, names) == (
        "velocity of joint 'shoulder', jerk of joint 'elbow', effort of joint 'shoulder'"
    )


# ---------------------------------------------------------------------------------------------- dense re-check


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


# --------------------------------------------------------------------------------------------- J, independently


@pytest.mark.parametrize("refine", [False, True], ids=["search", "refined"])
@pytest.mark.parametrize("path", [TASK, MIXED_TASK], ids=["alpha0.5", "alpha0.3-beta0.5"])
def test_criterion_from_the_torques_equals_the_optimizers_value(path: Path, refine: bool) -> None:
    task, robot = _tiny(path, refine=refine)
    solution = solve.solve_task(task, robot)
    assert solution.profile.__class__.__name__ == ("SplineProfile" if refine else "CompositeProfile")
    problem = build_problem(task, robot)
    # J straight from τ(t) and q̇(t) of the stored trajectory (eq. 3.14), against the optimizer's J(T_Q) from
    # the polynomial coefficients of S and W: the same quadrature of the same integrand, rounding only.
    assert evaluate.trajectory_criterion(problem, solution.trajectory) == pytest.approx(solution.J, rel=1e-10, abs=0)
    # and against an independent quadrature: the trapezoidal rule on the dense grid agrees to its error, O(h²)
    traj, limits = solution.trajectory, problem.limits
    tau_bar = traj.tau / limits.effort
    power = np.sum((tau_bar * traj.qd / limits.velocity) ** 2, axis=-1) if problem.beta < 1 else 0.0
    integrand = problem.alpha + (1 - problem.alpha) * (
        problem.beta * np.sum(tau_bar**2, axis=-1) + (1 - problem.beta) * power
    )
    assert np.trapezoid(integrand, traj.t) == pytest.approx(solution.J, rel=1e-3)


def test_verify_solution_reports_a_changed_robot_and_a_wrong_value(tmp_path: Path) -> None:
    urdf = tmp_path / "ibm7535.urdf"
    urdf.write_text((ROOT / "robots" / "ibm7535.urdf").read_text())
    text = task_text("ibm-small.toml").replace(str(ROOT / "robots" / "ibm7535.urdf"), str(urdf))
    task = parse_task(text, tmp_path / "task.toml")
    solution = solve.solve_task(task, load_robot(task.robot_path, task.tip_link))
    assert verify_solution(solution).ok
    wrong = dataclasses.replace(solution, J=solution.J * (1 + 1e-6))
    gap = abs(wrong.J - solution.J)  # the solver's exact evaluation gives the solve's J bit for bit
    assert verify_solution(wrong).problems == (
        f"/solution/@J: differs from its recomputed value by up to {gap:.3g} (tolerance 1e-09)",
        f"/solution/@J: stored J = {wrong.J:.12g} but the trajectory's torques give {verify_solution(solution).J:.12g}",
    )
    # A solution carries its robot: verifying it reads no file. A result read back binds the robot file as it is now.
    stored = write_solution(tmp_path / "t.h5", solution)
    urdf.write_text(urdf.read_text() + "\n<!-- edited -->\n")
    assert verify_solution(solution).ok
    assert verify_solution(read_solution(stored)).problems == (
        f"/@robot_sha256: the robot file {urdf} changed since the solve (its SHA-256 differs)",
    )
