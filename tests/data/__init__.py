"""Data made for the tests: TOML tasks, URDFs, golden values, the closed-form arm of `data.arm2r`, the URDF texts
and published arms of `data.urdfs`, and the hand-built solution and figure-text checks of `data.plots`.

Test modules import this package as ``data`` (pytest puts ``tests/`` on ``sys.path`` for its conftest.py).
"""

from __future__ import annotations

import re
from pathlib import Path

DATA = Path(__file__).resolve().parent


def task_text(name: str) -> str:
    """The text of the task file ``tests/data/<name>`` with its robot path made absolute.

    Tests write the text into a temporary folder, where the file's own relative robot path would not resolve.
    """
    text = (DATA / name).read_text(encoding="utf-8")

    def absolute(match: re.Match[str]) -> str:
        return f'robot = "{(DATA / match.group(1)).resolve()}"'

    return re.sub(r'^robot = "([^"]+)"', absolute, text, count=1, flags=re.MULTILINE)
