"""`trajectory.h5`: its layout written and read back, and the SHA-256 of every item (`/integrity`)."""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
import os
from collections.abc import Callable, Mapping
from pathlib import Path

import h5py
import numpy as np

from trajplan.errors import InputError, Verbatim, escaped, shorten
from trajplan.files import MAX_INPUT_BYTES, open_regular
from trajplan.io.atomic import atomic_file, reported_as_output_error
from trajplan.io.moveit import LIMITS_FILE_MAX_BYTES
from trajplan.io.toml_task import (
    MAX_GENERATIONS,
    MAX_KNOTS,
    MAX_POPULATION,
    MAX_REFINE_KNOTS,
    MAX_SAMPLES,
    MAX_VIA_POINTS,
    task_document,
)
from trajplan.method.admissible import JointLimits, LimitUsage
from trajplan.method.profile import CompositeProfile, Profile, SplineProfile
from trajplan.plan.evaluate import dense_samples
from trajplan.plan.refine import SWITCH_PIECES
from trajplan.plan.solution import History, RefinementStage, Solution, SolveSettings, Trajectory, series_unit
from trajplan.problem.bind import Problem
from trajplan.problem.spec import Reference
from trajplan.robot.collision import ClosestApproach
from trajplan.robot.meshes import fits_to_json
from trajplan.robot.urdf import MAX_URDF_BYTES
from trajplan.terms import ENDS, LIMIT_KINDS, VERSION

# (stored task document or None, its TOML text, its path) -> the problem it binds to
Bind = Callable[[dict | None, str, str, dict[str, bytes]], Problem]


_TIME_SERIES = ("q", "qd", "qdd", "qddd", "tau")


_LIMIT_NAMES = tuple(f.name for f in dataclasses.fields(JointLimits))


_CLEARANCES = ("clearance", "self_clearance")  # the closest approaches stored: to the obstacles, between own bodies


# History figures stored as attributes of /optimizer, beside the settings, with how each is read back
_HISTORY_ATTRS = {
    "evaluations": int,
    "generations": int,
    "wall_time": float,
    "search_T": float,
    "search_J": float,
    "search_time": float,
}
# Added in 0.3 (the ways around the obstacles): files written before lack them, and read them as none.
_OPTIONAL_HISTORY_ATTRS = {"routes": (int, 0), "route_time": (float, 0.0), "basins": (int, 0)}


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
        *(f"/{group}/@{name}" for group in _CLEARANCES for name in ("distance", "link", "obstacle", "sample")),
    }
)


# The layout's items, checked before their data is read: (kind, number of axes). "finite": floats that must all be
# finite; "number": floats or integers (a limit may be inf); "int"; "flag": a bool; "text": strings; "bytes": uint8.
# An item not listed (one trajplan never writes) is read within the same size bound, and `integrity_problems` names it.
_SETTING_KIND = {"int": "int", "float": "number", "str": "text", "bool": "flag"}


