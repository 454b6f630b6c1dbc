"""`Solution` ↔ HDF5 (``trajectory.h5``), written atomically: a partial file never carries the final name.

Layout (also in the README):
- root datasets ``t`` (n_t,), ``q qd qdd qddd tau`` (n_t, n_dof), each with a ``unit`` attribute; root attributes
  ``joint_names``, ``units`` (per joint, rad or m), ``task_name``, ``task_toml``, ``task_path``, ``robot_path``,
  ``robot_sha256``, ``trajplan_version``.
- ``profile/``: ``path_ordinates`` (path_knots, n_dof), ``motion_ordinates`` (motion_knots,), ``xi`` (n_t,).
- ``limits/``: ``lower upper velocity acceleration jerk effort`` (n_dof,), ±inf where none.
- ``solution/``: attributes ``T J alpha beta interval binding``; datasets ``usage/<kind>`` (n_dof,).
- ``optimizer/``: the settings and ``evaluations generations wall_time`` as attributes; datasets ``best mean
  feasible`` per generation.
- ``reference/``: attributes ``source T J`` of a published result, when the task gives one.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from trajplan import __version__
from trajplan.errors import InputError
from trajplan.solution import LIMIT_KINDS, History, Limits, Solution, Trajectory

_TIME_SERIES = ("q", "qd", "qdd", "qddd", "tau")
_LIMIT_NAMES = ("lower", "upper", "velocity", "acceleration", "jerk", "effort")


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


def partial_path(path: Path) -> Path:
    """The temporary name a file is written under before it is moved into place."""
    return path.with_name(f".{path.name}.partial")


def write_solution(path: Path, solution: Solution) -> Path:
    """Write ``solution`` to the HDF5 file ``path`` atomically and return the path."""
    path = Path(path)
    temporary = partial_path(path)
    try:
        with h5py.File(temporary, "w") as f:
            _write(f, solution)
        temporary.replace(path)
    finally:
        temporary.unlink(missing_ok=True)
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
    profile.create_dataset("path_ordinates", data=s.path_ordinates)
    profile.create_dataset("motion_ordinates", data=s.motion_ordinates)
    profile.create_dataset("xi", data=s.xi)
    profile.attrs["path_spline"] = "natural cubic, knots at lambda_k = k/(path_knots-1)"
    profile.attrs["motion_spline"] = "clamped cubic, knots at xi_k = k/(motion_knots-1)"
    limits = f.create_group("limits")
    for name in _LIMIT_NAMES:
        limits.create_dataset(name, data=getattr(s.limits, name))
    solution = f.create_group("solution")
    solution.attrs.update(
        {
            "T": s.duration,
            "J": s.value,
            "alpha": s.alpha,
            "beta": s.beta,
            "interval": np.array(s.interval),
            "binding": s.binding,
        }
    )
    usage = solution.create_group("usage")
    for kind in LIMIT_KINDS:
        usage.create_dataset(kind, data=s.usage[kind])
    optimizer = f.create_group("optimizer")
    optimizer.attrs.update(dict(s.settings))
    optimizer.attrs.update(
        {"evaluations": s.history.evaluations, "generations": s.history.generations, "wall_time": s.history.wall_time}
    )
    optimizer.create_dataset("best", data=s.history.best)
    optimizer.create_dataset("mean", data=s.history.mean)
    optimizer.create_dataset("feasible", data=s.history.feasible)
    if s.reference:
        f.create_group("reference").attrs.update(dict(s.reference))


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


def _read(f: h5py.File) -> Solution:
    def attr(group: h5py.Group | h5py.File, name: str) -> object:
        if name not in group.attrs:
            raise KeyError(f"{group.name.rstrip('/')}/@{name}")
        return group.attrs[name]

    def dataset(name: str) -> np.ndarray:
        if name not in f:
            raise KeyError(name)
        return f[name][()]

    settings = {k: (v.item() if isinstance(v, np.generic) else _text(v)) for k, v in f["optimizer"].attrs.items()}
    history = History(
        best=dataset("optimizer/best"),
        mean=dataset("optimizer/mean"),
        feasible=dataset("optimizer/feasible"),
        evaluations=int(settings.pop("evaluations")),
        generations=int(settings.pop("generations")),
        wall_time=float(settings.pop("wall_time")),
    )
    solution = f["solution"]
    reference = {}
    if "reference" in f:
        reference = {k: (float(v) if k != "source" else _text(v)) for k, v in f["reference"].attrs.items()}
    return Solution(
        task_name=_text(attr(f, "task_name")),
        task_text=_text(attr(f, "task_toml")),
        task_path=_text(attr(f, "task_path")),
        robot_path=_text(attr(f, "robot_path")),
        robot_sha256=_text(attr(f, "robot_sha256")),
        joint_names=tuple(_text(n) for n in attr(f, "joint_names")),
        joint_units=tuple(_text(u) for u in attr(f, "units")),
        trajectory=Trajectory(t=dataset("t"), **{k: dataset(k) for k in _TIME_SERIES}),
        limits=Limits(**{k: dataset(f"limits/{k}") for k in _LIMIT_NAMES}),
        path_ordinates=dataset("profile/path_ordinates"),
        motion_ordinates=dataset("profile/motion_ordinates"),
        xi=dataset("profile/xi"),
        duration=float(attr(solution, "T")),
        value=float(attr(solution, "J")),
        alpha=float(attr(solution, "alpha")),
        beta=float(attr(solution, "beta")),
        interval=tuple(float(x) for x in attr(solution, "interval")),
        binding=_text(attr(solution, "binding")),
        usage={k: dataset(f"solution/usage/{k}") for k in LIMIT_KINDS},
        history=history,
        settings=settings,
        reference=reference,
    )
