"""`Solution` ↔ HDF5 (``trajectory.h5``), and the one atomic writer of files and result folders.

A result folder is complete or absent. `write_result` renders everything in memory (the HDF5 image, the plots),
writes it into a fresh private staging folder made by `tempfile.mkdtemp` beside the destination (files created
exclusively, never through a symlink), adds ``manifest.json`` (every file's SHA-256 and size), flushes files and
folder to disk and swaps the folder into place with one rename (renameat2 RENAME_EXCHANGE on Linux): a reader
sees the earlier result or the new one, never a mix. Any failure (a full or read-only disk, an interrupt) removes
the staging folder and leaves the earlier result as it was; the operating system's reason becomes an
`OutputError`. Single files (a batch's summary) go through `atomic_file`: a fresh temporary file renamed over the
destination. Every item of ``trajectory.h5`` that `trajplan verify` cannot recompute is covered by a SHA-256
recorded in ``/integrity`` (`RECOMPUTED` lists the others).

Layout (also in the README):
- root datasets ``t`` (n_t,), ``q qd qdd qddd tau`` (n_t, n_dof), each with a ``unit`` attribute; root attributes
  ``joint_names``, ``units`` (per joint, rad or m), ``task_name``, ``task_toml``, ``task_path``, ``robot_path``,
  ``robot_sha256``, ``trajplan_version``.
- ``profile/``: attribute ``kind``; for ``"composite"`` (the thesis's P(λ(ξ)), the search alone) ``path_ordinates``
  (path_knots, n_dof) and ``motion_ordinates`` (motion_knots,); for ``"spline"`` (the refinement's Q(ξ))
  ``ordinates`` (n_knots, n_dof); ``xi`` (n_t,).
- ``limits/``: ``lower upper velocity acceleration jerk effort`` (n_dof,), ±inf where none.
- ``solution/``: attributes ``T J alpha beta interval binding``; datasets ``usage/<kind>`` (n_dof,).
- ``optimizer/``: the settings and ``evaluations generations wall_time search_T search_J search_time`` as
  attributes; datasets ``best mean feasible`` per generation; ``stages/`` with one dataset per field of a
  refinement stage (``knots samples T J iterations status seconds``), one row per stage.
- ``reference/``: attributes ``source T J`` of a published result, when the task gives one.
- ``via/``, when the task has via points: ``q`` and ``tolerance`` (n_via, n_dof) as resolved from the task, ``xi``
  and ``t`` (n_via,), where the profile passes each (``t = xi T``, s).
- ``clearance/``, when the task has obstacles: attributes ``distance margin`` (m), ``link``, ``obstacle``, ``t``
  (s): the smallest signed distance of any robot primitive to any obstacle on the dense grid, and where.
- ``integrity/``: attribute ``sha256``, a JSON table of item → SHA-256 of its bytes, for every item not in
  `RECOMPUTED` (items are named ``/group/dataset`` and ``/group/@attribute``).
"""

from __future__ import annotations

import ctypes
import dataclasses
import errno
import functools
import hashlib
import io
import json
import math
import os
import shutil
import stat
import sys
import tempfile
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

import h5py
import numpy as np

from trajplan import __version__
from trajplan.admissible import LIMIT_KINDS, JointLimits, LimitUsage
from trajplan.collision import ClosestApproach
from trajplan.errors import InputError, OutputError
from trajplan.plotting import DEFAULT_DPI, figures, save_figure
from trajplan.profile import ENDS, CompositeProfile, Profile, SplineProfile
from trajplan.solution import History, RefinementStage, Solution, SolveSettings, Trajectory, series_unit
from trajplan.task import Reference

if TYPE_CHECKING:
    from trajplan.task import PlotFormat

RESULT_H5 = "trajectory.h5"  # the trajectory file of a result folder
_TIME_SERIES = ("q", "qd", "qdd", "qddd", "tau")
_LIMIT_NAMES = tuple(f.name for f in dataclasses.fields(JointLimits))
# History figures stored as attributes of /optimizer, beside the settings, with how each is read back
_HISTORY_ATTRS = {
    "evaluations": int,
    "generations": int,
    "wall_time": float,
    "search_T": float,
    "search_J": float,
    "search_time": float,
}


