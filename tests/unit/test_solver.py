"""The solver's process-level setting: glibc's allocator keeps freed arrays for reuse (README, Performance)."""

from __future__ import annotations

import platform
import sys
from pathlib import Path

import pytest

from trajplan import solver
from trajplan.robot import load_robot
from trajplan.task import load_task, with_overrides

TASK = Path(__file__).resolve().parents[2] / "tasks" / "thesis" / "ex1-ibm7535-alpha0.5.toml"


def test_allocator_is_set_exactly_on_glibc() -> None:
    on_glibc = sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc"
    assert solver.reuse_freed_memory() is on_glibc


def test_every_solve_sets_the_allocator(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []
    monkeypatch.setattr(solver, "reuse_freed_memory", lambda: calls.append(1) or True)
    task = with_overrides(load_task(TASK), population=8, generations=2, samples=21)
    solver.solve_task(task, load_robot(task.robot_path))
    assert calls == [1]
