"""Every bad input a line, and budgets before work (issue 12): task files a user can write, through the commands.

Each bad task gives exit 1 and a single `error: <file>: <field>: expected …` line on stderr, with no traceback and
no echo longer than 80 characters; a task too large for the memory is refused before its first generation.
"""

from __future__ import annotations

import math
import tracemalloc
import warnings
from pathlib import Path

import pytest
from data import task_text
from typer.testing import CliRunner

from trajplan.cli.app import app
from trajplan.errors import MAX_SHOWN_CHARS, TaskError
from trajplan.io.expression import MAX_EXPRESSION_CHARS
from trajplan.io.toml_task import MAX_GENERATIONS, MAX_KNOTS, MAX_POPULATION, MAX_SAMPLES, load_task, with_overrides
from trajplan.plan.budget import check_memory, check_task, estimate_memory
from trajplan.plan.solve import solve_problem
from trajplan.problem.bind import Problem, build_problem
from trajplan.robot.urdf import load_robot

SMALL_TASK = task_text("ibm-small.toml")  # IBM 7535, 2 joints: 20 individuals, 15 generations, 31 samples
START = "start = [0.0, 0.689]"
runner = CliRunner()


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "task.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _start(expression: str) -> tuple[str, str]:
    return START, f'start = ["{expression}", 0.689]'


def _optimizer(line: str) -> tuple[str, str]:
    return "seed = 7", f"seed = 7\n{line}"


def _velocity(values: str) -> tuple[str, str]:
    return "[objective]", f"[limits]\nvelocity = {values}\n\n[objective]"


# (name, replace this, with that, the field named, a phrase of the expected part)
BAD = [
    ("500 nested parentheses", *_start("(" * 500 + "1" + ")" * 500), "motion.start[0]", "at most 200 characters"),
    ("10^5 unary minus", *_start("-" * 100_000 + "1"), "motion.start[0]", "at most 200 characters"),
    ("33 nested parentheses", *_start("(" * 33 + "1" + ")" * 33), "motion.start[0]", "nested at most 32 deep"),
    ("33 unary minus", *_start("-" * 33 + "1"), "motion.start[0]", "nested at most 32 deep"),
    ("overflow to inf", *_velocity('["1e308*10", 3]'), "limits.velocity[0]", "values are all finite"),
    ("overflow to -inf", *_velocity('["-1e308*10", 3]'), "limits.velocity[0]", "values are all finite"),
    ("inf - inf is nan", *_velocity('["1e308*10 - 1e308*10", 3]'), "limits.velocity[0]", "all finite"),
    ("a number that overflows", *_velocity('["1e999", 3]'), "limits.velocity[0]", "values are all finite"),
    ("a million nines", *_velocity(f'["{"9" * 10**6}", 3]'), "limits.velocity[0]", "at most 200 characters"),
    ("a TOML float that overflows", *_velocity("[1e999, 3]"), "limits.velocity[0]", "the range of a float"),
    ("a TOML float that overflows (-)", *_velocity("[-1e999, 3]"), "limits.velocity[0]", "the range of a float"),
    ("a TOML integer beyond a float", *_velocity(f"[{'9' * 400}, 3]"), "limits.velocity[0]", "a positive number"),
    ("an integer of 5000 digits", *_velocity(f"[{'9' * 5000}, 3]"), "document", "valid TOML"),
    ("arrays nested 10^4 deep", START, "start = [" + "[" * 10_000 + "]" * 10_000 + "]", "document", "nest less"),
    ("tables nested 3000 deep", START, "start = " + "{a = " * 3000 + "1" + "}" * 3000, "document", "nest less"),
    ("knots 10000", *_optimizer("knots = 10000"), "optimizer.knots", f"≤ {MAX_KNOTS}"),
    ("path_knots 65", *_optimizer("path_knots = 65"), "optimizer.path_knots", f"≤ {MAX_KNOTS}"),
    ("population 10^7", "population = 20", "population = 10_000_000", "optimizer.population", f"≤ {MAX_POPULATION}"),
    ("samples 10^7 + 1", "samples = 31", "samples = 10_000_001", "optimizer.samples", f"≤ {MAX_SAMPLES}"),
    (
        "generations 10^7",
        "generations = 15",
        "generations = 10_000_000",
        "optimizer.generations",
        f"≤ {MAX_GENERATIONS}",
    ),
    ("refine_knots 513", "refine_knots = 9", "refine_knots = 513", "optimizer.refine_knots", "or 257"),
    ("a 1000-character key", START, f"{START}\n{'k' * 1000} = 1", "motion." + "k" * 79 + "…", "a known key"),
    ("a long list for 2 joints", "goal = [0.433, -0.689]", f"goal = [{', '.join(['0.1'] * 500)}]", "motion.goal", "2"),
]


