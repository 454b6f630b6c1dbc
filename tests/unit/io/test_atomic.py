"""The atomic writers: a file or folder under its name is complete or absent, never followed through a symlink, with
the permissions the umask gives."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from trajplan.io.atomic import atomic_file, atomic_folder, write_text


def test_atomic_file_keeps_the_old_content_when_writing_fails(tmp_path: Path) -> None:
    path = write_text(tmp_path / "summary.csv", "old\n")
    with pytest.raises(RuntimeError), atomic_file(path) as stream:
        stream.write(b"half")
        raise RuntimeError("killed")
    assert path.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.csv"]
    assert oct(path.stat().st_mode & 0o777) == oct(0o666 & ~_umask())  # not tempfile's private 0o600


def test_atomic_file_replaces_a_symlink_instead_of_following_it(tmp_path: Path) -> None:
    target = tmp_path / "elsewhere.txt"
    target.write_text("precious")
    link = tmp_path / "result.txt"
    link.symlink_to(target)
    write_text(link, "new")
    assert target.read_text() == "precious" and not link.is_symlink() and link.read_text() == "new"


def test_atomic_folder_swaps_a_complete_folder_or_nothing(tmp_path: Path) -> None:
    folder = tmp_path / "result"
    with atomic_folder(folder) as staging:
        (staging / "a.txt").write_text("1")
    with pytest.raises(RuntimeError), atomic_folder(folder) as staging:
        (staging / "b.txt").write_text("2")
        raise RuntimeError("killed")
    assert sorted(p.name for p in folder.iterdir()) == ["a.txt"]  # the old folder, untouched
    with atomic_folder(folder) as staging:
        (staging / "c.txt").write_text("3")
    assert sorted(p.name for p in folder.iterdir()) == ["c.txt"]  # replaced as a whole
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result"]  # no .partial or .old left
    assert oct(folder.stat().st_mode & 0o777) == oct(0o777 & ~_umask())


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
