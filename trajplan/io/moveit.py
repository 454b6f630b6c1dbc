"""MoveIt's files, read as MoveIt writes them: `joint_limits.yaml` → the limits a task reads between the robot's and
its own `[limits]`; a planning scene → obstacles (and its allowed collision matrix); a motion-plan request → the
start and the goal; an SRDF → the link pairs that self-collision leaves out."""

from __future__ import annotations

import functools
import math
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from trajplan.errors import TaskError, escaped, shorten
from trajplan.files import read_bounded
from trajplan.io.fields import boolean_field, number_field, string_field
from trajplan.problem.spec import (
    DEFAULT_DISABLED,
    MAX_OBSTACLE_SIZE,
    MAX_OBSTACLES,
    MIN_OBSTACLE_SIZE,
    JointValues,
    LimitOverrides,
    LimitsFile,
    MotionRequest,
    Obstacle,
    SceneFile,
    SrdfFile,
    obstacle_size,
)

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
# What a joint_limits.yaml never needs, refused before anything is built from it: aliases beyond a few (a 725-byte
# "billion laughs" file expands to gigabytes), tags (they name constructors), nesting deeper than MAX_DEPTH, and
# integers longer than MAX_DIGITS (int() of a 5,000-digit string is slow and the value no physical limit).
MAX_ALIASES = 8
MAX_DEPTH = 32
MAX_DIGITS = 30
# The physical range of a limit (rad/s, rad/s², rad/s³, N·m, or per m): below MIN_LIMIT a limit is a typo (a velocity
# of 1e-300 rad/s solves to a 10^299 s motion), above MAX_LIMIT it is no limit at all but not written as such.
MIN_LIMIT = 1e-6
MAX_LIMIT = 1e9


def read_limits_file(doc: Mapping[str, Any], folder: Path, path: Path) -> LimitsFile | None:
    """Read ``limits_file``: a MoveIt ``joint_limits.yaml`` relative to the task file (README, limits)."""
    name = string_field(doc, "limits_file", None, path)
    if name is None:
        return None
    file = (folder / name).resolve()
    if not file.exists():
        raise TaskError(path, "limits_file", "an existing MoveIt joint_limits.yaml file", shorten(name))
    data = read_bounded(file, "MoveIt joint_limits.yaml", TaskError, LIMITS_FILE_MAX_BYTES)
    limits = _parse_yaml(data, file)
    if not isinstance(limits, dict) or not isinstance(limits.get("joint_limits"), dict):
        raise TaskError(file, "joint_limits", "a mapping from joint names to their limits (MoveIt's format)")
    unknown = sorted(set(limits) - set(_MOVEIT_TOP))
    if unknown:
        raise TaskError(file, unknown[0], f"only MoveIt's top-level keys ({', '.join(_MOVEIT_TOP)})")
    tables: dict[str, dict[str, float]] = {key: {} for key in (*_MOVEIT_LIMITS, "lower", "upper")}
    for joint, entry in limits["joint_limits"].items():
        where = f"joint_limits.{escaped(joint)}"
        if not isinstance(entry, dict):
            raise TaskError(file, where, "a mapping of MoveIt limit keys", shorten(entry))
        known = (*(k for pair in _MOVEIT_LIMITS.values() for k in pair), *_MOVEIT_POSITION, *_MOVEIT_LEFT)
        extra = sorted(set(entry) - set(known))
        if extra:
            raise TaskError(file, f"{where}.{extra[0]}", f"one of MoveIt's keys ({', '.join(known)})")
        for kind, (flag, key) in _MOVEIT_LIMITS.items():
            if boolean_field(entry, flag, f"{where}.{flag}", file):
                if key not in entry:
                    raise TaskError(file, f"{where}.{key}", f"a value, since {flag} is true")
                tables[kind][str(joint)] = number_field(
                    entry[key], f"{where}.{key}", file, _physical, f"a number from {MIN_LIMIT:g} to {MAX_LIMIT:g}"
                )
        if (
            boolean_field(entry, "has_deceleration_limits", f"{where}.has_deceleration_limits", file)
            and "max_deceleration" in entry
        ):
            # trajplan's acceleration limit is symmetric: a stricter deceleration limit bounds both.
            deceleration = abs(
                number_field(
                    entry["max_deceleration"],
                    f"{where}.max_deceleration",
                    file,
                    lambda v: _physical(abs(v)),
                    f"a number whose size is from {MIN_LIMIT:g} to {MAX_LIMIT:g} (MoveIt writes it negative)",
                )
            )
            tables["acceleration"][str(joint)] = min(tables["acceleration"].get(str(joint), math.inf), deceleration)
        if boolean_field(entry, "has_position_limits", f"{where}.has_position_limits", file):
            for bound, key in (("lower", "min_position"), ("upper", "max_position")):
                if key not in entry:
                    raise TaskError(file, f"{where}.{key}", "a value, since has_position_limits is true")
                tables[bound][str(joint)] = number_field(
                    entry[key], f"{where}.{key}", file, math.isfinite, "a finite number (rad or m)"
                )
    overrides = {
        kind: JointValues(field=f"limits_file ({file.name})", names=tuple(table), values=tuple(table.values()))
        for kind, table in tables.items()
        if table
    }
    return LimitsFile(path=file, limits=LimitOverrides(**overrides), data=data)