# ------------------------------------------------------------------------------------------------ atomic writing

MANIFEST = "manifest.json"  # a result folder's other files with their SHA-256 and size, written last
_RENAME_NOREPLACE, _RENAME_EXCHANGE = 1, 2  # renameat2(2) flags, from <linux/fs.h>
_AT_FDCWD = -100  # renameat2(2): paths relative to the working directory
_SWAP_ATTEMPTS = 100  # renames tried against concurrent writers of the same folder before giving up
# A file of a staging folder is always new: never opened through a symlink or over an existing file.
_OPEN_NEW = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC


class _RenameUnsupportedError(Exception):
    """renameat2(2) is missing (not Linux, glibc < 2.28) or the file system refuses its flags (e.g. NFS)."""


def _reason(err: OSError) -> str:
    """The operating system's reason, e.g. ``No space left on device (ENOSPC)``."""
    name = errno.errorcode.get(err.errno, "") if err.errno else ""
    return f"{err.strerror or err}" + (f" ({name})" if name else "")


@contextmanager
def _reported(path: Path, expected: str) -> Iterator[None]:
    """Turn an operating-system error (full or read-only disk, no permission, a file in the way) into the error line."""
    try:
        yield
    except OSError as err:
        raise OutputError(path, expected, _reason(err)) from err


def _permissions(mode: int) -> int:
    """``mode`` less the process's umask: what a plain open() or mkdir() would have given (tempfile gives 0o600)."""
    umask = os.umask(0o022)
    os.umask(umask)
    return mode & ~umask


def _fsync(path: Path) -> None:
    """Flush a file or a folder's entries to disk (a rename is durable only once both are); never via a symlink."""
    fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _remove(path: Path) -> None:
    """Remove a file, a symlink (not its target) or a folder tree (symlinks inside unfollowed); nothing if absent."""
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return
    if stat.S_ISDIR(mode):
        shutil.rmtree(path, ignore_errors=True)
    else:
        Path(path).unlink(missing_ok=True)


def _write_new(path: Path, data: bytes) -> None:
    """Create ``path`` (it must not exist; a symlink there is refused, not followed) holding ``data``."""
    fd = os.open(path, _OPEN_NEW, 0o666)
    try:
        view = memoryview(data)
        while view:  # os.write may write less than asked
            view = view[os.write(fd, view) :]
    finally:
        os.close(fd)


@contextmanager
def atomic_file(path: Path) -> Iterator[BinaryIO]:
    """Yield a binary stream to a fresh temporary file beside ``path``; when the block succeeds, flush it and rename
    it to ``path``.

    The temporary file (``.<name>.<random>.partial``, created exclusively and private by `tempfile.mkstemp`, and
    written through its descriptor, never reopened by name) is removed if the block fails, so ``path`` either
    keeps its old content or holds the complete new one. A symlink at ``path`` is replaced, never followed.
    """
    path = Path(path)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
    temporary, done = Path(name), False
    try:
        with os.fdopen(fd, "wb") as stream:
            yield stream
            stream.flush()
            os.fchmod(stream.fileno(), _permissions(0o666))
            os.fsync(stream.fileno())
        os.replace(temporary, path)
        done = True
        _fsync(path.parent)
    finally:
        if not done:
            temporary.unlink(missing_ok=True)


