"""The task's scene: obstacles from the task's keys and the robot's collision bodies (URDF primitives or the task's
spheres), and the clearance checks at the ends and via points."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trajplan.errors import InfeasibleTaskError, TaskError
from trajplan.problem.spec import Obstacle, Task
from trajplan.robot.collision import Boxes, Capsules, Cylinders, Obstacles, Scene, Spheres, closest_approach
from trajplan.robot.model import RobotModel


@dataclass(frozen=True, eq=False)
class ViaPoints:
    """The task's via points in chain order: the path passes each, in order, within its tolerance (README §Via)."""

    q: np.ndarray  # (n_via, n_dof) rad or m
    tolerance: np.ndarray  # (n_via, n_dof) rad or m, ≥ 0 (0: exact)

    @property
    def n_via(self) -> int:
        return self.q.shape[0]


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
    """The task's obstacles as `trajplan.collision.Obstacles` (spheres, then boxes, then capsules, then cylinders) and
    their names.

    A name says what a capsule stands for when the file gave another shape: ``scene.yaml:Cone1 (capsule containing
    the cone)``.
    """
    kinds = ("sphere", "box", "capsule", "cylinder")
    by_shape = {shape: [o for o in obstacles if o.shape == shape] for shape in kinds}
    spheres, boxes, capsules, cylinders = (by_shape[shape] for shape in kinds)
    return (
        Obstacles(
            spheres=Spheres(np.array([o.center for o in spheres]), np.array([o.radius for o in spheres]))
            if spheres
            else None,
            boxes=Boxes(
                np.array([o.center for o in boxes]),
                np.array([0.5 * o.size for o in boxes]),
                np.array([_rotation_rpy(o.rpy) if o.rotation is None else o.rotation for o in boxes]),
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
            cylinders=Cylinders(
                np.array([o.a for o in cylinders]),
                np.array([o.b for o in cylinders]),
                np.array([o.radius for o in cylinders]),
            )
            if cylinders
            else None,
        ),
        tuple(
            f"{o.field} ({o.shape}" + (f" containing the {o.stands_for}" if o.stands_for else "") + ")"
            for o in spheres + boxes + capsules + cylinders
        ),
    )


def bind_scene(task: Task, model: RobotModel) -> tuple[Scene | None, tuple[tuple[str, str], ...]]:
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
    if not task.all_obstacles:
        return None, ()
    sphere_body, sphere_center, sphere_radius, sphere_link = [], [], [], []
    capsule_body, capsule_a, capsule_b, capsule_radius, capsule_link = [], [], [], [], []
    described, missing = [], []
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
            missing.append(link)
    if missing:  # every such link at once: a vendor URDF has several, and one error per run would be a chore
        listed = ", ".join(
            f"'{link}' ({'only meshes' if link in geometry.mesh_links else 'no <collision>'})" for link in missing
        )
        raise TaskError(
            task.path,
            "collision.link",
            f"geometry for every moving link when there are obstacles: {len(missing)} link(s) lack it: {listed} "
            f'(give each [[collision.link]] name = "{missing[0]}", spheres = [[x, y, z, r], ...] in its frame)',
        )
    obstacles, names = obstacle_set(task.all_obstacles)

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
    model: RobotModel,
    scene: Scene,
    start: np.ndarray,
    goal: np.ndarray,
    via: ViaPoints | None,
    source: Path | str = "task",
) -> None:
    """Refuse a task whose start, goal or exact via point comes closer to an obstacle than the margin (README §3).

    These configurations are passed by every profile, so no search can help.

    Raises
    ------
    InfeasibleTaskError
        Naming the task file (``source``), the configuration (``motion.start``, ``motion.goal``, ``motion.via[k]``),
        the link and the obstacle.
    """
    fixed = [("motion.start", start), ("motion.goal", goal)]
    if via is not None:
        fixed += [(f"motion.via[{k}]", q) for k, q in enumerate(via.q) if not np.any(via.tolerance[k])]
    for field, q in fixed:
        closest = closest_approach(model, scene, q[None])
        if closest.distance < scene.margin:
            inside = "inside" if closest.distance < 0 else "within the margin of"
            raise InfeasibleTaskError(
                f"{source}: {field}: link '{closest.link}' is {inside} {closest.obstacle} "
                f"(signed distance {closest.distance:.4g} m, margin {scene.margin:.4g} m): no motion can pass there"
            )
