"""MoveIt's `joint_limits.yaml` → the limits a task reads between the robot's and its own `[limits]`."""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from trajplan.errors import TaskError, shorten
from trajplan.io.fields import boolean_field, number_field, string_field
from trajplan.problem.spec import JointValues, LimitOverrides, LimitsFile

if sys.version_info >= (3, 11):
    pass
else:  # pragma: no cover - exercised only on Python 3.10
    pass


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


def read_limits_file(doc: Mapping[str, Any], folder: Path, path: Path) -> LimitsFile | None:
    """Read ``limits_file``: a MoveIt ``joint_limits.yaml`` relative to the task file (README, limits)."""
    name = string_field(doc, "limits_file", None, path)
    if name is None:
        return None
    file = (folder / name).resolve()
    if not file.is_file():
        raise TaskError(path, "limits_file", "an existing MoveIt joint_limits.yaml file", shorten(name))
    if file.stat().st_size > LIMITS_FILE_MAX_BYTES:
        raise TaskError(path, "limits_file", f"a file of at most {LIMITS_FILE_MAX_BYTES} bytes", shorten(name))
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
                    entry[key], f"{where}.{key}", file, lambda v: 0 < v < math.inf, "a positive finite number"
                )
        if (
            boolean_field(entry, "has_deceleration_limits", f"{where}.has_deceleration_limits", file)
            and "max_deceleration" in entry
        ):
            # trajplan's acceleration limit is symmetric: a stricter deceleration limit bounds both.
            deceleration = abs(
                number_field(
                    entry["max_deceleration"], f"{where}.max_deceleration", file, lambda v: v != 0, "a non-zero number"
                )
            )
            tables["acceleration"][str(joint)] = min(tables["acceleration"].get(str(joint), math.inf), deceleration)
        if boolean_field(entry, "has_position_limits", f"{where}.has_position_limits", file):
            for bound, key in (("lower", "min_position"), ("upper", "max_position")):
                if key not in entry:
                    raise TaskError(file, f"{where}.{key}", "a value, since has_position_limits is true")
                tables[bound][str(joint)] = number_field(entry[key], f"{where}.{key}", file)
    overrides = {
        kind: JointValues(field=f"limits_file ({file.name})", names=tuple(table), values=tuple(table.values()))
        for kind, table in tables.items()
        if table
    }
    return LimitsFile(path=file, limits=LimitOverrides(**overrides))