def write_text(path: Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; return the path.

    Raises
    ------
    OutputError
        The file cannot be written (no permission, a full or read-only disk).
    """
    return write_bytes(path, text.encode("utf-8"))


def write_bytes(path: Path, content: bytes) -> Path:
    """Write ``content`` to ``path`` atomically (`atomic_file`); return the path.

    Raises
    ------
    OutputError
        The file cannot be written (no permission, a full or read-only disk).
    """
    with _reported(path, "a writable file"), atomic_file(path) as stream:
        stream.write(content)
    return Path(path)


@functools.cache
def _renameat2() -> Callable[..., int] | None:
    """glibc's renameat2(2), or None where there is none."""
    if not sys.platform.startswith("linux"):
        return None
    function = getattr(ctypes.CDLL(None, use_errno=True), "renameat2", None)
    if function is not None:
        function.argtypes = (ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint)
        function.restype = ctypes.c_int
    return function


def _rename(source: Path, target: Path, flags: int) -> None:
    """renameat2(source, target, flags): atomic exchange or no-replace rename of two names (never follows links)."""
    function = _renameat2()
    if function is None:
        raise _RenameUnsupportedError
    if function(_AT_FDCWD, os.fsencode(source), _AT_FDCWD, os.fsencode(target), flags) != 0:
        code = ctypes.get_errno()
        if code in (errno.ENOSYS, errno.EINVAL, errno.EOPNOTSUPP):
            raise _RenameUnsupportedError
        raise OSError(code, os.strerror(code), str(source), None, str(target))


def _swap_into_place(staging: Path, folder: Path) -> list[Path]:
    """Put the complete ``staging`` folder at ``folder``; return the paths that now hold what was there, to remove.

    On Linux the two names are exchanged in one step (renameat2 RENAME_EXCHANGE): a reader of ``folder`` sees
    the old result or the new one, never neither and never a mix, and what was there (an earlier result, or a
    symlink planted at the name) ends up under the staging name, unfollowed. Where nothing is there yet, the
    folder is moved in with RENAME_NOREPLACE, so that a concurrent writer that lands first is exchanged with,
    not silently merged. Elsewhere (no renameat2, or a file system without it) the old folder is renamed aside
    first: ``folder`` is then briefly absent, but still never mixed.
    """
    for _ in range(_SWAP_ATTEMPTS):
        try:
            _rename(staging, folder, _RENAME_EXCHANGE)
            return [staging]
        except FileNotFoundError:
            pass  # nothing at ``folder`` yet
        except _RenameUnsupportedError:
            return _swap_by_renaming(staging, folder)
        try:
            _rename(staging, folder, _RENAME_NOREPLACE)
            return []
        except FileExistsError:
            continue  # another writer landed in between: exchange with its result
    raise OSError(errno.EBUSY, "other writers keep replacing it", str(folder))


def _swap_by_renaming(staging: Path, folder: Path) -> list[Path]:
    """The portable swap: rename whatever is at ``folder`` aside (``.<name>.<random>.old``), then rename in."""
    aside: list[Path] = []
    for _ in range(_SWAP_ATTEMPTS):
        try:
            os.rename(staging, folder)  # replaces nothing but an absent name or an empty folder
            return aside
        except OSError as err:
            if err.errno not in (errno.ENOTEMPTY, errno.EEXIST, errno.ENOTDIR, errno.EISDIR):
                raise
        old = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".old", dir=folder.parent))
        try:
            if folder.is_symlink() or not folder.is_dir():
                os.rmdir(old)  # only a folder may be renamed onto the (empty) placeholder
            os.rename(folder, old)
        except FileNotFoundError:
            _remove(old)  # another writer moved it first
            continue
        aside.append(old)
    raise OSError(errno.EBUSY, "other writers keep replacing it", str(folder))


@contextmanager
def atomic_folder(folder: Path) -> Iterator[Path]:
    """Yield a fresh private folder beside ``folder``; when the block succeeds, swap it into place as ``folder``.

    The staging folder (``.<name>.<random>.partial``, from `tempfile.mkdtemp`: created exclusively, mode 0700)
    is removed if the block fails (or the process is interrupted; only ``kill -9`` leaves it, under its hidden
    name). On success its files and entries are flushed to disk and it replaces ``folder`` as a whole
    (`_swap_into_place`); the earlier content is then removed. The parent is created.
    """
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".partial", dir=folder.parent))
    replaced: list[Path] = []
    try:
        yield staging
        for child in staging.rglob("*"):
            if child.is_file() and not child.is_symlink():
                _fsync(child)
        os.chmod(staging, _permissions(0o777))
        _fsync(staging)
        replaced = _swap_into_place(staging, folder)
        _fsync(folder.parent)
    finally:
        for path in (staging, *replaced):  # the failed staging folder, or what the swap replaced
            _remove(path)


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
    with _reported(folder, "a folder where the result can be written"):
        if folder.is_symlink():
            raise OutputError(
                folder, "a folder for the result", "a symbolic link (results are never written through one)"
            )
        if folder.exists() and not folder.is_dir():
            raise OutputError(folder, "a folder for the result", "a file")
        if folder.is_dir() and any(folder.iterdir()) and not (folder / RESULT_H5).is_file():
            raise OutputError(
                folder, "a new or empty folder, or an earlier result folder (with trajectory.h5)", "other files"
            )
        parent = next(p for p in (folder.absolute(), *folder.absolute().parents) if p.exists() or p.is_symlink())
        if parent == folder.absolute():
            parent = parent.parent  # the swap renames in the folder's parent
        if not parent.is_dir():
            raise OutputError(parent, "a folder to hold the result folder", "a file")
        os.rmdir(tempfile.mkdtemp(prefix=".trajplan-probe.", dir=parent))


