"""A task bound to its robot: every per-joint value resolved in chain order, and the last validation (method §1).

`trajplan.task` reads a file without knowing the robot, so joint names, lengths and the limits that depend on the
robot's own values can only be checked here, once both are loaded. Past `build_problem`, the data are trusted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trajplan.admissible import JointLimits
from trajplan.collision import Boxes, Capsules, Obstacles, Scene, Spheres, closest_approach
from trajplan.dynamics import gravity_torques
from trajplan.errors import InfeasibleTaskError, TaskError
from trajplan.robot import RobotModel, attach_payload, replace_joint_data
from trajplan.task import Ends, JointValues, LimitOverrides, Obstacle, Task

STILL = 1e-12  # rad or m: start and goal closer than this on every joint leave nothing to plan


@dataclass(frozen=True, eq=False)
class ViaPoints:
    """The task's via points in chain order: the path passes each, in order, within its tolerance (README §Via)."""

    q: np.ndarray  # (n_via, n_dof) rad or m
    tolerance: np.ndarray  # (n_via, n_dof) rad or m, ≥ 0 (0: exact)

    @property
    def n_via(self) -> int:
        return self.q.shape[0]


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
    via: ViaPoints | None = None  # None: no via point
    scene: Scene | None = None  # the robot's primitives and the obstacles; None: no obstacle
    # (link, what stands for it) for every link of the URDF when there are obstacles: `trajplan check` lists them
    link_geometry: tuple[tuple[str, str], ...] = ()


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
    start = task.start.resolve(names, path)
    goal = task.goal.resolve(names, path)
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
    check_rest_torques(model, start, goal, limits.effort, gravity, task.ends)
    via = _via_points(task, names, limits)
    scene, link_geometry = _scene(task, model)
    if scene is not None:
        check_clearance(model, scene, start, goal, via)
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
        via=via,
        scene=scene,
        link_geometry=link_geometry,
    )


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


def _rotation_rpy(rpy: np.ndarray) -> np.ndarray:
    """URDF's roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll), the columns the box's axes in the base frame."""
    (cr, cp, cy), (sr, sp, sy) = np.cos(rpy), np.sin(rpy)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def obstacle_set(obstacles: tuple[Obstacle, ...]) -> tuple[Obstacles, tuple[str, ...]]:
    """The task's obstacles as `trajplan.collision.Obstacles` (spheres, then boxes, then capsules) and their names."""
    by_shape = {shape: [o for o in obstacles if o.shape == shape] for shape in ("sphere", "box", "capsule")}
    spheres, boxes, capsules = (by_shape[shape] for shape in ("sphere", "box", "capsule"))
    return (
        Obstacles(
            spheres=Spheres(np.array([o.center for o in spheres]), np.array([o.radius for o in spheres]))
            if spheres
            else None,
            boxes=Boxes(
                np.array([o.center for o in boxes]),
                np.array([0.5 * o.size for o in boxes]),
                np.array([_rotation_rpy(o.rpy) for o in boxes]),
            )
            if boxes
            else None,
            capsules=Capsules(
                np.array([o.a for o in capsules]),
                np.array([o.b for o in capsules]),
                np.array([o.radius for o in capsules]),
            )
            if capsules
            else None,
        ),
        tuple(f"{o.field} ({o.shape})" for o in spheres + boxes + capsules),
    )


