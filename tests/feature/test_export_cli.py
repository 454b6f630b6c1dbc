"""End to end: `trajplan export` of a real solve to CSV, ROS 2 JointTrajectory JSON and npz, and its refusals."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from data import task_text, with_own_robot
from rosbags.typesys import Stores, get_typestore
from typer.testing import CliRunner

from trajplan.cli.app import app
from trajplan.io.export import aligned, csv_header, export_times
from trajplan.io.hdf5 import write_solution
from trajplan.io.result import read_solution
from trajplan.io.toml_task import parse_task, with_overrides
from trajplan.plan.solve import solve_task
from trajplan.robot.urdf import load_robot

SERIES = ("q", "qd", "qdd", "qddd", "tau")
runner = CliRunner()


@pytest.fixture(scope="module")
def result(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One small real solve (the search alone, 8 individuals × 3 generations), written as `trajplan solve` writes
    its trajectory.h5 but without the plots, which would take most of the time here."""
    tmp = tmp_path_factory.mktemp("export")
    task = parse_task(task_text("ibm-small.toml"), tmp / "task.toml")
    task = with_overrides(task, population=8, generations=3, refine=False)
    out = tmp / "out"
    out.mkdir()
    return write_solution(out / "trajectory.h5", solve_task(task, load_robot(task.robot_path, task.tip_link)))


