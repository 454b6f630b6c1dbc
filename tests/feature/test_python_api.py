"""The Python API a notebook user meets (README, From Python): a task built in code, solved, changed and solved
again, each verified; a tampered copy fails; a result read back and saved again keeps every item."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import h5py
import numpy as np
import pytest

import trajplan
from trajplan.io.hdf5 import _items

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data"

# Thesis example 1 (IBM 7535, α = 0.5) with a small budget, as a mapping with the TOML's structure.
TASK = {
    "name": "ibm-in-code",
    "robot": "robots/ibm7535.urdf",  # relative: resolved against base_dir
    "motion": {"start": [0.0, 0.689], "goal": [0.433, -0.689]},
    "payload": {"mass": 6.0, "inertia": [0.01, 0.01, 0.01, 0.0, 0.0, 0.0]},
    "objective": {"alpha": 0.5},
    "optimizer": {"population": 20, "generations": 10, "samples": 31, "seed": 7, "refine_knots": 9},
}


def test_a_mapping_is_validated_like_a_file_with_the_same_messages() -> None:
    task = trajplan.load_task(TASK, base_dir=ROOT)
    assert task.robot_path == ROOT / "robots" / "ibm7535.urdf" and task.objective.alpha == 0.5
    bad = {**TASK, "objective": {"alpha": 2.0}}
    with pytest.raises(trajplan.TaskError, match=r"^<mapping>: objective\.alpha: expected "):
        trajplan.load_task(bad, base_dir=ROOT)
    with pytest.raises(trajplan.TaskError, match=r"^<mapping>: robot: expected an existing URDF file"):
        trajplan.load_task(TASK, base_dir=ROOT / "tests")  # the relative robot path is not there


def test_solve_override_replace_and_verify_each(tmp_path: Path) -> None:
    task = trajplan.load_task(TASK, base_dir=ROOT)
    first = trajplan.solve(task)
    assert trajplan.verify(first).ok and first.alpha == 0.5
    # Any task field as an override, by the file's rules: α, and a section merged into the task's own.
    second = trajplan.solve(task, alpha=0.75, limits={"velocity": [8.0, 8.0]})
    assert second.alpha == 0.75 and np.all(second.limits.velocity == 8.0)
    assert trajplan.verify(second).ok
    with pytest.raises(trajplan.TaskError, match=r"objective\.alpha: expected"):
        trajplan.solve(task, alpha=-1.0)
    # A task changed in memory (as examples/sweep_alpha.py does): the result carries the problem it solved.
    changed = dataclasses.replace(task, objective=dataclasses.replace(task.objective, alpha=0.25))
    third = trajplan.solve(changed)
    assert third.alpha == 0.25 and trajplan.verify(third).ok
    # ... and so does its file: read back, it binds the task as solved, not the stale text of the mapping.
    again = trajplan.read_result(trajplan.save(third, tmp_path / "r", None) / "trajectory.h5")
    assert again.alpha == 0.25 and again.problem.alpha == 0.25 and trajplan.verify(again).ok
    tampered = dataclasses.replace(third, T=third.T * 1.01)
    assert not trajplan.verify(tampered).ok
    assert any(p.startswith("/solution/@T") for p in trajplan.verify(tampered).problems)


def test_an_infeasible_task_is_a_result_when_asked() -> None:
    # In a vertical plane the arm can hang at the start and stand at the goal (no torque at either), but no motion
    # between them passes the horizontal, where gravity needs 108 N·m of joint 1 against its 25 N·m.
    vertical = {"gravity": [0.0, -9.81, 0.0], "motion": {"start": [-1.5708, 0.0], "goal": [1.5708, 0.0]}}
    task = trajplan.load_task(TASK | vertical, base_dir=ROOT)
    with pytest.raises(trajplan.InfeasibleTaskError):
        trajplan.solve(task)
    failure = trajplan.solve(task, raise_on_failure=False)
    assert failure.success is False and failure.violation > 0 and failure.reason
    assert failure.history.generations >= 1 and failure.profile.path_ordinates.shape[-1] == 2


def test_check_returns_what_the_command_prints() -> None:
    checked = trajplan.check(TASK | {"robot": str(ROOT / "robots" / "ibm7535.urdf")})
    assert checked.robot.joint_names == checked.problem.robot.joint_names and checked.memory.needed > 0
    assert checked.problem.limit_sources["effort"] == ("URDF", "URDF")
    with pytest.raises(trajplan.TaskError, match=r"optimizer: expected settings whose solve fits in"):
        trajplan.solve(TASK | {"robot": str(ROOT / "robots" / "ibm7535.urdf")}, max_memory=1000)


PLANAR_2R = {
    "name": "r2",
    "robot": str(DATA / "planar2r.urdf"),
    "motion": {"start": [0.0, 0.3], "goal": [2.0, 0.3]},
    "optimizer": {"seed": 1, "refine_knots": 17},
}
VIA = {"motion": PLANAR_2R["motion"] | {"via": [{"q": [0.6, 1.2]}, {"q": [1.5, "60*deg"], "tolerance": [0.05, 0.02]}]}}
SPHERE = {"obstacle": [{"shape": "sphere", "center": [0.45, 0.55, 0.0], "radius": 0.1}]}


@pytest.mark.parametrize(
    "extra",
    [VIA, pytest.param(SPHERE, marks=pytest.mark.slow)],
    ids=["via", "clearance"],  # clearance: ~3 s of solve
)
def test_read_then_save_round_trips_every_item_via_and_clearance_included(tmp_path: Path, extra: dict) -> None:
    solution = trajplan.solve(PLANAR_2R | extra)
    assert solution.via_xi.size == (2 if extra is VIA else 0) and (solution.clearance is None) == (extra is VIA)
    first = trajplan.save(solution, tmp_path / "a", None) / "trajectory.h5"
    second = trajplan.save(trajplan.read_result(first), tmp_path / "b", None) / "trajectory.h5"
    with h5py.File(first) as a, h5py.File(second) as b:
        written, rewritten = _items(a), _items(b)
    assert sorted(written) == sorted(rewritten)
    assert any(k.startswith("/via/" if extra is VIA else "/clearance/") for k in written)
    for key, value in written.items():
        if key == "/optimizer/@wall_time":
            continue
        np.testing.assert_array_equal(np.asarray(rewritten[key]), np.asarray(value), err_msg=key)
    assert trajplan.verify(trajplan.read_result(second)).ok