def _parse_yaml(data: bytes, file: Path) -> Any:
    """The document of a MoveIt YAML file, read by the guarded loader (`_check_events`, `_loader`)."""
    import yaml  # deferred: only tasks with a MoveIt file pay for PyYAML's import

    try:
        text = data.decode("utf-8")
        _check_events(yaml.parse(text), file)
        return yaml.load(text, Loader=_loader())  # noqa: S506 (a SafeLoader that refuses duplicate keys)
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        place = getattr(err, "problem_mark", None)
        where = f"line {place.line + 1}, column {place.column + 1}" if place is not None else "file"
        raise TaskError(file, where, "valid YAML", str(err).splitlines()[0][:80]) from err
    except RecursionError as err:
        raise TaskError(file, "file", f"YAML nested at most {MAX_DEPTH} deep") from err


def _physical(value: float) -> bool:
    return MIN_LIMIT <= value <= MAX_LIMIT


def _check_events(events: Iterator[Any], file: Path) -> None:
    """Refuse, from the parser's events and before any object is built, what a joint_limits.yaml never needs."""
    import yaml

    aliases = depth = 0
    for event in events:
        place = getattr(event, "start_mark", None)
        where = f"line {place.line + 1}, column {place.column + 1}" if place is not None else "file"
        if isinstance(event, yaml.AliasEvent):
            aliases += 1
            if aliases > MAX_ALIASES:
                raise TaskError(file, where, f"at most {MAX_ALIASES} aliases (*name)", "more")
        elif isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > MAX_DEPTH:
                raise TaskError(file, where, f"YAML nested at most {MAX_DEPTH} deep")
            if event.tag is not None and not event.implicit:
                raise TaskError(file, where, "no YAML tags (!name)", escaped(event.tag))
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1
        elif isinstance(event, yaml.ScalarEvent):
            if event.tag is not None and not any(event.implicit):
                raise TaskError(file, where, "no YAML tags (!name)", escaped(event.tag))
            digits = sum(c.isdigit() for c in event.value)
            if digits > MAX_DIGITS and event.style is None:
                raise TaskError(file, where, f"numbers of at most {MAX_DIGITS} digits", f"{digits} digits")


def _unique_mapping(loader: Any, node: Any, deep: bool = False) -> dict:
    """SafeLoader's mappings, refusing a key written twice in one mapping (YAML would keep the last value silently);
    a key merged in by ``<<`` and written again overrides it, as YAML defines."""
    seen = set()
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":  # "<<: *anchor": merged keys may be overridden, by design
            continue
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            from yaml.constructor import ConstructorError

            raise ConstructorError(None, None, f"duplicate key {escaped(key)!s}", key_node.start_mark)
        seen.add(key)
    return loader.construct_mapping_base(node, deep=deep)


@functools.cache  # one class for every file read: PyYAML's loaders are classes
def _loader() -> type:
    import yaml

    class UniqueKeyLoader(yaml.SafeLoader):
        def construct_mapping_base(self, node: Any, deep: bool = False) -> dict:
            return yaml.SafeLoader.construct_mapping(self, node, deep=deep)

        def construct_mapping(self, node: Any, deep: bool = False) -> dict:
            return _unique_mapping(self, node, deep)

    return UniqueKeyLoader


