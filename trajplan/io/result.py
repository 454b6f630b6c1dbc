"""Result folders: `trajectory.h5`, the plots and `manifest.json` written as a whole; a result read and bound to its
robot again; `verify_result`."""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
import json
import os
import stat
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from trajplan.errors import InputError, OutputError
from trajplan.io.atomic import atomic_file, atomic_folder, reported_as_output_error, write_new
from trajplan.io.hdf5 import integrity_problems, read_stored, solution_image
from trajplan.io.toml_task import parse_document, parse_task
from trajplan.plan.solution import Solution
from trajplan.plan.verify import Verification, verify_solution
from trajplan.plots.figures import figures, save_figure
from trajplan.problem.bind import Problem, build_problem, load_task_robot
from trajplan.robot.meshes import fits_from_json
from trajplan.robot.model import RobotModel
from trajplan.terms import DEFAULT_DPI, VERSION

if TYPE_CHECKING:
    from trajplan.terms import PlotFormat


def bind_stored(
    document: dict | None,
    text: str,
    task_path: str,
    files: Mapping[str, bytes] | None = None,
    robot: RobotModel | None = None,
    robot_file: Path | str | None = None,
) -> Problem:
    """Bind a stored task to its robot again, as the solve did: the task document the result stores (the task as
    solved), or for files older than 0.3 its TOML text.

    ``robot`` is the model read from the URDF (`trajplan.robot.urdf.load_robot` with the task's tip link); by
    default it is loaded from the path the task names, where that file still is (`verify` then compares its SHA-256
    with the solve's), else from the bytes the result stores (``files``: "robot", "limits", and MoveIt's "scene",
    "request" and "srdf"), so that a result travels without the files it was solved from. ``robot_file``: another
    copy of the URDF to bind to instead (its SHA-256 is then compared with the solve's by `verify` and `export`).
    Spheres fitted to mesh-only links are the stored ones ("mesh_spheres"), not refitted: the meshes are not stored.

    Raises
    ------
    TaskError, RobotError
        The stored task or its robot cannot be read (a result without stored files whose URDF was moved).
    """
    path = Path(task_path)
    files = dict(files or {})
    with contextlib.ExitStack() as stack:  # a scratch folder only for the stored files that stand in for gone ones
        if document is not None:
            document = dict(document)
            if robot_file is not None:
                document["robot"] = str(Path(robot_file).resolve())
            for key, stored in (
                ("robot", "robot"),
                ("limits_file", "limits"),
                ("scene", "scene"),
                ("request", "request"),
                ("srdf", "srdf"),
            ):
                original = document.get(key)
                if original is not None and stored in files and not Path(original).is_file():
                    scratch = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="trajplan-result-")))
                    copy = scratch / Path(original).name  # the same name: messages and `check` read it
                    copy.write_bytes(files[stored])
                    document[key] = str(copy)
        task = parse_task(text, path) if document is None else parse_document(document, text, path, path.parent)
        if robot_file is not None and document is None:
            task = dataclasses.replace(task, robot_path=Path(robot_file).resolve())
        if robot is None:
            robot = load_task_robot(task)
    stored_fits = None
    if "mesh_spheres" in files:  # the spheres solved with, as they were: the meshes may have moved or changed since
        try:
            stored_fits = fits_from_json(files["mesh_spheres"])
        except ValueError as err:
            raise KeyError("/files/mesh_spheres") from err  # `read_stored` names the item of the layout
    return build_problem(task, robot, stored_fits)


def read_solution(
    path: Path | str, robot: RobotModel | None = None, *, bind: bool = True, robot_file: Path | str | None = None
) -> Solution:
    """Read a ``trajectory.h5`` and bind its task to the robot once (``robot``: by default the URDF it names).

    ``robot_file``: another copy of the robot's URDF to bind to (`bind_stored`). ``bind=False`` leaves ``problem``
    None: what `trajplan plot` falls back to when the robot has gone (every figure but the arm view needs the stored
    series alone).

    Raises
    ------
    InputError
        The file is missing, not HDF5, or lacks a part of the layout (the field names it).
    TaskError, RobotError
        The stored task or its robot cannot be read any more.
    """
    if not bind:
        return read_stored(Path(path), lambda document, text, task_path, files: None)
    return read_stored(
        Path(path),
        lambda document, text, task_path, files: bind_stored(document, text, task_path, files, robot, robot_file),
    )


