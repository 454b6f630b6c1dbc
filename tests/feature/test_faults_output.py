"""Faults on the write side and tampered results (issue 12): a result folder is complete or absent, and
`trajplan verify` checks everything it prints.

Disk full is simulated by patching the writer's system call everywhere, and is real on a small tmpfs where the
tests run as root (mount needs it; skipped otherwise). A read-only folder is a read-only tmpfs for root (root
ignores permission bits) and a chmod 0o555 folder otherwise.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import pickle
import subprocess
import sys
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path

import h5py
import numpy as np
import pytest
from data import task_text, with_own_robot
from typer.testing import CliRunner

from trajplan.cli.app import app
from trajplan.errors import InputError, OutputError
from trajplan.io import atomic, hdf5
from trajplan.io import result as io_result
from trajplan.io.hdf5 import RECOMPUTED, write_solution
from trajplan.io.result import MANIFEST, manifest_problems, read_solution, verify_result, write_result
from trajplan.io.toml_task import parse_task
from trajplan.plan import solve as solver
from trajplan.plan.solution import Solution
from trajplan.robot.model import RobotModel
from trajplan.robot.urdf import load_robot

runner = CliRunner()
IS_ROOT = os.geteuid() == 0
# A solve of well under a second: these tests check the writer, not the optimizer.
QUICK = ["--no-refine", "--population", "8", "--generations", "2", "--quiet"]
PLOTS = sorted(f"{stem}.png" for stem in ("arm", "convergence", "q", "qd", "qdd", "qddd", "summary", "tau", "usage"))
RESULT_FILES = sorted([MANIFEST, "trajectory.h5", *PLOTS])
NO_PLOTS = [MANIFEST, "trajectory.h5"]  # most tests skip the plots: eight figures take seconds to draw


@pytest.fixture(scope="module")
def task_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("task") / "task.toml"
    path.write_text(task_text("ibm-small.toml").replace("generations = 15", "generations = 3"))
    return path


@pytest.fixture(scope="module")
def robot(task_file: Path) -> RobotModel:
    task = parse_task(task_file.read_text(), task_file)
    return load_robot(task.robot_path, task.tip_link)


@pytest.fixture(scope="module")
def solution(task_file: Path, robot: RobotModel) -> Solution:
    """The refined result of the small task (a spline profile, one refinement stage, a reference)."""
    return solver.solve_task(parse_task(task_file.read_text(), task_file), robot)


@pytest.fixture(scope="module")
def other(task_file: Path, robot: RobotModel) -> Solution:
    """A second, different result of the same task (another seed, the search alone)."""
    text = task_file.read_text().replace("seed = 7", "seed = 8\nrefine = false")
    return solver.solve_task(parse_task(text, task_file), robot)


def _listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def _assert_whole(folder: Path, solution: Solution, files: list[str] = RESULT_FILES) -> None:
    """``folder`` is exactly the result of ``solution``: its files, each matching the manifest, the same T."""
    assert _listing(folder) == files
    assert manifest_problems(folder) == ()
    assert read_solution(folder / "trajectory.h5").T == solution.T


# ------------------------------------------------------------------------------------------------- disk full


def test_disk_full_is_the_error_line_and_the_old_result_stays(
    solution: Solution, other: Solution, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = write_result(tmp_path / "r", solution, plot_format=None)
    real_write, written = os.write, []

    def full_disk(fd: int, data: bytes) -> int:  # the disk fills after 20 kB of the new result
        if sum(written) > 20_000:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        written.append(len(data))
        return real_write(fd, data)

    monkeypatch.setattr(atomic.os, "write", full_disk)
    with pytest.raises(OutputError) as caught:
        write_result(folder, other, plot_format=None)
    assert str(caught.value) == (
        f"{folder}: output: expected a folder where the result can be written, got No space left on device (ENOSPC)"
    )
    monkeypatch.undo()
    assert _listing(tmp_path) == ["r"]  # no staging folder left beside it
    _assert_whole(folder, solution, NO_PLOTS)


@contextlib.contextmanager
def _tmpfs(mount_point: Path, options: str) -> Iterator[Path]:
    mount_point.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(mount_point)], check=True)
    try:
        yield mount_point
    finally:
        subprocess.run(["umount", str(mount_point)], check=True)


@pytest.mark.slow  # a solve and its plots in a subprocess: 10-30 s here
@pytest.mark.skipif(not IS_ROOT, reason="mounting a small tmpfs needs root; the patched test covers the rest")
def test_a_real_full_disk_exits_1_with_the_error_line(task_file: Path, solution: Solution, tmp_path: Path) -> None:
    # A result without plots is ~60 kB and fits in 300 kB; the command's, with its plots, ~0.4 MB, does not.
    with _tmpfs(tmp_path / "disk", "size=300k") as disk:
        write_result(disk / "r", solution, plot_format=None)
        before = {name: (disk / "r" / name).read_bytes() for name in _listing(disk / "r")}
        command = [sys.executable, "-m", "trajplan", "solve", str(task_file), "-o", str(disk / "r"), *QUICK]
        second = subprocess.run(command, capture_output=True, text=True)
        assert second.returncode == 1, second.stderr
        assert second.stderr.splitlines() == [
            f"error: {disk / 'r'}: output: expected a folder where the result can be written, "
            "got No space left on device (ENOSPC)"
        ]
        assert _listing(disk) == ["r"]
        assert {name: (disk / "r" / name).read_bytes() for name in _listing(disk / "r")} == before
        assert manifest_problems(disk / "r") == ()


@pytest.mark.slow  # a subprocess (~1 s)
@pytest.mark.skipif(not IS_ROOT, reason="mounting a small tmpfs needs root; the patched test covers the rest")
def test_hdf5_on_a_full_disk_is_an_error_not_a_crash(solution: Solution, tmp_path: Path) -> None:
    # The HDF5 writer alone into 8 kB. Before it built the file in memory, HDF5's failed metadata flush left
    # half-closed objects that its exit handler then freed twice: exit 139 (SIGSEGV in H5FO_top_decr).
    script = "import pickle, sys; from trajplan.io.hdf5 import write_solution; "
    script += "write_solution(sys.argv[1], pickle.load(sys.stdin.buffer))"
    with _tmpfs(tmp_path / "tiny", "size=8k") as tiny:
        crash = subprocess.run(
            [sys.executable, "-c", script, str(tiny / "t.h5")], input=pickle.dumps(solution), capture_output=True
        )
        assert crash.returncode == 1, crash.stderr[-2000:]
        assert (
            crash.stderr.decode()
            .rstrip()
            .endswith(
                f"OutputError: {tiny / 't.h5'}: output: expected a writable file, got No space left on device (ENOSPC)"
            )
        )
        assert _listing(tiny) == []


# ------------------------------------------------------------------------------------- interrupted re-solves


def test_a_failure_while_drawing_the_plots_leaves_the_old_folder(
    solution: Solution, other: Solution, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = write_result(tmp_path / "r", solution, plot_format=None)
    drawn = []
    real_save = io_result.save_figure

    def killed_at_the_third(fig: object, target: object, fmt: str, **options: object) -> None:
        if len(drawn) == 2:
            raise KeyboardInterrupt
        drawn.append(fig)
        real_save(fig, target, fmt, **options)

    monkeypatch.setattr(io_result, "save_figure", killed_at_the_third)
    with pytest.raises(KeyboardInterrupt):
        write_result(folder, other)
    assert _listing(tmp_path) == ["r"]
    _assert_whole(folder, solution, NO_PLOTS)


def test_a_failure_while_staging_removes_the_staging_folder(
    solution: Solution, other: Solution, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    extra = {f"note{k}.txt": str(k) for k in range(4)}
    folder = write_result(tmp_path / "r", solution, plot_format=None, extra_files=extra)
    real_write_new, files = io_result.write_new, []

    def killed_at_the_fourth(path: Path, data: bytes) -> None:
        if len(files) == 3:
            raise KeyboardInterrupt
        files.append(path)
        real_write_new(path, data)

    monkeypatch.setattr(io_result, "write_new", killed_at_the_fourth)
    with pytest.raises(KeyboardInterrupt):
        write_result(folder, other, plot_format=None, extra_files=extra)
    assert files[0].parent.name.startswith(".r.") and not files[0].parent.exists()
    assert _listing(tmp_path) == ["r"]
    _assert_whole(folder, solution, sorted([*NO_PLOTS, *extra]))


@pytest.mark.slow  # a subprocess, killed (~1 s)
def test_kill_9_during_a_resolve_leaves_the_old_folder_whole(solution: Solution, tmp_path: Path) -> None:
    extra = {f"note{k}.txt": str(k) for k in range(4)}
    folder = write_result(tmp_path / "r", solution, plot_format=None, extra_files=extra)
    before = {name: (folder / name).read_bytes() for name in _listing(folder)}
    # The writer's process is killed (SIGKILL: no clean-up runs) after three files of the new folder.
    script = """
