"""The one atomic writer: new files by exclusive create and fsync, whole folders staged privately and swapped into
place by rename."""

from __future__ import annotations

import ctypes
import errno
import functools
import os
import shutil
import stat
import sys
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

from trajplan.errors import OutputError
from trajplan.files import file_kind, os_reason

_RENAME_NOREPLACE, _RENAME_EXCHANGE = 1, 2  # renameat2(2) flags, from <linux/fs.h>


_AT_FDCWD = -100  # renameat2(2): paths relative to the working directory


_SWAP_ATTEMPTS = 100  # renames tried against concurrent writers of the same folder before giving up


# A file of a staging folder is always new: never opened through a symlink or over an existing file.
_OPEN_NEW = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC


class _RenameUnsupportedError(Exception):
    """renameat2(2) is missing (not Linux, glibc < 2.28) or the file system refuses its flags (e.g. NFS)."""


@contextmanager
def reported_as_output_error(path: Path, expected: str) -> Iterator[None]:
    """Turn an operating-system error (full or read-only disk, no permission, a file in the way) into the error line."""
    try:
        yield
    except OSError as err:
        raise OutputError(path, expected, os_reason(err)) from err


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


def write_new(path: Path, data: bytes) -> None:
    """Create ``path`` (it must not exist; a symlink there is refused, not followed) holding ``data``."""
    fd = os.open(path, _OPEN_NEW, 0o666)
    try:
        view = memoryview(data)
        while view:  # os.write may write less than asked
            view = view[os.write(fd, view) :]
    finally:
        os.close(fd)


_PSEUDO_FILE_SYSTEMS = ("/proc", "/sys")  # their "regular files" are the kernel's: replacing one is never a result


def check_destination(path: Path) -> None:
    """Refuse to write ``path`` unless it is a new name or a regular file (a symlink there is replaced, unfollowed).

    A rename onto a device, a named pipe or a socket would replace it with a regular file (``--output /dev/null``
    as root swaps /dev/null for a file); a /proc or /sys entry looks regular but is the kernel's. A symlink is
    judged by what it points at, so ``/dev/stdout`` is refused too.

    Raises
    ------
    OutputError
        Naming the path and what it is.
    """
    with reported_as_output_error(path, "a regular file or a new name"):
        try:
            status = os.lstat(path)
            if stat.S_ISLNK(status.st_mode):
                status = os.stat(path)
        except FileNotFoundError:  # a new name, or a dangling symlink: replaced
            return
        pseudo = {os.stat(root).st_dev for root in _PSEUDO_FILE_SYSTEMS if os.path.isdir(root)}
        if not stat.S_ISREG(status.st_mode):
            raise OutputError(path, "a regular file or a new name", file_kind(status.st_mode))
        if status.st_dev in pseudo:
            raise OutputError(path, "a regular file or a new name", "a file of the kernel's (/proc, /sys)")


@contextmanager
def atomic_file(path: Path) -> Iterator[BinaryIO]:
    """Yield a binary stream to a fresh temporary file beside ``path``; when the block succeeds, flush it and rename
    it to ``path``.

    The temporary file (``.<name>.<random>.partial``, created exclusively and private by `tempfile.mkstemp`, and
    written through its descriptor, never reopened by name) is removed if the block fails, so ``path`` either
    keeps its old content or holds the complete new one. A symlink at ``path`` is replaced, never followed; a
    device, a named pipe, a socket or a kernel file there is refused (`check_destination`).
    """
    path = Path(path)
    check_destination(path)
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
    with reported_as_output_error(path, "a writable file"), atomic_file(path) as stream:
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
    folder = Path(os.path.abspath(folder))  # "." cannot be renamed (EBUSY): the folder is swapped by its own name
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
