"""Self-collision end to end (README §Self-collision): the robot's own bodies keep the margin in the search, the
refinement and `verify`, by the one limit object; a start in self-collision is refused before the search (exit 3,
naming both links); a bad SRDF is one line naming the file and the element (exit 1); `check` says what is checked.

The solve is the planar 3R of the thesis (robots/planar3r.urdf) folding its third link back over its first: the
straight joint path brings the tip's sphere through the first link's, and the ends keep the margin.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
from data import DATA
from typer.testing import CliRunner

from trajplan import solve
from trajplan.cli.app import app
from trajplan.io.result import read_solution
from trajplan.io.toml_task import load_task, moveit_task, with_task_overrides
from trajplan.plan.verify import verify_solution
from trajplan.problem.bind import build_problem, load_task_robot
from trajplan.robot.collision import closest_self_approach, scene_primitives, self_distances

ROOT = Path(__file__).resolve().parent.parent.parent
ARM = ROOT / "robots" / "planar3r.urdf"
MOVEIT = DATA / "moveit"
MARGIN = 0.02  # m
FOLD = f"""name = "fold"
robot = "{ARM}"
[motion]
start = [0.0, 1.2, 2.35]
goal = [0.3, 2.35, 1.85]
[optimizer]
seed = 1
population = 20
generations = 10
refine_knots = 9
[collision]
self = true
margin = {MARGIN}
[[collision.link]]
name = "link1"
spheres = [[0.35, 0.0, 0.0, 0.15]]
[[collision.link]]
name = "link2"
spheres = [[0.25, 0.0, 0.0, 0.03]]
[[collision.link]]
name = "link3"
spheres = [[0.5, 0.0, 0.0, 0.08]]
"""

runner = CliRunner()


def _task(folder: Path, text: str = FOLD, name: str = "fold.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def test_the_straight_fold_goes_through_the_first_link(tmp_path: Path) -> None:
    # the solve below is meaningful only if the straight path self-collides and the ends keep the margin
    task = load_task(_task(tmp_path))
    problem = build_problem(task, load_task_robot(task))
    own = problem.self_collision
    assert own.pair_links == (("link1", "link3"),)  # link2 is adjacent to both
    q = np.linspace(problem.start, problem.goal, 2001)
    assert self_distances(*scene_primitives(problem.robot, own.scene, q), own.pairs).min() < -0.03
    assert closest_self_approach(problem.robot, own, q[[0, -1]]).distance > MARGIN


def test_a_solve_keeps_the_margin_between_its_own_links_under_verify(tmp_path: Path) -> None:
    solution = solve(_task(tmp_path))
    problem = solution.problem
    own = problem.self_collision
    # re-checked here on a grid of its own, 20 times denser than the result's (the exact splines)
    t = np.linspace(0.0, solution.T, 20001)
    d = self_distances(*scene_primitives(problem.robot, own.scene, solution.sample(t).q), own.pairs).min()
    assert d >= MARGIN
    # the margin binds: the refinement keeps CLEARANCE_PAD (1e-4 m) above it, to SLSQP's accuracy
    assert solution.self_clearance.distance == pytest.approx(MARGIN + 1e-4, abs=2e-5)
    assert solution.self_clearance.distance == pytest.approx(d, abs=1e-5)
    assert (solution.self_clearance.link, solution.self_clearance.obstacle) == ("link1", "link3")
    assert solution.clearance is None  # no obstacle
    assert verify_solution(solution).ok
    # the arm view draws it: a segment from link1's sphere to link3's at that sample, in the motion's plane (z = 0)
    from trajplan.plots.arm import figure_arm

    fig = figure_arm(solution)
    (segment,) = [line for line in fig.axes[0].lines if line.get_gid() == "self-clearance"]
    ends = np.column_stack(segment.get_data())
    spheres, _ = scene_primitives(problem.robot, own.scene, solution.trajectory.q[solution.self_clearance.sample])
    centers = spheres.center[:, :2]  # link1's sphere, link2's, link3's
    np.testing.assert_allclose(np.linalg.norm(ends[0] - centers[0]), 0.15, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(ends[1] - centers[2]), 0.08, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(ends[1] - ends[0]), solution.self_clearance.distance, rtol=0, atol=1e-12)
    legend = [text.get_text() for text in fig.legends[0].get_texts()]
    assert any(text.startswith("closest self approach, ") and "link 'link1' to link 'link3'" in text for text in legend)
    # the result file keeps it, and reads back to the same; verify re-checks it from the file
    from trajplan import save

    folder = save(solution, tmp_path / "out", format=None)
    with h5py.File(folder / "trajectory.h5") as f:
        # the items tests/feature/test_faults_output.py lists as SELF_ITEMS
        names = ("distance", "link", "margin", "obstacle", "pairs", "sample", "t")
        assert sorted(f["self_clearance"].attrs) == list(names)
        assert f["self_clearance"].attrs["pairs"] == own.n_pairs
        assert "srdf" not in f["files"]  # no SRDF: self = true
    stored = read_solution(folder / "trajectory.h5")
    assert stored.self_clearance.distance == solution.self_clearance.distance
    verified = runner.invoke(app, ["verify", str(folder / "trajectory.h5")])
    assert verified.exit_code == 0, verified.output
    assert "closest self approach: " in verified.output and "link 'link1' to link 'link3'" in verified.output
    # a result written before self-collision (no /self_clearance) reads as no self data
    old = tmp_path / "old.h5"
    old.write_bytes((folder / "trajectory.h5").read_bytes())
    with h5py.File(old, "a") as f:
        del f["self_clearance"]
    assert read_solution(old, bind=False).self_clearance is None


def test_the_closest_points_of_two_capsules_of_the_robot_lie_on_them_a_distance_apart(tmp_path: Path) -> None:
    from trajplan.robot.collision import self_closest_points

    # the arm with a collision cylinder along each link (as capsules: link1's and link3's pair is checked)
    urdf = ARM.read_text()
    for link, length, radius in (("link1", 0.7, 0.06), ("link2", 0.5, 0.03), ("link3", 0.5, 0.05)):
        cylinder = (
            f'<collision><origin xyz="{length / 2} 0 0" rpy="0 1.5707963267948966 0"/>'
            f'<geometry><cylinder radius="{radius}" length="{length}"/></geometry></collision>'
        )
        urdf = urdf.replace(f'<link name="{link}">', f'<link name="{link}">{cylinder}', 1)
    (tmp_path / "arm.urdf").write_text(urdf)
    text = FOLD.split("[[collision.link]]")[0].replace(str(ARM), str(tmp_path / "arm.urdf"))
    text = text.replace("start = [0.0, 1.2, 2.35]", "start = [0.0, 1.2, 1.6]").replace(
        "goal = [0.3, 2.35, 1.85]", "goal = [0.3, 2.2, 1.2]"
    )
    task = load_task(_task(tmp_path, text))
    problem = build_problem(task, load_task_robot(task))
    own = problem.self_collision
    share = np.linspace(0.0, 1.0, 100001)[:, None]
    for q in (problem.start, problem.goal, 0.5 * (problem.start + problem.goal)):
        closest = self_closest_points(problem.robot, own, q)
        spheres, capsules = scene_primitives(problem.robot, own.scene, q)
        d = self_distances(spheres, capsules, own.pairs)
        assert closest.distance == d.min() and (closest.link, closest.obstacle_name) == ("link1", "link 'link3'")
        np.testing.assert_allclose(np.linalg.norm(closest.robot - closest.obstacle), abs(d.min()), rtol=0, atol=1e-12)
        # each point on its capsule's surface: its distance to the capsule's axis (sampled at 10⁵ points: within
        # ~1e-6 m of the exact) is the capsule's radius
        capsule_links = own.scene.primitive_links[spheres.center.shape[0] :]
        for point, link in ((closest.robot, "link1"), (closest.obstacle, "link3")):
            i = capsule_links.index(link)
            axis = capsules.a[i] + share * (capsules.b[i] - capsules.a[i])
            gap = np.linalg.norm(axis - point, axis=1).min()
            np.testing.assert_allclose(gap, own.scene.capsule_radius[i], rtol=0, atol=1e-6)


def test_a_start_in_self_collision_is_refused_before_the_search_exit_3(tmp_path: Path) -> None:
    path = _task(tmp_path, FOLD.replace("start = [0.0, 1.2, 2.35]", "start = [0.0, 1.9, 2.3]"))
    output = tmp_path / "out"
    for command in (["check", str(path)], ["solve", str(path), "-o", str(output), "-q"]):
        result = runner.invoke(app, command)
        assert result.exit_code == 3, result.output
        line = result.output.strip().splitlines()[-1]
        expected = f"error: infeasible: {path}: motion.start: self-collision: link 'link1' is in collision with "
        assert line.startswith(expected + "link 'link3' (signed distance -0.1"), line
    assert not output.exists()


def test_a_bad_srdf_is_one_line_naming_the_file_and_the_element_exit_1(tmp_path: Path) -> None:
    bad = tmp_path / "arm.srdf"
    bad.write_text("<robot>\n  <disable_collisions link1='link1'/>\n</robot>\n")
    output = tmp_path / "out"
    result = runner.invoke(app, ["solve", str(_task(tmp_path)), "--srdf", str(bad), "-o", str(output), "-q"])
    assert result.exit_code == 1
    lines = result.output.strip().splitlines()
    expected = f"error: {bad}: disable_collisions[0] @link2 (line 2): expected a link name, got None"
    assert lines == [expected]
    assert not output.exists()


def test_check_says_what_self_collision_checks(tmp_path: Path) -> None:
    result = runner.invoke(app, ["check", str(_task(tmp_path))])
    assert result.exit_code == 0, result.output
    assert "self-collision: 1 primitive pairs of 1 link pairs checked, margin 0.02 m" in result.output
    assert "closest pair at the start: link 'link1' to link 'link3', 0.047" in result.output
    off = runner.invoke(app, ["check", str(_task(tmp_path, FOLD.replace("self = true", "self = false")))])
    assert "self-collision: not checked ([collision] self = false)" in off.output


def test_the_srdf_and_the_scene_s_matrix_choose_the_panda_s_pairs(tmp_path: Path) -> None:
    # the Panda's MotionBenchMaker box problem with its SRDF: every link pair either leaves is left out
    names = ("box-request0001.yaml", "box-scene0001.yaml", "panda_spherized.urdf")
    request, scene, robot = (MOVEIT / name for name in names)
    # margin 0: the goal is a grasp, the hand within 1 mm of the can (as the cells' tasks have it)
    plain = with_task_overrides(moveit_task(request, robot, scene, MOVEIT / "panda.srdf"), collision={"margin": 0.0})
    problem = build_problem(plain, load_task_robot(plain))
    links = {frozenset(pair) for pair in problem.self_collision.pair_links}
    disabled = {frozenset(pair[:2]) for pair in plain.srdf.disabled}
    assert links and not links & disabled
    assert not links & {frozenset(pair) for pair in plain.scene.allowed}
    # panda_link0–panda_link5 is checked by both (neither the SRDF nor the matrix allows it)
    assert frozenset(("panda_link0", "panda_link5")) in links
    without = with_task_overrides(
        moveit_task(request, robot, scene), collision={"margin": 0.0}
    )  # no SRDF and [collision] self unset: not checked
    assert build_problem(without, load_task_robot(without)).self_collision is None