import os, pickle, signal, sys
from trajplan.io import atomic, hdf5
from trajplan.io import result as io_result
real, count = io_result.write_new, []
def write_new(path, data):
    if len(count) == 3:
        os.kill(os.getpid(), signal.SIGKILL)
    count.append(path)
    real(path, data)
io_result.write_new = write_new
extra = {f"note{k}.txt": "new" for k in range(4)}
io_result.write_result(sys.argv[1], pickle.load(sys.stdin.buffer), plot_format=None, extra_files=extra)
"""
    killed = subprocess.run(
        [sys.executable, "-c", script, str(folder)], input=pickle.dumps(solution), capture_output=True
    )
    assert killed.returncode == -9, killed.stderr[-2000:]
    assert {name: (folder / name).read_bytes() for name in _listing(folder)} == before
    leftovers = [name for name in _listing(tmp_path) if name != "r"]
    assert len(leftovers) == 1 and leftovers[0].startswith(".r.") and leftovers[0].endswith(".partial")
    assert oct((tmp_path / leftovers[0]).stat().st_mode & 0o777) == oct(0o700)  # private while staged


# ------------------------------------------------------------------------------------------------- symlinks


def test_a_symlink_at_the_result_name_is_refused_before_solving(
    task_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "thesis.tex").write_text("precious")
    (tmp_path / "r").symlink_to(victim)
    monkeypatch.setattr(solver, "solve_problem", _never_called)
    result = runner.invoke(app, ["solve", str(task_file), "-o", str(tmp_path / "r"), *QUICK])
    assert result.exit_code == 1, result.output
    assert result.output == (
        f"error: {tmp_path / 'r'}: output: expected a folder for the result, "
        "got a symbolic link (results are never written through one)\n"
    )
    assert _listing(victim) == ["thesis.tex"] and (tmp_path / "r").is_symlink()


def test_a_symlink_planted_at_the_result_name_during_the_solve_is_replaced_not_followed(
    solution: Solution, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    victim = tmp_path / "victim"
    victim.mkdir()
    real_image = io_result.solution_image

    def plant_then_render(sol: Solution) -> bytes:  # after the check, before the swap
        (tmp_path / "r").symlink_to(victim)
        return real_image(sol)

    monkeypatch.setattr(io_result, "solution_image", plant_then_render)
    folder = write_result(tmp_path / "r", solution, plot_format=None)
    assert not folder.is_symlink() and _listing(victim) == [] and victim.is_dir()
    _assert_whole(folder, solution, NO_PLOTS)
    assert _listing(tmp_path) == ["r", "victim"]


def test_symlinks_at_temporary_names_are_never_followed(
    solution: Solution, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    folder = write_result(tmp_path / "r", solution, plot_format=None)
    # The old writers' predictable names, in the result folder and beside it.
    planted = [folder / ".trajectory.h5.partial", folder / ".q.png.partial", tmp_path / ".r.partial"]
    for link in planted:
        link.symlink_to(victim)
    # And the very names tempfile draws next: the first candidate is taken by a symlink, so mkdtemp and
    # mkstemp (O_EXCL) move on to the next; nothing is opened through it.
    names = iter(["planted", *(f"fresh{k}" for k in range(100))])
    monkeypatch.setattr(tempfile, "_get_candidate_names", lambda: names)
    (tmp_path / ".r.planted.partial").symlink_to(victim)
    write_result(folder, solution, plot_format=None)
    assert victim.read_text() == "precious"
    assert _listing(folder) == NO_PLOTS  # the planted links went with the old folder, unfollowed
    assert (tmp_path / ".r.partial").is_symlink() and (tmp_path / ".r.planted.partial").is_symlink()


def test_a_staged_file_is_never_opened_through_a_symlink(tmp_path: Path) -> None:
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    (tmp_path / "q.png").symlink_to(victim)
    with pytest.raises(FileExistsError):
        io_result.write_new(tmp_path / "q.png", b"png")
    assert victim.read_text() == "precious"


# -------------------------------------------------------------------------------------------- concurrency


def _consistent_snapshot(folder: Path) -> bool | None:
    """Read the folder through one descriptor (one folder, old or new): whether its files match its manifest.

    None when it was replaced during the read (a replaced folder is then deleted, under another name).
    """
    try:
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    except FileNotFoundError:
        return None
    try:
        contents = {}
        for name in sorted(os.listdir(fd)):
            member = os.open(name, os.O_RDONLY, dir_fd=fd)
            with os.fdopen(member, "rb") as stream:
                contents[name] = stream.read()
        # Still the folder at the name after the whole read: it was never the replaced one being removed.
        if os.stat(folder).st_ino != os.fstat(fd).st_ino:
            return None
    except FileNotFoundError:
        return None
    finally:
        os.close(fd)
    listed = json.loads(contents.pop(MANIFEST))["files"]
    return sorted(contents) == sorted(listed) and all(
        hashlib.sha256(data).hexdigest() == listed[name]["sha256"] for name, data in contents.items()
    )


@pytest.mark.parametrize("swap", ["renameat2", "rename aside"])
def test_concurrent_writers_never_mix(
    solution: Solution, other: Solution, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, swap: str
) -> None:
    if swap == "rename aside":
        monkeypatch.setattr(atomic, "_renameat2", lambda: None)  # the portable path (no renameat2)
    else:
        monkeypatch.setattr(atomic, "_swap_by_renaming", _never_called)  # the exchange is what runs here
    folder = tmp_path / "r"
    errors: list[BaseException] = []
    done = threading.Event()
    snapshots: list[bool | None] = []

    def writer(result: Solution, marker: str) -> None:
        try:
            for k in range(6):
                write_result(folder, result, plot_format=None, extra_files={"result.json": f"{marker}{k}"})
        except BaseException as err:  # noqa: BLE001 (reported by the test below)
            errors.append(err)

    def reader() -> None:
        while not done.is_set():
            snapshots.append(_consistent_snapshot(folder))

    threads = [threading.Thread(target=writer, args=(s, m)) for s, m in ((solution, "a"), (other, "b"))]
    watcher = threading.Thread(target=reader)
    watcher.start()
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    done.set()
    watcher.join()
    assert errors == []
    assert False not in snapshots and True in snapshots
    assert _listing(tmp_path) == ["r"]
    marker = (folder / "result.json").read_text()
    assert marker in ("a5", "b5")  # the last writer's whole folder
    assert read_solution(folder / "trajectory.h5").T == (solution if marker == "a5" else other).T
    assert manifest_problems(folder) == ()


@pytest.mark.slow  # subprocesses (~1.5 s)
def test_concurrent_writer_processes_never_mix(solution: Solution, other: Solution, tmp_path: Path) -> None:
    script = """
