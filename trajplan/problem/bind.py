"""A task bound to its robot: every per-joint value resolved in chain order, and the last validation (README §1).
Past `build_problem`, the data are trusted."""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trajplan.errors import InfeasibleTaskError, RobotError, TaskError, escaped
from trajplan.method.admissible import JointLimits
from trajplan.problem.scene import (
    ViaPoints,
    bind_scene,
    bind_self_collision,
    check_clearance,
    check_self_clearance,
    fit_meshes,
)
from trajplan.problem.spec import JointValues, LimitOverrides, Task
from trajplan.robot.collision import Scene, SelfCollision
from trajplan.robot.dynamics import gravity_torques
from trajplan.robot.meshes import FittedLink
from trajplan.robot.model import RobotModel, attach_payload, replace_joint_data
from trajplan.robot.urdf import load_robot
from trajplan.terms import Ends

STILL = 1e-12  # rad or m: start and goal closer than this on every joint leave nothing to plan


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
    ends: Ends  # the profiles' end conditions (``motion.ends``)
    # Where each limit of `limits` came from, per kind then joint: "URDF" (or the URDF attribute read), the limits
    # file's name, "task" ([limits]), or "none" (no limit). `trajplan check` prints them.
    limit_sources: dict[str, tuple[str, ...]]
    ignored_limit_joints: tuple[str, ...] = ()  # joints the limits file names that the chain does not hold
    ignored_request_joints: tuple[str, ...] = ()  # joints the MoveIt request names that the chain does not hold
    via: ViaPoints | None = None  # None: no via point
    scene: Scene | None = None  # the robot's primitives and the obstacles; None: no obstacle
    # (link, what stands for it) for every link of the URDF when there are obstacles: `trajplan check` lists them
    link_geometry: tuple[tuple[str, str], ...] = ()
    # the robot's own primitive pairs that keep the margin (README §Self-collision); None: not checked
    self_collision: SelfCollision | None = None
    notes: tuple[str, ...] = ()  # what binding noticed and left (pairs always in contact): `check` warns of them
    # the spheres fitted to the mesh-only links the scene checks, in link order: `check` lists them, a result stores
    fits: tuple[FittedLink, ...] = ()


def load_task_robot(task: Task) -> RobotModel:
    """Read the task's robot with the task's tip link (`load_robot`); a tip link the URDF lacks is the task's error.

    Raises
    ------
    TaskError
        ``tip_link`` names no link of the URDF: the field is the task's, so the message names the task file.
    RobotError
        The URDF itself is wrong.
    """
    try:
        return load_robot(task.robot_path, task.tip_link)
    except RobotError as err:
        if err.field != "tip_link":
            raise
        raise TaskError(task.path, "tip_link", f"{err.expected} in {task.robot_path.name}", err.got) from err