# shape_msgs/SolidPrimitive: the type constants, as integers or (MotionBenchMaker, moveit_msgs' YAML) as names, and
# the number of dimensions each takes: a box's edge lengths, a sphere's radius, a cylinder's or cone's
# [height, radius] along its local z axis.
_PRIMITIVE_TYPES = {1: "box", 2: "sphere", 3: "cylinder", 4: "cone"}
_PRIMITIVE_DIMENSIONS = {"box": 3, "sphere": 1, "cylinder": 2, "cone": 2}


# moveit_msgs/CollisionObject's keys: those read, and those that carry nothing trajplan can use but do no harm.
# Meshes and planes are refused when they hold anything (no exact distance to them).
_OBJECT_KEYS = ("id", "pose", "primitives", "primitive_poses", "meshes", "mesh_poses", "planes", "plane_poses")
_OBJECT_LEFT = ("header", "type", "operation", "subframe_names", "subframe_poses")


_QUATERNION_MIN_NORM = 1e-6  # below it a quaternion's direction is noise: [0, 0, 0, 0] is a typo, not a rotation


def read_scene_file(doc: Mapping[str, Any], folder: Path, path: Path) -> SceneFile | None:
    """Read ``scene``: a MoveIt planning scene (``moveit_msgs/PlanningScene`` as YAML) relative to the task file.

    Each primitive of ``world.collision_objects[]`` becomes an obstacle in the robot's base frame, at the object's
    ``pose`` (where given) composed with the primitive's pose: a box stays a box (MoveIt's dimensions are full edge
    lengths), a sphere a sphere, a cylinder ``[height, radius]`` a cylinder, and a cone ``[height, radius]`` the
    capsule that contains it (its axis as the segment, its base's radius), overshooting (docs, tasks: scene).

    Raises
    ------
    TaskError
        The file is missing or not YAML (naming the task's ``scene``), or a field is wrong (naming the scene file and
        the YAML path: ``world.collision_objects[3].primitives[0].dimensions``); a mesh or plane object.
    """
    file = _moveit_file(doc, "scene", "MoveIt planning scene (YAML)", folder, path)
    if file is None:
        return None
    data = read_bounded(file, "MoveIt planning scene (YAML)", TaskError)
    scene = _parse_yaml(data, file)
    world = scene.get("world") if isinstance(scene, dict) else None
    objects = world.get("collision_objects", []) if isinstance(world, dict) else None
    if not isinstance(objects, list):
        raise TaskError(file, "world.collision_objects", "a list of collision objects (moveit_msgs/PlanningScene)")
    obstacles: list[Obstacle] = []
    for n, entry in enumerate(objects):
        obstacles += _collision_object(entry, f"world.collision_objects[{n}]", file)
        if len(obstacles) > MAX_OBSTACLES:
            raise TaskError(file, "world.collision_objects", f"at most {MAX_OBSTACLES} primitives", "more")
    return SceneFile(path=file, obstacles=tuple(obstacles), data=data, allowed=_allowed_pairs(scene, file))