def verify_result(path: Path, robot: RobotModel | None = None, robot_file: Path | str | None = None) -> Verification:
    """Check a ``trajectory.h5`` completely: `verify_solution`, every other item's SHA-256, and the folder's manifest.

    Returns
    -------
    Verification
        ``problems`` holds `verify_solution`'s, then `trajplan.output.integrity_problems`' (items whose SHA-256
        differs, is missing or was never recorded), then `trajplan.output.manifest_problems`' for the folder
        holding the file, when it has a ``manifest.json`` (``manifest`` says whether it had).

    Raises
    ------
    InputError
        The file is not a trajplan result (missing parts, a profile of the wrong shape).
    TaskError, RobotError
        The stored task or its robot cannot be read any more.
    """
    path = Path(path)
    solution = read_solution(path, robot, robot_file=robot_file)
    check = verify_solution(solution)
    manifest = manifest_problems(path.parent)
    problems = check.problems + _mesh_problems(solution) + integrity_problems(path) + (manifest or ())
    return dataclasses.replace(check, problems=problems, manifest=manifest is not None)


def _mesh_problems(solution: object) -> tuple[str, ...]:
    """The meshes whose stored spheres were fitted to other bytes than the file now at their path: the result stands
    (it is checked against the stored spheres), but a solve from that file would see another robot. A mesh no longer
    there is no problem: a result travels without its meshes."""
    problems = []
    for fit in getattr(solution.problem, "fits", ()):
        for file, sha256 in zip(fit.files, fit.sha256, strict=True):
            try:
                data = Path(file).read_bytes()
            except OSError:
                continue
            if hashlib.sha256(data).hexdigest() != sha256:
                problems.append(
                    f"/files/mesh_spheres: link '{fit.link}': the mesh {file} changed since the solve (its SHA-256 "
                    "differs): the stored spheres were fitted to the one before"
                )
    return tuple(problems)


RESULT_H5 = "trajectory.h5"  # the trajectory file of a result folder


MANIFEST = "manifest.json"  # a result folder's other files with their SHA-256 and size, written last


def check_result_folder(folder: Path) -> None:
    """Check, before any work, that ``folder`` can take a result; create nothing.

    ``folder`` must be absent, empty, or an earlier result (it holds ``trajectory.h5``), and its parent (or the
    nearest existing ancestor, where the missing folders would be created) a folder this process may write in:
    probed by creating and removing a fresh private folder there (`tempfile.mkdtemp`), which also catches a
    read-only file system. A result folder is replaced as a whole, so a folder with other content is refused
    rather than emptied; a symlink at its name is refused rather than written through.

    Raises
    ------
    OutputError
        ``folder`` is a file or a symlink, holds something other than an earlier result, or cannot be written.
    """
    folder = Path(folder)
    with reported_as_output_error(folder, "a folder where the result can be written"):
        # One lstat and one listing decide: another writer may swap the folder between two looks at it (seen under
        # load: its old content renamed aside between a listing and a look for trajectory.h5, or between a look that
        # found the name and one that asked whether it is a folder).
        try:
            status = os.lstat(folder)
        except (FileNotFoundError, NotADirectoryError):  # absent, or under a file (said below, of its parent)
            status = None
        if status is not None and stat.S_ISLNK(status.st_mode):
            raise OutputError(
                folder, "a folder for the result", "a symbolic link (results are never written through one)"
            )
        if status is not None and not stat.S_ISDIR(status.st_mode):
            raise OutputError(folder, "a folder for the result", "a file")
        try:
            entries = set(os.listdir(folder)) if status is not None else set()
        except FileNotFoundError:  # swapped away this instant: as absent
            entries = set()
        if entries and RESULT_H5 not in entries:
            raise OutputError(
                folder, "a new or empty folder, or an earlier result folder (with trajectory.h5)", "other files"
            )
        if entries:
            _refuse_read_only(folder, status.st_mode)
        parent = next(p for p in (folder.absolute(), *folder.absolute().parents) if p.exists() or p.is_symlink())
        if parent == folder.absolute():
            parent = parent.parent  # the swap renames in the folder's parent
        if not parent.is_dir():
            raise OutputError(parent, "a folder to hold the result folder", "a file")
        os.rmdir(tempfile.mkdtemp(prefix=".trajplan-probe.", dir=parent))