_LAYOUT: dict[str, tuple[str, int]] = {
    "/t": ("finite", 1),
    "/t/@unit": ("text", 0),
    **{f"/{kind}": ("finite", 2) for kind in _TIME_SERIES},
    **{f"/{kind}/@unit": ("text", 1) for kind in _TIME_SERIES},
    **{f"/@{name}": ("text", 1) for name in ("joint_names", "units")},
    **{
        f"/@{name}": ("text", 0)
        for name in (
            "task_name",
            "task_toml",
            "task_document",
            "task_path",
            "robot_path",
            "robot_sha256",
            "trajplan_version",
        )
    },
    "/files/robot": ("bytes", 1),
    "/files/limits": ("bytes", 1),
    "/files/scene": ("bytes", 1),
    "/files/request": ("bytes", 1),
    "/files/srdf": ("bytes", 1),
    "/files/mesh_spheres": ("bytes", 1),
    "/profile/ordinates": ("finite", 2),
    "/profile/path_ordinates": ("finite", 2),
    "/profile/motion_ordinates": ("finite", 1),
    "/profile/xi": ("finite", 1),
    **{f"/profile/@{name}": ("text", 0) for name in ("kind", "ends", "spline", "path_spline", "motion_spline")},
    **{f"/limits/{name}": ("number", 1) for name in _LIMIT_NAMES},
    **{f"/solution/@{name}": ("number", 0) for name in ("T", "J", "alpha", "beta")},
    "/solution/@interval": ("number", 1),
    "/solution/@binding": ("text", 0),
    **{f"/solution/usage/{kind}": ("number", 1) for kind in LIMIT_KINDS},
    **{f"/optimizer/@{field.name}": (_SETTING_KIND[field.type], 0) for field in dataclasses.fields(SolveSettings)},
    **{f"/optimizer/@{name}": ("int" if read is int else "number", 0) for name, read in _HISTORY_ATTRS.items()},
    **{
        f"/optimizer/@{name}": ("int" if read is int else "number", 0)
        for name, (read, _) in _OPTIONAL_HISTORY_ATTRS.items()
    },
    **{f"/optimizer/{name}": ("number", 1) for name in ("best", "mean", "feasible")},
    **{f"/optimizer/stages/{field.name}": ("number", 1) for field in dataclasses.fields(RefinementStage)},
    "/optimizer/stages/status": ("text", 1),
    "/reference/@source": ("text", 0),
    "/reference/@T": ("number", 0),
    "/reference/@J": ("number", 0),
    "/via/q": ("finite", 2),
    "/via/tolerance": ("finite", 2),
    "/via/xi": ("finite", 1),
    "/via/t": ("finite", 1),
    "/via/t/@unit": ("text", 0),
    **{f"/{group}/@{name}": ("number", 0) for group in _CLEARANCES for name in ("distance", "margin", "t")},
    **{f"/{group}/@{name}": ("text", 0) for group in _CLEARANCES for name in ("link", "obstacle")},
    **{f"/{group}/@sample": ("int", 0) for group in _CLEARANCES},
    "/self_clearance/@pairs": ("int", 0),
    f"/{INTEGRITY}/@sha256": ("text", 0),
}


_KINDS = {"finite": "f", "number": "fiu", "int": "iu", "flag": "b", "text": "OSU", "bytes": "u"}


_KIND_WORDS = {"finite": "finite floats", "number": "numbers", "int": "an integer", "flag": "a bool", "text": "text"}


_MAX_DENSE = dense_samples(MAX_SAMPLES)  # samples of a stored series: the dense re-check of the largest search grid


# The longest first axis of an item (knots, samples, bytes): a stored 10^6-knot profile is refused, not evaluated.
_MOST = {
    "/t": _MAX_DENSE,
    **{f"/{kind}": _MAX_DENSE for kind in _TIME_SERIES},
    "/profile/xi": _MAX_DENSE,
    # with knots inserted where the optimum switches, up to `trajplan.plan.refine.SWITCH_PIECES` times the pieces
    "/profile/ordinates": SWITCH_PIECES * (MAX_REFINE_KNOTS - 1) + 1,
    "/profile/knots": SWITCH_PIECES * (MAX_REFINE_KNOTS - 1) + 1,
    # the search's path through its via points: path_knots − 1 pieces per segment between start, via points and goal
    "/profile/path_ordinates": max(MAX_REFINE_KNOTS, (MAX_VIA_POINTS + 1) * (MAX_KNOTS - 1) + 1),
    "/profile/motion_ordinates": MAX_REFINE_KNOTS,
    "/files/robot": MAX_URDF_BYTES,
    "/files/limits": LIMITS_FILE_MAX_BYTES,
    "/files/scene": MAX_INPUT_BYTES,
    "/files/request": MAX_INPUT_BYTES,
    "/files/srdf": MAX_INPUT_BYTES,
    "/files/mesh_spheres": MAX_INPUT_BYTES,
    "/optimizer/@samples": MAX_SAMPLES,
    "/optimizer/@dense_samples": _MAX_DENSE,
    "/optimizer/@population": MAX_POPULATION,
    "/optimizer/@elitism": MAX_POPULATION,
    "/optimizer/@generations": MAX_GENERATIONS,
    "/optimizer/@stall_generations": MAX_GENERATIONS,
    "/optimizer/@path_knots": MAX_KNOTS,
    "/optimizer/@motion_knots": MAX_KNOTS,
    "/optimizer/@refine_knots": MAX_REFINE_KNOTS,
}


