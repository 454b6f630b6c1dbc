"""`Solution` ↔ HDF5 round trip: every field bit for bit, with or without a reference, and missing fields named."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from trajplan.errors import InputError
from trajplan.io.hdf5 import write_solution
from trajplan.io.result import read_solution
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


def test_missing_fields_are_named(solution: Solution, tmp_path: Path) -> None:
    import h5py

    path = write_solution(tmp_path / "t.h5", solution)
    with h5py.File(path, "r+") as f:
        del f["solution"].attrs["J"]
    with pytest.raises(InputError, match=r"t\.h5: /solution/@J: expected the trajplan HDF5 layout"):
        read_solution(path)
    with pytest.raises(InputError, match="expected an existing trajectory.h5"):
        read_solution(tmp_path / "none.h5")


def test_the_ways_around_are_stored_and_a_file_without_them_reads_as_none(solution: Solution, tmp_path: Path) -> None:
    import h5py

    planned = dataclasses.replace(solution, history=dataclasses.replace(solution.history, routes=3, route_time=0.25))
    path = write_solution(tmp_path / "t.h5", planned)
    _assert_same(read_solution(path), planned)
    with h5py.File(path, "r+") as f:  # as a file of 0.3 before the ways around
        del f["optimizer"].attrs["routes"], f["optimizer"].attrs["route_time"]
    read = read_solution(path)
    assert (read.history.routes, read.history.route_time) == (0, 0.0)


def test_the_basins_refined_are_stored_and_a_file_without_them_reads_0(solution: Solution, tmp_path: Path) -> None:
    import h5py

    refined = dataclasses.replace(solution, history=dataclasses.replace(solution.history, basins=5))
    path = write_solution(tmp_path / "t.h5", refined)
    assert read_solution(path).history.basins == 5
    _assert_same(read_solution(path), refined)
    with h5py.File(path, "r+") as f:  # as a file written before the basins were counted
        del f["optimizer"].attrs["basins"]
    assert read_solution(path).history.basins == 0


def test_a_profile_on_inserted_knots_keeps_them_and_uneven_knots_are_refused(
    solution: Solution, tmp_path: Path
) -> None:
    import h5py

    from trajplan.method.profile import SplineProfile, knot_positions, resample_spline

    assert isinstance(solution.profile, SplineProfile)
    given = solution.profile.knots
    uniform = knot_positions(solution.profile.ordinates.shape[0] if given is None else given)
    knots = tuple(np.sort(np.concatenate([uniform, [0.5 * (uniform[0] + uniform[1])]])))
    ordinates = resample_spline(solution.profile.ordinates, knots, solution.profile.ends, solution.profile.knots)
    inserted = dataclasses.replace(
        solution, profile=SplineProfile(ordinates=ordinates, ends=solution.profile.ends, knots=knots)
    )
    path = write_solution(tmp_path / "t.h5", inserted)
    read = read_solution(path)
    _assert_same(read, inserted)
    assert read.profile.knots == knots
    with h5py.File(path, "r+") as f:  # two knots swapped: not a spline trajplan wrote
        stored = f["profile/knots"][...]
        stored[[1, 2]] = stored[[2, 1]]
        f["profile/knots"][...] = stored
    with pytest.raises(InputError, match=r"/profile/knots: expected increasing ξ from 0 to 1"):
        read_solution(path)


def test_the_searchs_path_through_many_via_points_reads_back(solution: Solution, tmp_path: Path) -> None:
    # The search's composite profile with 64 via points and 5 path knots a segment has 65 × 4 + 1 = 261 path knots,
    # more than a refinement spline's 257: it was written, then refused on reading (/profile/path_ordinates).
    from trajplan.method.profile import CompositeProfile

    n_dof = solution.profile.ordinates.shape[1]
    path = np.linspace(0.0, 1.0, 65 * 4 + 1)[:, None] * np.ones(n_dof)
    composite = CompositeProfile(path_ordinates=path, motion_ordinates=np.linspace(0.0, 1.0, 5), ends="velocity")
    written = dataclasses.replace(solution, profile=composite)
    read = read_solution(write_solution(tmp_path / "many.h5", written))
    np.testing.assert_array_equal(read.profile.path_ordinates, path)
