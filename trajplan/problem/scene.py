"""The task's scene: obstacles from the task's keys and the robot's collision bodies (URDF primitives or the task's
spheres), the robot's own pairs that self-collision checks, and the clearance checks at the ends and via points."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trajplan.errors import InfeasibleTaskError, TaskError
from trajplan.problem.spec import DEFAULT_DISABLED, Obstacle, Task
from trajplan.robot.collision import (
    Boxes,
    Capsules,
    Cylinders,
    Obstacles,
    Scene,
    SelfCollision,
    Spheres,
    closest_approach,
    closest_self_approach,
    scene_primitives,
    self_distances,
)
from trajplan.robot.meshes import FittedLink, fit_link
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


def _check_named_links(task: Task, model: RobotModel) -> None:
    """Refuse a ``[[collision.link]]`` naming no link of the URDF (before any mesh is read for the others)."""
    geometry = model.collision
    for entry in task.collision.links:
        if entry.name not in geometry.link_names:
            raise TaskError(
                task.path, f"{entry.field}.name", f"a link of {model.path.name} ({', '.join(geometry.link_names)})",
                entry.name,
            )  # fmt: skip


def self_collision_wanted(task: Task) -> bool:
    """``[collision] self``, or when it is not given, whether an SRDF is (README §Self-collision)."""
    collision = task.collision
    return collision.self_collision if collision.self_collision is not None else task.srdf is not None


def fit_meshes(task: Task, model: RobotModel, stored: dict[str, FittedLink] | None = None) -> dict[str, FittedLink]:
    """Spheres for every link the task checks whose geometry is meshes only and not given in ``[[collision.link]]``
    (README §Via points and obstacles): the moving links when there are obstacles, every link with self-collision.

    ``stored``: the fits a result stores, used as they are (the problem it was solved with is rebuilt even where the
    meshes are gone or changed); any other link's meshes are read and fitted (`fit_link`, cached).

    Raises
    ------
    RobotError
        A mesh file missing or unreadable, naming the URDF, the link and the path it resolved to.
    """
    _check_named_links(task, model)
    geometry = model.collision
    with_base = self_collision_wanted(task)
    if not (task.all_obstacles or with_base):
        return {}
    given = {entry.name for entry in task.collision.links}
    primitive = set(geometry.link)
    meshed = {mesh.link for mesh in geometry.meshes}
    fits = {}
    for n, link in enumerate(geometry.link_names):
        if link in given or link in primitive or link not in meshed:
            continue
        if int(geometry.link_bodies[n]) == 0 and not with_base:  # the obstacles never move relative to the base
            continue
        if stored is not None and link in stored:
            fits[link] = stored[link]
        else:
            fits[link] = fit_link(model, link, task.collision.mesh_spheres)
    return fits


def bind_scene(
    task: Task, model: RobotModel, fits: dict[str, FittedLink] | None = None
) -> tuple[Scene | None, tuple[tuple[str, str], ...]]:
    """The robot's collision primitives and the task's obstacles (README §Via points and obstacles), or None.

    Each link's geometry is the task's ``[[collision.link]]`` spheres where given (they replace the URDF's), else the
    spheres fitted to its meshes (``fits``, `fit_meshes`) where it has only meshes, else its URDF primitives: spheres
    stay spheres, cylinders were read as the capsules that contain them, and a box is
    carried as the capsule that contains it (its longest edges' axis, radius half the diagonal of the other two
    edges), since the distances are exact for spheres and capsules against every obstacle shape.

    Raises
    ------
    TaskError
        A ``[[collision.link]]`` naming no link of the URDF; with obstacles, a moving link (on a body the joints
        move) with no geometry (and no fitted spheres) that is not a bare frame. Links fixed to the base are not
        checked.
    """
    _check_named_links(task, model)
    if not task.all_obstacles:
        return None, ()
    obstacles, names = obstacle_set(task.all_obstacles)
    scene, described = _robot_scene(
        task, model, obstacles, names, with_base=False, needed="when there are obstacles", fits=fits or {}
    )
    return scene, described


def _robot_scene(
    task: Task,
    model: RobotModel,
    obstacles: Obstacles,
    names: tuple[str, ...],
    with_base: bool,
    needed: str,
    fits: dict[str, FittedLink],
) -> tuple[Scene, tuple[tuple[str, str], ...]]:
    """The robot's primitives (`bind_scene`) with these obstacles, and what stands for each link; the root body's
    links are left out unless ``with_base`` (the obstacles cannot move relative to them; the other links can).

    Raises
    ------
    TaskError
        A moving link with no geometry or only meshes (not fitted) that is not a bare frame (``needed`` says when).
    """
    geometry = model.collision
    given = {entry.name: entry.spheres for entry in task.collision.links}
    fitted = {link: fit.spheres for link, fit in fits.items() if link not in given}
    sphere_body, sphere_center, sphere_radius, sphere_link = [], [], [], []
    capsule_body, capsule_a, capsule_b, capsule_radius, capsule_link = [], [], [], [], []
    described, missing = [], []
    for n, link in enumerate(geometry.link_names):
        body = int(geometry.link_bodies[n])
        if body == 0 and not with_base:  # the base does not move: no motion changes its distances to the obstacles
            described.append((link, "fixed to the base: not checked"))
            continue
        if link in given or link in fitted:  # spheres in the link's frame, placed on its body
            frame = geometry.link_frames[n]
            spheres = given[link] if link in given else fitted[link]
            for x, y, z, r in spheres:
                sphere_body.append(body)
                sphere_center.append(frame[:3, :3] @ (x, y, z) + frame[:3, 3])
                sphere_radius.append(r)
                sphere_link.append(link)
            described.append((link, f"task: {len(spheres)} sphere(s)" if link in given else fit_summary(fits[link])))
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
        elif link in geometry.frame_links or body == 0:
            described.append((link, "none (a frame: no collision, visual or mass)" if body else "none"))
        else:
            missing.append(link)
    if missing:  # every such link at once: a vendor URDF has several, and one error per run would be a chore
        listed = ", ".join(
            f"'{link}' ({'only meshes' if link in geometry.mesh_links else 'no <collision>'})" for link in missing
        )
        raise TaskError(
            task.path,
            "collision.link",
            f"geometry for every moving link {needed}: {len(missing)} link(s) lack it: {listed} "
            f'(give each [[collision.link]] name = "{missing[0]}", spheres = [[x, y, z, r], ...] in its frame)',
        )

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


def fit_summary(fit: FittedLink) -> str:
    """``mesh: 12 spheres fitted to link1.stl (largest overshoot 24.1 mm)``: how `trajplan check` lists a fit."""
    files = ", ".join(dict.fromkeys(Path(f).name for f in fit.files))
    return f"mesh: {len(fit.spheres)} spheres fitted to {files} (largest overshoot {1e3 * fit.overshoot:.1f} mm)"


def _fixed_configurations(start: np.ndarray, goal: np.ndarray, via: ViaPoints | None) -> list[tuple[str, np.ndarray]]:
    """The configurations every profile passes, with their task fields: the ends and the exact via points."""
    fixed = [("motion.start", start), ("motion.goal", goal)]
    if via is not None:
        fixed += [(f"motion.via[{k}]", q) for k, q in enumerate(via.q) if not np.any(via.tolerance[k])]
    return fixed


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
    for field, q in _fixed_configurations(start, goal, via):
        closest = closest_approach(model, scene, q[None])
        if closest.distance < scene.margin:
            inside = "inside" if closest.distance < 0 else "within the margin of"
            raise InfeasibleTaskError(
                f"{source}: {field}: link '{closest.link}' is {inside} {closest.obstacle} "
                f"(signed distance {closest.distance:.4g} m, margin {scene.margin:.4g} m): no motion can pass there"
            )


# configurations, uniform within the position limits, at which a pair within the margin at the start and the goal is
# tried too before it is called always in contact (MoveIt's setup assistant samples likewise, for its SRDF's
# "Always" pairs); a fixed seed: the same task always keeps the same pairs
ALWAYS_SAMPLES = 1000
ALWAYS_SEED = 21


def bind_self_collision(
    task: Task, model: RobotModel, start: np.ndarray, goal: np.ndarray, fits: dict[str, FittedLink] | None = None
) -> tuple[SelfCollision | None, tuple[str, ...]]:
    """The pairs of the robot's primitives that keep the margin from each other (README §Self-collision), or None
    when the task does not check self-collision; and the notes `trajplan check` prints as warnings.

    Checked when ``[collision] self = true``, or when an SRDF is given and ``self`` is not false. A pair of
    primitives is kept unless its links are on one body (fixed joints merged) or on adjacent bodies (parent and
    child of one joint: their primitives overlap at the joint by construction), the SRDF disables its links
    (``<disable_collisions>``, ``<disable_default_collisions>`` but ``<enable_collisions>``), or the scene's allowed
    collision matrix allows them to touch. Pairs within the margin at the start, at the goal and at every one of
    ALWAYS_SAMPLES random configurations are one rigid whole in the model (overlapping spheres a spherization put
    across a joint): they are left out, with a note naming them.

    Raises
    ------
    TaskError
        The SRDF or the allowed collision matrix names a pair of links of which one is no link of the URDF.
    """
    collision = task.collision
    if not self_collision_wanted(task):
        return None, ()
    geometry = model.collision
    links = set(geometry.link_names)
    body = dict(zip(geometry.link_names, (int(b) for b in geometry.link_bodies), strict=True))
    disabled: set[frozenset[str]] = set()
    every: set[str] = set()  # <disable_default_collisions>
    enabled: set[frozenset[str]] = set()
    if task.srdf is not None:
        for first, second, _ in task.srdf.disabled:
            for key, name in (("link1", first), ("link2", second)):
                if name not in links and name != DEFAULT_DISABLED:
                    tag = "disable_collisions" if second != DEFAULT_DISABLED else "disable_default_collisions"
                    raise TaskError(task.srdf.path, f"{tag} @{key} ({first}, {second})",
                                    f"a link of {model.path.name}", name)  # fmt: skip
            if second == DEFAULT_DISABLED:
                every.add(first)
            else:
                disabled.add(frozenset((first, second)))
        enabled = {frozenset(pair) for pair in task.srdf.enabled}
    if task.scene is not None:
        # world objects in the matrix are not honoured: every obstacle keeps the margin from every link (README)
        disabled |= {frozenset(pair) for pair in task.scene.allowed if set(pair) <= links}
    scene, _ = _robot_scene(
        task, model, Obstacles(), (), with_base=True, needed="when self-collision is checked", fits=fits or {}
    )
    primitive_links = scene.primitive_links

    def checked(a: str, b: str) -> bool:
        if abs(body[a] - body[b]) <= 1:  # one body, or parent and child bodies: the chain is serial
            return False
        pair = frozenset((a, b))
        return pair in enabled or not (pair in disabled or a in every or b in every)

    first, second = np.triu_indices(len(primitive_links), k=1)
    verdict: dict[tuple[str, str], bool] = {}  # per link pair: a link has many primitives
    keep = np.zeros(first.size, bool)
    for m, (i, j) in enumerate(zip(first, second, strict=True)):
        key = (primitive_links[i], primitive_links[j])
        keep[m] = verdict[key] if key in verdict else verdict.setdefault(key, checked(*key))
    pairs = np.stack([first[keep], second[keep]], axis=-1).reshape(-1, 2)
    candidate = SelfCollision(scene=scene, pairs=pairs, margin=collision.margin)
    if candidate.n_pairs == 0:
        return candidate, ()
    # pairs within the margin everywhere: at both ends, then at random configurations (the ends first: cheap)
    ends = np.stack([start, goal])
    lower = np.where(np.isfinite(model.lower), model.lower, -np.pi)
    upper = np.where(np.isfinite(model.upper), model.upper, np.pi)
    rng = np.random.default_rng(ALWAYS_SEED)
    q = np.concatenate([ends, rng.uniform(lower, upper, size=(ALWAYS_SAMPLES, model.n_dof))])
    spheres, capsules = scene_primitives(model, scene, q)
    always = np.all(self_distances(spheres, capsules, pairs) < collision.margin, axis=0)  # (m,)
    if not always.any():
        return candidate, ()
    touching = tuple(dict.fromkeys(tuple(sorted(pair)) for pair, a in zip(candidate.pair_links, always) if a))
    notes = (
        f"self-collision: link pairs within the margin at the start, the goal and {ALWAYS_SAMPLES} random "
        f"configurations, left out as always in contact: {', '.join(f'{a}–{b}' for a, b in touching)} "
        "(disable them in the SRDF to silence this)",
    )
    # every primitive pair of a link pair always in contact goes: the link pair is one rigid whole in the model
    gone = {frozenset(pair) for pair in touching}
    keep = np.array([frozenset(pair) not in gone for pair in candidate.pair_links], dtype=bool)
    return (
        SelfCollision(scene=scene, pairs=pairs[keep], margin=collision.margin, always_in_contact=touching),
        notes,
    )


def check_self_clearance(
    model: RobotModel,
    self_collision: SelfCollision,
    start: np.ndarray,
    goal: np.ndarray,
    via: ViaPoints | None,
    source: Path | str = "task",
) -> None:
    """Refuse a task whose start, goal or exact via point brings two of the robot's own bodies within the margin of
    each other (README §Self-collision): every profile passes there, so no search can help.

    Raises
    ------
    InfeasibleTaskError
        Naming the task file, the configuration (``motion.start``…), both links and their signed distance.
    """
    if self_collision.n_pairs == 0:
        return
    for field, q in _fixed_configurations(start, goal, via):
        closest = closest_self_approach(model, self_collision, q[None])
        if closest.distance < self_collision.margin:
            inside = "in collision with" if closest.distance < 0 else "within the margin of"
            raise InfeasibleTaskError(
                f"{source}: {field}: self-collision: link '{closest.link}' is {inside} link '{closest.obstacle}' "
                f"(signed distance {closest.distance:.4g} m, margin {self_collision.margin:.4g} m): no motion can "
                "pass there"
            )
