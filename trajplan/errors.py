"""The errors trajplan raises: the CLI catches `TrajplanError` and nothing else."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

_MISSING = object()


class TrajplanError(Exception):
    """Base of every error that trajplan reports to its user (anything else is a bug)."""


class InputError(TrajplanError):
    """A task or robot file is wrong; the message names the file, the field and what was expected."""

    def __init__(self, path: Path | str, field: str, expected: str, got: object = _MISSING) -> None:
        self.path, self.field, self.expected, self.got = Path(path), field, expected, got
        detail = "" if got is _MISSING else f", got {got!r}"
        super().__init__(f"{path}: {field}: expected {expected}{detail}")


class TaskError(InputError):
    """A task file (TOML) is wrong."""


class RobotError(InputError):
    """A robot file (URDF) is wrong."""


class InfeasibleTaskError(TrajplanError):
    """No profile satisfies every limit; the message names the limit that binds."""

    def __init__(self, message: str, binding: str = "") -> None:
        self.binding = binding
        super().__init__(message)


class OutputError(TrajplanError):
    """A result cannot be written where asked: a file in the way, no permission, a full or read-only disk.

    The message names the path, what it should have been and the operating system's reason.
    """

    def __init__(self, path: Path | str, expected: str, got: str) -> None:
        self.path, self.expected, self.got = Path(path), expected, got
        super().__init__(f"{path}: output: expected {expected}, got {got}")


MAX_SHOWN_CHARS = 80  # characters of a user's value echoed in an error message, ellipsis included


@dataclass(frozen=True)
class Verbatim:
    """A value shown as given text: its repr is the text, as ``{got!r}`` prints it (a cut value, or one with a note)."""

    text: str

    def __repr__(self) -> str:
        return self.text


def shorten(value: object) -> object:
    """Return ``value`` for an error message, or a stand-in whose repr is cut to MAX_SHOWN_CHARS (with "…").

    A rejected million-character expression or a 10^5-element list must not be echoed whole to stderr.
    """
    text = repr(value)
    return value if len(text) <= MAX_SHOWN_CHARS else Verbatim(text[: MAX_SHOWN_CHARS - 1] + "…")


def escaped(text: object) -> str:
    """``text`` fit to echo on a terminal: control characters (an escape sequence in a joint name) as ``\\x1b``,
    and cut to MAX_SHOWN_CHARS."""
    shown = "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))
    return shown if len(shown) <= MAX_SHOWN_CHARS else shown[: MAX_SHOWN_CHARS - 1] + "…"