def _allowed_pairs(scene: Mapping[str, Any], file: Path) -> tuple[tuple[str, str], ...]:
    """The pairs of names whose ``allowed_collision_matrix`` entry is true (``moveit_msgs/AllowedCollisionMatrix``:
    ``entry_names[]`` and the square, symmetric ``entry_values[][]``), each pair once; () without a matrix.

    Its ``default_entry_names`` / ``default_entry_values`` (a name allowed to touch everything) are honoured too, as
    the pairs of that name with every other entry name.

    Raises
    ------
    TaskError
        Naming the scene file and the YAML path (``allowed_collision_matrix.entry_values[3][2]``).
    """
    where = "allowed_collision_matrix"
    matrix = scene.get(where)
    if matrix is None:
        return ()
    if not isinstance(matrix, dict):
        raise TaskError(file, where, "a mapping with entry_names and entry_values", shorten(matrix))
    names = matrix.get("entry_names", [])
    if not isinstance(names, list) or not all(isinstance(n, str) and n for n in names) or len(set(names)) < len(names):
        raise TaskError(file, f"{where}.entry_names", "a list of distinct link or object names", shorten(names))
    values = matrix.get("entry_values", [])
    n = len(names)
    if not isinstance(values, list) or len(values) != n:
        raise TaskError(file, f"{where}.entry_values", f"{n} rows (one per entry name)", shorten(values))
    for i, row in enumerate(values):
        if not isinstance(row, list) or len(row) != n:
            raise TaskError(file, f"{where}.entry_values[{i}]", f"a row of {n} true/false values", shorten(row))
        for j, value in enumerate(row):
            if not isinstance(value, bool):
                raise TaskError(file, f"{where}.entry_values[{i}][{j}]", "true or false", shorten(value))
    for i in range(n):
        for j in range(i):
            if values[i][j] != values[j][i]:
                expected = f"{values[j][i]} as entry_values[{j}][{i}] (the matrix is symmetric)"
                raise TaskError(file, f"{where}.entry_values[{i}][{j}]", expected, values[i][j])
    allowed = [(names[i], names[j]) for i in range(n) for j in range(i + 1, n) if values[i][j]]
    defaults = matrix.get("default_entry_names", [])
    flags = matrix.get("default_entry_values", [])
    if not isinstance(defaults, list) or not all(isinstance(d, str) and d for d in defaults):
        raise TaskError(file, f"{where}.default_entry_names", "a list of names", shorten(defaults))
    if not isinstance(flags, list) or len(flags) != len(defaults) or not all(isinstance(f, bool) for f in flags):
        expected = f"a list of {len(defaults)} true/false values (one per default entry name)"
        raise TaskError(file, f"{where}.default_entry_values", expected, shorten(flags))
    for name, flag in zip(defaults, flags, strict=True):
        if flag:
            allowed += [(name, other) for other in names if other != name]
    return tuple(dict.fromkeys(allowed))


SRDF_MAX_BYTES = 1_000_000  # bytes: a robot's SRDF is a few kB (the UR5's 6 kB, a dual-arm robot's ~50 kB)


def read_srdf_file(doc: Mapping[str, Any], folder: Path, path: Path) -> SrdfFile | None:
    """Read ``srdf``: a MoveIt SRDF relative to the task file, for the link pairs self-collision leaves out.

    Its ``<disable_collisions link1 link2 reason>`` pairs are kept with their reason; ``<enable_collisions>`` pairs
    (newer SRDFs) are checked again, and a ``<disable_default_collisions link>`` leaves out every pair of that link
    but those enabled. Group names are listed by `trajplan check`; the rest (group states, end effectors, virtual
    and passive joints) is MoveIt's planning setup and left: trajplan plans the URDF's chain.

    The XML is parsed strictly, with no recovery, no entity expansion and no network access, as the URDF is.

    Raises
    ------
    TaskError
        The file is missing (naming the task's ``srdf``); not XML (``line 12``), no ``<robot>`` root, or an element
        without its link names (``disable_collisions[3] @link2 (line 52)``), naming the SRDF file.
    """
    file = _moveit_file(doc, "srdf", "MoveIt SRDF", folder, path)
    if file is None:
        return None
    return parse_srdf(read_bounded(file, "MoveIt SRDF", TaskError, SRDF_MAX_BYTES), file)


def parse_srdf(data: bytes, file: Path) -> SrdfFile:
    """`read_srdf_file` of bytes already read from ``file`` (which messages name)."""
    from lxml import etree

    parser = etree.XMLParser(recover=False, remove_comments=True, resolve_entities=False, no_network=True)
    try:
        root = etree.fromstring(data, parser, base_url=str(file))
    except etree.XMLSyntaxError as err:
        raise TaskError(file, f"line {err.lineno}", "well-formed XML (an SRDF)", err.msg) from err
    if root.tag != "robot":
        raise TaskError(file, f"line {root.sourceline}", "a <robot> root element (an SRDF)", f"<{root.tag}>")

    def names(tag: str, keys: tuple[str, ...]) -> list[tuple[str, ...]]:
        found = []
        for k, element in enumerate(root.iterfind(tag)):
            values = tuple(element.get(key) for key in keys)
            for key, value in zip(keys, values, strict=True):
                if not value:
                    where = f"{tag}[{k}] @{key} (line {element.sourceline})"
                    raise TaskError(file, where, "a link name", shorten(value))
            found.append(values)
        return found

    disabled = [(a, b, element.get("reason") or "") for (a, b), element in
                zip(names("disable_collisions", ("link1", "link2")), root.iterfind("disable_collisions"))]  # fmt: skip
    enabled = tuple((a, b) for a, b in names("enable_collisions", ("link1", "link2")))
    for (link,) in names("disable_default_collisions", ("link",)):
        disabled.append((link, DEFAULT_DISABLED, "disable_default_collisions"))
    groups = tuple(name for (name,) in names("group", ("name",)))
    return SrdfFile(path=file, disabled=tuple(disabled), enabled=enabled, groups=groups, data=data)