def _read(path: Path, fmt: str, n_dof: int) -> dict[str, np.ndarray]:
    """Read an export back with nothing but the standard library and numpy."""
    if fmt == "csv":
        with path.open(newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
        table = np.array(rows[1:], dtype=float)
        return {"t": table[:, 0], **{k: table[:, 1 + n_dof * i : 1 + n_dof * (i + 1)] for i, k in enumerate(SERIES)}}
    if fmt == "json":
        points = json.loads(path.read_text(encoding="utf-8"))["points"]
        stamp = [p["time_from_start"] for p in points]
        return {
            "t": np.array([d["sec"] + d["nanosec"] * 1e-9 for d in stamp]),
            "q": np.array([p["positions"] for p in points]),
            "qd": np.array([p["velocities"] for p in points]),
            "qdd": np.array([p["accelerations"] for p in points]),
            "tau": np.array([p["effort"] for p in points]),
        }
    with np.load(path, allow_pickle=False) as npz:
        return {k: npz[k] for k in npz.files}


@pytest.mark.parametrize("fmt", ["csv", "json", "npz"])
def test_export_writes_the_exact_samples_beside_the_result(result: Path, fmt: str) -> None:
    done = runner.invoke(app, ["export", str(result), "--format", fmt, "--rate", "500"])
    assert done.exit_code == 0, done.output
    path = result.with_suffix(f".{fmt}")  # the default: trajectory.<fmt> next to trajectory.h5
    solution = read_solution(result)
    t = export_times(solution.T, rate=500)
    assert done.stdout.startswith(f"wrote {len(t)} points, t = 0 to {solution.T:.6g} s every 0.002 s (500 Hz;")
    assert done.stdout.rstrip().endswith(f"to {path}") and done.stderr == ""
    got = _read(path, fmt, len(solution.joint_names))
    expected = solution.sample(t)  # an independent read of the file, its robot rebuilt the same way
    # Every double is written exactly (repr in text, binary in npz): 1e-12 relative is a loose bound on a bit-for-bit
    # copy. JSON's times count whole nanoseconds, 0.5 ns at most from t.
    np.testing.assert_allclose(got["t"], t, rtol=0, atol=0.5e-9 if fmt == "json" else 0)
    for kind in set(got) & set(SERIES):
        np.testing.assert_allclose(got[kind], getattr(expected, kind), rtol=1e-12, atol=0, err_msg=kind)
    assert got["t"][0] == 0.0 and abs(got["t"][-1] - solution.T) <= 0.5e-9  # both ends
    np.testing.assert_allclose(got["q"][[0, -1]], [[0.0, 0.689], [0.433, -0.689]], rtol=0, atol=1e-12)
    if fmt == "csv":
        assert path.read_text(encoding="utf-8").splitlines()[0] == ",".join(
            csv_header(solution.joint_names, solution.joint_units)
        )
    if fmt == "npz":
        assert got["joint_names"].tolist() == list(solution.joint_names)
        assert float(got["T"]) == solution.T and float(got["J"]) == solution.J
    assert sorted(p.name for p in result.parent.glob(".*")) == []  # no temporary left


def test_csv_units_are_those_of_the_hdf5_file(result: Path, tmp_path: Path) -> None:
    out = tmp_path / "x.csv"
    assert runner.invoke(app, ["export", str(result), "--format", "csv", "--dt", "0.01", "-o", str(out)]).exit_code == 0
    header = out.read_text(encoding="utf-8").splitlines()[0].split(",")
    with h5py.File(result) as f:
        names = [n.decode() if isinstance(n, bytes) else n for n in f.attrs["joint_names"]]
        expected = ["t [s]"]
        for kind in SERIES:
            units = [u.decode() if isinstance(u, bytes) else u for u in f[kind].attrs["unit"]]
            expected += [f"{name} {kind} [{unit}]" for name, unit in zip(names, units)]
    assert header == expected


# ROS 2's message definitions as rosbags ships them (generated from the distributions' .msg files), to build the
# message from the JSON field by field: a missing or extra field, or a value of the wrong type, fails.
_INTEGER_RANGES = {"int32": (-(2**31), 2**31 - 1), "uint32": (0, 2**32 - 1)}


def _message(typestore, typename: str, value: object, where: str) -> object:
    fields = typestore.get_msgdef(typename).fields
    assert isinstance(value, dict) and set(value) == {name for name, _ in fields}, f"{where}: {sorted(value)}"
    values = {name: _field(typestore, desc, value[name], f"{where}.{name}") for name, desc in fields}
    return typestore.types[typename](**values)


def _field(typestore, desc: tuple, value: object, where: str) -> object:
    node, detail = desc
    if node.name == "NAME":
        return _message(typestore, detail, value, where)
    if node.name == "SEQUENCE":
        (inner_node, inner), _bound = detail
        assert isinstance(value, list), where
        if inner_node.name == "BASE" and inner[0] == "float64":
            assert all(type(x) is float for x in value), where
            return np.array(value, dtype=np.float64)
        return [_field(typestore, (inner_node, inner), x, f"{where}[]") for x in value]
    assert node.name == "BASE", where
    base = detail[0]
    if base == "string":
        assert isinstance(value, str), where
    elif base in _INTEGER_RANGES:
        low, high = _INTEGER_RANGES[base]
        assert type(value) is int and low <= value <= high, f"{where}: {value!r}"
    else:
        raise AssertionError(f"{where}: a {base} field in the message")
    return value


@pytest.mark.parametrize("store", [Stores.ROS2_HUMBLE, Stores.ROS2_JAZZY])
def test_json_is_a_ros2_joint_trajectory(result: Path, tmp_path: Path, store: Stores) -> None:
    out = tmp_path / "t.json"
    assert (
        runner.invoke(app, ["export", str(result), "--format", "json", "--rate", "125", "-o", str(out)]).exit_code == 0
    )
    data = json.loads(out.read_text(encoding="utf-8"))  # json.load and nothing else
    typestore = get_typestore(store)
    typename = "trajectory_msgs/msg/JointTrajectory"
    msg = _message(typestore, typename, data, "JointTrajectory")
    back = typestore.deserialize_cdr(typestore.serialize_cdr(msg, typename), typename)  # the wire format
    solution = read_solution(result)
    n_dof = len(solution.joint_names)
    assert back.joint_names == list(solution.joint_names) and back.header.frame_id == ""
    ns = [p.time_from_start.sec * 10**9 + p.time_from_start.nanosec for p in back.points]
    assert ns[0] == 0 and all(b > a for a, b in zip(ns, ns[1:])) and abs(ns[-1] - solution.T * 1e9) <= 0.5
    assert all(p.time_from_start.nanosec < 10**9 for p in back.points)
    for key in ("positions", "velocities", "accelerations", "effort"):
        values = np.array([getattr(p, key) for p in back.points])
        assert values.shape == (len(ns), n_dof)
        np.testing.assert_array_equal(values, [point[key] for point in data["points"]])


def test_no_effort_leaves_the_points_effort_empty(result: Path, tmp_path: Path) -> None:
    out = tmp_path / "sub" / "folder" / "t.json"  # the folders are created
    args = ["export", str(result), "--format", "json", "--dt", "0.05", "--no-effort", "-o", str(out)]
    assert runner.invoke(app, args).exit_code == 0
    points = json.loads(out.read_text(encoding="utf-8"))["points"]
    assert all(p["effort"] == [] and len(p["positions"]) == 2 for p in points)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--rate", "0"], "error: rate: expected a positive finite number (Hz), got 0.0"),
        (["--rate", "nan"], "error: rate: expected a positive finite number (Hz), got nan"),
        (["--dt", "-0.001"], "error: dt: expected a positive finite number (s), got -0.001"),
        (["--rate", "1e8"], "error: rate: expected at most "),
    ],
)
def test_a_bad_rate_is_one_error_line_and_writes_nothing(result: Path, args: list[str], message: str) -> None:
    before = sorted(p.name for p in result.parent.iterdir())
    out = result.parent / "bad.csv"
    done = runner.invoke(app, ["export", str(result), "--format", "csv", "-o", str(out), *args])
    assert done.exit_code == 1 and done.stdout == ""
    assert done.stderr.startswith(message) and len(done.stderr.splitlines()) == 1, done.stderr
    assert sorted(p.name for p in result.parent.iterdir()) == before  # no file, no temporary


