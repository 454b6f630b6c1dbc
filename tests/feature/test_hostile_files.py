"""Hostile files and folders around a solve (issue 23, items 4, 9, 10 and 11): every input read is a regular file of
at most 10 MB, every output lands on a regular file or a new name, a result folder's permissions and name are kept,
and each refusal is one line naming the file and the field, with nothing written or changed.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import socket
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
from data import DATA, QUICK, quick_result, task_text, unblock_later
from typer.testing import CliRunner

from trajplan.batch.jobs import plan_jobs
from trajplan.cli.app import app
from trajplan.files import MAX_INPUT_BYTES
from trajplan.io.result import verify_result

runner = CliRunner()
IS_ROOT = os.geteuid() == 0
ONE_JOINT = (DATA / "one_joint.urdf").read_text()
PROJECT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def result(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The small task's result folder (trajectory.h5 and manifest.json), made by the search alone."""
    return quick_result(tmp_path_factory.mktemp("result"))


def _copy(result: Path, tmp_path: Path) -> Path:
    shutil.copytree(result, tmp_path / "res")
    return tmp_path / "res"


def _listing(folder: Path) -> dict[str, int]:
    return {p.name: stat.S_IFMT(p.lstat().st_mode) for p in folder.iterdir()}


def _special(tmp_path: Path, kind: str) -> Path:
    path = tmp_path / f"{kind}.csv"
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "socket":
        server = socket.socket(socket.AF_UNIX)
        server.bind(str(path))
        server.close()
    else:  # a character device like /dev/null (1, 3), made in tmp_path: the test never risks the real one
        if not IS_ROOT:
            pytest.skip("mknod needs root")
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    return path


# --- item 4: outputs onto devices, FIFOs, sockets


@pytest.mark.parametrize(
    ("kind", "what"), [("fifo", "a named pipe"), ("socket", "a socket"), ("device", "a character device")]
)
def test_an_export_onto_a_special_file_is_refused_and_leaves_it(
    result: Path, tmp_path: Path, kind: str, what: str
) -> None:
    target = _special(tmp_path, kind)
    mode = target.lstat().st_mode
    done = runner.invoke(
        app, ["export", str(result / "trajectory.h5"), "--format", "csv", "--rate", "100", "-o", str(target)]
    )
    assert done.exit_code == 1
    assert done.stderr == f"error: {target}: output: expected a regular file or a new name, got {what}\n"
    assert target.lstat().st_mode == mode and sorted(p.name for p in tmp_path.iterdir()) == [target.name]


def test_a_kernel_file_is_no_export_destination(result: Path) -> None:
    # /proc/self/pagemap says it is a regular file; refused before anything is computed
    done = runner.invoke(
        app, ["export", str(result / "trajectory.h5"), "--format", "csv", "--rate", "100", "-o", "/proc/self/pagemap"]
    )
    assert done.exit_code == 1
    assert done.stderr == (
        "error: /proc/self/pagemap: output: expected a regular file or a new name, got a file of the kernel's "
        "(/proc, /sys)\n"
    )


# --- item 9: inputs that cannot be read, special files, a size bound


def _task(tmp_path: Path, robot: Path | None = None, extra: str = "", top: str = "") -> Path:
    """The small task in ``tmp_path``: ``top`` added to its top-level keys, ``extra`` tables after its own."""
    text = task_text("ibm-small.toml")
    if robot is not None:
        text = re.sub(r"^robot = .*$", f'robot = "{robot}"', text, count=1, flags=re.MULTILINE)
    path = tmp_path / "t.toml"
    path.write_text(text.replace('name = "ibm-small"\n', f'name = "ibm-small"\n{top}') + extra)
    return path


@pytest.fixture
def shared_folder() -> Iterator[Path]:
    """A folder another user may enter (tmp_path is root's alone): for the unprivileged reader of the EACCES test."""
    folder = Path(tempfile.mkdtemp(prefix="trajplan-eacces-"))
    folder.chmod(0o755)
    yield folder
    shutil.rmtree(folder)


@contextlib.contextmanager
def _as_nobody() -> Iterator[None]:
    """Run the block with effective uid 65534 when the tests run as root, who reads a mode-000 file regardless."""
    if not IS_ROOT:
        yield
        return
    os.seteuid(65534)
    try:
        yield
    finally:
        os.seteuid(0)


