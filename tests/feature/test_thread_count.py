"""The same task and seed give the same result bit for bit whatever the number of BLAS threads (README, Performance):
a laptop, a one-CPU container and a Dask worker reproduce each other's batches."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

import trajplan
from trajplan.io.hdf5 import _items

ROOT = Path(__file__).resolve().parents[2]


# the thesis's PUMA inertias are not realisable: a warning that the robot's own tests check
@pytest.mark.filterwarnings("ignore::trajplan.robot.chain.InertiaWarning")
def test_one_blas_thread_or_several_give_identical_datasets(tmp_path: Path) -> None:
    task = ROOT / "tasks" / "thesis" / "ex5-puma560.toml"  # 6 joints: the refinement's matrices are the largest
    overrides = {"population": 20, "generations": 6, "refine_knots": 9}
    files = []
    for threads in (1, 2):
        with threadpool_limits(limits=threads, user_api="blas"):
            solution = trajplan.solve(task, **overrides)
            # the caller's setting is left as it was
            assert all(pool["num_threads"] == threads for pool in threadpool_info() if pool["user_api"] == "blas")
        files.append(trajplan.save(solution, tmp_path / f"threads{threads}", None) / "trajectory.h5")
    with h5py.File(files[0]) as one, h5py.File(files[1]) as two:
        first, second = _items(one), _items(two)
    assert sorted(first) == sorted(second)
    timing = {
        "/optimizer/@wall_time",
        "/optimizer/@search_time",
        "/optimizer/@route_time",
        "/optimizer/stages/seconds",
        "/integrity/@sha256",
    }
    for key in sorted(set(first) - timing):
        assert np.array_equal(np.asarray(first[key]), np.asarray(second[key])), key