def _result_files(folder: Path, files: Mapping[str, bytes]) -> None:
    """Create ``files`` (name → content) in the new staging ``folder``, then the manifest that lists them."""
    for name, data in files.items():
        _write_new(folder / name, data)
    listing = {
        name: {"sha256": hashlib.sha256(data).hexdigest(), "size": len(data)} for name, data in sorted(files.items())
    }
    manifest = {"trajplan_version": __version__, "files": listing}
    _write_new(folder / MANIFEST, (json.dumps(manifest, indent=1) + "\n").encode("utf-8"))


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
    with _reported(folder, "a folder where the result can be written"), atomic_folder(folder) as staging:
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
        A file cannot be written (no permission, a full or read-only disk), or the result folder holds a link or a
        folder.
    """
    directory = Path(directory)
    with _reported(directory, expected):
        directory.mkdir(parents=True, exist_ok=True)
        if (directory / MANIFEST).is_file() and (directory / RESULT_H5).is_file():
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
    return [directory / name for name in files]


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


# ----------------------------------------------------------------------------------------------------------- HDF5

INTEGRITY = "integrity"  # group of one attribute, sha256: a JSON table item → SHA-256 of its bytes
# The items that `trajplan.verification.verify_solution` recomputes from the stored profile and task and compares;
# every other dataset and attribute is covered by its SHA-256, recorded in /integrity when the file is written.
RECOMPUTED = frozenset(
    {
        "/t",
        *(f"/{kind}" for kind in _TIME_SERIES),
        "/@joint_names",
        "/@units",
        "/@task_name",
        "/@robot_sha256",
        "/profile/xi",
        *(f"/limits/{name}" for name in _LIMIT_NAMES),
        *(f"/solution/@{name}" for name in ("T", "J", "alpha", "beta", "interval", "binding")),
        *(f"/solution/usage/{kind}" for kind in LIMIT_KINDS),
        "/reference/@source",
        "/reference/@T",
        "/reference/@J",
        *(f"/clearance/@{name}" for name in ("distance", "link", "obstacle", "sample")),
    }
)


def _items(f: h5py.File) -> dict[str, object]:
    """Every dataset (``/a/b``) and attribute (``/a/@name``, ``/@name`` at the root) of a file, as h5py reads it."""
    items: dict[str, object] = {f"/@{name}": value for name, value in f.attrs.items()}

    def visit(name: str, obj: h5py.Group | h5py.Dataset) -> None:
        if name == INTEGRITY or name.startswith(f"{INTEGRITY}/"):
            return
        if isinstance(obj, h5py.Dataset):
            items[f"/{name}"] = obj[()]
        items.update({f"/{name}/@{key}": value for key, value in obj.attrs.items()})

    f.visititems(visit)
    return items


def _digest(value: object) -> str:
    """SHA-256 of an item's shape, type and bytes; strings (h5py gives str or bytes) by their UTF-8 encoding."""
    array = np.asarray(value)
    digest = hashlib.sha256(repr(array.shape).encode())
    if array.dtype.kind in "OSU":
        for element in array.ravel():
            data = element if isinstance(element, bytes) else str(element).encode("utf-8")
            digest.update(len(data).to_bytes(8, "little") + data)
    else:
        digest.update(array.dtype.str.encode() + np.ascontiguousarray(array).tobytes())
    return digest.hexdigest()


