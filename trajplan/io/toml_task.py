"""A task file (TOML) or a mapping of the same structure → `Task`, by one set of rules; overrides; the inverse
(`task_document`) that a result stores."""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import sys
from collections.abc import Mapping
from dataclasses import fields, replace
from pathlib import Path
from typing import Any, cast, get_args

import numpy as np

from trajplan.errors import TaskError, Verbatim, shorten
from trajplan.files import read_bounded
from trajplan.io.expression import EXPRESSION
from trajplan.io.fields import (
    array_of_tables,
    boolean_field,
    check_keys,
    integer_field,
    joint_values_field,
    number_field,
    string_field,
    table_field,
    task_name,
    toml_float,
    vector_field,
)
from trajplan.io.moveit import read_limits_file, read_request_file, read_scene_file, read_srdf_file
from trajplan.problem.spec import (
    DEFAULT_ALPHA,
    DEFAULT_BETA,
    DEFAULT_CROSSOVER,
    DEFAULT_ELITISM,
    DEFAULT_FORMAT,
    DEFAULT_GENERATIONS,
    DEFAULT_KNOTS,
    DEFAULT_MARGIN,
    DEFAULT_MUTATION,
    DEFAULT_OUTPUT_ROOT,
    DEFAULT_POPULATION,
    DEFAULT_REFINE,
    DEFAULT_REFINE_KNOTS,
    DEFAULT_REFINE_TOLERANCE,
    DEFAULT_SAMPLES,
    DEFAULT_SEED,
    DEFAULT_STALL_GENERATIONS,
    DEFAULT_SURVIVAL,
    MAX_OBSTACLE_SIZE,
    MAX_OBSTACLES,
    MIN_OBSTACLE_SIZE,
    REFINED_GENERATIONS,
    REFINED_POPULATION,
    REFINED_STALL_GENERATIONS,
    CollisionSettings,
    DynamicsOverrides,
    JointValues,
    LimitOverrides,
    LinkSpheres,
    Objective,
    Obstacle,
    OptimizerSettings,
    OutputSettings,
    Payload,
    Reference,
    Task,
    ViaPoint,
    obstacle_size,
)
from trajplan.robot.meshes import DEFAULT_MESH_SPHERES, MAX_MESH_SPHERES
from trajplan.terms import DEFAULT_ENDS, GRAVITY, PLOT_FORMATS, Ends, PlotFormat, Survival

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised only on Python 3.10
    import tomli as tomllib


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
    "scene",
    "request",
    "srdf",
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


MAX_VIA_POINTS = 64  # via points per task (each adds a fixed knot per path segment and a variable to the refinement)


MAX_LINK_SPHERES = 1000  # spheres of one [[collision.link]]


def load_task(source: Path | str | Mapping[str, Any], base_dir: Path | str | None = None) -> Task:
    """Read and validate a task: a TOML file, or a mapping with the TOML's structure built in code.

    Parameters
    ----------
    source : Path, str or mapping
        The TOML file (relative paths inside it, robot and output directory, resolve against its folder), or a
        mapping such as ``{"robot": "robots/ibm7535.urdf", "motion": {...}, "objective": {"alpha": 0.5}}``,
        validated by the same rules with the same messages (they name the file ``<mapping>``).
    base_dir : Path or str, optional
        For a mapping: the folder its relative paths resolve against (default: the working directory).

    Returns
    -------
    Task

    Raises
    ------
    TaskError
        The file is missing or unreadable, is not valid TOML (the message gives line and column), or breaks a rule.
    """
    if isinstance(source, Mapping):
        folder = Path.cwd() if base_dir is None else Path(base_dir)
        return parse_document(source, _as_text(source), MAPPING_SOURCE, folder.resolve())
    path = Path(source)
    return parse_task(read_task_text(path), path)


def read_task_text(path: Path) -> str:
    """The text of the task file ``path``: a regular file of at most `MAX_INPUT_BYTES`, in UTF-8.

    Raises
    ------
    TaskError
        The file is missing, unreadable (EACCES), a folder or a special file, too large, or not UTF-8.
    """
    data = read_bounded(path, "task file (TOML)", TaskError)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise TaskError(path, "file", "a task file (TOML) in UTF-8", f"byte {err.start}: {err.reason}") from err