@pytest.mark.parametrize("unreadable", ["task", "robot", "limits"])
def test_an_unreadable_input_is_one_line(shared_folder: Path, unreadable: str) -> None:
    robot = shared_folder / "robot.urdf"
    robot.write_text((PROJECT / "robots" / "ibm7535.urdf").read_text())
    (shared_folder / "limits.yaml").write_text("joint_limits: {}\n")
    task = _task(shared_folder, robot, top='limits_file = "limits.yaml"\n')
    assert (
        runner.invoke(app, ["check", str(task)]).exit_code == 0
    )  # readable, and every module the command needs loaded
    target = {"task": task, "robot": robot, "limits": shared_folder / "limits.yaml"}[unreadable]
    target.chmod(0o000)
    with _as_nobody():
        done = runner.invoke(app, ["check", str(task)])
    what = {"task": "task file (TOML)", "robot": "URDF file", "limits": "MoveIt joint_limits.yaml"}[unreadable]
    assert done.exit_code == 1, done.output
    assert done.stderr == f"error: {target}: file: expected a readable {what}, got Permission denied (EACCES)\n"


@pytest.mark.parametrize("kind", ["folder", "fifo"])
def test_a_task_that_is_a_folder_or_a_pipe_is_one_line(tmp_path: Path, kind: str) -> None:
    path = tmp_path / "t.toml"
    path.mkdir() if kind == "folder" else os.mkfifo(path)
    what = "a folder" if kind == "folder" else "a named pipe"
    timer = unblock_later(path)
    try:
        done = runner.invoke(app, ["check", str(path)])
    finally:
        timer.cancel()
    assert done.exit_code == 1
    assert done.stderr == f"error: {path}: file: expected a task file (TOML) that is a regular file, got {what}\n"


def test_a_6_gb_task_file_is_refused_unread_and_a_batch_goes_on(tmp_path: Path) -> None:
    tasks = tmp_path / "tasks"
    tasks.mkdir()
    huge = tasks / "huge.toml"
    with huge.open("wb") as file:  # sparse: 6 GB that cost no disk
        file.truncate(6 * 10**9)
    _task(tasks)
    expected = f"{huge}: file: expected a task file (TOML) of at most {MAX_INPUT_BYTES} bytes, got 6000000000 bytes"
    done = runner.invoke(app, ["check", str(huge)])
    assert done.exit_code == 1 and done.stderr == f"error: {expected}\n"
    jobs = {Path(job.task_path).name: job for job in plan_jobs(tasks, tmp_path / "out")}
    assert jobs["huge.toml"].task is None and jobs["huge.toml"].error == expected
    assert jobs["t.toml"].task is not None  # the other task of the batch is solved


def test_proc_pagemap_as_a_limits_file_is_one_line(tmp_path: Path) -> None:
    task = _task(tmp_path, top='limits_file = "/proc/self/pagemap"\n')
    done = runner.invoke(app, ["check", str(task)])
    assert done.exit_code == 1
    assert done.stderr == (  # the task's relative paths are resolved: /proc/self is this process's number
        f"error: /proc/{os.getpid()}/pagemap: file: expected a MoveIt joint_limits.yaml of at most 1000000 bytes, "
        "got more than 1000000 bytes\n"
    )


@pytest.mark.parametrize(
    ("dpi", "bound"), [("100000", "less than or equal to 1200"), ("5", "greater than or equal to 10")]
)
def test_dpi_out_of_its_range_is_a_usage_error(result: Path, dpi: str, bound: str) -> None:
    done = runner.invoke(app, ["plot", str(result / "trajectory.h5"), "--dpi", dpi])
    assert done.exit_code == 2
    assert done.stderr.endswith(f"Error: Invalid value for '--dpi': Input should be {bound}\n")


@pytest.mark.parametrize(
    ("obstacle", "field", "expected"),
    [
        (
            'shape = "sphere"\ncenter = [0.5, 0.5, 0.0]\nradius = 1e300',
            "obstacle[0].radius",
            "a radius from 1e-06 to 1000 m",
        ),
        (
            'shape = "box"\ncenter = [0.5, 0.5, 0.0]\nsize = [1e-9, 1, 1]',
            "obstacle[0].size",
            "3 edge lengths from 1e-06 to 1000 m",
        ),
        (
            'shape = "sphere"\ncenter = [1e300, 0.5, 0.0]\nradius = 0.1',
            "obstacle[0].center",
            "3 coordinates within ±1000 m",
        ),
    ],
)
def test_extreme_obstacle_sizes_are_refused_where_read(
    tmp_path: Path, obstacle: str, field: str, expected: str
) -> None:
    task = _task(tmp_path, extra=f"\n[[obstacle]]\n{obstacle}\n")
    done = runner.invoke(app, ["check", str(task)])
    assert done.exit_code == 1
    assert done.stderr.startswith(f"error: {task}: {field}: expected {expected}, got ")


