"""Messages that say which (README, Bad input): every refusal names the file that holds the field, the field, and
what was expected; the command line's usage errors exit 2."""

from __future__ import annotations

from pathlib import Path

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


def test_checks_mesh_only_refusal_names_every_such_link(tmp_path: Path) -> None:
    from data import panda_task

    path = panda_task(tmp_path, '[[obstacle]]\nshape = "sphere"\ncenter = [2.0, 0.0, 0.0]\nradius = 0.1\n')
    done = runner.invoke(app, ["check", str(path)])
    assert done.exit_code == 1 and str(path) in done.output
    for i in range(1, 8):  # the Panda's URDF has meshes only, on every moving link
        assert f"'panda_link{i}' (only meshes)" in done.output