_MAX_OBJECTS = 256  # groups and datasets of a file (the layout has about 50)


_MAX_DEPTH = 3  # names per path: /optimizer/stages/J is the layout's deepest


_LINK_WORDS = {h5py.SoftLink: "a soft link", h5py.ExternalLink: "an external link (to another file)"}


_FILE_ERRORS = (OSError, RuntimeError, KeyError, ValueError, TypeError)  # what h5py raises on a damaged file


def _check_declared(path: Path, name: str, shape: tuple[int, ...] | None, dtype: np.dtype, size: float) -> None:
    """Refuse an item by what it declares, before a byte of its data is read: a type or a number of axes other than
    the layout's, more elements than the layout allows, or more bytes than the whole file holds (trajplan writes
    no compression, so a dataset larger than its file is declared, never stored: an HDF5 bomb)."""
    where = escaped(name)
    text = h5py.check_string_dtype(dtype) is not None or dtype.kind in "SU"
    if shape is None or not (text or dtype.kind in "fiub"):
        raise InputError(path, where, "numbers or strings (the trajplan HDF5 layout)", Verbatim(f"{dtype} {shape}"))
    n_bytes = math.prod(shape) * dtype.itemsize
    if n_bytes > size:
        got = Verbatim(f"shape {shape} of {dtype}, {n_bytes} bytes")
        raise InputError(path, where, f"at most {size:.0f} bytes: no more than the whole file holds", got)
    if name not in _LAYOUT:
        return
    kind, ndim = _LAYOUT[name]
    if len(shape) != ndim or not ((dtype.kind in _KINDS[kind] and not text) or (kind == "text" and text)):
        wanted = f"{_KIND_WORDS.get(kind, 'bytes (uint8)')}, {'a scalar' if ndim == 0 else f'{ndim} axes'}"
        got = Verbatim(f"{'text' if text else dtype} of shape {shape}")
        raise InputError(path, where, f"{wanted} (the trajplan HDF5 layout)", got)
    most = _MOST.get(name)
    if most is not None and ndim and shape[0] > most:
        raise InputError(path, where, f"at most {most} along its first axis", Verbatim(f"shape {shape}"))


def _check_value(path: Path, name: str, value: object) -> object:
    """Refuse a value the layout bounds: NaN or inf where numbers must be finite, an integer beyond its bound."""
    kind = _LAYOUT.get(name, ("", 0))[0]
    if kind == "finite" and not np.all(np.isfinite(value)):
        raise InputError(path, escaped(name), "finite numbers", Verbatim("NaN or inf"))
    if kind == "int" and name in _MOST and not 0 <= int(value) <= _MOST[name]:
        raise InputError(path, escaped(name), f"an integer from 0 to {_MOST[name]}", int(value))
    return value


def _attributes(obj: h5py.Group | h5py.Dataset, where: str, path: Path, size: float, items: dict[str, object]) -> None:
    for key in obj.attrs:
        name = f"{where}/@{key}"
        declared = h5py.h5a.open(obj.id, key.encode())
        _check_declared(path, name, declared.shape, declared.dtype, size)
        items[name] = _check_value(path, name, obj.attrs[key])


