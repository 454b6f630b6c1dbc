"""Task files: a full task parses to the values written, defaults apply, and every bad input names file and field."""

from __future__ import annotations

import hashlib
import math
import re
from dataclasses import MISSING, fields
from pathlib import Path

import numpy as np
import pytest

from trajplan import terms
from trajplan.errors import TaskError
from trajplan.io import expression
from trajplan.io.expression import MAX_EXPRESSION_CHARS, MAX_EXPRESSION_DEPTH, ExpressionBoundError, parse_expression
from trajplan.io.toml_task import load_task, parse_task, task_hash, with_overrides
from trajplan.method import genetic
from trajplan.problem import spec as task_module
from trajplan.problem.spec import JointValues, LimitOverrides, Task

JOINTS = ("j1", "j2", "j3")

FULL = """\
name = "planar3r-mixed"
description = "Bendali 2012, example 3"
robot = "robots/arm.urdf"
tip_link = "tool"
gravity = [0, 0.5, -9.8]

[motion]
start = [0, "-pi/3", "-pi/10"]
goal = { j1 = "pi", j2 = 0, j3 = 0.0 }

[limits]
velocity = [3, 3, "inf"]
acceleration = { j2 = 8.5 }
jerk = [10, 15, 20]
effort = [30, 25, 25]
lower = ["-pi", "-3*pi/4", "-3*pi/4"]
upper = ["pi", "3*pi/4", "3*pi/4"]

[dynamics]
armature = [0.1, 0.2, 0.3]
coulomb = { j1 = 1.5 }
viscous = [0, 0, 0.25]

[payload]
mass = 6
com = [0.1, 0, -0.02]
inertia = [0.01, 0.02, 0.03, 0.004, 0.005, 0.006]

[objective]
alpha = 0.3
beta = 0.5

[optimizer]
knots = 6
motion_knots = 4
population = 40
generations = 30
stall_generations = 10
crossover = 0.7
mutation = 0.05
elitism = 3
samples = 51
seed = 2012

[output]
directory = "results/here"
format = "svg"

[reference]
source = "Bendali 2012, figure 4.17"
T = 5.89
J = 2.07
"""

MINIMAL = """\
robot = "arm.urdf"
[motion]
start = [0, 0]
goal = [1, 2]
"""


def _write(folder: Path, text: str, name: str = "task.toml", robot: str = "arm.urdf") -> Path:
    """Write a task file and a dummy robot file beside it (the robot only has to exist here)."""
    (folder / robot).parent.mkdir(parents=True, exist_ok=True)
    (folder / robot).write_text("<robot name='dummy'/>\n", encoding="utf-8")
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def _full(tmp_path: Path) -> Task:
    return load_task(_write(tmp_path, FULL, robot="robots/arm.urdf"))


