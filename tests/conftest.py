"""Paths to the project's robots, tasks and test data; no global state."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def robots_dir() -> Path:
    return ROOT / "robots"


@pytest.fixture
def tasks_dir() -> Path:
    return ROOT / "tasks"


@pytest.fixture
def data_dir() -> Path:
    return Path(__file__).resolve().parent / "data"
