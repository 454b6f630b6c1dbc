"""Whole solves against independent versions: J from the torques, `verify_solution` on a changed robot and a wrong
value, and the process-level allocator setting, which only entry points that own their process make. The solver's
steps without a solve (binding limits, the dense re-check): tests/unit/plan/."""

from __future__ import annotations

import dataclasses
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


def test_the_library_leaves_the_allocator_alone(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []
    monkeypatch.setattr(solve, "reuse_freed_memory", lambda: calls.append(1) or True)
    solve.solve_task(*_tiny(TASK))
    assert calls == []  # a notebook's or a ROS node's process keeps its own settings


@pytest.mark.slow  # a solve with its plots through the command (~2 s)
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