def _refuse_read_only(folder: Path, mode: int | None = None) -> None:
    """Refuse to replace a result folder whose owner made it read-only (``mode``: its st_mode, if known): the swap
    renames in its parent, so it would succeed (as root, always) and hand back a writable folder."""
    mode = os.stat(folder).st_mode if mode is None else mode
    if not mode & 0o222:
        raise OutputError(folder, "a writable result folder", f"a read-only folder (mode {stat.S_IMODE(mode):04o})")


def _result_files(folder: Path, files: Mapping[str, bytes]) -> None:
    """Create ``files`` (name → content) in the new staging ``folder``, then the manifest that lists them."""
    for name, data in files.items():
        write_new(folder / name, data)
    listing = {
        name: {"sha256": hashlib.sha256(data).hexdigest(), "size": len(data)} for name, data in sorted(files.items())
    }
    manifest = {"trajplan_version": VERSION, "files": listing}
    write_new(folder / MANIFEST, (json.dumps(manifest, indent=1) + "\n").encode("utf-8"))


def write_result(
    folder: Path,
    solution: Solution,
    plot_format: PlotFormat | None = "png",
    extra_files: Mapping[str, str] | None = None,
    dpi: int = DEFAULT_DPI,
) -> Path:
    """Write a result folder as a whole: ``trajectory.h5``, the plots, ``extra_files`` and ``manifest.json``.

    Everything is rendered in memory first, then written into a fresh private staging folder and swapped into
    place (`atomic_folder`): ``folder`` is the earlier result or the complete new one, never a mix, whatever
    happens meanwhile (a full disk, an interrupt, another writer of the same folder).

    Parameters
    ----------
    folder : Path
        The result folder; an earlier one there is replaced as a whole.
    solution : Solution
    plot_format : "png", "svg", "pdf" or None
        Format of the figures (`render_plots`); None draws none.
    extra_files : mapping of file name to text, optional
        E.g. a batch's ``result.json``.
    dpi : int
        Resolution of PNG figures, px per inch.

    Raises
    ------
    OutputError
        ``folder`` cannot take the result (`check_result_folder`), or writing it failed (ENOSPC, EROFS, EACCES,
        …): nothing was left behind, and an earlier result there is intact.
    """
    folder = Path(folder)
    check_result_folder(folder)
    files = {RESULT_H5: solution_image(solution)}
    if plot_format is not None:
        files.update(render_plots(solution, plot_format, dpi))
    files.update({name: text.encode("utf-8") for name, text in (extra_files or {}).items()})
    with reported_as_output_error(folder, "a folder where the result can be written"), atomic_folder(folder) as staging:
        _result_files(staging, files)
    return folder


def render_plots(solution: Solution, fmt: PlotFormat = "png", dpi: int = DEFAULT_DPI) -> dict[str, bytes]:
    """Every figure of ``solution``, rendered in memory: file name ``<stem>.<fmt>`` → its bytes (PNG at ``dpi``)."""
    rendered = {}
    for stem, fig in figures(solution).items():
        stream = io.BytesIO()
        save_figure(fig, stream, fmt, dpi=dpi)
        rendered[f"{stem}.{fmt}"] = stream.getvalue()
    return rendered


def write_plots(directory: Path, solution: Solution, fmt: PlotFormat = "png", dpi: int = DEFAULT_DPI) -> list[Path]:
    """Write every figure of ``solution`` into ``directory`` (created if missing) as ``<stem>.<fmt>``; return the paths.

    Into a result folder (one with ``manifest.json``) they join it as `add_files` does; elsewhere each figure is
    written atomically (`atomic_file`).

    Raises
    ------
    OutputError
        A figure cannot be written (no permission, a full or read-only disk).
    """
    return add_files(directory, render_plots(solution, fmt, dpi), "a folder where the plots can be written")


