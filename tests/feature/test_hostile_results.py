"""A hostile trajectory.h5 (issue 23, items 5 and 6): read through one guarded reader, it reads no other file, never
hangs, allocates nothing it was only told about, and every refusal is one line naming the file and the item.

Each hostile file is the small task's real result rewritten with h5py: its layout is inspected before any data is
read, so `verify` (which reads everything), `export` and `plot` (with --no-check: the reader itself must refuse) all
give the same line, exit 1, and write nothing.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest
from data import quick_result, unblock_later
from typer.testing import CliRunner

from trajplan.cli.app import app

runner = CliRunner()


@pytest.fixture(scope="module")
def stored(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The small task's result (search alone: a composite profile of 5 knots, 301 samples of 2 joints)."""
    return quick_result(tmp_path_factory.mktemp("result")) / "trajectory.h5"


def _other_file(folder: Path) -> Path:
    other = folder / "other.h5"
    with h5py.File(other, "w") as g:
        g["x"] = np.ones((5, 2))
    return other


def _external_raw(f: h5py.File, folder: Path) -> None:
    del f["profile/path_ordinates"]
    f.create_dataset("profile/path_ordinates", shape=(5, 2), dtype="f8", external=[("/etc/passwd", 0, 80)])


def _external_fifo(f: h5py.File, folder: Path) -> None:
    os.mkfifo(folder / "fifo")
    del f["t"]
    f.create_dataset("t", shape=(301,), dtype="f8", external=[(str(folder / "fifo"), 0, 301 * 8)])


def _external_link(f: h5py.File, folder: Path) -> None:
    del f["profile/path_ordinates"]
    f["profile/path_ordinates"] = h5py.ExternalLink(str(_other_file(folder)), "x")


def _virtual(f: h5py.File, folder: Path) -> None:
    layout = h5py.VirtualLayout(shape=(5, 2), dtype="f8")
    layout[:] = h5py.VirtualSource(str(_other_file(folder)), "x", shape=(5, 2))
    del f["profile/path_ordinates"]
    f.create_virtual_dataset("profile/path_ordinates", layout)


def _bomb(f: h5py.File, folder: Path) -> None:
    del f["t"]  # 3·10⁹ doubles (24 GB) declared, a few kB stored: chunks never written read as their fill value
    f.create_dataset("t", shape=(3_000_000_000,), dtype="f8", chunks=(1_000_000,), compression="gzip")


def _soft_link_loop(f: h5py.File, folder: Path) -> None:
    del f["t"]
    f["t"] = h5py.SoftLink("/t")


def _strings(f: h5py.File, folder: Path) -> None:
    del f["profile/path_ordinates"]
    f["profile/path_ordinates"] = np.array([["a", "b"]] * 5, dtype=h5py.string_dtype())


def _nan(f: h5py.File, folder: Path) -> None:
    f["profile/path_ordinates"][0, 0] = np.nan


def _million_knots(f: h5py.File, folder: Path) -> None:
    del f["profile/path_ordinates"]
    f["profile/path_ordinates"] = np.zeros((10**6, 2))


def _samples(f: h5py.File, folder: Path) -> None:
    f["optimizer"].attrs["samples"] = 999_999


HOSTILE: dict[str, tuple[Callable[[h5py.File, Path], None], str]] = {
    "external raw storage": (
        _external_raw,
        "/profile/path_ordinates: expected data stored in this file, got external raw storage",
    ),
    "a dataset stored in a FIFO": (_external_fifo, "/t: expected data stored in this file, got external raw storage"),
    "an external link": (
        _external_link,
        "/profile/path_ordinates: expected a dataset or group stored in this file, got an external link (to another "
        "file)",
    ),
    "a virtual dataset": (
        _virtual,
        "/profile/path_ordinates: expected data stored in this file, got a virtual dataset (other files)",
    ),
    "a 3e9-element dataset": (
        _bomb,
        "/t: expected at most {size} bytes: no more than the whole file holds, got shape (3000000000,) of float64, "
        "24000000000 bytes",
    ),
    "a soft-link loop": (_soft_link_loop, "/t: expected a dataset or group stored in this file, got a soft link"),
    "strings as ordinates": (
        _strings,
        "/profile/path_ordinates: expected finite floats, 2 axes (the trajplan HDF5 layout), got text of shape (5, 2)",
    ),
    "NaN in ordinates": (_nan, "/profile/path_ordinates: expected finite numbers, got NaN or inf"),
    "10^6 knots": (  # at most 64 via points, 64 knots a segment: 65 × 63 + 1
        _million_knots,
        "/profile/path_ordinates: expected at most 4096 along its first axis, got shape (1000000, 2)",
    ),
    "@samples = 999999": (_samples, "/optimizer/@samples: expected an integer from 0 to 100001, got 999999"),
}


@pytest.mark.parametrize("command", ["verify", "export", "plot"])
@pytest.mark.parametrize("name", list(HOSTILE))
def test_a_hostile_result_is_one_line_naming_the_item(stored: Path, tmp_path: Path, name: str, command: str) -> None:
    build, message = HOSTILE[name]
    path = tmp_path / "trajectory.h5"
    shutil.copyfile(stored, path)
    with h5py.File(path, "r+") as f:
        build(f, tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    args = {
        "verify": ["verify", str(path)],
        "export": ["export", str(path), "--format", "csv", "--rate", "100", "--no-check"],
        "plot": ["plot", str(path), "--no-check"],
    }[command]
    timer = unblock_later(tmp_path / "fifo")
    try:
        done = runner.invoke(app, args)
    finally:
        timer.cancel()
    assert done.exit_code == 1, done.output
    assert done.stderr == f"error: {path}: {message.format(size=path.stat().st_size)}\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


def test_a_result_that_is_a_named_pipe_is_refused_without_waiting(tmp_path: Path) -> None:
    fifo = tmp_path / "trajectory.h5"
    os.mkfifo(fifo)
    timer = unblock_later(fifo)
    try:
        done = runner.invoke(app, ["verify", str(fifo)])
    finally:
        timer.cancel()
    assert done.exit_code == 1
    assert done.stderr == f"error: {fifo}: file: expected a trajectory.h5 that is a regular file, got a named pipe\n"


@pytest.mark.parametrize("seed", [57, *range(7)])
def test_flipped_metadata_bytes_are_one_line_never_a_traceback(stored: Path, tmp_path: Path, seed: int) -> None:
    # 64 bytes flipped within one 2 kB window of metadata (the superblock and the root group's header at 0, the
    # object headers after it); before the guarded reader, seed 57 gave a RuntimeError traceback
    # ("Unable to synchronously check link existence (bad local heap signature)").
    rng = np.random.default_rng(seed)
    data = bytearray(stored.read_bytes())
    start = int(rng.choice([0, 2048, 4096, 8192, len(data) - 2048]))
    for k in rng.choice(2048, size=64, replace=False):
        data[start + k] ^= int(rng.integers(1, 256))
    path = tmp_path / "trajectory.h5"
    path.write_bytes(bytes(data))
    done = runner.invoke(app, ["verify", str(path)])
    assert done.exception is None or isinstance(done.exception, SystemExit), repr(done.exception)
    if done.exit_code != 0:
        assert done.exit_code == 1 and done.stderr.startswith(f"error: {path}: ")