import pickle, sys
from trajplan.io import atomic, hdf5
from trajplan.io import result as io_result
solution = pickle.load(sys.stdin.buffer)
for k in range(4):
    io_result.write_result(sys.argv[1], solution, plot_format=None, extra_files={"result.json": sys.argv[2]})
"""
    folder = tmp_path / "r"
    processes = [
        subprocess.Popen(
            [sys.executable, "-c", script, str(folder), marker], stdin=subprocess.PIPE, stderr=subprocess.PIPE
        )
        for marker in ("a", "b")
    ]
    for process, result in zip(processes, (solution, other)):
        process.stdin.write(pickle.dumps(result))
        process.stdin.close()
    snapshots = []
    while any(p.poll() is None for p in processes):
        snapshots.append(_consistent_snapshot(folder))
    for process in processes:
        assert process.wait() == 0, process.stderr.read()[-2000:]
        process.stderr.close()
    assert False not in snapshots
    assert _listing(tmp_path) == ["r"] and _listing(folder) == sorted([*NO_PLOTS, "result.json"])
    assert manifest_problems(folder) == ()


@pytest.mark.slow  # two solves with their plots at once: 10-40 s here
def test_two_concurrent_solves_each_land_whole_or_fail_with_the_error_line(task_file: Path, tmp_path: Path) -> None:
    folder = tmp_path / "r"
    commands = [
        [sys.executable, "-m", "trajplan", "solve", str(task_file), "-o", str(folder), "--seed", seed, *QUICK]
        for seed in ("1", "2")
    ]
    processes = [subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for c in commands]
    outcomes = [(p.wait(), p.stderr.read()) for p in processes]
    for p in processes:
        p.stdout.close()
        p.stderr.close()
    for code, stderr in outcomes:
        assert code in (0, 1), stderr
        assert "Traceback" not in stderr
        if code == 1:
            assert len(stderr.splitlines()) == 1 and stderr.startswith(f"error: {folder}: output: ")
    assert any(code == 0 for code, _ in outcomes)
    assert _listing(tmp_path) == ["r"]
    assert _listing(folder) == RESULT_FILES and manifest_problems(folder) == ()


# ---------------------------------------------------------------------------------- the folder before solving


def _never_called(*args: object, **kwargs: object) -> None:
    raise AssertionError("the solve ran although the output folder cannot take the result")


@pytest.mark.parametrize(
    ("where", "message"),
    [
        ("a file", "{path}: output: expected a folder for the result, got a file"),
        ("under a file", "{parent}: output: expected a folder to hold the result folder, got a file"),
        ("a foreign folder", "{path}: output: expected a new or empty folder, or an earlier result folder"),
    ],
)
def test_an_output_folder_that_cannot_take_the_result_is_refused_before_solving(
    task_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, where: str, message: str
) -> None:
    blocker = tmp_path / "outputs"
    if where == "a foreign folder":
        blocker.mkdir()
        (blocker / "notes.txt").write_text("mine")
    else:
        blocker.write_text("a file")
    path = blocker / "r" if where == "under a file" else blocker
    task = tmp_path / "task.toml"  # output.directory in the task itself, relative to the task's folder
    task.write_text(task_file.read_text() + f'\n[output]\ndirectory = "{path.relative_to(tmp_path)}"\n')
    monkeypatch.setattr(solver, "solve_problem", _never_called)
    result = runner.invoke(app, ["solve", str(task), *QUICK])
    assert result.exit_code == 1, result.output
    assert result.output.startswith("error: " + message.format(path=path, parent=blocker))
    assert len(result.output.splitlines()) == 1
    assert _listing(tmp_path) == ["outputs", "task.toml"]


@contextlib.contextmanager
def _read_only_folder(tmp_path: Path) -> Iterator[Path]:
    """A folder this process cannot write in: a read-only tmpfs for root, permission bits for anyone else."""
    if IS_ROOT:
        with _tmpfs(tmp_path / "ro", "ro,size=64k") as folder:
            yield folder
    else:
        folder = tmp_path / "ro"
        folder.mkdir(mode=0o555)
        try:
            yield folder
        finally:
            folder.chmod(0o755)


def test_a_read_only_output_folder_is_refused_before_solving(
    task_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(solver, "solve_problem", _never_called)
    with _read_only_folder(tmp_path) as folder:
        result = runner.invoke(app, ["solve", str(task_file), "-o", str(folder / "a" / "r"), *QUICK])
        reason = "Read-only file system (EROFS)" if IS_ROOT else "Permission denied (EACCES)"
        assert result.exit_code == 1, result.output
        assert result.output == (
            f"error: {folder / 'a' / 'r'}: output: expected a folder where the result can be written, got {reason}\n"
        )
        assert _listing(folder) == []


# ------------------------------------------------------------------------------------------------- tampering

# Every item of a refined result's trajectory.h5 (the layout of trajplan/output.py): each is recomputed by
# verify or covered by its SHA-256. A new item makes test_the_layout_is_the_one_listed fail until it is added.
ITEMS = sorted(
    [
        *(
            "/@joint_names",
            "/@robot_path",
            "/@robot_sha256",
            "/@task_name",
            "/@task_document",
            "/@task_path",
            "/@task_toml",
        ),
        *("/@trajplan_version", "/@units", "/files/robot"),
        *(f"/limits/{name}" for name in ("acceleration", "effort", "jerk", "lower", "upper", "velocity")),
        *(
            f"/optimizer/@{name}"
            for name in (
                "basins",
                "crossover",
                "dense_samples",
                "elitism",
                "evaluations",
                "generations",
                "motion_knots",
                "mutation",
                "path_knots",
                "population",
                "refine",
                "refine_knots",
                "refine_tolerance",
                "route_time",
                "routes",
                "samples",
                "search_J",
                "search_T",
                "search_time",
                "seed",
                "stall_generations",
                "survival",
                "wall_time",
            )
        ),
        *("/optimizer/best", "/optimizer/feasible", "/optimizer/mean"),
        *(f"/optimizer/stages/{name}" for name in ("J", "T", "iterations", "knots", "samples", "seconds", "status")),
        *("/profile/@ends", "/profile/@kind", "/profile/@spline", "/profile/ordinates", "/profile/xi"),
        *(name for series in ("t", "q", "qd", "qdd", "qddd", "tau") for name in (f"/{series}", f"/{series}/@unit")),
        *("/reference/@J", "/reference/@T", "/reference/@source"),
        *(f"/solution/@{name}" for name in ("J", "T", "alpha", "beta", "binding", "interval")),
        *(f"/solution/usage/{kind}" for kind in ("acceleration", "effort", "jerk", "position", "velocity")),
    ]
)


@pytest.fixture(scope="module")
def stored(solution: Solution, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_solution(tmp_path_factory.mktemp("stored") / "trajectory.h5", solution)


CELL_ITEMS = sorted(  # a task with via points and obstacles adds these
    [
        *(f"/via/{name}" for name in ("q", "t", "tolerance", "xi")),
        "/via/t/@unit",
        *(f"/clearance/@{name}" for name in ("distance", "link", "margin", "obstacle", "sample", "t")),
    ]
)
# what a task with self-collision adds (tests/feature/test_self_collision.py writes one)
SELF_ITEMS = tuple(
    f"/self_clearance/@{name}" for name in ("distance", "link", "margin", "obstacle", "pairs", "sample", "t")
)
CELL_TASK = """robot = "{robot}"
[motion]
start = [0.0, 0.3]
goal = [2.0, 0.3]
[[motion.via]]
q = [1.2, 0.5]
tolerance = 0.05
[[obstacle]]
shape = "sphere"
center = [0.45, 0.55, 0.0]
radius = 0.1
[optimizer]
seed = 1
refine_knots = 9
"""


def test_the_layout_is_the_one_listed(stored: Path) -> None:
    with h5py.File(stored) as f:
        assert sorted(hdf5._items(f)) == ITEMS
    assert set(ITEMS) | set(CELL_ITEMS) | set(SELF_ITEMS) >= RECOMPUTED


@pytest.fixture(scope="module")
def cell(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, RobotModel]:
    """A stored result of a planar 2R task with a via point and an obstacle."""
    folder = tmp_path_factory.mktemp("cell")
    urdf = Path(__file__).resolve().parents[1] / "data" / "planar2r.urdf"
    task_path = folder / "cell.toml"
    task_path.write_text(CELL_TASK.format(robot=urdf))
    robot = load_robot(urdf)
    solution = solver.solve_task(parse_task(task_path.read_text(), task_path), robot)
    return write_solution(folder / "trajectory.h5", solution), robot


@pytest.mark.slow  # the module's solve of a cell with an obstacle: ~5 s, 15 s on a busy machine
def test_a_result_with_via_points_and_obstacles_lists_them_and_verifies(cell: tuple[Path, RobotModel]) -> None:
    stored, robot = cell
    with h5py.File(stored) as f:
        # the small task's items, but its reference, and the cell's
        assert sorted(hdf5._items(f)) == sorted([*(i for i in ITEMS if not i.startswith("/reference")), *CELL_ITEMS])
    assert verify_result(stored, robot).problems == ()


@pytest.mark.slow  # the module's solve of a cell with an obstacle
@pytest.mark.parametrize("item", CELL_ITEMS)
def test_every_tampered_via_or_clearance_item_is_named(
    cell: tuple[Path, RobotModel], tmp_path: Path, item: str
) -> None:
    stored, robot = cell
    tampered = tmp_path / "trajectory.h5"
    tampered.write_bytes(stored.read_bytes())
    _tamper(tampered, item)
    problems = verify_result(tampered, robot).problems
    assert any(line.startswith(f"{item}: ") for line in problems), problems


def test_an_untampered_result_verifies(stored: Path, robot: RobotModel) -> None:
    check = verify_result(stored, robot)
    assert check.problems == () and check.ok and not check.manifest


def _changed(value: object, item: str) -> object:
    """A different value of the same type and shape: strings edited, numbers moved by far more than any tolerance."""
    array = np.array(value)
    if array.dtype.kind in "OSU":
        edited = [x.decode() if isinstance(x, bytes) else str(x) for x in array.ravel()]
        # the task's TOML and its document must still parse: a comment or a space changes their bytes, not their meaning
        edited[0] += {"/@task_toml": "\n# edited\n", "/@task_document": " "}.get(item, "x")
        return edited[0] if array.ndim == 0 else np.array(edited, dtype=h5py.string_dtype()).reshape(array.shape)
    if array.dtype.kind == "b":
        return np.logical_not(array)
    flat = array.ravel().copy()
    first = flat[0]
    if array.dtype.kind in "iu":
        flat[0] = first + 2  # counts of samples stay odd
    else:
        flat[0] = first + 1e-3 * max(1.0, abs(first)) if np.isfinite(first) else 1.0
    return flat.reshape(array.shape) if array.ndim else flat[0]


def _tamper(path: Path, item: str) -> None:
    with h5py.File(path, "r+") as f:
        if "@" in item:
            owner, name = item.split("/@")
            attrs = f[owner or "/"].attrs
            attrs[name] = _changed(attrs[name], item)
        else:
            f[item][...] = _changed(f[item][()], item)


@pytest.mark.parametrize("item", ITEMS)
def test_every_tampered_item_is_named(stored: Path, robot: RobotModel, tmp_path: Path, item: str) -> None:
    tampered = tmp_path / "trajectory.h5"
    tampered.write_bytes(stored.read_bytes())
    _tamper(tampered, item)
    try:
        problems = verify_result(tampered, robot).problems
    except InputError as err:  # the file no longer reads as a result: the error line names the item
        assert item.lstrip("/") in str(err)
        return
    assert any(line.startswith(f"{item}: ") for line in problems), problems


def test_flipped_bytes_inside_qdd_fail_verify_naming_it(stored: Path, solution: Solution, tmp_path: Path) -> None:
    folder = write_result(tmp_path / "r", solution, plot_format=None)
    path = folder / "trajectory.h5"
    with h5py.File(path) as f:
        offset, size = f["qdd"].id.get_offset(), f["qdd"].id.get_storage_size()
    data = bytearray(path.read_bytes())
    data[offset + size // 2 : offset + size // 2 + 64] = bytes(b ^ 0xFF for b in data[offset + size // 2 :][:64])
    path.write_bytes(bytes(data))  # behind h5py's back: the raw bytes of the dataset
    result = runner.invoke(app, ["verify", str(path)])
    assert result.exit_code == 1
    lines = [line for line in result.output.splitlines() if line.startswith("error: ")]
    assert any(line.startswith(f"error: {path}: /qdd: differs from its recomputed value") for line in lines), lines
    assert f"error: {path}: trajectory.h5: its SHA-256 differs from the one in manifest.json: the file changed" in lines
    assert not any("/q:" in line or "/tau:" in line for line in lines)  # only what changed is named
    assert "ok:" not in result.output


def test_an_untampered_folder_verifies_with_its_manifest_and_a_changed_plot_does_not(
    solution: Solution, tmp_path: Path
) -> None:
    folder = write_result(tmp_path / "r", solution, plot_format=None, extra_files={"result.json": "{}"})
    result = runner.invoke(app, ["verify", str(folder / "trajectory.h5")])
    assert result.exit_code == 0, result.output
    assert "every file matches manifest.json" in result.output
    # `trajplan plot` into the folder re-stages it whole, its other files kept, with a new manifest
    result = runner.invoke(app, ["plot", str(folder / "trajectory.h5"), "--format", "svg"])
    assert result.exit_code == 0, result.output
    assert _listing(folder) == sorted([*NO_PLOTS, "result.json", *(p.replace(".png", ".svg") for p in PLOTS)])
    assert manifest_problems(folder) == () and _listing(tmp_path) == ["r"]
    result = runner.invoke(app, ["verify", str(folder / "trajectory.h5")])
    assert result.exit_code == 0, result.output
    (folder / "q.svg").write_text("<svg>not the plot</svg>")
    (folder / "extra.txt").write_text("added")
    result = runner.invoke(app, ["verify", str(folder / "trajectory.h5")])
    assert result.exit_code == 1
    assert f"error: {folder / 'trajectory.h5'}: q.svg: its SHA-256 differs from the one in manifest.json" in (
        result.output
    )
    assert f"error: {folder / 'trajectory.h5'}: extra.txt: in the result folder but not in manifest.json" in (
        result.output
    )


def test_a_result_of_the_search_alone_verifies_and_names_its_profile(
    other: Solution, robot: RobotModel, tmp_path: Path
) -> None:
    path = write_solution(tmp_path / "trajectory.h5", other)
    assert verify_result(path, robot).problems == ()
    for item in ("/profile/path_ordinates", "/profile/motion_ordinates"):
        copy = tmp_path / f"{item.rsplit('/', 1)[1]}.h5"
        copy.write_bytes(path.read_bytes())
        _tamper(copy, item)
        assert any(line.startswith(f"{item}: ") for line in verify_result(copy, robot).problems)


def test_a_profile_of_the_wrong_shape_is_the_error_line(stored: Path, tmp_path: Path) -> None:
    tampered = tmp_path / "trajectory.h5"
    tampered.write_bytes(stored.read_bytes())
    with h5py.File(tampered, "r+") as f:
        del f["profile/ordinates"]
        f["profile/ordinates"] = np.zeros((9, 3))
    result = runner.invoke(app, ["verify", str(tampered)])
    assert result.exit_code == 1
    assert result.output == (
        f"error: {tampered}: /profile/ordinates: expected finite numbers of shape (n_knots ≥ 3, 2), "
        "got 'float64 (9, 3)'\n"
    )


@pytest.mark.slow  # two sets of figures drawn: ~3.5 s
def test_plot_into_a_new_folder_or_onto_a_file(stored: Path, tmp_path: Path) -> None:
    result = runner.invoke(app, ["plot", str(stored), "--output", str(tmp_path / "new" / "plots")])
    assert result.exit_code == 0, result.output
    assert _listing(tmp_path / "new" / "plots") == PLOTS  # no manifest: not a result folder, files one by one
    (tmp_path / "file").write_text("in the way")
    result = runner.invoke(app, ["plot", str(stored), "--output", str(tmp_path / "file")])
    assert result.exit_code == 1
    assert result.output == (
        f"error: {tmp_path / 'file'}: output: expected a folder where the plots can be written, "
        "got File exists (EEXIST)\n"
    )


def test_an_item_of_the_wrong_type_is_the_error_line(stored: Path, tmp_path: Path) -> None:
    tampered = tmp_path / "trajectory.h5"
    tampered.write_bytes(stored.read_bytes())
    with h5py.File(tampered, "r+") as f:
        f["solution"].attrs["T"] = "fast"
    result = runner.invoke(app, ["verify", str(tampered)])
    assert result.exit_code == 1
    assert result.output == (
        f"error: {tampered}: /solution/@T: expected numbers, a scalar (the trajplan HDF5 layout), "
        "got text of shape ()\n"
    )
    assert len(result.output.splitlines()) == 1


@pytest.mark.parametrize("name", ["tau", "qddd", "t"])
def test_a_time_series_of_the_wrong_length_is_an_error_line_for_plot_and_verify(
    tmp_path: Path, stored: Path, name: str
) -> None:
    path = tmp_path / "trajectory.h5"
    path.write_bytes(stored.read_bytes())
    with h5py.File(path, "r+") as f:
        short = f[name][()][:10]
        del f[name]
        f.create_dataset(name, data=short)
    for command in (["plot", str(path), "-o", str(tmp_path / "plots")], ["verify", str(path)]):
        result = runner.invoke(app, command)
        assert result.exit_code == 1 and result.exception is None or isinstance(result.exception, SystemExit)
        assert f"{path}: /" in result.output and "shape" in result.output, result.output
    assert not (tmp_path / "plots").exists() or not any((tmp_path / "plots").iterdir())


def test_a_result_verifies_from_any_working_directory(
    tmp_path: Path, task_file: Path, robot: RobotModel, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The task is read by a relative path (its robot relative to it); the result stores the task's path absolute,
    # so verify rebuilds the problem from another working directory too.
    import os
    import re

    from trajplan.io.toml_task import load_task, with_overrides

    relative = Path(os.path.relpath(robot.path, tmp_path)).as_posix()
    text = re.sub(r'(?m)^robot = ".*"$', f'robot = "{relative}"', task_file.read_text())
    (tmp_path / "task.toml").write_text(text)
    monkeypatch.chdir(tmp_path)
    task = with_overrides(load_task("task.toml"), population=8, generations=2, refine=False)
    solved = solver.solve_task(task, robot)
    assert Path(solved.task_path).is_absolute()
    folder = write_result(tmp_path / "r", solved, None)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    result = runner.invoke(app, ["verify", str(folder / "trajectory.h5")])
    assert result.exit_code == 0, result.output


def _robot_gone(path: Path) -> None:
    """The robot's URDF has gone: the stored task names a file that is not there."""
    with h5py.File(path, "r+") as f:
        text = f.attrs["task_toml"]
        text = text.decode() if isinstance(text, bytes) else str(text)
        f.attrs["task_toml"] = text.replace('robot = "', 'robot = "/nowhere/', 1)
        document = json.loads(f.attrs["task_document"])
        f.attrs["task_document"] = json.dumps(document | {"robot": "/nowhere/robot.urdf"})