MAPPING_SOURCE = Path("<mapping>")  # how errors name a task given as a mapping


def _as_text(doc: Mapping[str, Any]) -> str:
    """A mapping's canonical text (JSON; ``Task.text`` hashes it), or its repr when it holds what JSON cannot."""
    try:
        return json.dumps(doc, sort_keys=True, default=_json_value)
    except (TypeError, ValueError):
        return repr(doc)


def _json_value(value: object) -> object:
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(type(value).__name__)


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
        doc = tomllib.loads(text, parse_float=toml_float)
    except tomllib.TOMLDecodeError as err:
        raise TaskError(path, *_decode_error_place(str(err))) from err
    except RecursionError as err:  # tomllib recurses once per nested array or inline table
        raise TaskError(path, "document", "valid TOML whose arrays and inline tables nest less deeply") from err
    except ValueError as err:  # tomllib lets int()'s own refusal through: an integer of over 4300 digits
        raise TaskError(path, "document", "valid TOML", shorten(str(err))) from err
    return parse_document(doc, text, path, path.parent)


def parse_document(doc: Mapping[str, Any], text: str, path: Path, folder: Path) -> Task:
    """Validate a task's document (parsed TOML, or a mapping of the same structure) into a `Task`.

    ``text`` is kept as `Task.text`; ``path`` names the source in errors; relative paths resolve against ``folder``.
    """
    if not isinstance(doc, Mapping):
        raise TaskError(path, "document", "a mapping of the task's sections (TOML's structure)", shorten(doc))
    check_keys(doc, _TOP_KEYS, "", path)
    name = task_name(doc, path)
    description = string_field(doc, "description", "", path) or ""
    robot = string_field(doc, "robot", None, path)
    if robot is None:
        raise TaskError(path, "robot", "the path of the robot's URDF file (required)")
    robot_path = (folder / robot).resolve()
    if not robot_path.is_file():  # the path as written and where it led: a relative path resolves against the task
        raise TaskError(
            path, "robot", "an existing URDF file", Verbatim(f"{shorten(robot)!r} (resolved to {robot_path})")
        )
    tip_link = string_field(doc, "tip_link", None, path)
    if tip_link == "":
        raise TaskError(path, "tip_link", "a link name", shorten(tip_link))
    gravity = vector_field(doc, "gravity", 3, GRAVITY, path, "gravity")

    request = read_request_file(doc, folder, path)
    motion = table_field(doc, "motion", path, required=request is None)
    check_keys(motion, ("start", "goal", "ends", "via"), "motion", path)
    # the task's own [motion] keys win over the request's
    start, goal = (
        getattr(request, key) if request is not None and key not in motion else _motion_end(motion, key, path)
        for key in ("start", "goal")
    )
    if start.names is None and goal.names is None and len(start.values) != len(goal.values):
        raise TaskError(
            path, "motion.goal", f"{len(start.values)} values (as many as motion.start)", shorten(list(goal.values))
        )
    ends = motion.get("ends", DEFAULT_ENDS)
    if ends not in get_args(Ends):
        raise TaskError(
            path, "motion.ends", '"acceleration" (q̇ = q̈ = 0 at both ends) or "velocity" (q̇ = 0)', shorten(ends)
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
        limits_file=read_limits_file(doc, folder, path),
        limits=_limits(table_field(doc, "limits", path), path),
        dynamics=_dynamics(table_field(doc, "dynamics", path), path),
        payload=_payload(doc, path),
        objective=_objective(table_field(doc, "objective", path), path),
        optimizer=_optimizer(table_field(doc, "optimizer", path), path, frozenset()),
        output=_output(table_field(doc, "output", path), name, folder, path),
        reference=_reference(doc, path),
        via=_via_points(motion, path),
        obstacles=_obstacles(doc, path),
        collision=_collision(table_field(doc, "collision", path), path),
        scene=read_scene_file(doc, folder, path),
        request=request,
        srdf=read_srdf_file(doc, folder, path),
    )


COMMAND_LINE_SOURCE = Path("<command line>")  # how errors name a task made of command-line files (`moveit_task`)