def _dataset(dataset: h5py.Dataset, name: str, path: Path, size: float) -> object:
    """A dataset's value, read only once its storage and its declared shape are known to be this file's."""
    if dataset.is_virtual:
        raise InputError(path, escaped(name), "data stored in this file", Verbatim("a virtual dataset (other files)"))
    if dataset.id.get_create_plist().get_external_count():
        raise InputError(path, escaped(name), "data stored in this file", Verbatim("external raw storage"))
    _check_declared(path, name, dataset.shape, dataset.dtype, size)
    return _check_value(path, name, dataset[()])


def _stored_items(f: h5py.File, path: Path, size: float) -> dict[str, object]:
    """Every dataset (``/a/b``) and attribute (``/a/@name``, ``/@name`` at the root) of a file: the one guarded reader.

    Links are inspected before they are followed (only hard links: no soft link, no external link), each dataset's
    storage before its data (no virtual dataset, no external raw storage: they read other files), and each item's
    type, shape and size against the layout before its value (`_check_declared`, `_check_value`); ``size`` is the
    file's, in bytes.

    Raises
    ------
    InputError
        Naming the file and the item.
    """
    items: dict[str, object] = {}
    _attributes(f, "", path, size, items)
    pending, count = [("", f)], 0
    while pending:
        prefix, group = pending.pop()
        for key in group:
            name = f"{prefix}/{key}"
            link = group.get(key, getlink=True)
            if not isinstance(link, h5py.HardLink):  # a soft link (a loop), an external one (another file)
                got = Verbatim(_LINK_WORDS.get(type(link), "a user-defined link"))
                raise InputError(path, escaped(name), "a dataset or group stored in this file", got)
            count += 1
            if count > _MAX_OBJECTS:
                raise InputError(path, "file", f"at most {_MAX_OBJECTS} groups and datasets", "more")
            obj = group[key]
            if isinstance(obj, h5py.Group):
                if name.count("/") >= _MAX_DEPTH:
                    raise InputError(path, escaped(name), f"groups nested at most {_MAX_DEPTH - 1} deep", "deeper")
                pending.append((name, obj))
            elif isinstance(obj, h5py.Dataset):
                items[name] = _dataset(obj, name, path, size)
            else:
                raise InputError(path, escaped(name), "a dataset or a group", Verbatim(type(obj).__name__))
            _attributes(obj, name, path, size, items)
    return items


def _items(f: h5py.File, path: Path = Path("trajectory.h5"), size: float = math.inf) -> dict[str, object]:
    """The items of `_stored_items` but /integrity: those its digests cover."""
    return {
        name: value for name, value in _stored_items(f, path, size).items() if not name.startswith(f"/{INTEGRITY}/")
    }