def _moveit_file(doc: Mapping[str, Any], key: str, what: str, folder: Path, path: Path) -> Path | None:
    """The absolute path of the MoveIt file the task's ``key`` names, relative to the task file; None if absent."""
    name = string_field(doc, key, None, path)
    if name is None:
        return None
    file = (folder / name).resolve()
    if not file.exists():
        raise TaskError(path, key, f"an existing {what} file", shorten(name))
    return file


def _collision_object(entry: object, where: str, file: Path) -> list[Obstacle]:
    """One ``moveit_msgs/CollisionObject``: its primitives as obstacles, named ``<file>:<id>`` (``[k]`` if several)."""
    if not isinstance(entry, dict):
        expected = "a collision object (a mapping with id, primitives, primitive_poses)"
        raise TaskError(file, where, expected, shorten(entry))
    unknown = sorted(set(entry) - set(_OBJECT_KEYS) - set(_OBJECT_LEFT), key=str)
    if unknown:
        raise TaskError(file, f"{where}.{escaped(unknown[0])}", "a key of moveit_msgs/CollisionObject")
    name = entry.get("id", "")
    if not isinstance(name, str):
        raise TaskError(file, f"{where}.id", "a string", shorten(name))
    label = f"{file.name}:{escaped(name) or where}"
    for key in ("meshes", "planes"):
        if entry.get(key):
            raise TaskError(
                file, f"{where}.{key}", f"box, sphere, cylinder or cone primitives only: object '{escaped(name)}' "
                f"has {key} (give it as primitives)",
            )  # fmt: skip
    primitives, poses = entry.get("primitives", []), entry.get("primitive_poses", [])
    for key, value in (("primitives", primitives), ("primitive_poses", poses)):
        if not isinstance(value, list):
            raise TaskError(file, f"{where}.{key}", "a list", shorten(value))
    if len(poses) != len(primitives):
        raise TaskError(
            file, f"{where}.primitive_poses", f"one pose per primitive ({len(primitives)})", f"{len(poses)} poses"
        )
    placed = _pose(entry["pose"], f"{where}.pose", file) if "pose" in entry else np.eye(4)
    obstacles = []
    for k, (primitive, pose) in enumerate(zip(primitives, poses, strict=True)):
        shape, dimensions = _primitive(primitive, f"{where}.primitives[{k}]", file)
        frame = placed @ _pose(pose, f"{where}.primitive_poses[{k}]", file)  # object pose ∘ primitive pose
        center, axes = frame[:3, 3], frame[:3, :3]
        if not np.all(np.abs(center) <= MAX_OBSTACLE_SIZE):
            raise TaskError(
                file, f"{where}.primitive_poses[{k}].position", f"a position within ±{MAX_OBSTACLE_SIZE:g} m",
                shorten(center.tolist()),
            )  # fmt: skip
        field_ = label if len(primitives) == 1 else f"{label}[{k}]"
        for array in (center, axes):
            array.setflags(write=False)
        if shape == "box":
            size = np.array(dimensions)
            size.setflags(write=False)
            obstacles.append(Obstacle(field=field_, shape="box", center=center, size=size, rotation=axes))
        elif shape == "sphere":
            obstacles.append(Obstacle(field=field_, shape="sphere", center=center, radius=dimensions[0]))
        else:  # [height, radius] along z: a cylinder is itself; a cone, the capsule on its axis that contains it
            height, radius = dimensions
            half = 0.5 * height * axes[:, 2]
            a, b = center - half, center + half
            for array in (a, b):
                array.setflags(write=False)
            if shape == "cylinder":
                obstacles.append(Obstacle(field=field_, shape="cylinder", a=a, b=b, radius=radius))
            else:
                obstacles.append(Obstacle(field=field_, shape="capsule", a=a, b=b, radius=radius, stands_for=shape))
    return obstacles


