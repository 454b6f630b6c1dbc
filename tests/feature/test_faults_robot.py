"""A URDF the reader cannot represent, through the commands: `trajplan check` reports it in one line on stderr (exit 1,
no traceback), in process and as the installed command. The cases, and `load_robot`'s own messages:
tests/unit/robot/test_urdf.py."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from data.urdfs import BASE_TASK, J2_AXIS, UNREPRESENTABLE, edited, write_urdf
from typer.testing import CliRunner

from trajplan.cli.app import app


@pytest.mark.parametrize(
    ("text", "place", "expected", "got"),
    [case[1:] for case in UNREPRESENTABLE],
    ids=[case[0] for case in UNREPRESENTABLE],
)
def test_check_reports_it_in_one_line(tmp_path: Path, text: str, place: str, expected: str, got: object) -> None:
    path = write_urdf(tmp_path, text)
    task = tmp_path / "task.toml"
    task.write_text(BASE_TASK)
    result = CliRunner().invoke(app, ["check", str(task)])
    assert result.exit_code == 1, result.output
    assert isinstance(result.exception, SystemExit)  # typer's exit, not an escaped exception
    assert result.stderr == f"error: {path}: {place}: expected {expected}, got {got!r}\n"
    assert result.stdout == ""


@pytest.mark.slow  # a subprocess (~1 s)
def test_installed_check_prints_one_line_and_no_traceback(tmp_path: Path) -> None:
    path = write_urdf(tmp_path, edited(J2_AXIS, '<axis xyz="0 1"/>\n    <limit lower="-2"'))
    task = tmp_path / "task.toml"
    task.write_text(BASE_TASK)
    run = subprocess.run([sys.executable, "-m", "trajplan", "check", str(task)], capture_output=True, text=True)
    assert run.returncode == 1
    assert run.stderr == f"error: {path}: joint 'j2' <axis xyz>: expected 3 finite numbers, got '0 1'\n"
    assert run.stdout == ""
