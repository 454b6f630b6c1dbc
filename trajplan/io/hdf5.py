"""`trajectory.h5`: its layout written and read back, and the SHA-256 of every item (`/integrity`)."""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import h5py
import numpy as np

from trajplan.errors import InputError
from trajplan.io.atomic import atomic_file, reported_as_output_error
from trajplan.io.toml_task import task_document
from trajplan.method.admissible import JointLimits, LimitUsage
from trajplan.method.profile import CompositeProfile, Profile, SplineProfile
from trajplan.plan.solution import History, RefinementStage, Solution, SolveSettings, Trajectory, series_unit
from trajplan.problem.bind import Problem
from trajplan.problem.spec import Reference
from trajplan.robot.collision import ClosestApproach
from trajplan.terms import ENDS, LIMIT_KINDS, VERSION

if TYPE_CHECKING:
    pass

# (stored task document or None, its TOML text, its path) -> the problem it binds to
Bind = Callable[[dict | None, str, str, dict[str, bytes]], Problem]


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
    with reported_as_output_error(path, "a writable file"), atomic_file(path) as stream:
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
    # The task as solved, which may differ from the file's text (overrides, a task changed in code): what a
    # reader binds again (`trajplan.io.result.read_solution`); the text stays as provenance.
    document = task_document(s.problem.task) | {"robot": s.robot_path}  # a batch solves with a scratch copy
    f.attrs["task_document"] = json.dumps(document, sort_keys=True)
    f.attrs["task_path"] = s.task_path
    f.attrs["robot_path"] = s.robot_path
    f.attrs["robot_sha256"] = s.robot_sha256
    f.attrs["trajplan_version"] = VERSION
    # The files the task was solved from, as read (a few kB each): the result travels without them (README, Output).
    stored = f.create_group("files")
    if s.problem is not None and s.problem.robot.urdf_bytes:
        stored.create_dataset("robot", data=np.frombuffer(s.problem.robot.urdf_bytes, dtype=np.uint8))
    limits_file = s.problem.task.limits_file if s.problem is not None else None
    if limits_file is not None and limits_file.data:
        stored.create_dataset("limits", data=np.frombuffer(limits_file.data, dtype=np.uint8))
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


def read_stored(path: Path, bind: Bind) -> Solution:
    """Read a ``trajectory.h5`` written by :func:`write_solution`; ``bind`` turns its stored task into the problem.

    ``bind(document, text, task_path, files)`` gets the stored task document (None in files older than 0.3), its TOML
    text and path; `trajplan.io.result.read_solution` binds them to the robot once.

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
            solution = _read(f, bind)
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


def _read(f: h5py.File, bind: Bind) -> Solution:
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
    text, task_path = _text(attr(f, "task_toml")), _text(attr(f, "task_path"))
    files = {name: bytes(f["files"][name][()].tobytes()) for name in f["files"]} if "files" in f else {}
    try:
        document = json.loads(_text(f.attrs["task_document"])) if "task_document" in f.attrs else None
    except json.JSONDecodeError as err:
        raise KeyError("/@task_document") from err
    return Solution(
        problem=bind(document, text, task_path, files),
        task_name=_text(attr(f, "task_name")),
        task_text=text,
        task_path=task_path,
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