def _primitive(primitive: object, where: str, file: Path) -> tuple[str, tuple[float, ...]]:
    """A ``shape_msgs/SolidPrimitive``: its shape's name and its dimensions (m), checked."""
    if not isinstance(primitive, dict):
        raise TaskError(file, where, "a primitive (a mapping with type and dimensions)", shorten(primitive))
    kind = primitive.get("type")
    shape = _PRIMITIVE_TYPES.get(kind) if isinstance(kind, int) and not isinstance(kind, bool) else None
    if isinstance(kind, str) and kind.lower() in _PRIMITIVE_DIMENSIONS:
        shape = kind.lower()
    if shape is None:
        raise TaskError(
            file, f"{where}.type", "a primitive type: box, sphere, cylinder, cone (or 1, 2, 3, 4)", shorten(kind)
        )
    extra = sorted(set(primitive) - {"type", "dimensions"}, key=str)
    if extra:
        raise TaskError(file, f"{where}.{escaped(extra[0])}", "only type and dimensions (shape_msgs/SolidPrimitive)")
    if "dimensions" not in primitive:
        raise TaskError(file, f"{where}.dimensions", f"the {shape}'s dimensions (required)")
    raw, count = primitive["dimensions"], _PRIMITIVE_DIMENSIONS[shape]
    meaning = {"box": "edge lengths x, y, z", "sphere": "radius"}.get(shape, "height, radius")
    if not isinstance(raw, list) or len(raw) != count:
        raise TaskError(file, f"{where}.dimensions", f"a list of {count} ({meaning}) for a {shape}", shorten(raw))
    sizes = f"a size from {MIN_OBSTACLE_SIZE:g} to {MAX_OBSTACLE_SIZE:g} m"
    return shape, tuple(
        number_field(x, f"{where}.dimensions[{i}]", file, obstacle_size, sizes) for i, x in enumerate(raw)
    )


def _pose(pose: object, where: str, file: Path) -> np.ndarray:
    """A ``geometry_msgs/Pose`` as a (4, 4) transform: position ``[x, y, z]`` and orientation ``[x, y, z, w]``
    (lists, as MotionBenchMaker writes them, or mappings with those keys, as ``rostopic echo`` does)."""
    if not isinstance(pose, dict) or set(pose) - {"position", "orientation"}:
        raise TaskError(file, where, "a pose: a mapping with position and orientation", shorten(pose))
    position = _components(pose.get("position", [0.0, 0.0, 0.0]), "xyz", f"{where}.position", file)
    quaternion = _components(pose.get("orientation", [0.0, 0.0, 0.0, 1.0]), "xyzw", f"{where}.orientation", file)
    norm = float(np.linalg.norm(quaternion))
    if not norm >= _QUATERNION_MIN_NORM:
        raise TaskError(file, f"{where}.orientation", "a quaternion [x, y, z, w] of non-zero norm", quaternion.tolist())
    frame = np.eye(4)
    frame[:3, :3] = quaternion_matrix(quaternion / norm)
    frame[:3, 3] = position
    return frame


def _components(raw: object, names: str, where: str, file: Path) -> np.ndarray:
    if isinstance(raw, dict) and set(raw) <= set(names):
        raw = [raw.get(c, 0.0) for c in names]
    if not isinstance(raw, list) or len(raw) != len(names):
        listed = ", ".join(names)
        raise TaskError(file, where, f"a list [{listed}] or a mapping with keys {listed}", shorten(raw))
    return np.array([number_field(x, f"{where}[{i}]", file) for i, x in enumerate(raw)])


