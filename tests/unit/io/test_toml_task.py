"""Task files: a full task parses to the values written, defaults apply, and every bad input names file and field,
the [[obstacle]], [[motion.via]] and [collision] keys included."""

from __future__ import annotations

import hashlib
import math
import re
from pathlib import Path

import numpy as np
import pytest
from data import DATA

from trajplan import terms
from trajplan.errors import TaskError
from trajplan.io.toml_task import load_task, parse_task, task_hash, with_overrides
from trajplan.problem import spec as task_module
from trajplan.problem.spec import Task

ARM = DATA / "collision_arm.urdf"  # for the obstacle keys: a robot with collision geometry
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


# ---------------------------------------------------------------------- obstacles, via points and collision keys


@pytest.mark.parametrize(
    "body, field",
    [
        ('[[obstacle]]\nshape = "cone"\n', "obstacle[0].shape"),
        ('[[obstacle]]\nshape = "sphere"\ncenter = [0, 0, 0]\n', "obstacle[0].radius"),
        ('[[obstacle]]\nshape = "sphere"\ncenter = [0, 0]\nradius = 1\n', "obstacle[0].center"),
        ('[[obstacle]]\nshape = "box"\ncenter = [0, 0, 0]\nsize = [1, 0, 1]\n', "obstacle[0].size"),
        ('[[obstacle]]\nshape = "capsule"\na = [0, 0, 0]\nb = [0, 0, 1]\nradius = -1\n', "obstacle[0].radius"),
        ('[[obstacle]]\nshape = "sphere"\ncenter = [0, 0, 0]\nradius = 1\nsize = [1, 1, 1]\n', "obstacle[0].size"),
        ('[[obstacle]]\nshape = "cylinder"\na = [0, 0, 0]\nradius = 0.1\n', "obstacle[0].b"),
        ('[[obstacle]]\nshape = "cylinder"\na = [0, 0, 0]\nb = [0, 0, 0]\nradius = 0.1\n', "obstacle[0].b"),
        ('[[obstacle]]\nshape = "cylinder"\na = [0, 0, 0]\nb = [0, 0, 1]\nradius = 0\n', "obstacle[0].radius"),
        ('[[obstacle]]\nshape = "cylinder"\na = [0, 0]\nb = [0, 0, 1]\nradius = 0.1\n', "obstacle[0].a"),
        (
            '[[obstacle]]\nshape = "cylinder"\na = [0, 0, 0]\nb = [0, 0, 1]\nradius = 0.1\nrpy = [0, 0, 0]\n',
            "obstacle[0].rpy",
        ),
        ('[[obstacle]]\nshape = "cylinder"\na = [0, 0, 0]\nb = [0, 0, 2e3]\nradius = 0.1\n', "obstacle[0].b"),
        ("[collision]\nmargin = -0.1\n", "collision.margin"),
        ('[[collision.link]]\nname = "l1"\nspheres = [[0, 0, 0, 0]]\n', "collision.link[0].spheres[0][3]"),
        ('[[collision.link]]\nname = "l1"\nspheres = []\n', "collision.link[0].spheres"),
        ("[[motion.via]]\ntolerance = 0.1\n", "motion.via[0].q"),
        ('[[motion.via]]\nq = [0, "pi/"]\n', "motion.via[0].q[1]"),
        ("[[motion.via]]\nq = [0, 0, 0]\ntolerance = -1\n", "motion.via[0].tolerance"),
        ("[[motion.via]]\nq = [0, 0, 0]\nspeed = 1\n", "motion.via[0].speed"),
    ],
)
def test_bad_obstacle_via_and_collision_keys_name_the_field(tmp_path: Path, body: str, field: str) -> None:
    path = tmp_path / "bad.toml"
    text = f'robot = "{ARM}"\n[motion]\nstart = [0, 0, 0]\ngoal = [1, 0, 0]\n{body}'
    if body.startswith("[[motion.via]]"):  # a sub-table of [motion]: written inside it
        text = f'robot = "{ARM}"\n[motion]\nstart = [0, 0, 0]\ngoal = [1, 0, 0]\n' + body
    path.write_text(text)
    with pytest.raises(TaskError) as info:
        load_task(path)
    assert str(path) in str(info.value) and f"{field}:" in str(info.value)
