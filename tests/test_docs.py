"""Every command the documentation shows is one that works: README.md and docs/*.md, their code blocks and inline code.

A `trajplan …` command is parsed by the command line itself (its options, their types and choices, its arguments;
not run: some take minutes); a `python <script> …` command's script exists and accepts every option it is given;
every file of the repository a command names exists. The README's Python example runs in tests/test_api.py.
"""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
import typer

from trajplan.cli.app import app

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
SHIPPED = ("tasks/", "robots/", "benchmarks/", "examples/", "docs/")  # paths of the repository, as a command names them


def _commands() -> list[tuple[str, str]]:
    """(document, command) for every concrete command line: no synopsis with placeholders such as DIR or [--x]."""
    found = []
    for doc in DOCS:
        text = doc.read_text(encoding="utf-8")
        blocks = re.findall(r"```[a-z]*\n(.*?)```", text, flags=re.DOTALL)
        lines = [line for block in blocks for line in block.replace("\\\n", " ").splitlines()]
        inline = re.findall(r"`([^`\n]+)`", re.sub(r"```.*?```", "", text, flags=re.DOTALL))
        for line in (*lines, *inline):
            line = line.split(" # ")[0].strip()
            for part in line.split(" && "):
                part = part.strip()
                # a command with its arguments (a bare `trajplan verify` in prose names the command, it runs nothing)
                if not re.match(r"(trajplan [a-z]+|python (benchmarks|docs|examples)/\S+) \S", part):
                    continue
                if re.search(r"\[|\b[A-Z]{2,}\b|…|\|", part):  # a synopsis: [--option], DIR, TASK.toml, a|b
                    continue
                found.append((doc.relative_to(ROOT).as_posix(), part))
    return sorted(set(found))


COMMANDS = _commands()


def test_the_docs_show_commands() -> None:
    # the README's first command, and at least one of each command the docs teach
    assert ("README.md", "trajplan solve tasks/thesis/ex1-ibm7535-alpha0.5.toml") in COMMANDS
    shown = {command.split()[1] for _, command in COMMANDS if command.startswith("trajplan ")}
    assert {"solve", "batch", "export"} <= shown, shown


def _starts_a_process(command: str) -> bool:
    """A script's command with options: checked against the script's --help, which runs in a subprocess."""
    words = shlex.split(command)
    return words[0] != "trajplan" and any(w.startswith("--") for w in words[2:])


@pytest.mark.parametrize(
    "doc, command",
    [pytest.param(d, c, id=c, marks=[pytest.mark.slow] if _starts_a_process(c) else []) for d, c in COMMANDS],
)
def test_a_documented_command_parses_and_names_files_that_exist(doc: str, command: str) -> None:
    words = shlex.split(command)
    for word in words:
        if word.startswith(SHIPPED):
            assert (ROOT / word).exists(), f"{doc}: `{command}` names {word}, which the repository lacks"
    if words[0] == "trajplan":
        group = typer.main.get_command(app)  # typer's own click (typer._click): reached through its objects
        sub = group.commands.get(words[1])
        assert sub is not None, f"{doc}: no command {words[1]!r}"
        try:
            sub.make_context(words[1], words[2:])
        except Exception as err:  # a usage error of the command line, whatever click's module is called
            pytest.fail(f"{doc}: `{command}`: {getattr(err, 'format_message', err.__str__)()}")
    else:
        script = ROOT / words[1]
        assert script.is_file(), f"{doc}: `{command}`: no script {words[1]}"
        options = {w.split("=")[0] for w in words[2:] if w.startswith("--")}
        if options:
            done = subprocess.run([sys.executable, str(script), "--help"], capture_output=True, text=True, cwd=ROOT)
            assert done.returncode == 0, done.stderr
            missing = [o for o in options if o not in done.stdout]
            assert not missing, f"{doc}: `{command}`: {words[1]} has no option {missing}"


def test_the_robots_page_lists_every_urdf_robots_ships() -> None:
    listed = set(re.findall(r"`(\w+\.urdf)`", (ROOT / "docs" / "robots.md").read_text(encoding="utf-8")))
    assert {path.name for path in (ROOT / "robots").glob("*.urdf")} <= listed


def test_the_docs_count_the_figures_solve_writes() -> None:
    from data.plots import synthetic_solution

    from trajplan.plots.figures import figures

    # the synthetic solution has no robot, so no arm view: the set is one more than it draws
    n_figures = len(figures(synthetic_solution(names=("j1",)))) + 1
    words = {9: "nine"}
    assert f"({words[n_figures]} of them" in (ROOT / "docs" / "batches.md").read_text(encoding="utf-8")
    assert f"the {words[n_figures]} plots" in (ROOT / "docs" / "performance.md").read_text(encoding="utf-8")
