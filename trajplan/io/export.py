"""`Solution` → files a controller reads: CSV, a ROS 2 ``trajectory_msgs/msg/JointTrajectory`` as JSON, numpy npz.

Every export is sampled from the stored profile at its own times by `Solution.sample`: the profile's exact spline
values and the robot's inverse dynamics at those times, never an interpolation between the stored dense samples.

The times (`export_times`) are t_k = k·dt for k = 0, 1, 2, … while t_k < T − 1 ns, then T itself: both ends are
always included, and when T is not a multiple of dt the last interval differs from dt: it lies in (1 ns, dt + 1 ns).
A grid time within 1 ns of T is T itself: a ROS ``Duration`` counts whole nanoseconds, so two closer times could
not be told apart there.

The functions here compute contents (text or bytes); writing them atomically is the caller's (``trajplan export``
and `trajplan.export_solution` use `trajplan.output.write_bytes`).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from numbers import Real
from pathlib import Path
from typing import Any

import numpy as np

from trajplan.errors import InputError, TrajplanError
from trajplan.io.atomic import check_destination
from trajplan.plan.solution import Solution, Trajectory, series_unit
from trajplan.terms import EXPORT_FORMATS, SERIES, ExportFormat

__all__ = [
    "EXPORT_FORMATS",
    "MAX_POINTS",
    "TIME_RESOLUTION",
    "Export",
    "ExportError",
    "ExportFormat",
    "check_export_path",
    "csv_header",
    "export_step",
    "export_times",
    "export_trajectory",
    "to_csv",
    "to_joint_trajectory",
    "to_json",
    "to_npz",
]

# points per export: 1 kHz for 1000 s, where a transfer lasts seconds. The CSV of 10⁶ points of a 6-joint arm is
# already ~0.7 GB; the bound turns a mistyped rate (Hz for kHz) into an error instead of a full disc.
MAX_POINTS = 1_000_000
TIME_RESOLUTION = 1e-9  # s: a ROS builtin_interfaces/Duration counts nanoseconds; no two export times are closer
_INT32_MAX = 2**31 - 1  # Duration.sec is an int32
_NANO = 1_000_000_000  # nanoseconds per second; Duration.nanosec is in [0, 10⁹)


class ExportError(TrajplanError):
    """An export request is wrong (its rate, step or format); the message names the parameter and what was expected."""

    def __init__(self, field: str, expected: str, got: object) -> None:
        self.field, self.expected, self.got = field, expected, got
        super().__init__(f"{field}: expected {expected}, got {got!r}")


@dataclass(frozen=True, eq=False)
class Export:
    """One solution exported: the trajectory at the export's times, and the file's content in its format."""

    format: ExportFormat
    trajectory: Trajectory  # at the export's times: t (n_t,), q … tau (n_t, n_dof)
    step: float  # s: dt, the spacing of every interval but possibly the last
    content: bytes  # the file, UTF-8 for csv and json


def _positive_number(value: object, field: str, unit: str) -> float:
    if not (isinstance(value, Real) and not isinstance(value, bool) and math.isfinite(value) and value > 0):
        raise ExportError(field, f"a positive finite number ({unit})", value)
    return float(value)


def export_step(rate: float | None = None, dt: float | None = None) -> float:
    """Return the export's step dt in s from exactly one of ``rate`` (Hz, dt = 1/rate) and ``dt`` (s).

    Raises
    ------
    ExportError
        Both or neither given; a value that is not a positive finite number; a step below 1 ns.
    """
    if (rate is None) == (dt is None):
        raise ExportError("rate, dt", "exactly one of them", "both" if rate is not None else "neither")
    if rate is not None:
        step = 1.0 / _positive_number(rate, "rate", "Hz")
        if step < TIME_RESOLUTION:
            raise ExportError("rate", f"at most {1 / TIME_RESOLUTION:g} Hz (ROS time counts nanoseconds)", rate)
        return step
    step = _positive_number(dt, "dt", "s")
    if step < TIME_RESOLUTION:
        raise ExportError("dt", f"at least {TIME_RESOLUTION:g} s (ROS time counts nanoseconds)", dt)
    return step


def export_times(T: float, rate: float | None = None, dt: float | None = None) -> np.ndarray:
    """Return the export times 0, dt, 2·dt, … and T itself (both ends included), with dt = 1/rate or dt.

    Parameters
    ----------
    T : float
        The transfer time, s (> 1 ns).
    rate : float, optional
        Sampling rate, Hz; t_k = k / rate, so that decimal rates give decimal times (k / 1000, not k · 0.001).
    dt : float, optional
        Sampling step, s; t_k = k · dt. Give exactly one of ``rate`` and ``dt`` (`export_step`).

    Returns
    -------
    array, shape (n_t,)
        Strictly increasing times in s: every t_k < T − 1 ns, then T. Every interval is dt but the last, which lies
        in (1 ns, dt + 1 ns) (dt when T is a multiple of dt); a t_k within 1 ns of T is T itself (`TIME_RESOLUTION`).

    Raises
    ------
    ExportError
        Both or neither of ``rate`` and ``dt``; a value that is not a positive finite number; a step below 1 ns;
        more than `MAX_POINTS` times.
    """
    step = export_step(rate, dt)
    field = "rate" if rate is not None else "dt"
    if not (math.isfinite(T) and T > TIME_RESOLUTION):
        raise ExportError("T", f"a transfer time above {TIME_RESOLUTION:g} s", T)
    n_grid = math.floor((T - TIME_RESOLUTION) / step) + 1  # k = 0 … n_grid − 1, up to rounding (trimmed below)
    if n_grid + 1 > MAX_POINTS:
        bound = f"at most {MAX_POINTS} points over T = {T:.6g} s"
        finest = T / (MAX_POINTS - 2)  # s: a step within the bound (the bound's own is (T − 1 ns)/(MAX_POINTS − 1))
        if rate is not None:
            raise ExportError(field, f"at most {1 / finest:.7g} Hz ({bound})", rate)
        raise ExportError(field, f"at least {finest:.7g} s ({bound})", dt)
    k = np.arange(n_grid + 1, dtype=float)
    t = k / float(rate) if rate is not None else k * step
    return np.append(t[t < T - TIME_RESOLUTION], T)


def csv_header(joint_names: Sequence[str], joint_units: Sequence[str]) -> list[str]:
    """The CSV's column names: ``t [s]``, then ``<joint> <series> [<unit>]`` for q, qd, qdd, qddd, tau, joint by joint.

    ``joint_units`` are the joints' own units ("rad" or "m", `Solution.joint_units`); each series' unit follows
    from it (`trajplan.solution.series_unit`, the units of the HDF5 file's datasets).
    """
    return ["t [s]"] + [
        f"{name} {kind} [{series_unit(unit, kind)}]" for kind in SERIES for name, unit in zip(joint_names, joint_units)
    ]


def to_csv(run: Trajectory, joint_names: Sequence[str], joint_units: Sequence[str]) -> str:
    """Return ``run`` as CSV text: the header row of `csv_header`, then one row per time.

    Parameters
    ----------
    run : Trajectory
        ``t`` shape (n_t,), s; ``q qd qdd qddd tau`` shape (n_t, n_dof).
    joint_names, joint_units : sequences of n_dof strings

    Returns
    -------
    str
        Columns t, then q of every joint, qd, qdd, qddd, tau (1 + 5·n_dof columns). Each value is written as
        Python's ``repr`` of the double, the shortest decimal that reads back to exactly the same double.
    """
    table = np.column_stack([run.t, *(getattr(run, kind) for kind in SERIES)])  # (n_t, 1 + 5 n_dof)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(csv_header(joint_names, joint_units))
    writer.writerows(table.tolist())  # Python floats: str() is the round-trip repr (numpy scalars' need not be)
    return buffer.getvalue()


def to_joint_trajectory(
    run: Trajectory, joint_names: Sequence[str], frame_id: str = "", effort: bool = True
) -> dict[str, Any]:
    """Return ``run`` as a ROS 2 ``trajectory_msgs/msg/JointTrajectory`` in plain Python types (JSON-ready).

    The fields and types are the message's: ``header`` (``std_msgs/Header``: ``stamp`` {``sec`` int32, ``nanosec``
    uint32}, ``frame_id`` string), ``joint_names`` (string[]), ``points[]`` (``JointTrajectoryPoint``:
    ``positions``, ``velocities``, ``accelerations``, ``effort`` float64[n_dof], ``time_from_start``
    (``builtin_interfaces/Duration``: ``sec`` int32, ``nanosec`` uint32 in [0, 10⁹)). Positions are in rad (m),
    velocities in rad/s, accelerations in rad/s², efforts in N·m (N), as the message defines them.

    Parameters
    ----------
    run : Trajectory
        ``t`` shape (n_t,), s, strictly increasing from 0 (`export_times`); ``q qd qdd tau`` shape (n_t, n_dof).
    joint_names : sequence of n_dof strings
    frame_id : str
        The header's frame; empty, as joint-space trajectories have none.
    effort : bool
        Fill each point's ``effort`` with τ; False leaves it empty (ros2_controllers' JointTrajectoryController
        refuses points that carry efforts).

    Returns
    -------
    dict
        The message; ``header.stamp`` is zero, which a trajectory controller reads as "start on receipt".
        ``time_from_start`` is t rounded to the nearest nanosecond.
    """
    ns = np.rint(np.asarray(run.t) * _NANO).astype(np.int64)
    if ns[-1] // _NANO > _INT32_MAX:
        raise ExportError("T", f"at most {_INT32_MAX} s (Duration.sec is an int32)", float(run.t[-1]))
    sec, nanosec = np.divmod(ns, _NANO)
    n_t = len(ns)
    tau = run.tau.tolist() if effort else [[]] * n_t
    # The message is a list of one record per point, so it is built point by point (JSON has no arrays of columns).
    points = [
        {
            "positions": q,
            "velocities": qd,
            "accelerations": qdd,
            "effort": f,
            "time_from_start": {"sec": s, "nanosec": n},
        }
        for q, qd, qdd, f, s, n in zip(
            run.q.tolist(), run.qd.tolist(), run.qdd.tolist(), tau, sec.tolist(), nanosec.tolist()
        )
    ]
    return {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": frame_id},
        "joint_names": list(joint_names),
        "points": points,
    }


def to_json(message: dict[str, Any]) -> str:
    """Return a message of `to_joint_trajectory` as JSON text (floats as round-trip ``repr``; NaN refused)."""
    return json.dumps(message, allow_nan=False) + "\n"


def to_npz(run: Trajectory, joint_names: Sequence[str], joint_units: Sequence[str], T: float, J: float) -> bytes:
    """Return ``run`` as the bytes of an ``.npz`` archive (`numpy.savez`, uncompressed, exact doubles).

    Arrays: ``t`` (n_t,) s; ``q qd qdd qddd tau`` (n_t, n_dof); ``joint_names`` and ``joint_units`` (n_dof,)
    unicode strings (``numpy.load`` reads them without pickling); ``T`` (s) and ``J`` 0-d.
    """
    buffer = io.BytesIO()
    np.savez(
        buffer,
        t=run.t,
        **{kind: getattr(run, kind) for kind in SERIES},
        joint_names=np.array(list(joint_names), dtype=str),
        joint_units=np.array(list(joint_units), dtype=str),
        T=np.float64(T),
        J=np.float64(J),
    )
    return buffer.getvalue()


def aligned(solution: Solution, rate: float | None = None, dt: float | None = None) -> Solution:
    """``solution`` run slower, in the least whole number of periods (1/rate or dt) not below its T (README, export).

    q(t) = Q(t/T') with T' ≥ T: every velocity, acceleration and jerk is scaled down by (T/T')^d, so the kinematic
    limits still hold; the torques are recomputed, since a slower motion can need more where its inertial torque
    had cancelled gravity's.

    Raises
    ------
    ExportError
        A torque of the slower motion above its limit (the alignment is then impossible without a new solve).
    """
    step = export_step(rate, dt)
    periods = math.ceil(solution.T / step - 1e-9)  # a T already a whole number of periods stays as it is
    T = periods / float(rate) if rate is not None else periods * step
    if T <= solution.T:
        return solution
    slower = replace(solution, T=T)
    run = slower.sample(np.linspace(0.0, T, solution.trajectory.t.size))
    use = np.max(np.abs(run.tau), axis=0) / solution.limits.effort
    if np.any(use > 1.0 + 1e-9):
        i = int(np.argmax(use))
        raise ExportError(
            "align",
            f"a slower motion within the effort limits (T = {T:.9g} s needs {use[i]:.4g} of joint "
            f"'{solution.joint_names[i]}''s limit)",
            "over",
        )
    return slower


def export_trajectory(
    solution: Solution,
    format: ExportFormat,  # noqa: A002 (the command line's name)
    rate: float | None = None,
    dt: float | None = None,
    *,
    effort: bool = True,
    align: bool = False,
) -> Export:
    """Sample ``solution`` at `export_times` (exactly, by `Solution.sample`) and encode it as ``format``.

    Parameters
    ----------
    solution : Solution
    format : "csv", "json" or "npz"
        `to_csv`, `to_joint_trajectory` + `to_json`, or `to_npz`.
    rate, dt : float
        Exactly one: Hz or s (`export_times`).
    effort : bool
        JSON only: fill each point's ``effort`` (see `to_joint_trajectory`).
    align : bool
        Stretch T to a whole number of periods first (`aligned`), so that every interval is one period.

    Raises
    ------
    ExportError
        An unknown format, or a bad rate or step (`export_times`).
    InputError
        The robot the solution is bound to is not the file it was solved with (its SHA-256 differs): the efforts
        would be another robot's, so nothing is exported (`trajplan verify` says the same).
    """
    if format not in EXPORT_FORMATS:
        raise ExportError("format", "csv, json or npz", format)
    if align:
        solution = aligned(solution, rate, dt)
    robot = solution.problem.robot
    if solution.robot_sha256 and robot.sha256 and robot.sha256 != solution.robot_sha256:
        raise InputError(
            robot.path, "file", "the robot file the result was solved with (its SHA-256 differs: it changed since)"
        )
    t = export_times(solution.T, rate, dt)
    run = solution.sample(t)
    if format == "csv":
        content = to_csv(run, solution.joint_names, solution.joint_units).encode()
    elif format == "json":
        content = to_json(to_joint_trajectory(run, solution.joint_names, effort=effort)).encode()
    else:
        content = to_npz(run, solution.joint_names, solution.joint_units, solution.T, solution.J)
    return Export(format=format, trajectory=run, step=export_step(rate, dt), content=content)


def check_export_path(path: Path) -> None:
    """Check, before any work, that ``path`` can take an export file: not a folder, and a new name or a regular file
    (`check_destination`: no device, named pipe, socket or kernel file).

    Raises
    ------
    InputError
        ``path`` is an existing folder.
    OutputError
        ``path`` is a device, a named pipe, a socket or a /proc entry.
    """
    if Path(path).is_dir():
        raise InputError(path, "output", "a file to write, not a folder", "a folder")
    check_destination(Path(path))