def moveit_task(
    request: Path | str, robot: Path | str, scene: Path | str | None = None, srdf: Path | str | None = None
) -> Task:
    """A task made of MoveIt's files alone, with no task file: the request's start and goal, the URDF's limits, the
    scene's obstacles, every other key at its default; named after the request file (``request0001``).

    Raises
    ------
    TaskError
        As `load_task` for the keys ``request``, ``robot`` and ``scene``, naming ``<command line>``; a request
        file whose stem is no folder name (field ``name``).
    """
    doc: dict[str, Any] = {"name": Path(request).stem, "robot": str(Path(robot).resolve())}
    doc["request"] = str(Path(request).resolve())
    for key, file in (("scene", scene), ("srdf", srdf)):
        if file is not None:
            doc[key] = str(Path(file).resolve())
    return parse_document(doc, _as_text(doc), COMMAND_LINE_SOURCE, Path.cwd())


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


def _decode_error_place(message: str) -> tuple[str, str, str]:
    """Split tomllib's ``"Invalid value (at line 3, column 7)"`` into (field, expected, got) for a TaskError."""
    match = re.search(r"\s*\(at line (\d+), column (\d+)\)\s*$", message)
    if match:
        return f"line {match.group(1)}, column {match.group(2)}", "valid TOML", message[: match.start()]
    match = re.search(r"\s*\(at end of document\)\s*$", message)
    if match:
        return "end of document", "valid TOML", message[: match.start()]
    return "document", "valid TOML", message


def _motion_end(motion: Mapping[str, Any], key: str, path: Path) -> JointValues:
    if key not in motion:
        raise TaskError(path, f"motion.{key}", "joint values (required)")
    return joint_values_field(motion[key], f"motion.{key}", path, math.isfinite, f"a finite value: {EXPRESSION}")