def test_a_result_travels_without_its_robot_file(tmp_path: Path) -> None:
    # Solved with a copy of the URDF that is then deleted: the result stores its bytes (/files/robot), and verify,
    # plot (the arm view too) and export need no file.
    task, urdf = with_own_robot(tmp_path)
    folder = tmp_path / "r"
    assert runner.invoke(app, ["solve", str(task), "-o", str(folder), "--no-plots", "-q"]).exit_code == 0
    urdf.unlink()
    path = folder / "trajectory.h5"
    assert runner.invoke(app, ["verify", str(path)]).exit_code == 0
    result = runner.invoke(app, ["plot", str(path), "-o", str(tmp_path / "plots")])
    assert result.exit_code == 0 and "warning" not in result.output, result.output
    assert _listing(tmp_path / "plots") == PLOTS
    done = runner.invoke(app, ["export", str(path), "--format", "csv", "--rate", "100", "-o", str(tmp_path / "t.csv")])
    assert done.exit_code == 0, done.output


def test_plot_without_the_robot_draws_every_figure_but_the_arm(tmp_path: Path, stored: Path) -> None:
    path = tmp_path / "trajectory.h5"
    path.write_bytes(stored.read_bytes())
    _robot_gone(path)
    with h5py.File(path, "r+") as f:  # a result of trajplan 0.2, which stored no files
        del f["files"]
    # the edits above are tampering by the file's own digests: --no-check, which says so
    result = runner.invoke(app, ["plot", str(path), "-o", str(tmp_path / "plots"), "--no-check"])
    assert "not checked (--no-check)" in result.output
    assert result.exit_code == 0, result.output
    assert "warning: no arm view:" in result.output and "robot" in result.output
    assert _listing(tmp_path / "plots") == [p for p in PLOTS if p != "arm.png"]


