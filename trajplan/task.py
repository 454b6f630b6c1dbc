"""TOML task file → `Task`: ends, limits, criterion weights, payload and GA settings (method §1, §5 of the README).

A task is validated strictly, once, when it is read: an unknown key at any level, a wrong type or length, or a
value out of range raises `TaskError` naming the file and the dotted field (``limits.velocity[1]``). Per-joint
vectors may be written before the joint names are known (a list in chain order, or a table keyed by joint name);
they are kept as `JointValues` and checked against the robot's joints by `JointValues.resolve`.

Joint values may be numbers or tiny expressions in ``pi`` (``"2*pi/3"``, ``"-(pi/6)"``, ``"90*deg"``): numbers,
``pi``, ``deg`` (π/180), unary ``+``/``-``, ``* / + -`` and parentheses, parsed by `ast.parse` and walked against
that whitelist; nothing is ever passed to ``eval``.
"""

from __future__ import annotations

import ast
import hashlib
import math
import operator
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from dataclasses import field as dataclass_field
from pathlib import Path
from typing import Any, Literal, cast, get_args

import numpy as np

from trajplan.errors import TaskError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised only on Python 3.10
    import tomli as tomllib

PlotFormat = Literal["png", "svg", "pdf"]
# The survival rules of the genetic search, as `trajplan.genetic.Survival` defines them. Mirrored, not imported:
# the module map lets this module import only `trajplan.errors`, and the GA, generic, imports no trajplan module.
# tests/unit/test_task.py checks that the two Literals agree, so a new rule cannot be added to one of them only.
Survival = Literal["plus", "generational"]
# The end conditions of a profile, as `trajplan.profile.Ends` defines them (mirrored for the same reason; the same
# test checks that they agree): at rest with zero acceleration, or at rest only (the thesis's profile).
Ends = Literal["velocity", "acceleration"]

# Defaults of the optional keys. The GA values are the thesis's (Bendali 2012, §3.3.3 and §4.1: five knots,
# three of them free; crossover 65 %, mutation 4 %).
DEFAULT_GRAVITY = (0.0, 0.0, -9.81)  # m/s², base frame
DEFAULT_ALPHA = 1.0  # weight of time in the criterion, 1 = minimum time (eq. 3.14)
DEFAULT_BETA = 1.0  # share of quadratic effort vs quadratic power (eq. 3.14)
DEFAULT_KNOTS = 5  # control points per spline, ends included
# The search's budget, alone (refine = false, the thesis's method) and before the refinement (the default), where
# it only has to find the basin: see the README's convergence study.
DEFAULT_POPULATION = 200  # individuals (the thesis: 100)
DEFAULT_GENERATIONS = 400  # generations, at most
DEFAULT_STALL_GENERATIONS = 100  # generations without improvement of the best before stopping
REFINED_POPULATION = 40  # individuals, when the refinement follows
REFINED_GENERATIONS = 60  # generations at most, when the refinement follows
REFINED_STALL_GENERATIONS = 20  # generations without improvement, when the refinement follows
DEFAULT_REFINE = True  # the local refinement after the search (README §Refinement)
DEFAULT_REFINE_TOLERANCE = 1e-3  # relative gain in J below which the knots stop doubling
DEFAULT_REFINE_KNOTS = 17  # the finest refinement spline, knots per joint (9, 17, 33: 2^k + 1)
DEFAULT_CROSSOVER = 0.65  # probability per mating
DEFAULT_MUTATION = 0.04  # probability per gene
DEFAULT_ELITISM = 2  # best individuals copied unchanged into the next generation (generational survival)
# "plus": the best distinct individuals of parents and children survive (the best is never lost);
# "generational": children replace the parents but for the `elitism` best.
DEFAULT_SURVIVAL: Survival = "plus"
DEFAULT_SAMPLES = 101  # ξ samples (odd, for composite Simpson)
DEFAULT_SEED = 0  # seed of np.random.default_rng
DEFAULT_OUTPUT_ROOT = Path("outputs")  # relative to the working directory; the task's name is appended
DEFAULT_FORMAT: PlotFormat = "png"

PLOT_FORMATS: tuple[PlotFormat, ...] = ("png", "svg", "pdf")
DEFAULT_ENDS: Ends = "acceleration"  # q̇ = q̈ = 0 at t = 0 and T: what a controller can follow (README, ends)

_SAFE_NAME = re.compile(r"[A-Za-z0-9._-]+")
_EXPRESSION = "a number or an expression in pi (numbers, pi, deg, unary + -, * / + - and parentheses)"
# Bounds checked on the text before Python's parser sees it: its recursion (and the walk's) grows with the nesting,
# and 500 parentheses or 10^5 unary minus signs would exhaust the stack. A joint value needs neither: the thesis's
# longest is "-7*pi/36".
MAX_EXPRESSION_CHARS = 200  # characters of an expression, as written
MAX_EXPRESSION_DEPTH = 32  # nesting of parentheses and unary signs, e.g. "-(-(1))" is 4 deep
MAX_SHOWN_CHARS = 80  # characters of a user's value echoed in an error message, ellipsis included
# Upper bounds of the optimizer's sizes: beyond them a solve is hours long or its arrays do not fit in any memory
# (the memory of a task within them is checked against the machine by `trajplan.budget`).
MAX_KNOTS = 64  # control points per spline of the search (its defaults are 5; 13 already stalls it, README)
# The refinement's finest spline: at 257 knots 6 joints give 1531 SLSQP variables, and one evaluation of the
# stage's model takes 3 s and 0.9 GB (measured on the PUMA 560); SLSQP's work per iteration grows as n² to n³.
MAX_REFINE_KNOTS = 257  # knots per joint, ends included (2^8 + 1)
MAX_POPULATION = 100_000  # individuals per generation
MAX_GENERATIONS = 1_000_000  # generations (and stall generations)
MAX_SAMPLES = 100_001  # ξ samples of the search's grid (the dense re-check has ten times as many)
MAX_SEED = 2**63 - 1  # the largest TOML integer; --seed 10^20 would pass, and fail in the HDF5 writer after the solve
_TOP_KEYS = (
    "name",
    "description",
    "robot",
    "tip_link",
    "gravity",
    "motion",
    "limits_file",
    "limits",
    "dynamics",
    "payload",
    "objective",
    "optimizer",
    "output",
    "reference",
    "obstacle",
    "collision",
)
_OPTIMIZER_KEYS = (
    "knots",
    "path_knots",
    "motion_knots",
    "population",
    "generations",
    "stall_generations",
    "crossover",
    "mutation",
    "elitism",
    "survival",
    "samples",
    "seed",
    "refine",
    "refine_tolerance",
    "refine_knots",
)
# The search's budget follows ``refine`` unless set: these keys take the defaults of the mode chosen.
_SEARCH_BUDGET_KEYS = ("population", "generations", "stall_generations")


# ---------------------------------------------------------------------------------------------------- data objects


