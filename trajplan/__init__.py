"""trajplan: optimal point-to-point trajectories for robot arms (Bendali 2012), from Python.

    import trajplan

    solution = trajplan.solve("tasks/thesis/ex1-ibm7535-alpha0.5.toml", population=40, generations=30)
    print(solution.T, solution.J, solution.binding)
    run = solution.sample(numpy.linspace(0.0, solution.T, 50))  # q, qd, qdd, qddd, tau at those times
    solution.save("outputs/ex1")  # trajectory.h5 and the plots (see the README, "From Python")
    trajplan.export_solution(solution, "outputs/ex1/trajectory.json", "json", rate=500)  # ROS 2 JointTrajectory

Importing the package is light and changes nothing in the caller's process: the names below are loaded on first
use (module ``__getattr__``), so ``import trajplan`` does not pull in the URDF reader, scipy, HDF5 or matplotlib.
"""

from __future__ import annotations

import importlib
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any

from trajplan.errors import InfeasibleTaskError, InputError, RobotError, TaskError, TrajplanError

__version__ = "0.2.0"

if TYPE_CHECKING:
    from trajplan.admissible import JointLimits, LimitUsage
    from trajplan.dynamics import inverse_dynamics
    from trajplan.export import ExportError, ExportFormat
    from trajplan.output import read_solution
    from trajplan.robot import RobotModel, load_robot
    from trajplan.solution import Solution, Trajectory
    from trajplan.solver import Progress
    from trajplan.task import Task, load_task
    from trajplan.verification import Verification, verify_solution

__all__ = [
    "ExportError",
    "InfeasibleTaskError",
    "InputError",
    "JointLimits",
    "LimitUsage",
    "RobotError",
    "RobotModel",
    "Solution",
    "Task",
    "TaskError",
    "Trajectory",
    "TrajplanError",
    "Verification",
    "__version__",
    "export_solution",
    "inverse_dynamics",
    "load_robot",
    "load_task",
    "read_solution",
    "solve",
    "verify_solution",
]

# Public name → the module that defines it, imported on first access.
_LAZY = {
    "load_task": "trajplan.task",
    "Task": "trajplan.task",
    "load_robot": "trajplan.robot",
    "RobotModel": "trajplan.robot",
    "inverse_dynamics": "trajplan.dynamics",
    "JointLimits": "trajplan.admissible",
    "LimitUsage": "trajplan.admissible",
    "Solution": "trajplan.solution",
    "Trajectory": "trajplan.solution",
    "Verification": "trajplan.verification",
    "verify_solution": "trajplan.verification",
    "read_solution": "trajplan.output",
    "ExportError": "trajplan.export",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value  # later lookups skip this function
        return value
    raise AttributeError(f"module 'trajplan' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


def solve(
    task: Task | str | PathLike[str],
    robot: RobotModel | None = None,
    *,
    progress: Progress | None = None,
    **overrides: int | float,
) -> Solution:
    """Plan the optimal trajectory of a task (README, "The method"): the Python form of ``trajplan solve``.

    Parameters
    ----------
    task : Task, str or path
        A task read by `load_task`, or the path of its TOML file.
    robot : RobotModel, optional
        The robot as read by `load_robot`; by default the task's URDF with the task's ``tip_link``.
    progress : callable, optional
        ``progress(generation, best J, mean J, feasible fraction)``, called after every generation.
    **overrides
        Optimizer settings replacing the task's (``population=40, generations=30, seed=3, knots=6, crossover=…,
        mutation=…`` or any other ``[optimizer]`` key), checked by the same rules as the task file and the command
        line's options.

    Returns
    -------
    Solution
        ``T`` (s), ``J``, ``binding``, ``usage``; ``sample(t)``, ``save(dir)``, ``plot(dir)``, ``verify()``.

    Raises
    ------
    TaskError, RobotError
        Bad input: the message names the file and the field.
    InfeasibleTaskError
        No profile satisfies every limit; the message names the binding limit where it can.
    TypeError
        An override that is not an optimizer setting.
    """
    from trajplan.robot import load_robot
    from trajplan.solver import solve_task
    from trajplan.task import Task, load_task, with_overrides

    if not isinstance(task, Task):
        task = load_task(task)
    if overrides:
        task = with_overrides(task, **overrides)
    if robot is None:
        robot = load_robot(task.robot_path, task.tip_link)
    return solve_task(task, robot, progress)


def export_solution(
    solution: Solution,
    path: str | PathLike[str],
    format: ExportFormat,  # noqa: A002 (the command line's name)
    *,
    rate: float | None = None,
    dt: float | None = None,
    effort: bool = True,
) -> Path:
    """Write ``solution`` resampled at a rate as CSV, ROS 2 JointTrajectory JSON or npz: ``trajplan export``.

    Parameters
    ----------
    solution : Solution
        A solve's result or one read by `read_solution`.
    path : str or path
        The file, written atomically (its folder is created); an existing file is replaced.
    format : "csv", "json" or "npz"
        See `trajplan.export` for each layout.
    rate, dt : float
        Exactly one: the sampling rate (Hz) or step (s). The times are 0, dt, 2·dt, … and T itself
        (`trajplan.export.export_times`); every sample is exact (`Solution.sample`).
    effort : bool
        JSON only: fill each point's ``effort`` with the torques (False leaves it empty).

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
    from trajplan.export import check_export_path, export_trajectory
    from trajplan.output import add_files

    path = Path(path)
    check_export_path(path)
    done = export_trajectory(solution, format, rate, dt, effort=effort)
    add_files(path.parent, {path.name: done.content})  # a result folder keeps its manifest whole
    return path