def test_robot_checks_a_result_against_another_copy(tmp_path: Path, stored: Path) -> None:
    # --robot binds the result to the copy named: the same bytes verify; an edited copy is named, and export refuses
    path = tmp_path / "trajectory.h5"
    path.write_bytes(stored.read_bytes())
    with h5py.File(path) as f:
        urdf = bytes(f["files"]["robot"][()].tobytes())
    same, edited = tmp_path / "same.urdf", tmp_path / "edited.urdf"
    same.write_bytes(urdf)
    edited.write_bytes(urdf.replace(b"<robot ", b"<!-- edited -->\n<robot ", 1))
    assert runner.invoke(app, ["verify", str(path), "--robot", str(same)]).exit_code == 0
    done = runner.invoke(app, ["verify", str(path), "--robot", str(edited)])
    assert done.exit_code == 1 and f"the robot file {edited} changed since the solve" in done.output, done.output
    done = runner.invoke(app, ["export", str(path), "--format", "csv", "--rate", "50", "--robot", str(edited)])
    assert done.exit_code == 1 and f"error: {edited}: file: expected the robot file the result" in done.output


def test_export_and_plot_never_rebless_or_overwrite_a_result(tmp_path: Path, stored: Path) -> None:
    folder = tmp_path / "r"
    folder.mkdir()
    (folder / "trajectory.h5").write_bytes(stored.read_bytes())
    write_result(folder, read_solution(folder / "trajectory.h5"), None)  # a whole result folder, with its manifest
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    h5 = str(folder / "trajectory.h5")
    # the result's own files are the solve's
    done = runner.invoke(app, ["export", h5, "--format", "csv", "--rate", "50", "-o", h5])
    assert done.exit_code == 1 and "one of the result's own files" in done.output, done.output
    # a planted file: the folder no longer matches its manifest, and one export must not make it match
    (folder / "evil.sh").write_text("echo hi\n")
    for command in (["export", h5, "--format", "csv", "--rate", "50"], ["plot", h5]):
        done = runner.invoke(app, command)
        assert done.exit_code == 1 and "matches its manifest" in done.output and "evil.sh" in done.output, done.output
    (folder / "evil.sh").unlink()
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
    # a tampered stored item: export names it and writes nothing
    with h5py.File(folder / "trajectory.h5", "r+") as f:
        f["profile"]["ordinates"][1, 0] += 0.05
    done = runner.invoke(app, ["export", h5, "--format", "csv", "--rate", "50"])
    assert done.exit_code == 1 and "/profile/ordinates" in done.output and "untampered" in done.output, done.output
    assert not (folder / "trajectory.csv").exists()