def add_files(
    directory: Path, files: Mapping[str, bytes], expected: str = "a folder where files can be written"
) -> list[Path]:
    """Write ``files`` (name → bytes) into ``directory`` (created if missing); return their paths.

    Into a result folder (one with ``manifest.json`` and ``trajectory.h5``), the folder is re-staged as a whole
    with its other files and a new manifest (`atomic_folder`), so that it stays complete and `trajplan verify`
    accounts for every file; elsewhere each file is written atomically (`atomic_file`).

    Raises
    ------
    OutputError
        A file cannot be written (no permission, a full or read-only disk), the result folder holds a link or a
        folder or does not match its manifest, or a name is one of the result's own files (``trajectory.h5``,
        ``manifest.json``).
    """
    given, directory = Path(directory), Path(os.path.abspath(directory))  # "." too is re-staged by its name
    own = sorted({RESULT_H5, MANIFEST} & set(files))
    if own:  # the result's own files are the solve's: nothing else writes them
        raise OutputError(directory / own[0], "a new file beside the result", "one of the result's own files")
    with reported_as_output_error(directory, expected):
        directory.mkdir(parents=True, exist_ok=True)
        if (directory / MANIFEST).is_file() and (directory / RESULT_H5).is_file():
            # Re-staging writes a new manifest over what is there: only a folder that matches its manifest may be
            # re-blessed, or a replaced plot or a planted file would pass `verify` after one export.
            mismatch = manifest_problems(directory) or ()
            if mismatch:
                raise OutputError(
                    directory, "a result folder that matches its manifest (`trajplan verify`)", mismatch[0]
                )
            _refuse_read_only(directory)
            kept = {}
            for child in sorted(directory.iterdir()):
                if child.name in files or child.name == MANIFEST:
                    continue
                if child.is_symlink() or not child.is_file():
                    raise OutputError(child, "a file of the result folder", "a symbolic link or a folder")
                kept[child.name] = child.read_bytes()
            with atomic_folder(directory) as staging:
                _result_files(staging, {**kept, **files})
        else:
            for name, data in files.items():
                with atomic_file(directory / name) as stream:
                    stream.write(data)
    return [given / name for name in files]


def manifest_problems(folder: Path) -> tuple[str, ...] | None:
    """Check a result folder against its ``manifest.json``: every file listed, whole, and nothing else.

    Returns
    -------
    tuple of str or None
        One line per difference, naming the file; None when the folder has no manifest (nothing to check).
    """
    path = Path(folder) / MANIFEST
    if not path.is_file():
        return None
    try:
        listing = json.loads(path.read_text(encoding="utf-8"))["files"]
        expected = {str(name): (str(entry["sha256"]), int(entry["size"])) for name, entry in listing.items()}
    except (ValueError, KeyError, TypeError, AttributeError):
        return (f"{MANIFEST}: not a manifest written by trajplan",)
    problems = []
    for name, (sha256, size) in sorted(expected.items()):
        member = Path(folder) / name
        if member.is_symlink() or not member.is_file():
            problems.append(f"{name}: listed in {MANIFEST} but missing")
            continue
        data = member.read_bytes()
        if len(data) != size or hashlib.sha256(data).hexdigest() != sha256:
            problems.append(f"{name}: its SHA-256 differs from the one in {MANIFEST}: the file changed")
    for child in sorted(Path(folder).iterdir()):
        if child.name not in expected and child.name != MANIFEST:
            problems.append(f"{child.name}: in the result folder but not in {MANIFEST}")
    return tuple(problems)


def check_integrity(path: Path | str) -> None:
    """Refuse a ``trajectory.h5`` whose stored items differ from their recorded SHA-256 (`integrity_problems`), before
    `export` or `plot` uses it: what `trajplan verify` checks without recomputing the trajectory.

    Raises
    ------
    InputError
        Naming the first item that differs (``trajplan verify`` lists them all).
    """
    path = Path(path)
    problems = integrity_problems(path)
    if problems:
        item = problems[0].split(":", 1)[0]
        raise InputError(path, item, "an untampered result (`trajplan verify` names every difference)", problems[0])