def solution_image(solution: Solution) -> bytes:
    """The complete ``trajectory.h5`` of ``solution``, built in memory.

    HDF5 writes its metadata lazily from a cache; on a real file, a write that fails (a full disk) surfaces only at
    close, leaves the library with half-closed objects, and its exit handler then crashes the process (SIGSEGV in
    ``H5FO_top_decr`` from ``H5_term_library``). In memory nothing can fail that way: the bytes are written to
    disk afterwards by plain system calls, whose errors are ordinary ``OSError``\\ s.
    """
    buffer = io.BytesIO()
    with h5py.File(buffer, "w") as f:
        _write(f, solution)
        digests = {name: _digest(value) for name, value in _items(f).items() if name not in RECOMPUTED}
        f.create_group(INTEGRITY).attrs["sha256"] = json.dumps(digests, sort_keys=True)
    return buffer.getvalue()


def write_solution(path: Path, solution: Solution) -> Path:
    """Write ``solution`` to the HDF5 file ``path`` atomically and return the path.

    Raises
    ------
    OutputError
        The file cannot be written (no permission, a full or read-only disk); nothing is left behind.
    """
    path = Path(path)
    data = solution_image(solution)
    with _reported(path, "a writable file"), atomic_file(path) as stream:
        stream.write(data)
    return path


def integrity_problems(path: Path) -> tuple[str, ...]:
    """Check every item of a ``trajectory.h5`` that is not recomputed (`RECOMPUTED`) against its recorded SHA-256.

    Returns one line per difference, naming the item: changed, missing, or not written by trajplan.

    Raises
    ------
    InputError
        The file is not HDF5.
    """
    path = Path(path)
    try:
        with h5py.File(path, "r") as f:
            items = _items(f)
            recorded = f[INTEGRITY].attrs.get("sha256") if INTEGRITY in f else None
    except OSError as err:
        raise InputError(path, "file", "an HDF5 file written by trajplan", str(err)) from err
    try:
        digests = json.loads(_text(recorded)) if recorded is not None else None
    except ValueError:
        digests = None
    if not isinstance(digests, dict):
        return (f"/{INTEGRITY}: missing or unreadable: the file's history and settings cannot be checked",)
    problems = []
    for name in sorted(items.keys() - RECOMPUTED):
        if name not in digests:
            problems.append(f"{name}: not written by trajplan")
        elif _digest(items[name]) != digests[name]:
            problems.append(f"{name}: its SHA-256 differs from the one recorded when the file was written")
    problems += [
        f"{name}: recorded when the file was written, now missing" for name in sorted(digests.keys() - items.keys())
    ]
    return tuple(problems)