def _single_error_line(result: object, path: Path, field: str, echo: bool = True) -> str:
    """The one stderr line of a refused input, checked: exit 1, no traceback, file and field named, echo cut."""
    assert result.exit_code == 1, result.output
    assert isinstance(result.exception, SystemExit), result.exception  # not an uncaught exception
    lines = result.stderr.splitlines()
    assert len(lines) == 1, lines[:5]
    line = lines[0]
    assert line.startswith(f"error: {path}: {field}: expected "), line[:300]
    assert "Traceback" not in result.output
    if echo and ", got " in line:  # a user's value echoed: cut
        assert len(line.rsplit(", got ", 1)[1]) <= MAX_SHOWN_CHARS, line[-200:]
    return line


@pytest.mark.parametrize(("old", "new", "field", "expected"), [c[1:] for c in BAD], ids=[c[0] for c in BAD])
def test_bad_input_is_one_line_naming_file_and_field(
    tmp_path: Path, old: str, new: str, field: str, expected: str
) -> None:
    assert old in SMALL_TASK
    task = _write(tmp_path, SMALL_TASK.replace(old, new, 1))
    for command in ("check", "solve"):
        out = tmp_path / f"out-{command}"
        result = runner.invoke(
            app, [command, str(task), "--output", str(out)] if command == "solve" else [command, str(task)]
        )
        line = _single_error_line(result, task, field)
        assert expected in line, line[:300]
        assert not out.exists()


@pytest.mark.parametrize(
    ("option", "value", "field"),
    [
        ("--population", str(10**7), "optimizer.population"),
        ("--generations", str(10**7), "optimizer.generations"),
        ("--knots", "10000", "optimizer.knots"),
        ("--seed", str(2**64), "optimizer.seed"),  # no HDF5 attribute holds it: refused before the solve
    ],
)
def test_command_line_overrides_have_the_same_bounds(tmp_path: Path, option: str, value: str, field: str) -> None:
    task = _write(tmp_path, SMALL_TASK)
    out = tmp_path / "out"
    result = runner.invoke(app, ["solve", str(task), "--output", str(out), option, value])
    _single_error_line(result, task, field)
    assert not out.exists()


def test_echoed_values_are_cut_to_80_characters(tmp_path: Path) -> None:
    text = "pi+" * 100 + "1"  # 301 characters: refused for its length
    task = _write(tmp_path, SMALL_TASK.replace(*_start(text)))
    with pytest.raises(TaskError) as info:
        load_task(task)
    shown = repr(info.value.got)
    assert len(shown) == MAX_SHOWN_CHARS and shown == repr(text)[: MAX_SHOWN_CHARS - 1] + "…"
    assert str(info.value).endswith(f", got {shown}")
    # A value short enough is shown whole, as before.
    task = _write(tmp_path, SMALL_TASK.replace(*_start("half pi")))
    with pytest.raises(TaskError, match=r", got 'half pi'$"):
        load_task(task)