@dataclass(frozen=True, eq=False)
class JointValues:
    """A per-joint vector as the task file writes it: a list in chain order (``names`` None) or a table by joint name.

    Values are in SI units (rad or m, rad/s …); ``inf`` where the file removes a limit with ``"inf"``.
    """

    field: str  # dotted TOML path, e.g. "limits.velocity"
    names: tuple[str, ...] | None  # joint names of a table, None for a list
    values: tuple[float, ...]
    every_joint: bool = False  # a single value written for all joints (``acceleration = 10``)

    def resolve(
        self,
        joint_names: Sequence[str],
        path: Path,
        default: np.ndarray | None = None,
        partial: bool = False,
    ) -> np.ndarray:
        """Return the values in chain order, shape (n_dof,), once the robot's joint names are known.

        Parameters
        ----------
        joint_names : sequence of str
            The robot's actuated joints, base to tip.
        path : Path
            The task file, for error messages (``Task.path``).
        default : array, shape (n_dof,), optional
            Values of the joints a partial table does not name (the robot's own limits, say).
        partial : bool
            Whether a table may name a subset of the joints; a list must always give them all.

        Returns
        -------
        array, shape (n_dof,)
            A new float array.

        Raises
        ------
        TaskError
            A list of the wrong length, a table naming an unknown joint, or (unless ``partial``) missing one.
        """
        n_dof = len(joint_names)
        listing = ", ".join(joint_names)
        if self.every_joint:
            return np.full(n_dof, self.values[0])
        if self.names is None:
            if len(self.values) != n_dof:
                raise TaskError(
                    path, self.field, f"{n_dof} values (one per joint: {listing})", _shown(list(self.values))
                )
            return np.array(self.values, dtype=float)
        unknown = [name for name in self.names if name not in joint_names]
        if unknown:
            raise TaskError(path, self.field, f"only joints of the robot ({listing})", _shown(unknown[0]))
        missing = [name for name in joint_names if name not in self.names]
        if missing and not partial:
            raise TaskError(path, self.field, f"a value for every joint ({listing}); missing {', '.join(missing)}")
        if missing and default is None:
            raise ValueError(f"{self.field}: a partial table needs a default")
        out = np.array(default, dtype=float) if missing else np.empty(n_dof)
        given = dict(zip(self.names, self.values, strict=True))
        for i, name in enumerate(joint_names):  # loop over joints, not samples
            if name in given:
                out[i] = given[name]
        return out


