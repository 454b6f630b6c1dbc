"""The public Python API: its names, a light import without side effects, the README's example and examples/."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import trajplan

ROOT = Path(__file__).resolve().parent.parent
HEAVY = ("yourdfpy", "trimesh", "scipy", "matplotlib", "h5py", "distributed", "dask")


def _modules_after(code: str) -> set[str]:
    """The top-level modules loaded by ``code`` in a fresh interpreter."""
    script = f"{code}\nimport sys\nprint(' '.join(sorted({{m.split('.')[0] for m in sys.modules}})))"
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return set(done.stdout.split())


def test_every_public_name_resolves() -> None:
    for name in trajplan.__all__:
        assert hasattr(trajplan, name), name
    from trajplan import InfeasibleTaskError, Solution, TrajplanError, inverse_dynamics, load_robot, load_task, solve

    assert issubclass(InfeasibleTaskError, TrajplanError) and callable(solve)
    assert Solution.__module__ == "trajplan.plan.solution" and load_task.__module__ == "trajplan"
    assert callable(load_robot) and callable(inverse_dynamics)
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        _ = trajplan.nope


@pytest.mark.slow  # a subprocess that imports and solves (~4 s)
def test_import_is_light_and_has_no_side_effects() -> None:
    assert not _modules_after("import trajplan") & {*HEAVY, "numpy"}
    # The command line's module, for --help and --version: none of the heavy libraries either.
    assert not _modules_after("import trajplan.cli") & set(HEAVY)
    assert not _modules_after("import trajplan.io.result, trajplan.plots.figures, trajplan.plan.solution") & {
        "matplotlib"
    }
    # Drawing needs matplotlib, but chooses no backend and creates no pyplot state. (The raw rcParams value:
    # matplotlib.get_backend() would itself import pyplot to resolve it.)
    task = ROOT / "tasks" / "thesis" / "ex1-ibm7535-alpha0.5.toml"
    code = (
        "import sys, tempfile, matplotlib, trajplan\n"
        "before = dict.__getitem__(matplotlib.rcParams, 'backend')\n"
        f"solution = trajplan.solve({str(task)!r}, population=8, generations=2, samples=21, refine_knots=9)\n"
        "trajplan.save(solution, tempfile.mkdtemp())\n"
        "assert dict.__getitem__(matplotlib.rcParams, 'backend') == before\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'"
    )
    assert "matplotlib" in _modules_after(code)


def test_solve_takes_a_path_and_the_command_lines_overrides(tmp_path: Path) -> None:
    task = ROOT / "tasks" / "thesis" / "ex1-ibm7535-alpha0.5.toml"
    solution = trajplan.solve(str(task), population=12, generations=3, samples=21, seed=4)
    assert solution.settings.population == 12 and solution.settings.seed == 4 and solution.settings.samples == 21
    assert solution.T > 0 and solution.J > 0 and solution.trajectory.t[-1] == solution.T
    run = solution.sample(solution.T / 2)  # a scalar time: shapes () and (n_dof,)
    assert run.t.shape == () and run.q.shape == (2,)
    with pytest.raises(trajplan.TaskError, match=r"optimizer\.population: expected"):
        trajplan.solve(task, population=1)  # the same rule as --population and the file
    with pytest.raises(TypeError, match="colour"):
        trajplan.solve(task, colour=3)


def _readme_python_block() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("\n## From Python\n", 1)[1].split("\n## ", 1)[0]
    (block,) = re.findall(r"```python\n(.*?)```", section, flags=re.DOTALL)
    return block


@pytest.mark.slow  # the README's solve, saved with its plots (~3 s)
def test_the_readme_example_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Run where a user of the repository would, but writing into a temporary folder: tasks/ and robots/ linked in.
    for name in ("tasks", "robots"):
        (tmp_path / name).symlink_to(ROOT / name)
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {}
    exec(compile(_readme_python_block(), "README.md (From Python)", "exec"), namespace)  # noqa: S102
    assert (tmp_path / "ex1" / "trajectory.h5").is_file() and (tmp_path / "ex1" / "summary.png").is_file()
    solution = namespace["solution"]
    assert isinstance(solution, trajplan.Solution)
    np.testing.assert_array_equal(trajplan.read_solution(tmp_path / "ex1" / "trajectory.h5").trajectory.q,
                                  solution.trajectory.q)  # fmt: skip


@pytest.mark.slow  # 8-15 s: three solves of the example
def test_the_sweep_example_runs(tmp_path: Path) -> None:
    script = ROOT / "examples" / "sweep_alpha.py"
    done = subprocess.run(
        [sys.executable, str(script), str(tmp_path), "--quick"], capture_output=True, text=True, cwd=tmp_path
    )
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0].split() == ["alpha", "T", "[s]", "J", "binding"]
    alphas = [float(line.split()[0]) for line in lines[1:5]]
    assert alphas == [0.25, 0.5, 0.75, 1.0]
    T, J = (np.array([float(line.split()[k]) for line in lines[1:5]]) for k in (1, 2))
    assert J[-1] == pytest.approx(T[-1], rel=1e-12)  # α = 1: J = T (eq. 3.14)
    assert (tmp_path / "sweep_alpha.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
