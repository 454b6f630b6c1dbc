"""The validators of a task's fields: each names the dotted field and what it expected, with the value shortened."""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np

from trajplan.errors import MAX_SHOWN_CHARS, TaskError, shorten
from trajplan.io.expression import EXPRESSION, OVERFLOW_NUMBER, ExpressionBoundError, parse_expression
from trajplan.problem.spec import JointValues

if sys.version_info >= (3, 11):
    pass
else:  # pragma: no cover - exercised only on Python 3.10
    pass


_SAFE_NAME = re.compile(r"[A-Za-z0-9._-]+")


_Check = Callable[[float], bool]


def _is_number(value: object) -> bool:
    # TOML's true/false are Python bools, which are ints: a boolean is never accepted as a number.
    return isinstance(value, int | float) and not isinstance(value, bool)


def _dotted(section: str, key: str) -> str:
    return f"{section}.{key}" if section else key


def check_keys(table: Mapping[str, Any], allowed: Sequence[str], section: str, path: Path) -> None:
    """Reject the first key of ``table`` that is not in ``allowed`` (typos must not be ignored silently)."""
    for key in table:
        if key not in allowed:
            # The key is the user's text in the field too: cut there as well.
            name = key if len(key) <= MAX_SHOWN_CHARS else key[: MAX_SHOWN_CHARS - 1] + "…"
            raise TaskError(path, _dotted(section, name), f"a known key (one of: {', '.join(allowed)})", shorten(key))


def table_field(doc: Mapping[str, Any], key: str, path: Path, required: bool = False) -> dict[str, Any]:
    if key not in doc:
        if required:
            raise TaskError(path, key, f"a [{key}] table (required)")
        return {}
    value = doc[key]
    if not isinstance(value, dict):
        raise TaskError(path, key, f"a [{key}] table", shorten(value))
    return value


def string_field(doc: Mapping[str, Any], key: str, default: str | None, path: Path, section: str = "") -> str | None:
    if key not in doc:
        return default
    value = doc[key]
    if not isinstance(value, str):
        raise TaskError(path, _dotted(section, key), "a string", shorten(value))
    return value


def task_name(doc: Mapping[str, Any], path: Path) -> str:
    name = string_field(doc, "name", None, path)
    given = name is not None
    name = name if given else path.stem
    if not _SAFE_NAME.fullmatch(name) or name in (".", ".."):
        hint = "" if given else f" (the file's stem {name!r} is not one: set name)"
        raise TaskError(path, "name", f"a folder name of letters, digits, '-', '_' or '.'{hint}", shorten(name))
    return name


def number_field(
    value: object, field_: str, path: Path, check: _Check = math.isfinite, expected: str = "a finite number"
) -> float:
    """Return a plain TOML number (no expression, no boolean) that passes ``check``."""
    if not _is_number(value) or not check(_float(cast(float, value))):
        raise TaskError(path, field_, expected, shorten(value))
    return float(cast(float, value))


def vector_field(
    doc: Mapping[str, Any], key: str, size: int, default: Sequence[float], path: Path, field_: str
) -> np.ndarray:
    """Return ``doc[key]`` as ``size`` finite numbers (read-only array), or ``default`` when absent."""
    raw = doc.get(key, default)
    if not isinstance(raw, list | tuple) or len(raw) != size:
        raise TaskError(path, field_, f"a list of {size} numbers", shorten(raw))
    out = np.array([number_field(x, f"{field_}[{k}]", path, expected="a finite number") for k, x in enumerate(raw)])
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
                raise TaskError(path, field_, str(err), shorten(raw)) from err
            except (ValueError, OverflowError) as err:
                raise TaskError(path, field_, EXPRESSION, shorten(raw)) from err
    elif isinstance(raw, _Overflowed):
        raise TaskError(path, field_, OVERFLOW_NUMBER, raw)
    elif _is_number(raw):
        value = _float(cast(float, raw))
    else:
        raise TaskError(path, field_, EXPRESSION, shorten(raw))
    # Written as "not check" so that NaN (TOML's nan) fails every rule.
    if not check(value):
        raise TaskError(path, field_, expected, shorten(raw))
    return value


def joint_values_field(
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
        path, field_, f"{shapes}a non-empty list (one value per joint) or a table keyed by joint name", shorten(raw)
    )


def boolean_field(entry: Mapping[str, Any], key: str, field_: str, path: Path) -> bool:
    value = entry.get(key, False)
    if not isinstance(value, bool):
        raise TaskError(path, field_, "true or false", shorten(value))
    return value


def array_of_tables(doc: Mapping[str, Any], key: str, field_: str, path: Path, maximum: int) -> list[dict[str, Any]]:
    """An array of tables (``[[motion.via]]``), at most ``maximum`` of them; [] when absent."""
    raw = doc.get(key, [])
    if not isinstance(raw, list) or not all(isinstance(entry, dict) for entry in raw):
        raise TaskError(path, field_, f"an array of tables ([[{field_}]])", shorten(raw))
    if len(raw) > maximum:
        raise TaskError(path, field_, f"at most {maximum} entries", len(raw))
    return raw


def integer_field(raw: Mapping[str, Any], key: str, default: int, minimum: int, path: Path, maximum: int) -> int:
    """Return ``raw[key]`` (or ``default``): an integer in [minimum, maximum], no boolean."""
    value = raw.get(key, default)
    if not (isinstance(value, int) and not isinstance(value, bool) and value >= minimum):
        raise TaskError(path, f"optimizer.{key}", f"an integer ≥ {minimum}", shorten(value))
    if value > maximum:
        raise TaskError(path, f"optimizer.{key}", f"an integer ≤ {maximum}", shorten(value))
    return value


@dataclass(frozen=True)
class _Overflowed:
    """A TOML float whose spelling overflows (``1e999``): kept as written, so that no rule reads it as ``inf``.

    Every reader of a number refuses it (`_is_number` is false for it), and `_joint_value`, where ``inf`` means
    "no limit", names the overflow. Its repr is the spelling, as an error message shows it.
    """

    spelling: str

    def __repr__(self) -> str:
        return self.spelling


def toml_float(spelling: str) -> float | _Overflowed:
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
