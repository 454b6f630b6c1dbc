"""Via points and obstacles, end to end (README §Via points and obstacles): a planar 2R arm in the horizontal plane.

The straight joint-space path of the task crosses a sphere; the result must keep the margin on the dense grid,
re-checked here on a grid of its own (20,001 samples of the exact splines, `Solution.sample`), and the same task
without the obstacle must be faster. Via points must be passed within their tolerance at the reported times.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from trajplan import save, solve
from trajplan.cli.app import app
from trajplan.errors import InfeasibleTaskError, TaskError
from trajplan.io.result import read_solution
from trajplan.io.toml_task import load_task
from trajplan.plan.verify import verify_solution
from trajplan.problem.bind import build_problem
from trajplan.robot.collision import scene_distances
from trajplan.robot.urdf import load_robot

DATA = Path(__file__).resolve().parent.parent / "data"
ARM = DATA / "planar2r.urdf"
FAST = "[optimizer]\nseed = 1\nrefine_knots = 17\n"
SPHERE = """
[[obstacle]]
shape = "sphere"
center = [0.45, 0.55, 0.0]
radius = 0.1
"""


def _task(tmp_path: Path, body: str, name: str = "r2") -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(f'name = "{name}"\nrobot = "{ARM}"\n[motion]\nstart = [0.0, 0.3]\ngoal = [2.0, 0.3]\n{body}')
    return path


def test_the_straight_path_crosses_the_sphere(tmp_path: Path) -> None:
    # The test below is meaningful only if the obstacle is in the way.
    task = load_task(_task(tmp_path, SPHERE + FAST))
    problem = build_problem(task, load_robot(task.robot_path))
    q = np.linspace(problem.start, problem.goal, 2001)
    assert scene_distances(problem.robot, problem.scene, q).min() < -0.1  # m: it goes right through


@pytest.mark.slow  # two solves, one among obstacles: ~3 s, 11 s on a busy machine
def test_an_obstacle_on_the_path_is_avoided_with_its_margin_and_costs_time(tmp_path: Path) -> None:
    free = solve(_task(tmp_path, FAST, "free"))
    blocked = solve(_task(tmp_path, SPHERE + FAST, "blocked"))
    assert blocked.J > free.J * 1.01  # the detour costs time (α = 1: J = T)
    problem = blocked.problem
    t = np.linspace(0.0, blocked.T, 20001)
    d = scene_distances(problem.robot, problem.scene, blocked.sample(t).q).min()
    # The solver keeps the margin (0.01 m) at its dense grid's samples; between them, on a 20x finer grid, a
    # distance can dip by ~d'' h²/8 ≈ 1e-7 m, far below CLEARANCE_PAD (1e-4 m) the refinement keeps.
    assert d >= problem.scene.margin
    assert blocked.clearance.distance >= problem.scene.margin
    assert blocked.clearance.distance == pytest.approx(d, abs=1e-5)  # the reported closest approach is the true one
    assert verify_solution(blocked).ok


@pytest.mark.slow  # a solve saved with its plots (~2.5 s)
def test_via_points_are_passed_within_their_tolerance_at_the_reported_times(tmp_path: Path) -> None:
    body = (
        """
