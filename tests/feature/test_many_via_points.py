"""64 via points 0.01 rad wide on a wavy line: `solve` must write only what its own `verify` accepts (issue: it
exited 0 with four via points passed 1.2e-8 beyond their tolerance, the last correction of an overdetermined fit)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from trajplan.cli.app import app

ROBOT = Path(__file__).resolve().parents[2] / "robots" / "planar3r.urdf"


@pytest.mark.slow
def test_a_solve_with_64_via_points_passes_its_own_verify(tmp_path: Path) -> None:
    # ~1 min here
    start, goal = np.array([0.0, -np.pi / 3, -np.pi / 10]), np.array([np.pi, 0.0, 0.0])
    f = np.arange(1, 65)[:, None] / 65
    via = start + f * (goal - start) + np.array([0.05, -0.05, 0.05]) * np.sin(6 * np.pi * f)
    lines = [
        f'name = "via64"\nrobot = "{ROBOT.as_posix()}"\n[motion]\nstart = {start.tolist()}\ngoal = {goal.tolist()}'
    ]
    lines += [f"[[motion.via]]\nq = {q.tolist()}\ntolerance = 0.01" for q in via]
    task = tmp_path / "via64.toml"
    task.write_text("\n".join(lines) + "\n[limits]\nacceleration = 8\njerk = [10, 15, 20]\n[objective]\nalpha = 1\n")
    runner = CliRunner()
    solved = runner.invoke(app, ["solve", str(task), "--output", str(tmp_path / "out"), "--no-plots", "--quiet"])
    assert solved.exit_code == 0, solved.output
    verified = runner.invoke(app, ["verify", str(tmp_path / "out" / "trajectory.h5")])
    assert verified.exit_code == 0, verified.output