def test_full_task_parses_to_the_values_written(tmp_path: Path) -> None:
    task = _full(tmp_path)
    assert task.path == tmp_path / "task.toml"
    assert task.text == FULL
    assert (task.name, task.description, task.tip_link) == ("planar3r-mixed", "Bendali 2012, example 3", "tool")
    assert task.robot_path == (tmp_path / "robots" / "arm.urdf").resolve()
    # Plain numbers must come through unchanged: exact equality.
    np.testing.assert_array_equal(task.gravity, [0.0, 0.5, -9.8])
    assert not task.gravity.flags.writeable

    # pi expressions: the parser applies Python's precedence and left associativity, so the values equal
    # the same expression evaluated by Python; 1e-15 rad allows one rounding, no more.
    start = task.start.resolve(JOINTS, task.path)
    np.testing.assert_allclose(start, [0.0, -math.pi / 3, -math.pi / 10], rtol=0, atol=1e-15)
    goal = task.goal.resolve(JOINTS, task.path)
    np.testing.assert_allclose(goal, [math.pi, 0.0, 0.0], rtol=0, atol=1e-15)
    assert task.goal.names == JOINTS

    lim = task.limits
    np.testing.assert_array_equal(lim.velocity.resolve(JOINTS, task.path), [3.0, 3.0, math.inf])
    np.testing.assert_array_equal(
        lim.acceleration.resolve(JOINTS, task.path, default=np.array([1.0, 2.0, 3.0]), partial=True), [1.0, 8.5, 3.0]
    )
    np.testing.assert_array_equal(lim.jerk.resolve(JOINTS, task.path), [10.0, 15.0, 20.0])
    np.testing.assert_array_equal(lim.effort.resolve(JOINTS, task.path), [30.0, 25.0, 25.0])
    low, high = lim.resolve_position(JOINTS, task.path, -np.full(3, np.inf), np.full(3, np.inf))
    np.testing.assert_allclose(low, [-math.pi, -3 * math.pi / 4, -3 * math.pi / 4], rtol=0, atol=1e-15)
    np.testing.assert_allclose(high, [math.pi, 3 * math.pi / 4, 3 * math.pi / 4], rtol=0, atol=1e-15)

    dyn = task.dynamics
    np.testing.assert_array_equal(dyn.armature.resolve(JOINTS, task.path), [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(dyn.coulomb.resolve(JOINTS, task.path, np.zeros(3), partial=True), [1.5, 0, 0])
    np.testing.assert_array_equal(dyn.viscous.resolve(JOINTS, task.path), [0.0, 0.0, 0.25])

    assert task.payload is not None
    assert task.payload.mass == 6.0
    np.testing.assert_array_equal(task.payload.com, [0.1, 0.0, -0.02])
    # [ixx, iyy, izz, ixy, ixz, iyz] → the symmetric tensor, entry by entry.
    expected_inertia = [[0.01, 0.004, 0.005], [0.004, 0.02, 0.006], [0.005, 0.006, 0.03]]
    np.testing.assert_array_equal(task.payload.inertia, expected_inertia)
    assert not task.payload.inertia.flags.writeable

    assert (task.objective.alpha, task.objective.beta) == (0.3, 0.5)
    opt = task.optimizer
    assert (opt.knots, opt.path_knots, opt.motion_knots) == (6, 6, 4)
    assert (opt.population, opt.generations, opt.stall_generations) == (40, 30, 10)
    assert (opt.crossover, opt.mutation, opt.elitism, opt.samples, opt.seed) == (0.7, 0.05, 3, 51, 2012)

    assert task.output.directory == (tmp_path / "results" / "here").resolve()
    assert task.output.format == "svg"
    assert task.reference is not None
    assert (task.reference.source, task.reference.T, task.reference.J) == ("Bendali 2012, figure 4.17", 5.89, 2.07)


def test_defaults(tmp_path: Path) -> None:
    task = load_task(_write(tmp_path, MINIMAL, name="my_task.v2.toml"))
    assert task.name == "my_task.v2"  # the file's stem
    assert task.description == ""
    assert task.tip_link is None
    np.testing.assert_array_equal(task.gravity, terms.GRAVITY)
    assert task.limits.velocity is None and task.limits.lower is None and task.limits.effort is None
    assert task.dynamics.armature is None and task.dynamics.coulomb is None and task.dynamics.viscous is None
    assert task.payload is None and task.reference is None
    assert (task.objective.alpha, task.objective.beta) == (1.0, 1.0)
    opt = task.optimizer
    assert (opt.knots, opt.path_knots, opt.motion_knots) == (5, 5, 5)
    # With the refinement (the default) the search only has to find the basin: a smaller budget.
    assert (opt.refine, opt.refine_tolerance, opt.refine_knots) == (True, 1e-3, 17)
    assert (opt.population, opt.generations, opt.stall_generations) == (40, 60, 20)
    assert (opt.crossover, opt.mutation, opt.elitism, opt.samples, opt.seed) == (0.65, 0.04, 2, 101, 0)
    assert opt.survival == "plus"
    # Defaulted output is relative to the working directory, not to the task file.
    assert task.output.directory == Path("outputs") / "my_task.v2"
    assert task.output.format == "png"


def test_payload_defaults(tmp_path: Path) -> None:
    task = load_task(_write(tmp_path, MINIMAL + "[payload]\nmass = 0.5\n"))
    assert task.payload is not None
    assert task.payload.mass == 0.5
    np.testing.assert_array_equal(task.payload.com, np.zeros(3))
    np.testing.assert_array_equal(task.payload.inertia, np.zeros((3, 3)))


def test_parse_task_resolves_against_the_given_folder(tmp_path: Path) -> None:
    _write(tmp_path / "sub", "unused", robot="arm.urdf")
    task = parse_task(MINIMAL, tmp_path / "sub" / "virtual.toml")  # the task file itself need not exist
    assert task.robot_path == (tmp_path / "sub" / "arm.urdf").resolve()
    assert task.name == "virtual"


def test_resolve_list_full_table_and_partial_table() -> None:
    path = Path("t.toml")
    as_list = JointValues(field="limits.velocity", names=None, values=(1.0, 2.0, 3.0))
    np.testing.assert_array_equal(as_list.resolve(JOINTS, path), [1.0, 2.0, 3.0])
    # A table may list joints in any order: values land by name.
    table = JointValues(field="limits.velocity", names=("j3", "j1", "j2"), values=(3.0, 1.0, 2.0))
    np.testing.assert_array_equal(table.resolve(JOINTS, path), [1.0, 2.0, 3.0])
    partial = JointValues(field="limits.velocity", names=("j2",), values=(9.0,))
    default = np.array([1.0, 2.0, 3.0])
    np.testing.assert_array_equal(partial.resolve(JOINTS, path, default=default, partial=True), [1.0, 9.0, 3.0])
    np.testing.assert_array_equal(default, [1.0, 2.0, 3.0])  # the default is copied, not written into
    with pytest.raises(
        TaskError, match=r"^t\.toml: limits\.velocity: expected a value for every joint .*missing j1, j3"
    ):
        partial.resolve(JOINTS, path)


def test_parse_expression_matches_python_on_random_expressions() -> None:
    rng = np.random.default_rng(7)
    for _ in range(200):
        a, b, c = (f"{x:.6g}" for x in rng.uniform(-10, 10, size=3))
        text = f"-({a}) + {b}*pi/({c} - 2*pi) * -pi"
        expected = -(float(a)) + float(b) * math.pi / (float(c) - 2 * math.pi) * -math.pi
        # Same operations in the same order as Python's own evaluation: identical floats.
        assert parse_expression(text) == expected
    assert parse_expression("5*pi/9") == 5 * math.pi / 9
    assert parse_expression("-7*pi/36") == -7 * math.pi / 36
    assert parse_expression(" pi/2 + 0.1 ") == math.pi / 2 + 0.1
    assert parse_expression("1e-3") == 1e-3
    assert parse_expression("--+1") == 1.0
    for bad in ("", "pi pi", "2**3", "pi(1)", "e", "1/0", "(1", "1)", "sin(pi)", "٣"):
        with pytest.raises(ValueError):
            parse_expression(bad)


def test_parse_expression_keeps_the_grammar_of_the_former_parser() -> None:
    # Python's parser refuses these, the grammar (any whitespace between tokens, integers with leading zeros,
    # numbers like "1." or ".5e1") allows them; each value is the one Python gives the plain spelling.
    assert parse_expression("05*pi") == 5 * math.pi
    assert parse_expression("-007.5") == -7.5
    assert parse_expression("00") == 0.0
    assert parse_expression("1e05") == 1e5
    assert parse_expression(".05") == 0.05
    assert parse_expression("1.e3") == 1e3
    assert parse_expression("\tpi/2\n+ 1") == math.pi / 2 + 1
    assert parse_expression("2\u00a0*\u00a0pi") == 2 * math.pi  # no-break spaces: Unicode whitespace, as before
    assert parse_expression("1" * 200) == float("1" * 200)  # read like float("1…1"), not float(int)
    # An overflow is refused wherever it happens: only the literal "inf" means "no limit" (issue 12).
    for overflow in ("1e999", "1e308*10", "-1e308*10", "1/(1e308*10)", "1e308*10 - 1e308*10", "1" * 400):
        with pytest.raises(ExpressionBoundError):
            parse_expression(overflow)


# Each is valid Python that the walk must refuse, by node type: nothing of it may be evaluated.
REFUSED = {
    "name": "x",
    "name e": "e",
    "builtin name": "__import__",
    "full-width pi (NFKC-normalised to pi by Python)": "\uff50\uff49",
    "call": "abs(-1)",
    "import call": "__import__('os')",
    "import and call": "__import__('os').system('true')",
    "attribute": "pi.real",
    "dunder attribute": "(1).__class__",
    "subscript": "pi[0]",
    "slice": "(1, 2)[0:1]",
    "lambda": "lambda: pi",
    "called lambda": "(lambda: pi)()",
    "list comprehension": "[x for x in (1, 2)]",
    "generator": "sum(x for x in (1, 2))",
    "set comprehension": "{x for x in ()}",
    "dict": "{1: 2}",
    "tuple": "(pi, 1)",
    "empty tuple": "()",
    "list": "[pi]",
    "string": "'pi'",
    "bytes": "b'1'",
    "f-string": "f'{pi}'",
    "True": "True",
    "None": "None",
    "Ellipsis": "...",
    "complex": "1j",
    "hexadecimal": "0x10",
    "octal": "0o7",
    "binary": "0b1",
    "underscores": "1_000",
    "power": "pi ** 2",
    "floor division": "7 // 2",
    "modulo": "7 % 2",
    "matrix product": "pi @ pi",
    "shift": "1 << 2",
    "bitwise": "1 | 2",
    "invert": "~1",
    "not": "not pi",
    "boolean operator": "pi and 1",
    "comparison": "pi > 3",
    "conditional": "pi if pi else 0",
    "walrus": "(x := pi)",
    "await": "await pi",
    "starred": "[*pi]",
    "comment": "pi # a comment is not in the tree",
}


@pytest.mark.parametrize("text", REFUSED.values(), ids=REFUSED.keys())
def test_parse_expression_refuses_every_other_python_expression(text: str) -> None:
    with pytest.raises(ValueError, match=r"^(unexpected|not an expression)"):
        parse_expression(text)


def test_parse_expression_never_evaluates(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Were any of these run, the file would exist; eval and exec are replaced so that a call would fail loudly.
    def forbidden(*args: object) -> None:
        raise AssertionError("eval/exec called")

    monkeypatch.setattr("builtins.eval", forbidden)
    monkeypatch.setattr("builtins.exec", forbidden)
    target = tmp_path / "written"
    for text in (f"open({str(target)!r}, 'w')", f"__import__('pathlib').Path({str(target)!r}).touch()"):
        with pytest.raises(ValueError, match="^unexpected"):
            parse_expression(text)
    assert not target.exists()
    assert parse_expression("2*pi/3") == 2 * math.pi / 3


def test_parse_expression_refuses_deep_nesting_with_a_value_error() -> None:
    # Python's parser would run out of stack (MemoryError, RecursionError): the text's length and nesting are
    # bounded before it is parsed, and either is reported as a bad expression, never as a crash.
    for text in ("-" * 100_000 + "1", "(" * 1000 + "1" + ")" * 1000, "+".join(["1"] * 5000)):
        with pytest.raises(ExpressionBoundError, match=f"at most {MAX_EXPRESSION_CHARS} characters"):
            parse_expression(text)
    for text in ("-" * 33 + "1", "(" * 33 + "1" + ")" * 33, "-(" * 16 + "-1" + ")" * 16):
        with pytest.raises(ExpressionBoundError, match=f"nested at most {MAX_EXPRESSION_DEPTH} deep"):
            parse_expression(text)


@pytest.mark.parametrize(
    ("text", "depth"),
    [
        ("1", 0),
        ("-1", 1),
        ("-(-(1))", 4),
        ("-1 - -1", 1),
        ("(1)*(2)+((3))", 2),
        ("-(1) * -(2)", 2),
        ("--+1", 3),
        ("-(pi/2 + -(1e-3))", 4),
        ("1e-3 - 2E+4", 0),
        ("1)(", 1),  # unbalanced: counted without failing, the parser refuses it
    ],
)
def test_expression_nesting_counts_parentheses_and_pending_unary_signs(text: str, depth: int) -> None:
    assert expression._nesting(expression._normalised(text)) == depth


def test_parse_expression_accepts_the_bounds_and_refuses_one_more() -> None:
    # At the bounds: 200 characters, 32 levels (of parentheses, of unary signs, and of both mixed).
    longest = "+".join(["1"] * 100)  # 199 characters
    assert parse_expression(longest + " ") == 100.0 and len(longest + " ") == MAX_EXPRESSION_CHARS
    with pytest.raises(ExpressionBoundError):
        parse_expression(longest + "  ")
    for at_bound, over in (
        ("(" * 32 + "pi" + ")" * 32, "(" * 33 + "pi" + ")" * 33),
        ("-" * 32 + "pi", "-" * 33 + "pi"),
        ("-(" * 16 + "pi" + ")" * 16, "-(" * 16 + "-pi" + ")" * 16),
    ):
        assert parse_expression(at_bound) == math.pi  # an even number of minus signs in each
        with pytest.raises(ExpressionBoundError):
            parse_expression(over)
    assert parse_expression("1e308") == 1e308 and parse_expression("1e308*1.7") == 1e308 * 1.7  # finite, kept


def test_the_task_is_the_one_source_of_the_genetic_settings_it_gives() -> None:
    # Every setting of the GA without a default of its own is a task setting of the same name (the solver
    # passes them all), and the GA gives no default for any task setting: one default, the task's.
    task_names = {f.name for f in fields(task_module.OptimizerSettings)}
    ga_fields = {f.name: f for f in fields(genetic.GeneticSettings)}
    required = {name for name, f in ga_fields.items() if f.default is MISSING and f.default_factory is MISSING}
    assert required <= task_names
    assert not {name for name in ga_fields.keys() & task_names if name not in required}


def test_with_overrides_revalidates_and_knots_follow(tmp_path: Path) -> None:
    task = load_task(_write(tmp_path, MINIMAL + "[optimizer]\nmotion_knots = 4\n"))
    new = with_overrides(task, population=10, generations=3, knots=7, crossover=0.5, mutation=0.1, seed=9, samples=None)
    opt = new.optimizer
    # path_knots follows knots; motion_knots was set in the file and stays.
    assert (opt.knots, opt.path_knots, opt.motion_knots) == (7, 7, 4)
    assert (opt.population, opt.generations, opt.crossover, opt.mutation, opt.seed) == (10, 3, 0.5, 0.1, 9)
    assert opt.samples == 101  # None means "not given"
    assert task.optimizer.population == task_module.REFINED_POPULATION  # the original is untouched
    assert new.text == task.text and new.start is task.start
    with pytest.raises(TaskError, match=r"task\.toml: optimizer\.population: expected an integer ≥ 4, got 1$"):
        with_overrides(task, population=1)
    with pytest.raises(TaskError, match=r"task\.toml: optimizer\.elitism: expected an integer below"):
        with_overrides(task, population=4, elitism=4)
    with pytest.raises(TaskError, match=r"task\.toml: optimizer\.mutation: expected a number in \[0, 1\]"):
        with_overrides(task, mutation=1.5)
    with pytest.raises(TypeError):
        with_overrides(task, popsize=3)


def test_task_hash_is_sha256_of_the_text(tmp_path: Path) -> None:
    task = load_task(_write(tmp_path, MINIMAL))
    assert task_hash(task) == hashlib.sha256(MINIMAL.encode("utf-8")).hexdigest()
    other = parse_task(MINIMAL + "\n", task.path)
    assert task_hash(other) != task_hash(task)


def test_limits_resolve_position_checks_overrides_against_the_robot() -> None:
    limits = LimitOverrides(lower=JointValues(field="limits.lower", names=("j2",), values=(2.0,)))
    with pytest.raises(TaskError, match=r"^t\.toml: limits\.lower: expected lower < upper for joint 'j2'"):
        limits.resolve_position(JOINTS, Path("t.toml"), np.full(3, -1.0), np.full(3, 1.0))


# Each case: a change to MINIMAL (replace one line, or append text), and the dotted field the message must name.
# The "expected" fragment pins down which rule fired.
BAD = [
    ("unknown top-level key", "speed = 3\n" + MINIMAL, "speed", "a known key"),
    ("unknown key in motion", MINIMAL + "speed = 3\n", "motion.speed", "a known key"),
    ("unknown optimizer key", MINIMAL + "[optimizer]\npopsize = 3\n", "optimizer.popsize", "a known key"),
    ("unknown motion key", MINIMAL.replace("goal", "goal_q"), "motion.goal_q", "a known key"),
    ("unknown objective key", MINIMAL + "[objective]\ngamma = 1\n", "objective.gamma", "a known key"),
    ("start not an expression", MINIMAL.replace("[0, 0]", '[0, "half pi"]'), r"motion.start[1]", "an expression"),
    ("code injection", MINIMAL.replace("[0, 0]", "[0, \"__import__('os')\"]"), r"motion.start[1]", "expression"),
    ("start a plain string", MINIMAL.replace("[0, 0]", '"pi"'), "motion.start", "a non-empty list"),
    ("start empty", MINIMAL.replace("[0, 0]", "[]"), "motion.start", "a non-empty list"),
    ("start inf", MINIMAL.replace("[0, 0]", "[0, inf]"), r"motion.start[1]", "a finite value"),
    ("goal length", MINIMAL.replace("[1, 2]", "[1, 2, 3]"), "motion.goal", "2 values"),
    ("missing motion", "robot = 'arm.urdf'\n", "motion", "a [motion] table"),
    ("missing goal", MINIMAL.replace("goal = [1, 2]\n", ""), "motion.goal", "joint values"),
    ("missing robot", MINIMAL.replace('robot = "arm.urdf"\n', ""), "robot", "the path of the robot"),
    ("robot not a file", MINIMAL.replace("arm.urdf", "nothere.urdf"), "robot", "an existing URDF file"),
    ("negative mutation", MINIMAL + "[optimizer]\nmutation = -0.1\n", "optimizer.mutation", "in [0, 1]"),
    ("crossover > 1", MINIMAL + "[optimizer]\ncrossover = 1.2\n", "optimizer.crossover", "in [0, 1]"),
    ("population 1", MINIMAL + "[optimizer]\npopulation = 1\n", "optimizer.population", "≥ 4"),
    ("population float", MINIMAL + "[optimizer]\npopulation = 50.0\n", "optimizer.population", "an integer"),
    ("even samples", MINIMAL + "[optimizer]\nsamples = 100\n", "optimizer.samples", "an odd integer"),
    ("knots 2", MINIMAL + "[optimizer]\nknots = 2\n", "optimizer.knots", "≥ 3"),
    ("elitism ≥ population", MINIMAL + "[optimizer]\npopulation = 4\nelitism = 4\n", "optimizer.elitism", "below"),
    ("unknown survival", MINIMAL + "[optimizer]\nsurvival = 'elitist'\n", "optimizer.survival", "plus"),
    ("alpha 1.5", MINIMAL + "[objective]\nalpha = 1.5\n", "objective.alpha", "in [0, 1]"),
    ("beta nan", MINIMAL + "[objective]\nbeta = nan\n", "objective.beta", "in [0, 1]"),
    ("lower ≥ upper (lists)", MINIMAL + "[limits]\nlower = [0, 1]\nupper = [1, 1]\n", r"limits.lower[1]", "below"),
    ("lower ≥ upper (tables)", MINIMAL + "[limits]\nlower = {a = 2}\nupper = {a = 1}\n", "limits.lower.a", "below"),
    ("velocity 0", MINIMAL + "[limits]\nvelocity = [1, 0]\n", r"limits.velocity[1]", "a positive number"),
    ("velocity -inf", MINIMAL + '[limits]\nvelocity = [1, "-inf"]\n', r"limits.velocity[1]", "a positive number"),
    ("effort inf", MINIMAL + '[limits]\neffort = {j1 = "inf"}\n', "limits.effort.j1", "a positive finite number"),
    ("armature negative", MINIMAL + "[dynamics]\narmature = [0, -1]\n", r"dynamics.armature[1]", "≥ 0"),
    ("unknown limit", MINIMAL + "[limits]\ntorque = [1, 1]\n", "limits.torque", "a known key"),
    ("payload without mass", MINIMAL + "[payload]\ncom = [0, 0, 0]\n", "payload.mass", "required"),
    ("payload mass 0", MINIMAL + "[payload]\nmass = 0\n", "payload.mass", "a positive finite number"),
    ("payload inertia length", MINIMAL + "[payload]\nmass = 1\ninertia = [1, 1, 1]\n", "payload.inertia", "6"),
    ("bad output format", MINIMAL + "[output]\nformat = 'jpg'\n", "output.format", "one of png, svg, pdf"),
    ("gravity of length 2", "gravity = [0, -9.81]\n" + MINIMAL, "gravity", "a list of 3 numbers"),
    ("boolean as a number", MINIMAL.replace("[1, 2]", "[1, true]"), r"motion.goal[1]", "expression"),
    ("boolean gravity", "gravity = [0, 0, true]\n" + MINIMAL, r"gravity[2]", "a finite number"),
    ("boolean alpha", MINIMAL + "[objective]\nalpha = true\n", "objective.alpha", "in [0, 1]"),
    ("unsafe name", 'name = "../evil"\n' + MINIMAL, "name", "a folder name"),
    ("motion not a table", "robot = 'arm.urdf'\nmotion = 3\n", "motion", "a [motion] table"),
    ("reference without source", MINIMAL + "[reference]\nT = 1.0\n", "reference.source", "required"),
    ("reference T negative", MINIMAL + "[reference]\nsource = 'x'\nT = -1\n", "reference.T", "positive"),
]


@pytest.mark.parametrize(("text", "field", "expected"), [case[1:] for case in BAD], ids=[case[0] for case in BAD])
def test_bad_input_names_file_and_field(tmp_path: Path, text: str, field: str, expected: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(TaskError) as info:
        load_task(path)
    message = str(info.value)
    assert message.startswith(f"{path}: {field}: expected "), message
    assert expected in message, message
    assert info.value.field == field and info.value.path == path


def test_malformed_toml_gives_line_and_column(tmp_path: Path) -> None:
    path = _write(tmp_path, MINIMAL + "[optimizer]\npopulation = = 3\n")
    with pytest.raises(TaskError, match=rf"^{re.escape(str(path))}: line 6, column \d+: expected valid TOML"):
        load_task(path)


def test_missing_task_file(tmp_path: Path) -> None:
    path = tmp_path / "absent.toml"
    with pytest.raises(TaskError, match=rf"^{re.escape(str(path))}: file: expected an existing task file"):
        load_task(path)


def test_resolve_wrong_length_and_unknown_joint(tmp_path: Path) -> None:
    task = load_task(_write(tmp_path, MINIMAL.replace("[1, 2]", "{j1 = 1, j9 = 2}")))
    # start is a list of 2 for a 3-joint robot.
    with pytest.raises(TaskError) as info:
        task.start.resolve(JOINTS, task.path)
    assert (
        str(info.value) == f"{task.path}: motion.start: expected 3 values (one per joint: j1, j2, j3), got [0.0, 0.0]"
    )
    with pytest.raises(TaskError) as info:
        task.goal.resolve(JOINTS, task.path)
    assert str(info.value) == f"{task.path}: motion.goal: expected only joints of the robot (j1, j2, j3), got 'j9'"


def test_the_search_budget_follows_refine_unless_set(tmp_path: Path) -> None:
    # refine = false is the thesis's method with the search's own budget (200/400/100); a budget key that the
    # file or an override sets stays as set.
    thesis = load_task(_write(tmp_path, MINIMAL + "[optimizer]\nrefine = false\n")).optimizer
    assert (thesis.refine, thesis.population, thesis.generations, thesis.stall_generations) == (False, 200, 400, 100)
    task = load_task(_write(tmp_path, MINIMAL + "[optimizer]\ngenerations = 7\n", name="b.toml"))
    off = with_overrides(task, refine=False).optimizer
    assert (off.refine, off.population, off.generations, off.stall_generations) == (False, 200, 7, 100)
    back = with_overrides(with_overrides(task, refine=False), refine=True).optimizer
    assert (back.population, back.generations, back.stall_generations) == (40, 7, 20)


@pytest.mark.parametrize(
    "line, field",
    [
        ("refine = 1", "optimizer.refine"),
        ("refine_knots = 12", "optimizer.refine_knots"),
        ("refine_knots = 5", "optimizer.refine_knots"),
        ("refine_tolerance = -0.1", "optimizer.refine_tolerance"),
        ("refine_tolerance = 1.0", "optimizer.refine_tolerance"),
    ],
)
def test_bad_refinement_settings(tmp_path: Path, line: str, field: str) -> None:
    path = _write(tmp_path, MINIMAL + f"[optimizer]\n{line}\n")
    with pytest.raises(TaskError, match=f"{path}: {field}: expected"):
        load_task(path)


def _random_expression(rng: np.random.Generator, budget: int) -> str:
    """A random expression of the grammar (numbers, pi, unary signs, parentheses, + - * /), about ``budget`` long."""
    kind = rng.integers(4) if budget > 0 else 0
    if kind == 0:
        return str(rng.choice(["pi", "1", "0.5", "3e2", "1e308", "7"]))
    run = int(rng.integers(1, 12))  # runs of signs and parentheses: nesting adds up to the depth bound
    if kind == 1:
        return "".join(rng.choice(["-", "+"], size=run)) + _random_expression(rng, budget - run)
    if kind == 2:
        return "(" * run + _random_expression(rng, budget - 2 * run) + ")" * run
    split = int(rng.integers(budget))
    operator = str(rng.choice(["+", "-", "*", "/"]))
    return _random_expression(rng, split) + operator + _random_expression(rng, budget - split - 1)


def test_parse_expression_gives_a_finite_float_or_a_bound_error_on_random_expressions() -> None:
    # Random expressions of the grammar, from short to well over the bounds: each is either a finite float within
    # both bounds, or refused for a bound (length, depth, overflow), or a division by zero; never a crash.
    rng = np.random.default_rng(12)
    outcomes: dict[str, int] = {}
    for _ in range(2000):
        text = _random_expression(rng, int(rng.integers(1, 250)))
        try:
            value = parse_expression(text)
        except ExpressionBoundError as err:
            outcome = str(err).split(" (")[0]
        except ValueError as err:
            assert str(err) == "division by zero", (text, err)
            outcome = "division by zero"
        else:
            assert math.isfinite(value), text
            assert len(text) <= MAX_EXPRESSION_CHARS
            assert expression._nesting(expression._normalised(text)) <= MAX_EXPRESSION_DEPTH
            outcome = "accepted"
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
    # Every outcome occurs, so the test exercises each bound.
    assert set(outcomes) == {
        "accepted",
        f"an expression of at most {MAX_EXPRESSION_CHARS} characters",
        f"an expression nested at most {MAX_EXPRESSION_DEPTH} deep",
        "an expression whose values are all finite",
        "division by zero",
    }, outcomes