[[motion.via]]
q = [0.6, 1.2]
[[motion.via]]
q = [1.5, "60*deg"]
tolerance = [0.05, 0.02]
"""
        + FAST
    )
    solution = solve(_task(tmp_path, body))
    times = solution.via_times
    assert times.shape == (2,) and 0 < times[0] < times[1] < solution.T
    at = solution.sample(times).q
    np.testing.assert_allclose(at[0], [0.6, 1.2], rtol=0, atol=1e-9)  # exact: met to rounding
    assert np.all(np.abs(at[1] - [1.5, np.pi / 3]) <= np.array([0.05, 0.02]) + 1e-9)
    assert verify_solution(solution).ok
    # and the file says the same
    folder = save(solution, tmp_path / "out")
    stored = read_solution(folder / "trajectory.h5")
    np.testing.assert_array_equal(stored.via_xi, solution.via_xi)


def test_a_via_point_outside_the_position_limits_is_refused_naming_it(tmp_path: Path) -> None:
    path = _task(tmp_path, "[[motion.via]]\nq = [0.5, 3.0]\n")  # j2's upper limit is 2.6
    result = CliRunner().invoke(app, ["check", str(path)])
    assert result.exit_code == 1
    assert "motion.via[0].q[1]" in result.output and "j2" in result.output


def test_a_via_point_the_arm_cannot_hold_is_infeasible_naming_it(tmp_path: Path) -> None:
    # In a vertical plane (gravity along -y) the arm cannot hold itself stretched out within 1 N·m; a slow
    # acceleration limit keeps it from falling through the via point either.
    body = (
        "[[motion.via]]\nq = [0.0, 0.0]\n[limits]\neffort = 1.0\nacceleration = 0.5\n"
        "[optimizer]\npopulation = 10\ngenerations = 5\nrefine = false\n"
    )
    path = _task(tmp_path, body)
    path.write_text(
        path.read_text()
        .replace("robot = ", "gravity = [0.0, -9.81, 0.0]\nrobot = ")
        .replace("start = [0.0, 0.3]\ngoal = [2.0, 0.3]", 'start = ["-90*deg", 0.0]\ngoal = ["-90*deg", 0.05]')
    )
    with pytest.raises(InfeasibleTaskError, match=r"motion\.via\[0\]"):
        solve(path)


def test_an_obstacle_containing_the_start_is_infeasible_before_the_search(tmp_path: Path) -> None:
    body = '[[obstacle]]\nshape = "box"\ncenter = [0.3, 0.0, 0.0]\nsize = [0.2, 0.2, 0.2]\n'
    path = _task(tmp_path, body)
    result = CliRunner().invoke(app, ["solve", str(path), "--output", str(tmp_path / "out")])
    assert result.exit_code == 3
    assert "motion.start" in result.output and "link 'l1'" in result.output and "obstacle[0] (box)" in result.output
    assert not (tmp_path / "out").exists()


def test_a_moving_link_without_geometry_is_refused_when_there_are_obstacles(tmp_path: Path) -> None:
    urdf = tmp_path / "bare.urdf"
    text = ARM.read_text()
    start = text.index("<collision>", text.index('<link name="l2">'))
    end = text.index("</collision>", start) + len("</collision>")
    urdf.write_text(text[:start] + text[end:])
    path = tmp_path / "bare.toml"
    path.write_text(f'robot = "{urdf}"\n[motion]\nstart = [0, 0]\ngoal = [-1, 0]\n{SPHERE}')
    with pytest.raises(TaskError, match=r"bare\.toml: collision\.link: .*'l2' \(no <collision>\)"):
        build_problem(load_task(path), load_robot(urdf))
    # spheres given in the task stand for it
    path.write_text(path.read_text() + '[[collision.link]]\nname = "l2"\nspheres = [[0.2, 0, 0, 0.05]]\n')
    problem = build_problem(load_task(path), load_robot(urdf))
    assert dict(problem.link_geometry)["l2"] == "task: 1 sphere(s)"
    assert dict(problem.link_geometry)["l1"] == "URDF: 1 capsule"


def test_check_lists_each_links_geometry_and_the_obstacles(tmp_path: Path) -> None:
    path = _task(tmp_path, SPHERE + "[collision]\nmargin = 0.03\n[[motion.via]]\nq = [1.6, 0.3]\n")
    result = CliRunner().invoke(app, ["check", str(path)])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert "obstacles: obstacle[0] (sphere); margin 0.03 m" in lines
    assert "  link base: fixed to the base: not checked" in lines
    assert "  link l1: URDF: 1 capsule" in lines and "  link l2: URDF: 1 capsule" in lines
    assert "via points: 1, passed in order at times the optimiser chooses" in lines


def test_an_exact_via_point_inside_an_obstacle_is_infeasible_before_the_search(tmp_path: Path) -> None:
    path = _task(tmp_path, SPHERE + "[[motion.via]]\nq = [1.0, 0.3]\n")  # l2 passes through the sphere there
    result = CliRunner().invoke(app, ["check", str(path)])
    assert result.exit_code == 3
    assert "motion.via[0]: link 'l2' is inside obstacle[0] (sphere)" in result.output
