"""A user's input file opened and read: a regular file only, never blocking, never beyond a bound; each refusal one
line naming the file (URDFs, tasks, limits files and results all come through here)."""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path
from typing import BinaryIO

from trajplan.errors import InputError, Verbatim

# bytes (10 MB): the largest input trajplan reads whole (a URDF) is ~0.2 MB published; a bigger file is a mistake, and
# a 6 GB task file or /proc/self/pagemap must be one error line, not a MemoryError or a read that never ends.
MAX_INPUT_BYTES = 10_000_000


# Opened for reading without blocking: a FIFO opens at once (and is then refused) instead of waiting for a writer.
_OPEN_READ = os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC


def file_kind(mode: int) -> str:
    """What a file that is not a regular one is, for the message."""
    kinds = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a named pipe"), (stat.S_ISSOCK, "a socket"))
    kinds += ((stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"))
    return next((name for test, name in kinds if test(mode)), "a special file")


def os_reason(err: OSError) -> str:
    """``Permission denied (EACCES)``: the operating system's reason and its code."""
    name = errno.errorcode.get(err.errno, "") if err.errno else ""
    return f"{err.strerror or err}" + (f" ({name})" if name else "")


def open_regular(path: Path | str, what: str, error: type[InputError] = InputError) -> BinaryIO:
    """Open ``path`` for reading, refusing anything but an existing regular file readable by this process.

    The check is made on the open descriptor (`os.fstat`), so the file read is the file checked, and a named pipe
    is opened without waiting for a writer. ``what`` names the file in the message ("URDF file").

    Raises
    ------
    InputError (or ``error``, a subclass)
        ``<path>: file: expected an existing <what>, got No such file or directory (ENOENT)``; not permitted
        (EACCES), a folder, a named pipe, a socket or a device.
    """
    try:
        fd = os.open(path, _OPEN_READ)
    except OSError as err:
        expected = f"an existing {what}" if err.errno == errno.ENOENT else f"a readable {what}"
        raise error(path, "file", expected, Verbatim(os_reason(err))) from err
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise error(path, "file", f"a {what} that is a regular file", Verbatim(file_kind(mode)))
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_bounded(
    path: Path | str, what: str, error: type[InputError] = InputError, limit: int = MAX_INPUT_BYTES
) -> bytes:
    """The bytes of the regular file ``path`` (`open_regular`), refusing more than ``limit`` of them.

    A file's size is read from the descriptor first (a sparse 6 GB file is refused without reading it), and the read
    itself stops after ``limit + 1`` bytes: /proc files say they are empty and a file may grow meanwhile.

    Raises
    ------
    InputError (or ``error``)
        As `open_regular`; ``<path>: file: expected <what> of at most <limit> bytes, got <size> bytes``; a read that
        fails (EIO, EISDIR on some file systems).
    """
    too_big = f"a {what} of at most {limit} bytes"
    with open_regular(path, what, error) as stream:
        size = os.fstat(stream.fileno()).st_size
        if size > limit:
            raise error(path, "file", too_big, Verbatim(f"{size} bytes"))
        try:
            data = stream.read(limit + 1)
        except OSError as err:
            raise error(path, "file", f"a readable {what}", Verbatim(os_reason(err))) from err
    if len(data) > limit:
        raise error(path, "file", too_big, Verbatim(f"more than {limit} bytes"))
    return data
