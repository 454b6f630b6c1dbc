"""`trajplan <command> --help`: flags read as flags, and every option says its unit and default."""

from __future__ import annotations

import re

import pytest
import typer.main
from typer.testing import CliRunner

from trajplan import terms
from trajplan.cli.app import app
from trajplan.problem import spec as task

runner = CliRunner()
COMMANDS = ("solve", "check", "plot", "verify", "batch")
FLAGS = {"solve": ("--quiet",), "batch": ("--quiet", "--resume", "--ship")}


def _help(command: str) -> str:
    result = runner.invoke(app, [command, "--help"], terminal_width=200)
    assert result.exit_code == 0, result.output
    return result.output


@pytest.mark.parametrize("command", FLAGS)
def test_flags_take_no_value(command: str) -> None:
    lines = _help(command).splitlines()
    for flag in FLAGS[command]:
        (line,) = [line for line in lines if re.search(rf"{flag}\b", line)]
        names = re.split(r"\s{2,}", line.strip())[0]
        # "-q, --quiet      No progress bar…": no "<bool>", "BOOLEAN" or "[true|false]" after the names
        assert not re.search(r"<|BOOLEAN|true\|false", names, flags=re.IGNORECASE), line
    command_object = typer.main.get_command(app).commands[command]  # type: ignore[attr-defined]
    flags = {opt: param for param in command_object.params if param.param_type_name == "option" for opt in param.opts}
    for flag in FLAGS[command]:
        assert flags[flag].is_flag


def _option_entries(text: str) -> dict[str, str]:
    """The entries of a help text's Options section, keyed by their first name, continuation lines joined."""
    section = text.split("Options:\n", 1)[1]
    entries: dict[str, str] = {}
    for line in section.splitlines():
        if re.match(r"  -", line):  # a new entry starts at two spaces; its wrapped help is indented deeper
            key = re.split(r"[ ,]", line.strip())[0]
            entries[key] = line.strip()
        elif line.startswith("   ") and entries:
            entries[key] += " " + line.strip()
    return entries


@pytest.mark.parametrize("command", COMMANDS)
def test_every_option_says_its_default(command: str) -> None:
    entries = _option_entries(_help(command))
    entries.pop("--help")
    command_object = typer.main.get_command(app).commands[command]  # type: ignore[attr-defined]
    assert len(entries) == sum(param.param_type_name == "option" for param in command_object.params)  # all read
    for name, entry in entries.items():
        assert "default" in entry, f"{command} {name}: {entry}"


def test_the_defaults_named_in_the_help_are_the_library_s() -> None:
    # cli.py spells them out to keep `--help` fast: they must be those of trajplan.task and trajplan.plotting
    solve = " ".join(_help("solve").split())
    for key, value in (
        ("seed", task.DEFAULT_SEED),
        ("knots", task.DEFAULT_KNOTS),
        ("crossover", task.DEFAULT_CROSSOVER),
        ("mutation", task.DEFAULT_MUTATION),
    ):
        assert f"optimizer.{key}, {value})" in solve
    assert f"optimizer.population, {task.REFINED_POPULATION}; {task.DEFAULT_POPULATION} with --no-refine" in solve
    assert f"optimizer.generations, {task.REFINED_GENERATIONS}; {task.DEFAULT_GENERATIONS} with --no-" in solve
    assert f"[default: {terms.DEFAULT_DPI}" in solve and f"[default: {terms.DEFAULT_DPI}" in _help("plot")
