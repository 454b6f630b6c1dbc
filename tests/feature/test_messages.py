"""Messages that say which (README, Bad input): every refusal names the file that holds the field, the field, and
what was expected; the command line's usage errors exit 2."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import trajplan
from trajplan.cli import app

ROOT = Path(__file__).resolve().parents[2]
IBM = ROOT / "robots" / "ibm7535.urdf"
runner = CliRunner()


def _task(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "task.toml"
    path.write_text(f'name = "m"\nrobot = "{IBM}"\n[motion]\nstart = [0.0, 0.689]\ngoal = [0.433, -0.689]\n{body}')
    return path


def test_a_tip_link_the_urdf_lacks_is_the_tasks_field(tmp_path: Path) -> None:
    path = _task(tmp_path, "").read_text().replace("[motion]", 'tip_link = "hand"\n[motion]')
    (tmp_path / "task.toml").write_text(path)
    with pytest.raises(trajplan.TaskError, match=r"task\.toml: tip_link: expected a link of the URDF .* in ibm7535"):
        trajplan.check(tmp_path / "task.toml")


def test_a_missing_urdf_shows_the_path_it_resolved_to(tmp_path: Path) -> None:
    path = tmp_path / "task.toml"
    path.write_text('robot = "../robots/nope.urdf"\n[motion]\nstart = [0.0]\ngoal = [1.0]\n')
    resolved = (tmp_path / "../robots/nope.urdf").resolve()
    with pytest.raises(trajplan.TaskError, match="resolved to") as caught:
        trajplan.load_task(path)
    assert str(caught.value).startswith(f"{path}: robot: expected an existing URDF file")
    assert str(resolved) in str(caught.value)


def test_a_gravity_overload_names_the_task_file_and_the_end(tmp_path: Path) -> None:
    # in a vertical plane, the IBM 7535 cannot even hold its start (joint 1 needs 108 N·m against 25)
    text = _task(tmp_path, "").read_text().replace("[motion]", "gravity = [0.0, -9.81, 0.0]\n[motion]")
    (tmp_path / "task.toml").write_text(text)
    with pytest.raises(trajplan.InfeasibleTaskError, match=r"task\.toml: motion\.start: gravity torque of joint"):
        trajplan.check(tmp_path / "task.toml")


def test_solve_without_plots_writes_the_trajectory_alone(tmp_path: Path) -> None:
    path = _task(tmp_path, "[optimizer]\npopulation = 8\ngenerations = 2\nsamples = 21\nrefine = false\n")
    out = tmp_path / "out"
    done = runner.invoke(app, ["solve", str(path), "-o", str(out), "--no-plots", "-q"])
    assert done.exit_code == 0, done.output
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json", "trajectory.h5"]
    assert trajplan.verify(trajplan.read_result(out / "trajectory.h5")).ok


def test_check_says_how_long_the_plots_will_take(tmp_path: Path) -> None:
    done = runner.invoke(app, ["check", str(_task(tmp_path, ""))])
    assert done.exit_code == 0, done.output
    # 2 joints: 20 panels at SECONDS_PER_PANEL each (benchmarks/bench_plots.py)
    assert "plots: about 1 s of CPU to draw the figures (solve --no-plots skips them)" in done.output


def test_a_start_inside_an_obstacle_names_the_task_file(tmp_path: Path) -> None:
    # a sphere of 2 m about the IBM's base holds its whole start pose (link 2's sphere given in the task)
    body = (
        '[[collision.link]]\nname = "link2"\nspheres = [[0.125, 0.0, 0.0, 0.05]]\n'
        '[[obstacle]]\nshape = "sphere"\ncenter = [0.0, 0.0, 0.0]\nradius = 2.0\n'
    )
    with pytest.raises(trajplan.InfeasibleTaskError, match=r"task\.toml: motion\.start: link '\w+' is inside"):
        trajplan.check(_task(tmp_path, body))


def test_check_lists_the_spheres_fitted_to_every_mesh_only_link(tmp_path: Path, monkeypatch) -> None:
    from data import panda_task

    monkeypatch.setenv("TRAJPLAN_CACHE", str(tmp_path / "cache"))  # not the user's cache
    path = panda_task(tmp_path, '[[obstacle]]\nshape = "sphere"\ncenter = [2.0, 0.0, 0.0]\nradius = 0.1\n')
    done = runner.invoke(app, ["check", str(path)])
    assert done.exit_code == 0, done.output
    for name in ("link1", "link2", "link3", "link4", "link5", "link6", "link7", "hand"):  # the Panda's mesh links
        link = "panda_hand" if name == "hand" else f"panda_{name}"
        assert f"  link {link}: mesh: 12 spheres fitted to {name}.stl (largest overshoot " in done.output
    # the fits, printed as [[collision.link]] tables: a task that pastes them binds the same spheres (rounded up)
    pasted = "\n".join(
        line for line in done.output.splitlines() if line.startswith(("[[collision.link]]", "name = ", "spheres = "))
    )
    problem = trajplan.check(panda_task(tmp_path, pasted + "\n" + OBSTACLE_FAR, "pasted.toml")).problem
    fitted = trajplan.check(path).problem.scene
    # printed to 6 decimals: 0.5 µm per axis in the link's frame, up to √3 · 0.5 µm per axis once rotated
    np.testing.assert_allclose(problem.scene.sphere_center, fitted.sphere_center, rtol=0, atol=9e-7)
    assert np.all(problem.scene.sphere_radius >= fitted.sphere_radius)


OBSTACLE_FAR = '[[obstacle]]\nshape = "sphere"\ncenter = [2.0, 0.0, 0.0]\nradius = 0.1\n'


def test_infeasibility_names_the_limits_the_closest_profile_breaks_and_by_how_much(tmp_path: Path) -> None:
    # a 2R arm lifted from hanging to upright through the horizontal: gravity there needs 13 N·m of joint 1 even
    # folded, against 3 N·m; no T helps, and the message says which limits and by how much
    planar2r = Path(__file__).resolve().parents[1] / "data" / "planar2r.urdf"
    task = tmp_path / "lift.toml"
    task.write_text(
        f'name = "lift"\nrobot = "{planar2r.as_posix()}"\ngravity = [0, -9.81, 0]\n'
        '[motion]\nstart = ["-90*deg", 0]\ngoal = ["90*deg", 0]\n'
        "[limits]\nacceleration = 10\njerk = 100\neffort = [3, 2]\n"
    )
    result = runner.invoke(app, ["solve", str(task), "--output", str(tmp_path / "out"), "--quiet"])
    assert result.exit_code == 3, result.output
    line = " ".join(result.output.split())
    assert "the effort of joint 'j1' at" in line and "% of its limit" in line, line
    used = float(line.split("the effort of joint 'j1' at ")[1].split(" %")[0])
    assert used > 100  # over its limit, as the message claims
    assert "slower does not help the torques" in line
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_infeasibility_behind_walls_names_the_link_the_obstacle_and_the_planner(tmp_path: Path) -> None:
    # ~20 s: the pick-and-place with two walls that leave no way from pick to place
    text = (ROOT / "tasks" / "examples" / "planar3r-pick-place.toml").read_text()
    robot = (ROOT / "robots" / "planar3r.urdf").as_posix()
    text = text.replace('robot = "../../robots/planar3r.urdf"', f'robot = "{robot}"')
    walls = "".join(
        f'[[obstacle]]\nshape = "box"\ncenter = [{c}, {c}, 0.0]\nsize = [1.6, 0.05, 0.5]\nrpy = [0, 0, 0.785398]\n\n'
        for c in (0.9, -0.9)
    )
    text = text[: text.index("[[obstacle]]")] + walls + text[text.index("[collision]") :]
    task = tmp_path / "walled.toml"
    task.write_text(text)
    result = runner.invoke(app, ["solve", str(task), "--output", str(tmp_path / "out"), "--quiet"])
    assert result.exit_code == 3, result.output
    line = " ".join(result.output.split())
    assert "link 'link" in line and "mm inside the margin of obstacle[" in line, line
    assert "no collision-free way around the obstacles was found" in line
