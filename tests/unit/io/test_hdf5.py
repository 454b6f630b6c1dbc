"""`Solution` ↔ HDF5 round trip, and the atomic writers: a file or folder under its name is complete or absent."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest

from trajplan.errors import InputError, OutputError
from trajplan.io.atomic import atomic_file, atomic_folder, write_text
from trajplan.io.hdf5 import write_solution
from trajplan.io.result import check_result_folder, read_solution, write_result
from trajplan.plan.solution import Solution
from trajplan.terms import LIMIT_KINDS


def _assert_equal(a: object, b: object, name: str) -> None:
    """Field by field, into nested dataclasses (the profile, the history and its stages), bit for bit."""
    if dataclasses.is_dataclass(b):
        assert type(a) is type(b), name
        for inner in dataclasses.fields(b):
            _assert_equal(getattr(a, inner.name), getattr(b, inner.name), f"{name}.{inner.name}")
    elif isinstance(b, tuple) and b and dataclasses.is_dataclass(b[0]):
        assert len(a) == len(b), name
        for k, (x, y) in enumerate(zip(a, b)):
            _assert_equal(x, y, f"{name}[{k}]")
    else:
        np.testing.assert_array_equal(a, b, err_msg=name)  # bit for bit: HDF5 stores float64 as is


def _assert_same(read: Solution, written: Solution) -> None:
    for field in dataclasses.fields(Solution):
        a, b = getattr(read, field.name), getattr(written, field.name)
        if field.name == "problem":
            # bound again on reading, from the stored task document and the robot file: the same problem
            assert a is not None and a.task.name == b.task.name and a.robot.sha256 == b.robot.sha256
            _assert_equal(a.limits, b.limits, "problem.limits")
            _assert_equal(a.start, b.start, "problem.start") or _assert_equal(a.goal, b.goal, "problem.goal")
        else:
            _assert_equal(a, b, field.name)


def test_hdf5_round_trip_keeps_every_field(solution: Solution, tmp_path: Path) -> None:
    path = write_solution(tmp_path / "trajectory.h5", solution)
    read = read_solution(path)
    _assert_same(read, solution)
    assert isinstance(read.T, float) and isinstance(read.settings.seed, int) and read.settings.survival == "plus"
    assert read.reference is not None and read.reference.source == "Bendali 2012, figure 4.6"
    assert [kind for kind in LIMIT_KINDS if np.any(getattr(read.usage, kind) > 0)]  # usage is data, not zeros
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trajectory.h5"]  # no temporary left


def test_hdf5_round_trip_without_a_reference(solution: Solution, tmp_path: Path) -> None:
    plain = dataclasses.replace(solution, reference=None)
    read = read_solution(write_solution(tmp_path / "t.h5", plain))
    _assert_same(read, plain)


def test_a_read_solution_samples_like_the_solved_one(solution: Solution, tmp_path: Path) -> None:
    read = read_solution(write_solution(tmp_path / "t.h5", solution))
    t = np.linspace(0.0, solution.T, 13).reshape(1, 13)
    a, b = solution.sample(t), read.sample(t)  # b rebuilds the robot from the stored task
    assert a.q.shape == (1, 13, 2) and a.t.shape == (1, 13)
    for name in ("q", "qd", "qdd", "qddd", "tau"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    # at the dense grid's own times, sample reproduces the stored trajectory (same splines, same dynamics)
    stored = solution.trajectory
    again = solution.sample(stored.t)
    np.testing.assert_allclose(again.tau, stored.tau, rtol=0, atol=1e-9)
    np.testing.assert_allclose(again.q, stored.q, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match=r"expected times in \[0, T\]"):
        solution.sample([-0.1])


def test_missing_fields_are_named(solution: Solution, tmp_path: Path) -> None:
    import h5py

    path = write_solution(tmp_path / "t.h5", solution)
    with h5py.File(path, "r+") as f:
        del f["solution"].attrs["J"]
    with pytest.raises(InputError, match=r"t\.h5: /solution/@J: expected the trajplan HDF5 layout"):
        read_solution(path)
    with pytest.raises(InputError, match="expected an existing trajectory.h5"):
        read_solution(tmp_path / "none.h5")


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


def test_write_result_writes_extra_files_and_refuses_a_foreign_folder(solution: Solution, tmp_path: Path) -> None:
    folder = write_result(tmp_path / "r", solution, plot_format=None, extra_files={"result.json": "{}"})
    assert sorted(p.name for p in folder.iterdir()) == ["manifest.json", "result.json", "trajectory.h5"]
    write_result(folder, solution, plot_format=None)  # an earlier result is replaced
    assert sorted(p.name for p in folder.iterdir()) == ["manifest.json", "trajectory.h5"]
    foreign = tmp_path / "home"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("")
    with pytest.raises(OutputError, match="home: output: expected a new or empty folder"):
        check_result_folder(foreign)
    with pytest.raises(OutputError):
        write_result(foreign, solution, plot_format=None)
    assert sorted(p.name for p in foreign.iterdir()) == ["thesis.tex"]


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