# --- item 10: physical nonsense in a URDF


@pytest.mark.parametrize(
    ("old", "new", "place", "expected"),
    [
        ('<mass value="2.0"/>', '<mass value="1e308"/>', "<mass value>", "a mass from 0 to 1e+06 kg, got '1e308'"),
        ('izz="0.5"', 'izz="1e308"', "<inertia izz>", "an inertia within ±1e+06 kg·m², got '1e308'"),
    ],
)
def test_a_mass_or_inertia_beyond_any_arm_is_an_error_naming_the_link(
    tmp_path: Path, old: str, new: str, place: str, expected: str
) -> None:
    urdf = tmp_path / "one.urdf"
    urdf.write_text(ONE_JOINT.replace(old, new))
    task = tmp_path / "t.toml"
    task.write_text(f'name = "t"\nrobot = "{urdf}"\n[motion]\nstart = [0.0]\ngoal = [1.2]\n')
    done = runner.invoke(app, ["solve", str(task), "-o", str(tmp_path / "out"), *QUICK])
    assert done.exit_code == 1
    assert done.stderr == f"error: {urdf}: link 'body' <inertial> {place}: expected {expected}\n"
    assert not (tmp_path / "out").exists()


# --- item 11: result folders and their names


def test_output_directory_through_a_symlink_is_refused_like_output(tmp_path: Path) -> None:
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "elsewhere")
    task = _task(tmp_path, extra='\n[output]\ndirectory = "link"\n')
    done = runner.invoke(app, ["solve", str(task), *QUICK])
    assert done.exit_code == 1
    assert done.stderr == (
        f"error: {tmp_path / 'link'}: output: expected a folder for the result, got a symbolic link (results are "
        "never written through one)\n"
    )
    assert list((tmp_path / "elsewhere").iterdir()) == []


@pytest.mark.parametrize("command", ["export", "plot"])
def test_a_read_only_result_folder_stays_read_only(result: Path, tmp_path: Path, command: str) -> None:
    folder = _copy(result, tmp_path)
    folder.chmod(0o555)
    before = _listing(folder)
    args = ["--format", "csv", "--rate", "100"] if command == "export" else ["--format", "svg"]
    try:
        done = runner.invoke(app, [command, str(folder / "trajectory.h5"), *args])
        assert done.exit_code == 1
        assert done.stderr == (
            f"error: {folder}: output: expected a writable result folder, got a read-only folder (mode 0555)\n"
        )
        assert stat.S_IMODE(folder.stat().st_mode) == 0o555 and _listing(folder) == before
    finally:
        folder.chmod(0o755)


def test_export_from_inside_a_result_folder_writes_into_it(
    result: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = _copy(result, tmp_path)
    monkeypatch.chdir(folder)
    done = runner.invoke(app, ["export", "trajectory.h5", "--format", "csv", "--rate", "100"])
    assert done.exit_code == 0, done.output
    assert (folder / "trajectory.csv").is_file()
    assert verify_result(folder / "trajectory.h5").ok  # the manifest lists the new file


def test_solve_into_the_working_directory_when_it_is_a_result_folder(
    result: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = _copy(result, tmp_path)
    task = _task(tmp_path)
    monkeypatch.chdir(folder)
    done = runner.invoke(app, ["solve", str(task), "--output", ".", *QUICK, "--seed", "3"])
    assert done.exit_code == 0, done.output
    assert sorted(p.name for p in folder.iterdir()) == ["manifest.json", "trajectory.h5"]
    assert verify_result(folder / "trajectory.h5").ok


def test_a_batch_whose_result_folders_would_nest_is_refused_up_front(tmp_path: Path) -> None:
    tasks = tmp_path / "tasks"
    (tasks / "a").mkdir(parents=True)
    _task(tasks).rename(tasks / "a.toml")
    _task(tasks / "a").rename(tasks / "a" / "b.toml")
    out = tmp_path / "out"
    done = runner.invoke(app, ["batch", str(tasks), "--output", str(out)])
    assert done.exit_code == 1
    assert done.stderr == (
        f"error: {tasks / 'a' / 'b.toml'}: result folder: expected a result folder apart from every other task's "
        f"(results go to <output>/<task path without .toml>), got {out / 'a' / 'b'} inside {out / 'a'}, the result "
        f"of {tasks / 'a.toml'}\n"
    )
    assert not out.exists()