def test_expressions_at_the_bounds_are_accepted(tmp_path: Path) -> None:
    longest = "0.689" + "+0" * ((MAX_EXPRESSION_CHARS - 5) // 2)  # 199 characters; a space makes 200
    deepest = "-(" * 16 + "-0.689" + ")" * 16  # 16 minus signs and 16 parentheses, then one more: 33 deep
    assert len(longest + " ") == MAX_EXPRESSION_CHARS
    for expression, value in ((longest + " ", 0.689), ("(" * 32 + "0.689" + ")" * 32, 0.689), ("-" * 32 + "1", 1.0)):
        task = load_task(_write(tmp_path, SMALL_TASK.replace(*_start(expression))))
        assert task.start.values[0] == value
    for over in (longest + "  ", "(" * 33 + "0.689" + ")" * 33, "-" * 33 + "1", deepest):
        with pytest.raises(TaskError, match=r"motion\.start\[0\]: expected an expression "):
            load_task(_write(tmp_path, SMALL_TASK.replace(*_start(over))))
    # The command agrees at the bounds (one check: it loads the robot).
    task = _write(tmp_path, SMALL_TASK.replace(*_start(longest + " ")))
    result = runner.invoke(app, ["check", str(task)])
    assert result.exit_code == 0, result.output


def test_optimizer_sizes_at_the_bounds_are_accepted(tmp_path: Path) -> None:
    task = load_task(_write(tmp_path, SMALL_TASK))
    at = with_overrides(
        task, knots=MAX_KNOTS, population=MAX_POPULATION, samples=MAX_SAMPLES, generations=MAX_GENERATIONS
    )
    opt = at.optimizer
    assert (opt.path_knots, opt.motion_knots, opt.population, opt.samples) == (64, 64, 100_000, 100_001)
    assert with_overrides(task, refine_knots=257, seed=2**63 - 1).optimizer.refine_knots == 257
    for key, over in (("knots", 65), ("population", 100_001), ("samples", 100_003), ("generations", 10**6 + 1)):
        with pytest.raises(TaskError, match=rf"optimizer\.{key}: expected an integer ≤ "):
            with_overrides(task, **{key: over})


def test_the_literal_inf_still_removes_a_limit(tmp_path: Path) -> None:
    limits = '[limits]\nvelocity = ["inf", inf]\njerk = {j1 = "+inf"}\nlower = ["-inf", -inf]\nupper = [inf, "inf"]\n'
    task = load_task(_write(tmp_path, SMALL_TASK.replace("[objective]", limits + "\n[objective]")))
    assert task.limits.velocity.values == (math.inf, math.inf)
    assert task.limits.jerk.values == (math.inf,)
    assert task.limits.lower.values == (-math.inf, -math.inf) and task.limits.upper.values == (math.inf, math.inf)
    # A large finite value stays what it is.
    task = load_task(_write(tmp_path, SMALL_TASK.replace(*_velocity('["1e308*1.5", 1.7e308]'))))
    assert task.limits.velocity.values == (1e308 * 1.5, 1.7e308)


# ------------------------------------------------------------------------------------------------ budgets


def test_a_task_too_large_is_refused_before_any_generation(tmp_path: Path) -> None:
    text = SMALL_TASK.replace("population = 20", "population = 100000").replace("samples = 31", "samples = 100001")
    task = _write(tmp_path, text)
    out = tmp_path / "out"
    # 2 joints × 10^5 individuals × 10^5 samples: terabytes, more than any machine's half.
    result = runner.invoke(app, ["solve", str(task), "--output", str(out)])
    line = _single_error_line(result, task, "optimizer", echo=False)
    for phrase in ("of memory (the bound", "got an estimated", "TiB", "population 100000 × samples 100001 × 2 joints"):
        assert phrase in line, line
    assert "lower optimizer.population, optimizer.samples or optimizer.knots" in line
    assert not out.exists()
    result = runner.invoke(app, ["check", str(task)])
    _single_error_line(result, task, "optimizer", echo=False)


def test_max_memory_bounds_solve_and_check(tmp_path: Path) -> None:
    task = _write(tmp_path, SMALL_TASK)
    out = tmp_path / "out"
    # The small task needs ~260 MiB with the process's own (256 MiB of it): 100M is too little, 2G plenty.
    result = runner.invoke(app, ["solve", str(task), "--output", str(out), "--max-memory", "100M"])
    line = _single_error_line(result, task, "optimizer", echo=False)
    assert "fits in 100 MiB of memory" in line, line
    assert not out.exists()
    result = runner.invoke(app, ["check", str(task), "--max-memory", "2G"])
    assert result.exit_code == 0, result.output
    assert "memory: an estimated 2" in result.output  # 2xx MiB
    for bad in ("2X", "-1G", "0", "G", ""):
        result = runner.invoke(app, ["check", str(task), "--max-memory", bad])
        assert result.exit_code == 2, (bad, result.output)  # a usage error, as click reports it
        assert "--max-memory" in result.output


@pytest.mark.slow  # a solve among 40 boxes under tracemalloc: ~20 s
def test_the_estimate_counts_the_obstacles_within_a_factor_2(tmp_path: Path) -> None:
    # A planar 2R arm (2 capsules) among 40 boxes (capsule-box: the costliest pair, which the constant is set by):
    # the distances outweigh everything else of the search.
    urdf = Path(__file__).resolve().parents[1] / "data" / "planar2r.urdf"
    spheres = "".join(
        f'[[obstacle]]\nshape = "box"\ncenter = [{1.5 + 0.1 * k}, {0.05 * k}, 0.0]\nsize = [0.02, 0.03, 0.04]\n'
        for k in range(40)
    )
    path = tmp_path / "cell.toml"
    path.write_text(
        f'robot = "{urdf}"\n[motion]\nstart = [0.0, 0.3]\ngoal = [1.0, 0.3]\n{spheres}'
        "[optimizer]\npopulation = 60\ngenerations = 2\nsamples = 101\nrefine = false\n"
    )
    task = load_task(path)
    checked = check_task(task, load_robot(urdf), bound=2**62)  # the estimate every solve makes, near pairs counted
    problem, estimate = checked.problem, checked.memory
    assert estimate.peak > 2 * estimate_memory(task.optimizer, problem.robot.n_dof).peak  # the pairs dominate
    peak = _traced_peak(problem)
    assert 0.5 * peak <= estimate.peak <= 2.0 * peak, (estimate.peak, peak)


@pytest.mark.slow  # the UR5 over its box under tracemalloc: ~10 s
def test_a_refinement_among_obstacles_stays_within_its_estimate() -> None:
    # The UR5 of tasks/examples (spheres given in the task) over a box, α = 1: the refinement's stages reach 65 knots
    # with the box's pairs' rows. Estimate / measured peak: 1.29 here (the estimate prices the clearance rows' values
    # by the pairs' kinds and their Jacobian for the rows screening passes alone). Below 1 the model underestimates;
    # above 2 it lost its calibration (it was 4 GiB for a Panda cell whose refinement peaks at 70 MiB).
    task = load_task(Path(__file__).resolve().parents[2] / "tasks" / "examples" / "ur5-over-box.toml")
    checked = check_task(task, load_robot(task.robot_path, task.tip_link), bound=2**62)
    peak = _traced_peak(checked.problem)
    assert peak <= checked.memory.peak <= 2.0 * peak, (checked.memory.peak, peak)


def _measured_peak(text: str, tmp_path: Path) -> tuple[int, int]:
    """(estimated, measured) bytes of one solve: tracemalloc's peak of `solve_problem`, numpy's arrays included."""
    task = load_task(_write(tmp_path, text))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the robot's own inertia warnings are not this test's concern
        problem = build_problem(task, load_robot(task.robot_path, task.tip_link))
    estimate = check_memory(task, problem.robot.n_dof, bound=2**62)
    assert estimate.peak == estimate_memory(task.optimizer, problem.robot.n_dof).peak
    return estimate.peak, _traced_peak(problem)


def _traced_peak(problem: Problem) -> int:
    """tracemalloc's peak of one `solve_problem`, bytes (numpy's arrays included)."""
    tracemalloc.start()
    try:
        solve_problem(problem)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize(
    ("population", "samples"),
    [(20, 31), pytest.param(200, 201, marks=pytest.mark.slow)],  # ~10 s under tracemalloc
    ids=["small", "medium"],
)
def test_the_estimate_is_within_a_factor_2_of_the_measured_peak(tmp_path: Path, population: int, samples: int) -> None:
    # Estimate / measured peak: 1.09 (small) and 1.04 (medium) here, 1.03 at 1000 × 1001; on the PUMA 560 1.06 at
    # 400 × 301 and 1.56 at 40 × 501 with refine_knots = 33 (the estimate allows for the refinement's re-run on the
    # dense grid, which that solve did not need). [0.5, 2] catches a model that lost a term or a factor.
    text = (
        SMALL_TASK.replace("population = 20", f"population = {population}")
        .replace("samples = 31", f"samples = {samples}")
        .replace("generations = 15", "generations = 2")
    )
    estimated, measured = _measured_peak(text, tmp_path)
    assert 0.5 * measured <= estimated <= 2.0 * measured, (estimated, measured)
