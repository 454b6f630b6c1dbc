"""trajplan: optimal point-to-point trajectories for robot arms (Bendali 2012), from Python.

    import trajplan

    solution = trajplan.solve("tasks/thesis/ex1-ibm7535-alpha0.5.toml", population=40, generations=30)
    print(solution.T, solution.J, solution.binding)
    run = solution.sample(numpy.linspace(0.0, solution.T, 50))  # q, qd, qdd, qddd, tau at those times
    trajplan.save(solution, "outputs/ex1")  # trajectory.h5 and the plots (see the README, "From Python")
    trajplan.export_solution(solution, "outputs/ex1/trajectory.json", "json", rate=500)  # ROS 2 JointTrajectory

This module is the facade: the command line calls the same functions. Importing the package is light and changes
nothing in the caller's process: the names below are loaded on first use (module ``__getattr__``), so
``import trajplan`` does not pull in the URDF reader, scipy, HDF5 or matplotlib.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any

from trajplan.errors import InfeasibleTaskError, InputError, RobotError, TaskError, TrajplanError
from trajplan.terms import DEFAULT_DPI, VERSION, ExportFormat, PlotFormat

__version__ = VERSION

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from trajplan.io.export import ExportError
    from trajplan.io.result import read_solution
    from trajplan.method.admissible import JointLimits, LimitUsage
    from trajplan.plan.budget import TaskCheck
    from trajplan.plan.solution import Solution, Trajectory
    from trajplan.plan.solve import Failure, Progress
    from trajplan.plan.verify import Verification, verify_solution
    from trajplan.problem.spec import Task
    from trajplan.robot.dynamics import inverse_dynamics
    from trajplan.robot.model import RobotModel
    from trajplan.robot.urdf import load_robot

__all__ = [
    "ExportError",
    "Failure",
    "InfeasibleTaskError",
    "InputError",
    "JointLimits",
    "LimitUsage",
    "RobotError",
    "RobotModel",
    "Solution",
    "Task",
    "TaskCheck",
    "TaskError",
    "Trajectory",
    "TrajplanError",
    "Verification",
    "__version__",
    "check",
    "export_solution",
    "figures",
    "inverse_dynamics",
    "load_robot",
    "load_task",
    "read_result",
    "read_solution",
    "save",
    "solve",
    "verify",
    "verify_solution",
]

# Public name → the module that defines it, imported on first access.
_LAZY = {
    "Task": "trajplan.problem.spec",
    "load_robot": "trajplan.robot.urdf",
    "RobotModel": "trajplan.robot.model",
    "inverse_dynamics": "trajplan.robot.dynamics",
    "JointLimits": "trajplan.method.admissible",
    "LimitUsage": "trajplan.method.admissible",
    "Solution": "trajplan.plan.solution",
    "Trajectory": "trajplan.plan.solution",
    "Failure": "trajplan.plan.solve",
    "TaskCheck": "trajplan.plan.budget",
    "Verification": "trajplan.plan.verify",
    "verify_solution": "trajplan.plan.verify",
    "read_solution": "trajplan.io.result",
    "ExportError": "trajplan.io.export",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value  # later lookups skip this function
        return value
    raise AttributeError(f"module 'trajplan' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


def load_task(source: str | PathLike[str] | Mapping[str, Any], base_dir: str | PathLike[str] | None = None) -> Task:
    """Read and validate a task: the path of its TOML file, or a mapping with the TOML's structure.

    A mapping (``{"robot": "robots/ibm7535.urdf", "motion": {"start": [0, 0.689], "goal": [0.433, -0.689]}}``)
    is checked by the same rules with the same messages as a file (they name it ``<mapping>``); its relative paths
    resolve against ``base_dir`` (default: the working directory).

    Raises
    ------
    TaskError
        The message names the file (or ``<mapping>``), the field and what was expected.
    """
    from trajplan.io.toml_task import load_task as _load

    return _load(source if isinstance(source, Mapping) else Path(source), base_dir)


def _task(task: Task | str | PathLike[str] | Mapping[str, Any], overrides: dict[str, Any]) -> Task:
    from trajplan.io.toml_task import with_task_overrides
    from trajplan.problem.spec import Task

    if not isinstance(task, Task):
        task = load_task(task)
    return with_task_overrides(task, **overrides) if overrides else task


def check(
    task: Task | str | PathLike[str] | Mapping[str, Any],
    robot: RobotModel | None = None,
    *,
    max_memory: int | None = None,
    **overrides: Any,
) -> TaskCheck:
    """Validate a task against its robot and estimate its solve's memory, solving nothing: ``trajplan check``.

    Returns
    -------
    TaskCheck
        ``problem`` (the robot, start, goal, limits and ``limit_sources``, the scene), ``memory`` (the estimate
        in bytes) and ``notes``.

    Raises
    ------
    TaskError, RobotError
        Bad input, or a solve that would exceed ``max_memory`` bytes (default: half the machine's memory).
    """
    from trajplan.plan.budget import check_task
    from trajplan.problem.bind import load_task_robot

    task = _task(task, overrides)
    if robot is None:
        robot = load_task_robot(task)
    return check_task(task, robot, max_memory)


def solve(
    task: Task | str | PathLike[str] | Mapping[str, Any],
    robot: RobotModel | None = None,
    *,
    progress: Progress | None = None,
    raise_on_failure: bool = True,
    max_memory: int | None = None,
    **overrides: Any,
) -> Solution | Failure:
    """Plan the optimal trajectory of a task (README, "The method"): the Python form of ``trajplan solve``.

    Parameters
    ----------
    task : Task, str, path or mapping
        A task read by `load_task`, the path of its TOML file, or a mapping with the TOML's structure.
    robot : RobotModel, optional
        The robot as read by `load_robot`; by default the task's URDF with the task's ``tip_link``.
    progress : callable, optional
        ``progress(generation, best J, mean J, feasible fraction)``, called after every generation.
    raise_on_failure : bool
        When no profile satisfies every limit: raise `InfeasibleTaskError` (default), or return a `Failure`
        (``success`` False, ``reason``, the least infeasible ``profile`` and the search's ``history``).
    max_memory : int, optional
        Bytes the solve may take by its estimate (default: half the machine's memory), as ``--max-memory``.
    **overrides
        Any task field, by the same rules as the file: ``[optimizer]`` keys (``population=40, seed=3``),
        ``alpha``/``beta``, or a whole section (``limits={"acceleration": 5}`` merges into the file's table).

    Returns
    -------
    Solution or Failure
        ``T`` (s), ``J``, ``binding``, ``usage``, ``sample(t)``; `save`, `figures` and `verify` take it.

    Raises
    ------
    TaskError, RobotError
        Bad input: the message names the file and the field.
    InfeasibleTaskError
        No profile satisfies every limit; the message names the binding limit where it can.
    TypeError
        An override that is no task field.
    """
    from trajplan.plan.solve import solve_problem

    checked = check(task, robot, max_memory=max_memory, **overrides)
    problem = checked.problem
    return solve_problem(problem, problem.task.optimizer, progress, raise_on_failure=raise_on_failure)


def verify(solution: Solution) -> Verification:
    """Re-check a solution from its profile alone: every limit on the dense grid, T, J and every stored item.

    Pure: a solution carries the problem it solves. For a result file, `read_result` binds it first;
    ``trajplan verify`` also checks the file's digests and manifest (`trajplan.io.result.verify_result`).
    """
    from trajplan.plan.verify import verify_solution

    return verify_solution(solution)


def figures(solution: Solution, *, arm: bool = True) -> dict[str, Figure]:
    """The result's figures as matplotlib ``Figure`` objects keyed by name (q, qd, qdd, qddd, tau, usage,
    convergence, summary and, with ``arm``, the arm view); a notebook shows them inline. No pyplot state."""
    from trajplan.plots.figures import figures as _figures

    return _figures(solution, arm=arm)


def save(
    solution: Solution, folder: str | PathLike[str], format: PlotFormat | None = "png", dpi: int = DEFAULT_DPI
) -> Path:  # noqa: A002 (the command line's name)
    """Write the result folder (``trajectory.h5`` and, unless ``format`` is None, the plots) atomically."""
    from trajplan.io.result import write_result

    return write_result(Path(folder), solution, plot_format=format, dpi=dpi)


def read_result(path: str | PathLike[str], robot: RobotModel | None = None) -> Solution:
    """Read a ``trajectory.h5`` and bind the task it stores to its robot (``robot``: by default the URDF it names).

    Raises
    ------
    InputError
        Not a trajplan result file.
    TaskError, RobotError
        Its task or its robot can no longer be read.
    """
    from trajplan.io.result import read_solution as _read

    return _read(Path(path), robot)


def export_solution(
    solution: Solution,
    path: str | PathLike[str],
    format: ExportFormat,  # noqa: A002 (the command line's name)
    *,
    rate: float | None = None,
    dt: float | None = None,
    effort: bool = True,
    align: bool = False,
) -> Path:
    """Write ``solution`` resampled at a rate as CSV, ROS 2 JointTrajectory JSON or npz: ``trajplan export``.

    Parameters
    ----------
    solution : Solution
        A solve's result or one read by `read_result`.
    path : str or path
        The file, written atomically (its folder is created); an existing file is replaced.
    format : "csv", "json" or "npz"
        See `trajplan.io.export` for each layout.
    rate, dt : float
        Exactly one: the sampling rate (Hz) or step (s). The times are 0, dt, 2·dt, … and T itself
        (`trajplan.io.export.export_times`); every sample is exact (`Solution.sample`).
    effort : bool
        JSON only: fill each point's ``effort`` with the torques (False leaves it empty).
    align : bool
        Stretch T to a whole number of periods first (torques re-checked), so every interval is one period.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ExportError
        A bad format, rate or step.
    InputError
        ``path`` is a folder.
    """
    from trajplan.io.export import check_export_path, export_trajectory
    from trajplan.io.result import add_files

    path = Path(path)
    check_export_path(path)
    done = export_trajectory(solution, format, rate, dt, effort=effort, align=align)
    add_files(path.parent, {path.name: done.content})  # a result folder keeps its manifest whole
    return path