def quaternion_matrix(quaternion: np.ndarray) -> np.ndarray:
    """The rotation matrix of a unit quaternion ``[x, y, z, w]`` (ROS's order; Hamilton's convention, as Eigen).

    quaternion: shape (..., 4). Returns shape (..., 3, 3), the rotated frame's axes as columns.
    """
    x, y, z, w = np.moveaxis(np.asarray(quaternion, float), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=-2,
    )


def read_request_file(doc: Mapping[str, Any], folder: Path, path: Path) -> MotionRequest | None:
    """Read ``request``: a MoveIt motion-plan request (``moveit_msgs/MotionPlanRequest`` as YAML).

    The start is ``start_state.joint_state`` (``name[]``, ``position[]``), the goal the joint constraints of
    ``goal_constraints[0]`` (MoveIt's goals are alternatives: the first is planned to); the rest of the request
    (planner, time, scaling factors, workspace) is MoveIt's planning settings and left.

    Raises
    ------
    TaskError
        The file is missing or not YAML (naming the task's ``request``), or a field is wrong (naming the request
        file and the YAML path: ``goal_constraints[0].joint_constraints[2].position``).
    """
    file = _moveit_file(doc, "request", "MoveIt motion-plan request (YAML)", folder, path)
    if file is None:
        return None
    data = read_bounded(file, "MoveIt motion-plan request (YAML)", TaskError)
    request = _parse_yaml(data, file)
    if not isinstance(request, dict):
        raise TaskError(file, "file", "a motion-plan request (moveit_msgs/MotionPlanRequest)", shorten(request))
    state = request.get("start_state")
    joint_state = state.get("joint_state") if isinstance(state, dict) else None
    where = "start_state.joint_state"
    if not isinstance(joint_state, dict):
        raise TaskError(file, where, "the start's joint state (name[], position[]) (required)", shorten(joint_state))
    names, positions = joint_state.get("name"), joint_state.get("position")
    if not isinstance(names, list):
        raise TaskError(file, f"{where}.name", "a list of joint names", shorten(names))
    if not isinstance(positions, list) or len(positions) != len(names):
        expected = f"a list of {len(names)} positions (one per name)"
        raise TaskError(file, f"{where}.position", expected, shorten(positions))
    start_places = tuple(f"{where}.name[{k}]" for k in range(len(names)))
    start = [
        (_joint_name(name, place, file), number_field(q, f"{where}.position[{k}]", file))
        for k, (name, q, place) in enumerate(zip(names, positions, start_places, strict=True))
    ]
    goals = request.get("goal_constraints")
    if not isinstance(goals, list) or not goals or not isinstance(goals[0], dict):
        raise TaskError(file, "goal_constraints", "a list of goal constraints (required)", shorten(goals))
    where = "goal_constraints[0].joint_constraints"
    constraints = goals[0].get("joint_constraints")
    if not isinstance(constraints, list) or not constraints:
        # position and orientation constraints would need inverse kinematics, which trajplan does not do
        raise TaskError(file, where, "a list of joint constraints (a goal in joint space)", shorten(constraints))
    goal, goal_places = [], []
    for k, constraint in enumerate(constraints):
        if not isinstance(constraint, dict) or "joint_name" not in constraint or "position" not in constraint:
            expected = "a joint constraint with joint_name and position"
            raise TaskError(file, f"{where}[{k}]", expected, shorten(constraint))
        goal_places.append(f"{where}[{k}].joint_name")
        goal.append(
            (
                _joint_name(constraint["joint_name"], goal_places[-1], file),
                number_field(constraint["position"], f"{where}[{k}].position", file),
            )
        )
    ends = []
    for values, field_, places in ((start, "start_state.joint_state", start_places), (goal, where, goal_places)):
        seen: dict[str, str] = {}
        for (name, _), place in zip(values, places, strict=True):
            if name in seen:
                raise TaskError(file, place, f"each joint once (also at {seen[name]})", name)
            seen[name] = place
        ends.append(JointValues(field=field_, names=tuple(n for n, _ in values), values=tuple(v for _, v in values)))
    return MotionRequest(
        path=file, start=ends[0], goal=ends[1], start_places=start_places, goal_places=tuple(goal_places), data=data
    )


def _joint_name(name: object, place: str, file: Path) -> str:
    if not isinstance(name, str) or not name:
        raise TaskError(file, place, "a joint name", shorten(name))
    return name