@pytest.mark.parametrize("args", [["--rate", "100", "--dt", "0.01"], []], ids=["both", "neither"])
def test_rate_and_dt_are_a_usage_error_when_not_exactly_one(result: Path, args: list[str]) -> None:
    # How to sample is the command's usage, as a missing option is: Typer's exit 2, before the file is read.
    before = sorted(p.name for p in result.parent.iterdir())
    done = runner.invoke(app, ["export", str(result), "--format", "csv", "-o", str(result.parent / "x.csv"), *args])
    assert done.exit_code == 2 and "expected exactly one of --rate and --dt" in done.stderr, done.stderr
    assert sorted(p.name for p in result.parent.iterdir()) == before


def test_a_missing_or_foreign_file_is_exit_1(tmp_path: Path) -> None:
    missing = tmp_path / "nope.h5"
    done = runner.invoke(app, ["export", str(missing), "--format", "csv", "--rate", "100"])
    assert done.exit_code == 1 and done.stderr == (
        f"error: {missing}: file: expected an existing trajectory.h5, got No such file or directory (ENOENT)\n"
    )
    foreign = tmp_path / "task.toml"
    foreign.write_text("name = 'x'\n")
    done = runner.invoke(app, ["export", str(foreign), "--format", "npz", "--rate", "100"])
    assert done.exit_code == 1 and done.stderr.startswith(f"error: {foreign}: file: expected an HDF5 file written by")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["task.toml"]


def test_a_folder_as_output_and_an_unknown_format_are_refused(result: Path, tmp_path: Path) -> None:
    done = runner.invoke(app, ["export", str(result), "--format", "csv", "--rate", "100", "-o", str(tmp_path)])
    assert done.exit_code == 1
    assert done.stderr == f"error: {tmp_path}: output: expected a file to write, not a folder, got 'a folder'\n"
    done = runner.invoke(app, ["export", str(result), "--format", "xml", "--rate", "100"])
    assert done.exit_code == 2 and "expected csv, json or npz, got 'xml'" in done.stderr  # a usage error
    assert list(tmp_path.iterdir()) == []


def test_an_export_into_a_result_folder_keeps_it_verifiable(tmp_path: Path, result: Path) -> None:
    from trajplan.io.result import write_result

    folder = write_result(tmp_path / "r", read_solution(result), None)  # a result folder, with its manifest
    outcome = runner.invoke(app, ["export", str(folder / "trajectory.h5"), "--format", "csv", "--rate", "50"])
    assert outcome.exit_code == 0, outcome.output
    assert (folder / "trajectory.csv").is_file()
    manifest = json.loads((folder / "manifest.json").read_text(encoding="utf-8"))
    assert "trajectory.csv" in json.dumps(manifest)
    verified = runner.invoke(app, ["verify", str(folder / "trajectory.h5")])
    assert verified.exit_code == 0, verified.output


def test_a_changed_robot_is_refused_and_nothing_is_written(tmp_path: Path) -> None:
    # The result's robot file edited after the solve (a link's mass, say): its efforts would be another robot's.
    task, urdf = with_own_robot(tmp_path)
    folder = tmp_path / "r"
    assert runner.invoke(app, ["solve", str(task), "-o", str(folder), "--no-plots", "-q"]).exit_code == 0
    urdf.write_text(urdf.read_text().replace("<robot ", "<!-- edited -->\n<robot ", 1))
    before = sorted(p.name for p in folder.iterdir())
    done = runner.invoke(app, ["export", str(folder / "trajectory.h5"), "--format", "csv", "--rate", "100"])
    assert done.exit_code == 1 and done.stderr.startswith(f"error: {urdf}: file: expected the robot file the result")
    assert sorted(p.name for p in folder.iterdir()) == before


def test_align_stretches_t_to_whole_periods_within_every_limit(result: Path, tmp_path: Path) -> None:
    rate = 7.0  # Hz: T (~0.5 s) is no whole number of its periods
    plain, stretched = tmp_path / "plain.csv", tmp_path / "aligned.csv"
    assert (
        runner.invoke(app, ["export", str(result), "--format", "csv", "--rate", "7", "-o", str(plain)]).exit_code == 0
    )
    done = runner.invoke(
        app, ["export", str(result), "--format", "csv", "--rate", "7", "--align", "-o", str(stretched)]
    )
    assert done.exit_code == 0, done.output
    t_plain = np.loadtxt(plain, delimiter=",", skiprows=1)[:, 0]
    t = np.loadtxt(stretched, delimiter=",", skiprows=1)[:, 0]
    assert np.diff(t_plain)[-1] < 1 / rate - 1e-6  # without it, a short last interval
    np.testing.assert_allclose(np.diff(t), 1 / rate, rtol=0, atol=1e-12)  # with it, every interval one period
    assert t_plain[-1] < t[-1] < t_plain[-1] + 1 / rate
    solution = read_solution(result)
    slower = aligned(solution, rate=rate)
    run = slower.sample(np.linspace(0.0, slower.T, 2001))
    for series, kind in (("qd", "velocity"), ("qdd", "acceleration"), ("qddd", "jerk"), ("tau", "effort")):
        assert np.all(np.abs(getattr(run, series)).max(axis=0) <= getattr(solution.limits, kind) * (1 + 1e-9)), kind