def _limits(table: Mapping[str, Any], path: Path) -> LimitOverrides:
    rates = ("velocity", "acceleration", "jerk")
    check_keys(table, (*rates, "effort", "lower", "upper"), "limits", path)
    read: dict[str, JointValues | None] = dict.fromkeys(("effort", "lower", "upper", *rates))
    for key in rates:
        if key in table:
            # inf is allowed: it removes the robot's limit (T* then ignores that rate).
            read[key] = joint_values_field(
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
        read["effort"] = joint_values_field(
            table["effort"],
            "limits.effort",
            path,
            lambda v: 0 < v < math.inf,
            "a positive finite number",
            allow_inf=True,
            every_joint=True,
        )
    if "lower" in table:
        read["lower"] = joint_values_field(
            table["lower"],
            "limits.lower",
            path,
            lambda v: v < math.inf,
            f'{EXPRESSION}, or "-inf"',
            allow_inf=True,
            every_joint=True,
        )
    if "upper" in table:
        read["upper"] = joint_values_field(
            table["upper"],
            "limits.upper",
            path,
            lambda v: v > -math.inf,
            f'{EXPRESSION}, or "inf"',
            allow_inf=True,
            every_joint=True,
        )
    _check_order(read["lower"], read["upper"], path)
    return LimitOverrides(**read)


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
    check_keys(table, keys, "dynamics", path)
    return DynamicsOverrides(
        **{
            key: joint_values_field(
                table[key], f"dynamics.{key}", path, lambda v: 0 <= v < math.inf, "a finite number ≥ 0"
            )
            for key in keys
            if key in table
        }
    )


def _via_points(motion: Mapping[str, Any], path: Path) -> tuple[ViaPoint, ...]:
    """``[[motion.via]]``: ``q`` (joint values, required) and ``tolerance`` (≥ 0 per joint or one for all)."""
    points = []
    for k, entry in enumerate(array_of_tables(motion, "via", "motion.via", path, MAX_VIA_POINTS)):
        field_ = f"motion.via[{k}]"
        check_keys(entry, ("q", "tolerance"), field_, path)
        if "q" not in entry:
            raise TaskError(path, f"{field_}.q", "joint values (required)")
        q = joint_values_field(entry["q"], f"{field_}.q", path, math.isfinite, f"a finite value: {EXPRESSION}")
        tolerance = None
        if "tolerance" in entry:
            tolerance = joint_values_field(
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
    "cylinder": ("a", "b", "radius"),  # solid, its axis from a to b (the end discs' centres), like the capsule
}


def _obstacles(doc: Mapping[str, Any], path: Path) -> tuple[Obstacle, ...]:
    """``[[obstacle]]``: a sphere (center, radius), a box (center, size, rpy), a capsule or a cylinder (a, b, radius),
    in m."""
    obstacles = []
    for k, entry in enumerate(array_of_tables(doc, "obstacle", "obstacle", path, MAX_OBSTACLES)):
        field_ = f"obstacle[{k}]"
        shape = entry.get("shape")
        if shape not in _OBSTACLE_KEYS:
            raise TaskError(path, f"{field_}.shape", '"sphere", "box", "capsule" or "cylinder"', shorten(shape))
        keys = _OBSTACLE_KEYS[shape]
        check_keys(entry, ("shape", *keys), field_, path)
        for key in keys:
            if key not in entry and key != "rpy":
                raise TaskError(path, f"{field_}.{key}", f"a value (required for a {shape})")
        read: dict[str, Any] = {}
        for key in ("center", "a", "b", "rpy", "size"):
            if key in keys and (key in entry or key == "rpy"):
                read[key] = vector_field(entry, key, 3, (0.0, 0.0, 0.0), path, f"{field_}.{key}")
        sizes = f"from {MIN_OBSTACLE_SIZE:g} to {MAX_OBSTACLE_SIZE:g} m"
        for key in ("center", "a", "b"):
            if key in read and not np.all(np.abs(read[key]) <= MAX_OBSTACLE_SIZE):
                where = f"{field_}.{key}"
                raise TaskError(path, where, f"3 coordinates within ±{MAX_OBSTACLE_SIZE:g} m", shorten(list(read[key])))
        if "size" in read and not np.all((read["size"] >= MIN_OBSTACLE_SIZE) & (read["size"] <= MAX_OBSTACLE_SIZE)):
            raise TaskError(path, f"{field_}.size", f"3 edge lengths {sizes}", shorten(list(read["size"])))
        if "radius" in keys:
            read["radius"] = number_field(entry["radius"], f"{field_}.radius", path, obstacle_size, f"a radius {sizes}")
        # a capsule of no length is a sphere, but a cylinder of no height is a disc with no inside: a typo
        if shape == "cylinder" and not obstacle_size(float(np.linalg.norm(read["b"] - read["a"]))):
            expected = f"an end {MIN_OBSTACLE_SIZE:g} to {MAX_OBSTACLE_SIZE:g} m from a (the cylinder's height)"
            raise TaskError(path, f"{field_}.b", expected, shorten(read["b"].tolist()))
        obstacles.append(Obstacle(field=field_, shape=shape, **read))
    return tuple(obstacles)


def _collision(table: Mapping[str, Any], path: Path) -> CollisionSettings:
    """``[collision]``: ``margin`` (m, ≥ 0), ``self`` (true/false: self-collision; default: on with an SRDF) and
    ``mesh_spheres`` (1 to MAX_MESH_SPHERES: the most spheres fitted to a mesh-only link) and ``[[collision.link]]``
    spheres (name, spheres = [[x, y, z, r], …])."""
    check_keys(table, ("margin", "self", "mesh_spheres", "link"), "collision", path)
    self_collision = boolean_field(table, "self", "collision.self", path) if "self" in table else None
    margin = DEFAULT_MARGIN
    if "margin" in table:
        margin = number_field(
            table["margin"], "collision.margin", path, lambda v: 0 <= v < math.inf, "a finite number ≥ 0 (m)"
        )
    most = DEFAULT_MESH_SPHERES
    if "mesh_spheres" in table:
        most = table["mesh_spheres"]
        if not (isinstance(most, int) and not isinstance(most, bool) and 1 <= most <= MAX_MESH_SPHERES):
            raise TaskError(path, "collision.mesh_spheres", f"an integer from 1 to {MAX_MESH_SPHERES}", shorten(most))
    links, named = [], set()
    for k, entry in enumerate(array_of_tables(table, "link", "collision.link", path, MAX_OBSTACLES)):
        field_ = f"collision.link[{k}]"
        check_keys(entry, ("name", "spheres"), field_, path)
        name = string_field(entry, "name", None, path, field_)
        if not name:
            raise TaskError(path, f"{field_}.name", "the name of a link of the robot (required)", shorten(name))
        if name in named:
            raise TaskError(path, f"{field_}.name", "each link once", shorten(name))
        named.add(name)
        raw = entry.get("spheres")
        if not isinstance(raw, list) or not raw or len(raw) > MAX_LINK_SPHERES:
            raise TaskError(
                path,
                f"{field_}.spheres",
                f"a list of 1 to {MAX_LINK_SPHERES} spheres [x, y, z, r] (m, in the link's frame)",
                shorten(raw),
            )
        spheres = np.array(
            [vector_field({"s": s}, "s", 4, (), path, f"{field_}.spheres[{m}]") for m, s in enumerate(raw)], dtype=float
        )
        radii = spheres[:, 3]
        bad = np.flatnonzero(~((radii >= MIN_OBSTACLE_SIZE) & (radii <= MAX_OBSTACLE_SIZE)))
        if bad.size:
            m = int(bad[0])
            where = f"{field_}.spheres[{m}][3]"
            raise TaskError(
                path, where, f"a radius from {MIN_OBSTACLE_SIZE:g} to {MAX_OBSTACLE_SIZE:g} m", float(radii[m])
            )
        spheres.setflags(write=False)
        links.append(LinkSpheres(field=field_, name=name, spheres=spheres))
    return CollisionSettings(margin=margin, links=tuple(links), self_collision=self_collision, mesh_spheres=most)


def _payload(doc: Mapping[str, Any], path: Path) -> Payload | None:
    if "payload" not in doc:
        return None
    table = table_field(doc, "payload", path)
    check_keys(table, ("mass", "com", "inertia"), "payload", path)
    if "mass" not in table:
        raise TaskError(path, "payload.mass", "a mass in kg (required in [payload])")
    mass = number_field(table["mass"], "payload.mass", path, lambda v: 0 < v < math.inf, "a positive finite number")
    com = vector_field(table, "com", 3, (0.0, 0.0, 0.0), path, "payload.com")
    ixx, iyy, izz, ixy, ixz, iyz = vector_field(table, "inertia", 6, (0.0,) * 6, path, "payload.inertia")
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    inertia.setflags(write=False)
    return Payload(mass=mass, com=com, inertia=inertia)


def _objective(table: Mapping[str, Any], path: Path) -> Objective:
    check_keys(table, ("alpha", "beta"), "objective", path)
    weights = {
        key: number_field(
            table.get(key, default), f"objective.{key}", path, lambda v: 0 <= v <= 1, "a number in [0, 1]"
        )
        for key, default in (("alpha", DEFAULT_ALPHA), ("beta", DEFAULT_BETA))
    }
    return Objective(**weights)


def _optimizer(
    raw: Mapping[str, Any], path: Path, explicit: frozenset[str], explicit_from_raw: bool = True
) -> OptimizerSettings:
    """Validate ``[optimizer]`` (also used again by `with_overrides`, with every key present in ``raw``)."""
    check_keys(raw, _OPTIMIZER_KEYS, "optimizer", path)
    if explicit_from_raw:
        explicit = frozenset(raw)
    knots = integer_field(raw, "knots", DEFAULT_KNOTS, 3, path, MAX_KNOTS)
    refine = raw.get("refine", DEFAULT_REFINE)
    if not isinstance(refine, bool):
        raise TaskError(path, "optimizer.refine", "true or false", shorten(refine))
    budget = (
        (REFINED_POPULATION, REFINED_GENERATIONS, REFINED_STALL_GENERATIONS)
        if refine
        else (DEFAULT_POPULATION, DEFAULT_GENERATIONS, DEFAULT_STALL_GENERATIONS)
    )
    population = integer_field(raw, "population", budget[0], 4, path, MAX_POPULATION)
    samples = integer_field(raw, "samples", DEFAULT_SAMPLES, 5, path, MAX_SAMPLES)
    if samples % 2 == 0:
        # Composite Simpson on the ξ grid needs an even number of intervals.
        raise TaskError(path, "optimizer.samples", "an odd integer ≥ 5", samples)
    elitism = integer_field(raw, "elitism", DEFAULT_ELITISM, 0, path, MAX_POPULATION)
    if elitism >= population:
        raise TaskError(path, "optimizer.elitism", f"an integer below optimizer.population ({population})", elitism)
    survival = raw.get("survival", DEFAULT_SURVIVAL)
    if survival not in get_args(Survival):
        rules = " or ".join(f'"{rule}"' for rule in get_args(Survival))
        raise TaskError(path, "optimizer.survival", rules, shorten(survival))
    probability = {
        key: number_field(raw.get(key, default), f"optimizer.{key}", path, lambda v: 0 <= v <= 1, "a number in [0, 1]")
        for key, default in (("crossover", DEFAULT_CROSSOVER), ("mutation", DEFAULT_MUTATION))
    }
    return OptimizerSettings(
        knots=knots,
        path_knots=integer_field(raw, "path_knots", knots, 3, path, MAX_KNOTS),
        motion_knots=integer_field(raw, "motion_knots", knots, 3, path, MAX_KNOTS),
        population=population,
        generations=integer_field(raw, "generations", budget[1], 1, path, MAX_GENERATIONS),
        stall_generations=integer_field(raw, "stall_generations", budget[2], 1, path, MAX_GENERATIONS),
        elitism=elitism,
        survival=survival,
        samples=samples,
        seed=integer_field(raw, "seed", DEFAULT_SEED, 0, path, MAX_SEED),
        refine=refine,
        refine_tolerance=number_field(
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
            path, "optimizer.refine_knots", "9, 17, 33, 65, 129 or 257 (2^k + 1 with 3 ≤ k ≤ 8)", shorten(value)
        )
    return value


def _output(table: Mapping[str, Any], name: str, folder: Path, path: Path) -> OutputSettings:
    check_keys(table, ("directory", "format"), "output", path)
    directory = string_field(table, "directory", None, path, "output")
    if directory == "":
        raise TaskError(path, "output.directory", "a folder path", shorten(directory))
    fmt = string_field(table, "format", DEFAULT_FORMAT, path, "output")
    if fmt not in PLOT_FORMATS:
        raise TaskError(path, "output.format", f"one of {', '.join(PLOT_FORMATS)}", shorten(fmt))
    # Given: relative to the task file, so a task folder is self-contained. Defaulted: relative to the
    # working directory, so that running many tasks collects their results under one ./outputs.
    # Made absolute without resolving: a symlink at the folder's name is refused (`check_result_folder`), as for
    # --output, instead of being followed to wherever it points.
    resolved = DEFAULT_OUTPUT_ROOT / name if directory is None else Path(os.path.abspath(folder / directory))
    return OutputSettings(directory=resolved, format=cast(PlotFormat, fmt))


def _reference(doc: Mapping[str, Any], path: Path) -> Reference | None:
    if "reference" not in doc:
        return None
    table = table_field(doc, "reference", path)
    check_keys(table, ("source", "T", "J"), "reference", path)
    source = string_field(table, "source", None, path, "reference")
    if not source:
        raise TaskError(
            path, "reference.source", "a non-empty string naming the publication (required)", shorten(source)
        )
    values = {
        key: number_field(table[key], f"reference.{key}", path, lambda v: 0 < v < math.inf, "a positive finite number")
        if key in table
        else None
        for key in ("T", "J")
    }
    return Reference(source=source, **values)


def task_document(task: Task) -> dict[str, Any]:
    """The mapping, with the TOML's structure, that `load_task` reads back into ``task`` (README, From Python).

    A task changed in memory (`with_overrides`, `dataclasses.replace`) is written into a result file this way, so
    that reading the result binds the task that was solved, not the stale text of its file. Paths are absolute.
    """
    request = task.request
    motion: dict[str, Any] = {
        key: _joint_document(getattr(task, key))
        for key in ("start", "goal")
        if request is None or getattr(task, key) is not getattr(request, key)  # the request's are read from it again
    }
    doc: dict[str, Any] = {
        "name": task.name,
        "description": task.description,
        "robot": str(task.robot_path),
        "gravity": [float(g) for g in task.gravity],
        "motion": motion | {"ends": task.ends},
        "objective": {"alpha": task.objective.alpha, "beta": task.objective.beta},
        "optimizer": {key: getattr(task.optimizer, key) for key in _OPTIMIZER_KEYS if key != "knots"},
        "output": {"directory": str(task.output.directory.resolve()), "format": task.output.format},
    }
    if task.tip_link is not None:
        doc["tip_link"] = task.tip_link
    if task.via:
        doc["motion"]["via"] = [
            {"q": _joint_document(v.q)} | ({} if v.tolerance is None else {"tolerance": _joint_document(v.tolerance)})
            for v in task.via
        ]
    for key in ("limits_file", "scene", "request", "srdf"):
        file = getattr(task, key)
        if file is not None:
            doc[key] = str(file.path)
    for section, values in (("limits", task.limits), ("dynamics", task.dynamics)):
        table = {
            key: _joint_document(getattr(values, key))
            for key in (f.name for f in fields(values))
            if getattr(values, key) is not None
        }
        if table:
            doc[section] = table
    if task.payload is not None:
        doc["payload"] = {
            "mass": task.payload.mass,
            "com": np.asarray(task.payload.com, float).tolist(),
            # the file's order: ixx, iyy, izz, ixy, ixz, iyz
            "inertia": [float(task.payload.inertia[i, j]) for i, j in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))],
        }
    if task.reference is not None:
        ref = task.reference
        doc["reference"] = {"source": ref.source} | {k: v for k, v in (("T", ref.T), ("J", ref.J)) if v is not None}
    if task.obstacles:
        doc["obstacle"] = [_obstacle_document(o) for o in task.obstacles]
    collision = task.collision
    doc["collision"] = {"margin": collision.margin}
    if collision.self_collision is not None:
        doc["collision"]["self"] = collision.self_collision
    if collision.mesh_spheres != DEFAULT_MESH_SPHERES:
        doc["collision"]["mesh_spheres"] = collision.mesh_spheres
    if collision.links:
        doc["collision"]["link"] = [{"name": link.name, "spheres": link.spheres.tolist()} for link in collision.links]
    return doc


