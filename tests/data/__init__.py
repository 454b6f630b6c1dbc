"""Data made for the tests: TOML tasks, URDFs, golden values, the closed-form arm of `data.arm2r`, the URDF texts
and published arms of `data.urdfs`, and the hand-built solution and figure-text checks of `data.plots`.

Test modules import this package as ``data`` (pytest puts ``tests/`` on ``sys.path`` for its conftest.py).
"""

from __future__ import annotations

import os
import re
import threading
from pathlib import Path

DATA = Path(__file__).resolve().parent


def task_text(name: str) -> str:
    """The text of the task file ``tests/data/<name>`` with its robot path made absolute.

    Tests write the text into a temporary folder, where the file's own relative robot path would not resolve.
    """
    text = (DATA / name).read_text(encoding="utf-8")

    def absolute(match: re.Match[str]) -> str:
        return f'robot = "{(DATA / match.group(1)).resolve()}"'

    return re.sub(r'^robot = "([^"]+)"', absolute, text, count=1, flags=re.MULTILINE)


def panda_task(tmp_path: Path, body: str, name: str = "task.toml") -> Path:
    """A task for example-robot-data's Panda (a test dependency) from one start to one goal, with ``body`` after
    its [motion] table, written into ``tmp_path``."""
    from importlib.metadata import distribution

    robots = Path(str(distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data/robots")))
    panda = robots / "panda_description" / "urdf" / "panda.urdf"
    start, goal = "[0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.5]", "[1.0, 0.3, 0.4, -1.2, 0.5, 2.2, -0.5]"
    path = tmp_path / name
    path.write_text(f'name = "t"\nrobot = "{panda.as_posix()}"\n[motion]\nstart = {start}\ngoal = {goal}\n{body}')
    return path


def bound_problem(path: Path):  # -> trajplan.problem.bind.Problem
    """The task file at ``path`` read and bound to its robot, as a solve binds it."""
    from trajplan.io.toml_task import load_task
    from trajplan.problem.bind import build_problem
    from trajplan.robot.urdf import load_robot

    task = load_task(path)
    return build_problem(task, load_robot(task.robot_path, task.tip_link))


def one_joint_problem(
    tmp_path: Path,
    limits: str,
    alpha: float = 1.0,
    beta: float = 1.0,
    robot: Path | None = None,
    ends: str = "velocity",
):  # -> trajplan.problem.bind.Problem
    """A rest-to-rest task of one joint (``one_joint.urdf``: τ = 0.5 q̈, no gravity), 0 → 1.2 rad, bound."""
    robot = DATA / "one_joint.urdf" if robot is None else robot
    (tmp_path / "task.toml").write_text(
        f'name = "t"\nrobot = "{robot.as_posix()}"\n[motion]\nstart = [0.0]\ngoal = [1.2]\nends = "{ends}"\n'
        f"[limits]\n{limits}\n[objective]\nalpha = {alpha}\nbeta = {beta}\n"
    )
    return bound_problem(tmp_path / "task.toml")


def with_own_robot(tmp_path: Path, name: str = "ibm-small.toml") -> tuple[Path, Path]:
    """The task ``tests/data/<name>`` written into ``tmp_path`` with its own copy of its URDF there, for tests that
    change or remove the robot file after a solve; returns (task file, URDF copy)."""
    text = task_text(name)
    original = Path(re.search(r'^robot = "([^"]+)"', text, re.MULTILINE).group(1))
    urdf = tmp_path / original.name
    urdf.write_bytes(original.read_bytes())
    task = tmp_path / "t.toml"
    task.write_text(text.replace(str(original), str(urdf), 1))
    return task, urdf


def unblock_later(fifo: Path, seconds: float = 20.0) -> threading.Timer:
    """Open the named pipe ``fifo`` for writing after ``seconds``, so that a reader wrongly blocked on it fails its
    test instead of hanging the suite; cancel the returned timer when the test is done."""

    def release() -> None:
        if fifo.exists():
            os.close(os.open(fifo, os.O_RDWR))  # a writer comes and goes: a blocked open returns, a read sees EOF

    timer = threading.Timer(seconds, release)
    timer.daemon = True
    timer.start()
    return timer


QUICK = ["--no-refine", "--population", "8", "--generations", "2", "--quiet", "--no-plots"]  # the search, briefly


def quick_result(folder: Path) -> Path:
    """The result folder ``folder/res`` of ``ibm-small.toml`` solved by a brief search alone (a composite profile of
    5 knots, 301 samples of 2 joints), through the command line."""
    from typer.testing import CliRunner

    from trajplan.cli.app import app

    (folder / "t.toml").write_text(task_text("ibm-small.toml"))
    done = CliRunner().invoke(app, ["solve", str(folder / "t.toml"), "-o", str(folder / "res"), *QUICK])
    assert done.exit_code == 0, done.output
    return folder / "res"
