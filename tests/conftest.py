"""Paths to the project's robots, tasks and test data; no global state but the session's own mesh cache."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session", autouse=True)
def _mesh_cache(tmp_path_factory: pytest.TempPathFactory):
    """The fitted spheres' cache (`trajplan.robot.meshes`) in a folder of the session's own: the suite neither reads a
    user's cache nor writes into it, and each mesh is fitted once per session. Subprocesses inherit it."""
    import os

    saved = os.environ.get("TRAJPLAN_CACHE")
    os.environ["TRAJPLAN_CACHE"] = str(tmp_path_factory.mktemp("mesh-cache"))
    yield
    if saved is None:
        del os.environ["TRAJPLAN_CACHE"]
    else:
        os.environ["TRAJPLAN_CACHE"] = saved


@pytest.fixture
def robots_dir() -> Path:
    return ROOT / "robots"


@pytest.fixture
def tasks_dir() -> Path:
    return ROOT / "tasks"


@pytest.fixture
def data_dir() -> Path:
    return Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="session")
def solution(tmp_path_factory: pytest.TempPathFactory):
    """One small refined solve (tests/data/ibm-small.toml, 3 generations), shared by the modules that only read it.

    A module that needs another solve defines its own ``solution`` fixture, which takes precedence.
    """
    from data import task_text

    from trajplan.io.toml_task import parse_task
    from trajplan.plan.solve import solve_task
    from trajplan.robot.urdf import load_robot

    folder = tmp_path_factory.mktemp("task")
    text = task_text("ibm-small.toml").replace("generations = 15", "generations = 3")
    task = parse_task(text, folder / "task.toml")
    return solve_task(task, load_robot(task.robot_path, task.tip_link))