def _write(f: h5py.File, s: Solution) -> None:
    traj = s.trajectory
    f.create_dataset("t", data=traj.t).attrs["unit"] = "s"
    for kind in _TIME_SERIES:
        dataset = f.create_dataset(kind, data=getattr(traj, kind))
        dataset.attrs["unit"] = [series_unit(u, kind) for u in s.joint_units]
    f.attrs["joint_names"] = list(s.joint_names)
    f.attrs["units"] = list(s.joint_units)
    f.attrs["task_name"] = s.task_name
    f.attrs["task_toml"] = s.task_text
    f.attrs["task_path"] = s.task_path
    f.attrs["robot_path"] = s.robot_path
    f.attrs["robot_sha256"] = s.robot_sha256
    f.attrs["trajplan_version"] = __version__
    profile = f.create_group("profile")
    if isinstance(s.profile, SplineProfile):
        profile.attrs["kind"] = "spline"
        profile.create_dataset("ordinates", data=s.profile.ordinates)
        profile.attrs["spline"] = "Q(xi): clamped cubic per joint, knots at xi_k = k/(n_knots-1)"
    else:
        profile.attrs["kind"] = "composite"
        profile.create_dataset("path_ordinates", data=s.profile.path_ordinates)
        profile.create_dataset("motion_ordinates", data=s.profile.motion_ordinates)
        profile.attrs["path_spline"] = "natural cubic, knots at lambda_k = k/(path_knots-1)"
        profile.attrs["motion_spline"] = "clamped cubic, knots at xi_k = k/(motion_knots-1)"
    # q̇ = 0 at both ends, and q̈ = 0 too for "acceleration" (`trajplan.profile.rest_spline`)
    profile.attrs["ends"] = s.profile.ends
    profile.create_dataset("xi", data=s.xi)
    limits = f.create_group("limits")
    for name in _LIMIT_NAMES:
        limits.create_dataset(name, data=getattr(s.limits, name))
    solution = f.create_group("solution")
    solution.attrs.update(
        {
            "T": s.T,
            "J": s.J,
            "alpha": s.alpha,
            "beta": s.beta,
            "interval": np.array(s.interval),
            "binding": s.binding,
        }
    )
    usage = solution.create_group("usage")
    for kind in LIMIT_KINDS:
        usage.create_dataset(kind, data=getattr(s.usage, kind))
    optimizer = f.create_group("optimizer")
    optimizer.attrs.update(dataclasses.asdict(s.settings))
    optimizer.attrs.update({name: getattr(s.history, name) for name in _HISTORY_ATTRS})
    optimizer.create_dataset("best", data=s.history.best)
    optimizer.create_dataset("mean", data=s.history.mean)
    optimizer.create_dataset("feasible", data=s.history.feasible)
    stages = optimizer.create_group("stages")  # one row per refinement stage, in order
    for name in _STAGE_FIELDS:
        column = [getattr(stage, name) for stage in s.history.stages]
        stages.create_dataset(name, data=np.array(column, dtype=h5py.string_dtype() if name == "status" else None))
    if s.reference is not None:
        ref = s.reference
        f.create_group("reference").attrs.update(
            {k: v for k, v in (("source", ref.source), ("T", ref.T), ("J", ref.J)) if v is not None}
        )
    if s.problem is not None and s.problem.via is not None:
        via = f.create_group("via")
        via.create_dataset("q", data=s.problem.via.q)
        via.create_dataset("tolerance", data=s.problem.via.tolerance)
        via.create_dataset("xi", data=s.via_xi)
        via.create_dataset("t", data=s.via_times).attrs["unit"] = "s"
    if s.clearance is not None:
        closest, margin = s.clearance, s.problem.scene.margin if s.problem is not None else math.nan
        f.create_group("clearance").attrs.update(
            {
                "distance": closest.distance,
                "margin": margin,
                "link": closest.link,
                "obstacle": closest.obstacle,
                "sample": closest.sample,
                "t": float(s.trajectory.t[closest.sample]),
            }
        )


