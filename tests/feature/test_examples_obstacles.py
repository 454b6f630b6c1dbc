"""The UR5 over a box (tasks/examples/ur5-over-box.toml), end to end: its collision spheres, `check`, and a solve.

The task's straight joint-space path sweeps the wrist through the box, so the solve must go over it: the result
keeps the margin on the dense grid (read from the HDF5, and re-checked here on a grid of its own), passes `verify`,
and its tool is above the box's top while over its footprint. The spheres that stand for the UR5's mesh-only links
are checked against Pinocchio's placements of the links' frames and joints, an FK independent of trajplan's.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pinocchio as pin
import pytest
from typer.testing import CliRunner

from trajplan.cli.app import app
from trajplan.io.result import read_solution
from trajplan.io.toml_task import load_task
from trajplan.problem.bind import Problem, build_problem
from trajplan.robot.collision import scene_distances, scene_primitives
from trajplan.robot.dynamics import link_poses
from trajplan.robot.urdf import load_robot

ROOT = Path(__file__).resolve().parents[2]
TASK = ROOT / "tasks" / "examples" / "ur5-over-box.toml"
URDF = ROOT / "robots" / "ur5.urdf"
# The links the task covers with spheres, base to tool: each starts at its joint's origin and ends at the next's
# (tool0, the flange's frame, carries the tool's sphere).
CHAIN = ("shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link", "wrist_3_link", "tool0")
FIXED = ("base_link", "base", "world")  # on the root body: never checked
DEPTH = 0.01  # m: each link's spheres contain its joint's origin and the next one's at least this deep

runner = CliRunner()


def _problem() -> Problem:
    task = load_task(TASK)
    return build_problem(task, load_robot(task.robot_path))


def _spheres() -> dict[str, np.ndarray]:
    return {entry.name: entry.spheres for entry in load_task(TASK).collision.links}


def test_check_lists_every_link_s_geometry() -> None:
    result = runner.invoke(app, ["check", str(TASK)])
    assert result.exit_code == 0, result.output
    listed = {}
    for line in result.output.splitlines():
        if line.startswith("  link "):
            name, _, geometry = line[len("  link ") :].partition(": ")
            listed[name] = geometry
    assert set(listed) == set(load_robot(URDF).collision.link_names)
    spheres = _spheres()
    assert set(spheres) == set(CHAIN)
    for link in CHAIN:
        assert listed[link] == f"task: {len(spheres[link])} sphere(s)"
    for link in FIXED:
        assert listed[link] == "fixed to the base: not checked"
    assert listed["ee_link"].startswith("URDF: 1 box")  # its 1 cm box, inside the flange's sphere
    assert "obstacle[0] (box); margin 0.02 m" in result.output


def test_the_straight_path_goes_through_the_box() -> None:
    # The solve below is meaningful only if the box is in the way of the linear interpolation from start to goal.
    problem = _problem()
    q = np.linspace(problem.start, problem.goal, 2001)
    d = scene_distances(problem.robot, problem.scene, q).min(axis=(1, 2))
    assert d.min() < -0.1  # m: the wrist goes 0.12 m deep into it
    assert d[0] >= problem.scene.margin and d[-1] >= problem.scene.margin  # while the ends are clear of it


def _pinocchio_places(q: np.ndarray) -> tuple[dict[str, pin.SE3], np.ndarray]:
    """Pinocchio's poses of the chain's link frames, and the origins of the six joints and the flange (7, 3), m."""
    model = pin.buildModelFromUrdf(str(URDF))  # the kinematics only: no mesh is read
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    frames = {link: data.oMf[model.getFrameId(link)] for link in CHAIN}
    origins = [data.oMi[j].translation for j in range(1, model.njoints)] + [frames["tool0"].translation]
    return frames, np.array(origins)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_spheres_follow_each_link_from_its_joint_to_the_next(seed: int) -> None:
    problem = _problem()
    rng = np.random.default_rng(seed)
    q = np.zeros(6) if seed == 0 else rng.uniform(-np.pi, np.pi, 6)
    frames, origins = _pinocchio_places(q)
    spheres = _spheres()
    placed = {link: (frames[link].rotation @ spheres[link][:, :3].T).T + frames[link].translation for link in CHAIN}
    # trajplan places them where Pinocchio does (1e-12 m: the same URDF numbers through two FKs)
    ours, _ = scene_primitives(problem.robot, problem.scene, q)
    for link in CHAIN:
        rows = [k for k, name in enumerate(problem.scene.primitive_links) if name == link]
        np.testing.assert_allclose(ours.center[rows], placed[link], rtol=0, atol=1e-12)
    for k, link in enumerate(CHAIN):
        radius = spheres[link][:, 3]
        ends = origins[k : k + 2]  # its joint's origin and the next joint's (the flange for wrist_3; tool0: one)
        depth = radius[None, :] - np.linalg.norm(ends[:, None, :] - placed[link][None, :, :], axis=-1)
        assert np.all(depth.max(axis=1) >= DEPTH), (link, depth.max(axis=1))
        # consecutive spheres overlap: no gap along the link
        centres = spheres[link][:, :3]
        gaps = np.linalg.norm(np.diff(centres, axis=0), axis=1) - (radius[1:] + radius[:-1])
        assert np.all(gaps < 0), (link, gaps)


@pytest.mark.slow
def test_the_ur5_solves_over_the_box_keeping_its_margin(tmp_path: Path) -> None:
    # ~2-3 min here: a 6-joint search with 24 spheres against the box, then the refinement
    out = tmp_path / "out"
    result = runner.invoke(app, ["solve", str(TASK), "--output", str(out), "--quiet"])
    assert result.exit_code == 0, result.output
    problem = _problem()
    margin = problem.scene.margin
    with h5py.File(out / "trajectory.h5") as f:
        stored = float(f["clearance"].attrs["distance"])
        assert float(f["clearance"].attrs["margin"]) == margin
    assert stored >= margin

    solution = read_solution(out / "trajectory.h5")
    t = np.linspace(0.0, solution.T, 20001)
    q = solution.sample(t).q
    d = scene_distances(problem.robot, problem.scene, q).min()
    # The solver keeps the margin at its dense grid's samples; between them, on this 20x finer grid, a distance
    # dips by ~d''h²/8, orders below the 1e-4 m the refinement keeps to spare.
    assert d >= margin
    assert stored == pytest.approx(d, abs=1e-5)  # the stored closest approach is the true one

    # over the box, not around it: the tool passes above the box's footprint, higher than its top
    geometry = problem.robot.collision
    flange = link_poses(problem.robot, q)[:, -1] @ geometry.link_frames[geometry.link_names.index("tool0")]
    tool = flange[:, :3, 3]
    box = load_task(TASK).obstacles[0]
    over = np.all(np.abs(tool[:, :2] - box.center[:2]) <= box.size[:2] / 2, axis=1)
    assert over.any()
    assert tool[over, 2].min() > box.center[2] + box.size[2] / 2 + margin

    verified = runner.invoke(app, ["verify", str(out / "trajectory.h5")])
    assert verified.exit_code == 0, verified.output
    assert "closest approach" in verified.output
