"""`trajplan check` and `trajplan solve` on MoveIt's files alone (--request, --scene, --robot; no task file), and each
bad MoveIt file refused in one line naming the file and its YAML path, exit 1, nothing written."""

from __future__ import annotations

from pathlib import Path

import pytest
from data import DATA
from typer.testing import CliRunner

from trajplan.cli.app import app

MOVEIT = DATA / "moveit"
PANDA = MOVEIT / "panda_spherized.urdf"
SHELF = ["--request", str(MOVEIT / "bookshelf-small-request0001.yaml"), "--scene"]
SHELF += [str(MOVEIT / "bookshelf-small-scene0001.yaml"), "--robot", str(PANDA)]

runner = CliRunner()


def test_check_reads_a_moveit_problem_without_a_task_file() -> None:
    result = runner.invoke(app, ["check", *SHELF])
    assert result.exit_code == 0, result.output
    assert "task 'bookshelf-small-request0001'" in result.output
    assert "request: joints not in the chain, ignored: panda_finger_joint1, panda_finger_joint2" in result.output
    obstacles = next(line for line in result.output.splitlines() if line.startswith("obstacles: "))
    assert "bookshelf-small-scene0001.yaml:shelf_bottom (box)" in obstacles
    assert obstacles.count("(cylinder)") == 3 and "capsule" not in obstacles


@pytest.mark.parametrize(
    "name, old, new, field",
    [
        ("box-scene0001.yaml", "dimensions: [0.14, 0.03]", "dimensions: [0.14]",
         "world.collision_objects[0].primitives[0].dimensions"),
        ("box-scene0001.yaml", "type: cylinder", "type: 9", "world.collision_objects[0].primitives[0].type"),
        ("bookshelf-small-request0001.yaml", "joint_name: panda_joint3", "joint_name: panda_jont3",
         "goal_constraints[0].joint_constraints[2].joint_name"),
    ],
)  # fmt: skip
def test_a_bad_moveit_file_is_one_line_exit_1_and_nothing_written(
    tmp_path: Path, name: str, old: str, new: str, field: str
) -> None:
    bad = tmp_path / name
    bad.write_text((MOVEIT / name).read_text().replace(old, new, 1))
    scene = bad if "scene" in name else MOVEIT / "box-scene0001.yaml"
    request = bad if "request" in name else MOVEIT / "box-request0001.yaml"
    output = tmp_path / "out"
    args = ["--request", str(request), "--scene", str(scene), "--robot", str(PANDA), "--margin", "0"]
    result = runner.invoke(app, ["solve", *args, "-o", str(output), "--quiet"])
    assert result.exit_code == 1
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {bad}: {field}: expected "), result.output
    assert not output.exists()


@pytest.mark.slow
def test_solve_plans_a_bookshelf_problem_from_moveit_s_files(tmp_path: Path) -> None:
    # solved from copies of MoveIt's files, which are then removed: the result stores their bytes and verifies alone
    copies = tmp_path / "moveit"
    copies.mkdir()
    shelf = []
    for arg in SHELF:
        if arg.startswith("--"):
            shelf.append(arg)
        else:
            (copies / Path(arg).name).write_bytes(Path(arg).read_bytes())
            shelf.append(str(copies / Path(arg).name))
    output = tmp_path / "out"
    result = runner.invoke(app, ["solve", *shelf, "-o", str(output), "--no-plots", "--quiet", "--generations", "10"])
    assert result.exit_code == 0, result.output
    for copy in copies.iterdir():
        copy.unlink()
    verified = runner.invoke(app, ["verify", str(output / "trajectory.h5")])
    assert verified.exit_code == 0, verified.output
