"""`Solution` ↔ HDF5 (``trajectory.h5``), and the one atomic writer of files and result folders.

Every file trajplan writes goes through `atomic_file` and every result folder through `atomic_folder`: the content
is staged under a fresh, unpredictable hidden name in the destination's own folder (``tempfile``), flushed to disk,
then renamed into place, so that a file or folder under its final name is always complete. A result folder
(`write_result`) holds ``trajectory.h5``, the plots, and any extra files (a batch's ``result.json``) written last.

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
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import tempfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

import h5py
import numpy as np

from trajplan import __version__
from trajplan.admissible import LIMIT_KINDS, JointLimits, LimitUsage
from trajplan.errors import InputError
from trajplan.plotting import DEFAULT_DPI, figures, save_figure
from trajplan.profile import CompositeProfile, Profile, SplineProfile
from trajplan.solution import History, RefinementStage, Solution, SolveSettings, Trajectory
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


def _units(joint_unit: str, kind: str) -> str:
    """The SI unit of a time series of a joint measured in ``joint_unit`` (rad or m)."""
    force = "N·m" if joint_unit == "rad" else "N"
    return {
        "q": joint_unit,
        "qd": f"{joint_unit}/s",
        "qdd": f"{joint_unit}/s²",
        "qddd": f"{joint_unit}/s³",
        "tau": force,
    }[kind]


# ------------------------------------------------------------------------------------------------ atomic writing


def _permissions(mode: int) -> int:
    """``mode`` less the process's umask: what a plain open() or mkdir() would have given (tempfile gives 0o600)."""
    umask = os.umask(0o022)
    os.umask(umask)
    return mode & ~umask


def _fsync(path: Path) -> None:
    """Flush a file or a folder's entries to disk (a rename is durable only once both are)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def atomic_file(path: Path) -> Iterator[Path]:
    """Yield a fresh temporary path beside ``path``; when the block succeeds, flush it and rename it to ``path``.

    The temporary file (``.<name>.<random>.partial``, created empty and private by `tempfile.mkstemp`) is removed
    if the block fails, so ``path`` either keeps its old content or holds the complete new one. A symlink at
    ``path`` is replaced, never followed.
    """
    path = Path(path)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
    os.close(fd)
    temporary = Path(name)
    try:
        yield temporary
        os.chmod(temporary, _permissions(0o666))
        _fsync(temporary)
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


def write_text(path: Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; return the path."""
    with atomic_file(path) as temporary:
        temporary.write_text(text, encoding="utf-8")
    return Path(path)


@contextmanager
def atomic_folder(folder: Path) -> Iterator[Path]:
    """Yield a fresh private folder beside ``folder``; when the block succeeds, swap it into place as ``folder``.

    The staging folder (``.<name>.<random>.partial``, from `tempfile.mkdtemp`) is removed if the block fails. An
    existing ``folder`` is first renamed aside (``.<name>.<random>.old``) and removed after the swap: a crash in
    between leaves it under a hidden name, never a half folder under the result's name. The parent is created.
    """
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".partial", dir=folder.parent))
    try:
        yield staging
        for child in staging.rglob("*"):
            if child.is_file() and not child.is_symlink():
                _fsync(child)
        os.chmod(staging, _permissions(0o777))
        _fsync(staging)
        old = None
        if folder.exists() or folder.is_symlink():
            # A rename replaces only an empty folder, so move the old one aside onto an empty placeholder.
            old = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".old", dir=folder.parent))
            os.replace(folder, old)
        os.replace(staging, folder)
        _fsync(folder.parent)
        if old is not None:
            if old.is_symlink() or not old.is_dir():
                old.unlink()
            else:
                shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(staging, ignore_errors=True)  # only left when the block failed


def check_result_folder(folder: Path) -> None:
    """Check that ``folder`` can take a result: absent, empty, or an earlier result (it holds ``trajectory.h5``).

    A result folder is replaced as a whole, so a folder with other content is refused rather than emptied.

    Raises
    ------
    InputError
        ``folder`` is a file, or a folder holding something other than an earlier result.
    """
    folder = Path(folder)
    if folder.is_symlink() or (folder.exists() and not folder.is_dir()):
        raise InputError(folder, "output", "a folder for the result", "a file")
    if folder.is_dir() and any(folder.iterdir()) and not (folder / RESULT_H5).is_file():
        raise InputError(
            folder, "output", "a new or empty folder, or an earlier result folder (with trajectory.h5)", "other files"
        )


def write_result(
    folder: Path,
    solution: Solution,
    plot_format: PlotFormat | None = "png",
    extra_files: Mapping[str, str] | None = None,
    dpi: int = DEFAULT_DPI,
) -> Path:
    """Write a result folder atomically: ``trajectory.h5``, the plots, then ``extra_files``; return the folder.

    Parameters
    ----------
    folder : Path
        The result folder; an earlier one there is replaced as a whole (see `atomic_folder`).
    solution : Solution
    plot_format : "png", "svg", "pdf" or None
        Format of the figures (`write_plots`); None draws none.
    extra_files : mapping of file name to text, optional
        Written last, e.g. a batch's ``result.json``: a folder that holds them is complete.
    dpi : int
        Resolution of PNG figures, px per inch.

    Raises
    ------
    InputError
        ``folder`` holds something other than an earlier result (`check_result_folder`).
    """
    check_result_folder(folder)
    with atomic_folder(folder) as staging:
        write_solution(staging / RESULT_H5, solution)
        if plot_format is not None:
            write_plots(staging, solution, plot_format, dpi)
        for name, text in (extra_files or {}).items():
            (staging / name).write_text(text, encoding="utf-8")
    return Path(folder)


def write_plots(directory: Path, solution: Solution, fmt: PlotFormat = "png", dpi: int = DEFAULT_DPI) -> list[Path]:
    """Write every figure of ``solution`` into the existing ``directory`` as ``<stem>.<fmt>``, each atomically
    (PNGs at ``dpi`` px per inch)."""
    written = []
    for stem, fig in figures(solution).items():
        path = Path(directory) / f"{stem}.{fmt}"
        with atomic_file(path) as temporary:
            save_figure(fig, temporary, fmt, dpi)
        written.append(path)
    return written


# ----------------------------------------------------------------------------------------------------------- HDF5


def write_solution(path: Path, solution: Solution) -> Path:
    """Write ``solution`` to the HDF5 file ``path`` atomically and return the path."""
    path = Path(path)
    with atomic_file(path) as temporary, h5py.File(temporary, "w") as f:
        _write(f, solution)
    return path


def _write(f: h5py.File, s: Solution) -> None:
    traj = s.trajectory
    f.create_dataset("t", data=traj.t).attrs["unit"] = "s"
    for kind in _TIME_SERIES:
        dataset = f.create_dataset(kind, data=getattr(traj, kind))
        dataset.attrs["unit"] = [_units(u, kind) for u in s.joint_units]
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
            return _read(f)
    except OSError as err:
        raise InputError(path, "file", "an HDF5 file written by trajplan", str(err)) from err
    except KeyError as err:
        raise InputError(path, str(err.args[0]) if err.args else "layout", "the trajplan HDF5 layout") from err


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
    if kind == "spline":
        return SplineProfile(ordinates=profile["ordinates"][()])
    if kind != "composite":
        raise KeyError("profile/@kind")
    return CompositeProfile(
        path_ordinates=profile["path_ordinates"][()], motion_ordinates=profile["motion_ordinates"][()]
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
    )