def build_problem(task: Task, robot: RobotModel, fits: dict[str, FittedLink] | None = None) -> Problem:
    """Resolve the task's per-joint values against the robot's joints and check them once.

    Parameters
    ----------
    task : Task
        As read by `trajplan.task.load_task`.
    robot : RobotModel
        As read by `trajplan.robot.load_robot`, with the task's tip link.
    fits : dict, optional
        Spheres already fitted to mesh-only links (a result's, `trajplan.robot.meshes.fits_from_json`); the others
        are fitted from the meshes (`fit_meshes`).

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
    limits, sources, ignored = _resolve_limits(task, robot)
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
    (start, goal), off_chain = _ends(task, robot)
    if np.all(np.abs(goal - start) <= STILL):
        raise TaskError(path, "motion.goal", "a goal different from the start (nothing to plan)", task.goal.values)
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
    gravity = np.asarray(task.gravity, float)
    check_rest_torques(model, start, goal, limits.effort, gravity, task.ends, task.path)
    via = _via_points(task, names, limits)
    fitted = fit_meshes(task, model, fits)
    scene, link_geometry = bind_scene(task, model, fitted)
    if scene is not None:
        check_clearance(model, scene, start, goal, via, task.path)
    self_collision, notes = bind_self_collision(task, model, start, goal, fitted)
    if self_collision is not None:
        check_self_clearance(model, self_collision, start, goal, via, task.path)
    return Problem(
        task=task,
        robot=model,
        start=start,
        goal=goal,
        limits=limits,
        gravity=gravity,
        alpha=task.objective.alpha,
        beta=beta,
        ends=task.ends,
        limit_sources=sources,
        ignored_limit_joints=ignored,
        ignored_request_joints=off_chain,
        via=via,
        scene=scene,
        link_geometry=link_geometry,
        self_collision=self_collision,
        notes=notes,
        fits=tuple(fitted.values()),
    )


def _ends(task: Task, robot: RobotModel) -> tuple[tuple[np.ndarray, np.ndarray], tuple[str, ...]]:
    """The start and the goal in chain order, and the request's joints off the chain (ignored: the fingers).

    An end the MoveIt request gives may name any joint of the URDF (its fingers, fixed in a spherized Panda); a name
    that is no joint of the URDF at all is a misspelling, refused with the closest name.

    Raises
    ------
    TaskError
        Naming the request file and the YAML place (``start_state.joint_state.name[8]``) of an unknown joint, or a
        chain joint the request leaves out.
    """
    names, request = robot.joint_names, task.request
    resolved, off_chain = [], []
    for key in ("start", "goal"):
        values: JointValues = getattr(task, key)
        if request is None or values is not getattr(request, key):
            resolved.append(values.resolve(names, task.path))
            continue
        places = request.start_places if key == "start" else request.goal_places
        for name, place in zip(values.names or (), places, strict=True):
            if name in names or name in robot.urdf_joints:
                continue
            close = difflib.get_close_matches(name, robot.urdf_joints, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise TaskError(request.path, place, f"a joint of {robot.path.name}{hint}", escaped(name))
        kept = [(n, v) for n, v in zip(values.names or (), values.values, strict=True) if n in names]
        off_chain += [n for n in values.names or () if n not in names]
        on_chain = JointValues(field=values.field, names=tuple(n for n, _ in kept), values=tuple(v for _, v in kept))
        resolved.append(on_chain.resolve(names, request.path))
    return (resolved[0], resolved[1]), tuple(dict.fromkeys(off_chain))


def _via_points(task: Task, names: tuple[str, ...], limits: JointLimits) -> ViaPoints | None:
    """Resolve ``[[motion.via]]`` in chain order; every via point within the position limits."""
    if not task.via:
        return None
    q = np.array([point.q.resolve(names, task.path) for point in task.via])
    tolerance = np.array(
        [
            np.zeros(len(names)) if point.tolerance is None else point.tolerance.resolve(names, task.path)
            for point in task.via
        ]
    )
    for k, point in enumerate(task.via):
        outside = (q[k] < limits.lower) | (q[k] > limits.upper)
        if np.any(outside):
            i = int(np.argmax(outside))
            raise TaskError(
                task.path,
                f"{point.field}.q[{i}]",
                f"a value within the position limits [{limits.lower[i]:.6g}, {limits.upper[i]:.6g}] "
                f"of joint '{names[i]}'",
                float(q[k, i]),
            )
    for array in (q, tolerance):
        array.setflags(write=False)
    return ViaPoints(q=q, tolerance=tolerance)


def check_rest_torques(
    model: RobotModel,
    start: np.ndarray,
    goal: np.ndarray,
    effort: np.ndarray,
    gravity: np.ndarray,
    ends: Ends,
    source: Path | str = "task",
) -> None:
    """Refuse a task whose ends cannot be held or left within the effort limits, before any search (README §3).

    At rest the torque is G(q) (Bendali 2012, eq. 3.21 with q̇ = q̈ = 0), so |G_i| ≤ τmax_i at the start and the
    goal is necessary for every joint. With "acceleration" ends q̈ → 0 as well when the motion starts or stops, so
    a joint that moves needs |G_i ± Fs_i| ≤ τmax_i for one of the two directions (Coulomb friction opposes the
    motion); with "velocity" ends an initial acceleration can help, and only the first rule is necessary.

    Raises
    ------
    InfeasibleTaskError
        Naming the task file (``source``), the joint, the end, the torque needed and the limit.
    """
    G = gravity_torques(model, np.stack([start, goal]), gravity=gravity)
    moving = np.abs(goal - start) > STILL
    for e, end in enumerate(("start", "goal")):
        held = np.abs(G[e])
        leave = np.minimum(np.abs(G[e] + model.coulomb), np.abs(G[e] - model.coulomb))
        need = np.where(moving & (ends == "acceleration"), np.maximum(held, leave), held)
        over = np.flatnonzero(need > effort)
        if over.size:
            i = int(over[0])
            what = "gravity torque" if held[i] > effort[i] else "gravity torque with Coulomb friction"
            raise InfeasibleTaskError(
                f"{source}: motion.{end}: {what} of joint '{model.joint_names[i]}' exceeds its effort limit at the "
                f"{end} configuration "
                f"({need[i]:.4g} > {effort[i]:.4g} N·m): no motion can start or end there"
            )


def _resolve_limits(task: Task, robot: RobotModel) -> tuple[JointLimits, dict[str, tuple[str, ...]], tuple[str, ...]]:
    """The robot's limits, then the limits file's, then the task's own [limits]; acceleration and jerk unlimited
    unless one of them gives them. Returns the limits, where each came from, and the limits file's unknown joints."""
    names, path, n_dof = robot.joint_names, task.path, robot.n_dof
    robot_limits = {
        "lower": robot.lower,
        "upper": robot.upper,
        "velocity": robot.velocity,
        "acceleration": robot.acceleration,
        "jerk": robot.jerk,
        "effort": robot.effort,
    }
    robot_source = {"acceleration": "URDF drake:acceleration", "jerk": "URDF drake:jerk"}
    values, sources = {}, {}
    for kind, default in robot_limits.items():
        values[kind] = np.array(default, dtype=float)
        bounded = np.isfinite(values[kind])
        sources[kind] = np.where(bounded, robot_source.get(kind, "URDF"), "none").astype(object)
    layers: list[tuple[LimitOverrides, str]] = []
    ignored: set[str] = set()
    if task.limits_file is not None:
        file_limits, ignored = _chain_only(task.limits_file.limits, names)
        unknown = sorted(ignored - set(robot.urdf_joints)) if robot.urdf_joints else []
        if unknown:  # off the chain is fine (fingers, another arm); no joint of the URDF at all is a misspelling
            close = difflib.get_close_matches(unknown[0], robot.urdf_joints, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise TaskError(
                task.limits_file.path,
                f"joint_limits.{escaped(unknown[0])}",
                f"a joint of {robot.path.name}{hint}; {len(unknown)} name(s) match none: "
                + ", ".join(escaped(n) for n in unknown[:5]),
            )
        layers.append((file_limits, task.limits_file.path.name))
    layers.append((task.limits, "task"))
    for overrides, source in layers:
        # the position bounds together, so that a bound crossing the other (here or in an earlier layer) is refused
        values["lower"], values["upper"] = overrides.resolve_position(names, path, values["lower"], values["upper"])
        for kind in robot_limits:
            given: JointValues | None = getattr(overrides, kind)
            if given is None:
                continue
            if kind not in ("lower", "upper"):
                values[kind] = given.resolve(names, path, default=values[kind], partial=True)
            named = np.ones(n_dof, bool) if given.names is None else np.isin(names, given.names)
            sources[kind][named] = source
    for kind in ("velocity", "acceleration", "jerk"):  # "inf" in [limits] removes a limit
        sources[kind][~np.isfinite(values[kind])] = "none"
    limits = JointLimits(**{kind: np.asarray(values[kind], float) for kind in robot_limits})
    return limits, {kind: tuple(str(s) for s in sources[kind]) for kind in robot_limits}, tuple(sorted(ignored))


def _chain_only(overrides: LimitOverrides, names: tuple[str, ...]) -> tuple[LimitOverrides, set[str]]:
    """The limits file's tables restricted to the chain's joints, and the names it gives that the chain lacks."""
    kept, ignored = {}, set()
    for kind in ("lower", "upper", "velocity", "acceleration", "jerk", "effort"):
        given: JointValues | None = getattr(overrides, kind)
        if given is None or given.names is None:
            continue
        pairs = [(n, v) for n, v in zip(given.names, given.values, strict=True) if n in names]
        ignored |= {n for n in given.names if n not in names}
        if pairs:
            kept[kind] = JointValues(
                field=given.field, names=tuple(n for n, _ in pairs), values=tuple(v for _, v in pairs)
            )
    return LimitOverrides(**kept), ignored


def ends_notes(problem: Problem) -> tuple[str, ...]:
    """What a user should know about the task's end conditions (`trajplan check` and `solve` print them).

    With ``ends = "velocity"`` (the thesis's profile) the acceleration steps from 0 to q̈(0) at t = 0 and back
    to 0 at t = T: a jerk limit holds inside [0, T] only, and a controller sees an infinite jerk at both ends.
    """
    jerk_limited = [n for n, j in zip(problem.robot.joint_names, problem.limits.jerk) if np.isfinite(j)]
    if problem.ends == "velocity" and jerk_limited:
        return (
            'motion.ends = "velocity": the acceleration steps at t = 0 and t = T, so the jerk there is unbounded; '
            f"the jerk limits of {', '.join(jerk_limited)} hold inside the motion only "
            '(ends = "acceleration" bounds it everywhere)',
        )
    return ()