def read_items(path: Path) -> dict[str, object]:
    """Every item of the ``trajectory.h5`` at ``path``, read through `_stored_items` from the regular file opened once.

    Raises
    ------
    InputError
        The file is missing, unreadable, not a regular file, not HDF5, or holds an item the layout refuses.
    """
    path = Path(path)
    with open_regular(path, "trajectory.h5") as stream:
        size = os.fstat(stream.fileno()).st_size
        try:
            with h5py.File(stream, "r") as f:  # HDF5 reads this descriptor: the file checked is the file read
                return _stored_items(f, path, size)
        except _FILE_ERRORS as err:
            raise InputError(path, "file", "an HDF5 file written by trajplan", shorten(str(err))) from err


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
        The file is not HDF5, or holds an item the layout refuses (`read_items`).
    """
    stored = read_items(Path(path))
    recorded = stored.get(f"/{INTEGRITY}/@sha256")
    items = {name: value for name, value in stored.items() if not name.startswith(f"/{INTEGRITY}/")}
    try:
        digests = json.loads(_text(recorded)) if recorded is not None else None
    except ValueError:
        digests = None
    if not isinstance(digests, dict):
        return (f"/{INTEGRITY}: missing or unreadable: the file's history and settings cannot be checked",)
    problems = []
    for name in sorted(items.keys() - RECOMPUTED):
        if name not in digests:
            problems.append(f"{escaped(name)}: not written by trajplan")
        elif _digest(items[name]) != digests[name]:
            problems.append(f"{name}: its SHA-256 differs from the one recorded when the file was written")
    problems += [
        f"{escaped(name)}: recorded when the file was written, now missing"
        for name in sorted(digests.keys() - items.keys())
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
    task = s.problem.task if s.problem is not None else None
    for name, read in (("limits", "limits_file"), ("scene", "scene"), ("request", "request"), ("srdf", "srdf")):
        source = getattr(task, read, None)
        if source is not None and source.data:
            stored.create_dataset(name, data=np.frombuffer(source.data, dtype=np.uint8))
    if s.problem is not None and s.problem.fits:  # the meshes are not stored: their spheres are what was solved with
        stored.create_dataset("mesh_spheres", data=np.frombuffer(fits_to_json(s.problem.fits), dtype=np.uint8))
    profile = f.create_group("profile")
    if isinstance(s.profile, SplineProfile):
        profile.attrs["kind"] = "spline"
        profile.create_dataset("ordinates", data=s.profile.ordinates)
        if s.profile.knots is None:
            profile.attrs["spline"] = "Q(xi): clamped cubic per joint, knots at xi_k = k/(n_knots-1)"
        else:  # knots inserted where the optimum switches (README §Refinement)
            profile.create_dataset("knots", data=np.asarray(s.profile.knots))
            profile.attrs["spline"] = "Q(xi): clamped cubic per joint, knots at the xi of /profile/knots"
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
    optimizer.attrs.update({name: getattr(s.history, name) for name in (*_HISTORY_ATTRS, *_OPTIONAL_HISTORY_ATTRS)})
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
    margin = s.problem.task.collision.margin if s.problem is not None else math.nan
    for group in _CLEARANCES:  # /self_clearance: the robot's own closest pair, the other link as "obstacle"
        closest = getattr(s, group)
        if closest is None:
            continue
        f.create_group(group).attrs.update(
            {
                "distance": closest.distance,
                "margin": margin,
                "link": closest.link,
                "obstacle": closest.obstacle,
                "sample": closest.sample,
                "t": float(s.trajectory.t[closest.sample]),
            }
        )
        own = s.problem.self_collision if s.problem is not None else None
        if group == "self_clearance" and own is not None:
            f[group].attrs["pairs"] = own.n_pairs


def read_stored(path: Path, bind: Bind) -> Solution:
    """Read a ``trajectory.h5`` written by :func:`write_solution`; ``bind`` turns its stored task into the problem.

    ``bind(document, text, task_path, files)`` gets the stored task document (None in files older than 0.3), its TOML
    text and path; `trajplan.io.result.read_solution` binds them to the robot once.

    Raises
    ------
    InputError
        The file is missing, not HDF5, holds an item the layout refuses (`read_items`), or lacks a part of the layout
        (the field names it).
    """
    path = Path(path)
    items = read_items(path)
    try:
        solution = _read(items, bind)
    except KeyError as err:
        raise InputError(path, str(err.args[0]) if err.args else "layout", "the trajplan HDF5 layout") from err
    except (ValueError, TypeError) as err:  # an item of the wrong type or shape, e.g. a text where T was
        raise InputError(path, "layout", "the trajplan HDF5 layout", shorten(str(err))) from err
    _check_shapes(path, solution)
    return solution


def _check_shapes(path: Path, solution: Solution) -> None:
    """Refuse arrays that cannot be one result of these joints: time series that do not share one time axis and one
    column per joint (a plot would not draw them), per-joint limits and usage of another length, a profile whose
    arrays cannot be a profile of these joints (nothing could be rebuilt), a T that is no duration."""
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
    per_joint = {f"/limits/{k}": getattr(solution.limits, k) for k in _LIMIT_NAMES}
    per_joint |= {f"/solution/usage/{k}": getattr(solution.usage, k) for k in LIMIT_KINDS}
    for name, array in per_joint.items():
        if array.shape != (n_dof,):
            raise InputError(path, name, f"shape ({n_dof},): one value per joint", f"shape {array.shape}")
    profile = solution.profile
    if isinstance(profile, SplineProfile):
        arrays = {"/profile/ordinates": (profile.ordinates, 2)}
        if profile.knots is not None:
            knots = np.asarray(profile.knots)
            if not (
                knots.shape == (profile.ordinates.shape[0],)
                and knots[0] == 0.0
                and knots[-1] == 1.0
                and np.all(np.diff(knots) > 0)
            ):
                raise InputError(
                    path,
                    "/profile/knots",
                    f"increasing ξ from 0 to 1, one per row of /profile/ordinates ({profile.ordinates.shape[0]})",
                    shorten(knots.tolist()),
                )
    else:
        arrays = {
            "/profile/path_ordinates": (profile.path_ordinates, 2),
            "/profile/motion_ordinates": (profile.motion_ordinates, 1),
        }
    for name, (array, ndim) in arrays.items():
        if not (array.shape[0] >= 3 and (ndim == 1 or array.shape[1] == n_dof)):
            shape = "(n_knots ≥ 3,)" if ndim == 1 else f"(n_knots ≥ 3, {n_dof})"
            raise InputError(path, name, f"finite numbers of shape {shape}", f"{array.dtype} {array.shape}")
    if not (np.isfinite(solution.T) and solution.T > 0):
        raise InputError(path, "/solution/@T", "a positive number of seconds", solution.T)
    for group in _CLEARANCES:
        closest = getattr(solution, group)
        if closest is not None and not closest.sample < n_t:
            raise InputError(path, f"/{group}/@sample", f"a sample of /t, below {n_t}", closest.sample)
    if solution.settings.samples < 5:
        raise InputError(path, "/optimizer/@samples", "an odd count of ξ samples ≥ 5", solution.settings.samples)


def _text(value: object) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


# How a SolveSettings field is read back from its HDF5 attribute (numpy scalars and bytes to Python values),
# by its annotation (a string: the module uses postponed annotations).
_READ_AS = {"int": int, "float": float, "str": _text, "bool": bool}


_STAGE_FIELDS = tuple(field.name for field in dataclasses.fields(RefinementStage))


_STAGE_READ = {field.name: _READ_AS[field.type] for field in dataclasses.fields(RefinementStage)}


def _read_profile(items: Mapping[str, object]) -> Profile:
    """The profile of either kind (README, Output): the thesis's P(λ(ξ)) or the refinement's Q(ξ)."""
    kind = _text(items.get("/profile/@kind", "composite"))
    ends = _text(items.get("/profile/@ends", "velocity"))  # files of trajplan 0.1 have the thesis's profile
    if ends not in ENDS:
        raise KeyError("/profile/@ends")
    if kind == "spline":
        knots = items.get("/profile/knots")  # files without it have uniform knots
        return SplineProfile(
            ordinates=_item(items, "/profile/ordinates"),
            ends=ends,
            knots=None if knots is None else tuple(float(x) for x in np.atleast_1d(knots)),
        )
    if kind != "composite":
        raise KeyError("/profile/@kind")
    return CompositeProfile(
        path_ordinates=_item(items, "/profile/path_ordinates"),
        motion_ordinates=_item(items, "/profile/motion_ordinates"),
        ends=ends,
    )


def _item(items: Mapping[str, object], name: str) -> object:
    """The item ``name`` of the layout; a missing one is a KeyError naming it (`read_stored` reports it)."""
    if name not in items:
        raise KeyError(name)
    return items[name]


def _has(items: Mapping[str, object], group: str) -> bool:
    """Whether the group ``/group`` holds any item (the reader keeps items, not groups)."""
    return any(name.startswith(f"/{group}/") for name in items)


def _read(items: Mapping[str, object], bind: Bind) -> Solution:
    def item(name: str) -> object:
        return _item(items, name)

    columns = {name: np.atleast_1d(item(f"/optimizer/stages/{name}")) for name in _STAGE_FIELDS}
    if len({column.shape for column in columns.values()}) != 1:
        raise ValueError("/optimizer/stages: columns of different lengths")
    stages = tuple(
        RefinementStage(**{name: _STAGE_READ[name](columns[name][row]) for name in _STAGE_FIELDS})
        for row in range(len(columns["knots"]))
    )
    history = History(
        best=item("/optimizer/best"),
        mean=item("/optimizer/mean"),
        feasible=item("/optimizer/feasible"),
        stages=stages,
        **{name: read(item(f"/optimizer/@{name}")) for name, read in _HISTORY_ATTRS.items()},
        **{
            name: read(items[f"/optimizer/@{name}"]) if f"/optimizer/@{name}" in items else default
            for name, (read, default) in _OPTIONAL_HISTORY_ATTRS.items()
        },
    )
    settings = SolveSettings(
        **{
            field.name: _READ_AS[field.type](item(f"/optimizer/@{field.name}"))
            for field in dataclasses.fields(SolveSettings)
        }
    )
    reference = None
    if _has(items, "reference"):
        reference = Reference(
            source=_text(item("/reference/@source")),
            T=float(items["/reference/@T"]) if "/reference/@T" in items else None,
            J=float(items["/reference/@J"]) if "/reference/@J" in items else None,
        )
    text, task_path = _text(item("/@task_toml")), _text(item("/@task_path"))
    files = {
        name.removeprefix("/files/"): bytes(np.asarray(value).tobytes())
        for name, value in items.items()
        if name.startswith("/files/") and "/@" not in name
    }
    try:
        document = json.loads(_text(items["/@task_document"])) if "/@task_document" in items else None
    except json.JSONDecodeError as err:
        raise KeyError("/@task_document") from err
    return Solution(
        problem=bind(document, text, task_path, files),
        task_name=_text(item("/@task_name")),
        task_text=text,
        task_path=task_path,
        robot_path=_text(item("/@robot_path")),
        robot_sha256=_text(item("/@robot_sha256")),
        joint_names=tuple(_text(n) for n in item("/@joint_names")),
        joint_units=tuple(_text(u) for u in item("/@units")),
        trajectory=Trajectory(t=item("/t"), **{k: item(f"/{k}") for k in _TIME_SERIES}),
        limits=JointLimits(**{k: item(f"/limits/{k}") for k in _LIMIT_NAMES}),
        profile=_read_profile(items),
        xi=item("/profile/xi"),
        T=float(item("/solution/@T")),
        J=float(item("/solution/@J")),
        alpha=float(item("/solution/@alpha")),
        beta=float(item("/solution/@beta")),
        interval=tuple(float(x) for x in item("/solution/@interval")),
        binding=_text(item("/solution/@binding")),
        usage=LimitUsage(**{k: item(f"/solution/usage/{k}") for k in LIMIT_KINDS}),
        history=history,
        settings=settings,
        reference=reference,
        via_xi=item("/via/xi") if _has(items, "via") else np.zeros(0),
        clearance=_read_clearance(items, "clearance"),
        self_clearance=_read_clearance(items, "self_clearance"),  # None in files written before self-collision
    )


def _read_clearance(items: Mapping[str, object], group: str) -> ClosestApproach | None:
    if not _has(items, group):
        return None
    return ClosestApproach(
        distance=float(_item(items, f"/{group}/@distance")),
        link=_text(_item(items, f"/{group}/@link")),
        obstacle=_text(_item(items, f"/{group}/@obstacle")),
        sample=int(_item(items, f"/{group}/@sample")),
    )
