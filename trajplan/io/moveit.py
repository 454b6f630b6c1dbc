"""MoveIt's `joint_limits.yaml` → the limits a task reads between the robot's and its own `[limits]`."""

from __future__ import annotations

import functools
import math
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from trajplan.errors import TaskError, escaped, shorten
from trajplan.files import read_bounded
from trajplan.io.fields import boolean_field, number_field, string_field
from trajplan.problem.spec import JointValues, LimitOverrides, LimitsFile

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
    import yaml  # deferred: only tasks with a limits file pay for PyYAML's import

    try:
        text = data.decode("utf-8")
        _check_events(yaml.parse(text), file)
        limits = yaml.load(text, Loader=_loader())  # noqa: S506 (a SafeLoader that refuses duplicate keys)
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        place = getattr(err, "problem_mark", None)
        where = f"line {place.line + 1}, column {place.column + 1}" if place is not None else "file"
        raise TaskError(file, where, "valid YAML", str(err).splitlines()[0][:80]) from err
    except RecursionError as err:
        raise TaskError(file, "file", f"YAML nested at most {MAX_DEPTH} deep") from err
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