def _joint_document(values: JointValues) -> float | list[float] | dict[str, float]:
    numbers = [float(v) for v in values.values]
    if values.every_joint:
        return numbers[0]
    if values.names is None:
        return numbers
    return dict(zip(values.names, numbers, strict=True))


def _obstacle_document(obstacle: Obstacle) -> dict[str, Any]:
    entry: dict[str, Any] = {"shape": obstacle.shape}
    for key in ("center", "radius", "size", "rpy", "a", "b"):
        value = getattr(obstacle, key)
        if value is not None:
            entry[key] = np.asarray(value, float).tolist() if np.ndim(value) else float(value)
    return entry


_OBJECTIVE_KEYS = ("alpha", "beta")


def with_task_overrides(task: Task, **overrides: Any) -> Task:
    """Return ``task`` with any of its fields replaced, validated by the same rules as the file (README, From Python).

    ``[optimizer]`` keys (``population=40``) and ``alpha``/``beta`` name their key; any top-level key of the file
    replaces that section (``gravity=[0, 0, 0]``), and a mapping given for a table merges into it key by key
    (``limits={"acceleration": 5}`` keeps the file's other limits). None means "not given".

    Raises
    ------
    TaskError
        A value breaks the rule of its field (the message names it).
    TypeError
        A keyword that is no field of a task (a bug in the caller).
    """
    given = {key: value for key, value in overrides.items() if value is not None}
    unknown = sorted(set(given) - set(_OPTIMIZER_KEYS) - set(_OBJECTIVE_KEYS) - set(_TOP_KEYS))
    if unknown:
        raise TypeError(f"unexpected task fields: {', '.join(unknown)}")
    settings = {key: given.pop(key) for key in list(given) if key in _OPTIMIZER_KEYS}
    if given:
        doc = task_document(task)
        for key in _OBJECTIVE_KEYS:
            if key in given:
                doc["objective"][key] = given.pop(key)
        for key, value in given.items():
            if isinstance(value, Mapping) and isinstance(doc.get(key), dict):
                doc[key] = {**doc[key], **value}
            else:
                doc[key] = value
        changed = parse_document(doc, task.text, task.path, task.path.parent)
        # The document spells every optimizer key out; the file's own record of which it set is what decides how a
        # later ``knots`` override spreads.
        task = replace(changed, optimizer=task.optimizer)
    return with_overrides(task, **settings) if settings else task