@dataclass(frozen=True, eq=False)
class LimitOverrides:
    """Per-joint limits that override the robot's (method §1): None where the file leaves the robot's value.

    Units: velocity rad/s or m/s, acceleration rad/s² or m/s², jerk rad/s³ or m/s³, effort N·m or N, lower and
    upper rad or m. ``inf`` removes a velocity, acceleration or jerk limit (``-inf``/``inf`` a position limit).
    """

    velocity: JointValues | None = None
    acceleration: JointValues | None = None
    jerk: JointValues | None = None
    effort: JointValues | None = None
    lower: JointValues | None = None
    upper: JointValues | None = None

    def resolve_position(
        self, joint_names: Sequence[str], path: Path, lower: np.ndarray, upper: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Return the position bounds (lower, upper), shape (n_dof,) each, after the task's overrides.

        ``lower`` and ``upper`` are the robot's bounds; a partial table overrides only the joints it names. The
        check lower < upper is repeated here because an override may cross a bound the file does not show.

        Raises
        ------
        TaskError
            On ``limits.lower`` when a joint's lower bound is not below its upper bound.
        """
        low = lower if self.lower is None else self.lower.resolve(joint_names, path, lower, partial=True)
        high = upper if self.upper is None else self.upper.resolve(joint_names, path, upper, partial=True)
        crossed = np.flatnonzero(~(low < high))
        if crossed.size:
            i = int(crossed[0])
            raise TaskError(
                path,
                "limits.lower",
                f"lower < upper for joint {joint_names[i]!r} (upper is {high[i]!r})",
                float(low[i]),
            )
        return np.asarray(low, dtype=float), np.asarray(high, dtype=float)


@dataclass(frozen=True, eq=False)
class LimitsFile:
    """Limits read from a MoveIt ``joint_limits.yaml`` (``limits_file``): tables keyed by joint name.

    The file may name joints the robot's chain does not hold (fingers, other arms): `trajplan.problem` uses the
    ones it has and reports the others.
    """

    path: Path  # absolute
    limits: LimitOverrides  # every entry a table by joint name (None where no joint has that limit)


@dataclass(frozen=True, eq=False)
class DynamicsOverrides:
    """Per-joint terms added to the robot's dynamics (method §1): None where the file leaves the robot's value.

    Units: armature kg·m² or kg (reflected rotor inertia), coulomb N·m or N, viscous N·m·s/rad or N·s/m.
    """

    armature: JointValues | None = None
    coulomb: JointValues | None = None
    viscous: JointValues | None = None


@dataclass(frozen=True, eq=False)
class Payload:
    """A rigid body fixed to the tip link (method §6), in the tip link's frame. Arrays are read-only."""

    mass: float  # kg
    com: np.ndarray  # (3,) m, centre of mass in the tip link's frame
    inertia: np.ndarray  # (3, 3) kg·m², about the centre of mass, in the tip link's axes


@dataclass(frozen=True, eq=False)
class Objective:
    """Weights of the criterion J (Bendali 2012, eq. 3.14): α for time, β for effort vs power."""

    alpha: float = DEFAULT_ALPHA
    beta: float = DEFAULT_BETA


@dataclass(frozen=True, eq=False)
class OptimizerSettings:
    """Settings of the genetic search (Bendali 2012, §3.3.3) and of the ξ grid.

    ``path_knots`` and ``motion_knots`` count every control point of the path and motion splines, ends included
    (so ``path_knots - 2`` free ordinates per joint, ``motion_knots - 2`` free motion ordinates; §3.3.2).
    Use `with_overrides` rather than `dataclasses.replace` to change them: it validates the new values.
    """

    knots: int = DEFAULT_KNOTS
    path_knots: int = DEFAULT_KNOTS
    motion_knots: int = DEFAULT_KNOTS
    population: int = REFINED_POPULATION
    generations: int = REFINED_GENERATIONS
    stall_generations: int = REFINED_STALL_GENERATIONS
    crossover: float = DEFAULT_CROSSOVER
    mutation: float = DEFAULT_MUTATION
    elitism: int = DEFAULT_ELITISM
    survival: Survival = DEFAULT_SURVIVAL
    samples: int = DEFAULT_SAMPLES
    seed: int = DEFAULT_SEED
    refine: bool = DEFAULT_REFINE
    refine_tolerance: float = DEFAULT_REFINE_TOLERANCE
    refine_knots: int = DEFAULT_REFINE_KNOTS
    # Keys set explicitly (in the file, or by an earlier override): path_knots and motion_knots follow an
    # overridden ``knots`` only if they are not in this set.
    explicit: frozenset[str] = dataclass_field(default_factory=frozenset)


@dataclass(frozen=True, eq=False)
class OutputSettings:
    """Where results go and in which plot format."""

    directory: Path  # relative to the working directory when defaulted, absolute when the file gives it
    format: PlotFormat = DEFAULT_FORMAT


@dataclass(frozen=True, eq=False)
class Reference:
    """A published result for this task, to compare against (e.g. the thesis's tables)."""

    source: str
    T: float | None = None  # s, transfer time
    J: float | None = None  # criterion value (eq. 3.14)


ObstacleShape = Literal["sphere", "box", "capsule"]
DEFAULT_MARGIN = 0.01  # m: the clearance every robot body keeps from every obstacle ([collision] margin)
MAX_VIA_POINTS = 64  # via points per task (each adds a fixed knot per path segment and a variable to the refinement)
MAX_OBSTACLES = 1000  # obstacles per task (the distance matrix is primitives × obstacles at every sample)
MAX_LINK_SPHERES = 1000  # spheres of one [[collision.link]]


@dataclass(frozen=True, eq=False)
class ViaPoint:
    """A configuration the path passes through, in motion, at a time the optimiser chooses (``[[motion.via]]``)."""

    field: str  # "motion.via[k]", k from 0 in file order
    q: JointValues  # rad or m
    tolerance: JointValues | None  # rad or m per joint, ≥ 0; None: exact


@dataclass(frozen=True, eq=False)
class Obstacle:
    """A fixed obstacle in the robot's base frame (``[[obstacle]]``); the keys its shape does not use are None."""

    field: str  # "obstacle[k]"
    shape: ObstacleShape
    center: np.ndarray | None = None  # (3,) m: sphere, box
    radius: float | None = None  # m: sphere, capsule
    size: np.ndarray | None = None  # (3,) m, edge lengths: box
    rpy: np.ndarray | None = None  # (3,) rad, roll-pitch-yaw of the box's axes (URDF's convention): box
    a: np.ndarray | None = None  # (3,) m, the axis's ends: capsule
    b: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class LinkSpheres:
    """Spheres that stand for one link's geometry (``[[collision.link]]``), replacing its URDF primitives."""

    field: str  # "collision.link[k]"
    name: str
    spheres: np.ndarray  # (n, 4): x, y, z in the link's frame (m) and the radius (m, > 0)


@dataclass(frozen=True, eq=False)
class CollisionSettings:
    """``[collision]``: the clearance kept from the obstacles and the links' geometry given in the task."""

    margin: float = DEFAULT_MARGIN  # m, ≥ 0
    links: tuple[LinkSpheres, ...] = ()


@dataclass(frozen=True, eq=False)
class Task:
    """One point-to-point planning problem, validated (method §1). Arrays are read-only."""

    path: Path  # the task file, as given (error messages name it)
    text: str  # the TOML text as read, for hashing and for batch workers
    name: str  # a safe folder name: letters, digits, - _ .
    description: str
    robot_path: Path  # absolute path of the URDF
    tip_link: str | None  # None: the robot's last actuated link (decided by the robot loader)
    gravity: np.ndarray  # (3,) m/s², in the base frame
    start: JointValues  # rad or m
    goal: JointValues  # rad or m
    ends: Ends  # end conditions of the motion (``motion.ends``)
    limits_file: LimitsFile | None  # MoveIt limits, between the robot's and the task's own [limits]
    limits: LimitOverrides
    dynamics: DynamicsOverrides
    payload: Payload | None
    objective: Objective
    optimizer: OptimizerSettings
    output: OutputSettings
    reference: Reference | None
    via: tuple[ViaPoint, ...] = ()  # in the order they are passed
    obstacles: tuple[Obstacle, ...] = ()
    collision: CollisionSettings = CollisionSettings()


# --------------------------------------------------------------------------------------------------- public functions


def load_task(path: Path | str) -> Task:
    """Read and validate a task file.

    Parameters
    ----------
    path : Path or str
        The TOML file. Relative paths inside it (robot, output directory) are resolved against its folder.

    Returns
    -------
    Task

    Raises
    ------
    TaskError
        The file is missing or unreadable, is not valid TOML (the message gives line and column), or breaks a rule.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as err:
        raise TaskError(path, "file", "an existing task file (TOML)", str(path)) from err
    except (OSError, UnicodeDecodeError) as err:
        raise TaskError(path, "file", "a readable UTF-8 task file (TOML)", f"{type(err).__name__}: {err}") from err
    return parse_task(text, path)


def parse_task(text: str, path: Path) -> Task:
    """Validate the TOML text of a task file; ``path`` names it in errors and anchors its relative paths.

    Parameters
    ----------
    text : str
        The TOML document.
    path : Path
        Where the text came from (it need not exist; the robot file must, relative to ``path.parent``).

    Returns
    -------
    Task

    Raises
    ------
    TaskError
        Malformed TOML (field ``line L, column C``) or a rule broken (the dotted field).
    """
    path = Path(path)
    try:
        doc = tomllib.loads(text, parse_float=_toml_float)
    except tomllib.TOMLDecodeError as err:
        raise TaskError(path, *_decode_error_place(str(err))) from err
    except RecursionError as err:  # tomllib recurses once per nested array or inline table
        raise TaskError(path, "document", "valid TOML whose arrays and inline tables nest less deeply") from err
    except ValueError as err:  # tomllib lets int()'s own refusal through: an integer of over 4300 digits
        raise TaskError(path, "document", "valid TOML", _shown(str(err))) from err
    folder = path.parent

    _check_keys(doc, _TOP_KEYS, "", path)
    name = _name(doc, path)
    description = _string(doc, "description", "", path) or ""
    robot = _string(doc, "robot", None, path)
    if robot is None:
        raise TaskError(path, "robot", "the path of the robot's URDF file (required)")
    robot_path = (folder / robot).resolve()
    if not robot_path.is_file():
        raise TaskError(path, "robot", "an existing URDF file", _shown(robot))
    tip_link = _string(doc, "tip_link", None, path)
    if tip_link == "":
        raise TaskError(path, "tip_link", "a link name", _shown(tip_link))
    gravity = _vector(doc, "gravity", 3, DEFAULT_GRAVITY, path, "gravity")

    motion = _table(doc, "motion", path, required=True)
    _check_keys(motion, ("start", "goal", "ends", "via"), "motion", path)
    start, goal = (_motion_end(motion, key, path) for key in ("start", "goal"))
    if start.names is None and goal.names is None and len(start.values) != len(goal.values):
        raise TaskError(
            path, "motion.goal", f"{len(start.values)} values (as many as motion.start)", _shown(list(goal.values))
        )
    ends = motion.get("ends", DEFAULT_ENDS)
    if ends not in get_args(Ends):
        raise TaskError(
            path, "motion.ends", '"acceleration" (q̇ = q̈ = 0 at both ends) or "velocity" (q̇ = 0)', _shown(ends)
        )

    return Task(
        path=path,
        text=text,
        name=name,
        description=description,
        robot_path=robot_path,
        tip_link=tip_link,
        gravity=gravity,
        start=start,
        goal=goal,
        ends=ends,
        limits_file=_limits_file(doc, folder, path),
        limits=_limits(_table(doc, "limits", path), path),
        dynamics=_dynamics(_table(doc, "dynamics", path), path),
        payload=_payload(doc, path),
        objective=_objective(_table(doc, "objective", path), path),
        optimizer=_optimizer(_table(doc, "optimizer", path), path, frozenset()),
        output=_output(_table(doc, "output", path), name, folder, path),
        reference=_reference(doc, path),
        via=_via_points(motion, path),
        obstacles=_obstacles(doc, path),
        collision=_collision(_table(doc, "collision", path), path),
    )


def with_overrides(task: Task, **overrides: int | float | None) -> Task:
    """Return ``task`` with some optimizer settings replaced (command-line options), validated like the file.

    Parameters
    ----------
    task : Task
    **overrides
        Any of the ``[optimizer]`` keys (``population=40, seed=3``…). None means "not given" and is ignored.
        When ``knots`` changes, ``path_knots`` and ``motion_knots`` follow unless the file set them.

    Returns
    -------
    Task

    Raises
    ------
    TaskError
        A value breaks the rule of its key (field ``optimizer.<key>``).
    TypeError
        A keyword that is not an optimizer setting (a bug in the caller).
    """
    given = {key: value for key, value in overrides.items() if value is not None}
    unknown = sorted(set(given) - set(_OPTIMIZER_KEYS))
    if unknown:
        raise TypeError(f"with_overrides() got unexpected optimizer settings: {', '.join(unknown)}")
    current = task.optimizer
    raw: dict[str, Any] = {key: getattr(current, key) for key in _OPTIMIZER_KEYS}
    raw.update(given)
    if "knots" in given:
        for key in ("path_knots", "motion_knots"):
            if key not in current.explicit and key not in given:
                raw[key] = given["knots"]
    if "refine" in given:  # the search's budget follows the mode unless it was set
        for key in _SEARCH_BUDGET_KEYS:
            if key not in current.explicit and key not in given:
                del raw[key]
    # Validate every key again (not only the given ones): cross-rules such as elitism < population involve both.
    settings = _optimizer(raw, task.path, current.explicit | frozenset(given), explicit_from_raw=False)
    return replace(task, optimizer=settings)


def task_hash(task: Task) -> str:
    """Return the SHA-256 (hex) of the task file's text, to recognise an unchanged task (``--resume``).

    Command-line overrides are not part of the text: a caller that applies them should hash them too.
    """
    return hashlib.sha256(task.text.encode("utf-8")).hexdigest()


def parse_expression(text: str) -> float:
    """Evaluate a tiny arithmetic expression: numbers, ``pi``, ``deg`` (π/180), unary ``+ -``, ``* / + -``, parentheses.

    The text is parsed by Python's own parser (`ast.parse` in ``"eval"`` mode), so operators associate to the
    left and ``* /`` bind tighter than ``+ -`` exactly as in Python, and ``"2*pi/3"`` gives exactly
    ``2 * math.pi / 3``. The tree is then walked against a whitelist; nothing is ever passed to ``eval``. The
    text's length and nesting are bounded (MAX_EXPRESSION_CHARS, MAX_EXPRESSION_DEPTH) before it is parsed, and
    every number and intermediate value must be finite: an overflow never turns into "no limit".

    Raises
    ------
    ExpressionBoundError
        The text is too long or too deeply nested, or a value overflows (a `ValueError`).
    ValueError
        Anything else (names other than ``pi`` and ``deg``, calls, attributes, ``**``, a division by zero, an empty
        string).
    """
    if len(text) > MAX_EXPRESSION_CHARS:
        raise ExpressionBoundError(f"an expression of at most {MAX_EXPRESSION_CHARS} characters")
    source = _normalised(text)
    if "#" in source:
        # The one token Python's parser drops without a trace in the tree: "pi # x" would read as pi.
        raise ValueError("unexpected '#'")
    if _nesting(source) > MAX_EXPRESSION_DEPTH:
        raise ExpressionBoundError(_TOO_DEEP)
    try:
        tree = ast.parse(source, mode="eval")
        return _evaluate(tree.body, source)
    except SyntaxError as err:
        raise ValueError(f"not an expression: {_shown(text)!r} ({err.msg})") from err
    except (RecursionError, MemoryError) as err:
        # A safety net: the bounds above keep the parser and the walk far from the stack's end. CPython's parser
        # reports nesting deeper than its stack as MemoryError; the walk recurses once per node.
        raise ExpressionBoundError(_TOO_DEEP) from err


class ExpressionBoundError(ValueError):
    """An expression breaks a bound of `parse_expression`; the message says what was expected."""


# ------------------------------------------------------------------------------------------------ expression walker

# The grammar's numbers: ASCII digits, an optional point and exponent. Python's parser also reads hexadecimal,
# octal and binary literals, "1_000", "1j" and (NFKC-normalised) full-width "ｐｉ"; each leaf's source text is
# matched again here so that the grammar stays exactly this one. \d would accept other scripts' digits.
_NUMBER = re.compile(r"(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_TOKEN = re.compile(r"\s*(?:([0-9.]+(?:[eE][+-]?[0-9]+)?|[A-Za-z_]\w*)|(.))")
_BINARY: dict[type[ast.operator], Callable[[float, float], float]] = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
}
_NAMES = {"pi": math.pi, "deg": math.pi / 180.0}  # the grammar's names: "90*deg" is π/2
_TOO_DEEP = f"an expression nested at most {MAX_EXPRESSION_DEPTH} deep (parentheses and unary signs)"
_OVERFLOW = 'an expression whose values are all finite (only "inf" itself means no limit)'
_OVERFLOW_NUMBER = 'a number within the range of a float (only "inf" itself means no limit)'


def _normalised(text: str) -> str:
    """Return ``text`` as one line, without leading zeros, so that Python's parser reads what the grammar allows.

    The grammar allows any whitespace between tokens (Python's parser refuses a leading space or a line break
    outside parentheses) and integers written with leading zeros such as ``"05"`` (Python refuses them, as
    octal look-alikes). A zero is dropped only at the start of a number: not after a digit, a letter (an
    exponent or a name) or a decimal point.
    """
    one_line = re.sub(r"\s+", " ", text).strip()
    return re.sub(r"(?<![0-9A-Za-z_.])0+(?=[0-9])", "", one_line)


def _nesting(source: str) -> int:
    """Return the deepest nesting of parentheses and unary signs in ``source``, read token by token, no recursion.

    Each open parenthesis counts one level, and so does each unary sign until the operand it applies to is
    complete (a number, a name or a parenthesised group): ``"-(-(1))"`` is 4 deep, ``"-1 - -1"`` 1 deep. It bounds
    the depth of the tree `ast.parse` would build from unary operators and parentheses; a text that is not an
    expression is left to the parser to refuse.
    """
    signs = [0]  # unary signs pending at each open parenthesis level, outermost first
    deepest, operand_expected = 0, True
    for atom, other in _TOKEN.findall(source):
        if atom:
            signs[-1], operand_expected = 0, False
        elif other == "(":
            signs.append(0)
            operand_expected = True
        elif other == ")" and len(signs) > 1:
            signs.pop()
            signs[-1], operand_expected = 0, False
        elif other in "+-" and operand_expected:
            signs[-1] += 1
        elif other in "+-*/":
            operand_expected = True
        deepest = max(deepest, len(signs) - 1 + sum(signs))
    return deepest


def _evaluate(node: ast.expr, source: str) -> float:
    """Return the value of a whitelisted node: a number, ``pi`` or ``deg``, unary ``+ -`` or binary ``+ - * /``.

    ``source`` is the text ``node`` was parsed from (for the leaves' spelling and for error messages).

    Raises
    ------
    ExpressionBoundError
        A number or an operation's result is not finite (``"1e999"``, ``"1e308*10"``, ``"1/(1e308*10)"``).
    ValueError
        Any other node (a name, call, attribute, subscript, lambda, comprehension, string, power …), or a
        division by zero.
    """
    if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
        left, right = _evaluate(node.left, source), _evaluate(node.right, source)
        if isinstance(node.op, ast.Div) and right == 0.0:
            raise ValueError("division by zero")
        return _finite(_BINARY[type(node.op)](left, right))
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.UAdd | ast.USub):
        value = _evaluate(node.operand, source)
        return -value if isinstance(node.op, ast.USub) else value
    spelling = ast.get_source_segment(source, node) or ""
    # A bool is an int to Python, and "True" a Constant: the spelling check refuses both.
    if isinstance(node, ast.Constant) and type(node.value) in (int, float) and _NUMBER.fullmatch(spelling):
        return _finite(float(spelling))  # as the grammar reads a number: float(int) would raise on 400 digits
    if isinstance(node, ast.Name) and spelling in _NAMES:
        return _NAMES[spelling]
    raise ValueError(f"unexpected {_shown(spelling or type(node).__name__)!r}")


def _finite(value: float) -> float:
    """``value`` when finite: an overflow to ±inf (or inf - inf = nan) must not silently remove a limit."""
    if not math.isfinite(value):
        raise ExpressionBoundError(_OVERFLOW)
    return value


@dataclass(frozen=True)
class _Cut:
    """A value's representation cut to MAX_SHOWN_CHARS: its repr is the cut text, as ``{got!r}`` prints it."""

    text: str

    def __repr__(self) -> str:
        return self.text


def _shown(value: object) -> object:
    """Return ``value`` for an error message, or a stand-in whose repr is cut to MAX_SHOWN_CHARS (with "…").

    A rejected million-character expression or a 10^5-element list must not be echoed whole to stderr.
    """
    text = repr(value)
    return value if len(text) <= MAX_SHOWN_CHARS else _Cut(text[: MAX_SHOWN_CHARS - 1] + "…")


# ----------------------------------------------------------------------------------------------------- validation

_Check = Callable[[float], bool]


def _decode_error_place(message: str) -> tuple[str, str, str]:
    """Split tomllib's ``"Invalid value (at line 3, column 7)"`` into (field, expected, got) for a TaskError."""
    match = re.search(r"\s*\(at line (\d+), column (\d+)\)\s*$", message)
    if match:
        return f"line {match.group(1)}, column {match.group(2)}", "valid TOML", message[: match.start()]
    match = re.search(r"\s*\(at end of document\)\s*$", message)
    if match:
        return "end of document", "valid TOML", message[: match.start()]
    return "document", "valid TOML", message


@dataclass(frozen=True)
class _Overflowed:
    """A TOML float whose spelling overflows (``1e999``): kept as written, so that no rule reads it as ``inf``.

    Every reader of a number refuses it (`_is_number` is false for it), and `_joint_value`, where ``inf`` means
    "no limit", names the overflow. Its repr is the spelling, as an error message shows it.
    """

    spelling: str

    def __repr__(self) -> str:
        return self.spelling


def _toml_float(spelling: str) -> float | _Overflowed:
    """tomllib's ``parse_float``: a float as Python reads it, but only ``inf`` itself may be infinite."""
    value = float(spelling)
    if math.isinf(value) and spelling.lstrip("+-") != "inf":
        return _Overflowed(spelling)
    return value


def _float(value: float) -> float:
    """A TOML number as a float; NaN for an integer too large for one (10^400), which every rule then refuses."""
    try:
        return float(value)
    except OverflowError:
        return math.nan


def _is_number(value: object) -> bool:
    # TOML's true/false are Python bools, which are ints: a boolean is never accepted as a number.
    return isinstance(value, int | float) and not isinstance(value, bool)


def _dotted(section: str, key: str) -> str:
    return f"{section}.{key}" if section else key


def _check_keys(table: Mapping[str, Any], allowed: Sequence[str], section: str, path: Path) -> None:
    """Reject the first key of ``table`` that is not in ``allowed`` (typos must not be ignored silently)."""
    for key in table:
        if key not in allowed:
            # The key is the user's text in the field too: cut there as well.
            name = key if len(key) <= MAX_SHOWN_CHARS else key[: MAX_SHOWN_CHARS - 1] + "…"
            raise TaskError(path, _dotted(section, name), f"a known key (one of: {', '.join(allowed)})", _shown(key))


def _table(doc: Mapping[str, Any], key: str, path: Path, required: bool = False) -> dict[str, Any]:
    if key not in doc:
        if required:
            raise TaskError(path, key, f"a [{key}] table (required)")
        return {}
    value = doc[key]
    if not isinstance(value, dict):
        raise TaskError(path, key, f"a [{key}] table", _shown(value))
    return value


def _string(doc: Mapping[str, Any], key: str, default: str | None, path: Path, section: str = "") -> str | None:
    if key not in doc:
        return default
    value = doc[key]
    if not isinstance(value, str):
        raise TaskError(path, _dotted(section, key), "a string", _shown(value))
    return value


def _name(doc: Mapping[str, Any], path: Path) -> str:
    name = _string(doc, "name", None, path)
    given = name is not None
    name = name if given else path.stem
    if not _SAFE_NAME.fullmatch(name) or name in (".", ".."):
        hint = "" if given else f" (the file's stem {name!r} is not one: set name)"
        raise TaskError(path, "name", f"a folder name of letters, digits, '-', '_' or '.'{hint}", _shown(name))
    return name


def _number(
    value: object, field_: str, path: Path, check: _Check = math.isfinite, expected: str = "a finite number"
) -> float:
    """Return a plain TOML number (no expression, no boolean) that passes ``check``."""
    if not _is_number(value) or not check(_float(cast(float, value))):
        raise TaskError(path, field_, expected, _shown(value))
    return float(cast(float, value))


def _vector(
    doc: Mapping[str, Any], key: str, size: int, default: Sequence[float], path: Path, field_: str
) -> np.ndarray:
    """Return ``doc[key]`` as ``size`` finite numbers (read-only array), or ``default`` when absent."""
    raw = doc.get(key, default)
    if not isinstance(raw, list | tuple) or len(raw) != size:
        raise TaskError(path, field_, f"a list of {size} numbers", _shown(raw))
    out = np.array([_number(x, f"{field_}[{k}]", path, expected="a finite number") for k, x in enumerate(raw)])
    out.setflags(write=False)
    return out


def _joint_value(raw: object, field_: str, path: Path, check: _Check, expected: str, allow_inf: bool) -> float:
    """Read one joint value: a number or a pi expression (or ``"inf"``/``"-inf"`` when allowed); check its range."""
    if isinstance(raw, str):
        word = raw.strip().lower()
        if allow_inf and word in ("inf", "+inf", "-inf"):
            value = -math.inf if word.startswith("-") else math.inf
        else:
            try:
                value = parse_expression(raw)
            except ExpressionBoundError as err:
                raise TaskError(path, field_, str(err), _shown(raw)) from err
            except (ValueError, OverflowError) as err:
                raise TaskError(path, field_, _EXPRESSION, _shown(raw)) from err
    elif isinstance(raw, _Overflowed):
        raise TaskError(path, field_, _OVERFLOW_NUMBER, raw)
    elif _is_number(raw):
        value = _float(cast(float, raw))
    else:
        raise TaskError(path, field_, _EXPRESSION, _shown(raw))
    # Written as "not check" so that NaN (TOML's nan) fails every rule.
    if not check(value):
        raise TaskError(path, field_, expected, _shown(raw))
    return value


def _joint_values(
    raw: object,
    field_: str,
    path: Path,
    check: _Check,
    expected: str,
    allow_inf: bool = False,
    every_joint: bool = False,
) -> JointValues:
    """Read a per-joint vector: a non-empty list (chain order) or a table keyed by joint name.

    With ``every_joint``, a single value (a number or an expression) stands for all the joints.
    """
    if every_joint and (isinstance(raw, str) or _is_number(raw)):
        return JointValues(
            field=field_,
            names=None,
            values=(_joint_value(raw, field_, path, check, expected, allow_inf),),
            every_joint=True,
        )
    if isinstance(raw, list) and raw:
        values = tuple(_joint_value(x, f"{field_}[{k}]", path, check, expected, allow_inf) for k, x in enumerate(raw))
        return JointValues(field=field_, names=None, values=values)
    if isinstance(raw, dict) and raw:
        values = tuple(_joint_value(x, f"{field_}.{name}", path, check, expected, allow_inf) for name, x in raw.items())
        return JointValues(field=field_, names=tuple(raw), values=values)
    shapes = "one value for every joint, " if every_joint else ""
    raise TaskError(
        path, field_, f"{shapes}a non-empty list (one value per joint) or a table keyed by joint name", _shown(raw)
    )


def _motion_end(motion: Mapping[str, Any], key: str, path: Path) -> JointValues:
    if key not in motion:
        raise TaskError(path, f"motion.{key}", "joint values (required)")
    return _joint_values(motion[key], f"motion.{key}", path, math.isfinite, f"a finite value: {_EXPRESSION}")


def _limits(table: Mapping[str, Any], path: Path) -> LimitOverrides:
    rates = ("velocity", "acceleration", "jerk")
    _check_keys(table, (*rates, "effort", "lower", "upper"), "limits", path)
    read: dict[str, JointValues | None] = dict.fromkeys(("effort", "lower", "upper", *rates))
    for key in rates:
        if key in table:
            # inf is allowed: it removes the robot's limit (T* then ignores that rate).
            read[key] = _joint_values(
                table[key],
                f"limits.{key}",
                path,
                lambda v: v > 0,
                'a positive number or "inf"',
                allow_inf=True,
                every_joint=True,
            )
    if "effort" in table:
        # Effort stays finite: the criterion divides torques by it (eq. 3.14) and every joint needs one (§1).
        read["effort"] = _joint_values(
            table["effort"],
            "limits.effort",
            path,
            lambda v: 0 < v < math.inf,
            "a positive finite number",
            allow_inf=True,
            every_joint=True,
        )
    if "lower" in table:
        read["lower"] = _joint_values(
            table["lower"],
            "limits.lower",
            path,
            lambda v: v < math.inf,
            f'{_EXPRESSION}, or "-inf"',
            allow_inf=True,
            every_joint=True,
        )
    if "upper" in table:
        read["upper"] = _joint_values(
            table["upper"],
            "limits.upper",
            path,
            lambda v: v > -math.inf,
            f'{_EXPRESSION}, or "inf"',
            allow_inf=True,
            every_joint=True,
        )
    _check_order(read["lower"], read["upper"], path)
    return LimitOverrides(**read)


# MoveIt's joint_limits.yaml (moveit_core's joint_limits_interface, as its setup assistant writes it): the keys of a
# joint's entry that trajplan reads, and those it knows and leaves (MoveIt's own planning-time settings).
_MOVEIT_LIMITS = {  # trajplan limit: (flag, value)
    "velocity": ("has_velocity_limits", "max_velocity"),
    "acceleration": ("has_acceleration_limits", "max_acceleration"),
    "jerk": ("has_jerk_limits", "max_jerk"),
    "effort": ("has_effort_limits", "max_effort"),
}
_MOVEIT_POSITION = ("has_position_limits", "min_position", "max_position")
_MOVEIT_LEFT = (
    "angle_wraps",
    "has_deceleration_limits",
    "max_deceleration",
    "has_soft_limits",
    "k_position",
    "k_velocity",
    "soft_lower_limit",
    "soft_upper_limit",
)
_MOVEIT_TOP = ("joint_limits", "default_velocity_scaling_factor", "default_acceleration_scaling_factor")
LIMITS_FILE_MAX_BYTES = 1_000_000  # bytes: a joint_limits.yaml is a few kB; refuse anything that is not one


def _limits_file(doc: Mapping[str, Any], folder: Path, path: Path) -> LimitsFile | None:
    """Read ``limits_file``: a MoveIt ``joint_limits.yaml`` relative to the task file (README, limits)."""
    name = _string(doc, "limits_file", None, path)
    if name is None:
        return None
    file = (folder / name).resolve()
    if not file.is_file():
        raise TaskError(path, "limits_file", "an existing MoveIt joint_limits.yaml file", _shown(name))
    if file.stat().st_size > LIMITS_FILE_MAX_BYTES:
        raise TaskError(path, "limits_file", f"a file of at most {LIMITS_FILE_MAX_BYTES} bytes", _shown(name))
    import yaml  # deferred: only tasks with a limits file pay for PyYAML's import

    try:
        data = yaml.safe_load(file.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        place = getattr(err, "problem_mark", None)
        where = f"line {place.line + 1}, column {place.column + 1}" if place is not None else "file"
        raise TaskError(file, where, "valid YAML", str(err).splitlines()[0][:80]) from err
    if not isinstance(data, dict) or not isinstance(data.get("joint_limits"), dict):
        raise TaskError(file, "joint_limits", "a mapping from joint names to their limits (MoveIt's format)")
    unknown = sorted(set(data) - set(_MOVEIT_TOP))
    if unknown:
        raise TaskError(file, unknown[0], f"only MoveIt's top-level keys ({', '.join(_MOVEIT_TOP)})")
    tables: dict[str, dict[str, float]] = {key: {} for key in (*_MOVEIT_LIMITS, "lower", "upper")}
    for joint, entry in data["joint_limits"].items():
        where = f"joint_limits.{str(joint)[:80]}"
        if not isinstance(entry, dict):
            raise TaskError(file, where, "a mapping of MoveIt limit keys", _shown(entry))
        known = (*(k for pair in _MOVEIT_LIMITS.values() for k in pair), *_MOVEIT_POSITION, *_MOVEIT_LEFT)
        extra = sorted(set(entry) - set(known))
        if extra:
            raise TaskError(file, f"{where}.{extra[0]}", f"one of MoveIt's keys ({', '.join(known)})")
        for kind, (flag, key) in _MOVEIT_LIMITS.items():
            if _flag(entry, flag, f"{where}.{flag}", file):
                if key not in entry:
                    raise TaskError(file, f"{where}.{key}", f"a value, since {flag} is true")
                tables[kind][str(joint)] = _number(
                    entry[key], f"{where}.{key}", file, lambda v: 0 < v < math.inf, "a positive finite number"
                )
        if (
            _flag(entry, "has_deceleration_limits", f"{where}.has_deceleration_limits", file)
            and "max_deceleration" in entry
        ):
            # trajplan's acceleration limit is symmetric: a stricter deceleration limit bounds both.
            deceleration = abs(
                _number(
                    entry["max_deceleration"], f"{where}.max_deceleration", file, lambda v: v != 0, "a non-zero number"
                )
            )
            tables["acceleration"][str(joint)] = min(tables["acceleration"].get(str(joint), math.inf), deceleration)
        if _flag(entry, "has_position_limits", f"{where}.has_position_limits", file):
            for bound, key in (("lower", "min_position"), ("upper", "max_position")):
                if key not in entry:
                    raise TaskError(file, f"{where}.{key}", "a value, since has_position_limits is true")
                tables[bound][str(joint)] = _number(entry[key], f"{where}.{key}", file)
    overrides = {
        kind: JointValues(field=f"limits_file ({file.name})", names=tuple(table), values=tuple(table.values()))
        for kind, table in tables.items()
        if table
    }
    return LimitsFile(path=file, limits=LimitOverrides(**overrides))


def _flag(entry: Mapping[str, Any], key: str, field_: str, path: Path) -> bool:
    value = entry.get(key, False)
    if not isinstance(value, bool):
        raise TaskError(path, field_, "true or false", _shown(value))
    return value


def _check_order(lower: JointValues | None, upper: JointValues | None, path: Path) -> None:
    """Check lower < upper wherever the file alone pairs them: same list index or same joint name.

    A list paired with a table, or a bound paired with the robot's, is checked by `LimitOverrides.resolve_position`.
    """
    if lower is None or upper is None or (lower.names is None) != (upper.names is None):
        return
    if lower.names is None:
        # Lists of different lengths are reported by `JointValues.resolve`, which knows how many joints there are.
        pairs = [(f"[{k}]", low, high) for k, (low, high) in enumerate(zip(lower.values, upper.values, strict=False))]
    else:
        highs = dict(zip(upper.names, upper.values, strict=True))
        pairs = [(f".{n}", low, highs[n]) for n, low in zip(lower.names, lower.values, strict=True) if n in highs]
    for suffix, low, high in pairs:
        if not low < high:
            raise TaskError(path, f"limits.lower{suffix}", f"a value below limits.upper{suffix} ({high!r})", low)


def _dynamics(table: Mapping[str, Any], path: Path) -> DynamicsOverrides:
    keys = ("armature", "coulomb", "viscous")
    _check_keys(table, keys, "dynamics", path)
    return DynamicsOverrides(
        **{
            key: _joint_values(table[key], f"dynamics.{key}", path, lambda v: 0 <= v < math.inf, "a finite number ≥ 0")
            for key in keys
            if key in table
        }
    )


def _array_of_tables(doc: Mapping[str, Any], key: str, field_: str, path: Path, maximum: int) -> list[dict[str, Any]]:
    """An array of tables (``[[motion.via]]``), at most ``maximum`` of them; [] when absent."""
    raw = doc.get(key, [])
    if not isinstance(raw, list) or not all(isinstance(entry, dict) for entry in raw):
        raise TaskError(path, field_, f"an array of tables ([[{field_}]])", _shown(raw))
    if len(raw) > maximum:
        raise TaskError(path, field_, f"at most {maximum} entries", len(raw))
    return raw


def _via_points(motion: Mapping[str, Any], path: Path) -> tuple[ViaPoint, ...]:
    """``[[motion.via]]``: ``q`` (joint values, required) and ``tolerance`` (≥ 0 per joint or one for all)."""
    points = []
    for k, entry in enumerate(_array_of_tables(motion, "via", "motion.via", path, MAX_VIA_POINTS)):
        field_ = f"motion.via[{k}]"
        _check_keys(entry, ("q", "tolerance"), field_, path)
        if "q" not in entry:
            raise TaskError(path, f"{field_}.q", "joint values (required)")
        q = _joint_values(entry["q"], f"{field_}.q", path, math.isfinite, f"a finite value: {_EXPRESSION}")
        tolerance = None
        if "tolerance" in entry:
            tolerance = _joint_values(
                entry["tolerance"],
                f"{field_}.tolerance",
                path,
                lambda v: 0 <= v < math.inf,
                "a finite number ≥ 0 (rad or m)",
                every_joint=True,
            )
        points.append(ViaPoint(field=field_, q=q, tolerance=tolerance))
    return tuple(points)


_OBSTACLE_KEYS: dict[str, tuple[str, ...]] = {
    "sphere": ("center", "radius"),
    "box": ("center", "size", "rpy"),
    "capsule": ("a", "b", "radius"),
}


def _obstacles(doc: Mapping[str, Any], path: Path) -> tuple[Obstacle, ...]:
    """``[[obstacle]]``: a sphere (center, radius), a box (center, size, rpy) or a capsule (a, b, radius), in m."""
    obstacles = []
    for k, entry in enumerate(_array_of_tables(doc, "obstacle", "obstacle", path, MAX_OBSTACLES)):
        field_ = f"obstacle[{k}]"
        shape = entry.get("shape")
        if shape not in _OBSTACLE_KEYS:
            raise TaskError(path, f"{field_}.shape", '"sphere", "box" or "capsule"', _shown(shape))
        keys = _OBSTACLE_KEYS[shape]
        _check_keys(entry, ("shape", *keys), field_, path)
        for key in keys:
            if key not in entry and key != "rpy":
                raise TaskError(path, f"{field_}.{key}", f"a value (required for a {shape})")
        read: dict[str, Any] = {}
        for key in ("center", "a", "b", "rpy", "size"):
            if key in keys and (key in entry or key == "rpy"):
                read[key] = _vector(entry, key, 3, (0.0, 0.0, 0.0), path, f"{field_}.{key}")
        if "size" in read and not np.all(read["size"] > 0):
            raise TaskError(path, f"{field_}.size", "3 edge lengths > 0 (m)", _shown(list(read["size"])))
        if "radius" in keys:
            read["radius"] = _number(
                entry["radius"], f"{field_}.radius", path, lambda v: 0 < v < math.inf, "a finite number > 0 (m)"
            )
        obstacles.append(Obstacle(field=field_, shape=shape, **read))
    return tuple(obstacles)


def _collision(table: Mapping[str, Any], path: Path) -> CollisionSettings:
    """``[collision]``: ``margin`` (m, ≥ 0) and ``[[collision.link]]`` spheres (name, spheres = [[x, y, z, r], …])."""
    _check_keys(table, ("margin", "link"), "collision", path)
    margin = DEFAULT_MARGIN
    if "margin" in table:
        margin = _number(
            table["margin"], "collision.margin", path, lambda v: 0 <= v < math.inf, "a finite number ≥ 0 (m)"
        )
    links, named = [], set()
    for k, entry in enumerate(_array_of_tables(table, "link", "collision.link", path, MAX_OBSTACLES)):
        field_ = f"collision.link[{k}]"
        _check_keys(entry, ("name", "spheres"), field_, path)
        name = _string(entry, "name", None, path, field_)
        if not name:
            raise TaskError(path, f"{field_}.name", "the name of a link of the robot (required)", _shown(name))
        if name in named:
            raise TaskError(path, f"{field_}.name", "each link once", _shown(name))
        named.add(name)
        raw = entry.get("spheres")
        if not isinstance(raw, list) or not raw or len(raw) > MAX_LINK_SPHERES:
            raise TaskError(
                path,
                f"{field_}.spheres",
                f"a list of 1 to {MAX_LINK_SPHERES} spheres [x, y, z, r] (m, in the link's frame)",
                _shown(raw),
            )
        spheres = np.array(
            [_vector({"s": s}, "s", 4, (), path, f"{field_}.spheres[{m}]") for m, s in enumerate(raw)], dtype=float
        )
        bad = np.flatnonzero(spheres[:, 3] <= 0)
        if bad.size:
            m = int(bad[0])
            raise TaskError(path, f"{field_}.spheres[{m}][3]", "a radius > 0 (m)", float(spheres[m, 3]))
        spheres.setflags(write=False)
        links.append(LinkSpheres(field=field_, name=name, spheres=spheres))
    return CollisionSettings(margin=margin, links=tuple(links))


def _payload(doc: Mapping[str, Any], path: Path) -> Payload | None:
    if "payload" not in doc:
        return None
    table = _table(doc, "payload", path)
    _check_keys(table, ("mass", "com", "inertia"), "payload", path)
    if "mass" not in table:
        raise TaskError(path, "payload.mass", "a mass in kg (required in [payload])")
    mass = _number(table["mass"], "payload.mass", path, lambda v: 0 < v < math.inf, "a positive finite number")
    com = _vector(table, "com", 3, (0.0, 0.0, 0.0), path, "payload.com")
    ixx, iyy, izz, ixy, ixz, iyz = _vector(table, "inertia", 6, (0.0,) * 6, path, "payload.inertia")
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    inertia.setflags(write=False)
    return Payload(mass=mass, com=com, inertia=inertia)


def _objective(table: Mapping[str, Any], path: Path) -> Objective:
    _check_keys(table, ("alpha", "beta"), "objective", path)
    weights = {
        key: _number(table.get(key, default), f"objective.{key}", path, lambda v: 0 <= v <= 1, "a number in [0, 1]")
        for key, default in (("alpha", DEFAULT_ALPHA), ("beta", DEFAULT_BETA))
    }
    return Objective(**weights)


def _integer(raw: Mapping[str, Any], key: str, default: int, minimum: int, path: Path, maximum: int) -> int:
    """Return ``raw[key]`` (or ``default``): an integer in [minimum, maximum], no boolean."""
    value = raw.get(key, default)
    if not (isinstance(value, int) and not isinstance(value, bool) and value >= minimum):
        raise TaskError(path, f"optimizer.{key}", f"an integer ≥ {minimum}", _shown(value))
    if value > maximum:
        raise TaskError(path, f"optimizer.{key}", f"an integer ≤ {maximum}", _shown(value))
    return value


def _optimizer(
    raw: Mapping[str, Any], path: Path, explicit: frozenset[str], explicit_from_raw: bool = True
) -> OptimizerSettings:
    """Validate ``[optimizer]`` (also used again by `with_overrides`, with every key present in ``raw``)."""
    _check_keys(raw, _OPTIMIZER_KEYS, "optimizer", path)
    if explicit_from_raw:
        explicit = frozenset(raw)
    knots = _integer(raw, "knots", DEFAULT_KNOTS, 3, path, MAX_KNOTS)
    refine = raw.get("refine", DEFAULT_REFINE)
    if not isinstance(refine, bool):
        raise TaskError(path, "optimizer.refine", "true or false", _shown(refine))
    budget = (
        (REFINED_POPULATION, REFINED_GENERATIONS, REFINED_STALL_GENERATIONS)
        if refine
        else (DEFAULT_POPULATION, DEFAULT_GENERATIONS, DEFAULT_STALL_GENERATIONS)
    )
    population = _integer(raw, "population", budget[0], 4, path, MAX_POPULATION)
    samples = _integer(raw, "samples", DEFAULT_SAMPLES, 5, path, MAX_SAMPLES)
    if samples % 2 == 0:
        # Composite Simpson on the ξ grid needs an even number of intervals.
        raise TaskError(path, "optimizer.samples", "an odd integer ≥ 5", samples)
    elitism = _integer(raw, "elitism", DEFAULT_ELITISM, 0, path, MAX_POPULATION)
    if elitism >= population:
        raise TaskError(path, "optimizer.elitism", f"an integer below optimizer.population ({population})", elitism)
    survival = raw.get("survival", DEFAULT_SURVIVAL)
    if survival not in get_args(Survival):
        rules = " or ".join(f'"{rule}"' for rule in get_args(Survival))
        raise TaskError(path, "optimizer.survival", rules, _shown(survival))
    probability = {
        key: _number(raw.get(key, default), f"optimizer.{key}", path, lambda v: 0 <= v <= 1, "a number in [0, 1]")
        for key, default in (("crossover", DEFAULT_CROSSOVER), ("mutation", DEFAULT_MUTATION))
    }
    return OptimizerSettings(
        knots=knots,
        path_knots=_integer(raw, "path_knots", knots, 3, path, MAX_KNOTS),
        motion_knots=_integer(raw, "motion_knots", knots, 3, path, MAX_KNOTS),
        population=population,
        generations=_integer(raw, "generations", budget[1], 1, path, MAX_GENERATIONS),
        stall_generations=_integer(raw, "stall_generations", budget[2], 1, path, MAX_GENERATIONS),
        elitism=elitism,
        survival=survival,
        samples=samples,
        seed=_integer(raw, "seed", DEFAULT_SEED, 0, path, MAX_SEED),
        refine=refine,
        refine_tolerance=_number(
            raw.get("refine_tolerance", DEFAULT_REFINE_TOLERANCE),
            "optimizer.refine_tolerance",
            path,
            lambda v: 0 <= v < 1,
            "a number in [0, 1)",
        ),
        refine_knots=_refine_knots(raw, path),
        explicit=explicit,
        **probability,
    )


def _refine_knots(raw: Mapping[str, Any], path: Path) -> int:
    """``refine_knots``: 2^k + 1 with k ≥ 3 (9, 17, 33, …), since each refinement stage doubles the pieces from 8."""
    value = raw.get("refine_knots", DEFAULT_REFINE_KNOTS)
    pieces = value - 1 if isinstance(value, int) and not isinstance(value, bool) else 0
    if not (8 <= pieces <= MAX_REFINE_KNOTS - 1 and pieces & (pieces - 1) == 0):
        raise TaskError(
            path, "optimizer.refine_knots", "9, 17, 33, 65, 129 or 257 (2^k + 1 with 3 ≤ k ≤ 8)", _shown(value)
        )
    return value


def _output(table: Mapping[str, Any], name: str, folder: Path, path: Path) -> OutputSettings:
    _check_keys(table, ("directory", "format"), "output", path)
    directory = _string(table, "directory", None, path, "output")
    if directory == "":
        raise TaskError(path, "output.directory", "a folder path", _shown(directory))
    fmt = _string(table, "format", DEFAULT_FORMAT, path, "output")
    if fmt not in PLOT_FORMATS:
        raise TaskError(path, "output.format", f"one of {', '.join(PLOT_FORMATS)}", _shown(fmt))
    # Given: relative to the task file, so a task folder is self-contained. Defaulted: relative to the
    # working directory, so that running many tasks collects their results under one ./outputs.
    resolved = DEFAULT_OUTPUT_ROOT / name if directory is None else (folder / directory).resolve()
    return OutputSettings(directory=resolved, format=cast(PlotFormat, fmt))


def _reference(doc: Mapping[str, Any], path: Path) -> Reference | None:
    if "reference" not in doc:
        return None
    table = _table(doc, "reference", path)
    _check_keys(table, ("source", "T", "J"), "reference", path)
    source = _string(table, "source", None, path, "reference")
    if not source:
        raise TaskError(
            path, "reference.source", "a non-empty string naming the publication (required)", _shown(source)
        )
    values = {
        key: _number(table[key], f"reference.{key}", path, lambda v: 0 < v < math.inf, "a positive finite number")
        if key in table
        else None
        for key in ("T", "J")
    }
    return Reference(source=source, **values)
