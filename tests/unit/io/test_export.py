"""`trajplan.export`: the export times, the CSV / JointTrajectory / npz encodings, exact resampling of a solution."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from trajplan.errors import InputError, TrajplanError
from trajplan.io.export import (
    MAX_POINTS,
    TIME_RESOLUTION,
    ExportError,
    check_export_path,
    csv_header,
    export_times,
    export_trajectory,
    to_csv,
    to_joint_trajectory,
    to_json,
    to_npz,
)
from trajplan.plan.solution import Solution, Trajectory

SERIES = ("q", "qd", "qdd", "qddd", "tau")
INT32_MAX = 2**31 - 1


def _trajectory(t: np.ndarray, n_dof: int, seed: int) -> Trajectory:
    """Random values of every magnitude (1e-300 … 1e6, both signs, and -0.0): a round trip must keep each bit."""
    rng = np.random.default_rng(seed)
    values = {
        kind: rng.choice([-1.0, 1.0], (len(t), n_dof)) * 10.0 ** rng.uniform(-300, 6, (len(t), n_dof))
        for kind in SERIES
    }
    values["qd"][0] = -0.0
    return Trajectory(t=t, **values)


# ------------------------------------------------------------------------------------------------- export times


def test_times_on_a_multiple_of_the_step_are_the_decimal_grid() -> None:
    t = export_times(0.5, rate=1000)
    # Independent: the decimal times k/1000 themselves; T = 0.5 is the 501st, not added twice.
    np.testing.assert_array_equal(t, np.arange(501) / 1000)
    assert t[0] == 0.0 and t[-1] == 0.5


def test_times_end_at_the_transfer_time_even_off_the_steps_multiples() -> None:
    T = 0.5083
    t = export_times(T, dt=0.001)
    assert len(t) == 510 and t[-1] == T  # 0, 0.001, …, 0.508, then T
    np.testing.assert_allclose(t[:-1], np.arange(509) * 0.001, rtol=0, atol=0)
    assert t[-1] - t[-2] == pytest.approx(0.0003, abs=1e-15)


def test_a_step_longer_than_the_motion_gives_both_ends() -> None:
    np.testing.assert_array_equal(export_times(0.3, dt=1.0), [0.0, 0.3])
    np.testing.assert_array_equal(export_times(0.3, rate=2), [0.0, 0.3])


def test_a_grid_time_within_a_nanosecond_of_the_end_is_the_end() -> None:
    # 0.5 is 0.4 ns before T: it would share T's nanosecond in a ROS Duration, so T replaces it.
    t = export_times(0.5 + 0.4e-9, rate=1000)
    assert len(t) == 501 and t[-2] == 0.499 and t[-1] == 0.5 + 0.4e-9
    # 2 ns before T it is a point of its own.
    t = export_times(0.5 + 2e-9, rate=1000)
    assert len(t) == 502 and t[-2] == 0.5


def test_times_increase_by_the_step_and_at_least_a_nanosecond() -> None:
    rng = np.random.default_rng(11)
    for T, step in zip(rng.uniform(0.01, 20.0, 100), 10.0 ** rng.uniform(-3, 0.5, 100)):
        t = export_times(T, dt=step)
        gaps = np.diff(t)
        assert t[0] == 0.0 and t[-1] == T
        np.testing.assert_allclose(gaps[:-1], step, rtol=1e-9)  # k·dt: rounding of k·dt only
        assert TIME_RESOLUTION < gaps[-1] <= step + TIME_RESOLUTION
        k = 0  # brute force: count the grid times at least 1 ns before T
        while k * step < T - TIME_RESOLUTION:
            k += 1
        assert len(t) == k + 1


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"rate": 0}, r"rate: expected a positive finite number \(Hz\), got 0"),
        ({"rate": -100.0}, r"rate: expected a positive finite number \(Hz\), got -100.0"),
        ({"rate": math.nan}, r"rate: expected a positive finite number \(Hz\), got nan"),
        ({"rate": math.inf}, r"rate: expected a positive finite number \(Hz\), got inf"),
        ({"rate": True}, r"rate: expected a positive finite number \(Hz\), got True"),
        ({"rate": "100"}, r"rate: expected a positive finite number \(Hz\), got '100'"),
        ({"dt": 0.0}, r"dt: expected a positive finite number \(s\), got 0.0"),
        ({"dt": -math.inf}, r"dt: expected a positive finite number \(s\), got -inf"),
        ({"rate": 100, "dt": 0.01}, r"rate, dt: expected exactly one of them, got 'both'"),
        ({}, r"rate, dt: expected exactly one of them, got 'neither'"),
        ({"dt": 1e-10}, r"dt: expected at least 1e-09 s \(ROS time counts nanoseconds\), got 1e-10"),
        ({"rate": 2e9}, r"rate: expected at most 1e\+09 Hz \(ROS time counts nanoseconds\), got 2000000000.0"),
        # 0.5 s at 10 MHz: 5·10⁶ points, above the bound of 10⁶
        ({"rate": 1e7}, r"rate: expected at most 1999996 Hz \(at most 1000000 points over T = 0.5 s\), got 10000000.0"),
        ({"dt": 1e-7}, r"dt: expected at least 5.00001e-07 s \(at most 1000000 points over T = 0.5 s\), got 1e-07"),
    ],
)
def test_bad_rates_are_refused_with_the_parameter_named(kwargs: dict, message: str) -> None:
    with pytest.raises(ExportError, match=f"^{message}$"):
        export_times(0.5, **kwargs)


def test_the_point_bound_is_exact() -> None:
    assert MAX_POINTS == 1_000_000
    # T = 1 s at 999,998 Hz: k = 0 … 999,998 (the last is 1 s itself), so 999,999 points: allowed.
    assert len(export_times(1.0, rate=MAX_POINTS - 2)) == MAX_POINTS - 1
    with pytest.raises(ExportError, match="at most 1000000 points"):
        export_times(1.0, rate=MAX_POINTS + 1)


def test_export_errors_are_trajplan_errors() -> None:
    assert issubclass(ExportError, TrajplanError)


# ---------------------------------------------------------------------------------------------------- encodings


def test_csv_header_names_joint_series_and_unit() -> None:
    header = csv_header(["shoulder", "slide"], ["rad", "m"])
    assert header == [
        "t [s]",
        "shoulder q [rad]",
        "slide q [m]",
        "shoulder qd [rad/s]",
        "slide qd [m/s]",
        "shoulder qdd [rad/s²]",
        "slide qdd [m/s²]",
        "shoulder qddd [rad/s³]",
        "slide qddd [m/s³]",
        "shoulder tau [N·m]",
        "slide tau [N]",
    ]


def test_csv_reads_back_bit_for_bit() -> None:
    t = export_times(0.37, rate=250)
    run = _trajectory(t, 3, seed=1)
    text = to_csv(run, ["a", "b,c", 'd"e'], ["rad", "m", "rad"])  # names needing CSV quoting
    rows = list(csv.reader(io.StringIO(text)))
    assert rows[0] == csv_header(["a", "b,c", 'd"e'], ["rad", "m", "rad"])
    table = np.array(rows[1:], dtype=float)
    assert table.shape == (len(t), 1 + 5 * 3)
    np.testing.assert_array_equal(table[:, 0], t)  # repr of a double reads back to the same double
    for i, kind in enumerate(SERIES):
        np.testing.assert_array_equal(table[:, 1 + 3 * i : 1 + 3 * (i + 1)], getattr(run, kind))
    assert np.signbit(table[0, 4])  # -0.0 keeps its sign
    # numpy's own reader agrees
    np.testing.assert_array_equal(np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1), table)


def _check_joint_trajectory(message: dict, n_dof: int, T: float) -> None:
    """Field names and types of ROS 2 trajectory_msgs/msg/JointTrajectory (ros2/common_interfaces' .msg files)."""
    assert set(message) == {"header", "joint_names", "points"}
    header = message["header"]  # std_msgs/Header: builtin_interfaces/Time stamp, string frame_id
    assert set(header) == {"stamp", "frame_id"} and isinstance(header["frame_id"], str)
    _check_time(header["stamp"])
    names = message["joint_names"]
    assert isinstance(names, list) and len(names) == n_dof and all(isinstance(n, str) for n in names)
    ns = []
    for point in message["points"]:  # JointTrajectoryPoint: four float64[] and a Duration
        assert set(point) == {"positions", "velocities", "accelerations", "effort", "time_from_start"}
        for key in ("positions", "velocities", "accelerations", "effort"):
            values = point[key]
            assert isinstance(values, list) and len(values) in ({n_dof} if key != "effort" else {0, n_dof})
            assert all(type(x) is float and math.isfinite(x) for x in values)
        ns.append(_check_time(point["time_from_start"]))
    assert ns[0] == 0 and all(b > a for a, b in zip(ns, ns[1:])), "time_from_start strictly increasing from 0"
    assert abs(ns[-1] - T * 1e9) <= 1.0, "the last point is T, to 1 ns"


def _check_time(value: dict) -> int:
    """builtin_interfaces Duration / Time: int32 sec, uint32 nanosec in [0, 10⁹). Returns the time in ns."""
    assert set(value) == {"sec", "nanosec"}
    sec, nanosec = value["sec"], value["nanosec"]
    assert type(sec) is int and type(nanosec) is int  # not bool, not float
    assert -(2**31) <= sec <= INT32_MAX and 0 <= nanosec < 10**9
    return sec * 10**9 + nanosec


def test_joint_trajectory_has_the_messages_fields_and_types() -> None:
    T = 2.0000000016  # s: crosses whole seconds; its last nanosecond rounds
    t = export_times(T, rate=3)  # 0, 1/3, …, 2, T (2 is 1.6 ns before T: its own point)
    run = _trajectory(t, 2, seed=2)
    message = json.loads(to_json(to_joint_trajectory(run, ["j1", "j2"])))
    _check_joint_trajectory(message, 2, T)
    assert message["header"] == {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}
    points = message["points"]
    assert [p["time_from_start"] for p in points[:4]] == [
        {"sec": 0, "nanosec": 0},
        {"sec": 0, "nanosec": 333333333},
        {"sec": 0, "nanosec": 666666667},
        {"sec": 1, "nanosec": 0},
    ]
    assert points[-2]["time_from_start"] == {"sec": 2, "nanosec": 0}
    assert points[-1]["time_from_start"] == {"sec": 2, "nanosec": 2}  # 1.6 ns rounds to 2
    for key, kind in (("positions", "q"), ("velocities", "qd"), ("accelerations", "qdd"), ("effort", "tau")):
        np.testing.assert_array_equal([p[key] for p in points], getattr(run, kind))  # JSON keeps each double


def test_joint_trajectory_without_effort_leaves_it_empty() -> None:
    run = _trajectory(export_times(0.2, rate=100), 4, seed=3)
    message = to_joint_trajectory(run, ["a", "b", "c", "d"], frame_id="base", effort=False)
    _check_joint_trajectory(message, 4, 0.2)
    assert all(p["effort"] == [] for p in message["points"]) and message["header"]["frame_id"] == "base"


def test_json_refuses_nan() -> None:
    run = _trajectory(np.array([0.0, 1.0]), 1, seed=4)
    run.q[1, 0] = np.nan
    with pytest.raises(ValueError, match="not JSON compliant"):
        to_json(to_joint_trajectory(run, ["a"]))


def test_npz_holds_every_array_and_loads_without_pickle() -> None:
    t = export_times(0.61, dt=0.002)
    run = _trajectory(t, 3, seed=5)
    content = to_npz(run, ["a", "b", "c"], ["rad", "m", "rad"], T=0.61, J=0.42)
    with np.load(io.BytesIO(content), allow_pickle=False) as npz:
        assert set(npz.files) == {"t", *SERIES, "joint_names", "joint_units", "T", "J"}
        np.testing.assert_array_equal(npz["t"], t)
        for kind in SERIES:
            np.testing.assert_array_equal(npz[kind], getattr(run, kind))
        assert npz["joint_names"].tolist() == ["a", "b", "c"] and npz["joint_units"].tolist() == ["rad", "m", "rad"]
        assert npz["T"].shape == () and float(npz["T"]) == 0.61 and float(npz["J"]) == 0.42


def test_a_folder_is_not_an_export_path(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=f"^{tmp_path}: output: expected a file to write, not a folder"):
        check_export_path(tmp_path)
    check_export_path(tmp_path / "new.csv")  # an absent file is fine


# ------------------------------------------------------------------------------------------ a solution, exactly


def test_export_at_the_dense_grids_step_gives_the_stored_samples(solution: Solution) -> None:
    # The solve's dense re-check sampled the profile at ξ_j = j/300 by its own code path (solver → profile →
    # dynamics). Exported at dt = T/300, the times are those up to the rounding of k·dt (≤ 1e-16 s), and the
    # values must be the stored ones to rounding: 1e-12 of each series' largest value (measured ≤ 8e-14).
    n_t = len(solution.trajectory.t)
    done = export_trajectory(solution, "npz", dt=solution.T / (n_t - 1))
    with np.load(io.BytesIO(done.content)) as npz:
        np.testing.assert_allclose(npz["t"], solution.trajectory.t, rtol=0, atol=1e-15)
        for kind in SERIES:
            stored = getattr(solution.trajectory, kind)
            for i in range(stored.shape[1]):
                scale = np.abs(stored[:, i]).max()
                np.testing.assert_allclose(npz[kind][:, i], stored[:, i], rtol=0, atol=1e-12 * scale, err_msg=kind)


@pytest.mark.parametrize("fmt", ["csv", "json", "npz"])
def test_every_format_holds_the_exact_samples_at_its_times(solution: Solution, fmt: str) -> None:
    done = export_trajectory(solution, fmt, rate=997)  # a rate whose grid misses the dense one
    t = export_times(solution.T, rate=997)
    expected = solution.sample(t)
    n_dof = len(solution.joint_names)
    if fmt == "csv":
        rows = list(csv.reader(io.StringIO(done.content.decode())))
        assert rows[0] == csv_header(solution.joint_names, solution.joint_units)
        table = np.array(rows[1:], dtype=float)
        got = {"t": table[:, 0], **{k: table[:, 1 + n_dof * i : 1 + n_dof * (i + 1)] for i, k in enumerate(SERIES)}}
    elif fmt == "json":
        message = json.loads(done.content)
        _check_joint_trajectory(message, n_dof, solution.T)
        assert message["joint_names"] == list(solution.joint_names)
        points = message["points"]
        got = {
            "t": np.array([p["time_from_start"]["sec"] + p["time_from_start"]["nanosec"] * 1e-9 for p in points]),
            "q": np.array([p["positions"] for p in points]),
            "qd": np.array([p["velocities"] for p in points]),
            "qdd": np.array([p["accelerations"] for p in points]),
            "tau": np.array([p["effort"] for p in points]),
        }
    else:
        with np.load(io.BytesIO(done.content)) as npz:
            got = {k: npz[k] for k in ("t", *SERIES)}
            assert float(npz["T"]) == solution.T and float(npz["J"]) == solution.J
    # The same samples, re-read: 1e-12 relative to each value (the file keeps every double: exact in fact), but
    # JSON's time, which counts whole nanoseconds (0.5 ns).
    np.testing.assert_allclose(got["t"], t, rtol=0, atol=0.5e-9 if fmt == "json" else 0)
    for kind in set(got) - {"t"}:
        np.testing.assert_allclose(got[kind], getattr(expected, kind), rtol=1e-12, atol=0, err_msg=kind)
    assert got["t"][0] == 0.0
    np.testing.assert_array_equal(done.trajectory.t, t)
    assert done.format == fmt and done.step == 1 / 997


def test_export_starts_and_ends_at_the_tasks_rest_positions(solution: Solution) -> None:
    run = export_trajectory(solution, "csv", dt=0.01).trajectory
    # Independent of the profile: the task's start and goal (ibm-small.toml), at rest at both ends.
    np.testing.assert_allclose(run.q[0], [0.0, 0.689], rtol=0, atol=1e-12)
    np.testing.assert_allclose(run.q[-1], [0.433, -0.689], rtol=0, atol=1e-12)
    np.testing.assert_allclose(run.qd[[0, -1]], 0.0, rtol=0, atol=1e-12)
    assert run.t[-1] == solution.T


def test_an_unknown_format_is_refused(solution: Solution) -> None:
    with pytest.raises(ExportError, match=r"^format: expected csv, json or npz, got 'xml'$"):
        export_trajectory(solution, "xml", rate=100)


def test_export_solution_writes_the_file_atomically(solution: Solution, tmp_path: Path) -> None:
    import trajplan

    path = trajplan.export_solution(solution, tmp_path / "a" / "t.json", "json", rate=200, effort=False)
    assert path == tmp_path / "a" / "t.json" and sorted(p.name for p in path.parent.iterdir()) == ["t.json"]
    assert path.read_bytes() == export_trajectory(solution, "json", rate=200, effort=False).content
    with pytest.raises(ExportError, match="^rate: expected a positive finite number"):
        trajplan.export_solution(solution, tmp_path / "b.csv", "csv", rate=-1)
    with pytest.raises(InputError, match="output: expected a file to write, not a folder"):
        trajplan.export_solution(solution, tmp_path, "csv", dt=0.01)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a"]  # nothing else written
