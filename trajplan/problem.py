"""A task bound to its robot: every per-joint value resolved in chain order, and the last validation (method §1).

`trajplan.task` reads a file without knowing the robot, so joint names, lengths and the limits that depend on the
robot's own values can only be checked here, once both are loaded. Past `build_problem`, the data are trusted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trajplan.admissible import JointLimits
from trajplan.errors import TaskError
from trajplan.robot import RobotModel, attach_payload, replace_joint_data
from trajplan.task import Task


@dataclass(frozen=True, eq=False)
class Problem:
    """A task bound to its robot: every per-joint quantity resolved to arrays in chain order."""

    task: Task
    robot: RobotModel  # with the task's dynamics overrides, limits and payload applied
    start: np.ndarray  # (n_dof,) rad or m
    goal: np.ndarray  # (n_dof,) rad or m
    limits: JointLimits
    gravity: np.ndarray  # (3,) m/s² in the root frame
    alpha: float
    beta: float


def build_problem(task: Task, robot: RobotModel) -> Problem:
    """Resolve the task's per-joint values against the robot's joints and check them once.

    Parameters
    ----------
    task : Task
        As read by `trajplan.task.load_task`.
    robot : RobotModel
        As read by `trajplan.robot.load_robot`, with the task's tip link.

    Returns
    -------
    Problem

    Raises
    ------
    TaskError
        A per-joint vector of the wrong length or naming an unknown joint; a lower position bound not below its
        upper one; a joint without an effort limit (``limits.effort``); β < 1 with a joint without a velocity
        limit (``objective.beta``); a start or goal outside the position limits (``motion.start[i]``).
    """
    names, path = robot.joint_names, task.path
    dynamics = {}
    for key in ("armature", "coulomb", "viscous"):
        values = getattr(task.dynamics, key)
        if values is not None:
            dynamics[key] = values.resolve(names, path, default=getattr(robot, key), partial=True)
    limits = _resolve_limits(task, robot)
    unlimited_effort = [n for n, e in zip(names, limits.effort) if not np.isfinite(e)]
    if unlimited_effort:
        raise TaskError(
            path, "limits.effort", f"an effort limit for every joint (the robot gives none for {unlimited_effort})"
        )
    beta = task.objective.beta
    no_velocity = [n for n, v in zip(names, limits.velocity) if not np.isfinite(v)]
    if beta < 1 and no_velocity:
        raise TaskError(
            path,
            "objective.beta",
            f"beta = 1 when joints lack a velocity limit (power is normalised by it): {no_velocity}",
            beta,
        )
    start = task.start.resolve(names, path)
    goal = task.goal.resolve(names, path)
    for field, q in (("motion.start", start), ("motion.goal", goal)):
        outside = (q < limits.lower) | (q > limits.upper)
        if np.any(outside):
            i = int(np.argmax(outside))
            raise TaskError(
                path,
                f"{field}[{i}]",
                f"a value within the position limits [{limits.lower[i]:.6g}, {limits.upper[i]:.6g}] "
                f"of joint '{names[i]}'",
                float(q[i]),
            )
    model = replace_joint_data(
        robot,
        **dynamics,
        lower=limits.lower,
        upper=limits.upper,
        velocity=limits.velocity,
        effort=limits.effort,
    )
    if task.payload is not None:
        model = attach_payload(model, task.payload.mass, task.payload.com, task.payload.inertia)
    return Problem(
        task=task,
        robot=model,
        start=start,
        goal=goal,
        limits=limits,
        gravity=np.asarray(task.gravity, float),
        alpha=task.objective.alpha,
        beta=beta,
    )


def _resolve_limits(task: Task, robot: RobotModel) -> JointLimits:
    """The robot's limits with the task's overrides applied; acceleration and jerk are unlimited unless given."""
    names, path, overrides = robot.joint_names, task.path, task.limits
    lower, upper = overrides.resolve_position(names, path, robot.lower, robot.upper)
    unlimited = np.full(robot.n_dof, np.inf)
    resolved = {}
    for key, default in (
        ("velocity", robot.velocity),
        ("acceleration", unlimited),
        ("jerk", unlimited),
        ("effort", robot.effort),
    ):
        values = getattr(overrides, key)
        resolved[key] = np.asarray(
            default if values is None else values.resolve(names, path, default=default, partial=True), dtype=float
        )
    return JointLimits(lower=np.asarray(lower, float), upper=np.asarray(upper, float), **resolved)