def read_solution(path: Path) -> Solution:
    """Read a ``trajectory.h5`` written by :func:`write_solution`.

    Raises
    ------
    InputError
        The file is missing, not HDF5, or lacks a part of the layout (the field names it).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "file", "an existing trajectory.h5")
    try:
        with h5py.File(path, "r") as f:
            solution = _read(f)
    except OSError as err:
        raise InputError(path, "file", "an HDF5 file written by trajplan", str(err)) from err
    except KeyError as err:
        raise InputError(path, str(err.args[0]) if err.args else "layout", "the trajplan HDF5 layout") from err
    except (ValueError, TypeError) as err:  # an item of the wrong type or shape, e.g. a text where T was
        raise InputError(path, "layout", "the trajplan HDF5 layout", str(err)[:80]) from err
    _check_series(path, solution)
    return solution


def _check_series(path: Path, solution: Solution) -> None:
    """Refuse time series that do not share one time axis and one column per joint (a plot would not draw them)."""
    trajectory, n_dof = solution.trajectory, len(solution.joint_names)
    n_t = trajectory.t.shape[0] if trajectory.t.ndim == 1 else -1
    if n_t < 2:
        raise InputError(path, "/t", "a time axis of at least 2 samples", f"shape {trajectory.t.shape}")
    for name in _TIME_SERIES:
        shape = getattr(trajectory, name).shape
        if shape != (n_t, n_dof):
            raise InputError(
                path,
                f"/{name}",
                f"shape ({n_t}, {n_dof}): one row per time of /t, one column per joint",
                f"shape {shape}",
            )


def _text(value: object) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


# How a SolveSettings field is read back from its HDF5 attribute (numpy scalars and bytes to Python values),
# by its annotation (a string: the module uses postponed annotations).
_READ_AS = {"int": int, "float": float, "str": _text, "bool": bool}
_STAGE_FIELDS = tuple(field.name for field in dataclasses.fields(RefinementStage))
_STAGE_READ = {field.name: _READ_AS[field.type] for field in dataclasses.fields(RefinementStage)}


def _read_profile(profile: h5py.Group) -> Profile:
    """The profile of either kind (README, Output): the thesis's P(λ(ξ)) or the refinement's Q(ξ)."""
    kind = _text(profile.attrs.get("kind", "composite"))
    ends = _text(profile.attrs.get("ends", "velocity"))  # files of trajplan 0.1 have the thesis's profile
    if ends not in ENDS:
        raise KeyError("profile/@ends")
    if kind == "spline":
        return SplineProfile(ordinates=profile["ordinates"][()], ends=ends)
    if kind != "composite":
        raise KeyError("profile/@kind")
    return CompositeProfile(
        path_ordinates=profile["path_ordinates"][()], motion_ordinates=profile["motion_ordinates"][()], ends=ends
    )


def _read(f: h5py.File) -> Solution:
    def attr(group: h5py.Group | h5py.File, name: str) -> object:
        if name not in group.attrs:
            raise KeyError(f"{group.name.rstrip('/')}/@{name}")
        return group.attrs[name]

    def dataset(name: str) -> np.ndarray:
        if name not in f:
            raise KeyError(name)
        return f[name][()]

    def group(name: str) -> h5py.Group:
        if name not in f:
            raise KeyError(name)
        return f[name]

    optimizer = group("optimizer")
    stored = group("optimizer/stages")
    columns = {name: stored[name][()] for name in _STAGE_FIELDS}
    stages = tuple(
        RefinementStage(**{name: _STAGE_READ[name](columns[name][row]) for name in _STAGE_FIELDS})
        for row in range(len(columns["knots"]))
    )
    history = History(
        best=dataset("optimizer/best"),
        mean=dataset("optimizer/mean"),
        feasible=dataset("optimizer/feasible"),
        stages=stages,
        **{name: read(attr(optimizer, name)) for name, read in _HISTORY_ATTRS.items()},
    )
    settings = SolveSettings(
        **{field.name: _READ_AS[field.type](attr(optimizer, field.name)) for field in dataclasses.fields(SolveSettings)}
    )
    solution = group("solution")
    reference = None
    if "reference" in f:
        stored = f["reference"].attrs
        reference = Reference(
            source=_text(attr(f["reference"], "source")),
            T=float(stored["T"]) if "T" in stored else None,
            J=float(stored["J"]) if "J" in stored else None,
        )
    return Solution(
        task_name=_text(attr(f, "task_name")),
        task_text=_text(attr(f, "task_toml")),
        task_path=_text(attr(f, "task_path")),
        robot_path=_text(attr(f, "robot_path")),
        robot_sha256=_text(attr(f, "robot_sha256")),
        joint_names=tuple(_text(n) for n in attr(f, "joint_names")),
        joint_units=tuple(_text(u) for u in attr(f, "units")),
        trajectory=Trajectory(t=dataset("t"), **{k: dataset(k) for k in _TIME_SERIES}),
        limits=JointLimits(**{k: dataset(f"limits/{k}") for k in _LIMIT_NAMES}),
        profile=_read_profile(group("profile")),
        xi=dataset("profile/xi"),
        T=float(attr(solution, "T")),
        J=float(attr(solution, "J")),
        alpha=float(attr(solution, "alpha")),
        beta=float(attr(solution, "beta")),
        interval=tuple(float(x) for x in attr(solution, "interval")),
        binding=_text(attr(solution, "binding")),
        usage=LimitUsage(**{k: dataset(f"solution/usage/{k}") for k in LIMIT_KINDS}),
        history=history,
        settings=settings,
        reference=reference,
        via_xi=dataset("via/xi") if "via" in f else np.zeros(0),
        clearance=_read_clearance(f),
    )


def _read_clearance(f: h5py.File) -> ClosestApproach | None:
    if "clearance" not in f:
        return None
    stored = f["clearance"].attrs
    missing = [name for name in ("distance", "link", "obstacle", "sample") if name not in stored]
    if missing:
        raise KeyError(f"/clearance/@{missing[0]}")  # read_solution names it
    return ClosestApproach(
        distance=float(stored["distance"]),
        link=_text(stored["link"]),
        obstacle=_text(stored["obstacle"]),
        sample=int(stored["sample"]),
    )
