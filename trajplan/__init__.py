"""trajplan: optimal point-to-point trajectories for robot arms (Bendali 2012), from Python.

    import trajplan

    solution = trajplan.solve("tasks/thesis/ex1-ibm7535-alpha0.5.toml", population=40, generations=30)
    print(solution.T, solution.J, solution.binding)
    run = solution.sample(numpy.linspace(0.0, solution.T, 50))  # q, qd, qdd, qddd, tau at those times
    solution.save("outputs/ex1")  # trajectory.h5 and the plots (see the README, "From Python")

Importing the package is light and changes nothing in the caller's process: the names below are loaded on first
use (module ``__getattr__``), so ``import trajplan`` does not pull in the URDF reader, scipy, HDF5 or matplotlib.
"""

from __future__ import annotations

import importlib
from os import PathLike
from typing import TYPE_CHECKING, Any

from trajplan.errors import InfeasibleTaskError, InputError, RobotError, TaskError, TrajplanError

__version__ = "0.1.0"

if TYPE_CHECKING:
    from trajplan.admissible import JointLimits, LimitUsage
    from trajplan.dynamics import inverse_dynamics
    from trajplan.output import read_solution
    from trajplan.robot import RobotModel, load_robot
    from trajplan.solution import Solution, Trajectory
    from trajplan.solver import Progress
    from trajplan.task import Task, load_task
    from trajplan.verification import Verification, verify_solution

__all__ = [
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