def _scene(task: Task, model: RobotModel) -> tuple[Scene | None, tuple[tuple[str, str], ...]]:
    """The robot's collision primitives and the task's obstacles (README §Via points and obstacles), or None.

    Each link's geometry is the task's ``[[collision.link]]`` spheres where given (they replace the URDF's), else
    its URDF primitives: spheres stay spheres, cylinders were read as the capsules that contain them, and a box is
    carried as the capsule that contains it (its longest edges' axis, radius half the diagonal of the other two
    edges), since the distances are exact for spheres and capsules against every obstacle shape.

    Raises
    ------
    TaskError
        A ``[[collision.link]]`` naming no link of the URDF; with obstacles, a moving link (on a body the joints
        move) with no geometry or only meshes that is not a bare frame. Links fixed to the base are not checked.
    """
    geometry = model.collision
    given = {entry.name: entry for entry in task.collision.links}
    for entry in task.collision.links:
        if entry.name not in geometry.link_names:
            raise TaskError(
                task.path, f"{entry.field}.name", f"a link of {model.path.name} ({', '.join(geometry.link_names)})",
                entry.name,
            )  # fmt: skip
    if not task.obstacles:
        return None, ()
    sphere_body, sphere_center, sphere_radius, sphere_link = [], [], [], []
    capsule_body, capsule_a, capsule_b, capsule_radius, capsule_link = [], [], [], [], []
    described = []
    for n, link in enumerate(geometry.link_names):
        body = int(geometry.link_bodies[n])
        if body == 0:  # the base does not move: no motion changes its distances (a table it stands on is no collision)
            described.append((link, "fixed to the base: not checked"))
            continue
        if link in given:
            frame = geometry.link_frames[n]
            for x, y, z, r in given[link].spheres:
                sphere_body.append(body)
                sphere_center.append(frame[:3, :3] @ (x, y, z) + frame[:3, 3])
                sphere_radius.append(r)
                sphere_link.append(link)
            described.append((link, f"task: {len(given[link].spheres)} sphere(s)"))
            continue
        mine = [k for k, owner in enumerate(geometry.link) if owner == link]
        for k in mine:
            pose, size, kind = geometry.pose[k], geometry.size[k], geometry.kind[k]
            if kind == "sphere":
                sphere_body.append(body)
                sphere_center.append(pose[:3, 3])
                sphere_radius.append(size[0])
                sphere_link.append(link)
                continue
            if kind == "capsule":
                axis, half, radius = pose[:3, 2], 0.5 * size[1], size[0]
            else:  # a box: the capsule along its longest edges contains it
                longest = int(np.argmax(size))
                others = np.delete(size, longest)
                axis, half, radius = pose[:3, longest], 0.5 * size[longest], 0.5 * float(np.hypot(*others))
            capsule_body.append(body)
            capsule_a.append(pose[:3, 3] - half * axis)
            capsule_b.append(pose[:3, 3] + half * axis)
            capsule_radius.append(radius)
            capsule_link.append(link)
        if mine:
            kinds = [geometry.kind[k] for k in mine]
            counted = ", ".join(f"{kinds.count(kind)} {kind}" for kind in dict.fromkeys(kinds))
            described.append((link, f"URDF: {counted}" + (" (boxes as capsules)" if "box" in kinds else "")))
        elif link in geometry.frame_links:
            described.append((link, "none (a frame: no collision, visual or mass)"))
        else:
            what = "only meshes" if link in geometry.mesh_links else "no <collision>"
            raise TaskError(
                task.path,
                "collision.link",
                f"geometry for every moving link when there are obstacles: link '{link}' has {what} "
                f'(give it [[collision.link]] name = "{link}", spheres = [[x, y, z, r], ...] in its frame)',
            )
    obstacles, names = obstacle_set(task.obstacles)

    def frozen(values: list, shape: tuple[int, ...], dtype: type = float) -> np.ndarray:
        array = np.array(values, dtype=dtype).reshape(shape)
        array.setflags(write=False)
        return array

    n_s, n_c = len(sphere_body), len(capsule_body)
    scene = Scene(
        sphere_body=frozen(sphere_body, (n_s,), int),
        sphere_center=frozen(sphere_center, (n_s, 3)),
        sphere_radius=frozen(sphere_radius, (n_s,)),
        capsule_body=frozen(capsule_body, (n_c,), int),
        capsule_a=frozen(capsule_a, (n_c, 3)),
        capsule_b=frozen(capsule_b, (n_c, 3)),
        capsule_radius=frozen(capsule_radius, (n_c,)),
        primitive_links=tuple(sphere_link + capsule_link),
        obstacles=obstacles,
        obstacle_names=names,
        margin=task.collision.margin,
    )
    return scene, tuple(described)


def check_clearance(
    model: RobotModel, scene: Scene, start: np.ndarray, goal: np.ndarray, via: ViaPoints | None
) -> None:
    """Refuse a task whose start, goal or exact via point comes closer to an obstacle than the margin (README §3).

    These configurations are passed by every profile, so no search can help.

    Raises
    ------
    InfeasibleTaskError
        Naming the configuration (``motion.start``, ``motion.goal``, ``motion.via[k]``), the link and the obstacle.
    """
    fixed = [("motion.start", start), ("motion.goal", goal)]
    if via is not None:
        fixed += [(f"motion.via[{k}]", q) for k, q in enumerate(via.q) if not np.any(via.tolerance[k])]
    for field, q in fixed:
        closest = closest_approach(model, scene, q[None])
        if closest.distance < scene.margin:
            inside = "inside" if closest.distance < 0 else "within the margin of"
            raise InfeasibleTaskError(
                f"{field}: link '{closest.link}' is {inside} {closest.obstacle} "
                f"(signed distance {closest.distance:.4g} m, margin {scene.margin:.4g} m): no motion can pass there"
            )


def check_rest_torques(
    model: RobotModel, start: np.ndarray, goal: np.ndarray, effort: np.ndarray, gravity: np.ndarray, ends: Ends
) -> None:
    """Refuse a task whose ends cannot be held or left within the effort limits, before any search (README §3).

    At rest the torque is G(q) (Bendali 2012, eq. 3.21 with q̇ = q̈ = 0), so |G_i| ≤ τmax_i at the start and the
    goal is necessary for every joint. With "acceleration" ends q̈ → 0 as well when the motion starts or stops, so
    a joint that moves needs |G_i ± Fs_i| ≤ τmax_i for one of the two directions (Coulomb friction opposes the
    motion); with "velocity" ends an initial acceleration can help, and only the first rule is necessary.

    Raises
    ------
    InfeasibleTaskError
        Naming the joint, the end, the torque needed and the limit.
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
                f"{what} of joint '{model.joint_names[i]}' exceeds its effort limit at the {end} configuration "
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
