"""Result folders and stored solutions read back: a read solution samples like the solved one (its robot bound again
from the stored task), and `write_result` writes its extra files and refuses a folder that is not a result's."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from trajplan.errors import OutputError
from trajplan.io.hdf5 import write_solution
from trajplan.io.result import check_result_folder, read_solution, write_result
from trajplan.plan.solution import Solution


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
